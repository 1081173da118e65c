"""``mancal reproduce``: the thesis's numbers and figures, recomputed, beside the published ones.

:func:`build_report` writes ``report.md`` (Markdown with PNG figures), ``merit.json`` (every
figure of merit, thesis value, ours, relative difference) and the figures (PNG and SVG) into
one directory. Everything is computed by the design code from the parameter files; the
published numbers we compare against are read from ``data/published.toml``
(:mod:`mancal.report.published`), compared by :mod:`mancal.report.compare`, and every sentence
stating a result is built from the computed values by :mod:`mancal.report.conclusions`.

Layout of the report: a header (mancal version, source commit, date, parameter files), a
summary line, then the numbered sections (academic LQR, LQRd, PD2p, academic region and
responses, prototype model and designs, prototype region and responses, then the extra
sections). A section that fails is reported as failed in its place, the others are still
written, and :attr:`ReportResult.failed_sections` names it (``mancal reproduce`` then exits
with status 1).

Extra sections (e.g. the beyond-the-thesis analysis) are callables
``section(out_dir: Path, progress: Callable[[str], None]) -> (markdown: str, merit: dict)``
passed as ``extra_sections``; their Markdown (level-2 heading first, unnumbered) is appended
and their merit stored under their ``__name__`` (or a ``name`` attribute). They depend on
nothing but the parameter files, so with ``jobs > 1`` they run in worker processes while the
thesis's sections run here (the same numbers; the wall time is that of the longest part when
there are cores for them).
"""
from __future__ import annotations

import json
import multiprocessing
import sys
import time
import traceback
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from mancal.analysis.region import margin_limited, stabilizing_region
from mancal.guards import prepare_output_dir
from mancal.jsonable import to_jsonable
from mancal.laws.lqr import lqr
from mancal.laws.lqrd import lqrd
from mancal.laws.pd2p import pd2p, pd2p_gain
from mancal.laws.results import design_from_gain
from mancal.model.evaluate import magnetics
from mancal.model.params import shipped_path
from mancal.model.systems import load_system
from mancal.plot.region import plot_region
from mancal.plot.states import plot_compare, plot_states, state_axis_labels
from mancal.report.compare import compare_eigenvalues, compare_matrix, compare_scalar, printed_value, printed_complex
from mancal.report.conclusions import (lqrd_e1_sentence, lqrd_eigenvalue_sentence, lqrd_x0_sentence,
                                       margin_rays_sentence, matlab_stream_sentence,
                                       printed_start_sentence, rounding_sentence, second_start_sentence)
from mancal.report.markdown import (TABLE_HEAD, comparison_row, fmt, fmt_eigs, fmt_matrix, number_headings,
                                    report_header, yes_no)
from mancal.report.published import MATLAB_RAND_STATE0, published
from mancal.simulation.linear import linear_response

__all__ = ["build_report", "ReportResult", "prepare_report_dir", "REGION_ANGLES"]

Progress = Callable[[str], None]
Section = Callable[[Path, Progress], "tuple[str, dict]"]

