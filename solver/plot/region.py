"""Figure of the stabilizing (p, d) region of :func:`mancal.analysis.region.stabilizing_region`.

What is drawn, and why:

* The region is filled ray by ray: a bounded ray contributes its boundary point, an unbounded
  ray (stable out to ``Region.max_radius``) a point beyond the frame, so that a region open to
  one side reaches the edge of the plot instead of stopping at a wedge.
* Rays cover ``Region.angles_deg`` only (the thesis's range is [-45 deg, 180 deg]). When that is
  not the full circle, the unsampled sector is hatched and labelled "not sampled": a blank
  sector would read as "not stabilizing", which the computation did not say.
* Unbounded rays are not drawn as lines (their angles are taken in the unscaled plane, so
  with p and d of different scales they would fan out misleadingly); the legend counts them.
* The window is set from the boundary distances along the coordinate axes through the center
  (the region's extent in p and in d separately), because p and d may differ by orders of
  magnitude (the prototype: p ~ 1e4 A/m, d ~ 20 A s/m) and a few rays reach far out.
* Axis labels carry the gains' units where the system has them (``Region.units``); the
  academic system is dimensionless.

Examples
--------
>>> import mancal
>>> from mancal.plot.region import plot_region
>>> reg = mancal.stabilizing_region(mancal.load_system("academic"), (-4.0, -4.5), step_deg=5.0)
>>> [p.name for p in plot_region(reg, "region.png")]
['region.png', 'region.svg']
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mancal.plot.figures import new_figure, save_png_svg

if TYPE_CHECKING:
    from mancal.analysis.region import Region

__all__ = ["plot_region", "region_window"]

# How far the window reaches past the region's extent on a bounded side (a margin to see the
# boundary), and, on a side where the region is open or very long, how many times the other
# side's extent it shows.
_PAD = 1.4
_OPEN = 3.0


def _axis_extent(region: "Region", angle: float) -> float | None:
    """Boundary distance on the ray nearest ``angle`` (deg); ``inf`` if unbounded, ``None`` if
    no ray lies within one angle step of it."""
    ang = np.asarray(region.angles_deg, dtype=float)
    if ang.size == 0:
        return None
    diff = np.abs((ang - angle + 180.0) % 360.0 - 180.0)
    k = int(np.argmin(diff))
    step = float(np.min(np.diff(ang))) if ang.size > 1 else 360.0
    if diff[k] > step * 1.01:
        return None
    return float(region.radii[k]) if region.bounded[k] else math.inf


def region_window(region: "Region") -> tuple[tuple[float, float], tuple[float, float]]:
    """The plot window ``((p_lo, p_hi), (d_lo, d_hi))`` of a region.

    Along each coordinate axis through the center the boundary distances ``r+`` and ``r-``
    are read off the rays nearest 0/180 deg (p) and 90/270 deg (d). A side is shown to
    ``1.4 r`` when it is bounded and at most three times the other side; an open side (or a
    side more than three times the other) is shown to three times the other side. Without
    any finite side, the 5-95 % range of the boundary points frames the plot.

    Examples
    --------
    >>> import mancal
    >>> reg = mancal.stabilizing_region(mancal.load_system("academic"), (-4.0, -4.5),
    ...                                 angles=(-180, 180), step_deg=10.0)
    >>> (p_lo, p_hi), (d_lo, d_hi) = region_window(reg)
    >>> p_lo < -4 < -2 < p_hi and d_lo < -4.5 < -1.43 < d_hi
    True
    """
    c = np.asarray(region.center, dtype=float)
    out: list[tuple[float, float] | None] = []
    for k, (plus_deg, minus_deg) in enumerate(((0.0, 180.0), (90.0, -90.0))):
        plus, minus = _axis_extent(region, plus_deg), _axis_extent(region, minus_deg)
        finite = [r for r in (plus, minus) if r is not None and math.isfinite(r) and r > 0]
        if not finite:
            out.append(None)
            continue
        short = min(finite)

        def reach(r: float | None) -> float:
            if r is None or not math.isfinite(r) or r > _OPEN * short:
                return _OPEN * short
            return _PAD * r

        out.append((c[k] - reach(minus), c[k] + reach(plus)))
    if any(w is None for w in out):
        pts = region.points[region.bounded]
        allp = np.vstack([pts, c]) if pts.size else c[None, :]
        lo, hi = np.percentile(allp, 5, axis=0), np.percentile(allp, 95, axis=0)
        lo, hi = np.minimum(lo, c), np.maximum(hi, c)
        pad = 0.15 * np.maximum(hi - lo, 1e-12 + 1e-3 * np.abs(c))
        for k in range(2):
            if out[k] is None:
                out[k] = (float(lo[k] - pad[k]), float(hi[k] + pad[k]))
    (p_lo, p_hi), (d_lo, d_hi) = (w for w in out if w is not None)
    return (float(p_lo), float(p_hi)), (float(d_lo), float(d_hi))


def _axis_label(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def plot_region(region: "Region", path, *, marks: dict[str, tuple[float, float]] | None = None,
                title: str | None = None, view_radius: float | None = None) -> list[Path]:
    """Draw the region and write it as PNG and SVG.

    Parameters
    ----------
    region : Region
    path : str or Path
        Output file; a figure suffix (``.png``, ``.svg``, ``.pdf``) is replaced by ``.png``
        and ``.svg``.
    marks : dict of label -> (p, d), optional
        Points to mark (e.g. the PD2p optimum); the center is always marked. The window is
        widened to show them.
    title : str, optional
    view_radius : float, optional
        Half-width of a square window around the center (in the gains' units). Default:
        :func:`region_window`.

    Returns
    -------
    list of Path
        The two files written.

    Examples
    --------
    >>> import mancal
    >>> reg = mancal.stabilizing_region(mancal.load_system("academic"), (-4.0, -4.5), step_deg=5.0)
    >>> files = plot_region(reg, "r.png", marks={"optimum": (-3.6959, -4.3791)})
    >>> [f.suffix for f in files]
    ['.png', '.svg']
    """
    c = np.asarray(region.center, dtype=float)
    ang = np.asarray(region.angles_deg, dtype=float)
    b = np.asarray(region.bounded, dtype=bool)
    pts = region.points[b]
    if view_radius is not None:
        (x0, x1), (y0, y1) = (c[0] - view_radius, c[0] + view_radius), (c[1] - view_radius, c[1] + view_radius)
    else:
        (x0, x1), (y0, y1) = region_window(region)
        for p, d in (marks or {}).values():
            # widen to show every mark, with a little room
            if not (x0 <= p <= x1):
                x0, x1 = min(x0, p - 0.08 * (x1 - x0)), max(x1, p + 0.08 * (x1 - x0))
            if not (y0 <= d <= y1):
                y0, y1 = min(y0, d - 0.08 * (y1 - y0)), max(y1, d + 0.08 * (y1 - y0))
    far = 10.0 * max(x1 - x0, y1 - y0, abs(x0 - c[0]), abs(x1 - c[0]), abs(y0 - c[1]), abs(y1 - c[1]))

    fig = new_figure((6.4, 5.0))
    ax = fig.add_subplot()
    th = np.deg2rad(ang)
    u = np.stack([np.cos(th), np.sin(th)], axis=1)
    r_fill = np.where(b, np.nan_to_num(region.radii, posinf=0.0), far)
    ring = c + r_fill[:, None] * u
    span = float(ang[-1] - ang[0]) if ang.size else 0.0
    step = float(np.min(np.diff(ang))) if ang.size > 1 else 360.0
    full_circle = span >= 360.0 - 1.5 * step
    if ang.size >= 2:
        poly = ring if full_circle else np.vstack([c, ring, c])
        ax.fill(poly[:, 0], poly[:, 1], color="tab:blue", alpha=0.18, lw=0, label="stabilizing")
    if pts.shape[0]:
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="tab:blue",
                label=f"boundary points ({pts.shape[0]} rays)")
    if (~b).any():
        # Unbounded rays are filled out to the frame; drawing them as lines would mislead where p
        # and d have different scales (the rays' angles are taken in the unscaled plane).
        ax.plot([], [], " ", label=f"{int((~b).sum())} rays stable to distance {region.max_radius:.0e} "
                                   "(filled to the frame)")
    if not full_circle and ang.size:
        # The sector no ray sampled, from the last angle round to the first (counter-clockwise).
        gap = np.deg2rad(np.linspace(ang[-1], ang[0] + 360.0, 64))
        wedge = np.vstack([c, c + far * np.stack([np.cos(gap), np.sin(gap)], axis=1), c])
        ax.fill(wedge[:, 0], wedge[:, 1], facecolor="none", edgecolor="0.6", hatch="//", lw=0,
                label=f"not sampled (rays cover {ang[0]:g}° to {ang[-1]:g}°)")
    ax.plot(*c, "k+", ms=10, label=f"center ({c[0]:.4g}, {c[1]:.4g})")
    for label, (p, d) in (marks or {}).items():
        ax.plot(p, d, "o", ms=5, label=f"{label} ({p:.4g}, {d:.4g})")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    units = tuple(getattr(region, "units", ("", "")) or ("", ""))
    ax.set_xlabel(_axis_label("p, proportional gain", units[0]))
    ax.set_ylabel(_axis_label("d, derivative gain", units[1]))
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"Stabilizing region of F = [pI, dI] ({region.system})", fontsize=10)
    ax.legend(fontsize=7, loc="best", framealpha=0.9)
    fig.tight_layout()
    return save_png_svg(fig, path, dpi=130)
