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

Paths
-----
The default (``method="exact"``) is the exact path of each model, that of
:mod:`mancal.simulation.exact` (shared with :func:`mancal.simulation.fast.simulate_batch`):
matrix exponentials for ``"lti"``, the Floquet transition over one ripple period for ``"ltp"``
(both exact up to rounding, nothing integrated step by step) and CasADi's CVODES on the
generated right-hand side for ``"nonlinear"`` (``rtol = 1e-10``). The trajectory is computed on
the default grid of 32 samples per ripple period merged with ``t_eval``; events are located on
the exact solution between its samples (see :func:`mancal.simulation.exact.locate_events`).

``method="DOP853"`` (or any other ``solve_ivp`` method) is the *reference*: SciPy's explicit
Runge-Kutta of order 8 on the Python right-hand side, with its own event location on the
dense output; the tests compare the exact path with it. The closed loops are not stiff (their
eigenvalues are of the order of the open-loop negative-stiffness frequency, ``~600 rad/s`` for
the prototype, and the ripple is at ``2w = 1508 rad/s``), so the step is set by accuracy.
``max_step`` is a sixteenth of the ripple period ``pi/w`` (``0.26 ms`` for the prototype), so
that a step never straddles a large part of a ripple cycle. Tolerances: ``rtol = 1e-8``;
``atol = 1e-9 h`` on displacements and ``1e-9 h w_n`` on velocities (``w_n = sqrt(max |eig
A21|)``), a millionth of a micrometre for a gap of ``h = 0.4 mm``.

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
from typing import Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.unbalance import resolve_forcing
from mancal.simulation.budget import check_simulation_budget
from mancal.simulation.closed_loop import (EVENT_KINDS, MODELS, Event, Limits, SimulationResult, bearing_displacements,
                                           check_gain, check_model, closed_loop_rhs, contact_margin, current_margin,
                                           default_tolerances, mean_input_matrix, natural_frequency, physical_limits,
                                           require_physical, require_plant)
from mancal.simulation.events import contact_value, event_at, initial_events, limit_margins, terminal_kinds
from mancal.simulation.exact import output_grid, propagate, locate_events, state_scale

# The records and model pieces live in mancal.simulation.closed_loop; they are importable from
# here, where the simulation that uses them is.
__all__ = [
    "MODELS",
    "EVENT_KINDS",
    "METHODS",
    "Event",
    "Limits",
    "SimulationResult",
    "physical_limits",
    "bearing_displacements",
    "contact_margin",
    "contact_value",
    "current_margin",
    "limit_margins",
    "natural_frequency",
    "mean_input_matrix",
    "closed_loop_rhs",
    "default_tolerances",
    "require_plant",
    "require_physical",
    "check_gain",
    "check_model",
    "simulate",
]

#: ``solve_ivp`` methods of the reference path; ``"exact"`` is the default path.
METHODS: tuple[str, ...] = ("exact", "DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")


