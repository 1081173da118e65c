"""Designs robust over a static load range, checked against linearisations built in the test.

The scenario systems of a load sweep (``mancal.scenario_set(...).systems()``) are each linearised
at their own operating point; here every scenario's operating input is found again by ``brentq``
on the generated bearing force alone, and its ``A``, ``B`` by central differences of the generated
nonlinear ``rhs`` at that input (no Newton iteration, no generated Jacobian), and the robust and
nominal gains' closed-loop eigenvalues are taken from those.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq

import mancal
from mancal.cli.main import main
from mancal.laws.robust import robust_design, scenario_costs
from mancal.model.machine import MACHINE_DIR
from mancal.sweep import parse_spec
from mancal.sweep.spec import load_spec
from mancal.sweep.validation import scenario_set, validate_gain

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)

G = 9.80665


@pytest.fixture(scope="module")
def loadable(tmp_path_factory):
    """eight_pole_horizontal with a process load on bearing a (nominally zero): a.load_y is a parameter."""
    tmp = tmp_path_factory.mktemp("loadable")
    text = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text().replace(
        'name = "eight_pole_horizontal"', 'name = "loadable"')
    head = 'name = "a"\nposition = -0.15    # m\n'
    assert head in text
    (tmp / "loadable.toml").write_text(text.replace(head, f"{head}load = [0.0, 0.0]\n"))
    return mancal.load_system(write_package(tmp / "loadable.toml", tmp / "pkg"))


def _balance_u_y(base, bearing: str, f_y: float) -> float:
    """The u_y at which ``bearing``'s generated force (rotor centred) is ``f_y`` (N), by brentq."""
    b = next(b for b in base.package.bearings if b.name == bearing)
    bias = np.array([base.parameters[n] for n in b.bias])
    force = base.package.function(b.functions["force"])
    k = b.inputs.index(f"{bearing}.u_y")

    def excess(u: float) -> float:
        ub = np.zeros(len(b.inputs))
        ub[k] = u
        return float(np.asarray(force(np.zeros(2), bias + b.control @ ub, base.packed))[1]) - f_y

    return brentq(excess, -0.999 * bias[0], 0.999 * bias[0], xtol=1e-15, rtol=1e-15)


def _independent(system, shares: tuple[float, float]):
    """``u_op`` by brentq on the bearings' forces (``shares``: the y forces a and b carry, N) and
    ``A``, ``B`` by central differences of the generated ``rhs`` at ``(0, u_op)``."""
    base = system.plant.base
    u_op = np.zeros(4)
    u_op[2] = _balance_u_y(base, "a", shares[0])
    u_op[3] = _balance_u_y(base, "b", shares[1])
    n, m = 8, 4
    x0 = np.zeros(n)

    def f(x, u):
        return np.asarray(base.rhs(x, u, 0.0), dtype=float)

    # Steps: 1e-8 m of a 5e-4 m gap (truncation (h/g)^2 ~ 4e-10, rounding eps |f| / h well
    # below that), 1e-3 m/s (rhs is affine in the velocities), 1e-6 A of a 2 A bias.
    hx = np.r_[np.full(4, 1e-8), np.full(4, 1e-3)]
    A = np.column_stack([(f(x0 + h * e, u_op) - f(x0 - h * e, u_op)) / (2 * h) for h, e in zip(hx, np.eye(n))])
    B = np.column_stack([(f(x0, u_op + 1e-6 * e) - f(x0, u_op - 1e-6 * e)) / 2e-6 for e in np.eye(m)])
    return u_op, A, B


def _load_spec(folder, parameters, count=1, seed=1):
    return parse_spec({"kind": "sweep", "name": "loads", "system": str(folder), "gain": {"design": "pd2p"},
                       "parameters": parameters, "scenarios": {"count": count, "seed": seed}}, source="loads.toml")


def _abscissa(A, B, F) -> float:
    return float(np.max(np.linalg.eigvals(A + B @ F).real))


