"""The voltage amplifier of the realistic loop: PI current loop on the coil, bus limit, voltage rows.

Independent references: python-control's ``interconnect`` of the PI law, the coil, the back-EMF,
the rotor and the sensors for the linear plant; SciPy's ``solve_ivp`` of the saturated loop's
equations written out here for the reference simulation; the reference simulation (adaptive
``DOP853``) for the compiled fixed-step one; the first-order current-source loop for the
invariant that the voltage loop becomes it (exactly with the PI zero on the coil's pole, in
the limit of large gains otherwise).
"""
from __future__ import annotations

import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mancal
from mancal.errors import ArgumentError, ParameterError
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_gain, controller_from_parametrization
from mancal.loop.elements import (AmplifierSpec, LoopSpec, VoltageAmplifierSpec, loop_spec_from_dict,
                                  loop_spec_to_dict)
from mancal.loop.plant import realistic_plant
from mancal.loop.spec import spec_from_dict
from mancal.model.bearing_report import bearing_figures
from mancal.simulation.fast_realistic import simulate_realistic_batch
from mancal.simulation.realistic_reference import simulate_realistic_reference
from mancal.synthesis.spec_design import design_from_spec

X0_PROTO = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def pd_proto():
    """The thesis's PD2p from the sensors (filtered derivative, Ts = 100 us, one-sample delay)."""
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])


def _with_amp(ctl, amp):
    return replace(ctl, loop=replace(ctl.loop, amplifier=amp))


# --------------------------------------------------------------------------- the element

def test_spec_round_trip_and_file_table():
    amp = VoltageAmplifierSpec(inductance=0.058, resistance=1.5, back_emf=200.0, bus_voltage=150.0, kp=400.0)
    spec = LoopSpec(amplifier=amp)
    d = loop_spec_to_dict(spec)
    assert d["amplifier"]["kind"] == "voltage"
    assert loop_spec_from_dict(d) == spec
    # a controller spec's loop table selects it; the first-order amplifier stays the default
    cs = spec_from_dict({"controller": {"form": "pd2p"}, "loop": {"amplifier": {"kind": "voltage", "inductance": 0.05,
                                                                                 "bus_voltage": 100.0}}}, "f.toml")
    assert isinstance(cs.loop.amplifier, VoltageAmplifierSpec) and cs.loop.amplifier.bus_voltage == 100.0
    assert isinstance(loop_spec_from_dict({}).amplifier, AmplifierSpec)
    with pytest.raises(ParameterError, match="loop.amplifier.kind must be"):
        loop_spec_from_dict({"amplifier": {"kind": "pwm"}}, "f.toml")
    with pytest.raises(ParameterError, match=r"unknown key loop.amplifier.inductance"):
        loop_spec_from_dict({"amplifier": {"inductance": 0.05}}, "f.toml")      # not a first-order field
    with pytest.raises(ParameterError, match="amplifier bus_voltage must be finite and > 0"):
        loop_spec_from_dict({"amplifier": {"kind": "voltage", "bus_voltage": -1.0}}, "f.toml")


def test_bad_coil_data_is_refused():
    with pytest.raises(ParameterError, match="loop.amplifier.inductance is needed"):
        realistic_plant("academic", LoopSpec(amplifier=VoltageAmplifierSpec()))
    with pytest.raises(ParameterError, match="loop.amplifier.resistance is needed"):
        realistic_plant("academic", LoopSpec(amplifier=VoltageAmplifierSpec(inductance=0.05)))
    with pytest.raises(ParameterError, match="no headroom over the bias drop"):
        realistic_plant("prototype", LoopSpec(amplifier=VoltageAmplifierSpec(inductance=0.05, resistance=10.0,
                                                                             bus_voltage=5.0)))
    with pytest.raises(ParameterError, match="back_emf needs the bearing axes"):
        realistic_plant("academic", LoopSpec(amplifier=VoltageAmplifierSpec(inductance=0.05, resistance=1.0,
                                                                            back_emf=1.0)))


