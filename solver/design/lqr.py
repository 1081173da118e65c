"""Centralized LQR (SPEC section 5.1): ``F_c = -R^-1 B' P`` with ``P`` the stabilizing CARE solution.

Sign convention: ``u = F x`` throughout this package, so ``F_c = -K`` for python-control's
``K`` (``u = -K x``). SPEC 8.1 item 5: the thesis prints ``-B' R^-1 P``, equal to
``-R^-1 B' P`` only when ``R = I`` (as in both of its examples); this module uses the correct
``-R^-1 B' P``.
"""
from __future__ import annotations

import numpy as np

from mancal.design.cost import check_x0, system_matrices
from mancal.linalg.lyapunov import care, care_residual
from mancal.design.results import Design, design_from_gain

__all__ = ["lqr_gain", "lqr"]


def lqr_gain(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Optimal full state feedback.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n)
    R : array_like, shape (m, m)

    Returns
    -------
    F : ndarray, shape (m, n)
        ``u = F x``, ``F = -R^-1 B' P``.
    P : ndarray, shape (n, n)
        Stabilizing solution of ``A'P + PA - P B R^-1 B' P + Q = 0``.

    Raises
    ------
    ValueError, NotStabilizableError, UnstableError
        See :func:`mancal.linalg.lyapunov.care`.
    """
    A, B, Q, R = system_matrices((A, B, Q, R))
    P = care(A, B, Q, R)
    F = -np.linalg.solve(R, B.T @ P)
    return F, P


def lqr(system, x0=None) -> Design:
    """Centralized LQR design of a system.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
    x0 : array_like, shape (n,), optional
        If given, ``cost_x0 = x0' P x0`` is reported (the gain does not depend on it).

    Returns
    -------
    Design
        ``law="lqr"``, ``method="riccati"``, ``iterations=0``, ``converged=True``. Its ``P`` is
        the Lyapunov cost matrix of ``F_c``, equal to the Riccati solution up to rounding.
    """
    A, B, Q, R = system_matrices(system)
    if x0 is not None:
        check_x0(x0, A.shape[0])
    F, P = lqr_gain(A, B, Q, R)
    res = care_residual(A, B, Q, R, P)
    d = design_from_gain(system, F, law="lqr", x0=x0, iterations=0, converged=True, method="riccati",
                         message=f"Riccati solution, relative residual {res:.2e}")
    if not d.stabilizing:  # care() already checked this; keep the invariant explicit
        raise RuntimeError("LQR gain does not stabilize although the Riccati check passed")
    return d
