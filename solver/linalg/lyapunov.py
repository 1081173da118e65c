"""Checked Lyapunov solvers and LQ costs: balanced, refined, and refusing only inaccurate answers.

Sign conventions (the only ones used in this package)
-----------------------------------------------------
::

    ``solve_lyapunov(A, Q)``            returns ``X`` with ``A X + X A' + Q = 0``
    ``solve_lyapunov(A, Q, transpose=True)``
                                        returns ``X`` with ``A' X + X A + Q = 0``
    ``controllability_lyapunov(A, Q)``  same as ``solve_lyapunov(A, Q)`` -- Gramian form; e.g.
                                        ``M A_F' + A_F M + I = 0`` or ``A_0 X + X A_0' + X0 = 0``
    ``observability_lyapunov(A, Q)``    same as ``solve_lyapunov(A, Q, transpose=True)`` -- cost
                                        form; e.g. ``A_F' P + P A_F + Q + F'RF = 0``

Why the checks
--------------
For a Hurwitz ``A`` and ``Q >= 0`` the Lyapunov solution is the integral
``int_0^inf e^{At} Q e^{A't} dt >= 0``. For a non-Hurwitz ``A`` the linear equation may still
have a (unique) solution, but it is indefinite and means nothing as a cost or Gramian: a
design loop that used it would report a negative or finite "cost" for an unstable loop.
The solvers therefore refuse a non-Hurwitz matrix (:class:`UnstableError`; "Hurwitz" is the
one definition of :mod:`mancal.linalg.stability`).

How the solutions are computed
------------------------------
*Lyapunov*: balanced real-Schur Bartels-Stewart solves refined with compensated residuals
(:mod:`mancal.linalg.schur_lyapunov`).
Mixed-precision iterative refinement of this kind converges to the correctly rounded
solution whenever ``cond * eps < 1``; a correction is kept only once the next one confirms
the contraction. On ill-conditioned loops (``n = 10``, ``m = 1``, costs ``1e9``..``1e14``,
``||A_F||`` up to ``1e7``) the plain solve's cost was off by ``1e-7``..``1e-3`` relative
(and by a factor of 5 at ``1e14``) against 40-digit mpmath solves; the refined one agreed to
``2e-16``. :func:`lyapunov_cost` gives the cost with an a-posteriori error estimate.

Residual checks that do not refuse good answers
-----------------------------------------------
Every solution is checked in relative (normwise backward-error) form. For the Lyapunov
equation::

    ||A X + X A' + Q||_F / (2 ||A||_F ||X||_F + ||Q||_F)  <=  rtol

Bartels-Stewart makes this of order ``n eps`` whatever the conditioning, and the residual of
the correctly rounded solution is bounded by the denominator times ``eps`` as well. The
default ``rtol = 1e3 n eps`` (:func:`default_rtol`) flags only a failed solve.

The Riccati solver, which uses these, is :mod:`mancal.linalg.riccati`.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.compensated import DD_EPS, matmul_dd, two_sum
from mancal.linalg.schur_lyapunov import LyapunovOperator, dd_lyapunov_residual, refined_lyapunov
from mancal.linalg.stability import format_eigenvalues, hurwitz_margin, is_hurwitz, spectral_abscissa

__all__ = [
    "UnstableError",
    "LyapunovResidualError",
    "ResidualCheck",
    "LyapunovCost",
    "solve_lyapunov",
    "controllability_lyapunov",
    "observability_lyapunov",
    "lyapunov_cost",
    "gain_cost",
    "closed_loop_lyapunov",
    "spectral_abscissa",
    "is_hurwitz",
    "hurwitz_margin",
    "lyapunov_residual",
    "lyapunov_check",
    "compensated_lyapunov_residual",
    "lyapunov_condition",
    "default_rtol",
    "check_matrix",
    "format_eigenvalues",
    "EXTENDED_EPS",
]

_EPS = float(np.finfo(float).eps)
#: Relative accuracy of the compensated residuals (:mod:`mancal.linalg.compensated`).
EXTENDED_EPS = DD_EPS
#: Refinement steps of :func:`solve_lyapunov` (each: one residual, one triangular solve).
LYAPUNOV_REFINE_STEPS = 3


class UnstableError(NumericalError):
    """A matrix that must be Hurwitz is not.

    Attributes
    ----------
    eigenvalues : ndarray of complex
        The eigenvalues of the offending matrix.
    abscissa : float
        Its spectral abscissa ``max Re(eig)``.
    """

    def __init__(self, message: str, eigenvalues: Any):
        self.eigenvalues = np.asarray(eigenvalues, dtype=complex)
        self.abscissa = float(np.max(self.eigenvalues.real)) if self.eigenvalues.size else float("nan")
        super().__init__(f"{message}; eigenvalues: {format_eigenvalues(self.eigenvalues)}")


class LyapunovResidualError(NumericalError):
    """A Lyapunov/Riccati solution fails its residual check.

    Attributes
    ----------
    residual : float
        The relative residual found.
    rtol : float
        The tolerance it exceeded.
    """

    def __init__(self, message: str, residual: float, rtol: float):
        self.residual = float(residual)
        self.rtol = float(rtol)
        super().__init__(message)


@dataclass(frozen=True)
class ResidualCheck:
    """Outcome of a residual check.

    Attributes
    ----------
    residual : float
        Relative residual (see the module docstring for the scale).
    kappa : float
        Conditioning factor of the residual evaluation; the tolerance is ``rtol * max(1, kappa)``.
    tolerance : float
        The tolerance applied.
    refinements : int
        Refinement (Newton-Kleinman or iterative-refinement) steps that produced the solution.
    """

    residual: float
    kappa: float
    tolerance: float
    refinements: int = 0

    @property
    def ok(self) -> bool:
        """``residual <= tolerance`` (and finite)."""
        return bool(np.isfinite(self.residual) and self.residual <= self.tolerance)


def check_matrix(value: Any, name: str, shape: tuple[int | None, int | None] | None = None,
                 *, square: bool = False) -> np.ndarray:
    """Validate a real finite 2-D array and return it as float64.

    Parameters
    ----------
    value : array_like, shape (p, q)
        The candidate matrix (a nested list, an ndarray, a real-valued complex array).
    name : str
        Argument name, used in error messages.
    shape : tuple of (int or None), optional
        Required shape; ``None`` entries are free.
    square : bool
        Require a square matrix.

    Returns
    -------
    ndarray, shape (p, q), float64
        ``value`` as a new 2-D float64 array.

    Raises
    ------
    ArgumentError
        Naming ``name`` and what was wrong (not numeric, complex, not 2-D, wrong shape,
        non-finite entries).

    Examples
    --------
    >>> from mancal.linalg.lyapunov import check_matrix
    >>> check_matrix([[1, 2], [3, 4]], "A", square=True).dtype
    dtype('float64')
    >>> check_matrix([[1, 2]], "A", square=True)
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: A must be square, got shape (1, 2)
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ArgumentError(f"{name} must be a 2-D numeric array: {exc}") from None
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ArgumentError(f"{name} must be a 2-D numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        if np.any(arr.imag != 0):
            raise ArgumentError(f"{name} must be real, got complex entries")
        arr = arr.real
    if arr.ndim != 2:
        raise ArgumentError(f"{name} must be a 2-D array, got shape {arr.shape}")
    arr = arr.astype(float)
    if square and arr.shape[0] != arr.shape[1]:
        raise ArgumentError(f"{name} must be square, got shape {arr.shape}")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and arr.shape[axis] != want:
                want_txt = "x".join("?" if s is None else str(s) for s in shape)
                raise ArgumentError(f"{name} must have shape {want_txt}, got {arr.shape[0]}x{arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} has non-finite entries (nan or inf)")
    return arr


def default_rtol(n: int) -> float:
    """Default relative residual tolerance ``1e3 n eps`` (see the module docstring).

    Parameters
    ----------
    n : int
        Order of the equation (number of states); values below 1 count as 1.

    Returns
    -------
    float
        The tolerance (dimensionless, relative to the terms of the equation).

    Examples
    --------
    >>> from mancal.linalg.lyapunov import default_rtol
    >>> f"{default_rtol(4):.3g}"
    '8.88e-13'
    """
    return 1e3 * max(int(n), 1) * _EPS


def compensated_lyapunov_residual(A: Any, X: Any, Q: Any, transpose: bool = False) -> np.ndarray:
    """``A X + X A' + Q`` (``A' X + X A + Q`` if ``transpose``) formed in compensated arithmetic.

    Accurate to about ``eps`` relative to the residual itself (plus ``eps^2`` times the
    terms), where the plain double-precision residual of an ill-conditioned equation is
    mostly rounding (see :mod:`mancal.linalg.compensated`).

    Parameters
    ----------
    A, X, Q : array_like, shape (n, n)
        The matrix, the computed solution and the constant term of the equation.
    transpose : bool
        ``True`` for the cost form ``A' X + X A + Q``.

    Returns
    -------
    ndarray, shape (n, n)
        Rounded once to double precision.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import compensated_lyapunov_residual
    >>> A = X = np.array([[1.0 + 2.0**-30]])
    >>> Q = np.array([[-2.0 - 2.0**-28]])  # the exact residual is 2 (1 + 2^-30)^2 + Q = 2^-59
    >>> plain = float((A.T @ X + X @ A + Q)[0, 0])
    >>> plain, float(compensated_lyapunov_residual(A, X, Q, transpose=True)[0, 0]) == 2.0**-59
    (0.0, True)
    """
    A = np.asarray(A, dtype=float)
    X = np.asarray(X, dtype=float)
    Q = np.asarray(Q, dtype=float)
    Ae = A.T if transpose else A
    symmetric = bool(np.array_equal(X, X.T) and np.array_equal(Q, Q.T))
    return dd_lyapunov_residual(Ae, X, np.zeros_like(X), Q, symmetric)


def _lyapunov_parts(A: np.ndarray, X: np.ndarray, Q: np.ndarray, transpose: bool) -> tuple[np.ndarray, float]:
    Ae = A.T if transpose else A
    if np.array_equal(X, X.T) and np.array_equal(Q, Q.T):
        S = Ae @ X
        R = S + S.T + Q  # exactly symmetric, like the exact residual
    else:
        R = Ae @ X + X @ Ae.T + Q
    scale = 2.0 * float(np.linalg.norm(A)) * float(np.linalg.norm(X)) + float(np.linalg.norm(Q))
    return R, scale


def lyapunov_residual(A: Any, X: Any, Q: Any, transpose: bool = False) -> float:
    """Relative residual of ``A X + X A' + Q = 0`` (``A' X + X A + Q`` if ``transpose``).

    Parameters
    ----------
    A, X, Q : array_like, shape (n, n)
        The matrix, the computed solution and the constant term of the equation.
    transpose : bool
        ``True`` for the cost form ``A' X + X A + Q``.

    Returns
    -------
    float
        ``||A X + X A' + Q||_F / (2 ||A||_F ||X||_F + ||Q||_F)``; for symmetric ``X`` and
        ``Q`` the residual is formed as ``S + S' + Q``, ``S = A X``, so that it is exactly
        symmetric.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import lyapunov_residual
    >>> lyapunov_residual(-np.eye(2), 0.5 * np.eye(2), np.eye(2))
    0.0
    """
    A = np.asarray(A, dtype=float)
    X = np.asarray(X, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R, scale = _lyapunov_parts(A, X, Q, transpose)
    return float(np.linalg.norm(R) / scale) if scale > 0 else float(np.linalg.norm(R))


def lyapunov_check(A: Any, X: Any, Q: Any, transpose: bool = False, rtol: float | None = None) -> ResidualCheck:
    """Residual check of a Lyapunov solution (``kappa <= 1`` always; see the module docstring).

    Parameters
    ----------
    A, X, Q : array_like, shape (n, n)
        The matrix, the computed solution and the constant term of the equation.
    transpose : bool
        ``True`` for the cost form ``A' X + X A + Q``.
    rtol : float, optional
        Default :func:`default_rtol`.

    Returns
    -------
    ResidualCheck
        The relative residual, the componentwise conditioning ``kappa`` and the tolerance
        ``rtol max(1, kappa)`` it is held to.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import lyapunov_check
    >>> lyapunov_check(-np.eye(2), 0.5 * np.eye(2), np.eye(2)).ok
    True
    >>> lyapunov_check(-np.eye(2), 0.6 * np.eye(2), np.eye(2)).ok
    False
    """
    A = np.asarray(A, dtype=float)
    X = np.asarray(X, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R, scale = _lyapunov_parts(A, X, Q, transpose)
    Ae = np.abs(A.T if transpose else A)
    aX = np.abs(X)
    floor = float(np.linalg.norm(Ae @ aX + aX @ Ae.T + np.abs(Q)))
    kappa = floor / scale if scale > 0 else 1.0
    res = float(np.linalg.norm(R) / scale) if scale > 0 else float(np.linalg.norm(R))
    tol = (default_rtol(A.shape[0]) if rtol is None else float(rtol)) * max(1.0, kappa)
    return ResidualCheck(res, kappa, tol)


def lyapunov_condition(A: Any) -> float:
    """2-norm condition number of the Lyapunov operator ``X -> A X + X A'``.

    Forms the ``n^2 x n^2`` Kronecker matrix ``I (x) A + A (x) I``, so it is meant for the
    small systems of this package (n <= ~30). ``inf`` when the operator is singular.

    Parameters
    ----------
    A : array_like, shape (n, n)
        The matrix of the equation.

    Returns
    -------
    float
        ``sigma_max / sigma_min`` of the Kronecker matrix (dimensionless).

    Raises
    ------
    ArgumentError
        ``A`` is not a real, finite, square matrix.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import lyapunov_condition
    >>> lyapunov_condition(np.diag([-1.0, -10.0]))
    10.0
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    K = np.kron(np.eye(n), A) + np.kron(A, np.eye(n))
    s = np.linalg.svd(K, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def _check_operator_nonsingular(A: np.ndarray, name: str, tol: float) -> None:
    # Without the Hurwitz guarantee the operator X -> A X + X A' may be (nearly) singular
    # (two eigenvalues summing to ~0); the solver then returns a huge X that still has a tiny
    # backward error, so the residual test cannot catch it. Test the eigenvalue sums.
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    sums = np.abs(ev[:, None] + ev[None, :])
    floor = 1e3 * n * _EPS * max(float(np.linalg.norm(A)), 1e-300)
    if sums.min() <= floor:
        i, j = np.unravel_index(np.argmin(sums), sums.shape)
        raise LyapunovResidualError(
            f"the Lyapunov operator of {name} is singular: eigenvalues {format_eigenvalues(ev[[i]])} and "
            f"{format_eigenvalues(ev[[j]])} sum to {sums[i, j]:.3g}", np.inf, tol)


def solve_lyapunov(A: Any, Q: Any, *, transpose: bool = False, rtol: float | None = None,
                   name: str = "A", require_hurwitz: bool = True,
                   refine: int = LYAPUNOV_REFINE_STEPS) -> np.ndarray:
    """Solve ``A X + X A' + Q = 0`` (or ``A' X + X A + Q = 0`` with ``transpose=True``).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Must be Hurwitz (see :func:`mancal.linalg.stability.is_hurwitz`).
    Q : array_like, shape (n, n)
        Right-hand side; symmetric in every use here (then ``X`` is returned exactly
        symmetric), but a nonsymmetric ``Q`` is accepted.
    transpose : bool
        ``False``: Gramian form ``A X + X A' + Q = 0``.
        ``True``: cost form ``A' X + X A + Q = 0``.
    rtol : float, optional
        Relative residual tolerance, default :func:`default_rtol`.
    name : str
        Name of ``A`` in error messages (e.g. ``"closed loop A + B F"``).
    require_hurwitz : bool
        Default ``True``. ``False`` skips the Hurwitz test and returns the solution of the
        *linear* equation (unique when no two eigenvalues of ``A`` sum to zero; the residual
        check still applies). That solution is **not** a cost or Gramian; it exists only so
        that fixed-point iterations started from a non-stabilizing gain (as the thesis's
        PD2p iteration is, SPEC section 5.3) can be reproduced.
    refine : int
        Refinement steps (compensated residuals) at most (``0``: the plain balanced
        Bartels-Stewart solution).

    Returns
    -------
    X : ndarray, shape (n, n)
        The solution, in the units of ``Q`` divided by those of ``A``.

    Raises
    ------
    ArgumentError
        Bad shapes or non-finite entries (naming the argument).
    UnstableError
        ``A`` is not Hurwitz: the solution would not be a cost/Gramian.
    LyapunovResidualError
        The solve failed its residual check, or (``require_hurwitz=False``) the operator is
        singular: two eigenvalues of ``A`` sum to zero within rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import solve_lyapunov
    >>> solve_lyapunov(np.array([[-1.0, 0.0], [0.0, -2.0]]), np.eye(2))
    array([[0.5 , 0.  ],
           [0.  , 0.25]])
    """
    A = check_matrix(A, name, square=True)
    n = A.shape[0]
    Q = check_matrix(Q, "Q", (n, n))
    tol = default_rtol(n) if rtol is None else float(rtol)
    if require_hurwitz and not is_hurwitz(A):
        raise UnstableError(f"{name} is not Hurwitz, so the Lyapunov equation has no "
                            f"meaningful (positive semidefinite) solution", np.linalg.eigvals(A))
    if not require_hurwitz:
        _check_operator_nonsingular(A, name, tol)
    with warnings.catch_warnings():
        # LAPACK may warn about perturbed (nearly common) eigenvalues; the checks decide.
        warnings.simplefilter("ignore", RuntimeWarning)
        X, _, _ = refined_lyapunov(A, Q, transpose, int(refine))
    if not np.all(np.isfinite(X)):
        raise LyapunovResidualError(f"Lyapunov solve with {name} produced non-finite entries", np.inf, tol)
    chk = lyapunov_check(A, X, Q, transpose=transpose, rtol=tol)
    if not chk.ok:
        raise LyapunovResidualError(
            f"Lyapunov solve with {name} failed its residual check: relative residual "
            f"{chk.residual:.3g} > {chk.tolerance:.3g}", chk.residual, chk.tolerance)
    return X


def controllability_lyapunov(A: Any, Q: Any, *, rtol: float | None = None, name: str = "A",
                             require_hurwitz: bool = True,
                             refine: int = LYAPUNOV_REFINE_STEPS) -> np.ndarray:
    """``X`` with ``A X + X A' + Q = 0`` (Gramian form). See :func:`solve_lyapunov`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Hurwitz (unless ``require_hurwitz=False``).
    Q : array_like, shape (n, n)
        Right-hand side, e.g. ``B B'`` for the controllability Gramian.
    rtol, name, require_hurwitz, refine
        As in :func:`solve_lyapunov`.

    Returns
    -------
    X : ndarray, shape (n, n)
        The solution.

    Raises
    ------
    UnstableError, LyapunovResidualError, ArgumentError
        As :func:`solve_lyapunov`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import controllability_lyapunov
    >>> float(controllability_lyapunov(-np.eye(1), np.eye(1))[0, 0])
    0.5
    """
    return solve_lyapunov(A, Q, transpose=False, rtol=rtol, name=name, require_hurwitz=require_hurwitz,
                          refine=refine)


def observability_lyapunov(A: Any, Q: Any, *, rtol: float | None = None, name: str = "A",
                           require_hurwitz: bool = True,
                           refine: int = LYAPUNOV_REFINE_STEPS) -> np.ndarray:
    """``X`` with ``A' X + X A + Q = 0`` (cost form). See :func:`solve_lyapunov`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Hurwitz (unless ``require_hurwitz=False``).
    Q : array_like, shape (n, n)
        Right-hand side, e.g. ``C' C`` or ``Q + F'RF`` for a cost.
    rtol, name, require_hurwitz, refine
        As in :func:`solve_lyapunov`.

    Returns
    -------
    X : ndarray, shape (n, n)
        The solution.

    Raises
    ------
    UnstableError, LyapunovResidualError, ArgumentError
        As :func:`solve_lyapunov`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import observability_lyapunov
    >>> A = np.array([[0.0, 1.0], [-1.0, -1.0]])
    >>> P = observability_lyapunov(A, np.eye(2))
    >>> bool(np.allclose(A.T @ P + P @ A + np.eye(2), 0.0))
    True
    """
    return solve_lyapunov(A, Q, transpose=True, rtol=rtol, name=name, require_hurwitz=require_hurwitz,
                          refine=refine)


@dataclass(frozen=True)
class LyapunovCost:
    """A quadratic cost ``J = <P, W> = tr(P W)`` with ``A' P + P A + K = 0``, and its accuracy.

    Attributes
    ----------
    value : float
        ``tr(P W)`` of the returned ``P``.
    rel_error : float
        Estimated relative error of ``value`` against the exact cost of the given ``A, K, W``
        (first-order: ``|<M, Res>| + <|M|, g_ext |terms|> + g |<|P|, |W|>|``, with ``M`` the
        adjoint ``A M + M A' = W`` and ``Res`` the residual in compensated arithmetic; see the
        module docstring). ``inf`` when the estimate could not be formed.
    P : ndarray, shape (n, n)
    M : ndarray, shape (n, n)
        Adjoint solution (minus the ``W``-Gramian of ``A``).
    refinements : int
        Refinement steps taken for ``P``.
    """

    value: float
    rel_error: float
    P: np.ndarray
    M: np.ndarray
    refinements: int


def lyapunov_cost(A: Any, K: Any, W: Any, *, name: str = "A", rtol: float | None = None,
                  refine: int = LYAPUNOV_REFINE_STEPS) -> LyapunovCost:
    """Cost ``tr(P W)`` of ``A' P + P A + K = 0`` with an a-posteriori relative error estimate.

    ``J - J_exact = <M, Res>`` to first order, where ``Res = A'P + PA + K`` is the exact
    residual of the computed ``P`` and ``A M + M A' = W`` (the adjoint). ``Res`` is formed
    in compensated arithmetic, whose own rounding is bounded componentwise; the summation of
    ``tr(P W)`` adds ``n eps <|P|, |W|>``. The estimate is what a user needs to compare two
    costs of an ill-conditioned loop (``1e10`` and more): a difference below the sum of the
    two errors is not a difference.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Hurwitz.
    K : array_like, shape (n, n)
        Symmetric positive semidefinite (e.g. ``Q + F'RF``).
    W : array_like, shape (n, n)
        Symmetric (e.g. ``I/n`` or ``x0 x0'``).
    name, rtol, refine
        As in :func:`solve_lyapunov`.

    Returns
    -------
    LyapunovCost
        The cost, its estimated relative error, ``P`` and the adjoint ``M``.

    Raises
    ------
    UnstableError, LyapunovResidualError, ArgumentError
        As :func:`solve_lyapunov`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import lyapunov_cost
    >>> c = lyapunov_cost(-np.eye(2), np.eye(2), np.eye(2) / 2)
    >>> c.value, bool(c.rel_error < 1e-15)
    (0.5, True)
    """
    A = check_matrix(A, name, square=True)
    n = A.shape[0]
    K = check_matrix(K, "K", (n, n))
    W = check_matrix(W, "W", (n, n))
    tol = default_rtol(n) if rtol is None else float(rtol)
    if not is_hurwitz(A):
        raise UnstableError(f"{name} is not Hurwitz, so the cost is infinite", np.linalg.eigvals(A))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        P, op, used = refined_lyapunov(A, K, True, int(refine))
        # op solves A' X + X A = C; its adjoint form solves A M + M A' = C.
        M = op.solve(W, adjoint=True)
    if not np.all(np.isfinite(P)):
        raise LyapunovResidualError(f"Lyapunov solve with {name} produced non-finite entries", np.inf, tol)
    chk = lyapunov_check(A, P, K, transpose=True, rtol=tol)
    if not chk.ok:
        raise LyapunovResidualError(
            f"Lyapunov solve with {name} failed its residual check: relative residual "
            f"{chk.residual:.3g} > {chk.tolerance:.3g}", chk.residual, chk.tolerance)
    value = float(np.sum(P * W))
    Rl = dd_lyapunov_residual(A.T, P, np.zeros_like(P), K, bool(np.array_equal(K, K.T)))
    aA, aP = np.abs(A), np.abs(P)
    terms = aA.T @ aP + aP @ aA + np.abs(K)
    aM = np.abs(M)
    err = (abs(float(np.sum(M * Rl))) + 2.0 * n * EXTENDED_EPS * float(np.sum(aM * terms))
           + n * _EPS * float(np.sum(aP * np.abs(W))))
    rel = err / abs(value) if value != 0 else (0.0 if err == 0 else float("inf"))
    if not np.isfinite(rel):
        rel = float("inf")
    return LyapunovCost(value=value, rel_error=float(rel), P=P, M=M, refinements=used)


def _dd_closed_loop(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                    F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``A + B F = AFh + AFl`` and ``Q + F'RF = Kh + Kl`` in compensated arithmetic."""
    bh, bl = matmul_dd(B, F)
    AFh, e = two_sum(A, bh)
    AFl = bl + e
    rh, rl = matmul_dd(R, F)
    kh, kl = matmul_dd(F.T, rh)
    kl = kl + F.T @ rl
    Kh, e2 = two_sum(Q, kh)
    Kl = kl + e2
    # Symmetric part (F'RF is symmetric in exact arithmetic; its computed halves may differ),
    # formed without rounding: the error of a plain (Kh + Kh')/2 alone shifted the cost of an
    # ill-conditioned loop by 3e-8 relative.
    sh, se = two_sum(Kh, Kh.T)
    return AFh, AFl, 0.5 * sh, 0.5 * (se + Kl + Kl.T)


def gain_cost(A: Any, B: Any, Q: Any, R: Any, F: Any, W: Any, *, name: str = "closed loop A + B F",
              rtol: float | None = None, refine: int = LYAPUNOV_REFINE_STEPS) -> LyapunovCost:
    """Cost ``tr(P W)`` of the gain ``u = F x`` itself, accurate to the conditioning.

    Like :func:`lyapunov_cost` for ``A_F = A + B F`` and ``K = Q + F'RF``, but these two are
    formed in compensated arithmetic and the refinement solves the equation for the *exact*
    ``A + B F`` and ``Q + F'RF`` of the given (double-precision) matrices. On an
    ill-conditioned loop the rounding of ``A + B F`` alone (``eps ||B|| ||F||``, large against
    ``||A||`` for a large gain) changes the cost by ``1e-7`` relative: enough to make a
    structured gain look cheaper than the Riccati optimum.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix of the plant.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.
    F : array_like, shape (m, n)
        ``A + B F`` must be Hurwitz.
    W : array_like, shape (n, n)
        Initial-state weight (``I/n`` for ``tr(P)/n``, ``x0 x0'`` for ``x0' P x0``).
    name, rtol, refine
        As in :func:`solve_lyapunov`.

    Returns
    -------
    LyapunovCost
        The cost of the gain, its estimated relative error, ``P`` and the adjoint ``M``.

    Raises
    ------
    UnstableError
        ``A + B F`` is not Hurwitz.
    LyapunovResidualError
        The solve failed its residual check.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.lyapunov import gain_cost
    >>> # x' = u, u = -x, cost int x^2 + u^2 from x0 = 1: P = 1.
    >>> c = gain_cost([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[-1.0]], [[1.0]])
    >>> c.value, bool(c.rel_error < 1e-15)
    (1.0, True)
    """
    A, B, Q, R, F = _gain_data(A, B, Q, R, F)
    n = A.shape[0]
    W = check_matrix(W, "W", (n, n))
    P, op, used, (AFh, AFl, Kh, Kl) = _gain_lyapunov(A, B, Q, R, F, name, rtol, refine)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        M = op.solve(W, adjoint=True)
    value = float(np.sum(P * W))
    Res = dd_lyapunov_residual(AFh.T, P, np.zeros_like(P), Kh, True, AFl.T, Kl)
    aA, aP = np.abs(AFh), np.abs(P)
    terms = aA.T @ aP + aP @ aA + np.abs(Kh)
    err = (abs(float(np.sum(M * Res))) + 4.0 * n * DD_EPS * float(np.sum(np.abs(M) * terms))
           + n * _EPS * float(np.sum(aP * np.abs(W))))
    rel = err / abs(value) if value != 0 else (0.0 if err == 0 else float("inf"))
    return LyapunovCost(value=value, rel_error=float(rel) if np.isfinite(rel) else float("inf"), P=P, M=M,
                        refinements=used)


def _gain_data(A: Any, B: Any, Q: Any, R: Any, F: Any) -> tuple[np.ndarray, ...]:
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    m = B.shape[1]
    return (A, B, check_matrix(Q, "Q", (n, n)), check_matrix(R, "R", (m, m)), check_matrix(F, "F", (m, n)))


def _gain_lyapunov(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, F: np.ndarray, name: str,
                   rtol: float | None, refine: int) -> tuple[np.ndarray, LyapunovOperator, int, tuple]:
    """The refined cost matrix of a gain, with the operator and the compensated closed-loop data."""
    n = A.shape[0]
    tol = default_rtol(n) if rtol is None else float(rtol)
    AF = A + B @ F  # the same expression as every stability test of a gain in the package
    if not is_hurwitz(AF):
        raise UnstableError(f"{name} is not Hurwitz, so the cost is infinite", np.linalg.eigvals(AF))
    AFh, AFl, Kh, Kl = _dd_closed_loop(A, B, Q, R, F)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        P, op, used = refined_lyapunov(AFh, Kh, True, int(refine), Al=AFl, Ql=Kl)
    if not np.all(np.isfinite(P)):
        raise LyapunovResidualError(f"Lyapunov solve with {name} produced non-finite entries", np.inf, tol)
    chk = lyapunov_check(AFh, P, Kh, transpose=True, rtol=tol)
    if not chk.ok:
        raise LyapunovResidualError(
            f"Lyapunov solve with {name} failed its residual check: relative residual "
            f"{chk.residual:.3g} > {chk.tolerance:.3g}", chk.residual, chk.tolerance)
    return P, op, used, (AFh, AFl, Kh, Kl)


def closed_loop_lyapunov(A: Any, B: Any, Q: Any, R: Any, F: Any, *, name: str = "closed loop A + B F",
                         rtol: float | None = None) -> np.ndarray:
    """The cost matrix ``P`` of the gain ``u = F x``: ``(A + BF)' P + P (A + BF) + Q + F'RF = 0``.

    Solved as in :func:`gain_cost` (closed-loop data in compensated arithmetic, refined), so
    ``x0' P x0`` is the cost of the given gain to about ``eps`` where the conditioning allows.

    Parameters
    ----------
    A, B, Q, R, F
        As in :func:`gain_cost`.
    name, rtol
        As in :func:`solve_lyapunov`.

    Returns
    -------
    ndarray, shape (n, n)
        ``P``, symmetric; ``x0' P x0`` is the cost from ``x0``.

    Raises
    ------
    UnstableError, LyapunovResidualError, ArgumentError
        As :func:`gain_cost`.

    Examples
    --------
    >>> from mancal.linalg.lyapunov import closed_loop_lyapunov
    >>> closed_loop_lyapunov([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[-1.0]])
    array([[1.]])
    """
    A, B, Q, R, F = _gain_data(A, B, Q, R, F)
    return _gain_lyapunov(A, B, Q, R, F, name, rtol, LYAPUNOV_REFINE_STEPS)[0]
