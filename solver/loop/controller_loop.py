"""The linear realistic loop of a controller on a system, and the settled state of a controller.

Re-exported by :mod:`mancal.loop.controller`, where the controller objects live.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.loop.augment import augment_plant
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import discrete_augment, sampled_plant

if TYPE_CHECKING:
    from mancal.loop.controller import Controller

__all__ = ["ControllerLoop", "controller_loop", "settled_state"]


@dataclass(frozen=True, eq=False)
class ControllerLoop:
    """The linear realistic loop of a controller on a system (SOF form), for analysis.

    Attributes
    ----------
    plant : mancal.loop.plant.RealisticPlant
    loop : AugmentedPlant or DiscreteAugmented
        Continuous augmented plant, or the sampled one (delay states included) when the
        controller is digital.
    K : ndarray
        The controller's (continuous or discrete) SOF gain.
    Ts : float or None
        Sampling period (``None``: continuous).
    eigenvalues : ndarray (complex)
        Of the closed loop (``s``-plane, or ``z``-plane when sampled).
    stabilizing : bool
        Hurwitz (continuous) or Schur (sampled).
    spectral_abscissa, spectral_radius : float or None
        The one that applies (the other ``None``).
    """

    plant: Any = field(repr=False)
    loop: Any = field(repr=False)
    K: np.ndarray = field(repr=False)
    Ts: float | None
    eigenvalues: np.ndarray = field(repr=False)
    stabilizing: bool
    spectral_abscissa: float | None
    spectral_radius: float | None


def controller_loop(system: Any, controller: Controller, *, positions: Any = None) -> ControllerLoop:
    """Assemble the linear realistic loop of ``controller`` (its own loop spec) on ``system``.

    Raises
    ------
    ArgumentError
        The controller's sizes do not fit the system's inputs and sensors.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization, controller_loop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> cl = controller_loop(mancal.load_system("prototype"), ctl)
    >>> cl.stabilizing, round(cl.spectral_radius, 3), cl.eigenvalues.size
    (True, 0.983, 24)
    """
    plant = realistic_plant(system, controller.loop, positions=positions)
    if controller.m != plant.m or controller.q != plant.q:
        raise ArgumentError(f"the controller maps {controller.q} sensor readings to {controller.m} inputs; the "
                            f"system has {plant.q} sensors and {plant.m} inputs")
    if controller.discrete is not None:
        dig = controller.loop.digital
        loop: Any = discrete_augment(sampled_plant(plant, dig), controller.nk)
        K = controller.gain(discrete=True)
        ev = np.linalg.eigvals(loop.closed_loop(K))
        rho = float(np.max(np.abs(ev)))
        return ControllerLoop(plant, loop, K, controller.discrete.Ts, ev, bool(rho < 1.0), None, rho)
    loop = augment_plant(plant, controller.nk)
    K = controller.gain()
    ev = np.linalg.eigvals(loop.Abar + loop.Bbar @ K @ loop.Cbar)
    absc = float(np.max(ev.real))
    return ControllerLoop(plant, loop, K, None, ev, bool(absc < 0.0), absc, None)


def settled_state(A: Any, B: Any, y0: Any, discrete: bool = True) -> np.ndarray:
    """A controller's state settled on a constant reading ``y0``: the one rule of "settled".

    The fixed point ``(I - A) z = B y0`` (discrete) or ``A z + B y0 = 0`` (continuous) over the
    states that have one; states that only integrate (their row of ``I - A``, or of ``A``, is
    zero) start at zero. Used by the design layer (:mod:`mancal.loop.spec`, its initial weight),
    the realistic simulation and the report.

    Parameters
    ----------
    A : array_like, shape (nk, nk)
    B : array_like, shape (nk, q)
    y0 : array_like, shape (q,) or (q, k)
        One reading, or ``k`` readings as columns.
    discrete : bool

    Returns
    -------
    ndarray, shape (nk,) or (nk, k)

    Examples
    --------
    A filtered derivative ``z' = -(z - y)/tau`` settles on the reading itself:

    >>> import numpy as np
    >>> settled_state([[-1e4]], [[1e4]], [2.0], discrete=False).tolist()
    [2.0]
    >>> settled_state([[1.0]], [[1.0]], [2.0]).tolist()    # a pure integrator starts at zero
    [0.0]
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    nk = A.shape[0] if A.size else 0
    z = np.zeros((nk,) + y0.shape[1:])
    if nk == 0:
        return z
    M = (np.eye(nk) - A) if discrete else -A
    rows = np.flatnonzero(np.any(np.abs(M) > 0, axis=1))
    if rows.size:
        z[rows] = np.linalg.lstsq(M[np.ix_(rows, rows)], (B.reshape(nk, -1) @ y0)[rows], rcond=None)[0]
    return z
