"""Static loads and the loaded operating point (mancal.model.operating_point, mancal.model.loaded_plant).

The operating inputs are checked against an independent balance (``brentq`` on the generated
nonlinear force, not on ``rhs`` or its Jacobian, and the first-order ``m g / 2 / k_i``), the
loaded stiffness against central finite differences of the generated force (not its generated
Jacobian), and the loaded plant by an LQR design, a nonlinear simulation and a region of
attraction about the operating point.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import mancal
from mancal.errors import ParameterError
from mancal.laws.lqr import lqr_gain
from mancal.model.loaded_plant import LoadedPlant
from mancal.model.machine import MACHINE_DIR, load_machine
from mancal.model.operating_point import bearing_states, operating_point, remaining_capacity

pytest.importorskip("sympy")

G = 9.80665


def _derive(source, folder: Path) -> Path:
    from mancal.derive.package import package_files

    folder.mkdir(parents=True, exist_ok=True)
    for name, text in package_files(source).items():
        (folder / name).write_text(text)
    return folder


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
    return mancal.load_system(_derive("eight_pole_horizontal", tmp_path_factory.mktemp("horizontal")))


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    """400 N downwards on bearing a besides the weight."""
    tmp = tmp_path_factory.mktemp("heavy")
    return mancal.load_system(_derive(_with_load(tmp, "heavy", "[0.0, -400.0]"), tmp / "pkg"))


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
    unloaded = mancal.load_system(_derive("eight_pole_rotor", Path(plant.package.path).parent / "plain"))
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
    centred = mancal.load_system(_derive("eight_pole_rotor", Path(plant.package.path).parent / "centred"))
    assert np.max(np.abs(heavy.A[6:, 2:4] - centred.A[6:, 2:4])) > 0.05 * np.max(np.abs(centred.A[6:, 2:4]))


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


def test_load_beyond_capacity_names_bearing_and_direction(tmp_path):
    folder = _derive(_with_load(tmp_path, "overloaded", "[0.0, -2000.0]"), tmp_path / "pkg")
    with pytest.raises(ParameterError, match=r"bearing 'a' in -y"):
        mancal.load_system(folder)
    side = _derive(_with_load(tmp_path, "sideways", "[1500.0, 0.0]"), tmp_path / "side")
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


def test_model_command_prints_the_loaded_point(horizontal, capsys):
    from mancal.cli.main import main

    assert main(["model", "--system", str(horizontal.parameters.package.path)]) == 0
    out = capsys.readouterr().out
    assert "loaded operating point" in out and "a.u_y = 0.0916" in out
    assert "remaining load capacity (N): +x" in out and "% of B_sat" in out
