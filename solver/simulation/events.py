"""The events of a closed-loop run: the limit channels watched, their margins and records.

A run of :mod:`mancal.simulation` watches one margin per channel (:func:`limit_margins`):
contact at each bearing (radial) or bearing coordinate (axis), and each coil's current
amplitude reaching zero; a channel's zero crossing is an :class:`~mancal.simulation.closed_loop.Event`
(:func:`event_at`), and :func:`terminal_kinds` says which kinds stop the run. The limits
themselves (:class:`~mancal.simulation.closed_loop.Limits`) live in
:mod:`mancal.simulation.closed_loop`.

Examples
--------
>>> import numpy as np
>>> from mancal.simulation.closed_loop import Limits
>>> from mancal.simulation.events import limit_margins
>>> g, labels = limit_margins(Limits(4e-4, 1.0, np.eye(4)), np.zeros(8), np.zeros((4, 8)))
>>> g.shape, labels[0]
((6,), ('contact', 0))
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.simulation.closed_loop import (EVENT_KINDS, Event, Limits, bearing_displacements, contact_margin,
                                           current_margin)

__all__ = ["contact_value", "contact_channel_name", "limit_margins", "event_at", "initial_events", "terminal_kinds"]


def contact_value(limits: Limits, x, j: int) -> float:
    """The displacement (m) that contact channel ``j`` tests: radial ``r_j`` or axis ``z_B,j``.

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    x : array_like, shape (n,)
        A state (m, m/s).
    j : int
        The contact channel (a bearing for radial contact, a coordinate for axis contact).

    Returns
    -------
    float
        The displacement (m).

    Examples
    --------
    >>> import numpy as np
    >>> lim = Limits(4e-4, 1.0, np.eye(4))
    >>> contact_value(lim, [3e-4, 0, 4e-4, 0, 0, 0, 0, 0], 0)
    0.0005
    """
    zB = bearing_displacements(limits, x)
    if limits.contact == "axis":
        return float(zB[j])
    half = zB.shape[-1] // 2
    return float(math.hypot(zB[j], zB[half + j]))


def contact_channel_name(limits: Limits, channel: int) -> str:
    """What contact channel ``channel`` tests: ``"bearing a"`` (radial) or ``"x_a"`` (axis).

    Bearings are lettered from ``a`` (the lower) as in ``z_B = [x_a, x_b, y_a, y_b]``.

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    channel : int
        The contact channel.

    Returns
    -------
    str
        ``"bearing a"``, ``"bearing b"``, ... (radial) or ``"x_a"``, ``"y_b"``, ... (axis).

    Examples
    --------
    >>> import numpy as np
    >>> radial, axis = Limits(4e-4, 1.0, np.eye(4)), Limits(4e-4, 1.0, np.eye(4), "axis")
    >>> contact_channel_name(radial, 1), contact_channel_name(axis, 2)
    ('bearing b', 'y_a')
    """
    half = limits.sensor_to_bearing.shape[0] // 2
    letters = "abcdefghijklmnopqrstuvwxyz"
    if limits.contact == "axis":
        return f"{'xy'[channel // half]}_{letters[channel % half]}"
    return f"bearing {letters[channel]}"


def limit_margins(limits: Limits, x, F) -> tuple[np.ndarray, tuple[tuple[str, int], ...]]:
    """All event margins of states ``x``: contact channels, then current channels.

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    x : array_like, shape (..., n)
        States (m, m/s).
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).

    Returns
    -------
    margins : ndarray, shape (..., J)
        :func:`contact_margin` (m) then :func:`current_margin` (A); negative means violated.
    labels : tuple of (kind, channel)
        One per column, ``kind`` in :data:`EVENT_KINDS`.

    Examples
    --------
    >>> import numpy as np
    >>> g, labels = limit_margins(Limits(4e-4, 1.0, np.eye(4)), np.zeros(8), np.zeros((4, 8)))
    >>> g.shape, labels[0], labels[-1]
    ((6,), ('contact', 0), ('current', 3))
    """
    x = np.asarray(x, dtype=float)
    c = contact_margin(limits, x)
    i = current_margin(limits, x @ np.asarray(F, dtype=float).T)
    labels = tuple(("contact", j) for j in range(c.shape[-1])) + tuple(("current", k) for k in range(i.shape[-1]))
    return np.concatenate([c, i], axis=-1), labels


def event_at(limits: Limits, F, kind: str, channel: int, time: float, x) -> Event:
    """The :class:`Event` record of channel ``(kind, channel)`` at state ``x`` (value in m or A).

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    kind : {"contact", "current"}
        The event kind.
    channel : int
        The contact channel or the input.
    time : float
        When it happens (s).
    x : array_like, shape (n,)
        The state then (m, m/s).

    Returns
    -------
    Event
        The kind, the channel, the time (s) and the tested value (m for contact, the command
        ``u_k`` in A for current).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.zeros((4, 8)); F[1, 0] = -2e4
    >>> event_at(Limits(4e-4, 1.0, np.eye(4)), F, "current", 1, 0.5, 1e-4 * np.eye(8)[0]).value
    -2.0
    """
    x = np.asarray(x, dtype=float)
    value = contact_value(limits, x, channel) if kind == "contact" else float(np.asarray(F)[channel] @ x)
    return Event(kind, float(time), int(channel), value)


def initial_events(limits: Limits, F, x0) -> list[Event]:
    """Limits already violated at ``t = 0`` (no crossing to locate), contact first.

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    x0 : array_like, shape (n,)
        The initial state (m, m/s).

    Returns
    -------
    list of Event
        One per violated channel at ``t = 0``, contact channels first.

    Examples
    --------
    >>> import numpy as np
    >>> [e.kind for e in initial_events(Limits(4e-4, 1.0, np.eye(4)), np.zeros((4, 8)), 5e-4 * np.eye(8)[0])]
    ['contact']
    """
    g, labels = limit_margins(limits, x0, F)
    return [event_at(limits, F, kind, ch, 0.0, x0) for (kind, ch), gi in zip(labels, g) if gi <= 0]


def terminal_kinds(terminal: bool | Sequence[str]) -> frozenset:
    """The event kinds that end a run: ``True`` all, ``False`` none, or the kinds named.

    Parameters
    ----------
    terminal : bool or sequence of {"contact", "current"}
        As :func:`mancal.simulation.simulate.simulate` takes it.

    Returns
    -------
    frozenset of str
        The terminal kinds.

    Raises
    ------
    ArgumentError
        An unknown kind.

    Examples
    --------
    >>> sorted(terminal_kinds(True)), sorted(terminal_kinds(("contact",)))
    (['contact', 'current'], ['contact'])
    """
    if isinstance(terminal, (bool, np.bool_)):
        return frozenset(EVENT_KINDS) if terminal else frozenset()
    if isinstance(terminal, str):
        terminal = (terminal,)
    stops = frozenset(terminal)
    if not stops <= set(EVENT_KINDS):
        raise ArgumentError(f"terminal must be a bool or a subset of ('contact', 'current'), got {terminal!r}")
    return stops
