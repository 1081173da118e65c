"""The quadratic cost of a static state feedback ``u = F x``.

For a stabilizing ``F`` (``A_F = A + B F`` Hurwitz) the cost from ``x0`` is
``J = int_0^inf (x'Qx + u'Ru) dt = x0' P x0`` with ``A_F' P + P A_F + Q + F'RF = 0``; the
``x0``-independent cost of SPEC section 5.3 Case II is ``tr(P)/n`` (the mean of ``x0' P x0``
over ``x0`` uniform on the unit sphere). For a non-stabilizing ``F`` the cost is infinite: the
Lyapunov equation may still have an (indefinite) solution, but it is not a cost, so it is never
returned as one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mancal.linalg.lyapunov import check_matrix, closed_loop_lyapunov, lyapunov_residual
from mancal.linalg.stability import is_hurwitz
from mancal.linalg.weights import check_weight
from mancal.errors import ArgumentError

__all__ = ["GainEvaluation", "evaluate_gain", "system_matrices", "check_x0", "check_tol", "check_max_iter"]


@dataclass(frozen=True)
class GainEvaluation:
    """Cost and spectrum of one gain.

    Attributes
    ----------
    F : ndarray, shape (m, n)
    eigenvalues : ndarray of complex, shape (n,)
        Of ``A + B F``.
    stabilizing : bool
        ``A + B F`` Hurwitz (see :func:`mancal.linalg.lyapunov.is_hurwitz`).
    P : ndarray, shape (n, n), or None
        Cost matrix; ``None`` when not stabilizing.
    cost_trace : float
        ``tr(P)/n``; ``inf`` when not stabilizing.
    cost_x0 : float or None
        ``x0' P x0`` when ``x0`` was given (``inf`` when not stabilizing), else ``None``.
    x0 : ndarray, shape (n,), or None
    residual : float
        Relative residual of the Lyapunov equation for ``P`` (``nan`` when not stabilizing).
    """

    F: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    stabilizing: bool
    P: np.ndarray | None = field(repr=False)
    cost_trace: float
    cost_x0: float | None
    x0: np.ndarray | None = field(repr=False)
    residual: float


def system_matrices(system) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, Q, R)`` of a :class:`mancal.model.systems.System` or of a 4-tuple, validated.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        A system (anything with ``A``, ``B``, ``Q``, ``R`` attributes) or the four matrices.

    Returns
    -------
    A : ndarray, shape (n, n)
        State matrix (1/s and 1/s^2 blocks for a motor-bearing).
    B : ndarray, shape (n, m)
        Input matrix.
    Q : ndarray, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : ndarray, shape (m, m)
        Input weight, symmetric positive definite.

    Raises
    ------
    ValueError
        Wrong shapes or non-finite entries, naming the matrix; ``Q`` not symmetric positive
        semidefinite or ``R`` not symmetric positive definite
        (:func:`mancal.linalg.weights.check_weight`).

    Examples
    --------
    >>> import mancal
    >>> A, B, Q, R = system_matrices(mancal.load_system("academic"))
    >>> A.shape, B.shape, Q.shape, R.shape
    ((4, 4), (4, 2), (4, 4), (2, 2))
    """
    if hasattr(system, "A") and hasattr(system, "B") and hasattr(system, "Q") and hasattr(system, "R"):
        A, B, Q, R = system.A, system.B, system.Q, system.R
    else:
        try:
            A, B, Q, R = system
        except (TypeError, ValueError):
            raise ArgumentError("system must be a System or a tuple (A, B, Q, R)") from None
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    Q = check_weight(check_matrix(Q, "Q", (n, n)), "Q")  # the package's one weight rule
    R = check_weight(check_matrix(R, "R", (B.shape[1], B.shape[1])), "R", definite=True)
    return A, B, Q, R