#: Ray angles (degrees) of the report's stabilizing regions: the full circle. The thesis's rays
#: cover [-45, 180] only; the sector it leaves out is stabilizing for both systems.
REGION_ANGLES = (-180.0, 180.0)
#: Initial states (SPEC 8.1 item 1): the thesis's LQRd gains come from these, not from e1.
ACADEMIC_LQRD_X0 = 1e-4 * np.array([1.0, 1.0, 0.0, 0.0])
PROTOTYPE_LQRD_X0 = 1e-4 * np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
# Perturbations of the second random start within the rounding of its printed entries.
_PERTURBATIONS = 60
_HALF_WIDTH = 5e-5


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    markdown, merit : Path
        ``report.md`` and ``merit.json``.
    figures : tuple of Path
    seconds : float
    failed_sections : tuple of str
        Titles of the sections that raised (reported as failed in ``report.md``).
    """

    markdown: Path
    merit: Path
    figures: tuple[Path, ...]
    seconds: float
    failed_sections: tuple[str, ...] = ()


class _Steps:
    def __init__(self, total: int, progress: Progress):
        self.k, self.total, self.progress = 0, total, progress

    def __call__(self, label: str) -> None:
        self.k += 1
        self.progress(f"[{self.k}/{self.total}] {label}...")

    def last(self, label: str) -> None:
        """The final step, numbered as such even when a failed section skipped some."""
        self.k = self.total - 1
        self(label)


@dataclass
class _Report:
    """What the sections have produced so far."""

    out: Path
    steps: _Steps
    markdown: list[str] = field(default_factory=list)
    merit: dict[str, Any] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)

    def run(self, title: str, fn: Callable[[], Any]) -> Any:
        """Run one section; a failure is written in its place and recorded, and returns None."""
        try:
            return fn()
        except Exception as exc:  # a failed section must not lose the others
            self.steps.progress(f"  {title} FAILED: {type(exc).__name__}: {exc}")
            self.failed.append(title)
            self.merit.setdefault("failed_sections", {})[title] = {
                "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            self.markdown.append(f"## {title}\n\n**This section failed**: `{type(exc).__name__}: {exc}`\n")
            return None


# ----------------------------------------------------------------------------- academic designs
def _academic_lqr(system, pub: dict, steps: _Steps) -> tuple[str, dict, Any]:
    """Ex. 5.1: the centralized LQR gain against the published P, F_c, costs and eigenvalues."""
    steps("LQR and open loop (academic)")
    A = system.A
    e1 = np.array([1e-4, 0, 0, 0])
    d = lqr(system, x0=e1)
    p = pub["lqr"]
    ol = compare_eigenvalues(np.linalg.eigvals(A), pub["open_loop_eigenvalues"])
    lq = {
        "P": compare_matrix(d.P, p["P"]),
        "F_c": compare_matrix(d.F, p["F_c"]),
        "cost_x0_e1": compare_scalar(d.cost_x0, p["cost_x0_e1"]),
        "cost_trace": compare_scalar(d.cost_trace, p["cost_trace"]),
        "eigenvalues": compare_eigenvalues(d.eigenvalues, p["eigenvalues"]),
    }
    md = ["## Academic system (SPEC 7.2): centralized LQR (Ex. 5.1)", "", TABLE_HEAD,
          comparison_row("open-loop eigenvalues", ol, ", ".join(pub["open_loop_eigenvalues"]),
                         fmt_eigs(np.linalg.eigvals(A))),
          comparison_row("P* (max over entries)", lq["P"], fmt_matrix(lq["P"]["thesis"]), fmt_matrix(d.P)),
          comparison_row("F_c = -R^-1 B'P (max over entries)", lq["F_c"], fmt_matrix(lq["F_c"]["thesis"]),
                         fmt_matrix(d.F)),
          comparison_row("x0'P x0, x0 = 1e-4 e1", lq["cost_x0_e1"]),
          comparison_row("tr(P)/4", lq["cost_trace"]),
          comparison_row("closed-loop eigenvalues", lq["eigenvalues"], fmt_eigs(_printed_eigs(p["eigenvalues"])),
                         fmt_eigs(d.eigenvalues)), ""]
    return "\n".join(md), {"open_loop_eigenvalues": ol, "lqr": lq}, d


def _printed_eigs(texts: Sequence[str]) -> np.ndarray:
    return np.array([printed_complex(t) for t in texts])


def _academic_lqrd(system, pub: dict, steps: _Steps) -> tuple[str, dict, Any]:
    """Ex. 5.3: the LQRd fixed point from the x0 its gains come from, and from the x0 it states."""
    steps("LQRd fixed point (academic)")
    A, B = system.A, system.B
    p = pub["lqrd"]
    tol = printed_value(p["tol"])
    d = lqrd(system, ACADEMIC_LQRD_X0, tol=tol)
    ld: dict[str, Any] = {
        "F_D": compare_matrix(d.F, p["F_D"]),
        "cost_trace": compare_scalar(d.cost_trace, p["cost_trace"]),
        "eigenvalues": compare_eigenvalues(d.eigenvalues, p["eigenvalues"]),
        "iterations": {"thesis": int(p["iterations"]), "ours": d.iterations, "tol": tol,
                       "rule": "spectral norm of F_new - F below tol"},
        "converged": d.converged, "stabilizing": d.stabilizing,
    }
    # The eigenvalues of the *printed* (rounded) F_D, beside those of the unrounded iterate.
    F_printed = np.array([[printed_value(x) for x in row] for row in p["F_D"]])
    ev_printed = np.linalg.eigvals(A + B @ F_printed)
    ld["eigenvalues_of_printed_F_D"] = compare_eigenvalues(ev_printed, p["eigenvalues"])
    ev_diff = float(np.max(np.abs(np.array([complex(*z) for z in ld["eigenvalues"]["ours"]])
                                  - np.array([complex(*z) for z in ld["eigenvalues_of_printed_F_D"]["ours"]]))))
    ld["eigenvalue_difference_rounding"] = ev_diff
    d_e1 = lqrd(system, np.array([1e-4, 0, 0, 0]), tol=tol)
    e1_matches = bool(d_e1.ok and compare_matrix(d_e1.F, p["F_D"])["within_printed"])
    ld["x0_e1"] = {"converged": d_e1.converged, "stabilizing": d_e1.stabilizing, "iterations": d_e1.iterations,
                   "message": d_e1.message, "matches_printed_F_D": e1_matches}
    d_def = lqrd(system, ACADEMIC_LQRD_X0)  # default tolerance: the same gain, more digits
    iters_ok = abs(d.iterations - int(p["iterations"])) <= 3
    md = ["## Academic system: decentralized LQRd (Ex. 5.3)", "",
          lqrd_x0_sentence(ld["F_D"]["within_printed"]) + " Iteration from `F_c`, stopping when the "
          f"spectral norm of the gain change is below {p['tol']}.", "", TABLE_HEAD,
          comparison_row("F_D (max over nonzero entries)", ld["F_D"], fmt_matrix(ld["F_D"]["thesis"]), fmt_matrix(d.F)),
          comparison_row("tr(P)/4", ld["cost_trace"]),
          comparison_row("closed-loop eigenvalues", ld["eigenvalues"], fmt_eigs(_printed_eigs(p["eigenvalues"])),
                         fmt_eigs(d.eigenvalues)),
          comparison_row("eigenvalues of the printed (rounded) F_D", ld["eigenvalues_of_printed_F_D"],
                         fmt_eigs(_printed_eigs(p["eigenvalues"])), fmt_eigs(ev_printed)),
          f"| iterations (within 3) | {p['iterations']} | {d.iterations} | — | {yes_no(iters_ok)} |", "",
          lqrd_eigenvalue_sentence(ld["eigenvalues"]["within_printed"],
                                   ld["eigenvalues_of_printed_F_D"]["within_printed"], ev_diff), "",
          f"With the default tolerance the same iteration gives `x0'Px0 = {d_def.cost_x0:.6g}` after "
          f"{d_def.iterations} updates (F_D changes by {np.abs(d_def.F - d.F).max():.1e}).", "",
          "**From `x0 = 1e-4 e1`** (what Ex. 5.3 states): " + lqrd_e1_sentence(d_e1.message, d_e1.ok, e1_matches),
          ""]
    return "\n".join(md), {"lqrd": ld}, d


def _outcome(d, optimum: tuple[float, float] | None) -> str:
    """A fixed-point run's outcome (:data:`mancal.report.conclusions.OUTCOMES`)."""
    if not d.converged:
        return "no convergence"
    if not d.stabilizing:
        return "non-stabilizing fixed point"
    if optimum is not None and abs(d.p - optimum[0]) + abs(d.d - optimum[1]) <= 1e-6 * (1 + abs(optimum[0])):
        return "stabilizing optimum"
    return "stabilizing fixed point"


