"""Report section: the thesis's open problems, solved by the structured NLPs.

The thesis leaves Case I (the initial-state cost of PD2p) unsolved, offers no second-order
conditions, finds its fixed point converging to non-stabilizing gains from some starts, and
names ``lambda_max(P)`` without exploring it. This section answers each with
:func:`mancal.laws.structured.design_structured`, and draws the cost landscape of the academic
PD2p problem over its stabilizing region with every point the two methods reach.

Phases: :func:`certificate_runs` (the seven NLP designs), :func:`random_start_runs` (fixed
point against NLP from the thesis's random starts), :func:`cost_landscape` (the grid) and the
figure (:func:`mancal.plot.landscape.plot_cost_landscape`); :func:`structured_section` strings
them together and writes the Markdown, whose conclusions come from
:mod:`mancal.report.conclusions`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
import scipy.linalg

from mancal.analysis.region import stabilizing_region
from mancal.laws.dispatch import design
from mancal.linalg.lyapunov import is_hurwitz
from mancal.model.systems import load_system
from mancal.plot.landscape import plot_cost_landscape
from mancal.report.conclusions import landscape_sentence, random_starts_sentence
from mancal.report.markdown import join_names, yes_no
from mancal.report.published import published

__all__ = ["structured_section", "cost_landscape", "certificate_runs", "random_start_runs", "LANDSCAPE_GRID"]

Progress = Callable[[str], None]

#: The (p, d) grid of the landscape figure and of the grid-minimum check.
LANDSCAPE_GRID = (np.linspace(-12, 1, 131), np.linspace(-12, 4, 161))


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

    Examples
    --------
    >>> import mancal
    >>> J = cost_landscape(mancal.load_system("academic"), np.array([-3.6959, 0.0]), np.array([-4.3791]))
    >>> round(float(J[0, 0]), 4), bool(np.isnan(J[0, 1]))
    (3.8324, True)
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


def _cost(d) -> float:
    if d.criterion == "x0":
        return d.cost_x0
    return d.cost_lambda_max if d.criterion == "lambda_max" else d.cost_trace


def _certificate_row(label: str, d) -> str:
    h = ", ".join(f"{v:.3g}" for v in d.hessian_eigenvalues)
    pd = f"{d.theta[0]:.6g}, {d.theta[1]:.6g}" if len(d.theta) == 2 else f"{len(d.theta)} parameters"
    glob = "" if d.global_check is None else yes_no(d.global_check.is_global)
    return (f"| {label} | {d.criterion} | {pd} | {_cost(d):.6g} | {d.stationarity:.1e} | [{h}] | "
            f"{yes_no(bool(d.second_order))} | {glob} | {d.time_s * 1e3:.1f} |")


def certificate_runs(acad, proto, progress: Progress) -> dict[str, Any]:
    """The seven structured designs of the table, by label (``mancal design --method nlp-reduced``)."""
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
    out = {}
    for label, (system, law, kw) in runs.items():
        progress(f"structured: {label}")
        out[label] = design(system, law, method="nlp-reduced", **kw)
    return out


def random_start_runs(acad) -> dict[str, tuple[Any, Any]]:
    """``{start: (fixed-point design, NLP design)}`` from the thesis's random starts of Ex. 6.3, as printed."""
    pub = published()["academic"]["pd2p"]
    tol = float(pub["case2"]["tol"])
    out = {}
    for key, name in (("random_1", "random 1 (printed)"), ("random_2", "random 2 (printed)")):
        F0 = np.array(pub["starts"][key], dtype=float)
        out[name] = (design(acad, "pd2p", method="fixed-point", init=F0, tol=tol),
                     design(acad, "pd2p", method="nlp-reduced", init=F0))
    return out


def _shared_points(points: dict[str, tuple[float, float]]) -> list[tuple[tuple[float, float], list[str]]]:
    """The starts grouped by the point they reach (so that starts reaching the same one share a mark)."""
    groups: list[tuple[tuple[float, float], list[str]]] = []
    for name, pt in points.items():
        for g in groups:
            if np.allclose(g[0], pt, rtol=1e-4, atol=1e-6):  # fixed points agree to ~sqrt(tol)
                g[1].append(name.split(" (")[0])
                break
        else:
            groups.append((pt, [name.split(" (")[0]]))
    return groups


