"""The constrained LQR (issue 10): derivatives of every constraint function against finite
differences and CasADi's AD, the invariance argument by simulation from the initial set, and
constrained designs that meet their limits, stay stabilizing, or fail naming the limit."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import mancal
from mancal.errors import ArgumentError, NumericalError
from mancal.loop import (augment_plant, decentralized_p, discrete_augment, discretize_parametrization, filtered_pd,
                         pd2p, realistic_plant, sampled_plant, sensor_sensitivity)
from mancal.loop.augment import augment
from mancal.loop.constrained import (InitialSet, LoopDerivatives, OutputLimit, SensitivityLimit, TrajectoryLimit,
                                     criterion_value, design_constrained, output_constraint, sensitivity_constraint,
                                     trajectory_constraint)

TH = np.array([-11155.7, -21.733])          # the thesis's PD2p, stabilizing the default sampled loop
TS = 1e-4


@pytest.fixture(scope="module")
def plant():
    return realistic_plant(mancal.load_system("prototype"))


@pytest.fixture(scope="module")
def sampled(plant):
    par = discretize_parametrization(pd2p(4, 4, tau=TS), TS)
    sp = sampled_plant(plant)
    return discrete_augment(sp, par.nk), par, sp


def _x0(plant, nbar):
    x = np.zeros(nbar)
    x[: plant.N] = plant.embed(1e-4 * np.eye(8)[0])
    x[nbar - 4] = 1e-4                       # the filter settled on the first reading
    return x


def _fd(fun, th, rel=1e-6):
    """Central differences of a vector function, shape (rows, p)."""
    cols = []
    for i in range(th.size):
        h = rel * max(abs(th[i]), 1.0)
        e = np.eye(th.size)[i] * h
        cols.append((np.asarray(fun(th + e)) - np.asarray(fun(th - e))) / (2 * h))
    return np.array(cols).T


def _close(a, b, tol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.max(np.abs(a - b)) <= tol * np.max(np.abs(b)), (a, b)


# ---------------------------------------------------------------- derivatives

def test_criterion_hessian_matches_the_groundwork(plant, sampled):
    from mancal.loop.sampled import discrete_hessian

    da, par, _ = sampled
    W = da.initial_weight(np.eye(plant.N) * 1e-8)
    ev = LoopDerivatives(da, par, TH)
    J, g, H = criterion_value(ev, "trace", W=W)
    _close(H, discrete_hessian(da, par, TH, W), 1e-9)
    G = np.eye(da.Abar.shape[0])[:, [0, 1]] * np.array([1e-4, 3e-5])
    lam = lambda t: criterion_value(LoopDerivatives(da, par, t), "lambda_max", G=G, hessian=False)
    Jl, gl, Hl = criterion_value(ev, "lambda_max", G=G)
    _close(gl, _fd(lambda t: [lam(t)[0]], TH)[0], 1e-6)
    _close(Hl, _fd(lambda t: lam(t)[1], TH), 1e-5)


@pytest.mark.parametrize("initial", ["point", "box", "ellipsoid"])
def test_ellipsoid_constraint_derivatives_against_finite_differences(plant, sampled, initial):
    da, par, sp = sampled
    nbar = da.Abar.shape[0]
    x0 = _x0(plant, nbar)
    Tp = np.zeros((nbar, 2))
    Tp[: plant.N, :] = plant.embedding()[:, :2]
    X = {"point": InitialSet.point(x0), "box": InitialSet.box(Tp, [1e-4, 5e-5]),
         "ellipsoid": InitialSet.ellipsoid(Tp, [1e-4, 5e-5])}[initial]
    lim = OutputLimit("i", np.eye(nbar)[plant.currents.start], 1.17, X)
    f = lambda t: [g for g, _, _ in output_constraint(LoopDerivatives(da, par, t), lim, hessian=False)]
    j = lambda t: np.concatenate([gr for _, gr, _ in
                                  output_constraint(LoopDerivatives(da, par, t), lim, hessian=False)])
    rows = output_constraint(LoopDerivatives(da, par, TH), lim)
    # Step 1e-4 relative, off the rounding floor: the point constraint's values carry rounding
    # noise of ~2.6e-13 relative (the error of a 1e-7 step is 2.6e-6 ~ noise / h), so a 1e-6
    # step had 1.2e-6 of noise; at 1e-4 the noise is ~3e-9 and the truncation error (h^2,
    # 1e-6 at h = 1e-3) 1e-8, against the tolerance 1e-6 (1e-5 for the Hessian).
    _close(np.array([gr for _, gr, _ in rows]), _fd(f, TH, rel=1e-4), 1e-6)
    _close(np.vstack([H for _, _, H in rows]), _fd(j, TH, rel=1e-4).reshape(len(rows), 2, 2).reshape(-1, 2), 1e-5)


def test_trajectory_constraint_derivatives_against_finite_differences(plant):
    # per-channel filtered PD, x and y tied per bearing (4 parameters), on the sampled loop
    from mancal.loop.spec import tie_channels

    par = discretize_parametrization(tie_channels(filtered_pd(4, 4, tau=TS), [[1, 3], [2, 4]]), TS)
    da = discrete_augment(sampled_plant(plant), par.nk)
    nbar = da.Abar.shape[0]
    th = np.array([-11155.7, -21.733, -10000.0, -20.0])
    lim = TrajectoryLimit("i", np.eye(nbar)[plant.currents.start], 1.17, _x0(plant, nbar)[None], 60)
    v, J, _, _ = trajectory_constraint(LoopDerivatives(da, par, th), lim, hessian=False)
    w = np.random.default_rng(3).standard_normal(v.size)
    H = trajectory_constraint(LoopDerivatives(da, par, th), lim, weights=w)[2]
    f = lambda t: trajectory_constraint(LoopDerivatives(da, par, t), lim, hessian=False)
    _close(J, _fd(lambda t: f(t)[0], th), 1e-6)
    _close(H, _fd(lambda t: w @ f(t)[1], th), 1e-5)


def test_continuous_trajectory_and_sensitivity_derivatives(plant):
    par = pd2p(4, 4, tau=TS)
    aug = augment_plant(plant, par.nk)
    nbar = aug.Abar.shape[0]
    lim = TrajectoryLimit("i", np.eye(nbar)[plant.currents.start], 1.17, _x0(plant, nbar)[None], 30, step=5e-5)
    v, J, _, _ = trajectory_constraint(LoopDerivatives(aug, par, TH), lim, hessian=False)
    w = np.random.default_rng(4).standard_normal(v.size)
    H = trajectory_constraint(LoopDerivatives(aug, par, TH), lim, weights=w)[2]
    f = lambda t: trajectory_constraint(LoopDerivatives(aug, par, t), lim, hessian=False)
    _close(J, _fd(lambda t: f(t)[0], TH), 1e-6)
    _close(H, _fd(lambda t: w @ f(t)[1], TH), 1e-5)
    # sensitivity rows |S_ii|^2 on a grid: values against the groundwork, derivatives by FD
    sl = SensitivityLimit(3.0, np.logspace(2, 4.5, 25))
    h, Jh, _ = sensitivity_constraint(LoopDerivatives(aug, par, TH), sl)
    S = sensor_sensitivity(aug, par.K(TH), sl.omega)
    _close(h.reshape(25, 4), np.abs(np.diagonal(S, axis1=1, axis2=2)) ** 2, 1e-12)
    wh = np.random.default_rng(5).standard_normal(h.size)
    Hh = sensitivity_constraint(LoopDerivatives(aug, par, TH), sl, weights=wh)[2]
    g = lambda t: sensitivity_constraint(LoopDerivatives(aug, par, t), sl, hessian=False)
    _close(Jh, _fd(lambda t: g(t)[0], TH), 1e-6)
    _close(Hh, _fd(lambda t: wh @ g(t)[1], TH), 1e-5)


def test_ellipsoid_constraint_against_casadi_ad():
    ca = pytest.importorskip("casadi")
    # a small loop (two plant states, filtered PD: one controller state), P by a Kronecker solve
    aug = augment([[1.0, 0.0], [1.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], nk=1, Q=np.eye(2), R=[[0.5]])
    par = filtered_pd(1, 1, tau=0.05)
    n = aug.Abar.shape[0]
    th = np.array([-4.0, -0.3])
    LoopDerivatives(aug, par, th)                      # stabilizing
    x0 = np.array([1.0, 0.5, 1.0])
    c = np.array([0.3, -1.0, 0.7])
    t = ca.SX.sym("t", par.size)
    K = ca.DM(par.K0)
    for j in range(par.size):
        K = K + t[j] * ca.DM(par.E[j])
    A = ca.DM(aug.Abar) + ca.DM(aug.Bbar) @ K @ ca.DM(aug.Cbar)
    KC = K @ ca.DM(aug.Cbar)
    Qcl = ca.DM(aug.Qbar) + KC.T @ ca.DM(aug.Rbar) @ KC
    I = ca.DM.eye(n)
    M = ca.kron(I, A.T) + ca.kron(A.T, I)              # vec(A'P + PA) = M vec(P)
    P = ca.reshape(ca.solve(M, -ca.vec(Qcl)), n, n)
    g = ca.mtimes([ca.DM(x0).T, P, ca.DM(x0)]) * ca.mtimes(ca.DM(c).T, ca.solve(P, ca.DM(c)))
    H, grad = ca.hessian(g, t)
    fun = ca.Function("g", [t], [g, grad, H])
    gv, gr, Hv = (np.array(v) for v in fun(th))
    ours = output_constraint(LoopDerivatives(aug, par, th), OutputLimit("i", c, 1.0, InitialSet.point(x0)))[0]
    assert abs(ours[0] - gv.item()) <= 1e-10 * abs(gv.item())
    _close(ours[1], gr.ravel(), 1e-9)
    _close(ours[2], Hv, 1e-8)


# ---------------------------------------------------------------- the invariance argument

def test_invariance_by_simulation_from_the_boundary_of_the_initial_set(plant):
    # continuous LTI loop: the bound from a box and from an ellipsoid of initial displacements
    # holds along trajectories started on the set's boundary (vertices, faces, ellipse rim)
    par = pd2p(4, 4, tau=TS)
    aug = augment_plant(plant, par.nk)
    ev = LoopDerivatives(aug, par, TH)
    nbar = aug.Abar.shape[0]
    Tp = np.zeros((nbar, 2))
    Tp[: plant.N] = plant.embedding()[:, :2]
    Tp[plant.N:plant.N + 2] = np.eye(2)                 # the controller settled on the reading
    w = np.array([1e-4, 6e-5])
    c = np.eye(nbar)[plant.currents.start]
    Phi = scipy.linalg.expm(ev.Acl * 2e-5)
    rng = np.random.default_rng(7)
    for X, starts in ((InitialSet.box(Tp, w), [np.array([s1, s2]) * w for s1 in (-1, 1) for s2 in (-1, 1)]
                       + [np.array([1.0, rng.uniform(-1, 1)]) * w for _ in range(4)]),
                      (InitialSet.ellipsoid(Tp, w), [np.array([np.cos(a), np.sin(a)]) * w
                                                     for a in np.linspace(0, 2 * np.pi, 13)])):
        bound = max(np.sqrt(g) for g, _, _ in output_constraint(ev, OutputLimit("i", c, 1.0, X), hessian=False))
        peak = 0.0
        for h in starts:
            x = Tp @ h
            for _ in range(1500):                       # 30 ms
                peak = max(peak, abs(c @ x))
                x = Phi @ x
        assert peak <= bound * (1 + 1e-9)
        assert peak > 0.05 * bound                      # a bound, not a triviality


# ---------------------------------------------------------------- designs

def _toy():
    # x1' = x1 + u, x2' = x1 - x2, u = k y1: stabilizing iff k < -1, so |u(0)| = |k| from x0 = e1
    aug = augment([[1.0, 0.0], [1.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], nk=0, Q=np.eye(2), R=[[1.0]])
    x0 = np.array([1.0, 0.0])
    return aug, decentralized_p(1, 1), x0


def test_toy_constrained_design_is_active_stabilizing_and_certified():
    aug, par, x0 = _toy()
    free = design_constrained(aug, par, [-3.0], W=np.outer(x0, x0))
    u = TrajectoryLimit("u", np.zeros(2), 2.0, x0[None], 300, step=0.01, dc=np.array([[1.0, 0.0]]))
    res = design_constrained(aug, par, [-3.0], W=np.outer(x0, x0), trajectories=[u])
    assert free.theta[0] < -2.0 and free.converged
    assert res.converged and res.stabilizing and res.stability < 0
    assert res.theta[0] == pytest.approx(-2.0, abs=1e-7)
    rep = res.constraints[0]
    assert rep.active and rep.satisfied and rep.multiplier > 0 and rep.value == pytest.approx(2.0, rel=1e-7)
    assert res.J > free.J and res.certificate["lagrangian_gradient_norm"] < 1e-6 * res.J
    # the multiplier is the shadow price: dJ*/dlimit = -multiplier / limit
    u2 = TrajectoryLimit("u", np.zeros(2), 2.001, x0[None], 300, step=0.01, dc=np.array([[1.0, 0.0]]))
    res2 = design_constrained(aug, par, [-3.0], W=np.outer(x0, x0), trajectories=[u2])
    assert (res2.J - res.J) / 0.001 == pytest.approx(-rep.multiplier / 2.0, rel=2e-3)
    # parameter bounds: an active bound reports its multiplier
    rb = design_constrained(aug, par, [-1.5], W=np.outer(x0, x0), bounds={"kp1": (-1.8, -1.2)})
    b = [r for r in rb.constraints if r.name == "lower bound on kp1"][0]
    assert b.active and rb.theta[0] == pytest.approx(-1.8)


def test_infeasible_limit_is_named():
    aug, par, x0 = _toy()
    u = TrajectoryLimit("coil current u", np.zeros(2), 0.5, x0[None], 100, step=0.02, dc=np.array([[1.0, 0.0]]))
    with pytest.raises(NumericalError, match="coil current u"):
        design_constrained(aug, par, [-3.0], W=np.outer(x0, x0), trajectories=[u], max_iter=60)


def test_design_refuses_a_non_stabilizing_start_and_bad_bounds():
    aug, par, x0 = _toy()
    with pytest.raises(ArgumentError, match="stabilize"):
        design_constrained(aug, par, [0.5], W=np.outer(x0, x0))
    with pytest.raises(ArgumentError, match="unknown parameter"):
        design_constrained(aug, par, [-3.0], W=np.outer(x0, x0), bounds={"kd": (0, 1)})


def test_sampled_current_limit_holds_between_samples(plant, sampled):
    # an active 0.8 A limit on the sampled prototype loop; checked on the hybrid loop
    # (continuous plant, ZOH command, delay) at 20 points per sample
    da, par, sp = sampled
    nbar = da.Abar.shape[0]
    x0 = _x0(plant, nbar)
    W = np.outer(x0, x0)
    eye = np.eye(nbar)
    lims = [TrajectoryLimit(f"i{j}", eye[plant.currents.start + j], 0.8, x0[None], 150) for j in range(2)]
    lims += [TrajectoryLimit(f"u{j}", eye[plant.N + j], 0.8, x0[None], 150) for j in range(2)]
    res = design_constrained(da, par, TH, W=W, trajectories=lims)
    assert res.converged and res.stabilizing and res.stability < 1
    assert any(r.active for r in res.constraints)
    # hybrid simulation
    K = par.K(res.theta)
    m, q = 4, 4
    DK, CK, BK, AK = K[:m, :q], K[:m, q:], K[m:, :q], K[m:, q:]
    N = plant.N
    xp, z, held = x0[:N].copy(), x0[nbar - 4:].copy(), np.zeros(m)
    Ad, Bd = [scipy.linalg.expm(np.block([[plant.A, plant.B], [np.zeros((m, N + m))]]) * TS / 20)[:N, k]
              for k in (slice(0, N), slice(N, N + m))]
    peak = 0.0
    for _ in range(400):
        y = plant.C @ xp
        v = DK @ y + CK @ z
        z = AK @ z + BK @ y
        for _ in range(20):                             # the held command is the previous sample's
            peak = max(peak, float(np.max(np.abs(xp[plant.currents]))))
            xp = Ad @ xp + Bd @ held
        held = v
    assert peak <= 0.8 * (1 + 1e-6)
    assert peak > 0.72


def test_zone_constraint_holds_on_a_fine_grid(plant, sampled):
    # zone A (peak 3) from the thesis's PD2p on the sampled loop (controller settled on the first
    # reading), verified on a fine grid
    da, par, _ = sampled
    nbar = da.Abar.shape[0]
    T = np.zeros((nbar, 8))
    T[: plant.N] = plant.embedding()
    T[nbar - 4:, :4] = np.eye(4)
    W = T @ T.T / 8
    w = np.logspace(np.log10(2 * np.pi * 50), np.log10(np.pi / TS * 0.999), 40)
    res = design_constrained(da, par, TH, criterion="trace", W=W, sensitivity=SensitivityLimit(3.0, w, TS))
    assert res.converged and res.stabilizing
    fine = np.linspace(2 * np.pi * 5, np.pi / TS, 20000)
    S = sensor_sensitivity(da, par.K(res.theta), fine, Ts=TS)
    peak = np.abs(np.diagonal(S, axis1=1, axis2=2)).max()
    assert peak <= 3.0 * (1 + 1e-5)
    sens = [r for r in res.constraints if r.kind == "sensitivity"]
    assert len(sens) == 4 and max(r.verified for r in sens) == pytest.approx(peak, rel=1e-3)
