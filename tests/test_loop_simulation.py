"""The realistic loop simulated (mancal.simulation.realistic) and analysed at the sensor point.

Checked against the sampled closed loop of mancal.loop.sampled (exact at the samples),
python-control's c2d / feedback interconnections, the continuous controller as Ts -> 0, and
the ODE path against the exact LTI path.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

import mancal
from mancal.errors import ArgumentError
from mancal.loop.augment import augment_plant, filtered_pd, pd2p
from mancal.loop.controller import controller_from_parametrization
from mancal.loop.elements import AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import discrete_augment, sampled_plant
from mancal.loop.sensitivity import sensor_sensitivity, sensor_sensitivity_peaks
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.realistic_reference import simulate_realistic_reference

control = pytest.importorskip("control")

P_THESIS, D_THESIS = -11155.7, -21.733
TS = 1e-4
X0 = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


def _pd2p(loop=None, tau=TS):
    return controller_from_parametrization(pd2p(4, 4, tau=tau), [P_THESIS, D_THESIS], loop=loop,
                                           system="prototype")


def _pd(loop=None):
    par = filtered_pd(4, 4, tau=TS)
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.1, 0.9, 1.05]),
                                      D_THESIS * np.array([1.0, 0.95, 1.1, 0.9])]))
    return controller_from_parametrization(par, theta, loop=loop)


def _match_eigs(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    D = np.abs(a[:, None] - b[None, :]) / np.maximum(1.0, np.abs(a)[:, None])
    r, c = scipy.optimize.linear_sum_assignment(D)
    return float(D[r, c].max())


# ------------------------------------------------------------------ the sampled loop itself

@pytest.mark.parametrize("delay", [0, 1, 2])
def test_sampled_closed_loop_against_python_control(proto, delay):
    """Phi of discrete_augment with the controller's discrete gain has the spectrum of the loop
    python-control builds from c2d of the realistic plant and the delayed discrete controller."""
    loop = LoopSpec(digital=DigitalSpec(Ts=TS, delay_samples=delay))
    ctl = _pd(loop)
    plant = realistic_plant(proto, loop)
    da = discrete_augment(sampled_plant(plant, loop.digital), ctl.nk)
    Phi = da.closed_loop(ctl.gain(discrete=True))
    Gd = control.c2d(control.ss(plant.A, plant.B, plant.C, 0), TS, method="zoh")
    Kd = ctl.to_statespace(discrete=True, with_delay=True)
    cl = control.feedback(Gd, Kd, sign=+1)                  # u = K y, no minus (thesis sign)
    assert cl.nstates == Phi.shape[0]
    assert _match_eigs(np.linalg.eigvals(Phi), cl.poles()) < 1e-9


# ------------------------------------------------------------------ simulation vs sampled model

@pytest.mark.parametrize("init", ["zero", "settled"])
def test_lti_simulation_is_the_sampled_closed_loop_at_the_samples(proto, init):
    ctl = _pd()
    plant = realistic_plant(proto, ctl.loop)
    sp = sampled_plant(plant)
    da = discrete_augment(sp, ctl.nk)
    Phi = da.closed_loop(ctl.gain(discrete=True))
    res = simulate_realistic(proto, ctl, X0, 0.01, controller_init=init, substeps=4)
    xi = np.zeros(Phi.shape[0])
    xi[:plant.N] = plant.embed(X0)
    if init == "settled":
        dc = ctl.discrete
        xi[sp.Nd:] = np.linalg.solve(np.eye(ctl.nk) - dc.A, dc.B @ xi[plant.N - plant.q:plant.N])
    ks = res.t_samples.size
    ref = np.empty((ks + 1, plant.N))
    for k in range(ks + 1):
        ref[k] = xi[:plant.N]
        xi = Phi @ xi
    sim = np.column_stack([res.x, res.i, res.y])[::4]
    assert sim.shape == ref.shape
    scale = np.abs(ref).max(axis=0) + 1e-300
    assert np.max(np.abs(sim - ref) / scale) < 1e-9
    # the samples read and the commands computed are the discrete loop's
    assert np.allclose(res.y_samples, ref[:-1, plant.N - plant.q:], rtol=0, atol=1e-12 * np.abs(ref).max())


def test_ode_path_agrees_with_the_exact_lti_path(proto):
    ctl = _pd()
    exact = simulate_realistic(proto, ctl, X0, 0.003)
    ode = simulate_realistic_reference(proto, ctl, X0, 0.003, method="ode")
    for a, b in ((ode.x, exact.x), (ode.i, exact.i), (ode.y, exact.y)):
        assert np.max(np.abs(a - b) / (np.abs(b).max(axis=0) + 1e-300)) < 1e-5


def test_continuous_controller_is_the_limit_of_fast_sampling(proto):
    """Sampled with delay 0, the loop tends to the continuous one as Ts -> 0 (error ~ Ts)."""
    cont = simulate_realistic(proto, _pd(LoopSpec(digital=None)), X0, 0.004, output_step=1e-5)
    ode = simulate_realistic_reference(proto, _pd(LoopSpec(digital=None)), X0, 0.004, output_step=1e-5, method="ode")
    scale = np.abs(cont.x).max(axis=0) + 1e-300
    assert np.max(np.abs(ode.x - cont.x) / scale) < 1e-5
    errs = []
    for Ts, every in ((1e-5, 1), (2.5e-6, 4)):
        samp = simulate_realistic(proto, _pd(LoopSpec(digital=DigitalSpec(Ts=Ts, delay_samples=0))), X0, 0.004,
                                  substeps=1)
        assert np.allclose(samp.t[::every], cont.t)
        errs.append(float(np.max(np.abs(samp.x[::every, :4] - cont.x[:, :4]) / scale[:4])))
    assert errs[1] < 0.03                                    # 2.2 % at Ts = 2.5 us
    assert 3.5 < errs[0] / errs[1] < 4.5                     # first order in Ts (measured 3.98)


def test_time_periodic_and_nonlinear_models_agree_at_small_amplitude(proto):
    """Far inside the gap the nonlinear loop is the time-periodic one (forces linear in x, i)."""
    ctl = _pd2p()
    x0 = 1e-7 * np.eye(8)[0]
    ltp = simulate_realistic(proto, ctl, x0, 0.003, model="ltp", controller_init="settled")
    nl = simulate_realistic(proto, ctl, x0, 0.003, model="nonlinear", controller_init="settled")
    lti = simulate_realistic(proto, ctl, x0, 0.003, model="lti", controller_init="settled")
    assert np.abs(nl.x - ltp.x).max() < 2e-3 * np.abs(ltp.x).max()
    assert np.abs(ltp.x - lti.x).max() > 10 * np.abs(nl.x - ltp.x).max()     # the ripple matters


def test_current_limit_clips_the_coil_current(proto):
    ctl = _pd2p()
    free = simulate_realistic(proto, ctl, X0, 0.003)
    assert free.max_abs_input.max() > 10.0                # the filtered derivative's kick from rest
    lim = _pd2p(LoopSpec(amplifier=AmplifierSpec(current_limit=1.17)))
    res = simulate_realistic(proto, lim, X0, 0.003, model="nonlinear")
    assert res.max_abs_input.max() <= 1.17 * (1 + 1e-9)
    assert res.max_abs_command.max() > 1.17
    big = _pd2p(LoopSpec(amplifier=AmplifierSpec(current_limit=1e3)))
    assert np.array_equal(simulate_realistic(proto, big, X0, 0.003).x, free.x)


def test_noise_is_seeded(proto):
    loop = LoopSpec(sensor=SensorSpec(noise_rms=1e-6))
    ctl = _pd2p(loop)
    a = simulate_realistic(proto, ctl, X0, 0.002, noise=True, seed=3)
    b = simulate_realistic(proto, ctl, X0, 0.002, noise=True, seed=3)
    c = simulate_realistic(proto, ctl, X0, 0.002, noise=True, seed=4)
    quiet = simulate_realistic(proto, ctl, X0, 0.002)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    dev = a.y_samples - quiet.y_samples
    assert 0 < np.abs(dev[0]).max() < 1e-5
    with pytest.raises(ArgumentError, match="noise"):
        simulate_realistic(proto, _pd2p(LoopSpec(digital=None)), X0, 0.002, noise=True)


def test_contact_stops_an_unstable_loop(proto):
    ctl = controller_from_parametrization(pd2p(4, 4, tau=TS), [-100.0, 0.0])
    res = simulate_realistic(proto, ctl, X0, 0.05, model="nonlinear")
    assert res.terminated and res.events[-1].kind == "contact"
    assert res.t[-1] < 0.05
    # thrown into the iron inside one sample: the integrator fails there, and that is the contact
    kick = controller_from_parametrization(pd2p(4, 4, tau=TS), [-5000.0, -40.0])
    res = simulate_realistic(proto, kick, 3 * X0, 0.05, model="nonlinear")
    assert res.terminated and res.events[-1].kind == "contact" and res.t[-1] < 1e-3


def test_refusals(proto):
    ctl = _pd2p()
    with pytest.raises(ArgumentError, match="model"):
        simulate_realistic(proto, ctl, X0, 0.01, model="fem")
    with pytest.raises(ArgumentError, match="x0"):
        simulate_realistic(proto, ctl, X0[:4], 0.01)
    with pytest.raises(ArgumentError, match="ltp"):
        simulate_realistic("academic", controller_from_parametrization(pd2p(2, 2, tau=TS), [-6000.0, -10.0]),
                           [1e-4, 0, 0, 0], 0.01, model="ltp")
    with pytest.raises(ArgumentError, match="sensor"):
        simulate_realistic("academic", ctl, [1e-4, 0, 0, 0], 0.01)


# ------------------------------------------------------------------ ISO 14839-3 at the sensor point

@pytest.mark.parametrize("sampled", [False, True])
def test_channel_sensitivity_is_the_loop_broken_there_with_the_others_closed(proto, sampled, ss_response):
    """S_ii from sensor_sensitivity equals 1/(1 + L_i), L_i built by python-control: the loop
    opened at sensor channel i only (the other channels closed through feedback)."""
    ctl = _pd(None if sampled else LoopSpec(digital=None))
    plant = realistic_plant(proto, ctl.loop)
    w = 2 * np.pi * np.array([20.0, 350.0, 900.0, 2.5e3, 4.9e3])
    if sampled:
        sp = sampled_plant(plant)
        loop = discrete_augment(sp, ctl.nk)
        G = control.ss(sp.A, sp.B, sp.C, 0, TS)
        K = ctl.to_statespace(discrete=True)
        pts = np.exp(1j * w * TS)
        S = sensor_sensitivity(loop, ctl.gain(discrete=True), w, Ts=TS)
        res = sensor_sensitivity_peaks(loop, ctl.gain(discrete=True), Ts=TS)
    else:
        loop = augment_plant(plant, ctl.nk)
        G = control.ss(plant.A, plant.B, plant.C, 0)
        K = ctl.to_statespace()
        pts = 1j * w
        S = sensor_sensitivity(loop, ctl.gain(), w)
        res = sensor_sensitivity_peaks(loop, ctl.gain())
    M = G * K                                      # sensor signal -> controller -> plant -> sensor
    for i in range(4):
        E = np.eye(4)
        E[i, i] = 0.0                              # every channel closed but i
        Hi = control.feedback(M, E, sign=+1)       # e = M (E e + e_i w): thesis sign, no minus
        Li = np.array([-ss_response(Hi, p)[i, i] for p in pts])
        assert np.allclose(S[:, i, i], 1.0 / (1.0 + Li), rtol=1e-8, atol=1e-12)
    # MIMO: sigma_max of (I - G K)^-1 from python-control on a dense grid bounds the reported peak
    Sfull = control.feedback(control.ss([], [], [], np.eye(4), TS if sampled else 0), M, sign=+1)
    dense = np.linspace(2 * np.pi * 50, (np.pi / TS) if sampled else 2 * np.pi * 2e4, 1500)
    dpts = np.exp(1j * dense * TS) if sampled else 1j * dense
    smax = max(np.linalg.norm(ss_response(Sfull, p), 2) for p in dpts)
    assert smax <= res.mimo_peak * (1 + 1e-9)
    assert res.mimo_peak <= smax * 1.01
    assert res.mimo_peak >= max(res.peaks) * (1 - 1e-12)


# ------------------------------------------------------------------ command line

def test_cli_simulate_and_analyze_with_a_controller_file(proto, tmp_path, capsys):
    import json

    from mancal.cli.main import main

    path = _pd2p().write(tmp_path / "pd2p.json")
    assert main(["simulate", "--controller", str(path), "--model", "ltp", "--t-end", "0.003", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    ref = simulate_realistic(proto, _pd2p(), X0, 0.003, model="ltp")
    r = d["results"]["ltp"]
    assert np.allclose(r["max_abs_input"], ref.max_abs_input, rtol=1e-12)
    assert np.allclose(r["max_abs_displacement"], ref.max_abs_displacement, rtol=1e-12)
    assert r["within_bias_current"] is False and d["stabilizing"] is True
    assert d["limits"]["bias_current_A"] == 1.17
    assert main(["analyze", "--controller", str(path), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["stabilizing"] and a["spectral_radius"] == pytest.approx(0.98303, abs=1e-5)
    assert len(a["closed_loop_eigenvalues"]) == 24 and a["eigenvalue_plane"] == "z"
    peaks = [c["peak"] for c in a["sensitivity"]["channels"]]
    assert np.allclose(peaks, [2.3896, 2.8832, 2.3896, 2.8832], atol=1e-3)
    assert {c["zone"] for c in a["sensitivity"]["channels"]} == {"A"}
    assert a["sensitivity"]["mimo_peak"] == pytest.approx(3.0109, abs=1e-3)
    assert "sensor" in a["sensitivity"]["point"]
    # the state-feedback analysis says what it is
    assert main(["analyze", "margins", "--law", "pd2p", "--json"]) == 0
    assert "plant input" in json.loads(capsys.readouterr().out)["point"]


@pytest.mark.parametrize("argv, pattern", [
    (["simulate", "--controller", "{bad}"], r"bad.json: missing key controller.B"),
    (["analyze", "--controller", "{bad}"], r"bad.json: missing key controller.B"),
    (["simulate", "--controller", "{good}", "--design-x0", "1,0,0,0,0,0,0,0"], r"--design-x0 applies to --law"),
    (["analyze", "floquet", "--controller", "{good}"], r"needs a state feedback"),
    (["analyze", "--law", "lqr"], r"give the analysis"),
    (["simulate", "--law", "lqr", "--controller-init", "settled"], r"applies to --controller"),
    (["simulate", "--controller", "{good}", "--t-end", "100", "--model", "nonlinear"], r"budget"),
])
def test_cli_refusals(tmp_path, capsys, argv, pattern):
    import json
    import re

    from mancal.cli.main import main

    good = _pd2p().write(tmp_path / "good.json")
    d = json.loads(good.read_text())
    del d["controller"]["B"]
    (tmp_path / "bad.json").write_text(json.dumps(d))
    argv = [a.format(bad=tmp_path / "bad.json", good=good) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(pattern, err), err


def test_model_package_plant_gives_the_same_realistic_loop(tmp_path):
    """A System from a generated model package brings its own B_t and rhs (system.plant)."""
    from mancal.model.package import write_test_package

    pkg = mancal.load_system(write_test_package(tmp_path))
    ctl = _pd2p()
    for model in ("ltp", "nonlinear"):
        a = simulate_realistic(pkg, ctl, X0, 0.002, model=model)
        b = simulate_realistic("prototype", ctl, X0, 0.002, model=model)
        assert np.allclose(a.x, b.x, rtol=1e-10, atol=1e-16)
        assert np.allclose(a.max_abs_bearing_displacement, b.max_abs_bearing_displacement, rtol=1e-10)


def test_initial_controller_state_follows_the_design(proto):
    """Without controller_init the file's initial_controller_state (what its design assumed) is used."""
    settled = _pd2p().with_results(initial_controller_state="settled")
    a = simulate_realistic(proto, settled, X0, 0.002)
    b = simulate_realistic(proto, _pd2p(), X0, 0.002, controller_init="settled")
    c = simulate_realistic(proto, _pd2p(), X0, 0.002)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    assert c.max_abs_input[0] > 10 * a.max_abs_input[0] / 2      # 13.9 A from rest, 1.16 A settled
    assert simulate_realistic(proto, settled, X0, 0.002, controller_init="zero").max_abs_input[0] > 10.0


