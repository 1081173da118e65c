"""Summary of a sweep table: yield, worst scenarios, distributions; plots as PNG.

The *yield* is the share of the valid scenarios that meet every pass/fail figure the spec
computes (:data:`YIELD_FIGURES`): the averaged closed loop is Hurwitz (``stable``; for a
controller file its realistic loop is stable) and, with the Floquet figure, the ripple loop has
every multiplier inside the unit circle (``floquet_stable``). The *stable fraction* is the share
meeting the first alone, ``floquet_stable_fraction`` the second alone. Every fraction counts the
valid scenarios only (``n_valid``, its denominator; ``n_invalid`` are outside the model's
meaning). The current-limit figure is a bound (the invariant ellipsoid from ``x0``), not a
verdict: ``n_current_within_bias`` counts the scenarios whose bound stays within ``I_0`` (on a
model package with static loads, the bound on the total current ``u_op + du`` at each scenario's
operating point; ``n_load_failures`` counts the scenarios whose loads exceed a bearing's
capacity, invalid, the first with its reason). The worst scenario by spectral
abscissa is the one with the largest abscissa; the worst by cost (and by the other figures
where "larger is worse") is the largest *finite* value, among the stable scenarios -- an
unstable scenario's cost is infinite and is counted by ``n_unstable`` instead.

Examples
--------
>>> from mancal.sweep import load_spec, run_sweep
>>> spec = load_spec("prototype-envelope").with_options(count=200, gain={"design": "lqr"})
>>> res = run_sweep(spec, scheduler="synchronous")
>>> s = res.summary
>>> sorted(s["worst"]), s["worst"]["spectral_abscissa"]["scenario"] in range(200)
(['cost', 'current_limit', 'spectral_abscissa'], True)
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mancal.plot.figures import new_figure
from mancal.sweep.figures import scenario_figures

__all__ = ["QUANTILES", "FIGURE_COLUMNS", "YIELD_FIGURES", "COST_LABELS", "LIMIT_LINES", "NO_DATA", "summarize",
           "format_summary", "write_plots", "axis_unit"]

#: Quantiles reported for each figure.
QUANTILES = (0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 1.0)

#: Figure columns: (column, label with unit, larger is worse).
FIGURE_COLUMNS = (
    ("spectral_abscissa", "spectral abscissa of A + BF (1/s)", True),
    ("cost", "cost x0' P x0 (P the closed loop's Lyapunov solution)", True),
    ("current_limit", "current bound / I_0 (invariant ellipsoid from x0)", True),
    ("floquet_multiplier", "largest Floquet multiplier |mu| of the ripple loop", True),
    ("sensitivity_peak", "plant-input sensitivity peak of the state feedback", True),
    ("spectral_radius", "spectral radius of the sampled loop (controller file)", True),
)


#: The cost's label for each ``figures.cost`` criterion.
COST_LABELS = {"x0": "cost x0' P x0 (P the closed loop's Lyapunov solution)",
               "trace": "cost trace(P) / n (P the closed loop's Lyapunov solution)"}
#: The dashed line of a histogram: where, and what it marks (its legend).
LIMIT_LINES = {"spectral_abscissa": (0.0, "0: stability limit"),
               "floquet_multiplier": (1.0, "|mu| = 1: stability limit"),
               "spectral_radius": (1.0, "1: stability limit"),
               "current_limit": (1.0, "1: bound equals I_0")}

#: Face colour of the map's empty cells (no scenario there).
NO_DATA = "#d0d0d0"

#: Pass/fail columns that make the yield: (column, what it says).
YIELD_FIGURES = (
    ("stable", "averaged model stable"),
    ("floquet_stable", "ripple loop stable (Floquet)"),
)


def _row(table, i: int, names: list[str], column: str) -> dict[str, Any]:
    r = table.iloc[int(i)]
    out: dict[str, Any] = {"scenario": int(r["scenario"]), column: float(r[column])}
    out["parameters"] = {k: float(r[k]) for k in names}
    for col, _, _ in FIGURE_COLUMNS:
        if col in table.columns and col != column:
            out[col] = float(r[col])
    out["stable"] = bool(r["stable"])
    return out


def summarize(table, prep: Any) -> dict[str, Any]:
    """The summary dict of a sweep table.

    Parameters
    ----------
    table : pandas.DataFrame
        As :func:`mancal.sweep.run_sweep` builds it.
    prep : PreparedSweep
        The prepared sweep: its spec, gain and nominal model.

    Returns
    -------
    dict
        ``name``, ``spec_hash``, ``system``, ``gain`` (source and ``F``), ``n_scenarios``,
        ``n_valid``, ``n_invalid``, ``n_stable``, ``n_unstable``, ``stable_fraction``,
        (``n_floquet_stable``, ``floquet_stable_fraction``), ``yield``, ``n_yield``,
        ``yield_criteria`` (figure, meaning, ``n_pass`` each), (``n_current_within_bias``),
        (``n_load_failures`` and ``first_load_failure`` for a loaded package),
        ``worst`` (by figure: scenario, its parameters and
        figures), ``quantiles`` (by figure: finite values of the valid scenarios), ``n_infinite``,
        ``parameters`` (by name: nominal, min, max), ``nominal`` (the figures at the nominal
        parameters).

    Examples
    --------
    >>> from mancal.sweep import evaluate_range, load_spec, prepare_sweep
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> s = summarize(evaluate_range(prep, 0, 50), prep)
    >>> s["n_scenarios"], s["n_valid"]
    (50, 50)
    """
    spec = prep.spec
    names = [p.name for p in spec.parameters]
    valid = table["valid"].to_numpy(dtype=bool)
    stable = table["stable"].to_numpy(dtype=bool)
    nv = int(valid.sum())
    out: dict[str, Any] = {
        "name": spec.name, "source": spec.source, "spec_hash": spec.spec_hash(), "system": spec.system,
        "gain": {"source": prep.gain_source, "F": prep.F.tolist()},
        "criterion": spec.criterion, "x0": prep.x0.tolist(),
        "n_scenarios": int(len(table)), "n_valid": nv, "n_invalid": int(len(table) - nv),
        "n_stable": int(stable.sum()), "n_unstable": int((valid & ~stable).sum()),
        "stable_fraction": float(stable.sum() / nv) if nv else None,
    }
    if "floquet_stable" in table.columns:
        fs = table["floquet_stable"].to_numpy(dtype=bool)
        out["n_floquet_stable"] = int(fs.sum())
        out["floquet_stable_fraction"] = float(fs.sum() / nv) if nv else None
    meets = valid.copy()
    criteria = []
    for col, what in YIELD_FIGURES:
        if col in table.columns:
            ok = table[col].to_numpy(dtype=bool) & valid
            meets &= ok
            if col == "stable" and getattr(prep, "loop", None) is not None:
                what = "realistic loop of the controller stable"
            criteria.append({"figure": col, "meaning": what, "n_pass": int(ok.sum())})
    out["yield"] = float(meets.sum() / nv) if nv else None
    out["n_yield"] = int(meets.sum())
    out["yield_criteria"] = criteria
    if "load_failure" in table.columns:
        # A loaded package's scenarios whose loads no inputs balance within the bearings' capacity.
        why = table["load_failure"].astype(str).to_numpy()
        failed = np.flatnonzero(why != "")
        out["n_load_failures"] = int(failed.size)
        if failed.size:
            first = int(failed[0])
            out["first_load_failure"] = {"scenario": int(table["scenario"].iloc[first]), "reason": str(why[first])}
    if "current_limit" in table.columns and prep.I0 is not None:
        cl = table["current_limit"].to_numpy(dtype=float)
        out["n_current_within_bias"] = int((valid & (cl <= 1.0)).sum())
    worst: dict[str, Any] = {}
    quant: dict[str, Any] = {}
    n_inf: dict[str, int] = {}
    for col, label, _ in FIGURE_COLUMNS:
        if col not in table.columns:
            continue
        v = table[col].to_numpy(dtype=float)
        finite = valid & np.isfinite(v)
        n_inf[col] = int((valid & ~np.isfinite(v)).sum())
        if col == "spectral_abscissa":
            pool = finite
        else:
            pool = finite & stable
        if pool.any():
            i = int(np.flatnonzero(pool)[np.argmax(v[pool])])
            worst[col] = _row(table, i, names, col)
        if finite.any():
            q = np.quantile(v[finite], QUANTILES)
            quant[col] = {"label": label, **{f"{p:g}": float(x) for p, x in zip(QUANTILES, q)},
                          "mean": float(v[finite].mean())}
    out["worst"] = worst
    out["quantiles"] = quant
    out["n_infinite"] = n_inf
    out["parameters"] = {k: {"nominal": prep.model.nominal_value(k), "min": float(table[k].min()),
                             "max": float(table[k].max()), "kind": p.kind}
                         for k, p in zip(names, spec.parameters)}
    out["nominal"] = _nominal_figures(prep)
    return out


def _nominal_figures(prep: Any) -> dict[str, Any]:
    model = prep.model
    P = model.nominal[None]
    lin = model.linearised(P)
    ripple = model.ripple(P) if "floquet" in prep.spec.figures else None
    f = scenario_figures(prep, lin.A, lin.B, prep.I0, ripple, lin.u)
    return {k: (bool(v[0]) if v.dtype == bool else float(v[0])) for k, v in f.items()}


def _fmt(x: Any) -> str:
    return "-" if x is None else (f"{x:.6g}" if isinstance(x, float) else str(x))


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a few lines of text (what ``mancal sweep`` prints).

    Parameters
    ----------
    summary : dict
        As :func:`summarize` returns it (``SweepResult.summary``).

    Returns
    -------
    str
        The scenario counts and gain, the yield and its criteria, the worst scenario by each
        figure and the quantiles of the figures, one item per line.

    Examples
    --------
    >>> from mancal.sweep import load_spec, run_sweep
    >>> spec = load_spec("prototype-envelope").with_options(count=50, gain={"design": "lqr"})
    >>> res = run_sweep(spec, scheduler="synchronous")
    >>> lines = format_summary(res.summary).splitlines()
    >>> lines[0].startswith("sweep prototype-envelope: 50 scenarios"), lines[1].startswith("yield: ")
    (True, True)
    """
    s = summary
    nv = s["n_valid"]
    lines = [f"sweep {s['name']}: {s['n_scenarios']} scenarios ({nv} valid), gain: {s['gain']['source']}"]
    of = f"of {nv} valid scenarios" + (f"; {s['n_invalid']} invalid ones not counted" if s["n_invalid"] else "")
    crit = s.get("yield_criteria", [])
    lines.append(f"yield: {_fmt(s.get('yield'))} ({s.get('n_yield', s['n_stable'])} {of} meet every pass/fail "
                 f"figure computed: {', '.join(c['meaning'] for c in crit) or 'averaged model stable'})")
    for c in crit:
        frac = c["n_pass"] / nv if nv else None
        extra = ""
        if c["figure"] == "floquet_stable" and "floquet_multiplier" in s["quantiles"]:
            extra = f", largest multiplier {s['quantiles']['floquet_multiplier']['1']:.5g}"
        lines.append(f"  {c['meaning']}: {c['n_pass']} of {nv} ({_fmt(frac)}{extra})")
    if s.get("n_load_failures"):
        first = s["first_load_failure"]
        lines.append(f"  loads beyond the bearings' capacity (invalid): {s['n_load_failures']} scenario(s), the first "
                     f"{first['scenario']}: {first['reason']}")
    if "n_current_within_bias" in s:
        top = s["quantiles"].get("current_limit", {}).get("1")
        lines.append(f"  current bound within I_0 (invariant ellipsoid from x0, a bound, not in the yield): "
                     f"{s['n_current_within_bias']} of {nv}" + (f" (largest bound / I_0 {top:.4g})" if top else ""))
    for col, w in s["worst"].items():
        params = ", ".join(f"{k} = {v:.6g}" for k, v in w["parameters"].items())
        lines.append(f"worst by {col}: {w[col]:.6g} at scenario {w['scenario']} ({params})")
    if s["quantiles"]:
        lines.append("quantiles (valid, finite):       min        5%       50%       95%       max")
        for col, q in s["quantiles"].items():
            lines.append(f"  {col:<26}" + "".join(f"{q[k]:>10.4g}" for k in ("0", "0.05", "0.5", "0.95", "1")))
    t = s.get("timing", {})
    if t:
        rate = t.get("scenarios_per_s")
        lines.append(f"time: {t.get('total_s', 0.0):.2f} s ({t.get('scheduler')}, {t.get('workers')} worker(s)"
                     + (f", {rate:.0f} scenarios/s" if rate else "") + ")"
                     + (f"; {t['reason']}" if t.get("reason") else ""))
    return "\n".join(lines)


