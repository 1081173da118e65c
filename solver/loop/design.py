"""Unconstrained fixed-order design on the realistic loop: a stabilizing Newton descent.

Minimizes ``J(theta)`` of the continuous (:func:`mancal.loop.cost.parametrized_cost`) or the
sampled loop (:func:`mancal.loop.sampled.discrete_cost`) with the exact gradient and Hessian,
all from the one LQ engine (:class:`mancal.nlp.lq_engine.LQEngine`; one point per iterate gives
both the gradient and the Hessian).
Every iterate is stabilizing: a trial step is accepted only when the loop stays stable and
the cost decreases enough (Armijo); otherwise it is halved. A step of Newton on a positive
definite Hessian, else of steepest descent in the metric of the Hessian's absolute
eigenvalues. At the end the gradient and the Hessian are reported: a small gradient with a
positive definite Hessian is the second-order sufficient condition of a strict local
minimum (no constraints are active here; the constrained design with its certificate is
:mod:`mancal.loop.constrained`).

The structure ``par`` is an affine :class:`mancal.loop.augment.ControllerParametrization` or a
controller assembled from blocks (:class:`mancal.loop.blocks.BlockStructure`, nonaffine: the
engine adds its map's curvature to the Hessian); both give the engine their ``gain_map()``.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop import realistic_plant, pd2p, augment_plant
>>> from mancal.loop.design import design_continuous
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> par = pd2p(4, 4, tau=1e-4)
>>> aug = augment_plant(plant, par.nk)
>>> T = plant.embedding()
>>> res = design_continuous(aug, par, [-11155.7, -21.733], aug.initial_weight(T @ T.T / 8))
>>> res.converged, bool(res.J < res.J0), res.hessian_pd
(True, True, True)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.linalg.lyapunov import UnstableError
from mancal.loop.cost import continuous_engine, parametrized_cost
from mancal.loop.sampled import DiscreteAugmented, discrete_cost, sampled_engine
from mancal.nlp.lq_engine import LQEngine, LQPoint

__all__ = ["LoopDesign", "design_continuous", "design_sampled"]


@dataclass(frozen=True)
class LoopDesign:
    """Result of a stabilizing descent.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    J, J0 : float
        Final and initial cost.
    gradient : ndarray, shape (p,)
    hessian : ndarray, shape (p, p)
    hessian_pd : bool
        Whether the final Hessian is positive definite.
    converged : bool
        Newton decrement ``g' H^-1 g / 2`` below ``rtol * J`` with a positive definite Hessian.
    iterations : int
    names : tuple of str
    """

    theta: np.ndarray = field(repr=False)
    J: float
    J0: float
    gradient: np.ndarray = field(repr=False)
    hessian: np.ndarray = field(repr=False)
    hessian_pd: bool
    converged: bool
    iterations: int
    names: tuple[str, ...]


def _shapes_checked(adapter: Callable[[], Any]) -> None:
    """Run an adapter once for its argument checks (ArgumentError); an unstable start is left
    to :func:`_descent`, which reports it as such."""
    try:
        adapter()
    except NumericalError:
        pass


def _engine_functions(engine: LQEngine, W: np.ndarray, refuse: Callable[[LQPoint], None]
                      ) -> tuple[Callable[[np.ndarray], float], Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]]:
    """The cost and the (gradient, Hessian) pair of the engine, one point per call."""
    def point(theta: np.ndarray) -> LQPoint:
        pt = engine.point(theta)
        if not pt.stable:
            refuse(pt)
        return pt

    def f(theta: np.ndarray) -> float:
        return engine.cost(point(theta), W)

    def grad_hess(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pt = point(theta)
        L = engine.adjoint(pt, W)
        return engine.gradient(pt, L), engine.hessian(pt, L)

    return f, grad_hess


def _descent(f: Callable[[np.ndarray], float], grad_hess: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
             theta0: np.ndarray, names: tuple[str, ...], rtol: float, max_iter: int) -> LoopDesign:
    theta = np.asarray(theta0, dtype=float).reshape(-1).copy()
    try:
        J = f(theta)
    except NumericalError as exc:
        raise ArgumentError(f"the initial parameters do not stabilize the loop: {exc}") from None
    J0 = J
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        g, H = grad_hess(theta)
        lam, U = np.linalg.eigh(H)
        pd = bool(lam.min() > 1e-12 * abs(lam).max())
        # Newton on a PD Hessian; else the Hessian with its eigenvalues made positive
        step = -U @ ((U.T @ g) / np.maximum(np.abs(lam), 1e-12 * abs(lam).max()))
        decrement = float(-g @ step) / 2.0
        if pd and decrement <= rtol * J:
            converged = True
            break
        alpha, accepted = 1.0, False
        while alpha > 1e-12:
            trial = theta + alpha * step
            try:
                Jt = f(trial)
            except NumericalError:          # unstable trial: no cost, shorten the step
                alpha *= 0.5
                continue
            if Jt <= J + 1e-4 * alpha * float(g @ step):
                theta, J, accepted = trial, Jt, True
                break
            alpha *= 0.5
        if not accepted:
            break
    g, H = grad_hess(theta)
    lam = np.linalg.eigvalsh(H)
    pd = bool(lam.min() > 1e-12 * abs(lam).max())
    return LoopDesign(theta=theta, J=J, J0=J0, gradient=g, hessian=H, hessian_pd=pd, converged=converged,
                      iterations=it, names=names)


def design_continuous(aug: AugmentedPlant, par: ControllerParametrization, theta0: Any, W: Any, *,
                      rtol: float = 1e-12, max_iter: int = 100) -> LoopDesign:
    """Minimize the continuous loop's cost ``tr(P W)`` over ``theta`` from a stabilizing start.

    Raises
    ------
    ArgumentError
        ``theta0`` does not stabilize the loop.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.design import design_continuous
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> res = design_continuous(aug, decentralized_p(1, 1), [-1.0], [[1.0]])
    >>> round(float(res.theta[0]), 6), round(1 - 2 ** 0.5, 6)     # the LQR gain
    (-0.414214, -0.414214)
    """
    theta0 = np.asarray(theta0, dtype=float)
    W = np.asarray(W, dtype=float)
    _shapes_checked(lambda: parametrized_cost(aug, par, theta0, W))

    def refuse(pt: LQPoint) -> None:
        raise UnstableError("closed loop Abar + Bbar K Cbar is not Hurwitz", pt.eigenvalues)

    f, grad_hess = _engine_functions(continuous_engine(aug, par.gain_map()), W, refuse)
    return _descent(f, grad_hess, theta0, par.names, rtol, max_iter)


def design_sampled(da: DiscreteAugmented, par: ControllerParametrization, theta0: Any, W: Any, *,
                   rtol: float = 1e-12, max_iter: int = 100) -> LoopDesign:
    """Minimize the sampled loop's cost over ``theta`` (``par`` a discrete parametrization,
    e.g. from :func:`mancal.loop.sampled.discretize_parametrization`).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop import realistic_plant, pd2p, sampled_plant, discrete_augment
    >>> from mancal.loop import discretize_parametrization, spectral_radius
    >>> from mancal.loop.design import design_sampled
    >>> plant = realistic_plant(mancal.load_system("prototype"))
    >>> par = discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4)
    >>> da = discrete_augment(sampled_plant(plant), par.nk)
    >>> T = plant.embedding()
    >>> res = design_sampled(da, par, [-11155.7, -21.733], da.initial_weight(T @ T.T / 8))
    >>> res.converged, bool(spectral_radius(da.closed_loop(par.K(res.theta))) < 1)
    (True, True)
    """
    theta0 = np.asarray(theta0, dtype=float)
    W = np.asarray(W, dtype=float)
    _shapes_checked(lambda: discrete_cost(da, par.K(theta0), W))

    def refuse(pt: LQPoint) -> None:
        raise NumericalError(f"the sampled closed loop is not Schur-stable (spectral radius {pt.stability:.6g})")

    f, grad_hess = _engine_functions(sampled_engine(da, par.gain_map()), W, refuse)
    return _descent(f, grad_hess, theta0, par.names, rtol, max_iter)

