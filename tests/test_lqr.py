"""Centralized LQR against SPEC 7.2 (Ex. 5.1) and python-control; cost invariants."""
import numpy as np
import pytest

from mancal.laws.cost import evaluate_gain
from mancal.laws.lqr import lqr, lqr_gain
from mancal.linalg.lyapunov import default_rtol
from mancal.linalg.riccati import NotStabilizableError, care_residual
from mancal.model.systems import load_system

control = pytest.importorskip("control")

# Printed to 4 decimals: agreement to half a unit of the last digit.
TOL4 = 5e-5


@pytest.fixture(scope="module")
def acad():
    return load_system("academic")


def test_open_loop_eigenvalues(acad):
    ev = np.sort(np.linalg.eigvals(acad.A).real)
    np.testing.assert_allclose(ev, [-0.8019, 0.0, 0.5550, 2.2470], atol=TOL4)


def test_ex51_values(acad):
    d = lqr(acad, x0=[1e-4, 0, 0, 0])
    P_pub = np.array([[3.1015, 1.4050, 2.3362, 2.1021], [1.4050, 2.7183, 1.0694, 2.7307],
                      [2.3362, 1.0694, 2.9891, 1.3099], [2.1021, 2.7307, 1.3099, 3.7139]])
    F_pub = np.array([[-2.3362, -1.0694, -2.9891, -1.3099], [-2.1021, -2.7307, -1.3099, -3.7139]])
    np.testing.assert_allclose(d.P, P_pub, atol=TOL4)
    np.testing.assert_allclose(d.F, F_pub, atol=TOL4)
    assert d.cost_x0 == pytest.approx(3.1015e-8, abs=5e-13)
    assert d.cost_trace == pytest.approx(3.1307, abs=TOL4)
    ev = np.sort_complex(d.eigenvalues)
    np.testing.assert_allclose(ev, np.sort_complex([-2.2031, -0.7852 + 0.6895j, -0.7852 - 0.6895j, -0.9296]),
                               atol=TOL4 * np.sqrt(2))
    assert d.ok and d.iterations == 0 and d.law == "lqr"


def test_matches_python_control(acad):
    F, P = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    K, S, E = control.lqr(acad.A, acad.B, acad.Q, acad.R)
    np.testing.assert_allclose(F, -K, rtol=1e-10, atol=1e-12)  # control uses u = -K x
    np.testing.assert_allclose(P, S, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(acad.A + acad.B @ F)), np.sort_complex(E),
                               atol=1e-10)


@pytest.mark.parametrize("seed", range(5))
def test_random_systems_with_general_R_match_python_control(seed):
    # SPEC 8.1 item 5: the gain is -R^-1 B'P; the printed -B'R^-1 P only conforms for R = I
    # (then both are -B'P), so a non-identity R tells the right formula from -B'P.
    rng = np.random.default_rng(seed)
    n, m = 5, 2
    A = rng.standard_normal((n, n)) + 0.5 * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((n, n))
    Q = C @ C.T
    L = rng.standard_normal((m, m))
    R = L @ L.T + 0.5 * np.eye(m)
    F, P = lqr_gain(A, B, Q, R)
    K, S, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(F, -K, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(P, S, rtol=1e-8, atol=1e-10)
    assert not np.allclose(F, -B.T @ P)
    assert care_residual(A, B, Q, R, P) <= default_rtol(n)


def test_lyapunov_cost_of_lqr_gain_equals_riccati_P(acad):
    F, P = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    ev = evaluate_gain(acad, F)
    np.testing.assert_allclose(ev.P, P, rtol=1e-12, atol=1e-12)
    assert ev.residual <= default_rtol(4)


def test_lqr_is_optimal_against_perturbed_gains(acad):
    # tr(P)/n is minimized over all stabilizing full gains by F_c: an independent check.
    F, _ = lqr_gain(acad.A, acad.B, acad.Q, acad.R)
    base = evaluate_gain(acad, F).cost_trace
    rng = np.random.default_rng(3)
    for _ in range(20):
        ev = evaluate_gain(acad, F + 1e-2 * rng.standard_normal(F.shape))
        assert ev.cost_trace > base


def test_trace_cost_invariant_under_state_permutation(acad):
    rng = np.random.default_rng(7)
    perm = rng.permutation(acad.n)
    Pi = np.eye(acad.n)[perm]  # x_new = Pi x
    A2, B2, Q2 = Pi @ acad.A @ Pi.T, Pi @ acad.B, Pi @ acad.Q @ Pi.T
    d1 = lqr(acad)
    d2 = lqr((A2, B2, Q2, acad.R))
    assert d2.cost_trace == pytest.approx(d1.cost_trace, rel=1e-12)
    np.testing.assert_allclose(d2.F, d1.F @ Pi.T, atol=1e-12)
    # And the cost of any gain: F_new = F Pi'.
    F = np.array([[-4.0, 0.3, -4.5, 0.1], [0.2, -4.0, 0.0, -4.5]])
    e1 = evaluate_gain(acad, F, x0=[1, 2, 3, 4])
    e2 = evaluate_gain((A2, B2, Q2, acad.R), F @ Pi.T, x0=Pi @ np.array([1.0, 2, 3, 4]))
    assert e2.cost_trace == pytest.approx(e1.cost_trace, rel=1e-12)
    assert e2.cost_x0 == pytest.approx(e1.cost_x0, rel=1e-12)


def test_unstabilizable_system_raises():
    A = np.array([[1.0, 0.0], [0.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(NotStabilizableError, match="not stabilizable: eigenvalue 1"):
        lqr((A, B, np.eye(2), np.eye(1)))


def test_non_stabilizing_gain_has_infinite_cost(acad):
    ev = evaluate_gain(acad, np.zeros((2, 4)), x0=[1, 0, 0, 0])
    assert not ev.stabilizing and ev.P is None
    assert ev.cost_trace == np.inf and ev.cost_x0 == np.inf


@pytest.mark.parametrize("F, match", [
    (np.zeros((4, 2)), "F must have shape 2x4"),
    (np.full((2, 4), np.inf), "F has non-finite"),
])
def test_evaluate_gain_bad_F(acad, F, match):
    with pytest.raises(ValueError, match=match):
        evaluate_gain(acad, F)


def test_bad_x0(acad):
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        lqr(acad, x0=[1, 2])
    with pytest.raises(ValueError, match="x0 must not be the zero vector"):
        lqr(acad, x0=[0, 0, 0, 0])
    with pytest.raises(ValueError, match="x0 has non-finite"):
        lqr(acad, x0=[np.nan, 0, 0, 0])