def check_x0(x0, n: int, name: str = "x0") -> np.ndarray:
    """Validate an initial state: real, finite, shape ``(n,)``, not zero.

    Parameters
    ----------
    x0 : array_like
        The initial state (m, m/s for a motor-bearing); any shape with ``n`` entries.
    n : int
        Number of states.
    name : str
        The name to give in the message (``--x0`` on the command line).

    Returns
    -------
    ndarray, shape (n,)
        ``x0`` as a flat float vector.

    Raises
    ------
    ArgumentError
        Not numbers, not ``n`` entries, non-finite entries, or the zero vector.

    Examples
    --------
    >>> check_x0([1e-4, 0, 0, 0], 4)
    array([0.0001, 0.    , 0.    , 0.    ])
    >>> check_x0([0, 0, 0, 0], 4)
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: x0 must not be the zero vector (the cost would be zero for every gain)
    """
    try:
        arr = np.asarray(x0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ArgumentError(f"{name} must be a vector of numbers") from None
    if arr.size != n:
        raise ArgumentError(f"{name} must have {n} entries (one per state), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} has non-finite entries")
    if not np.any(arr):
        raise ArgumentError(f"{name} must not be the zero vector (the cost would be zero for every gain)")
    return arr


def check_tol(tol, name: str = "tol") -> float:
    """Validate a stopping tolerance: a real number with ``0 < tol < 1``.

    Every tolerance of the designs is a relative stationarity or the size of a step, for
    which 1 or more would stop before any work is done (and report "converged"), so such a
    value is refused rather than obeyed.

    Parameters
    ----------
    tol : float
        The tolerance to check.
    name : str
        The name to give in the message (``--tol`` on the command line).

    Returns
    -------
    float
        ``tol`` as a float.

    Raises
    ------
    ArgumentError
        Not a real number, not finite, ``<= 0`` or ``>= 1``.

    Examples
    --------
    >>> check_tol(1e-10)
    1e-10
    >>> check_tol(1e9)
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: tol must be a positive number below 1, got 1e+09 (...)
    """
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating, np.integer)):
        raise ArgumentError(f"{name} must be a positive number below 1, got {tol!r}")
    value = float(tol)
    if not (math.isfinite(value) and value > 0):
        raise ArgumentError(f"{name} must be a positive number below 1, got {value:g}")
    if value >= 1:
        raise ArgumentError(f"{name} must be a positive number below 1, got {value:g} (it is a relative "
                            "stationarity or step size: 1 or more would stop before any iteration)")
    return value


def check_max_iter(max_iter, name: str = "max_iter") -> int:
    """Validate an iteration limit: a whole number ``>= 1``.

    Parameters
    ----------
    max_iter : int or float
        The limit; a float must be a whole number (``200.0``).
    name : str
        The name to give in the message (``--max-iter`` on the command line).

    Returns
    -------
    int
        ``max_iter`` as an int.

    Raises
    ------
    ArgumentError
        Not a whole number, or below 1.

    Examples
    --------
    >>> check_max_iter(200)
    200
    """
    integral = isinstance(max_iter, (int, np.integer)) or (
        isinstance(max_iter, (float, np.floating)) and math.isfinite(max_iter) and float(max_iter).is_integer())
    if isinstance(max_iter, bool) or not integral or int(max_iter) < 1:
        raise ArgumentError(f"{name} must be a positive integer, got {max_iter!r}")
    return int(max_iter)


def evaluate_gain(system, F, x0=None) -> GainEvaluation:
    """Closed-loop eigenvalues and cost of ``u = F x``.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    F : array_like, shape (m, n)
        The gain of ``u = F x`` (input units per state unit).
    x0 : array_like, shape (n,), optional
        Initial state, for ``cost_x0``.

    Returns
    -------
    GainEvaluation
        ``eigenvalues`` of ``A + B F`` (1/s), ``stabilizing``, the cost matrix ``P`` (cost
        units per squared state unit, ``None`` when not stabilizing), ``cost_trace = tr(P)/n``
        and ``cost_x0 = x0' P x0`` (``inf`` when not stabilizing).

    Raises
    ------
    ArgumentError
        Wrong shapes or non-finite entries, naming the matrix.

    Examples
    --------
    >>> import mancal
    >>> system = mancal.load_system("academic")
    >>> F = [[-4.0, 0.0, -4.5, 0.0], [0.0, -4.0, 0.0, -4.5]]
    >>> e = mancal.evaluate_gain(system, F, x0=[1e-4, 0, 0, 0])
    >>> e.stabilizing, e.P.shape, e.cost_x0 > 0
    (True, (4, 4), True)
    >>> mancal.evaluate_gain(system, [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]).cost_trace
    inf
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    F = check_matrix(F, "F", (m, n))
    x0v = None if x0 is None else check_x0(x0, n)
    AF = A + B @ F
    eigs = np.linalg.eigvals(AF)
    if not is_hurwitz(AF):
        return GainEvaluation(F=F, eigenvalues=eigs, stabilizing=False, P=None, cost_trace=math.inf,
                              cost_x0=None if x0v is None else math.inf, x0=x0v, residual=math.nan)
    K0 = Q + F.T @ R @ F
    P = closed_loop_lyapunov(A, B, Q, R, F)  # A + BF and Q + F'RF formed exactly: accurate costs
    return GainEvaluation(F=F, eigenvalues=eigs, stabilizing=True, P=P, cost_trace=float(np.trace(P)) / n,
                          cost_x0=None if x0v is None else float(x0v @ P @ x0v), x0=x0v,
                          residual=lyapunov_residual(AF, P, K0, transpose=True))
