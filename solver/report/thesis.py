"""``mancal reproduce``: the thesis's numbers and figures, recomputed, beside the published ones.

:func:`build_report` writes ``report.md`` (Markdown with PNG figures), ``merit.json`` (every
figure of merit, thesis value, ours, relative difference) and the figures (PNG and SVG) into
one directory. Everything is computed by the design code from the parameter files; the only
numbers written here are the *published* ones (SPEC section 7.2), which are what we compare
against, kept as printed strings so that "agrees to the printed digits" can be decided.

Extra sections (e.g. the beyond-the-thesis analysis) are callables
``section(out_dir: Path, progress: Callable[[str], None]) -> (markdown: str, merit: dict)``
passed as ``extra_sections``; their Markdown is appended and their merit stored under their
``__name__`` (or a ``name`` attribute).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import scipy.linalg

from mancal.plot.figures import save_png_svg
from mancal.errors import ArgumentError

__all__ = ["build_report", "ReportResult", "Published", "MATLAB_RAND_STATE0", "closed_loop_response", "compare_scalar",
           "compare_matrix", "compare_eigenvalues"]

Progress = Callable[[str], None]
Section = Callable[[Path, Progress], "tuple[str, dict]"]

# MATLAB's legacy default generator (rand('state', 0)): the first 16 values, to 15 digits. The
# thesis's two "random" starts of Ex. 6.3 are exactly rand(2,4) and the next rand(2,4) of this
# stream rounded to 4 digits (column-major), so the full-precision starts can be rebuilt.
MATLAB_RAND_STATE0 = (0.950129285147175, 0.231138513574288, 0.606842583541787, 0.485982468709300,
                       0.891298966148902, 0.762096833027395, 0.456467665168341, 0.018503643248224,
                       0.821407164295253, 0.444703364353194, 0.615432348100095, 0.791937037427035,
                       0.921812970744803, 0.738207245810665, 0.176266144494618, 0.405706213062095)


# ----------------------------------------------------------------------------- comparisons
@dataclass(frozen=True)
class Published:
    """A number as printed in the thesis: its value and half a unit of its last digit."""

    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    @property
    def half_unit(self) -> float:
        """Half a unit in the last printed digit (e.g. ``"3.1015e-8"`` -> 5e-13)."""
        t = self.text.strip().lower().lstrip("+-")
        mant, _, exp = t.partition("e")
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        return 0.5 * 10.0 ** (-decimals + (int(exp) if exp else 0))


def _rel(ours: float, theirs: float) -> float:
    return abs(ours - theirs) / abs(theirs) if theirs != 0 else abs(ours - theirs)


def compare_scalar(ours: float, published: str, slack: float = 1.0) -> dict[str, Any]:
    """``{thesis, ours, rel_diff, within_printed}``; ``within_printed``: ``|ours - thesis|`` is
    at most ``slack`` half-units of the last printed digit (plus rounding of our value)."""
    pub = Published(published)
    ok = abs(ours - pub.value) <= slack * pub.half_unit * (1 + 1e-9) + 1e-15 * abs(pub.value)
    return {"thesis": pub.value, "ours": float(ours), "rel_diff": _rel(float(ours), pub.value),
            "within_printed": bool(ok)}


def compare_matrix(ours: np.ndarray, published: Sequence[Sequence[str]], slack: float = 1.0) -> dict[str, Any]:
    """Entrywise comparison; ``rel_diff`` is the largest over the nonzero published entries."""
    ours = np.asarray(ours, dtype=float)
    pub = np.array([[Published(x).value for x in row] for row in published])
    half = np.array([[Published(x).half_unit for x in row] for row in published])
    if pub.shape != ours.shape:
        raise ArgumentError(f"shape mismatch: ours {ours.shape}, published {pub.shape}")
    nz = pub != 0
    rel = float(np.max(np.abs(ours[nz] - pub[nz]) / np.abs(pub[nz]))) if nz.any() else 0.0
    ok = bool(np.all(np.abs(ours - pub) <= slack * half * (1 + 1e-9)))
    return {"thesis": pub.tolist(), "ours": ours.tolist(), "rel_diff": rel,
            "max_abs_diff": float(np.max(np.abs(ours - pub))), "within_printed": ok}


def compare_eigenvalues(ours: np.ndarray, published: Sequence[str], slack: float = 1.0) -> dict[str, Any]:
    """Match published eigenvalues (strings like ``"-0.7852+0.6895j"``) to ours, one to one.

    Real and imaginary parts are each compared to their printed precision.
    """
    from scipy.optimize import linear_sum_assignment

    ours = np.asarray(ours, dtype=complex)
    parts = [_split_complex(s) for s in published]
    pub = np.array([complex(float(r), float(i) if i else 0.0) for r, i in parts])
    cost = np.abs(pub[:, None] - ours[None, :])
    rows, cols = linear_sum_assignment(cost)
    matched = ours[cols[np.argsort(rows)]]
    ok = True
    rel = []
    for (r, i), z, w in zip(parts, pub, matched):
        ok &= abs(w.real - z.real) <= slack * Published(r).half_unit * (1 + 1e-9)
        ok &= abs(w.imag - z.imag) <= slack * (Published(i).half_unit if i else 5e-5) * (1 + 1e-9)
        rel.append(abs(w - z) / abs(z) if z != 0 else abs(w - z))
    return {"thesis": [[z.real, z.imag] for z in pub], "ours": [[w.real, w.imag] for w in matched],
            "rel_diff": float(max(rel)), "within_printed": bool(ok)}


def _split_complex(s: str) -> tuple[str, str | None]:
    s = s.strip().replace(" ", "")
    if not s.endswith("j"):
        return s, None
    body = s[:-1]
    k = max(body.rfind("+"), body.rfind("-"))
    while k > 0 and body[k - 1] in "eE":
        k = max(body.rfind("+", 0, k - 1), body.rfind("-", 0, k - 1))
    return body[:k], body[k:]


# ----------------------------------------------------------------------------- simulation
def closed_loop_response(A: np.ndarray, B: np.ndarray, F: np.ndarray, x0: np.ndarray,
                         t_end: float, samples: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """``x(t) = expm((A + B F) t) x0`` on a uniform grid, by the exact one-step propagator.

    Returns
    -------
    t : ndarray, shape (samples,)
    x : ndarray, shape (samples, n)
    """
    AF = A + B @ F
    t = np.linspace(0.0, t_end, samples)
    Phi = scipy.linalg.expm(AF * (t[1] - t[0]))
    x = np.empty((samples, A.shape[0]))
    x[0] = x0
    for k in range(1, samples):
        x[k] = Phi @ x[k - 1]
    return t, x


def _settle_time(designs: Iterable, cap: float) -> float:
    """A window showing the slowest closed-loop mode decay to ~e^-6."""
    slow = min(-np.max(np.asarray(d.eigenvalues).real) for d in designs)
    return float(min(6.0 / slow, cap)) if slow > 0 else cap


# ----------------------------------------------------------------------------- figures
def _plot_states(path: Path, t: np.ndarray, x: np.ndarray, title: str, labels=("x1", "x2")) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for ax, i, lab in zip(axes, (0, 1), labels):
        ax.plot(t, x[:, i], lw=1.2)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    return save_png_svg(fig, path, dpi=110)


def _plot_compare(path: Path, t: np.ndarray, curves: dict[str, np.ndarray], title: str,
                  ylabel: str = "x1") -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for label, y in curves.items():
        ax.plot(t, y, lw=1.2, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return save_png_svg(fig, path, dpi=110)


# ----------------------------------------------------------------------------- markdown
def _fmt(x: float, digits: int = 5) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—" if x is None else str(x)
    return f"{x:.{digits}g}"


def _fmt_eigs(ev) -> str:
    ev = np.asarray(ev, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return ", ".join(f"{z.real:.4f}{z.imag:+.4f}i" if abs(z.imag) > 1e-12 else f"{z.real:.4f}" for z in ev)


def _fmt_matrix(M) -> str:
    M = np.asarray(M, dtype=float)
    return "[" + "; ".join(" ".join(f"{v:.4f}" for v in row) for row in M) + "]"


def _row(name: str, cmp: dict[str, Any], thesis_txt: str | None = None, ours_txt: str | None = None) -> str:
    mark = "yes" if cmp["within_printed"] else "**no**"
    th = thesis_txt if thesis_txt is not None else _fmt(cmp["thesis"])
    ou = ours_txt if ours_txt is not None else _fmt(cmp["ours"], 6)
    return f"| {name} | {th} | {ou} | {cmp['rel_diff']:.1e} | {mark} |"


_TABLE_HEAD = "| quantity | thesis | ours | rel. diff. | to printed digits |\n|---|---|---|---|---|"


# ----------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote."""

    markdown: Path
    merit: Path
    figures: tuple[Path, ...]
    seconds: float