def test_robust_design_over_a_load_range_stabilizes_every_loaded_plant(loadable):
    folder = loadable.parameters.package.path
    mass = loadable.parameters["rotor.mass"]
    spec = _load_spec(folder, {"a.load_y": {"uniform": [-400.0, 0.0]}}, count=6, seed=3)
    train = scenario_set(spec)
    assert train.size == 6 and train.dropped == 0
    loads = train.values["a.load_y"]
    refs = []
    for i, load in enumerate(loads):
        s = loadable.with_parameters(**{"a.load_y": float(load)})
        # the load sits at bearing a's plane: a carries m g / 2 - load_y, b its weight share
        u_op, A, B = _independent(s, (mass * G / 2 - load, mass * G / 2))
        refs.append((A, B))
        # Newton stops at 1e-10 of the forces, brentq at the rounding floor
        np.testing.assert_allclose(train.operating_inputs[i], u_op, rtol=1e-8, atol=1e-12)
        # central differences: truncation ~1e-9 relative, rounding ~1e-8 of the largest entry
        np.testing.assert_allclose(train.A[i], A, rtol=1e-6, atol=1e-7 * np.max(np.abs(A)))
        np.testing.assert_allclose(train.B[i], B, rtol=1e-6, atol=1e-7 * np.max(np.abs(B)))
    # each scenario has its own plant: the loaded bearing stiffens with the load (cos^2 law)
    heavy = int(np.argmin(loads))
    assert train.A[heavy][6, 2] != pytest.approx(train.A[int(np.argmax(loads))][6, 2], rel=1e-3)

    rd = robust_design(train.systems(), "pd2p", risk="worst")
    assert rd.stabilizing and rd.converged
    ref_abscissa = np.array([_abscissa(A, B, rd.F) for A, B in refs])
    assert np.all(ref_abscissa < 0)
    # the eigenvalues of a well-damped 8x8 loop move with the matrices' 1e-6 differences
    np.testing.assert_allclose(rd.abscissas, ref_abscissa, rtol=1e-5)

    # the nominal gain, designed at no extra load, on the same training scenarios
    nominal = mancal.design(loadable, "pd2p").F
    J_nom, _ = scenario_costs(train.systems(), nominal)
    assert np.all(np.isfinite(J_nom))
    # the nominal gain is another PD2p gain: its worst training cost is no lower than the
    # minimax optimum's (the SQP's stopping rule, 1e-9 of the risk)
    assert rd.cost <= float(np.max(J_nom)) * (1 + 1e-9)

    # validation on a finer grid: 41 loads over the range, each checked against the test's own A, B
    grid = scenario_set(_load_spec(folder, {"a.load_y": {"linspace": [-400.0, 0.0, 41]}}))
    assert grid.size == 41
    for name, F in (("robust", rd.F), ("nominal", nominal)):
        v = validate_gain(F, grid)
        worst = v.worst_values["a.load_y"]
        s = loadable.with_parameters(**{"a.load_y": worst})
        _, A, B = _independent(s, (mass * G / 2 - worst, mass * G / 2))
        assert v.worst_abscissa == pytest.approx(_abscissa(A, B, F), rel=1e-5)
        assert v.yield_fraction == 1.0 and v.n_unstable == 0
        assert f"{name}: yield 100.0000%" in v.describe(name)
    # the robust gain's worst damping over the range is better than the nominal's
    assert validate_gain(rd.F, grid).worst_abscissa < validate_gain(nominal, grid).worst_abscissa


