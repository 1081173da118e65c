"""A stabilizing gain inside a structure: nonsmooth descent of the spectral abscissa, multi-start.

The structured design needs a stabilizing start: the LQ cost is finite only on the open set of
stabilizing gains. :func:`stabilize` minimizes the spectral abscissa
``alpha(theta) = max Re eig(A + B F(theta))`` until it is below ``-margin``. The abscissa is
nonsmooth (not even Lipschitz) where eigenvalues of largest real part collide -- a local
descent with gradients of one eigenvalue stalls there (BFGS on the random plants stopped at
double real eigenvalues far from the stabilizing set). The local method here is *gradient
sampling* (Burke, Lewis and Overton, SIAM J. Optim. 15, 2005): at each iterate the gradients
of ``alpha`` at a few random points of an ``eps``-ball are collected, the least-norm element of
their convex hull is the descent direction (zero at a Clarke-stationary point: then ``eps``
shrinks), and an Armijo line search takes the step. Sampling radii and steps are relative to
``||theta||`` because stabilizing sets can lie at large gains only (seen: a 3-entry mask whose
stabilizing gains all have normalized size above 1e3, in a thin cone).

Since the abscissa has many local minima, the multi-start is cheap and wide: random points
on spheres of radii ``1e-1 .. 1e5`` (normalized parameters) around zero and around the given
start, evaluated as one batched eigenvalue computation; the best point of each radius starts a
descent. The Lyapunov-based shifted-barrier homotopy (minimize ``tr(P_s)`` of the shifted loop
``A_F - s I``, the "alpha-shifted" cost) runs once, from the given start: a smooth path of a
different kind, which reaches minimizers where many eigenvalues share the largest real part.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mancal.errors import ArgumentError
from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.nlp.lqcost import LQProblem, evaluate
from mancal.nlp.reduced_space import newton

__all__ = ["StabilizationResult", "stabilize", "abscissa_gradients", "gradient_sampling", "shifted_barrier",
           "SAMPLE_RADII", "SAMPLES_PER_RADIUS", "DESCENT_STARTS"]

#: Radii (normalized parameters of the scaled problem) of the multi-start spheres.
SAMPLE_RADII = tuple(10.0 ** (e / 2) for e in range(-2, 11))
#: Random points per radius and centre (zero, the given start).
SAMPLES_PER_RADIUS = 96
#: Descents started from the best sampled points (the best point of each radius).
DESCENT_STARTS = 13
#: Gradient-sampling iterations per descent.
DESCENT_ITERATIONS = 150
#: Shifts of the shifted-barrier homotopy.
BARRIER_SHIFTS = 80
#: Window (in shifts or iterations) of the creep test of a shifted-barrier run (twice the rate)
#: or a descent (three times, second half only): it stops when, at that multiple of the rate of
#: decrease over the window, its abscissa would not reach the target within what is left.
STALL_WINDOW = 10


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
        The shifts ``s`` of the shifted-barrier run, if one ran (empty when the start was
        already stabilizing or the abscissa descents succeeded).
    iterations : int
        Descent and Newton iterations spent, all attempts together.
    message : str
    attempts : tuple of dict
        One per attempt: ``method`` (``"gradient sampling"``, ``"sampling"`` or ``"shifted
        barrier"``), ``start`` (where it started), ``abscissa`` (lowest reached),
        ``iterations``, ``success``.
    """

    theta: np.ndarray
    success: bool
    abscissa: float
    shifts: tuple
    iterations: int
    message: str
    attempts: tuple = ()


def _closed_loops(problem: LQProblem, thetas: np.ndarray) -> np.ndarray:
    """``A + B F(theta)`` for a stack of parameter vectors, shape (N, n, n)."""
    F = problem.offset[None] + np.tensordot(thetas, problem.basis, axes=1)
    return problem.A[None] + problem.B[None] @ F


