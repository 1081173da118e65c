"""The response engine (mancal.loop.response): its exact theta derivatives against central
finite differences, the LTP recursion against the LTI one when the ripple is switched off, the
nonlinear CasADi step against the LTP recursion at small amplitude, and each user of the engine
(trajectory rows, LTP rows, phase grid, nonlinear loop) against a direct use of it."""
from __future__ import annotations

import pathlib

import numpy as np
import pytest

import mancal
from mancal.loop import discrete_augment, discretize_parametrization, filtered_pd, realistic_plant, sampled_plant
from mancal.loop.constrained import (LoopDerivatives, PeriodicTrajectoryLimit, TrajectoryLimit,
                                     periodic_trajectory_constraint, trajectory_constraint)
from mancal.loop.elements import DigitalSpec
from mancal.loop.nonlinear_loop import NonlinearSampledLoop
from mancal.loop.periodic import periodic_augment, periodic_response, periodic_sampled_plant
from mancal.loop.phase_grid import periodic_phase_grid
from mancal.loop.response import LinearStep, output_rows, propagate, transition_derivatives
from mancal.loop.spec import tie_channels

TS = 1e-4
TH = np.array([-11155.7, -21.733, -11155.7, -21.733])     # thesis PD2p values, per bearing


@pytest.fixture(scope="module")
def system():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def plant(system):
    return realistic_plant(system)


@pytest.fixture(scope="module")
def par():
    return discretize_parametrization(tie_channels(filtered_pd(4, 4, tau=TS), [[1, 3], [2, 4]]), TS)


@pytest.fixture(scope="module")
def lti_loop(plant, par):
    return discrete_augment(sampled_plant(plant), par.nk)


def _points(plant, nbar, nk=4):
    """Two initial loop states: 1e-4 m on x_c and on y_d, the filter settled on the reading."""
    X = np.zeros((2, nbar))
    X[0, : plant.N] = plant.embed(1e-4 * np.eye(8)[0])
    X[1, : plant.N] = plant.embed(-0.7e-4 * np.eye(8)[3])
    X[0, nbar - nk] = 1e-4
    X[1, nbar - 1] = -0.7e-4
    return X


