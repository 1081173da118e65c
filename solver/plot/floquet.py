"""Figure of :func:`mancal.analysis.floquet_sweep.floquet_sweep`: multipliers and amplification against ``w``.

Examples
--------
>>> import mancal
>>> from mancal.plot.floquet import plot_multipliers
>>> proto = mancal.load_system("prototype")
>>> F = mancal.design(proto, "lqr").F
>>> sweep = mancal.floquet_sweep(proto, F, count=4)
>>> [p.suffix for p in plot_multipliers({"lqr": sweep}, "mu.png")]
['.png', '.svg']
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

from mancal.errors import ArgumentError
from mancal.plot.figures import new_figure, save_png_svg

if TYPE_CHECKING:
    from mancal.analysis.floquet_sweep import FloquetSweep

__all__ = ["plot_multipliers"]


def plot_multipliers(sweeps: "Mapping[str, FloquetSweep]", path, *, title: str | None = None) -> list[Path]:
    """Largest Floquet multiplier modulus and within-period amplification against ``w``.

    The electrical frequency is drawn in Hz (``w / 2 pi``); the dotted line of each design is
    its critical frequency (:attr:`FloquetSweep.critical_w`), the dashed grey line the
    system's nominal ``w``.

    Parameters
    ----------
    sweeps : mapping design name -> FloquetSweep
    path : str or Path
        Written as ``.png`` and ``.svg``.
    title : str, optional

    Returns
    -------
    list of Path

    Raises
    ------
    ArgumentError
        ``sweeps`` is empty.

    Examples
    --------
    >>> plot_multipliers({}, "none.png")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: sweeps is empty: nothing to plot
    """
    if not sweeps:
        raise ArgumentError("sweeps is empty: nothing to plot")
    fig = new_figure((11, 4))
    ax1, ax2 = fig.subplots(1, 2)
    for name, sw in sweeps.items():
        f = sw.w / (2 * math.pi)
        line, = ax1.loglog(f, sw.max_abs_multiplier, lw=1.3, label=name)
        ax2.loglog(f, sw.max_amplification, lw=1.3, color=line.get_color(), label=name)
        if math.isfinite(sw.critical_w):
            for ax in (ax1, ax2):
                ax.axvline(sw.critical_w / (2 * math.pi), color=line.get_color(), lw=0.8, ls=":",
                           label=f"{name}: critical w ({sw.critical_w / (2 * math.pi):.1f} Hz)"
                           if ax is ax2 else None)
    any_sw = next(iter(sweeps.values()))
    for ax in (ax1, ax2):
        ax.axvline(any_sw.nominal_w / (2 * math.pi), color="0.3", lw=0.8, ls="--",
                   label=f"nominal w ({any_sw.nominal_w / (2 * math.pi):.0f} Hz)")
        ax.set_xlabel("electrical frequency w/2π (Hz)")
        ax.grid(True, which="both", lw=0.3)
    ax1.axhline(1.0, color="k", lw=0.8)
    ax1.set_ylabel("max |Floquet multiplier|")
    ax1.legend(fontsize=8)
    if math.isfinite(any_sw.threshold):
        ax2.axhline(any_sw.threshold, color="k", lw=0.8, label=f"threshold {any_sw.threshold:.2f}")
    ax2.set_ylabel("max amplification within a period")
    ax2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_png_svg(fig, path)
