"""Closed-loop simulation of ``u = F x`` on the three models of the motor-bearing.

Models
------
``"lti"``
    The averaged model [5.6] ``x' = A x + B u`` (what the thesis designs on and simulates).
``"ltp"``
    The time-periodic model [5.4] ``x' = A x + B(t) u`` with
    ``B(t) = B (1 - cos(2wt + 2beta))`` from the generated ``B_t``: the control gain has a
    ``2w`` ripple (the stiffness ripples of the two phases cancel, so ``A`` is constant).
``"nonlinear"``
    The generated right-hand side ``x' = f(x, u, t)``: the four-pole network forces of both
    phases and both bearings with their ``sin^2``/``cos^2`` time factors.

Integrator
----------
SciPy's ``DOP853`` (explicit Runge-Kutta of order 8 with dense output). The closed loops are
not stiff: their eigenvalues are of the order of the open-loop negative-stiffness frequency
(``~600 rad/s`` for the prototype) and the ripple is at ``2w = 1508 rad/s``, all within a
decade, so the step is set by accuracy, not stability, and a high-order explicit method is the
cheapest at tight tolerances. ``max_step`` is a sixteenth of the ripple period ``pi/w``
(``0.26 ms`` for the prototype): an adaptive step can then never straddle a large part of a
ripple cycle while the state is momentarily quiet, and event location (dense output) sees the
ripple. Tolerances: ``rtol = 1e-8``; ``atol = 1e-9 h`` on displacements and ``1e-9 h w_n`` on
velocities (``w_n = sqrt(max |eig A21|)``, the open-loop negative-stiffness frequency), i.e. a
millionth of a micrometre for a gap of ``h = 0.4 mm`` — far below anything that matters for
contact, while relative accuracy holds until the response has decayed by ~1e-5 of ``h``.

Physical limits (events)
------------------------
*Contact.* The bearing displacements are ``z_B = T_S^-1 z_S`` (generated
``sensor_to_bearing``), ``z_B = [x_a, x_b, y_a, y_b]``. The default criterion is **radial**:
contact at bearing ``j`` when ``sqrt(x_j^2 + y_j^2) >= h``. The motor-bearing is a rewound
induction-motor stator: its bore is a full circle of teeth, the "four poles" being groups of
coils, not salient pole pieces, so the mechanical clearance is ``h`` in every direction. Along
the pole axes the two criteria coincide (the gap closes there first in the network model, whose
reluctances ``(h -+ x)/(mu0 S_a)`` vanish only at ``|x| = h``); between them the per-axis test
``|x_j| >= h`` would let the rotor pass ``sqrt(2) h`` into the iron at 45 degrees. The per-axis
test is available as ``contact="axis"``.

*Current.* The coil amplitudes are ``I_0 -+ u_k``; an amplitude going negative (the
differential amplitude exceeding the bias, ``|u_k| > I_0``) is outside what the model (and the
amplifier driving a bias plus a differential amplitude) describes.

Both events are terminal by default (``terminal=``); a violation already present at ``t = 0``
is reported at ``t = 0`` (and, if terminal, nothing is integrated).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from mancal.errors import ArgumentError

__all__ = [
    "MODELS",
    "Event",
    "Limits",
    "SimulationResult",
    "physical_limits",
    "bearing_displacements",
    "contact_margin",
    "current_margin",
    "natural_frequency",
    "ripple_period",
    "mean_input_matrix",
    "closed_loop_rhs",
    "default_tolerances",
    "simulate",
]

MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")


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
        per-axis criterion. For current: the plant input ``k`` (``u = [u_ax, u_bx, u_ay, u_by]``).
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
    """

    gap: float
    bias_current: float
    sensor_to_bearing: np.ndarray = field(repr=False)
    contact: str = "radial"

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
        }
        if samples:
            d["t"] = self.t
            d["x"] = self.x
            d["u"] = self.u
        return d


# --------------------------------------------------------------------------- model pieces


def _plant(system, what: str):
    """The system's physical model (shipped generated model or model package), required."""
    plant = getattr(system, "plant", None)
    if not system.is_physical:
        raise ArgumentError(
            f"{what} needs a physical system (motor-bearing parameters or a model package); system "
            f"{getattr(system, 'name', '?')!r} is given by its matrices")
    return plant


