"""Centralized LQR (SPEC section 5.1): ``F_c = -R^-1 B' P`` with ``P`` the stabilizing CARE solution.

Sign convention: ``u = F x`` throughout this package, so ``F_c = -K`` for python-control's
``K`` (``u = -K x``). SPEC 8.1 item 5: the thesis prints ``-B' R^-1 P``, equal to
``-R^-1 B' P`` only when ``R = I`` (as in both of its examples); this module uses the correct
``-R^-1 B' P``.

Accuracy. ``P`` comes from :func:`mancal.linalg.riccati.care` (Schur method, then
Newton-Kleinman refinement with compensated residuals), and every cost is the Lyapunov cost
of the returned gain, solved with refinement. :func:`lqr` states in its message the
optimal cost ``tr(P)/n`` with its estimated accuracy
(:func:`mancal.linalg.riccati.care_cost`), the accuracy of the gain's own cost
(:func:`mancal.linalg.lyapunov.gain_cost`, which forms ``A + B F`` and ``Q + F'RF`` without
rounding) and, where it exceeds those accuracies, how much the rounded gain's cost exceeds the
optimum.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.laws.cost import check_x0, system_matrices
from mancal.linalg.lyapunov import gain_cost
from mancal.linalg.riccati import care, care_cost, care_residual
from mancal.laws.results import Design, design_from_gain

__all__ = ["lqr_gain", "lqr"]


def lqr_gain(A: Any, B: Any, Q: Any, R: Any) -> tuple[np.ndarray, np.ndarray]:
    """Optimal full state feedback ``u = F x`` for ``x' = A x + B u``, cost ``int x'Qx + u'Ru dt``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (1/s).
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.

    Returns
    -------
    F : ndarray, shape (m, n)
        ``u = F x``, ``F = -R^-1 B' P`` (python-control's ``K`` is ``-F``).
    P : ndarray, shape (n, n)
        Stabilizing solution of ``A'P + PA - P B R^-1 B' P + Q = 0``; the optimal cost from
        ``x0`` is ``x0' P x0``.

    Raises
    ------
    ArgumentError
        Bad shapes, non-finite entries, non-symmetric or indefinite weights.
    NotStabilizableError
        An unstable mode of ``A`` is uncontrollable.
    UnstableError
        No stabilizing Riccati solution (e.g. ``(Q, A)`` has an unobservable mode on the
        imaginary axis).
    RiccatiResidualError
        The solution stays inaccurate after refinement (see
        :func:`mancal.linalg.riccati.care`).

    Examples
    --------
    The double integrator ``q'' = u`` with ``Q = I``, ``R = 1``: ``F = -[1, sqrt(3)]``.

    >>> import numpy as np
    >>> import mancal
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> F, P = mancal.lqr_gain(A, B, np.eye(2), np.eye(1))
    >>> np.round(F, 6)
    array([[-1.      , -1.732051]])
    >>> bool(np.all(np.linalg.eigvals(A + B @ F).real < 0))
    True

    The academic system of the thesis (Ex. 5.1):

    >>> acad = mancal.load_system("academic")
    >>> F, P = mancal.lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    >>> round(float(np.trace(P)) / 4, 4)
    3.1307
    """
    A, B, Q, R = system_matrices((A, B, Q, R))
    P = care(A, B, Q, R)
    F = -np.linalg.solve(R, B.T @ P)
    return F, P


def _accuracy_note(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, F: np.ndarray,
                   P: np.ndarray) -> str:
    """The optimal cost tr(P)/n with its accuracy, and the rounded gain's excess over it."""
    n = A.shape[0]
    W = np.eye(n) / n
    star = care_cost(A, B, Q, R, P, W)
    own = gain_cost(A, B, Q, R, F, W)
    accuracy = star.rel_error + own.rel_error
    note = (f"optimal cost tr(P)/n = {star.value:.12g} (estimated relative accuracy {star.rel_error:.1e}); "
            f"the gain's cost is accurate to {own.rel_error:.1e}")
    excess = (own.value - star.value) / star.value
    if abs(excess) > accuracy:
        note += f" and exceeds the optimum by {excess:.2e} relative (the rounding of F to double precision)"
    return note


def lqr(system: Any, x0: Any = None) -> Design:
    """Centralized LQR design of a system.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    x0 : array_like, shape (n,), optional
        If given, ``cost_x0 = x0' P x0`` is reported (the gain does not depend on it).

    Returns
    -------
    Design
        ``law="lqr"``, ``method="riccati"``, ``iterations=0``, ``converged=True``. Its ``P`` is
        the Lyapunov cost matrix of ``F_c``, equal to the Riccati solution up to rounding. The
        message gives the Riccati residual, the optimal cost ``tr(P)/n`` with its estimated
        accuracy and the accuracy of the gain's own cost.

    Raises
    ------
    ArgumentError, NotStabilizableError, UnstableError, RiccatiResidualError
        As :func:`lqr_gain`.

    Examples
    --------
    >>> import mancal
    >>> d = mancal.design(mancal.load_system("academic"), "lqr")
    >>> d.law, d.stabilizing, round(d.cost_trace, 4)
    ('lqr', True, 3.1307)
    """
    A, B, Q, R = system_matrices(system)
    if x0 is not None:
        check_x0(x0, A.shape[0])
    F, P = lqr_gain(A, B, Q, R)
    res = care_residual(A, B, Q, R, P)
    d = design_from_gain(system, F, law="lqr", x0=x0, iterations=0, converged=True, method="riccati",
                         message=f"Riccati solution, relative residual {res:.2e}; " + _accuracy_note(A, B, Q, R, F, P))
    if not d.stabilizing:  # care() already checked this; keep the invariant explicit
        raise RuntimeError("LQR gain does not stabilize although the Riccati check passed")
    return d
