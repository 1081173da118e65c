"""PD2p Case II fixed point [6.70-6.71] (SPEC 5.3, Ex. 6.1, 6.3, SPEC 8.1 item 7)."""
import numpy as np
import pytest

from mancal.laws.cost import evaluate_gain
from mancal.laws.lqr import lqr_gain
from mancal.linalg.lyapunov import controllability_lyapunov, observability_lyapunov
from mancal.laws.pd2p import pd2p, pd2p_gain, pd2p_update
from mancal.report.thesis import MATLAB_RAND_STATE0
from mancal.model.systems import load_system

TOL4 = 5e-5
F1 = np.array([[0.9501, 0.6068, 0.8913, 0.4565], [0.2311, 0.4860, 0.7621, 0.0185]])
F2 = np.array([[0.8214, 0.6154, 0.9218, 0.1763], [0.4447, 0.7919, 0.7382, 0.4057]])
FD_PUB = np.array([[-3.2271, 0, -4.4479, 0], [0, -4.7713, 0, -4.2231]])
OPT_EIGS = np.sort_complex([-2.4212 + 0.8475j, -2.4212 - 0.8475j, -0.9579 + 0.1867j, -0.9579 - 0.1867j])


@pytest.fixture(scope="module")
def acad():
    return load_system("academic")


def test_ex61_eigenvalues(acad):
    ev = np.sort_complex(evaluate_gain(acad, pd2p_gain(-4.0, -4.5, 4)).eigenvalues)
    pub = np.sort_complex([-2.4571 + 0.88941j, -2.4571 - 0.88941j, -1.0429 + 0.28974j, -1.0429 - 0.28974j])
    np.testing.assert_allclose(ev.real, pub.real, atol=TOL4)
    np.testing.assert_allclose(ev.imag, pub.imag, atol=5e-6)


def test_ex63_from_lqr(acad):
    d = pd2p(acad, tol=1e-11)
    assert d.ok and d.law == "pd2p"
    assert d.p == pytest.approx(-3.6959, abs=TOL4)
    assert d.d == pytest.approx(-4.3791, abs=TOL4)
    assert d.cost_trace == pytest.approx(3.8324, abs=TOL4)
    np.testing.assert_allclose(np.sort_complex(d.eigenvalues), OPT_EIGS, atol=TOL4 * np.sqrt(2))
    assert abs(d.iterations - 37) <= 3
    np.testing.assert_allclose(d.F, pd2p_gain(d.p, d.d, 4))


@pytest.mark.parametrize("start", [FD_PUB, pd2p_gain(-4.0, -4.5, 4)], ids=["F_D", "[-4I,-4.5I]"])
def test_ex63_other_stabilizing_starts(acad, start):
    d = pd2p(acad, init=start, tol=1e-11)
    assert d.ok
    assert (d.p, d.d) == (pytest.approx(-3.6959, abs=TOL4), pytest.approx(-4.3791, abs=TOL4))
    assert abs(d.iterations - 10) <= 3


def test_first_random_start_gives_non_stabilizing_fixed_point(acad):
    d = pd2p(acad, init=F1, tol=1e-11)
    assert d.converged and not d.stabilizing and not d.ok
    assert d.p == pytest.approx(-3.8777, abs=TOL4) and d.d == pytest.approx(2.3565, abs=TOL4)
    pub = np.sort_complex([0.5840, 1.5257 + 1.3128j, 1.5257 - 1.3128j, 3.0776])
    np.testing.assert_allclose(np.sort_complex(d.eigenvalues), pub, atol=TOL4 * np.sqrt(2))
    assert abs(d.iterations - 22) <= 3
    assert d.cost_trace == np.inf  # never the (negative) value of the indefinite Lyapunov solution
    assert "NON-stabilizing" in d.message and "not an optimum" in d.message
    # It is a genuine fixed point of [6.70-6.71]: one more update does not move it.
    p, dd = pd2p_update(acad.A, acad.B, acad.Q, acad.R, d.F)
    assert (p, dd) == (pytest.approx(d.p, abs=1e-5), pytest.approx(d.d, abs=1e-5))


