"""Region of attraction: the bisection boundary checked by independent (adaptive) simulations."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mancal.analysis.attraction import default_directions, integrate_batch, region_of_attraction
from mancal.plot.attraction import plot_attraction
from mancal.simulation.simulate import Limits, closed_loop_rhs, simulate
from mancal.model.systems import load_system


@pytest.fixture(scope="module")
def roa(prototype, proto_lqr):
    names, V = default_directions()
    pick = [names.index(n) for n in ("x_c", "y_d", "cyl@30deg", "con@120deg")]
    dirs = np.vstack([V[pick], -V[pick[0]]])
    return region_of_attraction(prototype, proto_lqr, dirs, names=[names[i] for i in pick] + ["-x_c"],
                                iterations=10)


def _recovers(prototype, F, x0, t_end, recovery):
    """Independent check with the adaptive DOP853 simulation: the scaled norm reaches
    recovery * |z0| before any event, within t_end."""
    r = simulate(prototype, F, x0, t_end, model="nonlinear")
    wn = math.sqrt(np.max(np.abs(np.linalg.eigvals(prototype.A[4:, :4]))))
    s = np.r_[np.ones(4), np.full(4, 1 / wn)]
    norms = np.linalg.norm(r.x * s, axis=1)
    below = np.nonzero(norms <= recovery * np.linalg.norm(x0[:4]))[0]
    if below.size == 0:
        return False, r
    return (not r.events) or r.events[0].time > r.t[below[0]], r


def test_default_directions():
    names, V = default_directions()
    assert len(names) == len(set(names)) == V.shape[0] == 24
    radius = np.maximum(np.hypot(V[:, 0], V[:, 2]), np.hypot(V[:, 1], V[:, 3]))
    np.testing.assert_allclose(radius, 1.0)
    np.testing.assert_allclose(V[:4], np.eye(4))


def test_boundary_against_adaptive_simulation(prototype, proto_lqr, roa):
    """Just inside the radius the DOP853 simulation recovers; just outside it does not."""
    for i, name in enumerate(roa.names[:3]):
        d = np.r_[roa.directions[i], np.zeros(4)]
        inside, _ = _recovers(prototype, proto_lqr, d * roa.radius[i] * 0.97, roa.t_end, roa.recovery)
        outside, r = _recovers(prototype, proto_lqr, d * roa.failing_radius[i] * 1.03, roa.t_end, roa.recovery)
        assert inside, name
        if roa.limited_by[i].startswith("initial"):
            assert r.events and r.events[0].time == 0.0
        else:
            assert not outside, name
        # the bracket is 2^-10 of [0, r_initial]
        assert roa.failing_radius[i] - roa.radius[i] <= 4e-4 / 1024 * 1.01


def test_half_turn_symmetry(roa):
    assert roa.radius[-1] == pytest.approx(roa.radius[0], rel=2e-3)


def test_nonlinear_region_within_physical_bounds(prototype, roa):
    h = prototype.parameters.h
    assert np.all(roa.radius > 0) and np.all(roa.radius < 2 * h)
    assert np.all(roa.linear_radius > 0)


def test_linear_radius_is_exact_scaling(prototype, proto_lqr, roa):
    """On the linear periodic model the limits are reached exactly at linear_radius."""
    i = 0
    d = np.r_[roa.directions[i], np.zeros(4)]
    ok = simulate(prototype, proto_lqr, d * roa.linear_radius[i] * 0.995, roa.t_end, model="ltp")
    bad = simulate(prototype, proto_lqr, d * roa.linear_radius[i] * 1.005, roa.t_end, model="ltp")
    assert not ok.events and bad.events


def test_batch_integrator_matches_solve_ivp(prototype, proto_lqr):
    x0 = np.r_[2e-5, -1e-5, 1e-5, 3e-5, 0, 0, 0, 0]
    t_end = 0.004
    ref = simulate(prototype, proto_lqr, x0, t_end, model="nonlinear", t_eval=[0, t_end])
    lim = Limits(prototype.parameters.h, prototype.parameters.I_0, np.eye(4))
    X, code, _, _ = integrate_batch(closed_loop_rhs(prototype, proto_lqr, "nonlinear"), np.vstack([x0, x0]),
                                 t_end, math.pi / prototype.parameters.w / 64, lim, proto_lqr, np.ones(8))
    assert code.tolist() == [0, 0]
    np.testing.assert_allclose(X[0, :4], ref.x[-1, :4], atol=1e-6 * 2e-5)


def test_unstable_gain_has_no_region(prototype):
    res = region_of_attraction(prototype, np.zeros((4, 8)), np.eye(4)[:1], iterations=3, t_end=0.01)
    assert res.radius[0] == 0.0 and res.limited_by[0] == "contact"


def test_bad_input(prototype, proto_lqr):
    with pytest.raises(ValueError, match="motor-bearing"):
        region_of_attraction(load_system("academic"), np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"directions must have shape \(D, 4\)"):
        region_of_attraction(prototype, proto_lqr, np.ones((2, 3)))
    with pytest.raises(ValueError, match="non-zero"):
        region_of_attraction(prototype, proto_lqr, np.zeros((1, 4)))
    with pytest.raises(ValueError, match="recovery"):
        region_of_attraction(prototype, proto_lqr, recovery=1.5)
    with pytest.raises(ValueError, match="names"):
        region_of_attraction(prototype, proto_lqr, np.eye(4), names=["a"])


def test_plot(tmp_path, prototype, roa):
    files = plot_attraction({"lqr": roa}, tmp_path / "roa.png", gap=prototype.parameters.h)
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 1000 for f in files)


def test_a_long_bisection_reports_each_halving(prototype, proto_lqr):
    """``analyze attraction`` runs for half a minute: each halving is reported as it starts."""
    said = []
    region_of_attraction(prototype, proto_lqr, np.array([[1.0, 0, 0, 0]]), names=["x_c"], iterations=2,
                         progress=said.append)
    assert said[0].startswith("bisection 1 of at most 2") and said[-1].startswith("the linear model")