def _academic_pd2p(system, pub: dict, starts_lq: dict, steps: _Steps) -> tuple[str, dict, Any]:
    """Ex. 6.1 and 6.3: the PD2p fixed point from the thesis's starts, and how fragile one is."""
    steps("PD2p stabilization and Case II fixed points (academic)")
    p = pub["pd2p"]
    p61, d61 = printed_value(p["ex61"]["p"]), printed_value(p["ex61"]["d"])
    F45 = pd2p_gain(p61, d61, 4)
    d45 = design_from_gain(system, F45, law="pd2p", p=p61, d=d61, message="Ex. 6.1 gain")
    ex61 = compare_eigenvalues(d45.eigenvalues, p["ex61"]["eigenvalues"])
    r = np.array(MATLAB_RAND_STATE0)
    F1_full, F2_full = r[:8].reshape(4, 2).T, r[8:].reshape(4, 2).T
    F1 = np.array([[printed_value(x) for x in row] for row in p["starts"]["random_1"]])
    F2 = np.array([[printed_value(x) for x in row] for row in p["starts"]["random_2"]])
    stream_matches = bool(np.array_equal(np.round(F1_full, 4), F1) and np.array_equal(np.round(F2_full, 4), F2))
    starts = dict(starts_lq)
    starts.update({"[-4I, -4.5I]": F45, "random 1 (printed)": F1, "random 2 (printed)": F2,
                   "random 1 (full MATLAB rand)": F1_full, "random 2 (full MATLAB rand)": F2_full})
    key = {"F_c": "F_c", "F_D": "F_D", "[-4I, -4.5I]": "[-4I, -4.5I]", "random 1 (printed)": "random_1",
           "random 2 (printed)": "random_2", "random 1 (full MATLAB rand)": "random_1",
           "random 2 (full MATLAB rand)": "random_2"}
    tol = printed_value(p["case2"]["tol"])
    runs = {k: pd2p(system, init=F, tol=tol) for k, F in starts.items()}
    # The optimum: the run from F_c (the thesis's), or any stabilizing run if F_c is missing.
    ref = runs.get("F_c") or next((v for v in runs.values() if v.ok), None)
    if ref is None or not ref.ok:
        raise RuntimeError("no start reached a stabilizing PD2p fixed point")
    optimum = (ref.p, ref.d)
    outcomes = {k: _outcome(v, optimum) for k, v in runs.items()}
    pdc: dict[str, Any] = {
        "p": compare_scalar(ref.p, p["case2"]["p"]), "d": compare_scalar(ref.d, p["case2"]["d"]),
        "cost_trace": compare_scalar(ref.cost_trace, p["case2"]["cost_trace"]),
        "eigenvalues": compare_eigenvalues(ref.eigenvalues, p["case2"]["eigenvalues"]),
        "runs": {k: {"thesis_iterations": int(p["iterations"][key[k]]), "thesis_outcome": p["outcomes"][key[k]],
                     "iterations": v.iterations, "p": v.p, "d": v.d, "outcome": outcomes[k],
                     "converged": v.converged, "stabilizing": v.stabilizing,
                     "cost_trace": v.cost_trace if v.stabilizing else None,
                     "eigenvalues": [[z.real, z.imag] for z in v.eigenvalues], "message": v.message}
                 for k, v in runs.items()},
        "printed_starts_are_matlab_stream": stream_matches,
    }
    bad = runs["random 1 (printed)"]
    ns = p["nonstabilizing"]
    pdc["nonstabilizing_fixed_point"] = {
        "p": compare_scalar(bad.p, ns["p"]), "d": compare_scalar(bad.d, ns["d"]),
        "eigenvalues": compare_eigenvalues(bad.eigenvalues, ns["eigenvalues"]),
    }
    # How fragile is the second start? Perturb the printed entries within their rounding.
    rng = np.random.default_rng(20050101)
    counts = {"stabilizing optimum": 0, "stabilizing fixed point": 0, "non-stabilizing fixed point": 0,
              "no convergence": 0}
    for _ in range(_PERTURBATIONS):
        dd = pd2p(system, init=F2 + rng.uniform(-_HALF_WIDTH, _HALF_WIDTH, F2.shape), tol=tol, max_iter=300)
        counts[_outcome(dd, optimum)] += 1
    pdc["random2_rounding_sensitivity"] = {"perturbations": _PERTURBATIONS, "half_width": _HALF_WIDTH,
                                           "outcomes": counts}
    merit = {"pd2p": {"ex61_eigenvalues": ex61, "case2": pdc}}
    nsc = pdc["nonstabilizing_fixed_point"]
    md = ["## Academic system: PD2p (Ex. 6.1, 6.3)", "", TABLE_HEAD,
          comparison_row("Ex. 6.1: eigenvalues of [-4I, -4.5I]", ex61,
                         fmt_eigs(_printed_eigs(p["ex61"]["eigenvalues"])), fmt_eigs(d45.eigenvalues)),
          comparison_row("Ex. 6.3: p", pdc["p"]), comparison_row("Ex. 6.3: d", pdc["d"]),
          comparison_row("Ex. 6.3: tr(P)/4", pdc["cost_trace"]),
          comparison_row("Ex. 6.3: eigenvalues", pdc["eigenvalues"], fmt_eigs(_printed_eigs(p["case2"]["eigenvalues"])),
                         fmt_eigs(ref.eigenvalues)),
          comparison_row("non-stabilizing fixed point: p", nsc["p"]),
          comparison_row("non-stabilizing fixed point: d", nsc["d"]),
          comparison_row("non-stabilizing fixed point: eigenvalues", nsc["eigenvalues"],
                         fmt_eigs(_printed_eigs(ns["eigenvalues"])), fmt_eigs(bad.eigenvalues)),
          "", f"Fixed-point runs at tolerance {p['case2']['tol']} on `||(p,d)_k - (p,d)_{{k-1}}||^2` (iteration k "
          "computes (p,d)_k; the rule is tested from k = 2):", "",
          "| start | thesis iterations | ours | p | d | thesis reports | ours | same outcome |",
          "|---|---|---|---|---|---|---|---|"]
    for k, v in runs.items():
        th = p["outcomes"][key[k]]
        ours = outcomes[k] if v.stabilizing or not v.converged else "**non-stabilizing** fixed point"
        md.append(f"| {k} | {p['iterations'][key[k]]} | {v.iterations} | {v.p:.4f} | {v.d:.4f} | {th} | {ours} | "
                  f"{yes_no(outcomes[k] == th)} |")
    r2p, r2f = runs["random 2 (printed)"], runs["random 2 (full MATLAB rand)"]
    th2 = p["outcomes"]["random_2"]
    md += ["", "**The second random start (SPEC 8.1 item 7).** "
           + printed_start_sentence(th2, int(p["iterations"]["random_2"]), outcomes["random 2 (printed)"],
                                    r2p.iterations)
           + " " + matlab_stream_sentence(stream_matches) + " "
           + second_start_sentence(th2, outcomes["random 2 (full MATLAB rand)"], r2f.iterations) + ". "
           + rounding_sentence(counts, _HALF_WIDTH), ""]
    return "\n".join(md), merit, ref


