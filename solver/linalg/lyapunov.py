"""Checked Lyapunov and Riccati solvers (thin wrappers over SciPy).

Sign conventions (the only ones used in this package)
-----------------------------------------------------
``solve_lyapunov(A, Q)``            returns ``X`` with ``A X + X A' + Q = 0``
``solve_lyapunov(A, Q, transpose=True)``
                                    returns ``X`` with ``A' X + X A + Q = 0``
``controllability_lyapunov(A, Q)``  same as ``solve_lyapunov(A, Q)`` -- Gramian form; e.g.
                                    ``M A_F' + A_F M + I = 0`` or ``A_0 X + X A_0' + X0 = 0``
``observability_lyapunov(A, Q)``    same as ``solve_lyapunov(A, Q, transpose=True)`` -- cost
                                    form; e.g. ``A_F' P + P A_F + Q + F'RF = 0``
``care(A, B, Q, R)``                returns the stabilizing ``P`` with
                                    ``A'P + PA - P B R^-1 B' P + Q = 0``; the LQR gain for
                                    ``u = F x`` is then ``F = -R^-1 B' P`` (python-control's
                                    ``K`` is ``-F`` because it uses ``u = -K x``).

Note the ``+Q``: SciPy's :func:`scipy.linalg.solve_continuous_lyapunov` solves
``A X + X A^H = Q``; we pass ``-Q``.

Why the checks
--------------
For a Hurwitz ``A`` and ``Q >= 0`` the Lyapunov solution is the integral
``int_0^inf e^{At} Q e^{A't} dt >= 0``. For a non-Hurwitz ``A`` the linear equation may still
have a (unique) solution, but it is indefinite and means nothing as a cost or Gramian: a
design loop that used it would report a negative or finite "cost" for an unstable loop.
Both solvers therefore refuse a non-Hurwitz matrix (:class:`UnstableError`) and a CARE without
a stabilizing solution (:class:`NotStabilizableError` from a PBH test, or
:class:`UnstableError` if the computed closed loop is not Hurwitz, e.g. when ``(Q, A)`` has an
unobservable mode on the imaginary axis).

Every solution's residual is checked in relative (normwise backward-error) form::

    ||A X + X A' + Q||_F / (2 ||A||_F ||X||_F + ||Q||_F)  <=  rtol

Bartels-Stewart (and the Schur method for the CARE) are backward stable, so this quantity is
of order ``n * eps`` *whatever the conditioning of the equation*; conditioning (the
separation ``sep(A, -A')``, small when an eigenvalue of ``A`` is near the imaginary axis)
amplifies it into the forward error but not into the residual. The default tolerance
``rtol = 1e3 * n * eps`` (about 1.8e-12 for n = 8) thus leaves a factor of ~1000 for
rounding growth and flags only a genuinely failed solve (overflow, a nearly singular
operator where the Schur solver lost backward stability).
:func:`lyapunov_condition` returns the condition number of the Lyapunov operator for those
who want the forward error bound ``cond * residual``.
"""
from __future__ import annotations

import warnings

import numpy as np

from mancal.errors import ArgumentError, NumericalError
import scipy.linalg

__all__ = [
    "UnstableError",
    "NotStabilizableError",
    "LyapunovResidualError",
    "solve_lyapunov",
    "controllability_lyapunov",
    "observability_lyapunov",
    "care",
    "spectral_abscissa",
    "is_hurwitz",
    "hurwitz_margin",
    "lyapunov_residual",
    "care_residual",
    "lyapunov_condition",
    "default_rtol",
    "check_matrix",
    "check_stabilizable",
    "format_eigenvalues",
]

_EPS = np.finfo(float).eps


class UnstableError(NumericalError):
    """A matrix that must be Hurwitz is not.

    Attributes
    ----------
    eigenvalues : ndarray of complex
        The eigenvalues of the offending matrix.
    abscissa : float
        Its spectral abscissa ``max Re(eig)``.
    """

    def __init__(self, message: str, eigenvalues: np.ndarray):
        self.eigenvalues = np.asarray(eigenvalues, dtype=complex)
        self.abscissa = float(np.max(self.eigenvalues.real)) if self.eigenvalues.size else float("nan")
        super().__init__(f"{message}; eigenvalues: {format_eigenvalues(self.eigenvalues)}")