def test_second_random_start_what_really_happens(acad):
    # SPEC 8.1 item 7. As printed (4 digits), the second start does NOT reach the optimum: it
    # converges to the same non-stabilizing fixed point as the first.
    d = pd2p(acad, init=F2, tol=1e-11)
    assert d.converged and not d.stabilizing
    assert d.p == pytest.approx(-3.8777, abs=TOL4)
    # The printed starts are MATLAB's legacy rand stream (state 0) rounded; at full precision
    # the second start reaches the optimum, within a few iterations of the thesis's 21.
    r = np.array(MATLAB_RAND_STATE0)
    np.testing.assert_allclose(np.round(r[:8].reshape(4, 2).T, 4), F1)
    np.testing.assert_allclose(np.round(r[8:].reshape(4, 2).T, 4), F2)
    full = pd2p(acad, init=r[8:].reshape(4, 2).T, tol=1e-11)
    assert full.ok and full.p == pytest.approx(-3.6959, abs=TOL4)
    assert abs(full.iterations - 21) <= 3


def test_trace_form_equals_thesis_block_form(acad):
    # [6.70-6.71] in blocks, computed independently of pd2p_update's trace form.
    F, _ = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    AF = acad.A + acad.B @ F
    M = controllability_lyapunov(AF, np.eye(4))
    P = observability_lyapunov(AF, acad.Q + F.T @ acad.R @ F)
    M1, M2, M3 = M[:2, :2], M[:2, 2:], M[2:, 2:]
    P2, P3 = P[:2, 2:], P[2:, 2:]
    B2, R = acad.B[2:], acad.R
    G = np.array([[np.trace(R @ M1), np.trace(R @ M2.T)], [np.trace(R @ M2), np.trace(R @ M3)]])
    h = -np.array([np.trace(B2.T @ P2.T @ M1) + np.trace(B2.T @ P3 @ M2.T),
                   np.trace(B2.T @ P2.T @ M2) + np.trace(B2.T @ P3 @ M3)])
    np.testing.assert_allclose(pd2p_update(acad.A, acad.B, acad.Q, acad.R, F), np.linalg.solve(G, h), rtol=1e-12)


def test_optimum_is_a_local_minimum_by_finite_differences(acad):
    d = pd2p(acad, tol=1e-20, max_iter=400)
    J = lambda p, q: evaluate_gain(acad, pd2p_gain(p, q, 4)).cost_trace
    h = 1e-5
    gp = (J(d.p + h, d.d) - J(d.p - h, d.d)) / (2 * h)
    gd = (J(d.p, d.d + h) - J(d.p, d.d - h)) / (2 * h)
    assert abs(gp) < 1e-7 and abs(gd) < 1e-7
    k = 1e-3
    H = np.array([[J(d.p + k, d.d) - 2 * J(d.p, d.d) + J(d.p - k, d.d),
                   (J(d.p + k, d.d + k) - J(d.p + k, d.d - k) - J(d.p - k, d.d + k) + J(d.p - k, d.d - k)) / 4],
                  [0.0, J(d.p, d.d + k) - 2 * J(d.p, d.d) + J(d.p, d.d - k)]]) / k**2
    H[1, 0] = H[0, 1]
    assert np.linalg.eigvalsh(H).min() > 0


def test_trace_cost_invariant_under_channel_swap(acad):
    Pi = np.eye(4)[[1, 0, 3, 2]]
    Sg = np.eye(2)[[1, 0]]
    sys2 = (Pi @ acad.A @ Pi.T, Pi @ acad.B @ Sg.T, Pi @ acad.Q @ Pi.T, Sg @ acad.R @ Sg.T)
    d1, d2 = pd2p(acad, tol=1e-14), pd2p(sys2, tol=1e-14)
    assert d2.cost_trace == pytest.approx(d1.cost_trace, rel=1e-10)
    assert (d2.p, d2.d) == (pytest.approx(d1.p, rel=1e-7), pytest.approx(d1.d, rel=1e-7))


def test_max_iter_and_errors(acad):
    d = pd2p(acad, max_iter=3)
    assert not d.converged and not d.ok and "did not converge in 3" in d.message
    with pytest.raises(ValueError, match="init must have shape 2x4"):
        pd2p(acad, init=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="one input per position"):
        pd2p((np.eye(4) * -1, np.ones((4, 1)), np.eye(4), np.eye(1)))
    with pytest.raises(ValueError, match="even number of states"):
        pd2p((-np.eye(3), np.ones((3, 1)), np.eye(3), np.eye(1)))
    with pytest.raises(ValueError, match="tol must be a positive"):
        pd2p(acad, tol=0.0)


