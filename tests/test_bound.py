"""The constrained optimal bound (``mancal.analysis.bound``, ``mancal bound``): coarse grids, a few seconds."""
import json
import math

import numpy as np
import pytest
from scipy.integrate import trapezoid

from mancal.analysis.bound import compare_controller, compare_designs, optimal_bound, periodic_riccati
from mancal.cli.main import main
from mancal.errors import ArgumentError
from mancal.laws.lqr import lqr_gain

X0 = 1e-4 * np.eye(8)[0]   # the thesis's x0: 0.1 mm on x_c (SPEC 6)


@pytest.fixture(scope="module")
def lqr_cost(prototype):
    _, P = lqr_gain(prototype.A, prototype.B, prototype.Q, prototype.R)
    return float(X0 @ P @ X0)


@pytest.fixture(scope="module")
def lti_bound(prototype):
    return optimal_bound(prototype, X0, intervals=40)


def test_inactive_limits_give_the_lqr_cost(lti_bound, lqr_cost):
    # LQR from x0 keeps |u| <= 0.87 A < I_0 and the rotor far from 0.8 h: the limits are inactive,
    # the continuous optimum is x0'Px0, the dual bound is below it and the discrete optimum above.
    b = lti_bound
    assert b.certified and b.model == "lti" and b.terminal == "riccati"
    assert b.unconstrained_cost == pytest.approx(lqr_cost, rel=1e-12)
    assert b.cost <= lqr_cost * (1 + 1e-12) <= b.discrete_cost * (1 + 1e-12)
    assert b.cost == pytest.approx(lqr_cost, rel=1e-3)          # 40 intervals: within 1e-3
    assert b.active == {"current": 0, "gap": 0}
    assert np.all(b.max_abs_input < b.I_max) and b.I_max == pytest.approx(1.17)
    assert b.trajectory.x.shape == (41, 8) and b.trajectory.u.shape == (40, 4)
    np.testing.assert_allclose(b.trajectory.x[0], X0)


def test_bound_below_every_design(prototype, lti_bound):
    # The test: every state-feedback design from the same x0 costs at least the bound.
    rows = compare_designs(prototype, lti_bound)
    assert [r["law"] for r in rows] == ["lqr", "lqrd", "pd2p"]
    for r in rows:
        if r["failed"]:
            continue                                    # no figures for a failed design (below)
        assert r["admissible"], r                       # within I_0 and 0.8 h on the LTI model
        assert r["cost"] >= lti_bound.cost, r
        assert r["ratio"] >= 1.0
    by = {r["law"]: r["ratio"] for r in rows}
    assert by["lqr"] == pytest.approx(1.0, abs=1e-3)    # LQR is optimal when the limits are inactive
    assert by["pd2p"] > by["lqr"]


def test_failed_design_is_marked_not_shown(prototype, lti_bound):
    """LQRd from x0 with the rank-one weight x0 x0' does not converge (its gains keep growing):
    marked failed, with its message, and no cost or ratio."""
    from mancal.laws.dispatch import design

    d = design(prototype, "lqrd", x0=X0)
    row = {r["law"]: r for r in compare_designs(prototype, lti_bound, laws=("lqrd",))}["lqrd"]
    assert row["failed"] is (not d.ok)
    assert not d.converged and row["failed"] and not row["converged"]
    assert row["cost"] is None and row["ratio"] is None and row["max_abs_input"] is None
    assert row["note"].startswith("design failed: did not converge")


def test_active_current_limit_raises_the_bound(prototype, lqr_cost):
    # Holding x0 takes 0.43 A; LQR uses 0.87 A. With 0.5 A the limit is active on a stretch.
    b = optimal_bound(prototype, X0, I_max=0.5, intervals=30, refinements=1)
    assert b.active["current"] > 0
    assert np.max(b.max_abs_input) == pytest.approx(0.5, rel=1e-6)
    assert b.cost > 1.1 * lqr_cost
    # Every dual bound is below every discrete optimum (each an exact cost of an admissible input,
    # the gap limit being inactive), and the gap closes as the grid is refined.
    lbs = [c["lower_bound"] for c in b.convergence]
    discs = [c["discrete_cost"] for c in b.convergence]
    assert max(lbs) <= min(discs)
    gaps = [d - lb for d, lb in zip(discs, lbs)]
    assert gaps[1] < gaps[0]
    assert b.cost == pytest.approx(max(lbs))
    assert [c["intervals"] for c in b.convergence] == [30, 60]


