"""The one LQ engine (:mod:`mancal.nlp.lq_engine`) and its adapters.

Checked against independent computations: SciPy's Lyapunov/Stein solvers (Bartels-Stewart,
a different algorithm from the engine's Schur-basis ``dtrsyl`` and Smith doubling), central
finite differences with steps far off the rounding floor, the two Hessian formulas of the
engine against each other (forward sensitivities versus second-order adjoint), and the
continuous loop as the limit of its exactly sampled loop.

Tolerances: the random loops below have closed-loop eigenvalues with real parts (continuous) at
most about -0.3 and radius (sampled) at most about 0.8, so the Lyapunov and Stein operators have
condition numbers of order 10 to 100; two exact formulas then agree to about ``1e2 * n * eps``
relative, and ``1e-9`` leaves a wide margin. A central difference with step ``h`` has
truncation ``h^2 |J'''| / 6`` and rounding ``eps |J| / h``; with ``h = 1e-5`` (parameters of
order one) both are below ``1e-9`` relative, so ``1e-6`` is safe and still fails on any wrong
term (those are of relative size one).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import UnstableError
from mancal.loop.augment import AugmentedLoop, augment, augment_blocks, filtered_pd
from mancal.loop.cost import loop_cost, parametrized_cost, parametrized_hessian
from mancal.loop.elements import DigitalSpec
from mancal.loop.loop_derivatives import LoopDerivatives
from mancal.loop.sampled import (discrete_augment, discrete_cost, discrete_hessian, discretize_parametrization,
                                 sampled_plant, van_loan)
from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop
from mancal.nlp.lqcost import LQProblem, cost_sensitivities, derivatives, evaluate, hessian_vector

H_FD = 1e-5
FD_RTOL = 1e-6
EXACT_RTOL = 1e-9


def _stable(rng, n, margin=1.0):
    M = rng.standard_normal((n, n))
    return M - (np.max(np.linalg.eigvals(M).real) + margin) * np.eye(n)


def _psd(rng, n, rank=None):
    G = rng.standard_normal((n, rank or n))
    return G @ G.T + (0.0 if rank else 0.1) * np.eye(n)


def _random_loop(rng, n, m, q, *, discrete, cross):
    """A loop stable at ``theta = 0`` with a small affine gain around it."""
    A = _stable(rng, n)
    if discrete:
        A = scipy.linalg.expm(0.2 * A)            # radius <= exp(-0.2) ~ 0.82
    B = rng.standard_normal((n, m))
    C = None if q is None else rng.standard_normal((q, n))
    qq = n if q is None else q
    S = 0.1 * rng.standard_normal((n, m)) if cross else None
    loop = LQLoop(A=A, B=B, C=C, Q=_psd(rng, n), R=_psd(rng, m), S=S, dt=0.2 if discrete else None)
    k = 3
    gain = AffineGain(offset=0.02 * rng.standard_normal((m, qq)), basis=0.05 * rng.standard_normal((k, m, qq)))
    return loop, gain


def _fd_gradient(f, theta, h=H_FD):
    g = np.empty(theta.size)
    for i in range(theta.size):
        e = np.zeros(theta.size)
        e[i] = h
        g[i] = (f(theta + e) - f(theta - e)) / (2 * h)
    return g


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


CASES = [(False, None, False), (False, 2, False), (True, None, False), (True, 2, True), (False, 3, True)]


@pytest.mark.parametrize("discrete,q,cross", CASES)
@pytest.mark.parametrize("solver", ["schur", "refined"])
def test_engine_against_scipy_and_finite_differences(discrete, q, cross, solver):
    rng = np.random.default_rng(7 + 3 * discrete + (q or 0) + 11 * cross)
    n, m = 6, 2
    loop, gain = _random_loop(rng, n, m, q, discrete=discrete, cross=cross)
    eng = LQEngine(loop, gain, solver=solver)
    W = _psd(rng, n, rank=2)
    theta = rng.standard_normal(gain.k)
    pt = eng.point(theta)
    assert pt.stable
    # P by SciPy (Bartels-Stewart) on the closed loop formed here
    F = gain.K(theta) @ (np.eye(n) if loop.C is None else loop.C)
    Acl = loop.A + loop.B @ F
    S = np.zeros((n, m)) if loop.S is None else loop.S
    Qcl = loop.Q + S @ F + F.T @ S.T + F.T @ loop.R @ F
    if discrete:
        P_ref = scipy.linalg.solve_discrete_lyapunov(Acl.T, Qcl, method="direct")
    else:
        P_ref = scipy.linalg.solve_continuous_lyapunov(Acl.T, -Qcl)
    assert _rel(pt.P, P_ref) < EXACT_RTOL
    J = eng.cost(pt, W)
    assert J == pytest.approx(float(np.sum(P_ref * W)), rel=EXACT_RTOL)

    def f(t):
        return eng.cost(eng.point(t), W)

    L = eng.adjoint(pt, W)
    g = eng.gradient(pt, L)
    assert _rel(g, _fd_gradient(f, theta)) < FD_RTOL
    H = eng.hessian(pt, L)
    H_fd = np.array([_fd_gradient(lambda t, j=j: eng.gradient(eng.point(t), eng.adjoint(eng.point(t), W))[j], theta)
                     for j in range(gain.k)])
    assert _rel(H, H_fd) < FD_RTOL
    # the second-order adjoint (two solves per direction) against the forward-sensitivity Hessian
    v = rng.standard_normal(gain.k)
    assert _rel(eng.hessian_vector(pt, L, v), H @ v) < EXACT_RTOL
    # dJ/dK against the chain rule through the basis
    GK = eng.gain_gradient(pt, L)
    assert _rel(np.tensordot(gain.basis, GK, axes=([1, 2], [0, 1])), g) < EXACT_RTOL
    # sensitivities against central differences of P
    dP = np.array([pt.to_problem(X) for X in eng.sensitivities(pt)])
    for i in range(gain.k):
        e = np.zeros(gain.k)
        e[i] = H_FD
        dP_fd = (eng.point(theta + e).P - eng.point(theta - e).P) / (2 * H_FD)
        assert _rel(dP[i], dP_fd) < FD_RTOL


def test_sampled_cost_tends_to_the_continuous_cost():
    """The exactly sampled loop (ZOH, Van Loan weights, no delay) under the same static gain
    has the continuous cost plus ``O(dt)``: halving ``dt`` halves the gap."""
    rng = np.random.default_rng(3)
    n, m = 4, 2
    A = _stable(rng, n)
    B = rng.standard_normal((n, m))
    Q, R = _psd(rng, n), _psd(rng, m)
    gain = AffineGain(offset=np.zeros((m, n)), basis=0.1 * rng.standard_normal((2, m, n)))
    theta = np.array([0.3, -0.2])
    W = _psd(rng, n)
    cont = LQEngine(LQLoop(A=A, B=B, C=None, Q=Q, R=R), gain)
    pc = cont.point(theta)
    Jc = cont.cost(pc, W)
    gc = cont.gradient(pc, cont.adjoint(pc, W))
    gaps, ggaps = [], []
    for dt in (4e-3, 2e-3, 1e-3):
        Ad, Bd, Wd = van_loan(A, B, Q, R, dt)
        samp = LQEngine(LQLoop(A=Ad, B=Bd, C=None, Q=Wd[:n, :n], R=Wd[n:, n:], S=Wd[:n, n:], dt=dt), gain)
        ps = samp.point(theta)
        # the sampled sum is the integral with u held; both start from the same x0 moments
        gaps.append(samp.cost(ps, W) - Jc)
        ggaps.append(np.max(np.abs(samp.gradient(ps, samp.adjoint(ps, W)) - gc)))
    assert abs(gaps[-1]) < 10 * 1e-3 * np.linalg.norm(pc.Acl, 2) * abs(Jc)
    for a, b in zip(gaps, gaps[1:]):
        assert 1.8 < a / b < 2.2          # first order in dt
    for a, b in zip(ggaps, ggaps[1:]):
        assert 1.8 < a / b < 2.2


def test_unstable_point_has_no_cost_and_no_derivatives():
    loop = LQLoop(A=[[1.0]], B=[[1.0]], C=None, Q=[[1.0]], R=[[1.0]])
    eng = LQEngine(loop, AffineGain(offset=[[0.0]], basis=[[[1.0]]]))
    pt = eng.point([0.5])
    assert not pt.stable and eng.cost(pt, [[1.0]]) == float("inf")
    with pytest.raises(NumericalError, match="not stable"):
        eng.adjoint(pt, [[1.0]])
    with pytest.raises(NumericalError):
        pt.P
    samp = LQEngine(LQLoop(A=[[1.2]], B=[[1.0]], C=None, Q=[[1.0]], R=[[1.0]], dt=0.1),
                    AffineGain(offset=[[0.0]], basis=[[[1.0]]]))
    assert not samp.point([0.0]).stable and samp.point([-0.5]).stable


def test_bad_inputs_name_what_is_wrong():
    with pytest.raises(ArgumentError, match="B must have 2 rows"):
        LQLoop(A=np.eye(2), B=np.ones((3, 1)), C=None, Q=np.eye(2), R=np.eye(1))
    with pytest.raises(ArgumentError, match="dt"):
        LQLoop(A=np.eye(1), B=np.eye(1), C=None, Q=np.eye(1), R=np.eye(1), dt=-1.0)
    loop = LQLoop(A=-np.eye(2), B=np.ones((2, 1)), C=None, Q=np.eye(2), R=np.eye(1))
    with pytest.raises(ArgumentError, match="gain must have shape"):
        LQEngine(loop, AffineGain(offset=np.zeros((2, 2)), basis=np.zeros((1, 2, 2))))
    with pytest.raises(ArgumentError, match="solver"):
        LQEngine(loop, AffineGain(offset=np.zeros((1, 2)), basis=np.zeros((1, 1, 2))), solver="qr")
    eng = LQEngine(loop, AffineGain(offset=np.zeros((1, 2)), basis=np.zeros((1, 1, 2))))
    with pytest.raises(ArgumentError, match="theta must have 1"):
        eng.point([0.0, 1.0])


# -- the adapters against the engine --------------------------------------------------------

def test_lqcost_adapter_against_the_refined_engine():
    rng = np.random.default_rng(11)
    n, m, k = 7, 2, 4
    pb = LQProblem(A=_stable(rng, n), B=rng.standard_normal((n, m)), Q=_psd(rng, n), R=_psd(rng, m),
                   W=_psd(rng, n, rank=1), basis=0.1 * rng.standard_normal((k, m, n)), offset=np.zeros((m, n)))
    ref = LQEngine(LQLoop(A=pb.A, B=pb.B, C=None, Q=pb.Q, R=pb.R), AffineGain(pb.offset, pb.basis),
                   solver="refined")
    for _ in range(3):
        theta = rng.standard_normal(k)
        e = evaluate(pb, theta, order=2)
        pt = ref.point(theta)
        L = ref.adjoint(pt, pb.W)
        assert e.stable and pt.stable
        assert e.J == pytest.approx(ref.cost(pt, pb.W), rel=EXACT_RTOL)
        assert _rel(e.P(), pt.P) < EXACT_RTOL
        assert _rel(e.gradient, ref.gradient(pt, L)) < EXACT_RTOL
        assert _rel(e.hessian, ref.hessian(pt, L)) < EXACT_RTOL
        v = rng.standard_normal(k)
        assert _rel(hessian_vector(pb, derivatives(pb, evaluate(pb, theta), 1), v), ref.hessian_vector(pt, L, v)) \
            < EXACT_RTOL
        assert _rel(cost_sensitivities(pb, e), ref.sensitivities(pt)) < EXACT_RTOL


def _random_augmented(rng):
    N, m, q = 5, 2, 2
    aug = augment(_stable(rng, N), rng.standard_normal((N, m)), rng.standard_normal((q, N)), nk=2,
                  Q=_psd(rng, N), R=_psd(rng, m))
    return aug, filtered_pd(m, q, tau=0.5)


def test_continuous_loop_adapters_against_the_schur_engine():
    rng = np.random.default_rng(5)
    aug, par = _random_augmented(rng)
    W = aug.initial_weight(_psd(rng, aug.N))
    ref = LQEngine(aug.lq_loop(), par.affine_gain(), solver="schur")
    for _ in range(3):
        theta = 0.1 * rng.standard_normal(par.size)
        pt = ref.point(theta)
        L = ref.adjoint(pt, W)
        res = parametrized_cost(aug, par, theta, W)
        assert res.J == pytest.approx(ref.cost(pt, W), rel=EXACT_RTOL)
        assert _rel(res.grad_theta, ref.gradient(pt, L)) < EXACT_RTOL
        assert _rel(res.grad_K, ref.gain_gradient(pt, L)) < EXACT_RTOL
        assert _rel(res.L, pt.to_problem(L)) < EXACT_RTOL
        assert _rel(parametrized_hessian(aug, par, theta, W), ref.hessian(pt, L)) < EXACT_RTOL
        assert loop_cost(aug, par.K(theta), W).J == pytest.approx(res.J, rel=EXACT_RTOL)
        ev = LoopDerivatives(aug, par, theta)
        assert _rel(ev.trace_hessian(W), ref.hessian(pt, L)) < EXACT_RTOL
        assert _rel(ev.trace_gradient(W), ref.gradient(pt, L)) < EXACT_RTOL
        assert _rel(ev.gramian(W), pt.to_problem(L)) < EXACT_RTOL
    with pytest.raises(UnstableError):
        parametrized_cost(aug, par, [50.0, 0.0, 50.0, 0.0], W)


class _Plant:
    """A plant given by its matrices, for :func:`sampled_plant`."""

    def __init__(self, A, B, C, Q, R):
        self.A, self.B, self.C, self.Q, self.R = A, B, C, Q, R


def test_sampled_loop_adapters_against_the_engine_and_finite_differences():
    rng = np.random.default_rng(9)
    N, m, q = 5, 2, 2
    plant = _Plant(_stable(rng, N), rng.standard_normal((N, m)), rng.standard_normal((q, N)), _psd(rng, N),
                   _psd(rng, m))
    sp = sampled_plant(plant, DigitalSpec(Ts=0.05, delay_samples=1))
    par = discretize_parametrization(filtered_pd(m, q, tau=0.5), 0.05)
    da = discrete_augment(sp, par.nk)
    W = da.initial_weight(_psd(rng, N))
    ref = LQEngine(LQLoop(A=da.Abar, B=da.Bbar, C=da.Cbar, Q=da.Qbar, R=da.Rbar, S=da.Sbar, dt=0.05),
                   par.affine_gain())
    theta = 0.1 * rng.standard_normal(par.size)
    pt = ref.point(theta)
    L = ref.adjoint(pt, W)
    res = discrete_cost(da, par.K(theta), W)
    assert res.J == pytest.approx(ref.cost(pt, W), rel=EXACT_RTOL)
    assert res.rho == pytest.approx(pt.stability, rel=1e-12)
    g = par.gradient(res.grad_K)
    assert _rel(g, ref.gradient(pt, L)) < EXACT_RTOL
    assert _rel(g, _fd_gradient(lambda t: discrete_cost(da, par.K(t), W).J, theta)) < FD_RTOL
    H = discrete_hessian(da, par, theta, W)
    H_fd = np.array([_fd_gradient(lambda t, j=j: par.gradient(discrete_cost(da, par.K(t), W).grad_K)[j], theta)
                     for j in range(par.size)])
    assert _rel(H, H_fd) < FD_RTOL
    assert _rel(H, ref.hessian(pt, L)) < EXACT_RTOL
    ev = LoopDerivatives(da, par, theta)
    assert ev.discrete
    assert _rel(ev.trace_hessian(W), H) < EXACT_RTOL
    v = rng.standard_normal(par.size)
    assert _rel(ref.hessian_vector(pt, L, v), H @ v) < EXACT_RTOL
    with pytest.raises(NumericalError, match="Schur-stable"):
        discrete_cost(da, par.K(np.full(par.size, 1e3)), W)


def test_adapters_refuse_a_non_finite_gain():
    aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    with pytest.raises(ArgumentError, match="K must be finite"):
        loop_cost(aug, [[np.nan]], [[1.0]])
    sp = sampled_plant(_Plant(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.eye(2), np.eye(1)), DigitalSpec())
    da = discrete_augment(sp, 0)
    with pytest.raises(ArgumentError, match="K must be finite"):
        discrete_cost(da, [[np.inf]], da.initial_weight(np.eye(2)))


def test_one_augmented_container():
    """The continuous, sampled and (per-sample) periodic loops share the blocks and closed loop."""
    rng = np.random.default_rng(2)
    N, m, q, nk = 4, 2, 3, 2
    A, B, C = rng.standard_normal((N, N)), rng.standard_normal((N, m)), rng.standard_normal((q, N))
    aug = augment(A, B, C, nk)
    sp = sampled_plant(_Plant(A, B, C, np.eye(N), np.eye(m)), DigitalSpec(Ts=1e-3, delay_samples=0))
    da = discrete_augment(sp, nk)
    assert isinstance(aug, AugmentedLoop) and isinstance(da, AugmentedLoop)
    K = rng.standard_normal(aug.K_shape)
    # the closed loop by its definition, formed here block by block
    Acl = np.block([[A + B @ K[:m, :q] @ C, B @ K[:m, q:]], [K[m:, :q] @ C, K[m:, q:]]])
    assert np.allclose(aug.closed_loop(K), Acl, rtol=1e-14, atol=1e-13)
    Phi = np.block([[sp.A + sp.B @ K[:m, :q] @ sp.C, sp.B @ K[:m, q:]], [K[m:, :q] @ sp.C, K[m:, q:]]])
    assert np.allclose(da.closed_loop(K), Phi, rtol=1e-14, atol=1e-13)
    # a stack of samples gives the blocks of each sample
    As, Bs = rng.standard_normal((3, N, N)), rng.standard_normal((3, N, m))
    Abar, Bbar, Cbar = augment_blocks(As, Bs, C, nk)
    for k in range(3):
        a, b, c = augment_blocks(As[k], Bs[k], C, nk)
        assert np.array_equal(Abar[k], a) and np.array_equal(Bbar[k], b) and np.array_equal(Cbar, c)
    with pytest.raises(ArgumentError, match="K must have shape"):
        da.closed_loop(np.zeros((1, 1)))
    with pytest.raises(ArgumentError, match="nk must be a whole number"):
        discrete_augment(sp, -1)
