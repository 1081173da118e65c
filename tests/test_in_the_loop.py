"""Software in the loop on the realistic plant (mancal.embedded.in_the_loop).

The compiled C of proto-pd, loaded from a controller file the test writes, closes the
prototype's realistic loop on the nonlinear, LTP and LTI models; the response is compared with
the Python loop (simulate_realistic) at every output point. In float the difference is bounded
by the sampled closed loop's response to the code's local rounding errors (``_float_bound``).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mancal.embedded import compile_controller, embedded_plan, find_c_compiler, read_plan
from mancal.embedded.in_the_loop import PlantInterval, simulate_in_the_loop
from mancal.errors import ArgumentError
from mancal.loop.augment import pid
from mancal.loop.controller import Controller, controller_from_parametrization, load_controller, settled_state
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.notch import notch_controller
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import zoh
from mancal.model.systems import load_system
from mancal.simulation.fast_realistic import FastRealisticLoop, simulate_realistic_batch
from mancal.simulation.realistic import simulate_realistic
from mancal.synthesis.spec_design import design_from_spec

pytestmark = pytest.mark.skipif(find_c_compiler() is None, reason="no C compiler (gcc, cc, clang) on PATH")

X0 = 1e-4 * np.eye(8)[0]
T_END = 0.03


@pytest.fixture(scope="module")
def pd_file(tmp_path_factory):
    """proto-pd designed from the shipped spec, written to a controller file."""
    return design_from_spec("proto-pd").controller.write(tmp_path_factory.mktemp("pd") / "proto-pd.json")


@pytest.fixture(scope="module")
def pd(pd_file):
    return load_controller(pd_file)


def _limited(ctl: Controller, limit: float) -> Controller:
    amp = dataclasses.replace(ctl.loop.amplifier, current_limit=limit)
    return dataclasses.replace(ctl, loop=dataclasses.replace(ctl.loop, amplifier=amp))


@pytest.fixture(scope="module")
def saturated(pd):
    """proto-pd with a current limit at half the nonlinear response's peak command."""
    peak = float(np.max(np.abs(simulate_realistic("prototype", pd, X0, T_END, model="nonlinear").u)))
    return _limited(pd, 0.5 * peak)


def _compare(res, ref, limit: float | None, tol: float = 1e-9) -> None:
    """States, currents, sensors at every output point and the commands, to ``tol`` of each range."""
    assert res.t.shape == ref.t.shape and res.model == ref.model
    for name in ("x", "i", "y"):
        a, b = getattr(res, name), getattr(ref, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=tol * float(np.max(np.abs(b))), err_msg=name)
    # simulate_realistic records the command before the amplifier's clip; the code returns it clipped
    L = np.inf if limit is None else limit
    scale = float(np.max(np.abs(ref.u)))
    np.testing.assert_allclose(res.u, np.clip(ref.u, -L, L), rtol=0, atol=tol * scale)
    np.testing.assert_allclose(res.v_samples, np.clip(ref.v_samples, -L, L), rtol=0, atol=tol * scale)
    np.testing.assert_allclose(res.y_samples, ref.y_samples, rtol=0, atol=tol * float(np.max(np.abs(ref.y))))
    assert [(e.kind, e.channel) for e in res.events] == [(e.kind, e.channel) for e in ref.events]
    for a, b in zip(res.events, ref.events):
        assert abs(a.time - b.time) <= 1e-9 * T_END


@pytest.mark.parametrize("limited", [False, True], ids=["linear", "saturated"])
def test_nonlinear_loop_reproduces_python(pd, pd_file, saturated, tmp_path, limited):
    """The nonlinear realistic loop closed by the compiled C (double) is the Python loop to 1e-9.

    The two differ only by the order of the controller's sums (C: unrolled left to right; Python:
    CasADi's dense products), a few roundoffs per sample carried by a contracting closed loop:
    measured 1e-15 of each range, so 1e-9 leaves six orders for other compilers and libraries.
    Saturated: the limit is reached, the code's clip is the amplifier's (proto-pd has no
    integrator to clamp), and the loop still settles.
    """
    ctl = saturated if limited else pd
    plan = embedded_plan(ctl) if limited else read_plan(pd_file)
    code = compile_controller(plan, tmp_path, name="pd_sil")
    res = simulate_in_the_loop("prototype", ctl, code, X0, T_END, model="nonlinear")
    ref = simulate_realistic("prototype", ctl, X0, T_END, model="nonlinear")
    limit = ctl.loop.amplifier.current_limit
    _compare(res, ref, limit)
    assert abs(res.x[-1, 0]) < 1e-2 * X0[0]                      # the settling response
    if limited:
        assert np.mean(np.abs(res.u) == limit) > 0.02            # on the limit for a part of the run
        assert float(np.max(np.abs(res.u))) <= limit


