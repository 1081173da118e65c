"""Full-space structured LQ NLPs in CasADi, solved by IPOPT with the exact Lagrangian Hessian.

Unknowns are the (normalized) gain parameters ``theta`` *and* Lyapunov matrices; the
Lyapunov equations are equality constraints, so every function is a polynomial that CasADi
differentiates exactly (``hessian_approximation = exact``). The problem is posed on a scaled
:class:`mancal.nlp.lqcost.LQProblem` (see :func:`mancal.nlp.lqcost.scale_problem`), so that all
entries are of order one; the objective is further divided by its starting value.

Stability safeguard. A symmetric ``X >= eps I > 0`` with ``A_F X + X A_F' = -W0 < 0`` exists
if and only if ``A_F`` is Hurwitz (Lyapunov's theorem), so with such an ``X`` among the
constraints *every feasible point is stabilizing*. ``X = G G' + eps I`` with ``G`` lower
triangular and ``diag(G) >= 0`` (IPOPT bounds): IPOPT's barrier on the bounds is then
``-(mu/2) log det(G G')``, a log-det barrier keeping the certificate positive definite along
the path. ``eps = 1e-3 lambda_min(X(theta0))``; since ``lambda_min(X) >= lambda_min(W0) /
(2 ||A_F||)`` this excludes only gains about a thousand times faster than the start, and
the result reports ``lambda_min(X)/eps`` so that an active bound would show.

Formulations (each chosen after the alternatives failed on the test problems):

``trace`` with ``W > 0`` -- Gramian form, ``X = L`` is the certificate itself::

    min tr((Q + F'RF) L) / J0   s.t.  A_F L + L A_F' + W = 0,  L = G G' + eps I

  The objective is ``>= 0`` at *every* iterate. The cost form ``min tr(P W)`` with a free
  symmetric ``P`` failed on the academic system with the full structure: infeasible iterates
  made ``P`` indefinite and ``tr(P W)`` negative, and IPOPT never came back (500 iterations).

``trace`` with a rank-deficient ``W`` (the ``x0`` criterion, ``W = x0 x0'``) -- cost form
  with ``P = H H'`` (``diag(H) >= 0``), plus the certificate ``A_F M + M A_F' + I = 0``,
  ``M = G G' + eps I``. (The Gramian form would factor the nearly singular
  ``L = int e^{A_F t} x0 x0' e^{A_F' t} dt``: 1362 IPOPT iterations on the prototype, 10 now.)

``lambda_max`` -- epigraph, with ``P = H H'`` and the certificate ``M`` as above::

    min t   s.t.  A_F' P + P A_F + Q + F'RF = 0,   t I - D P D / lambda0 = C C',   t >= 0

  ``D`` maps the scaled ``P`` to physical coordinates (the criterion is the largest
  eigenvalue of the *physical* ``P``, not invariant under state scaling), ``lambda0``
  normalizes ``t`` to one at the start, ``C`` is lower triangular with ``diag(C) >= 0``.
  The constraint is ``t >= lambda_max`` and is smooth even where the largest eigenvalue is
  multiple, where ``lambda_max(P(theta))`` is not differentiable.

IPOPT options: ``theta_max_fact = 1`` (the start is feasible; the filter then never accepts
an iterate violating the well-scaled equations by more than O(1) -- with the default 1e4 the
iterates ran off to regions where the criterion is small only because the equations are
violated); ``mu_init = 1e-5`` (a warm start) with a retry at IPOPT's default 0.1.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from mancal.nlp.lqcost import LQProblem, _solve, evaluate
from mancal.errors import ArgumentError

__all__ = ["FullSpaceResult", "solve_full_space", "MAX_FULL_SPACE_STATES"]

# The full space has n(n+1) + k unknowns (more for lambda_max) and dense Lyapunov rows; beyond
# this size the reduced-space method is the right tool.
MAX_FULL_SPACE_STATES = 40
# IPOPT's filter rejects trial points whose constraint violation exceeds theta_max_fact *
# max(1, violation at the start); the start is feasible, so 1.0 keeps every iterate within an
# O(1) violation of the (well-scaled) Lyapunov equations (lambda_max, full structure, academic
# system from [-4 I, -4.5 I]: 500 iterations without convergence with 1e4, 30 with 1.0).
THETA_MAX_FACT = 1.0


@dataclass(frozen=True)
class FullSpaceResult:
    """Outcome of :func:`solve_full_space`.

    Attributes
    ----------
    theta : ndarray, shape (k,)
        Normalized parameters (of the scaled problem).
    t : float or None
        ``lambda_max`` of ``D P D`` (scaled problem units) for the epigraph; else None.
    iterations : int
        IPOPT iterations.
    success : bool
        IPOPT reported success.
    status : str
        IPOPT's return status.
    margin_ratio : float
        ``lambda_min(X) / eps`` of the stability certificate at the solution (>> 1: the
        bound ``X >= eps I`` is inactive).
    multiplier : ndarray, shape (n, n), or None
        For ``lambda_max``: the symmetric multiplier ``Z`` of ``t I - D P D / lambda0 = C C'``
        (``Z >= 0``, ``tr Z = 1`` at a KKT point), the weight of the subgradient.
    n_variables, n_constraints : int
    """

    theta: np.ndarray
    t: float | None
    iterations: int
    success: bool
    status: str
    margin_ratio: float
    multiplier: np.ndarray | None
    n_variables: int
    n_constraints: int


def _sym(v, n: int, idx):
    M = ca.SX(n, n)
    for q, (i, j) in enumerate(zip(*idx)):
        M[i, j] = v[q]
        if i != j:
            M[j, i] = v[q]
    return M


def _lower(v, n: int, idx):
    M = ca.SX(n, n)
    for q, (i, j) in enumerate(zip(*idx)):
        M[i, j] = v[q]
    return M


def _psd_factor(X: np.ndarray) -> np.ndarray:
    """Lower-triangular ``H`` with ``H H' = X`` for a PSD (possibly singular) ``X``."""
    lam = np.linalg.eigvalsh(X)
    jitter = max(1e-14 * float(lam[-1]), 0.0) - min(float(lam[0]), 0.0)
    return np.linalg.cholesky(X + jitter * np.eye(X.shape[0]))


