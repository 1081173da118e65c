"""The generalized notch at the rotor speed (mancal.loop.notch) and the unbalance in time simulations.

Independent checks: python-control's ``c2d``/``feedback`` of the blocks for the closed-loop
poles and its frequency response of the assembled loop for the synchronous rejection; for the
time simulations the synchronous phasor fitted to a settled trajectory against the frequency
response of :func:`mancal.analysis.unbalance.synchronous_response` (and the exact paths against
the reference Runge-Kutta).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mancal
from mancal.analysis.unbalance import grade_unbalance, service_speed, synchronous_response
from mancal.cli.main import main
from mancal.derive.package import write_package
from mancal.embedded.files import export_c
from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization, load_controller
from mancal.loop.elements import LoopSpec
from mancal.loop.notch import NotchSpec, notch_controller, notch_matrix, notch_stability
from mancal.loop.plant import realistic_plant
from mancal.model.unbalance import SynchronousForcing, unbalance_forcing
from mancal.simulation.fast import simulate_batch
from mancal.simulation.realistic_reference import simulate_realistic_reference

control = pytest.importorskip("control")

THETA = [-11155.7, -21.733]     # the prototype's PD2p (the loop module's example)
MODES = ("force", "displacement")


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def sampled_ctl():
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, system="prototype")


@pytest.fixture(scope="module")
def continuous_ctl():
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, system="prototype",
                                           loop=LoopSpec(digital=None))


def _plant_ss(system, ctl, extra_inputs=None):
    """The realistic plant as python-control sees it: inputs u (and extra), outputs y, currents, positions."""
    plant = realistic_plant(system, ctl.loop)
    B = plant.B if extra_inputs is None else np.hstack([plant.B, extra_inputs])
    Ci = np.zeros((plant.m, plant.N))
    Ci[:, plant.currents] = np.eye(plant.m)
    Cx = np.zeros((system.n // 2, plant.N))
    Cx[:, : system.n // 2] = np.eye(system.n // 2)
    return plant, control.ss(plant.A, B, np.vstack([plant.C, Ci, Cx]), 0)


def _closed_loop(P, K, q, m):
    """``feedback`` of the plant (all its inputs/outputs) with ``u = K y`` (thesis sign: positive feedback)."""
    nu, ny = P.ninputs, P.noutputs
    Kd = K.D
    Kb = np.hstack([K.B, np.zeros((K.nstates, ny - q))])
    Kc = np.vstack([K.C, np.zeros((nu - m, K.nstates))])
    Dfull = np.zeros((nu, ny))
    Dfull[:m, :q] = Kd
    K2 = control.ss(K.A, Kb, Kc, Dfull, K.dt)
    return control.feedback(P, K2, sign=1)


# --------------------------------------------------------------------------- stability over speed


@pytest.mark.parametrize("mode", MODES)
def test_scheduled_notch_is_stable_over_the_speed_range_as_python_control_finds(proto, sampled_ctl, mode):
    speeds = np.linspace(80.0, 420.0, 5)
    st = notch_stability(proto, sampled_ctl, speeds, mode=mode, gain=60.0)
    assert st.stabilizing and st.sampled and st.margins.shape == (5,)
    for om, margin in zip(speeds, st.margins):
        ctl = notch_controller(proto, sampled_ctl, om, mode=mode, gain=60.0).controller
        _, P = _plant_ss(proto, ctl)
        Pd = control.c2d(control.ss(P.A, P.B, P.C[: ctl.q], 0), ctl.discrete.Ts, "zoh")
        cl = control.feedback(Pd, ctl.to_statespace(discrete=True, with_delay=True), sign=1)
        rho = float(np.max(np.abs(cl.poles())))
        # eigenvalues of a ~40-state loop near |z| = 1: rounding times a modest condition, far below 1e-8
        assert abs((1.0 - rho) - margin) < 1e-8
    assert st.worst_margin == pytest.approx(float(np.min(st.margins)))


@pytest.mark.parametrize("mode", MODES)
def test_continuous_notch_poles_match_python_control_and_the_first_order_placement(proto, continuous_ctl, mode):
    om, eps = 300.0, 20.0
    d = notch_controller(proto, continuous_ctl, om, mode=mode, gain=eps)
    _, P = _plant_ss(proto, d.controller)
    cl = control.feedback(control.ss(P.A, P.B, P.C[: d.controller.q], 0), d.controller.to_statespace(), sign=1)
    poles = cl.poles()
    assert -float(np.max(poles.real)) == pytest.approx(d.margin, rel=1e-8, abs=1e-8)
    # the 2q poles nearest j Omega sit at j Omega - eps/2 up to O(eps^2) of the loop's curvature:
    # at eps = 20 1/s beside loop poles some 300 1/s away, within a tenth of eps/2
    near = poles[np.argsort(np.abs(poles - 1j * om))[: d.controller.q]]
    assert np.max(np.abs(near - d.predicted_pole)) < 0.1 * eps / 2


def test_too_large_a_gain_is_refused_not_returned(proto, sampled_ctl):
    with pytest.raises(NumericalError, match="destabilizes the loop"):
        notch_controller(proto, sampled_ctl, 300.0, mode="force", gain=2000.0)
    st = notch_stability(proto, sampled_ctl, [300.0], mode="force", gain=2000.0)
    assert not st.stabilizing and st.worst_margin < 0


@pytest.fixture(scope="module")
def rotor(tmp_path_factory):
    """The 8-pole machine's package (its gyroscopic terms follow ``rotor.spin``) and a stabilizing PD2p."""
    folder = write_package("eight_pole_rotor", tmp_path_factory.mktemp("pkg") / "eight_pole_rotor")
    system = mancal.load_system(folder)
    return system, controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-5000.0, -10.0], system=str(folder))


