"""Stabilization inside a structure, the converged/optimal flags, and the large-k Newton step.

* A mask whose stabilizing gains all lie at large gain in a thin cone (normalized size above
  1e3): the former stabilization refused it ("no stabilizing gain found in the structure").
* Gradient sampling needs the abscissa's gradient: checked against central differences.
* Random sparse-mask systems that the former stabilization refused while a stabilizing gain
  exists (found here and checked by eigenvalues).
* ``optimal`` never stands beside "not converged".
* Truncated CG with Hessian-vector products reaches the dense-Hessian Newton point.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import mancal
from mancal.laws.lqr import lqr_gain
from mancal.laws.structure import from_mask, preset
from mancal.laws.structured import design_structured
from mancal.nlp.lqcost import evaluate, scale_problem
from mancal.nlp.reduced_space import newton
from mancal.nlp.stabilization import abscissa_gradients, stabilize

DATA = Path(__file__).parent / "data"


def lyapunov_cost(A, B, F, W):
    """tr(P W) of u = F x with Q = R = I, by SciPy's Bartels-Stewart solver (independent)."""
    AF = A + B @ F
    P = scipy.linalg.solve_continuous_lyapunov(AF.T, -(np.eye(A.shape[0]) + F.T @ F))
    return float(np.sum(P * W))


def test_thin_cone_mask_gets_a_stabilizing_converged_design():
    case = np.load(DATA / "structured_false_refusal_n6m2.npz")
    A, B, mask, F_ref = case["A"], case["B"], case["mask"], case["F_stabilizing"]
    n, m = B.shape
    d = design_structured((A, B, np.eye(n), np.eye(m)), from_mask(mask), global_check_grid=0)
    alpha = np.linalg.eigvals(A + B @ d.F).real.max()
    assert alpha < 0 and d.stabilizing
    assert d.stabilization["needed"] and d.stabilization["success"]
    assert d.converged and d.stationarity <= 1e-10, d.message
    assert np.all(d.F[mask == 0] == 0.0)
    # The reference gain stabilizes (abscissa -0.0078) at a far higher cost; the design's cost
    # agrees with an independent Lyapunov solve. Both closed loops have an eigenvalue within
    # 0.01 of the axis (condition ~1e3 x that of the data), hence 1e-8 relative.
    W = np.eye(n) / n
    assert np.linalg.eigvals(A + B @ F_ref).real.max() < 0
    assert d.cost == pytest.approx(lyapunov_cost(A, B, d.F, W), rel=1e-8)
    assert d.cost < lyapunov_cost(A, B, F_ref, W)


def test_abscissa_gradient_matches_central_differences():
    rng = np.random.default_rng(5)
    n, m = 5, 2
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    mask = (rng.random((m, n)) < 0.5).astype(float)
    mask[0, 0] = 1
    st = from_mask(mask)
    sp, _ = scale_problem(A, B, np.eye(n), np.eye(m), np.eye(n) / n, st.basis, st.offset)
    thetas = rng.standard_normal((4, st.k))
    alpha, G = abscissa_gradients(sp, thetas)
    h = 1e-6
    for th, a, g in zip(thetas, alpha, G):
        lam = np.linalg.eigvals(sp.A + sp.B @ sp.gain(th))
        assert a == pytest.approx(lam.real.max(), abs=1e-12)
        fd = np.array([(abscissa_gradients(sp, (th + h * e)[None])[0][0]
                        - abscissa_gradients(sp, (th - h * e)[None])[0][0]) / (2 * h) for e in np.eye(st.k)])
        # Central differences: truncation O(h^2 |alpha'''|) ~ 1e-12 and rounding ~eps/h ~ 1e-10
        # for a simple eigenvalue (random points: almost surely simple, separation >> h).
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)


