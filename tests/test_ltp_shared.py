"""The LTP transitions shared across start phases and the phase grid's response by columns
(mancal.loop.periodic, mancal.loop.phase_grid): each against an independent computation.

- PeriodicTransitions (one table of intervals modulo the ripple period) against the intervals
  computed one by one from each start time (interval_transitions), and B(t)'s period itself.
- The column kernel of PeriodicPhaseGrid.response against the stacked recursion of PhaseStep run
  by mancal.loop.response.propagate (the formulation it replaces), first and second derivatives.
- The response over a shorter horizon (the rows a problem keeps) against the full one, and the
  LTP rows of periodic_trajectory_constraint with rows in use against the same rows of the full
  response.
"""
from __future__ import annotations

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.loop import discrete_augment, discretize_parametrization, filtered_pd, realistic_plant, sampled_plant
from mancal.loop.constrained import LoopDerivatives, PeriodicTrajectoryLimit, periodic_trajectory_constraint
from mancal.loop.periodic import (PeriodicTransitions, interval_transitions, periodic_augment, periodic_sampled_plant,
                                  rows_horizon, time_varying_input)
from mancal.loop.phase_grid import periodic_phase_grid, ripple_period
from mancal.loop.response import propagate
from mancal.loop.spec import tie_channels

TS = 1e-4
TH = np.array([-11155.7, -21.733, -11155.7, -21.733])


@pytest.fixture(scope="module")
def system():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def plant(system):
    return realistic_plant(system)


def _par():
    return discretize_parametrization(tie_channels(filtered_pd(4, 4, tau=TS), [[1, 3], [2, 4]]), TS)


def _x0(plant, nbar, nk=4):
    x = np.zeros(nbar)
    x[: plant.N] = plant.embed(1e-4 * np.eye(8)[0])
    x[nbar - nk] = 1e-4
    return x


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_table_of_intervals_against_each_start_time(plant, system):
    P = ripple_period(system)
    Bt = time_varying_input(system)
    table = PeriodicTransitions(plant, Bt, TS, P)
    t0s = P * np.arange(8) / 8
    Phi, Gam = table.sequences(t0s, 260)
    # Ts / P = 3/125 and phases j/8: every start on the grid P/1000, at most 1000 distinct
    # intervals for the 8 x 260 asked for
    assert table.computed <= 1000 < t0s.size * 260
    for j in (0, 3, 7):
        ref_P, ref_G = interval_transitions(plant, Bt, t0s[j] + TS * np.arange(260), TS)
        # the same Magnus product at start times that differ by whole periods: the phase 2 w t
        # agrees to the rounding of t (t <= 0.03 s: 2 w t ~ 45 rad, 45 eps ~ 1e-14)
        assert _rel(Phi[j], ref_P) < 1e-12
        assert _rel(Gam[j], ref_G) < 1e-12
    # a start off every grid of small denominator: computed directly, still the same intervals
    off = 1.2345678901e-3
    P1, _ = table.sequences([off], 5)
    assert _rel(P1[0], interval_transitions(plant, Bt, off + TS * np.arange(5), TS)[0]) < 1e-15


def test_period_of_the_input(system):
    # the table rests on B(t + P) = B(t): the ripple's period from the plant protocol
    P = system.plant.period
    t = np.linspace(0.0, 3 * P, 37)
    Bt = time_varying_input(system)
    assert np.max(np.abs(Bt(t + P) - Bt(t))) <= 1e-9 * np.max(np.abs(Bt(t)))
    assert ripple_period(system) == P
    with pytest.raises(ArgumentError, match="no ripple period"):
        ripple_period(mancal.load_system("academic"))


