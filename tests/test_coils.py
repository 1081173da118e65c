"""The coil equation: generated flux linkages, their Jacobian, the per-channel figures and a
voltage-driven current step.

The generated ``flux_linkage_<b>`` is checked against a reluctance network solved here in
NumPy from the topology file (not the generated code) and against a difference quotient of the
co-energy; its Jacobian against ``inductance_<b>`` at the centre, against CasADi's algorithmic
derivative, and against the transposed current-force map (reciprocity of the co-energy). A
current step with the amplifier saturated is checked against an independent integration of
the coil equation with the network's analytic inductance.
"""
from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mancal
from mancal.model.coils import CurrentLoop, require_coils
from mancal.model.package_loader import load_model_package
from mancal.model.topology import load_topology, parse_topology
from mancal.simulation.coil_drive import simulate_coil_drive

pytest.importorskip("sympy")

from mancal.derive.package import package_files  # noqa: E402  (needs the derive extra)

V_BUS = 150.0


def _write(files: dict[str, str], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    """The eight_pole_rotor package (two 8-pole bearings on a rigid rotor) as a system."""
    folder = _write(package_files("eight_pole_rotor"), tmp_path_factory.mktemp("coils") / "eight")
    return mancal.load_system(folder)


YOKE4 = """
kind = "topology"
name = "yoke4"
inputs = ["u_x", "u_y"]
[magnetic]
gap = 5.0e-4
B_sat = 1.5
leakage_factor = 1.3
leakage_permeance = 4.0e-8
[rotor]
mass = 3.0
[yoke]
length = 0.4
area = 6.0e-4
mu_r = 3000
"""
for _name, _c, _r in [("x+", "u_x = 1.0", 0.5), ("y+", "u_y = 1.0", 0.7), ("x-", "u_x = -1.0", 0.5),
                       ("y-", "u_y = -1.0", 0.7)]:
    YOKE4 += f'[[coils]]\nname = "{_name}"\nbias = 2.0\ncontrol = {{ {_c} }}\nresistance = {_r}\n'
for _name, _angle, _pol in [("x+", 0, 1), ("y+", 90, -1), ("x-", 180, 1), ("y-", 270, -1)]:
    YOKE4 += f'[[poles]]\nangle = {_angle}\narea = 6.0e-4\nturns = 100\ncoil = "{_name}"\npolarity = {_pol}\n'


@pytest.fixture(scope="module")
def yoke(tmp_path_factory):
    """A four-pole bearing on a yoke with slot leakage and a leakage factor of 1.3: the nodal
    (non-star) path of the derivation, and the leakage factor's fixed leakage inductance."""
    d = tmp_path_factory.mktemp("yoke")
    (d / "yoke4.toml").write_text(YOKE4)
    return mancal.load_system(_write(package_files(d / "yoke4.toml"), d / "pkg"))


def _bearing_functions(system, k=0):
    pkg = system.parameters.package
    b = pkg.bearings[k]
    return {role: pkg.function(name) for role, name in b.functions.items()}, system.plant.packed


# ---------------------------------------------------------------- an independent network solve


def _star_network(top, q, i):
    """Pole fluxes of the ideal-iron star network of ``top`` at displacement ``q`` and currents
    ``i`` (in the file's coil order): permeances ``mu0 k_f A / g_k``, rotor potential
    ``V = sum P F / sum P``, ``Phi_k = P_k (F_k - V)``; returns the permeances, MMF and fluxes."""
    th = np.radians([p.angle for p in top.poles])
    g = top.gap - q[0] * np.cos(th) - q[1] * np.sin(th)
    P = top.mu0 * top.fringing_factor * np.array([p.area for p in top.poles]) / g
    coil = [top.coil_index(p.coil) for p in top.poles]
    N = np.array([p.polarity * p.turns for p in top.poles])
    F = N * np.asarray(i)[coil]
    V = P @ F / P.sum()
    return P, F, P * (F - V), N, coil


def _linkage(top, q, i):
    _, _, phi, N, coil = _star_network(top, q, i)
    psi = np.zeros(len(top.coils))
    np.add.at(psi, coil, N * phi)
    return psi


def _inductance(top, q):
    """``d psi/d i`` of the star network in closed form: ``L = B' (diag P - P P' / sum P) B``
    with ``B[k, c] = s_k N_k [coil(k) = c]`` (the MMF map)."""
    P, _, _, N, coil = _star_network(top, q, np.zeros(len(top.coils)))
    B = np.zeros((len(P), len(top.coils)))
    B[np.arange(len(P)), coil] = N
    return B.T @ (np.diag(P) - np.outer(P, P) / P.sum()) @ B


def _coenergy(top, q, i):
    """``W' = 1/2 sum_k P_k (F_k - V)^2`` (J): the co-energy of the linear network."""
    P, _, phi, _, _ = _star_network(top, q, i)
    return 0.5 * float(np.sum(phi ** 2 / P))


def test_flux_linkage_equals_an_independent_network_solve(eight):
    fns, p = _bearing_functions(eight)
    top = load_topology("eight_pole")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-0.4, 0.4, 2) * top.gap
        i = rng.uniform(-1.0, 5.0, 4)
        psi = fns["flux_linkage"](q, i, p)
        # The network's terms are of the size of psi (gaps no shorter than 0.4 h): a few ulps.
        np.testing.assert_allclose(psi, _linkage(top, q, i), rtol=1e-12, atol=1e-12 * np.abs(psi).max())


