"""The loop's cost matrix ``P(theta)`` with exact first and contracted second derivatives in the
controller's parameters: the forward-sensitivity Lyapunov solves the constrained design
(:mod:`mancal.loop.constrained`, section *Derivatives*) is built on, all done by the one LQ
engine (:class:`mancal.nlp.lq_engine.LQEngine`: ``dP_i`` are its sensitivities, the Hessian of
``tr(P Y)`` its forward-sensitivity Hessian for the weight ``Y``).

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
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.loop.cost import continuous_engine
from mancal.loop.sampled import DiscreteAugmented, sampled_engine
from mancal.nlp.lq_engine import sym

__all__ = ["LoopDerivatives", "sym"]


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
        self.K = par.K(self.theta)
        gain = par.gain_map()
        self.engine = sampled_engine(loop, gain) if self.discrete else continuous_engine(loop, gain)
        pt = self.engine.point(self.theta)
        self.point = pt
        self.Acl = pt.Acl
        self.stability = pt.stability
        if not np.all(np.isfinite(pt.Acl)):
            raise NumericalError("the closed loop has non-finite entries")
        if not pt.stable:
            if self.discrete:
                raise NumericalError("the sampled closed loop is not Schur-stable "
                                     f"(spectral radius {pt.stability:.6g})")
            raise NumericalError(f"the closed loop is not Hurwitz (spectral abscissa {pt.stability:.6g} 1/s)")
        self.P = pt.P
        self._dPh = self.engine.sensitivities(pt)
        self.dP = [pt.to_problem(X) for X in self._dPh]
        self._chol: np.ndarray | None = None

    @property
    def EC(self) -> list[np.ndarray]:
        """The parameter directions ``E_i Cbar``, each shape (m + nk, nbar)."""
        return list(self.point.D)

    @property
    def d2A(self) -> np.ndarray | None:
        """The closed loop's second derivatives ``Bbar d^2K/dtheta_i dtheta_j Cbar``, shape
        (p, p, nbar, nbar); ``None`` for an affine structure (they are zero)."""
        if self.par.affine:
            return None
        d2K = self.par.second(self.theta)
        return self.loop.Bbar @ d2K @ self.loop.Cbar

    @property
    def dA(self) -> list[np.ndarray]:
        """The closed-loop directions ``Bbar E_i Cbar``, each shape (nbar, nbar)."""
        return [self.loop.Bbar @ D for D in self.point.D]

    # -- Lyapunov solves -------------------------------------------------------------------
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
        pt = self.point
        return pt.to_problem(self.engine.adjoint(pt, np.asarray(Y, dtype=float)))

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
        pt = self.point
        Lh = self.engine.adjoint(pt, np.asarray(Y, dtype=float)) if L is None else pt.to_frame(L)
        return self.engine.hessian(pt, Lh, self._dPh)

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
