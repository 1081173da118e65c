"""Figure of :func:`mancal.simulation.simulate.simulate` results: responses on several models.

Examples
--------
>>> import numpy as np
>>> import mancal
>>> from mancal.plot.simulation import plot_responses
>>> acad = mancal.load_system("academic")
>>> res = mancal.simulate(acad, mancal.design(acad, "lqr").F, 1e-4 * np.eye(4)[0], 8.0)
>>> [p.suffix for p in plot_responses({"lqr": {"lti": res}}, "r.png", physical=False)]
['.png', '.svg']
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.plot.figures import new_figure, save_png_svg
from mancal.plot.states import state_label

if TYPE_CHECKING:
    from mancal.simulation.simulate import SimulationResult

__all__ = ["plot_responses"]

_STYLES = {"lti": dict(color="k", lw=1.6), "ltp": dict(color="tab:blue", lw=1.0),
           "nonlinear": dict(color="tab:red", lw=1.0, ls="--")}


def _current_panel(ax, results: Mapping, bias_current: float | None, input_names: Sequence[str] | None,
                   t_scale: float, physical: bool) -> None:
    """Per model its input with the largest peak, against ``+-I_0`` (where a coil amplitude reaches 0)."""
    for model, res in results.items():
        u = np.asarray(res.u)
        k = int(np.nanargmax(np.nanmax(np.abs(u), axis=0)))
        name = input_names[k] if input_names is not None and k < len(input_names) else f"u{k + 1}"
        ax.plot(t_scale * res.t, u[:, k], label=f"{model}: {name}", **_STYLES.get(model, {}))
    if bias_current is not None:
        for sign in (-1, 1):
            ax.axhline(sign * bias_current, color="tab:orange", lw=0.8, ls="--",
                       label=f"±I_0 = ±{bias_current:g} A" if sign > 0 else None)
    ax.set_ylabel("command u (A)" if physical else "u")


def plot_responses(responses: "Mapping[str, Mapping[str, SimulationResult]]", path, *,
                   states: Sequence[int] = (0, 1), title: str | None = None,
                   gap: float | None = None, physical: bool | None = None,
                   state_names: Sequence[str] | None = None, bias_current: float | None = None,
                   input_names: Sequence[str] | None = None) -> list[Path]:
    """Responses of designs on several models, overlaid per design, with their coil currents.

    Parameters
    ----------
    responses : mapping design name -> (mapping model name -> SimulationResult)
        One row of panels per design: one per state, then the commands; the models overlaid.
        Any result with ``t``, ``x``, ``u`` and ``events`` will do (e.g. a
        :class:`mancal.simulation.realistic.RealisticResult`).
    path : str or Path
        Written as ``.png`` and ``.svg``.
    states : sequence of int
        0-based state indices (default: the first two, ``x_c`` and ``x_d`` of the thesis).
    title : str, optional
    gap : float, optional
        Draw ``+-gap`` (m) as dashed lines when a response comes within half of it (the
        contact limit; for sensor displacements only indicative: contact is tested at the
        bearings).
    physical : bool, optional
        True: a motor-bearing, time in ms, displacements in µm (velocities in µm/s) and
        commands in A. False: a dimensionless system, no units. Default: True when ``gap``
        is given (only a motor-bearing has one), else False.
    state_names : sequence of str, optional
        Names of all states (e.g. ``x_c``); default ``x1, x2, ...``.
    bias_current : float, optional
        ``I_0`` (A): the commands panel draws ``+-I_0``, where a coil amplitude ``I_0 -+ u_k``
        reaches zero.
    input_names : sequence of str, optional
        Names of the inputs (e.g. ``a.u_x``); default ``u1, u2, ...``.

    Returns
    -------
    list of Path

    Raises
    ------
    ArgumentError
        ``responses`` is empty.

    Examples
    --------
    >>> plot_responses({}, "none.png")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: responses is empty: nothing to plot
    """
    if not responses:
        raise ArgumentError("responses is empty: nothing to plot")
    physical = (gap is not None) if physical is None else bool(physical)
    t_scale, x_scale = (1e3, 1e6) if physical else (1.0, 1.0)
    rows = list(responses)
    cols = len(states) + 1
    fig = new_figure((4.6 * cols, 2.7 * len(rows)))
    axes = fig.subplots(len(rows), cols, squeeze=False, sharex="row")
    for r, design in enumerate(rows):
        half = next(iter(responses[design].values())).x.shape[1] // 2
        for c, s in enumerate(states):
            ax = axes[r][c]
            for model, res in responses[design].items():
                lab = model
                if res.events:
                    e = res.events[0]
                    when = f"{t_scale * e.time:.2f} ms" if physical else f"t = {e.time:.3g}"
                    lab += f" ({e.kind} at {when})"
                ax.plot(t_scale * res.t, x_scale * res.x[:, s], label=lab, **_STYLES.get(model, {}))
                for e in res.events:
                    ax.axvline(t_scale * e.time, color=_STYLES.get(model, {}).get("color", "0.5"), lw=0.6, ls=":")
            peak = max(float(np.max(np.abs(res.x[:, s]))) for res in responses[design].values())
            if gap is not None and s < half and peak > 0.5 * gap:
                for sign in (-1, 1):
                    ax.axhline(sign * x_scale * gap, color="0.6", lw=0.6, ls="--")
            label = state_label(state_names, s, physical, velocity=s >= half)
            ax.set_title(f"{design}: {label.split(' (')[0]}", fontsize=9)
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=7)
        ax = axes[r][-1]
        _current_panel(ax, responses[design], bias_current, input_names, t_scale, physical)
        ax.set_title(f"{design}: command of the largest coil current", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
        for c in range(cols):
            axes[r][c].set_xlabel("t (ms)" if physical else "t")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_png_svg(fig, path)
