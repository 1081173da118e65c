"""Checked Lyapunov/Riccati wrappers: conventions, residuals, and refusals."""
import numpy as np
import pytest
import scipy.integrate
from hypothesis import given, settings, strategies as st

from mancal.linalg.lyapunov import (LyapunovResidualError, UnstableError, controllability_lyapunov, default_rtol,
                                    is_hurwitz, lyapunov_condition, lyapunov_residual, observability_lyapunov,
                                    solve_lyapunov, spectral_abscissa)
from mancal.linalg.riccati import NotStabilizableError, care, care_residual
from mancal.model.systems import load_system

A_STABLE = np.array([[-1.0, 2.0, 0.0], [0.0, -3.0, 1.0], [0.5, 0.0, -2.0]])
Q3 = np.diag([1.0, 2.0, 0.5])


def test_gramian_convention_matches_integral():
    # X = int_0^inf e^{At} Q e^{A't} dt solves A X + X A' + Q = 0: an independent computation.
    X = controllability_lyapunov(A_STABLE, Q3)
    from scipy.linalg import expm

    f = lambda t: (expm(A_STABLE * t) @ Q3 @ expm(A_STABLE.T * t)).ravel()
    integral = scipy.integrate.quad_vec(f, 0, 40, epsabs=1e-12, epsrel=1e-12)[0].reshape(3, 3)
    np.testing.assert_allclose(X, integral, rtol=1e-8, atol=1e-10)
    assert np.allclose(A_STABLE @ X + X @ A_STABLE.T + Q3, 0, atol=1e-13)


def test_cost_convention_is_the_transpose():
    P = observability_lyapunov(A_STABLE, Q3)
    assert np.allclose(A_STABLE.T @ P + P @ A_STABLE + Q3, 0, atol=1e-13)
    np.testing.assert_allclose(P, solve_lyapunov(A_STABLE, Q3, transpose=True))
    np.testing.assert_allclose(P, controllability_lyapunov(A_STABLE.T, Q3))
    assert lyapunov_residual(A_STABLE, P, Q3, transpose=True) <= default_rtol(3)


def test_solution_is_exactly_symmetric_and_psd():
    X = solve_lyapunov(A_STABLE, Q3)
    assert np.array_equal(X, X.T)
    assert np.linalg.eigvalsh(X).min() > 0


def test_refuses_non_hurwitz_with_eigenvalues():
    acad = load_system("academic")
    with pytest.raises(UnstableError) as info:
        solve_lyapunov(acad.A, acad.Q, name="open loop A")
    err = info.value
    assert isinstance(err, ValueError)
    assert "open loop A is not Hurwitz" in str(err) and "2.24698" in str(err)
    np.testing.assert_allclose(err.abscissa, 2.2469796, atol=1e-6)
    assert err.eigenvalues.shape == (4,)


def test_marginal_zero_eigenvalue_is_not_hurwitz():
    # The academic open loop has an exact 0 eigenvalue computed as ~1e-17 either side.
    assert not is_hurwitz(np.array([[0.0, 0.0], [0.0, -1.0]]))
    assert not is_hurwitz(np.array([[1e-18, 0.0], [0.0, -1.0]]) - 2e-18 * np.eye(2))
    assert is_hurwitz(np.array([[-1e-6, 0.0], [0.0, -1.0]]))


def test_unchecked_solution_of_unstable_equation_has_small_residual():
    A = np.array([[1.0, 1.0], [0.0, -2.0]])
    X = solve_lyapunov(A, np.eye(2), require_hurwitz=False)
    assert lyapunov_residual(A, X, np.eye(2)) <= default_rtol(2)
    assert np.linalg.eigvalsh(X).min() < 0  # indefinite: the reason the checked call refuses


def test_singular_operator_fails_residual_or_raises():
    A = np.array([[1.0, 0.0], [0.0, -1.0]])  # lambda_1 + lambda_2 = 0: operator singular
    Q = np.array([[1.0, 1.0], [1.0, 1.0]])  # ... and the (1,2) equation 0 * X12 = -1 inconsistent
    with pytest.raises(LyapunovResidualError) as info:
        solve_lyapunov(A, Q, require_hurwitz=False)
    assert info.value.residual > info.value.rtol


