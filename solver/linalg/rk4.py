"""The classical fourth-order Runge-Kutta step, for NumPy arrays and CasADi expressions alike.

One step of ``y' = f(t, y)`` uses only ``+`` and ``*`` on ``y`` and on what ``f`` returns, so
the same function advances a batch of NumPy states (the region of attraction) and builds a
CasADi expression graph (the multiple-shooting transcription of the optimal-control bound).

Examples
--------
>>> import math
>>> from mancal.linalg.rk4 import rk4_step
>>> y, stages = rk4_step(lambda t, y: -y, 0.0, 1.0, 0.1)
>>> abs(y - math.exp(-0.1)) < 1e-7, len(stages)
(True, 4)
"""
from __future__ import annotations

from typing import Any, Callable

__all__ = ["rk4_step"]


def rk4_step(f: Callable[[Any, Any], Any], t: Any, y: Any, h: Any) -> tuple[Any, tuple[Any, Any, Any, Any]]:
    """Advance ``y' = f(t, y)`` by one classical Runge-Kutta step of length ``h``.

    Parameters
    ----------
    f : callable
        ``f(t, y)``, returning what ``y`` is (an array of ``y``'s shape, or a CasADi expression).
    t : float or CasADi expression
        Time at the start of the step (s).
    y : ndarray, shape (..., n), or CasADi expression
        State at ``t``; a NumPy array may carry leading batch axes that ``f`` broadcasts over.
    h : float
        Step length (s).

    Returns
    -------
    y_next : same type as ``y``
        The state at ``t + h``, fourth-order accurate.
    stages : tuple of 4
        The points where ``f`` was evaluated, ``y``, ``y + h/2 k1``, ``y + h/2 k2``,
        ``y + h k3`` (at ``t``, ``t + h/2``, ``t + h/2``, ``t + h``): Simpson's weights 1, 2, 2, 1
        on a running cost evaluated there integrate it with the step.

    Examples
    --------
    >>> import numpy as np
    >>> y, _ = rk4_step(lambda t, y: np.array([y[1], -y[0]]), 0.0, np.array([1.0, 0.0]), 0.01)
    >>> bool(abs(y[0] - np.cos(0.01)) < 1e-10)
    True
    """
    k1 = f(t, y)
    y2 = y + (0.5 * h) * k1
    k2 = f(t + 0.5 * h, y2)
    y3 = y + (0.5 * h) * k2
    k3 = f(t + 0.5 * h, y3)
    y4 = y + h * k3
    k4 = f(t + h, y4)
    return y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4), (y, y2, y3, y4)