def write_plots(table, prep: Any, folder: Path, dpi: int = 110) -> list[Path]:
    """Histograms of the figures and, where the spec names two parameters, a map; PNG files.

    The map shows, per cell of the two parameters (the grid points themselves for grid axes), the
    worst (largest) spectral abscissa and the stable fraction, and with the Floquet figure the
    ripple loop's stable fraction. Figures are :class:`matplotlib.figure.Figure` objects (no pyplot).

    Parameters
    ----------
    table : pandas.DataFrame
        The sweep table (:func:`mancal.sweep.run.evaluate_range`).
    prep : PreparedSweep
        The prepared sweep: its spec names the figures and the mapped parameters.
    folder : Path
        Where the PNG files go.
    dpi : int
        Resolution of the PNG files.

    Returns
    -------
    list of Path
        The files written, histograms first.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from mancal.sweep import evaluate_range, load_spec, prepare_sweep
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> [p.name for p in write_plots(evaluate_range(prep, 0, 300), prep, Path(tempfile.mkdtemp()))]
    ['hist_spectral_abscissa.png', 'hist_cost.png', 'hist_current_limit.png', 'map_w_h.png']
    """
    folder.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    valid = table["valid"].to_numpy(dtype=bool)
    stable = table["stable"].to_numpy(dtype=bool)
    bins = prep.spec.bins
    for col, label, _ in FIGURE_COLUMNS:
        if col not in table.columns:
            continue
        v = table[col].to_numpy(dtype=float)
        finite = valid & np.isfinite(v)
        fig = new_figure((6.0, 3.6))
        ax = fig.add_subplot()
        if finite.any():
            data = v[finite]
            log = col in ("cost",) and np.all(data > 0) and data.max() / data.min() > 100
            edges = np.geomspace(data.min(), data.max(), bins + 1) if log else bins
            ax.hist(data, bins=edges, color="#4c72b0")
            if log:
                ax.set_xscale("log")
        if col in LIMIT_LINES:
            at, what = LIMIT_LINES[col]
            ax.axvline(at, color="#c44e52", lw=1.0, ls="--", label=what)
            ax.legend(fontsize=8, loc="best")
        n_off = int((valid & ~np.isfinite(v)).sum())
        ax.set_xlabel(COST_LABELS.get(prep.spec.criterion, label) if col == "cost" else label)
        ax.set_ylabel("scenarios")
        ax.set_title(f"{prep.spec.name}: {col}" + (f" ({n_off} unstable: infinite, not shown)" if n_off else ""),
                     fontsize=9)
        fig.tight_layout()
        path = folder / f"hist_{col}.png"
        fig.savefig(path, dpi=dpi)
        files.append(path)
    if prep.spec.map is not None:
        files.append(_map(table, prep, folder, valid, stable, dpi))
    return files