def _vech(M, idx):
    return ca.vertcat(*[M[i, j] for i, j in zip(*idx)])


def solve_full_space(
    problem: LQProblem,
    theta0: np.ndarray,
    *,
    criterion: str = "trace",
    lambda_scale: np.ndarray | None = None,
    tol: float = 1e-14,
    max_iter: int = 500,
    mu_init: tuple = (1e-5, 1e-1),
    verbose: bool = False,
) -> FullSpaceResult:
    """Solve the full-space NLP from a stabilizing start.

    Parameters
    ----------
    problem : LQProblem
        Scaled problem; ``W`` is used by ``trace`` (pass ``x0 x0'`` for the ``x0`` criterion).
    theta0 : ndarray, shape (k,)
        Stabilizing starting parameters; ``P``, ``M`` (and ``t``, ``C``) start at their exact
        values for ``theta0``, so the start is feasible.
    criterion : {"trace", "lambda_max"}
    lambda_scale : ndarray, shape (n,), optional
        Diagonal ``D`` for ``lambda_max`` (physical ``P`` is ``D P D`` up to a constant).
    tol : float
        IPOPT's ``tol``.
    max_iter : int
    mu_init : tuple of float
        IPOPT's initial barrier parameter, one attempt per value until one succeeds with a
        stabilizing gain. The start is feasible (exact ``P``, ``M`` for ``theta0``), so a
        small value (a warm start) avoids first pushing the iterates into the interior of the
        factor bounds and back: from the projected LQR gain on 450 random problems, 1e-5
        solved 426 in 23 iterations on average, IPOPT's default 0.1 solved 411 in 39. The
        failures differ, so the default retries with 0.1.
    verbose : bool
        Print IPOPT's iteration log.

    Returns
    -------
    FullSpaceResult
    """
    n, m, k = problem.n, problem.m, problem.k
    if n > MAX_FULL_SPACE_STATES:
        raise ArgumentError(
            f"the full-space NLP has n(n+1) + k = {n * (n + 1) + k} unknowns for n = {n}; "
            f"it is limited to n <= {MAX_FULL_SPACE_STATES} states -- use method 'nlp-reduced'"
        )
    if criterion not in ("trace", "lambda_max"):
        raise ArgumentError(f"criterion must be 'trace' or 'lambda_max', got {criterion!r}")
    e0 = evaluate(problem, theta0, 0)
    if not e0.stable:
        raise ArgumentError("the full-space NLP needs a stabilizing starting gain")
    idx = np.tril_indices(n)
    nt = len(idx[0])

    T, U = e0.T, e0.U

    th = ca.SX.sym("theta", k)
    F = ca.DM(problem.offset)
    for q in range(k):
        F = F + th[q] * ca.DM(problem.basis[q])
    AF = ca.DM(problem.A) + ca.mtimes(ca.DM(problem.B), F)
    K = ca.DM(problem.Q) + ca.mtimes([F.T, ca.DM(problem.R), F])
    I = ca.DM.eye(n)

    def lyap_g(X, Wc):  # vech(A_F X + X A_F' + W)
        return _vech(ca.mtimes(AF, X) + ca.mtimes(X, AF.T) + Wc, idx)

    xs, x0, gs, pos = [th], [np.asarray(theta0, float)], [], []

    def add(var, start, positive_diagonal=False):
        offset = sum(v.numel() for v in xs)
        xs.append(var)
        x0.append(np.atleast_1d(start))
        if positive_diagonal:
            pos.extend(offset + np.flatnonzero(idx[0] == idx[1]))

    W = problem.W
    w_min = float(np.linalg.eigvalsh(W)[0])
    definite_W = criterion == "trace" and w_min > 1e-10 * float(np.trace(W))
    lam0 = 1.0
    eps = 0.0
    # The objective is divided by its starting value: IPOPT's tolerances are absolute, and a
    # lightly damped plant can have a scaled cost of 1e-6 (seen on random plants).
    J0 = float(e0.J)
    if definite_W:
        # Gramian form: J = tr(K L), L = G G' + eps I; with W > 0, L > 0 is itself the
        # Lyapunov certificate of stability, and the objective is >= 0 everywhere.
        L0 = e0.L() if e0.Lh is not None else U @ _solve(T, -(U.T @ W @ U), transpose_first=False) @ U.T
        eps = 1e-3 * float(np.linalg.eigvalsh(L0)[0])
        gv = ca.SX.sym("g", nt)
        add(gv, np.linalg.cholesky(L0 - eps * np.eye(n))[idx], positive_diagonal=True)
        Lm = ca.mtimes(_lower(gv, n, idx), _lower(gv, n, idx).T) + eps * I
        gs.append(lyap_g(Lm, ca.DM(W)))
        f = ca.sum1(ca.sum2(K * Lm)) / J0
    else:
        M0 = U @ _solve(T, -np.eye(n), transpose_first=False) @ U.T
        eps = 1e-3 * float(np.linalg.eigvalsh(M0)[0])
        gv = ca.SX.sym("g", nt)
        add(gv, np.linalg.cholesky(M0 - eps * np.eye(n))[idx], positive_diagonal=True)
        Gm = _lower(gv, n, idx)
        gs.append(lyap_g(ca.mtimes(Gm, Gm.T) + eps * I, I))
        if criterion == "trace":
            # Rank-deficient W (x0 x0'): cost form J = tr(P W) with P = H H' >= 0 along the
            # path (a free symmetric P lets infeasible iterates make tr(P W) negative; the
            # Gramian form would need a factor of the nearly singular L = int e^At x0 x0' e^A't).
            P0 = e0.P()
            hv = ca.SX.sym("h", nt)
            add(hv, _psd_factor(P0)[idx], positive_diagonal=True)
            Hm = _lower(hv, n, idx)
            P = ca.mtimes(Hm, Hm.T)
            gs.append(_vech(ca.mtimes(AF.T, P) + ca.mtimes(P, AF) + K, idx))
            f = ca.sum1(ca.sum2(P * ca.DM(W))) / J0
        else:
            # P = H H' (H lower triangular, diag >= 0): P >= 0 holds along the whole path, so
            # t >= lambda_max(P) >= 0 cannot be decreased by letting the (infeasible) iterate
            # make P indefinite -- with a free symmetric P, IPOPT took exactly that shortcut.
            P0 = e0.P()
            pv = ca.SX.sym("h", nt)
            add(pv, _psd_factor(P0)[idx], positive_diagonal=True)
            Hp = _lower(pv, n, idx)
            P = ca.mtimes(Hp, Hp.T)
            gs.append(_vech(ca.mtimes(AF.T, P) + ca.mtimes(P, AF) + K, idx))
            Dv = np.ones(n) if lambda_scale is None else np.asarray(lambda_scale, float)
            Dm = ca.DM(np.diag(Dv))
            Pphys0 = Dv[:, None] * P0 * Dv[None, :]
            lam0 = float(np.linalg.eigvalsh(Pphys0)[-1])
            t = ca.SX.sym("t")
            t0 = 1.0 + 1e-2
            add(t, t0)
            t_index = sum(v.numel() for v in xs) - 1
            cv = ca.SX.sym("c", nt)
            add(cv, np.linalg.cholesky(t0 * np.eye(n) - Pphys0 / lam0)[idx], positive_diagonal=True)
            C = _lower(cv, n, idx)
            epi_start = sum(int(g.numel()) for g in gs)
            gs.append(_vech(t * I - ca.mtimes([Dm, P, Dm]) / lam0 - ca.mtimes(C, C.T), idx))
            f = t
    x = ca.vertcat(*xs)
    g = ca.vertcat(*gs)
    # Diagonals of the triangular factors are bounded below by zero: IPOPT's barrier on them is
    # -mu sum log G_ii = -(mu/2) log det(G G'), a log-det barrier that keeps the certificate
    # (and the epigraph slack) positive definite along the whole path; the bound also removes
    # the sign ambiguity of the factor.
    lbx = np.full(int(x.numel()), -np.inf)
    lbx[np.asarray(pos, dtype=int)] = 0.0
    if criterion == "lambda_max":
        lbx[t_index] = 0.0  # lambda_max(P) >= 0 at every feasible point; keeps f bounded below
    iterations = 0
    for mu in mu_init:
        opts = {
            "ipopt.print_level": 5 if verbose else 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.max_iter": int(max_iter),
            "ipopt.hessian_approximation": "exact",
            "ipopt.theta_max_fact": THETA_MAX_FACT,
            "ipopt.mu_init": float(mu),
        }
        solver = ca.nlpsol("structured_lq_full", "ipopt", {"x": x, "f": f, "g": g}, opts)
        sol = solver(x0=np.concatenate(x0), lbg=0.0, ubg=0.0, lbx=lbx, ubx=np.inf)
        stats = solver.stats()
        iterations += int(stats.get("iter_count", 0))
        ok = bool(stats.get("success", False)) or stats.get("return_status") == "Solved_To_Acceptable_Level"
        if ok and evaluate(problem, np.asarray(sol["x"]).ravel()[:k], 0).stable:
            break
    xopt = np.asarray(sol["x"]).ravel()
    theta = xopt[:k]
    # lambda_min(X)/eps of the certificate (always the first factor after theta).
    gopt = xopt[k:k + nt]
    Gs = np.zeros((n, n))
    Gs[idx] = gopt
    margin_ratio = float(np.linalg.eigvalsh(Gs @ Gs.T + eps * np.eye(n))[0] / eps)
    tval = None
    Z = None
    if criterion == "lambda_max":
        tval = float(xopt[t_index]) * lam0
        lg = np.asarray(sol["lam_g"]).ravel()[epi_start:epi_start + nt]
        Z = np.zeros((n, n))
        Z[idx] = lg
        # vech holds each off-diagonal pair once: the symmetric multiplier splits it in two;
        # CasADi's Lagrangian is f + lam' g, so the multiplier of t I - ... = C C' is -lam.
        Z = -(Z + Z.T) / 2.0
    return FullSpaceResult(
        theta=theta,
        t=tval,
        iterations=iterations,
        success=bool(stats.get("success", False)),
        status=str(stats.get("return_status", "")),
        margin_ratio=margin_ratio,
        multiplier=Z,
        n_variables=int(x.numel()),
        n_constraints=int(g.numel()),
    )