def test_notch_on_a_spinning_rotor_follows_the_gyroscopics(rotor):
    system, ctl = rotor
    speeds = np.array([120.0, 380.0])
    st = notch_stability(system, ctl, speeds, mode="force", gain=20.0)
    for om, margin in zip(speeds, st.margins):
        at = system.with_parameters(**{"rotor.spin": float(om)})
        notched = notch_controller(at, ctl, om, mode="force", gain=20.0).controller
        _, P = _plant_ss(at, notched)
        Pd = control.c2d(control.ss(P.A, P.B, P.C[: ctl.q], 0), ctl.discrete.Ts, "zoh")
        rho = float(np.max(np.abs(control.feedback(Pd, notched.to_statespace(True, with_delay=True), sign=1).poles())))
        assert abs((1.0 - rho) - margin) < 1e-8          # as the stability test above
    imb = grade_unbalance(system, 2.5)
    base = synchronous_response(system, imb, speeds, controller=ctl)
    res = synchronous_response(system, imb, speeds, controller=ctl, notch=NotchSpec("force", 20.0))
    assert res.speed_dependent
    assert np.all(np.max(np.abs(res.current), axis=1) < 1e-6 * np.max(np.abs(base.current), axis=1))


# --------------------------------------------------------------------------- synchronous rejection