def test_batched_hurwitz_and_abscissa():
    stack = np.stack([A_STABLE, -A_STABLE, A_STABLE - 0.1 * np.eye(3)])
    assert is_hurwitz(stack).tolist() == [True, False, True]
    alpha = spectral_abscissa(stack)
    assert alpha.shape == (3,)
    np.testing.assert_allclose(alpha[0], np.linalg.eigvals(A_STABLE).real.max())


def test_lyapunov_condition_matches_kronecker():
    K = np.kron(np.eye(3), A_STABLE) + np.kron(A_STABLE, np.eye(3))
    np.testing.assert_allclose(lyapunov_condition(A_STABLE), np.linalg.cond(K), rtol=1e-10)


@pytest.mark.parametrize("bad, match", [
    (np.ones((3, 2)), "A must be square"),
    (np.array([[np.nan, 0.0], [0.0, -1.0]]), "A has non-finite"),
    (np.ones(3), "A must be a 2-D array"),
    (np.array([["a", "b"], ["c", "d"]]), "A must be a 2-D numeric array"),
    (np.array([[1j, 0], [0, -1]]), "A must be real"),
])
def test_bad_A(bad, match):
    with pytest.raises(ValueError, match=match):
        solve_lyapunov(bad, np.eye(bad.shape[0] if bad.ndim else 1))


def test_bad_Q_shape_names_Q():
    with pytest.raises(ValueError, match="Q must have shape 3x3"):
        solve_lyapunov(A_STABLE, np.eye(2))


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=1, max_value=6), st.integers(min_value=0, max_value=2**31 - 1))
def test_random_stable_systems_residual_and_psd(n, seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    A = M - (np.abs(np.linalg.eigvals(M).real).max() + 0.5) * np.eye(n)
    C = rng.standard_normal((n, n))
    Q = C @ C.T
    X = solve_lyapunov(A, Q)
    assert lyapunov_residual(A, X, Q) <= default_rtol(n)
    assert np.linalg.eigvalsh(X).min() >= -1e-10 * np.abs(X).max()


# ----------------------------------------------------------------------------- CARE
def test_care_matches_python_control_and_residual():
    control = pytest.importorskip("control")
    acad = load_system("academic")
    P = care(acad.A, acad.B, acad.Q, acad.R)
    X, _, _ = control.care(acad.A, acad.B, acad.Q, acad.R)
    np.testing.assert_allclose(P, X, rtol=1e-10, atol=1e-12)
    assert care_residual(acad.A, acad.B, acad.Q, acad.R, P) <= default_rtol(4)


def test_care_not_stabilizable_names_eigenvalue():
    A = np.diag([2.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(NotStabilizableError, match="eigenvalue 2") as info:
        care(A, B, np.eye(2), np.eye(1))
    assert info.value.eigenvalue == pytest.approx(2.0)


def test_care_stable_uncontrollable_mode_is_fine():
    A = np.diag([-2.0, 1.0])
    B = np.array([[0.0], [1.0]])
    P = care(A, B, np.eye(2), np.eye(1))
    K = np.linalg.solve(np.eye(1), B.T @ P)
    assert is_hurwitz(A - B @ K)


def test_care_undetectable_imaginary_mode_raises():
    # Q does not see the integrator, so no stabilizing solution exists.
    A = np.array([[0.0, 0.0], [0.0, -1.0]])
    B = np.array([[1.0], [1.0]])
    with pytest.raises(ValueError):
        care(A, B, np.diag([0.0, 1.0]), np.eye(1))


@pytest.mark.parametrize("kw, match", [
    ({"R": -np.eye(2)}, "R must be positive definite"),
    ({"Q": -np.eye(4)}, "Q must be positive semidefinite"),
    ({"Q": np.triu(np.ones((4, 4)))}, "Q must be symmetric"),
    ({"B": np.ones((3, 2))}, "B must have shape 4x"),
    ({"R": np.eye(3)}, "R must have shape 2x2"),
])
def test_care_bad_weights(kw, match):
    acad = load_system("academic")
    args = {"A": acad.A, "B": acad.B, "Q": acad.Q, "R": acad.R} | kw
    with pytest.raises(ValueError, match=match):
        care(**args)