def test_bound_grows_with_the_horizon(prototype):
    short = optimal_bound(prototype, X0, horizon=4e-3, I_max=0.5, intervals=30)
    long = optimal_bound(prototype, X0, horizon=12e-3, I_max=0.5, intervals=30)
    # J_T* is non-decreasing in T; both dual bounds are within 1e-3 of their J_T*.
    assert long.cost >= short.cost * (1 - 1e-3)
    assert short.cost > 0


def test_gap_limit_binds_or_is_refused(prototype):
    # A limit below what x0 already uses is refused.
    with pytest.raises(ArgumentError, match="gap limit"):
        optimal_bound(prototype, X0, gap_fraction=0.1, intervals=20)
    # Moving outwards at 0.1 m/s, the rotor overshoots to about 0.41 h at bearing a even with the
    # current saturated; a limit at 0.38 h binds, costs more, and holds at every node.
    x0 = X0.copy()
    x0[4] = 0.1
    free = optimal_bound(prototype, x0, intervals=30, gap_fraction=None)
    tight = optimal_bound(prototype, x0, intervals=30, gap_fraction=0.38)
    assert free.gap_limit is None and free.max_gap_ratio is None
    assert tight.gap_limit == pytest.approx(0.38 * 4e-4)
    assert tight.max_gap_ratio <= 1 + 1e-6 and tight.active["gap"] > 0
    assert tight.cost > free.cost
    assert tight.cost <= tight.discrete_cost


def test_periodic_riccati_bounds_the_ltp_cost_of_lqr(prototype):
    import mancal

    P0, info = periodic_riccati(prototype, 0.0)
    assert info["converged"]
    assert np.allclose(P0, P0.T) and np.all(np.linalg.eigvalsh(P0[:4, :4]) > 0)
    # The periodic LQR value is the least unconstrained cost on the time-periodic model: the
    # LTI LQR gain run on that model (simulated, 20 ms, its tail below 1e-10) costs more.
    F, _ = lqr_gain(prototype.A, prototype.B, prototype.Q, prototype.R)
    r = mancal.simulate(prototype, F, X0, 0.02, model="ltp", t_eval=np.linspace(0, 0.02, 8001), terminal=False)
    ell = np.einsum("ti,ij,tj->t", r.x, prototype.Q, r.x) + np.einsum("ti,ij,tj->t", r.u, prototype.R, r.u)
    assert trapezoid(ell, r.t) > X0 @ P0 @ X0


def test_ltp_bound(prototype):
    b = optimal_bound(prototype, X0, model="ltp", intervals=40)
    assert b.certified and b.terminal == "periodic-riccati" and b.model == "ltp"
    assert b.lower_bound == b.cost <= b.discrete_cost
    assert np.all(b.max_abs_input <= b.I_max * (1 + 1e-8))
    # The 2w ripple takes control authority away part of every period: dearer than the LTI bound.
    assert b.cost > 2 * optimal_bound(prototype, X0, intervals=20).cost
    assert b.cost >= b.unconstrained_cost * (1 - 1e-2)
    assert b.solver["riccati_periods"] > 1


def test_nonlinear_bound_is_not_certified(prototype):
    b = optimal_bound(prototype, X0, model="nonlinear", intervals=24)
    assert not b.certified and "not certified" in b.claim
    assert b.lower_bound is None and b.cost == b.discrete_cost
    assert np.all(b.max_abs_input <= b.I_max * (1 + 1e-8))
    assert b.max_gap_ratio <= 1 + 1e-6
    assert b.solver["success"] and b.solver["rk4_steps_per_interval"] >= 1
    # x0 is a quarter of the gap: the nonlinear optimum is near the time-periodic one (whose
    # unconstrained value is the terminal weight's x0'P(0)x0; 1.73e-3 here, 1.91e-3 nonlinear at N = 120).
    assert b.unconstrained_cost < b.cost < 1.5 * b.unconstrained_cost