def test_to_dict_has_cli_keys(acad):
    out = pd2p(acad).to_dict()
    for key in ("law", "F", "cost_trace", "cost_x0", "eigenvalues", "iterations", "converged", "stabilizing",
                "p", "d"):
        assert key in out
    bad = pd2p(acad, init=F1, tol=1e-11).to_dict()
    assert bad["stabilizing"] is False and bad["cost_trace"] is None


def test_prototype_optimum_is_stationary():
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            proto = load_system("prototype")
    except Exception as exc:
        pytest.skip(f"prototype model unavailable: {exc}")
    d = pd2p(proto)
    assert d.ok, d.message
    J = lambda p, q: evaluate_gain(proto, pd2p_gain(p, q, 8)).cost_trace
    # Relative central differences at 1e-4 of each gain: the gradient is ~0 against the curvature.
    hp, hd = 1e-4 * abs(d.p), 1e-4 * abs(d.d)
    gp = (J(d.p + hp, d.d) - J(d.p - hp, d.d)) / 2
    gd = (J(d.p, d.d + hd) - J(d.p, d.d - hd)) / 2
    cp = J(d.p + hp, d.d) - 2 * J(d.p, d.d) + J(d.p - hp, d.d)
    cd = J(d.p, d.d + hd) - 2 * J(d.p, d.d) + J(d.p, d.d - hd)
    assert cp > 0 and cd > 0
    assert abs(gp) < 1e-2 * cp and abs(gd) < 1e-2 * cd


def test_result_names_its_structure_and_criterion(acad):
    d = pd2p(acad)
    assert d.structure == "pd2p" and d.parameter_names == ("p", "d") and d.criterion == "trace"
    assert d.theta.tolist() == [d.p, d.d] and d.cost == d.cost_trace
    np.testing.assert_array_equal(d.channel_gains, [[d.p, d.d], [d.p, d.d]])
    assert d.history[-1].cost == pytest.approx(d.cost_trace, rel=1e-6)
    assert d.certificate is None and d.optimal is None  # certified by mancal.design, not here


def test_absurd_tol_refused(acad):
    for tol in (1.0, 1e9, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="tol must be a positive number below 1"):
            pd2p(acad, tol=tol)


def _pd2p_grid(system, half_width_factor=4.0, grid=61):
    """The scaled PD2p problem of ``system`` and a grid over the global check's first box."""
    from mancal.laws.structure import resolve_structure
    from mancal.nlp.lqcost import scale_problem
    from mancal.laws.cost import system_matrices
    from mancal.laws.structured import criterion_weight
    import mancal

    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    st = resolve_structure("pd2p", m, n)
    problem, scaling = scale_problem(A, B, Q, R, criterion_weight("trace", n, None, None), st.basis, st.offset)
    theta = scaling.to_scaled(mancal.design(system, "pd2p", global_check_grid=0).theta)
    rho = half_width_factor * max(float(np.max(np.abs(theta))), 1.0)
    axis = np.linspace(-rho, rho, grid)
    T1, T2 = np.meshgrid(axis, axis, indexing="ij")
    return problem, np.column_stack([T1.ravel(), T2.ravel()])


def _random_second_order(seed: int):
    """A random unstable second-order plant q'' = K q + C q' + B2 u with m = n/2 inputs, (A, B, Q, R)."""
    rng = np.random.default_rng(seed)
    p = int(rng.integers(1, 4))
    K = rng.standard_normal((p, p)) + 2.0 * np.eye(p)   # open-loop unstable (positive stiffness)
    C = 0.1 * rng.standard_normal((p, p))
    B2 = np.eye(p) + 0.3 * rng.standard_normal((p, p))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [K, C]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.eye(2 * p), np.eye(p)


@pytest.mark.parametrize("name", ["academic", "prototype", 1, 2, 3, 4])
def test_global_check_screen_keeps_every_stabilizing_point(name):
    # The Routh-Hurwitz screen may only skip points the exact test refuses: the screened grid
    # must be the unscreened one, point for point (the same eigendecompositions give the same
    # values, to rounding of the batch: 1e-12 relative).
    from mancal.nlp.certificate import grid_costs

    system = load_system(name) if isinstance(name, str) else _random_second_order(name)
    for factor in (4.0, 16.0):
        problem, pts = _pd2p_grid(system, factor)
        full = grid_costs(problem, pts, screen=False)
        fast = grid_costs(problem, pts)
        assert np.array_equal(np.isfinite(full), np.isfinite(fast))
        fin = np.isfinite(full)
        assert fin.any() and not fin.all()
        np.testing.assert_allclose(fast[fin], full[fin], rtol=1e-12)
