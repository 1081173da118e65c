"""Summary of a sweep table: yield, worst scenarios, distributions; plots as PNG.

The *stable fraction* (the yield) is the share of the valid scenarios whose averaged closed
loop is Hurwitz (``stable``); with the Floquet figure, ``floquet_stable_fraction`` is the share
whose ripple loop has every multiplier inside the unit circle. The worst scenario by spectral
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

__all__ = ["QUANTILES", "FIGURE_COLUMNS", "summarize", "format_summary", "write_plots"]

#: Quantiles reported for each figure.
QUANTILES = (0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 1.0)

#: Figure columns: (column, label with unit, larger is worse).
FIGURE_COLUMNS = (
    ("spectral_abscissa", "spectral abscissa of A + BF (1/s)", True),
    ("cost", "H2 cost", True),
    ("current_limit", "current bound / I_0 (invariant ellipsoid from x0)", True),
    ("floquet_multiplier", "largest Floquet multiplier |mu| of the ripple loop", True),
    ("sensitivity_peak", "plant-input sensitivity peak of the state feedback", True),
    ("spectral_radius", "spectral radius of the sampled loop (controller file)", True),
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

    Returns
    -------
    dict
        ``name``, ``spec_hash``, ``system``, ``gain`` (source and ``F``), ``n_scenarios``,
        ``n_valid``, ``n_stable``, ``n_unstable``, ``stable_fraction``, (``n_floquet_stable``,
        ``floquet_stable_fraction``), ``worst`` (by figure: scenario, its parameters and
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
    from mancal.sweep.run import scenario_figures

    model = prep.model
    P = model.nominal[None]
    A, B = model.matrices(P)
    ripple = model.ripple(P) if "floquet" in prep.spec.figures else None
    f = scenario_figures(prep, A, B, prep.I0, ripple)
    return {k: (bool(v[0]) if v.dtype == bool else float(v[0])) for k, v in f.items()}


def _fmt(x: Any) -> str:
    return "-" if x is None else (f"{x:.6g}" if isinstance(x, float) else str(x))


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a few lines of text (what ``mancal sweep`` prints).

    Examples
    --------
    >>> from mancal.sweep import load_spec, run_sweep
    >>> spec = load_spec("prototype-envelope").with_options(count=50, gain={"design": "lqr"})
    >>> res = run_sweep(spec, scheduler="synchronous")
    >>> format_summary(res.summary).splitlines()[0].startswith("sweep prototype-envelope: 50 scenarios")
    True
    """
    s = summary
    lines = [f"sweep {s['name']}: {s['n_scenarios']} scenarios ({s['n_valid']} valid), gain: {s['gain']['source']}",
             f"stable fraction (yield): {_fmt(s['stable_fraction'])} ({s['n_stable']} stable, "
             f"{s['n_unstable']} unstable)"]
    if "floquet_stable_fraction" in s:
        lines.append(f"ripple loop stable (Floquet): {_fmt(s['floquet_stable_fraction'])}")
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
                     + (f", {rate:.0f} scenarios/s" if rate else "") + ")")
    return "\n".join(lines)


def write_plots(table, prep: Any, folder: Path, dpi: int = 110) -> list[Path]:
    """Histograms of the figures and, where the spec names two parameters, a map; PNG files.

    The map shows, per cell of the two parameters (the grid points themselves for grid axes), the
    worst (largest) spectral abscissa and the stable fraction, and with the Floquet figure the
    ripple loop's stable fraction. Figures are :class:`matplotlib.figure.Figure` objects (no pyplot).

    Returns
    -------
    list of Path

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from mancal.sweep import evaluate_range, load_spec, prepare_sweep
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> [p.name for p in write_plots(evaluate_range(prep, 0, 300), prep, Path(tempfile.mkdtemp()))]
    ['hist_spectral_abscissa.png', 'hist_cost.png', 'hist_current_limit.png', 'map_w_h.png']
    """
    from mancal.plot.figures import new_figure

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
        if col == "spectral_abscissa":
            ax.axvline(0.0, color="#c44e52", lw=1.0, ls="--")
        elif col in ("floquet_multiplier", "current_limit", "spectral_radius"):
            ax.axvline(1.0, color="#c44e52", lw=1.0, ls="--")
        n_off = int((valid & ~np.isfinite(v)).sum())
        ax.set_xlabel(label)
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


def _label(prep: Any, name: str) -> str:
    unit = prep.model.units.get(name, "")
    return f"{name} ({unit})" if unit else name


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
    from mancal.plot.figures import new_figure

    spec = prep.spec
    a, b = spec.map
    x = table[a].to_numpy(dtype=float)[valid]
    y = table[b].to_numpy(dtype=float)[valid]
    nb = max(2, min(spec.bins, int(math.sqrt(max(x.size, 4)))))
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
    for k, (vals, reduce, title, cmap) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        mesh = ax.pcolormesh(xe, ye, cells(vals, reduce), cmap=cmap, shading="flat",
                             **({"vmin": 0.0, "vmax": 1.0} if reduce == "mean" else {}))
        fig.colorbar(mesh, ax=ax)
        ax.set_xlabel(_label(prep, a))
        ax.set_ylabel(_label(prep, b))
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{spec.name}: {a} x {b}", fontsize=10)
    fig.tight_layout()
    path = folder / f"map_{a}_{b}.png"
    fig.savefig(path, dpi=dpi)
    return path
