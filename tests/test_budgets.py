"""The work estimates of a simulation and of a region of attraction, checked before they run.

The estimates live with the quantities they need (:mod:`mancal.simulation.budget`,
:func:`mancal.analysis.attraction.check_attraction_budget`); the budgets themselves in
:mod:`mancal.guards`. These tests hold the estimates to what the runs do and to the values the
refusals advertise.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mancal
from mancal.analysis.attraction import attraction_horizon, check_attraction_budget, region_of_attraction
from mancal.guards import ATTRACTION_MAX_WORK, SIMULATION_MAX_SAMPLES, SIMULATION_MAX_STEPS
from mancal.simulation.budget import check_simulation_budget, simulation_work
from mancal.simulation.simulate import simulate


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def academic():
    return mancal.load_system("academic")


def test_the_sample_count_is_what_the_simulation_returns(proto):
    # The default grid is 32 samples per ripple period (at least 2001): the estimate must count
    # the samples the simulation then returns, exactly.
    F = mancal.design(proto, "lqr").F
    for t_end in (0.004, 0.05):
        samples, _ = simulation_work(proto, t_end)
        res = simulate(proto, F, 1e-5 * np.eye(8)[0], t_end, terminal=False, limits=None)
        assert samples == res.t.size
        assert samples == max(2001, math.ceil(32 * t_end / proto.plant.period) + 1)


def test_the_step_bound_is_below_the_steps_an_explicit_method_takes(academic):
    # h rho(A + B F) <= 7 bounds DOP853's stable step from above (its real stability interval is
    # about 6), so the estimate must not exceed the steps DOP853 takes on the closed loop.
    F = mancal.design(academic, "lqr").F
    AF = academic.A + academic.B @ F
    t_end = 20.0
    _, steps = simulation_work(academic, t_end, F=F, method="DOP853")
    sol = solve_ivp(lambda t, x: AF @ x, (0.0, t_end), np.array([1.0, 0.0, 0.0, 0.0]), method="DOP853",
                    rtol=1e-8, atol=1e-12)
    rho = float(np.max(np.abs(np.linalg.eigvals(AF))))
    assert steps == pytest.approx(t_end * rho / 7.0, rel=1e-12)
    assert 0 < steps <= sol.t.size - 1


def _advertised(message: str) -> float:
    return float(re.search(r"at most --t-end ([0-9.e+-]+) s", message).group(1))


@pytest.mark.parametrize("budget", ["samples", "steps"])
def test_the_horizon_a_refusal_advertises_fits_the_budget(proto, academic, budget):
    if budget == "samples":
        system, F, t_end = proto, None, 1000.0
    else:
        system, F = academic, mancal.design(academic, "lqr").F
        t_end = 1e6
    with pytest.raises(mancal.ResourceError) as info:
        check_simulation_budget(system, t_end, F=F, flag="--t-end")
    fit = _advertised(str(info.value))
    # printed to 3 digits: 1 % below it fits, 1 % above it does not
    check_simulation_budget(system, 0.99 * fit, F=F, flag="--t-end")
    with pytest.raises(mancal.ResourceError):
        check_simulation_budget(system, 1.01 * fit, F=F, flag="--t-end")
    samples, steps = simulation_work(system, 0.99 * fit, F=F)
    assert samples <= SIMULATION_MAX_SAMPLES and steps <= SIMULATION_MAX_STEPS


def test_the_attraction_work_counts_the_trajectory_steps_of_its_run(proto):
    F = mancal.design(proto, "lqr").F
    t_end, iterations, directions = 0.004, 2, 3
    work = check_attraction_budget(proto, F, directions=directions, t_end=t_end, iterations=iterations)
    T, h = attraction_horizon(proto, F, t_end, None, 0.01)
    assert work == directions * math.ceil(T / h) * (iterations + 3)
    roa = region_of_attraction(proto, F, np.eye(4)[:directions], t_end=t_end, iterations=iterations)
    assert (roa.t_end, roa.dt) == (T, h)


def test_an_oversized_region_of_attraction_is_refused_before_it_runs(proto):
    F = mancal.design(proto, "lqr").F
    with pytest.raises(mancal.ResourceError, match="budget is 5e\\+06"):
        region_of_attraction(proto, F, t_end=2.0, iterations=1000)
    assert ATTRACTION_MAX_WORK == 5_000_000