class _Steps:
    def __init__(self, total: int, progress: Progress):
        self.k, self.total, self.progress = 0, total, progress

    def __call__(self, label: str) -> None:
        self.k += 1
        self.progress(f"[{self.k}/{self.total}] {label}...")


def _academic_designs(system, steps: _Steps) -> tuple[str, dict, dict]:
    """Sections 1-3: LQR, LQRd and PD2p on the academic system against SPEC 7.2."""
    from mancal.design.lqr import lqr
    from mancal.design.lqrd import lqrd
    from mancal.design.pd2p import pd2p, pd2p_gain
    from mancal.design.results import design_from_gain

    A, B = system.A, system.B
    md: list[str] = []
    merit: dict[str, Any] = {}
    designs: dict[str, Any] = {}

    steps("LQR and open loop (academic)")
    ol = compare_eigenvalues(np.linalg.eigvals(A), ["2.2470", "-0.8019", "0.0000", "0.5550"])
    e1 = np.array([1e-4, 0, 0, 0])
    d_lqr = lqr(system, x0=e1)
    P_pub = [["3.1015", "1.4050", "2.3362", "2.1021"], ["1.4050", "2.7183", "1.0694", "2.7307"],
             ["2.3362", "1.0694", "2.9891", "1.3099"], ["2.1021", "2.7307", "1.3099", "3.7139"]]
    Fc_pub = [["-2.3362", "-1.0694", "-2.9891", "-1.3099"], ["-2.1021", "-2.7307", "-1.3099", "-3.7139"]]
    lq = {
        "P": compare_matrix(d_lqr.P, P_pub),
        "F_c": compare_matrix(d_lqr.F, Fc_pub),
        "cost_x0_e1": compare_scalar(d_lqr.cost_x0, "3.1015e-8"),
        "cost_trace": compare_scalar(d_lqr.cost_trace, "3.1307"),
        "eigenvalues": compare_eigenvalues(d_lqr.eigenvalues, ["-2.2031", "-0.7852+0.6895j", "-0.7852-0.6895j",
                                                               "-0.9296"]),
    }
    merit["open_loop_eigenvalues"] = ol
    merit["lqr"] = lq
    designs["LQR"] = d_lqr
    md += ["## 1. Academic system (SPEC 7.2): centralized LQR (Ex. 5.1)", "", _TABLE_HEAD,
           _row("open-loop eigenvalues", ol, "2.2470, -0.8019, 0.0000, 0.5550", _fmt_eigs(np.linalg.eigvals(A))),
           _row("P* (max over entries)", lq["P"], "see SPEC", _fmt_matrix(d_lqr.P)),
           _row("F_c = -R^-1 B'P (max over entries)", lq["F_c"], _fmt_matrix(lq["F_c"]["thesis"]),
                _fmt_matrix(d_lqr.F)),
           _row("x0'P x0, x0 = 1e-4 e1", lq["cost_x0_e1"]),
           _row("tr(P)/4", lq["cost_trace"]),
           _row("closed-loop eigenvalues", lq["eigenvalues"], "-2.2031, -0.7852 ± 0.6895i, -0.9296",
                _fmt_eigs(d_lqr.eigenvalues)), ""]

    steps("LQRd fixed point (academic)")
    x11 = 1e-4 * np.array([1.0, 1.0, 0.0, 0.0])
    d_lqrd = lqrd(system, x11, tol=1.3457e-6)
    FD_pub = [["-3.2271", "0", "-4.4479", "0"], ["0", "-4.7713", "0", "-4.2231"]]
    ld = {
        "F_D": compare_matrix(d_lqrd.F, FD_pub),
        "cost_trace": compare_scalar(d_lqrd.cost_trace, "4.2071"),
        "eigenvalues": compare_eigenvalues(d_lqrd.eigenvalues, ["-0.7998", "-1.9868+0.9633j", "-1.9868-0.9633j",
                                                                "-1.8977"]),
        "iterations": {"thesis": 40, "ours": d_lqrd.iterations, "tol": 1.3457e-6,
                       "rule": "spectral norm of F_new - F below tol"},
        "converged": d_lqrd.converged, "stabilizing": d_lqrd.stabilizing,
    }
    # The thesis's eigenvalues turn out to be those of its *printed* (rounded) F_D; ours are of the
    # unrounded iterate. Both are shown so that the 1e-4 difference is explained, not hidden.
    F_D_printed = np.array([[Published(x).value for x in row] for row in FD_pub])
    ev_printed = np.linalg.eigvals(A + B @ F_D_printed)
    ld["eigenvalues_of_printed_F_D"] = compare_eigenvalues(ev_printed, ["-0.7998", "-1.9868+0.9633j",
                                                                        "-1.9868-0.9633j", "-1.8977"])
    d_e1 = lqrd(system, e1, tol=1.3457e-6)
    ld["x0_e1"] = {"converged": d_e1.converged, "stabilizing": d_e1.stabilizing, "iterations": d_e1.iterations,
                   "message": d_e1.message}
    d_def = lqrd(system, x11)  # default tolerance: the same gain, more digits
    merit["lqrd"] = ld
    designs["LQRd"] = d_lqrd
    md += ["## 2. Academic system: decentralized LQRd (Ex. 5.3)", "",
           "The thesis says Ex. 5.3 uses `x0 = 1e-4 e1`, but its gains come from "
           "`x0 = 1e-4 [1, 1, 0, 0]'` (SPEC 8.1 item 1). Iteration from `F_c`, stopping when the "
           "spectral norm of the gain change is below 1.3457e-6.", "", _TABLE_HEAD,
           _row("F_D (max over nonzero entries)", ld["F_D"], _fmt_matrix(ld["F_D"]["thesis"]), _fmt_matrix(d_lqrd.F)),
           _row("tr(P)/4", ld["cost_trace"]),
           _row("closed-loop eigenvalues", ld["eigenvalues"], "-0.7998, -1.9868 ± 0.9633i, -1.8977",
                _fmt_eigs(d_lqrd.eigenvalues)),
           _row("eigenvalues of the printed (rounded) F_D", ld["eigenvalues_of_printed_F_D"],
                "-0.7998, -1.9868 ± 0.9633i, -1.8977", _fmt_eigs(ev_printed)),
           f"| iterations | 40 | {d_lqrd.iterations} | — | {'yes' if abs(d_lqrd.iterations - 40) <= 3 else '**no**'} |",
           "",
           "The closed-loop eigenvalues printed in the thesis are those of its rounded `F_D` (row above); "
           "the eigenvalues of the unrounded gain differ from them by about 1e-4, more than the 4th "
           "printed digit, because rounding the gain to 4 digits moves them that much.", "",
           f"With the default tolerance the same iteration gives `x0'Px0 = {d_def.cost_x0:.6g}` after "
           f"{d_def.iterations} updates (F_D changes by {np.abs(d_def.F - d_lqrd.F).max():.1e}).", "",
           f"**From `x0 = 1e-4 e1`** (what Ex. 5.3 states): {d_e1.message}. So the printed `F_D` cannot "
           "come from that `x0`; it does come from `1e-4 [1,1,0,0]'` (table above).", ""]

    steps("PD2p stabilization and Case II fixed points (academic)")
    F45 = pd2p_gain(-4.0, -4.5, 4)
    d45 = design_from_gain(system, F45, law="pd2p", p=-4.0, d=-4.5, message="Ex. 6.1 gain")
    ex61 = compare_eigenvalues(d45.eigenvalues, ["-2.4571+0.88941j", "-2.4571-0.88941j", "-1.0429+0.28974j",
                                                 "-1.0429-0.28974j"])
    r = np.array(MATLAB_RAND_STATE0)
    F1_full, F2_full = r[:8].reshape(4, 2).T, r[8:].reshape(4, 2).T
    F1, F2 = np.round(F1_full, 4), np.round(F2_full, 4)
    starts = {"F_c": d_lqr.F, "F_D": d_lqrd.F, "[-4I, -4.5I]": F45, "random 1 (printed)": F1,
              "random 2 (printed)": F2, "random 1 (full MATLAB rand)": F1_full,
              "random 2 (full MATLAB rand)": F2_full}
    thesis_iters = {"F_c": 37, "F_D": 10, "[-4I, -4.5I]": 10, "random 1 (printed)": 22, "random 2 (printed)": 21,
                    "random 1 (full MATLAB rand)": 22, "random 2 (full MATLAB rand)": 21}
    runs = {k: pd2p(system, init=F, tol=1e-11) for k, F in starts.items()}
    opt = runs["F_c"]
    pdc = {
        "p": compare_scalar(opt.p, "-3.6959"), "d": compare_scalar(opt.d, "-4.3791"),
        "cost_trace": compare_scalar(opt.cost_trace, "3.8324"),
        "eigenvalues": compare_eigenvalues(opt.eigenvalues, ["-2.4212+0.8475j", "-2.4212-0.8475j", "-0.9579+0.1867j",
                                                             "-0.9579-0.1867j"]),
        "runs": {k: {"thesis_iterations": thesis_iters[k], "iterations": v.iterations, "p": v.p, "d": v.d,
                     "converged": v.converged, "stabilizing": v.stabilizing,
                     "cost_trace": v.cost_trace if v.stabilizing else None,
                     "eigenvalues": [[z.real, z.imag] for z in v.eigenvalues], "message": v.message}
                 for k, v in runs.items()},
    }
    bad = runs["random 1 (printed)"]
    pdc["nonstabilizing_fixed_point"] = {
        "p": compare_scalar(bad.p, "-3.8777"), "d": compare_scalar(bad.d, "2.3565"),
        "eigenvalues": compare_eigenvalues(bad.eigenvalues, ["0.5840", "1.5257+1.3128j", "1.5257-1.3128j", "3.0776"]),
    }
    # How fragile is the second start? Perturb the printed entries within their rounding.
    rng = np.random.default_rng(20050101)
    outcomes = {"stabilizing optimum": 0, "non-stabilizing fixed point": 0, "no convergence": 0}
    n_pert = 60
    for _ in range(n_pert):
        dd = pd2p(system, init=F2 + rng.uniform(-5e-5, 5e-5, F2.shape), tol=1e-11, max_iter=300)
        key = ("stabilizing optimum" if dd.ok else "non-stabilizing fixed point" if dd.converged
               else "no convergence")
        outcomes[key] += 1
    pdc["random2_rounding_sensitivity"] = {"perturbations": n_pert, "half_width": 5e-5, "outcomes": outcomes}
    merit["pd2p"] = {"ex61_eigenvalues": ex61, "case2": pdc}
    designs["PD2p"] = opt
    md += ["## 3. Academic system: PD2p (Ex. 6.1, 6.3)", "", _TABLE_HEAD,
           _row("Ex. 6.1: eigenvalues of [-4I, -4.5I]", ex61, "-2.4571 ± 0.88941i, -1.0429 ± 0.28974i",
                _fmt_eigs(d45.eigenvalues)),
           _row("Ex. 6.3: p", pdc["p"]), _row("Ex. 6.3: d", pdc["d"]), _row("Ex. 6.3: tr(P)/4", pdc["cost_trace"]),
           _row("Ex. 6.3: eigenvalues", pdc["eigenvalues"], "-2.4212 ± 0.8475i, -0.9579 ± 0.1867i",
                _fmt_eigs(opt.eigenvalues)),
           _row("non-stabilizing fixed point: p", pdc["nonstabilizing_fixed_point"]["p"]),
           _row("non-stabilizing fixed point: d", pdc["nonstabilizing_fixed_point"]["d"]),
           _row("non-stabilizing fixed point: eigenvalues", pdc["nonstabilizing_fixed_point"]["eigenvalues"],
                "0.5840, 1.5257 ± 1.3128i, 3.0776", _fmt_eigs(bad.eigenvalues)),
           "", "Fixed-point runs at tolerance 1e-11 on `||(p,d)_k - (p,d)_{k-1}||^2` (iteration k computes "
           "(p,d)_k; the rule is tested from k = 2):", "",
           "| start | thesis iterations | ours | p | d | outcome |", "|---|---|---|---|---|---|"]
    for k, v in runs.items():
        outcome = ("stabilizing optimum" if v.ok else "**non-stabilizing** fixed point" if v.converged
                   else "did not converge")
        md.append(f"| {k} | {thesis_iters[k]} | {v.iterations} | {v.p:.4f} | {v.d:.4f} | {outcome} |")
    r2p, r2f = runs["random 2 (printed)"], runs["random 2 (full MATLAB rand)"]
    md += ["", "**The second random start (SPEC 8.1 item 7).** The thesis reports the stabilizing optimum after "
           f"21 iterations. From the matrix as printed (4 digits) the iteration instead "
           f"{'reaches the optimum' if r2p.ok else 'converges to the non-stabilizing fixed point'} "
           f"({r2p.iterations} iterations). The printed starts are exactly MATLAB's legacy `rand(2,4)` "
           "stream (state 0) rounded to 4 digits; from the full-precision values the second start "
           f"{'reaches the stabilizing optimum' if r2f.ok else 'does not reach the optimum'} in "
           f"{r2f.iterations} iterations, as the thesis says. The outcome depends on the 5th digit: over "
           f"{n_pert} starts drawn within ±5e-5 of the printed entries, "
           + ", ".join(f"{v} gave {k}" for k, v in outcomes.items())
           + ". The iteration from a non-stabilizing start is not a contraction; which fixed point it "
           "finds is not a property of the start as printed.", ""]
    return "\n".join(md), merit, designs