class NotStabilizableError(NumericalError):
    """``(A, B)`` is not stabilizable: some eigenvalue with ``Re >= 0`` is uncontrollable.

    Attributes
    ----------
    eigenvalue : complex
        An uncontrollable eigenvalue in the closed right half-plane.
    """

    def __init__(self, message: str, eigenvalue: complex):
        self.eigenvalue = complex(eigenvalue)
        super().__init__(message)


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


def format_eigenvalues(eigs: np.ndarray) -> str:
    """Eigenvalues as a short one-line list, largest real part first (for messages)."""
    eigs = np.asarray(eigs, dtype=complex)
    eigs = eigs[np.lexsort((eigs.imag, -eigs.real))]
    parts = []
    for z in eigs:
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            parts.append(f"{z.real:.6g}")
        else:
            parts.append(f"{z.real:.6g}{z.imag:+.6g}j")
    return "[" + ", ".join(parts) + "]"


def check_matrix(value, name: str, shape: tuple[int | None, int | None] | None = None,
                 *, square: bool = False) -> np.ndarray:
    """Validate a real finite 2-D array and return it as float64.

    Parameters
    ----------
    value : array_like
    name : str
        Argument name, used in error messages.
    shape : tuple of (int or None), optional
        Required shape; ``None`` entries are free.
    square : bool
        Require a square matrix.

    Raises
    ------
    ValueError
        Naming ``name`` and what was wrong (not numeric, complex, not 2-D, wrong shape,
        non-finite entries).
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
    """Default relative residual tolerance ``1e3 * n * eps`` (see the module docstring)."""
    return 1e3 * max(int(n), 1) * _EPS


def spectral_abscissa(A) -> float:
    """Largest real part of the eigenvalues of ``A``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        One matrix or a stack of them.

    Returns
    -------
    float or ndarray, shape (...)
    """
    arr = np.asarray(A, dtype=float)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ArgumentError(f"A must be a square matrix or a stack of them, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError("A has non-finite entries (nan or inf)")
    alpha = np.linalg.eigvals(arr).real.max(axis=-1)
    return float(alpha) if arr.ndim == 2 else alpha


def hurwitz_margin(A) -> float | np.ndarray:
    """The eigenvalue tolerance used by :func:`is_hurwitz`: ``100 * n * eps * ||A||_F``.

    An eigenvalue of a (well-conditioned) matrix is computed with an absolute error of order
    ``eps * ||A||``; an abscissa within this margin of zero cannot be told from a marginally
    stable matrix, so it is not counted as Hurwitz. This matters for plants like the
    academic system, whose open loop has an exact zero eigenvalue computed as ``+-1e-16``.
    """
    arr = np.asarray(A, dtype=float)
    n = arr.shape[-1]
    return 100.0 * n * _EPS * np.linalg.norm(arr, axis=(-2, -1))


def is_hurwitz(A, margin: float | None = None) -> bool | np.ndarray:
    """Whether all eigenvalues of ``A`` have real part ``< -margin``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        One matrix or a stack (batched with NumPy; returns an array of bools then).
    margin : float, optional
        Default :func:`hurwitz_margin` (relative to ``||A||``); pass ``0.0`` for the bare
        test ``max Re(eig) < 0``.
    """
    arr = np.asarray(A, dtype=float)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ArgumentError(f"A must be a square matrix or a stack of them, got shape {arr.shape}")
    finite = np.all(np.isfinite(arr), axis=(-2, -1))
    safe = np.where(finite[..., None, None], arr, 0.0)
    alpha = np.linalg.eigvals(safe).real.max(axis=-1)
    tol = hurwitz_margin(safe) if margin is None else margin
    ok = (alpha < -tol) & finite
    return bool(ok) if arr.ndim == 2 else ok


def lyapunov_residual(A, X, Q, transpose: bool = False) -> float:
    """Relative residual of ``A X + X A' + Q = 0`` (``A' X + X A + Q`` if ``transpose``)."""
    A = np.asarray(A, dtype=float)
    Ae = A.T if transpose else A
    R = Ae @ X + X @ Ae.T + Q
    scale = 2.0 * np.linalg.norm(A) * np.linalg.norm(X) + np.linalg.norm(Q)
    return float(np.linalg.norm(R) / scale) if scale > 0 else float(np.linalg.norm(R))


def care_residual(A, B, Q, R, P) -> float:
    """Relative residual of ``A'P + PA - P B R^-1 B' P + Q = 0``."""
    BRB = B @ np.linalg.solve(R, B.T)
    quad = P @ BRB @ P
    res = A.T @ P + P @ A - quad + Q
    scale = 2.0 * np.linalg.norm(A) * np.linalg.norm(P) + np.linalg.norm(quad) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))


def lyapunov_condition(A) -> float:
    """2-norm condition number of the Lyapunov operator ``X -> A X + X A'``.

    Forms the ``n^2 x n^2`` Kronecker matrix ``I (x) A + A (x) I``, so it is meant for the
    small systems of this package (n <= ~30). ``inf`` when the operator is singular.
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    K = np.kron(np.eye(n), A) + np.kron(A, np.eye(n))
    s = np.linalg.svd(K, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def solve_lyapunov(A, Q, *, transpose: bool = False, rtol: float | None = None,
                   name: str = "A", require_hurwitz: bool = True) -> np.ndarray:
    """Solve ``A X + X A' + Q = 0`` (or ``A' X + X A + Q = 0`` with ``transpose=True``).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Must be Hurwitz (see :func:`is_hurwitz`).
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

    Returns
    -------
    X : ndarray, shape (n, n)

    Raises
    ------
    ValueError
        Bad shapes or non-finite entries (naming the argument).
    UnstableError
        ``A`` is not Hurwitz: the solution would not be a cost/Gramian.
    LyapunovResidualError
        The solve failed its residual check, or (``require_hurwitz=False``) the operator is
        singular: two eigenvalues of ``A`` sum to zero within rounding.
    """
    A = check_matrix(A, name, square=True)
    n = A.shape[0]
    Q = check_matrix(Q, "Q", (n, n))
    if require_hurwitz and not is_hurwitz(A):
        raise UnstableError(f"{name} is not Hurwitz, so the Lyapunov equation has no "
                            f"meaningful (positive semidefinite) solution", np.linalg.eigvals(A))
    if not require_hurwitz:
        # Without the Hurwitz guarantee the operator X -> A X + X A' may be (nearly) singular
        # (two eigenvalues summing to ~0); SciPy then returns a huge X that still has a tiny
        # backward error, so the residual test cannot catch it. Test the eigenvalue sums.
        ev = np.linalg.eigvals(A)
        sums = np.abs(ev[:, None] + ev[None, :])
        floor = 1e3 * n * _EPS * max(float(np.linalg.norm(A)), 1e-300)
        if sums.min() <= floor:
            i, j = np.unravel_index(np.argmin(sums), sums.shape)
            raise LyapunovResidualError(
                f"the Lyapunov operator of {name} is singular: eigenvalues {format_eigenvalues(ev[[i]])} and "
                f"{format_eigenvalues(ev[[j]])} sum to {sums[i, j]:.3g}", np.inf,
                default_rtol(n) if rtol is None else float(rtol))
    Ae = A.T if transpose else A
    # SciPy solves Ae X + X Ae^H = q; we want Ae X + X Ae' = -Q.
    with warnings.catch_warnings():
        # SciPy warns (and perturbs) when two eigenvalues sum to ~0, i.e. the operator is
        # (nearly) singular; the residual check below decides whether the result is usable.
        warnings.simplefilter("ignore", RuntimeWarning)
        X = scipy.linalg.solve_continuous_lyapunov(Ae, -Q)
    symmetric = np.array_equal(Q, Q.T)
    if symmetric:
        X = 0.5 * (X + X.T)
    tol = default_rtol(n) if rtol is None else float(rtol)
    if not np.all(np.isfinite(X)):
        raise LyapunovResidualError(f"Lyapunov solve with {name} produced non-finite entries", np.inf, tol)
    res = lyapunov_residual(A, X, Q, transpose=transpose)
    if res > tol:
        raise LyapunovResidualError(
            f"Lyapunov solve with {name} failed its residual check: relative residual "
            f"{res:.3g} > {tol:.3g}", res, tol)
    return X


def controllability_lyapunov(A, Q, *, rtol: float | None = None, name: str = "A",
                             require_hurwitz: bool = True) -> np.ndarray:
    """``X`` with ``A X + X A' + Q = 0`` (Gramian form). See :func:`solve_lyapunov`."""
    return solve_lyapunov(A, Q, transpose=False, rtol=rtol, name=name, require_hurwitz=require_hurwitz)


def observability_lyapunov(A, Q, *, rtol: float | None = None, name: str = "A",
                           require_hurwitz: bool = True) -> np.ndarray:
    """``X`` with ``A' X + X A + Q = 0`` (cost form). See :func:`solve_lyapunov`."""
    return solve_lyapunov(A, Q, transpose=True, rtol=rtol, name=name, require_hurwitz=require_hurwitz)


def _check_weights(Q: np.ndarray, R: np.ndarray) -> None:
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=1e-14 * max(1.0, np.abs(Q).max())):
        raise ArgumentError("Q must be symmetric")
    if not np.allclose(R, R.T, rtol=1e-12, atol=1e-14 * max(1.0, np.abs(R).max())):
        raise ArgumentError("R must be symmetric")
    qmin = np.linalg.eigvalsh(0.5 * (Q + Q.T)).min()
    if qmin < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ArgumentError(f"Q must be positive semidefinite, smallest eigenvalue {qmin:.3g}")
    rmin = np.linalg.eigvalsh(0.5 * (R + R.T)).min()
    if rmin <= 0:
        raise ArgumentError(f"R must be positive definite, smallest eigenvalue {rmin:.3g}")


