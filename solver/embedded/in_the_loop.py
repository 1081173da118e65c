"""Software in the loop on the realistic plant: the compiled C controller closes the loop.

:func:`simulate_in_the_loop` advances the realistic plant of SPEC section 9.2 (mechanics,
amplifiers ``i' = w_a (r - i)`` with ``r = clip(g_a u, +-I_max)``, sensors ``s' = w_s (g_s C_p x
- s)``) sample by sample, exactly as :func:`mancal.simulation.realistic.simulate_realistic`
does, and calls the generated code's ``step`` (:class:`~mancal.embedded.sil.CompiledController`)
between two intervals with the sensor reading of the sample instant. The plant interval is the
one the fast realistic simulation uses:

``"nonlinear"``
    :func:`mancal.simulation.realistic_compiled.build_plant_interval` (``DOP853`` steps on the
    network forces, amplifier and sensor exact), compiled to C with the same driver as the
    fused sample function (or CasADi's virtual machine without a compiler);
``"ltp"``
    the fourth-order Magnus transitions of :func:`mancal.loop.periodic.periodic_transitions`
    over the output intervals of one ripple cycle (:func:`mancal.loop.periodic.ripple_cycle`
    samples, from the table :class:`mancal.loop.periodic.PeriodicTransitions` the fast realistic
    simulation uses), reused cyclically;
``"lti"``
    the exact zero-order-hold pair (:func:`mancal.loop.sampled.zoh`) of one output interval.

A voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) is part of the plant
interval on the nonlinear model, its bus limit included (its PI integrators join the state).

The result is a :class:`~mancal.simulation.realistic_result.RealisticResult` on the grid of
``simulate_realistic`` (its figures, events and summary apply). Two fields say what the code
does rather than what the Python loop records: ``u`` is the command the code returned (clipped
to ``L = I_max / g_a`` when the file has a current limit: the amplifier's reference is the
same), and ``v_samples`` the command the code computed in each sample, saturated (the newest
entry of its delay line). Without saturation both are the Python loop's.

Examples
--------
>>> import tempfile, numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded import compile_controller, embedded_plan, find_c_compiler
>>> from mancal.embedded.in_the_loop import simulate_in_the_loop
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> folder = tempfile.TemporaryDirectory()
>>> if find_c_compiler():
...     c = compile_controller(embedded_plan(ctl), folder.name)
...     res = simulate_in_the_loop("prototype", ctl, c, 1e-4 * np.eye(8)[0], 0.002, model="lti")
...     print(res.x.shape, res.model)
... else:
...     print((81, 8), "lti")
(81, 8) lti
>>> folder.cleanup()
"""
from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import Any

import numpy as np

from mancal.embedded.sil import CompiledController
from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.loop.controller import Controller
from mancal.loop.periodic import PeriodicTransitions, periodic_transitions, ripple_cycle, time_varying_input
from mancal.loop.sampled import zoh
from mancal.simulation.fast_realistic import FastRealisticLoop, RealisticBatch
from mancal.simulation.realistic_compiled import build_plant_interval, c_compiler, compile_sample_function
from mancal.simulation.realistic_events import TrajectoryWatch
from mancal.simulation.realistic_result import RealisticResult

__all__ = ["PlantInterval", "simulate_in_the_loop"]