def _require_physical(system, what: str) -> None:
    _plant(system, what)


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
    plant = _plant(system, "physical limits")
    return Limits(gap=float(plant.gap), bias_current=float(plant.bias_current),
                  sensor_to_bearing=plant.sensor_to_bearing, contact=contact)


def bearing_displacements(limits: Limits, x) -> np.ndarray:
    """Bearing displacements ``z_B = T z_S`` of states ``x`` (..., n) -> (..., p)."""
    x = np.asarray(x, dtype=float)
    p = limits.sensor_to_bearing.shape[0]
    return x[..., :p] @ limits.sensor_to_bearing.T


def contact_margin(limits: Limits, x) -> np.ndarray:
    """Clearance left at the bearings (m): ``h - r_j`` (radial) or ``h - |z_B,i|`` (axis).

    Parameters
    ----------
    limits : Limits
    x : array_like, shape (..., n)

    Returns
    -------
    ndarray, shape (..., p/2) for radial, (..., p) for axis. Negative means contact.
    """
    zB = bearing_displacements(limits, x)
    if limits.contact == "axis":
        return limits.gap - np.abs(zB)
    half = zB.shape[-1] // 2
    return limits.gap - np.hypot(zB[..., :half], zB[..., half:])


def current_margin(limits: Limits, u) -> np.ndarray:
    """``I_0 - |u_k|`` (A): the smaller of the two coil amplitudes ``I_0 -+ u_k``; negative = violation."""
    return limits.bias_current - np.abs(np.asarray(u, dtype=float))


def natural_frequency(A) -> float:
    """``sqrt(max |eig(A21)|)`` (rad/s) of a second-order state matrix ``[[0, I], [A21, A22]]``.

    For the motor-bearing this is the open-loop negative-stiffness frequency. Falls back to
    ``1`` when ``A21`` is zero (no natural scale).
    """
    A = np.asarray(A, dtype=float)
    if A.shape[0] % 2:  # not [q; q']: the fastest open-loop mode is the natural scale
        return float(np.max(np.abs(np.linalg.eigvals(A)))) or 1.0
    p = A.shape[0] // 2
    lam = float(np.max(np.abs(np.linalg.eigvals(A[p:, :p])))) if p else 0.0
    return math.sqrt(lam) if lam > 0 else 1.0


def ripple_period(system) -> float | None:
    """Period ``pi/w`` (s) of the ``2w`` ripple of a motor-bearing system.

    ``None`` for a model package that is not time-periodic (a DC-biased bearing: no ripple).
    """
    return _plant(system, "the ripple period").period


def _check_gain(system, F) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.shape != (system.m, system.n):
        raise ArgumentError(f"gain F must have shape ({system.m}, {system.n}) (inputs x states), got {F.shape}")
    if not np.all(np.isfinite(F)):
        raise ArgumentError("gain F has non-finite entries")
    return F


def _check_model(model: str) -> str:
    if model not in MODELS:
        raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    return model


def mean_input_matrix(system, points: int = 8) -> np.ndarray:
    """Period average of the plant's ``B_t``.

    ``B_t`` holds only the harmonics 0 and ``2w``, so the trapezoidal rule on ``points >= 3``
    equally spaced samples of one ripple period is exact. A plant that is not time-periodic
    returns its ``B_t(0)``.
    """
    plant = _plant(system, "the time-periodic input matrix")
    period = plant.period
    if not period:
        return np.asarray(plant.B_t(0.0), dtype=float)
    ts = np.arange(points) * period / points
    return np.mean([np.asarray(plant.B_t(t), dtype=float) for t in ts], axis=0)