def test_continuous_rejection_of_the_unbalance_by_python_control_frequency_response(proto, continuous_ctl, ss_response):
    om = 300.0
    E = unbalance_forcing(proto, grade_unbalance(proto, 6.3), om).phasor
    G = np.zeros((realistic_plant(proto, continuous_ctl.loop).N, 2))
    G[: proto.n] = np.column_stack([E.real, -E.imag])
    w = np.array([1.0, -1.0j])          # [cos, sin] = Re([1, -j] e^{j Omega t})
    q, m = continuous_ctl.q, continuous_ctl.m

    def response(ctl):
        _, P = _plant_ss(proto, ctl, G)
        H = ss_response(_closed_loop(P, ctl.to_statespace(), q, m), 1j * om)
        out = H[:, m:m + 2] @ w
        return out[q:q + m], out[q + m:]               # currents, positions at the sensors

    i0, x0 = response(continuous_ctl)
    i_f, x_f = response(notch_controller(proto, continuous_ctl, om, mode="force", gain=30.0).controller)
    i_d, x_d = response(notch_controller(proto, continuous_ctl, om, mode="displacement", gain=30.0).controller)
    # exact zeros in exact arithmetic; the solve at a pole pair of the composed controller loses
    # a few digits, still ten decades below the unnotched response
    assert np.max(np.abs(i_f)) < 1e-6 * np.max(np.abs(i0))
    assert np.max(np.abs(x_d)) < 1e-6 * np.max(np.abs(x0))
    assert np.max(np.abs(x_f)) > 0.1 * np.max(np.abs(x0))     # force mode lets the rotor orbit
    res = synchronous_response(proto, grade_unbalance(proto, 6.3), [om], controller=continuous_ctl,
                               notch=NotchSpec("force", 30.0))
    assert np.max(np.abs(res.sensor[0] - x_f)) < 1e-8 * np.max(np.abs(x_f))


@pytest.mark.parametrize("mode", MODES)
def test_sampled_rejection_of_a_disturbance_at_the_speed_by_python_control(proto, sampled_ctl, mode, ss_response):
    om = 250.0
    ctl = notch_controller(proto, sampled_ctl, om, mode=mode, gain=60.0).controller
    q = ctl.q
    z0 = np.exp(1j * om * ctl.discrete.Ts)

    def response(c):
        _, P = _plant_ss(proto, c)
        Pd = control.c2d(control.ss(P.A, P.B, P.C[:q], 0), c.discrete.Ts, "zoh")
        K = c.to_statespace(discrete=True, with_delay=True)
        # a held force disturbance added to the command: to y; and to the command itself
        to_y = ss_response(control.feedback(Pd, K, sign=1), z0)
        to_u = ss_response(control.feedback(K, Pd, sign=1), z0)     # a disturbance at the controller's input, to u
        return to_y, to_u

    y0, u0 = response(sampled_ctl)
    y1, u1 = response(ctl)
    if mode == "displacement":
        assert np.max(np.abs(y1)) < 1e-6 * np.max(np.abs(y0))
    else:
        assert np.max(np.abs(u1)) < 1e-6 * np.max(np.abs(u0))


@pytest.mark.parametrize("mode", MODES)
def test_scheduled_notch_drives_the_synchronous_response_to_zero_over_the_range(proto, sampled_ctl, mode):
    imb = grade_unbalance(proto, 6.3)
    w = np.linspace(100.0, 400.0, 4)
    base = synchronous_response(proto, imb, w, controller=sampled_ctl)
    res = synchronous_response(proto, imb, w, controller=sampled_ctl, notch=NotchSpec(mode, 60.0))
    if mode == "force":
        ratio = np.max(np.abs(res.current), axis=1) / np.max(np.abs(base.current), axis=1)
    else:
        # the sensor samples vanish; the displacement at the instants keeps the held command's ripple
        ratio = np.max(np.abs(res.sensor), axis=1) / np.max(np.abs(base.sensor), axis=1)
    assert np.all(ratio < 1e-6)
    assert res.notch["mode"] == mode and res.notch["worst_margin"] > 0
    assert res.to_dict(curves=False)["notch"]["sampled"] is True


def test_fixed_notch_rejects_at_its_speed_only(proto, sampled_ctl):
    imb = grade_unbalance(proto, 6.3)
    w = np.array([150.0, 250.0, 350.0])
    base = synchronous_response(proto, imb, w, controller=sampled_ctl)
    res = synchronous_response(proto, imb, w, controller=sampled_ctl, notch=NotchSpec("force", 60.0, speed=250.0))
    ratio = np.max(np.abs(res.current), axis=1) / np.max(np.abs(base.current), axis=1)
    assert ratio[1] < 1e-6 and ratio[0] > 1e-2 and ratio[2] > 1e-2


