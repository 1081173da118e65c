"""Numerics on random systems (issue 8, section 3): good answers are not refused, bad ones are.

Fixed seeds throughout (a failure is a regression, not a new draw). Four parts:

* Riccati: on random stabilizable systems (n = 2..12, m = 1..n, seven structures) no good
  solution is refused, the refined solution is at least as accurate as SciPy's and
  python-control's, a benign n = 3, m = 1 system that the old residual test refused is
  accepted, and a wrong ``P`` is still refused.
* Accuracy on ill-conditioned loops (n = 10, m = 1, costs ~1e9..1e10): reported costs agree
  with 40-digit mpmath solves, and the full-structure design never reports a cost below
  the Riccati optimum beyond the stated accuracy.
* Stabilization: systems where the former single-homotopy stabilization said "no
  stabilizing gain found" although one exists now succeed, and never with an unstable gain.
* Optimization: where the former line-search Newton stopped "not converged" well above the
  cost that BFGS reaches from the same gain, the optimizer now reaches BFGS's cost.
"""
import warnings

import mpmath
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from mancal.laws.lqr import lqr, lqr_gain
from mancal.laws.structure import from_mask, preset
from mancal.linalg.lyapunov import LyapunovResidualError, UnstableError, default_rtol, gain_cost, lyapunov_cost
from mancal.linalg.riccati import RiccatiResidualError, care, care_check, care_cost, care_residual
from mancal.linalg.stability import is_hurwitz
from mancal.nlp.certificate import relative_stationarity
from mancal.nlp.lqcost import evaluate, scale_problem
from mancal.nlp.reduced_space import newton
from mancal.nlp.stabilization import DESCENT_STARTS, shifted_barrier, stabilize
from mancal.laws.structured import design_structured

control = pytest.importorskip("control")
EPS = np.finfo(float).eps
KINDS = ("gauss", "scaled", "second", "stiff", "lowrankQ", "smallR", "graded")