def test_flux_linkage_is_the_current_gradient_of_the_coenergy(eight):
    fns, p = _bearing_functions(eight)
    top = load_topology("eight_pole")
    rng = np.random.default_rng(2)
    h = 0.1   # A: W' is quadratic in i, so the central difference has no truncation error
    for _ in range(5):
        q = rng.uniform(-0.3, 0.3, 2) * top.gap
        i = rng.uniform(0.5, 4.0, 4)
        fd = np.array([(_coenergy(top, q, i + h * e) - _coenergy(top, q, i - h * e)) / (2 * h) for e in np.eye(4)])
        psi = fns["flux_linkage"](q, i, p)
        # Rounding only: eps |W'| / h against psi ~ W' / i, i.e. about 1e-16 * 4 A / 0.1 A.
        np.testing.assert_allclose(psi, fd, rtol=1e-12, atol=1e-12 * np.abs(psi).max())
        # and the analytic inductance of the network: psi is linear in the currents
        np.testing.assert_allclose(fns["flux_linkage_jacobian"](q, i, p)[:, 2:], _inductance(top, q), rtol=1e-12)


@pytest.mark.parametrize("which", ["eight", "yoke"])
def test_jacobian_blocks_inductance_casadi_and_reciprocity(which, request):
    system = request.getfixturevalue(which)
    fns, p = _bearing_functions(system)
    pkg = system.parameters.package
    b = pkg.bearings[0]
    L0 = fns["inductance"](p)
    bias = np.array([system.parameters[n] for n in b.bias])
    J0 = fns["flux_linkage_jacobian"](np.zeros(2), bias, p)
    # The same centre inductance by two routes through the derivation (printed expressions):
    # agreement to rounding, relative to the largest entry.
    np.testing.assert_allclose(J0[:, 2:], L0, rtol=0, atol=1e-13 * np.abs(L0).max())
    jac_ad = pkg.casadi_model.function(b.functions["flux_linkage_jacobian"])
    gap = system.plant.gap
    rng = np.random.default_rng(3)
    for _ in range(6):
        q = rng.uniform(-0.3, 0.3, 2) * gap
        i = rng.uniform(0.0, 4.0, len(b.coils))
        J = fns["flux_linkage_jacobian"](q, i, p)
        # Column by column (V s/m and H differ by four decades): AD and the printed derivative
        # are the same function differentiated two ways, equal to rounding.
        assert np.all(np.abs(np.array(jac_ad(q, i, p)) - J) <= 1e-12 * np.abs(J).max(axis=0))
        # Reciprocity: d psi/dq = (df/di)', the co-energy's mixed second derivatives; here the
        # motional block and the force Jacobian's current block come from different formulas
        # (turns x flux gradients against the virtual-work force), equal to rounding.
        Jf = fns["force_jacobian"](q, i, p)[:, 2:]
        np.testing.assert_allclose(J[:, :2], Jf.T, rtol=0, atol=1e-12 * np.abs(Jf).max())
        # linear network: psi = L(q) i exactly
        psi = fns["flux_linkage"](q, i, p)
        np.testing.assert_allclose(J[:, 2:] @ i, psi, rtol=0, atol=1e-12 * np.abs(psi).max())


