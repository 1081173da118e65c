"""Bounds on linear outputs of the continuous loop through its invariant ellipsoids (SPEC 9.3).

For a stabilizing ``K`` with the cost's Lyapunov matrix ``P``
(``Acl' P + P Acl = -Qcl <= 0``), ``V = xbar' P xbar`` never increases along the LTI loop,
so every ellipsoid ``{xbar' P xbar <= rho}`` is invariant. With ``rho`` the largest ``V`` on
the initial set, every linear output ``z = c' xbar`` obeys, for all ``t >= 0``::

    |z(t)| <= sqrt(rho c' P^-1 c)

(Cauchy-Schwarz in the ``P`` metric: ``|c'x| <= ||P^-1/2 c|| ||P^1/2 x||``). This needs ``P``
positive definite, i.e. every state of the loop seen by the cost; a singular ``P`` is
refused. The constraint ``g = rho c' P^-1 c <= z_max^2`` is smooth in ``K`` (for one initial
point, or an ellipsoid of initial states with a simple largest eigenvalue), and its
gradient needs one Lyapunov solve more: every term is ``tr(dP Y)`` for a fixed symmetric
``Y``, whose gradient is ``2 (Rbar K Cbar + Bbar' P) L_Y Cbar'`` with
``Acl L_Y + L_Y Acl' + Y = 0`` (the Levine-Athans form with ``Y`` in place of ``W``).

Initial sets (of the augmented state ``xbar0``; controller states start at zero):

* one point ``xbar0``: ``rho = xbar0' P xbar0``;
* an ellipsoid ``{xbar0 = T e, e' E e <= 1}``: ``rho = lambda_max(E^-1/2 T' P T E^-1/2)``;
* a box: ``rho`` the largest over its vertices -- one point constraint per vertex.

It guarantees the limit on the LTI loop only. On the time-periodic and nonlinear models
it is not a proof (verify by simulation); on a sampled loop the discrete ``P`` bounds the
states at the sampling instants only.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop import realistic_plant, pd2p, augment_plant
>>> from mancal.loop.ellipsoid import output_bound
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> par = pd2p(4, 4, tau=1e-4)
>>> aug = augment_plant(plant, par.nk)
>>> x0 = np.r_[plant.embed(1e-4 * np.eye(8)[0]), np.zeros(par.nk)]
>>> c = np.eye(aug.Abar.shape[0])[plant.currents.start]        # the coil current i_ax
>>> res = output_bound(aug, par.K([-11155.7, -21.733]), c, point=x0)
>>> bool(res.bound > 0)
True
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.loop.augment import AugmentedPlant
from mancal.loop.cost import loop_cost

__all__ = ["OutputBound", "output_bound", "trace_gradient"]


@dataclass(frozen=True)
class OutputBound:
    """``|c' xbar(t)| <= bound`` for all ``t`` from the initial set.

    Attributes
    ----------
    bound : float
        ``sqrt(rho c' P^-1 c)``.
    g : float
        ``rho c' P^-1 c`` (the smooth constraint function).
    rho : float
        Level of the invariant ellipsoid containing the initial set.
    grad_K : ndarray, shape (m + nk, q + nk)
        ``dg/dK``.
    worst_state : ndarray, shape (N + nk,)
        A state on the ellipsoid's boundary where ``c' x`` equals the bound (the bound is
        attained there at ``t = 0``: it is tight for the ellipsoid, not for the initial set).
    """

    bound: float
    g: float
    rho: float
    grad_K: np.ndarray = field(repr=False)
    worst_state: np.ndarray = field(repr=False)


def trace_gradient(aug: AugmentedPlant, K: Any, P: np.ndarray, Acl: np.ndarray, Y: Any) -> np.ndarray:
    """``d tr(P(K) Y) / dK`` for a fixed symmetric ``Y``: ``2 (Rbar K Cbar + Bbar' P) L_Y Cbar'``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, closed_loop
    >>> from mancal.loop.cost import loop_cost
    >>> from mancal.loop.ellipsoid import trace_gradient
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> res = loop_cost(aug, [[-1.0]], [[1.0]])
    >>> np.round(trace_gradient(aug, [[-1.0]], res.P, res.Acl, [[1.0]]), 6).tolist()
    [[-0.25]]
    """
    K = np.asarray(K, dtype=float)
    Y = np.asarray(Y, dtype=float)
    LY = solve_lyapunov(Acl, 0.5 * (Y + Y.T), name="closed loop Abar + Bbar K Cbar")
    return 2.0 * (aug.Rbar @ K @ aug.Cbar + aug.Bbar.T @ P) @ LY @ aug.Cbar.T


def output_bound(aug: AugmentedPlant, K: Any, c: Any, *, point: Any = None, ellipsoid: Any = None,
                 shape: Any = None) -> OutputBound:
    """The invariant-ellipsoid bound on ``c' xbar`` and the gradient of ``g = rho c' P^-1 c``.

    Parameters
    ----------
    aug : AugmentedPlant
    K : array_like, shape (m + nk, q + nk)
    c : array_like, shape (N + nk,)
        The output (e.g. a unit vector on a coil-current state).
    point : array_like, shape (N + nk,), optional
        One initial state.
    ellipsoid : array_like, shape (N + nk, r), optional
        ``T`` of the initial set ``{T e : e' E e <= 1}`` (with ``shape`` = ``E``, default ``I``).
    shape : array_like, shape (r, r), optional
        ``E``, symmetric positive definite.

    Returns
    -------
    OutputBound

    Raises
    ------
    ArgumentError
        Neither or both of ``point`` and ``ellipsoid``; wrong shapes.
    NumericalError
        ``P`` is not positive definite (some state of the loop is invisible to the cost, so
        no ellipsoid of ``P`` bounds it), or the largest eigenvalue of an ellipsoidal set is
        not simple (the bound is not differentiable there).
    mancal.linalg.lyapunov.UnstableError
        The loop is not Hurwitz.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment
    >>> from mancal.loop.ellipsoid import output_bound
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> res = output_bound(aug, [[-1.0]], [1.0], point=[2.0])
    >>> round(res.bound, 6)           # V non-increasing and one state: |x(t)| <= |x0|
    2.0
    """
    K = np.asarray(K, dtype=float)
    nbar = aug.Abar.shape[0]
    c = np.asarray(c, dtype=float).reshape(-1)
    if c.shape != (nbar,):
        raise ArgumentError(f"c must have {nbar} entries (one per loop state), got {c.size}")
    if (point is None) == (ellipsoid is None):
        raise ArgumentError("give exactly one initial set: point= or ellipsoid=")
    res = loop_cost(aug, K, np.zeros((nbar, nbar)), gradient=False)
    P, Acl = res.P, res.Acl
    try:
        Lc = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise NumericalError("the loop's cost matrix P is not positive definite: some loop state is not seen by "
                             "the cost, and no ellipsoid of P bounds it (weight it in Q)") from None
    Pinv_c = np.linalg.solve(Lc.T, np.linalg.solve(Lc, c))
    s = float(c @ Pinv_c)
    if point is not None:
        x0 = np.asarray(point, dtype=float).reshape(-1)
        if x0.shape != (nbar,):
            raise ArgumentError(f"point must have {nbar} entries, got {x0.size}")
        rho = float(x0 @ P @ x0)
        Yrho = np.outer(x0, x0)
    else:
        T = np.asarray(ellipsoid, dtype=float)
        if T.ndim != 2 or T.shape[0] != nbar:
            raise ArgumentError(f"ellipsoid must have shape ({nbar}, r), got {T.shape}")
        r = T.shape[1]
        E = np.eye(r) if shape is None else np.asarray(shape, dtype=float)
        if E.shape != (r, r):
            raise ArgumentError(f"shape must be ({r}, {r}), got {E.shape}")
        ev, U = np.linalg.eigh(0.5 * (E + E.T))
        if ev.min() <= 0:
            raise ArgumentError("shape must be positive definite")
        Eih = U @ np.diag(ev ** -0.5) @ U.T
        M = Eih @ T.T @ P @ T @ Eih
        lam, V = np.linalg.eigh(0.5 * (M + M.T))
        if lam.size > 1 and lam[-1] - lam[-2] <= 1e-10 * abs(lam[-1]):
            raise NumericalError("the largest eigenvalue of the initial ellipsoid in the P metric is not simple; "
                                 "its bound is not differentiable there")
        rho = float(lam[-1])
        y = T @ Eih @ V[:, -1]
        Yrho = np.outer(y, y)
    g = rho * s
    Y = s * Yrho - rho * np.outer(Pinv_c, Pinv_c)
    grad = trace_gradient(aug, K, P, Acl, Y)
    worst = np.sqrt(rho / s) * Pinv_c if s > 0 else np.zeros(nbar)
    return OutputBound(bound=float(np.sqrt(g)), g=float(g), rho=rho, grad_K=grad, worst_state=worst)