def random_system(seed, n=None, m=None, kind=None):
    """A random stabilizable-looking LQ problem of one of seven structures (fixed by seed)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 13)) if n is None else n
    m = int(rng.integers(1, n + 1)) if m is None else m
    kind = KINDS[seed % len(KINDS)] if kind is None else kind
    if kind in ("second", "stiff"):
        p = max(1, n // 2)
        n = 2 * p
        m = min(m, n)
        s = 1.0 if kind == "second" else 10.0 ** rng.uniform(2, 5)
        A21 = s * rng.standard_normal((p, p))
        A22 = 0.3 * np.sqrt(s) * rng.standard_normal((p, p))
        A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, A22]])
        B = np.vstack([np.zeros((p, m)), rng.standard_normal((p, m)) * 10 ** rng.uniform(-1, 2)])
        Q = np.diag(np.r_[np.ones(p), np.zeros(p)] + 1e-3)
        R = np.eye(m) * 10 ** rng.uniform(-3, 1)
        return A, B, Q, R
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    if kind == "scaled":
        A = A * 10 ** rng.uniform(-3, 4)
        B = B * 10 ** rng.uniform(-3, 3)
    if kind == "graded":
        d = 10 ** rng.uniform(-3, 3, n)
        A = (A * d[None, :]) / d[:, None]
        B = B / d[:, None]
    C = rng.standard_normal((n, n))
    Q = C @ C.T
    if kind == "lowrankQ":
        c = rng.standard_normal((n, 1))
        Q = c @ c.T
    R = np.eye(m)
    if kind == "smallR":
        L = rng.standard_normal((m, m))
        R = (L @ L.T + 0.1 * np.eye(m)) * 10 ** rng.uniform(-6, 0)
    return A, B, Q, R


def old_care_residual(A, B, Q, R, P):
    """The residual test this package used before issue 8 (P (B R^-1 B') P formed as is)."""
    quad = P @ (B @ np.linalg.solve(R, B.T)) @ P
    res = A.T @ P + P @ A - quad + Q
    return np.linalg.norm(res) / (2 * np.linalg.norm(A) * np.linalg.norm(P) + np.linalg.norm(quad) + np.linalg.norm(Q))


def mp_care(A, B, Q, R, P0, dps=40, steps=3):
    """Stabilizing CARE solution by Newton-Kleinman in mpmath (Kronecker Lyapunov solves)."""
    with mpmath.workdps(dps):
        n = A.shape[0]
        Am, Bm, Qm, Rm = (mpmath.matrix(X.tolist()) for X in (A, B, Q, R))
        G = Bm * mpmath.inverse(Rm) * Bm.T
        P = mpmath.matrix(P0.tolist())
        for _ in range(steps):
            Acl = Am - G * P
            Res = Acl.T * P + P * Acl + P * G * P + Qm
            P = P + _mp_lyap(Acl, Res, n)
            P = (P + P.T) / 2
        return np.array(P.tolist(), dtype=float)


def _mp_lyap(Acl, Res, n):
    """X with Acl' X + X Acl = -Res (mpmath, Kronecker form)."""
    K = mpmath.matrix(n * n, n * n)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                K[k * n + j, i * n + j] += Acl[i, k]
                K[i * n + k, i * n + j] += Acl[j, k]
    x = mpmath.lu_solve(K, mpmath.matrix([-Res[i, j] for i in range(n) for j in range(n)]))
    return mpmath.matrix([[x[i * n + j] for j in range(n)] for i in range(n)])


def mp_cost(AF, K, W, dps=40):
    """tr(P W) with AF' P + P AF + K = 0, in mpmath."""
    with mpmath.workdps(dps):
        n = AF.shape[0]
        X = _mp_lyap(mpmath.matrix(AF.tolist()), mpmath.matrix(K.tolist()), n)
        return float(sum(X[i, j] * W[j, i] for i in range(n) for j in range(n)))


def mp_gain_cost(A, B, Q, R, F, W, dps=40):
    """tr(P W) of the gain F, with A + B F and Q + F'RF formed exactly (mpmath)."""
    with mpmath.workdps(dps):
        n = A.shape[0]
        Am, Bm, Qm, Rm, Fm = (mpmath.matrix(X.tolist()) for X in (A, B, Q, R, F))
        X = _mp_lyap(Am + Bm * Fm, Qm + Fm.T * Rm * Fm, n)
        return float(sum(X[i, j] * W[j, i] for i in range(n) for j in range(n)))


# ------------------------------------------------------------------------------ Riccati
RICCATI_SEEDS = range(420)


@pytest.fixture(scope="module")
def riccati_results():
    """For each seed: the system, our P, SciPy's, python-control's, and python-control's lqr gain."""
    out = []
    for seed in RICCATI_SEEDS:
        A, B, Q, R = random_system(seed)
        P = care(A, B, Q, R)  # must not raise: every system here has a stabilizing solution
        Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
        Pc, _, _ = control.care(A, B, Q, R)
        K, _, _ = control.lqr(A, B, Q, R)
        out.append((seed, (A, B, Q, R), P, Ps, np.asarray(Pc), np.asarray(K)))
    return out


def test_no_good_riccati_answer_is_refused(riccati_results):
    # Before issue 8, 33 of these 420 systems were refused by the residual test (137 of the
    # first 1400); now none is, and every residual is at the rounding level.
    worst = 0.0
    for seed, (A, B, Q, R), P, Ps, Pc, K in riccati_results:
        n = A.shape[0]
        chk = care_check(A, B, Q, R, P)
        assert chk.ok, seed
        ratio = chk.residual / (n * EPS * max(1.0, chk.kappa))
        worst = max(worst, ratio)
        assert ratio <= 10.0, seed  # 100 times below the tolerance (1e3 n eps kappa)
        assert is_hurwitz(A - B @ np.linalg.solve(R, B.T @ P)), seed
    assert worst > 0.0


def test_refined_riccati_solution_agrees_with_and_is_no_worse_than_scipy_and_control(riccati_results):
    for seed, (A, B, Q, R), P, Ps, Pc, K in riccati_results:
        nP = np.linalg.norm(P)
        ours = care_residual(A, B, Q, R, P)
        n = A.shape[0]
        floor = 10 * n * EPS * max(1.0, care_check(A, B, Q, R, P).kappa)
        for peer in (0.5 * (Ps + Ps.T), 0.5 * (Pc + Pc.T)):
            res = care_residual(A, B, Q, R, peer)
            assert ours <= max(res, floor), seed
            # The peers are good answers too (SciPy's largest difference, 6e-6, is its error:
            # see the mpmath test below), unless their own residual says otherwise: with
            # slycot installed python-control solves by SB02MD, which on seed 111 is 6e-4 off
            # the 40-digit solution with a residual 1e7 times ours. A difference beyond 1e-4
            # must come with a residual a thousand times above ours and the floor.
            if np.linalg.norm(P - peer) > 1e-4 * nP:
                assert res > 1e3 * max(ours, floor), seed
        assert np.linalg.norm(P - Ps) <= 1e-4 * nP, seed        # SciPy's Schur method: always close
        F = -np.linalg.solve(R, B.T @ P)
        if np.linalg.norm(P - Pc) <= 1e-4 * nP:
            assert np.linalg.norm(F + K) <= 1e-3 * np.linalg.norm(K), seed


@pytest.mark.parametrize("seed", [960, 547])
def test_refined_riccati_solution_is_more_accurate_than_scipy_against_mpmath(seed):
    # Two "scaled" systems where SciPy's Schur solution is off by 6e-6 and 6e-7 relative.
    A, B, Q, R = random_system(seed)
    assert A.shape[0] <= 6
    P = care(A, B, Q, R)
    Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
    Pref = mp_care(A, B, Q, R, P)
    err = np.linalg.norm(P - Pref) / np.linalg.norm(Pref)
    err_scipy = np.linalg.norm(Ps - Pref) / np.linalg.norm(Pref)
    assert err_scipy > 1e-7
    assert err <= 1e-9 and err <= 1e-3 * err_scipy


@pytest.mark.parametrize("seed", [164, 210, 284])
def test_benign_n3_m1_systems_refused_before_are_accepted(seed):
    # Gaussian n = 3, m = 1 systems (1.75 % of 20000 draws) that the old test refused: relative
    # residual above 1e3 n eps although SciPy's solution agrees with the refined one to 1e-12.
    rng = np.random.default_rng(seed)
    A, B, C = rng.standard_normal((3, 3)), rng.standard_normal((3, 1)), rng.standard_normal((3, 3))
    Q, R = C @ C.T, np.eye(1)
    Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
    assert old_care_residual(A, B, Q, R, 0.5 * (Ps + Ps.T)) > default_rtol(3)
    P = care(A, B, Q, R)
    F, _ = lqr_gain(A, B, Q, R)
    K, S, _ = control.lqr(A, B, Q, R)
    # Ours against a 50-digit solve: correctly rounded up to a few eps (P is symmetric positive
    # definite with entries of one magnitude, |P| ~ 3e4).
    exact = mp_care(A, B, Q, R, P, dps=50)
    assert np.linalg.norm(P - exact) <= 8 * EPS * np.linalg.norm(exact)
    # python-control's P (SciPy's Schur method) is a good answer too, but only to the CARE's
    # condition number: kappa = (||Q|| + 2 ||A|| ||P|| + ||P||^2 ||B R^-1 B'||) / (sep ||P||),
    # sep the smallest singular value of the closed-loop Lyapunov operator, about 2e9 here,
    # so a backward-stable answer may differ by kappa eps ~ 4e-7 relative (it does by 1e-10).
    Acl = A - B @ np.linalg.solve(R, B.T @ exact)
    sep = np.linalg.svd(np.kron(np.eye(3), Acl.T) + np.kron(Acl.T, np.eye(3)), compute_uv=False)[-1]
    nP = np.linalg.norm(exact)
    kappa = (np.linalg.norm(Q) + 2 * np.linalg.norm(A) * nP
             + nP ** 2 * np.linalg.norm(B @ np.linalg.solve(R, B.T))) / (sep * nP)
    assert np.linalg.norm(S - exact) <= kappa * EPS * nP
    # F = -R^-1 B' P inherits P's relative error, times ||R^-1 B'|| ||P|| / ||F||.
    gain_factor = np.linalg.norm(np.linalg.solve(R, B.T)) * nP / np.linalg.norm(F)
    assert np.linalg.norm(F + K) <= gain_factor * kappa * EPS * np.linalg.norm(K)
    assert care_residual(A, B, Q, R, P) <= default_rtol(3)


@pytest.mark.parametrize("seed", [0, 3, 8])
def test_wrong_riccati_solution_is_still_refused(seed, monkeypatch):
    A, B, Q, R = random_system(seed)
    n = A.shape[0]
    P = care(A, B, Q, R)
    rng = np.random.default_rng(seed)
    E = rng.standard_normal((n, n))
    for rel in (1e-6, 1e-8):
        wrong = P + rel * np.linalg.norm(P) * (E + E.T) / np.linalg.norm(E + E.T)
        chk = care_check(A, B, Q, R, wrong)
        assert not chk.ok and chk.residual > 10 * chk.tolerance, (seed, rel)
    # A solver returning that wrong P, without refinement: refused, naming residual and tolerance.
    monkeypatch.setattr(scipy.linalg, "solve_continuous_are", lambda *args: wrong)
    with pytest.raises(RiccatiResidualError, match=r"relative residual .* > tolerance") as info:
        care(A, B, Q, R, refine=0)
    assert isinstance(info.value, LyapunovResidualError)
    assert info.value.residual > info.value.rtol and info.value.refinements == 0
    # With refinement (the default) Newton-Kleinman repairs it to the right solution.
    np.testing.assert_allclose(care(A, B, Q, R), P, rtol=1e-9, atol=1e-12 * np.abs(P).max())


def test_anti_stabilizing_riccati_solution_is_refused(monkeypatch):
    # The anti-stabilizing solution has a zero residual; refinement cannot start from it (its
    # closed loop is not Hurwitz) and the stability check refuses it.
    A, B, Q, R = np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]])
    anti = np.array([[1.0 - np.sqrt(2.0)]])  # roots of 2P - P^2 + 1 = 0: 1 +- sqrt(2)
    monkeypatch.setattr(scipy.linalg, "solve_continuous_are", lambda *args: anti)
    with pytest.raises(UnstableError, match="does not stabilize"):
        care(A, B, Q, R)


