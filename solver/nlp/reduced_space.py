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

Stabilization (:func:`stabilize`): from a non-stabilizing start, minimize the barrier cost
``tr(P_s)`` of the *shifted* closed loop ``A_F - s I`` (with ``Q = R = I``, ``W = I/n``) by
the same Newton method, which is finite exactly when ``A_F - s I`` is Hurwitz; after each
minimization the shift moves half-way to the achieved spectral abscissa. The shift therefore
decreases monotonically; it stops when the gain is stabilizing with a margin, or reports that
the abscissa stalls at a nonnegative value (a structure that cannot stabilize the plant).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from mancal.nlp.lqcost import Evaluation, LQProblem, TraceCost
from mancal.errors import ArgumentError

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
    return float(np.linalg.norm(e.gradient) * max(np.linalg.norm(e.theta), 1.0) / abs(e.J))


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


def newton(
    cost,
    theta0: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 100,
    stationarity: Callable[[Evaluation], float] = default_stationarity,
    dense_limit: int = 60,
    max_backtracks: int = 60,
) -> NewtonResult:
    """Minimize ``J(theta)`` over stabilizing gains by a globalized Newton method.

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
    stationarity : callable
        Stationarity measure of an evaluation (with gradient).
    dense_limit : int
        Above this many parameters, use truncated CG with Hessian-vector products.
    max_backtracks : int

    Returns
    -------
    NewtonResult
    """
    if isinstance(cost, LQProblem):
        cost = TraceCost(cost)
    dense = cost.k <= dense_limit
    order = 2 if dense else 1
    e = cost.evaluate(theta0, order)
    if not e.stable:
        raise ArgumentError("newton: the starting gain is not stabilizing")
    n_eval = 1
    history = []
    message = "maximum number of iterations reached"
    converged = False
    it = 0
    for it in range(max_iter + 1):
        stat = stationarity(e)
        gnorm = float(np.linalg.norm(e.gradient))
        history.append({"J": e.J, "gradient_norm": gnorm, "stationarity": stat})
        if stat <= tol:
            converged = True
            message = "converged: relative stationarity below tolerance"
            break
        if it == max_iter:
            break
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
            n_eval += 1
            # Armijo with a roundoff allowance: near the optimum the predicted decrease is at
            # the level of the rounding error of J and must not block quadratic convergence.
            if trial.stable and trial.J <= e.J + 1e-4 * alpha * slope + 64 * _EPS * abs(e.J):
                accepted = trial
                break
            alpha *= 0.5 if trial.stable else 0.25
        if accepted is None:
            message = "line search failed: no stabilizing decrease along the Newton direction (roundoff level)"
            break
        history[-1]["step"] = alpha
        e_new = cost.derivatives(accepted, order)
        if np.array_equal(e_new.theta, e.theta):
            message = "step below floating-point resolution"
            e = e_new
            break
        e = e_new
    if dense and e.hessian is None:
        e = cost.derivatives(e, 2)
    return NewtonResult(
        theta=e.theta,
        evaluation=e,
        iterations=it,
        converged=converged,
        stationarity=stationarity(e),
        history=tuple(history),
        message=message,
        evaluations=n_eval,
    )


@dataclass(frozen=True)
class StabilizationResult:
    """Outcome of :func:`stabilize`.

    Attributes
    ----------
    theta : ndarray, shape (k,)
        Stabilizing when ``success``; otherwise the gain with the lowest abscissa reached.
    success : bool
    abscissa : float
        Spectral abscissa of ``A + B F(theta)`` (problem's time unit).
    shifts : tuple of float
        The shifts ``s`` used, decreasing.
    iterations : int
        Newton iterations spent, all shifts together.
    message : str
    """

    theta: np.ndarray
    success: bool
    abscissa: float
    shifts: tuple
    iterations: int
    message: str


def stabilize(problem: LQProblem, theta0: np.ndarray, *, margin: float = 0.05, max_outer: int = 80) -> StabilizationResult:
    """Find a stabilizing gain in the structure by shifted barrier minimization.

    Parameters
    ----------
    problem : LQProblem
        Ideally scaled (:func:`mancal.nlp.lqcost.scale_problem`), so that eigenvalues are O(1).
    theta0 : ndarray, shape (k,)
    margin : float
        Stop once the spectral abscissa is below ``-margin``; a stall at a negative abscissa
        is also a success.
    max_outer : int
        Maximum number of shifts.

    Returns
    -------
    StabilizationResult
    """
    n = problem.n
    theta = np.asarray(theta0, dtype=float)
    alpha = TraceCost(problem).evaluate(theta, 0).abscissa
    if not np.isfinite(alpha):
        raise ArgumentError("stabilize: the initial gain gives a non-finite closed loop")
    if alpha < 0.0:
        return StabilizationResult(theta, True, alpha, (), 0, "initial gain already stabilizing")
    barrier = replace(problem, Q=np.eye(n), R=np.eye(problem.m), W=np.eye(n) / n)
    s = alpha + max(1.0, 0.1 * abs(alpha))
    shifts = []
    iters = 0
    for _ in range(max_outer):
        shifts.append(s)
        r = newton(barrier.shifted(s), theta, tol=1e-4, max_iter=25)
        iters += r.iterations
        theta = r.theta
        alpha = r.evaluation.abscissa + s
        if alpha < -margin:
            return StabilizationResult(theta, True, alpha, tuple(shifts), iters, "stabilizing gain found")
        gap = s - alpha
        if gap < 1e-7 * max(1.0, abs(s)):
            break
        s = alpha + 0.5 * gap
    if alpha < 0.0:
        return StabilizationResult(theta, True, alpha, tuple(shifts), iters, "stabilizing gain found (small margin)")
    return StabilizationResult(
        theta, False, alpha, tuple(shifts), iters,
        f"no stabilizing gain found in the structure: the spectral abscissa stalls at {alpha:.6g} "
        "(scaled time units); the structure may have a fixed unstable mode",
    )