def simulate(system, F, x0, t_end: float, *, model: str = "lti", t_eval=None, ripple: float = 1.0,
             limits: Limits | None | str = "auto", terminal: bool | Sequence[str] = True,
             rtol: float | None = None, atol=None, max_step: float | None = None,
             method: str = "exact", unbalance=None, speed: float | None = None) -> SimulationResult:
    """Simulate the closed loop ``u = F x`` from ``x0`` on one of the three models.

    Parameters
    ----------
    system : System
        The plant (:func:`mancal.load_system`): a motor-bearing, a model package or a system
        given by its matrices (``"lti"`` only); ``n`` states, ``m`` inputs.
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
        ``"ltp"`` only; see :func:`mancal.simulation.closed_loop.closed_loop_rhs`.
    limits : Limits, None or "auto"
        Contact and current limits watched as events. ``"auto"``: :func:`physical_limits` for
        a motor-bearing system, none otherwise. ``None``: no events.
    terminal : bool or sequence of {"contact", "current"}
        Which events stop the integration: ``True`` all, ``False`` none, or the kinds named
        (e.g. ``("contact",)``: a current violation is recorded and the loop integrated on —
        the model stays defined, the amplifier could not follow — while contact, beyond which
        the network model is singular, ends it).
    rtol, atol : optional
        Exact path, ``"nonlinear"``: CVODES's tolerances (default ``rtol = 1e-10``; ``atol``
        in m and m/s, scalar or per state, default that of
        :func:`mancal.simulation.exact.propagate`). Reference: default
        :func:`default_tolerances`.
    max_step : float, optional
        Reference only. Default: ripple period / 16 for a motor-bearing, ``inf`` otherwise.
    method : str
        ``"exact"`` (default) or a ``solve_ivp`` method of the reference (``"DOP853"``); see
        the module docstring.
    unbalance : Unbalance or SynchronousForcing, optional
        A rotor unbalance (:class:`mancal.model.unbalance.Unbalance`) spinning at ``speed``:
        its force ``B_d F(t)`` is added to the plant on every model (a
        :class:`~mancal.model.unbalance.SynchronousForcing` is taken as it is).
    speed : float, optional
        The unbalance's spin speed (rad/s); default the rotor's own
        (:func:`mancal.model.unbalance.service_speed`).

    Returns
    -------
    SimulationResult
        Output times ``t`` (s, shape (N,)), states ``x`` (m, m/s, shape (N, n)), commands
        ``u = F x`` (A, shape (N, m)), the limit events in time order, whether a terminal one
        ended the run, and the method that computed it.

    Raises
    ------
    ArgumentError
        Unknown model or method, bad shapes or values, a model that needs physical parameters
        on a matrix system, or a nonlinear integration that failed where no terminal contact
        ends it.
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
    >>> res.events[0].kind, round(1e3 * res.events[0].time, 2), res.method   # kind, time in ms
    ('current', 1.12, 'floquet')
    >>> bool(np.max(np.abs(res.x[:, 0])) > 1e-4)                 # it first drifts outward
    True
    """
    if method not in METHODS:
        raise ArgumentError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    check_simulation_budget(system, t_end, F=F, t_eval=t_eval, max_step=max_step, method=method)
    check_model(model)
    F = check_gain(system, F)
    x0, t_end = _check_start(system, x0, t_end, ripple)
    forcing = resolve_forcing(system, unbalance, speed)
    if model != "lti":
        require_plant(system, f"model {model!r}")
    limits = _resolve_limits(system, limits)
    t_eval = _output_times(system, t_eval, t_end)
    stops = terminal_kinds(terminal)
    found = _initial_violations(system, limits, F, x0)
    if any(e.kind in stops for e in found):
        return _stopped_at_start(F, x0, model, method, found)
    args = (system, F, x0, t_end, model, t_eval, ripple, limits, stops, rtol, atol, forcing)
    return _exact(*args, found) if method == "exact" else _reference(*args, found, max_step, method)


def _initial_violations(system, limits: Limits | None, F: np.ndarray, x0: np.ndarray) -> list[Event]:
    """The limits violated at ``x0`` (none without limits): they have no crossing to locate, so
    they are reported as they are (and stop the run if terminal)."""
    if limits is None:
        return []
    if limits.sensor_to_bearing.shape[0] > system.n // 2:
        raise ArgumentError("limits.sensor_to_bearing is larger than the number of displacements")
    return list(initial_events(limits, F, x0))


def _resolve_limits(system, limits: Limits | None | str) -> Limits | None:
    """``limits`` as given (a Limits or None), or for ``"auto"`` the physical limits (None on a matrix system).

    Raises
    ------
    ArgumentError
        ``limits`` is a string other than ``"auto"``.
    """
    if isinstance(limits, str):
        if limits != "auto":
            raise ArgumentError(f"limits must be a Limits, None or 'auto', got {limits!r}")
        limits = physical_limits(system) if getattr(system, "is_physical", False) else None
    return limits


def _stopped_at_start(F: np.ndarray, x0: np.ndarray, model: str, method: str, found: list[Event]) -> SimulationResult:
    """The result of a run that a terminal limit violated at ``x0`` (n,) ends before it starts."""
    return SimulationResult(t=np.array([0.0]), x=x0[None, :], u=(F @ x0)[None, :], model=model,
                            events=tuple(found), terminated=True, method=method if method != "exact" else "",
                            message="limit violated at the initial state")


