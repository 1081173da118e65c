"""Figure of the report's structured section: a two-parameter cost over the stabilizing region.

Examples
--------
>>> import numpy as np
>>> from mancal.plot.landscape import plot_cost_landscape
>>> p, d = np.linspace(-3, 0, 7), np.linspace(-2, 1, 5)
>>> J = 1.0 + np.add.outer(d ** 2, p ** 2)
>>> J[0, 0] = np.nan  # not stabilizing there
>>> boundary = np.array([[-3.0, 0.5], [-1.0, 0.5], [np.nan, np.nan], [-0.5, -1.0]])
>>> files = plot_cost_landscape("land.png", p, d, J, boundary, {"minimum": ((0.0, 0.0), "r*")})
>>> [f.suffix for f in files]
['.png', '.svg']
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mancal.plot.figures import new_figure, save_png_svg

__all__ = ["plot_cost_landscape"]


def plot_cost_landscape(path, p_grid: np.ndarray, d_grid: np.ndarray, J: np.ndarray, boundary: np.ndarray,
                        marks: Mapping[str, tuple[tuple[float, float], str]], *,
                        title: str = "cost over the stabilizing region", cost_label: str = "tr(P)/n",
                        units: tuple[str, str] = ("", "")) -> list[Path]:
    """Filled contours of ``log10 J`` with the region's boundary and marked points.

    Parameters
    ----------
    path : str or Path
        Written as ``.png`` and ``.svg``.
    p_grid : ndarray, shape (a,)
    d_grid : ndarray, shape (b,)
    J : ndarray, shape (b, a)
        Cost; ``nan`` where the gain does not stabilize (left blank).
    boundary : ndarray, shape (k, 2)
        Boundary points in ray order; ``nan`` rows (unbounded rays) break the line.
    marks : mapping label -> ((p, d), matplotlib format string)
        Points to mark, e.g. ``{"optimum": ((-3.7, -4.4), "r*")}``; the label is shown with
        the coordinates.
    title, cost_label : str
    units : (str, str)
        Units of p and d; empty for a dimensionless system.

    Returns
    -------
    list of Path
    """
    fig = new_figure((7, 5.5))
    ax = fig.add_subplot()
    with np.errstate(invalid="ignore", divide="ignore"):
        logJ = np.log10(J)
    cs = ax.contourf(p_grid, d_grid, logJ, levels=30, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=f"log10 {cost_label}")
    ax.plot(boundary[:, 0], boundary[:, 1], "k-", lw=1, label="stabilizing region boundary")
    styles: dict[str, dict[str, Any]] = {"*": {"ms": 14}, "o": {"ms": 8, "mec": "k"}, "s": {"ms": 8, "mec": "k"},
                                         "x": {"ms": 12, "mew": 2.5}}
    for label, ((p, d), fmt) in marks.items():
        kw = next((v for k, v in styles.items() if k in fmt), {})
        ax.plot(p, d, fmt, label=f"{label} ({p:.3f}, {d:.3f})", **kw)
    ax.set_xlim(p_grid[0], p_grid[-1])
    ax.set_ylim(d_grid[0], d_grid[-1])
    ax.set_xlabel(f"p ({units[0]})" if units[0] else "p")
    ax.set_ylabel(f"d ({units[1]})" if units[1] else "d")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    return save_png_svg(fig, path)
