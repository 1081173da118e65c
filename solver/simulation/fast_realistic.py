"""Fast simulation of the realistic loop, batched over initial states.

The one simulation of the sampled realistic loop of SPEC section 9.2 (plant, amplifiers
``i' = w_a (r - i)`` with ``r = clip(g_a u, +-I_max)``, sensors ``s' = w_s (g_s C_p x - s)``,
the sampled controller with zero-order hold and the computation delay):
:func:`mancal.simulation.realistic.simulate_realistic` is this module for one initial state.
Its check, :func:`mancal.simulation.realistic_reference.simulate_realistic_reference` (the
reference below), integrates the same loop with SciPy's ``DOP853`` over every sample interval,
one trajectory at a time from Python; this module gives the same trajectories (same initial
state, same output grid, same result fields) for many initial states at once, by using what
each model is between two sample instants, where the held reference ``r_k`` is constant:

``"lti"``
    ``xp(t + h) = Phi xp(t) + Gamma r_k`` with the exact zero-order-hold pair of the plant
    (the same matrices as the reference, which is exact here too); every initial state of the
    batch is one row of a matrix product.
``"ltp"``
    The continuous part is linear time-varying (``B(t)``), so ``xp(t_{k,j+1}) = Phi_{k,j}
    xp(t_{k,j}) + Gamma_{k,j} r_k`` on the ``substeps`` output intervals of every sample.
    ``Phi_{k,j}``, ``Gamma_{k,j}`` do not depend on the state nor on the controller: they are
    computed once, by the fourth-order Magnus product of
    :func:`mancal.loop.periodic.periodic_transitions` (same formula, here with all the
    exponentials of the cycle evaluated at once, ``magnus_steps`` per output interval), over
    one common period of the sampling and the ripple (125 samples for the prototype) and
    reused cyclically; then each sample is one product ``[xp_k, r_k] G_{k mod L}`` giving its
    output points for the whole batch. The current limit clips the *held reference*, which
    keeps the map affine in the state over each interval: clipping is applied per sample,
    exactly as the reference does, so no fall-back to an integrator is needed.
``"nonlinear"``
    One sample interval is a CasADi function: the controller update, the clipped reference,
    then ``steps`` (default ``substeps``) fixed steps of the ``DOP853`` tableau (eighth
    order) on the mechanical states ``x' = f(x, i(t), t)`` (the generated CasADi right-hand
    side), with the amplifier current taken exactly, ``i(t) = r + (i_k - r) exp(-w_a (t -
    t_k))``, and the sensor advanced exactly over the quintic Hermite interpolant of
    ``C_p x`` (values, first and second derivatives at the step ends, the second by forward
    AD): ``s(t + h) = exp(-w_s h) s(t) + g_s C_p sum_j a_j x^(j)``. The stiff parts (sensor
    pole ``w_s h ~ 1.6``, amplifier ``w_a h ~ 0.24``) are thus integrated exactly and the
    explicit scheme only sees the mechanical time scales (``|lambda| h ~ 0.016``). The
    function (:mod:`mancal.simulation.realistic_compiled`) is written out as C
    (``casadi.CodeGenerator``) with a small driver that loops over the samples and the batch,
    compiled with the system's C compiler (``-O1``, about a second; ``cache_dir`` keeps the
    library) and called through ``ctypes`` on NumPy buffers, once a run is long enough to pay
    for the compilation (3000 samples x trajectories); shorter runs, and runs without a
    compiler (or ``compiled=False``), use CasADi's virtual machine (``mapaccum`` over chunks
    of samples; 0.3 ms a sample, the same numbers to rounding).

Accuracy and speed (measured on this 2-core machine, shared, thesis PD2p, x0 = 1e-4 e1,
benchmarks/bench_fast_realistic.py): against ``DOP853`` at ``rtol = 1e-12`` over 5 ms the
nonlinear result deviates by ``1.7e-9`` of each state's range and the LTP one by ``3e-10``,
while the reference at its default ``rtol = 1e-9`` deviates by ``2.3e-6`` (mostly the sensor
states, through its absolute tolerance): the fast results are the more accurate ones. One
second of the nonlinear loop: 0.12 s CPU (0.4-0.5 s wall under load) against 10 s CPU
(45-55 s wall) for the reference. 1000 LTP initial states over 0.1 s: 1.1 s CPU (3.8 s wall),
transitions included. The LTI results equal the reference's to ``1e-14``.

A voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) adds its coil
currents' PI integrators to the state (``[x; i; s; xi]``, :mod:`mancal.loop.plant`). Without
a bus limit its loop is linear and the LTI and LTP paths take it as they are; the bus limit
(``v`` clipped to the headroom, ``V_bus`` less the bias voltage, with back-calculation anti-windup) is simulated on the
nonlinear model, where the coil currents and integrators join the mechanical states in the
``DOP853`` steps (the clipped voltage is continuous in the state; its kink costs the scheme's
order only in the step where saturation starts or ends). The LTI and LTP paths refuse a bus
limit (their exact transitions hold for the linear loop only); the reference integrates it on
every model. Measured against ``DOP853`` at ``rtol = 1e-12``
(tests/test_voltage_amplifier.py and the runs behind it): without the bus limit (the prototype's
PD2p, an assumed 50 mH / 2 Ohm coil) ``4e-10`` of each state's range, as without the voltage
amplifier; with the clip active for the first samples (the 8-pole machine's unconstrained design
at 150 V) ``2e-4`` at 4 steps a sample, ``5e-6`` at 8 and ``2.5e-7`` at 16 -- the kink costs
order, so a run whose voltage saturates wants ``substeps`` of 8 or more.

A rotor unbalance (``unbalance=``, ``speed=``: :func:`mancal.model.unbalance.resolve_forcing`)
adds ``d(t) = G [cos Omega t, sin Omega t]`` to ``x'`` on every model, as the reference does. On
the LTI and LTP models its two-state exosystem ``w' = W w`` joins the continuous part in the
transitions (``[xp; w]``: the zero-order-hold pair and the Magnus products of the augmented
system), and ``w`` at each sample instant is taken exactly from the clock, so the linear paths
stay exact; on the nonlinear model the forcing is an explicit function of ``t`` in the compiled
step (its rate enters the second derivative of the Hermite interpolant through the forward AD).
Measured with the prototype's G 6.3 unbalance against ``DOP853`` at ``rtol = 1e-12`` over 5 ms:
``1.4e-14`` (LTI), ``2.9e-10`` (LTP), ``2.5e-10`` (nonlinear) of each state's range; a run costs
1.2x (LTI, one state), 1.06x (LTP, 100 states) and 1.06x (nonlinear, compiled) the same run
without it (benchmarks/bench_fast_realistic.py).

Events are those of the reference (the same :class:`~mancal.simulation.realistic_events.TrajectoryWatch`),
located between the output points: a ``"current"`` event where the total ``|u_op,k + i_k|``
crosses ``I_0`` (``u_op`` the operating input of a loaded package, zero elsewhere; the root of
the exact amplifier exponential); a ``"contact"`` where a bearing's radial displacement (of
``x_op + x``) reaches the gap (the root on the cubic Hermite interpolant; with ``stop_at_contact``, that
trajectory ends after the sample in which it happened; its later grid values are NaN). A
nonlinear trajectory whose fixed-step integration leaves the finite numbers (the network is
singular at the gap) ends there with an event ``"diverged"``.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.simulation.fast_realistic import simulate_realistic_batch
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> X0 = 1e-4 * np.eye(8)[:2]
>>> res = simulate_realistic_batch("prototype", ctl, X0, 0.02, model="ltp", controller_init="settled")
>>> res.x.shape, res.max_abs_input.shape
((801, 2, 8), (2, 4))
>>> round(float(res.max_abs_input[0, 0]), 3)
2.179
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.loop.controller import Controller, settled_state
from mancal.loop.periodic import PeriodicTransitions, periodic_transitions, ripple_cycle, time_varying_input
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import zoh
from mancal.model.systems import load_system
from mancal.model.unbalance import SynchronousForcing, resolve_forcing
from mancal.simulation.mechanics import MODELS, plant_mechanics
from mancal.simulation.realistic_compiled import (build_sample_function, c_compiler, compile_sample_function,
                                                  run_virtual_machine)
from mancal.simulation.realistic_events import TrajectoryWatch
from mancal.simulation.realistic_result import RealisticEvent, RealisticResult

__all__ = ["RealisticBatch", "FastRealisticLoop", "simulate_realistic_batch", "STORE"]

#: What a batch run keeps: every output point, or only the figures (maxima, events, final state).
STORE: tuple[str, ...] = ("grid", "summary")


@dataclass(frozen=True, eq=False)
class RealisticBatch:
    """Realistic-loop trajectories of a batch of initial states.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Output times (s): ``0`` and ``substeps`` points per sample, as the reference.
    x, u, i, y : ndarray or None, shapes (K, batch, n), (K, batch, m), (K, batch, m), (K, batch, q)
        Mechanical states (m, m/s), held commands (A), coil currents (A), sensor outputs;
        NaN after a trajectory ended; ``None`` with ``store="summary"``.
    xi : ndarray or None, shape (K, batch, m)
        A voltage amplifier's PI integrators (A s); ``None`` without one or with ``store="summary"``.
    t_samples : ndarray, shape (k,)
        Sample instants.
    y_samples, v_samples : ndarray or None, shapes (k, batch, q), (k, batch, m)
        What the controller read and computed (``None`` with ``store="summary"``).
    model, method : str
        The plant model and how it was advanced (``"zoh"``, ``"magnus"``, ``"dop853-c"`` or
        ``"dop853-vm"``).
    events : tuple of tuple of RealisticEvent
        Per trajectory, in time order.
    terminated : ndarray of bool, shape (batch,)
        Ended at a contact (or a diverged integration) before ``t_end``.
    final_state : ndarray, shape (batch, n + m + q)
        ``[x; i; s]`` at the last point of each trajectory.
    max_abs_input, max_abs_command : ndarray, shape (batch, m)
        ``max |i_k|`` and ``max |u_k|`` over each trajectory (A).
    max_abs_total_current : ndarray, shape (batch, m)
        ``max |u_op,k + i_k|`` (A), what the bias current bounds (``max_abs_input`` where the
        plant is linearised at the centre).
    max_abs_displacement : ndarray, shape (batch, n/2)
        ``max |x_j|`` per position state (m).
    max_abs_bearing_displacement : ndarray or None, shape (batch, p)
    bias_current : float or None
    max_abs_voltage : ndarray or None, shape (batch, m)
        A voltage amplifier's ``max |v_k|`` (V), the instants after each sample included
        (``None``: a first-order amplifier).
    coils : mancal.loop.plant.CoilFigures or None
        The voltage amplifier's coils.
    operating_input : ndarray or None, shape (m,)
        ``u_op`` (A) of a loaded package (``None``: the centre).
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray | None = field(repr=False)
    u: np.ndarray | None = field(repr=False)
    i: np.ndarray | None = field(repr=False)
    y: np.ndarray | None = field(repr=False)
    t_samples: np.ndarray = field(repr=False)
    y_samples: np.ndarray | None = field(repr=False)
    v_samples: np.ndarray | None = field(repr=False)
    model: str
    method: str
    events: tuple[tuple[RealisticEvent, ...], ...] = field(repr=False)
    terminated: np.ndarray = field(repr=False)
    final_state: np.ndarray = field(repr=False)
    max_abs_input: np.ndarray = field(repr=False)
    max_abs_command: np.ndarray = field(repr=False)
    max_abs_displacement: np.ndarray = field(repr=False)
    max_abs_bearing_displacement: np.ndarray | None = field(repr=False)
    bias_current: float | None
    points: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    xi: np.ndarray | None = field(repr=False, default=None)
    max_abs_voltage: np.ndarray | None = field(repr=False, default=None)
    coils: Any = field(repr=False, default=None)
    max_abs_total_current: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    operating_input: np.ndarray | None = field(repr=False, default=None)

    @property
    def batch(self) -> int:
        """Number of initial states."""
        return int(self.terminated.size)

    def trajectory(self, b: int) -> RealisticResult:
        """Trajectory ``b`` as the reference's :class:`~mancal.simulation.realistic.RealisticResult`.

        Needs ``store="grid"``; the arrays are cut where the trajectory ended.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import controller_from_gain
        >>> from mancal.simulation.fast_realistic import simulate_realistic_batch
        >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
        >>> res = simulate_realistic_batch("academic", ctl, [[1e-4, 0, 0, 0], [0, 1e-4, 0, 0]], 0.002)
        >>> res.trajectory(1).max_abs_input.shape
        (2,)
        """
        if self.x is None or self.u is None or self.i is None or self.y is None:
            raise ArgumentError("trajectory() needs the grid: run with store='grid'")
        if isinstance(b, bool) or int(b) != b or not 0 <= b < self.batch:
            raise ArgumentError(f"b must be a whole number in [0, {self.batch}), got {b!r}")
        b = int(b)
        K = int(self.points[b])
        k = int(np.sum(self.t_samples < self.t[K - 1] - 1e-15)) if K > 1 else 0
        assert self.y_samples is not None and self.v_samples is not None
        c = self.coils
        volt = None
        if c is not None:
            volt = c.voltage(self.u[:K, b], self.i[:K, b], self.xi[:K, b])
        return RealisticResult(t=self.t[:K], x=self.x[:K, b], u=self.u[:K, b], i=self.i[:K, b],
                               y=self.y[:K, b], t_samples=self.t_samples[:k], y_samples=self.y_samples[:k, b],
                               v_samples=self.v_samples[:k, b], model=self.model, events=self.events[b],
                               terminated=bool(self.terminated[b]), bias_current=self.bias_current,
                               max_abs_bearing_displacement=(None if self.max_abs_bearing_displacement is None
                                                             else self.max_abs_bearing_displacement[b]),
                               voltage=volt,
                               max_abs_voltage=None if self.max_abs_voltage is None else self.max_abs_voltage[b],
                               voltage_headroom=None if c is None else c.headroom,
                               operating_input=self.operating_input)


