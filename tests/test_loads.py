"""Static loads and the loaded operating point (mancal.model.operating_point, mancal.model.loaded_plant).

The operating inputs are checked against an independent balance (``brentq`` on the generated
nonlinear force, not on ``rhs`` or its Jacobian, and the first-order ``m g / 2 / k_i``), the
loaded stiffness against central finite differences of the generated force (not its generated
Jacobian), and the loaded plant by an LQR design, a nonlinear simulation and a region of
attraction about the operating point.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import mancal
from mancal.cli.main import main
from mancal.errors import ParameterError
from mancal.laws.lqr import lqr_gain
from mancal.model.loaded_plant import LoadedPlant
from mancal.model.machine import MACHINE_DIR, load_machine
from mancal.model.topology import load_topology
from mancal.model.operating_point import bearing_states, equilibrium_position, operating_point, remaining_capacity
from mancal.simulation.closed_loop import current_margin
from mancal.sweep import parse_spec, run_sweep
from mancal.sweep.scenarios import model_of

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)

G = 9.80665


def _with_load(tmp: Path, name: str, load: str) -> Path:
    """The horizontal machine with ``load`` (TOML array) on bearing a."""
    text = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text()
    text = text.replace('name = "eight_pole_horizontal"', f'name = "{name}"')
    head = 'name = "a"\nposition = -0.15    # m\n'
    text = text.replace(head, f"{head}load = {load}\n")
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def horizontal(tmp_path_factory):
    return mancal.load_system(write_package("eight_pole_horizontal", tmp_path_factory.mktemp("horizontal")))


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    """400 N downwards on bearing a besides the weight."""
    tmp = tmp_path_factory.mktemp("heavy")
    return mancal.load_system(write_package(_with_load(tmp, "heavy", "[0.0, -400.0]"), tmp / "pkg"))


def _balance_u_y(plant, bearing: str, f_y: float) -> float:
    """The u_y at which bearing ``bearing``'s generated force (rotor centred) is ``f_y``, by brentq."""
    b = next(b for b in plant.package.bearings if b.name == bearing)
    bias = np.array([plant.parameters[n] for n in b.bias])
    force = plant.package.function(b.functions["force"])
    k = b.inputs.index(f"{bearing}.u_y")

    def excess(u: float) -> float:
        ub = np.zeros(len(b.inputs))
        ub[k] = u
        return float(np.asarray(force(np.zeros(2), bias + b.control @ ub, plant.packed))[1]) - f_y

    # the bracket: up to the bias current, beyond which a coil current would be negative
    return brentq(excess, 0.0, 0.999 * bias[0], xtol=1e-15, rtol=1e-15)


def test_machine_file_states_gravity_and_loads(tmp_path):
    m = load_machine("eight_pole_horizontal")
    assert m.gravity is not None and m.gravity.g == G and m.gravity.direction == (0.0, -1.0) and m.loaded
    assert not load_machine("eight_pole_rotor").loaded
    heavy = load_machine(_with_load(tmp_path, "h", "[0.0, -400.0]"))
    assert heavy.bearings[0].load == (0.0, -400.0) and heavy.bearings[1].load is None
    for bad, words in (("[0.0]", "bearings[0].load must have 2 entries"),
                       ('"down"', "bearings[0].load must be a list")):
        with pytest.raises(ParameterError, match=r"bad\.toml: " + words.replace("[", r"\[").replace("]", r"\]")):
            load_machine(_with_load(tmp_path, "bad", bad))
    text = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text()
    for old, new, words in (("direction = [0.0, -1.0]", "direction = [0.0, -9.8]", "gravity.direction must be a unit"),
                            ("g = 9.80665 ", "g = -9.8 ", "gravity.g must not be negative"),
                            ("g = 9.80665 ", "gee = 9.8 ", "gravity.gee")):
        path = tmp_path / "grav.toml"
        path.write_text(text.replace(old, new))
        with pytest.raises(ParameterError, match=words):
            load_machine(path)


