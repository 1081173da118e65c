"""Flexible rotors from ROSS: a decentralized filtered PD designed on the modal plant.

See :mod:`mancal.interop.ross` for the model and its conventions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import NumericalError
from mancal.interop.ross_plant import FlexiblePlant
from mancal.loop.augment import augment_plant, closed_loop, filtered_pd
from mancal.loop.controller import controller_from_parametrization
from mancal.loop.design import design_continuous
from mancal.loop.elements import LoopSpec
from mancal.loop.plant import realistic_plant

__all__ = ["FlexibleDesign", "design_filtered_pd"]


@dataclass(frozen=True)
class FlexibleDesign:
    """A decentralized filtered PD from the sensors, designed on a flexible rotor's modal plant.

    Attributes
    ----------
    theta : ndarray, shape (2 q,)
        ``(kp_i, kd_i)`` per channel (A/m, A s/m).
    names : tuple of str
    cost : float
        The continuous loop's LQ cost ``tr(P W)`` at the design.
    start_cost : float
    abscissa : float
        Closed-loop spectral abscissa on the truncated plant (1/s).
    full_order_abscissa : float
        The same controller on the untruncated plant (1/s): negative means no spillover
        instability from the dropped modes.
    converged : bool
    controller : mancal.loop.controller.Controller
    truncation : str
    """

    theta: np.ndarray
    names: tuple[str, ...]
    cost: float
    start_cost: float
    abscissa: float
    full_order_abscissa: float
    converged: bool
    controller: Any = field(repr=False)
    truncation: str


def _pd_start(aug, par, k_s: float, k_i: float, mass: float) -> tuple[np.ndarray, float]:
    """The most stable of a grid of physically scaled PD gains (stiffness and damping ratio)."""

    best, best_a = None, math.inf
    for s in (0.7, 1.0, 1.5, 2.0, 3.0):            # closed-loop stiffness in units of k_s
        for zeta in (0.1, 0.2, 0.3, 0.5, 1.0):
            kp = -(1.0 + s) * k_s / k_i
            kd = -2.0 * zeta * math.sqrt(s * k_s * mass) / k_i
            th = np.tile([kp, kd], par.size // 2)
            a = float(np.max(np.linalg.eigvals(closed_loop(aug, par.K(th))).real))
            if a < best_a:
                best, best_a = th, a
    return best, best_a


def design_filtered_pd(flex: FlexiblePlant, *, tau: float = 1e-4, spec=None, theta0=None, mass: float | None = None,
                       max_iter: int = 60) -> FlexibleDesign:
    """Decentralized filtered PD from the sensor readings for a flexible rotor (continuous design).

    Each input (a bearing axis) is paired with the reading of the same axis at the sensor of
    the same index; ``C_i(s) = kp_i + kd_i s / (tau s + 1)``. The loop is the realistic one
    (:func:`mancal.loop.plant.realistic_plant`: amplifier and sensor dynamics of ``spec``) on
    the truncated modal plant; the cost weights the sensor displacements and the coil
    currents, from initial states ``I/n`` in the modal coordinates. The start, unless given,
    is the most stable of a grid of PD gains scaled by the bearings' ``k_s``, ``k_i`` and the
    rotor mass; it must stabilize.

    Parameters
    ----------
    flex : FlexiblePlant
    tau : float
        Derivative filter (s), fixed.
    spec : mancal.loop.elements.LoopSpec, optional
    theta0 : array_like, shape (2 q,), optional
    mass : float, optional
        Mass per bearing for the start's scaling (kg); default from the modal mass matrix.
    max_iter : int

    Returns
    -------
    FlexibleDesign

    Raises
    ------
    NumericalError
        No stabilizing start (naming the lowest abscissa found) or the descent failed.

    Examples
    --------
    See ``tests/test_ross.py`` (a design takes a few seconds).
    """

    spec = LoopSpec() if spec is None else spec
    rp = realistic_plant(flex.system, spec, positions=flex.positions)
    par = filtered_pd(rp.m, rp.q, tau)
    aug = augment_plant(rp, par.nk)
    mt = flex.matrices
    nb = mt["B_f"].shape[1] // 2
    # Bearing stiffness and current gain per axis, from the assembled matrices.
    K_t, K_free = mt["K_t"], mt.get("K_free")
    k_s = float(np.max(np.abs(np.diag(mt["B_f"].T @ (K_free - K_t) @ mt["B_f"])))) if K_free is not None else 1.0
    k_i = float(np.max(np.abs(np.diag(mt["K_i"]))))
    if mass is None:
        total = float(np.sum(mt["M"][0::4, 0::4]))   # x-translation block: the rotor mass
        mass = total / nb
    if theta0 is None:
        theta0, a0 = _pd_start(aug, par, k_s, k_i, mass)
        if a0 >= 0:
            raise NumericalError(f"no stabilizing decentralized PD found among the scaled starts (lowest spectral "
                                 f"abscissa {a0:.4g} 1/s); give theta0=")
    theta0 = np.asarray(theta0, dtype=float)
    T = rp.embedding()
    W = aug.initial_weight(T @ T.T / T.shape[1])
    res = design_continuous(aug, par, theta0, W, max_iter=max_iter)
    a = float(np.max(np.linalg.eigvals(closed_loop(aug, par.K(res.theta))).real))
    full, Cpos = flex.full_order()
    rpf = realistic_plant(full, spec, positions=Cpos)
    af = float(np.max(np.linalg.eigvals(closed_loop(augment_plant(rpf, par.nk), par.K(res.theta))).real))
    ctrl = controller_from_parametrization(par, res.theta, loop=spec, system="ross-modal")
    return FlexibleDesign(theta=res.theta, names=par.names, cost=float(res.J), start_cost=float(res.J0), abscissa=a,
                          full_order_abscissa=af, converged=bool(res.converged), controller=ctrl,
                          truncation=flex.truncation)