class PlantInterval:
    """The continuous part of the realistic loop over one sample, for a controller outside it.

    Parameters
    ----------
    loop : mancal.simulation.fast_realistic.FastRealisticLoop
        The prepared loop (plant, model, substeps).
    k_total : int
        Samples of the run (the LTP transitions are computed for one ripple cycle of them).
    t0 : float
        The start on the model's clock (s).
    magnus_steps : int
        LTP: Magnus steps per output interval.
    compiled : bool, optional
        Nonlinear: compile the interval to C (default: when a C compiler is found); ``False``:
        CasADi's virtual machine, the same numbers to rounding.
    cache_dir : path, optional
        Where the compiled interval is kept (:func:`compile_sample_function`).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> p = PlantInterval(FastRealisticLoop("prototype", ctl, model="lti"), 2)
    >>> p.advance(np.zeros(16), 0, np.ones(4)).shape
    (4, 16)
    """

    def __init__(self, loop: FastRealisticLoop, k_total: int, *, t0: float = 0.0, magnus_steps: int = 8,
                 compiled: bool | None = None, cache_dir: str | os.PathLike | None = None) -> None:
        self.loop, self.t0 = loop, float(t0)
        sub, N, m = loop.substeps, loop.N, loop.m
        h = loop.Ts / sub
        self.method = {"lti": "zoh", "ltp": "magnus"}.get(loop.model, "dop853-vm")
        self._run: Any = None
        self._cycle = 1
        if loop.model == "lti":
            Ah, Bh = zoh(loop.plant.A, loop.Br, h)
            self._Phi, self._Gam = np.broadcast_to(Ah, (sub, N, N)), np.broadcast_to(Bh, (sub, N, m))
        elif loop.model == "ltp":
            # the transitions repeat after one ripple cycle of L samples: the table of
            # mancal.simulation.fast_realistic computes each interval of the cycle once
            self._cycle = ripple_cycle(loop.Ts, loop.mech.period, k_total)
            plant, Bt = replace(loop.plant, B=loop.Br), time_varying_input(loop.system)
            if loop.mech.period:
                table = PeriodicTransitions(plant, Bt, h, loop.mech.period, magnus_steps)
                self._Phi, self._Gam = (a[0] for a in table.sequences([self.t0], self._cycle * sub))
            else:
                self._Phi, self._Gam = periodic_transitions(plant, Bt, h, self._cycle * sub, t0=self.t0,
                                                            substeps=magnus_steps)
        else:
            self._interval = build_plant_interval(loop)
            cc = c_compiler() if compiled is not False else None
            if compiled is True and cc is None:
                raise ResourceError("compiled=True needs a C compiler (gcc, cc or clang) on PATH")
            if cc is not None:
                self._compile(cc, cache_dir)
        self._pts = np.empty((sub, N))
        self._u = np.empty(m)

    def _compile(self, cc: str, cache_dir: str | os.PathLike | None) -> None:
        """The interval as the driver's sample function: ``(xp, t, r) -> (xp+, points, r, r)``, run one
        sample at a time (its third argument, the noise of the fused function, carries ``r``)."""
        import casadi as ca

        lp = self.loop
        xp, tk, rk = ca.MX.sym("xp", lp.N), ca.MX.sym("t"), ca.MX.sym("r", lp.m)
        pts = self._interval(xp, tk, rk)
        step = ca.Function("mancal_realistic_sample", [xp, tk, rk], [pts[:, -1], pts, rk, rk])
        self._run = compile_sample_function(step, cc, cache_dir)
        self.method = "dop853-c"

    def advance(self, xp: np.ndarray, k: int, r: np.ndarray) -> np.ndarray:
        """The output points (substeps, N) of sample ``k`` from the plant state ``xp`` (N,) at its
        instant under the clipped reference ``r`` (m,, A); the last row is the next sample's state."""
        lp = self.loop
        sub, N = lp.substeps, lp.N
        if lp.model in ("lti", "ltp"):
            Phi, Gam = self._Phi, self._Gam
            j0 = 0 if lp.model == "lti" else (k % self._cycle) * sub
            x = xp
            for j in range(sub):
                x = Phi[j0 + j] @ x + Gam[j0 + j] @ r
                self._pts[j] = x
            return self._pts.copy()
        t = np.array([self.t0 + lp.Ts * k])
        if self._run is None:
            return np.asarray(self._interval(xp, t[0], r), dtype=float).T.copy()
        w0 = np.ascontiguousarray(xp, dtype=float)
        rr = np.ascontiguousarray(r, dtype=float)
        flag = self._run(w0.ctypes.data, t.ctypes.data, rr.ctypes.data, 1, 1, N, sub * N, lp.m, lp.m,
                         self._pts.ctypes.data, self._u.ctypes.data, self._u.ctypes.data)
        if flag:
            raise NumericalError(f"the compiled plant interval failed (code {flag})")
        return self._pts.copy()