def test_pole_flux_density_of_a_network_with_a_yoke(yoke):
    """The nodal network's pole flux densities at (q, i) are generated with their flux stages:
    at the centre and bias they are the bias figure ``flux_density``."""
    fns, p = _bearing_functions(yoke)
    B = fns["pole_flux_density"](np.zeros(2), np.full(4, 2.0), p)
    np.testing.assert_allclose(B, fns["flux_density"](p), rtol=1e-13)


def test_the_leakage_factor_adds_a_fixed_leakage_inductance(yoke):
    """With k_l = 1.3 the centre inductance is k_l times the network's, and the extra linkage
    does not move with the rotor (reciprocity above holds with it)."""
    fns, p = _bearing_functions(yoke)
    pkg = yoke.parameters.package
    k = pkg.index("leakage_factor")
    p1 = p.copy()
    p1[k] = 1.0
    np.testing.assert_allclose(fns["inductance"](p), 1.3 * fns["inductance"](p1), rtol=1e-13)
    q, i = np.array([1e-4, -5e-5]), np.array([2.5, 1.0, 1.5, 3.0])
    J, J1 = fns["flux_linkage_jacobian"](q, i, p), fns["flux_linkage_jacobian"](q, i, p1)
    np.testing.assert_allclose(J[:, :2], J1[:, :2], rtol=1e-13, atol=1e-13 * np.abs(J1[:, :2]).max())
    np.testing.assert_allclose(J[:, 2:] - J1[:, 2:], 0.3 * fns["inductance"](p1), rtol=1e-12,
                               atol=1e-13 * np.abs(J1[:, 2:]).max())


# ---------------------------------------------------------------- the coil equation and channels


def test_voltage_and_current_rate_are_inverse(eight):
    b = eight.plant.coils.bearing("a")
    rng = np.random.default_rng(4)
    q, dq = rng.uniform(-1e-4, 1e-4, (5, 2)), rng.uniform(-0.1, 0.1, (5, 2))
    i, di = rng.uniform(0.0, 4.0, (5, 4)), rng.uniform(-1e3, 1e3, (5, 4))
    v = b.voltage(q, dq, i, di)
    # L is well conditioned (diagonally dominant): the solve loses a few digits at most.
    np.testing.assert_allclose(b.current_rate(q, dq, i, v), di, rtol=1e-10, atol=1e-10 * np.abs(di).max())
    # the motional term is the back-EMF (d psi/dq) q': at zero current rate v = R i + back-EMF
    np.testing.assert_allclose(b.voltage(q, dq, i, 0 * di) - b.resistance * i,
                               np.einsum("nkr,nr->nk", b.motional(q, i), dq), rtol=1e-13)


