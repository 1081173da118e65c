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
still a descent direction. The dense Hessian costs ``2k`` Lyapunov solves, and with ``k``
growing like ``n`` (decentralized gains) it made each iteration ``O(n^4)``: for more than
:data:`HESSIAN_LIMIT` parameters the step is a truncated conjugate gradient on ``H d = -g``
with Hessian-vector products instead (each two triangular solves with the Schur form already
factored), which stops after far fewer than ``k`` products where the reduced Hessian is well
conditioned (7 Newton steps at ``n = 64``: 0.34 s against 2.1 s with the dense Hessian).

When that line search stalls or creeps (negative curvature, a nearly singular Hessian, the
stability boundary near), :func:`newton` continues with a trust-region Newton phase and a BFGS
phase before it reports "not converged"; what they gain is kept only beyond the estimated
rounding error of ``J`` (:func:`mancal.nlp.lqcost.cost_error`).

The search for a stabilizing start is :mod:`mancal.nlp.stabilization`.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError
from mancal.nlp.lqcost import Evaluation, LQProblem, TraceCost

__all__ = ["NewtonResult", "newton", "default_stationarity", "HESSIAN_LIMIT"]

_EPS = np.finfo(float).eps
#: Parameters up to which the line-search Newton step solves with the dense Hessian (``2k``
#: Lyapunov solves per iteration); above, truncated CG with Hessian-vector products.
HESSIAN_LIMIT = 8


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    theta : ndarray, shape (k,)
    evaluation : Evaluation
        At ``theta``, with gradient (and Hessian when ``k <= hessian_limit``).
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
    """``||g|| max(||theta||, 1) / J``, the relative stationarity of an evaluation.

    Invariant under a rescaling of the cost, and of the parameters where they are large.

    Parameters
    ----------
    e : Evaluation
        A stable evaluation with its gradient.

    Returns
    -------
    float
        Dimensionless; zero at a stationary point.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> from mancal.nlp.reduced_space import default_stationarity
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> default_stationarity(evaluate(pb, np.array([-2.0]), order=1))  # 0.375 * 2 / 1.25
    0.6
    """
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


def _within_noise(cost, e: Evaluation, trial: Evaluation, slope: float) -> bool:
    """Whether a full Newton step whose predicted decrease is below the rounding error of ``J``
    is to be taken although ``J`` did not decrease (the comparison is noise there).

    On an ill-conditioned loop (a closed-loop eigenvalue near the axis, large gains) the
    error of ``J`` (:func:`mancal.nlp.lqcost.cost_error`, seen 1e-12 relative) exceeds
    ``64 eps |J|``; the Armijo test then rejects the quadratically convergent Newton step
    and the iteration stops at a relative stationarity of 1e-9. With a positive definite
    Hessian and a predicted decrease ``-g'd/2`` under that error, the step is taken when
    ``J`` rises by no more than the error.
    """
    noise_of = getattr(cost, "cost_error", None)
    if noise_of is None:
        return False
    noise = float(noise_of(e))
    return bool(-0.5 * slope <= noise and trial.J <= e.J + 2.0 * noise)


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
        pure = False
        if dense:
            d, pure = _newton_direction(e.hessian, e.gradient)
        else:
            d = _cg_direction(cost, e, max_cg=min(cost.k, 200))
        slope = float(e.gradient @ d)
        if not slope < 0.0:
            d, pure = -e.gradient, False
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
            if alpha == 1.0 and pure and trial.stable and _within_noise(cost, e, trial, slope):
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
            import scipy.optimize  # on use: commands that never get here start without it
            r = scipy.optimize.minimize(fun, np.asarray(run.e.theta, float), jac=True, method="BFGS",
                                        options={"maxiter": int(max_iter), "gtol": 0.0})
        run.iterations += int(r.nit)
    except StopIteration:
        pass
    run.e = cost.derivatives(best[0], run.order)
    converged = run.record() <= run.tol
    return converged, ("converged: relative stationarity below tolerance" if converged
                       else "BFGS stopped (line search at the roundoff level of J)")


