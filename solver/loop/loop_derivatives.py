"""The loop's cost matrix ``P(theta)`` with exact first and contracted second derivatives in the
controller's parameters: the forward-sensitivity Lyapunov solves the constrained design
(:mod:`mancal.loop.constrained`, section *Derivatives*) is built on.

Examples
--------
>>> from mancal.loop.augment import augment, decentralized_p
>>> from mancal.loop.loop_derivatives import LoopDerivatives
>>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
>>> float(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).P[0, 0])
0.5
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.linalg.stein import solve_stein
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.loop.sampled import DiscreteAugmented, spectral_radius

__all__ = ["LoopDerivatives", "sym"]

_NAME = "closed loop Abar + Bbar K Cbar"


def sym(X: np.ndarray) -> np.ndarray:
    """The symmetric part ``(X + X') / 2`` (Lyapunov right-hand sides and Hessians are symmetric
    up to rounding; the solvers and eigenvalue routines want them exactly so).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.loop_derivatives import sym
    >>> sym(np.array([[0.0, 2.0], [0.0, 0.0]])).tolist()
    [[0.0, 1.0], [1.0, 0.0]]
    """
    return 0.5 * (X + X.T)


class LoopDerivatives:
    """``P(theta)``, its first derivatives ``dP_i`` and contracted second derivatives, for the
    continuous (:class:`AugmentedPlant`) or sampled (:class:`DiscreteAugmented`) loop.

    Parameters
    ----------
    loop : AugmentedPlant or DiscreteAugmented
    par : ControllerParametrization
        Continuous for an ``AugmentedPlant``, discrete for a ``DiscreteAugmented``.
    theta : array_like, shape (p,)

    Raises
    ------
    NumericalError
        The loop is not stable (not Hurwitz, or not Schur for a sampled loop); it has no cost.

    Attributes
    ----------
    discrete : bool
    K, Acl, P : ndarray
        ``Acl`` is ``Phi`` for a sampled loop.
    dP : list of ndarray
        ``dP/dtheta_i``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> float(ev.P[0, 0]), np.round(ev.trace_hessian(np.eye(1)), 6).tolist()
    (0.5, [[0.25]])
    """

    def __init__(self, loop: AugmentedPlant | DiscreteAugmented, par: ControllerParametrization, theta: Any):
        self.loop = loop
        self.par = par
        self.discrete = isinstance(loop, DiscreteAugmented)
        if (par.m, par.q, par.nk) != (loop.m, loop.q, loop.nk):
            raise ArgumentError(f"parametrization (m, q, nk) = {(par.m, par.q, par.nk)} does not fit the loop's "
                                f"{(loop.m, loop.q, loop.nk)}")
        self.theta = np.asarray(theta, dtype=float).reshape(-1)
        K = par.K(self.theta)
        self.K = K
        B, C, Rb = loop.Bbar, loop.Cbar, loop.Rbar
        A = loop.Abar + B @ K @ C
        self.Acl = A
        if not np.all(np.isfinite(A)):
            raise NumericalError("the closed loop has non-finite entries")
        if self.discrete:
            r = spectral_radius(A)
            if not r < 1.0:
                raise NumericalError(f"the sampled closed loop is not Schur-stable (spectral radius {r:.6g})")
            self.stability = r
        else:
            a = float(np.max(np.linalg.eigvals(A).real))
            if not a < 0.0:
                raise NumericalError(f"the closed loop is not Hurwitz (spectral abscissa {a:.6g} 1/s)")
            self.stability = a
        KC = K @ C
        Qcl = loop.Qbar + KC.T @ Rb @ KC
        if self.discrete:
            S = loop.Sbar
            Qcl = Qcl + S @ KC + KC.T @ S.T
        self.P = self._solve_cost(sym(Qcl))
        self.EC = [Ei @ C for Ei in par.E]
        self.dA = [B @ ec for ec in self.EC]
        self.dP = []
        for ec, dA in zip(self.EC, self.dA):
            dQ = ec.T @ Rb @ KC + KC.T @ Rb @ ec
            if self.discrete:
                dQ = dQ + S @ ec + ec.T @ S.T
                rhs = dA.T @ self.P @ A + A.T @ self.P @ dA + dQ
            else:
                rhs = dA.T @ self.P + self.P @ dA + dQ
            self.dP.append(self._solve_cost(sym(rhs)))
        self._chol: np.ndarray | None = None

    # -- Lyapunov solves -------------------------------------------------------------------
    def _solve_cost(self, M: np.ndarray) -> np.ndarray:
        """``X`` with ``Acl' X + X Acl + M = 0`` (or ``X = Phi' X Phi + M``)."""
        if self.discrete:
            return solve_stein(self.Acl.T, M, "the cost")
        return solve_lyapunov(self.Acl, M, transpose=True, name=_NAME)

    def gramian(self, Y: Any) -> np.ndarray:
        """``L_Y`` with ``Acl L + L Acl' + Y = 0`` (or ``L = Phi L Phi' + Y``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).gramian([[4.0]]).tolist()
        [[1.0]]
        """
        Y = sym(np.asarray(Y, dtype=float))
        if self.discrete:
            return solve_stein(self.Acl, Y, "the Gramian")
        return solve_lyapunov(self.Acl, Y, name=_NAME)

    # -- tr(P Y) and its derivatives -------------------------------------------------------
    def trace_gradient(self, Y: Any) -> np.ndarray:
        """``d tr(P Y) / dtheta``, shape (p,).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> np.round(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).trace_gradient([[1.0]]), 6).tolist()
        [-0.25]
        """
        Y = np.asarray(Y, dtype=float)
        return np.array([float(np.sum(dP * Y)) for dP in self.dP])

    def trace_hessian(self, Y: Any, L: np.ndarray | None = None) -> np.ndarray:
        """``d2 tr(P Y) / dtheta2``, shape (p, p), from the Gramian ``L_Y`` (one solve).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> np.round(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).trace_hessian([[1.0]]), 6).tolist()
        [[0.25]]
        """
        if L is None:
            L = self.gramian(Y)
        Rb = self.loop.Rbar
        p = len(self.dP)
        if self.discrete:
            G = [dA @ L @ self.Acl.T for dA in self.dA]
        else:
            G = [dA @ L for dA in self.dA]
        # T[i, j] = tr(dP_j G_i)
        T = np.array([[float(np.sum(self.dP[j] * G[i].T)) for j in range(p)] for i in range(p)])
        H = 2.0 * (T + T.T)
        for i in range(p):
            ri = Rb @ self.EC[i] @ L
            for j in range(i, p):
                v = 2.0 * float(np.sum(self.EC[j] * ri))          # 2 tr(EC_i' R EC_j L)
                if self.discrete:
                    v += 2.0 * float(np.sum((self.dA[i].T @ self.P @ self.dA[j]) * L.T))
                H[i, j] += v
                if j != i:
                    H[j, i] += v
        return sym(H)

    # -- P^-1 -----------------------------------------------------------------------------
    def P_solve(self, v: np.ndarray) -> np.ndarray:
        """``P^-1 v`` (Cholesky; refuses a singular ``P``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).P_solve(np.array([2.0])).round(9).tolist()
        [4.0]
        """
        if self._chol is None:
            try:
                self._chol = np.linalg.cholesky(sym(self.P))
            except np.linalg.LinAlgError:
                raise NumericalError("the loop's cost matrix P is not positive definite: some loop state is not "
                                     "seen by the cost, and no ellipsoid of P bounds it") from None
        Lc = self._chol
        return np.linalg.solve(Lc.T, np.linalg.solve(Lc, v))