def test_notched_controller_file_is_one_controller(proto, sampled_ctl, tmp_path):
    ctl = notch_controller(proto, sampled_ctl, 300.0, mode="force", gain=60.0).controller
    again = load_controller(ctl.write(tmp_path / "notched.json"))      # check_realizations on reading
    assert again.nk == sampled_ctl.nk + 2 * sampled_ctl.q
    exported = export_c(tmp_path / "notched.json", tmp_path / "c")       # the C export takes it as it is
    assert sorted(f.suffix for f in exported.files) == [".c", ".h"]
    assert np.array_equal(again.discrete.A, ctl.discrete.A)
    # the displacement notch's poles are exactly at z0 (the force notch's own loop moves them)
    disp = notch_controller(proto, sampled_ctl, 300.0, mode="displacement", gain=60.0).controller
    ev = np.linalg.eigvals(disp.discrete.A)
    assert np.min(np.abs(ev - np.exp(300j * 1e-4))) < 1e-12


# --------------------------------------------------------------------------- time simulations


def _phasor(t, x, om):
    """Least-squares synchronous phasor of ``x`` (rows at ``t``): ``x ~ Re(X e^{j om t})``."""
    M = np.column_stack([np.cos(om * t), -np.sin(om * t)])
    c = np.linalg.lstsq(M, x, rcond=None)[0]
    return c[0] + 1j * c[1]


def test_realistic_simulation_settles_on_the_synchronous_response_and_the_notch_rejects_it(proto, sampled_ctl):
    om, imb, t_end = service_speed(proto), grade_unbalance(proto, 6.3), 0.4
    late = t_end - 10 * 2 * math.pi / om

    def run(ctl):
        res = simulate_realistic_reference(proto, ctl, np.zeros(8), t_end, unbalance=imb, substeps=1)
        sel = res.t > late
        return _phasor(res.t[sel], res.x[sel, :4], om), _phasor(res.t[sel], res.i[sel], om)

    x0, i0 = run(sampled_ctl)
    ref = synchronous_response(proto, imb, [om], controller=sampled_ctl)
    # exact LTI steps; the loop's slowest pole (|z| = 0.983) has decayed by e^-60 by the window:
    # what is left is the fit's leakage of the held command's ripple, ~1e-11
    assert np.max(np.abs(x0 - ref.sensor[0])) < 1e-8 * np.max(np.abs(ref.sensor[0]))
    # gains near the largest margin of each mode (~66 1/s and ~106 1/s of decay): e^-20 by the window
    _, i_f = run(notch_controller(proto, sampled_ctl, om, mode="force", gain=120.0).controller)
    x_d, _ = run(notch_controller(proto, sampled_ctl, om, mode="displacement", gain=200.0).controller)
    assert np.max(np.abs(i_f)) < 1e-6 * np.max(np.abs(i0))
    assert np.max(np.abs(x_d)) < 1e-6 * np.max(np.abs(x0))


@pytest.fixture(scope="module")
def pd2p_sf(proto):
    return mancal.design(proto, "pd2p").F


def _fit_ltp(t, x, om, w2):
    """The phasor at ``om`` with the ripple's sidebands (``w2 +- om``, ``2 w2 +- om``) fitted beside it."""
    freqs = [om, w2 - om, w2 + om, 2 * w2 - om, 2 * w2 + om]
    M = np.column_stack([f(v * t) for v in freqs for f in (np.cos, lambda a: -np.sin(a))])
    c = np.linalg.lstsq(M, x, rcond=None)[0]
    return c[0] + 1j * c[1]


