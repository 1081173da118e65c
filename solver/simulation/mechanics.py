"""The mechanical plant of the realistic loop: its models (LTI, LTP, nonlinear) and limits.

One home for what every realistic-loop simulation reads from a system: the averaged pair
``(A, B)``, the time-periodic input matrix ``B(t)``, the nonlinear right-hand side
``f(x, i, t)``, the map from the sensor coordinates to the bearing coordinates, the gap
``h``, the bias current ``I_0``, the ripple period ``pi / w`` (motor-bearings; ``None``
where a matrix system has no such thing) and the operating point ``(x_op, u_op)`` a loaded
package's states and inputs are deviations from (:func:`mancal.model.plant.operating_offsets`;
``None`` where it is the centre): the gap is measured from the stator, so the contact test is
on ``x_op + x``, and the coil amplitudes are ``I_0 -+ (u_op + i)``.

Examples
--------
>>> from mancal.simulation.mechanics import plant_mechanics
>>> mech = plant_mechanics("prototype")
>>> mech.A.shape, mech.bias_current, mech.B_t is not None
((8, 8), 1.17, True)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.plant import operating_offsets
from mancal.model.systems import load_system

__all__ = ["MODELS", "Mechanics", "plant_mechanics", "mechanical_rhs"]

#: The plant models of the realistic loop: averaged, time-periodic, nonlinear network forces.
MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")


@dataclass(frozen=True, eq=False)
class Mechanics:
    """The plant's mechanical model and limits, taken from the system.

    Attributes
    ----------
    A, B : ndarray, shapes (n, n), (n, m)
        The averaged (LTI) model.
    B_t : callable or None
        ``t -> B(t)`` (n, m) of the time-periodic model.
    rhs : callable or None
        ``(x, i, t) -> x'`` (n,) of the nonlinear model.
    sensor_to_bearing : ndarray or None, shape (p, n_pos)
        Sensor coordinates to the bearing coordinates ``[x_a, x_b, y_a, y_b]``.
    gap : float or None
        Air gap ``h`` (m).
    bias_current : float or None
        ``I_0`` (A).
    period : float or None
        Ripple period ``pi / w`` (s).
    operating_state : ndarray or None, shape (n,)
        ``x_op`` of a plant linearised at a loaded operating point (``None``: the centre).
    operating_input : ndarray or None, shape (m,)
        ``u_op`` (A) likewise: the current limit applies to ``u_op + i``.
    """

    A: np.ndarray
    B: np.ndarray
    B_t: Callable[[float], np.ndarray] | None
    rhs: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None
    sensor_to_bearing: np.ndarray | None
    gap: float | None
    bias_current: float | None
    period: float | None
    operating_state: np.ndarray | None = None
    operating_input: np.ndarray | None = None


def plant_mechanics(system: Any) -> Mechanics:
    """The mechanical model and limits of ``system`` (a :class:`mancal.System` or a name).

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
        The plant.

    Returns
    -------
    Mechanics
        The averaged ``A``, ``B``, the time-periodic ``B_t`` and nonlinear right-hand side
        where the system has them, the sensor-to-bearing map, the gap ``h`` (m), the bias
        current (A) and the ripple period (s) (``None`` where the system lacks them), and the
        operating state and input of a loaded package (``None`` at the centre).

    Examples
    --------
    >>> from mancal.simulation.mechanics import plant_mechanics
    >>> plant_mechanics("academic").rhs is None
    True
    """
    system = load_system(system)
    A = np.asarray(system.A, dtype=float)
    B = np.asarray(system.B, dtype=float)
    if not system.is_physical:
        return Mechanics(A, B, None, None, None, None, None, None)
    # a physical system carries its own model (the shipped thesis model or a generated package)
    plant = system.plant

    def opt(name: str) -> Any:
        try:
            return getattr(plant, name)
        except Exception:  # a package without that function: the model is not available
            return None
    tsb = opt("sensor_to_bearing")
    x_op, u_op = operating_offsets(plant)
    return Mechanics(A, B, getattr(plant, "B_t", None), getattr(plant, "rhs", None),
                     None if tsb is None else np.asarray(tsb, float), opt("gap"), opt("bias_current"),
                     opt("period"), x_op if np.any(x_op) else None, u_op if np.any(u_op) else None)


def mechanical_rhs(mech: Mechanics, model: str, name: str) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    """``(t, x, i) -> x'`` of the mechanical plant on ``model``.

    Parameters
    ----------
    mech : Mechanics
        The mechanical model (:func:`plant_mechanics`).
    model : {"lti", "ltp", "nonlinear"}
        Which of its models.
    name : str
        The system's name, for the message when it lacks the model.

    Returns
    -------
    callable ``(t, x, i) -> x'``
        ``x`` the mechanical state, shape (n,); ``i`` the coil control currents (A), shape (m,).

    Raises
    ------
    ArgumentError
        The system has no such model.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.simulation.mechanics import mechanical_rhs, plant_mechanics
    >>> f = mechanical_rhs(plant_mechanics("academic"), "lti", "academic")
    >>> f(0.0, np.zeros(4), np.zeros(2)).shape
    (4,)
    """
    if model == "lti":
        return lambda t, x, i: mech.A @ x + mech.B @ i
    if model == "ltp":
        if mech.B_t is None:
            raise ArgumentError(f"--model ltp needs a time-periodic model; system {name!r} has none (use lti)")
        Bt = mech.B_t
        return lambda t, x, i: mech.A @ x + np.asarray(Bt(t), dtype=float) @ i
    if model != "nonlinear":
        raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    if mech.rhs is None:
        raise ArgumentError(f"--model nonlinear needs a nonlinear model; system {name!r} has none (use lti)")
    f = mech.rhs
    return lambda t, x, i: np.asarray(f(x, i, t), dtype=float).reshape(-1)