def axis_unit(prep: Any, name: str, values: np.ndarray) -> tuple[float, str]:
    """The factor and label of a parameter's plot axis: lengths in mm or um, other units as they are.

    Parameters
    ----------
    prep : PreparedSweep
        The prepared sweep (its model's units).
    name : str
        The parameter.
    values : ndarray
        Its values (SI); their largest modulus chooses mm or um for a length.

    Returns
    -------
    factor : float
        What the SI values are multiplied by on the axis.
    label : str
        The axis label with the unit.

    Examples
    --------
    >>> from mancal.sweep import load_spec, prepare_sweep
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> axis_unit(prep, "h", np.array([3.6e-4, 4.4e-4]))
    (1000.0, 'h (mm)')
    """
    unit = prep.model.units.get(name, "")
    top = float(np.nanmax(np.abs(values))) if values.size else 0.0
    if unit == "m" and 0.0 < top < 0.1:
        factor, unit = (1e3, "mm") if top >= 1e-4 else (1e6, "um")
        return factor, f"{name} ({unit})"
    return 1.0, (f"{name} ({unit})" if unit else name)


def _edges(values: np.ndarray, axis: np.ndarray | None, nb: int) -> np.ndarray:
    """Cell edges: midway between the points of a grid axis, else ``nb`` equal cells over the data."""
    if axis is not None and axis.size > 1:
        a = np.unique(axis)
        mid = 0.5 * (a[1:] + a[:-1])
        return np.r_[a[0] - (mid[0] - a[0]), mid, a[-1] + (a[-1] - mid[-1])]
    lo, hi = float(values.min()), float(values.max())
    if hi > lo:
        return np.linspace(lo, hi, nb + 1)
    half = 0.5 * abs(lo) if lo else 0.5
    return np.array([lo - half, lo + half])


