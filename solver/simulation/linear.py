"""Exact responses of a linear time-invariant closed loop given by its matrices (no ODE solver).

``x(t) = expm(A_F t) x0`` with ``A_F = A + B F`` on a uniform grid, by the exact LTI path of
:func:`mancal.simulation.exact.lti_propagation` (powers of the one-step propagator
``expm(A_F dt)``: exact up to rounding), which is what the thesis's figures of the averaged model
show. For a system, the time-periodic and nonlinear models, and limits watched as events, use
:func:`mancal.simulation.simulate.simulate`.

Examples
--------
>>> import numpy as np
>>> t, x = linear_response(np.array([[-1.0]]), np.array([[1.0]]), np.array([[-1.0]]),
...                        np.array([1.0]), 1.0, samples=3)
>>> t.tolist(), np.round(x[:, 0], 6).tolist()
([0.0, 0.5, 1.0], [1.0, 0.367879, 0.135335])
"""
from __future__ import annotations

import math

import numpy as np

from mancal.errors import ArgumentError
from mancal.simulation.exact import lti_propagation

__all__ = ["linear_response"]


def linear_response(A: np.ndarray, B: np.ndarray, F: np.ndarray, x0: np.ndarray, t_end: float,
                    samples: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """``x(t) = expm((A + B F) t) x0`` on ``samples`` uniform times in ``[0, t_end]``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Input matrix.
    F : ndarray, shape (m, n)
        State feedback ``u = F x``.
    x0 : ndarray, shape (n,)
        Initial state.
    t_end : float
        Final time (the system's time unit; s for a motor-bearing).
    samples : int
        Number of output times, at least 2.

    Returns
    -------
    t : ndarray, shape (samples,)
        The output times, from 0 to ``t_end``.
    x : ndarray, shape (samples, n)
        The state at each time.

    Raises
    ------
    ArgumentError
        Shapes that do not fit, a non-positive ``t_end`` or fewer than 2 samples.

    Examples
    --------
    A double integrator with PD feedback, from a unit displacement:

    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]]); B = np.array([[0.0], [1.0]])
    >>> t, x = linear_response(A, B, np.array([[-1.0, -2.0]]), np.array([1.0, 0.0]), 10.0)
    >>> x.shape, bool(abs(x[-1, 0] - 11 * np.exp(-10)) < 1e-12)
    ((2001, 2), True)
    """
    A, B, F = (np.asarray(M, dtype=float) for M in (A, B, F))
    x0 = np.asarray(x0, dtype=float).ravel()
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n or F.shape != (B.shape[1], n) or x0.shape != (n,):
        raise ArgumentError(f"shapes do not fit: A {A.shape}, B {B.shape}, F {F.shape}, x0 {x0.shape}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be a positive time, got {t_end!r}")
    if int(samples) < 2:
        raise ArgumentError(f"samples must be at least 2, got {samples!r}")
    t = np.linspace(0.0, float(t_end), int(samples))
    return t, lti_propagation(A + B @ F, x0[None, :], t).x[:, 0]