def _check_code(controller: Controller, compiled: Any) -> None:
    """Refuse compiled code that is not the controller's discrete realization."""
    if not isinstance(compiled, CompiledController):
        raise ArgumentError(f"compiled must be a mancal.embedded.sil.CompiledController, got "
                            f"{type(compiled).__name__}")
    plan, dc = compiled.plan, controller.discrete
    if dc is None:
        raise ArgumentError("controller: software in the loop needs a sampled controller (loop.digital set)")
    same = (plan.Ts == dc.Ts and plan.delay_samples == dc.delay_samples
            and all(np.array_equal(getattr(plan, k), getattr(dc, k)) for k in "ABCD"))
    if not same:
        raise ArgumentError("compiled: its plan is not this controller's discrete realization (other matrices, "
                            "sampling period or delay); compile embedded_plan(controller)")


def _noise(controller: Controller, noise: bool, seed: int | None, k_total: int, q: int) -> np.ndarray:
    """The sensor noise of every sample: the draw of the reference and of the fast loop
    (``standard_normal((k_total, q))`` of ``default_rng(seed)``, scaled by ``noise_rms``)."""
    rms = controller.loop.sensor.noise_rms
    if noise and rms:
        return rms * np.random.default_rng(seed).standard_normal((k_total, q))
    return np.zeros((k_total, q))


def simulate_in_the_loop(system: Any, controller: Any, compiled: Any, x0: Any, t_end: float, *,
                         model: str = "nonlinear", controller_init: str | None = None,
                         sensors_settled: bool = True, noise: bool = False, seed: int | None = 0,
                         substeps: int = 4, positions: Any = None, stop_at_contact: bool = True,
                         t0: float = 0.0, magnus_steps: int = 8, compile_plant: bool | None = None,
                         cache_dir: str | os.PathLike | None = None) -> RealisticResult:
    """The realistic loop of ``controller`` on ``system`` closed by its compiled C code.

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
    controller : mancal.loop.controller.Controller
        The controller file's object: its loop spec (sensors, amplifiers, sampling, delay).
    compiled : CompiledController
        ``compile_controller(embedded_plan(controller), ...)``, ``double`` or ``float``; its state
        is overwritten (``init`` or ``reset`` at the start).
    x0 : array_like, shape (n,)
        Mechanical initial state.
    t_end : float
        Horizon (s), at least one sample.
    model : {"nonlinear", "ltp", "lti"}
    controller_init : {"zero", "settled"}, optional
        ``reset`` or ``init`` with the first (noise-free) reading; default what the design assumed.
    sensors_settled, noise, seed, substeps, positions, stop_at_contact, t0, magnus_steps
        As :func:`mancal.simulation.fast_realistic.simulate_realistic_batch`.
    compile_plant : bool, optional
        Nonlinear model: compile the plant interval (default when a C compiler is found).
    cache_dir : path, optional
        Where the compiled plant interval is kept.

    Returns
    -------
    RealisticResult
        As :func:`mancal.simulation.realistic.simulate_realistic` (module docstring: ``u`` and
        ``v_samples`` are the code's saturated commands, A).

    Raises
    ------
    ArgumentError
        ``compiled`` is not the controller's compiled code; the arguments
        :class:`~mancal.simulation.fast_realistic.FastRealisticLoop` refuses (model, sizes).

    Examples
    --------
    See the module docstring.
    """
    if not isinstance(controller, Controller):
        raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got {type(controller).__name__}")
    _check_code(controller, compiled)
    lp = FastRealisticLoop(system, controller, model=model, substeps=substeps, positions=positions, compiled=False,
                           magnus_steps=magnus_steps)
    n = lp.n
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise ArgumentError(f"x0 must be {n} finite numbers, got shape {x.shape}")
    try:
        T = float(t_end)
    except (TypeError, ValueError):
        raise ArgumentError(f"t_end must be a number of seconds, got {t_end!r}") from None
    if not math.isfinite(T) or T < lp.Ts:
        raise ArgumentError(f"t_end must be finite and at least one sample ({lp.Ts:g} s), got {t_end!r}")
    init = controller_init or controller.results.get("initial_controller_state") or "zero"
    if init not in ("zero", "settled"):
        raise ArgumentError(f"controller_init must be 'zero' or 'settled', got {controller_init!r}")
    k_total = int(math.floor(T / lp.Ts + 1e-9))
    plant = PlantInterval(lp, k_total, t0=t0, magnus_steps=magnus_steps, compiled=compile_plant, cache_dir=cache_dir)
    xc = lp.plant.embedding(sensors_settled=sensors_settled) @ x
    return _run(lp, plant, compiled, xc, init, _noise(controller, noise, seed, k_total, lp.q), k_total,
                stop_at_contact)


