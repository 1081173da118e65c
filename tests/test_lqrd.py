"""Decentralized LQRd fixed point (SPEC 5.2, Ex. 5.3, SPEC 8.1 item 1)."""
import numpy as np
import pytest

from mancal.laws.cost import evaluate_gain
from mancal.laws.lqr import lqr_gain
from mancal.laws.lqrd import check_mask, lqrd, masked_stationary_gain, pd_mask
from mancal.linalg.lyapunov import UnstableError, controllability_lyapunov, observability_lyapunov
from mancal.model.systems import load_system

TOL4 = 5e-5
X11 = 1e-4 * np.array([1.0, 1.0, 0.0, 0.0])
FD_PUB = np.array([[-3.2271, 0, -4.4479, 0], [0, -4.7713, 0, -4.2231]])


@pytest.fixture(scope="module")
def acad():
    return load_system("academic")


@pytest.fixture(scope="module")
def thesis_run(acad):
    return lqrd(acad, X11, tol=1.3457e-6)


def test_pd_mask():
    S = pd_mask(4, 2)
    assert S.tolist() == [[True, False, True, False], [False, True, False, True]]
    with pytest.raises(ValueError, match="even number of states"):
        pd_mask(5, 2)
    with pytest.raises(ValueError, match="one input per position"):
        pd_mask(4, 3)


def test_ex53_gain_cost_iterations(acad, thesis_run):
    d = thesis_run
    assert d.ok and d.law == "lqrd"
    np.testing.assert_allclose(d.F, FD_PUB, atol=TOL4)
    assert d.cost_trace == pytest.approx(4.2071, abs=TOL4)
    assert abs(d.iterations - 40) <= 3  # spectral-norm rule, from F_c
    assert d.history[-1].step < 1.3457e-6 <= d.history[-2].step


def test_ex53_eigenvalues(acad, thesis_run):
    # The printed eigenvalues are those of the printed (rounded) F_D, to their 4 digits ...
    pub = np.sort_complex([-0.7998, -1.9868 + 0.9633j, -1.9868 - 0.9633j, -1.8977])
    ev_printed = np.sort_complex(evaluate_gain(acad, FD_PUB).eigenvalues)
    np.testing.assert_allclose(ev_printed, pub, atol=TOL4 * np.sqrt(2))
    # ... ours, of the unrounded gain, differ by the effect of that rounding (~1e-4).
    np.testing.assert_allclose(np.sort_complex(thesis_run.eigenvalues), pub, atol=2e-4)


def test_x0_e1_loses_stability(acad):
    # SPEC 8.1 item 1: from x0 = 1e-4 e1 the iteration does not converge.
    d = lqrd(acad, [1e-4, 0, 0, 0])
    assert not d.converged and not d.stabilizing and not d.ok
    assert d.iterations == 1
    assert "lost stability" in d.message
    assert d.cost_trace == np.inf


def test_gain_depends_on_x0_direction_not_scale(acad):
    a = lqrd(acad, [1, 1, 0, 0])
    b = lqrd(acad, [7e-3, 7e-3, 0, 0])
    c = lqrd(acad, [1, 2, 0, 0])
    np.testing.assert_allclose(a.F, b.F, atol=1e-7)
    assert a.ok and c.ok
    assert np.abs(a.F - c.F).max() > 0.5
    # Each is optimal for its own x0 only.
    Ja = lambda F: evaluate_gain(acad, F, x0=[1, 1, 0, 0]).cost_x0
    Jc = lambda F: evaluate_gain(acad, F, x0=[1, 2, 0, 0]).cost_x0
    assert Ja(a.F) < Ja(c.F) and Jc(c.F) < Jc(a.F)


def test_oscillating_iteration_is_reported_not_converged(acad):
    # From x0 = [1, 1, 1, 0] the iteration neither converges nor loses stability: it cycles.
    d = lqrd(acad, [1, 1, 1, 0], max_iter=300)
    assert not d.converged and not d.ok
    assert "did not converge in 300" in d.message
    assert d.history[-1].step > 1e-2


def test_fixed_point_is_stationary_by_finite_differences(acad):
    d = lqrd(acad, X11, tol=1e-12)
    J = lambda F: evaluate_gain(acad, F, x0=X11).cost_x0
    h = 1e-6
    for i, j in zip(*np.nonzero(pd_mask(4, 2))):
        E = np.zeros((2, 4))
        E[i, j] = h
        g = (J(d.F + E) - J(d.F - E)) / (2 * h)
        assert abs(g) < 1e-6 * d.cost_x0  # relative gradient vs a cost of ~8.6e-8
    # A local minimum on the pattern: every small patterned perturbation costs more.
    rng = np.random.default_rng(0)
    for _ in range(10):
        assert J(d.F + 1e-3 * rng.standard_normal((2, 4)) * pd_mask(4, 2)) > d.cost_x0


def test_generic_update_equals_bleuler_block_formula(acad):
    F, _ = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    AF = acad.A + acad.B @ F
    X = controllability_lyapunov(AF, np.outer(X11, X11))
    P = observability_lyapunov(AF, acad.Q + F.T @ acad.R @ F)
    S = pd_mask(4, 2)
    G = masked_stationary_gain(acad.B, acad.R, P, X, S)
    for i in range(2):
        C = np.eye(4)[S[i]]
        Fi = -(1 / acad.R[i, i]) * acad.B[:, i] @ P @ X @ C.T @ np.linalg.inv(C @ X @ C.T)
        np.testing.assert_allclose(G[i, S[i]], Fi, rtol=1e-12, atol=1e-14)


