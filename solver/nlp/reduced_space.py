"""Reduced-space structured LQ: a Newton method on ``theta`` that never leaves the stable set.

Only the gain parameters ``theta`` are unknowns; ``P`` and ``L`` are eliminated by Lyapunov
solves (:mod:`mancal.nlp.lqcost`, one real Schur form per point). Exact gradient (adjoint) and
exact Hessian (second-order adjoint, two Lyapunov solves per parameter) are available, so a
Newton method converges quadratically near a minimum.

Why a Newton method with a stability-checking line search rather than IPOPT on a
``casadi.Callback``: the cost is defined (and finite) only on the open set of stabilizing
gains and tends to infinity at its boundary, so the natural globalization is a backtracking
line search that rejects any trial point whose closed loop is not Hurwitz (read off the Schur
form computed for ``J`` anyway). IPOPT has no notion of this domain: it treats the boundary as
failed evaluations, restores feasibility with its own heuristics and, through a Python
callback, pays a function-call and copy overhead per evaluation that is comparable to a
Lyapunov solve at the prototype's size. The Newton iteration reuses the Schur form of the
accepted trial point for the next gradient and Hessian, so a full step costs one Schur form
and ``2 + 2k`` triangular Sylvester solves. Where the Hessian is not positive definite (far
from a minimum, or singular for a rank-one ``W = x0 x0'``) the step uses the absolute values
of its eigenvalues, floored at ``1e-8`` of the largest ("saddle-free" Newton), which is
still a descent direction; for many parameters (``k > dense_limit``) a truncated conjugate
gradient with Hessian-vector products replaces the dense Hessian.

When that line search stalls or creeps (negative curvature, a nearly singular Hessian, the
stability boundary near), :func:`newton` continues with a trust-region Newton phase and a BFGS
phase before it reports "not converged"; what they gain is kept only beyond the estimated
rounding error of ``J`` (:func:`mancal.nlp.lqcost.cost_error`).

Stabilization (:func:`stabilize`): from a non-stabilizing start, minimize the barrier cost
``tr(P_s)`` of the *shifted* closed loop ``A_F - s I`` (with ``Q = R = I``, ``W = I/n``) by
the same Newton method, which is finite exactly when ``A_F - s I`` is Hurwitz; after each
minimization the shift moves half-way to the achieved spectral abscissa. Where that
homotopy stalls at a nonnegative abscissa, a second one (BFGS on the spectral abscissa
itself), a sampling stage and further starts follow before the structure is declared unable
to stabilize; the message then names every attempt.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
import scipy.optimize

from mancal.errors import ArgumentError
from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.nlp.lqcost import Evaluation, LQProblem, TraceCost, evaluate

__all__ = ["NewtonResult", "StabilizationResult", "newton", "stabilize", "default_stationarity"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    theta : ndarray, shape (k,)
    evaluation : Evaluation
        At ``theta``, with gradient (and Hessian when ``k <= dense_limit``).
    iterations : int
    converged : bool
        ``stationarity <= tol``.
    stationarity : float
    history : tuple of dict
        Per iteration: ``J``, ``gradient_norm``, ``stationarity``, ``step`` (alpha).
    message : str
    evaluations : int
        Cost evaluations (Schur forms) spent.
    """

    theta: np.ndarray
    evaluation: Evaluation
    iterations: int
    converged: bool
    stationarity: float
    history: tuple
    message: str
    evaluations: int


def default_stationarity(e: Evaluation) -> float:
    """``||g|| max(||theta||, 1) / J``."""
    return float(np.linalg.norm(e.gradient) * max(float(np.linalg.norm(e.theta)), 1.0) / abs(e.J))


def _newton_direction(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, bool]:
    lam, V = np.linalg.eigh(H)
    top = float(np.max(np.abs(lam))) if lam.size else 0.0
    if top == 0.0 or not np.all(np.isfinite(lam)):
        return -g, False
    pure = bool(lam[0] > 1e-12 * top)
    lam_mod = lam if pure else np.maximum(np.abs(lam), 1e-8 * top)
    return -(V @ ((V.T @ g) / lam_mod)), pure