@pytest.mark.parametrize("sampled", [False, True])
def test_hamiltonian_certifies_the_sensitivity_peaks(proto, sampled):
    from mancal.loop.controller import controller_loop
    from mancal.loop.sensitivity import _realization, hinf_peak

    ctl = _pd(None if sampled else LoopSpec(digital=None))
    cl = controller_loop(proto, ctl)
    grid = sensor_sensitivity_peaks(cl.loop, cl.K, Ts=cl.Ts)
    ham = sensor_sensitivity_peaks(cl.loop, cl.K, Ts=cl.Ts, method="hamiltonian")
    assert np.allclose(ham.peaks, grid.peaks, rtol=1e-6) and all(h >= g for h, g in zip(ham.peaks, grid.peaks))
    assert ham.mimo_peak == pytest.approx(grid.mimo_peak, rel=1e-6)
    # from no grid at all (the poles' frequencies only) the same certified value
    Acl, Bd, Ce = _realization(cl.loop, cl.K)
    v, w = hinf_peak(Acl, Bd[:, :1], Ce[:1], np.eye(1), Ts=cl.Ts)
    assert v == pytest.approx(ham.peaks[0], rel=1e-8)
    assert abs(sensor_sensitivity(cl.loop, cl.K, [w], Ts=cl.Ts)[0, 0, 0]) == pytest.approx(v, rel=1e-8)