def test_state_feedback_simulations_settle_on_the_synchronous_response(proto, pd2p_sf):
    om, imb = service_speed(proto), grade_unbalance(proto, 2.5)
    ref = synchronous_response(proto, imb, [om], gain=pd2p_sf).sensor[0]
    t_end = 0.15
    t = np.linspace(t_end - 0.03, t_end, 1500)
    w2 = 2 * math.pi / proto.plant.period
    sims = {}
    for key, kw in {"lti": {"model": "lti"}, "ltp0": {"model": "ltp", "ripple": 0.0}, "ltp": {"model": "ltp"},
                    "ltp_ref": {"model": "ltp", "method": "DOP853"}, "nonlinear": {"model": "nonlinear"}}.items():
        res = mancal.simulate(proto, pd2p_sf, np.zeros(8), t_end, t_eval=t, limits=None, unbalance=imb, **kw)
        sims[key] = _fit_ltp(t, res.x[:, :4], om, w2)
    scale = np.max(np.abs(ref))
    # closed-loop decay rate 311 1/s: e^-37 at the window, the averaged models agree to rounding
    assert np.max(np.abs(sims["lti"] - ref)) < 1e-9 * scale
    assert np.max(np.abs(sims["ltp0"] - ref)) < 1e-9 * scale
    # Floquet against DOP853 at rtol 1e-8
    assert np.max(np.abs(sims["ltp"] - sims["ltp_ref"])) < 1e-7 * scale
    # the nonlinear network model at an orbit of x/h: its first neglected term is O(x/h) of the
    # linear force, so it stays within half of that of its linearization (the LTP model)
    x_over_h = scale / proto.plant.gap
    assert x_over_h < 0.01
    assert np.max(np.abs(sims["nonlinear"] - sims["ltp"])) < 0.5 * x_over_h * scale
    batch = simulate_batch(proto, pd2p_sf, np.zeros((2, 8)), t_end, t_eval=np.concatenate([[0.0], t]),
                           unbalance=imb)
    assert np.max(np.abs(_fit_ltp(t, batch.x[1:, 1, :4], om, w2) - ref)) < 1e-9 * scale


def test_forcing_given_directly_equals_the_unbalance(proto, pd2p_sf):
    imb = grade_unbalance(proto, 2.5)
    f = unbalance_forcing(proto, imb, 300.0)
    a = mancal.simulate(proto, pd2p_sf, np.zeros(8), 0.01, unbalance=imb, speed=300.0, limits=None)
    b = mancal.simulate(proto, pd2p_sf, np.zeros(8), 0.01, unbalance=f, limits=None)
    assert np.array_equal(a.x, b.x) and np.max(np.abs(a.x)) > 0


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kwargs, pattern", [
    ({"mode": "sideways"}, "notch mode must be one of force, displacement"),
    ({"mode": "force", "gain": -1.0}, "notch gain eps"),
    ({"mode": "force", "speed": float("nan")}, "notch speed"),
    ({"mode": "force", "coupling": "diagonal"}, "notch coupling"),
])
def test_bad_notch_spec(kwargs, pattern):
    with pytest.raises(ArgumentError, match=pattern):
        NotchSpec(**kwargs)


def test_bad_notch_uses(proto, sampled_ctl, pd2p_sf):
    imb = grade_unbalance(proto, 2.5)
    with pytest.raises(ArgumentError, match="Nyquist"):
        notch_controller(proto, sampled_ctl, 4e4, gain=10.0)
    with pytest.raises(ArgumentError, match="output-feedback controller"):
        synchronous_response(proto, imb, [100.0], gain=pd2p_sf, notch=NotchSpec("force"))
    with pytest.raises(ArgumentError, match="NotchSpec"):
        synchronous_response(proto, imb, [100.0], controller=sampled_ctl, notch="force")
    with pytest.raises(ArgumentError, match="Unbalance or a SynchronousForcing"):
        mancal.simulate(proto, pd2p_sf, np.zeros(8), 0.01, unbalance=[1e-5])
    with pytest.raises(ArgumentError, match="acts on 2 states"):
        mancal.simulate(proto, pd2p_sf, np.zeros(8), 0.01, unbalance=SynchronousForcing([1.0, 1.0], 10.0))
    with pytest.raises(ArgumentError, match="speed was given without an unbalance"):
        mancal.simulate(proto, pd2p_sf, np.zeros(8), 0.01, speed=100.0)
    with pytest.raises(ArgumentError, match="positive spin speed"):
        simulate_batch(proto, pd2p_sf, np.zeros(8), 0.01, unbalance=imb, speed=-5.0)