def check_stabilizable(A, B) -> None:
    """PBH test: raise :class:`NotStabilizableError` if ``(A, B)`` is not stabilizable.

    For every eigenvalue ``lam`` of ``A`` with ``Re(lam) >= -margin`` (see
    :func:`hurwitz_margin`), ``[A - lam I, B]`` must have full row rank ``n``; rank is decided
    by the smallest singular value against ``n * eps * ||[A, B]||`` scaled by 1e3 (the
    accuracy of a computed eigenvalue limits how small that singular value can be made).
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    eigs = np.linalg.eigvals(A)
    margin = hurwitz_margin(A)
    scale = max(np.linalg.norm(np.hstack([A, B])), 1.0)
    tol = 1e3 * n * _EPS * scale
    for lam in eigs[eigs.real >= -margin]:
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin <= tol:
            raise NotStabilizableError(
                f"(A, B) is not stabilizable: eigenvalue {lam.real:.6g}{lam.imag:+.6g}j of A is "
                f"uncontrollable (PBH: smallest singular value of [A - lam I, B] is {smin:.3g})", lam)


def care(A, B, Q, R, *, rtol: float | None = None) -> np.ndarray:
    """Stabilizing solution of the continuous algebraic Riccati equation.

    Solves ``A'P + PA - P B R^-1 B' P + Q = 0`` with :func:`scipy.linalg.solve_continuous_are`
    and checks: ``(A, B)`` stabilizable (PBH), residual, ``A - B R^-1 B' P`` Hurwitz.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Symmetric positive definite.
    rtol : float, optional
        Relative residual tolerance, default :func:`default_rtol`.

    Returns
    -------
    P : ndarray, shape (n, n)
        Symmetric; the optimal gain for ``u = F x`` is ``F = -R^-1 B' P``.

    Raises
    ------
    ValueError
        Bad shapes, non-finite entries, non-symmetric or indefinite weights.
    NotStabilizableError
        An unstable (or marginal) eigenvalue of ``A`` is uncontrollable.
    UnstableError
        The computed closed loop is not Hurwitz (no stabilizing solution, e.g. ``(Q, A)``
        has an unobservable mode on the imaginary axis).
    LyapunovResidualError
        The residual check failed.
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    m = B.shape[1]
    Q = check_matrix(Q, "Q", (n, n))
    R = check_matrix(R, "R", (m, m))
    _check_weights(Q, R)
    check_stabilizable(A, B)
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise UnstableError(f"the Riccati equation has no stabilizing solution ({exc})",
                            np.linalg.eigvals(A)) from None
    P = 0.5 * (P + P.T)
    tol = default_rtol(n) if rtol is None else float(rtol)
    res = care_residual(A, B, Q, R, P)
    if not np.isfinite(res) or res > tol:
        raise LyapunovResidualError(
            f"Riccati solve failed its residual check: relative residual {res:.3g} > {tol:.3g}", res, tol)
    Acl = A - B @ np.linalg.solve(R, B.T @ P)
    if not is_hurwitz(Acl):
        raise UnstableError("the Riccati solution does not stabilize (is (Q, A) detectable?)",
                            np.linalg.eigvals(Acl))
    return P
