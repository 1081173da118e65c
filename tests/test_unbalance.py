"""Synchronous response to unbalance and runout (mancal.analysis.unbalance), its zones and its command."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

import mancal
from mancal.analysis.unbalance import (Runout, Unbalance, bearing_planes, disturbance_input, grade_unbalance,
                                       orbit_radius, synchronous_response)
from mancal.cli.main import main
from mancal.errors import ArgumentError
from mancal.iso import DISPLACEMENT_ZONE_LIMITS, balance_eccentricity, displacement_zone

RPM_3000 = 3000 * math.pi / 30


@pytest.fixture(scope="module")
def rotor(tmp_path_factory):
    """The 8-pole machine derived here, as ``mancal derive --topology eight_pole_rotor --out DIR`` does."""
    folder = tmp_path_factory.mktemp("pkg") / "eight_pole_rotor"
    assert main(["derive", "--topology", "eight_pole_rotor", "--out", str(folder)]) == 0
    return mancal.load_system(folder)


@pytest.fixture(scope="module")
def rotor_lqr(rotor):
    return mancal.design(rotor, "lqr").F


def _hand_assembly(m, I_xx, I_yy, sensors, plane):
    """``[0; T_D M^-1 T(l)']`` written out: z = [x, beta, y, -alpha], M = diag(m, I_yy, m, I_xx)."""
    c, d = sensors
    TD = np.array([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]], dtype=float)
    Tl = np.array([[1, plane, 0, 0], [0, 0, 1, plane]], dtype=float)
    return np.vstack([np.zeros((4, 2)), TD @ np.linalg.solve(np.diag([m, I_yy, m, I_xx]), Tl.T)])


# ----------------------------------------------------------------------------- the input matrix


@pytest.mark.parametrize("plane", [-0.2, 0.0, 0.07, 0.15])
def test_package_disturbance_input_is_the_rigid_body_assembly(rotor, plane):
    P = rotor.parameters
    hand = _hand_assembly(P["rotor.mass"], P["rotor.I_xx"], P["rotor.I_yy"], (P["c.position"], P["d.position"]), plane)
    # Entries of order 1/m .. l/I: the generated and the hand expression differ by a few roundings.
    np.testing.assert_allclose(disturbance_input(rotor, plane), hand, rtol=1e-13, atol=1e-13 * np.abs(hand).max())


def test_prototype_disturbance_input_is_the_rigid_body_assembly():
    s = mancal.load_system("prototype")
    p = s.parameters
    for plane in (-0.1, 0.0, 0.05, 0.3):
        hand = _hand_assembly(p.m, p.I_xx, p.I_yy, (p.c, p.d), plane)
        np.testing.assert_allclose(disturbance_input(s, plane), hand, rtol=1e-12, atol=1e-12 * np.abs(hand).max())


def test_disturbance_input_at_a_bearing_times_its_current_gain_is_B(rotor):
    # A second formulation: the bearing's force K_i u at its plane is what B says the input does.
    pkg, plant = rotor.plant.package, rotor.plant
    for b, plane in zip(pkg.bearings, bearing_planes(rotor)):
        G = plant.call(b.functions["current_gain"], plant.packed)
        idx = [pkg.input_names.index(n) for n in b.inputs]
        np.testing.assert_allclose(disturbance_input(rotor, plane) @ G, rotor.B[:, idx], rtol=1e-12,
                                   atol=1e-12 * np.abs(rotor.B).max())


def test_disturbance_input_is_the_derivative_of_rhs_under_a_bearing_force(rotor):
    # rhs at the bias with a perturbed coil current adds exactly the bearing's force change:
    # d rhs / d u_b = B_d(l_b) d f_b / d u_b, both by central differences off the rounding floor.
    pkg, plant = rotor.plant.package, rotor.plant
    b, plane = pkg.bearings[0], bearing_planes(rotor)[0]
    j = pkg.input_names.index(b.inputs[0])
    h = 1e-4   # A: the force is quadratic in the current, the central difference is exact but for rounding
    x, u = np.zeros(rotor.n), np.zeros(rotor.m)
    du = np.zeros(rotor.m)
    du[j] = h
    d_rhs = (rotor.plant.rhs(x, u + du, 0.0) - rotor.plant.rhs(x, u - du, 0.0)) / (2 * h)
    force = plant.package.function(b.functions["force"])
    cur = np.array([plant.parameters[name] for name in b.bias])
    dcur = b.control[:, b.inputs.index(b.inputs[0])] * h
    d_f = (force(np.zeros(2), cur + dcur, plant.packed) - force(np.zeros(2), cur - dcur, plant.packed)) / (2 * h)
    np.testing.assert_allclose(d_rhs, disturbance_input(rotor, plane) @ d_f, rtol=1e-7, atol=1e-9 * np.abs(d_rhs).max())