# ------------------------------------------------------------------------------- the prepared loop


#: Points x states a nonlinear summary run holds at once (25 M doubles = 200 MB).
_NONLINEAR_POINTS = 25_000_000

#: Samples x trajectories from which a nonlinear run compiles its sample function (``compiled=None``):
#: about a second of the virtual machine (0.3 ms a sample measured here), the time of one compilation.
_COMPILE_AT = 3_000


def _concatenate(parts: list[RealisticBatch]) -> RealisticBatch:
    """Summary results of consecutive groups of a batch as one."""
    first = parts[0]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts], axis=0)   # noqa: E731
    return RealisticBatch(t=first.t, x=None, u=None, i=None, y=None, t_samples=first.t_samples, y_samples=None,
                          v_samples=None, model=first.model, method=first.method,
                          events=tuple(e for p in parts for e in p.events), terminated=cat("terminated"),
                          final_state=cat("final_state"), max_abs_input=cat("max_abs_input"),
                          max_abs_command=cat("max_abs_command"), max_abs_displacement=cat("max_abs_displacement"),
                          max_abs_bearing_displacement=(None if first.max_abs_bearing_displacement is None
                                                        else cat("max_abs_bearing_displacement")),
                          bias_current=first.bias_current, points=cat("points"),
                          max_abs_voltage=None if first.max_abs_voltage is None else cat("max_abs_voltage"),
                          coils=first.coils, xi=None, max_abs_total_current=cat("max_abs_total_current"),
                          operating_input=first.operating_input)