# ------------------------------------------------------------------------------ accuracy
ILL_CONDITIONED = [(728, "graded"), (1829, "smallR"), (727, "scaled")]


@pytest.mark.parametrize("seed, kind", ILL_CONDITIONED)
def test_ill_conditioned_costs_full_structure_never_below_the_riccati_optimum(seed, kind):
    # Before issue 8: 1829 and 727 were refused by the Riccati residual test (SciPy's P is off
    # by 1e-3 on 727), and on 728 the reported LQR cost was 3.8e-6 below the true one.
    # Midway (refined P, plain cost of the rounded A + B F and Q + F'RF) the full-structure
    # design looked cheaper than LQR by 1.3e-7 (727) and 3.8e-7 (1829). Now every reported
    # cost is the gain's own cost to ~1e-15, and never below the Riccati optimum.
    A, B, Q, R = random_system(seed, n=10, m=1, kind=kind)
    n = 10
    W = np.eye(n) / n
    dl = lqr((A, B, Q, R))
    F, P = lqr_gain(A, B, Q, R)
    star = care_cost(A, B, Q, R, P, W)
    assert 1e9 < star.value < 1e11
    d = design_structured((A, B, Q, R), "full", global_check_grid=0)
    c_lqr = gain_cost(A, B, Q, R, dl.F, W)
    c_full = gain_cost(A, B, Q, R, d.F, W)
    assert dl.cost_trace == pytest.approx(c_lqr.value, rel=4 * EPS)
    assert d.cost_trace == pytest.approx(c_full.value, rel=4 * EPS)
    # The stated accuracies are small, so the comparisons below are not vacuous.
    assert max(star.rel_error, c_lqr.rel_error, c_full.rel_error) <= 1e-10
    assert d.cost_trace >= star.value * (1 - (c_full.rel_error + star.rel_error))
    assert dl.cost_trace >= star.value * (1 - (c_lqr.rel_error + star.rel_error))
    # The rounded LQR gain is not the optimum: its cost exceeds tr(P*)/n by tr(dF' R dF X_F)
    # (dF its error, X_F the closed-loop Gramian), so a structured gain found by minimizing the
    # cost may be cheaper than it (on 727, against 60-digit mpmath, the LQR gain lies 2.1e-11
    # above the optimum, the structured one 1.4e-11: see the mpmath test below). Where that is
    # so beyond the two accuracies, the LQR design says that its gain exceeds the optimum.
    assert "optimal cost tr(P)/n" in dl.message
    if dl.cost_trace > d.cost_trace * (1 + c_lqr.rel_error + c_full.rel_error):
        assert "exceeds the optimum by" in dl.message


