"""Time-response figures of the report (thesis Figs. 7.1-7.8): states of one law, one state of all.

Units follow the system: a motor-bearing's responses are drawn in ms and µm, a dimensionless
system's (the academic one) without units.

Examples
--------
>>> import numpy as np
>>> from mancal.plot.states import plot_compare, plot_states
>>> t = np.linspace(0.0, 1.0, 11)
>>> x = np.stack([np.exp(-t), -t * np.exp(-t)], axis=1)
>>> [p.suffix for p in plot_states("s.png", t, x, "decay")]
['.png', '.svg']
>>> [p.name for p in plot_compare("c", t, {"a": x[:, 0], "b": x[:, 1]}, "two laws")]
['c.png', 'c.svg']
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from mancal.plot.figures import new_figure, save_png_svg

__all__ = ["plot_states", "plot_compare", "state_axis_labels", "state_label"]


def state_label(names: Sequence[str] | None, index: int, physical: bool, velocity: bool = False) -> str:
    """Name of state ``index`` (default ``x1, x2, ...``) with the unit the figures draw it in.

    A motor-bearing's displacements are drawn in µm and its velocities in µm/s; a
    dimensionless system's states have no unit.

    Examples
    --------
    >>> state_label(["x_c", "x_d"], 1, True), state_label(None, 4, True, velocity=True), state_label(None, 0, False)
    ('x_d (µm)', 'x5 (µm/s)', 'x1')
    """
    name = names[index] if names is not None and index < len(names) else f"x{index + 1}"
    if not physical:
        return name
    return f"{name} (µm/s)" if velocity else f"{name} (µm)"


def state_axis_labels(names: Sequence[str] | None, physical: bool, count: int = 2) -> list[str]:
    """Axis labels of the first ``count`` states: ``"x1 = x_c (µm)"`` or ``"x1"``.

    Examples
    --------
    >>> state_axis_labels(["x_c", "x_d"], True), state_axis_labels(None, False)
    (['x1 = x_c (µm)', 'x2 = x_d (µm)'], ['x1', 'x2'])
    """
    out = []
    for i in range(count):
        lab = f"x{i + 1}"
        if names is not None and i < len(names):
            lab += f" = {names[i]}"
        out.append(f"{lab} (µm)" if physical else lab)
    return out


def _scales(physical: bool) -> tuple[float, float, str]:
    return (1e3, 1e6, "t (ms)") if physical else (1.0, 1.0, "t")


def plot_states(path, t: np.ndarray, x: np.ndarray, title: str, *, physical: bool = False,
                names: Sequence[str] | None = None) -> list[Path]:
    """States 1 and 2 of one response, one panel each.

    Parameters
    ----------
    path : str or Path
        Written as ``.png`` and ``.svg``.
    t : ndarray, shape (N,)
        Times (s for a motor-bearing).
    x : ndarray, shape (N, n)
        States (m for a motor-bearing's displacements).
    title : str
    physical : bool
        Draw in ms and µm (True) or without units (False).
    names : sequence of str, optional
        State names (e.g. ``x_c``).

    Returns
    -------
    list of Path
    """
    ts, xs, tlabel = _scales(physical)
    labels = state_axis_labels(names, physical)
    fig = new_figure((6.4, 4.8))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, i, lab in zip(axes, (0, 1), labels):
        ax.plot(ts * t, xs * x[:, i], lw=1.2)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel(tlabel)
    fig.tight_layout()
    return save_png_svg(fig, path, dpi=110)


def plot_compare(path, t: np.ndarray, curves: Mapping[str, np.ndarray], title: str, *,
                 ylabel: str = "x1", physical: bool = False) -> list[Path]:
    """One state of several laws on one axis.

    Parameters
    ----------
    path : str or Path
        Written as ``.png`` and ``.svg``.
    t : ndarray, shape (N,)
    curves : mapping law -> ndarray, shape (N,)
    title, ylabel : str
    physical : bool
        Draw in ms and µm (True) or without units (False).

    Returns
    -------
    list of Path
    """
    ts, xs, tlabel = _scales(physical)
    fig = new_figure((6.4, 3.6))
    ax = fig.add_subplot()
    for label, y in curves.items():
        ax.plot(ts * t, xs * np.asarray(y), lw=1.2, label=label)
    ax.set_xlabel(tlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return save_png_svg(fig, path, dpi=110)