def closed_loop_rhs(system, F, model: str = "lti", ripple: float = 1.0) -> Callable[[float, np.ndarray], np.ndarray]:
    """Right-hand side ``x' = g(t, x)`` of the closed loop ``u = F x``.

    Parameters
    ----------
    system : System
    F : array_like, shape (m, n)
    model : {"lti", "ltp", "nonlinear"}
    ripple : float
        ``"ltp"`` only: scale of the ripple about the period-averaged input matrix,
        ``B(t) = B_mean + ripple (B_t(t) - B_mean)``; 1 is the model [5.4], 0 removes the
        ripple (``B_mean`` is the average of the generated ``B_t``, which equals ``B`` of [5.6]).

    Returns
    -------
    callable ``g(t, x)``
        ``x`` of shape (..., n) (a batch is allowed); returns the same shape.
    """
    _check_model(model)
    F = _check_gain(system, F)
    if not math.isfinite(ripple):
        raise ArgumentError(f"ripple must be finite, got {ripple!r}")
    if model == "lti":
        AF = system.A + system.B @ F

        def g(t, x):
            return np.asarray(x) @ AF.T

        return g
    plant = _plant(system, f"model {model!r}")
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
    """
    if gap is None:
        plant = getattr(system, "plant", None)
        gap = float(plant.gap) if system.is_physical else 1.0
    p = system.n // 2
    wn = natural_frequency(system.A)
    atol = np.concatenate([np.full(p, 1e-9 * gap), np.full(system.n - p, 1e-9 * gap * wn)])
    return 1e-8, atol


# --------------------------------------------------------------------------- simulation


def simulate(system, F, x0, t_end: float, *, model: str = "lti", t_eval=None, ripple: float = 1.0,
             limits: Limits | None | str = "auto", terminal: bool | Sequence[str] = True,
             rtol: float | None = None,
             atol=None, max_step: float | None = None, method: str = "DOP853") -> SimulationResult:
    """Simulate the closed loop ``u = F x`` from ``x0`` on one of the three models.

    Parameters
    ----------
    system : System
    F : array_like, shape (m, n)
        State feedback (``u = F x``); it need not stabilize (a simulation may show why not).
    x0 : array_like, shape (n,)
        Initial state ``[z_S; z_S']`` (m, m/s).
    t_end : float
        Final time (s).
    model : {"lti", "ltp", "nonlinear"}
        ``"ltp"`` and ``"nonlinear"`` need a motor-bearing system.
    t_eval : array_like, optional
        Output times in ``[0, t_end]``; default: 32 samples per ripple period (at least 2001
        samples) for a motor-bearing, 2001 otherwise.
    ripple : float
        ``"ltp"`` only; see :func:`closed_loop_rhs`.
    limits : Limits, None or "auto"
        Contact and current limits watched as events. ``"auto"``: :func:`physical_limits` for
        a motor-bearing system, none otherwise. ``None``: no events.
    terminal : bool or sequence of {"contact", "current"}
        Which events stop the integration: ``True`` all, ``False`` none, or the kinds named
        (e.g. ``("contact",)``: a current violation is recorded and the loop integrated on —
        the model stays defined, the amplifier could not follow — while contact, beyond which
        the network model is singular, ends it).
    rtol, atol : optional
        Default :func:`default_tolerances`.
    max_step : float, optional
        Default: ripple period / 16 for a motor-bearing, ``inf`` otherwise.
    method : str
        Any ``solve_ivp`` method; ``"DOP853"`` by default (see the module docstring).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ArgumentError
        Unknown model, bad shapes or values, or a model that needs physical parameters on a
        matrix system.
    ResourceError
        The run would need more output samples or integration steps than
        :mod:`mancal.guards` allows.

    Examples
    --------
    The prototype's LQR gain from the thesis's ``x0 = 1e-4 e1`` (m) on the time-periodic
    model: the ``2w`` ripple of the control gain drives the command past the bias current.

    >>> import numpy as np
    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> F = mancal.design(proto, "lqr").F
    >>> res = mancal.simulate(proto, F, 1e-4 * np.eye(8)[0], 0.005, model="ltp", terminal=False)
    >>> res.events[0].kind, round(1e3 * res.events[0].time, 2)   # kind, time in ms
    ('current', 1.12)
    >>> bool(np.max(np.abs(res.x[:, 0])) > 1e-4)                 # it first drifts outward
    True
    """
    from mancal.guards import check_simulation_budget  # refuse an oversized run before allocating it

    check_simulation_budget(system, t_end, F=F, t_eval=t_eval, max_step=max_step, method=method)
    _check_model(model)
    F = _check_gain(system, F)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (system.n,):
        raise ArgumentError(f"x0 must have shape ({system.n},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ArgumentError("x0 has non-finite entries")
    t_end = float(t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be a positive number of seconds, got {t_end!r}")
    physical = getattr(system, "is_physical", False)
    if isinstance(limits, str):
        if limits != "auto":
            raise ArgumentError(f"limits must be a Limits, None or 'auto', got {limits!r}")
        limits = physical_limits(system) if physical else None
    rhs = closed_loop_rhs(system, F, model, ripple)
    rt, at = default_tolerances(system, limits.gap if limits is not None else None)
    rtol = rt if rtol is None else rtol
    atol = at if atol is None else atol
    period = ripple_period(system) if physical else None
    if max_step is None:
        max_step = period / 16 if period else math.inf
    if t_eval is None:
        count = max(2001, int(math.ceil(32 * t_end / period)) + 1) if period else 2001
        t_eval = np.linspace(0.0, t_end, count)
    else:
        t_eval = np.asarray(t_eval, dtype=float)
        if t_eval.ndim != 1 or np.any(np.diff(t_eval) <= 0) or t_eval[0] < 0 or t_eval[-1] > t_end:
            raise ArgumentError("t_eval must be increasing and lie in [0, t_end]")

    if isinstance(terminal, (bool, np.bool_)):
        stops = {"contact", "current"} if terminal else set()
    else:
        stops = set(terminal)
        if not stops <= {"contact", "current"}:
            raise ArgumentError(f"terminal must be a bool or a subset of ('contact', 'current'), got {terminal!r}")
    events, labels = [], []
    if limits is not None:
        if limits.sensor_to_bearing.shape[0] > system.n // 2:
            raise ArgumentError("limits.sensor_to_bearing is larger than the number of displacements")
        # Initial violations have no crossing to detect: report them (and stop if terminal).
        c0, i0 = contact_margin(limits, x0), current_margin(limits, F @ x0)
        initial = ([Event("contact", 0.0, int(j), _contact_value(limits, x0, j)) for j in np.nonzero(c0 <= 0)[0]]
                   + [Event("current", 0.0, int(k), float((F @ x0)[k])) for k in np.nonzero(i0 <= 0)[0]])
        if any(e.kind in stops for e in initial):
            u0 = (F @ x0)[None, :]
            return SimulationResult(t=np.array([0.0]), x=x0[None, :], u=u0, model=model,
                                    events=tuple(initial), terminated=True,
                                    message="limit violated at the initial state")
        for j in range(c0.size):
            events.append(_event_fn(lambda t, x, j=j: contact_margin(limits, x)[j], "contact" in stops))
            labels.append(("contact", j))
        for k in range(system.m):
            events.append(_event_fn(lambda t, x, k=k: limits.bias_current - abs(F[k] @ x), "current" in stops))
            labels.append(("current", k))

    sol = solve_ivp(rhs, (0.0, t_end), x0, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                    max_step=max_step, events=events or None)
    if sol.status < 0:
        hint = (" (past a contact the network model is singular: let contact stop the run)"
                if model == "nonlinear" and "contact" not in stops else "")
        raise ArgumentError(f"integration failed at t = {sol.t[-1] if len(sol.t) else 0.0:.6g} s: {sol.message}{hint}")
    t, x = sol.t, sol.y.T
    found = list(initial) if limits is not None else []
    if events:
        for (kind, ch), te, ye in zip(labels, sol.t_events, sol.y_events):
            for ti, yi in zip(te, ye):
                value = _contact_value(limits, yi, ch) if kind == "contact" else float(F[ch] @ yi)
                found.append(Event(kind, float(ti), int(ch), value))
        found.sort(key=lambda e: e.time)
    terminated = sol.status == 1
    if terminated and found:
        # End the record at the event itself (t_eval stops short of it).
        last = [e for e in found if e.kind in stops][-1]
        idx = [i for i, (kd, ch) in enumerate(labels) if (kd, ch) == (last.kind, last.channel)][0]
        y_last = sol.y_events[idx][-1]
        if t.size == 0 or last.time > t[-1]:
            t = np.append(t, last.time)
            x = np.vstack([x, y_last]) if x.size else y_last[None, :]
    return SimulationResult(t=t, x=x, u=x @ F.T, model=model, events=tuple(found),
                            terminated=terminated, message=str(sol.message))


def _contact_value(limits: Limits, x, j: int) -> float:
    zB = bearing_displacements(limits, x)
    if limits.contact == "axis":
        return float(zB[j])
    half = zB.shape[-1] // 2
    return float(math.hypot(zB[j], zB[half + j]))


def _event_fn(fun, terminal: bool):
    fun.terminal = terminal
    fun.direction = -1.0
    return fun
