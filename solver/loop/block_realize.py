"""The state-space realizations of the blocks of :mod:`mancal.loop.blocks`, their series and
parallel connection, and the exact zero-order hold of a unit, on object arrays whose entries
are floats or CasADi expressions (so one code builds the numbers and the AD graph).

Examples
--------
>>> import numpy as np
>>> from mancal.loop.block_realize import realize
>>> A, B, C, D = realize("derivative", {"k": 2.0, "tau_s": 0.5})
>>> A.tolist(), B.tolist(), C.tolist(), D.tolist()
([[-2.0]], [[2.0]], [[-4.0]], [[4.0]])
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

__all__ = ["realize", "series", "parallel", "expm_taylor", "zoh_unit", "ZOH_RANGE"]

#: Largest ``||A_K||_inf Ts`` of a unit for which the sampled map is exact to rounding (the
#: hold's ``B`` block is linear in ``B_K``, so only ``A_K`` sets the series' remainder).
ZOH_RANGE = 100.0
#: Scaling ``2^-SQUARINGS`` and Taylor degree of :func:`expm_taylor`.
SQUARINGS, TAYLOR = 10, 8


def realize(kind: str, v: Mapping[str, Any], order: int = 0, n_in: int = 1, n_out: int = 1) -> tuple:
    """``(A, B, C, D)`` object arrays of a block from its parameter values (floats or SX).

    The realizations settle on their input where they have a DC path (the filters' states
    are scaled so: ``z = u`` at rest), so a settled controller state seldom depends on theta;
    the second-order ones keep ``w`` in both rows of ``A`` (states of one scale).

    Parameters
    ----------
    kind : str
        A block kind of :data:`mancal.loop.blocks.KINDS`.
    v : mapping of str to float or CasADi SX
        The parameters by name (a statespace block's entries ``A11``.., ``B1``.., ``C1``.., ``D``).
    order, n_in, n_out : int
        A statespace block's order, inputs and outputs.

    Returns
    -------
    tuple of ndarray (object)
        ``A`` (n, n), ``B`` (n, n_in), ``C`` (n_out, n), ``D`` (n_out, n_in).

    Examples
    --------
    >>> from mancal.loop.block_realize import realize
    >>> realize("gain", {"k": 3.0})[3].tolist()
    [[3.0]]
    """
    tp = 2.0 * math.pi

    def arr(rows: list) -> np.ndarray:
        return np.array(rows, dtype=object)

    if kind == "gain":
        return np.empty((0, 0), object), np.empty((0, 1), object), np.empty((1, 0), object), arr([[v["k"]]])
    if kind == "integrator":
        if "leak_hz" not in v:
            return arr([[0.0]]), arr([[1.0]]), arr([[v["k"]]]), arr([[0.0]])
        wl = tp * v["leak_hz"]
        return arr([[-wl]]), arr([[wl]]), arr([[v["k"] / wl]]), arr([[0.0]])
    if kind == "derivative":
        it = 1.0 / v["tau_s"]
        return arr([[-it]]), arr([[it]]), arr([[-v["k"] * it]]), arr([[v["k"] * it]])
    if kind == "leadlag":
        wz, wp = tp * v["f_zero_hz"], tp * v["f_pole_hz"]
        return arr([[-wp]]), arr([[wp]]), arr([[(wz - wp) / wz]]), arr([[wp / wz]])
    if kind == "lowpass":
        w = tp * v["f_hz"]
        return arr([[-w]]), arr([[w]]), arr([[1.0]]), arr([[0.0]])
    if kind in ("lowpass2", "notch"):
        w = tp * v["f_hz"]
        zp = v["zeta"] if kind == "lowpass2" else v["zeta_p"]
        A = arr([[0.0, w], [-w, -2.0 * zp * w]])
        B = arr([[0.0], [w]])
        if kind == "lowpass2":
            return A, B, arr([[1.0, 0.0]]), arr([[0.0]])
        return A, B, arr([[0.0, 2.0 * (v["zeta_z"] - zp)]]), arr([[1.0]])
    mats = []
    for key, shape in (("A", (order, order)), ("B", (order, n_in)), ("C", (n_out, order)), ("D", (n_out, n_in))):
        X = np.empty(shape, dtype=object)
        for idx in np.ndindex(*shape):
            X[idx] = v[key + "".join(str(i + 1) for i in idx) if X.size > 1 else key]
        mats.append(X)
    return tuple(mats)


def series(first: tuple, second: tuple) -> tuple:
    """``second`` after ``first``: ``A = [[A1, 0], [B2 C1, A2]]``, ``B = [B1; B2 D1]``,
    ``C = [D2 C1, C2]``, ``D = D2 D1``.

    Parameters
    ----------
    first, second : tuple of ndarray
        ``(A, B, C, D)`` each; ``second``'s input is ``first``'s output.

    Returns
    -------
    tuple of ndarray
        The series connection's ``(A, B, C, D)``.

    Examples
    --------
    >>> from mancal.loop.block_realize import realize, series
    >>> series(realize("gain", {"k": 2.0}), realize("gain", {"k": 3.0}))[3].tolist()
    [[6.0]]
    """
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.zeros((n1 + n2, n1 + n2), dtype=object)
    A[:n1, :n1], A[n1:, n1:], A[n1:, :n1] = A1, A2, B2 @ C1 if n1 and n2 else np.zeros((n2, n1))
    B = np.vstack([B1, B2 @ D1]) if n1 + n2 else np.zeros((0, D1.shape[1]), dtype=object)
    C = np.hstack([D2 @ C1, C2]) if n1 + n2 else np.zeros((D2.shape[0], 0), dtype=object)
    return A, B, C, D2 @ D1


def parallel(one: tuple, other: tuple) -> tuple:
    """The sum of two systems of one input and output size.

    Parameters
    ----------
    one, other : tuple of ndarray
        ``(A, B, C, D)`` each.

    Returns
    -------
    tuple of ndarray
        ``(blkdiag(A1, A2), [B1; B2], [C1, C2], D1 + D2)``.

    Examples
    --------
    >>> from mancal.loop.block_realize import parallel, realize
    >>> parallel(realize("gain", {"k": 2.0}), realize("gain", {"k": 3.0}))[3].tolist()
    [[5.0]]
    """
    A1, B1, C1, D1 = one
    A2, B2, C2, D2 = other
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.zeros((n1 + n2, n1 + n2), dtype=object)
    A[:n1, :n1], A[n1:, n1:] = A1, A2
    return A, np.vstack([B1, B2]), np.hstack([C1, C2]), D1 + D2


def expm_taylor(M: np.ndarray) -> np.ndarray:
    """``expm(M)`` by scaling, a degree-:data:`TAYLOR` Taylor series and squaring (object
    arrays: the CasADi expression). While ``||M|| <=`` :data:`ZOH_RANGE` the series'
    remainder ``(||M|| 2^-10)^9 / 9!`` of the scaled step is below ``3e-15``, and below ``1e-11``
    after the ``2^10`` of the squarings; at the ``||M|| ~ 1`` of a controller sampled well
    above its poles it is far below rounding.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Floats or CasADi expressions (object array).

    Returns
    -------
    ndarray, shape (n, n)

    Examples
    --------
    >>> import numpy as np, scipy.linalg
    >>> from mancal.loop.block_realize import expm_taylor
    >>> M = np.array([[0.0, 3.0], [-3.0, -1.0]])
    >>> bool(np.allclose(expm_taylor(M.astype(object)).astype(float), scipy.linalg.expm(M), rtol=1e-13))
    True
    """
    n = M.shape[0]
    X = M * (2.0 ** -SQUARINGS)
    I = np.eye(n, dtype=object)
    E = I + X / float(math.factorial(TAYLOR))
    for k in range(TAYLOR - 1, 0, -1):           # Horner: I + X/1 (I + X/2 (... ))
        E = I + (X @ E) / float(k)
    for _ in range(SQUARINGS):
        E = E @ E
    return E


def zoh_unit(sys: tuple, Ts: float) -> tuple:
    """The exact zero-order hold of one unit: ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] Ts)``,
    ``C`` and ``D`` unchanged (the sampled reading held over the sample).

    Parameters
    ----------
    sys : tuple of ndarray
        ``(A, B, C, D)``.
    Ts : float
        Sampling period, s.

    Returns
    -------
    tuple of ndarray
        ``(Ad, Bd, C, D)``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.block_realize import realize, zoh_unit
    >>> Ad, Bd, C, D = zoh_unit(realize("lowpass", {"f_hz": 1.0}), 0.1)
    >>> a = np.exp(-0.2 * np.pi)
    >>> bool(np.isclose(float(Ad[0, 0]), a)), bool(np.isclose(float(Bd[0, 0]), 1 - a))
    (True, True)
    """
    A, B, C, D = sys
    n, r = B.shape
    if n == 0:
        return sys
    M = np.zeros((n + r, n + r), dtype=object)
    M[:n, :n], M[:n, n:] = A * Ts, B * Ts
    E = expm_taylor(M)
    return E[:n, :n], E[:n, n:], C, D
