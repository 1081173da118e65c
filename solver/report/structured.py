"""Report section: the thesis's open problems, solved by the structured NLPs.

The thesis leaves Case I (the initial-state cost of PD2p) unsolved, offers no second-order
conditions, finds its fixed point converging to non-stabilizing gains from some starts, and
names ``lambda_max(P)`` without exploring it. This section answers each with
:func:`mancal.nlp.structured.design_structured`, and draws the cost landscape of the academic
PD2p problem over its stabilizing region with every point the two methods reach.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
import scipy.linalg

from mancal.plot.figures import save_png_svg
from mancal.design.dispatch import design
from mancal.linalg.lyapunov import is_hurwitz
from mancal.analysis.region import stabilizing_region
from mancal.report.thesis import MATLAB_RAND_STATE0
from mancal.model.systems import load_system

__all__ = ["structured_section", "cost_landscape"]

Progress = Callable[[str], None]


def cost_landscape(system, p_grid: np.ndarray, d_grid: np.ndarray) -> np.ndarray:
    """``tr(P)/n`` of ``F = [pI, dI]`` on a grid; ``nan`` where the loop is not Hurwitz.

    Parameters
    ----------
    system : System
    p_grid : ndarray, shape (a,)
    d_grid : ndarray, shape (b,)

    Returns
    -------
    ndarray, shape (b, a)
    """
    A, B, Q, R = system.A, system.B, system.Q, system.R
    n, m = B.shape
    half = n // 2
    P_, D_ = np.meshgrid(p_grid, d_grid)
    Fs = np.zeros(P_.shape + (m, n))
    idx = np.arange(m)
    Fs[..., idx, idx] = P_[..., None]
    Fs[..., idx, half + idx] = D_[..., None]
    AF = A + B @ Fs
    stable = is_hurwitz(AF)  # with the project's margin: a zero eigenvalue is not stable
    out = np.full(P_.shape, np.nan)
    for i, j in zip(*np.nonzero(stable)):
        F = Fs[i, j]
        Pm = scipy.linalg.solve_continuous_lyapunov(AF[i, j].T, -(Q + F.T @ R @ F))
        out[i, j] = np.trace(Pm) / n
    return out


def _certificate_row(label: str, d) -> str:
    h = ", ".join(f"{v:.3g}" for v in d.hessian_eigenvalues)
    cost = d.cost_x0 if d.criterion == "x0" else (d.cost_lambda_max if d.criterion == "lambda_max" else d.cost_trace)
    pd = f"{d.theta[0]:.6g}, {d.theta[1]:.6g}" if len(d.theta) == 2 else f"{len(d.theta)} parameters"
    glob = "" if d.global_check is None else ("yes" if d.global_check.is_global else "**no**")
    return (f"| {label} | {d.criterion} | {pd} | {cost:.6g} | {d.stationarity:.1e} | [{h}] | "
            f"{'yes' if d.second_order else '**no**'} | {glob} | {d.time_s * 1e3:.1f} |")


def structured_section(out_dir: Path, progress: Progress | None = None) -> tuple[str, dict[str, Any]]:
    """Compute, plot and describe the structured-LQR results for both systems."""
    progress = progress or (lambda msg: None)
    out = Path(out_dir)
    acad = load_system("academic")
    proto = load_system("prototype")
    merit: dict[str, Any] = {}
    lines = [
        "## The thesis's open problems, solved (structured LQR by exact-derivative NLPs)",
        "",
        "Each row is `mancal design` with `--method nlp-reduced`: Newton's method in the gain "
        "parameters with the exact adjoint gradient and Hessian, a line search that rejects every "
        "non-stabilizing step, and a certificate at the end: relative stationarity "
        "`||grad J|| ||theta|| / J`, the eigenvalues of the reduced Hessian (the second-order "
        "sufficient condition the thesis leaves open) and, for two parameters, a grid search of the "
        "whole stabilizing region for other local minima.",
        "",
        "| system and problem | criterion | (p, d) | cost | stationarity | Hessian eigenvalues | SOSC | global | ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    x0_acad = np.r_[1e-4, 0.0, 0.0, 0.0]
    x0_proto = np.r_[1e-4, np.zeros(7)]
    runs = {
        "academic PD2p, Case II": (acad, "pd2p", {"criterion": "trace"}),
        "academic PD2p, Case I, x0 = 1e-4 e1": (acad, "pd2p", {"criterion": "x0", "x0": x0_acad}),
        "academic PD2p, lambda_max(P)": (acad, "pd2p", {"criterion": "lambda_max"}),
        "prototype PD2p, Case II": (proto, "pd2p", {"criterion": "trace"}),
        "prototype PD2p, Case I, x0 = 1e-4 e1": (proto, "pd2p", {"criterion": "x0", "x0": x0_proto}),
        "prototype PD2p, lambda_max(P)": (proto, "pd2p", {"criterion": "lambda_max"}),
        "prototype LQRd, tr(P)/n (x0-free)": (proto, "lqrd", {"criterion": "trace"}),
    }
    results = {}
    for label, (system, law, kw) in runs.items():
        progress(f"structured: {label}")
        d = design(system, law, method="nlp-reduced", **kw)
        results[label] = d
        lines.append(_certificate_row(label, d))
        merit[label] = {"theta": d.theta.tolist(), "cost_trace": d.cost_trace, "cost_x0": d.cost_x0,
                        "cost_lambda_max": d.cost_lambda_max, "stationarity": d.stationarity,
                        "hessian_eigenvalues": list(d.hessian_eigenvalues), "second_order": d.second_order,
                        "global": None if d.global_check is None else d.global_check.is_global,
                        "time_s": d.time_s}

    # The random starts of Ex. 6.3: fixed point against NLP.
    progress("structured: random starts of Ex. 6.3, fixed point against NLP")
    r = np.array(MATLAB_RAND_STATE0)
    starts = {"random 1 (printed)": np.round(r[:8].reshape(4, 2).T, 4),
              "random 2 (printed)": np.round(r[8:].reshape(4, 2).T, 4)}
    lines += ["", "From the thesis's random starts of Ex. 6.3 (tolerance 1e-11 for the fixed point):", "",
              "| start | fixed point reaches | stabilizing | NLP reaches | stabilizing | NLP stabilization phase |",
              "|---|---|---|---|---|---|"]
    merit["random_starts"] = {}
    marks: dict[str, tuple[float, float]] = {}
    for name, F0 in starts.items():
        fp = design(acad, "pd2p", method="fixed-point", init=F0, tol=1e-11)
        nl = design(acad, "pd2p", method="nlp-reduced", init=F0)
        stab = nl.stabilization
        lines.append(f"| {name} | ({fp.p:.4f}, {fp.d:.4f}) | {'yes' if fp.stabilizing else '**no**'} | "
                     f"({nl.theta[0]:.4f}, {nl.theta[1]:.4f}) | {'yes' if nl.stabilizing else 'no'} | "
                     f"{'needed, ' + str(stab['iterations']) + ' steps' if stab['needed'] else 'not needed'} |")
        merit["random_starts"][name] = {"fixed_point": [fp.p, fp.d], "fixed_point_stabilizing": fp.stabilizing,
                                        "nlp": nl.theta.tolist(), "nlp_stabilizing": nl.stabilizing}
        if not fp.stabilizing:
            marks["non-stabilizing fixed point"] = (fp.p, fp.d)

    # Landscape figure.
    progress("structured: cost landscape of academic PD2p")
    case2 = results["academic PD2p, Case II"]
    case1 = results["academic PD2p, Case I, x0 = 1e-4 e1"]
    lmax = results["academic PD2p, lambda_max(P)"]
    region = stabilizing_region(acad, step_deg=1.0)
    p_grid = np.linspace(-12, 1, 131)
    d_grid = np.linspace(-12, 4, 161)
    J = cost_landscape(acad, p_grid, d_grid)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5.5))
    cs = ax.contourf(p_grid, d_grid, np.log10(J), levels=30, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="log10 tr(P)/n")
    pts = region.points[np.isfinite(region.points).all(axis=1)]
    ax.plot(pts[:, 0], pts[:, 1], "k-", lw=1, label="stabilizing region boundary")
    ax.plot(*case2.theta, "r*", ms=14, label=f"Case II optimum ({case2.theta[0]:.3f}, {case2.theta[1]:.3f})")
    ax.plot(*case1.theta, "wo", ms=8, mec="k", label=f"Case I optimum, x0 = e1 ({case1.theta[0]:.3f}, {case1.theta[1]:.3f})")
    ax.plot(*lmax.theta, "cs", ms=8, mec="k", label=f"lambda_max optimum ({lmax.theta[0]:.3f}, {lmax.theta[1]:.3f})")
    for label, (p, d) in marks.items():
        ax.plot(p, d, "rx", ms=12, mew=2.5, label=f"{label} ({p:.3f}, {d:.3f})")
    ax.set_xlim(p_grid[0], p_grid[-1])
    ax.set_ylim(d_grid[0], d_grid[-1])
    ax.set_xlabel("p")
    ax.set_ylabel("d")
    ax.set_title("academic PD2p: cost over the stabilizing region")
    ax.legend(loc="lower left", fontsize=8)
    files = save_png_svg(fig, out / "structured_landscape")
    merit["landscape"] = {"grid": [len(p_grid), len(d_grid)], "stable_fraction": float(np.isfinite(J).mean()),
                          "grid_min": float(np.nanmin(J)), "optimum": case2.cost_trace}
    lines += [
        "",
        f"![cost landscape]({Path(files[0]).name})",
        "",
        f"On a {len(p_grid)}x{len(d_grid)} grid the smallest tr(P)/n is {np.nanmin(J):.6g}, against "
        f"{case2.cost_trace:.6g} at the certified optimum: "
        + ("no grid point beats it." if np.nanmin(J) >= case2.cost_trace * (1 - 1e-12) else
           "**a grid point beats it** (the certificate is local).")
        + " The fixed point's non-stabilizing limit lies outside the region, where the Lyapunov "
        "equations still have a solution but the cost is infinite; the NLP never leaves the region.",
        "",
    ]
    return "\n".join(lines), merit