@dataclass(frozen=True, eq=False)
class _Augmented:
    """The continuous part with the unbalance's exosystem as :func:`periodic_transitions` reads a
    plant: ``A`` (N + 2, N + 2), ``B`` (N + 2, m), ``n`` mechanical states."""

    A: np.ndarray
    B: np.ndarray
    n: int


class FastRealisticLoop:
    """The realistic loop of ``controller`` on ``system``, prepared for fast batched runs.

    Preparing builds what does not depend on the initial states: the transition matrices
    (LTI, LTP: on first use for a horizon, then cached) or the compiled sample function
    (nonlinear). :meth:`simulate` then runs any batch. Parameters as
    :func:`simulate_realistic_batch`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> loop = FastRealisticLoop("prototype", ctl, model="lti")
    >>> res = loop.simulate(1e-4 * np.eye(8)[0], 0.02, controller_init="settled")
    >>> res.method, bool(abs(res.final_state[0, 0]) < 1e-5)
    ('zoh', True)
    """

    def __init__(self, system: Any, controller: Any, *, model: str = "lti", substeps: int = 4,
                 positions: Any = None, compiled: bool | None = None, cache_dir: str | os.PathLike | None = None,
                 magnus_steps: int = 8, steps: int | None = None, unbalance: Any = None,
                 speed: float | None = None) -> None:
        if model not in MODELS:
            raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
        if not isinstance(controller, Controller):
            raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got "
                                f"{type(controller).__name__}")
        if controller.loop.digital is None or controller.discrete is None:
            raise ArgumentError("controller: the fast realistic simulation needs a sampled controller "
                                "(loop.digital set); simulate_realistic integrates a continuous one with the plant")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
        if isinstance(magnus_steps, bool) or int(magnus_steps) != magnus_steps or magnus_steps < 1:
            raise ArgumentError(f"magnus_steps must be a whole number >= 1, got {magnus_steps!r}")
        if compiled not in (None, True, False):
            raise ArgumentError(f"compiled must be None, True or False, got {compiled!r}")
        self.system = load_system(system)
        #: the synchronous forcing of an unbalance (None without one): part of the prepared loop
        self.forcing: SynchronousForcing | None = resolve_forcing(self.system, unbalance, speed)
        self.controller = controller
        self.model = model
        self.substeps = int(substeps)
        if steps is None:
            steps = self.substeps
        if isinstance(steps, bool) or int(steps) != steps or steps < 1 or self.substeps % int(steps):
            raise ArgumentError(f"steps must be a whole number >= 1 that divides substeps = {self.substeps}, "
                                f"got {steps!r}")
        self.steps = int(steps)
        self.magnus_steps = int(magnus_steps)
        loop = controller.loop
        self._positions = positions
        self.plant = plant = realistic_plant(self.system, loop, positions=positions)
        self.n, self.m, self.q, self.N = plant.n, plant.m, plant.q, plant.N
        if controller.m != self.m or controller.q != self.q:
            raise ArgumentError(f"the controller maps {controller.q} sensor readings to {controller.m} inputs; "
                                f"system {self.system.name!r} has {self.q} sensors and {self.m} inputs")
        self.mech = plant_mechanics(self.system)
        self.dc = controller.discrete
        self.Ts = float(loop.digital.Ts)
        self.delay = int(loop.digital.delay_samples)
        self.ga = float(loop.amplifier.gain)
        self.Imax = loop.amplifier.current_limit
        self.coils = plant.coils
        # what the events need for the exact current between output points (w_a, g_a, I_max); a
        # voltage amplifier's current is no exponential there (the events interpolate)
        self.amplifier = None if self.coils is not None else (-float(loop.amplifier.pole), self.ga, self.Imax)
        self.Br = plant.B / self.ga                                    # the reference r drives the amplifiers
        if self.coils is not None and self.coils.headroom is not None and model != "nonlinear":
            raise ArgumentError(f"model {model!r}: the bus voltage limit of the voltage amplifier is simulated on "
                                "the nonlinear model (or by simulate_realistic_reference); the exact LTI/LTP "
                                "transitions hold for the unlimited loop (loop.amplifier.bus_voltage unset)")
        self._transitions: dict[float, tuple[int, np.ndarray, np.ndarray]] = {}     # per start time t0
        self._step: Any = None
        self.method = {"lti": "zoh", "ltp": "magnus"}.get(model, "")
        if model == "ltp" and self.mech.B_t is None:
            raise ArgumentError(f"--model ltp needs a time-periodic model; system {self.system.name!r} has none "
                                "(use lti)")
        if model == "nonlinear":
            if self.mech.rhs is None:
                raise ArgumentError(f"--model nonlinear needs a nonlinear model; system {self.system.name!r} "
                                    "has none (use lti)")
            self._cc = c_compiler() if compiled is not False else None
            if compiled is True and self._cc is None:
                raise ResourceError("compiled=True needs a C compiler (gcc, cc or clang) on PATH")
            self._vm_step = build_sample_function(self)
            self._step, self.method = self._vm_step, "dop853-vm"
            self._compiled, self._cache_dir = compiled, cache_dir
            if compiled is True:
                self._compile_now()

    def _compile_now(self) -> None:
        """Compile the sample function (``compiled=None``: a compiler that fails leaves the slower,
        same virtual machine)."""
        self._compiled_tried = True
        try:
            assert self._cc is not None
            self._step, self.method = compile_sample_function(self._vm_step, self._cc, self._cache_dir), "dop853-c"
        except (ResourceError, OSError):
            if self._compiled is True:
                raise

    def _choose_nonlinear(self, work: int) -> None:
        """With ``compiled=None``, compile once the run is long enough to pay for it: the virtual
        machine takes about 0.1 ms a sample, the compilation about a second (measured here)."""
        if (self._compiled is None and self._cc is not None and self.method == "dop853-vm"
                and not getattr(self, "_compiled_tried", False) and work >= _COMPILE_AT):
            self._compile_now()

    def with_controller(self, controller: Any) -> "FastRealisticLoop":
        """The same prepared loop for another controller of the same loop elements.

        The LTI and LTP transitions depend on the plant, the amplifiers, the sensors and the
        sampling, not on the controller: they are kept (the LTP cycle is most of the cost of a
        short run); the nonlinear sample function, which holds the controller, is rebuilt.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import pd2p
        >>> from mancal.loop.controller import controller_from_parametrization
        >>> from mancal.simulation.fast_realistic import FastRealisticLoop
        >>> par = pd2p(4, 4, tau=1e-4)
        >>> loop = FastRealisticLoop("prototype", controller_from_parametrization(par, [-11155.7, -21.733]))
        >>> other = loop.with_controller(controller_from_parametrization(par, [-10000.0, -20.0]))
        >>> other.simulate(1e-4 * np.eye(8)[0], 0.002).x.shape
        (81, 1, 8)
        """
        same = (isinstance(controller, Controller) and controller.loop == self.controller.loop
                and controller.m == self.m and controller.q == self.q and self.model != "nonlinear")
        if not same:
            return FastRealisticLoop(self.system, controller, model=self.model, substeps=self.substeps,
                                     positions=self._positions, compiled=getattr(self, "_compiled", None),
                                     cache_dir=getattr(self, "_cache_dir", None), magnus_steps=self.magnus_steps,
                                     steps=self.steps, unbalance=self.forcing)
        other = object.__new__(FastRealisticLoop)
        other.__dict__.update(self.__dict__)
        other.controller, other.dc = controller, controller.discrete
        return other

    # ---------------------------------------------------------------- linear models

    def _augmented(self) -> tuple[np.ndarray, np.ndarray]:
        """The continuous part with the unbalance's exosystem: ``A`` (N + 2, N + 2) on ``[xp; w]``
        (``w' = W w``, ``x' += G w``) and the reference's input (N + 2, m)."""
        assert self.forcing is not None
        return self.forcing.augment(self.plant.A), np.vstack([self.Br, np.zeros((2, self.m))])

    def _linear_transitions(self, k_total: int, t0: float = 0.0) -> tuple[int, np.ndarray, np.ndarray]:
        """``(L, Phi, Gamma)``: per output interval of ``L`` samples from ``t0``, reused cyclically;
        with an unbalance on ``[xp; w]`` (``Phi`` (., N + 2, N + 2), ``Gamma`` (., N + 2, m))."""
        sub, h = self.substeps, self.Ts / self.substeps
        A, Br = (self.plant.A, self.Br) if self.forcing is None else self._augmented()
        if self.model == "lti":
            Ah, Bh = zoh(A, Br, h)
            return 1, np.broadcast_to(Ah, (sub,) + Ah.shape), np.broadcast_to(Bh, (sub,) + Bh.shape)
        L = ripple_cycle(self.Ts, self.mech.period, k_total)
        cached = self._transitions.get(t0)
        if cached is not None and (cached[0] == L or cached[0] >= k_total):
            return cached
        # the exosystem is autonomous: the augmented generator varies with t through B(t) alone, so
        # the transitions keep the ripple's period (periodic_transitions reads A, B and n)
        plant = replace(self.plant, B=self.Br) if self.forcing is None else _Augmented(A, Br, self.n)
        Bt = time_varying_input(self.system)
        if not self.mech.period:
            Phi, Gam = periodic_transitions(plant, Bt, h, L * sub, t0=t0, substeps=self.magnus_steps)
        else:
            if getattr(self, "_table", None) is None:
                # one table for every start phase (shared by the copies of with_controller): an output
                # interval that starts at the same time modulo the ripple period is computed once
                self._table = PeriodicTransitions(plant, Bt, h, self.mech.period, self.magnus_steps)
            Phi, Gam = (a[0] for a in self._table.sequences([t0], L * sub))
        self._transitions[t0] = (L, Phi, Gam)
        return self._transitions[t0]

    def _check_run(self, X0, t_end, t0, controller_init, store):
        """The batch (B, n), the horizon and start (s), the controller start and the sample count, checked."""
        if controller_init is None:
            controller_init = self.controller.results.get("initial_controller_state") or "zero"
        if controller_init not in ("zero", "settled"):
            raise ArgumentError(f"controller_init must be 'zero' or 'settled', got {controller_init!r}")
        if store not in STORE:
            raise ArgumentError(f"store must be one of {', '.join(STORE)}; got {store!r}")
        try:
            T = float(t_end)
        except (TypeError, ValueError):
            raise ArgumentError(f"t_end must be a number of seconds, got {t_end!r}") from None
        if not math.isfinite(T) or T <= 0:
            raise ArgumentError(f"t_end must be finite and > 0 (s), got {t_end!r}")
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ArgumentError(f"t0 must be finite (s), got {t0!r}")
        k_total = int(math.floor(T / self.Ts + 1e-9))
        if k_total < 1:
            raise ArgumentError(f"t_end = {T:g} s is shorter than one sample ({self.Ts:g} s)")
        n = self.n
        X0 = np.asarray(X0, dtype=float)
        if X0.ndim == 1:
            X0 = X0[None, :]
        if X0.ndim != 2 or X0.shape[1] != n or X0.shape[0] == 0:
            raise ArgumentError(f"X0 must have shape (batch, {n}) or ({n},), got {np.shape(X0)}")
        if not np.all(np.isfinite(X0)):
            raise ArgumentError("X0 has non-finite entries")
        return X0, T, t0, controller_init, k_total

    def _controller_start(self, XC0: np.ndarray, controller_init: str, k_total: int, noise: bool,
                          seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        """The controller's initial states (B, nk) and the sensor noise of every sample (k_total, q)."""
        B, dc, q = XC0.shape[0], self.dc, self.q
        if controller_init == "zero":
            Z0 = np.zeros((B, dc.nk))
        else:
            sens = self.plant.sensors
            Z0 = np.array([settled_state(dc.A, dc.B, XC0[b, sens], True) for b in range(B)]).reshape(B, dc.nk)
        if noise:
            rms = self.controller.loop.sensor.noise_rms
            # the reference draws standard_normal(q) sample after sample from default_rng(seed): the same numbers
            Nu = rms * np.random.default_rng(seed).standard_normal((k_total, q)) if rms else np.zeros((k_total, q))
        else:
            Nu = np.zeros((k_total, q))
        return Z0, Nu

    def simulate(self, X0: Any, t_end: float, *, controller_init: str | None = None, sensors_settled: bool = True,
                 noise: bool = False, seed: int | None = 0, stop_at_contact: bool = True,
                 store: str = "grid", t0: float = 0.0) -> RealisticBatch:
        """Run the batch ``X0`` (rows: mechanical initial states) over ``t_end`` seconds.

        See :func:`simulate_realistic_batch` for the parameters (``t0``: the start on the
        model's clock, the ripple / rotor phase; the outputs' times count from the start).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import controller_from_gain
        >>> from mancal.simulation.fast_realistic import FastRealisticLoop
        >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
        >>> FastRealisticLoop("academic", ctl).simulate([1e-4, 0, 0, 0], 0.001).x.shape
        (41, 1, 4)
        """
        n, m, N = self.n, self.m, self.N
        X0, T, t0, controller_init, k_total = self._check_run(X0, t_end, t0, controller_init, store)
        B = X0.shape[0]
        XC0 = X0 @ self.plant.embedding(sensors_settled=sensors_settled).T          # (B, N)
        Z0, Nu = self._controller_start(XC0, controller_init, k_total, noise, seed)
        sub = self.substeps
        h = self.Ts / sub
        t_samples = self.Ts * np.arange(k_total)
        t = np.concatenate([[0.0], (t_samples[:, None] + h * np.arange(1, sub + 1)[None, :]).ravel()])
        grid = store == "grid"
        group = max(1, _NONLINEAR_POINTS // (k_total * sub * N))
        if self.model == "nonlinear" and not grid and B > group:
            # the C driver writes every point of its trajectories: bound the memory by running groups
            parts = [self.simulate(X0[g:g + group], T, controller_init=controller_init,
                                   sensors_settled=sensors_settled, noise=noise, seed=seed,
                                   stop_at_contact=stop_at_contact, store="summary", t0=t0)
                     for g in range(0, B, group)]
            return _concatenate(parts)
        if self.model == "nonlinear":
            chunks: Any = [(0, k_total, *self._run_nonlinear(XC0, Z0, Nu, k_total, t0))]
        else:
            # the maxima need every point; without the grid only a chunk of samples is held at a time
            chunk = max(1, min(k_total, 2_000_000 // max(1, B * sub * N)))
            chunks = self._run_linear(XC0, Z0, Nu, k_total, chunk, t0)
        watch = None
        kept: list[tuple[np.ndarray, ...]] = []
        for k0, k1, pts, U, V, Y in chunks:
            if watch is None:     # the command at t = 0 is the first held one (as the reference)
                watch = TrajectoryWatch(XC0, U[0], n, m, self.mech, stop_at_contact,
                                        check_finite=self.model == "nonlinear", amplifier=self.amplifier,
                                        coils=self.coils)
            valid = watch.update(t[1 + k0 * sub:1 + k1 * sub], pts, U, k1 - k0)
            if grid:
                pts[~valid] = np.nan
                U = U.copy()
                U[~valid[sub - 1::sub]] = np.nan
                kept.append((pts, U, V, Y))
        assert watch is not None
        x = u = i = y = ys = vs = xi = None
        if grid:
            full = np.concatenate([XC0[None]] + [c[0] for c in kept], axis=0)
            x, i, y = full[..., :n], full[..., n:n + m], full[..., self.plant.sensors]
            xi = full[..., self.plant.integrators] if self.coils is not None else None
            U = np.concatenate([c[1] for c in kept], axis=0)
            u = np.concatenate([U[:1], np.repeat(U, sub, axis=0)], axis=0)
            ys = np.concatenate([c[3] for c in kept], axis=0)
            vs = np.concatenate([c[2] for c in kept], axis=0)
        events = watch.sorted_events()
        return RealisticBatch(t=t, x=x, u=u, i=i, y=y, t_samples=t_samples, y_samples=ys, v_samples=vs,
                              model=self.model, method=self.method,
                              events=events, terminated=watch.terminated,
                              final_state=watch.final, max_abs_input=watch.max_i, max_abs_command=watch.max_u,
                              max_abs_displacement=watch.max_x, max_abs_bearing_displacement=watch.max_zb,
                              bias_current=self.mech.bias_current, points=watch.points, xi=xi,
                              max_abs_voltage=watch.max_v, coils=self.coils,
                              max_abs_total_current=watch.max_total_current,
                              operating_input=self.mech.operating_input)

    def _run_linear(self, XC0: np.ndarray, Z0: np.ndarray, Nu: np.ndarray, k_total: int, chunk: int,
                    t0: float = 0.0):
        """Yield ``(k0, k1, points, U, V, Y)`` for chunks of ``chunk`` samples."""
        m, N = self.m, self.N
        sub = self.substeps
        L, Phi, Gam = self._linear_transitions(k_total, t0)
        Na = Phi.shape[-1]                     # N, or N + 2 with the unbalance's exosystem
        # from the sample instant to each of its output points at once: [xp_k, (w_k,) r_k] @ G[c]
        # gives the substeps points of sample k (c = k mod L) side by side, one product per sample
        G = np.empty((L, Na + m, sub * N))
        for c in range(L):
            P_acc, G_acc = np.eye(Na), np.zeros((Na, m))
            for j in range(sub):
                P_acc = Phi[c * sub + j] @ P_acc
                G_acc = Phi[c * sub + j] @ G_acc + Gam[c * sub + j]
                G[c, :Na, j * N:(j + 1) * N] = P_acc[:N].T
                G[c, Na:, j * N:(j + 1) * N] = G_acc[:N].T
        # the exosystem's state at each sample instant from the clock: no drift over a long run
        om = 0.0 if self.forcing is None else self.forcing.omega
        phase = om * (t0 + self.Ts * np.arange(k_total))
        exo = np.column_stack([np.cos(phase), np.sin(phase)])[:, :Na - N]
        dc, d = self.dc, self.delay
        AdT, BdT, CdT, DdT = dc.A.T, dc.B.T, dc.C.T, dc.D.T
        B = XC0.shape[0]
        xc, z = XC0.copy(), Z0.copy()
        line = [np.zeros((B, m)) for _ in range(d)]           # commands on their way (oldest first)
        Imax = self.Imax
        for k0 in range(0, k_total, chunk):
            k1 = min(k_total, k0 + chunk)
            pts = np.empty(((k1 - k0) * sub, B, N))
            U = np.empty((k1 - k0, B, m))
            V = np.empty((k1 - k0, B, m))
            Y = np.empty((k1 - k0, B, self.q))
            sens = self.plant.sensors
            for k in range(k0, k1):
                yk = xc[:, sens] + Nu[k]
                vk = z @ CdT + yk @ DdT
                z = z @ AdT + yk @ BdT
                if d:
                    line.append(vk)
                    uk = line.pop(0)
                else:
                    uk = vk
                rk = self.ga * uk
                if Imax is not None:
                    rk = np.clip(rk, -Imax, Imax)
                row = (k - k0) * sub
                if Na > N:
                    block = np.hstack([xc, np.broadcast_to(exo[k], (B, 2)), rk]) @ G[k % L]   # (B, sub * N)
                else:
                    block = np.hstack([xc, rk]) @ G[k % L]
                pts[row:row + sub] = block.reshape(B, sub, N).transpose(1, 0, 2)
                xc = block[:, (sub - 1) * N:]
                U[k - k0], V[k - k0], Y[k - k0] = uk, vk, yk
            yield k0, k1, pts, U, V, Y

    def _run_nonlinear(self, XC0: np.ndarray, Z0: np.ndarray, Nu: np.ndarray, k_total: int, t0: float = 0.0):
        m, q, N = self.m, self.q, self.N
        B = XC0.shape[0]
        sub = self.substeps
        self._choose_nonlinear(B * k_total)
        W0 = np.ascontiguousarray(np.hstack([XC0, Z0, np.zeros((B, self.delay * m))]))
        times = t0 + self.Ts * np.arange(k_total)
        nu = np.ascontiguousarray(Nu, dtype=float)
        if self.method == "dop853-c":
            P = np.empty((B, k_total, sub, N))
            Ub = np.empty((B, k_total, m))
            Vb = np.empty((B, k_total, m))
            flag = self._step(W0.ctypes.data, times.ctypes.data, nu.ctypes.data, k_total, B, W0.shape[1], sub * N,
                              m, q, P.ctypes.data, Ub.ctypes.data, Vb.ctypes.data)
            if flag:
                raise NumericalError(f"the compiled realistic-loop sample function failed (code {flag})")
            pts = P.reshape(B, k_total * sub, N).transpose(1, 0, 2)
            U, V = Ub.transpose(1, 0, 2), Vb.transpose(1, 0, 2)
        else:
            pts, U, V = run_virtual_machine(self._step, W0, times, nu, k_total, N, m, sub)
        # what the controller read: the sensor state at the sample instants, plus the noise
        sens = self.plant.sensors
        S = np.concatenate([XC0[None, :, sens], pts[sub - 1::sub][:-1, :, sens]], axis=0)
        Y = S + Nu[:, None, :]
        return np.ascontiguousarray(pts), np.ascontiguousarray(U), np.ascontiguousarray(V), Y



def simulate_realistic_batch(system: Any, controller: Any, X0: Any, t_end: float, *, model: str = "lti",
                             controller_init: str | None = None, sensors_settled: bool = True,
                             noise: bool = False, seed: int | None = 0, substeps: int = 4, positions: Any = None,
                             stop_at_contact: bool = True, store: str = "grid", compiled: bool | None = None,
                             cache_dir: str | os.PathLike | None = None, magnus_steps: int = 8,
                             steps: int | None = None, t0: float = 0.0, unbalance: Any = None,
                             speed: float | None = None) -> RealisticBatch:
    """Simulate the realistic loop from many initial states, fast (see the module docstring).

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
        The plant; its ``n`` mechanical states and ``m`` inputs must fit the controller.
    controller : mancal.loop.controller.Controller
        With a sampled loop (``loop.digital``); a continuous controller is refused.
    X0 : array_like, shape (batch, n) or (n,)
        Mechanical initial states (the plant state is built from each as the reference does).
    t_end : float
        Horizon (s), at least one sample.
    model : {"lti", "ltp", "nonlinear"}
    controller_init : {"zero", "settled"}, optional
        As :func:`~mancal.simulation.realistic.simulate_realistic` (default: the controller's
        ``initial_controller_state``, else ``"zero"``).
    sensors_settled : bool
        Sensors start reading ``x0`` (default) or zero.
    noise : bool
        The sensors' white noise, seeded by ``seed``: the same realization for every initial
        state, and the same numbers as the reference with that seed.
    seed : int or None
        Seed of the noise (NumPy ``default_rng``).
    substeps : int
        Output points per sample (as the reference), ``>= 1``; on the nonlinear model also the
        number of integration steps per sample.
    positions : optional
        What the sensors read (:func:`mancal.loop.plant.position_selector`).
    stop_at_contact : bool
        End a trajectory after the sample in which a bearing reaches the gap.
    store : {"grid", "summary"}
        Keep every output point (``(K, batch, .)`` arrays), or only the maxima, events and
        final states (for large batches: 1000 states over 0.1 s are 0.9 GB on the grid).
    compiled : bool, optional
        Nonlinear model: compile the sample function to C (default: when a C compiler is found
        and the run has at least 3000 samples x trajectories, where the compilation, about a
        second, pays; shorter runs and a failing compiler use CasADi's virtual machine, the same
        numbers to rounding; ``True`` compiles when prepared and requires it to succeed,
        ``False`` uses the virtual machine).
    cache_dir : path, optional
        Keep the compiled library there (reused across runs and processes, keyed by a hash of
        its C source); default a temporary directory per call (compilation takes seconds).
    magnus_steps : int
        LTP model: Magnus steps per output interval (:func:`mancal.loop.periodic.periodic_transitions`).
    steps : int, optional
        Nonlinear model: integration steps per sample, a divisor of ``substeps`` (default
        ``substeps``); the output points inside a step come from the quintic Hermite interpolant.
        Measured on the prototype's PD2p (4 output points): ``steps=2`` is 1.7x faster with a
        deviation of ``1e-7`` (settled controller) but ``3e-5`` after the zero-state derivative
        kick; the default stays at ``1e-9``.
    t0 : float
        Start on the model's clock (s): the phase of the ripple (LTP) and of the rotor
        (nonlinear) the loop starts at; the outputs' times count from the start. No effect
        on the LTI model but through an unbalance's phase.
    unbalance, speed : Unbalance or SynchronousForcing, float, optional
        A rotor unbalance at ``speed`` (rad/s, default the rotor's own), its force added to the
        plant on every model as the reference adds it (module docstring).

    Returns
    -------
    RealisticBatch
        Times (s, shape (K,)), per trajectory the states, held commands and coil currents
        (A) and sensor outputs (``None`` with ``store="summary"``), the samples, the largest
        ``|u|`` (A) and bearing displacement (m), the events and the final states.

    Raises
    ------
    ArgumentError
        An unknown model or store; a model the system lacks; ``X0`` of the wrong shape or not
        finite; a non-positive or too short ``t_end``; a controller that is not sampled or does
        not fit the plant; bad ``substeps``, ``controller_init``, ``compiled``; a bad unbalance
        or speed.
    ResourceError
        ``compiled=True`` without a C compiler, or the compilation failed.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import simulate_realistic_batch
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> res = simulate_realistic_batch("prototype", ctl, 1e-4 * np.eye(8)[0], 0.004, model="ltp")
    >>> res.model, res.events[0][0].kind     # zero controller state: the derivative kicks
    ('ltp', 'current')
    """
    loop = FastRealisticLoop(system, controller, model=model, substeps=substeps, positions=positions,
                             compiled=compiled, cache_dir=cache_dir, magnus_steps=magnus_steps, steps=steps,
                             unbalance=unbalance, speed=speed)
    return loop.simulate(X0, t_end, controller_init=controller_init, sensors_settled=sensors_settled, noise=noise,
                         seed=seed, stop_at_contact=stop_at_contact, store=store, t0=t0)