def _cg_direction(cost, e: Evaluation, max_cg: int) -> np.ndarray:
    """Truncated CG on ``H d = -g`` (Hessian-vector products); stops at negative curvature."""
    g = e.gradient
    gn = float(np.linalg.norm(g))
    tol = min(0.5, np.sqrt(gn)) * gn
    d = np.zeros_like(g)
    r = -g.copy()
    p = r.copy()
    rr = float(r @ r)
    for _ in range(max_cg):
        Hp = cost.hessian_vector(e, p)
        curv = float(p @ Hp)
        if curv <= 0.0:
            return -g if not d.any() else d
        a = rr / curv
        d = d + a * p
        r = r - a * Hp
        rr_new = float(r @ r)
        if np.sqrt(rr_new) <= tol:
            break
        p = r + (rr_new / rr) * p
        rr = rr_new
    return d


@dataclass
class _Run:
    """State shared by the phases of :func:`newton`."""

    cost: Any
    order: int
    tol: float
    stationarity: Callable[[Evaluation], float]
    e: Evaluation
    history: list
    evaluations: int = 1
    iterations: int = 0

    def record(self) -> float:
        stat = self.stationarity(self.e)
        self.history.append({"J": self.e.J, "gradient_norm": float(np.linalg.norm(self.e.gradient)),
                             "stationarity": stat})
        return stat


def _line_search_phase(run: _Run, max_iter: int, dense: bool, max_backtracks: int) -> tuple[bool, str]:
    """Saddle-free Newton (or truncated CG) with a stability-checking Armijo backtracking."""
    cost, message = run.cost, "maximum number of iterations reached"
    for it in range(max_iter + 1):
        stat = run.record()
        if stat <= run.tol:
            return True, "converged: relative stationarity below tolerance"
        if it == max_iter:
            break
        e = run.e
        gnorm = float(np.linalg.norm(e.gradient))
        if dense:
            d, _ = _newton_direction(e.hessian, e.gradient)
        else:
            d = _cg_direction(cost, e, max_cg=min(cost.k, 200))
        slope = float(e.gradient @ d)
        if not slope < 0.0:
            d = -e.gradient
            slope = -gnorm**2
        alpha = 1.0
        accepted = None
        for _ in range(max_backtracks):
            trial = cost.evaluate(e.theta + alpha * d, 0)
            run.evaluations += 1
            # Armijo with a roundoff allowance: near the optimum the predicted decrease is at
            # the level of the rounding error of J and must not block quadratic convergence.
            if trial.stable and trial.J <= e.J + 1e-4 * alpha * slope + 64 * _EPS * abs(e.J):
                accepted = trial
                break
            alpha *= 0.5 if trial.stable else 0.25
        if accepted is None:
            return False, "line search failed: no stabilizing decrease along the Newton direction (roundoff level)"
        run.history[-1]["step"] = alpha
        run.iterations += 1
        e_new = cost.derivatives(accepted, run.order)
        if np.array_equal(e_new.theta, e.theta):
            run.e = e_new
            return False, "step below floating-point resolution"
        run.e = e_new
    return False, message


