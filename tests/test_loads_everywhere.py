"""The loaded operating point wherever a limit or a figure is judged.

On a model package with static loads the plant's inputs are deviations ``du`` from the
operating input ``u_op`` (:mod:`mancal.model.loaded_plant`); the current limit is on the total
``u_op + du``. Checked here against computations written in the test: the sweep's current
bound (scipy's Lyapunov solver, the ellipsoid's maximizer by a Cholesky factor, ``u_op`` by
``brentq`` on the generated force), the overload rule shared by the sweep and ``load_system``
(at a bearing's remaining capacity), the ``simulate`` text (the simulated commands plus
``u_op``), the region of attraction's linear reference (``brentq`` on exact LTI
trajectories), the bound (the same problem written with a symmetric limit on a matrix system),
the operating point solved once per system and a point mass's supports without a position.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

import mancal
from mancal.analysis.bound import compare_designs, optimal_bound
from mancal.cli.main import main
from mancal.errors import ParameterError, ParameterWarning
from mancal.model import loaded_plant
from mancal.model.machine import MACHINE_DIR, load_machine
from mancal.model.operating_point import remaining_capacity
from mancal.model.params import MatrixSystemParameters
from mancal.sweep import parse_spec, run_sweep
from mancal.sweep.summary import format_summary

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)

G = 9.80665


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    """The horizontal machine with 400 N downwards on bearing a besides the weight."""
    tmp = tmp_path_factory.mktemp("heavy")
    text = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text().replace(
        'name = "eight_pole_horizontal"', 'name = "heavy"')
    head = 'name = "a"\nposition = -0.15    # m\n'
    (tmp / "heavy.toml").write_text(text.replace(head, f"{head}load = [0.0, -400.0]\n"))
    return mancal.load_system(write_package(tmp / "heavy.toml", tmp / "pkg"))


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)   # the centre is not an equilibrium
        return mancal.load_system(write_package("three_pole_mass", tmp_path_factory.mktemp("three") / "pkg"))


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

    # within the bias current, beyond which a coil current would be negative
    return brentq(excess, -0.999 * bias[0], 0.999 * bias[0], xtol=1e-15, rtol=1e-15)


def _ellipsoid_total_current(A, B, F, Q, R, x0, u_op) -> float:
    """``max_i max_{x' P x <= x0' P x0} |u_op,i + f_i x|`` by scipy's Lyapunov solver and the
    maximizer ``x* = sqrt(rho) L^-T w / |w|``, ``w = L^-1 f_i`` (``P = L L'``), evaluated directly."""
    Acl = A + B @ F
    P = sla.solve_continuous_lyapunov(Acl.T, -(Q + F.T @ R @ F))
    rho = float(x0 @ P @ x0)
    L = np.linalg.cholesky(P)
    best = 0.0
    for i, f in enumerate(F):
        w = sla.solve_triangular(L, f, lower=True)
        x = np.sqrt(rho) * sla.solve_triangular(L.T, w / np.linalg.norm(w), lower=False)
        assert float(x @ P @ x) == pytest.approx(rho, rel=1e-9)      # on the ellipsoid's boundary
        side = 1.0 if u_op[i] >= 0 else -1.0                          # the sense that adds to u_op
        best = max(best, abs(u_op[i] + side * float(f @ x)))
    return best


def test_sweep_current_bound_is_of_the_total_current_and_an_overload_is_reported(heavy):
    plant = heavy.plant
    cap = {c.bearing: c for c in remaining_capacity(plant.base, plant.point)}["a"].force["-y"]
    edge_in, edge_out = -400.0 - 0.99 * cap, -400.0 - 1.01 * cap
    loads = [-2000.0, edge_out, edge_in, -600.0, -400.0, 0.0, 300.0]
    spec = parse_spec({"kind": "sweep", "name": "loads", "system": str(plant.package.path),
                       "gain": {"design": "lqr"}, "parameters": {"a.load_y": {"values": loads}},
                       "scenarios": {"count": 1, "seed": 1, "chunk_size": 7}}, source="loads.toml")
    res = run_sweep(spec, scheduler="synchronous")
    table = res.table.set_index("a.load_y")
    F = np.array(res.summary["gain"]["F"])
    x0 = np.zeros(8)
    x0[0] = 1e-4                       # the spec's default x0
    I0 = plant.bias_current
    mass = plant.parameters["rotor.mass"]
    for load in (edge_in, -600.0, -400.0, 0.0, 300.0):
        row = table.loc[load]
        assert row["valid"] and row["stable"] and row["load_failure"] == ""
        s = heavy.with_parameters(**{"a.load_y": load})
        # The load sits at bearing a's plane: a carries m g / 2 - load_y, b its weight share.
        u_op = np.zeros(4)
        u_op[2] = _balance_u_y(s.plant, "a", mass * G / 2 - load)
        u_op[3] = _balance_u_y(s.plant, "b", mass * G / 2)
        # Newton stops at 1e-10 of the forces, brentq at the rounding floor.
        np.testing.assert_allclose(s.plant.operating_input, u_op, rtol=1e-8, atol=1e-12)
        assert row["operating_current"] == pytest.approx(np.max(np.abs(u_op)), rel=1e-8)
        expected = _ellipsoid_total_current(s.A, s.B, F, s.Q, s.R, x0, u_op)
        # Two Lyapunov solvers on a closed loop whose eigenvectors are well conditioned (the
        # sweep's residual check is 1e-10): 1e-7 holds the solvers' and the Newton's errors.
        assert row["current_bound"] == pytest.approx(expected, rel=1e-7)
        assert row["current_limit"] == pytest.approx(expected / I0, rel=1e-7)
        # Not the bound on |du| alone: the operating input adds to it at every nonzero load.
        du_only = _ellipsoid_total_current(s.A, s.B, F, s.Q, s.R, x0, np.zeros(4))
        assert row["current_bound"] > du_only + 0.5 * np.max(np.abs(u_op))
    # Beyond the capacity: invalid, no figures, the reason in the table; load_system refuses
    # the same scenarios (one rule, checked on both sides of the capacity).
    for load in (-2000.0, edge_out):
        row = table.loc[load]
        assert not row["valid"] and np.isnan(row["current_bound"]) and np.isnan(row["spectral_abscissa"])
        assert "exceed the capacity of bearing 'a' in -y" in row["load_failure"]
        with pytest.raises(ParameterError, match="bearing 'a' in -y"):
            heavy.with_parameters(**{"a.load_y": load})
    assert res.summary["n_load_failures"] == 2 and res.summary["n_valid"] == 5
    first = res.summary["first_load_failure"]
    assert first["scenario"] == 0 and first["reason"] == table.loc[-2000.0, "load_failure"]
    text = format_summary(res.summary)
    assert f"loads beyond the bearings' capacity (invalid): 2 scenario(s), the first 0: {first['reason']}" in text


def test_sweep_judges_each_scenario_against_its_own_bias(heavy):
    """Varying a bearing's bias current moves the limit with it: each row's current_limit is its
    bound over min(bias_a, bias_b) (differential pairs b +- u: a coil reverses at |u| = b)."""
    biases = [1.5, 2.0, 2.5]
    spec = parse_spec({"kind": "sweep", "name": "bias", "system": str(heavy.parameters.package.path),
                       "gain": {"design": "lqr"}, "parameters": {"a.bias_current": {"values": biases}},
                       "scenarios": {"count": 1, "seed": 1, "chunk_size": 3}}, source="bias.toml")
    table = run_sweep(spec, scheduler="synchronous").table.set_index("a.bias_current")
    b_bias = heavy.plant.parameters["b.bias_current"]
    for v in biases:
        row = table.loc[v]
        assert row["valid"] and row["current_limit"] == pytest.approx(row["current_bound"] / min(v, b_bias),
                                                                      rel=1e-12)
        s = heavy.with_parameters(**{"a.bias_current": v})
        assert row["operating_current"] == pytest.approx(np.max(np.abs(s.plant.operating_input)), rel=1e-9)


def _simulate_text(folder: str, x0: str, capsys) -> str:
    assert main(["simulate", "--system", folder, "--law", "lqr", "--model", "lti", "--x0", x0,
                 "--stop", "none"]) == 0
    return capsys.readouterr().out


def test_simulate_text_speaks_of_the_total_current(three, capsys):
    folder = three.parameters.source
    u_op = three.plant.operating_input
    assert u_op[1] == pytest.approx(-0.419, abs=5e-4)
    I0 = three.plant.bias_current
    F = mancal.design(three, "lqr").F
    for y in (5e-5, -1e-4):
        x0 = np.array([0.0, y, 0.0, 0.0])
        r = mancal.simulate(three, F, x0, 0.02, model="lti")
        total = r.u + u_op
        k = int(np.argmax(np.max(np.abs(total), axis=0)))
        assert three.input_names[k] == "a.u_y"
        peak = float(np.max(np.abs(total[:, k])))
        verdict = "within" if peak < I0 else "EXCEEDS"
        out = _simulate_text(folder, f"0,{y},0,0", capsys)
        assert (f"max|a.u_y| = {peak:.4g} A (the total u_op + du, u_op = {u_op[1]:.4g} A; {verdict} I_0 = "
                f"{I0:.4g} A)") in out
    # From -0.1 mm the command du reaches +2.3 A, above I_0 = 2.196 A, but the total stays within
    # (u_op = -0.419 A): within, and no current event.
    assert float(np.max(np.abs(r.u[:, 1]))) > I0 and "no limit reached" in out
    # From +0.1 mm the total starts at u_op + du(0) beyond -I_0: the event names both.
    assert main(["simulate", "--system", folder, "--law", "lqr", "--model", "lti", "--x0", "0,1e-4,0,0",
                 "--stop", "any"]) == 0
    out = capsys.readouterr().out
    du0 = float(F[1] @ np.array([0.0, 1e-4, 0.0, 0.0]))
    assert (f"current: |a.u_y| reached I_0 (a.u_y = u_op + du = {u_op[1] + du0:.4g} A, u_op = {u_op[1]:.4g} A) "
            "at t = 0 s") in out


def test_attraction_linear_reference_has_each_sense_its_room(three):
    """On the linear model the radius scales exactly; along +-y the LQR command has the sign
    opposite to the displacement, so +y has I_0 + u_op (u_op < 0) of room and -y I_0 - u_op:
    the radius at which max_t |u_op + du(t)| = I_0 on exact LTI trajectories, by brentq."""
    F = mancal.design(three, "lqr").F
    V = np.array([[0.0, 1.0], [0.0, -1.0]])
    roa = mancal.region_of_attraction(three, F, V, names=["+y", "-y"], iterations=6)
    u_op, I0 = three.plant.operating_input, three.plant.bias_current
    gap = three.plant.gap

    def excess(r: float, d: np.ndarray) -> float:
        res = mancal.simulate(three, F, r * np.r_[d, 0.0, 0.0], roa.t_end, model="lti", terminal=False,
                              t_eval=np.linspace(0.0, roa.t_end, 4001))
        over_current = np.max(np.abs(res.u + u_op)) / I0
        over_gap = np.max(np.hypot(res.x[:, 0], res.x[:, 1])) / gap
        return max(over_current, over_gap) - 1.0

    for j, d in enumerate(V):
        r_ref = brentq(lambda r: excess(r, d), 1e-7, gap, xtol=1e-13)
        # the reference samples every RK4 step, the test 4001 points: the peak is at t = 0 here
        # (a release from rest: the command is largest at once), so both agree to rounding
        assert roa.linear_radius[j] == pytest.approx(r_ref, rel=1e-6)
    assert roa.linear_radius[0] == pytest.approx((I0 + u_op[1]) / abs(F[1, 1]), rel=1e-9)
    assert roa.linear_radius[1] == pytest.approx((I0 - u_op[1]) / abs(F[1, 1]), rel=1e-9)
    assert np.all(roa.radius <= roa.failing_radius) and np.all(roa.radius > 0)


def test_bound_limits_the_total_current(three):
    """From +0.1 mm in y the optimal command pushes du_y down to -I_0 - u_op (the total at -I_0):
    the same problem as a matrix system without an operating input and with the symmetric limit
    I_0 + u_op (the upper one stays inactive) gives the same bound; from -0.1 mm no limit binds."""
    u_op, I0 = three.plant.operating_input, three.plant.bias_current
    x0 = np.array([0.0, 1e-4, 0.0, 0.0])
    b = optimal_bound(three, x0, intervals=60, gap_fraction=None)
    U = b.trajectory.u
    assert b.certified and b.active["current"] > 0
    assert float(np.min(U[:, 1])) == pytest.approx(-I0 - u_op[1], rel=1e-6)
    assert float(np.max(U[:, 1])) < 0.01 * I0
    np.testing.assert_allclose(b.max_abs_input, np.max(np.abs(U + u_op), axis=0), rtol=1e-12)
    assert b.max_abs_input[1] == pytest.approx(I0, rel=1e-6)
    shifted = mancal.load_system(MatrixSystemParameters(name="shifted", A=three.A, B=three.B, Q=three.Q,
                                                        R=three.R))
    ref = optimal_bound(shifted, x0, intervals=60, I_max=I0 + u_op[1])
    # IPOPT to 1e-10 on the scaled objective, the dual bound's quadrature margin below that;
    # the two problems differ only in their state scaling.
    assert b.cost == pytest.approx(ref.cost, rel=1e-7)
    assert b.cost > b.unconstrained_cost * (1 + 1e-4)
    mirror = optimal_bound(three, -x0, intervals=60, gap_fraction=None)
    # no limit binds: the LQR cost, less the dual bound's discretization gap (5e-6 at 60 intervals)
    assert mirror.active["current"] == 0 and mirror.cost <= mirror.unconstrained_cost
    assert mirror.cost == pytest.approx(mirror.unconstrained_cost, rel=1e-4)
    assert b.cost > mirror.cost * (1 + 1e-3)
    # LQR from -0.1 mm commands du_y up to +2.3 A > I_0 but a total within I_0: admissible.
    row = compare_designs(three, mirror, laws=("lqr",))[0]
    assert row["admissible"] and row["max_abs_input"][1] < I0 < row["max_abs_input"][1] - u_op[1]


def test_load_system_solves_the_operating_point_once(heavy, monkeypatch):
    calls = []
    real = loaded_plant.loaded_operating_point
    monkeypatch.setattr(loaded_plant, "loaded_operating_point", lambda plant: calls.append(1) or real(plant))
    s = mancal.load_system(str(heavy.parameters.package.path))
    assert len(calls) == 1
    np.testing.assert_array_equal(s.plant.operating_input, heavy.plant.operating_input)
    np.testing.assert_array_equal(s.A, s.plant.A)
    s.with_parameters(**{"a.load_y": -300.0})
    assert len(calls) == 2


_SUPPORTED = """kind = "machine"
name = "supported_mass"
[rotor]
mass = 11.0
[[bearings]]
name = "a"
topology = "three_pole"
[[supports]]
name = "spring"
stiffness = {k}
damping = 5.0
[gravity]
direction = [0.0, -1.0]
"""


def test_point_mass_support_needs_no_position(three, tmp_path):
    path = tmp_path / "supported.toml"
    path.write_text(_SUPPORTED.format(k=2.0e4))
    m = load_machine(path)
    assert m.supports[0].position == m.bearings[0].position == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        s = mancal.load_system(write_package(path, tmp_path / "pkg"))
    # The support's force -k q - c q' acts at the mass: A gains -k/m and -c/m on the accelerations;
    # it has no force at the centre, so the operating input is the bare machine's.
    mass = 11.0
    np.testing.assert_allclose(s.A[2:, :2] - three.A[2:, :2], -2.0e4 / mass * np.eye(2), rtol=1e-9,
                               atol=1e-9 * np.max(np.abs(three.A)))
    np.testing.assert_allclose(s.A[2:, 2:] - three.A[2:, 2:], -5.0 / mass * np.eye(2), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s.plant.operating_input, three.plant.operating_input, rtol=1e-9, atol=1e-12)
    # A rigid rotor still needs each support's position (its moment arm).
    rigid = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text() + (
        '\n[[supports]]\nname = "spring"\nstiffness = 1.0e4\n')
    (tmp_path / "rigid.toml").write_text(rigid)
    with pytest.raises(ParameterError, match=r"supports\[0\]\.position"):
        load_machine(tmp_path / "rigid.toml")
