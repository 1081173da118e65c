"""Block-structured controllers (:mod:`mancal.loop.blocks`, nonaffine ``K(theta)``) on the
time-periodic (LTP) sampled loop: the LTV response, the phase grid with its margin and the
constraint rows against finite differences, the stacked reference recursion against the
column-batched one, and the prototype's notch design under an LTP current limit.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.loop.constrained import (LoopDerivatives, PeriodicTrajectoryLimit, TrajectoryLimit,
                                     periodic_trajectory_constraint, trajectory_constraint)
from mancal.loop.periodic import periodic_augment, periodic_response, periodic_sampled_plant
from mancal.loop.phase_grid import periodic_phase_grid, ripple_period
from mancal.loop.response import propagate
from mancal.loop.spec import load_spec
from mancal.simulation.fast_realistic import simulate_realistic_batch
from mancal.synthesis.spec_design import DesignSetup, design_from_spec

# central differences of a response ~1e-4 (m, A) in log-parametrized block parameters of order
# 1: truncation ~h^2 ~ 1e-10 relative, rounding ~1e-16 / h ~ 1e-11 relative, both far below the
# tolerance 1e-6 of the largest derivative; the curvature term is ~10 % of the second
# derivatives (checked), so a missing one fails by four orders of magnitude
H_FD = 1e-5
TOL = 1e-6


@pytest.fixture(scope="module")
def setup():
    return DesignSetup(load_spec("proto-pd-notch"), mancal.load_system("prototype"), True)


def _theta(st):
    return st.theta0 + np.linspace(-0.04, 0.04, st.par.size)


def _fd(fun, th, j):
    e = np.zeros(th.size)
    e[j] = H_FD
    return (fun(th + e) - fun(th - e)) / (2 * H_FD)


def test_ltv_response_of_a_block_map_against_finite_differences(setup):
    st = setup
    pa = periodic_augment(periodic_sampled_plant(st.plant, st.system, st.spec.loop.digital, steps=25), st.par.nk)
    th = _theta(st)
    x0 = np.vstack([st.x0, -0.5 * st.x0])
    r = periodic_response(pa, st.par, th, x0)
    assert not st.par.affine and r.d2X.shape == (2, 26, st.par.size, st.par.size, pa.nbar)
    for j in range(th.size):
        dX = _fd(lambda t: periodic_response(pa, st.par, t, x0, second=False).X, th, j)
        d2X = _fd(lambda t: periodic_response(pa, st.par, t, x0, second=False).dX, th, j)
        assert np.allclose(r.dX[..., j, :], dX, atol=TOL * np.abs(r.dX).max())
        assert np.allclose(r.d2X[..., j, :], d2X, atol=TOL * np.abs(r.d2X).max())
    # the tangent affine structure at th has the same response and first derivatives, not the
    # same second ones: the curvature carries a visible part of them
    t = periodic_response(pa, st.par.local(th), th, x0)
    assert np.allclose(t.X, r.X, rtol=1e-12, atol=1e-12 * np.abs(r.X).max())
    assert np.allclose(t.dX, r.dX, rtol=1e-10, atol=1e-12 * np.abs(r.dX).max())
    assert np.abs(t.d2X - r.d2X).max() > 0.05 * np.abs(r.d2X).max()


def test_phase_grid_of_a_block_map_against_its_reference_and_finite_differences(setup):
    st = setup
    g = periodic_phase_grid(st.plant, st.system, st.spec.loop.digital, phases=3, nk=st.par.nk, steps=12)
    th = _theta(st)
    r = g.response(st.par, th, st.x0)
    # the column-batched recursion against the stacked step [x; s] through propagate (the two
    # formulations share only the loop blocks): rows x_k +- (Delta / 2) s_k, phase-major
    ref = propagate(g.phase_step(st.par, th), np.r_[st.x0, np.zeros(g.nbar)])
    h, n, K1 = 0.5 * g.spacing, g.nbar, g.steps + 1
    for name, a in (("X", r.X), ("dX", r.dX), ("d2X", r.d2X)):
        b = getattr(ref, name)
        plus, minus = b[..., :n] + h * b[..., n:], b[..., :n] - h * b[..., n:]
        want = np.concatenate([np.stack([plus[j], minus[j]]) for j in range(3)]).reshape(a.shape)
        assert np.allclose(a, want, rtol=1e-10, atol=1e-12 * np.abs(want).max()), name
    for j in (0, 2, 4):
        assert np.allclose(r.dX[:, j], _fd(lambda t: g.response(st.par, t, st.x0, second=False).X, th, j),
                           atol=TOL * np.abs(r.dX).max())
        assert np.allclose(r.d2X[:, j], _fd(lambda t: g.response(st.par, t, st.x0, second=False).dX, th, j),
                           atol=TOL * np.abs(r.d2X).max())
    assert r.X.shape == (3 * 2 * K1, n)


def test_ltp_rows_of_a_block_map_against_finite_differences(setup):
    st = setup
    g = periodic_phase_grid(st.plant, st.system, st.spec.loop.digital, phases=2, nk=st.par.nk, steps=15)
    c = np.eye(st.nbar)[st.plant.currents.start]                   # the coil current of a.u_x
    lim = PeriodicTrajectoryLimit("current", c, 1.0, np.vstack([st.x0, 0.5 * st.x0]), g, offset=0.05)
    th = _theta(st)

    def rows(t, hessian=False, weights=None):
        return periodic_trajectory_constraint(LoopDerivatives(st.loop, st.par, t), lim, hessian=hessian,
                                              weights=weights)

    v, J, _ = rows(th)
    wts = np.sin(1.0 + np.arange(v.size))
    H = rows(th, True, wts)[2]
    for j in range(th.size):
        assert np.allclose(J[:, j], _fd(lambda t: rows(t)[0], th, j), atol=TOL * np.abs(J).max())
        assert np.allclose(H[:, j], wts @ _fd(lambda t: rows(t)[1], th, j), atol=TOL * np.abs(H).max())
    assert np.allclose(H, H.T, rtol=1e-12, atol=1e-12 * np.abs(H).max())


def test_continuous_trajectory_rows_of_a_block_map_against_finite_differences():
    # the continuous loop's rows step with e^{A(theta) h}: a nonaffine A adds the exponential's
    # Frechet derivative along d2A h to the second derivatives (rows ~1; expm to ~1e-14)
    spec = load_spec("proto-pd-notch")
    st = DesignSetup(replace(spec, loop=replace(spec.loop, digital=None)), mancal.load_system("prototype"), False)
    c = np.eye(st.nbar)[st.plant.currents.start]
    lim = TrajectoryLimit("current", c, 1.0, np.vstack([st.x0, 0.5 * st.x0]), 20, step=2e-4)
    th = _theta(st)

    def rows(t, par=st.par, hessian=False, weights=None):
        return trajectory_constraint(LoopDerivatives(st.loop, par, t), lim, hessian=hessian, weights=weights)

    v, J, _, _ = rows(th)
    wts = np.sin(1.0 + np.arange(v.size))
    H = rows(th, hessian=True, weights=wts)[2]
    for j in range(th.size):
        assert np.allclose(J[:, j], _fd(lambda t: rows(t)[0], th, j), atol=TOL * np.abs(J).max())
        assert np.allclose(H[:, j], wts @ _fd(lambda t: rows(t)[1], th, j), atol=TOL * np.abs(H).max())
    # the tangent affine structure misses the curvature: a visible part of the Hessian
    H_t = rows(th, st.par.local(th), True, wts)[2]
    assert np.abs(H_t - H).max() > 0.05 * np.abs(H).max()


def test_notch_design_under_an_ltp_current_limit_keeps_the_simulated_ltp_current():
    # proto-pd-notch with |i| <= 1.7 A on the LTP model only (16 start phases + margin; the free
    # design's grid bound is 1.92 A, so the limit binds), tightened until the LTP simulation at
    # 16 phases keeps it; then simulated on the LTP model, independently of the design, at 8
    # start phases between those of the design's check, over twice the LTP horizon
    ltp = load_spec("proto-pd-current-ltp").current
    limit = 1.7
    cur = replace(ltp, models=("ltp",), ltp_horizon_s=0.02, phases=16, verify_model="ltp", verify_phases=16,
                  limit=limit)
    spec = replace(load_spec("proto-pd-notch"), current=cur, continuous_reference=False)
    d = design_from_spec(spec, penalties=False, simulate_check=False)
    assert d.ok
    rows = [c for c in d.constrained.constraints if c.kind == "current"]
    assert rows and all("LTP model" in c.name for c in rows)
    assert max(c.value for c in rows) <= limit * (1 + 1e-6) and any(c.active for c in rows)
    assert d.constrained.J > d.unconstrained.J           # the limit costs something
    P = ripple_period(mancal.load_system("prototype"))
    X0 = np.array(spec.x0)[None]
    peak = max(float(np.max(simulate_realistic_batch("prototype", d.controller, X0, 0.04, model="ltp",
                                                     controller_init="settled", store="summary",
                                                     t0=(j + 0.5) * P / 8).max_abs_input))
               for j in range(8))
    # the rows bound the samples and, by the amplifier's convexity, the current between them at
    # every phase (grid + first-order margin); the LTP simulation integrates the same transitions
    assert 0.8 * limit < peak <= limit