def test_scenario_set_drops_loads_beyond_the_capacity(loadable):
    """Loads beyond bearing a's remaining -y capacity (807.7 N at 1 g) are not scenarios."""
    from mancal.model.operating_point import remaining_capacity

    plant = loadable.plant
    cap = {c.bearing: c for c in remaining_capacity(plant.base, plant.point)}["a"].force["-y"]
    loads = [-1.2 * cap, -1.05 * cap, -0.95 * cap, -400.0, 0.0]
    s = scenario_set(_load_spec(plant.package.path, {"a.load_y": {"values": loads}}))
    assert s.dropped == 2 and s.values["a.load_y"].tolist() == loads[2:]
    assert np.all(np.isfinite(s.A)) and s.operating_inputs.shape == (3, 4)
    v = validate_gain(mancal.design(loadable, "pd2p").F, s)
    assert v.size == 3 and v.dropped == 2 and v.to_dict()["dropped"] == 2
    assert v.describe("nominal").endswith("; 2 further draw(s) not counted (outside the model, or loads beyond "
                                          "a bearing's capacity)")


@pytest.fixture(scope="module")
def horizontal_dir(tmp_path_factory):
    """A folder holding the derived eight_pole_horizontal package, as its docs derive it."""
    tmp = tmp_path_factory.mktemp("horizontal")
    write_package("eight_pole_horizontal", tmp / "eight_pole_horizontal")
    return tmp


def test_shipped_load_envelope_runs_on_the_derived_package(horizontal_dir, monkeypatch):
    """The shipped spec names the derived eight_pole_horizontal folder (found in the working
    directory); its scenarios are the weight m g_s along -y, each bearing carrying m g_s / 2."""
    monkeypatch.chdir(horizontal_dir)
    spec = load_spec("eight-pole-load-envelope")
    s = scenario_set(spec, count=4, seed=5)
    assert s.size == 4 and s.dropped == 0
    system = mancal.load_system("eight_pole_horizontal")
    mass = system.parameters["rotor.mass"]
    g = s.values["gravity.g"]
    assert np.all((g >= 0) & (g <= 10 * G))
    for i, gi in enumerate(g):
        si = system.with_parameters(**{"gravity.g": float(gi)})
        u_op, A, B = _independent(si, (mass * gi / 2, mass * gi / 2))
        np.testing.assert_allclose(s.operating_inputs[i], u_op, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(s.A[i], A, rtol=1e-6, atol=1e-7 * np.max(np.abs(A)))
        np.testing.assert_allclose(s.B[i], B, rtol=1e-6, atol=1e-7 * np.max(np.abs(B)))


def test_shipped_load_envelope_without_the_derived_package_says_how(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(mancal.ParameterError, match="mancal derive --topology eight_pole_horizontal"):
        scenario_set(load_spec("eight-pole-load-envelope"), count=2)


def test_design_scenarios_command_over_the_load_envelope(horizontal_dir, monkeypatch, capsys):
    """``mancal design pd2p --scenarios eight-pole-load-envelope``: the robust gain's validation is
    its closed loop on each validation scenario, recomputed here from the scenario set's own A, B."""
    monkeypatch.chdir(horizontal_dir)
    assert main(["design", "pd2p", "--scenarios", "eight-pole-load-envelope", "--count", "8", "--risk", "worst",
                 "--validate", "60", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    F = np.array(data["robust"]["F"])
    val = scenario_set(load_spec("eight-pole-load-envelope"), count=60, seed=data["scenarios"]["validation_seed"])
    absc = np.array([_abscissa(A, B, F) for A, B in zip(val.A, val.B)])
    v = data["validation"]["robust"]
    assert v["size"] == 60 and v["yield"] == float(np.mean(absc < 0)) == 1.0
    assert v["worst_abscissa"] == pytest.approx(float(absc.max()), rel=1e-12)
    assert v["worst_values"]["gravity.g"] == pytest.approx(float(val.values["gravity.g"][np.argmax(absc)]))
    # the nominal gain (designed at 1 g) on the same sample: stable, less damped at its worst
    F_nom = np.array(data["nominal"]["F"])
    nom = np.array([_abscissa(A, B, F_nom) for A, B in zip(val.A, val.B)])
    assert data["validation"]["nominal"]["worst_abscissa"] == pytest.approx(float(nom.max()), rel=1e-12)
    assert float(absc.max()) < float(nom.max()) < 0
