"""Property-based checks of structured designs on random second-order plants.

Plants ``q'' = A21 q + A22 q' + B2 u`` with random (nonsymmetric, often unstable) stiffness of
scale 1..100. Random stiffnesses of scale 1e4 (unlike the prototype's symmetric ones) give
LQR loops with damping ratios ~1e-3, where the rounding floor of the gradient is ~1e-6
relative; the stiff, prototype-like case is tested in test_nlp.py.
"""
import numpy as np
from hypothesis import given, settings, strategies as st

from mancal.laws.cost import evaluate_gain
from mancal.laws.structure import preset
from mancal.laws.structured import StructuredDesignError, design_structured


def random_plant(seed: int, p: int):
    rng = np.random.default_rng(seed)
    A21 = rng.standard_normal((p, p)) * rng.choice([1.0, 10.0, 100.0])
    A22 = 0.5 * rng.standard_normal((p, p))
    B2 = np.eye(p) + 0.3 * rng.standard_normal((p, p))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, A22]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p), rng


def random_stabilizing_costs(system, structure, rng, W, count=3, tries=400):
    """Costs tr(P W) of a few random stabilizing gains of the structure."""
    A, B, Q, R = system
    p = B.shape[1]
    s = preset(structure, p, 2 * p)
    scale = 3.0 * max(1.0, np.sqrt(np.abs(A[p:, :p]).max()))
    costs = []
    for _ in range(tries):
        ev = evaluate_gain(system, s.gain(rng.uniform(-scale**2, scale, size=s.k)))
        if ev.stabilizing:
            costs.append(float(np.sum(ev.P * W)))
            if len(costs) == count:
                break
    return costs


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), p=st.integers(1, 3),
       structure=st.sampled_from(["pd2p", "decentralized", "full"]),
       full_rank_W=st.booleans())
def test_trace_design_is_stabilizing_stationary_and_beats_random_starts(seed, p, structure, full_rank_W):
    A, B, Q, R, rng = random_plant(seed, p)
    n = 2 * p
    if full_rank_W:
        G = rng.standard_normal((n, n))
        W = G @ G.T + 0.1 * np.eye(n)
    else:
        W = np.eye(n) / n
    starts = random_stabilizing_costs((A, B, Q, R), structure, rng, W)
    try:
        d = design_structured((A, B, Q, R), structure, "trace", W=W, global_check_grid=0)
    except StructuredDesignError:
        assert not starts, "the structure has stabilizing gains, but none was found"
        return
    assert d.stabilizing and np.all(np.linalg.eigvals(A + B @ d.F).real < 0)
    assert d.converged and d.stationarity <= 1e-10
    assert d.cost == np.sum(d.P * W) or abs(d.cost - np.sum(d.P * W)) <= 1e-12 * abs(d.cost)
    if starts:
        assert d.cost <= min(starts) * (1 + 1e-10)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), p=st.integers(1, 3),
       structure=st.sampled_from(["pd2p", "decentralized"]))
def test_x0_design_never_returns_an_unstable_or_unflagged_gain(seed, p, structure):
    # With W = x0 x0' the infimum may lie on the stability boundary or at infinite gain (no
    # minimizer); the design must then raise or flag non-convergence -- never claim an optimum.
    A, B, Q, R, rng = random_plant(seed, p)
    x0 = rng.standard_normal(2 * p)
    try:
        d = design_structured((A, B, Q, R), structure, "x0", x0=x0, global_check_grid=0)
    except StructuredDesignError as exc:
        assert "not stabilizing" in str(exc) or "no stabilizing gain" in str(exc)
        return
    assert np.all(np.linalg.eigvals(A + B @ d.F).real < 0)
    if d.converged:
        assert d.stationarity <= 1e-10
    else:
        assert "no minimizer" in d.message