def test_matrix_system_has_no_default_limits(academic):
    _, P = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    x0 = np.array([1e-4, 1e-4, 0, 0])
    b = optimal_bound(academic, x0, intervals=60)
    assert b.I_max == math.inf and b.gap_limit is None
    assert b.cost == pytest.approx(x0 @ P @ x0, rel=1e-3) and b.cost <= x0 @ P @ x0
    with pytest.raises(ArgumentError, match="motor-bearing"):
        optimal_bound(academic, x0, model="ltp")


@pytest.mark.parametrize("kw, pattern", [
    ({"model": "xyz"}, "model"), ({"intervals": 1}, "intervals"), ({"I_max": -1.0}, "I_max"),
    ({"gap_fraction": 1.5}, "gap_fraction"), ({"horizon": 0.0}, "horizon"), ({"refinements": 9}, "refinements"),
])
def test_bad_arguments_name_the_argument(prototype, kw, pattern):
    with pytest.raises(ArgumentError, match=pattern):
        optimal_bound(prototype, X0, **kw)


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_json(capsys):
    rc, out, err = run(capsys, "bound", "--system", "prototype", "--x0", "1e-4,0,0,0,0,0,0,0", "--model", "lti",
                       "--intervals", "30", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert {"cost", "horizon_s", "max_abs_input", "certified", "claim", "discrete_cost"} <= set(d)
    assert d["certified"] is True and len(d["max_abs_input"]) == 4 and d["cost"] > 0


def test_cli_text_and_errors(capsys):
    rc, out, err = run(capsys, "bound", "--i-max", "0.5", "--intervals", "20", "--horizon", "0.01")
    assert rc == 0, err
    assert "cost" in out and "horizon_s" in out and "max_abs_input" in out
    for argv, flag in ((["--i-max", "-1"], "--i-max"), (["--gap-fraction", "2"], "--gap-fraction"),
                       (["--intervals", "1"], "--intervals"), (["--horizon", "nan"], "--horizon"),
                       (["--x0", "1,2"], "--x0"), (["--model", "ltp", "--system", "academic"], "--model")):
        rc, _, err = run(capsys, "bound", *argv)
        assert rc == 2 and flag in err, (argv, err)
    rc, _, err = run(capsys, "bound", "--i-max", "0.3", "--intervals", "20")   # cannot hold the rotor
    assert rc == 3 and "cannot be met" in err


def test_model_package_gives_the_same_bound(prototype, tmp_path):
    # Any physical system through its plant: the prototype written as a model package.
    import mancal
    from mancal.model.package import write_test_package

    pkg = mancal.load_system(write_test_package(tmp_path / "pkg"))
    for model in ("lti", "ltp"):
        a = optimal_bound(pkg, X0, model=model, intervals=20)
        b = optimal_bound(prototype, X0, model=model, intervals=20)
        assert a.cost == pytest.approx(b.cost, rel=1e-9), model
        assert a.gap_limit == pytest.approx(b.gap_limit) and a.I_max == pytest.approx(b.I_max)


def test_output_feedback_controller_against_the_bound(prototype, lti_bound, tmp_path, capsys):
    # The thesis's PD2p realized from the sensors on the default realistic loop (sampled, with
    # amplifier and sensor dynamics): started settled it keeps I_0 and costs more than the bound;
    # started at rest its derivative kick takes 14 A -- not admissible, and flagged so.
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization

    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    settled = compare_controller(prototype, lti_bound, ctl, controller_init="settled")
    assert settled["admissible"] and settled["ratio"] > 1.2
    at_rest = compare_controller(prototype, lti_bound, ctl, controller_init="zero")
    assert not at_rest["admissible"] and max(at_rest["max_abs_input"]) > 10
    # Admissible or not, no controller beats the unconstrained LQR cost (up to the tail left out).
    assert at_rest["cost"] >= 0.999 * lti_bound.unconstrained_cost
    path = tmp_path / "ctl.json"
    path.write_text(json.dumps(ctl.to_dict()))
    rc, out, err = run(capsys, "bound", "--intervals", "20", "--controller", str(path), "--json")
    assert rc == 0, err
    (row,) = json.loads(out)["controllers"]
    assert row["file"] == str(path) and row["ratio"] > 1
    rc, _, err = run(capsys, "bound", "--controller", str(tmp_path / "missing.json"))
    assert rc == 2 and "missing.json" in err