def test_plant_against_an_interconnection(ss_response):
    """The augmented plant's responses u -> y and u -> v equal python-control's interconnection of
    the PI law, the coil ``1/(L s + R)``, the back-EMF ``k_e V x``, the rotor and the sensors."""
    system = mancal.load_system("prototype")
    A, B = system.A, system.B
    n, m = B.shape
    L, R, ke, kp, ki = 0.05, 2.0, 20.0, 300.0, 5e4          # PI zero off the coil pole: no cancellation
    plant = realistic_plant(system, LoopSpec(amplifier=VoltageAmplifierSpec(inductance=L, resistance=R,
                                                                             back_emf=ke, kp=kp, ki=ki)))
    Cp, q = plant.positions, plant.q
    ws = 2 * np.pi * plant.spec.sensor.bandwidth_hz

    def sig(p, k):
        return [f"{p}[{j}]" for j in range(k)]

    tsb = np.asarray(system.plant.sensor_to_bearing)
    V = np.zeros((m, n))
    V[:, n // 2:n // 2 + tsb.shape[1]] = tsb                  # bearing-axis velocities of the channels
    blocks = [
        ct.ss(A, B, np.eye(n), 0, inputs=sig("i", m), outputs=sig("x", n), name="rotor"),
        ct.ss(-ws * np.eye(q), ws * Cp, np.eye(q), 0, inputs=sig("x", n), outputs=sig("y", q), name="sensor"),
        ct.ss([], [], [], ke * V, inputs=sig("x", n), outputs=sig("emf", m), name="emf"),
        ct.summing_junction(inputs=["u", "-i"], outputs="e", dimension=m, name="err"),
        ct.ss(np.zeros((m, m)), np.eye(m), ki * np.eye(m), kp * np.eye(m), inputs=sig("e", m), outputs=sig("v", m),
              name="pi"),
        ct.summing_junction(inputs=["v", "-emf"], outputs="w", dimension=m, name="drive"),
        ct.ss(-R / L * np.eye(m), np.eye(m) / L, np.eye(m), 0, inputs=sig("w", m), outputs=sig("i", m), name="coil"),
    ]
    loop = ct.interconnect(blocks, inplist=sig("u", m), outlist=sig("y", q) + sig("v", m))
    Cv, Dv = plant.voltage_output()
    for f in (3.0, 50.0, 700.0, 9000.0):
        s = 2j * np.pi * f
        G = ss_response(loop, s)
        X = np.linalg.solve(s * np.eye(plant.N) - plant.A, plant.B)
        Gy, Gv = plant.C @ X, Cv @ X + Dv
        # two realizations of an open-loop unstable plant: the resolvent's condition (up to ~1e5
        # near the rigid-body poles) times the rounding; 1e-8 leaves two decades of margin
        assert np.abs(G[:q] - Gy).max() <= 1e-8 * np.abs(Gy).max()
        assert np.abs(G[q:] - Gv).max() <= 1e-8 * np.abs(Gv).max()


# --------------------------------------------------------------------------- the current-source limit

@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_pi_zero_on_the_coil_pole_is_the_first_order_amplifier(pd_proto, model):
    """Default gains ``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R``, no back-EMF, no bus: the current
    follows the reference as the first-order amplifier of bandwidth ``f_c``."""
    volt = _with_amp(pd_proto, VoltageAmplifierSpec(inductance=0.05, resistance=2.0, back_emf=0.0,
                                                    bandwidth_hz=1.5e3))
    a = simulate_realistic_batch("prototype", pd_proto, X0_PROTO, 0.005, model=model).trajectory(0)
    b = simulate_realistic_batch("prototype", volt, X0_PROTO, 0.005, model=model).trajectory(0)
    # LTI/LTP: exact transitions of two realizations (rounding, 1e-10 of the range); nonlinear:
    # the DOP853 steps on the current loop (|lambda h| = 0.24, 8th order) against the exact
    # exponential of the first-order path, measured 1e-12 of the range
    tol = 1e-10 if model != "nonlinear" else 1e-9
    assert np.abs(a.x - b.x).max() <= tol * np.abs(a.x).max()
    assert np.abs(a.i - b.i).max() <= tol * np.abs(a.i).max()
    assert b.max_abs_voltage is not None and a.max_abs_voltage is None


def test_large_gains_approach_the_ideal_current_source(pd_proto):
    """PI gains growing with ``w`` (a critically damped current loop, double pole at ``-w/2``): the
    loop tends to the current source with the reference as current (a first-order amplifier of
    1 GHz), the deviation falling with the gains."""
    ideal = _with_amp(pd_proto, AmplifierSpec(bandwidth_hz=1e9))
    a = simulate_realistic_batch("prototype", ideal, X0_PROTO, 0.01, controller_init="settled").trajectory(0)
    devs = []
    L = 0.05
    for f in (1.5e3, 1.5e4, 1.5e5, 1.5e6):
        w = 2 * math.pi * f
        amp = VoltageAmplifierSpec(inductance=L, resistance=2.0, kp=w * L, ki=w * w * L / 4)
        b = simulate_realistic_batch("prototype", _with_amp(pd_proto, amp), X0_PROTO, 0.01,
                                     controller_init="settled").trajectory(0)
        devs.append(np.abs(a.x - b.x).max() / np.abs(a.x).max())
    assert all(d1 < 0.2 * d0 for d0, d1 in zip(devs, devs[1:])), devs       # at least 5x a decade
    assert devs[-1] < 1e-5, devs


# --------------------------------------------------------------------------- the bus limit in simulation

def _written_out_loop(ctl, L, R, Kp, Ki, H, x0, T):
    """The academic system's sampled loop with the voltage amplifier, written out here: the
    controller at the samples with its delay line, between them solve_ivp of
    ``x' = A x + B i``, ``L i' = clip(Kp e + Ki xi, -H, H) - R i``, ``xi' = e + (v - v_u)/Kp``,
    ``s' = w_s (C_p x - s)``."""
    system = mancal.load_system("academic")
    A, B = system.A, system.B
    n, m = B.shape
    q = n // 2
    ws = 2 * np.pi * ctl.loop.sensor.bandwidth_hz
    dc, Ts = ctl.discrete, ctl.loop.digital.Ts

    def rhs(t, w, u):
        x, i, s, xi = w[:n], w[n:n + m], w[n + m:n + m + q], w[n + m + q:]
        e = u - i
        vu = Kp * e + Ki * xi
        v = np.clip(vu, -H, H)
        return np.concatenate([A @ x + B @ i, (v - R * i) / L, ws * (x[:q] - s), e + (v - vu) / Kp])

    w = np.concatenate([x0, np.zeros(m), x0[:q], np.zeros(m)])
    z, held = np.zeros(dc.nk), np.zeros(m)
    out = [w]
    for k in range(int(round(T / Ts))):
        y = w[n + m:n + m + q]
        v_k = dc.C @ z + dc.D @ y
        z = dc.A @ z + dc.B @ y
        u, held = held, v_k                                   # one-sample delay
        sol = solve_ivp(rhs, (k * Ts, (k + 1) * Ts), w, args=(u,), method="Radau", rtol=1e-11,
                        atol=1e-14, t_eval=[(k + 1) * Ts])
        w = sol.y[:, -1]
        out.append(w)
    return np.array(out)


def test_reference_saturated_loop_against_written_out_equations():
    ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
    L, R, H = 0.05, 2.0, 100.0
    amp = VoltageAmplifierSpec(inductance=L, resistance=R, bus_voltage=H)      # academic: no bias drop
    volt = _with_amp(ctl, amp)
    x0 = np.array([1e-4, 0.0, 0.0, 0.0])
    T = 0.004
    res = simulate_realistic_reference("academic", volt, x0, T, model="lti", substeps=1, rtol=1e-11,
                                       atol_scale=1e-11)
    Kp, Ki = amp.gains(L, R)
    W = _written_out_loop(volt, L, R, Kp, Ki, H, x0, T)
    assert res.max_abs_voltage[0] == pytest.approx(H)                 # the bus is the limit here
    assert res.events[0].kind == "voltage" and res.events[0].time == pytest.approx(1e-4)
    # two integrations at rtol 1e-11 (Radau here, DOP853 there) of a loop kept stable by the
    # controller: 1e-7 of the range leaves three decades for the kinks where v leaves the clip
    assert np.abs(res.x - W[:, :4]).max() <= 1e-7 * np.abs(W[:, :4]).max()
    assert np.abs(res.i - W[:, 4:6]).max() <= 1e-7 * np.abs(W[:, 4:6]).max()


def test_fast_linear_paths_refuse_the_bus_limit(pd_proto):
    volt = _with_amp(pd_proto, VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bus_voltage=100.0))
    for model in ("lti", "ltp"):
        with pytest.raises(ArgumentError, match="bus voltage limit .* nonlinear model"):
            simulate_realistic_batch("prototype", volt, X0_PROTO, 0.002, model=model)


