"""Figure of :func:`mancal.analysis.margins.stability_margins`: input sensitivities with the ISO zones.

Examples
--------
>>> import mancal
>>> from mancal.plot.margins import plot_sensitivities
>>> acad = mancal.load_system("academic")
>>> res = mancal.stability_margins(acad, mancal.design(acad, "pd2p").F)
>>> [p.suffix for p in plot_sensitivities({"pd2p": res}, "s.png", physical=False)]
['.png', '.svg']
"""
from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.plot.figures import new_figure, save_png_svg

if TYPE_CHECKING:
    from mancal.analysis.margins import MarginsResult

__all__ = ["plot_sensitivities", "channel_label"]

# ISO 14839-3 zones of the peak sensitivity (linear magnitude upper limits) and their colours.
_BANDS = (("A", 0.0, 3.0, "#d8f0d8"), ("B", 3.0, 4.0, "#f4f0c8"), ("C", 4.0, 5.0, "#f6dcc0"),
          ("D", 5.0, 1e3, "#f2c4c4"))
_Y_RANGE = (-30.0, 20.0)


def channel_label(name: str, peak: float, zone: str) -> str:
    """Legend entry of one channel: its peak and its ISO zone, spelled out.

    "zone A", not "(A)", which next to a current channel would read as amperes.

    Examples
    --------
    >>> channel_label("a.u_x", 1.0049, "A")
    'a.u_x: peak 1.00, zone A'
    """
    return f"{name}: peak {peak:.2f}, zone {zone}"


def plot_sensitivities(results: "Mapping[str, MarginsResult]", path, *,
                       channel_names: Sequence[str] | None = None, title: str | None = None,
                       physical: bool = True) -> list[Path]:
    """Sensitivity magnitudes against frequency with the ISO 14839-3 zone bands.

    One panel per design: the SISO ``|S_kk|`` of each channel and the MIMO ``sigma_max(S)``.
    Each legend entry gives the channel's peak and its zone, written "zone A" (not "(A)",
    which would read as amperes).

    Parameters
    ----------
    results : mapping design name -> MarginsResult
    path : str or Path
        Output file; written as ``.png`` and ``.svg`` beside each other.
    channel_names : sequence of str, optional
    title : str, optional
    physical : bool
        True (a motor-bearing, time in s): frequency in Hz. False (a dimensionless system):
        the angular frequency ``omega`` in the system's own time unit, without a unit.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ArgumentError
        ``results`` is empty.

    Examples
    --------
    >>> plot_sensitivities({}, "none.png")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: results is empty: nothing to plot
    """
    if not results:
        raise ArgumentError("results is empty: nothing to plot")
    names = list(results)
    fig = new_figure((4.6 * len(names), 3.8))
    axes = fig.subplots(1, len(names), sharey=True, squeeze=False)[0]
    for ax, name in zip(axes, names):
        r = results[name]
        f = r.frequencies / (2 * math.pi) if physical else r.frequencies
        for label, lo, hi, color in _BANDS:
            lo_db, hi_db = 20 * math.log10(max(lo, 1e-3)), 20 * math.log10(hi)
            ax.axhspan(lo_db, hi_db, color=color, zorder=0)
            # label each band at its middle (within the drawn range), at the right-hand edge
            mid = 0.5 * (max(lo_db, _Y_RANGE[0]) + min(hi_db, _Y_RANGE[1]))
            ax.text(0.985, mid, f"zone {label}", transform=ax.get_yaxis_transform(), ha="right",
                    va="center", fontsize=6.5, color="0.35")
        labels = channel_names or [f"u{k + 1}" for k in range(r.siso_magnitude.shape[1])]
        for k in range(r.siso_magnitude.shape[1]):
            ax.semilogx(f, 20 * np.log10(r.siso_magnitude[:, k]), lw=1.2,
                        label=channel_label(labels[k], r.loops[k].sensitivity_peak, r.loops[k].zone))
        ax.semilogx(f, 20 * np.log10(r.mimo_magnitude), "k--", lw=1.0,
                    label=f"MIMO $\\sigma_{{max}}$: peak {r.mimo_sensitivity_peak:.2f}")
        ax.set_ylim(*_Y_RANGE)
        ax.set_xlim(f[0], f[-1])
        ax.set_title(name)
        ax.set_xlabel("frequency (Hz)" if physical else "angular frequency ω")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_ylabel("input sensitivity |S| (dB)")
    if title:
        # Wrapped to the figure's width: one panel is narrower than a long gain-source title
        # (about 11 characters of 9-point text per inch).
        width_in = fig.get_size_inches()[0]
        fig.suptitle(textwrap.fill(title, max(20, int(11 * width_in))), fontsize=9)
    fig.tight_layout()
    return save_png_svg(fig, path)
