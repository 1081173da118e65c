"""The one validation of LQ weight matrices (``Q``, ``R``, ``W``) used throughout mancal.

The parameter loader (:mod:`mancal.model.params`), the design layer
(:func:`mancal.laws.cost.system_matrices`), the Riccati solver
(:func:`mancal.linalg.riccati.care`) and the structured designs (the initial-state weight
``W``) all call :func:`check_weight`, so a weight is accepted or refused by the same rule
everywhere, with the same words; only the exception class and a location prefix (the file
name, for the loader) differ.

Rules (``lam`` are the eigenvalues of the symmetric part, ``top = max |lam|``):

* symmetric: ``|W - W'| <= 1e-12 |W| + 1e-14 max(1, max|W|)`` entrywise (rounding of
  entries written with 16 digits);
* positive semidefinite: ``min lam >= -1e-12 top`` (an eigenvalue that small is rounding of
  a zero one);
* positive definite: ``min lam > 1e-12 top`` (condition number below ``1e12``: a weight
  closer to singular gives a gain of rounding-error accuracy);
* nonzero (for ``W``): ``top > 0``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["check_weight", "SYMMETRY_RTOL", "EIGENVALUE_RTOL"]

SYMMETRY_RTOL = 1e-12
EIGENVALUE_RTOL = 1e-12


def check_weight(W: Any, name: str, *, definite: bool = False, nonzero: bool = False,
                 error: type[Exception] = ArgumentError, prefix: str = "") -> np.ndarray:
    """Validate a symmetric positive (semi)definite weight and return its symmetric part.

    Parameters
    ----------
    W : array_like, shape (n, n)
        A real finite square matrix (shape and finiteness are the caller's checks; see
        :func:`mancal.linalg.lyapunov.check_matrix`).
    name : str
        Name used in messages (``"Q"``, ``"weights.R"``, ``"W"``).
    definite : bool
        Require positive definite (``R``); default positive semidefinite (``Q``, ``W``).
    nonzero : bool
        Refuse the zero matrix (``W``: a zero initial-state weight makes every cost zero).
    error : type
        Exception class raised (the loader raises :class:`mancal.errors.ParameterError`).
    prefix : str
        Put before the message (the loader passes ``"<file>: "``).

    Returns
    -------
    ndarray, shape (n, n)
        ``(W + W') / 2``.

    Raises
    ------
    error
        ``"<prefix><name> must be symmetric"``, ``"... must be positive definite (smallest
        eigenvalue ...)"``, ``"... must be positive semidefinite (smallest eigenvalue ...)"``
        or ``"... must be positive semidefinite and nonzero (...)"``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.weights import check_weight
    >>> check_weight(np.diag([1.0, 0.0]), "Q")
    array([[1., 0.],
           [0., 0.]])
    >>> check_weight(-np.eye(1), "R", definite=True)
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: R must be positive definite (smallest eigenvalue -1)
    """
    M = np.asarray(W, dtype=float)
    big = float(np.abs(M).max()) if M.size else 0.0
    if not np.allclose(M, M.T, rtol=SYMMETRY_RTOL, atol=1e-14 * max(1.0, big)):
        raise error(f"{prefix}{name} must be symmetric")
    S = 0.5 * (M + M.T)
    lam = np.linalg.eigvalsh(S) if S.size else np.zeros(1)
    top = float(np.abs(lam).max())
    low = float(lam.min())
    if nonzero and not top > 0.0:
        raise error(f"{prefix}{name} must be positive semidefinite and nonzero (it is zero)")
    if definite:
        if not low > EIGENVALUE_RTOL * top or top == 0.0:
            raise error(f"{prefix}{name} must be positive definite (smallest eigenvalue {low:.3g})")
    elif low < -EIGENVALUE_RTOL * top:
        what = "positive semidefinite and nonzero" if nonzero else "positive semidefinite"
        raise error(f"{prefix}{name} must be {what} (smallest eigenvalue {low:.3g})")
    return S
