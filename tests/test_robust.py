"""Multi-model robust design: exact summed derivatives, risk measures, and stability on the set."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError, NumericalError
from mancal.laws.robust import _cvar, _MeanCost, _problems, robust_design, scenario_costs
from mancal.laws.structure import resolve_structure
from mancal.laws.structured import criterion_weight
from mancal.sweep.validation import scenario_set, validate_gain


@pytest.fixture(scope="module")
def scenarios():
    proto = mancal.load_system("prototype")
    P = proto.parameters
    out = [proto]
    for fw, fh, fi in itertools.product([0.25, 2.0], [0.9, 1.1], [0.95, 1.05]):
        out.append(proto.with_parameters(w=fw * P.w, h=fh * P.h, I_0=fi * P.I_0))
    return out


@pytest.fixture(scope="module")
def mean_design(scenarios):
    return robust_design(scenarios, "pd2p")


def test_summed_gradient_and_hessian_match_finite_differences(scenarios):
    struct = resolve_structure("pd2p", 4, 8)
    problems, scaling = _problems(scenarios, struct, criterion_weight("trace", 8))
    cost = _MeanCost(problems, np.full(len(problems), 1 / len(problems)))
    theta = scaling.to_scaled(np.array([-11155.7, -21.733]))
    e = cost.evaluate(theta, 2)
    for k in range(2):
        h = 1e-5 * max(1.0, abs(theta[k]))
        d = np.zeros(2)
        d[k] = h
        fd = (cost.evaluate(theta + d).J - cost.evaluate(theta - d).J) / (2 * h)
        # central differences: truncation ~h^2 |J'''|, relative 1e-8 is well above it and roundoff
        assert fd == pytest.approx(e.gradient[k], rel=1e-6)
        gp, gm = cost.evaluate(theta + d, 1).gradient, cost.evaluate(theta - d, 1).gradient
        np.testing.assert_allclose((gp - gm) / (2 * h), e.hessian[:, k], rtol=1e-5)
    v = np.array([0.3, -0.7])
    np.testing.assert_allclose(cost.hessian_vector(e, v), e.hessian @ v, rtol=1e-10)


def test_mean_design_is_stationary_and_beats_nominal(scenarios, mean_design):
    rd = mean_design
    assert rd.converged and rd.stabilizing and np.all(rd.abscissas < 0)
    nominal = mancal.design(scenarios[0], "pd2p").F
    J_nom, _ = scenario_costs(scenarios, nominal)
    # The robust mean cannot exceed the nominal gain's mean over the same set (it starts there
    # and only accepts decreases); strictly lower here because the set is not symmetric about it.
    assert rd.cost < np.mean(J_nom)
    assert rd.cost == pytest.approx(np.mean(rd.costs), rel=1e-12)


def test_single_scenario_is_the_structured_design(scenarios):
    rd = robust_design(scenarios[:1], "pd2p")
    d = mancal.design(scenarios[0], "structured", structure="pd2p")
    np.testing.assert_allclose(rd.theta, d.theta, rtol=1e-7)


def test_worst_and_cvar_are_ordered(scenarios, mean_design):
    worst = robust_design(scenarios, "pd2p", risk="worst")
    cvar = robust_design(scenarios, "pd2p", risk="cvar", alpha=0.5)
    assert worst.stabilizing and cvar.stabilizing
    # each design is best in its own measure (to the optimizers' tolerances)
    assert worst.cost <= mean_design.costs.max() * (1 + 1e-8)
    assert worst.cost == pytest.approx(worst.costs.max(), rel=1e-12)
    w = np.full(len(scenarios), 1 / len(scenarios))
    assert cvar.cost <= _cvar(mean_design.costs, w, 0.5) * (1 + 1e-6)
    # CVaR lies between the mean and the worst of the same costs
    assert np.mean(cvar.costs) - 1e-9 <= cvar.cost <= cvar.costs.max() + 1e-9


def test_cvar_of_atoms():
    c = np.array([1.0, 2.0, 3.0, 4.0])
    w = np.full(4, 0.25)
    assert _cvar(c, w, 0.0) == pytest.approx(2.5)
    assert _cvar(c, w, 0.5) == pytest.approx(3.5)
    assert _cvar(c, w, 0.75) == pytest.approx(4.0)


def test_start_that_fails_a_scenario_is_named(scenarios):
    bad = np.zeros((4, 8))
    with pytest.raises(NumericalError, match="scenario 0"):
        robust_design(scenarios, "pd2p", init=bad)


@pytest.mark.parametrize("kwargs, match", [
    ({"risk": "median"}, "risk"),
    ({"alpha": 1.0, "risk": "cvar"}, "alpha"),
    ({"criterion": "lambda_max"}, "criterion"),
    ({"weights": [1.0, -1.0]}, "weights"),
])
def test_bad_arguments(scenarios, kwargs, match):
    with pytest.raises(ArgumentError, match=match):
        robust_design(scenarios[:2], "pd2p", **kwargs)


def test_scenarios_of_other_sizes_refused(scenarios):
    with pytest.raises(ArgumentError, match="scenario 1"):
        robust_design([scenarios[0], mancal.load_system("academic")], "pd2p")


def test_scenario_set_and_validation():
    a = scenario_set("prototype-envelope", count=30, seed=5)
    b = scenario_set("prototype-envelope", count=30, seed=5)
    np.testing.assert_array_equal(a.A, b.A)                      # seeded: reproducible
    c = scenario_set("prototype-envelope", count=30, seed=6)
    assert not np.array_equal(a.values["w"], c.values["w"])      # another seed: other draws
    proto = mancal.load_system("prototype")
    # each scenario's A is the prototype's A at its parameters (the batched code is the model)
    i = 3
    s = proto.with_parameters(**{k: float(v[i]) for k, v in a.values.items()})
    np.testing.assert_allclose(a.A[i], s.A, rtol=1e-12, atol=1e-9)
    F = mancal.design(proto, "pd2p").F
    v = validate_gain(F, a)
    absc = [np.linalg.eigvals(a.A[j] + a.B[j] @ F).real.max() for j in range(a.size)]
    assert v.worst_abscissa == pytest.approx(max(absc), rel=1e-12)
    assert v.stable_fraction == np.mean(np.array(absc) < 0)


def test_cli_scenarios(capsys):
    import json

    from mancal.cli.main import main

    rc = main(["design", "pd2p", "--scenarios", "prototype-envelope", "--count", "20", "--validate", "500", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robust"]["stabilizing"] and out["scenarios"]["design_count"] == 20
    assert out["validation"]["robust"]["size"] == 500
    assert out["price_of_robustness"] >= 1.0 - 1e-12              # the nominal optimum is optimal at nominal
    assert out["risk_ratio"] <= 1.0 + 1e-12                        # the robust mean is optimal on the set
    rc = main(["design", "lqr", "--scenarios", "prototype-envelope"])
    assert rc == 2
    assert "pd2p and structured" in capsys.readouterr().err


def test_validation_over_a_floquet_spec_checks_the_ripple_loop():
    from mancal.analysis.floquet import floquet_analysis
    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "pd2p").F
    sample = scenario_set("prototype-envelope-floquet", count=1000, seed=20261216)
    assert sample.ripple is not None and scenario_set("prototype-envelope", count=5).ripple is None
    v = validate_gain(F, sample)
    f = v.floquet
    # Averaged-model stability alone says 100 %; the ripple loop fails somewhere in this sample.
    assert v.stable_fraction == 1.0 and f["n_unstable"] > 0 and f["n_not_integrated"] == 0
    assert v.yield_fraction == pytest.approx(1.0 - f["n_unstable"] / sample.size, abs=1e-15)

    def reference(values):
        # One scenario as a system, through the single-system Floquet analysis (tol 1e-9). The
        # sweep's monodromies use the spec's tol 1e-6: multipliers agree to ~1e-5 relative.
        return floquet_analysis(proto.with_parameters(**values), F).max_abs_multiplier

    assert f["worst_multiplier"] == pytest.approx(reference(f["worst_values"]), rel=1e-5)
    assert f["worst_multiplier"] > 1.0
    # Every scenario near or beyond the unit circle is classified as the independent analysis classifies it.
    from mancal.sweep.figures import floquet_multipliers, monodromy_scale

    mu = floquet_multipliers(sample.A, sample.B, F, *sample.ripple, monodromy_scale(proto.A), sample.floquet_tol)
    near = np.flatnonzero(mu > 0.8)
    assert near.size >= f["n_unstable"]
    ref = np.array([reference({k: float(x[i]) for k, x in sample.values.items()}) for i in near])
    np.testing.assert_allclose(mu[near], ref, rtol=1e-5)
    assert int((ref >= 1.0).sum()) == f["n_unstable"]


def test_cli_scenarios_over_a_floquet_spec_reports_ripple_failures(capsys):
    from mancal.cli.main import main

    rc = main(["design", "pd2p", "--scenarios", "prototype-envelope-floquet", "--count", "20", "--validate", "600"])
    assert rc == 0
    lines = [s for s in capsys.readouterr().out.splitlines() if s.startswith("validation on 600")]
    assert len(lines) == 2 and all("ripple loop stable (Floquet)" in s and "largest multiplier" in s for s in lines)