def test_column_response_against_the_stacked_recursion(plant, system):
    par = _par()
    grid = periodic_phase_grid(plant, system, None, phases=4, nk=par.nk, steps=60)
    x0 = _x0(plant, grid.nbar)
    ref = propagate(grid.phase_step(par, TH), np.r_[x0, np.zeros(x0.size)], second=True)
    h = 0.5 * grid.spacing
    n = x0.size

    def rows(A):
        R = np.stack([A[..., :n] + h * A[..., n:], A[..., :n] - h * A[..., n:]], axis=1)
        return R.reshape((-1,) + R.shape[3:])

    got = grid.response(par, TH, x0, second=True)
    # two summation orders of the same products over 60 samples of a loop with spectral radius
    # near 1: rounding grows like k eps, well under 1e-12 of the largest entry
    for a, b in ((got.X, ref.X), (got.dX, ref.dX), (got.d2X, ref.d2X)):
        assert a.shape == rows(b).shape
        assert _rel(a, rows(b)) < 1e-12
    # a batch of points: each as if alone (the products' row count changes BLAS's summation
    # order only: rounding, k eps over the 60 samples)
    pts = np.stack([x0, 0.5 * np.roll(x0, 1)])
    both = grid.response(par, TH, pts, second=False)
    assert _rel(both.dX[1], grid.response(par, TH, pts[1], second=False).dX) < 1e-13


def test_shorter_horizon_and_rows_in_use(plant, system):
    par = _par()
    grid = periodic_phase_grid(plant, system, None, phases=2, nk=par.nk, steps=150)
    x0 = _x0(plant, grid.nbar)
    full = grid.response(par, TH, x0)
    short = grid.response(par, TH, x0, steps=70)
    per_full, per_short = 151, 71
    blocks = full.X.shape[0] // per_full
    for b in range(blocks):                 # the first 71 samples of every (phase, sign) block
        assert np.array_equal(short.X[b * per_short:(b + 1) * per_short], full.X[b * per_full:b * per_full + 71])
        assert np.array_equal(short.d2X[b * per_short:(b + 1) * per_short],
                              full.d2X[b * per_full:b * per_full + 71])
    horizon, mapped = rows_horizon([5, 151 + 64, 3 * 151 + 2], 150)
    assert horizon == 128 and mapped.tolist() == [5, 129 + 64, 3 * 129 + 2]
    assert rows_horizon([149], 150)[0] == 150

    # the constraint rows in use from the shorter response equal the same rows of the full one
    da = discrete_augment(sampled_plant(plant), par.nk)
    ev = LoopDerivatives(da, par, TH)
    c = np.eye(grid.nbar)[plant.n]                          # the first coil current
    used = np.array([3, 40, 151 + 17, 2 * 151 + 60, 3 * 151 + 1])
    lim = PeriodicTrajectoryLimit("i", c, 1.17, x0[None], grid)
    v_all, J_all, _ = periodic_trajectory_constraint(ev, lim, hessian=False)
    w = np.linspace(0.5, 2.0, used.size)
    lim_u = PeriodicTrajectoryLimit("i", c, 1.17, x0[None], grid, rows_used=used)
    v, J, H = periodic_trajectory_constraint(ev, lim_u, hessian=True, weights=w)
    assert np.allclose(v, v_all[used], rtol=1e-13, atol=0) and np.allclose(J, J_all[used], rtol=1e-13, atol=0)
    # the weighted Hessian of the rows in use, from the full response (the rows left out weigh 0)
    wf = np.zeros(v_all.size)
    wf[used] = w
    H_full = periodic_trajectory_constraint(ev, lim, hessian=True, weights=wf)[2]
    assert _rel(H, H_full) < 1e-13


def test_loop_response_over_a_shorter_horizon(plant, system):
    par = _par()
    pa = periodic_augment(periodic_sampled_plant(plant, system, steps=40), par.nk)
    x0 = _x0(plant, pa.nbar)
    full, short = pa.response(par, TH, x0), pa.response(par, TH, x0, steps=12)
    assert short.X.shape[0] == 13
    assert np.array_equal(short.X, full.X[:13]) and np.array_equal(short.d2X, full.d2X[:13])
    with pytest.raises(ArgumentError, match="steps"):
        pa.response(par, TH, x0, steps=41)