def _region_section(system, center, steps: _Steps, out: Path, label: str, fig_no: str,
                    marks: dict | None = None) -> tuple[str, dict, list[Path]]:
    from mancal.analysis.region import plot_region, stabilizing_region

    steps(f"PD2p stabilizing region ({label})")
    t0 = time.perf_counter()
    reg = stabilizing_region(system, center)
    secs = time.perf_counter() - t0
    files = plot_region(reg, out / f"region_{label}", marks=marks,
                        title=f"Stabilizing region of F = [pI, dI], {label} (thesis Fig. {fig_no})")
    finite = reg.points[reg.bounded]
    merit = {"center": reg.center.tolist(), "rays": int(reg.angles_deg.size), "unbounded_rays": reg.n_unbounded,
             "max_radius": reg.max_radius, "p_range": [float(finite[:, 0].min()), float(finite[:, 0].max())],
             "d_range": [float(finite[:, 1].min()), float(finite[:, 1].max())], "seconds": secs,
             "eigenvalue_tests": reg.evaluations}
    md = (f"![stabilizing region, {label}]({files[0].name})\n\n"
          f"{reg.angles_deg.size} rays from ({reg.center[0]:.4g}, {reg.center[1]:.4g}) over "
          f"[{reg.angles_deg[0]:g}°, {reg.angles_deg[-1]:g}°]; {reg.n_unbounded} ray(s) stable out to "
          f"distance {reg.max_radius:.0e}; boundary points span p in [{merit['p_range'][0]:.4g}, "
          f"{merit['p_range'][1]:.4g}], d in [{merit['d_range'][0]:.4g}, {merit['d_range'][1]:.4g}] "
          f"({secs:.2f} s).\n")
    return md, merit, files