def test_full_mask_recovers_lqr(acad):
    # The LQR gain minimizes x0'Px0 for every x0, so with no pattern the fixed point is F_c.
    F, _ = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    d = lqrd(acad, [1, 2, 3, 4], mask=np.ones((2, 4)), tol=1e-10)
    assert d.ok
    np.testing.assert_allclose(d.F, F, atol=1e-8)


def test_coupled_R_is_stationary(acad):
    R = np.array([[1.5, 0.1], [0.1, 1.0]])  # stronger coupling: the iteration cycles
    sys_R = (acad.A, acad.B, acad.Q, R)
    d = lqrd(sys_R, [1, 1, 0, 0], tol=1e-11, max_iter=5000)
    assert d.ok
    J = lambda F: evaluate_gain(sys_R, F, x0=[1, 1, 0, 0]).cost_x0
    h = 1e-6
    for i, j in zip(*np.nonzero(pd_mask(4, 2))):
        E = np.zeros((2, 4))
        E[i, j] = h
        assert abs((J(d.F + E) - J(d.F - E)) / (2 * h)) < 1e-5 * d.cost_x0


def test_non_stabilizing_init_raises(acad):
    with pytest.raises(UnstableError, match="init does not stabilize"):
        lqrd(acad, X11, init=np.zeros((2, 4)))


def test_max_iter_reports_non_convergence(acad):
    d = lqrd(acad, X11, max_iter=5)
    assert not d.converged and d.stabilizing and not d.ok
    assert d.iterations == 5 and "did not converge in 5" in d.message


@pytest.mark.parametrize("mask, match", [
    (np.ones((2, 3)), "mask must have shape 2x4"),
    (np.full((2, 4), 2.0), "only 0 and 1"),
    (np.zeros((2, 4)), "no free entry"),
])
def test_bad_mask(acad, mask, match):
    with pytest.raises(ValueError, match=match):
        lqrd(acad, X11, mask=mask)


def test_bad_arguments(acad):
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        lqrd(acad, [1, 1])
    with pytest.raises(ValueError, match="init must have shape 2x4"):
        lqrd(acad, X11, init=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="tol must be a positive"):
        lqrd(acad, X11, tol=-1.0)
    with pytest.raises(ValueError, match="max_iter must be a positive"):
        lqrd(acad, X11, max_iter=0)
    assert check_mask([[1, 0, 1, 0], [0, 1, 0, 1]], 2, 4).dtype == bool


def test_state_permutation_channel_swap(acad):
    # Swapping the two channels (positions and velocities alike, and the inputs) keeps the PD
    # pattern; the gain permutes and the costs are unchanged.
    Pi = np.eye(4)[[1, 0, 3, 2]]
    Sg = np.eye(2)[[1, 0]]
    sys2 = (Pi @ acad.A @ Pi.T, Pi @ acad.B @ Sg.T, Pi @ acad.Q @ Pi.T, Sg @ acad.R @ Sg.T)
    x0 = np.array([1.0, 2.0, 0.0, 0.0])
    d1 = lqrd(acad, x0, tol=1e-12)
    d2 = lqrd(sys2, Pi @ x0, tol=1e-12)
    np.testing.assert_allclose(d2.F, Sg @ d1.F @ Pi.T, atol=1e-9)
    assert d2.cost_trace == pytest.approx(d1.cost_trace, rel=1e-10)
    assert d2.cost_x0 == pytest.approx(d1.cost_x0, rel=1e-10)


def test_result_names_its_structure_and_channel_gains(acad):
    from mancal.laws.lqrd import mask_structure, pd_mask

    d = lqrd(acad, X11)
    assert d.structure == "decentralized" and d.criterion == "x0" and d.cost == d.cost_x0
    assert d.parameter_names == ("p1", "p2", "d1", "d2")
    np.testing.assert_array_equal(d.channel_gains, [[d.F[0, 0], d.F[0, 2]], [d.F[1, 1], d.F[1, 3]]])
    assert d.theta.tolist() == [d.F[0, 0], d.F[1, 1], d.F[0, 2], d.F[1, 3]]
    # Another mask is its own structure: one parameter per free entry, no channel pairs.
    mask = np.array([[1, 1, 1, 0], [0, 1, 0, 1]])
    dm = lqrd(acad, X11, mask=mask)
    assert dm.structure == "mask" and dm.channel_gains is None
    assert dm.parameter_names == ("F[0,0]", "F[0,1]", "F[0,2]", "F[1,1]", "F[1,3]")
    np.testing.assert_array_equal(dm.theta, dm.F[mask == 1])
    assert mask_structure(pd_mask(4, 2)).name == "decentralized"


def test_absurd_tol_refused(acad):
    for tol in (1.0, 1e9, 0.0, float("nan")):
        with pytest.raises(ValueError, match="tol must be a positive number below 1"):
            lqrd(acad, X11, tol=tol)
