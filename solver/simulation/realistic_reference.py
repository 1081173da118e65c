"""The reference simulation of the realistic loop, one trajectory at a time from Python.

The loop of :mod:`mancal.simulation.realistic`, integrated the plain way: on the LTI model
the continuous part (plant, amplifiers, sensors; linear even with the clipping, which acts on
the held reference) is advanced exactly by the matrix exponential on ``substeps`` points of
each sample; on the LTP and nonlinear models SciPy's ``DOP853`` integrates each sample
interval (with ``t_eval`` at the same points). A continuous controller (``loop.digital is
None``) is integrated with the plant, exactly by the matrix exponential of the closed loop on
the LTI model without a current limit.

With a voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) the coil
currents and PI integrators are integrated with the plant (``L i' = v - R i - k_e z_b'``,
``v`` clipped to the bus headroom with back-calculation anti-windup,
:meth:`mancal.loop.plant.CoilFigures.rates`); the exact LTI steps hold without a bus limit
(the loop is linear then), ``DOP853`` integrates it with one.

This is the check of :func:`mancal.simulation.fast_realistic.simulate_realistic_batch` (the
path :func:`~mancal.simulation.realistic.simulate_realistic` takes for a sampled
controller): an independent formulation (adaptive Runge-Kutta with error control against
the Magnus products and the compiled fixed-step scheme), about a hundred times slower. For a
continuous controller it is the simulation. Events and figures come from the same
:class:`~mancal.simulation.realistic_events.TrajectoryWatch` as the fast path.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.simulation.realistic_reference import simulate_realistic_reference
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> res = simulate_realistic_reference("prototype", ctl, 1e-4 * np.eye(8)[0], 0.002, model="ltp")
>>> res.t.shape, res.events[0].kind
((81,), 'current')
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.controller import Controller, settled_state
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import zoh
from mancal.model.systems import load_system
from mancal.model.unbalance import SynchronousForcing, resolve_forcing
from mancal.simulation.mechanics import MODELS, Mechanics, mechanical_rhs, plant_mechanics
from mancal.simulation.realistic_events import TrajectoryWatch
from mancal.simulation.realistic_result import RealisticResult, assemble_result

__all__ = ["simulate_realistic_reference"]


@dataclass(frozen=True, eq=False)
class _Loop:
    """What one reference run needs: the plant, its models, the loop elements, tolerances."""

    controller: Any
    plant: Any
    mech: Mechanics
    model: str
    f_cont: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    Br: np.ndarray
    xc0: np.ndarray
    atol: np.ndarray
    rtol: float
    controller_init: str
    wa: float
    ga: float
    Imax: float | None
    forcing: SynchronousForcing | None = None
    coils: Any = None

    @property
    def linear(self) -> bool:
        """Whether the continuous part is linear in the state and the reference (no bus limit)."""
        return self.coils is None or self.coils.headroom is None


def _setup(system: Any, controller: Any, x0: Any, model: str, controller_init: str | None, sensors_settled: bool,
           positions: Any, rtol: float, atol_scale: float, unbalance: Any = None, speed: float | None = None) -> _Loop:
    if model not in MODELS:
        raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    if not isinstance(controller, Controller):
        raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got {type(controller).__name__}")
    if controller_init is None:
        controller_init = controller.results.get("initial_controller_state") or "zero"
    if controller_init not in ("zero", "settled"):
        raise ArgumentError(f"controller_init must be 'zero' or 'settled', got {controller_init!r}")
    system = load_system(system)
    loop = controller.loop
    plant = realistic_plant(system, loop, positions=positions)
    n, m, q = plant.n, plant.m, plant.q
    if controller.m != m or controller.q != q:
        raise ArgumentError(f"the controller maps {controller.q} sensor readings to {controller.m} inputs; system "
                            f"{system.name!r} has {q} sensors and {m} inputs")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise ArgumentError(f"x0 must be {n} finite numbers, got shape {x0.shape}")
    mech = plant_mechanics(system)
    f_mech = mechanical_rhs(mech, model, system.name)
    forcing = resolve_forcing(system, unbalance, speed)
    wa, ws, gs = -loop.amplifier.pole, -loop.sensor.pole, loop.sensor.gain
    Cp = plant.positions
    coils = plant.coils
    sens, integ = plant.sensors, plant.integrators
    E = None if coils is None else coils.emf

    def f_cont(t: float, xc: np.ndarray, r: np.ndarray) -> np.ndarray:
        x, i, s = xc[:n], xc[n:n + m], xc[sens]
        if coils is None:
            di, dxi = wa * (r - i), np.zeros(0)
        else:
            di, dxi = coils.rates(r, i, xc[integ], None if E is None else E @ x)[1:]
        dx = f_mech(t, x, i) if forcing is None else f_mech(t, x, i) + forcing.at(t)
        return np.concatenate([dx, di, ws * (gs * (Cp @ x) - s), dxi])

    # the continuous part with the current reference r as input (exact for the LTI model)
    Br = plant.B / float(loop.amplifier.gain)
    pos_scale = max(float(np.max(np.abs(x0[: n // 2]))) if n >= 2 else 0.0, 1e-4)
    wmax = float(np.max(np.abs(np.linalg.eigvals(plant.A)))) or 1.0
    i_scale = mech.bias_current if mech.bias_current is not None else 1.0
    scale = np.concatenate([np.full(n // 2, pos_scale), np.full(n - n // 2, pos_scale * wmax),
                            np.full(m, i_scale), np.full(q, pos_scale * gs),
                            np.full(plant.N - n - m - q, i_scale / wa)])      # integrators: A s
    return _Loop(controller, plant, mech, model, f_cont, Br, plant.embed(x0, sensors_settled=sensors_settled),
                 atol_scale * scale, rtol, controller_init, wa, float(loop.amplifier.gain),
                 loop.amplifier.current_limit, forcing, coils)


def _reference(lp: _Loop, u: np.ndarray) -> np.ndarray:
    r = lp.ga * u
    return np.clip(r, -lp.Imax, lp.Imax) if lp.Imax is not None else r


def simulate_realistic_reference(system: Any, controller: Any, x0: Any, t_end: float, *, model: str = "lti",
                                 controller_init: str | None = None, sensors_settled: bool = True,
                                 noise: bool = False, seed: int | None = 0, substeps: int = 4,
                                 output_step: float | None = None, positions: Any = None, rtol: float = 1e-9,
                                 atol_scale: float = 1e-9, method: str = "auto",
                                 stop_at_contact: bool = True, unbalance: Any = None,
                                 speed: float | None = None) -> RealisticResult:
    """Simulate the realistic loop the reference way (module docstring).

    Parameters
    ----------
    system, controller, x0, t_end, model, controller_init
        The plant, the controller and its loop, the mechanical initial state, the horizon
        (s), the model and the initial controller state, as
        :func:`mancal.simulation.realistic.simulate_realistic` takes them.
    sensors_settled, noise, seed, substeps, positions, stop_at_contact
        As :func:`mancal.simulation.realistic.simulate_realistic`.
    output_step : float, optional
        Output spacing for a continuous controller (default ``1e-5`` s).
    rtol, atol_scale : float
        ``DOP853`` tolerances; the absolute tolerance of each state is ``atol_scale`` times
        its scale: ``max(|x0|, 1e-4 m)`` for the positions and sensors, that times the largest
        eigenvalue modulus of the plant for the velocities, ``I_0`` (or 1 A) for the currents.
    method : {"auto", "ode"}
        ``"ode"`` forces ``DOP853`` on the LTI model too (a check of the exact LTI steps).
    unbalance : Unbalance or SynchronousForcing, optional
        A rotor unbalance at ``speed`` (default the rotor's own): its force ``B_d F(t)`` is
        added to the mechanical plant on every model
        (:func:`mancal.model.unbalance.resolve_forcing`). The exact LTI steps of a sampled
        controller take it exactly (its two-state exosystem appended); a continuous controller
        is then integrated by ``DOP853``.
    speed : float, optional
        The unbalance's spin speed (rad/s).

    Returns
    -------
    RealisticResult
        As :func:`mancal.simulation.realistic.simulate_realistic` returns it: times (s),
        states, applied commands and coil currents (A), sensor outputs, samples and events.

    Raises
    ------
    ArgumentError
        An unknown model or method; a model the system lacks; ``x0`` of the wrong size; a
        controller whose sizes do not fit the plant; noise with a continuous controller.
    NumericalError
        ``DOP853`` failed away from a contact.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import controller_from_gain
    >>> from mancal.simulation.realistic_reference import simulate_realistic_reference
    >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
    >>> simulate_realistic_reference("academic", ctl, [1e-4, 0, 0, 0], 0.002, method="ode").x.shape
    (81, 4)
    """
    if method not in ("auto", "ode"):
        raise ArgumentError(f"method must be 'auto' or 'ode', got {method!r}")
    T = float(t_end)
    if not math.isfinite(T) or T <= 0:
        raise ArgumentError(f"t_end must be finite and > 0 (s), got {t_end!r}")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
    lp = _setup(system, controller, x0, model, controller_init, sensors_settled, positions, rtol, atol_scale,
                unbalance, speed)
    if controller.loop.digital is None:
        if noise:
            raise ArgumentError("noise applies to a sampled controller (the loop has no digital part)")
        return _continuous(lp, T, method, output_step, stop_at_contact)
    return _sampled(lp, T, int(substeps), method, noise, seed, stop_at_contact)


def _sample_ode(lp: _Loop, xc: np.ndarray, rk: np.ndarray, tk: float, Ts: float,
                tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """``DOP853`` over one sample: ``(times, points, failed)``; at a failure the points up to the
    last finite state (the nonlinear forces blow up as a gap closes: the caller decides whether
    that is a contact)."""
    from scipy.integrate import solve_ivp  # loaded on use: ~0.1 s of start-up

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        return lp.f_cont(t, s, rk)

    sol = solve_ivp(rhs, (tk, tk + Ts), xc, method="DOP853", t_eval=tt, rtol=lp.rtol, atol=lp.atol)
    if sol.status == 0 and sol.y.shape[1] == tt.size and np.all(np.isfinite(sol.y)):
        return tt, sol.y.T, False
    dense = solve_ivp(rhs, (tk, tk + Ts), xc, method="DOP853", dense_output=True, rtol=lp.rtol, atol=lp.atol)
    if dense.sol is None or dense.t.size <= 1:
        return tt[:0], np.empty((0, xc.size)), True
    t_ok = dense.t[np.all(np.isfinite(dense.y), axis=0)]
    tt_ok = np.concatenate([tt[tt < t_ok[-1]], t_ok[-1:]])
    return tt_ok, dense.sol(tt_ok).T, True


def _sampled(lp: _Loop, T: float, substeps: int, method: str, noise: bool, seed: int | None,
             stop_at_contact: bool) -> RealisticResult:
    plant, mech, ctl = lp.plant, lp.mech, lp.controller
    n, m, q, N = plant.n, plant.m, plant.q, plant.N
    dig, dc = ctl.loop.digital, ctl.discrete
    Ts, d = dig.Ts, dig.delay_samples
    k_total = int(math.floor(T / Ts + 1e-9))
    if k_total < 1:
        raise ArgumentError(f"t_end = {T:g} s is shorter than one sample ({Ts:g} s)")
    h = Ts / substeps
    exact = lp.model == "lti" and method == "auto" and lp.linear
    if exact:
        Ah, Bh = _exact_step(lp, h)
    rng = np.random.default_rng(seed)
    noise_rms = ctl.loop.sensor.noise_rms if noise else 0.0
    xc = lp.xc0.copy()
    sens = plant.sensors
    z = np.zeros(dc.nk) if lp.controller_init == "zero" else settled_state(dc.A, dc.B, xc[sens], True)
    line = [np.zeros(m) for _ in range(d)]        # commands on their way (oldest first)
    T_out, X_out, U_out = [np.zeros(1)], [xc[None, :]], []
    ts_list, ys_list, vs_list = [], [], []
    watch = None
    terminated = False
    for k in range(k_total):
        tk = k * Ts
        yk = xc[sens] + (noise_rms * rng.standard_normal(q) if noise_rms else 0.0)
        vk = dc.C @ z + dc.D @ yk
        z = dc.A @ z + dc.B @ yk
        line.append(vk)
        uk = line.pop(0)
        ts_list.append(tk)
        ys_list.append(yk)
        vs_list.append(vk)
        rk = _reference(lp, uk)
        if watch is None:           # the command at t = 0 is the first held one
            watch = TrajectoryWatch(lp.xc0[None, :], uk[None, :], n, m, mech, stop_at_contact, check_finite=False,
                                    amplifier=None if lp.coils is not None else (lp.wa, lp.ga, lp.Imax),
                                    coils=lp.coils)
        tt = tk + h * np.arange(1, substeps + 1)
        failed = False
        if exact:
            pts = np.empty((substeps, N))
            for j in range(substeps):
                if lp.forcing is None:
                    xc = Ah @ xc + Bh @ rk
                else:       # the exosystem's state taken at the step's start: no drift over a long run
                    xc = Ah @ np.concatenate([xc, lp.forcing.exo_state(tk + j * h)]) + Bh @ rk
                pts[j] = xc
        else:
            tt, pts, failed = _sample_ode(lp, xc, rk, tk, Ts, tt)
            if failed and tt.size and np.all(np.isfinite(pts)):
                # a failure is a contact if the points up to it reach the gap
                watch.update(tt, pts[:, None, :], np.repeat(uk[None, None, :], tt.size, axis=0), tt.size)
                failed = not watch.terminated[0]
                terminated = not failed
            if failed:
                raise NumericalError(f"the {lp.model} model could not be integrated over the sample at "
                                     f"t = {tk:.6g} s")
            xc = pts[-1].copy()
        T_out.append(tt)
        X_out.append(pts)
        U_out.append(np.repeat(uk[None, :], tt.size, axis=0))
        if terminated:
            break
        watch.update(tt, pts[:, None, :], uk[None, None, :], 1)
        if watch.terminated[0]:
            terminated = True
            break
    assert watch is not None
    U = np.concatenate([U_out[0][:1]] + U_out)          # the command at t = 0 is the first held one
    return assemble_result(np.concatenate(T_out), np.concatenate(X_out), U, n, m, q, np.array(ts_list),
                           np.array(ys_list), np.array(vs_list), lp.model, watch.events[0], terminated, mech,
                           lp.coils, None if watch.max_v is None else watch.max_v[0])


def _exact_step(lp: _Loop, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact LTI step over ``h``: ``(N, N)``, ``(N, m)``; with a forcing ``(N, N + 2)`` on ``[xc; w]``."""
    A, N = lp.plant.A, lp.plant.N
    if lp.forcing is None:
        return zoh(A, lp.Br, h)
    Ah, Bh = zoh(lp.forcing.augment(A), np.vstack([lp.Br, np.zeros((2, lp.Br.shape[1]))]), h)
    return Ah[:N], Bh[:N]


def _continuous(lp: _Loop, T: float, method: str, output_step: float | None,
                stop_at_contact: bool) -> RealisticResult:
    from scipy.integrate import solve_ivp  # loaded on use: ~0.1 s of start-up

    ctl, plant = lp.controller, lp.plant
    A, B, C, D = ctl.A, ctl.B, ctl.C, ctl.D
    n, m, q, N = plant.n, plant.m, plant.q, plant.N
    nk = A.shape[0]
    step = 1e-5 if output_step is None else float(output_step)
    if not math.isfinite(step) or step <= 0:
        raise ArgumentError(f"output_step must be finite and > 0 (s), got {output_step!r}")
    npts = int(math.ceil(T / step)) + 1
    t = np.linspace(0.0, T, npts)
    xc0 = lp.xc0
    sens = plant.sensors
    z0 = np.zeros(nk) if lp.controller_init == "zero" else settled_state(A, B, xc0[sens], False)
    w0 = np.concatenate([xc0, z0])
    if lp.model == "lti" and method == "auto" and lp.Imax is None and lp.forcing is None and lp.linear:
        # no clipping: the closed loop is linear; exact on the output grid
        Acl = np.zeros((N + nk, N + nk))
        Acl[:N, :N] = plant.A + lp.Br @ (lp.ga * D) @ plant.C
        Acl[:N, N:] = lp.Br @ (lp.ga * C)
        Acl[N:, :N] = B @ plant.C
        Acl[N:, N:] = A
        E = scipy.linalg.expm(Acl * (t[1] - t[0]))
        W = np.empty((npts, N + nk))
        W[0] = w0
        for k in range(1, npts):
            W[k] = E @ W[k - 1]
    else:
        def f(tt: float, w: np.ndarray) -> np.ndarray:
            xc, zc = w[:N], w[N:]
            y = xc[sens]
            return np.concatenate([lp.f_cont(tt, xc, _reference(lp, C @ zc + D @ y)), A @ zc + B @ y])

        scale_z = np.full(nk, float(np.max(lp.atol)))
        sol = solve_ivp(f, (0.0, T), w0, method="DOP853", t_eval=t, rtol=lp.rtol,
                        atol=np.concatenate([lp.atol, scale_z]))
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            raise NumericalError(f"the {lp.model} model with the continuous controller could not be integrated "
                                 f"({sol.message})")
        W, t = sol.y.T, sol.t
    X = W[:, :N]
    U = (W[:, N:] @ C.T) + X[:, sens] @ D.T
    # every output point its own "sample" (no held reference: the current crossings interpolate)
    watch = TrajectoryWatch(X[:1], U[:1], n, m, lp.mech, stop_at_contact, check_finite=False, coils=lp.coils)
    valid = watch.update(t[1:], X[1:, None, :], U[1:, None, :], t.size - 1)
    keep = 1 + int(np.sum(valid[:, 0]))
    t, X, U = t[:keep], X[:keep], U[:keep]
    return assemble_result(t, X, U, n, m, q, t, X[:, sens], U, lp.model, watch.events[0],
                           bool(watch.terminated[0]), lp.mech, lp.coils,
                           None if watch.max_v is None else watch.max_v[0])
