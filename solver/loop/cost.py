"""The LQ cost of the augmented continuous loop and its exact gradient (Levine-Athans).

For ``ubar = K Cbar xbar`` on the augmented plant (:mod:`mancal.loop.augment`) the closed loop
is ``Acl = Abar + Bbar K Cbar`` and the cost from initial states of second moment ``W``
(``E[xbar0 xbar0'] = W``) is::

    J(K) = tr(P W),     Acl' P + P Acl + Qbar + Cbar' K' Rbar K Cbar = 0

With the controllability Gramian ``L`` of the loop for ``W`` (``Acl L + L Acl' + W = 0``),
the gradient is the output-feedback form of the state-feedback one::

    dJ/dK = 2 (Rbar K Cbar + Bbar' P) L Cbar'

and for ``K(theta) = K0 + sum theta_j E_j``, ``dJ/dtheta_j = <dJ/dK, E_j>``.

The Hessian in ``theta`` (:func:`parametrized_hessian`) differentiates the gradient along
each ``E_i``: with ``dAcl_i = Bbar E_i Cbar`` and ``dQ_i = Cbar' (E_i' Rbar K + K' Rbar E_i) Cbar``,
``Acl' dP_i + dP_i Acl + dAcl_i' P + P dAcl_i + dQ_i = 0``,
``Acl dL_i + dL_i Acl' + dAcl_i L + L dAcl_i' = 0`` and
``H_ij = <2 (Rbar E_i Cbar + Bbar' dP_i) L Cbar' + 2 (Rbar K Cbar + Bbar' P) dL_i Cbar', E_j>``
(two Lyapunov solves per parameter, with the Schur form of ``Acl`` reusable).

Both Lyapunov equations are solved by :func:`mancal.linalg.lyapunov.solve_lyapunov`, which
refuses a non-Hurwitz loop (:class:`mancal.linalg.lyapunov.UnstableError`): an unstable loop
has no cost, never a finite wrong one.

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
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.loop.augment import AugmentedPlant, ControllerParametrization, closed_loop

__all__ = ["LoopCost", "loop_cost", "parametrized_cost", "parametrized_hessian"]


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
    Acl = closed_loop(aug, K)
    W = np.asarray(W, dtype=float)
    if W.shape != Acl.shape:
        raise ArgumentError(f"W must have shape {Acl.shape}, got {W.shape}")
    KC = K @ aug.Cbar
    Qcl = aug.Qbar + KC.T @ aug.Rbar @ KC
    Qcl = 0.5 * (Qcl + Qcl.T)
    name = "closed loop Abar + Bbar K Cbar"
    P = solve_lyapunov(Acl, Qcl, transpose=True, name=name)
    J = float(np.sum(P * W))
    if not gradient:
        nan = np.full(K.shape, np.nan)
        return LoopCost(J=J, P=P, L=np.full(P.shape, np.nan), grad_K=nan, Acl=Acl)
    L = solve_lyapunov(Acl, 0.5 * (W + W.T), name=name)
    G = 2.0 * (aug.Rbar @ KC + aug.Bbar.T @ P) @ L @ aug.Cbar.T
    return LoopCost(J=J, P=P, L=L, grad_K=G, Acl=Acl)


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
    if (par.m, par.q, par.nk) != (aug.m, aug.q, aug.nk):
        raise ArgumentError(f"parametrization (m, q, nk) = {(par.m, par.q, par.nk)} does not fit the augmented "
                            f"plant's {(aug.m, aug.q, aug.nk)}")
    res = loop_cost(aug, par.K(theta), W)
    return LoopCost(J=res.J, P=res.P, L=res.L, grad_K=res.grad_K, Acl=res.Acl, grad_theta=par.gradient(res.grad_K))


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
    res = parametrized_cost(aug, par, theta, W)
    K = par.K(theta)
    Acl, P, L = res.Acl, res.P, res.L
    C, B, Rb = aug.Cbar, aug.Bbar, aug.Rbar
    name = "closed loop Abar + Bbar K Cbar"
    M = Rb @ K @ C + B.T @ P
    H = np.zeros((par.size, par.size))
    for i in range(par.size):
        Ei = par.E[i]
        dA = B @ Ei @ C
        dQ = C.T @ (Ei.T @ Rb @ K + K.T @ Rb @ Ei) @ C
        rhsP = dA.T @ P + P @ dA + dQ
        dP = solve_lyapunov(Acl, 0.5 * (rhsP + rhsP.T), transpose=True, name=name)
        rhsL = dA @ L + L @ dA.T
        dL = solve_lyapunov(Acl, 0.5 * (rhsL + rhsL.T), name=name)
        dG = 2.0 * (Rb @ Ei @ C + B.T @ dP) @ L @ C.T + 2.0 * M @ dL @ C.T
        H[i] = par.gradient(dG)
    return 0.5 * (H + H.T)