@pytest.mark.slow
@pytest.mark.parametrize("seed, kind", [(1829, "smallR"), (727, "scaled")])
def test_ill_conditioned_optimum_error_estimate_covers_the_mpmath_error(seed, kind):
    # The stated error of the optimal cost covers its true error against a 50-digit
    # Newton-Kleinman solve (the CARE residual used to be formed with the rounded B R^-1/2,
    # which put 2.5e-12 into the optimum of 1829 where 4.9e-13 was stated).
    A, B, Q, R = random_system(seed, n=10, m=1, kind=kind)
    n = 10
    _, P = lqr_gain(A, B, Q, R)
    star = care_cost(A, B, Q, R, P, np.eye(n) / n)
    # Three Newton steps from P (2e-12 off) reach 1e-23 at 40 digits.
    exact = float(np.trace(mp_care(A, B, Q, R, P, dps=40))) / n
    assert abs(star.value - exact) <= star.rel_error * exact
    assert star.rel_error <= 1e-10  # and the estimate is not vacuous


def test_ill_conditioned_cost_matches_mpmath():
    # n = 4, graded, cost 1.9e9: the former cost (plain Bartels-Stewart on the rounded A + B F
    # and Q + F'RF) was off by 2.6e-7 relative.
    A, B, Q, R = random_system(117, n=4, m=1, kind="graded")
    F, _ = lqr_gain(A, B, Q, R)
    AF, K, W = A + B @ F, Q + F.T @ R @ F, np.eye(4) / 4
    exact = mp_gain_cost(A, B, Q, R, F, W)
    assert exact > 1e9
    plain = np.trace(scipy.linalg.solve_continuous_lyapunov(AF.T, -K)) / 4
    assert abs(plain - exact) > 1e-8 * exact  # the problem is really ill-conditioned
    c = gain_cost(A, B, Q, R, F, W)
    assert abs(c.value - exact) <= 4 * EPS * exact
    assert abs(c.value - exact) <= max(c.rel_error, EPS) * exact  # the estimate holds
    assert lqr((A, B, Q, R)).cost_trace == pytest.approx(exact, rel=4 * EPS)
    # The Lyapunov solve alone, for the rounded data, is as accurate (against its own exact value).
    assert lyapunov_cost(AF, K, W).value == pytest.approx(mp_cost(AF, K, W), rel=4 * EPS)