# ----------------------------------------------------------------------------- regions and responses
def _region(system, center, steps: _Steps, out: Path, label: str, fig_no: str,
            marks: dict | None = None) -> tuple[str, dict, list[Path]]:
    """The stabilizing region over the full circle of rays, its figure and its description."""
    steps(f"PD2p stabilizing region ({label})")
    t0 = time.perf_counter()
    reg = stabilizing_region(system, center, angles=REGION_ANGLES)
    secs = time.perf_counter() - t0
    by_margin = margin_limited(reg, system)
    files = plot_region(reg, out / f"region_{label}", marks=marks,
                        title=f"Stabilizing region of F = [pI, dI], {label} (thesis Fig. {fig_no})")
    plant = reg.bounded & ~by_margin
    finite = reg.points[plant] if plant.any() else np.full((1, 2), np.nan)
    up, ud = reg.units
    merit = {"center": reg.center.tolist(), "rays": int(reg.angles_deg.size),
             "angles_deg": [float(reg.angles_deg[0]), float(reg.angles_deg[-1])],
             "unbounded_rays": reg.n_unbounded, "margin_limited_rays": int(by_margin.sum()),
             "max_radius": reg.max_radius, "units": list(reg.units),
             "p_range": [float(np.min(finite[:, 0])), float(np.max(finite[:, 0]))],
             "d_range": [float(np.min(finite[:, 1])), float(np.max(finite[:, 1]))], "seconds": secs,
             "eigenvalue_tests": reg.evaluations}
    unit = (lambda u: f" {u}" if u else "")
    md = (f"![stabilizing region, {label}]({files[0].name})\n\n"
          f"{reg.angles_deg.size} rays from ({reg.center[0]:.4g}, {reg.center[1]:.4g}) over "
          f"[{reg.angles_deg[0]:g}°, {reg.angles_deg[-1]:g}°] (the thesis's rays cover [-45°, 180°]); "
          f"{reg.n_unbounded} ray(s) stable out to distance {reg.max_radius:.0e}."
          + margin_rays_sentence(int(by_margin.sum()), reg.angles_deg[by_margin].tolist(),
                                 reg.radii[by_margin].tolist())
          + f" The boundary points of the other {int(plant.sum())} rays span p in [{merit['p_range'][0]:.4g}, "
          f"{merit['p_range'][1]:.4g}]{unit(up)}, d in [{merit['d_range'][0]:.4g}, {merit['d_range'][1]:.4g}]"
          f"{unit(ud)} ({secs:.2f} s).\n")
    return md, merit, files