def _abscissae(problem: LQProblem, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spectral abscissae (``inf`` where not finite) and the Hurwitz mask of a stack, batched."""
    AF = _closed_loops(problem, thetas)
    alpha = np.full(len(thetas), np.inf)
    finite = np.all(np.isfinite(AF), axis=(-2, -1))
    if finite.any():
        alpha[finite] = np.linalg.eigvals(AF[finite]).real.max(axis=-1)
    return alpha, abscissa_is_hurwitz(alpha, np.where(finite[:, None, None], AF, 0.0)) & finite


def abscissa_gradients(problem: LQProblem, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spectral abscissa and its gradient at a stack of parameter vectors, batched.

    The gradient is that of the real part of the rightmost eigenvalue ``lambda = w^H A_F v``
    (``w^H`` the row of ``V^-1``, so ``w^H v = 1``): ``d alpha / d theta_k = Re(w^H B E_k v)``.
    Where that eigenvalue is multiple the value is one branch's (or meaningless); gradient
    sampling only needs it at random points, where eigenvalues are simple almost surely.

    Parameters
    ----------
    problem : LQProblem
        The structured problem (its ``A``, ``B`` and gain map are used).
    thetas : ndarray, shape (N, k)
        The parameter vectors, one per row.

    Returns
    -------
    alpha : ndarray, shape (N,)
        ``inf`` where the closed loop is not finite.
    gradient : ndarray, shape (N, k)
        Zero where not finite or where the eigenvector matrix is singular.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> # x' = x + theta x: alpha = 1 + theta, gradient 1.
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> a, g = abscissa_gradients(prob, np.array([[-3.0]]))
    >>> float(a[0]), float(g[0, 0])
    (-2.0, 1.0)
    """
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    N, k = thetas.shape
    alpha, grad = np.full(N, np.inf), np.zeros((N, k))
    AF = _closed_loops(problem, thetas)
    ok = np.all(np.isfinite(AF), axis=(-2, -1))
    if not ok.any():
        return alpha, grad
    lam, V = np.linalg.eig(AF[ok])
    j = np.argmax(lam.real, axis=-1)
    rows = np.arange(len(j))
    alpha[ok] = lam.real[rows, j]
    try:
        Vi = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return alpha, grad  # a defective closed loop: no gradient (the line search copes)
    wB = Vi[rows, j, :] @ problem.B               # (N, m): w^H B
    v = V[rows, :, j]                              # (N, n)
    g = np.einsum("bm,kmn,bn->bk", wB, problem.basis, v).real
    g[~np.all(np.isfinite(g), axis=1)] = 0.0
    grad[ok] = g
    return alpha, grad


def _least_norm_in_hull(G: np.ndarray) -> np.ndarray:
    """The least-norm point of the convex hull of the rows of ``G`` (a small QP, by NNLS)."""
    scale = max(float(np.abs(G).max()), 1e-300)
    Gs = G / scale
    rho = 1e3
    M = np.vstack([Gs.T, rho * np.ones((1, len(G)))])
    b = np.zeros(M.shape[0])
    b[-1] = rho
    import scipy.optimize  # on use: commands that never get here start without it
    w, _ = scipy.optimize.nnls(M, b, maxiter=50 * len(G))
    s = float(w.sum())
    if not s > 0:
        return G[int(np.argmin(np.linalg.norm(G, axis=1)))]
    return (w / s) @ G


def gradient_sampling(problem: LQProblem, theta0: np.ndarray, *, target: float, rng: np.random.Generator,
                      max_iter: int = DESCENT_ITERATIONS, eps_rel: float = 0.1,
                      eps_min_rel: float = 1e-6) -> tuple[np.ndarray, float, int]:
    """Minimize the spectral abscissa from ``theta0`` by gradient sampling, until below ``target``.

    Parameters
    ----------
    problem : LQProblem
        The structured problem (its ``A``, ``B`` and gain map are used).
    theta0 : ndarray, shape (k,)
        The starting parameters (any finite closed loop).
    target : float
        Stop as soon as the abscissa is below this (e.g. ``-margin``).
    rng : numpy.random.Generator
        Source of the sample points (the result is reproducible for a seeded generator).
    max_iter : int
        Iterations (one batched eigendecomposition of ``2k + 1`` loops each, plus the line
        search).
    eps_rel, eps_min_rel : float
        Initial and final sampling radius, relative to ``max(||theta||, 1)``; the radius is
        divided by 10 whenever the least-norm sampled gradient is (relatively) zero or the
        line search fails.

    Returns
    -------
    theta : ndarray, shape (k,)
        The point of least abscissa visited.
    alpha : float
        Its abscissa.
    iterations : int
        Descent iterations taken.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> th, a, it = gradient_sampling(prob, np.array([0.0]), target=-0.5, rng=np.random.default_rng(0))
    >>> bool(a < -0.5 and abs(a - (1 + th[0])) < 1e-12)
    True
    """
    x = np.asarray(theta0, dtype=float).copy()
    k = x.size
    fx = float(abscissa_gradients(problem, x[None])[0][0])
    if not np.isfinite(fx):
        return x, fx, 0
    eps = eps_rel
    step = 1.0
    n_samples = max(2 * k, 2)
    it = 0
    history = [fx]
    while it < max_iter and fx >= target and eps >= eps_min_rel:
        if it >= max_iter // 2:
            # Creeping or stalled: at three times the rate of the last STALL_WINDOW iterations
            # the target is out of reach within the iterations left (the multi-start goes
            # elsewhere). Not in the first half: descents from large gains start slowly.
            rate = (history[-STALL_WINDOW - 1] - fx) / STALL_WINDOW
            if fx - 3.0 * rate * (max_iter - it) > target:
                break
        it += 1
        history.append(fx)
        size = max(float(np.linalg.norm(x)), 1.0)
        u = rng.standard_normal((n_samples, k))
        u *= (rng.uniform(size=(n_samples, 1)) ** (1.0 / k)) / np.linalg.norm(u, axis=1, keepdims=True)
        pts = np.vstack([x[None], x + eps * size * u])
        a, G = abscissa_gradients(problem, pts)
        G = G[np.isfinite(a)]
        if not len(G):
            eps *= 0.1
            continue
        g = _least_norm_in_hull(G)
        gn = float(np.linalg.norm(g))
        # Clarke-stationary to the resolution of this ball: shrink it.
        if not gn * eps * size > 1e-9 * max(abs(fx), 1e-3):
            eps *= 0.1
            continue
        d = -g / gn
        t = min(step * 2.0, 10.0 * size) if step > 0 else size
        accepted = False
        for _ in range(50):
            trial = x + t * d
            ft = float(_abscissae(problem, trial[None])[0][0])
            if ft <= fx - 1e-6 * t * gn:
                accepted = True
                break
            t *= 0.5
            if t < 1e-12 * size:
                break
        if not accepted:
            eps *= 0.1
            step = eps * size
            continue
        x, fx, step = trial, ft, t
    return x, fx, it


def _barrier_problem(problem: LQProblem) -> LQProblem:
    n = problem.n
    return replace(problem, Q=np.eye(n), R=np.eye(problem.m), W=np.eye(n) / n)


def shifted_barrier(problem: LQProblem, theta: np.ndarray, margin: float, max_outer: int,
                    shifts: list) -> tuple[np.ndarray, float, int]:
    """The shifted-barrier homotopy from ``theta``: returns the end point, its abscissa, iterations.

    Minimizes ``tr(P_s)`` of ``A_F - s I`` (``Q = R = I``, ``W = I/n``), finite exactly when
    ``A_F - s I`` is Hurwitz; after each minimization the shift moves half-way to the
    abscissa reached, so it decreases monotonically, until the gain stabilizes with
    ``margin`` or the abscissa stalls. The shifts used are appended to ``shifts``.

    Parameters
    ----------
    problem : LQProblem
        The structured problem (its ``A``, ``B`` and gain map are used).
    theta : ndarray, shape (k,)
        The starting parameters (any finite closed loop).
    margin : float
        Target: spectral abscissa below ``-margin`` (in the problem's time unit).
    max_outer : int
        Shifts at most.
    shifts : list
        Receives the shifts.

    Returns
    -------
    tuple
        ``(theta, abscissa, iterations)``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> th, a, _ = shifted_barrier(prob, np.array([0.0]), 0.05, 40, [])
    >>> bool(a < -0.05)
    True
    """
    barrier = _barrier_problem(problem)
    alpha = float(evaluate(problem, theta, 0).abscissa)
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
        e = evaluate(problem, theta, 0)
        alpha = float(e.abscissa)
        history.append(alpha)
        if e.stable and alpha < -margin:
            break
        gap = 0.5 * (s - alpha)
        if gap < 0.5e-7 * max(1.0, abs(s)):
            break  # stalled: the abscissa no longer follows the shift
        if len(history) > 2 * STALL_WINDOW and alpha > 0.0:
            # Creeping: at twice the rate of the last STALL_WINDOW shifts the abscissa would
            # not reach zero within the shifts left.
            rate = (history[-STALL_WINDOW - 1] - alpha) / STALL_WINDOW
            if alpha - 2.0 * rate * (max_outer - len(history) + 1) > 0.0:
                break
    return theta, alpha, iters


def _multistart_points(problem: LQProblem, theta: np.ndarray, rng: np.random.Generator,
                       per_radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random points on the spheres of :data:`SAMPLE_RADII` around zero and ``theta``.

    Returns the points (N, k), their abscissae, their Hurwitz mask and the radius index of
    each (to pick descent starts of distinct radii).
    """
    k = problem.k
    pts, band = [], []
    for i, radius in enumerate(SAMPLE_RADII):
        for center in (np.zeros(k), theta):
            u = rng.standard_normal((per_radius, k))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            pts.append(center + radius * u)
            band.append(np.full(per_radius, i))
    P = np.vstack(pts)
    alpha, ok = _abscissae(problem, P)
    return P, alpha, ok, np.concatenate(band)


def _best_per_band(alpha: np.ndarray, band: np.ndarray, count: int) -> list[int]:
    """Indices of the best point of each radius band, the ``count`` best of them."""
    best = []
    for b in np.unique(band):
        idx = np.flatnonzero((band == b) & np.isfinite(alpha))
        if idx.size:
            best.append(int(idx[np.argmin(alpha[idx])]))
    best.sort(key=lambda i: alpha[i])
    return best[:count]


class _Search:
    """The attempts of one :func:`stabilize` call, and the best point seen."""

    def __init__(self, problem: LQProblem, margin: float, rng: np.random.Generator, theta: np.ndarray,
                 alpha: float):
        self.problem, self.margin, self.rng = problem, margin, rng
        self.attempts: list[dict] = []
        self.shifts: list = []
        self.iterations = 0
        self.best_theta, self.best_alpha = theta, alpha

    def record(self, method: str, start: str, theta: np.ndarray, iterations: int) -> bool:
        """Log an attempt that ended at ``theta``; whether ``theta`` is stabilizing."""
        e = evaluate(self.problem, theta, 0)
        alpha = float(e.abscissa)
        self.iterations += int(iterations)
        self.attempts.append({"method": method, "start": start, "abscissa": alpha,
                              "iterations": int(iterations), "success": bool(e.stable)})
        if alpha < self.best_alpha:
            self.best_theta, self.best_alpha = np.asarray(theta, dtype=float), alpha
        return bool(e.stable)

    def descend(self, theta: np.ndarray, start: str) -> bool:
        th, _, it = gradient_sampling(self.problem, theta, target=-self.margin, rng=self.rng)
        return self.record("gradient sampling", start, th, it)

    def result(self, how: str) -> StabilizationResult:
        e = evaluate(self.problem, self.best_theta, 0)
        failed = sum(not a["success"] for a in self.attempts)
        text = "stabilizing gain found" if e.abscissa < -self.margin else "stabilizing gain found (small margin)"
        return StabilizationResult(self.best_theta, True, float(e.abscissa), tuple(self.shifts), self.iterations,
                                   f"{text} ({how}, after {failed} unsuccessful attempt(s))", tuple(self.attempts))


def stabilize(problem: LQProblem, theta0: np.ndarray, *, margin: float = 0.05, max_outer: int = BARRIER_SHIFTS,
              descent_starts: int = DESCENT_STARTS, seed: int = 0) -> StabilizationResult:
    """Find a stabilizing gain in the structure: nonsmooth abscissa descent, wide multi-start.

    Attempts, in order, until one gives a Hurwitz closed loop
    (:func:`mancal.linalg.stability.is_hurwitz`):

    1. gradient sampling on the spectral abscissa from ``theta0``;
    2. sampling: :data:`SAMPLES_PER_RADIUS` random points on each sphere of
       :data:`SAMPLE_RADII` around zero and around ``theta0`` (one batched eigenvalue
       computation); a stabilizing one is a success (its margin improved by a descent);
    3. the shifted-barrier homotopy from ``theta0`` (at most ``max_outer`` shifts; it reaches
       minimizers where many eigenvalues share the largest real part, where gradient
       sampling is slow), then gradient sampling from where it ended;
    4. gradient sampling from the best sampled point of each of the ``descent_starts`` best
       radii.

    Each descent stops once the abscissa is below ``-margin``; a stabilizing end with a
    smaller margin is a success too. A failure names every attempt and the lowest abscissa
    reached.

    Parameters
    ----------
    problem : LQProblem
        Ideally scaled (:func:`mancal.nlp.lqcost.scale_problem`), so that eigenvalues are O(1)
        and the sampling radii are in the natural units.
    theta0 : ndarray, shape (k,)
        The starting parameters (any finite closed loop).
    margin : float
        Target: spectral abscissa below ``-margin``.
    max_outer : int
        Shifts of the shifted-barrier attempt.
    descent_starts : int
        Descents from sampled points.
    seed : int
        Seed of the sampling (the result is reproducible).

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
    >>> # x' = x + u with u = theta x: stabilizing for theta < -1.
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> r = stabilize(prob, np.array([0.0]))
    >>> r.success, bool(r.theta[0] < -1.0)
    (True, True)
    """
    theta = np.asarray(theta0, dtype=float)
    e0 = evaluate(problem, theta, 0)
    if not np.isfinite(e0.abscissa):
        raise ArgumentError("stabilize: the initial gain gives a non-finite closed loop")
    if e0.stable:
        return StabilizationResult(theta, True, float(e0.abscissa), (), 0, "initial gain already stabilizing")
    run = _Search(problem, margin, np.random.default_rng(seed), theta, float(e0.abscissa))
    if run.descend(theta, "the given start"):
        return run.result("gradient sampling from the given start")
    # Its own stream: the points do not depend on how many draws the first descent used.
    P, alpha, ok, band = _multistart_points(problem, theta, np.random.default_rng([seed, 1]), SAMPLES_PER_RADIUS)
    where = f"{len(P)} random points on {len(SAMPLE_RADII)} spheres"
    if ok.any():
        j = int(np.flatnonzero(ok)[np.argmin(alpha[ok])])
        run.record("sampling", where, P[j], 0)
        run.descend(P[j], "the best stabilizing sampled point")
        return run.result(f"sampling {where}")
    j = int(np.argmin(alpha))
    run.record("sampling", where, P[j], 0)
    th, _, it = shifted_barrier(problem, theta, margin, max_outer, run.shifts)
    if run.record("shifted barrier", "the given start", th, it):
        run.descend(th, "the shifted barrier's end point")  # for the margin
        return run.result("shifted barrier from the given start")
    # The barrier can stall just short of the axis (seen: 0.004), at a smooth point where a
    # nonsmooth descent goes on.
    if run.descend(th, "the shifted barrier's end point"):
        return run.result("gradient sampling from the shifted barrier's end point")
    for i in _best_per_band(alpha, band, descent_starts):
        radius = SAMPLE_RADII[band[i]]
        if run.descend(P[i], f"the best sampled point of radius {radius:.3g}"):
            return run.result(f"gradient sampling from the best sampled point of radius {radius:.3g}")
    tried = "; ".join(f"{a['method']} from {a['start']}: abscissa {a['abscissa']:.4g}" for a in run.attempts)
    return StabilizationResult(
        run.best_theta, False, float(run.best_alpha), tuple(run.shifts), run.iterations,
        f"no stabilizing gain found in the structure after {len(run.attempts)} attempts ({tried}); the lowest "
        f"spectral abscissa reached is {run.best_alpha:.6g} (scaled time units); the structure may have a fixed "
        "unstable mode",
        tuple(run.attempts),
    )
