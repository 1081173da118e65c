"""Structured LQ NLPs: exact derivatives, agreement with the fixed points, certificates, safety."""
import casadi as ca
import numpy as np
import pytest

from mancal.nlp.certificate import grid_costs
from mancal.nlp.lambda_max import LambdaMaxCost
from mancal.nlp.lqcost import LQProblem, evaluate, scale_problem
from mancal.laws.lqr import lqr_gain
from mancal.laws.lqrd import lqrd
from mancal.nlp.full_space import solve_full_space
from mancal.nlp.reduced_space import newton
from mancal.nlp.stabilization import stabilize
from mancal.laws.pd2p import pd2p
from mancal.laws.structure import preset
from mancal.laws.structured import StructuredDesignError, design_structured
from mancal.model.systems import load_system

F_RANDOM_1 = np.array([[0.9501, 0.6068, 0.8913, 0.4565], [0.2311, 0.4860, 0.7621, 0.0185]])
F_RANDOM_2 = np.array([[0.8214, 0.6154, 0.9218, 0.1763], [0.4447, 0.7919, 0.7382, 0.4057]])


@pytest.fixture(scope="module")
def academic():
    return load_system("academic")


def stiff_system(p=2, seed=3):
    """A prototype-like second-order plant: stiffness ~1e5 1/s^2 (unstable), inputs ~20."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((p, p))
    A21 = 2e5 * (np.eye(p) + 0.3 * (G + G.T) / np.linalg.norm(G + G.T, 2))
    A22 = -0.5 * np.eye(p)
    B2 = 20.0 * (np.eye(p) + 0.2 * rng.standard_normal((p, p)))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, A22]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p)


def _problem(system, structure, W=None):
    A, B, Q, R = (system.A, system.B, system.Q, system.R) if hasattr(system, "A") else system
    n = A.shape[0]
    s = preset(structure, B.shape[1], n)
    return LQProblem(A, B, Q, R, np.eye(n) / n if W is None else W, s.basis, s.offset), s


# --- derivatives ---------------------------------------------------------------------------

@pytest.mark.parametrize("structure, W", [("pd2p", None), ("decentralized", None),
                                          ("decentralized", "x0"), ("full", None)])
def test_gradient_and_hessian_match_central_differences(academic, structure, W):
    x0 = np.array([1.0, 0.5, -0.2, 0.1])
    prob, s = _problem(academic, structure, np.outer(x0, x0) if W == "x0" else None)
    theta = s.project(np.hstack([-4.0 * np.eye(2), -4.5 * np.eye(2)]) + 0.3 * np.ones((2, 4))).theta
    e = evaluate(prob, theta, 2)
    assert e.stable
    h = 1e-5
    g_fd = np.empty(s.k)
    H_fd = np.empty((s.k, s.k))
    for i in range(s.k):
        d = h * np.eye(s.k)[i]
        g_fd[i] = (evaluate(prob, theta + d).J - evaluate(prob, theta - d).J) / (2 * h)
        H_fd[:, i] = (evaluate(prob, theta + d, 1).gradient - evaluate(prob, theta - d, 1).gradient) / (2 * h)
    # Central differences: truncation ~h^2 |J'''|, rounding ~eps J / h: about 1e-9 here.
    np.testing.assert_allclose(e.gradient, g_fd, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(e.hessian, H_fd, rtol=1e-6, atol=1e-7)


def _casadi_reduced(prob):
    """J(theta) through CasADi AD of the Lyapunov constraint solved symbolically (Kronecker form)."""
    n, k = prob.n, prob.k
    th = ca.SX.sym("th", k)
    F = ca.DM(prob.offset)
    for q in range(k):
        F = F + th[q] * ca.DM(prob.basis[q])
    AF = ca.DM(prob.A) + ca.mtimes(ca.DM(prob.B), F)
    K = ca.DM(prob.Q) + ca.mtimes([F.T, ca.DM(prob.R), F])
    I = ca.DM.eye(n)
    op = ca.kron(I, AF.T) + ca.kron(AF.T, I)  # vec(A'P + PA), column-major vec
    P = ca.reshape(ca.solve(op, -ca.vec(K)), n, n)
    J = ca.trace(ca.mtimes(P, ca.DM(prob.W)))
    H, g = ca.hessian(J, th)
    return ca.Function("J", [th], [J, g, H])


@pytest.mark.parametrize("which", ["academic", "stiff"])
def test_derivatives_match_casadi_ad_of_the_full_space_form(academic, which):
    if which == "academic":
        prob, s = _problem(academic, "decentralized")
        theta = np.array([-3.0, -4.0, -4.5, -4.0])
    else:
        A, B, Q, R = stiff_system()
        sp, sc = scale_problem(A, B, Q, R, np.eye(4) / 4, preset("decentralized", 2, 4).basis, np.zeros((2, 4)))
        prob = sp
        theta = stabilize(sp, np.zeros(4)).theta
    f = _casadi_reduced(prob)
    J, g, H = (np.asarray(v) for v in f(theta))
    e = evaluate(prob, theta, 2)
    assert e.J == pytest.approx(float(J.ravel()[0]), rel=1e-11)
    np.testing.assert_allclose(e.gradient, g.ravel(), rtol=1e-9, atol=1e-11 * np.abs(g).max())
    np.testing.assert_allclose(e.hessian, H, rtol=1e-8, atol=1e-10 * np.abs(H).max())


def test_lambda_max_derivatives_match_central_differences(academic):
    prob, s = _problem(academic, "decentralized")
    model = LambdaMaxCost(prob, np.ones(4))
    theta = np.array([-3.0, -4.0, -4.5, -4.0])
    e = model.evaluate(theta, 2)
    assert model.gap(e) > 1e-2  # simple top eigenvalue: smooth here
    h = 1e-5
    H_fd = np.column_stack([(model.evaluate(theta + h * u, 1).gradient
                             - model.evaluate(theta - h * u, 1).gradient) / (2 * h)
                            for u in np.eye(4)])
    g_fd = np.array([(model.evaluate(theta + h * u).J - model.evaluate(theta - h * u).J) / (2 * h) for u in np.eye(4)])
    np.testing.assert_allclose(e.gradient, g_fd, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(e.hessian, H_fd, rtol=1e-6, atol=1e-7)


def test_scaling_preserves_cost_gradient_and_hessian():
    A, B, Q, R = stiff_system()
    s = preset("pd2p", 2, 4)
    W = np.diag([1.0, 2.0, 3.0, 4.0])
    sp, sc = scale_problem(A, B, Q, R, W, s.basis, s.offset)
    assert sc.omega0 == pytest.approx(np.sqrt(np.linalg.norm(A[2:, :2], 2)))
    assert np.abs(sp.A).max() < 10 and np.linalg.norm(sp.B, 2) == pytest.approx(1.0)
    theta = sc.from_scaled(stabilize(sp, np.zeros(2)).theta)
    raw = LQProblem(A, B, Q, R, W, s.basis, s.offset)
    e_raw = evaluate(raw, theta, 2)
    e_s = evaluate(sp, sc.to_scaled(theta), 2)
    assert e_raw.stable and e_s.stable
    assert sc.cost_factor * e_s.J == pytest.approx(e_raw.J, rel=1e-10)
    np.testing.assert_allclose(sc.gradient(e_s.gradient), e_raw.gradient, rtol=1e-7)
    np.testing.assert_allclose(sc.hessian(e_s.hessian), e_raw.hessian, rtol=1e-6)
    np.testing.assert_allclose(sc.P(e_s.P()), e_raw.P(), rtol=1e-9, atol=1e-12 * np.abs(e_raw.P()).max())


# --- optima vs the classical fixed points and the thesis --------------------------------------

@pytest.mark.parametrize("method", ["nlp-reduced", "nlp"])
def test_pd2p_trace_matches_fixed_point_and_thesis(academic, method):
    d = design_structured(academic, "pd2p", "trace", method=method, global_check_grid=0)
    fp = pd2p(academic, tol=1e-24)
    assert fp.converged and fp.stabilizing
    np.testing.assert_allclose(d.theta, [fp.p, fp.d], rtol=1e-8)
    assert d.cost_trace == pytest.approx(fp.cost_trace, rel=1e-12)
    # SPEC 7.2, Ex. 6.3 (4 decimals).
    np.testing.assert_allclose(d.theta, [-3.6959, -4.3791], atol=5e-5)
    assert d.cost_trace == pytest.approx(3.8324, abs=5e-5)
    assert d.converged and d.stabilizing and d.second_order
    assert d.stationarity <= 1e-10


@pytest.mark.parametrize("method", ["nlp-reduced", "nlp"])
def test_lqrd_x0_matches_fixed_point(academic, method):
    x0 = 1e-4 * np.array([1.0, 1.0, 0.0, 0.0])  # SPEC 8.1 item 1
    d = design_structured(academic, "decentralized", "x0", method=method, x0=x0)
    fp = lqrd(academic, x0, tol=1e-13)
    assert fp.converged
    np.testing.assert_allclose(d.F, fp.F, rtol=1e-8, atol=1e-8 * np.abs(fp.F).max())
    F_D = [[-3.2271, 0, -4.4479, 0], [0, -4.7713, 0, -4.2231]]  # SPEC 7.2, Ex. 5.3
    np.testing.assert_allclose(d.F, F_D, atol=5e-5)
    assert d.cost_trace == pytest.approx(4.2071, abs=5e-5)
    assert d.second_order and d.stationarity <= 1e-10


@pytest.mark.parametrize("method", ["nlp-reduced", "nlp"])
def test_full_structure_recovers_lqr(academic, method):
    Fc, _ = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    d = design_structured(academic, "full", init=np.hstack([-4.0 * np.eye(2), -4.5 * np.eye(2)]), method=method)
    np.testing.assert_allclose(d.F, Fc, rtol=1e-8, atol=1e-9)
    assert d.cost_trace == pytest.approx(3.1307, abs=5e-5)


def test_first_random_start_reaches_the_stabilizing_optimum(academic):
    fp = pd2p(academic, init=F_RANDOM_1)
    # The thesis's fixed point converges to a NON-stabilizing point from here (SPEC 7.2).
    assert fp.converged and not fp.stabilizing
    assert (fp.p, fp.d) == pytest.approx((-3.8777, 2.3565), abs=5e-5)
    for method in ("nlp-reduced", "nlp"):
        d = design_structured(academic, "pd2p", init=F_RANDOM_1, method=method)
        assert d.stabilization["needed"] and d.stabilization["success"]
        projected = preset("pd2p", 2, 4).project(F_RANDOM_1).F
        assert d.projection_residual == pytest.approx(np.linalg.norm(F_RANDOM_1 - projected))
        np.testing.assert_allclose(d.theta, [-3.6959, -4.3791], atol=5e-5)
        assert d.stabilizing and np.all(d.eigenvalues.real < 0) and d.converged
        assert d.global_check.is_global and len(d.global_check.minima) == 1


def test_second_random_start(academic):
    d = design_structured(academic, "pd2p", init=F_RANDOM_2, global_check_grid=0)
    np.testing.assert_allclose(d.theta, [-3.6959, -4.3791], atol=5e-5)


# --- Case I and lambda_max --------------------------------------------------------------------

def test_case_I_is_certified_and_methods_agree(academic):
    x0 = [1e-4, 0, 0, 0]
    dr = design_structured(academic, "pd2p", "x0", x0=x0)
    dn = design_structured(academic, "pd2p", "x0", x0=x0, method="nlp", global_check_grid=0)
    for d in (dr, dn):
        assert d.converged and d.stationarity <= 1e-10
        assert d.second_order and np.all(d.hessian_eigenvalues > 0)
        assert d.cost == pytest.approx(d.cost_x0) and d.cost_x0 == pytest.approx(float(np.dot(x0, d.P @ x0)))
    np.testing.assert_allclose(dr.theta, dn.theta, rtol=1e-8)
    assert dr.global_check.is_global
    # No better Case I cost than the Case II optimum's would be a contradiction.
    d2 = design_structured(academic, "pd2p", "trace", x0=x0, global_check_grid=0)
    assert dr.cost_x0 < d2.cost_x0


def test_lambda_max_methods_agree_and_full_structure_gives_lqr(academic):
    dr = design_structured(academic, "pd2p", "lambda_max", global_check_grid=0)
    dn = design_structured(academic, "pd2p", "lambda_max", method="nlp", global_check_grid=0)
    np.testing.assert_allclose(dr.theta, dn.theta, rtol=1e-8)
    assert dr.cost_lambda_max == pytest.approx(np.linalg.eigvalsh(dr.P)[-1], rel=1e-12)
    dt = design_structured(academic, "pd2p", "trace", global_check_grid=0)
    assert dr.cost_lambda_max < np.linalg.eigvalsh(dt.P)[-1]
    # The LQR P is minimal in the Loewner order, so it also minimizes lambda_max.
    _, Pc = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    df = design_structured(academic, "full", "lambda_max", method="nlp",
                           init=np.hstack([-4.0 * np.eye(2), -4.5 * np.eye(2)]))
    assert df.cost_lambda_max == pytest.approx(np.linalg.eigvalsh(Pc)[-1], rel=1e-9)


# --- stiff, prototype-like plant ---------------------------------------------------------------

def test_stiff_plant_pd2p_both_methods_and_fixed_point():
    A, B, Q, R = stiff_system()
    dr = design_structured((A, B, Q, R), "pd2p", global_check_grid=0)
    dn = design_structured((A, B, Q, R), "pd2p", method="nlp", global_check_grid=0)
    # p ~ -3e4 here: an absolute tolerance of 1e-16 on the squared step is ~1e-13 relative.
    fp = pd2p((A, B, Q, R), tol=1e-16, max_iter=5000)
    assert dr.converged and dn.converged and dr.second_order
    assert dr.stationarity <= 1e-10
    np.testing.assert_allclose(dr.theta, dn.theta, rtol=1e-8)
    assert fp.converged and fp.stabilizing
    np.testing.assert_allclose(dr.theta, [fp.p, fp.d], rtol=1e-8)


def test_truncated_cg_path_reaches_the_same_optimum(academic):
    prob, s = _problem(academic, "decentralized")
    th0 = s.project(lqr_gain(academic.A, academic.B, academic.Q, academic.R)[0]).theta
    dense = newton(prob, th0)
    cg = newton(prob, th0, dense_limit=0, hessian_limit=0, max_iter=200)
    assert dense.converged and cg.converged
    np.testing.assert_allclose(cg.theta, dense.theta, rtol=1e-8)


# --- never unstable; errors --------------------------------------------------------------------

def test_unstabilizable_structure_is_reported():
    # Mode +1 is uncontrollable: no gain, structured or not, stabilizes.
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(StructuredDesignError, match="no stabilizing gain"):
        design_structured((A, B, np.eye(2), np.eye(1)), "full", init=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="not stabilizable"):  # the default LQR start says so first
        design_structured((A, B, np.eye(2), np.eye(1)), "full")


def test_structure_that_cannot_stabilize_is_reported(academic):
    # Only the (1,1) entry: the academic plant stays unstable for every value of it.
    mask = np.zeros((2, 4))
    mask[0, 0] = 1
    from mancal.laws.structure import from_mask
    with pytest.raises(StructuredDesignError, match="spectral abscissa"):
        design_structured(academic, from_mask(mask))


def test_full_space_rejects_nonstabilizing_start(academic):
    prob, s = _problem(academic, "pd2p")
    with pytest.raises(ValueError, match="stabilizing"):
        solve_full_space(prob, np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match="not stabilizing"):
        newton(prob, np.array([1.0, 1.0]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(criterion="h2"), "criterion must be one of"),
    (dict(method="bfgs"), "method must be one of"),
    (dict(criterion="x0"), "needs an initial state"),
    (dict(criterion="x0", x0=[1, 0, 0, 0], W=np.eye(4)), "not both"),
    (dict(criterion="lambda_max", W=np.eye(4)), "used only by criterion 'trace'"),
    (dict(W=-np.eye(4)), "positive semidefinite"),
    (dict(init=np.ones((3, 4))), "init must have shape 2x4"),
    (dict(init=[1.0, 2.0, 3.0]), "init must be"),
    (dict(x0=[1, 0]), "x0 must have 4 entries"),
    (dict(structure="decentralized:2"), "unknown structure"),
    (dict(tol=-1.0), "tol must be"),
])
def test_bad_arguments(academic, kwargs, match):
    structure = kwargs.pop("structure", "pd2p")
    with pytest.raises(ValueError, match=match):
        design_structured(academic, structure, **kwargs)


# --- certificate --------------------------------------------------------------------------------

def test_grid_costs_match_exact_evaluation(academic):
    prob, s = _problem(academic, "pd2p")
    rng = np.random.default_rng(0)
    pts = rng.uniform(-8, 2, size=(200, 2))
    Jg = grid_costs(prob, pts, None)
    for th, J in zip(pts, Jg):
        e = evaluate(prob, th)
        if e.stable:
            assert J == pytest.approx(e.J, rel=1e-8)
        else:
            assert J == np.inf


def test_global_check_reports_the_unique_minimum(academic):
    d = design_structured(academic, "pd2p", "trace")
    gc = d.global_check
    assert gc.is_global and not gc.edge_limited
    assert gc.minima[0].positive_definite
    np.testing.assert_allclose(gc.minima[0].theta, d.theta, rtol=1e-8)
    assert gc.minima[0].cost == pytest.approx(d.cost, rel=1e-10)
    as_dict = d.to_dict()
    assert as_dict["p"] == pytest.approx(-3.6959, abs=5e-5) and as_dict["global_check"]["is_global"]
    assert set(as_dict) >= {"criterion", "method", "gradient_norm", "hessian_eigenvalues", "time_s", "cost_x0"}


# --- the prototype (SPEC 7.1, derived model) --------------------------------------------------


def test_prototype_pd2p_trace_matches_fixed_point(prototype):
    d = design_structured(prototype, "pd2p", global_check_grid=0)
    fp = pd2p(prototype, tol=1e-14)  # |p| ~ 1e4: squared step 1e-14 is ~1e-11 relative
    assert fp.converged and fp.stabilizing
    np.testing.assert_allclose(d.theta, [fp.p, fp.d], rtol=1e-8)
    assert d.converged and d.second_order and d.stationarity <= 1e-10


def test_prototype_lqrd_x0_matches_fixed_point(prototype):
    x0 = 1e-4 * np.r_[np.ones(4), np.zeros(4)]  # SPEC 8.1 item 1
    fp = lqrd(prototype, x0, tol=1e-7)  # ||F|| ~ 1e4; the iteration's rounding floor is ~3e-8
    assert fp.converged
    for method in ("nlp-reduced", "nlp"):
        d = design_structured(prototype, "decentralized", "x0", x0=x0, method=method)
        np.testing.assert_allclose(d.F, fp.F, rtol=1e-8, atol=1e-8 * np.abs(fp.F).max())
        assert d.converged and d.second_order


@pytest.mark.parametrize("structure, criterion", [("pd2p", "x0"), ("decentralized", "trace"),
                                                  ("pd2p", "lambda_max"), ("decentralized", "lambda_max")])
def test_prototype_designs_are_certified(prototype, structure, criterion):
    x0 = 1e-4 * np.eye(8)[0] if criterion == "x0" else None
    d = design_structured(prototype, structure, criterion, x0=x0, global_check_grid=0)
    assert d.converged and d.stationarity <= 1e-10 and d.second_order
    assert np.all(d.eigenvalues.real < 0)
    dn = design_structured(prototype, structure, criterion, x0=x0, method="nlp", global_check_grid=0)
    assert dn.cost == pytest.approx(d.cost, rel=1e-9)