def _settle_time(designs: Iterable, cap: float) -> float:
    """A window showing the slowest closed-loop mode decay to ~e^-6."""
    slow = min(-np.max(np.asarray(d.eigenvalues).real) for d in designs)
    return float(min(6.0 / slow, cap)) if slow > 0 else cap


def _responses(system, designs: dict, steps: _Steps, out: Path, label: str, cap: float,
               first_fig: int) -> tuple[str, dict, list[Path]]:
    """Thesis Figs. 7.x: responses of the averaged model from 1e-4 e1, per law and compared."""
    steps(f"closed-loop responses ({label})")
    if not designs:
        return "No design to simulate (the design sections failed).\n", {}, []
    x0 = np.zeros(system.n)
    x0[0] = 1e-4
    T = _settle_time(designs.values(), cap)
    physical = system.is_physical
    names = ("x_c", "x_d") if physical else None
    window = f"{1e3 * T:.3g} ms window" if physical else f"window 0 <= t <= {T:.3g}"
    files: list[Path] = []
    md = [f"Responses of the averaged LTI model from `x0 = 1e-4 e1` (exact matrix exponential, {window}).", ""]
    curves, merit = {}, {}
    fig = first_fig
    t = np.zeros(1)
    for name, d in designs.items():
        t, x = linear_response(system.A, system.B, d.F, x0, T)
        curves[name] = x[:, 0]
        f = plot_states(out / f"response_{label}_{name.lower()}", t, x,
                        f"{name}, {label}: states 1 and 2 from x0 = 1e-4 e1 (cf. Fig. 7.{fig})",
                        physical=physical, names=names)
        fig += 1
        files += f
        md.append(f"![{name} response]({f[0].name})")
        u = x @ np.asarray(d.F).T
        merit[name] = {"peak_x2": float(np.abs(x[:, 1]).max()), "peak_u": float(np.abs(u).max()),
                       "x1_at_end": float(x[-1, 0])}
    f = plot_compare(out / f"response_{label}_state1", t, curves,
                     f"All laws, {label}: state 1 from x0 = 1e-4 e1 (cf. Fig. 7.{fig})",
                     ylabel=state_axis_labels(names, physical, 1)[0], physical=physical)
    files += f
    md += [f"![state 1, all laws]({f[0].name})", ""]
    return "\n".join(md), merit, files