def test_channel_figures_of_the_eight_pole_bearing(eight):
    coils = require_coils(eight.plant)
    top = load_topology("eight_pole")
    L_coil = 2 * top.mu0 * top.poles[0].turns ** 2 * top.poles[0].area / top.gap   # two poles in series, V = 0
    channels = coils.channels()
    assert [ch.input for ch in channels] == list(eight.input_names)
    K_i = [eight.parameters.package.function(f"current_gain_{b}")(eight.plant.packed) for b in ("a", "b")]
    for ch in channels:
        assert ch.inductance == pytest.approx(L_coil, rel=1e-13)
        assert ch.inductance == pytest.approx(0.0579, rel=1e-3)        # the file's printed 57.9 mH
        assert ch.resistance == pytest.approx(0.6, rel=1e-15) and ch.coupling < 1e-13
        assert ch.bias_voltage == pytest.approx(0.6 * 2.0, rel=1e-15)
        # Reciprocity at the channel level: c' dpsi/dq = (df/du)', so back_emf = k_i column / c'c.
        col = ch.control @ ch.control
        j = coils.bearing(ch.bearing).inputs.index(ch.input)
        np.testing.assert_allclose(ch.back_emf, K_i["ab".index(ch.bearing)][:, j] / col, rtol=1e-12,
                                   atol=1e-12 * np.abs(ch.back_emf).max())
        assert ch.slew_rate(V_BUS) == pytest.approx((V_BUS - 1.2) / L_coil, rel=1e-13)
        # a 1 A sinusoid at that frequency needs exactly the bus beside the bias drop
        w = ch.voltage_bandwidth(V_BUS, 1.0)
        assert abs(complex(ch.resistance, w * ch.inductance)) + ch.bias_voltage == pytest.approx(V_BUS, rel=1e-13)
    # Off centre the rotor couples the coils: the channel is no longer an eigen-direction of L.
    off = coils.channel("a.u_x", q=[0.2 * top.gap, 0.1 * top.gap], u=[0.5, 0, 0, 0])
    assert off.coupling > 0.01 and off.inductance > channels[0].inductance
    assert off.bias_voltage == pytest.approx(0.6 * 2.5, rel=1e-15)


def test_resistance_is_a_sweepable_parameter(eight):
    plant = mancal.load_system(eight.parameters.replace(**{"a.coil_resistance": 2.0})).plant
    assert plant.coils.channel("a.u_x").resistance == 2.0
    assert plant.coils.channel("b.u_x").resistance == pytest.approx(0.6)


def test_resistance_key_of_a_topology_file(tmp_path):
    base = Path(load_topology("eight_pole").source).read_text()
    good = parse_topology(_toml(base.replace("resistance = 0.6  # ohm", "", 1)), "t.toml")
    assert good.coils[0].resistance == 1.0 and good.coils[1].resistance == 0.6   # the documented default
    bad = _toml(base.replace("resistance = 0.6", "resistance = -0.6", 1))
    with pytest.raises(mancal.ParameterError, match=r"coils\[0\]\.resistance"):
        parse_topology(bad, "t.toml")


def _toml(text: str) -> dict:
    import tomllib
    return tomllib.loads(text)