def _map(table, prep: Any, folder: Path, valid: np.ndarray, stable: np.ndarray, dpi: int) -> Path:
    spec = prep.spec
    a, b = spec.map
    x = table[a].to_numpy(dtype=float)[valid]
    y = table[b].to_numpy(dtype=float)[valid]
    # About eight scenarios per cell on average, so that a cell's stable fraction means something.
    nb = max(2, min(spec.bins, int(math.sqrt(max(x.size, 32) / 8))))
    axes = {p.name: p.grid_values(prep.model.nominal_value(p.name)) for p in spec.grid}
    xe, ye = _edges(x, axes.get(a), nb), _edges(y, axes.get(b), nb)
    ix = np.clip(np.searchsorted(xe, x, side="right") - 1, 0, xe.size - 2)
    iy = np.clip(np.searchsorted(ye, y, side="right") - 1, 0, ye.size - 2)
    shape = (ye.size - 1, xe.size - 1)
    flat = iy * shape[1] + ix

    def cells(values: np.ndarray, reduce: str) -> np.ndarray:
        if reduce == "max":
            acc = np.full(shape[0] * shape[1], -np.inf)
            np.maximum.at(acc, flat, values)
            acc[np.isneginf(acc)] = np.nan
        else:
            s = np.bincount(flat, weights=values, minlength=shape[0] * shape[1])
            c = np.bincount(flat, minlength=shape[0] * shape[1])
            with np.errstate(invalid="ignore", divide="ignore"):
                acc = np.where(c > 0, s / c, np.nan)
        return acc.reshape(shape)

    panels = [(table["spectral_abscissa"].to_numpy(dtype=float)[valid], "max", "worst spectral abscissa (1/s)",
               "viridis"), (stable[valid].astype(float), "mean", "stable fraction (averaged model)", "RdYlGn")]
    if "floquet_stable" in table.columns:
        panels.append((table["floquet_stable"].to_numpy(dtype=bool)[valid].astype(float), "mean",
                       "stable fraction (ripple loop, Floquet)", "RdYlGn"))
    fig = new_figure((5.0 * len(panels), 4.0))
    fx, xlabel = axis_unit(prep, a, xe)
    fy, ylabel = axis_unit(prep, b, ye)
    for k, (vals, reduce, title, cmap) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        grid = cells(vals, reduce)
        # An empty cell has no scenario: drawn grey and hatched, unlike any value of the colour scale.
        ax.set_facecolor(NO_DATA)
        mesh = ax.pcolormesh(xe * fx, ye * fy, np.ma.masked_invalid(grid), cmap=cmap, shading="flat",
                             **({"vmin": 0.0, "vmax": 1.0} if reduce == "mean" else {}))
        fig.colorbar(mesh, ax=ax)
        empty = int(np.isnan(grid).sum())
        if empty:
            ax.patch.set_hatch("//")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title + (f"\ngrey hatched: no data ({empty} cell(s) without a scenario)" if empty else ""),
                     fontsize=9)
    fig.suptitle(f"{spec.name}: {a} x {b}", fontsize=10)
    fig.tight_layout()
    path = folder / f"map_{a}_{b}.png"
    fig.savefig(path, dpi=dpi)
    return path
