"""The balanced real-Schur Lyapunov operator and the compensated-residual refinement of its solves.

The Lyapunov matrix is balanced by a diagonal similarity of powers of two (LAPACK's ``gebal``
through :func:`scipy.linalg.matrix_balance`; exact in floating point), brought to real Schur
form once, and ``Ae X + X Ae' = C`` is solved by the Bartels-Stewart method (LAPACK
``trsyl``). :func:`refined_lyapunov` then refines the solution: the residual is formed in
compensated (double-double) arithmetic (:mod:`mancal.linalg.compensated`) and the
correction solved with the same Schur form. The checked solvers built on these are in
:mod:`mancal.linalg.lyapunov`; the Newton-Kleinman refinement of :mod:`mancal.linalg.riccati`
reuses the operator.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dtrsyl

from mancal.linalg.compensated import add_correction, dd_sum, matmul_dd

__all__ = ["LyapunovOperator", "dd_lyapunov_residual", "refined_lyapunov", "REFINE_CONTRACTION"]

_EPS = float(np.finfo(float).eps)
#: Largest ratio of successive refinement corrections for the refinement to be trusted.
REFINE_CONTRACTION = 0.1


class LyapunovOperator:
    """``X -> Ae X + X Ae'`` for a fixed ``Ae``, balanced and in real Schur form, for repeated solves.

    ``Ae = D Ab D^-1`` with ``D`` diagonal (powers of two) and ``Ab = U T U'``; then
    ``Ae X + X Ae' = C`` is ``T Y + Y T' = U' D^-1 C D^-1 U`` with ``X = D U Y U' D``, and
    the adjoint ``Ae' Z + Z Ae = C`` is ``T' Y + Y T = U' D C D U`` with ``Z = D^-1 U Y U' D^-1``.

    Parameters
    ----------
    Ae : ndarray, shape (n, n)
        The matrix of the operator (not required to be Hurwitz; a singular operator gives
        non-finite or huge solutions, which the callers' checks refuse).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.schur_lyapunov import LyapunovOperator
    >>> op = LyapunovOperator(np.array([[-1.0, 0.0], [0.0, -2.0]]))
    >>> op.solve(-np.eye(2))  # -X - X = -1, -4 X = -1
    array([[0.5 , 0.  ],
           [0.  , 0.25]])
    """

    def __init__(self, Ae: np.ndarray):
        self.Ae = Ae
        _, (scale, _perm) = scipy.linalg.matrix_balance(Ae, permute=False, separate=True)
        self.d = np.asarray(scale, dtype=float)
        Ab = (Ae / self.d[:, None]) * self.d[None, :]
        self.T, self.U = scipy.linalg.schur(Ab, output="real")

    def solve(self, C: np.ndarray, adjoint: bool = False) -> np.ndarray:
        """``X`` with ``Ae X + X Ae' = C`` (``adjoint``: ``Ae' X + X Ae = C``), shape (n, n)."""
        d, U = self.d, self.U
        Cb = C * d[:, None] * d[None, :] if adjoint else C / d[:, None] / d[None, :]
        Ch = U.T @ Cb @ U
        trana, tranb = ("T", "N") if adjoint else ("N", "T")
        Y, scale, info = dtrsyl(self.T, self.T, Ch, trana=trana, tranb=tranb)
        if info < 0:  # pragma: no cover - argument error inside this module
            raise RuntimeError(f"dtrsyl: illegal argument {-info}")
        if scale != 1.0:
            Y = Y / scale
        X = U @ Y @ U.T
        return X / d[:, None] / d[None, :] if adjoint else X * d[:, None] * d[None, :]




def dd_lyapunov_residual(Ae: np.ndarray, Xh: np.ndarray, Xl: np.ndarray, Q: np.ndarray,
                         symmetric: bool, Ael: np.ndarray | None = None,
                         Ql: np.ndarray | None = None) -> np.ndarray:
    """``Ae X + X Ae' + Q`` for ``X = Xh + Xl`` in compensated arithmetic, rounded to double.

    ``Ael`` and ``Ql`` are optional low-order parts of the data (``Ae + Ael``, ``Q + Ql``
    unevaluated), e.g. a closed loop ``A + B F`` formed in compensated arithmetic.

    Parameters
    ----------
    Ae, Xh, Xl, Q : ndarray, shape (n, n)
        The matrix of the equation, the high and low parts of the solution, the constant term.
    symmetric : bool
        ``X`` and ``Q`` symmetric: the residual is formed as ``S + S' + Q``, ``S = Ae X``.
    Ael, Ql : ndarray, shape (n, n), optional
        Low-order parts of ``Ae`` and ``Q`` (zero when left out).

    Returns
    -------
    ndarray, shape (n, n)
        The residual, rounded once to double precision.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.schur_lyapunov import dd_lyapunov_residual
    >>> A = np.array([[1.0 + 2.0**-30]])
    >>> Q = np.array([[-2.0 - 2.0**-28]])  # 2 (1 + 2^-30)^2 + Q = 2^-59 exactly
    >>> float(dd_lyapunov_residual(A, A, np.zeros((1, 1)), Q, True)[0, 0]) == 2.0**-59
    True
    """
    sh, sl = matmul_dd(Ae, Xh)
    small = Ae @ Xl  # Xl is a correction of rounding size: its product needs no compensation
    if Ael is not None:
        small = small + Ael @ Xh
    parts = [sh, Q, sl, small]
    if Ql is not None:
        parts.append(Ql)
    if symmetric:
        parts += [sh.T, sl.T, small.T]
        return dd_sum(parts)
    th, tl = matmul_dd(Xh, Ae.T)
    right = Xl @ Ae.T
    if Ael is not None:
        right = right + Xh @ Ael.T
    return dd_sum(parts + [th, tl, right])



def refined_lyapunov(A: np.ndarray, Q: np.ndarray, transpose: bool, steps: int,
                     op: LyapunovOperator | None = None, Al: np.ndarray | None = None,
                     Ql: np.ndarray | None = None) -> tuple[np.ndarray, LyapunovOperator, int]:
    """Balanced Schur solve of ``Ae X + X Ae' + Q = 0`` plus compensated-residual refinement.

    ``Al``, ``Ql``: low-order parts of the data (the equation solved is the one for
    ``A + Al`` and ``Q + Ql``; the Schur form is that of ``A``, the refinement corrects for
    the difference).

    Parameters
    ----------
    A, Q : ndarray, shape (n, n)
        The matrix and the constant term of the equation.
    transpose : bool
        ``True``: the cost form ``A' X + X A + Q = 0`` (``Ae = A'``).
    steps : int
        Refinement steps at most (``0``: the plain balanced Bartels-Stewart solution).
    op : LyapunovOperator, optional
        The operator of ``Ae``, if already at hand.
    Al, Ql : ndarray, shape (n, n), optional
        Low-order parts of ``A`` and ``Q`` (zero when left out).

    Returns
    -------
    X : ndarray, shape (n, n)
        The refined solution.
    op : LyapunovOperator
        The operator of ``Ae``, for further solves (e.g. the adjoint).
    used : int
        Refinement steps kept.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.schur_lyapunov import refined_lyapunov
    >>> X, op, used = refined_lyapunov(-np.eye(2), np.eye(2), True, 3)
    >>> X
    array([[0.5, 0. ],
           [0. , 0.5]])
    """
    Ae = A.T if transpose else A
    Ael = None if Al is None else (Al.T if transpose else Al)
    op = LyapunovOperator(Ae) if op is None else op
    symmetric = bool(np.array_equal(Q, Q.T))
    X = op.solve(-Q)
    if symmetric:
        X = 0.5 * (X + X.T)
    if steps <= 0 or not np.all(np.isfinite(X)):
        return X, op, 0  # steps = 0: the plain balanced Bartels-Stewart solution, as documented
    # Mixed-precision iterative refinement. The corrections contract by about cond * eps per
    # step; a step is kept only once the *next* correction shows that contraction (ratio
    # below REFINE_CONTRACTION), or when it is already below the rounding of X. Where
    # cond * eps >~ 1 the first correction is itself noise: on a loop with ||A_F|| = 9e6 and
    # eigenvalues of -0.5 it reduced the residual but made the cost 40 times less accurate,
    # so an uncontracting refinement is discarded and the plain solution returned.
    Xh, Xl = X, np.zeros_like(X)  # the iterate is the unevaluated sum Xh + Xl
    used = 0
    tiny = 4.0 * _EPS * float(np.linalg.norm(X))
    pending: np.ndarray | None = None  # a correction computed but not yet confirmed
    last = np.inf
    for _ in range(steps + 1):
        bh, bl = (Xh, Xl) if pending is None else add_correction(Xh, Xl, pending)
        R = dd_lyapunov_residual(Ae, bh, bl, Q, symmetric, Ael, Ql)
        dX = op.solve(-R)
        if symmetric:
            dX = 0.5 * (dX + dX.T)
        size = float(np.linalg.norm(dX))
        if not np.isfinite(size):
            break
        if pending is not None:
            if not size <= REFINE_CONTRACTION * last:
                break  # no contraction: the pending correction is noise; drop it
            Xh, Xl, used = bh, bl, used + 1
            pending = None
        if size <= tiny:
            Xh, Xl = add_correction(Xh, Xl, dX)
            used += 1
            break
        if used >= steps:
            break
        pending, last = dX, size
    X = Xh + Xl
    if symmetric:
        X = 0.5 * (X + X.T)
    return X, op, used

