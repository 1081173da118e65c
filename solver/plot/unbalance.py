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


def plot_runup(result: "SynchronousResponse", path, *, title: str | None = None) -> list[Path]:
    """Displacement at the bearings (with the zones) and control currents over speed.

    Parameters
    ----------
    result : SynchronousResponse
    path : str or Path
        Output file; written as ``.png`` and ``.svg`` beside each other.
    title : str, optional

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
    top = max(2.0 * float(amps.max()), 0.7 * c_um)
    bottom = max(min(0.5 * float(amps[amps > 0].min()) if np.any(amps > 0) else c_um, 0.1 * c_um), 1e-9 * c_um)
    edges = (bottom, *(f * c_um for f in DISPLACEMENT_ZONE_LIMITS), top)
    for zone, lo, hi, colour in zip("ABCD", edges[:-1], edges[1:], _COLOURS):
        ax.axhspan(lo, hi, color=colour, zorder=0)
        if math.log10(hi / lo) < 0.25:   # too thin to hold a label on the log axis: the title gives the bounds
            continue
        ax.text(0.985, math.sqrt(lo * hi), f"zone {zone}", transform=ax.get_yaxis_transform(), ha="right",
                va="center", fontsize=6.5, color="0.35")
    for k, name in enumerate(result.names["bearings"]):
        ax.semilogy(rpm, amps[:, k], lw=1.3, label=f"bearing {name}: peak {amps[:, k].max():.3g} um")
    ax.set_ylim(bottom, top)
    ax.set_ylabel("orbit radius at the bearing (um)")
    bounds = ", ".join(f"{z} < {f * c_um:.4g}" for z, f in zip("ABC", DISPLACEMENT_ZONE_LIMITS))
    ax.set_title(f"ISO 14839-2 zones, C_min = {c_um:.4g} um: {bounds} um, D above; worst zone {result.worst_zone}",
                 fontsize=8)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper left")
    cur = np.abs(result.current)
    for k, name in enumerate(result.names["currents"]):
        ax_i.semilogy(rpm, cur[:, k], lw=1.1, label=f"{name}: peak {cur[:, k].max():.3g} A")
    ax_i.axhline(result.current_limit, color="#b03030", ls="--", lw=1.0,
                 label=f"current limit {result.current_limit:.3g} A")
    positive = cur[cur > 0]
    low = 0.5 * float(positive.min()) if positive.size else 1e-3 * result.current_limit
    ax_i.set_ylim(min(low, 0.1 * result.current_limit), 2.0 * max(result.peak_current, result.current_limit))
    ax_i.set_xlabel("speed (rpm)")
    ax_i.set_ylabel("control current amplitude (A)")
    ax_i.set_xlim(rpm[0], rpm[-1])
    ax_i.grid(True, lw=0.3)
    ax_i.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(textwrap.fill(title, 70), fontsize=9)
    fig.tight_layout()
    return save_png_svg(fig, path)
