"""The step ``x_{k+1} = F_k(theta) x_k`` of the time-periodic (LTP) sampled loop with its
``theta`` derivatives for any controller structure: ``F_k = Abar_k + Bbar_k K(theta) Cbar``,
``dF_k / dtheta_i = Bbar_k J_i Cbar`` with ``J = dK/dtheta`` at the current ``theta`` (``E`` of
an affine structure, the local Jacobian of a block structure,
:meth:`mancal.loop.blocks.BlockStructure.jacobian`), and for a nonaffine map the curvature
``d^2 F_k / dtheta_i dtheta_j = Bbar_k (d^2 K / dtheta_i dtheta_j) Cbar``, one per sample (the
LTI rows carry the same term as one matrix, :attr:`mancal.loop.loop_derivatives.LoopDerivatives.d2A`).

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import decentralized_p
>>> from mancal.loop.ltv_step import ltv_loop_step
>>> st = ltv_loop_step(np.full((2, 1, 1), 0.5), np.ones((2, 1, 1)), np.ones((1, 1)), decentralized_p(1, 1), [0.1])
>>> st.F[:, 0, 0].tolist(), st.D2 is None
([0.6, 0.6], True)
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.loop.response import LinearStep

__all__ = ["CurvedStep", "gain_directions", "ltv_loop_step"]


class CurvedStep(LinearStep):
    """A time-varying :class:`mancal.loop.response.LinearStep` whose second derivatives
    ``D2_kij = B_k M_ij`` change with the sample (``M_ij = d^2 K / dtheta_i dtheta_j Cbar``):
    never formed, applied as ``B_k (M_ij v)``.

    Parameters
    ----------
    F : ndarray, shape (..., steps, n, n)
    D : ndarray, shape (..., steps, p, n, n)
    B : ndarray, shape (..., steps, n, r)
    M : ndarray, shape (p, p, r, n)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import propagate
    >>> from mancal.loop.ltv_step import CurvedStep
    >>> st = CurvedStep(np.full((2, 1, 1), 0.5), np.ones((2, 1, 1, 1)), np.ones((2, 1, 1)), np.full((1, 1, 1, 1), 2.0))
    >>> propagate(st, [1.0]).d2X.ravel().tolist()      # d2x_1 = D2 x_0 = 2, d2x_2 = 0.5 * 2 + 2 * 1 * 1 + 2 * 0.5
    [0.0, 2.0, 4.0]
    """

    def __init__(self, F: Any, D: Any, B: Any, M: Any):
        super().__init__(F, D, time_varying=True)
        self.B = np.asarray(B, dtype=float)
        self.M = np.asarray(M, dtype=float)
        self._MT = np.ascontiguousarray(self.M.reshape(-1, self.M.shape[-1]).T)     # (n, p p r)

    def d2apply(self, k: int, v: np.ndarray) -> np.ndarray:
        """``B_k M_ij v`` for ``v`` (..., n) -> (..., p, p, n)."""
        p, r = self.p, self.M.shape[-2]
        w = (v @ self._MT).reshape(v.shape[:-1] + (p * p, r))
        BkT = np.swapaxes(self.B[..., k, :, :], -1, -2)                 # (batch..., r, n)
        # B's batch axes lead v's (the phases of a grid before the points)
        extra = v.ndim - 1 - (BkT.ndim - 2)
        out = w @ BkT.reshape(BkT.shape[:-2] + (1,) * max(extra, 0) + BkT.shape[-2:])
        return out.reshape(v.shape[:-1] + (p, p, self.n))


def gain_directions(par: Any, theta: Any, second: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``K(theta)``, ``dK/dtheta`` at ``theta`` and, for a nonaffine structure when ``second``,
    ``d^2 K / dtheta^2`` (``None`` for an affine one: ``K`` has no curvature).

    Parameters
    ----------
    par : ControllerParametrization or BlockStructure
    theta : array_like, shape (p,)
    second : bool

    Returns
    -------
    K : ndarray, shape (m + nk, q + nk)
    J : ndarray, shape (p, m + nk, q + nk)
    d2K : ndarray, shape (p, p, m + nk, q + nk), or None

    Examples
    --------
    >>> from mancal.loop.augment import decentralized_p
    >>> from mancal.loop.ltv_step import gain_directions
    >>> K, J, d2K = gain_directions(decentralized_p(2, 2), [1.0, 2.0], True)
    >>> K.tolist(), J.shape, d2K
    ([[1.0, 0.0], [0.0, 2.0]], (2, 2, 2), None)
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    J = np.asarray(par.jacobian(theta), dtype=float)
    d2K = None if (par.affine or not second) else np.asarray(par.second(theta), dtype=float)
    return np.asarray(par.K(theta), dtype=float), J, d2K


def ltv_loop_step(Abar: np.ndarray, Bbar: np.ndarray, Cbar: np.ndarray, par: Any, theta: Any,
                  second: bool = True) -> LinearStep:
    """The loop's step ``F_k = Abar_k + Bbar_k K(theta) Cbar`` with ``D_ki = Bbar_k J_i Cbar``
    and, for a nonaffine structure, the curvature (:class:`CurvedStep`).

    Parameters
    ----------
    Abar : ndarray, shape (..., steps, n, n)
    Bbar : ndarray, shape (..., steps, n, m + nk)
    Cbar : ndarray, shape (q + nk, n)
    par : ControllerParametrization or BlockStructure
        The discrete structure.
    theta : array_like, shape (p,)
    second : bool
        Carry the curvature (needed for second derivatives of the response only).

    Returns
    -------
    LinearStep
        Time-varying; a :class:`CurvedStep` for a nonaffine structure with ``second``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.blocks import Block, block_structure
    >>> from mancal.loop.ltv_step import ltv_loop_step
    >>> par = block_structure([Block("gain", {"k": 1.0}, free=("k",))], 1, 1)
    >>> st = ltv_loop_step(np.zeros((3, 1, 1)), np.ones((3, 1, 1)), np.ones((1, 1)), par, [2.0])
    >>> type(st).__name__, st.F.shape, st.D.shape
    ('LinearStep', (3, 1, 1), (3, 1, 1, 1))
    """
    K, J, d2K = gain_directions(par, theta, second)
    F = Abar + Bbar @ (K @ Cbar)
    D = Bbar[..., None, :, :] @ (J @ Cbar)                       # (..., steps, p, n, n)
    if d2K is None or not np.any(d2K):
        return LinearStep(F, D, time_varying=True)
    return CurvedStep(F, D, Bbar, d2K @ Cbar)