# --------------------------------------------------------------------------- the 8-pole machine

@pytest.fixture(scope="module")
def rotor(tmp_path_factory):
    """``mancal derive --topology eight_pole_rotor``, loaded (coil inductance 57.9 mH at the centre)."""
    from mancal.derive.package import write_package

    folder = write_package("eight_pole_rotor", tmp_path_factory.mktemp("vamp") / "eight_pole_rotor")
    return mancal.load_system(str(folder))


#: 50 um at sensor c: the first sample's command step asks the PI loop for Kp (g Delta u) volts
X0_ROTOR = [5e-5, 0, 0, 0, 0, 0, 0, 0]


def _rotor_spec(rotor, constrained: bool):
    doc = {"controller": {"form": "filtered-pd", "tied": "axes", "tau": 1e-4, "initial": [-10000.0, -6.0],
                          "initial_state": "settled"},
           # L, R and the back-EMF from the package's coil equation
           "loop": {"amplifier": {"kind": "voltage", "bus_voltage": 150.0}},
           "design": {"criterion": "x0", "x0": X0_ROTOR}}
    if constrained:
        # rows at 145 V, 3.8 V under the headroom: the rows hold on the averaged model, the check
        # below is on the nonlinear one (the peak is the first sample's step, the same on both)
        doc["constraints"] = {"voltage": {"limit": 145.0, "horizon_s": 0.02}}
    return spec_from_dict(doc, "eight-pole voltage spec")