def sparse_mask_system(seed: int):
    """An unstable plant and a sparse mask (the family of ``bench_nlp.py`` Table 4)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    m = int(rng.integers(1, min(3, n) + 1))
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    k = int(rng.integers(1, min(4, m * n) + 1))
    mask = np.zeros(m * n)
    mask[rng.choice(m * n, k, replace=False)] = 1
    return A, B, from_mask(mask.reshape(m, n))


# Seeds of that family that the former stabilization (shifted barrier, BFGS on the abscissa,
# sampling up to radius 30) refused: every one of the first 200 seeds where a stabilizing gain
# was found since (6 of 87 refusals).
FORMER_REFUSALS = [6, 7, 26, 46, 75, 167]


@pytest.mark.parametrize("seed", FORMER_REFUSALS)
def test_former_refusals_get_a_stabilizing_design(seed):
    A, B, st = sparse_mask_system(seed)
    n, m = B.shape
    d = design_structured((A, B, np.eye(n), np.eye(m)), st, global_check_grid=0)
    assert np.linalg.eigvals(A + B @ d.F).real.max() < 0
    assert st.contains(d.F)
    assert not (d.optimal and not d.converged)


def test_stabilize_never_claims_an_unstable_gain_and_is_reproducible():
    A, B, st = sparse_mask_system(FORMER_REFUSALS[0])
    n, m = B.shape
    sp, sc = scale_problem(A, B, np.eye(n), np.eye(m), np.eye(n) / n, st.basis, st.offset)
    th0 = sc.to_scaled(st.project(lqr_gain(A, B, np.eye(n), np.eye(m))[0]).theta)
    r1, r2 = stabilize(sp, th0), stabilize(sp, th0)
    assert r1.success and evaluate(sp, r1.theta).stable
    np.testing.assert_array_equal(r1.theta, r2.theta)
    assert r1.attempts and r1.attempts[-1]["success"]


# Seeds of the same family where the former design came out "NOT converged" (the relative
# stationarity stopped at 1e-9..1e-8, at the rounding floor of the cost) and yet "certified
# optimal" (predicted cost excess 1e-24).
FORMER_CONTRADICTIONS = [20, 56, 71, 86, 135]


@pytest.mark.parametrize("seed", FORMER_CONTRADICTIONS)
def test_optimal_never_stands_beside_not_converged(seed):
    A, B, st = sparse_mask_system(seed)
    n, m = B.shape
    try:
        d = design_structured((A, B, np.eye(n), np.eye(m)), st, global_check_grid=0)
    except mancal.errors.StructuredDesignError:
        return  # no design, no flags
    assert d.optimal <= d.converged
    assert d.message.startswith("converged and certified optimal") == d.optimal


def test_unreachable_tol_is_not_converged_and_not_optimal(academic):
    # A tolerance below the rounding floor: the stopping rule cannot be met, and a design that
    # says so is not "certified optimal" either, although its predicted excess is ~0.
    d = design_structured(academic, "pd2p", tol=1e-17, global_check_grid=0)
    assert not d.converged and d.optimal is False
    assert d.suboptimality <= 1e-20
    assert d.message.startswith("NOT converged") and "the stopping rule was not met" in d.message
    assert d.to_dict()["optimal"] is False and d.to_dict()["converged"] is False
    tight = design_structured(academic, "pd2p", global_check_grid=0)
    assert tight.converged and tight.optimal


def test_hessian_vector_newton_matches_dense_newton():
    # decentralized with p = 10 inputs: k = 20 > HESSIAN_LIMIT, so the default step is CG.
    rng = np.random.default_rng(2)
    p = 10
    G = rng.standard_normal((p, p))
    A21 = 4.0 * (np.eye(p) + 0.5 * (G + G.T) / np.linalg.norm(G + G.T, 2))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, -0.1 * np.eye(p)]])
    B = np.vstack([np.zeros((p, p)), np.eye(p) + 0.1 * rng.standard_normal((p, p))])
    Q, R = np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p)
    st = preset("decentralized", p, 2 * p)
    sp, sc = scale_problem(A, B, Q, R, np.eye(2 * p) / (2 * p), st.basis, st.offset)
    th0 = stabilize(sp, sc.to_scaled(st.project(lqr_gain(A, B, Q, R)[0]).theta)).theta
    cg = newton(sp, th0)
    dense = newton(sp, th0, hessian_limit=10**6)
    assert cg.converged and dense.converged
    assert cg.evaluation.hessian is None  # the dense Hessian was never formed
    # Both are stationary to 1e-10 relative at a positive definite minimum: the points agree
    # to ~1e-10 times the Hessian's condition number (below 1e3 here).
    np.testing.assert_allclose(cg.theta, dense.theta, rtol=1e-6, atol=1e-8)
    assert cg.evaluation.J == pytest.approx(dense.evaluation.J, rel=1e-12)
