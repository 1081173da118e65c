"""Compensated (double-double) matrix products for residuals, portable across platforms.

The residual of a computed Lyapunov or Riccati solution is a difference of large, nearly
equal terms: on an ill-conditioned loop (``||A_F|| ~ 1e7``, cost ``~1e9``) the terms are a
million times the residual, and the residual formed in double precision is mostly rounding.
Iterative refinement and a-posteriori error estimates need the residual to a few correct
digits, so it is formed here with error-free transformations (Knuth's TwoSum, Dekker's
TwoProduct) in about twice the working precision, as in Ogita, Rump & Oishi, *Accurate sum
and dot product*, SIAM J. Sci. Comput. 26 (2005). Unlike ``numpy.longdouble`` (80-bit on
x86 Linux, plain double on Windows and macOS/arm64) this gives the same accuracy everywhere.

Products are vectorized over all ``n^3`` terms at once and summed by a cascade of TwoSums
(``log2 n`` levels), so a residual costs a few tens of NumPy operations on ``n^3`` arrays --
about 0.1 ms for ``n = 10``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["two_sum", "two_prod", "matmul_dd", "dd_sum", "add_correction", "DD_EPS"]

_SPLIT = 134217729.0  # 2^27 + 1 (Dekker's splitting constant for binary64)
#: Relative accuracy of a compensated product (about ``eps^2``; a product of ``n`` terms is
#: accurate to ``eps |C| + n eps^2 |A||B|`` entrywise).
DD_EPS = float(np.finfo(float).eps) ** 2


def two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``s + e = a + b`` exactly, ``s = fl(a + b)`` (Knuth).

    Parameters
    ----------
    a, b : float or ndarray
        Summands, of shapes that broadcast against each other.

    Returns
    -------
    s : float or ndarray
        The rounded sum ``fl(a + b)``, of the broadcast shape.
    e : float or ndarray
        Its rounding error, of the same shape: ``s + e == a + b`` exactly (barring overflow).

    Examples
    --------
    >>> from mancal.linalg.compensated import two_sum
    >>> s, e = two_sum(1.0, 1e-17)
    >>> float(s), float(e)
    (1.0, 1e-17)
    """
    s = np.add(a, b)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    return s, e


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = _SPLIT * a
    hi = c - (c - a)
    return hi, a - hi


def two_prod(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``p + e = a b`` exactly, ``p = fl(a b)`` (Dekker; no overflow for ``|a|, |b| < 1e150``).

    Parameters
    ----------
    a, b : float or ndarray
        Factors, of shapes that broadcast against each other.

    Returns
    -------
    p : float or ndarray
        The rounded product ``fl(a b)``, of the broadcast shape.
    e : float or ndarray
        Its rounding error, of the same shape: ``p + e == a b`` exactly.

    Examples
    --------
    >>> from mancal.linalg.compensated import two_prod
    >>> p, e = two_prod(1.0 + 2.0**-30, 1.0 + 2.0**-30)
    >>> float(e) == 2.0**-60
    True
    """
    p = np.multiply(a, b)
    ah, al = _split(np.asarray(a, dtype=float))
    bh, bl = _split(np.asarray(b, dtype=float))
    e = al * bl - (((p - ah * bh) - al * bh) - ah * bl)
    return p, e


def matmul_dd(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A @ B`` as an unevaluated sum ``hi + lo`` accurate to about ``eps^2``.

    Parameters
    ----------
    A : ndarray, shape (p, q)
        Left factor.
    B : ndarray, shape (q, r)
        Right factor.

    Returns
    -------
    hi, lo : ndarray, shape (p, r)
        ``hi = fl(hi + lo)``; ``|hi + lo - A B| <~ eps^2 (q + log2 q) |A||B|`` entrywise.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.compensated import matmul_dd
    >>> A = np.array([[1e16, 1.0, -1e16]])
    >>> B = np.ones((3, 1))
    >>> float((A @ B)[0, 0]), float(sum(matmul_dd(A, B))[0, 0])
    (0.0, 1.0)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    p, e = two_prod(A[:, :, None], B[None, :, :])  # (p, q, r): every term, exactly
    s, c = p, e
    # Cascaded pairwise summation over the middle axis; the TwoSum errors go into c.
    while s.shape[1] > 1:
        if s.shape[1] % 2:
            s = np.concatenate([s, np.zeros_like(s[:, :1])], axis=1)
            c = np.concatenate([c, np.zeros_like(c[:, :1])], axis=1)
        s, r = two_sum(s[:, 0::2], s[:, 1::2])
        c = c[:, 0::2] + c[:, 1::2] + r
    hi, lo = two_sum(s[:, 0], c[:, 0])
    return hi, lo


def dd_sum(parts: list[np.ndarray]) -> np.ndarray:
    """``sum(parts)`` with a compensated accumulation, rounded once at the end.

    Parameters
    ----------
    parts : list of ndarray, all of one shape
        The terms to add.

    Returns
    -------
    ndarray, shape of the parts
        Accurate to about ``eps |sum| + len(parts) eps^2 sum |parts|`` entrywise.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.compensated import dd_sum
    >>> float(dd_sum([np.array(1e16), np.array(1.0), np.array(-1e16)]))
    1.0
    """
    acc = np.zeros_like(parts[0])
    comp = np.zeros_like(parts[0])
    for t in parts:
        acc, r = two_sum(acc, t)
        comp = comp + r
    return acc + comp


def add_correction(Xh: np.ndarray, Xl: np.ndarray, dX: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Xh + Xl) + dX`` as a renormalized pair ``(hi, lo)``, ``hi = fl(hi + lo)``.

    Parameters
    ----------
    Xh, Xl : ndarray, any shape
        An unevaluated sum (e.g. an iterate of a refinement, ``Xl`` of rounding size).
    dX : ndarray
        A correction of the same shape.

    Returns
    -------
    hi, lo : ndarray
        The renormalized sum, of the shape of ``Xh``; ``lo`` is of rounding size of ``hi``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.compensated import add_correction
    >>> hi, lo = add_correction(np.array(1.0), np.array(0.0), np.array(2.0**-60))
    >>> float(hi), float(lo) == 2.0**-60
    (1.0, True)
    """
    h, e = two_sum(Xh, dX)
    return two_sum(h, Xl + e)