def test_loads_are_package_parameters(horizontal):
    plant = horizontal.plant
    assert isinstance(plant, LoadedPlant)
    names = plant.parameter_names
    assert {"gravity.g", "gravity.direction_x", "gravity.direction_y"} <= set(names)
    # the unloaded machine's packed vector is the horizontal one's without the gravity entries
    unloaded = mancal.load_system(write_package("eight_pole_rotor", Path(plant.package.path).parent / "plain"))
    assert unloaded.plant.parameter_names == names[:len(unloaded.plant.parameter_names)]
    assert type(unloaded.plant).__name__ == "PackagePlant"
    # at the centre with zero inputs the weight accelerates the rotor by g (y rows; 8 kg, both sensors)
    acc = plant.base.rhs(np.zeros(8), np.zeros(4), 0.0)
    np.testing.assert_allclose(acc[6:], -G, rtol=1e-12)
    np.testing.assert_allclose(acc[:6], 0.0, atol=1e-12)


def test_operating_inputs_balance_the_weight(horizontal):
    plant = horizontal.plant
    u = dict(zip(plant.input_names, plant.operating_input))
    mass = plant.parameters["rotor.mass"]
    b = plant.package.bearings[0]
    k_i = float(np.asarray(plant.package.function(b.functions["current_gain"])(plant.packed))[1, 1])
    # First order: m g / 2 per bearing (the centre of gravity midway) over the centre's gain;
    # a differential pair's force is linear in u at the centre up to (u / I_0)^2 ~ 0.2 %.
    for name in ("a.u_y", "b.u_y"):
        assert u[name] == pytest.approx(mass * G / 2 / k_i, rel=5e-3)
        assert u[name] == pytest.approx(0.0917, abs=5e-4)
        # The nonlinear balance by brentq on the force alone; Newton stops at 1e-10 of the
        # forces, brentq at the rounding floor: 1e-8 covers both.
        assert u[name] == pytest.approx(_balance_u_y(plant, name[0], mass * G / 2), rel=1e-8)
    assert abs(u["a.u_x"]) < 1e-12 and abs(u["b.u_x"]) < 1e-12
    # the loaded plant's rhs vanishes at its origin (an equilibrium) and A, B are its Jacobians there
    assert np.max(np.abs(plant.rhs(np.zeros(8), np.zeros(4), 0.0))) < 1e-10 * G
    np.testing.assert_array_equal(horizontal.A, plant.A)