def test_contact_ends_the_run_as_in_python(pd, tmp_path):
    """A 0.3 A limit cannot hold a 2e-4 m start: the rotor reaches the 4e-4 m gap. The run ends
    after that sample, at the same point and with the same located contact as the Python loop."""
    ctl = _limited(pd, 0.3)
    code = compile_controller(embedded_plan(ctl), tmp_path, name="pd_contact")
    x0 = 2e-4 * np.eye(8)[0]
    res = simulate_in_the_loop("prototype", ctl, code, x0, T_END, model="nonlinear")
    ref = simulate_realistic("prototype", ctl, x0, T_END, model="nonlinear")
    assert res.terminated and ref.terminated and res.events[-1].kind == "contact"
    assert res.t[-1] < 0.2 * T_END
    _compare(res, ref, 0.3)


def test_sensor_noise_is_the_python_loops(pd, tmp_path):
    """With 1e-7 m of sensor noise (seeded), the code reads the same noisy samples as the Python
    loop and the responses agree to 1e-9 (the noise is a reading, not a rounding)."""
    sensor = dataclasses.replace(pd.loop.sensor, noise_rms=1e-7)
    ctl = dataclasses.replace(pd, loop=dataclasses.replace(pd.loop, sensor=sensor))
    code = compile_controller(embedded_plan(ctl), tmp_path, name="pd_noise")
    res = simulate_in_the_loop("prototype", ctl, code, X0, T_END, model="nonlinear", noise=True, seed=5)
    ref = simulate_realistic("prototype", ctl, X0, T_END, model="nonlinear", noise=True, seed=5)
    quiet = simulate_realistic("prototype", ctl, X0, T_END, model="nonlinear")
    assert float(np.max(np.abs(ref.y_samples - quiet.y_samples))) > 1e-7      # the noise is there
    _compare(res, ref, None)


@pytest.mark.parametrize("bus", [None, 92.0], ids=["unlimited", "bus-limited"])
def test_voltage_amplifier_in_the_loop(pd, tmp_path, bus):
    """A voltage amplifier (50 mH, 2 Ohm coils, PI current loop): its integrators join the plant
    interval's state. Unlimited, and with a 92 V bus (about 20 V over the prototype winding's
    72 V carrier at the bias) the voltage clips at once and the rotor reaches the gap: the same
    voltages, events and end as the Python loop, to 1e-9."""
    amp = VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bandwidth_hz=1.5e3, bus_voltage=bus)
    ctl = dataclasses.replace(pd, loop=dataclasses.replace(pd.loop, amplifier=amp))
    code = compile_controller(embedded_plan(ctl), tmp_path, name="pd_volt")
    res = simulate_in_the_loop("prototype", ctl, code, X0, T_END, model="nonlinear")
    ref = simulate_realistic("prototype", ctl, X0, T_END, model="nonlinear")
    _compare(res, ref, None)
    np.testing.assert_allclose(res.voltage, ref.voltage, rtol=0, atol=1e-9 * float(np.max(np.abs(ref.voltage))))
    np.testing.assert_allclose(res.max_abs_voltage, ref.max_abs_voltage, rtol=1e-9)
    assert res.terminated == (bus is not None) == any(e.kind == "voltage" for e in res.events)