def structured_section(out_dir: Path, progress: Progress | None = None) -> tuple[str, dict[str, Any]]:
    """Compute, plot and describe the structured-LQR results for both systems.

    Parameters
    ----------
    out_dir : Path
        Where ``structured_landscape.png`` and ``.svg`` go.
    progress : callable(str), optional

    Returns
    -------
    markdown : str
        Level-2 heading first (unnumbered: the report numbers it).
    merit : dict
    """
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
        "`||grad J|| ||theta|| / J`, the eigenvalues of the reduced Hessian (SOSC: the second-order "
        "sufficient condition the thesis leaves open, met when all are positive) and, for two parameters, "
        "a grid search of the whole stabilizing region for other local minima (global). Gains in the "
        "prototype's rows are in A/m and A s/m.",
        "",
        "| system and problem | criterion | (p, d) | cost | stationarity | Hessian eigenvalues | SOSC | global | ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    results = certificate_runs(acad, proto, progress)
    for label, d in results.items():
        lines.append(_certificate_row(label, d))
        merit[label] = {"theta": d.theta.tolist(), "cost_trace": d.cost_trace, "cost_x0": d.cost_x0,
                        "cost_lambda_max": d.cost_lambda_max, "stationarity": d.stationarity,
                        "hessian_eigenvalues": list(d.hessian_eigenvalues), "second_order": d.second_order,
                        "global": None if d.global_check is None else d.global_check.is_global,
                        "time_s": d.time_s}

    progress("structured: random starts of Ex. 6.3, fixed point against NLP")
    case2 = results["academic PD2p, Case II"]
    lines += ["", "From the thesis's random starts of Ex. 6.3 (tolerance 1e-11 for the fixed point):", "",
              "| start | fixed point reaches | stabilizing | NLP reaches | stabilizing | NLP stabilization phase |",
              "|---|---|---|---|---|---|"]
    merit["random_starts"] = {}
    nonstabilizing: dict[str, tuple[float, float]] = {}
    facts = {}
    for name, (fp, nl) in random_start_runs(acad).items():
        stab = nl.stabilization
        lines.append(f"| {name} | ({fp.p:.4f}, {fp.d:.4f}) | {yes_no(fp.stabilizing)} | "
                     f"({nl.theta[0]:.4f}, {nl.theta[1]:.4f}) | {yes_no(nl.stabilizing)} | "
                     f"{'needed, ' + str(stab['iterations']) + ' steps' if stab['needed'] else 'not needed'} |")
        at_opt = bool(np.allclose(nl.theta, case2.theta, rtol=1e-6, atol=1e-9))
        merit["random_starts"][name] = {"fixed_point": [fp.p, fp.d], "fixed_point_converged": fp.converged,
                                        "fixed_point_stabilizing": fp.stabilizing,
                                        "nlp": nl.theta.tolist(), "nlp_stabilizing": nl.stabilizing,
                                        "nlp_at_optimum": at_opt}
        facts[name] = {"fixed_point_converged": fp.converged, "fixed_point_stabilizing": fp.stabilizing,
                       "nlp_stabilizing": nl.stabilizing, "nlp_at_optimum": at_opt}
        if fp.converged and not fp.stabilizing:
            nonstabilizing[name] = (fp.p, fp.d)

    progress("structured: cost landscape of academic PD2p")
    case1 = results["academic PD2p, Case I, x0 = 1e-4 e1"]
    lmax = results["academic PD2p, lambda_max(P)"]
    region = stabilizing_region(acad, angles=(-180.0, 180.0), step_deg=1.0)
    p_grid, d_grid = LANDSCAPE_GRID
    J = cost_landscape(acad, p_grid, d_grid)
    all_marks = {"Case II optimum": ((case2.theta[0], case2.theta[1]), "r*"),
                 "Case I optimum, x0 = e1": ((case1.theta[0], case1.theta[1]), "wo"),
                 "lambda_max optimum": ((lmax.theta[0], lmax.theta[1]), "cs")}
    for pt, names in _shared_points(nonstabilizing):
        all_marks[f"non-stabilizing fixed point from {join_names(names)}"] = (pt, "rx")
    files = plot_cost_landscape(out / "structured_landscape", p_grid, d_grid, J, region.points, all_marks,
                                title="academic PD2p: cost over the stabilizing region")
    grid_min = float(np.nanmin(J)) if np.isfinite(J).any() else float("nan")
    merit["landscape"] = {"grid": [len(p_grid), len(d_grid)], "stable_fraction": float(np.isfinite(J).mean()),
                          "grid_min": grid_min, "optimum": case2.cost_trace}
    lines += [
        "",
        random_starts_sentence(facts, (float(case2.theta[0]), float(case2.theta[1]))),
        "",
        f"![cost landscape]({Path(files[0]).name})",
        "",
        landscape_sentence((len(p_grid), len(d_grid)), grid_min, case2.cost_trace),
        "",
    ]
    return "\n".join(lines), merit
