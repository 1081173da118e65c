"""The one definition of "stable" (Hurwitz) used throughout mancal.

A continuous-time matrix ``A`` counts as Hurwitz when every eigenvalue has real part below
``-margin`` with the default margin :func:`hurwitz_margin` ``= 100 n eps ||A||_F``. An
eigenvalue of a matrix is computed with an absolute error of order ``eps ||A||``; an abscissa
within this margin of zero cannot be told from a marginally stable matrix, so it is not counted
as stable. This matters for plants like the academic system, whose open loop has an exact zero
eigenvalue computed as ``+-1e-16``.

Every stability decision of the package goes through :func:`is_hurwitz` (from a matrix) or
:func:`abscissa_is_hurwitz` (from an abscissa already at hand, e.g. read off a Schur form), so
that a gain is never "stable" in one module and "unstable" in another.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["spectral_abscissa", "hurwitz_margin", "is_hurwitz", "abscissa_is_hurwitz", "format_eigenvalues"]

_EPS = float(np.finfo(float).eps)
#: Factor of ``n eps ||A||_F`` in :func:`hurwitz_margin`.
MARGIN_FACTOR = 100.0


def _square_stack(A: Any, name: str = "A") -> np.ndarray:
    arr = np.asarray(A, dtype=float)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ArgumentError(f"{name} must be a square matrix or a stack of them, got shape {arr.shape}")
    return arr


def spectral_abscissa(A: Any) -> Any:
    """Largest real part of the eigenvalues of ``A``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        One matrix or a stack of them.

    Returns
    -------
    float or ndarray, shape (...)
        ``max Re eig(A)`` (in the units of ``A``, e.g. 1/s), a float for one matrix.

    Raises
    ------
    ArgumentError
        Not square, or non-finite entries.

    Examples
    --------
    >>> from mancal.linalg.stability import spectral_abscissa
    >>> spectral_abscissa([[-1.0, 5.0], [0.0, -2.0]])
    -1.0
    """
    arr = _square_stack(A)
    if not np.all(np.isfinite(arr)):
        raise ArgumentError("A has non-finite entries (nan or inf)")
    alpha = np.linalg.eigvals(arr).real.max(axis=-1)
    return float(alpha) if arr.ndim == 2 else alpha


def hurwitz_margin(A: Any) -> Any:
    """The eigenvalue tolerance of :func:`is_hurwitz`: ``100 n eps ||A||_F``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        One matrix or a stack of them.

    Returns
    -------
    float or ndarray, shape (...)
        The margin, in the units of the entries of ``A``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.stability import hurwitz_margin
    >>> f"{hurwitz_margin(np.eye(2)):.3g}"  # 100 * 2 * eps * sqrt(2)
    '6.28e-14'
    """
    arr = np.asarray(A, dtype=float)
    n = arr.shape[-1]
    return MARGIN_FACTOR * n * _EPS * np.linalg.norm(arr, axis=(-2, -1))


def abscissa_is_hurwitz(abscissa: Any, A: Any, margin: float | None = None) -> Any:
    """The Hurwitz test of :func:`is_hurwitz` for an abscissa computed elsewhere.

    Parameters
    ----------
    abscissa : float or ndarray, shape (...)
        ``max Re eig(A)`` (e.g. the largest diagonal entry of a real Schur form of ``A``).
    A : array_like, shape (..., n, n)
        The matrix (only its norm is used, for the margin).
    margin : float, optional
        As in :func:`is_hurwitz`.

    Returns
    -------
    bool or ndarray of bool, shape (...)
        ``abscissa < -margin``; ``False`` for a non-finite abscissa.

    Examples
    --------
    >>> from mancal.linalg.stability import abscissa_is_hurwitz
    >>> abscissa_is_hurwitz(-1e-3, [[-1e-3, 0.0], [0.0, -1.0]]), abscissa_is_hurwitz(-1e-17, [[0.0, 0.0], [0.0, -1.0]])
    (True, False)
    """
    alpha = np.asarray(abscissa, dtype=float)
    tol = hurwitz_margin(A) if margin is None else float(margin)
    ok = np.isfinite(alpha) & (alpha < -tol)
    return bool(ok) if ok.ndim == 0 else ok


def is_hurwitz(A: Any, margin: float | None = None) -> Any:
    """Whether all eigenvalues of ``A`` have real part ``< -margin``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        One matrix or a stack (batched with NumPy; returns an array of bools then).
        Non-finite matrices are not Hurwitz.
    margin : float, optional
        Default :func:`hurwitz_margin` (relative to ``||A||``); pass ``0.0`` for the bare
        test ``max Re(eig) < 0``.

    Returns
    -------
    bool or ndarray of bool
        ``True`` where every eigenvalue lies left of ``-margin``; of shape ``(...)`` for a stack.

    Examples
    --------
    >>> from mancal.linalg.stability import is_hurwitz
    >>> is_hurwitz([[-1.0, 1.0], [0.0, -2.0]]), is_hurwitz([[0.0, 0.0], [0.0, -1.0]])
    (True, False)
    """
    arr = _square_stack(A)
    finite = np.all(np.isfinite(arr), axis=(-2, -1))
    safe = np.where(finite[..., None, None], arr, 0.0)
    alpha = np.linalg.eigvals(safe).real.max(axis=-1)
    ok = abscissa_is_hurwitz(alpha, safe, margin) & finite
    return bool(ok) if arr.ndim == 2 else ok


def format_eigenvalues(eigs: Any) -> str:
    """Eigenvalues as a short one-line list, largest real part first (for messages).

    Parameters
    ----------
    eigs : array_like of complex, any shape
        The eigenvalues (flattened).

    Returns
    -------
    str
        ``[a, b+cj, ...]`` with six significant digits; an imaginary part below ``1e-12 |z|``
        is left out.

    Examples
    --------
    >>> from mancal.linalg.stability import format_eigenvalues
    >>> format_eigenvalues([-1.0, 2.0, -0.5 + 1j, -0.5 - 1j])
    '[2, -0.5-1j, -0.5+1j, -1]'
    """
    ev = np.asarray(eigs, dtype=complex).ravel()
    ev = ev[np.lexsort((ev.imag, -ev.real))]
    parts = []
    for z in ev:
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            parts.append(f"{z.real:.6g}")
        else:
            parts.append(f"{z.real:.6g}{z.imag:+.6g}j")
    return "[" + ", ".join(parts) + "]"