def _check_start(system, x0, t_end, ripple: float) -> tuple[np.ndarray, float]:
    """The initial state (n,) and the horizon (s), checked; a finite ``ripple``."""
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (system.n,):
        raise ArgumentError(f"x0 must have shape ({system.n},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ArgumentError("x0 has non-finite entries")
    t_end = float(t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be a positive number of seconds, got {t_end!r}")
    if not math.isfinite(ripple):
        raise ArgumentError(f"ripple must be finite, got {ripple!r}")
    return x0, t_end


def _output_times(system, t_eval, t_end: float) -> np.ndarray:
    """``t_eval`` checked (increasing, within ``[0, t_end]``), or the default grid."""
    if t_eval is None:
        return output_grid(system, t_end)
    t_eval = np.asarray(t_eval, dtype=float)
    if t_eval.ndim != 1 or np.any(np.diff(t_eval) <= 0) or t_eval[0] < 0 or t_eval[-1] > t_end:
        raise ArgumentError("t_eval must be increasing and lie in [0, t_end]")
    return t_eval


def _exact(system, F, x0, t_end, model, t_eval, ripple, limits, stops, rtol, atol, forcing, found) -> SimulationResult:
    """The exact path (see the module docstring)."""
    rtol = 1e-10 if rtol is None else rtol
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1e-2):
        raise ArgumentError(f"rtol must be in (0, 0.01), got {rtol!r}")
    scale = state_scale(system, limits.gap if limits is not None else None)
    if atol is not None:
        atol = np.broadcast_to(np.asarray(atol, dtype=float), (system.n,))
        if not np.all(np.isfinite(atol) & (atol > 0)):
            raise ArgumentError(f"atol must be positive, got {atol!r}")
        atol = float(np.min(atol / scale))  # CVODES takes one tolerance on the scaled states
    # Events are located between the samples of the default grid, whatever t_eval asks for.
    grid = np.union1d(output_grid(system, t_end), t_eval)
    run = propagate(system, F, x0[None, :], grid, model=model, ripple=ripple, rtol=rtol, atol=atol, forcing=forcing)
    events, stop_k, stop_x = locate_events(run, 0, limits, F, stops) if limits is not None else ([], None, None)
    if stop_k is None and run.failed[0] >= 0:
        hint = (" (past a contact the network model is singular: let contact stop the run)"
                if "contact" not in stops else "")
        raise ArgumentError(f"integration failed at t = {grid[run.failed[0] - 1]:.6g} s: CVODES could not "
                            f"integrate the nonlinear model further{hint}")
    x = run.x[np.searchsorted(grid, t_eval), 0]
    t = t_eval
    message = f"{run.method}: reached t_end"
    if stop_k is not None and stop_x is not None:
        last = events[-1]
        keep = t_eval < last.time
        t, x = np.append(t_eval[keep], last.time), np.vstack([x[keep], stop_x[None, :]])
        message = f"{run.method}: stopped at the {last.kind} event"
    record = tuple(sorted(found + events, key=lambda e: e.time))
    return SimulationResult(t=t, x=x, u=x @ F.T, model=model, events=record, terminated=stop_k is not None,
                            message=message, method=run.method)


def _reference(system, F, x0, t_end, model, t_eval, ripple, limits, stops, rtol, atol, forcing, found, max_step,
               method) -> SimulationResult:
    """The reference path: ``solve_ivp`` (DOP853 by default) with its own event location."""
    from scipy.integrate import solve_ivp  # loaded on use: ~0.1 s of start-up

    rhs = closed_loop_rhs(system, F, model, ripple, forcing)
    rt, at = default_tolerances(system, limits.gap if limits is not None else None)
    rtol = rt if rtol is None else rtol
    atol = at if atol is None else atol
    period = system.plant.period if getattr(system, "is_physical", False) else None
    if max_step is None:
        max_step = period / 16 if period else math.inf
    events, labels = [], []
    if limits is not None:
        for j in range(contact_margin(limits, x0).size):
            events.append(_event_fn(lambda t, x, j=j: contact_margin(limits, x)[j], "contact" in stops))
            labels.append(("contact", j))
        for k in range(system.m):
            events.append(_event_fn(lambda t, x, k=k: current_margin(limits, F @ x)[k], "current" in stops))
            labels.append(("current", k))
    sol = solve_ivp(rhs, (0.0, t_end), x0, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                    max_step=max_step, events=events or None)
    if sol.status < 0:
        hint = (" (past a contact the network model is singular: let contact stop the run)"
                if model == "nonlinear" and "contact" not in stops else "")
        raise ArgumentError(f"integration failed at t = {sol.t[-1] if len(sol.t) else 0.0:.6g} s: {sol.message}{hint}")
    t, x = sol.t, sol.y.T
    found = list(found)
    for (kind, ch), te, ye in zip(labels, sol.t_events or (), sol.y_events or ()):
        found.extend(event_at(limits, F, kind, ch, ti, yi) for ti, yi in zip(te, ye))
    found.sort(key=lambda e: e.time)
    terminated = sol.status == 1
    if terminated and found:
        # End the record at the event itself (t_eval stops short of it).
        last = [e for e in found if e.kind in stops][-1]
        idx = labels.index((last.kind, last.channel))
        y_last = sol.y_events[idx][-1]
        if t.size == 0 or last.time > t[-1]:
            t = np.append(t, last.time)
            x = np.vstack([x, y_last]) if x.size else y_last[None, :]
    return SimulationResult(t=t, x=x, u=x @ F.T, model=model, events=tuple(found), terminated=terminated,
                            message=str(sol.message), method=method)


def _event_fn(fun, terminal: bool):
    fun.terminal = terminal
    fun.direction = -1.0
    return fun