def _fd(fun, th, rel):
    """Central differences, column i = d fun / d theta_i."""
    cols = []
    for i in range(th.size):
        h = rel * max(abs(th[i]), 1.0)
        e = np.eye(th.size)[i] * h
        cols.append((np.asarray(fun(th + e)) - np.asarray(fun(th - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def _close(a, b, tol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    err, scale = np.max(np.abs(a - b)), np.max(np.abs(b))
    assert scale > 0 and err <= tol * scale, (err, scale)


# ---------------------------------------------------------------- the engine itself

def _continuous_case():
    """A 3-state loop A(theta) = A0 + theta_0 A1 + theta_1 A2, stable near theta."""
    rng = np.random.default_rng(7)
    A0 = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.5], [0.0, 0.3, -3.0]])
    dA = [rng.standard_normal((3, 3)) * 0.5, rng.standard_normal((3, 3)) * 0.5]
    return A0, dA, np.array([0.3, -0.2]), rng.standard_normal((4, 3))


def test_engine_derivatives_against_finite_differences():
    A0, dA, th, X0 = _continuous_case()
    h, steps = 0.2, 12

    def resp(t, second=True):
        A = A0 + t[0] * dA[0] + t[1] * dA[1]
        Phi, D, D2 = transition_derivatives(A, dA, h, second)
        return propagate(LinearStep(Phi, D, D2), X0, steps, second)

    r = resp(th)
    assert r.X.shape == (4, steps + 1, 3) and r.d2X.shape == (4, steps + 1, 2, 2, 3)
    # central differences at a relative step 1e-5: truncation ~(1e-5)^2 and rounding ~1e-16/1e-5
    # of entries of order one, both near 1e-10, far under the tolerance
    _close(np.moveaxis(r.dX, -2, -1), _fd(lambda t: resp(t, False).X, th, 1e-5), 1e-8)
    _close(np.moveaxis(r.d2X, -3, -1), _fd(lambda t: resp(t, False).dX, th, 1e-5), 1e-8)
    # the outputs' rows and their weighted Hessian with an output linear in theta
    c, dc = np.array([1.0, -0.5, 2.0]), np.array([[0.1, 0.0, -0.2], [0.0, 0.3, 0.0]])
    w = np.linspace(-1.0, 1.0, 4 * (steps + 1)).reshape(4, steps + 1)
    y, dy, H = output_rows(r, c + th @ dc, dc, w)

    def rows(t):
        return output_rows(resp(t, False), c + t @ dc, dc, hessian=False)

    _close(dy, _fd(lambda t: rows(t)[0], th, 1e-5), 1e-8)
    _close(H, _fd(lambda t: np.tensordot(w, rows(t)[1], axes=2), th, 1e-5), 1e-8)
    # an output C_k per sample: each sample's row is that sample's output alone
    Ck = np.random.default_rng(3).standard_normal((steps + 1, 3))
    yk, dyk, Hk = output_rows(r, Ck, weights=w)
    for k in (0, 5, steps):
        yo, dyo, _ = output_rows(r, Ck[k], hessian=False)
        np.testing.assert_allclose(yk[:, k], yo[:, k], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(dyk[:, k], dyo[:, k], rtol=1e-12, atol=1e-14)
    _close(Hk, np.einsum("akpqn,kn,ak->pq", r.d2X, Ck, w), 1e-12)


def test_engine_batch_equals_one_point_at_a_time():
    A0, dA, th, X0 = _continuous_case()
    Phi, D, D2 = transition_derivatives(A0, dA, 0.2, True)
    step = LinearStep(Phi, D, D2)
    r = propagate(step, X0, 5)
    for a, x0 in enumerate(X0):
        one = propagate(step, x0, 5)
        # the same products on a different layout: rounding of a few operations only
        np.testing.assert_allclose(one.X, r.X[a], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(one.d2X, r.d2X[a], rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------- LTP, LTI and nonlinear

def test_ltp_without_ripple_is_the_lti_loop(plant, par, lti_loop):
    n, m = plant.n, plant.m
    averaged = lambda t: np.broadcast_to(plant.A[:n, n:n + m], np.shape(t) + (n, m))   # noqa: E731
    steps = 40
    pa = periodic_augment(periodic_sampled_plant(plant, B_t=averaged, steps=steps, t0=1.1e-3), par.nk)
    X0 = _points(plant, pa.nbar)
    ltp = periodic_response(pa, par, TH, X0)
    ev = LoopDerivatives(lti_loop, par, TH)
    lti = propagate(LinearStep(ev.Acl, np.array(ev.dA)), X0, steps)
    # Magnus steps of a constant generator against scipy's expm: both exact to ~1e-14 relative,
    # carried over 40 samples of a loop whose response stays bounded by its initial state
    _close(ltp.X, lti.X, 1e-9)
    _close(ltp.dX, lti.dX, 1e-9)
    _close(ltp.d2X, lti.d2X, 1e-9)


def test_nonlinear_step_against_ltp_at_small_amplitude(system, plant, par, lti_loop):
    steps = 30
    digital = getattr(plant.spec, "digital", None) or DigitalSpec()
    # eight Lawson RK4 substeps: the integrator's error (~h^4) falls under the nonlinearity's
    nl = NonlinearSampledLoop(system, plant, lti_loop, par, digital, steps=steps, t0=0.7e-3, substeps=8)
    pa = periodic_augment(periodic_sampled_plant(plant, system, digital, steps=steps, t0=0.7e-3), par.nk)
    X0 = _points(plant, pa.nbar)
    ltp = periodic_response(pa, par, TH, X0)
    gaps, dgaps = [], []
    for eps in (1e-1, 1e-2, 1e-3):
        r = nl.response(par, TH, eps * X0)
        gaps.append(np.max(np.abs(r.X / eps - ltp.X)) / np.max(np.abs(ltp.X)))
        dgaps.append(np.max(np.abs(r.dX / eps - ltp.dX)) / np.max(np.abs(ltp.dX)))
    # the relative departure from the linearization is about 1e-3 at a tenth of x0 and falls
    # at least twentyfold per decade of amplitude (measured: ~eps^2, the bearings' bias pairs
    # cancel the even terms), down to the integrator's floor of a few 1e-7 at eight substeps
    assert 1e-4 < gaps[0] < 1e-2, gaps
    assert gaps[1] < 0.05 * gaps[0], gaps
    assert gaps[2] < 2e-6, gaps
    # the theta derivatives at small amplitude are the LTP ones, scaled
    assert dgaps[1] < 0.05 * dgaps[0] and dgaps[2] < 4e-6, dgaps


def test_nonlinear_batch_equals_one_point_at_a_time(system, plant, par, lti_loop):
    digital = getattr(plant.spec, "digital", None) or DigitalSpec()
    nl = NonlinearSampledLoop(system, plant, lti_loop, par, digital, steps=6)
    X0 = _points(plant, nl.nbar)
    r = nl.response(par, TH, X0)
    for a in range(2):
        one = nl.response(par, TH, X0[a])
        # the same CasADi step, called once per point or mapped over the batch: equal values
        np.testing.assert_allclose(one.X, r.X[a], rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(one.d2X, r.d2X[a], rtol=1e-10, atol=1e-12 * np.abs(r.d2X).max())


# ---------------------------------------------------------------- the users against the engine

def test_trajectory_rows_are_the_engine_outputs(plant, par, lti_loop):
    ev = LoopDerivatives(lti_loop, par, TH)
    X0 = _points(plant, lti_loop.Abar.shape[0])
    c = np.eye(X0.shape[1])[plant.n]
    lim = TrajectoryLimit("i", c, 1.17, X0, 25)
    v, J, H, nt = trajectory_constraint(ev, lim, weights=np.ones(2 * 26 + 2) * np.r_[np.ones(52), 0.0, 0.0])
    r = propagate(LinearStep(ev.Acl, np.array(ev.dA)), X0, 25)
    y, dy, Hy = output_rows(r, c)
    assert nt == 2
    np.testing.assert_allclose(v[:52], y.reshape(-1) / 1.17, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(J[:52], dy.reshape(-1, par.size) / 1.17, rtol=1e-12, atol=1e-12 * np.abs(dy).max())
    np.testing.assert_allclose(H, Hy / 1.17, rtol=1e-10, atol=1e-12 * np.abs(Hy).max())


def test_ltp_rows_and_phase_grid_are_the_engine(system, plant, par, lti_loop):
    steps = 8
    ev = LoopDerivatives(lti_loop, par, TH)
    grid = periodic_phase_grid(plant, system, None, phases=3, nk=par.nk, steps=steps)
    X0 = _points(plant, grid.nbar)
    c = np.eye(grid.nbar)[plant.n + 1]
    v, J, H = periodic_trajectory_constraint(ev, PeriodicTrajectoryLimit("i", c, 1.17, X0, grid))
    g = grid.response(par, TH, X0)
    rows, drows, _ = output_rows(g, c)
    np.testing.assert_allclose(v, rows.reshape(-1) / 1.17, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(J, drows.reshape(-1, par.size) / 1.17, rtol=1e-12, atol=1e-12 * np.abs(drows).max())
    # each phase's x_k is the mean of its two margin rows: the engine on that phase's loop alone
    per = steps + 1
    for j, lp in enumerate(grid.loops):
        one = periodic_response(lp, par, TH, X0)
        block = g.X[:, j * 2 * per:(j + 1) * 2 * per]
        mean = 0.5 * (block[:, :per] + block[:, per:])
        _close(mean, one.X, 1e-12)
        dmean = 0.5 * (g.d2X[:, j * 2 * per:j * 2 * per + per] + g.d2X[:, j * 2 * per + per:(j + 1) * 2 * per])
        _close(dmean, one.d2X, 1e-11)


def test_loop_modules_read_the_model_through_the_plant_protocol():
    # the rhs and B(t) come from system.plant (mancal.model.plant), not from generated code
    here = pathlib.Path(mancal.__file__).parent / "loop"
    for path in sorted(here.glob("*.py")):
        text = path.read_text()
        assert "mancal.generated" not in text, path.name
        assert "plant.package" not in text and "\"package\")" not in text, path.name


def test_a_model_package_gives_the_prototype_responses(tmp_path, system, plant, par, lti_loop):
    # the shipped model written as a model package: through system.plant the LTP blocks and
    # the nonlinear step are the prototype's (the same generated code behind both plants)
    from mancal.model.package import write_test_package

    pkg = mancal.load_system(write_test_package(tmp_path / "pkg"))
    pplant = realistic_plant(pkg)
    digital = getattr(plant.spec, "digital", None) or DigitalSpec()
    X0 = _points(plant, lti_loop.Abar.shape[0])
    a = NonlinearSampledLoop(system, plant, lti_loop, par, digital, steps=5).response(par, TH, X0)
    b = NonlinearSampledLoop(pkg, pplant, lti_loop, par, digital, steps=5).response(par, TH, X0)
    np.testing.assert_allclose(b.X, a.X, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(b.d2X, a.d2X, rtol=1e-10, atol=1e-12 * np.abs(a.d2X).max())
    ga = periodic_phase_grid(plant, system, None, phases=2, nk=par.nk, steps=4)
    gb = periodic_phase_grid(pplant, pkg, None, phases=2, nk=par.nk, steps=4)
    np.testing.assert_allclose(gb.phases, ga.phases, rtol=1e-14)
    np.testing.assert_allclose(gb.response(par, TH, X0).X, ga.response(par, TH, X0).X, rtol=1e-12, atol=1e-18)