@pytest.fixture(scope="module")
def rotor_designs(rotor):
    return (design_from_spec(_rotor_spec(rotor, False), system=rotor),
            design_from_spec(_rotor_spec(rotor, True), system=rotor))


def test_coil_figures_come_from_the_package(rotor):
    plant = realistic_plant(rotor, LoopSpec(amplifier=VoltageAmplifierSpec(bus_voltage=150.0)))
    c = plant.coils
    assert c.source == "inductance: model, resistance: model, back_emf: model"
    np.testing.assert_allclose(c.inductance, bearing_figures(rotor)[0].inductance[0, 0], rtol=1e-12)
    bias = rotor.plant.bias_current
    np.testing.assert_allclose(c.headroom, 150.0 - c.resistance * bias, rtol=1e-12)     # V_bus - R I_0
    # the back-EMF rows against the coil equation's motional voltage: a rotor velocity, the bearing
    # velocities it gives, the voltages of bearing a's coils at the centre and bias (di/dt = 0)
    n = rotor.A.shape[0]
    x = np.zeros(n)
    x[n // 2:] = [0.03, -0.02, 0.01, 0.05]
    tsb = np.asarray(rotor.plant.sensor_to_bearing)
    zdot = tsb @ x[n // 2:]
    bc = rotor.plant.coils.bearing("a")
    i0 = bc.currents()
    v = bc.voltage(np.zeros(2), np.array([zdot[0], zdot[2]]), i0, np.zeros(len(i0))) - bc.resistance * i0
    for j, name in ((0, "a.u_x"), (2, "a.u_y")):
        col = bc.control[:, bc.inputs.index(name)]
        expected = col @ v / (col @ col)          # the channel's share, per unit control coefficient
        assert float(c.emf[j] @ x) == pytest.approx(expected, rel=1e-10)


def test_rates_follow_the_models_current_loop():
    """The loop's vectorized PI law (its CasADi form too) against mancal.model.coils.CurrentLoop,
    saturated and not."""
    from mancal.model.coils import CurrentLoop

    amp = VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bus_voltage=40.0)
    c = realistic_plant("academic", LoopSpec(amplifier=amp)).coils
    ref = CurrentLoop.for_bandwidth(0.05, 2.0, 2 * np.pi * amp.bandwidth_hz, v_bus=40.0)
    assert (c.kp[0], c.ki[0]) == pytest.approx((ref.kp, ref.ki), rel=1e-15)
    r, i, xi = np.array([0.5, 0.01]), np.array([0.1, 0.0]), np.array([1e-3, 2e-4])
    v, di, dxi = c.rates(r, i, xi)
    np.testing.assert_allclose(v, ref.command(r - i, xi), rtol=1e-14)
    np.testing.assert_allclose(dxi, ref.integral_rate(r - i, xi), rtol=1e-14)
    np.testing.assert_allclose(di, (v - 2.0 * i) / 0.05, rtol=1e-14)
    assert abs(v[0]) == pytest.approx(40.0) and abs(v[1]) < 40.0          # one saturated, one not


def test_voltage_rows_keep_the_nonlinear_loop_within_the_bus(rotor, rotor_designs):
    free, cons = rotor_designs
    H = float(realistic_plant(rotor, free.controller.loop).coils.headroom.min())      # 150 V - R I_0
    # without the rows the linear loop asks for more than the bus gives, and the nonlinear loop saturates
    unlimited = _with_amp(free.controller, replace(free.controller.loop.amplifier, bus_voltage=None))
    lin = simulate_realistic_batch(rotor, unlimited, X0_ROTOR, 0.01, model="lti").trajectory(0)
    assert lin.max_abs_voltage.max() > 1.2 * H
    sat = simulate_realistic_batch(rotor, free.controller, X0_ROTOR, 0.02, model="nonlinear").trajectory(0)
    assert any(e.kind == "voltage" for e in sat.events)
    assert sat.max_abs_voltage.max() == pytest.approx(H, rel=1e-9)
    # with them the design is feasible, a row is active, and the simulated voltage stays below the bus
    assert cons.ok
    rows = [c for c in cons.to_dict()["constraints"] if c["kind"] == "voltage"]
    assert len(rows) == 4 and any(r["active"] for r in rows) and all(r["satisfied"] for r in rows)
    assert max(r["value"] for r in rows) == pytest.approx(145.0, rel=1e-6)
    run = simulate_realistic_batch(rotor, cons.controller, X0_ROTOR, 0.02, model="nonlinear").trajectory(0)
    assert not any(e.kind == "voltage" for e in run.events)
    assert run.max_abs_voltage.max() <= 145.0 * (1 + 1e-3) < H
    assert run.to_dict()["within_bus_voltage"] is True


def test_compiled_saturated_loop_against_the_reference(rotor, rotor_designs):
    """The unconstrained design saturates at the first sample; the compiled fixed-step path (16
    steps a sample) against the adaptive reference at rtol 1e-12."""
    ctl = rotor_designs[0].controller
    T = 0.01
    ref = simulate_realistic_reference(rotor, ctl, X0_ROTOR, T, model="nonlinear", rtol=1e-12, atol_scale=1e-12)
    fast = simulate_realistic_batch(rotor, ctl, X0_ROTOR, T, model="nonlinear", substeps=16,
                                    compiled=None).trajectory(0)
    rng = np.abs(ref.x).max(axis=0)
    # the clip's kink where saturation ends costs the fixed-step scheme its order in that step:
    # measured 2.5e-7 of the range at 16 steps (2e-4 at 4, 5e-6 at 8), 6e-7 of the currents'; 1e-5 leaves
    # a factor 16
    assert (np.abs(fast.x[::4] - ref.x) / rng).max() <= 1e-5
    assert np.abs(fast.i[::4] - ref.i).max() <= 1e-5 * np.abs(ref.i).max()
    np.testing.assert_allclose(fast.max_abs_voltage, ref.max_abs_voltage, rtol=1e-5, atol=1e-6)
    assert [e.kind for e in fast.events] == [e.kind for e in ref.events]


def test_voltage_rows_on_the_time_periodic_model_match_its_simulation():
    """The LTP rows' values are the LTP loop's voltage peaks: the prototype with an assumed coil
    (L = 50 mH, R = 2 Ohm: the thesis gives none) and rows on both models, none active."""
    doc = {"controller": {"form": "filtered-pd", "tied": "axes", "tau": 1e-4, "initial": [-11155.7, -21.733],
                          "initial_state": "settled"},
           "loop": {"amplifier": {"kind": "voltage", "inductance": 0.05, "resistance": 2.0}},
           "design": {"criterion": "x0", "x0": list(X0_PROTO)},
           "constraints": {"voltage": {"limit": 1000.0, "model": "both", "phases": 0, "horizon_s": 0.01}}}
    res = design_from_spec(spec_from_dict(doc, "prototype voltage spec"))
    rows = {c["name"]: c["value"] for c in res.to_dict()["constraints"] if c["kind"] == "voltage"}
    sim = simulate_realistic_batch("prototype", res.controller, X0_PROTO, 0.01, model="ltp").trajectory(0)
    names = mancal.load_system("prototype").input_names
    for j in (0, 1):                         # the x channels the displacement drives
        row = rows[f"coil voltage v({names[j]}) on the LTP model"]
        # the rows see v just after each sample, where the new command makes it jump; the
        # simulation also every output point between, so it is not smaller -- up to the two
        # fourth-order Magnus discretizations of the LTP model (rows and simulation step it
        # differently), which agree to 3e-8 here; and equal, as the current follows its
        # reference monotonically inside a sample
        assert sim.max_abs_voltage[j] >= row * (1 - 1e-6)
        assert sim.max_abs_voltage[j] == pytest.approx(row, rel=1e-6)


def test_simulate_realistic_takes_the_bus_limit_on_the_linear_models(pd_proto):
    """``simulate_realistic`` runs a bus-limited LTI loop by the reference (the fast path refuses it)."""
    from mancal.simulation.realistic import simulate_realistic

    volt = _with_amp(pd_proto, VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bus_voltage=100.0))
    res = simulate_realistic("prototype", volt, X0_PROTO, 0.003, model="lti", controller_init="settled")
    ref = simulate_realistic_reference("prototype", volt, X0_PROTO, 0.003, model="lti", controller_init="settled")
    np.testing.assert_array_equal(res.x, ref.x)                 # the same computation
    H = realistic_plant("prototype", volt.loop).coils.headroom           # V_bus less the windings' carrier
    assert res.max_abs_voltage.max() == pytest.approx(float(H.max()))                # the clip at the headroom
