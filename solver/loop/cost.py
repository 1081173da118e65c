"""The LQ cost of the augmented continuous loop and its exact gradient (Levine-Athans).

For ``ubar = K Cbar xbar`` on the augmented plant (:mod:`mancal.loop.augment`) the closed loop
is ``Acl = Abar + Bbar K Cbar`` and the cost from initial states of second moment ``W``
(``E[xbar0 xbar0'] = W``) is::

    J(K) = tr(P W),     Acl' P + P Acl + Qbar + Cbar' K' Rbar K Cbar = 0

With the controllability Gramian ``L`` of the loop for ``W`` (``Acl L + L Acl' + W = 0``),
the gradient is the output-feedback form of the state-feedback one::

    dJ/dK = 2 (Rbar K Cbar + Bbar' P) L Cbar'

and for ``K(theta) = K0 + sum theta_j E_j``, ``dJ/dtheta_j = <dJ/dK, E_j>`` (for a structure
assembled from blocks, :mod:`mancal.loop.blocks`, ``E_j = dK/dtheta_j`` at ``theta``, and the
Hessian gains the map's curvature ``sum_ab (dJ/dK)_ab d^2 K_ab / dtheta^2``).

The Hessian in ``theta`` (:func:`parametrized_hessian`) differentiates the gradient along
each ``E_i``: with ``dAcl_i = Bbar E_i Cbar`` and ``dQ_i = Cbar' (E_i' Rbar K + K' Rbar E_i) Cbar``,
``Acl' dP_i + dP_i Acl + dAcl_i' P + P dAcl_i + dQ_i = 0``,
``Acl dL_i + dL_i Acl' + dAcl_i L + L dAcl_i' = 0`` and
``H_ij = <2 (Rbar E_i Cbar + Bbar' dP_i) L Cbar' + 2 (Rbar K Cbar + Bbar' P) dL_i Cbar', E_j>``
(two Lyapunov solves per parameter, with the Schur form of ``Acl`` reusable).

Everything is computed by the one LQ engine (:class:`mancal.nlp.lq_engine.LQEngine`) on the
augmented plant's loop data, with its ``"refined"`` solver
(:func:`mancal.linalg.lyapunov.solve_lyapunov`: compensated refinement and a residual check,
for the unscaled stiff realistic loop); the Hessian is the engine's forward-sensitivity form
(one solve per parameter and the Gramian). A non-Hurwitz loop is refused
(:class:`mancal.linalg.lyapunov.UnstableError`): an unstable loop has no cost, never a finite
wrong one.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import augment, decentralized_p
>>> from mancal.loop.cost import loop_cost
>>> aug = augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], np.eye(2), nk=0, Q=np.eye(2), R=np.eye(1))
>>> res = loop_cost(aug, [[-3.0, -2.0]], np.eye(2))
>>> round(res.J, 6)
6.5
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.linalg.lyapunov import UnstableError
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.nlp.lq_engine import AffineGain, LQEngine, LQPoint

__all__ = ["LoopCost", "loop_cost", "parametrized_cost", "parametrized_hessian", "continuous_engine"]

_NAME = "closed loop Abar + Bbar K Cbar"


@dataclass(frozen=True)
class LoopCost:
    """Cost, its Lyapunov matrices and gradient for one gain ``K``.

    Attributes
    ----------
    J : float
        ``tr(P W)``.
    P : ndarray, shape (N + nk, N + nk)
        Cost matrix (observability form).
    L : ndarray, shape (N + nk, N + nk)
        Controllability Gramian for ``W``.
    grad_K : ndarray, shape (m + nk, q + nk)
        ``dJ/dK``.
    Acl : ndarray, shape (N + nk, N + nk)
    grad_theta : ndarray or None
        ``dJ/dtheta`` when computed through :func:`parametrized_cost`.
    """

    J: float
    P: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    grad_K: np.ndarray = field(repr=False)
    Acl: np.ndarray = field(repr=False)
    grad_theta: np.ndarray | None = field(default=None, repr=False)


def continuous_engine(aug: AugmentedPlant, gain: AffineGain) -> LQEngine:
    """The LQ engine of the continuous augmented loop under ``gain`` (refined Lyapunov solves).

    Parameters
    ----------
    aug : AugmentedPlant
    gain : AffineGain
        ``K(theta)`` of shape ``aug.K_shape``.

    Returns
    -------
    LQEngine

    Examples
    --------
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.cost import continuous_engine
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> eng = continuous_engine(aug, decentralized_p(1, 1).affine_gain())
    >>> eng.cost(eng.point([-1.0]), [[1.0]])
    0.5
    """
    return LQEngine(aug.lq_loop(), gain, solver="refined", name=_NAME)


def _stable_point(engine: LQEngine, theta: Any, W: Any) -> tuple[LQPoint, np.ndarray]:
    """The engine's point at ``theta`` and the checked ``W``; refuses a non-Hurwitz loop."""
    n = engine.loop.n
    W = np.asarray(W, dtype=float)
    if W.shape != (n, n):
        raise ArgumentError(f"W must have shape {(n, n)}, got {W.shape}")
    pt = engine.point(theta)
    if not pt.stable:
        raise UnstableError(f"{_NAME} is not Hurwitz, so the Lyapunov equation has no "
                            f"meaningful (positive semidefinite) solution", pt.eigenvalues)
    return pt, W