# ----------------------------------------------------------------------------- prototype
def _prototype(system, steps: _Steps) -> tuple[str, dict, dict]:
    """The prototype's magnetic coefficients, designs and costs (thesis Ex. 5.2, 5.4, 6.4)."""
    steps("prototype model")
    mag = magnetics(system.parameters)
    ol = np.linalg.eigvals(system.A)
    merit: dict[str, Any] = {"magnetics": {k: float(getattr(mag, k)) for k in ("alpha", "beta", "k_p", "k_i", "w_r")
                                           if hasattr(mag, k)},
                             "open_loop_eigenvalues": [[z.real, z.imag] for z in ol]}
    steps("prototype designs: LQR, LQRd, PD2p")
    x0 = PROTOTYPE_LQRD_X0
    d_lqr = lqr(system, x0=x0)
    d_lqrd = lqrd(system, x0)
    d_pd = pd2p(system, x0=x0)
    designs = {"LQR": d_lqr, "LQRd": d_lqrd, "PD2p": d_pd}
    merit["designs"] = {k: v.to_dict() for k, v in designs.items()}
    e1 = np.zeros(system.n)
    e1[0] = 1e-4
    d_e1 = lqrd(system, e1)
    merit["lqrd_x0_e1"] = {"converged": d_e1.converged, "stabilizing": d_e1.stabilizing, "message": d_e1.message}
    units = {"alpha": "", "beta": " rad", "k_p": " N/m", "k_i": " N/A", "w_r": " rad/s"}
    with np.printoptions(precision=4, linewidth=150):
        mag_lines = "\n".join(f"    {k} = {v:.6g}{units.get(k, '')}" for k, v in merit["magnetics"].items())
        md = ["## Prototype (SPEC 7.1): model, gains and costs", "",
              "Magnetic coefficients from the generated model:", "", mag_lines, "",
              f"Open-loop eigenvalues (1/s): {fmt_eigs(ol)}", "",
              "LQRd uses `x0 = 1e-4 [1,1,1,1,0,0,0,0]'` (m; SPEC 8.1 item 1).", "",
              "| law | converged | stabilizing | iterations | tr(P)/8 | x0'Px0 | slowest eigenvalue, real part (1/s) |",
              "|---|---|---|---|---|---|---|"]
        for k, v in designs.items():
            md.append(f"| {k} | {v.converged} | {v.stabilizing} | {v.iterations} | {fmt(v.cost_trace, 6)} | "
                      f"{fmt(v.cost_x0, 6)} | {np.max(np.asarray(v.eigenvalues).real):.4g} |")
        md += ["", f"PD2p: p = {fmt(d_pd.p, 6)} A/m, d = {fmt(d_pd.d, 6)} A s/m ({d_pd.message}).", "",
               f"LQRd from `x0 = 1e-4 e1` (what Ex. 5.4 states): {d_e1.message}.", "",
               "LQRd gain (A/m, A s/m):", "", "```", str(np.asarray(d_lqrd.F)), "```", "",
               "LQR gain (A/m, A s/m):", "", "```", str(np.asarray(d_lqr.F)), "```", ""]
    return "\n".join(md), merit, designs


