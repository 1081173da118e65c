"""The closed loop ``u = F x`` of the motor-bearing: its records, limits and right-hand sides.

Everything the simulators of :mod:`mancal.simulation` share: the three models
(:data:`MODELS`, :func:`closed_loop_rhs`), the physical limits watched as events
(:class:`Limits`, :func:`physical_limits`, the margins; the event channels are in
:mod:`mancal.simulation.events`), the records of a run (:class:`Event`,
:class:`SimulationResult`) and the argument checks. The models and the
event criteria are described in :mod:`mancal.simulation.simulate`.

Examples
--------
>>> import numpy as np
>>> import mancal
>>> from mancal.simulation.closed_loop import contact_margin, physical_limits
>>> lim = physical_limits(mancal.load_system("prototype"))
>>> contact_margin(lim, 1e-4 * np.eye(8)[0]).round(6).tolist()   # clearance at bearings a, b (m)
[0.000325, 0.000374]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.plant import operating_offsets
from mancal.model.unbalance import SynchronousForcing

__all__ = [
    "MODELS",
    "EVENT_KINDS",
    "Event",
    "Limits",
    "SimulationResult",
    "require_plant",
    "require_physical",
    "physical_limits",
    "bearing_displacements",
    "contact_margin",
    "current_margin",
    "natural_frequency",
    "check_gain",
    "check_model",
    "mean_input_matrix",
    "closed_loop_rhs",
    "default_tolerances",
]

MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")

#: Kinds of :class:`Event`: bearing contact, coil current amplitude reaching zero.
EVENT_KINDS: tuple[str, ...] = ("contact", "current")


@dataclass(frozen=True)
class Event:
    """A physical limit reached during a simulation.

    Attributes
    ----------
    kind : str
        ``"contact"`` (a bearing displacement reached the gap) or ``"current"`` (a coil
        amplitude ``I_0 -+ u_k`` reached zero).
    time : float
        Seconds.
    channel : int
        For contact: the bearing (0 = ``a``, lower; 1 = ``b``, upper) with the radial
        criterion, or the bearing coordinate index of ``[x_a, x_b, y_a, y_b]`` with the
        per-axis criterion. For current: the plant input ``k`` (``u = [a.u_x, b.u_x, a.u_y, b.u_y]``).
    value : float
        The displacement (m) or the differential amplitude ``u_k`` (A) at the event.
    """

    kind: str
    time: float
    channel: int
    value: float

    def to_dict(self) -> dict:
        return {"kind": self.kind, "time": self.time, "channel": self.channel, "value": self.value}


@dataclass(frozen=True, eq=False)
class Limits:
    """Gap and bias current that bound the physical loop.

    Attributes
    ----------
    gap : float
        Nominal air gap ``h`` (m).
    bias_current : float
        Bias amplitude ``I_0`` (A).
    sensor_to_bearing : ndarray, shape (p, p)
        ``z_B = T z_S`` with ``z_B = [x_a, x_b, y_a, y_b]``.
    contact : str
        ``"radial"`` (default) or ``"axis"``; see the module docstring.
    state_offset : ndarray, shape (n,), optional
        ``x_op`` of a plant linearised at a loaded operating point: the contact check applies
        to ``x_op + x`` (the gap is measured from the stator). ``None``: zero.
    input_offset : ndarray, shape (m,), optional
        ``u_op``: the current limit applies to ``u_op + u`` (the operating input shifts the
        bias). ``None``: zero.
    """

    gap: float
    bias_current: float
    sensor_to_bearing: np.ndarray = field(repr=False)
    contact: str = "radial"
    state_offset: np.ndarray | None = field(default=None, repr=False)
    input_offset: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if not (math.isfinite(self.gap) and self.gap > 0):
            raise ArgumentError(f"gap must be positive, got {self.gap!r}")
        if not (math.isfinite(self.bias_current) and self.bias_current > 0):
            raise ArgumentError(f"bias_current must be positive, got {self.bias_current!r}")
        T = np.asarray(self.sensor_to_bearing, dtype=float)
        if T.ndim != 2 or T.shape[0] != T.shape[1] or T.shape[0] % 2:
            raise ArgumentError(f"sensor_to_bearing must be square of even size, got shape {T.shape}")
        if self.contact not in ("radial", "axis"):
            raise ArgumentError(f"contact must be 'radial' or 'axis', got {self.contact!r}")
        object.__setattr__(self, "sensor_to_bearing", T)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop trajectory.

    Attributes
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (N, n)
        States ``[z_S; z_S']``.
    u : ndarray, shape (N, m)
        Commanded differential amplitudes ``u = F x``.
    model : str
        One of :data:`MODELS`.
    events : tuple of Event
        In time order.
    terminated : bool
        The integration stopped at a terminal event before ``t_end``.
    message : str
        The integrator's message.
    method : str
        How the trajectory was computed: ``"expm"``, ``"floquet"``, ``"cvodes"`` (the exact
        paths) or the ``solve_ivp`` method of the reference (e.g. ``"DOP853"``).

    Examples
    --------
    >>> import numpy as np
    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> res = mancal.simulate(acad, mancal.design(acad, "lqr").F, 1e-4 * np.eye(4)[0], 10.0)
    >>> res.x.shape, res.model, res.events, bool(abs(res.x[-1, 0]) < 1e-6)
    ((2001, 4), 'lti', (), True)
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    model: str
    events: tuple[Event, ...]
    terminated: bool
    message: str = ""
    method: str = ""

    def to_dict(self, samples: bool = False) -> dict:
        d = {
            "model": self.model,
            "t_final": float(self.t[-1]),
            "terminated": self.terminated,
            "events": [e.to_dict() for e in self.events],
            "max_abs_state": np.max(np.abs(self.x), axis=0),
            "max_abs_input": np.max(np.abs(self.u), axis=0),
            "final_state": self.x[-1],
            "message": self.message,
            "method": self.method,
        }
        if samples:
            d["t"] = self.t
            d["x"] = self.x
            d["u"] = self.u
        return d


# --------------------------------------------------------------------------- model pieces


def require_plant(system, what: str):
    """The system's physical model (shipped generated model or model package), required.

    Parameters
    ----------
    system : System
        The system that must have a physical model.
    what : str
        What needs it, for the message (e.g. ``"model 'ltp'"``).

    Returns
    -------
    plant
        ``system.plant``: ``gap``, ``bias_current``, ``period``, ``B_t``, ``rhs``, ...

    Raises
    ------
    ArgumentError
        ``system`` is given by its matrices.

    Examples
    --------
    >>> import mancal
    >>> require_plant(mancal.load_system("prototype"), "the ripple").gap
    0.0004
    >>> try:
    ...     require_plant(mancal.load_system("academic"), "the ripple")
    ... except mancal.ArgumentError as exc:
    ...     print(str(exc).split(";")[1])
     system 'academic' is given by its matrices
    """
    plant = system.plant if getattr(system, "is_physical", False) else None
    if plant is None:
        raise ArgumentError(
            f"{what} needs a physical system (motor-bearing parameters or a model package); system "
            f"{getattr(system, 'name', '?')!r} is given by its matrices")
    return plant


def require_physical(system, what: str) -> None:
    """Refuse a system given by its matrices where ``what`` needs physical parameters.

    As :func:`require_plant`, for callers that do not use the plant itself.

    Parameters
    ----------
    system : System
        The system that must have physical parameters.
    what : str
        What needs them, for the message (e.g. ``"the bound"``).

    Raises
    ------
    ArgumentError
        ``system`` is given by its matrices.

    Examples
    --------
    >>> import mancal
    >>> require_physical(mancal.load_system("prototype"), "the bound")
    """
    require_plant(system, what)


def physical_limits(system, contact: str = "radial") -> Limits:
    """The gap ``h``, bias ``I_0`` and sensor-to-bearing map of a physical system.

    For a model package: the smallest bearing gap, the bias bound of its coil current laws
    (:attr:`mancal.model.package.PackagePlant.bias_current`) and its ``sensor_to_bearing``.

    Parameters
    ----------
    system : System
        A motor-bearing system or a model package.
    contact : {"radial", "axis"}
        Contact criterion (see the module docstring).

    Returns
    -------
    Limits
        The air gap ``h`` (m), the bias amplitude ``I_0`` (A), the sensor-to-bearing map
        ``T`` (shape (p, p), ``z_B = T z_S``) and the ``contact`` criterion.

    Raises
    ------
    ArgumentError
        ``system`` is given by its matrices (it has no gap or bias).

    Examples
    --------
    >>> import mancal
    >>> lim = mancal.physical_limits(mancal.load_system("prototype"))
    >>> lim.gap, lim.bias_current, lim.contact, lim.sensor_to_bearing.shape
    (0.0004, 1.17, 'radial', (4, 4))
    """
    plant = require_plant(system, "physical limits")
    x_op, u_op = operating_offsets(plant)
    return Limits(gap=float(plant.gap), bias_current=float(plant.bias_current),
                  sensor_to_bearing=plant.sensor_to_bearing, contact=contact,
                  state_offset=x_op if np.any(x_op) else None, input_offset=u_op if np.any(u_op) else None)


def bearing_displacements(limits: Limits, x) -> np.ndarray:
    """Bearing displacements ``z_B = T z_S`` of states ``x`` (..., n) -> (..., p).

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    x : array_like, shape (..., n)
        States; the first ``p`` are the sensor displacements ``z_S`` (m).

    Returns
    -------
    ndarray, shape (..., p)
        ``z_B = [x_a, x_b, y_a, y_b]`` (m).

    Examples
    --------
    >>> import numpy as np
    >>> bearing_displacements(Limits(4e-4, 1.0, np.eye(4)), [3e-4, 0, 4e-4, 0, 0, 0, 0, 0]).tolist()
    [0.0003, 0.0, 0.0004, 0.0]
    """
    x = np.asarray(x, dtype=float)
    p = limits.sensor_to_bearing.shape[0]
    if limits.state_offset is not None:
        x = x + limits.state_offset
    return x[..., :p] @ limits.sensor_to_bearing.T


def contact_margin(limits: Limits, x) -> np.ndarray:
    """Clearance left at the bearings (m): ``h - r_j`` (radial) or ``h - |z_B,i|`` (axis).

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    x : array_like, shape (..., n)
        States (m, m/s).

    Returns
    -------
    ndarray, shape (..., p/2) for radial, (..., p) for axis
        The clearance (m); negative means contact.

    Examples
    --------
    0.5 mm radial at bearing a (0.3 mm in x, 0.4 mm in y) with a 0.4 mm gap:

    >>> import numpy as np
    >>> contact_margin(Limits(4e-4, 1.0, np.eye(4)), [3e-4, 0, 4e-4, 0, 0, 0, 0, 0]).round(6).tolist()
    [-0.0001, 0.0004]
    """
    zB = bearing_displacements(limits, x)
    if limits.contact == "axis":
        return limits.gap - np.abs(zB)
    half = zB.shape[-1] // 2
    return limits.gap - np.hypot(zB[..., :half], zB[..., half:])


def current_margin(limits: Limits, u) -> np.ndarray:
    """``I_0 - |u_k|`` (A): the smaller of the two coil amplitudes ``I_0 -+ u_k``; negative = violation.

    Parameters
    ----------
    limits : Limits
        The gap ``h`` (m), the bias current ``I_0`` (A), the sensor-to-bearing map and the
        contact criterion.
    u : array_like, shape (..., m)
        Commanded differential amplitudes (A); deviations from ``limits.input_offset`` where
        the plant is linearised at a loaded operating point.

    Returns
    -------
    ndarray, shape (..., m)
        The margin of each input (A).

    Examples
    --------
    >>> import numpy as np
    >>> current_margin(Limits(4e-4, 1.0, np.eye(4)), [0.5, -1.2, 0.0, 0.0]).round(6).tolist()
    [0.5, -0.2, 1.0, 1.0]
    """
    u = np.asarray(u, dtype=float)
    return limits.bias_current - np.abs(u if limits.input_offset is None else u + limits.input_offset)


def natural_frequency(A) -> float:
    """``sqrt(max |eig(A21)|)`` (rad/s) of a second-order state matrix ``[[0, I], [A21, A22]]``.

    For the motor-bearing this is the open-loop negative-stiffness frequency. Falls back to
    ``1`` when ``A21`` is zero (no natural scale).

    Parameters
    ----------
    A : array_like, shape (n, n)
        The state matrix, positions then velocities.

    Returns
    -------
    float
        The frequency (rad/s; 1/time unit of a system given by its matrices).

    Examples
    --------
    >>> import mancal
    >>> round(natural_frequency(mancal.load_system("prototype").A), 2)
    626.97
    """
    A = np.asarray(A, dtype=float)
    if A.shape[0] % 2:  # not [q; q']: the fastest open-loop mode is the natural scale
        return float(np.max(np.abs(np.linalg.eigvals(A)))) or 1.0
    p = A.shape[0] // 2
    lam = float(np.max(np.abs(np.linalg.eigvals(A[p:, :p])))) if p else 0.0
    return math.sqrt(lam) if lam > 0 else 1.0


def check_gain(system, F) -> np.ndarray:
    """``F`` as a finite float array of shape ``(m, n)`` (inputs x states), or ArgumentError.

    Parameters
    ----------
    system : System
        The system (its ``m`` inputs and ``n`` states).
    F : array_like, shape (m, n)
        The gain to check.

    Returns
    -------
    ndarray, shape (m, n)
        ``F`` as floats.

    Raises
    ------
    ArgumentError
        Not numbers, another shape, or non-finite entries.

    Examples
    --------
    >>> import mancal
    >>> check_gain(mancal.load_system("academic"), [[0.0] * 4] * 2).shape
    (2, 4)
    """
    F = np.asarray(F, dtype=float)
    if F.shape != (system.m, system.n):
        raise ArgumentError(f"gain F must have shape ({system.m}, {system.n}) (inputs x states), got {F.shape}")
    if not np.all(np.isfinite(F)):
        raise ArgumentError("gain F has non-finite entries")
    return F


def check_model(model: str) -> str:
    """``model`` if it is one of :data:`MODELS`, else ArgumentError.

    Parameters
    ----------
    model : str
        The model name to check.

    Returns
    -------
    str
        ``model``.

    Raises
    ------
    ArgumentError
        Not one of :data:`MODELS`.

    Examples
    --------
    >>> check_model("ltp")
    'ltp'
    """
    if model not in MODELS:
        raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    return model


def mean_input_matrix(system, points: int = 8) -> np.ndarray:
    """Period average of the plant's ``B_t``.

    ``B_t`` holds only the harmonics 0 and ``2w``, so the trapezoidal rule on ``points >= 3``
    equally spaced samples of one ripple period is exact. A plant that is not time-periodic
    returns its ``B_t(0)``.

    Parameters
    ----------
    system : System
        A motor-bearing or a model package.
    points : int
        Samples of the period, ``>= 3``.

    Returns
    -------
    ndarray, shape (n, m)
        The period-averaged input matrix.

    Examples
    --------
    The prototype's mean ``B_t`` is its averaged ``B`` [5.6]:

    >>> import numpy as np, mancal
    >>> proto = mancal.load_system("prototype")
    >>> bool(np.allclose(mean_input_matrix(proto), proto.B))
    True
    """
    plant = require_plant(system, "the time-periodic input matrix")
    period = plant.period
    if not period:
        return np.asarray(plant.B_t(0.0), dtype=float)
    ts = np.arange(points) * period / points
    return np.mean([np.asarray(plant.B_t(t), dtype=float) for t in ts], axis=0)


def closed_loop_rhs(system, F, model: str = "lti", ripple: float = 1.0,
                    forcing: SynchronousForcing | None = None) -> Callable[[float, np.ndarray], np.ndarray]:
    """Right-hand side ``x' = g(t, x)`` of the closed loop ``u = F x``.

    Parameters
    ----------
    system : System
        The plant (:func:`mancal.load_system`); ``n`` states, ``m`` inputs.
    F : array_like, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m for a motor-bearing).
    model : {"lti", "ltp", "nonlinear"}
        The plant model.
    ripple : float
        ``"ltp"`` only: scale of the ripple about the period-averaged input matrix,
        ``B(t) = B_mean + ripple (B_t(t) - B_mean)``; 1 is the model [5.4], 0 removes the
        ripple (``B_mean`` is the average of the generated ``B_t``, which equals ``B`` of [5.6]).
    forcing : SynchronousForcing, optional
        A synchronous forcing ``d(t)`` added to ``x'`` on every model (an unbalance:
        :func:`mancal.model.unbalance.resolve_forcing`).

    Returns
    -------
    callable ``g(t, x)``
        ``x`` of shape (..., n) (a batch is allowed); returns the same shape.

    Examples
    --------
    On the LTI model ``g(t, x) = (A + B F) x``:

    >>> import numpy as np, mancal
    >>> acad = mancal.load_system("academic")
    >>> F = mancal.design(acad, "lqr").F
    >>> x = np.array([1.0, 0.0, 0.0, 0.0])
    >>> bool(np.allclose(closed_loop_rhs(acad, F)(0.0, x), (acad.A + acad.B @ F) @ x))
    True
    """
    g = _feedback_rhs(system, F, model, ripple)
    if forcing is None:
        return g
    if not isinstance(forcing, SynchronousForcing) or forcing.n != system.n:
        raise ArgumentError(f"forcing must be a SynchronousForcing on the system's {system.n} states")

    def forced(t, x):
        return g(t, x) + forcing.at(t)

    return forced


def _feedback_rhs(system, F, model: str, ripple: float) -> Callable[[float, np.ndarray], np.ndarray]:
    """``x' = g(t, x)`` of ``u = F x`` alone (:func:`closed_loop_rhs` without the forcing)."""
    check_model(model)
    F = check_gain(system, F)
    if not math.isfinite(ripple):
        raise ArgumentError(f"ripple must be finite, got {ripple!r}")
    if model == "lti":
        AF = system.A + system.B @ F

        def g(t, x):
            return np.asarray(x) @ AF.T

        return g
    plant = require_plant(system, f"model {model!r}")
    if model == "ltp":
        A = system.A
        B_mean = mean_input_matrix(system)

        def g(t, x):
            Bt = B_mean + ripple * (np.asarray(plant.B_t(t)) - B_mean)
            x = np.asarray(x)
            return x @ A.T + x @ (Bt @ F).T

        return g

    def g(t, x):
        x = np.asarray(x)
        return np.asarray(plant.rhs(x, x @ F.T, t))

    return g


def default_tolerances(system, gap: float | None = None) -> tuple[float, np.ndarray]:
    """``(rtol, atol)`` used by :func:`simulate`; see the module docstring.

    ``gap`` defaults to ``h`` for a motor-bearing (the smallest bearing gap of a model
    package) and to 1 otherwise.

    Parameters
    ----------
    system : System
        The system.
    gap : float, optional
        The displacement scale (m).

    Returns
    -------
    rtol : float
        Relative tolerance.
    atol : ndarray, shape (n,)
        Absolute tolerance per state (m, m/s): ``1e-9`` of
        :func:`mancal.simulation.exact.state_scale`.

    Examples
    --------
    >>> import mancal
    >>> rtol, atol = default_tolerances(mancal.load_system("prototype"))
    >>> rtol, f"{atol[0]:.3g}"          # 1e-9 of h = 0.4 mm
    (1e-08, '4e-13')
    """
    if gap is None:
        gap = float(system.plant.gap) if system.is_physical else 1.0
    p = system.n // 2
    wn = natural_frequency(system.A)
    atol = np.concatenate([np.full(p, 1e-9 * gap), np.full(system.n - p, 1e-9 * gap * wn)])
    return 1e-8, atol