def _check_fit(aug: AugmentedPlant, par: ControllerParametrization) -> None:
    if (par.m, par.q, par.nk) != (aug.m, aug.q, aug.nk):
        raise ArgumentError(f"parametrization (m, q, nk) = {(par.m, par.q, par.nk)} does not fit the augmented "
                            f"plant's {(aug.m, aug.q, aug.nk)}")


def _theta(par: ControllerParametrization, theta: Any) -> np.ndarray:
    """``theta`` as a vector, its length checked against the parameter names."""
    par.K(theta)
    return np.asarray(theta, dtype=float).reshape(-1)


def loop_cost(aug: AugmentedPlant, K: Any, W: Any, *, gradient: bool = True) -> LoopCost:
    """``J = tr(P W)`` of the loop ``ubar = K Cbar xbar`` and ``dJ/dK``.

    Parameters
    ----------
    aug : AugmentedPlant
    K : array_like, shape (m + nk, q + nk)
    W : array_like, shape (N + nk, N + nk)
        Initial-state second moment (e.g. :meth:`AugmentedPlant.initial_weight`).
    gradient : bool
        ``False``: skip the Gramian and the gradient (``L``, ``grad_K`` are then NaN).

    Returns
    -------
    LoopCost

    Raises
    ------
    mancal.linalg.lyapunov.UnstableError
        The closed loop is not Hurwitz.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment
    >>> from mancal.loop.cost import loop_cost
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> res = loop_cost(aug, [[-1.0]], [[1.0]])
    >>> round(res.J, 6), np.round(res.grad_K, 6).tolist()
    (0.5, [[-0.25]])
    """
    K = np.asarray(K, dtype=float)
    if K.shape != aug.K_shape:
        raise ArgumentError(f"K must have shape {aug.K_shape}, got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ArgumentError("K must be finite")
    engine = continuous_engine(aug, AffineGain(offset=K, basis=np.zeros((0,) + K.shape)))
    pt, W = _stable_point(engine, np.zeros(0), W)
    J = engine.cost(pt, W)
    if not gradient:
        nan = np.full(K.shape, np.nan)
        return LoopCost(J=J, P=pt.P, L=np.full(pt.Acl.shape, np.nan), grad_K=nan, Acl=pt.Acl)
    L = engine.adjoint(pt, W)
    return LoopCost(J=J, P=pt.P, L=L, grad_K=engine.gain_gradient(pt, L), Acl=pt.Acl)


def parametrized_cost(aug: AugmentedPlant, par: ControllerParametrization, theta: Any, W: Any) -> LoopCost:
    """:func:`loop_cost` at ``K(theta)``, with ``grad_theta`` filled in.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.cost import parametrized_cost
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> res = parametrized_cost(aug, decentralized_p(1, 1), [-1.0], [[1.0]])
    >>> np.round(res.grad_theta, 6).tolist()
    [-0.25]
    """
    _check_fit(aug, par)
    engine = continuous_engine(aug, par.gain_map())
    pt, W = _stable_point(engine, _theta(par, theta), W)
    L = engine.adjoint(pt, W)
    return LoopCost(J=engine.cost(pt, W), P=pt.P, L=L, grad_K=engine.gain_gradient(pt, L), Acl=pt.Acl,
                    grad_theta=engine.gradient(pt, L))


def parametrized_hessian(aug: AugmentedPlant, par: ControllerParametrization, theta: Any, W: Any) -> np.ndarray:
    """The exact Hessian ``d^2 J / dtheta^2``, shape (p, p), of the continuous loop's cost.

    Raises
    ------
    mancal.linalg.lyapunov.UnstableError
        The closed loop is not Hurwitz.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.cost import parametrized_hessian
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> np.round(parametrized_hessian(aug, decentralized_p(1, 1), [-1.0], [[1.0]]), 6).tolist()
    [[0.25]]
    """
    _check_fit(aug, par)
    engine = continuous_engine(aug, par.gain_map())
    pt, W = _stable_point(engine, _theta(par, theta), W)
    return engine.hessian(pt, engine.adjoint(pt, W))