# ----------------------------------------------------------------------------- the report
def prepare_report_dir(out_dir: str | Path, flag: str = "out_dir") -> Path:
    """Create (or accept) the report directory and check it can be written, before any work.

    :func:`mancal.guards.prepare_output_dir` with the name the caller uses for it.

    Raises
    ------
    OutputPathError
        ``out_dir`` is a file, lies under a file, or cannot be created or written.

    Examples
    --------
    >>> prepare_report_dir("rep").is_dir()
    True
    """
    return prepare_output_dir(out_dir, flag=flag)


def _stderr(msg: str) -> None:
    """The default progress: one line on stderr."""
    print(msg, file=sys.stderr, flush=True)


def _start_sections(sections: Sequence[Section], out: Path, progress: Progress,
                    jobs: int) -> tuple[ProcessPoolExecutor | None, list[Future | None]]:
    """Submit the extra sections to ``jobs`` worker processes (``None`` futures: run here).

    Only with a progress callable that can be sent to a worker (a module-level function or a
    :class:`mancal.cli.progress.StageProgress`) and a fork start method (the workers inherit
    the imported modules instead of importing them again).
    """
    import pickle

    if jobs <= 1 or not sections or "fork" not in multiprocessing.get_all_start_methods():
        return None, [None] * len(sections)
    try:
        pickle.dumps((progress, list(sections)))
    except Exception:  # a closure as progress or section: run them here
        return None, [None] * len(sections)
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(sections)), mp_context=multiprocessing.get_context("fork"))
    return pool, [pool.submit(sec, out, progress) for sec in sections]


def build_report(out_dir: str | Path, progress: Progress | None = None,
                 extra_sections: Sequence[Section] = (), jobs: int = 1) -> ReportResult:
    """Recompute the thesis's results and write the report.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing (checked to be writable before any work); ``report.md``,
        ``merit.json`` and the figures go there.
    progress : callable(str), optional
        Receives one line per step (``"[3/12] PD2p region (academic)..."``); default: print to
        stderr.
    extra_sections : sequence of callables
        ``section(out_dir, progress) -> (markdown, merit)``, appended in order.
    jobs : int
        Worker processes for the extra sections (``1``: everything in this process, one after
        the other).

    Returns
    -------
    ReportResult
        ``failed_sections`` names the sections that raised; the others are written.

    Raises
    ------
    OutputPathError
        ``out_dir`` cannot be created or written (raised before computing).

    Examples
    --------
    A full run takes several seconds (``mancal reproduce`` is the usual way to call it); a bad
    location is refused at once, before any computation:

    >>> from pathlib import Path
    >>> _ = Path("taken").write_text("a file")
    >>> build_report("taken")
    Traceback (most recent call last):
    ...
    mancal.errors.OutputPathError: ...
    """
    out = prepare_report_dir(out_dir)
    if progress is None:
        progress = _stderr
    t_start = time.perf_counter()
    pool, futures = _start_sections(extra_sections, out, progress, int(jobs))
    rep = _Report(out=out, steps=_Steps(10 + len(extra_sections), progress))
    steps = rep.steps
    pub = published()["academic"]
    files = {"academic": shipped_path("academic"), "prototype": shipped_path("prototype")}
    header_md, header = report_header("mancal reproduce: the thesis's results recomputed", files)
    rep.merit["header"] = header

    merit_acad = _academic_sections(rep, pub, out)
    rep.merit["academic"] = merit_acad
    rep.merit["prototype"] = _prototype_sections(rep, out)
    _extra_sections(rep, extra_sections, futures, out, progress)
    if pool is not None:
        pool.shutdown()

    steps.last("writing report")
    seconds = time.perf_counter() - t_start
    rep.merit["seconds"] = seconds
    failed = (["**Failed sections: " + ", ".join(f"`{t}`" for t in rep.failed) + ".**", ""]
              if rep.failed else [])
    body = number_headings("\n".join([header_md, "", "Every number below is computed by mancal from the parameter "
                                      "files; the thesis's values (`mancal/report/data/published.toml`, SPEC 7.2) "
                                      "are shown beside ours with the relative difference and whether ours rounds "
                                      "to the printed digits.", "", _summary(merit_acad), "", *failed,
                                      *rep.markdown]))
    md_path = out / "report.md"
    md_path.write_text(body + f"\n\n_Generated in {seconds:.1f} s._\n", encoding="utf-8")
    merit_path = out / "merit.json"
    merit_path.write_text(json.dumps(to_jsonable(rep.merit), indent=1), encoding="utf-8")
    return ReportResult(markdown=md_path, merit=merit_path, figures=tuple(rep.figures), seconds=seconds,
                        failed_sections=tuple(rep.failed))