# ------------------------------------------------------------------------------ stabilization
def random_plant(seed, p):
    """A second-order plant q'' = A21 q + A22 q' + B2 u (as in test_nlp_properties)."""
    rng = np.random.default_rng(seed)
    A21 = rng.standard_normal((p, p)) * rng.choice([1.0, 10.0, 100.0])
    A22 = 0.5 * rng.standard_normal((p, p))
    B2 = np.eye(p) + 0.3 * rng.standard_normal((p, p))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, A22]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p)


def stabilization_case(seed):
    """Second-order plants with decentralized/PD2p structures, or unstable plants with sparse masks."""
    rng = np.random.default_rng(seed)
    if seed % 4 == 0:
        p = int(rng.integers(2, 6))
        A, B, Q, R = random_plant(seed, p)
        return A, B, Q, R, [preset("decentralized", p, 2 * p), preset("pd2p", p, 2 * p)]
    n = int(rng.integers(3, 13))
    m = int(rng.integers(1, min(n, 4) + 1))
    A = rng.standard_normal((n, n))
    A += rng.uniform(0, 1.5) * np.eye(n)  # several unstable modes
    B = rng.standard_normal((n, m))
    structures = []
    for _ in range(3):
        k = int(rng.integers(1, max(2, m * n // 3) + 1))
        mask = np.zeros(m * n)
        mask[rng.choice(m * n, size=k, replace=False)] = 1
        structures.append(from_mask(mask.reshape(m, n)))
    return A, B, np.eye(n), np.eye(m), structures


def _scaled_start(A, B, Q, R, structure, W=None):
    n = A.shape[0]
    sp, sc = scale_problem(A, B, Q, R, np.eye(n) / n if W is None else W, structure.basis, structure.offset)
    return sp, sc, sc.to_scaled(structure.project(lqr_gain(A, B, Q, R)[0]).theta)


# (seed, structure): the former stabilization (the shifted barrier from the projected LQR gain,
# alone) said "no stabilizing gain found" on these, while random search or a restart found one
# -- every such case in the first 330 seeds of this generator (9 of ~850 structures); n = 3..8,
# k = 1..7. The ninth, (86, 1) with n = 12, k = 11, also succeeds now but takes 4..8 s.
STABILIZATION_CASES = [(24, 1), (43, 0), (118, 2), (123, 0), (195, 2), (283, 1), (291, 2), (327, 2)]


@pytest.mark.parametrize("seed, which", STABILIZATION_CASES)
def test_stabilization_finds_a_gain_where_the_single_homotopy_did_not(seed, which):
    A, B, Q, R, structures = stabilization_case(seed)
    st = structures[which]
    sp, sc, theta0 = _scaled_start(A, B, Q, R, st)
    th, alpha, _ = shifted_barrier(sp, theta0, 0.05, 80, [])
    assert alpha > 0 and not evaluate(sp, th).stable  # the former method stalls here
    r = stabilize(sp, theta0)
    assert r.success and "stabilizing gain found" in r.message and r.attempts
    assert is_hurwitz(A + B @ st.gain(sc.from_scaled(r.theta)))  # never an unstable gain
    assert r.abscissa < 0 and evaluate(sp, r.theta).stable


def test_stabilization_failure_names_what_was_tried(academic):
    # Only the (1,1) entry: the academic plant stays unstable for every value of it.
    mask = np.zeros((2, 4))
    mask[0, 0] = 1
    st = from_mask(mask)
    sp, sc, theta0 = _scaled_start(academic.A, academic.B, academic.Q, academic.R, st)
    r = stabilize(sp, theta0)
    assert not r.success and r.abscissa > 0 and not evaluate(sp, r.theta).stable
    for tried in ("no stabilizing gain found", "gradient sampling from the given start", "sampling",
                  "shifted barrier from the given start", "gradient sampling from the best sampled point",
                  "lowest spectral abscissa"):
        assert tried in r.message
    assert len(r.attempts) == 1 + 1 + 1 + 1 + DESCENT_STARTS
    assert all(not a["success"] for a in r.attempts)


# ------------------------------------------------------------------------------ optimization
def bfgs_cost(problem, theta0):
    """Lowest cost a plain SciPy BFGS reaches from theta0 (J infinite outside the stable set)."""
    def f(th):
        e = evaluate(problem, th, 1)
        return (e.J, e.gradient) if e.stable else (1e300, np.zeros_like(th))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = scipy.optimize.minimize(f, theta0, jac=True, method="BFGS", options={"maxiter": 2000, "gtol": 1e-12})
    e = evaluate(problem, r.x)
    assert e.stable
    return e.J


def masked_system(seed):
    """Random plants with three random masks (the generator the optimizer cases come from)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    m = int(rng.integers(1, min(n, 4) + 1))
    A = rng.standard_normal((n, n)) * rng.choice([1.0, 3.0])
    B = rng.standard_normal((n, m))
    structures = []
    for _ in range(3):
        mask = (rng.random((m, n)) < rng.uniform(0.2, 0.7)).astype(float)
        if mask.sum() == 0:
            mask[0, 0] = 1
        structures.append(from_mask(mask))
    return A, B, np.eye(n), np.eye(m), structures


def test_newton_reaches_the_bfgs_cost_where_the_line_search_stalled():
    # Trace criterion, n = 8, 3 inputs, 6 parameters: the line-search Newton creeps (200
    # iterations, J = 19949.9); BFGS from the same gain reaches 19419.42; the trust-region and
    # BFGS phases now reach it too.
    A, B, Q, R, structures = masked_system(341)
    sp, sc, theta0 = _scaled_start(A, B, Q, R, structures[2])
    # The projected LQR gain does not stabilize; the start is where the shifted barrier ends.
    theta0 = shifted_barrier(sp, theta0, 0.05, 80, [])[0]
    assert evaluate(sp, theta0).stable
    measure = lambda e: relative_stationarity(sc, e)  # noqa: E731 - as the design measures it
    J_bfgs = bfgs_cost(sp, theta0)
    old = newton(sp, theta0, tol=1e-10, max_iter=200, stationarity=measure, fallback=False)
    assert not old.converged and old.evaluation.J > J_bfgs * (1 + 1e-3)
    new = newton(sp, theta0, tol=1e-10, max_iter=200, stationarity=measure)
    assert new.evaluation.stable and new.evaluation.J <= J_bfgs * (1 + 1e-9)
    assert "trust-region phase" in new.message and "BFGS phase" in new.message


def plant_with_x0(seed, structure_name):
    """The (plant, structure, x0) of the full-space cases below (x0 drawn per structure and criterion)."""
    p = 1 + seed % 3
    A, B, Q, R = random_plant(seed, p)
    n = 2 * p
    rng = np.random.default_rng(seed)
    for name in ("pd2p", "decentralized", "full"):
        for _criterion in ("trace", "x0"):
            x0 = rng.standard_normal(n)
            if name == structure_name and _criterion == "x0":
                return A, B, Q, R, preset(name, p, n), x0
    raise AssertionError("unreachable")


@pytest.mark.parametrize("seed", [13, 26])
def test_full_space_reaches_the_bfgs_cost_where_ipopt_stopped(seed):
    # x0 criterion, decentralized: IPOPT stops at its iteration limit inside the stable set
    # (abscissa -0.64, -0.28) above what BFGS reaches from the same gain; the reduced-space
    # Newton fallback (with its phases) finishes from IPOPT's best point.
    from mancal.nlp.full_space import solve_full_space

    A, B, Q, R, st, x0 = plant_with_x0(seed, "decentralized")
    sp, sc, theta0 = _scaled_start(A, B, Q, R, st, W=np.outer(x0, x0))
    assert evaluate(sp, theta0).stable
    J_bfgs = bfgs_cost(sp, theta0)
    old = solve_full_space(sp, theta0, theta_max_fact=(1.0,), newton_fallback=False)
    assert not old.success and evaluate(sp, old.theta).J > J_bfgs * (1 + 2e-6)
    new = solve_full_space(sp, theta0)
    assert new.fallback and evaluate(sp, new.theta).stable
    assert evaluate(sp, new.theta).J <= J_bfgs * (1 + 2e-6)