def _fallback_phases(run: _Run, message: str, left: Callable[[int], int], max_iter: int, dense: bool,
                     direct: bool, max_backtracks: int, max_total: int | None) -> tuple[bool, str]:
    """Trust-region and BFGS phases after a first Newton phase that did not converge.

    ``left(n)`` is what a phase may use of its own limit ``n`` within what the earlier phases
    left of ``max_total`` (the limit on all phases together, ``None``: none).

    They need the noise level of J: on an ill-conditioned loop (``||A_F|| ~ 1e7``) a
    "decrease" below the rounding error of J is noise, and BFGS will happily descend into it
    (seen: a full-structure design whose true cost went up by 5e-7 while its computed cost
    went down). Only cost models that estimate their error (TraceCost) get them.
    """
    cost = run.cost
    noise_of = cost.cost_error
    first = run.e
    noise = float(noise_of(first))
    # The phases run even at a tiny predicted Newton decrease: a flat valley (x0 criterion)
    # hid a decrease of 5e-5 relative behind a prediction of 1e-10. What they gain is
    # kept only beyond the rounding error of J.
    notes = []
    converged = False
    if dense and left(max_iter) > 0:
        converged, tr_message = _trust_region_phase(run, left(max_iter))
        notes.append(f"trust-region phase ({tr_message})")
        if run.order == 1:
            run.e = cost.derivatives(run.e, 1)
    if not converged and left(max(50, 20 * cost.k)) > 0:
        converged, bfgs_message = _bfgs_phase(run, left(max(50, 20 * cost.k)))
        notes.append(f"BFGS phase ({bfgs_message})")
        if not converged and left(max_iter) > 0:
            converged, message2 = _line_search_phase(run, left(max_iter), direct, max_backtracks)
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
    return converged, message


def newton(
    cost: Any,
    theta0: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 100,
    stationarity: Callable[[Evaluation], float] = default_stationarity,
    dense_limit: int = 60,
    hessian_limit: int | None = None,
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
    3. BFGS on ``J`` (infinite outside the stable set), then phase 1 again from its point
       (on random plants phase 1 alone stalled at up to 34x the cost BFGS reached).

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
        Above this many parameters, no trust-region phase (it needs the dense Hessian).
    hessian_limit : int, optional
        Above this many parameters (default :data:`HESSIAN_LIMIT`) the step is truncated CG
        with Hessian-vector products, not the dense Hessian.
    max_backtracks : int
        Trial steps per line search (halved, or quartered past the stability boundary).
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
    run, dense, direct = _start(cost, theta0, tol, stationarity, dense_limit, hessian_limit)

    def left(n: int) -> int:
        # What a phase may use: its own limit, within what the earlier phases left of max_total.
        return int(n) if max_total is None else min(int(n), max(0, int(max_total) - run.iterations))

    converged, message = _line_search_phase(run, left(max_iter), direct, max_backtracks)
    # The fallback phases need the noise level of J: on an ill-conditioned loop
    # (||A_F|| ~ 1e7) a "decrease" below the rounding error of J is noise, and BFGS will
    # happily descend into it (seen: a full-structure design whose true cost went up by
    # 5e-7 while its computed cost went down). Only cost models that estimate their error
    # (TraceCost) get the fallbacks; the others keep the first phase's result.
    if not converged and fallback and getattr(run.cost, "cost_error", None) is not None:
        converged, message = _fallback_phases(run, message, left, int(max_iter), dense, direct, max_backtracks,
                                              max_total)
    return _result(run, converged, message, direct)


def _start(cost: Any, theta0: np.ndarray, tol: float, stationarity: Callable[[Evaluation], float],
           dense_limit: int, hessian_limit: int | None) -> tuple[_Run, bool, bool]:
    """The state of a :func:`newton` run at ``theta0``, whether the dense Hessian is within
    ``dense_limit`` and whether steps solve with it directly (else truncated CG).

    Raises
    ------
    ArgumentError
        The start is not stabilizing.
    """
    if isinstance(cost, LQProblem):
        cost = TraceCost(cost)
    dense = cost.k <= dense_limit
    limit = HESSIAN_LIMIT if hessian_limit is None else int(hessian_limit)
    direct = cost.k <= min(limit, dense_limit)
    order = 2 if direct else 1
    e = cost.evaluate(theta0, order)
    if not e.stable:
        raise ArgumentError("newton: the starting gain is not stabilizing")
    return _Run(cost=cost, order=order, tol=float(tol), stationarity=stationarity, e=e, history=[]), dense, direct


def _result(run: _Run, converged: bool, message: str, direct: bool) -> NewtonResult:
    """The :class:`NewtonResult` at the run's last point (with its Hessian where it is dense)."""
    e = run.e
    if direct and e.hessian is None:
        e = run.cost.derivatives(e, 2)
    return NewtonResult(theta=e.theta, evaluation=e, iterations=run.iterations, converged=converged,
                        stationarity=run.stationarity(e), history=tuple(run.history), message=message,
                        evaluations=run.evaluations)