def _response_section(system, designs: dict, steps: _Steps, out: Path, label: str, cap: float,
                      first_fig: int) -> tuple[str, dict, list[Path]]:
    steps(f"closed-loop responses ({label})")
    x0 = np.zeros(system.n)
    x0[0] = 1e-4
    T = _settle_time(designs.values(), cap)
    files: list[Path] = []
    md = [f"Responses of the averaged LTI model from `x0 = 1e-4 e1` (exact matrix exponential, "
          f"{T:.3g} s window).", ""]
    curves = {}
    merit = {}
    fig = first_fig
    # The prototype's states are sensor displacements in metres; the academic system has none.
    units = ("x1 = x_c (m)", "x2 = x_d (m)") if system.is_physical else ("x1", "x2")
    for name, d in designs.items():
        t, x = closed_loop_response(system.A, system.B, d.F, x0, T)
        curves[name] = x[:, 0]
        f = _plot_states(out / f"response_{label}_{name.lower()}", t, x,
                         f"{name}, {label}: states 1 and 2 from x0 = 1e-4 e1 (cf. Fig. 7.{fig})",
                         labels=units)
        fig += 1
        files += f
        md.append(f"![{name} response]({f[0].name})")
        u = x @ np.asarray(d.F).T
        merit[name] = {"peak_x2": float(np.abs(x[:, 1]).max()), "peak_u": float(np.abs(u).max()),
                       "x1_at_end": float(x[-1, 0])}
    f = _plot_compare(out / f"response_{label}_state1", t, curves,
                      f"All laws, {label}: state 1 from x0 = 1e-4 e1 (cf. Fig. 7.{fig})", ylabel=units[0])
    files += f
    md += [f"![state 1, all laws]({f[0].name})", ""]
    return "\n".join(md), merit, files


