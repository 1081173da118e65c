"""The full-order (LQG) reference of the sampled loop: gains against python-control, its cost
against a direct Lyapunov solve, its H2 optimality, and the price of a fixed order."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import mancal
from mancal.errors import ArgumentError
from mancal.loop import pd2p, realistic_plant
from mancal.loop.constrained import design_constrained
from mancal.loop.elements import DigitalSpec
from mancal.loop.reference import fixed_order_price, lqg_reference
from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant

control = pytest.importorskip("control")

NOISE = 1e-6          # sensor noise RMS per sample (m): a capacitive sensor's micron


def _setup(delay: int = 1):
    plant = realistic_plant(mancal.load_system("prototype"))
    sp = sampled_plant(plant, DigitalSpec(Ts=1e-4, delay_samples=delay))
    T = plant.embedding()
    return plant, sp, T @ T.T / T.shape[1]


def _stochastic_cost(ref, K):
    """tr(P N): the stationary cost per sample under process noise Wp and sensor noise V,
    by a direct Lyapunov solve (independent of the engine)."""
    lp = ref.loop
    Phi = lp.Abar + lp.Bbar @ K @ lp.Cbar
    KC = K @ lp.Cbar
    Qcl = lp.Qbar + lp.Sbar @ KC + KC.T @ lp.Sbar.T + KC.T @ lp.Rbar @ KC
    P = scipy.linalg.solve_discrete_lyapunov(Phi.T, Qcl)
    q = ref.sensor_noise.shape[0]
    G = lp.Bbar @ K[:, :q]
    N = np.zeros_like(P)
    N[:ref.order, :ref.order] = ref.process_noise
    N += G @ ref.sensor_noise @ G.T
    return float(np.sum(P * N))


@pytest.mark.parametrize("delay", [0, 1])
def test_gains_equal_python_control_dlqr_and_dlqe(delay):
    _, sp, Wp = _setup(delay)
    ref = lqg_reference(sp, Wp, NOISE)
    Q, S, R = sp.Gx.T @ sp.Wd @ sp.Gx, sp.Gx.T @ sp.Wd @ sp.Gv, sp.Gv.T @ sp.Wd @ sp.Gv
    if delay == 0:
        F, _, _ = control.dlqr(sp.A, sp.B, Q, R, S)
        # two Riccati solvers (scipy's and SLICOT's or python-control's): agree to ~1e-8 of the gain
        np.testing.assert_allclose(ref.F, F, rtol=1e-6, atol=1e-8 * np.abs(F).max())
    Wfull = np.pad(Wp, (0, sp.Nd - sp.N))
    L, _, _ = control.dlqe(sp.A, np.eye(sp.Nd), sp.C, Wfull, NOISE ** 2 * np.eye(sp.q))
    np.testing.assert_allclose(ref.L, L, rtol=1e-6, atol=1e-8 * np.abs(L).max())


def test_lqg_cost_equals_a_direct_lyapunov_solve_and_is_h2_optimal():
    _, sp, Wp = _setup()
    ref = lqg_reference(sp, Wp, NOISE)
    lp = ref.loop
    Phi = lp.Abar + lp.Bbar @ ref.K @ lp.Cbar
    KC = ref.K @ lp.Cbar
    Qcl = lp.Qbar + lp.Sbar @ KC + KC.T @ lp.Sbar.T + KC.T @ lp.Rbar @ KC
    P = scipy.linalg.solve_discrete_lyapunov(Phi.T, Qcl)
    W = lp.initial_weight(Wp)
    # the engine's Stein solve against scipy's Bartels-Stewart: the loop has spectral radius
    # 0.9989 (Stein condition ~ 1 / (1 - rho^2) ~ 450) and the delay line's eigenvalues at z = 0
    # make its eigenbasis nearly defective; the two agree to ~5e-8, 1e-6 leaves room
    np.testing.assert_allclose(ref.J, np.sum(P * W), rtol=1e-6)
    assert ref.J >= ref.J_state_feedback
    # H2 optimality: the stochastic cost is stationary at K_LQG among all 20-state controllers.
    # Along random relative perturbations of (A_K, B_K, C_K) its central-difference slope is at
    # the noise of the cost itself (accurate to ~5e-8 relative, divided by the step 1e-5: a few
    # 1e-3 of J), while the same controller with its state feedback detuned by 5 % has a slope of
    # the order of J: the check tells an optimum from a near miss
    J0 = _stochastic_cost(ref, ref.K)
    bad = ref.K.copy()
    bad[:sp.m, sp.q:] *= 1.05
    Jb = _stochastic_cost(ref, bad)
    rng = np.random.default_rng(3)
    eps = 1e-5
    for _ in range(3):
        D = rng.standard_normal(ref.K.shape)
        D[:sp.m, :sp.q] = 0.0                      # the LQG controller is strictly proper
        slope, slope_bad = ((_stochastic_cost(ref, K * (1 + eps * D)) - _stochastic_cost(ref, K * (1 - eps * D)))
                            / (2 * eps) for K in (ref.K, bad))
        assert abs(slope) < 0.1 * J0 and abs(slope_bad) > 1.0 * Jb, (slope / J0, slope_bad / Jb)


def test_price_of_the_fixed_order_for_a_pd2p_design():
    plant, sp, Wp = _setup()
    par = discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4)
    da = discrete_augment(sp, par.nk)
    W = da.initial_weight(Wp)
    des = design_constrained(da, par, [-11155.7, -21.733], criterion="trace", W=W)
    ref = lqg_reference(sp, Wp, NOISE)
    price = fixed_order_price(ref, da, par, des.theta, W)
    # the same engine: the fixed-order cost is the design's own
    np.testing.assert_allclose(price.J_fixed, des.J, rtol=1e-10)
    assert price.ratio_state_feedback >= 1.0           # nothing beats full-state feedback
    assert price.ratio == price.J_fixed / price.J_lqg and f"{price.ratio:.4g} times" in price.sentence()
    with pytest.raises(ArgumentError, match="initial weight"):
        fixed_order_price(ref, da, par, des.theta, 2 * W)


def test_noise_free_sensors_are_refused():
    _, sp, Wp = _setup()
    with pytest.raises(ArgumentError, match="sensor_noise_rms must be positive"):
        lqg_reference(sp, Wp, 0.0)
