"""The discrete Lyapunov (Stein) equation ``X = Phi X Phi' + Q`` for Schur-stable ``Phi``.

SciPy's ``solve_discrete_lyapunov`` maps the equation to a continuous one through a bilinear
transform; on a sampled bearing loop (eigenvalues within a few per cent of the unit circle,
entries from 1 to 1e5) that lost three digits of the cost, enough to spoil finite-difference
checks of its gradient. Here the solution is the series ``X = sum_k Phi^k Q Phi'^k`` summed by
squaring (Smith's doubling: ``X <- X + A X A'``, ``A <- A^2``), which for ``Q >= 0`` adds only
positive semidefinite terms, followed by one correction: the same series on the residual.

Examples
--------
>>> import numpy as np
>>> from mancal.linalg.stein import solve_stein
>>> X = solve_stein(np.array([[0.5]]), np.array([[3.0]]))
>>> float(X[0, 0])                     # 3 / (1 - 0.25)
4.0
"""
from __future__ import annotations

import numpy as np

from mancal.errors import NumericalError

__all__ = ["solve_stein", "stein_doubling"]


def stein_doubling(Phi: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``sum_k Phi^k Q Phi'^k`` by doubling, symmetrized; no residual check.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        Schur-stable.
    Q : ndarray, shape (n, n)
        The constant term.

    Returns
    -------
    ndarray, shape (n, n)
        The summed series, symmetrized.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.stein import stein_doubling
    >>> round(float(stein_doubling(np.array([[0.9]]), np.array([[1.0]]))[0, 0]), 10)
    5.2631578947
    """
    X = np.array(Q, dtype=float, copy=True)
    A = np.array(Phi, dtype=float, copy=True)
    for _ in range(200):
        step = A @ X @ A.T
        X = X + step
        # stop when the added term is below rounding of the sum
        if np.linalg.norm(step) <= 1e-17 * np.linalg.norm(X):
            break
        A = A @ A
        if not np.all(np.isfinite(A)):
            break
    return 0.5 * (X + X.T)


def solve_stein(Phi: np.ndarray, Q: np.ndarray, what: str = "a discrete Lyapunov equation",
                tol: float = 1e-10) -> np.ndarray:
    """Solve ``X = Phi X Phi' + Q`` (``Phi`` Schur-stable) with a checked residual.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        The transition matrix, Schur-stable (all eigenvalues inside the unit circle).
    Q : ndarray, shape (n, n)
        Symmetric.
    what : str
        Named in the error message.
    tol : float
        Largest accepted relative residual
        ``|Phi X Phi' + Q - X| / (2 |Phi|^2 |X| + |Q|)``.

    Returns
    -------
    X : ndarray, shape (n, n)
        The solution, after one correction step on the residual.

    Raises
    ------
    mancal.errors.NumericalError
        The residual is not finite or above ``tol`` (``Phi`` not Schur-stable, or too close
        to the unit circle for the doubling to converge).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.stein import solve_stein
    >>> Phi = np.array([[0.9, 0.2], [0.0, 0.5]])
    >>> X = solve_stein(Phi, np.eye(2))
    >>> bool(np.allclose(Phi @ X @ Phi.T + np.eye(2), X))
    True
    >>> solve_stein(np.array([[1.1]]), np.eye(1), "the cost")
    Traceback (most recent call last):
    ...
    mancal.errors.NumericalError: discrete Lyapunov solve for the cost failed (relative residual nan)
    """
    Phi = np.asarray(Phi, dtype=float)
    Q = np.asarray(Q, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        X = stein_doubling(Phi, Q)
        R = Phi @ X @ Phi.T + Q - X
        X = X + stein_doubling(Phi, 0.5 * (R + R.T))
        res = np.linalg.norm(Phi @ X @ Phi.T + Q - X) / (2 * np.linalg.norm(Phi) ** 2 * np.linalg.norm(X)
                                                          + np.linalg.norm(Q) + 1e-300)
    if not np.isfinite(res) or res > tol:
        raise NumericalError(f"discrete Lyapunov solve for {what} failed (relative residual {res:.1e})")
    return X