def test_plants_without_coil_data_say_why(eight, tmp_path):
    assert mancal.load_system("academic").plant.coils is None
    with pytest.raises(mancal.ArgumentError, match="model package of DC coils"):
        require_coils(mancal.load_system("academic").plant)
    # A package written before the coil equation: its manifest lists no flux_linkage functions.
    src = eight.parameters.package.path
    old = tmp_path / "old"
    old.mkdir()
    for f in src.iterdir():
        if f.is_file():
            (old / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((old / "manifest.json").read_text())
    for b in manifest["bearings"]:
        for role in ("flux_linkage", "flux_linkage_jacobian"):
            del b["functions"][role]
    (old / "manifest.json").write_text(json.dumps(manifest))
    plant = mancal.load_system(old).plant
    assert plant.coils is None
    with pytest.raises(mancal.ArgumentError, match="regenerate"):
        require_coils(plant)
    manifest["bearings"][0]["coils"][0]["resistance_parameter"] = "no.such"
    (old / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(mancal.ParameterError, match=r"coils\[0\]\.resistance_parameter"):
        load_model_package(old)


# ---------------------------------------------------------------- the current loop


def test_bandwidth_against_python_control():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(5)
    for _ in range(5):
        L, R = rng.uniform(0.005, 0.1), rng.uniform(0.1, 5.0)
        loop = CurrentLoop(kp=rng.uniform(10, 500), ki=rng.uniform(0, 5e4), v_bus=V_BUS)
        T = control.feedback(control.tf([loop.kp, loop.ki], [1, 0]) * control.tf([1], [L, R]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bw = float(control.bandwidth(T, dbdrop=-10 * math.log10(2.0)))   # |T|^2 = 1/2
        # python-control finds the drop below its DC gain (here T(0) = 1) numerically; the
        # closed form is exact, so the agreement is that root finder's tolerance.
        assert loop.bandwidth(L, R) == pytest.approx(bw, rel=1e-6)
    cancel = CurrentLoop.for_bandwidth(0.058, 0.6, 1000.0, V_BUS)
    assert cancel.ki / cancel.kp == pytest.approx(0.6 / 0.058) and cancel.bandwidth(0.058, 0.6) == pytest.approx(1000.0)


def test_current_step_with_the_voltage_saturated(eight):
    """A 1 A step of a.u_x at the centre: x+ from 2 to 3 A, x- from 2 to 1 A, on a 150 V bus.

    The PI loop designed for 1 kHz asks kp * 1 A = 364 V: the amplifiers saturate and the
    currents slew at (V_bus -+ R i)/L, about 2.6 A/ms, until the loop takes over.
    """
    coils = eight.plant.coils.bearing("a")
    ch = eight.plant.coils.channel("a.u_x")
    loop = CurrentLoop.for_bandwidth(ch.inductance, ch.resistance, 2 * np.pi * 1000.0, V_BUS)
    i_ref = coils.currents([1.0, 0.0])
    t = np.linspace(0.0, 1.5e-3, 601)
    res = simulate_coil_drive(coils, loop, i_ref, 1.5e-3, t_eval=t)

    # The independent integration: the analytic inductance of the network at the centre (one
    # horseshoe: two poles of N turns in series, the rotor potential zero by symmetry), the loop
    # written here, SciPy's Radau (a different method from the simulator's DOP853).
    top = load_topology("eight_pole")
    L = 2 * top.mu0 * top.poles[0].turns ** 2 * top.poles[0].area / top.gap
    R, kp, ki, Tt = 0.6, loop.kp, loop.ki, loop.kp / loop.ki

    def rhs(_, y):
        i, z = y[:4], y[4:]
        e = i_ref - i
        w = kp * e + ki * z
        v = np.clip(w, -V_BUS, V_BUS)
        return np.concatenate([(v - R * i) / L, e + (v - w) / (ki * Tt)])

    y0 = np.concatenate([coils.bias, R * coils.bias / ki])
    ref = solve_ivp(rhs, (0.0, 1.5e-3), y0, method="Radau", t_eval=t, rtol=1e-11, atol=1e-12, max_step=2e-6)
    # Both integrate to rtol ~1e-10, but the kink where the command leaves the limit is
    # resolved only to the step control's accuracy there (Radau's max_step 2 us against the
    # kink's curvature): 1e-7 A is about seven times the 1.5e-8 A seen, 1e-7 of the step.
    np.testing.assert_allclose(res.i, ref.y[:4].T, rtol=0, atol=1e-7)

    # While saturated, the closed form of L i' = +-V_bus - R i: an exponential towards
    # +-V_bus/R, i.e. a slope (V_bus -+ R i)/L.
    sat = res.saturated[:, 0] & res.saturated[:, 2]
    assert sat[1] and not sat[-1]
    ts = t[sat]
    for k, sign in ((0, 1.0), (2, -1.0)):
        closed = sign * V_BUS / R + (2.0 - sign * V_BUS / R) * np.exp(-R * ts / L)
        # DOP853 at rtol 1e-10 of a smooth exponential: 3e-14 A seen, 1e-9 A (1e-9 of the step) allowed
        np.testing.assert_allclose(res.i[sat, k], closed, rtol=0, atol=1e-9)
        slope = np.gradient(res.i[:, k], t)[1:int(sat.sum()) - 1]
        expected = (sign * V_BUS - R * res.i[1:int(sat.sum()) - 1, k]) / L
        # central differences of a nearly straight exponential (curvature R/L over 2.5 us
        # steps): 1e-4 relative
        np.testing.assert_allclose(slope, expected, rtol=1e-4)
    assert np.max(np.abs(res.v)) <= V_BUS
    assert res.switches[0][2] == "leaves saturation" and res.switches[0][0] == pytest.approx(ts[-1], abs=3e-6)
    # The command leaves the limit when the proportional part alone is below the bus, with an
    # error of about V_bus/kp = 0.41 A left: after a slew of 0.59 A at 2.57 A/ms, 0.23 ms. The
    # integrator's growth meanwhile (ki int e of about 1 V of the 150 V) and the slope's change
    # with the current (R 0.6 A / V_bus, 0.2 %) move it by a few percent.
    assert res.switches[0][0] == pytest.approx((1.0 - V_BUS / kp) / ((V_BUS - R * 2.3) / L), rel=0.05)
    # After the limit the pole-cancelling loop is first order at its 1 kHz bandwidth (the
    # back-calculated integrator left no slow mode): e(t) = e(t_1) exp(-w_b (t - t_1)).
    # Anchored at the first output after the switch; 1e-8 A is ten times the 9e-10 A seen.
    t1 = next(ts_ for ts_, k, what in res.switches if k == 0 and what == "leaves saturation")
    after = np.flatnonzero(t > t1)
    e = i_ref[0] - res.i[after, 0]
    np.testing.assert_allclose(e, e[0] * np.exp(-2 * np.pi * 1000.0 * (t[after] - t[after[0]])), rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.i[-1], i_ref, atol=2e-4)
    # the y coils are not driven and stay at bias
    np.testing.assert_allclose(res.i[:, [1, 3]], 2.0, atol=1e-9)
    assert math.isfinite(loop.bandwidth(ch.inductance, ch.resistance))


def test_energy_balance_with_the_rotor_moving(eight):
    """Power into the coils = resistive loss + rate of magnetic energy + mechanical power.

    The rotor crosses the bearing at 0.1 m/s (x from -0.1 mm to +0.1 mm in 2 ms) while the loops
    step a.u_x by 0.05 A (unsaturated). Over the run, int v.i dt = int R i^2 dt + dW + int f.q' dt,
    with W = 1/2 psi.i (a linear network's energy equals its co-energy) and f the generated
    force_a: the coil equation's back-EMF is what pays for the mechanical work.
    """
    from scipy.integrate import simpson

    coils = eight.plant.coils.bearing("a")
    ch = eight.plant.coils.channel("a.u_x")
    loop = CurrentLoop.for_bandwidth(ch.inductance, ch.resistance, 2 * np.pi * 1000.0, V_BUS)
    speed = np.array([0.1, 0.0])
    motion = lambda t: (np.array([-1e-4, 0.0]) + speed * t, speed)  # noqa: E731
    t = np.linspace(0.0, 2e-3, 4001)
    res = simulate_coil_drive(coils, loop, coils.currents([0.05, 0.0]), 2e-3, motion=motion, t_eval=t)
    assert not res.saturated.any()
    fns, p = _bearing_functions(eight)
    q = np.array([motion(tk)[0] for tk in t])
    W = 0.5 * np.einsum("nk,nk->n", fns["flux_linkage"](q, res.i, p), res.i)
    electrical = simpson(np.einsum("nk,nk->n", res.v, res.i), x=t)
    loss = simpson(np.einsum("k,nk->n", coils.resistance, res.i ** 2), x=t)
    mechanical = simpson(fns["force"](q, res.i, p) @ speed, x=t)
    # Simpson's rule on 4000 intervals of smooth signals (the unsaturated loop): its error,
    # dt^4 / 180 times the fourth derivative of v.i times T, and the integration's rtol 1e-10
    # bound the balance; 2e-12 of the terms is seen, 1e-10 allowed.
    balance = electrical - loss - (W[-1] - W[0]) - mechanical
    assert abs(balance) <= 1e-10 * max(abs(electrical), abs(loss), abs(W[-1] - W[0]))
    assert abs(mechanical) > 0.01 * abs(electrical)      # the motion's term is not negligible