@pytest.mark.parametrize("Ts, zeta, least", [(None, 1e-4, 1000.0), (1e-4, 1e-2, 30.0)])
def test_hamiltonian_finds_a_sharp_peak(Ts, zeta, least):
    """A lightly damped closed loop: |S| peaks at about 1/(2 zeta) in a band of width
    ~ zeta w0, between the points of a 50-point grid: the Hamiltonian value matches a dense
    scan around it to 1e-7 and bounds it from above (sampled: the hold's lag takes some of the
    damping, so a larger zeta keeps the loop stable)."""
    from mancal.loop.augment import augment
    from mancal.loop.sampled import zoh

    w0 = 100.0
    A = np.array([[0.0, 1.0], [0.0, -2 * zeta * w0]])      # G = w0^2 / (s (s + 2 zeta w0))
    B = np.array([[0.0], [w0 ** 2]])
    C = np.array([[1.0, 0.0]])
    if Ts is not None:
        A, B = zoh(A, B, Ts)
    loop = augment(A, B, C, nk=0)
    K = np.array([[-1.0]])
    assert max(abs(np.linalg.eigvals(loop.Abar + loop.Bbar @ K @ loop.Cbar))) < 1 if Ts else True
    grid = np.logspace(0, 3, 50)
    coarse = sensor_sensitivity_peaks(loop, K, Ts=Ts, omega=grid)
    exact = sensor_sensitivity_peaks(loop, K, Ts=Ts, omega=grid, method="hamiltonian")
    w_pk = 2 * np.pi * exact.peak_hz[0]
    dense = w_pk + np.linspace(-1e-3, 1e-3, 2001) * zeta * w0
    mag = np.abs(sensor_sensitivity(loop, K, dense, Ts=Ts)[:, 0, 0])
    assert exact.peaks[0] == pytest.approx(mag.max(), rel=1e-7)
    assert exact.peaks[0] >= mag.max() * (1 - 1e-12)
    assert 0 < np.argmax(mag) < dense.size - 1                 # the maximum is inside the window
    assert exact.peaks[0] > least and exact.peaks[0] >= coarse.peaks[0]
    assert exact.zones == ("D",)