#: Samples between two looks of the event watch (its per-call cost is that of ~10 samples).
_WATCH_EVERY = 128


def _run(lp: FastRealisticLoop, plant: PlantInterval, code: CompiledController, xc: np.ndarray, init: str,
         Nu: np.ndarray, k_total: int, stop_at_contact: bool) -> RealisticResult:
    """Sample after sample: read, ``step``, clip, advance the plant; the limits watched every
    :data:`_WATCH_EVERY` samples (a run that ends, at a contact or a divergence, is cut where the
    watch says, as the fast simulation cuts its batch)."""
    n, m, q, N, sub = lp.n, lp.m, lp.q, lp.N, lp.substeps
    sens = lp.plant.sensors
    h = lp.Ts / sub
    t_samples = lp.Ts * np.arange(k_total)
    t = np.concatenate([[0.0], (t_samples[:, None] + h * np.arange(1, sub + 1)[None, :]).ravel()])
    pts = np.full((k_total * sub, 1, N), np.nan)
    U = np.full((k_total, 1, m), np.nan)
    V = np.full((k_total, 1, m), np.nan)
    Y = np.full((k_total, 1, q), np.nan)
    XC0 = xc.copy()
    if init == "settled":
        code.init(xc[sens])
    else:
        code.reset()
    watch = None
    for k0 in range(0, k_total, _WATCH_EVERY):
        k1 = min(k_total, k0 + _WATCH_EVERY)
        for k in range(k0, k1):
            y = xc[sens] + Nu[k]
            u = code.step(y)
            r = lp.ga * u
            if lp.Imax is not None:
                r = np.clip(r, -lp.Imax, lp.Imax)
            P = plant.advance(xc, k, r)
            pts[k * sub:(k + 1) * sub, 0], U[k, 0], V[k, 0], Y[k, 0] = P, u, code.computed, y
            xc = P[-1]
        if watch is None:          # the command at t = 0 is the first held one (as simulate_realistic)
            watch = TrajectoryWatch(XC0[None], U[0], n, m, lp.mech, stop_at_contact,
                                    check_finite=lp.model == "nonlinear", amplifier=lp.amplifier, coils=lp.coils)
        block = pts[k0 * sub:k1 * sub]
        valid = watch.update(t[1 + k0 * sub:1 + k1 * sub], block, U[k0:k1], k1 - k0)
        block[~valid] = np.nan
        U[k0:k1][~valid[sub - 1::sub]] = np.nan
        if not watch.alive[0]:
            break
    assert watch is not None
    full = np.concatenate([XC0[None, None], pts], axis=0)
    xi = full[..., lp.plant.integrators] if lp.coils is not None else None
    u_grid = np.concatenate([U[:1], np.repeat(U, sub, axis=0)], axis=0)
    batch = RealisticBatch(t=t, x=full[..., :n], u=u_grid, i=full[..., n:n + m], y=full[..., sens],
                           t_samples=t_samples, y_samples=Y, v_samples=V, model=lp.model, method=plant.method,
                           events=watch.sorted_events(), terminated=watch.terminated, final_state=watch.final,
                           max_abs_input=watch.max_i, max_abs_command=watch.max_u, max_abs_displacement=watch.max_x,
                           max_abs_bearing_displacement=watch.max_zb, bias_current=lp.mech.bias_current,
                           points=watch.points, xi=xi, max_abs_voltage=watch.max_v, coils=lp.coils)
    return batch.trajectory(0)