def _prototype_section(steps: _Steps, out: Path) -> tuple[str, dict, list[Path], Any]:
    from mancal.design.lqr import lqr
    from mancal.design.lqrd import lqrd
    from mancal.design.pd2p import pd2p
    from mancal.model.systems import load_system

    steps("prototype model")
    try:
        system = load_system("prototype")
        from mancal.model.evaluate import magnetics

        mag = magnetics(system.parameters)
    except Exception as exc:  # the generated model may be missing in a partial install
        md = f"## 5. Prototype (SPEC 7.1)\n\nThe prototype model could not be built: {exc}\n"
        return md, {"error": str(exc)}, [], None
    ol = np.linalg.eigvals(system.A)
    merit: dict[str, Any] = {"magnetics": {k: float(getattr(mag, k)) for k in ("alpha", "beta", "k_p", "k_i", "w_r")
                                           if hasattr(mag, k)},
                             "open_loop_eigenvalues": [[z.real, z.imag] for z in ol]}
    steps("prototype designs: LQR, LQRd, PD2p")
    x0 = 1e-4 * np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
    d_lqr = lqr(system, x0=x0)
    d_lqrd = lqrd(system, x0)
    d_pd = pd2p(system, x0=x0)
    designs = {"LQR": d_lqr, "LQRd": d_lqrd, "PD2p": d_pd}
    merit["designs"] = {k: v.to_dict() for k, v in designs.items()}
    e1 = np.zeros(system.n)
    e1[0] = 1e-4
    d_e1 = lqrd(system, e1)
    merit["lqrd_x0_e1"] = {"converged": d_e1.converged, "stabilizing": d_e1.stabilizing, "message": d_e1.message}
    with np.printoptions(precision=4, linewidth=150):
        mag_lines = "\n".join(f"    {k} = {v:.6g}" for k, v in merit["magnetics"].items())
        md = ["## 5. Prototype (SPEC 7.1): model, gains and costs", "",
              "Magnetic coefficients from the generated model:", "", mag_lines, "",
              f"Open-loop eigenvalues: {_fmt_eigs(ol)}", "",
              "LQRd uses `x0 = 1e-4 [1,1,1,1,0,0,0,0]'` (SPEC 8.1 item 1).", "",
              "| law | converged | stabilizing | iterations | tr(P)/8 | x0'Px0 | slowest eigenvalue (real part) |",
              "|---|---|---|---|---|---|---|"]
        for k, v in designs.items():
            md.append(f"| {k} | {v.converged} | {v.stabilizing} | {v.iterations} | {_fmt(v.cost_trace, 6)} | "
                      f"{_fmt(v.cost_x0, 6)} | {np.max(np.asarray(v.eigenvalues).real):.4g} |")
        md += ["", f"PD2p: p = {_fmt(d_pd.p, 6)}, d = {_fmt(d_pd.d, 6)} ({d_pd.message}).", "",
               f"LQRd from `x0 = 1e-4 e1` (what Ex. 5.4 states): {d_e1.message}.", "",
               "LQRd gain:", "", "```", str(np.asarray(d_lqrd.F)), "```", "",
               "LQR gain:", "", "```", str(np.asarray(d_lqr.F)), "```", ""]
    return "\n".join(md), merit, [], (system, designs)