def _academic_sections(rep: _Report, pub, out: Path) -> dict[str, Any]:
    """The academic system's sections: the three designs, the region and the responses; their merit."""
    steps = rep.steps
    # Academic system: the three designs, the region and the responses.
    acad = load_system("academic")
    merit_acad: dict[str, Any] = {}
    designs_acad: dict[str, Any] = {}
    res = rep.run("Academic system (SPEC 7.2): centralized LQR (Ex. 5.1)", lambda: _academic_lqr(acad, pub, steps))
    if res:
        rep.markdown.append(res[0])
        merit_acad.update(res[1])
        designs_acad["LQR"] = res[2]
    res = rep.run("Academic system: decentralized LQRd (Ex. 5.3)", lambda: _academic_lqrd(acad, pub, steps))
    if res:
        rep.markdown.append(res[0])
        merit_acad.update(res[1])
        designs_acad["LQRd"] = res[2]
    lq_starts = {"F_c" if k == "LQR" else "F_D": v.F for k, v in designs_acad.items()}
    res = rep.run("Academic system: PD2p (Ex. 6.1, 6.3)", lambda: _academic_pd2p(acad, pub, lq_starts, steps))
    if res:
        rep.markdown.append(res[0])
        merit_acad.update(res[1])
        designs_acad["PD2p"] = res[2]
    marks = {"PD2p optimum": (designs_acad["PD2p"].p, designs_acad["PD2p"].d)} if "PD2p" in designs_acad else None

    def academic_figures() -> None:
        md_r, merit_acad["region"], f = _region(acad, (-4.0, -4.5), steps, out, "academic", "6.1", marks=marks)
        rep.figures.extend(f)
        md_s, merit_acad["responses"], f = _responses(acad, designs_acad, steps, out, "academic", 30.0, 1)
        rep.figures.extend(f)
        rep.markdown.append("\n".join(["## Academic system: stabilizing region and responses (thesis Figs. 6.1, "
                                       "7.1-7.4)", "", md_r, md_s]))
    rep.run("Academic system: stabilizing region and responses (thesis Figs. 6.1, 7.1-7.4)", academic_figures)
    return merit_acad



def _prototype_sections(rep: _Report, out: Path) -> dict[str, Any]:
    """The prototype's sections: model and designs, then its region and responses; their merit."""
    steps = rep.steps
    merit_proto: dict[str, Any] = {}

    def prototype() -> dict:
        md, m, designs = _prototype(load_system("prototype"), steps)
        rep.markdown.append(md)
        merit_proto.update(m)
        return designs
    designs_proto = rep.run("Prototype (SPEC 7.1): model, gains and costs", prototype)

    def prototype_figures() -> None:
        system = load_system("prototype")
        lines = ["## Prototype: stabilizing region and responses (thesis Figs. 6.2, 7.5-7.8)", ""]
        pd = designs_proto["PD2p"]
        if pd.ok:
            md_r, merit_proto["region"], f = _region(system, (pd.p, pd.d), steps, out, "prototype", "6.2")
            rep.figures.extend(f)
        else:
            steps("PD2p stabilizing region (prototype)")
            md_r = f"No stabilizing PD2p point to start the rays from: {pd.message}\n"
        md_s, merit_proto["responses"], f = _responses(system, designs_proto, steps, out, "prototype", 5.0, 5)
        rep.figures.extend(f)
        rep.markdown.append("\n".join(lines + [md_r, md_s]))
    if designs_proto is not None:
        rep.run("Prototype: stabilizing region and responses (thesis Figs. 6.2, 7.5-7.8)", prototype_figures)
    return merit_proto



def _extra_sections(rep: _Report, extra_sections, futures, out: Path, progress) -> None:
    """The extra sections, each computed here or collected from its worker process."""
    steps = rep.steps
    for sec, fut in zip(extra_sections, futures):
        name = str(getattr(sec, "name", None) or getattr(sec, "__name__", "section"))
        steps(f"extra section {name}" + ("" if fut is None else " (in a worker process)"))

        def extra(sec=sec, name=name, fut=fut) -> None:
            smd, smerit = sec(out, progress) if fut is None else fut.result()
            rep.markdown.append(smd)
            rep.merit[name] = smerit
        rep.run(name, extra)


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
    if not checks:
        return "**Academic system: no published quantity was compared (its sections failed).**"
    good = sum(ok for _, ok in checks)
    bad = [name for name, ok in checks if not ok]
    line = f"**Academic system: {good} of {len(checks)} published quantities agree to the printed digits.**"
    if bad:
        line += " Not agreeing: " + ", ".join(f"`{b}`" for b in bad) + "."
    return line