def _rule_in_the_loop(ctl: Controller, x0: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """The embedded rule (saturation, conditional integration, delay) transcribed in NumPy from its
    statement in mancal.embedded.plan, closing the same nonlinear plant interval: the states at
    the sample instants (K + 1, n) and the applied commands (K, m)."""
    lp = FastRealisticLoop("prototype", ctl, model="nonlinear", compiled=False)
    plant = PlantInterval(lp, K)
    dc, amp = ctl.discrete, ctl.loop.amplifier
    L = amp.current_limit / amp.gain
    integ = [i for i in range(dc.nk) if np.all(np.eye(dc.nk)[i] - dc.A[i] == 0.0)]
    xc = lp.plant.embedding(sensors_settled=True) @ x0
    z = settled_state(dc.A, dc.B, xc[lp.plant.sensors])
    line = [np.zeros(ctl.m) for _ in range(dc.delay_samples)]
    X, U = [xc[:lp.n]], []
    for k in range(K):
        y = xc[lp.plant.sensors]
        v = dc.C @ z + dc.D @ y
        sat = np.clip(v, -L, L)
        zn = dc.A @ z + dc.B @ y
        for i in integ:
            if (dc.B[i] @ y) * (dc.C[:, i] @ (v - sat)) > 0:
                zn[i] = z[i]
        z = zn
        line.append(sat)
        u = line.pop(0)
        xc = plant.advance(xc, k, np.clip(amp.gain * u, -amp.current_limit, amp.current_limit))[-1]
        X.append(xc[:lp.n])
        U.append(u)
    return np.array(X), np.array(U)


def test_pid_anti_windup_in_the_nonlinear_loop(tmp_path):
    """A PID with a 1.5 A limit (the code clips on 20 samples from the 10th): the compiled code's loop is
    the rule's loop transcribed in NumPy on the same plant interval, to 1e-9; and up to the
    first clip's effect it is the Python realistic loop (which clips without anti-windup), after
    which the clamped integrators leave a residual displacement at 0.1 s 7 times smaller than
    the unclamped loop's (measured -2.4e-8 m against -1.8e-7 m)."""
    ctl = controller_from_parametrization(pid(4, 4, tau=1e-4), np.tile([-11155.7, -21.733, -2.0e5], 4),
                                          system="prototype")
    ctl = _limited(ctl, 1.5)
    code = compile_controller(embedded_plan(ctl), tmp_path, name="pid_aw")
    res = simulate_in_the_loop("prototype", ctl, code, X0, 0.1, model="nonlinear", controller_init="settled")
    K = len(res.t_samples)
    X, U = _rule_in_the_loop(ctl, X0, K)
    np.testing.assert_allclose(res.x[::4], X, rtol=0, atol=1e-9 * float(np.max(np.abs(X))))
    np.testing.assert_allclose(res.u[1::4], U, rtol=0, atol=1e-9 * 1.5)
    clipped = np.flatnonzero(np.any(np.abs(res.v_samples) == 1.5, axis=1))
    assert clipped.size > 10 and float(np.max(np.abs(res.u))) == 1.5
    ref = simulate_realistic("prototype", ctl, X0, 0.1, model="nonlinear", controller_init="settled")
    first = int(clipped[0]) + ctl.discrete.delay_samples        # the first clipped command applies here
    np.testing.assert_allclose(res.x[:4 * first + 1], ref.x[:4 * first + 1], rtol=0,
                               atol=1e-9 * float(np.max(np.abs(ref.x))))
    assert abs(res.x[-1, 0]) < 0.5 * abs(ref.x[-1, 0])


@pytest.mark.parametrize("model", ["lti", "ltp"])
def test_linear_models_reproduce_python(saturated, tmp_path, model):
    """The LTI and LTP plants (exact hold, Magnus transitions) closed by the C, saturated: 1e-9."""
    code = compile_controller(embedded_plan(saturated), tmp_path, name="pd_lin")
    res = simulate_in_the_loop("prototype", saturated, code, X0, T_END, model=model)
    ref = simulate_realistic("prototype", saturated, X0, T_END, model=model)
    _compare(res, ref, saturated.loop.amplifier.current_limit)


@pytest.mark.parametrize("model", ["ltp", "nonlinear"])
def test_start_phase(pd, tmp_path, model):
    """Started at t0 = 1.3 ms on the model's clock (the ripple's and the rotor's phase): the fast
    batch simulation's trajectory from the same phase, to 1e-9."""
    code = compile_controller(embedded_plan(pd), tmp_path, name="pd_t0")
    res = simulate_in_the_loop("prototype", pd, code, X0, 0.01, model=model, t0=1.3e-3)
    ref = simulate_realistic_batch("prototype", pd, X0, 0.01, model=model, t0=1.3e-3).trajectory(0)
    at_zero = simulate_realistic("prototype", pd, X0, 0.01, model=model)
    assert float(np.max(np.abs(ref.i - at_zero.i))) > 1e-6          # the phase matters
    _compare(res, ref, None)


def _gamma(n: int, u: float) -> float:
    return n * u / (1.0 - n * u)


def _closed_loop(ctl: Controller) -> tuple[np.ndarray, np.ndarray, np.ndarray, slice, slice]:
    """The sampled LTI realistic loop ``w+ = Acl w + E_z eta + E_v eps``, ``w = [xc; z; line]``:
    ``eta`` a perturbation of the controller's next state, ``eps`` of the command it computes.
    Returns ``(Acl, E_z, E_v, mechanical rows, applied-command rows)``."""
    plant = realistic_plant(load_system("prototype"), ctl.loop)
    N, n, m = plant.N, plant.n, plant.m
    dc = ctl.discrete
    nk, d = dc.nk, dc.delay_samples
    assert d >= 1
    Ad, Bd = zoh(plant.A, plant.B, dc.Ts)                 # plant.B: the command drives the amplifiers
    Cs = np.eye(N)[plant.sensors]
    nw = N + nk + d * m
    Acl = np.zeros((nw, nw))
    line = slice(N + nk, nw)
    Acl[:N, :N] = Ad
    Acl[:N, N + nk:N + nk + m] = Bd                       # the oldest entry of the line is applied
    Acl[N:N + nk, :N], Acl[N:N + nk, N:N + nk] = dc.B @ Cs, dc.A
    Acl[line.start:line.stop - m, line.start + m:] = np.eye((d - 1) * m)      # the line shifts
    Acl[line.stop - m:, :N], Acl[line.stop - m:, N:N + nk] = dc.D @ Cs, dc.C  # the new command enters
    E_z, E_v = np.zeros((nw, nk)), np.zeros((nw, m))
    E_z[N:N + nk] = np.eye(nk)
    E_v[line.stop - m:] = np.eye(m)
    return Acl, E_z, E_v, slice(0, n), slice(N + nk, N + nk + m)


def _float_bound(ctl: Controller, res) -> tuple[float, float]:
    """Bounds on ``max |x_float - x_double|`` and ``max |u_float - u_double|`` over the run.

    Each sample, the float code makes local errors on what it computes: its next state
    ``|eta| <= gamma_{nz+2} (|A||z| + |B||y|)`` and its command ``|eps| <= gamma_{nv+2} (|C||z| +
    |D||y|)`` (``nz``, ``nv`` products per row; the +2 for the coefficient and the reading rounded
    to float once), and the settled start ``z0 = S y0`` one ``|e0| <= gamma_{q+2} |S||y0|``. On the
    linear plant the difference of the two runs is exactly the closed loop's response to them,
    so it is at most ``sum_j ||M Acl^j E|| max|.|`` (the l1 norm of the impulse response; the
    double run's own errors are 2^29 times smaller). The magnitudes |z|, |y| are the double
    run's, reconstructed from its readings by the recursion.
    """
    dc = ctl.discrete
    Acl, E_z, E_v, rx, ru = _closed_loop(ctl)
    Y = res.y_samples
    z = embedded_plan(ctl).S @ Y[0]
    Z = []
    for y in Y:
        Z.append(z)
        z = dc.A @ z + dc.B @ y
    Za, Ya = np.abs(np.array(Z)), np.abs(Y)
    u = 2.0 ** -24
    nz = int(max(np.count_nonzero(dc.A[i]) + np.count_nonzero(dc.B[i]) for i in range(dc.nk)))
    nv = int(max(np.count_nonzero(dc.C[i]) + np.count_nonzero(dc.D[i]) for i in range(ctl.m)))
    # per sample (the magnitudes decay with the response, and so do the local errors)
    eta = _gamma(nz + 2, u) * np.max(Za @ np.abs(dc.A).T + Ya @ np.abs(dc.B).T, axis=1)
    eps = _gamma(nv + 2, u) * np.max(Za @ np.abs(dc.C).T + Ya @ np.abs(dc.D).T, axis=1)
    e0 = _gamma(ctl.q + 2, u) * float(np.max(np.abs(embedded_plan(ctl).S) @ Ya[0]))
    K = len(Y)
    gz, gv = np.empty((2, K)), np.empty((2, K))       # ||rows Acl^j E||_inf for the states, the command
    Pz, Pv = E_z.copy(), E_v.copy()
    for j in range(K):
        gz[:, j] = [np.linalg.norm(Pz[r], np.inf) for r in (rx, ru)]
        gv[:, j] = [np.linalg.norm(Pv[r], np.inf) for r in (rx, ru)]
        Pz, Pv = Acl @ Pz, Acl @ Pv
    # the error at sample k: sum_i ||Acl^(k-i) E|| |local error of sample i|, plus the start's
    bounds = [np.convolve(gz[r], eta)[:K] + np.convolve(gv[r], eps)[:K] + gz[r] * e0 for r in (0, 1)]
    return float(np.max(bounds[0])), float(np.max(bounds[1]))


@pytest.mark.parametrize("model", ["lti", "nonlinear"])
def test_float_code_in_the_loop(pd, tmp_path, model):
    """The float code in the loop: within the closed-loop rounding bound of the double run.

    LTI: the bound holds as derived (the plant is linear). Nonlinear: the difference obeys the
    variational equation along the response, whose Jacobian differs from the averaged LTI model
    by the force's curvature over the 1e-4 m displacement and the ripple (a few per cent of the
    stiffness); the bound is asserted with a factor 2 for that. Measured (LTI / nonlinear): the
    commands differ by 1.8e-6 / 2.5e-6 A against bounds of 2.4e-5 / 3.8e-5 A (peaks 1.0 / 1.8 A),
    the displacements by 3.5e-11 / 2.6e-11 m against 7.3e-7 / 1.2e-6 m (range 1e-4 m): the
    rounding errors do not line up with the loop's worst-case signs, so the state bound is loose.
    """
    plan = embedded_plan(pd)
    c32 = compile_controller(plan, tmp_path, precision="float", name="pd32")
    c64 = compile_controller(plan, tmp_path, precision="double", name="pd64")
    r32 = simulate_in_the_loop("prototype", pd, c32, X0, T_END, model=model)
    r64 = simulate_in_the_loop("prototype", pd, c64, X0, T_END, model=model)
    bx, bu = _float_bound(pd, r64)
    factor = 1.0 if model == "lti" else 2.0
    sub = 4                                                   # the sample instants of the grid
    ex = float(np.max(np.abs(r32.x[::sub, :4] - r64.x[::sub, :4])))
    eu = float(np.max(np.abs(r32.u - r64.u)))
    assert ex <= factor * bx, (ex, bx)
    assert eu <= factor * bu, (eu, bu)
    assert ex > 0.0 and eu > 0.0                              # float really rounds
    # the bound's size: the commands' is 2.4e-5 of their peak, the displacements' 0.7 % of their range
    # (worst-case signs through the loop's l1 gain from the derivative filter's state, 2.5e4 m per m)
    assert bx <= 2e-2 * float(np.max(np.abs(r64.x[:, :4]))) and bu <= 1e-4 * float(np.max(np.abs(r64.u)))


def test_refuses_other_code(pd, saturated, tmp_path):
    """Code of another controller, or no compiled controller at all: a clear ArgumentError."""
    other = dataclasses.replace(pd.discrete, D=2.0 * pd.discrete.D)
    code = compile_controller(embedded_plan(dataclasses.replace(pd, discrete=other)), tmp_path, name="other")
    with pytest.raises(ArgumentError, match="not this controller's discrete realization"):
        simulate_in_the_loop("prototype", pd, code, X0, T_END)
    with pytest.raises(ArgumentError, match="compiled must be a mancal.embedded.sil.CompiledController"):
        simulate_in_the_loop("prototype", pd, pd, X0, T_END)
    code = compile_controller(embedded_plan(saturated), tmp_path, name="sat")   # the limit is not the matrices
    with pytest.raises(ArgumentError, match="x0 must be 8 finite numbers"):
        simulate_in_the_loop("prototype", saturated, code, X0[:4], T_END, model="lti")
    with pytest.raises(ArgumentError, match="t_end"):
        simulate_in_the_loop("prototype", saturated, code, X0, 1e-6, model="lti")


def _kind(pd: Controller, kind: str) -> Controller:
    if kind == "blocks":                            # proto-pd's filter free, after a 240 Hz notch block
        return design_from_spec("proto-pd-notch").controller
    if kind == "notch":                             # a force notch composed at 300 rad/s
        return notch_controller(load_system("prototype"), pd, 300.0, mode="force", gain=60.0).controller
    return controller_from_parametrization(pid(4, 4, tau=1e-4), np.tile([-11155.7, -21.733, -2.0e5], 4),
                                           system="prototype")


@pytest.mark.parametrize("kind", ["blocks", "notch", "pid"])
def test_float_code_of_every_kind_in_the_loop(pd, tmp_path, kind):
    """Block-structured, notched and PID controllers in float on the nonlinear loop: within the
    closed-loop rounding bound of ``_float_bound`` (factor 2 for the nonlinear model, as above).
    Measured: the commands differ from the double code's by 8.3e-6 / 4.1e-6 / 3.0e-6 A (peaks 2.0,
    1.7, 23 A) against bounds of 3.4e-4 / 9.1e-3 / 2.9e-4 A (the notch's realization cancels
    1e5-fold, see tests/test_embedded_c.py)."""
    ctl = _kind(pd, kind)
    plan = embedded_plan(ctl)
    runs = {p: simulate_in_the_loop("prototype", ctl, compile_controller(plan, tmp_path, precision=p, name=f"k{p}"),
                                    X0, T_END, model="nonlinear") for p in ("float", "double")}
    bx, bu = _float_bound(ctl, runs["double"])
    ex = float(np.max(np.abs(runs["float"].x[::4, :4] - runs["double"].x[::4, :4])))
    eu = float(np.max(np.abs(runs["float"].u - runs["double"].u)))
    assert 0.0 < ex <= 2.0 * bx and 0.0 < eu <= 2.0 * bu, (ex, bx, eu, bu)
