"""Optimality certificates for structured gains: stationarity, second order, global check.

:func:`certify` evaluates, at a parameter vector, the exact projected gradient, the relative
stationarity ``||grad J|| ||theta|| / J``, the reduced Hessian and its eigenvalues (second-
order sufficient condition: gradient zero and Hessian positive definite make the point a strict
local minimum -- the question the thesis left open) and the spectral abscissa.

:func:`global_check`, for two-parameter structures, evaluates the cost on a grid over a box
of the parameter plane (vectorised: a Routh-Hurwitz screen of the characteristic polynomials,
interpolated exactly in the two parameters, drops the unstable points; one batched
eigendecomposition of the rest, ``P`` from the diagonalized Lyapunov equation), keeps the
stabilizing points, takes every grid point that is
no worse than its eight neighbours as a candidate, refines each candidate with the reduced
Newton method and reports the distinct local minima and whether the given optimum is the best
of them. The box starts at four times the optimum's size and is doubled while a candidate sits
on its edge (the cost still decreasing outward). The check needs only its own Hurwitz mask,
so it works for any two-parameter structure (``mancal.analysis.region`` traces the PD2p region along
rays and is not needed here); it is global *over the box*, which the result states.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mancal.nlp.lqcost import Evaluation, LQProblem, Scaling, TraceCost
from mancal.nlp.lambda_max import LambdaMaxCost
from mancal.nlp.reduced_space import newton
from mancal.errors import ArgumentError
from mancal.linalg.stability import abscissa_is_hurwitz

__all__ = ["Certificate", "LocalMinimum", "GlobalCheck", "certify", "global_check", "relative_stationarity",
           "grid_costs"]


def relative_stationarity(scaling: Scaling, e: Evaluation) -> float:
    """``||grad J|| ||theta|| / J`` in physical parameter units.

    The cost factor cancels, so the scaled evaluation suffices. At ``theta = 0`` the norm of
    ``theta`` is replaced by the physical size of a unit normalized parameter, so that the
    measure stays a gradient test.

    Parameters
    ----------
    scaling : Scaling
        The change of variables of the scaled problem ``e`` was evaluated on.
    e : Evaluation
        A stable evaluation of the scaled problem, with its gradient.

    Returns
    -------
    float
        Dimensionless; zero at a stationary point.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import scale_problem
    >>> from mancal.nlp.reduced_space import newton
    >>> # A PD gain on an unstable mass (stiffness -4e4 s^-2): the full state feedback, so the
    >>> # optimum is the Riccati gain, F = -R^-1 B' P = [-800.00125, -4.12310866].
    >>> A, B = np.array([[0.0, 1.0], [4e4, 0.0]]), np.array([[0.0], [100.0]])
    >>> E = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])
    >>> problem, scaling = scale_problem(A, B, np.eye(2), np.eye(1), np.eye(2), E, np.zeros((1, 2)))
    >>> best = newton(problem, scaling.to_scaled(np.array([-800.0, -4.0])))
    >>> bool(relative_stationarity(scaling, best.evaluation) < 1e-10)
    True
    """
    d = scaling.d
    g = np.linalg.norm(d * e.gradient)
    th = max(float(np.linalg.norm(e.theta / d)), float(1.0 / np.max(d)))
    return float(g * th / abs(e.J))


@dataclass(frozen=True)
class Certificate:
    """First- and second-order information at a gain, in physical parameter units.

    Attributes
    ----------
    gradient : ndarray, shape (k,)
        ``dJ/dtheta`` (projected gradient ``<dJ/dF, E_k>``).
    gradient_norm : float
    stationarity : float
        ``||grad J|| ||theta|| / J``.
    hessian : ndarray, shape (k, k)
    hessian_eigenvalues : ndarray, shape (k,)
        Ascending.
    positive_definite : bool
        Smallest eigenvalue of the *normalized* Hessian above ``1e-10`` times its largest
        (decided in the well-scaled coordinates, where the test is not distorted by units).
    spectral_abscissa : float
        ``max Re eig(A + B F)`` (1/s).
    smooth : bool
        False when ``lambda_max`` is (numerically) multiple, where the gradient and Hessian
        are those of one branch only.
    """

    gradient: np.ndarray
    gradient_norm: float
    stationarity: float
    hessian: np.ndarray = field(repr=False)
    hessian_eigenvalues: np.ndarray
    positive_definite: bool
    spectral_abscissa: float
    smooth: bool = True


def certify(model, scaling: Scaling, theta_scaled: np.ndarray) -> Certificate:
    """Certificate of a stabilizing point of a cost model (``TraceCost`` or ``LambdaMaxCost``).

    For ``lambda_max`` with an *accidental* multiple top eigenvalue (a nonsmooth point), the
    gradient reported is the minimal-norm element of the subdifferential (zero at a
    nonsmooth minimum) and the Hessian is that of the cluster mean.

    Parameters
    ----------
    model : TraceCost or LambdaMaxCost
        The cost model of the scaled problem.
    scaling : Scaling
        Its change of variables, for the physical units of the certificate.
    theta_scaled : ndarray, shape (k,)
        The point, in normalized parameters.

    Returns
    -------
    Certificate
        Gradient, stationarity, Hessian and its eigenvalues, and the spectral abscissa (1/s),
        in physical units.

    Raises
    ------
    ArgumentError
        The gain is not stabilizing.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import scale_problem
    >>> from mancal.nlp.reduced_space import newton
    >>> # A PD gain on an unstable mass (stiffness -4e4 s^-2): the full state feedback, so the
    >>> # optimum is the Riccati gain, F = -R^-1 B' P = [-800.00125, -4.12310866].
    >>> A, B = np.array([[0.0, 1.0], [4e4, 0.0]]), np.array([[0.0], [100.0]])
    >>> E = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])
    >>> problem, scaling = scale_problem(A, B, np.eye(2), np.eye(1), np.eye(2), E, np.zeros((1, 2)))
    >>> best = newton(problem, scaling.to_scaled(np.array([-800.0, -4.0])))
    >>> from mancal.nlp.lqcost import TraceCost
    >>> cert = certify(TraceCost(problem), scaling, best.theta)
    >>> cert.positive_definite, bool(cert.stationarity < 1e-10), round(cert.spectral_abscissa, 3)
    (True, True, -156.156)
    """
    th = np.asarray(theta_scaled, float)
    e = model.evaluate(th, 2)
    if not e.stable:
        raise ArgumentError("certify: the gain is not stabilizing")
    smooth = True
    g_s = e.gradient
    if isinstance(model, LambdaMaxCost) and model.multiplicity(e) > 1 and not model.structural_multiplicity(th):
        smooth = False
        g_s, _ = model.min_norm_subgradient(th)
    g = scaling.gradient(g_s)
    H = scaling.hessian(e.hessian)
    if isinstance(model, LambdaMaxCost):
        # lambda_max of the physical P is c_q lambda_max(D P~ D): no initial-state factor c_w.
        g = g / scaling.c_w
        H = H / scaling.c_w
    lam_s = np.linalg.eigvalsh(e.hessian)
    top = float(np.max(np.abs(lam_s))) if lam_s.size else 0.0
    d = scaling.d
    th_phys = max(float(np.linalg.norm(th / d)), float(1.0 / np.max(d)))
    return Certificate(
        gradient=g,
        gradient_norm=float(np.linalg.norm(g)),
        stationarity=float(np.linalg.norm(d * g_s) * th_phys / abs(e.J)),
        hessian=H,
        hessian_eigenvalues=np.linalg.eigvalsh(H),
        positive_definite=bool(top > 0 and lam_s[0] > 1e-10 * top),
        spectral_abscissa=float(e.abscissa * scaling.omega0),
        smooth=smooth,
    )


@dataclass(frozen=True)
class LocalMinimum:
    """A refined local minimum of the global check (physical units)."""

    theta: np.ndarray
    cost: float
    stationarity: float
    positive_definite: bool


@dataclass(frozen=True)
class GlobalCheck:
    """Result of :func:`global_check`.

    Attributes
    ----------
    box : ndarray, shape (2, 2)
        ``[[lo_1, hi_1], [lo_2, hi_2]]`` in physical parameter units.
    grid : int
        Points per axis.
    stabilizing_fraction : float
        Fraction of the grid with a Hurwitz closed loop.
    minima : tuple of LocalMinimum
        Distinct refined local minima, best first.
    is_global : bool
        The given optimum is (to ``1e-9`` relative cost) the best minimum found.
    edge_limited : bool
        A candidate was still on the box edge after the last enlargement.
    message : str
    """

    box: np.ndarray
    grid: int
    stabilizing_fraction: float
    minima: tuple
    is_global: bool
    edge_limited: bool
    message: str

    def to_dict(self) -> dict:
        return {
            "box": self.box.tolist(),
            "grid": self.grid,
            "stabilizing_fraction": self.stabilizing_fraction,
            "minima": [{"theta": m.theta.tolist(), "cost": m.cost, "stationarity": m.stationarity,
                        "positive_definite": m.positive_definite} for m in self.minima],
            "is_global": self.is_global,
            "edge_limited": self.edge_limited,
            "message": self.message,
        }


def _poly_from_roots(roots: np.ndarray) -> np.ndarray:
    """Monic polynomial coefficients (leading first) from roots, batched: shape (N, n) -> (N, n + 1)."""
    c = np.zeros((roots.shape[0], roots.shape[1] + 1), dtype=complex)
    c[:, 0] = 1.0
    for k in range(roots.shape[1]):
        c[:, 1:k + 2] = c[:, 1:k + 2] - roots[:, k:k + 1] * c[:, 0:k + 1]
    return c.real


def _charpoly_on_points(problem: LQProblem, thetas: np.ndarray) -> np.ndarray:
    """Characteristic polynomial coefficients of ``A + B F(theta)`` at many points, shape (N, n + 1).

    ``A_F`` is affine in the two parameters, so its coefficient of ``s^(n-j)`` is a polynomial
    of degree at most ``j <= n`` in each: it is interpolated exactly (to rounding) from
    ``(n+1)^2`` Chebyshev nodes of the points' bounding box, each from one eigenvalue solve,
    and evaluated at every point with two small Chebyshev-Vandermonde products.
    """
    n = problem.A.shape[0]
    lo, hi = thetas.min(axis=0), thetas.max(axis=0)
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    mid = 0.5 * (hi + lo)
    nodes = np.cos(np.pi * (np.arange(n + 1) + 0.5) / (n + 1))           # in (-1, 1)
    vander = np.polynomial.chebyshev.chebvander(nodes, n)               # (n+1, n+1)
    N1, N2 = np.meshgrid(nodes, nodes, indexing="ij")
    th_nodes = mid + half * np.column_stack([N1.ravel(), N2.ravel()])
    F = problem.offset[None] + np.tensordot(th_nodes, problem.basis, axes=1)
    AF = problem.A[None] + problem.B[None] @ F
    vals = _poly_from_roots(np.linalg.eigvals(AF)).reshape(n + 1, n + 1, n + 1)  # (node1, node2, coefficient)
    inv = np.linalg.inv(vander)
    coef = np.einsum("ai,ijc,bj->abc", inv, vals, inv)                  # Chebyshev coefficients
    x = (thetas - mid) / half
    T1 = np.polynomial.chebyshev.chebvander(x[:, 0], n)
    T2 = np.polynomial.chebyshev.chebvander(x[:, 1], n)
    tmp = (T1 @ coef.reshape(n + 1, -1)).reshape(len(thetas), n + 1, n + 1)   # (point, node2 degree, coefficient)
    return np.einsum("nbc,nb->nc", tmp, T2)


def _maybe_hurwitz(c: np.ndarray, slack: float = 1e-6) -> np.ndarray:
    """``False`` where the polynomials ``c`` (shape (N, n + 1), leading coefficient first) are
    certainly not Hurwitz; ``True`` elsewhere.

    Balanced by ``s = sigma z`` with ``sigma = |c_n|^(1/n)``, then the Routh array with every
    row normalized to unit maximum (a positive scaling keeps the signs). A point is dropped
    only when a coefficient or a first-column entry is below ``-slack``: a point near the
    boundary, where rounding could flip a sign, goes on to the exact eigenvalue test.
    """
    N, n1 = c.shape
    n = n1 - 1
    with np.errstate(all="ignore"):
        c = c / c[:, :1]
        sigma = np.abs(c[:, n]) ** (1.0 / n)
        sigma = np.where(np.isfinite(sigma) & (sigma > 0), sigma, 1.0)
        c = c / sigma[:, None] ** np.arange(n1)[None, :]
        finite = np.all(np.isfinite(c), axis=1)
        c = c / np.max(np.abs(c), axis=1, keepdims=True)
        ok = np.all(c > -slack, axis=1)
        width = n // 2 + 1
        prev, cur = np.zeros((N, width)), np.zeros((N, width))
        prev[:, :len(range(0, n1, 2))] = c[:, 0::2]
        cur[:, :len(range(1, n1, 2))] = c[:, 1::2]
        for _ in range(n):
            ok &= ~(cur[:, 0] < -slack)  # a NaN (a zero pivot upstream) passes to the exact test
            lead = cur[:, :1].copy()
            lead[np.abs(lead) <= slack] = slack
            nxt = np.zeros_like(prev)
            nxt[:, :-1] = prev[:, 1:] - (prev[:, :1] / lead) * cur[:, 1:]
            nxt /= np.max(np.abs(nxt), axis=1, keepdims=True)
            prev, cur = cur, nxt
    return ok | ~finite


def grid_costs(problem: LQProblem, thetas: np.ndarray, D: np.ndarray | None = None, chunk: int = 4096,
               screen: bool = True) -> np.ndarray:
    """Cost at many parameter points (``inf`` where not stabilizing), vectorised.

    Diagonalizes each closed loop, ``A_F = V diag(lam) V^-1``; then ``P = V^-H Ph V^-1`` with
    ``Ph_ij = -(V^H K V)_ij / (conj(lam_i) + lam_j)``. Accurate enough to locate basins (the
    candidates are refined by the exact Newton method).

    Parameters
    ----------
    problem : LQProblem
        Scaled problem.
    thetas : ndarray, shape (N, k)
        Normalized parameters.
    D : ndarray, shape (n,), optional
        Evaluate ``lambda_max(D P D)`` instead of ``tr(P W)``.
    chunk : int
        Points per batched eigendecomposition.
    screen : bool
        Two parameters: skip the eigendecomposition where a Routh-Hurwitz test of the
        interpolated characteristic polynomial shows the loop unstable (the same values;
        ``False`` decomposes every point, for comparison).

    Returns
    -------
    ndarray, shape (N,)
        The cost of the scaled problem at each point; ``inf`` where not stabilizing.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem
    >>> prob = LQProblem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.ones((1, 1, 1)), np.zeros((1, 1)))
    >>> grid_costs(prob, np.array([[-2.0], [0.5]])).round(4).tolist()  # P = (1 + 4) / 2 at F = -2
    [2.5, inf]
    """
    out = np.full(len(thetas), np.inf)
    A, B, Q, R, W = problem.A, problem.B, problem.Q, problem.R, problem.W
    # Most of a box is not stabilizing: a Routh-Hurwitz screen on the interpolated
    # characteristic polynomials drops those points before the eigendecompositions (~10 us
    # each: without the screen they were 95 % of a PD2p design's time).
    maybe = (_maybe_hurwitz(_charpoly_on_points(problem, thetas)) if screen and problem.k == 2
             else np.ones(len(thetas), dtype=bool))
    candidates = np.flatnonzero(maybe)
    for s in range(0, len(candidates), chunk):
        idx = candidates[s:s + chunk]
        F = problem.offset[None] + np.tensordot(thetas[idx], problem.basis, axes=1)
        AF = A[None] + B[None] @ F
        lam, V = np.linalg.eig(AF)
        ok = abscissa_is_hurwitz(lam.real.max(axis=1), AF)
        if not ok.any():
            continue
        lam, V, F, idx = lam[ok], V[ok], F[ok], idx[ok]
        K = Q[None] + np.swapaxes(F, 1, 2) @ R[None] @ F
        VH = np.conj(np.swapaxes(V, 1, 2))
        Kh = VH @ K @ V
        Ph = -Kh / (np.conj(lam)[:, :, None] + lam[:, None, :])
        Vi = np.linalg.inv(V)
        ViH = np.conj(np.swapaxes(Vi, 1, 2))
        if D is None:
            # tr(P W) = tr(Ph Vi W Vi^H): one product fewer than forming P
            val = np.einsum("bij,bji->b", Ph, Vi @ W[None] @ ViH).real
        else:
            P = (ViH @ Ph @ Vi).real
            Pd = D[None, :, None] * P * D[None, None, :]
            val = np.linalg.eigvalsh(0.5 * (Pd + np.swapaxes(Pd, 1, 2)))[:, -1]
        good = np.isfinite(val) & (val > 0)
        out[idx[good]] = val[good]
    return out


def _grid_candidates(problem: LQProblem, lambda_scale: np.ndarray | None, rho: float, grid: int,
                     max_enlarge: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]:
    """Grid points no worse than their eight neighbours, on a box doubled while one is on its edge.

    Returns the axis, the candidates' index pairs, the grid costs, the final half-width ``rho``
    and whether a candidate was still on the edge.
    """
    edge = True
    for _ in range(max_enlarge + 1):
        axis = np.linspace(-rho, rho, grid)
        T1, T2 = np.meshgrid(axis, axis, indexing="ij")
        pts = np.column_stack([T1.ravel(), T2.ravel()])
        Jg = grid_costs(problem, pts, lambda_scale).reshape(grid, grid)
        pad = np.pad(Jg, 1, constant_values=np.inf)
        is_min = np.isfinite(Jg)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di or dj:
                    is_min &= Jg <= pad[1 + di:1 + di + grid, 1 + dj:1 + dj + grid]
        cand = np.argwhere(is_min)
        on_edge = [(i in (0, grid - 1)) or (j in (0, grid - 1)) for i, j in cand]
        edge = any(on_edge)
        if not edge:
            break
        rho *= 2.0
    return axis, cand, Jg, rho, edge


def global_check(
    problem: LQProblem,
    scaling: Scaling,
    theta_opt_scaled: np.ndarray,
    *,
    lambda_scale: np.ndarray | None = None,
    grid: int = 121,
    max_enlarge: int = 3,
) -> GlobalCheck:
    """Grid search for every local minimum of a two-parameter structured cost.

    Parameters
    ----------
    problem : LQProblem
        Scaled problem with ``k = 2``.
    scaling : Scaling
        Its change of variables, for the physical units of the result.
    theta_opt_scaled : ndarray, shape (2,)
        The optimum to check (normalized parameters).
    lambda_scale : ndarray, shape (n,), optional
        Check ``lambda_max(D P D)`` instead of ``tr(P W)``.
    grid : int
        Points per axis.
    max_enlarge : int
        Box doublings allowed while a candidate is on the edge.

    Returns
    -------
    GlobalCheck
        The box, the refined local minima and whether the given optimum is the best of them.

    Raises
    ------
    ArgumentError
        The structure does not have two parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import scale_problem
    >>> from mancal.nlp.reduced_space import newton
    >>> # A PD gain on an unstable mass (stiffness -4e4 s^-2): the full state feedback, so the
    >>> # optimum is the Riccati gain, F = -R^-1 B' P = [-800.00125, -4.12310866].
    >>> A, B = np.array([[0.0, 1.0], [4e4, 0.0]]), np.array([[0.0], [100.0]])
    >>> E = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])
    >>> problem, scaling = scale_problem(A, B, np.eye(2), np.eye(1), np.eye(2), E, np.zeros((1, 2)))
    >>> best = newton(problem, scaling.to_scaled(np.array([-800.0, -4.0])))
    >>> check = global_check(problem, scaling, best.theta, grid=41)
    >>> check.is_global, len(check.minima)
    (True, 1)
    """
    if problem.k != 2:
        raise ArgumentError(f"the global check is for two-parameter structures, this one has {problem.k}")
    model = TraceCost(problem) if lambda_scale is None else LambdaMaxCost(problem, lambda_scale)
    th_opt = np.asarray(theta_opt_scaled, float)
    J_opt = model.evaluate(th_opt, 0).J
    rho = 4.0 * max(float(np.max(np.abs(th_opt))), 1.0)
    axis, cand, Jg, rho, edge = _grid_candidates(problem, lambda_scale, rho, grid, max_enlarge)
    minima: list[LocalMinimum] = []
    seen: list[np.ndarray] = []
    for i, j in cand:
        r = newton(model, np.array([axis[i], axis[j]]), tol=1e-10, max_iter=60)
        if not r.evaluation.stable:
            continue
        th = r.theta
        if any(np.linalg.norm(th - s) <= 1e-6 * max(1.0, float(np.linalg.norm(s))) for s in seen):
            continue
        seen.append(th)
        c = certify(model, scaling, th)
        factor = scaling.c_q if lambda_scale is not None else scaling.cost_factor
        minima.append(LocalMinimum(theta=scaling.from_scaled(th), cost=float(r.evaluation.J * factor),
                                   stationarity=c.stationarity, positive_definite=c.positive_definite))
    minima.sort(key=lambda m: m.cost)
    factor = scaling.c_q if lambda_scale is not None else scaling.cost_factor
    best = minima[0].cost if minima else np.inf
    is_global = bool(J_opt * factor <= best * (1 + 1e-9))
    box = np.array([[-rho, rho], [-rho, rho]]) / scaling.d[:, None]
    frac = float(np.mean(np.isfinite(Jg)))
    if not minima:
        msg = "no stabilizing local minimum found on the grid"
    elif is_global:
        msg = (f"the optimum is the best of {len(minima)} local minimum(s) found on a {grid}x{grid} grid "
               f"over the box (stabilizing fraction {frac:.2f})")
    else:
        msg = (f"NOT global: a better local minimum (cost {best:.10g} < {J_opt * factor:.10g}) exists at "
               f"theta = {np.array2string(minima[0].theta, precision=6)}")
    if edge:
        msg += "; a candidate remained on the box edge, so the check is limited to the box"
    return GlobalCheck(box=box, grid=grid, stabilizing_fraction=frac, minima=tuple(minima),
                       is_global=is_global, edge_limited=bool(edge), message=msg)
