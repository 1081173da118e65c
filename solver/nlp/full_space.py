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
violated); ``mu_init = 1e-5`` (a warm start) with a retry at IPOPT's default 0.1; if neither
ends at a stabilizing solution, the same two with ``theta_max_fact = 1e-2`` (iterates kept
closer still to the constraint manifold: a stiff PD2p plant took 1362 iterations, or failed
after 500 from a start perturbed by 1e-12, with 1.0, and 9 with 0.1).

The solver runs in phases: :func:`build_nlp` (unknowns, start, constraints, objective),
:func:`run_ipopt` (the attempts, first stabilizing success wins; otherwise the best
stabilizing iterate is kept and the result says it did not succeed), :func:`extract` (the
certificate's margin, ``t`` and the epigraph multiplier) and, for ``trace`` when IPOPT did
not succeed, the reduced-space Newton method from IPOPT's best point.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from mancal.nlp.lqcost import Evaluation, LQProblem, evaluate, schur_lyapunov_solve
from mancal.nlp.reduced_space import newton
from mancal.errors import ArgumentError

__all__ = ["FullSpaceResult", "FullSpaceNLP", "solve_full_space", "build_nlp", "run_ipopt", "extract",
           "MAX_FULL_SPACE_STATES", "THETA_MAX_FACT"]

# The full space has n(n+1) + k unknowns (more for lambda_max) and dense Lyapunov rows; beyond
# this size the reduced-space method is the right tool.
MAX_FULL_SPACE_STATES = 40
# IPOPT's filter rejects trial points whose constraint violation exceeds theta_max_fact *
# max(1, violation at the start); the start is feasible, so 1.0 keeps every iterate within an
# O(1) violation of the (well-scaled) Lyapunov equations (lambda_max, full structure, academic
# system from [-4 I, -4.5 I]: 500 iterations without convergence with 1e4, 30 with 1.0).
THETA_MAX_FACT = 1.0
# The fallback value, tried after THETA_MAX_FACT failed with every mu_init (see the module
# docstring: the stiff PD2p plant of the tests).
THETA_MAX_FACT_RETRY = 1e-2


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
    attempts : tuple of dict
        Each IPOPT run: ``mu_init``, ``theta_max_fact``, ``status``, ``iterations``,
        ``accepted`` (succeeded at a stabilizing gain).
    fallback : bool
        ``theta`` comes from the reduced-space Newton fallback (see :func:`solve_full_space`).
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
    attempts: tuple = field(default=(), repr=False)
    fallback: bool = False


def _sym(v: Any, n: int, idx: Any) -> Any:
    M = ca.SX(n, n)
    for q, (i, j) in enumerate(zip(*idx)):
        M[i, j] = v[q]
        if i != j:
            M[j, i] = v[q]
    return M


def _lower(v: Any, n: int, idx: Any) -> Any:
    M = ca.SX(n, n)
    for q, (i, j) in enumerate(zip(*idx)):
        M[i, j] = v[q]
    return M


def _psd_factor(X: np.ndarray) -> np.ndarray:
    """Lower-triangular ``H`` with ``H H' = X`` for a PSD (possibly singular) ``X``."""
    lam = np.linalg.eigvalsh(X)
    jitter = max(1e-14 * float(lam[-1]), 0.0) - min(float(lam[0]), 0.0)
    return np.linalg.cholesky(X + jitter * np.eye(X.shape[0]))


def _vech(M: Any, idx: Any) -> Any:
    return ca.vertcat(*[M[i, j] for i, j in zip(*idx)])


@dataclass
class FullSpaceNLP:
    """The full-space NLP of one problem and start (output of :func:`build_nlp`).

    Attributes
    ----------
    x, f, g : casadi.SX
        Unknowns, objective and equality constraints (``g = 0``).
    x0 : ndarray
        The (feasible) start.
    lbx : ndarray
        Lower bounds (0 on the factor diagonals and ``t``, else ``-inf``).
    k, n, nt : int
        Parameters, states, entries of a triangular factor.
    eps : float
        Floor ``eps I`` of the stability certificate.
    criterion : str
    lam0 : float
        Normalization of ``t`` (``lambda_max`` only; else 1).
    t_index, epi_start : int or None
        Index of ``t`` in ``x`` and of the epigraph rows in ``g`` (``lambda_max`` only).
    """

    x: Any
    f: Any
    g: Any
    x0: np.ndarray
    lbx: np.ndarray
    k: int
    n: int
    nt: int
    eps: float
    criterion: str
    lam0: float = 1.0
    t_index: int | None = None
    epi_start: int | None = None


def _check(problem: LQProblem, theta0: np.ndarray, criterion: str) -> Evaluation:
    n, k = problem.n, problem.k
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
    return e0


def build_nlp(problem: LQProblem, theta0: np.ndarray, *, criterion: str = "trace",
              lambda_scale: np.ndarray | None = None) -> FullSpaceNLP:
    """Unknowns, feasible start, constraints and objective of the full-space NLP.

    Parameters
    ----------
    problem : LQProblem
        Scaled problem.
    theta0 : ndarray, shape (k,)
        Stabilizing start; the Lyapunov factors start at their exact values for it.
    criterion : {"trace", "lambda_max"}
        Minimize ``tr(P W)`` or ``lambda_max(D P D)`` (by its epigraph).
    lambda_scale : ndarray, shape (n,), optional
        ``D`` of the ``lambda_max`` epigraph.

    Returns
    -------
    FullSpaceNLP
        The CasADi expressions, the feasible start and the bounds.

    Raises
    ------
    ArgumentError
        Too many states, unknown criterion, or a non-stabilizing start.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.full_space import build_nlp, extract, run_ipopt
    >>> # x' = x + u, u = theta x, cost int x^2 + u^2: optimum theta = -1 - sqrt(2).
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> nlp = build_nlp(prob, np.array([-2.0]))
    >>> nlp.k, nlp.n, int(nlp.x.numel()), float(nlp.x0[0])  # theta and one Cholesky entry
    (1, 1, 2, -2.0)
    """
    e0 = _check(problem, np.asarray(theta0, float), criterion)
    n, k = problem.n, problem.k
    idx = np.tril_indices(n)
    th = ca.SX.sym("theta", k)
    F: Any = ca.DM(problem.offset)
    for q in range(k):
        F = F + th[q] * ca.DM(problem.basis[q])
    AF = ca.DM(problem.A) + ca.mtimes(ca.DM(problem.B), F)
    K = ca.DM(problem.Q) + ca.mtimes([F.T, ca.DM(problem.R), F])
    unknowns = _Unknowns(idx=idx)
    unknowns.add(th, np.asarray(theta0, float))

    W = problem.W
    w_min = float(np.linalg.eigvalsh(W)[0])
    definite_W = criterion == "trace" and w_min > 1e-10 * float(np.trace(W))
    lam0 = 1.0
    t_index = epi_start = None
    if definite_W:
        f, gs, eps = _gramian_form(e0, W, K, AF, unknowns)
    else:
        gs, eps, P, P0 = _cost_form(e0, K, AF, unknowns)
        if criterion == "trace":  # divided by its starting value, as in the Gramian form
            f = ca.sum1(ca.sum2(P * ca.DM(W))) / float(e0.J)
        else:
            f, lam0, t_index, epi_start = _lambda_max_epigraph(P, P0, lambda_scale, unknowns, gs)
    x = ca.vertcat(*unknowns.xs)
    # Diagonals of the triangular factors are bounded below by zero: IPOPT's barrier on them is
    # -mu sum log G_ii = -(mu/2) log det(G G'), a log-det barrier that keeps the certificate
    # (and the epigraph slack) positive definite along the whole path; the bound also removes
    # the sign ambiguity of the factor.
    lbx = np.full(int(x.numel()), -np.inf)
    lbx[np.asarray(unknowns.pos, dtype=int)] = 0.0
    if t_index is not None:
        lbx[t_index] = 0.0  # lambda_max(P) >= 0 at every feasible point; keeps f bounded below
    return FullSpaceNLP(x=x, f=f, g=ca.vertcat(*gs), x0=np.concatenate(unknowns.x0), lbx=lbx, k=k, n=n,
                        nt=len(idx[0]), eps=eps, criterion=criterion, lam0=lam0, t_index=t_index,
                        epi_start=epi_start)


@dataclass
class _Unknowns:
    """The NLP's unknowns as :func:`build_nlp` adds them: CasADi symbols ``xs``, their starting
    values ``x0`` and the indices ``pos`` of the factor diagonals bounded below by zero;
    ``idx`` is ``np.tril_indices(n)``, the packing of a lower-triangular factor."""

    idx: tuple[np.ndarray, np.ndarray]
    xs: list[Any] = field(default_factory=list)
    x0: list[np.ndarray] = field(default_factory=list)
    pos: list[int] = field(default_factory=list)

    def add(self, var: Any, start: Any, positive_diagonal: bool = False) -> int:
        """Append ``var`` starting at ``start``; return its offset in the stacked unknowns."""
        offset = sum(int(v.numel()) for v in self.xs)
        self.xs.append(var)
        self.x0.append(np.atleast_1d(start))
        if positive_diagonal:
            self.pos.extend(int(i) for i in offset + np.flatnonzero(self.idx[0] == self.idx[1]))
        return offset

    def factor(self, name: str, start: np.ndarray, n: int) -> Any:
        """A lower-triangular ``n x n`` factor of unknowns, diagonal >= 0, starting at ``start``."""
        v = ca.SX.sym(name, len(self.idx[0]))
        self.add(v, start[self.idx], positive_diagonal=True)
        return _lower(v, n, self.idx)


def _lyapunov_residual(AF: Any, X: Any, Wc: Any, idx: Any) -> Any:
    """``vech(A_F X + X A_F' + W)``: the Lyapunov equation of the Gramian as constraints."""
    return _vech(ca.mtimes(AF, X) + ca.mtimes(X, AF.T) + Wc, idx)


def _gramian_form(e0: Any, W: np.ndarray, K: Any, AF: Any, unknowns: _Unknowns) -> tuple[Any, list[Any], float]:
    """Objective ``tr(K L) / J0``, constraints and ``eps`` of the Gramian form (``W > 0``).

    ``L = G G' + eps I``; with ``W > 0``, ``L > 0`` is itself the Lyapunov certificate of
    stability, and the objective is >= 0 everywhere.
    """
    n = W.shape[0]
    T, U = e0.T, e0.U
    assert T is not None and U is not None  # a stable evaluation carries its Schur form
    L0 = e0.L() if e0.Lh is not None else U @ schur_lyapunov_solve(T, -(U.T @ W @ U), transpose_first=False) @ U.T
    eps = 1e-3 * float(np.linalg.eigvalsh(L0)[0])
    G = unknowns.factor("g", np.linalg.cholesky(L0 - eps * np.eye(n)), n)
    Lm = ca.mtimes(G, G.T) + eps * ca.DM.eye(n)
    # The objective is divided by its starting value: IPOPT's tolerances are absolute, and a
    # lightly damped plant can have a scaled cost of 1e-6 (seen on random plants).
    f = ca.sum1(ca.sum2(K * Lm)) / float(e0.J)
    return f, [_lyapunov_residual(AF, Lm, ca.DM(W), unknowns.idx)], eps


def _cost_form(e0: Any, K: Any, AF: Any, unknowns: _Unknowns) -> tuple[list[Any], float, Any, np.ndarray]:
    """Constraints of the cost form: the stability certificate ``M = G G' + eps I`` and the
    cost matrix ``P = H H'`` with ``A_F' P + P A_F + K = 0``.

    Returns ``(constraints, eps, P, P0)``; the caller builds the objective on ``P``.
    """
    T, U = e0.T, e0.U
    assert T is not None and U is not None  # a stable evaluation carries its Schur form
    n = T.shape[0]
    I = ca.DM.eye(n)
    M0 = U @ schur_lyapunov_solve(T, -np.eye(n), transpose_first=False) @ U.T
    eps = 1e-3 * float(np.linalg.eigvalsh(M0)[0])
    G = unknowns.factor("g", np.linalg.cholesky(M0 - eps * np.eye(n)), n)
    gs = [_lyapunov_residual(AF, ca.mtimes(G, G.T) + eps * I, I, unknowns.idx)]
    # P = H H' (H lower triangular, diag >= 0): P >= 0 along the whole path. With a free
    # symmetric P, infeasible iterates made tr(P W) negative (rank-deficient W = x0 x0',
    # where the Gramian form would factor the nearly singular L = int e^At x0 x0' e^A't)
    # and let t >= lambda_max(P) decrease by making P indefinite (lambda_max).
    P0 = e0.P()
    H = unknowns.factor("h", _psd_factor(P0), n)
    P = ca.mtimes(H, H.T)
    gs.append(_vech(ca.mtimes(AF.T, P) + ca.mtimes(P, AF) + K, unknowns.idx))
    return gs, eps, P, P0


def _lambda_max_epigraph(P: Any, P0: np.ndarray, lambda_scale: np.ndarray | None, unknowns: _Unknowns,
                         gs: list[Any]) -> tuple[Any, float, int, int]:
    """Objective ``t`` with ``t I - D P D / lam0 = C C'`` appended to ``gs``.

    Returns ``(t, lam0, offset of t in the unknowns, offset of the epigraph constraints)``.
    """
    n = P0.shape[0]
    Dv = np.ones(n) if lambda_scale is None else np.asarray(lambda_scale, float)
    Dm = ca.DM(np.diag(Dv))
    Pphys0 = Dv[:, None] * P0 * Dv[None, :]
    lam0 = float(np.linalg.eigvalsh(Pphys0)[-1])
    t = ca.SX.sym("t")
    t0 = 1.0 + 1e-2
    t_index = unknowns.add(t, t0)
    C = unknowns.factor("c", np.linalg.cholesky(t0 * np.eye(n) - Pphys0 / lam0), n)
    epi_start = sum(int(gg.numel()) for gg in gs)
    gs.append(_vech(t * ca.DM.eye(n) - ca.mtimes([Dm, P, Dm]) / lam0 - ca.mtimes(C, C.T), unknowns.idx))
    return t, lam0, t_index, epi_start


def run_ipopt(nlp: FullSpaceNLP, problem: LQProblem, *, tol: float = 1e-14, max_iter: int = 500,
              mu_init: tuple = (1e-5, 1e-1), theta_max_fact: tuple = (THETA_MAX_FACT, THETA_MAX_FACT_RETRY),
              verbose: bool = False) -> tuple[dict, dict, list[dict]]:
    """IPOPT runs until one succeeds at a stabilizing gain.

    Attempts go over ``theta_max_fact`` (outer) and ``mu_init`` (inner). When none is
    accepted, the solution returned is the stabilizing end point of lowest cost among the
    attempts, or the start (which is feasible and stabilizing) if every one ended unstable.

    Parameters
    ----------
    nlp : FullSpaceNLP
        The NLP of :func:`build_nlp`.
    problem : LQProblem
        To evaluate the end points (stability and cost).
    tol, max_iter, verbose
        IPOPT's ``tol``, ``max_iter`` and log.
    mu_init, theta_max_fact : tuple of float
        IPOPT's initial barrier parameter and filter bound factor.

    Returns
    -------
    solution : dict
        ``x`` and ``lam_g`` (ndarrays).
    stats : dict
        IPOPT's statistics of the attempt kept (``success`` False when none was accepted).
    attempts : list of dict
        One per IPOPT run: ``mu_init``, ``theta_max_fact``, ``status``, ``iterations`` and
        ``accepted``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.full_space import build_nlp, extract, run_ipopt
    >>> # x' = x + u, u = theta x, cost int x^2 + u^2: optimum theta = -1 - sqrt(2).
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> nlp = build_nlp(prob, np.array([-2.0]))
    >>> solution, stats, attempts = run_ipopt(nlp, prob)
    >>> stats["success"], round(float(solution["x"][0]), 8), attempts[0]["status"]
    (True, -2.41421356, 'Solve_Succeeded')
    """
    k = nlp.k
    attempts: list[dict] = []
    best: tuple[float, dict, dict] | None = None
    for tmf in theta_max_fact:
        for mu in mu_init:
            opts = {
                "ipopt.print_level": 5 if verbose else 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.tol": tol,
                "ipopt.max_iter": int(max_iter),
                "ipopt.hessian_approximation": "exact",
                "ipopt.theta_max_fact": float(tmf),
                "ipopt.mu_init": float(mu),
            }
            solver = ca.nlpsol("structured_lq_full", "ipopt", {"x": nlp.x, "f": nlp.f, "g": nlp.g}, opts)
            sol = solver(x0=nlp.x0, lbg=0.0, ubg=0.0, lbx=nlp.lbx, ubx=np.inf)
            stats = dict(solver.stats())
            out = {"x": np.asarray(sol["x"]).ravel(), "lam_g": np.asarray(sol["lam_g"]).ravel()}
            e = evaluate(problem, out["x"][:k], 0)
            ok = bool(stats.get("success", False)) or stats.get("return_status") == "Solved_To_Acceptable_Level"
            accepted = bool(ok and e.stable)
            attempts.append({"mu_init": float(mu), "theta_max_fact": float(tmf),
                             "status": str(stats.get("return_status", "")),
                             "iterations": int(stats.get("iter_count", 0)), "accepted": accepted})
            if accepted:
                return out, stats, attempts
            if e.stable and (best is None or e.J < best[0]):
                best = (e.J, out, stats)
    if best is not None and best[0] <= evaluate(problem, nlp.x0[:k], 0).J:
        _, out, stats = best
    else:  # every end point was unstable or worse than the start: keep the (feasible) start
        out = {"x": nlp.x0.copy(), "lam_g": np.zeros(int(nlp.g.numel()))}
        stats = {"return_status": attempts[-1]["status"] if attempts else ""}
    stats = dict(stats, success=False)
    return out, stats, attempts


def extract(nlp: FullSpaceNLP, solution: dict, stats: dict, attempts: list[dict]) -> FullSpaceResult:
    """The result of a run: ``theta``, the certificate's margin, ``t`` and the multiplier ``Z``.

    Parameters
    ----------
    nlp : FullSpaceNLP
        The NLP that was solved.
    solution : dict
        ``x`` and ``lam_g`` of the run kept (from :func:`run_ipopt`).
    stats : dict
        IPOPT's statistics of that run.
    attempts : list of dict
        Every run, as :func:`run_ipopt` lists them.

    Returns
    -------
    FullSpaceResult
        ``margin_ratio`` is ``lambda_min`` of the stability certificate over its floor ``eps``;
        ``t`` and ``multiplier`` are set for ``lambda_max`` only.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.full_space import build_nlp, extract, run_ipopt
    >>> # x' = x + u, u = theta x, cost int x^2 + u^2: optimum theta = -1 - sqrt(2).
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> nlp = build_nlp(prob, np.array([-2.0]))
    >>> result = extract(nlp, *run_ipopt(nlp, prob))
    >>> result.success, round(float(result.theta[0]), 8), result.margin_ratio > 1.0
    (True, -2.41421356, True)
    """
    n, k, nt = nlp.n, nlp.k, nlp.nt
    idx = np.tril_indices(n)
    xopt = solution["x"]
    # lambda_min(X)/eps of the certificate (always the first factor after theta).
    Gs = np.zeros((n, n))
    Gs[idx] = xopt[k:k + nt]
    margin_ratio = float(np.linalg.eigvalsh(Gs @ Gs.T + nlp.eps * np.eye(n))[0] / nlp.eps)
    tval = None
    Z = None
    if nlp.t_index is not None and nlp.epi_start is not None:
        tval = float(xopt[nlp.t_index]) * nlp.lam0
        lg = solution["lam_g"][nlp.epi_start:nlp.epi_start + nt]
        Z = np.zeros((n, n))
        Z[idx] = lg
        # vech holds each off-diagonal pair once: the symmetric multiplier splits it in two;
        # CasADi's Lagrangian is f + lam' g, so the multiplier of t I - ... = C C' is -lam.
        Z = -(Z + Z.T) / 2.0
    return FullSpaceResult(
        theta=xopt[:k].copy(),
        t=tval,
        iterations=int(sum(a["iterations"] for a in attempts)),
        success=bool(stats.get("success", False)),
        status=str(stats.get("return_status", "")),
        margin_ratio=margin_ratio,
        multiplier=Z,
        n_variables=int(nlp.x.numel()),
        n_constraints=int(nlp.g.numel()),
        attempts=tuple(attempts),
    )


def solve_full_space(
    problem: LQProblem,
    theta0: np.ndarray,
    *,
    criterion: str = "trace",
    lambda_scale: np.ndarray | None = None,
    tol: float = 1e-14,
    max_iter: int = 500,
    mu_init: tuple = (1e-5, 1e-1),
    theta_max_fact: tuple = (THETA_MAX_FACT, THETA_MAX_FACT_RETRY),
    verbose: bool = False,
    newton_fallback: bool = True,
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
        Per attempt.
    mu_init : tuple of float
        IPOPT's initial barrier parameter, one attempt per value until one succeeds with a
        stabilizing gain. The start is feasible (exact ``P``, ``M`` for ``theta0``), so a
        small value (a warm start) avoids first pushing the iterates into the interior of the
        factor bounds and back: from the projected LQR gain on 450 random problems, 1e-5
        solved 426 in 23 iterations on average, IPOPT's default 0.1 solved 411 in 39. The
        failures differ, so the default retries with 0.1.
    theta_max_fact : tuple of float
        IPOPT's filter bound factor, outer loop of the attempts (see the module docstring).
    verbose : bool
        Print IPOPT's iteration log.
    newton_fallback : bool
        ``trace`` only: when no attempt succeeds, finish with the reduced-space Newton
        method from the best end point (``fallback`` in the result says it ran).

    Returns
    -------
    FullSpaceResult
        ``success`` is False when no attempt succeeded at a stabilizing gain; ``theta`` is
        then the best stabilizing end point (or the start, or the Newton fallback's point),
        never a non-stabilizing gain.

    Raises
    ------
    ArgumentError
        Too many states, unknown criterion, or a non-stabilizing start.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.full_space import solve_full_space
    >>> # x' = x + u, u = theta x, cost int x^2 + u^2: optimum theta = -1 - sqrt(2).
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> r = solve_full_space(prob, np.array([-2.0]))
    >>> r.success, round(float(r.theta[0]), 8)
    (True, -2.41421356)
    """
    nlp = build_nlp(problem, theta0, criterion=criterion, lambda_scale=lambda_scale)
    solution, stats, attempts = run_ipopt(nlp, problem, tol=tol, max_iter=max_iter, mu_init=tuple(mu_init),
                                          theta_max_fact=tuple(theta_max_fact), verbose=verbose)
    result = extract(nlp, solution, stats, attempts)
    if not result.success and criterion == "trace" and newton_fallback:
        result = _newton_fallback(problem, result)
    return result


def _newton_fallback(problem: LQProblem, result: FullSpaceResult) -> FullSpaceResult:
    """When no IPOPT run succeeded: the reduced-space Newton method from IPOPT's best point.

    IPOPT stopping at its iteration limit left designs in the interior of the stable set at
    costs above what BFGS reaches from the same start (0.3 % on random plants); the reduced
    method (with its trust-region and BFGS phases) finishes from there. Said in ``status``;
    ``success`` stays False (IPOPT did not succeed).
    """
    r = newton(problem, result.theta)
    if not r.evaluation.J <= evaluate(problem, result.theta, 0).J:
        return result
    status = f"{result.status}; reduced Newton from IPOPT's best point: {r.message} ({r.iterations} iterations)"
    return replace(result, theta=r.theta, status=status, fallback=True)
