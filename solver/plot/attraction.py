"""Figure of :func:`mancal.analysis.attraction.region_of_attraction`: radii per direction.

Left: one bar per direction and design (nonlinear model) with a tick for the time-periodic
linear model. Right: a polar view of the planar directions (translation ``cyl@`` and lower
sensor ``c@``), with the radial tick labels placed between the curves' directions on a white
box so that they do not sit on the curves or on one another.

Examples
--------
>>> import numpy as np
>>> import mancal
>>> from mancal.analysis.attraction import default_directions
>>> from mancal.plot.attraction import plot_attraction
>>> proto = mancal.load_system("prototype")
>>> names, V = default_directions()
>>> pick = [names.index(n) for n in ("cyl@0deg", "cyl@90deg")]
>>> roa = mancal.region_of_attraction(proto, mancal.design(proto, "lqr").F, V[pick],
...                                   names=[names[i] for i in pick], iterations=2)
>>> [p.suffix for p in plot_attraction({"lqr": roa}, "roa.png", gap=proto.parameters.h)]
['.png', '.svg']
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np

from mancal.errors import ArgumentError
from mancal.plot.figures import new_figure, save_png_svg

if TYPE_CHECKING:
    from mancal.analysis.attraction import AttractionResult

__all__ = ["plot_attraction", "planar_curve"]


def planar_curve(result: "AttractionResult", plane: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Closed polar curve ``(theta (rad), radius (m))`` of the directions in one plane.

    ``plane`` is ``"cyl"`` (translation, ``cyl@<deg>deg``) or ``"c"`` (lower sensor: ``x_c`` at
    0 deg, ``y_c`` at 90 deg and ``c@<deg>deg``). Radii repeat after 180 degrees (the network
    is symmetric under a half turn), so the half circle is mirrored. ``None`` when the result
    has fewer than two directions in that plane.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> r = SimpleNamespace(names=("x_c", "y_c", "cyl@0deg"), radius=np.array([1.0, 2.0, 3.0]))
    >>> th, rad = planar_curve(r, "c")
    >>> np.degrees(th).round().tolist(), rad.tolist()
    ([0.0, 90.0, 180.0, 270.0, 360.0], [1.0, 2.0, 1.0, 2.0, 1.0])
    >>> planar_curve(r, "cyl") is None
    True
    """
    sel: list[tuple[int, float]] = []
    for i, n in enumerate(result.names):
        if plane == "c" and n in ("x_c", "y_c"):
            sel.append((i, 0.0 if n == "x_c" else 90.0))
        elif n.startswith(f"{plane}@") and n.endswith("deg"):
            sel.append((i, float(n.split("@")[1][:-3])))
    if len(sel) < 2:
        return None
    sel.sort(key=lambda s: s[1])
    th = np.radians([a for _, a in sel])
    rad = np.asarray(result.radius, dtype=float)[[i for i, _ in sel]]
    return np.r_[th, th + math.pi, th[0] + 2 * math.pi], np.r_[rad, rad, rad[0]]


def plot_attraction(results: "Mapping[str, AttractionResult]", path, *, gap: float | None = None,
                    title: str | None = None) -> list[Path]:
    """Radii of attraction: bars per direction, and polar curves for the planar directions.

    Radii are displacements of a motor-bearing's sensors, drawn in micrometres.

    Parameters
    ----------
    results : mapping design name -> AttractionResult
    path : str or Path
        Written as ``.png`` and ``.svg``.
    gap : float, optional
        Draw the gap ``h`` (m) for scale.
    title : str, optional

    Returns
    -------
    list of Path

    Raises
    ------
    ArgumentError
        ``results`` is empty.

    Examples
    --------
    >>> plot_attraction({}, "none.png")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: results is empty: nothing to plot
    """
    from matplotlib.ticker import MaxNLocator  # loaded on use: ~0.2 s of start-up (matplotlib)

    if not results:
        raise ArgumentError("results is empty: nothing to plot")
    fig = new_figure((13, 4.8))
    ax = fig.add_subplot(1, 2, 1)
    designs = list(results)
    first = results[designs[0]]
    D = len(first.names)
    width = 0.8 / len(designs)
    for k, name in enumerate(designs):
        r = results[name]
        x = np.arange(D) + (k - (len(designs) - 1) / 2) * width
        bars = ax.bar(x, 1e6 * r.radius, width, label=f"{name} (nonlinear)")
        ax.plot(x, 1e6 * r.linear_radius, "_", ms=7, color=bars.patches[0].get_facecolor(), mew=1.5)
    if gap is not None:
        ax.axhline(1e6 * gap, color="k", lw=0.8, ls="--", label=f"gap h = {1e6 * gap:.0f} µm")
    ax.set_xticks(np.arange(D))
    ax.set_xticklabels(first.names, rotation=70, fontsize=7)
    ax.set_ylabel("largest recovering displacement (µm)")
    ax.set_title("radius per direction (bars: nonlinear; ticks: linear periodic model)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", lw=0.3)

    pax = fig.add_subplot(1, 2, 2, projection="polar")
    rmax = 0.0
    for k, name in enumerate(designs):
        for plane, ls, what in (("cyl", "-", "translation"), ("c", "--", "lower sensor")):
            curve = planar_curve(results[name], plane)
            if curve is None:
                continue
            th, rad = curve
            rmax = max(rmax, float(np.max(rad)))
            pax.plot(th, 1e6 * rad, ls=ls, color=f"C{k}", label=f"{name}: {what}")
    pax.set_title("radius in the x-y plane (µm)", fontsize=9, pad=14)
    if pax.get_lines():
        pax.set_ylim(0, 1.12e6 * rmax)
        pax.yaxis.set_major_locator(MaxNLocator(4))
        # Radial labels on a ray between the 30-degree directions and on a white box: at
        # 22.5 degrees off the sampled angles they sit between the curves' vertices.
        pax.set_rlabel_position(22.5)
        for lab in pax.get_yticklabels():
            lab.set_fontsize(7)
            lab.set_bbox(dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85))
        pax.tick_params(axis="x", labelsize=8, pad=2)
        pax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.12, 0.5))
    else:
        pax.text(0.5, 0.5, "fewer than two planar directions", transform=pax.transAxes, ha="center", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_png_svg(fig, path)
