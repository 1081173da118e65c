"""The current limit over every ripple start phase (mancal.loop.phase_grid): the phase derivative
of the LTP response against finite differences in t0, the grid rows' theta derivatives against
finite differences, the fast realistic simulation started at t0 against the LTV loop sampled from
t0, and the shipped proto-pd-current-ltp design simulated from x0 at 64 start phases on the LTP
and nonlinear models (the worst phase's peak within I_0 on both)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.errors import ParameterError
from mancal.loop import discrete_augment, discretize_parametrization, filtered_pd, realistic_plant, sampled_plant
from mancal.loop.constrained import LoopDerivatives, PeriodicTrajectoryLimit, periodic_trajectory_constraint
from mancal.loop.periodic import periodic_augment, periodic_response, periodic_sampled_plant
from mancal.loop.phase_grid import PeriodicPhaseGrid, periodic_phase_grid, ripple_period
from mancal.loop.spec import spec_from_dict, tie_channels

TS = 1e-4
TH = np.array([-11155.7, -21.733, -11155.7, -21.733])     # thesis PD2p values, per bearing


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
    x[nbar - nk] = 1e-4                       # the filter settled on the first reading
    return x


def _close(a, b, tol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.max(np.abs(a - b)) <= tol * np.max(np.abs(b)), (np.max(np.abs(a - b)), np.max(np.abs(b)))


def test_phase_derivative_of_the_response_against_finite_differences(plant, system):
    par = _par()
    steps, t0 = 80, 1.3e-3
    # 32 Magnus substeps: the formula is the derivative of the true transitions, and the difference
    # quotients are of the Magnus products, whose own phase derivative departs from it by 3e-7 of
    # a transition at the default 8 substeps, 3e-9 at 32
    lp = periodic_augment(periodic_sampled_plant(plant, system, steps=steps, t0=t0, phase_sensitivity=True,
                                                 substeps=32), par.nk)
    grid = PeriodicPhaseGrid(loops=(lp,), period=1.0)          # one start phase, rows x +- s / 2
    x0 = _x0(plant, lp.nbar)
    r = grid.response(par, TH, x0, second=False)
    h = 0.5 * grid.spacing
    per = steps + 1
    s = (r.X[:per] - r.X[per:]) / (2 * h)                    # the rows x +- h s give back s = dx/dt0
    # central differences in t0 with a step of 1e-7 s (2.4e-5 of the ripple period): truncation
    # (2 pi dt / P)^2 / 6 ~ 4e-10 relative, rounding eps |x| / dt ~ 1e-9 of |s|
    dt = 1e-7

    def X(t):
        pa = periodic_augment(periodic_sampled_plant(plant, system, steps=steps, t0=t, substeps=32), par.nk)
        return periodic_response(pa, par, TH, x0, second=False).X

    fd = (X(t0 + dt) - X(t0 - dt)) / (2 * dt)
    _close(s, fd, 1e-6)
    assert np.max(np.abs(s)) > 0                              # the ripple moves the response


def test_grid_rows_theta_derivatives_against_finite_differences(plant, system):
    par = _par()
    da = discrete_augment(sampled_plant(plant), par.nk)
    grid = periodic_phase_grid(plant, system, None, phases=3, nk=par.nk, steps=40)
    x0 = _x0(plant, da.Abar.shape[0])
    lim = PeriodicTrajectoryLimit("i", np.eye(da.Abar.shape[0])[plant.currents.start], 1.17, x0[None], grid)
    th = TH * np.array([0.9, 1.1, 1.05, 0.95])
    v, J, _ = periodic_trajectory_constraint(LoopDerivatives(da, par, th), lim, hessian=False)
    assert v.size == lim.rows == 3 * 2 * 41

    def fd(fun, t, rel=1e-6):
        cols = []
        for i in range(t.size):
            e = np.eye(t.size)[i] * rel * abs(t[i])
            cols.append((fun(t + e) - fun(t - e)) / (2 * rel * abs(t[i])))
        return np.array(cols).T

    # central differences at 1e-6 relative: truncation ~1e-12, rounding ~1e-10 of the rows (order 1)
    _close(J, fd(lambda t: periodic_trajectory_constraint(LoopDerivatives(da, par, t), lim, hessian=False)[0], th),
           1e-6)
    w = np.random.default_rng(2).standard_normal(v.size)
    H = periodic_trajectory_constraint(LoopDerivatives(da, par, th), lim, hessian=True, weights=w)[2]
    wj = fd(lambda t: w @ periodic_trajectory_constraint(LoopDerivatives(da, par, t), lim, hessian=False)[1], th)
    _close(H, wj, 1e-5)


def test_fast_simulation_started_at_t0_matches_the_ltv_loop(plant, system):
    from mancal.loop.controller import controller_from_parametrization
    from mancal.simulation.fast_realistic import FastRealisticLoop

    par = _par()
    cpar = tie_channels(filtered_pd(4, 4, tau=TS), [[1, 3], [2, 4]])
    ctl = controller_from_parametrization(cpar, TH, discrete_par=par)
    steps = 40
    t0 = 0.37 * ripple_period(system)
    pa = periodic_augment(periodic_sampled_plant(plant, system, steps=steps, t0=t0), par.nk)
    r = periodic_response(pa, par, TH, _x0(plant, pa.nbar), second=False)
    sim = FastRealisticLoop(system, ctl, model="ltp", substeps=1).simulate(1e-4 * np.eye(8)[0], steps * TS,
                                                                          controller_init="settled", t0=t0)
    # two formulations of the same LTP loop (Magnus products of different step counts): 1e-6 as
    # the t0 = 0 comparison in test_loop_ltp_constraint
    _close(r.X[:, plant.currents], sim.i[: steps + 1, 0], 1e-6)
    at0 = FastRealisticLoop(system, ctl, model="ltp", substeps=1).simulate(1e-4 * np.eye(8)[0], steps * TS,
                                                                           controller_init="settled")
    assert np.max(np.abs(at0.i - sim.i)) > 1e-3 * np.max(np.abs(sim.i))     # the phase matters


def test_spec_phase_keys():
    base = {"controller": {"form": "filtered-pd", "tied": "axes", "tau": 1e-4, "initial": [-11155.7, -21.733]},
            "design": {"x0": [1e-4, 0, 0, 0, 0, 0, 0, 0]}}
    ok = spec_from_dict({**base, "constraints": {"current": {"model": "both", "phases": 8}}})
    assert ok.current.phases == 8 and ok.current.verify_phases == 64
    for key, bad in (("phases", -1), ("phases", 2.5), ("verify_phases", 0)):
        with pytest.raises(ParameterError, match=f"constraints.current.{key}"):
            spec_from_dict({**base, "constraints": {"current": {"model": "both", key: bad}}})


@pytest.mark.slow
def test_shipped_ltp_design_keeps_i0_at_every_start_phase(system):
    from mancal.loop.spec import load_spec
    from mancal.synthesis.spec_design import design_from_spec
    from mancal.simulation.fast_realistic import FastRealisticLoop

    spec = replace(load_spec("proto-pd-current-ltp"), continuous_reference=False)
    assert spec.current.phases >= 1
    res = design_from_spec(spec, penalties=False, simulate_check=False)
    assert res.ok
    d = res.to_dict()
    ltp = [c for c in d["constraints"] if c["model"] == "ltp"]
    assert ltp and all(c["phases"].startswith("all phases") and c["satisfied"] for c in ltp)
    assert all(c["verified"] <= c["value"] * (1 + 1e-9) for c in ltp)  # the margin covers the finer grid
    I0 = float(system.parameters.I_0)
    P = ripple_period(system)
    x0 = 1e-4 * np.eye(8)[0]
    worst = {}
    for model in ("ltp", "nonlinear"):
        loop = FastRealisticLoop(system, res.controller, model=model)
        peaks = [float(np.max(loop.simulate(x0, 0.06, controller_init="settled", store="summary",
                                            t0=j * P / 64).max_abs_input)) for j in range(64)]
        j = int(np.argmax(peaks))
        worst[model] = (peaks[j], j / 64)
        print(f"{model}: worst start phase {j}/64 of the ripple period, peak |i| = {peaks[j]:.5f} A "
              f"(phase 0: {peaks[0]:.5f} A; I_0 = {I0:g} A)")
    assert all(v[0] <= I0 for v in worst.values()), worst
