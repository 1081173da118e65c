"""The one split of a second-order plant ``x = [q; q']`` into its blocks.

A mechanical plant ``q'' = A21 q + A22 q' + B2 u`` with ``p`` positions has the state-space
form ``A = [[0, I_p], [A21, A22]]``, ``B = [0; B2]`` with ``n = 2p`` states, positions first.
Designs that pair each input with one position (PD2p ``F = [p I, d I]``, the decentralized
PD pattern) need ``m = p``; the scaling of the structured NLPs and the region locator use the
blocks themselves. Every such use goes through this module, so "second order" means the same
thing (the exact pattern) everywhere.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["SecondOrderBlocks", "second_order_blocks", "positions_for_inputs"]


@dataclass(frozen=True)
class SecondOrderBlocks:
    """The blocks of ``A = [[0, I], [A21, A22]]`` (and ``B = [0; B2]``).

    Attributes
    ----------
    p : int
        Number of positions (``n = 2p``).
    A21 : ndarray, shape (p, p)
        Stiffness block (1/s^2 in physical units).
    A22 : ndarray, shape (p, p)
        Damping block (1/s).
    B2 : ndarray, shape (p, m) or None
        Input block, when ``B`` was given.
    """

    p: int
    A21: np.ndarray
    A22: np.ndarray
    B2: np.ndarray | None = None


def second_order_blocks(A: Any, B: Any = None) -> SecondOrderBlocks | None:
    """The blocks when ``A = [[0, I_p], [A21, A22]]`` (and ``B = [0; B2]``) exactly, else None.

    Parameters
    ----------
    A : array_like, shape (n, n)
        The state matrix, positions first then velocities.
    B : array_like, shape (n, m), optional
        If given, its first ``p`` rows must be zero too.

    Returns
    -------
    SecondOrderBlocks or None
        ``None`` for odd ``n`` or any entry off the pattern (the test is exact: the pattern
        is built, not computed, in every model of the package).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.second_order import second_order_blocks
    >>> A = np.array([[0.0, 1.0], [4.0, -0.5]])
    >>> blocks = second_order_blocks(A, np.array([[0.0], [2.0]]))
    >>> blocks.p, blocks.A21.tolist(), blocks.B2.tolist()
    (1, [[4.0]], [[2.0]])
    >>> second_order_blocks(np.eye(2)) is None
    True
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] % 2 or A.shape[0] == 0:
        return None
    p = A.shape[0] // 2
    if np.any(A[:p, :p] != 0.0) or np.any(A[:p, p:] != np.eye(p)):
        return None
    B2 = None
    if B is not None:
        Bm = np.asarray(B, dtype=float)
        if Bm.ndim != 2 or Bm.shape[0] != A.shape[0] or np.any(Bm[:p] != 0.0):
            return None
        B2 = Bm[p:]
    return SecondOrderBlocks(p=p, A21=A[p:, :p], A22=A[p:, p:], B2=B2)


def positions_for_inputs(n: int, m: int | None = None, *, what: str = "this design") -> int:
    """Number of positions ``p = n/2`` of a second-order state, checking ``m = p`` inputs.

    Parameters
    ----------
    n : int
        Number of states (positions then velocities).
    m : int, optional
        Number of inputs; when given it must equal ``p`` (one input per position).
    what : str
        Subject of the error messages (e.g. ``"PD2p"``, ``"structure 'pd2p'"``).

    Returns
    -------
    int
        ``p = n // 2``.

    Raises
    ------
    ArgumentError
        ``"<what> needs an even number of states (positions then velocities), got n = ..."``
        or ``"<what> needs one input per position (m = n/2 = p), got m = ..."``.

    Examples
    --------
    >>> from mancal.linalg.second_order import positions_for_inputs
    >>> positions_for_inputs(8, 4, what="PD2p")
    4
    >>> positions_for_inputs(8, 2, what="PD2p")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: PD2p needs one input per position (m = n/2 = 4), got m = 2
    """
    if n % 2:
        raise ArgumentError(f"{what} needs an even number of states (positions then velocities), got n = {n}")
    p = n // 2
    if m is not None and m != p:
        raise ArgumentError(f"{what} needs one input per position (m = n/2 = {p}), got m = {m}")
    return p