# ----------------------------------------------------------------------------- the response


def test_g25_at_3000_rpm_against_python_control(rotor, rotor_lqr):
    control = pytest.importorskip("control")
    imb = grade_unbalance(rotor, 2.5)                      # at the rotor's own 3000 rpm
    res = synchronous_response(rotor, imb, [RPM_3000], gain=rotor_lqr)
    Acl = rotor.A + rotor.B @ rotor_lqr                     # rotor.spin is 3000 rpm: the nominal A
    Bd = np.hstack([disturbance_input(rotor, l) for l in imb.planes])
    f = imb.forces(RPM_3000).reshape(-1)                    # [f_x1, f_y1, f_x2, f_y2]
    sys = control.ss(Acl, Bd, np.eye(rotor.n), np.zeros((rotor.n, Bd.shape[1])))
    G = control.frequency_response(sys, [RPM_3000]).complex[:, :, 0]
    X = G @ f
    # cond(j W I - A_cl) is below 1e6: both solves carry errors near 1e-10 relative.
    np.testing.assert_allclose(res.sensor[0], X[: rotor.n // 2], rtol=1e-9, atol=1e-9 * np.abs(X).max())
    np.testing.assert_allclose(res.current[0], rotor_lqr @ X, rtol=1e-9, atol=1e-9 * np.abs(rotor_lqr @ X).max())
    T = rotor.plant.sensor_to_bearing
    np.testing.assert_allclose(res.bearing[0], T @ X[: rotor.n // 2], rtol=1e-9, atol=1e-9 * np.abs(X).max())


def test_time_simulation_settles_on_the_phasor(rotor, rotor_lqr):
    # The real-valued loop driven by the rotating forces, integrated to steady state.
    from scipy.integrate import solve_ivp

    imb = Unbalance((-0.1, 0.12), (2e-5, 1e-5), (0.3, 2.0))
    w = 0.6 * RPM_3000
    A_w = rotor.with_parameters(**{"rotor.spin": w}).A       # the gyroscopic terms at that speed
    res = synchronous_response(rotor, imb, [w], gain=rotor_lqr)
    Acl = A_w + rotor.B @ rotor_lqr
    Bd = [disturbance_input(rotor, l) for l in imb.planes]
    U, ph = np.array(imb.amounts), np.array(imb.phases)

    def rhs(t, x):
        f = [Uk * w**2 * np.array([math.cos(w * t + p), math.sin(w * t + p)]) for Uk, p in zip(U, ph)]
        return Acl @ x + sum(B @ fk for B, fk in zip(Bd, f))

    decay = -float(np.max(np.linalg.eigvals(Acl).real))
    t_end = 40.0 / decay                                    # transients down by e^-40
    t_eval = t_end - np.linspace(0, 2 * math.pi / w, 7)[::-1]
    sol = solve_ivp(rhs, (0.0, t_end), np.zeros(rotor.n), method="DOP853", rtol=1e-11, atol=1e-16, t_eval=t_eval)
    expect = np.real(res.sensor[0][None, :] * np.exp(1j * w * t_eval)[:, None])
    # DOP853 at rtol 1e-11 accumulates a global error of a few 1e-7 of the amplitude over the
    # run (measured 3e-7); a wrong phase, sign or gyroscopic term would be off by order one.
    np.testing.assert_allclose(sol.y[: rotor.n // 2].T, expect, atol=2e-6 * np.abs(res.sensor).max())


def test_gyroscopic_terms_follow_the_speed(rotor):
    from mancal.analysis.unbalance import spin_matrices

    A0, A1, w0 = spin_matrices(rotor)
    w = 0.37 * w0
    np.testing.assert_allclose(A0 + (w - w0) * A1, rotor.with_parameters(**{"rotor.spin": w}).A,
                               rtol=1e-12, atol=1e-12 * np.abs(A0).max())


def test_sampled_controller_discretization_and_steady_state():
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization, controller_loop

    s = mancal.load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    imb = grade_unbalance(s, 6.3)
    w = 250.0
    res = synchronous_response(s, imb, [w], controller=ctl)
    assert res.loop == "sampled controller"
    cl = controller_loop(s, ctl)
    Ap, N, n, Ts = cl.plant.A, cl.plant.N, s.n, cl.Ts
    E = np.zeros(N, dtype=complex)
    E[:n] = sum(disturbance_input(s, l) @ f for l, f in zip(imb.planes, imb.forces(w)))
    # Gamma by quadrature of e^{A (Ts - tau)} E e^{j w tau} (independent of the block exponential)
    gam = quad_vec(lambda tau: expm(Ap * (Ts - tau)) @ E * np.exp(1j * w * tau), 0.0, Ts, epsrel=1e-12)[0]
    Phi = cl.loop.closed_loop(cl.K)
    g = np.zeros(Phi.shape[0], dtype=complex)
    g[:N] = gam
    # the real-valued sampled loop iterated from rest until the transient (rho^k) is below 1e-14
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    k_end = int(math.log(1e-14) / math.log(rho)) + 1
    x = np.zeros(Phi.shape[0])
    for k in range(k_end):
        x = Phi @ x + np.real(g * np.exp(1j * w * k * Ts))
    expect = np.real(res.sensor[0] * np.exp(1j * w * k_end * Ts))
    np.testing.assert_allclose(x[: n // 2], expect, atol=1e-8 * np.abs(res.sensor).max())


def test_runout_enters_what_the_controller_reads(rotor, rotor_lqr):
    # Runout alone: the rotor moves as if the controller chased -runout, X = (jwI - A_cl)^-1 B F rho.
    r = Runout((1e-6, 2e-6), (0.0, 1.0))
    res = synchronous_response(rotor, Unbalance((0.0,), (0.0,), (0.0,)), [RPM_3000], gain=rotor_lqr, runout=r)
    rr = r.readings()
    rho = np.concatenate([rr, 1j * RPM_3000 * rr])
    X = np.linalg.solve(1j * RPM_3000 * np.eye(rotor.n) - rotor.A - rotor.B @ rotor_lqr, rotor.B @ rotor_lqr @ rho)
    np.testing.assert_allclose(res.sensor[0], X[:4], rtol=1e-10, atol=1e-10 * np.abs(X).max())


# ----------------------------------------------------------------------------- the standards and sizes


def test_iso_14839_2_zone_boundaries():
    C = 2.5e-4
    for zone, frac in zip("ABC", DISPLACEMENT_ZONE_LIMITS):
        assert displacement_zone(frac * C * (1 - 1e-12), C) == zone
        assert displacement_zone(frac * C, C) == "ABCD"["ABC".index(zone) + 1]    # a boundary is the worse zone
    assert DISPLACEMENT_ZONE_LIMITS == (0.3, 0.4, 0.5)
    assert displacement_zone(0.0, C) == "A" and displacement_zone(10 * C, C) == "D"
    for bad in ((-1e-6, C), (1e-6, 0.0), (float("nan"), C)):
        with pytest.raises(ArgumentError):
            displacement_zone(*bad)


def test_grade_split_keeps_the_resultant_at_the_centre_of_gravity(rotor):
    imb = grade_unbalance(rotor, 2.5)
    U = rotor.parameters["rotor.mass"] * 2.5e-3 / RPM_3000
    assert math.isclose(sum(imb.amounts), U, rel_tol=1e-14)
    assert math.isclose(balance_eccentricity(2.5, RPM_3000), 2.5e-3 / RPM_3000, rel_tol=1e-15)
    assert abs(sum(u * l for u, l in zip(imb.amounts, imb.planes))) < 1e-15 * U   # no moment about the centre
    couple = grade_unbalance(rotor, 2.5, couple=True)
    assert couple.phases == (0.0, math.pi)


def test_orbit_radius_is_the_largest_sampled_radius():
    rng = np.random.default_rng(4)
    X, Y = rng.normal(size=2) + 1j * rng.normal(size=2)
    t = np.linspace(0, 2 * math.pi, 200001)
    r = np.hypot(np.real(X * np.exp(1j * t)), np.real(Y * np.exp(1j * t)))
    # the grid's step 3e-5 rad misses the maximum by at most a second-order 1e-9 relative
    assert math.isclose(float(orbit_radius(X, Y)), float(r.max()), rel_tol=1e-8)


def test_unstable_gain_is_refused(rotor):
    with pytest.raises(mancal.errors.NumericalError, match="does not stabilize"):
        synchronous_response(rotor, grade_unbalance(rotor, 2.5), [RPM_3000], gain=np.zeros((rotor.m, rotor.n)))


# ----------------------------------------------------------------------------- the command


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and "Warning" not in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("argv, pattern", [
    (["--grade", "-2.5"], "--grade must be positive"),
    (["--grade", "nan"], "--grade must be positive"),
    (["--grade", "abc"], "--grade must be a number"),
    (["--grade", "2.5", "--speed", "3000,300"], r"--speed must satisfy 0 < FROM < TO"),
    (["--grade", "2.5", "--speed", "0,300"], r"--speed must satisfy 0 < FROM < TO"),
    (["--grade", "2.5", "--speed", "300"], r"--speed must be FROM,TO"),
    ([], "needs --grade"),
    (["--grade", "2.5", "--speed-points", "1"], "--speed-points must be between"),
])
def test_bad_unbalance_input_is_one_line(argv, pattern, capsys):
    rc = main(["analyze", "unbalance", "--law", "pd2p", *argv])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert re.search(pattern, _one_line(err)), err


def test_unbalance_flag_with_another_analysis_is_refused(capsys):
    assert main(["analyze", "margins", "--law", "pd2p", "--grade", "2.5"]) == 2
    assert "--grade applies to analyze unbalance only" in _one_line(capsys.readouterr().err)


def test_command_json_reports_the_computed_response(rotor, tmp_path, capsys):
    folder = str(rotor.plant.package.path)
    assert main(["analyze", "unbalance", "--system", folder, "--law", "lqr", "--grade", "2.5",
                 "--speed", "300,3000", "--speed-points", "50", "--json",
                 "--figure", str(tmp_path / "runup")]) == 0
    doc = json.loads(capsys.readouterr().out)
    F = mancal.design(rotor, "lqr").F
    res = synchronous_response(rotor, grade_unbalance(rotor, 2.5), np.linspace(10 * math.pi, 100 * math.pi, 50),
                               gain=F)
    assert doc["worst_zone"] == res.worst_zone
    assert math.isclose(doc["peak_displacement_m"], res.peak_displacement, rel_tol=1e-9)
    assert sorted(p.rsplit(".", 1)[1] for p in doc["files"]) == ["png", "svg"]


# ----------------------------------------------------------------------------- a flexible rotor, against ROSS


def test_flexible_rotor_unbalance_against_ross_run_unbalance_response():
    """ROSS's example rotor on two collocated AMBs with a filtered PD: an unbalance on a disk.

    ROSS's ``run_unbalance_response`` of the rotor with the AMBs' tabulated coefficients as
    constant bearing coefficients at each speed, against mancal's full-order state-space loop.
    """
    pytest.importorskip("ross")
    import warnings

    import control

    from mancal.interop.ross import (BearingCoefficients, channel_controller, design_filtered_pd, example_rotor,
                                     rotor_plant, to_ross_bearing)
    from mancal.interop.ross_unbalance import flexible_unbalance_response, ross_unbalance_response

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor(collocated=True)
    bearings = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    plant = rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)
    K = channel_controller(design_filtered_pd(plant).controller, 0)
    table = np.linspace(2 * math.pi * 2, 2 * math.pi * 400, 1201)
    w = table[::60]
    disk = int(ex.rotor.disk_elements[0].n)
    U, phi = 1e-4, 0.7
    mine = flexible_unbalance_response(plant.matrices, [K, K], ex.rotor, w, disk, U, phi, ex.bearing_nodes[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ambs = [to_ross_bearing(b, control.ss2tf(K), table) for b in bearings]
        theirs = ross_unbalance_response(ex.rotor, ambs, w, disk, U, phi, ex.bearing_nodes[0])
    # Two formulations of one loop with the same coefficients (state space against ROSS's
    # dynamic stiffness): agreement to the conditioning of the lightly damped bending
    # resonances, as for the unit-force response in tests/test_ross.py (1e-7 there).
    scale = np.max(np.abs(theirs), axis=1, keepdims=True)
    assert np.max(np.abs(mine - theirs) / scale) < 1e-7
    # the orbit turns forward with the rotor: y lags x by a quarter turn where the rotor is round
    assert np.all(np.abs(theirs[:, 1] + 1j * theirs[:, 0]) < 1e-6 * scale[:, 0])


def test_continuous_controller_against_the_loop_algebra(rotor):
    """A continuous PD2p controller on the realistic loop, gyroscopics at each speed, against
    the loop closed by hand at ``j W``: mechanics, amplifier and sensor lags, ``K(j W)`` from
    python-control."""
    control = pytest.importorskip("control")
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization
    from mancal.loop.elements import LoopSpec

    sf = mancal.design(rotor, "pd2p")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [sf.p, sf.d], loop=LoopSpec(digital=None))
    imb = Unbalance((-0.05, 0.1), (3e-5, 1e-5), (0.0, 1.2))
    r = Runout((5e-7, 0.0), (0.4, 0.0))
    speeds = np.array([0.3, 1.1]) * RPM_3000
    res = synchronous_response(rotor, imb, speeds, controller=ctl, runout=r)
    assert res.loop == "continuous controller" and res.speed_dependent
    amp, sen = ctl.loop.amplifier, ctl.loop.sensor
    n, half = rotor.n, rotor.n // 2
    Cp = np.eye(n)[:half]
    for k, w in enumerate(speeds):
        A = rotor.with_parameters(**{"rotor.spin": float(w)}).A
        s = 1j * w
        P = np.linalg.inv(s * np.eye(n) - A)
        Ga = -amp.pole * amp.gain / (s - amp.pole)          # first-order lags, poles at amp.pole, sen.pole
        Gs = -sen.pole * sen.gain / (s - sen.pole)
        Kw = control.frequency_response(ctl.to_statespace(), [w]).complex[:, :, 0]
        ed = sum(disturbance_input(rotor, l) @ f for l, f in zip(imb.planes, imb.forces(w)))
        loop = rotor.B @ (Ga * Kw) @ (Gs * Cp)
        X = np.linalg.solve(np.eye(n) - P @ loop, P @ (ed + rotor.B @ (Ga * Kw) @ (Gs * r.readings())))
        # A solve of conditioning below 1e7 at these speeds: 1e-8 relative leaves a decade of margin.
        np.testing.assert_allclose(res.sensor[k], X[:half], rtol=1e-8, atol=1e-8 * np.abs(X[:half]).max())
        U = Kw @ (Gs * (Cp @ X + r.readings()))
        np.testing.assert_allclose(res.current[k], Ga * U, rtol=1e-8, atol=1e-8 * np.abs(U).max())


def test_bearing_forces_balance_the_rotor(rotor, rotor_lqr):
    """Newton on the rigid rotor in the steady state: ``-W^2 M z + j W G z`` equals the bearing
    forces' and the unbalance forces' generalized forces (the machine has no passive support)."""
    P = rotor.parameters
    w = 0.8 * RPM_3000
    imb = Unbalance((-0.12, 0.02), (2e-5, 3e-5), (0.5, -1.0))
    res = synchronous_response(rotor, imb, [w], gain=rotor_lqr)
    c, d = P["c.position"], P["d.position"]
    TD = np.array([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]], dtype=float)
    z = np.linalg.solve(TD, res.sensor[0])
    M = np.diag([P["rotor.mass"], P["rotor.I_yy"], P["rotor.mass"], P["rotor.I_xx"]])
    G = np.zeros((4, 4))
    G[1, 3], G[3, 1] = P["rotor.I_zz"] * w, -P["rotor.I_zz"] * w
    T = lambda l: np.array([[1, l, 0, 0], [0, 0, 1, l]], dtype=float)  # noqa: E731
    f = res.force[0]
    Q = sum(T(l).T @ np.array([f[k], f[2 + k]]) for k, l in enumerate(bearing_planes(rotor)))
    Q = Q + sum(T(l).T @ fk for l, fk in zip(imb.planes, imb.forces(w)))
    inertia = -w**2 * M @ z + 1j * w * G @ z
    # The bearing forces nearly cancel the unbalance (the rotor moves little): the balance is
    # judged against the unbalance forces' size, and holds to the rounding of ~1e3 N s.
    scale = np.abs(imb.forces(w)).max() * max(1.0, abs(imb.planes[0]))
    np.testing.assert_allclose(inertia, Q, atol=1e-9 * scale)