def _trust_region_step(H: np.ndarray, g: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """Minimizer of ``g'd + d'Hd/2`` over ``||d|| <= radius`` (eigenbasis; Moré-Sorensen).

    Returns the step and the predicted decrease ``-(g'd + d'Hd/2) >= 0``.
    """
    lam, V = np.linalg.eigh(H)
    gt = V.T @ g
    lo = max(0.0, -float(lam[0]))

    def step(mu: float) -> np.ndarray:
        return -gt / (lam + mu)

    if lam[0] > 0:
        dt = step(0.0)
        if np.linalg.norm(dt) <= radius:
            d = V @ dt
            return d, float(-(g @ d + 0.5 * d @ (H @ d)))
    # ||d(mu)|| decreases in mu on (lo, inf): bisection in log scale for ||d(mu)|| = radius.
    top = max(float(np.abs(lam).max()), 1e-300)
    hi = lo + max(float(np.linalg.norm(g)) / radius, top) + top
    base = lo + 1e-14 * top
    if np.linalg.norm(step(base)) < radius:
        # Hard case: the gradient has (almost) no component along the lowest eigenvector;
        # move along it to the boundary.
        dt = step(base)
        rest = radius**2 - float(dt @ dt)
        dt = dt.copy()
        dt[0] += np.sqrt(max(rest, 0.0)) * (-1.0 if gt[0] > 0 else 1.0)
    else:
        a, b = base, hi
        for _ in range(100):
            mid = 0.5 * (a + b) if b / max(a, 1e-300) < 4.0 else np.sqrt(max(a, 1e-300) * b)
            if np.linalg.norm(step(mid)) > radius:
                a = mid
            else:
                b = mid
            if b - a <= 1e-12 * b:
                break
        dt = step(b)
    d = V @ dt
    return d, float(-(g @ d + 0.5 * d @ (H @ d)))


def _trust_region_phase(run: _Run, max_iter: int) -> tuple[bool, str]:
    """Trust-region Newton with the exact Hessian: exploits negative curvature, never leaves
    the stable set (an unstable trial is a rejected step)."""
    cost = run.cost
    e = cost.derivatives(run.e, 2)
    run.e = e
    radius = max(1.0, float(np.linalg.norm(e.theta)))
    message = "maximum number of iterations reached (trust region)"
    for _ in range(max_iter):
        e = run.e
        d, pred = _trust_region_step(e.hessian, e.gradient, radius)
        dn = float(np.linalg.norm(d))
        if not dn > 4 * _EPS * max(1.0, float(np.linalg.norm(e.theta))):
            return False, "trust region below floating-point resolution"
        trial = cost.evaluate(e.theta + d, 0)
        run.evaluations += 1
        actual = e.J - trial.J if trial.stable else -np.inf
        roundoff = 64 * _EPS * abs(e.J)
        rho = actual / pred if pred > 0 else (1.0 if actual >= -roundoff else -np.inf)
        if rho < 0.25:
            radius = 0.25 * dn
        elif rho > 0.75 and dn >= 0.99 * radius:
            radius = 2.0 * radius
        if trial.stable and (rho > 1e-4 or (pred <= roundoff and actual >= -roundoff)):
            run.e = cost.derivatives(trial, 2)
            run.iterations += 1
            if run.record() <= run.tol:
                return True, "converged: relative stationarity below tolerance"
    return False, message


def _bfgs_phase(run: _Run, max_iter: int) -> tuple[bool, str]:
    """BFGS (SciPy) on ``J``, infinite outside the stable set; keeps the best point seen."""
    cost = run.cost
    J0 = float(run.e.J)
    best = [run.e]

    def fun(th: np.ndarray) -> tuple[float, np.ndarray]:
        e = cost.evaluate(th, 1)
        run.evaluations += 1
        if not e.stable:
            return 1e300, np.zeros_like(th)
        if e.J < best[0].J:
            best[0] = e
        if run.stationarity(e) <= run.tol:
            raise StopIteration
        return e.J / J0, e.gradient / J0

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = scipy.optimize.minimize(fun, np.asarray(run.e.theta, float), jac=True, method="BFGS",
                                        options={"maxiter": int(max_iter), "gtol": 0.0})
        run.iterations += int(r.nit)
    except StopIteration:
        pass
    run.e = cost.derivatives(best[0], run.order)
    converged = run.record() <= run.tol
    return converged, ("converged: relative stationarity below tolerance" if converged
                       else "BFGS stopped (line search at the roundoff level of J)")


def newton(
    cost: Any,
    theta0: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 100,
    stationarity: Callable[[Evaluation], float] = default_stationarity,
    dense_limit: int = 60,
    max_backtracks: int = 60,
    fallback: bool = True,
    max_total: int | None = None,
) -> NewtonResult:
    """Minimize ``J(theta)`` over stabilizing gains by a globalized Newton method.

    Phases, each from where the previous one ended and only while not converged:

    1. saddle-free Newton with a stability-checking Armijo line search (quadratic
       convergence near a minimum; this is where almost every problem ends);
    2. trust-region Newton with the exact Hessian (dense case): where the line search
       creeps or stalls -- negative curvature, a nearly singular Hessian, the stability
       boundary close -- it follows negative curvature and adapts its step;
    3. BFGS on ``J`` (infinite outside the stable set), then phase 1 again from its point.

    On random problems the line-search Newton alone stalled far above the cost that a plain
    BFGS reached from the same gain (``x0`` criterion: 34x on one plant, 4x on several);
    the fallback phases reach the lower cost (see ``tests/test_numerics_random.py``).

    Parameters
    ----------
    cost : LQProblem or cost model
        An :class:`LQProblem` (minimize ``tr(P W)``) or any object with ``k``,
        ``evaluate(theta, order)``, ``derivatives(evaluation, order)`` and
        ``hessian_vector(evaluation, v)`` returning :class:`Evaluation` objects (e.g.
        :class:`mancal.nlp.lambda_max.LambdaMaxCost`).
    theta0 : ndarray, shape (k,)
        Must be stabilizing.
    tol : float
        Stop when ``stationarity(evaluation) <= tol``.
    max_iter : int
        Iterations per phase.
    stationarity : callable
        Stationarity measure of an evaluation (with gradient).
    dense_limit : int
        Above this many parameters, use truncated CG with Hessian-vector products (and no
        trust-region phase).
    max_backtracks : int
    fallback : bool
        Run phases 2 and 3 when phase 1 does not converge (default True).
    max_total : int, optional
        Limit on the iterations of all phases together (a phase gets what the earlier ones
        left; none runs once it is spent); default: only ``max_iter`` per phase.

    Returns
    -------
    NewtonResult
        ``iterations`` over all phases; the message names the phases that ran.

    Raises
    ------
    ArgumentError
        The start is not stabilizing.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.reduced_space import newton
    >>> # x' = x + u, u = theta x, J = int x^2 + u^2 from x0 = 1: optimum theta = -1 - sqrt(2).
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> r = newton(prob, np.array([-2.0]))
    >>> r.converged, round(float(r.theta[0]), 10)
    (True, -2.4142135624)
    """
    if isinstance(cost, LQProblem):
        cost = TraceCost(cost)
    dense = cost.k <= dense_limit
    order = 2 if dense else 1
    e = cost.evaluate(theta0, order)
    if not e.stable:
        raise ArgumentError("newton: the starting gain is not stabilizing")
    run = _Run(cost=cost, order=order, tol=float(tol), stationarity=stationarity, e=e, history=[])

    def left(n: int) -> int:
        # What a phase may use: its own limit, within what the earlier phases left of max_total.
        return int(n) if max_total is None else min(int(n), max(0, int(max_total) - run.iterations))

    converged, message = _line_search_phase(run, left(max_iter), dense, max_backtracks)
    # The fallback phases need the noise level of J: on an ill-conditioned loop
    # (||A_F|| ~ 1e7) a "decrease" below the rounding error of J is noise, and BFGS will
    # happily descend into it (seen: a full-structure design whose true cost went up by
    # 5e-7 while its computed cost went down). Only cost models that estimate their error
    # (TraceCost) get the fallbacks; the others keep the first phase's result.
    noise_of = getattr(cost, "cost_error", None)
    if not converged and fallback and noise_of is not None:
        first = run.e
        noise = float(noise_of(first))
        # The phases run even at a tiny predicted Newton decrease: a flat valley (x0 criterion)
        # hid a decrease of 5e-5 relative behind a prediction of 1e-10. What they gain is
        # kept only beyond the rounding error of J.
        notes = []
        if dense and left(max_iter) > 0:
            converged, tr_message = _trust_region_phase(run, left(max_iter))
            notes.append(f"trust-region phase ({tr_message})")
            if run.order == 1:
                run.e = cost.derivatives(run.e, 1)
        if not converged and left(max(50, 20 * cost.k)) > 0:
            converged, bfgs_message = _bfgs_phase(run, left(max(50, 20 * cost.k)))
            notes.append(f"BFGS phase ({bfgs_message})")
            if not converged and left(max_iter) > 0:
                converged, message2 = _line_search_phase(run, left(max_iter), dense, max_backtracks)
                notes.append(f"Newton again ({message2})")
        if not converged and max_total is not None and left(1) == 0:
            notes.append(f"the iteration limit of {max_total} over all phases is spent")
        gain = first.J - run.e.J
        if not converged and gain <= 2.0 * (noise + float(noise_of(run.e))):
            # No decrease beyond the rounding error of J: keep the first phase's point.
            notes.append(f"no decrease beyond the cost's rounding error ({noise:.2e}): the first phase's "
                         "point is kept")
            run.e = first
        else:
            notes.append(f"cost {first.J:.10g} -> {run.e.J:.10g}")
        if converged:
            message = ("converged: relative stationarity below tolerance after a first Newton phase that "
                       "did not converge (" + message + "); then " + ", ".join(notes))
        else:
            message += "; then " + ", ".join(notes)
    e = run.e
    if dense and e.hessian is None:
        e = cost.derivatives(e, 2)
    return NewtonResult(
        theta=e.theta,
        evaluation=e,
        iterations=run.iterations,
        converged=converged,
        stationarity=stationarity(e),
        history=tuple(run.history),
        message=message,
        evaluations=run.evaluations,
    )


@dataclass(frozen=True)
class StabilizationResult:
    """Outcome of :func:`stabilize`.

    Attributes
    ----------
    theta : ndarray, shape (k,)
        Stabilizing when ``success``; otherwise the gain with the lowest abscissa reached.
    success : bool
        ``A + B F(theta)`` is Hurwitz (:func:`mancal.linalg.stability.is_hurwitz`).
    abscissa : float
        Spectral abscissa of ``A + B F(theta)`` (problem's time unit).
    shifts : tuple of float
        The shifts ``s`` of every shifted-barrier run, in the order used (empty when the
        start was already stabilizing).
    iterations : int
        Newton (and abscissa-descent) iterations spent, all attempts together.
    message : str
    attempts : tuple of dict
        One per attempt: ``method`` (``"shifted barrier"`` or ``"abscissa descent"``),
        ``start`` (where it started), ``abscissa`` (lowest reached), ``iterations``,
        ``success``.
    """

    theta: np.ndarray
    success: bool
    abscissa: float
    shifts: tuple
    iterations: int
    message: str
    attempts: tuple = ()


def _abscissa(problem: LQProblem, theta: np.ndarray) -> tuple[float, bool]:
    """Spectral abscissa of ``A + B F(theta)`` and whether it is Hurwitz (the one definition)."""
    e = evaluate(problem, theta, 0)
    return float(e.abscissa), bool(e.stable)


def _shifted_barrier(problem: LQProblem, theta: np.ndarray, margin: float, max_outer: int,
                     shifts: list) -> tuple[np.ndarray, float, int]:
    """The shifted-barrier homotopy from ``theta``: returns the end point, its abscissa, iterations.

    Minimizes ``tr(P_s)`` of ``A_F - s I`` (``Q = R = I``, ``W = I/n``), finite exactly when
    ``A_F - s I`` is Hurwitz; after each minimization the shift moves half-way to the
    abscissa reached, so it decreases monotonically, until the gain stabilizes with
    ``margin`` or the abscissa stalls.
    """
    n = problem.n
    barrier = replace(problem, Q=np.eye(n), R=np.eye(problem.m), W=np.eye(n) / n)
    alpha, _ = _abscissa(problem, theta)
    iters = 0
    history = [alpha]
    gap = max(1.0, 0.1 * abs(alpha))
    for _ in range(max_outer):
        # The shifted loop must be Hurwitz at the start of the minimization *by the package's
        # definition*, whose margin grows with ||A_F||: widen the gap until it is.
        s = alpha + gap
        for _ in range(60):
            if evaluate(barrier.shifted(s), theta, 0).stable:
                break
            gap *= 2.0
            s = alpha + gap
        else:
            break
        shifts.append(s)
        r = newton(barrier.shifted(s), theta, tol=1e-4, max_iter=25, fallback=False)
        iters += r.iterations
        theta = r.theta
        alpha_new, stable = _abscissa(problem, theta)
        alpha = alpha_new
        history.append(alpha)
        if stable and alpha < -margin:
            break
        gap = 0.5 * (s - alpha)
        if gap < 0.5e-7 * max(1.0, abs(s)):
            break  # stalled: the abscissa no longer follows the shift
        if len(history) > 4 * STALL_WINDOW and alpha > 0.0:
            # Creeping: at twice the rate of the last STALL_WINDOW shifts the abscissa would
            # not reach zero within the shifts left (seen: 3.5e-5 per shift at 0.048). Only
            # in the second half of the budget: a creep can speed up (one run crept for 70
            # shifts before it stabilized).
            rate = (history[-STALL_WINDOW - 1] - alpha) / STALL_WINDOW
            if alpha - 2.0 * rate * (max_outer - len(history) + 1) > 0.0:
                break
    return theta, alpha, iters


def _abscissa_gradient(problem: LQProblem, theta: np.ndarray) -> tuple[float, np.ndarray]:
    """Spectral abscissa and its gradient (that of the rightmost eigenvalue's real part)."""
    AF = problem.A + problem.B @ problem.gain(theta)
    if not np.all(np.isfinite(AF)):
        return float("inf"), np.zeros(problem.k)
    lam, V = np.linalg.eig(AF)
    j = int(np.argmax(lam.real))
    v = V[:, j]
    # Left eigenvector from the inverse of the (complex) eigenvector matrix; d lambda =
    # w^H (dA) v / (w^H v), with dA_k = B E_k.
    try:
        w = np.linalg.solve(V.conj().T, np.eye(len(lam))[:, j])
    except np.linalg.LinAlgError:
        return float(lam[j].real), np.zeros(problem.k)
    denom = np.vdot(w, v)
    if denom == 0 or not np.isfinite(denom):
        return float(lam[j].real), np.zeros(problem.k)
    Bv = problem.B.T @ w.conj()  # (m,): w^H B
    g = np.einsum("m,kmn,n->k", Bv, problem.basis, v) / denom
    return float(lam[j].real), np.asarray(g.real, dtype=float)


def _abscissa_descent(problem: LQProblem, theta: np.ndarray, margin: float,
                      max_iter: int = 200) -> tuple[np.ndarray, float, int]:
    """A second homotopy: BFGS on the spectral abscissa itself (nonsmooth where eigenvalues
    of largest real part collide, where BFGS still makes progress in practice -- Lewis and
    Overton, Math. Program. 2013). Stops as soon as the gain stabilizes with ``margin``."""
    best_alpha = float("inf")
    best_theta = np.asarray(theta, dtype=float)
    calls = 0

    def fun(th: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal best_alpha, best_theta, calls
        calls += 1
        a, g = _abscissa_gradient(problem, th)
        if a < best_alpha:
            best_alpha, best_theta = a, np.array(th, dtype=float)
        if best_alpha < -margin:
            raise StopIteration
        return a, g

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            scipy.optimize.minimize(fun, np.asarray(theta, dtype=float), jac=True, method="BFGS",
                                    options={"maxiter": int(max_iter), "gtol": 1e-12})
    except StopIteration:
        pass  # stabilizing with the margin: done
    alpha, _ = _abscissa(problem, best_theta)
    return best_theta, alpha, calls


def _sample(problem: LQProblem, theta: np.ndarray, rng: np.random.Generator,
            per_cloud: int) -> tuple[np.ndarray, float, bool]:
    """Random points around zero and ``theta`` (radii :data:`STABILIZE_SAMPLE_RADII`), batched.

    Returns a stabilizing point of least abscissa if there is one, else the point of least
    abscissa, with its abscissa and whether it is stabilizing. A small island of stabilizing
    gains (seen: k = 2, where neither homotopy found it) is hit by sampling where paths miss it.
    """
    k = problem.k
    best_alpha, best_theta = np.inf, np.asarray(theta, dtype=float)
    for radius in STABILIZE_SAMPLE_RADII:
        for center in (np.zeros(k), np.asarray(theta, dtype=float)):
            pts = center + radius * rng.standard_normal((per_cloud, k))
            AF = problem.A[None] + problem.B[None] @ (problem.offset[None] + np.tensordot(pts, problem.basis, axes=1))
            finite = np.all(np.isfinite(AF), axis=(-2, -1))
            if not finite.any():
                continue
            pts, AF = pts[finite], AF[finite]
            alpha = np.linalg.eigvals(AF).real.max(axis=-1)
            ok = abscissa_is_hurwitz(alpha, AF)
            if np.any(ok):
                j = int(np.flatnonzero(ok)[np.argmin(alpha[ok])])
                return pts[j], float(alpha[j]), True
            j = int(np.argmin(alpha))
            if alpha[j] < best_alpha:
                best_alpha, best_theta = float(alpha[j]), pts[j]
    return best_theta, best_alpha, False


def _descent_then_barrier(problem: LQProblem, theta: np.ndarray, margin: float,
                          shifts: list) -> tuple[np.ndarray, float, int]:
    """Abscissa descent, then the shifted barrier from where it ended (for a margin, or past
    a stall of the descent at a nonsmooth point)."""
    point, alpha, used = _abscissa_descent(problem, theta, margin)
    if not (_abscissa(problem, point)[1] and alpha < -margin):
        point, alpha, more = _shifted_barrier(problem, point, margin, SECONDARY_MAX_OUTER, shifts)
        used += more
    return point, alpha, used


#: Window (in shifts) of the creep test of a shifted-barrier run: it stops when, at the rate
#: of decrease over the window, its abscissa would not reach zero within the shifts left.
STALL_WINDOW = 10
#: Shifts allowed to the barrier runs that follow an abscissa descent.
SECONDARY_MAX_OUTER = 80
#: Radii (normalized parameters) and points per radius and centre of the sampling stage.
STABILIZE_SAMPLE_RADII = (0.3, 1.0, 3.0, 10.0, 30.0)
STABILIZE_SAMPLES = 256
#: Random starts (after the given start and zero) of :func:`stabilize`, and their radii in
#: the normalized parameters of the scaled problem.
STABILIZE_RANDOM_STARTS = 6
STABILIZE_RADII = (1.0, 3.0, 0.3, 10.0)


def stabilize(problem: LQProblem, theta0: np.ndarray, *, margin: float = 0.05, max_outer: int = 80,
              random_starts: int = STABILIZE_RANDOM_STARTS, seed: int = 0) -> StabilizationResult:
    """Find a stabilizing gain in the structure: two homotopies, several starts.

    Attempts, in order, until one gives a Hurwitz closed loop
    (:func:`mancal.linalg.stability.is_hurwitz`):

    1. the shifted-barrier homotopy from ``theta0`` (minimize ``tr(P_s)`` of the shifted
       loop ``A_F - s I``, moving the shift towards the abscissa reached);
    2. the abscissa-descent homotopy from ``theta0`` (BFGS on the spectral abscissa), then
       the shifted barrier from where it ended;
    3. sampling: 2560 random points around zero and ``theta0`` (radii 0.3 to 30); a
       stabilizing one ends the search, else the best is a start for step 2;
    4. step 2 from zero parameters and from ``random_starts`` random points
       (``numpy.random.default_rng(seed)``, radii :data:`STABILIZE_RADII`, around zero and
       around ``theta0`` alternately).

    The first homotopy can stall at a local minimum of the abscissa that is not negative
    (seen on random plants where another start stabilizes); the second follows a different
    path from the same start. A failure names every attempt and the lowest abscissa reached.

    Parameters
    ----------
    problem : LQProblem
        Ideally scaled (:func:`mancal.nlp.lqcost.scale_problem`), so that eigenvalues are O(1).
    theta0 : ndarray, shape (k,)
    margin : float
        Stop once the spectral abscissa is below ``-margin``; a stall at a negative abscissa
        is also a success.
    max_outer : int
        Maximum number of shifts per shifted-barrier run.
    random_starts : int
        Random starts after ``theta0`` and zero.
    seed : int
        Seed of the random starts (the result is reproducible).

    Returns
    -------
    StabilizationResult
        Never ``success`` with a non-Hurwitz gain.

    Raises
    ------
    ArgumentError
        ``theta0`` gives a non-finite closed loop.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> from mancal.nlp.reduced_space import stabilize
    >>> # x' = x + u with u = theta x: stabilizing for theta < -1.
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> r = stabilize(prob, np.array([0.0]))
    >>> r.success, bool(r.theta[0] < -1.0)
    (True, True)
    """
    theta = np.asarray(theta0, dtype=float)
    alpha0, stable0 = _abscissa(problem, theta)
    if not np.isfinite(alpha0):
        raise ArgumentError("stabilize: the initial gain gives a non-finite closed loop")
    if stable0:
        return StabilizationResult(theta, True, alpha0, (), 0, "initial gain already stabilizing")
    rng = np.random.default_rng(seed)
    k = problem.k
    starts: list[tuple[str, np.ndarray]] = [("the given start", theta), ("zero parameters", np.zeros(k))]
    for i in range(int(random_starts)):
        radius = STABILIZE_RADII[i % len(STABILIZE_RADII)]
        center, where = (np.zeros(k), "zero") if i % 2 == 0 else (theta, "the given start")
        starts.append((f"a random start (radius {radius:g} around {where})", center + radius * rng.standard_normal(k)))
    shifts: list = []
    attempts: list[dict] = []
    iterations = 0
    best_alpha, best_theta = alpha0, theta
    for label, start in starts:
        if label == "zero parameters":
            # Between the paths from the given start and the other starts: sampling.
            point, alpha, stable = _sample(problem, theta, rng, STABILIZE_SAMPLES)
            n_samples = 2 * len(STABILIZE_SAMPLE_RADII) * STABILIZE_SAMPLES
            attempts.append({"method": "sampling", "start": f"{n_samples} random points", "abscissa": float(alpha),
                             "iterations": 0, "success": bool(stable)})
            if stable:
                return StabilizationResult(point, True, float(alpha), tuple(shifts), iterations,
                                           f"stabilizing gain found (sampling {n_samples} random points, after "
                                           f"{len(attempts) - 1} unsuccessful attempt(s))", tuple(attempts))
            if alpha < best_alpha:
                best_alpha, best_theta = alpha, point
            starts_after = [("the best sampled point", point)]
        else:
            starts_after = []
        for label2, start2 in starts_after:
            for_attempt = _descent_then_barrier(problem, start2, margin, shifts)
            iterations += for_attempt[2]
            a2, st2 = _abscissa(problem, for_attempt[0])
            attempts.append({"method": "abscissa descent", "start": label2, "abscissa": float(a2),
                             "iterations": int(for_attempt[2]), "success": bool(st2)})
            if a2 < best_alpha:
                best_alpha, best_theta = a2, for_attempt[0]
            if st2:
                return StabilizationResult(for_attempt[0], True, float(a2), tuple(shifts), iterations,
                                           f"stabilizing gain found (abscissa descent from {label2}, after "
                                           f"{len(attempts) - 1} unsuccessful attempt(s))", tuple(attempts))
        plan = ["shifted barrier", "abscissa descent"] if label == "the given start" else ["abscissa descent"]
        for method in plan:
            point = start
            if not np.all(np.isfinite(problem.A + problem.B @ problem.gain(point))):
                continue
            if method == "shifted barrier":
                point, alpha, used = _shifted_barrier(problem, point, margin, max_outer, shifts)
            else:
                point, alpha, used = _descent_then_barrier(problem, point, margin, shifts)
            iterations += used
            alpha, stable = _abscissa(problem, point)
            attempts.append({"method": method, "start": label, "abscissa": float(alpha), "iterations": int(used),
                             "success": bool(stable)})
            if alpha < best_alpha:
                best_alpha, best_theta = alpha, point
            if stable:
                how = f"{method} from {label}"
                if len(attempts) > 1:
                    how += f", after {len(attempts) - 1} unsuccessful attempt(s)"
                text = "stabilizing gain found" if alpha < -margin else "stabilizing gain found (small margin)"
                return StabilizationResult(point, True, float(alpha), tuple(shifts), iterations, f"{text} ({how})",
                                           tuple(attempts))
    tried = "; ".join(f"{a['method']} from {a['start']}: abscissa {a['abscissa']:.4g}" for a in attempts)
    return StabilizationResult(
        best_theta, False, float(best_alpha), tuple(shifts), iterations,
        f"no stabilizing gain found in the structure after {len(attempts)} attempts ({tried}); the lowest "
        f"spectral abscissa reached is {best_alpha:.6g} (scaled time units); the structure may have a fixed "
        "unstable mode",
        tuple(attempts),
    )