def test_loaded_stiffness_against_finite_differences(heavy):
    plant = heavy.plant
    mass = plant.parameters["rotor.mass"]
    u = dict(zip(plant.input_names, plant.operating_input))
    # bearing a carries 400 N plus half the weight, b half the weight (the load is at a's plane)
    assert u["a.u_y"] == pytest.approx(_balance_u_y(plant, "a", 400.0 + mass * G / 2), rel=1e-8)
    assert u["b.u_y"] == pytest.approx(_balance_u_y(plant, "b", mass * G / 2), rel=1e-8)
    st = {s.name: s for s in bearing_states(plant.base, plant.point)}["a"]
    b = plant.package.bearings[0]
    force = plant.package.function(b.functions["force"])
    # Central differences of the generated force (not its generated Jacobian), step 1e-7 m:
    # truncation (h / gap)^2 ~ 4e-8, rounding 1e-16 * 400 N / 1e-7 m ~ 4e-7 N/m: 1e-6 relative.
    h = 1e-7
    K_fd = np.column_stack([(np.asarray(force(h * e, st.currents, plant.packed))
                             - np.asarray(force(-h * e, st.currents, plant.packed))) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(st.stiffness, K_fd, rtol=1e-6, atol=1e-6 * np.max(np.abs(K_fd)))
    # along the load the stiffness grows by tens of percent from the centre's ((u / I_0)^2 ~ 22 %)
    growth = st.stiffness[1, 1] / st.stiffness_centre[1, 1] - 1
    assert 0.1 < growth < 0.5
    assert abs(st.stiffness[0, 0] / st.stiffness_centre[0, 0] - 1) < growth
    # the plant's A carries that stiffness: its y block differs from the centred model's
    centred = mancal.load_system(write_package("eight_pole_rotor", Path(plant.package.path).parent / "centred"))
    assert np.max(np.abs(heavy.A[6:, 2:4] - centred.A[6:, 2:4])) > 0.05 * np.max(np.abs(centred.A[6:, 2:4]))


def _network_force(top, gap: float, mu0: float, fringe: float, q: np.ndarray, currents: np.ndarray) -> np.ndarray:
    """The force (N) of an ideal-iron reluctance network written here from the physics (no mancal
    code): each pole an MMF ``polarity N i`` between the stator (potential 0) and its tip, a gap
    permeance ``P_k = mu0 k_f A_k / g_k`` with ``g_k = h - q . (cos, sin) theta_k`` to the rotor,
    whose potential follows from the flux balance ``sum P_k (F_k - V_r) = 0``; the force is the
    co-energy gradient at constant MMF, ``1/2 sum (F_k - V_r)^2 dP_k/dq`` (``V_r`` stationary)."""
    theta = np.radians([p.angle for p in top.poles])
    e = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    F = np.array([p.polarity * p.turns * currents[top.coil_index(p.coil)] for p in top.poles])
    g = gap - e @ q
    P = mu0 * fringe * np.array([p.area for p in top.poles]) / g
    V = np.sum(P * F) / np.sum(P)
    return 0.5 * np.sum(((F - V) ** 2 * P / g)[:, None] * e, axis=0)


def test_loaded_stiffness_against_an_independent_network(heavy):
    """The stiffness at bearing a with 400 N on it against the network of :func:`_network_force`:
    the operating current by brentq on that network, the stiffness by central differences of it."""
    plant = heavy.plant
    top = load_topology("eight_pole")
    v = plant.parameters
    net = lambda q, i: _network_force(top, v["a.gap"], v["a.mu0"], v["a.fringing_factor"], q, i)  # noqa: E731
    bias = np.array([c.bias for c in top.coils])
    C = np.array([c.control for c in top.coils], dtype=float).reshape(len(top.coils), len(top.inputs))
    share = 400.0 + v["rotor.mass"] * G / 2
    u_y = brentq(lambda u: net(np.zeros(2), bias + C @ np.array([0.0, u]))[1] - share, 0.0, 1.9,
                 xtol=1e-15, rtol=1e-15)
    u = dict(zip(plant.input_names, plant.operating_input))
    # Newton to 1e-10 of the forces; the network's brentq at the rounding floor
    assert u["a.u_y"] == pytest.approx(u_y, rel=1e-8)
    st = {s.name: s for s in bearing_states(plant.base, plant.point)}["a"]
    i_op = bias + C @ np.array([0.0, u_y])
    # step 1e-8 m: truncation (1e-8 / 5e-4)^2 ~ 4e-10, rounding 1e-16 * 440 N / 1e-8 m ~ 4e-6 N/m
    # against 2e6 N/m: 1e-7 of the largest entry
    h = 1e-8
    K_net = np.column_stack([(net(h * e, i_op) - net(-h * e, i_op)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(st.stiffness, K_net, rtol=1e-7, atol=1e-7 * np.max(np.abs(K_net)))
    assert np.max(np.abs(st.force - net(np.zeros(2), i_op))) < 1e-9 * share


def test_remaining_capacity_reaches_saturation(horizontal):
    plant = horizontal.plant
    caps = {c.bearing: c for c in remaining_capacity(plant.base, plant.point)}
    cap = caps["a"]
    # the weight uses capacity downwards and adds it upwards; x is symmetric
    assert cap.force["+x"] == pytest.approx(cap.force["-x"], rel=1e-6)
    assert cap.force["-y"] < cap.force["+x"] < cap.force["+y"]
    assert "reaches" in cap.limits["-y"]
    # at the capacity a pole of bearing a is at B_sat (brentq to 1e-9 of the force)
    Bd = np.asarray(plant.package.function("disturbance_input")(plant.packed, -0.15))
    op = operating_point(plant.base, extra=Bd @ np.array([0.0, -cap.force["-y"]]))
    flux = {s.name: s for s in bearing_states(plant.base, op)}["a"].flux_density
    assert np.max(np.abs(flux)) == pytest.approx(plant.package.bearings[0].B_sat, rel=1e-6)


def test_load_beyond_capacity_names_bearing_and_direction(tmp_path, capsys):
    folder = write_package(_with_load(tmp_path, "overloaded", "[0.0, -2000.0]"), tmp_path / "pkg")
    with pytest.raises(ParameterError, match=r"bearing 'a' in -y"):
        mancal.load_system(folder)
    assert main(["model", "--system", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bearing 'a' in -y" in err and "B_sat" in err
    side = write_package(_with_load(tmp_path, "sideways", "[1500.0, 0.0]"), tmp_path / "side")
    with pytest.raises(ParameterError, match=r"bearing 'a' in \+x"):
        mancal.load_system(side)


def test_lqr_and_nonlinear_simulation_about_the_loaded_point(horizontal):
    s = horizontal
    F, _ = lqr_gain(s.A, s.B, s.Q, s.R)
    assert np.max(np.linalg.eigvals(s.A + s.B @ F).real) < 0
    x0 = np.zeros(8)
    x0[2] = 50e-6       # 50 um at sensor c along y, from the operating point
    r = mancal.simulate(s, F, x0, 0.05, model="nonlinear")
    assert r.x.shape[1] == 8
    # recovers to the operating point with the full nonlinear force and gravity acting
    assert np.max(np.abs(r.x[-1, :4])) < 1e-3 * 50e-6
    assert np.max(np.abs(r.x[:, :4])) < 0.5 * s.plant.gap
    # the commanded deviation settles to zero: the weight is carried by u_op
    assert np.max(np.abs(r.x[-1] @ F.T)) < 1e-3
    # the centred model's linearisation (no loads) with gravity acting would leave an offset:
    # the operating input is what carries the weight
    assert np.min(s.plant.operating_input[2:]) > 0.09


def test_region_of_attraction_about_the_loaded_point(horizontal):
    s = horizontal
    F, _ = lqr_gain(s.A, s.B, s.Q, s.R)
    dirs = np.array([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, -1.0, -1.0]])
    roa = mancal.region_of_attraction(s, F, dirs, names=["+y", "-y"], iterations=5)
    assert np.all(roa.radius > 0)
    assert np.all(roa.radius <= s.plant.gap * 1.5)
    lim = mancal.physical_limits(s)
    np.testing.assert_allclose(lim.input_offset, s.plant.operating_input)
    # the current limit applies to u_op + du: du = -u_op is zero current command, full room
    np.testing.assert_allclose(current_margin(lim, -s.plant.operating_input), lim.bias_current)
    assert current_margin(lim, np.zeros(4))[2] == pytest.approx(lim.bias_current - s.plant.operating_input[2])
    # the initial-current bracket sees the offset: the -y direction (du_y > 0 under LQR) has
    # less room than +y
    assert roa.failing_radius[1] < roa.failing_radius[0]


def test_equilibrium_position_for_zero_inputs(horizontal):
    """With no control current the rotor's unstable equilibrium lies where the bias pull balances the
    weight: y = m g / 2 / k_s up to the stiffness' growth; checked by brentq on the generated force."""
    plant = horizontal.plant.base
    eq = equilibrium_position(plant, np.zeros(4))
    b = plant.package.bearings[0]
    bias = np.array([plant.parameters[n] for n in b.bias])
    force = plant.package.function(b.functions["force"])
    weight_share = plant.parameters["rotor.mass"] * G / 2
    y = brentq(lambda q: float(np.asarray(force(np.array([0.0, q]), bias, plant.packed))[1]) - weight_share,
               0.0, 1e-4, xtol=1e-18, rtol=1e-15)
    k_s = float(np.asarray(plant.package.function(b.functions["stiffness"])(plant.packed))[1, 1])
    assert y == pytest.approx(weight_share / k_s, rel=1e-2)
    zB = plant.sensor_to_bearing @ eq.x[:4]
    # both bearings at y (the rotor symmetric about its centre of gravity); Newton to 1e-10 of the forces
    np.testing.assert_allclose(zB[2:], y, rtol=1e-7)
    np.testing.assert_allclose(zB[:2], 0.0, atol=1e-12)


def test_model_command_prints_the_loaded_point(horizontal, capsys):
    assert main(["model", "--system", str(horizontal.parameters.package.path)]) == 0
    out = capsys.readouterr().out
    assert "loaded operating point" in out and "a.u_y = 0.0916" in out
    assert "remaining load capacity (N): +x" in out and "% of B_sat" in out
    assert main(["model", "--system", str(horizontal.parameters.package.path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    op = data["operating_point"]
    assert op["inputs"]["a.u_y"] == pytest.approx(horizontal.plant.operating_input[2], rel=1e-12)
    assert [b["name"] for b in op["bearings"]] == ["a", "b"] and op["bearings"][0]["capacity"]["-y"] > 0


def test_a_load_is_a_sweep_parameter(heavy):
    folder = str(heavy.parameters.package.path)
    loads = [-600.0, -400.0, -200.0, 0.0]
    spec = parse_spec({"kind": "sweep", "name": "loads", "system": folder, "gain": {"design": "lqr"},
                       "parameters": {"a.load_y": {"values": loads}},
                       "scenarios": {"count": 1, "seed": 1, "chunk_size": 4}}, source="loads.toml")
    table = run_sweep(spec, scheduler="synchronous").table
    assert sorted(table["a.load_y"]) == loads and table["valid"].all() and table["stable"].all()
    # the sweep's matrices are those of the system re-derived at each load (its own Newton solve)
    model = model_of(heavy)
    k = model.names.index("a.load_y")
    P = np.tile(model.nominal, (len(loads), 1))
    P[:, k] = loads
    A, B = model.matrices(P)
    stiff = []
    for j, v in enumerate(loads):
        s = heavy.with_parameters(**{"a.load_y": v})
        np.testing.assert_allclose(A[j], s.A, rtol=1e-9, atol=1e-9 * np.max(np.abs(s.A)))
        np.testing.assert_allclose(B[j], s.B, rtol=1e-9, atol=1e-9 * np.max(np.abs(s.B)))
        stiff.append(bearing_states(s.plant.base, s.plant.point)[0].stiffness[1, 1])
    # the bearing stiffens with its load along y (the bias flux grows on the loaded side)
    assert all(a > b for a, b in zip(stiff, stiff[1:]))


_THREE_POLE = """kind = "machine"
name = "three_pole_mass"
[rotor]
mass = {mass}
[gravity]
direction = [0.0, -1.0]
[[bearings]]
name = "a"
topology = "three_pole"
"""


def test_three_pole_bias_force_carries_the_weight(tmp_path):
    """A point mass (2 states per axis pair, one bearing) under a 3-pole bearing whose bias pulls
    115.8 N upwards: there is no zero-input equilibrium, and the Newton solve finds the inputs."""
    (tmp_path / "m.toml").write_text(_THREE_POLE.format(mass=11.0))
    s = mancal.load_system(write_package(tmp_path / "m.toml", tmp_path / "pkg"))
    plant = s.plant
    assert plant.package.n == 4 and isinstance(plant, LoadedPlant)
    b = plant.package.bearings[0]
    bias = np.array([plant.parameters[n] for n in b.bias])
    force = plant.package.function(b.functions["force"])
    f0 = np.asarray(force(np.zeros(2), bias, plant.packed))
    assert f0[1] == pytest.approx(115.8, abs=0.05)
    weight = 11.0 * G
    k = b.inputs.index("a.u_y")

    def excess(u: float) -> float:
        ub = np.zeros(len(b.inputs))
        ub[k] = u
        return float(np.asarray(force(np.zeros(2), bias + b.control @ ub, plant.packed))[1]) - weight

    u_y = brentq(excess, -1.0, 1.0, xtol=1e-15, rtol=1e-15)
    assert u_y < 0      # the bias pulls more than the weight: the control takes some away
    u = dict(zip(plant.input_names, plant.operating_input))
    assert u["a.u_y"] == pytest.approx(u_y, rel=1e-8) and abs(u["a.u_x"]) < 1e-12
    assert np.max(np.abs(plant.rhs(np.zeros(4), np.zeros(2), 0.0))) < 1e-9 * G
    # a light rotor leaves most of the bias force to be cancelled, beyond the coil currents
    (tmp_path / "light.toml").write_text(_THREE_POLE.format(mass=2.0))
    with pytest.raises(ParameterError, match=r"bearing 'a' cannot balance the loads.*coil c1 of bearing 'a'"):
        mancal.load_system(write_package(tmp_path / "light.toml", tmp_path / "light"))


def test_loaded_plant_casadi_matches_numpy(horizontal):
    plant = horizontal.plant
    rng = np.random.default_rng(3)
    dx = np.concatenate([rng.normal(0, 2e-5, 4), rng.normal(0, 1e-2, 4)])
    du = rng.normal(0, 0.1, 4)
    # the CasADi and NumPy code are generated from one expression: rounding-level agreement,
    # 1e-9 of the accelerations (~1e3 m/s^2 at 20 um)
    scale = np.max(np.abs(plant.rhs(dx, du, 0.0)))
    np.testing.assert_allclose(np.asarray(plant.casadi("rhs")(dx, du, 0.0)).ravel(), plant.rhs(dx, du, 0.0),
                               atol=1e-9 * scale)
    J_x, J_u = plant.casadi("rhs_jacobian")(np.zeros(8), np.zeros(4), 0.0)
    np.testing.assert_allclose(np.asarray(J_x), plant.A, atol=1e-9 * np.max(np.abs(plant.A)))
    np.testing.assert_allclose(np.asarray(J_u), plant.B, atol=1e-9 * np.max(np.abs(plant.B)))
    np.testing.assert_allclose(np.asarray(plant.casadi("B_t")(0.0)), plant.B_t(0.0),
                               atol=1e-9 * np.max(np.abs(plant.B)))
    # A is the Jacobian of the loaded rhs: central differences, step 1e-9 m (1e-6 m/s on rates):
    # truncation (h / gap)^2 ~ 4e-12, rounding 1e-16 * 10 m/s^2 / 1e-9 m ~ 1e-6 1/s^2 against
    # entries of 6e5 1/s^2: 1e-6 of the largest entry holds with room
    h = np.concatenate([np.full(4, 1e-9), np.full(4, 1e-6)])
    fd = np.column_stack([(plant.rhs(h[j] * e, np.zeros(4), 0.0) - plant.rhs(-h[j] * e, np.zeros(4), 0.0)) / (2 * h[j])
                          for j, e in enumerate(np.eye(8))])
    np.testing.assert_allclose(fd, plant.A, atol=1e-6 * np.max(np.abs(plant.A)))


def test_loaded_plant_coils_are_taken_at_the_operating_input(heavy):
    """The coil equation of a loaded plant is the base's; its channel figures are taken at u_op,
    so the bias drop is that of the more loaded coil (R (I_0 + |u_op|)), not R I_0."""
    plant = heavy.plant
    coils = plant.coils
    assert coils is not None
    k = list(plant.input_names).index("a.u_y")
    u_op = float(plant.operating_input[k])
    loaded, centred = coils.channel("a.u_y"), plant.base.coils.channel("a.u_y")
    R, I0 = loaded.resistance, plant.base.bias_current
    # one coil of the differential pair carries I_0 + |u_op|: its drop is the largest
    assert loaded.bias_voltage == pytest.approx(R * (I0 + abs(u_op)), rel=1e-12)
    assert centred.bias_voltage == pytest.approx(R * I0, rel=1e-12)
    assert abs(u_op) > 0.5            # 400 N on bearing a: the figures differ for a reason


def test_synchronous_response_about_the_loaded_point(heavy):
    """The unbalance response of a loaded machine is that of its loaded linearisation: against
    python-control's frequency response of A_cl = A + B F at the operating point, and the bearing
    forces from the loaded stiffness and current gain (not the centre's)."""
    control = pytest.importorskip("control")
    from mancal.analysis.unbalance import disturbance_input, grade_unbalance, synchronous_response
    F = mancal.design(heavy, "lqr").F
    w = float(heavy.plant.omega or 0.0) or 3000 * np.pi / 30
    imb = grade_unbalance(heavy, 2.5, speed=w)
    res = synchronous_response(heavy, imb, [w], gain=F)
    Acl = heavy.A + heavy.B @ F
    Bd = np.hstack([disturbance_input(heavy, plane) for plane in imb.planes])
    sys = control.ss(Acl, Bd, np.eye(heavy.n), np.zeros((heavy.n, Bd.shape[1])))
    X = control.frequency_response(sys, [w]).complex[:, :, 0] @ imb.forces(w).reshape(-1)
    # cond(j w I - A_cl) is below 1e6: both solves carry errors near 1e-10 relative
    np.testing.assert_allclose(res.sensor[0], X[: heavy.n // 2], rtol=1e-9, atol=1e-9 * np.abs(X).max())
    st = heavy.plant.bearings()[0]
    zb, u = res.bearing[0], res.current[0]
    idx = [list(heavy.plant.input_names).index(n) for n in st.inputs]
    nb = zb.shape[0] // 2
    f_a = st.stiffness @ zb[[0, nb]] + st.gain @ u[idx]
    np.testing.assert_allclose(res.force[0][[0, nb]], f_a, rtol=1e-12, atol=1e-12 * np.abs(f_a).max())
    assert not np.allclose(st.stiffness, st.stiffness_centre, rtol=0.05)   # the load matters here
