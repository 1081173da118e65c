"""Limits on the time-periodic (LTP) sampled loop (issue 10, item 3): the LTV transition
matrices against a direct integration, the LTV loop against the realistic-loop simulation,
the exact derivatives against finite differences and CasADi's AD of the unrolled recursion,
and the shipped proto-pd-current-ltp design end to end (LTP and nonlinear simulations keep
the current within I_0; the unconstrained design does not)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mancal
from mancal.errors import ArgumentError, ParameterError
from mancal.loop import discrete_augment, discretize_parametrization, filtered_pd, realistic_plant, sampled_plant
from mancal.loop.constrained import (LoopDerivatives, PeriodicTrajectoryLimit, design_constrained,
                                     periodic_trajectory_constraint)
from mancal.loop.elements import DigitalSpec, LoopSpec
from mancal.loop.periodic import (periodic_augment, periodic_response, periodic_sampled_plant, periodic_transitions,
                                  time_varying_input)
from mancal.loop.sampled import zoh

TS = 1e-4
TH = np.array([-11155.7, -21.733, -11155.7, -21.733])     # thesis PD2p values, per bearing


@pytest.fixture(scope="module")
def system():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def plant(system):
    return realistic_plant(system)


def _par(tied=True):
    from mancal.loop.spec import tie_channels

    par = filtered_pd(4, 4, tau=TS)
    if tied:
        par = tie_channels(par, [[1, 3], [2, 4]])
    return discretize_parametrization(par, TS)


def _x0(plant, nbar, nk=4):
    x = np.zeros(nbar)
    x[: plant.N] = plant.embed(1e-4 * np.eye(8)[0])
    x[nbar - nk] = 1e-4                       # the filter settled on the first reading
    return x


def _fd(fun, th, rel=1e-6):
    cols = []
    for i in range(th.size):
        h = rel * max(abs(th[i]), 1.0)
        e = np.eye(th.size)[i] * h
        cols.append((np.asarray(fun(th + e)) - np.asarray(fun(th - e))) / (2 * h))
    return np.array(cols).T


def _close(a, b, tol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.max(np.abs(a - b)) <= tol * np.max(np.abs(b)), (np.max(np.abs(a - b)), np.max(np.abs(b)))


# ---------------------------------------------------------------- the LTV plant

def test_transition_matrices_against_solve_ivp(plant, system):
    Bt = time_varying_input(system)
    N, m = plant.B.shape
    n = plant.n
    t0 = 1.234e-3                             # a start inside the ripple period
    Phi, Gam = periodic_transitions(plant, Bt, TS, 3, t0=t0)

    def rhs(t, z):
        Z = z.reshape(N, N + m)
        A = plant.A.copy()
        A[:n, n:n + m] = Bt(np.array([t]))[0]
        return (A @ Z + np.hstack([np.zeros((N, N)), plant.B])).ravel()

    for k in (0, 2):
        ta = t0 + k * TS
        sol = solve_ivp(rhs, (ta, ta + TS), np.hstack([np.eye(N), np.zeros((N, m))]).ravel(), method="DOP853",
                        rtol=1e-12, atol=1e-14)
        U = sol.y[:, -1].reshape(N, N + m)
        _close(Phi[k], U[:, :N], 1e-9)
        _close(Gam[k], U[:, N:], 1e-9)
    # the ripple matters: the transition is not the averaged model's ZOH
    Ad, Bd = zoh(plant.A, plant.B, TS)
    assert np.max(np.abs(Phi[0] - Ad)) > 1e-3 * np.max(np.abs(Ad[:n, n:n + m]))


def test_constant_input_matrix_gives_the_sampled_plant(plant):
    # with B(t) = B the LTV sampled plant is loop.sampled's, delay line included
    B = plant.A[: plant.n, plant.n:plant.n + plant.m]
    psp = periodic_sampled_plant(plant, steps=2, B_t=lambda t: np.broadcast_to(B, np.shape(t) + B.shape))
    sp = sampled_plant(plant)
    for k in range(2):
        _close(psp.A[k], sp.A, 1e-11)
        _close(psp.B[k], sp.B, 1e-12)
    np.testing.assert_array_equal(psp.C, sp.C)


def test_ltv_loop_matches_the_realistic_simulation_at_the_samples(plant, system):
    from mancal.loop.controller import controller_from_parametrization
    from mancal.simulation.realistic import simulate_realistic

    par = _par()
    cpar = filtered_pd(4, 4, tau=TS)
    from mancal.loop.spec import tie_channels

    cpar = tie_channels(cpar, [[1, 3], [2, 4]])
    steps = 40
    pa = periodic_augment(periodic_sampled_plant(plant, system, steps=steps), par.nk)
    x0 = _x0(plant, pa.Abar.shape[1])
    r = periodic_response(pa, par, TH, x0, second=False)
    ctl = controller_from_parametrization(cpar, TH, discrete_par=par)
    sim = simulate_realistic(system, ctl, 1e-4 * np.eye(8)[0], steps * TS, model="ltp", controller_init="settled",
                             substeps=1)
    got = r.X[:, plant.currents]
    want = sim.i[: steps + 1]
    _close(got, want, 1e-6)
    _close(r.X[:, : plant.n], sim.x[: steps + 1], 1e-6)


# ---------------------------------------------------------------- derivatives

@pytest.mark.parametrize("delay", [1, 0])
def test_periodic_constraint_derivatives_against_finite_differences(system, delay):
    loop = LoopSpec(digital=DigitalSpec(Ts=TS, delay_samples=delay))
    plant = realistic_plant(system, loop)
    par = _par()
    da = discrete_augment(sampled_plant(plant, loop.digital), par.nk)
    pa = periodic_augment(periodic_sampled_plant(plant, system, loop.digital, steps=60), par.nk)
    nbar = da.Abar.shape[0]
    x0 = _x0(plant, nbar)
    C = pa.Cbar
    c = np.eye(nbar)[plant.currents.start]
    dc = None
    th = TH * np.array([0.9, 1.1, 1.05, 0.95])
    if delay == 0:
        # the held command (K Cbar x)_1: linear in theta
        c = par.K0[0] @ C
        dc = np.array([E[0] @ C for E in par.E])
    lim = PeriodicTrajectoryLimit("i", c, 1.17, x0[None], pa, dc=dc)

    def vals(t):
        return periodic_trajectory_constraint(LoopDerivatives(da, par, t), lim, hessian=False)[0]

    v, J, _ = periodic_trajectory_constraint(LoopDerivatives(da, par, th), lim, hessian=False)
    _close(J, _fd(vals, th), 1e-6)
    w = np.random.default_rng(1).standard_normal(v.size)
    H = periodic_trajectory_constraint(LoopDerivatives(da, par, th), lim, hessian=True, weights=w)[2]

    def wjac(t):
        return w @ periodic_trajectory_constraint(LoopDerivatives(da, par, t), lim, hessian=False)[1]

    _close(H, _fd(wjac, th), 1e-5)


def test_periodic_response_against_casadi_ad(plant, system):
    import casadi as ca

    par = _par()
    steps = 25
    pa = periodic_augment(periodic_sampled_plant(plant, system, steps=steps), par.nk)
    x0 = _x0(plant, pa.Abar.shape[1])
    c = np.eye(pa.Abar.shape[1])[plant.currents.start]
    th = ca.SX.sym("th", par.size)
    K = ca.DM(par.K0)
    for j in range(par.size):
        K = K + th[j] * ca.DM(par.E[j])
    x = ca.DM(x0)
    ys = [ca.dot(ca.DM(c), x)]
    for k in range(steps):
        F = ca.DM(pa.Abar[k]) + ca.mtimes([ca.DM(pa.Bbar[k]), K, ca.DM(pa.Cbar)])
        x = ca.mtimes(F, x)
        ys.append(ca.dot(ca.DM(c), x))
    y = ca.vertcat(*ys)
    wv = np.linspace(-1.0, 1.0, steps + 1)
    f = ca.Function("f", [th], [y, ca.jacobian(y, th), ca.hessian(ca.dot(ca.DM(wv), y), th)[0]])
    yv, Jv, Hv = (np.array(a) for a in f(TH))
    r = periodic_response(pa, par, TH, x0)
    _close(r.X @ c, yv.ravel(), 1e-10)
    _close(r.dX @ c, Jv, 1e-9)
    _close(np.einsum("kpqn,n,k->pq", r.d2X, c, wv), Hv, 1e-8)


def test_periodic_limit_refused_on_a_continuous_loop(plant, system):
    from mancal.loop import augment_plant

    par = filtered_pd(4, 4, tau=TS)
    aug = augment_plant(plant, par.nk)
    dpar = _par()
    pa = periodic_augment(periodic_sampled_plant(plant, system, steps=2), dpar.nk)
    lim = PeriodicTrajectoryLimit("i", np.zeros(pa.Abar.shape[1]), 1.0, np.zeros((1, pa.Abar.shape[1])), pa)
    with pytest.raises(ArgumentError, match="sampled loop"):
        design_constrained(aug, par, np.tile(TH[:2], 4), periodic=[lim])


def test_spec_errors_name_the_key():
    from mancal.loop.spec import spec_from_dict

    base = {"controller": {"form": "filtered-pd"}, "design": {"x0": [1e-4] + [0.0] * 7}}
    with pytest.raises(ParameterError, match="constraints.current.model"):
        spec_from_dict({**base, "constraints": {"current": {"model": "floquet"}}})
    with pytest.raises(ParameterError, match="method = \"trajectory\""):
        spec_from_dict({**base, "constraints": {"current": {"model": "ltp", "method": "ellipsoid"}}})
    with pytest.raises(ParameterError, match="sampled loop"):
        spec_from_dict({**base, "loop": {"digital": False}, "constraints": {"current": {"model": "ltp"}}})
    with pytest.raises(ParameterError, match="verify_model"):
        spec_from_dict({**base, "constraints": {"current": {"verify_model": "nonlinear"}}})


# ---------------------------------------------------------------- end to end

@pytest.mark.slow
def test_ltp_current_design_keeps_i0_on_ltp_and_nonlinear(system):
    from mancal.loop.controller import controller_from_parametrization
    from mancal.loop.spec import load_spec
    from mancal.synthesis.spec_design import DesignSetup as _Setup, design_from_spec
    from mancal.simulation.realistic import simulate_realistic

    spec = load_spec("proto-pd-current-ltp")
    assert spec.current.models == ("lti", "ltp") and spec.current.verify_model == "nonlinear"
    spec = replace(spec, continuous_reference=False)
    res = design_from_spec(spec, penalties=False, simulate_check=False)
    assert res.ok
    d = res.to_dict()
    I0 = float(system.parameters.I_0)
    x0 = 1e-4 * np.eye(8)[0]
    pen = d["penalty"]
    assert pen["constrained_cost"] > pen["unconstrained_cost"]
    assert any(c["active"] and "LTP" in c["name"] for c in d["constraints"])
    setup = _Setup(spec, system, True)
    free = controller_from_parametrization(setup.cpar, res.unconstrained.theta, loop=spec.loop,
                                           discrete_par=setup.par)
    for model in ("ltp", "nonlinear"):
        lim = simulate_realistic(system, res.controller, x0, 0.02, model=model)
        assert lim.max_abs_input.max() <= I0, (model, lim.max_abs_input)
        un = simulate_realistic(system, free, x0, 0.02, model=model, controller_init="settled")
        assert un.max_abs_input.max() > 1.3 * I0, (model, un.max_abs_input)


# ---------------------------------------------------------------- the nonlinear sampled loop

def test_nonlinear_loop_matches_the_simulation_and_its_derivatives(system):
    from mancal.loop.controller import controller_from_parametrization
    from mancal.loop.nonlinear_loop import NonlinearSampledLoop
    from mancal.loop.spec import load_spec
    from mancal.synthesis.spec_design import DesignSetup as _Setup
    from mancal.simulation.realistic import simulate_realistic

    st = _Setup(load_spec("proto-pd"), system, True)
    steps = 30
    nl = NonlinearSampledLoop(system, st.plant, st.loop, st.par, st.spec.loop.digital, steps=steps)
    th = np.array([-9438.09, -11.43, -9411.53, -10.97])
    r = nl.response(st.par, th, st.x0)
    ctl = controller_from_parametrization(st.cpar, th, loop=st.spec.loop, discrete_par=st.par)
    sim = simulate_realistic(system, ctl, 1e-4 * np.eye(8)[0], steps * TS, model="nonlinear",
                             controller_init="settled", substeps=1)
    n, m = st.plant.n, st.plant.m
    _close(r.X[:, n:n + m], sim.i, 1e-4)                       # Lawson RK4 (2 substeps) vs DOP853
    lti = simulate_realistic(system, ctl, 1e-4 * np.eye(8)[0], steps * TS, model="ltp", controller_init="settled",
                             substeps=1)
    assert np.max(np.abs(r.X[:, n] - lti.i[:, 0])) > 1e-3     # the nonlinearity is seen
    c = np.eye(nl.nbar)[n]
    J = r.dX @ c
    _close(J, _fd(lambda t: nl.response(st.par, t, st.x0, second=False).X @ c, th), 1e-6)
    w = np.linspace(1.0, -1.0, steps + 1)
    H = np.einsum("kpqn,n,k->pq", r.d2X, c, w)
    _close(H, _fd(lambda t: w @ (nl.response(st.par, t, st.x0, second=False).dX @ c), th, rel=1e-5), 1e-5)
    # as constraint rows of the design
    pl = PeriodicTrajectoryLimit("i on the nonlinear model", c, 1.17, st.x0[None], nl)
    ev = LoopDerivatives(st.loop, st.par, th)
    v, Jr, Hr = periodic_trajectory_constraint(ev, pl, weights=w)
    _close(v, r.X @ c / 1.17, 1e-12)
    _close(Hr, H / 1.17, 1e-10)


def test_spec_model_lists():
    from mancal.loop.spec import spec_from_dict

    base = {"controller": {"form": "filtered-pd"}, "design": {"x0": [1e-4] + [0.0] * 7}}
    t = spec_from_dict({**base, "constraints": {"current": {"model": ["both", "nonlinear"]}}}).current
    assert t.models == ("lti", "ltp", "nonlinear") and t.nonlinear_horizon_s == t.ltp_horizon_s
    with pytest.raises(ParameterError, match="constraints.current.model"):
        spec_from_dict({**base, "constraints": {"current": {"model": ["ltp", "floquet"]}}})


def test_gap_rows_on_the_ltp_model(system):
    from mancal.loop.spec import spec_from_dict
    from mancal.synthesis.spec_design import DesignSetup as _Setup

    spec = spec_from_dict({"controller": {"form": "filtered-pd", "tied": "axes"},
                           "design": {"x0": [1e-4] + [0.0] * 7, "continuous_reference": False},
                           "constraints": {"gap": {"fraction": 0.5, "model": "ltp", "ltp_horizon_s": 2e-3}}})
    st = _Setup(spec, system, True)
    lim = st.limits(("gap",))
    assert not lim["trajectories"] and len(lim["periodic"]) == 4
    ev = LoopDerivatives(st.loop, st.par, st.theta0)
    v = np.concatenate([periodic_trajectory_constraint(ev, pl, hessian=False)[0] for pl in lim["periodic"]])
    # x0 = 1e-4 at the lower sensor: the lower bearing starts near 1e-4 m, a quarter of the gap
    # 16 start phases (the default grid), both signs of the phase margin, 21 samples
    assert v.shape == (4 * 16 * 2 * 21,) and 0.3 < np.max(np.abs(v)) < 1.0