def build_report(out_dir: str | Path, progress: Progress | None = None,
                 extra_sections: Sequence[Section] = ()) -> ReportResult:
    """Recompute the thesis's results and write the report.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing; ``report.md``, ``merit.json`` and the figures go there.
    progress : callable(str), optional
        Receives one line per step (``"[3/12] PD2p region (academic)..."``); default: print to
        stderr.
    extra_sections : sequence of callables
        ``section(out_dir, progress) -> (markdown, merit)``, appended in order.

    Returns
    -------
    ReportResult
    """
    from mancal.model.systems import load_system

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if progress is None:
        def progress(msg: str) -> None:
            print(msg, file=sys.stderr, flush=True)
    t_start = time.perf_counter()
    steps = _Steps(10 + len(extra_sections), progress)
    figures: list[Path] = []
    merit: dict[str, Any] = {}

    acad = load_system("academic")
    md_acad, merit_acad, designs_acad = _academic_designs(acad, steps)
    md_reg_a, merit_reg_a, f = _region_section(acad, (-4.0, -4.5), steps, out, "academic", "6.1",
                                               marks={"PD2p optimum": (designs_acad["PD2p"].p, designs_acad["PD2p"].d)})
    figures += f
    merit_acad["region"] = merit_reg_a
    md_resp_a, merit_resp_a, f = _response_section(acad, designs_acad, steps, out, "academic", 30.0, 1)
    figures += f
    merit_acad["responses"] = merit_resp_a
    merit["academic"] = merit_acad

    md_proto, merit_proto, f, proto = _prototype_section(steps, out)
    md_reg_p = md_resp_p = ""
    if proto is not None:
        system, designs = proto
        pd = designs["PD2p"]
        center = (pd.p, pd.d) if pd.ok else None
        if center is not None:
            md_reg_p, merit_proto["region"], f = _region_section(system, center, steps, out, "prototype", "6.2")
            figures += f
        else:
            steps("PD2p stabilizing region (prototype)")
            md_reg_p = f"No stabilizing PD2p point to start the rays from: {pd.message}\n"
        md_resp_p, merit_proto["responses"], f = _response_section(system, designs, steps, out, "prototype", 5.0, 5)
        figures += f
    else:
        steps("PD2p stabilizing region (prototype) — skipped")
        steps("closed-loop responses (prototype) — skipped")
        steps("prototype designs — skipped")
    merit["prototype"] = merit_proto

    extra_md: list[str] = []
    for sec in extra_sections:
        name = getattr(sec, "name", None) or getattr(sec, "__name__", "section")
        steps(f"extra section {name}")
        smd, smerit = sec(out, progress)
        extra_md.append(smd)
        merit[str(name)] = smerit

    steps("writing report")
    summary = _summary(merit_acad)
    doc = ["# mancal reproduce: the thesis's results recomputed", "",
           "Every number below is computed by `solver/` from the parameter files; the thesis's values "
           "(SPEC 7.2) are shown beside ours with the relative difference and whether ours rounds to the "
           "printed digits.", "", summary, "", md_acad,
           "## 4. Stabilizing regions and responses (thesis Figs. 6.1, 7.1-7.4)", "", md_reg_a, md_resp_a,
           md_proto, "### Prototype stabilizing region and responses (thesis Figs. 6.2, 7.5-7.8)", "",
           md_reg_p, md_resp_p, *extra_md]
    seconds = time.perf_counter() - t_start
    merit["seconds"] = seconds
    doc.append(f"\n_Generated in {seconds:.1f} s._\n")
    md_path = out / "report.md"
    md_path.write_text("\n".join(doc))
    merit_path = out / "merit.json"
    merit_path.write_text(json.dumps(_jsonable(merit), indent=1))
    return ReportResult(markdown=md_path, merit=merit_path, figures=tuple(figures), seconds=seconds)


def _summary(merit_acad: dict) -> str:
    checks: list[tuple[str, bool]] = []

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, dict):
            if "within_printed" in node:
                checks.append((prefix, bool(node["within_printed"])))
                return
            for k, v in node.items():
                walk(f"{prefix}.{k}" if prefix else k, v)

    walk("", merit_acad)
    good = sum(ok for _, ok in checks)
    bad = [name for name, ok in checks if not ok]
    line = f"**Academic system: {good} of {len(checks)} published quantities agree to the printed digits.**"
    if bad:
        line += " Not agreeing: " + ", ".join(f"`{b}`" for b in bad) + "."
    return line


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj
