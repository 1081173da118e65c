"""Figure of :func:`mancal.analysis.unbalance.synchronous_response`: the run-up over speed.

Top: the orbit radius at each bearing against speed (rpm) over the ISO 14839-2 zones, shaded
as fractions of the clearance. Bottom: the control-current amplitudes against the current limit.
Both on logarithmic axes: a well-balanced rotor's response lies decades below the limits.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.analysis.unbalance import grade_unbalance, synchronous_response
>>> from mancal.plot.unbalance import plot_runup
>>> s = mancal.load_system("prototype")
>>> res = synchronous_response(s, grade_unbalance(s, 6.3), np.linspace(30, 400, 40),
...                            gain=mancal.design(s, "pd2p").F)
>>> [p.suffix for p in plot_runup(res, "runup.png", title="prototype, G 6.3")]
['.png', '.svg']
"""
from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mancal.iso import DISPLACEMENT_ZONE_LIMITS
from mancal.plot.figures import new_figure, save_png_svg

if TYPE_CHECKING:
    from mancal.analysis.unbalance import SynchronousResponse

__all__ = ["plot_runup"]

_COLOURS = ("#d8f0d8", "#f4f0c8", "#f6dcc0", "#f2c4c4")


def plot_runup(result: "SynchronousResponse", path, *, title: str | None = None,
               baseline: "SynchronousResponse | None" = None) -> list[Path]:
    """Displacement at the bearings (with the zones) and control currents over speed.

    Parameters
    ----------
    result : SynchronousResponse
        The response drawn (with a notch, when ``baseline`` is the loop without it).
    path : str or Path
        Output file; written as ``.png`` and ``.svg`` beside each other.
    title : str, optional
        The figure's title.
    baseline : SynchronousResponse, optional
        The same loop without the notch, drawn dashed beside ``result`` (same speeds).

    Returns
    -------
    list of Path
        The files written.
    """
    rpm = result.speeds * 30 / math.pi
    c_um = 1e6 * result.clearance
    fig = new_figure((6.4, 5.6))
    ax, ax_i = fig.subplots(2, 1, sharex=True)
    amps = 1e6 * result.bearing_amplitude
    both = amps if baseline is None else np.concatenate([amps, 1e6 * baseline.bearing_amplitude])
    top = max(2.0 * float(both.max()), 0.7 * c_um)
    # a notch drives a response to rounding: the axis stops nine decades below the clearance
    bottom = max(min(0.5 * float(both[both > 0].min()) if np.any(both > 0) else c_um, 0.1 * c_um), 1e-9 * c_um)
    edges = (bottom, *(f * c_um for f in DISPLACEMENT_ZONE_LIMITS), top)
    for zone, lo, hi, colour in zip("ABCD", edges[:-1], edges[1:], _COLOURS):
        ax.axhspan(lo, hi, color=colour, zorder=0)
        if math.log10(hi / lo) < 0.25:   # too thin to hold a label on the log axis: the title gives the bounds
            continue
        ax.text(0.985, math.sqrt(lo * hi), f"zone {zone}", transform=ax.get_yaxis_transform(), ha="right",
                va="center", fontsize=6.5, color="0.35")
    tag = "" if baseline is None else f", {result.notch['mode'] if result.notch else 'with'} notch"
    for k, name in enumerate(result.names["bearings"]):
        line, = ax.semilogy(rpm, np.maximum(amps[:, k], bottom), lw=1.3,
                            label=f"bearing {name}{tag}: peak {amps[:, k].max():.3g} um")
        if baseline is not None:
            base = 1e6 * baseline.bearing_amplitude[:, k]
            ax.semilogy(rpm, base, lw=0.9, ls="--", color=line.get_color(),
                        label=f"bearing {name}, no notch: peak {base.max():.3g} um")
    if baseline is not None and 1e6 * result.peak_displacement < bottom:
        ax.text(0.5, 0.04, f"with the notch every orbit radius is at most {1e6 * result.peak_displacement:.2g} um, "
                "below the axis", transform=ax.transAxes, ha="center", fontsize=7, color="0.25")
    ax.set_ylim(bottom, top)
    ax.set_ylabel("orbit radius at the bearing (um)")
    bounds = ", ".join(f"{z} < {f * c_um:.4g}" for z, f in zip("ABC", DISPLACEMENT_ZONE_LIMITS))
    ax.set_title(f"ISO 14839-2 zones, C_min = {c_um:.4g} um: {bounds} um, D above; worst zone {result.worst_zone}",
                 fontsize=8)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7 if baseline is None else 6, loc="upper left")
    cur = np.abs(result.current)
    both_i = cur if baseline is None else np.concatenate([cur, np.abs(baseline.current)])
    positive = both_i[both_i > 0]
    low = 0.5 * float(positive.min()) if positive.size else 1e-3 * result.current_limit
    low = max(min(low, 0.1 * result.current_limit), 1e-9 * result.current_limit)
    for k, name in enumerate(result.names["currents"]):
        line, = ax_i.semilogy(rpm, np.maximum(cur[:, k], low), lw=1.1,
                              label=f"{name}{tag}: peak {cur[:, k].max():.3g} A")
        if baseline is not None:
            base_i = np.abs(baseline.current[:, k])
            ax_i.semilogy(rpm, base_i, lw=0.8, ls="--", color=line.get_color(),
                          label=f"{name}, no notch: peak {base_i.max():.3g} A")
    if baseline is not None and result.peak_current < low:
        ax_i.text(0.5, 0.04, f"with the notch every current is at most {result.peak_current:.2g} A, below the axis",
                  transform=ax_i.transAxes, ha="center", fontsize=7, color="0.25")
    ax_i.axhline(result.current_limit, color="#b03030", ls="--", lw=1.0,
                 label=f"current limit {result.current_limit:.3g} A")
    peak = result.peak_current if baseline is None else max(result.peak_current, baseline.peak_current)
    ax_i.set_ylim(low, 2.0 * max(peak, result.current_limit))
    ax_i.set_xlabel("speed (rpm)")
    ax_i.set_ylabel("control current amplitude (A)")
    ax_i.set_xlim(rpm[0], rpm[-1])
    ax_i.grid(True, lw=0.3)
    ax_i.legend(fontsize=7 if baseline is None else 5.5, loc="upper left", ncol=1 if baseline is None else 2)
    if title:
        fig.suptitle(textwrap.fill(title, 70), fontsize=9)
    fig.tight_layout()
    return save_png_svg(fig, path)