# --------------------------------------------------------------------------- command


@pytest.fixture(scope="module")
def ctl_file(sampled_ctl, tmp_path_factory):
    return str(sampled_ctl.write(tmp_path_factory.mktemp("notch") / "pd2p.json"))


def test_command_notch_json_and_figure(ctl_file, tmp_path, capsys):
    fig = tmp_path / "runup.png"
    assert main(["analyze", "unbalance", "--controller", ctl_file, "--grade", "6.3", "--speed-points", "6",
                 "--notch", "force", "--notch-gain", "60", "--out", str(fig), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["notch"]["mode"] == "force" and doc["notch"]["worst_margin"] > 0
    assert doc["peak_current_A"] < 1e-6 * doc["without_notch"]["peak_current_A"]
    assert fig.exists() and fig.with_suffix(".svg").exists()


def test_command_notch_text(ctl_file, capsys):
    assert main(["analyze", "unbalance", "--controller", ctl_file, "--grade", "6.3", "--speed-points", "4",
                 "--notch", "displacement", "--notch-speed", "3000"]) == 0
    out = capsys.readouterr().out
    assert "displacement notch at 3000 rpm: worst closed-loop margin" in out
    assert "without the notch: largest orbit radius" in out


@pytest.mark.parametrize("argv, pattern", [
    (["--notch", "sideways"], "--notch must be one of force, displacement"),
    (["--notch", "force", "--notch-gain", "-3"], "--notch-gain must be positive"),
    (["--notch-gain", "5"], "--notch-gain applies with --notch"),
])
def test_command_bad_notch_flags(ctl_file, argv, pattern, capsys):
    rc = main(["analyze", "unbalance", "--controller", ctl_file, "--grade", "6.3", *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and pattern in err and len(err.splitlines()) == 1


def test_command_notch_needs_a_controller(capsys):
    rc = main(["analyze", "unbalance", "--law", "pd2p", "--grade", "6.3", "--notch", "force"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--notch is added to an output-feedback controller" in err


def test_pair_coupling_inverts_each_planes_block_only(proto, sampled_ctl):
    full = notch_matrix(proto, sampled_ctl, 300.0, "force", "full")
    pair = notch_matrix(proto, sampled_ctl, 300.0, "force", "pair")
    q = sampled_ctl.q
    mask = np.zeros((q, q), bool)
    for k in range(q // 2):
        mask[np.ix_([k, k + q // 2], [k, k + q // 2])] = True
    assert np.all(pair[~mask] == 0) and np.max(np.abs(full[~mask])) > 0.1 * np.max(np.abs(full))
    # full T = -z0 H^-1: so H = -z0 full^-1, and each pair's block of pair T inverts H's block
    H = -np.exp(300j * 1e-4) * np.linalg.inv(full)
    for k in range(q // 2):
        idx = [k, k + q // 2]
        block = -np.exp(300j * 1e-4) * np.linalg.inv(H[np.ix_(idx, idx)])
        assert np.allclose(pair[np.ix_(idx, idx)], block, rtol=1e-9, atol=0)
    assert notch_stability(proto, sampled_ctl, [300.0], gain=30.0, coupling="pair").stabilizing


def test_notched_controller_reports_its_own_loop_not_the_base_design(proto, sampled_ctl):
    base = sampled_ctl.with_results(cost=1.5, closed_loop_eigenvalues=[[0.5, 0.0]], initial_controller_state="zero")
    d = notch_controller(proto, base, 300.0, mode="force", gain=60.0)
    res = d.controller.results
    assert res["cost"] is None and res["base_design"]["cost"] == 1.5
    assert res["initial_controller_state"] == "zero" and res["stabilizing"] is True
    ev = np.array([complex(a, b) for a, b in res["closed_loop_eigenvalues"]])
    assert ev.size == d.eigenvalues.size and 1.0 - np.max(np.abs(ev)) == pytest.approx(d.margin)
