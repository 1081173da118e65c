"""The stabilizing region of PD2p gains ``F = [p I, d I]`` in the (p, d) plane (SPEC section 5.3).

The thesis's procedure (ch. 6.2): from a stabilizing point ``c = (p0, d0)``, for each ray angle
``theta`` in [-45 deg, 180 deg] (0.125 deg steps), bracket the boundary between ``c`` (stable) and
the point at distance 100 along the ray (scaled up x1000 while still stable), then bisect until
the bracket is below 1e-6. The boundary points outline the region.

Here all rays are handled together. The closed loop along ray ``k`` is affine in the distance,
``A_F(t) = A0 + t E_k`` with ``A0 = A + B F(c)`` and ``E_k = B (cos theta_k Delta_p +
sin theta_k Delta_d)``. Two methods:

``"bisection"``
    The thesis's rule, batched: every round forms one ``(rays, n, n)`` stack of closed loops
    at the bracket midpoints and decides all of them with one batched
    :func:`numpy.linalg.eigvals`.
``"crossing"`` (default)
    The first ``t`` at which an eigenvalue reaches the imaginary axis, for all rays at once,
    from two batched eigenvalue problems (see :func:`_first_crossings`); then the bracket
    ``[t - 0.45 tol, t + 0.45 tol]`` is verified by batched eigenvalue tests (stable,
    unstable) and any ray that fails is bisected. The result is again a bracket narrower than
    ``tol`` with a stable and an unstable end, as bisection's, found with about 3 eigenvalue
    tests per ray instead of ~30; batched bisection alone is only a few times faster than the
    loop, because a batched eigenvalue call still costs ~3-12 us per small matrix.

Stability of a point means ``max Re eig < -margin`` (:func:`solver.lyapunov.hurwitz_margin`).
A ray still stable at the last allowed distance ``radius * scale**max_scale_ups`` is reported
unbounded (``bounded[k] = False``, ``radii[k] = inf``). The region between the sampled
rays is assumed star-shaped about ``c`` (the thesis's assumption too).

:func:`stabilizing_region_loop` is a straightforward per-ray, per-step port of the thesis's
procedure, kept as the reference the batched code is tested and benchmarked against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cost import system_matrices
from .lyapunov import UnstableError, hurwitz_margin, is_hurwitz
from .pd2p import pd2p_selectors

__all__ = ["Region", "stabilizing_region", "stabilizing_region_loop", "ray_angles", "plot_region",
           "default_center"]

DEFAULT_RADIUS = 100.0
DEFAULT_SCALE = 1000.0
DEFAULT_MAX_SCALE_UPS = 2
DEFAULT_TOL = 1e-6
DEFAULT_ANGLES = (-45.0, 180.0)
DEFAULT_STEP_DEG = 0.125


@dataclass(frozen=True)
class Region:
    """Boundary of the stabilizing (p, d) region found along rays from ``center``.

    Attributes
    ----------
    system : str
    center : ndarray, shape (2,)
        The stabilizing ``(p, d)`` the rays start from.
    angles_deg : ndarray, shape (k,)
        Ray angles; ray direction ``(cos theta, sin theta)`` in the (p, d) plane.
    radii : ndarray, shape (k,)
        Distance from ``center`` to the stable end of the final bracket; ``inf`` if unbounded.
    points : ndarray, shape (k, 2)
        Boundary points ``center + radii * direction`` (``nan`` rows for unbounded rays).
    bounded : ndarray of bool, shape (k,)
    tol : float
        Bracket width at termination is below this.
    max_radius : float
        Largest distance tested (``radius * scale**max_scale_ups``).
    method : str
        ``"illinois"``, ``"bisection"`` or ``"loop"``.
    evaluations : int
        Number of closed-loop eigenvalue tests performed.
    """

    system: str
    center: np.ndarray = field(repr=False)
    angles_deg: np.ndarray = field(repr=False)
    radii: np.ndarray = field(repr=False)
    points: np.ndarray = field(repr=False)
    bounded: np.ndarray = field(repr=False)
    tol: float
    max_radius: float
    method: str
    evaluations: int

    @property
    def n_unbounded(self) -> int:
        return int(np.count_nonzero(~self.bounded))

    def to_dict(self) -> dict:
        pts = [[float(x), float(y)] if b else None for (x, y), b in zip(self.points, self.bounded)]
        return {"system": self.system, "center": self.center.tolist(), "angles_deg": self.angles_deg.tolist(),
                "radii": [float(r) if math.isfinite(r) else None for r in self.radii], "points": pts,
                "bounded": self.bounded.tolist(), "tol": self.tol, "max_radius": self.max_radius,
                "method": self.method, "evaluations": self.evaluations,
                "unbounded_rays": self.n_unbounded}


def ray_angles(angles: tuple[float, float] = DEFAULT_ANGLES, step_deg: float = DEFAULT_STEP_DEG) -> np.ndarray:
    """Ray angles in degrees from ``angles[0]`` to ``angles[1]`` inclusive, ``step_deg`` apart."""
    lo, hi = float(angles[0]), float(angles[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ValueError(f"angles must be two finite numbers, first < second, got {angles}")
    if not (math.isfinite(step_deg) and step_deg > 0):
        raise ValueError(f"step_deg must be a positive number, got {step_deg}")
    k = int(math.floor((hi - lo) / step_deg + 1e-9))
    return lo + step_deg * np.arange(k + 1)


def default_center(system) -> np.ndarray:
    """The PD2p Case II optimum (from the LQR gain), the natural stabilizing point to start from.

    Raises
    ------
    ValueError
        If that iteration does not reach a stabilizing fixed point (give a center then).
    """
    from .pd2p import pd2p

    d = pd2p(system)
    if not d.ok:
        raise ValueError(f"no default center: the PD2p iteration from the LQR gain did not reach a "
                         f"stabilizing fixed point ({d.message}); give a stabilizing center (p, d)")
    return np.array([d.p, d.d])


def _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol):
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    Dp, Dd = pd2p_selectors(n, m)
    c = default_center(system) if center is None else np.asarray(center, dtype=float).ravel()
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be two finite numbers (p, d), got {center!r}")
    A0 = A + B @ (c[0] * Dp + c[1] * Dd)
    if not is_hurwitz(A0):
        raise UnstableError(f"center (p, d) = ({c[0]:.6g}, {c[1]:.6g}) does not stabilize the system; "
                            f"the rays must start inside the region", np.linalg.eigvals(A0))
    for val, name in ((radius, "radius"), (tol, "tol")):
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive number, got {val}")
    if not (math.isfinite(scale) and scale > 1):
        raise ValueError(f"scale must be a number > 1, got {scale}")
    if int(max_scale_ups) < 0:
        raise ValueError(f"max_scale_ups must be >= 0, got {max_scale_ups}")
    ang = ray_angles(angles, step_deg)
    th = np.deg2rad(ang)
    u = np.stack([np.cos(th), np.sin(th)], axis=1)
    return A0, B @ Dp, B @ Dd, c, ang, u


def _margin_fn(A0: np.ndarray, BDp: np.ndarray, BDd: np.ndarray):
    """``g(t, u)`` for a batch: spectral abscissa plus Hurwitz margin (stable iff ``g < 0``)."""
    def g(t: np.ndarray, u: np.ndarray) -> np.ndarray:
        stack = A0 + t[:, None, None] * (u[:, 0, None, None] * BDp + u[:, 1, None, None] * BDd)
        alpha = np.linalg.eigvals(stack).real.max(axis=-1)
        return alpha + hurwitz_margin(stack)
    return g


def _bracket_far_end(g, u, radius, scale, max_scale_ups):
    """Far bracket ends by the thesis's rule; returns (hi, bounded, evaluations)."""
    k = u.shape[0]
    hi = np.full(k, float(radius))
    g_hi = g(hi, u)
    evals = k
    for _ in range(int(max_scale_ups)):
        still = np.nonzero(g_hi < 0)[0]
        if still.size == 0:
            break
        hi[still] *= scale
        g_hi[still] = g(hi[still], u[still])
        evals += still.size
    return hi, g_hi >= 0, evals


def _bisect(g, u, lo, hi, tol, max_rounds):
    """Batched bisection: every bracket ``[lo, hi]`` (stable, unstable) halves each round."""
    lo, hi = lo.copy(), hi.copy()
    act = np.nonzero(hi - lo > tol)[0]
    evals = 0
    rounds = 0
    while act.size:
        rounds += 1
        if rounds > max_rounds:
            raise RuntimeError(f"ray bisection did not finish in {max_rounds} rounds")
        mid = 0.5 * (lo[act] + hi[act])
        stable = g(mid, u[act]) < 0
        evals += act.size
        lo[act] = np.where(stable, mid, lo[act])
        hi[act] = np.where(stable, hi[act], mid)
        act = act[hi[act] - lo[act] > tol]
    return lo, evals


def _antisymmetric_operator(A: np.ndarray) -> np.ndarray:
    """Matrix of ``X -> A X + X A'`` on antisymmetric ``X`` (basis ``e_i e_j' - e_j e_i'``, i < j).

    Its eigenvalues are ``lambda_i + lambda_j`` for ``i < j`` (the bialternate sum ``2 A (.) I``),
    so it is singular exactly when ``A`` has a pair of eigenvalues ``+-j w`` (or two real ones
    summing to zero).
    """
    n = A.shape[0]
    I, J = np.triu_indices(n, 1)
    X = np.zeros((I.size, n, n))
    X[np.arange(I.size), I, J] = 1.0
    X[np.arange(I.size), J, I] = -1.0
    Y = A @ X + X @ A.T
    return Y[:, I, J].T


def _first_crossings(A0, BDp, BDd, u):
    """Smallest ``t > 0`` at which ``A0 + t E_k`` has an eigenvalue on the imaginary axis.

    ``A0`` is Hurwitz, so along a ray the first loss of stability is the first ``t`` where
    either ``A0 + t E`` is singular (a real eigenvalue through 0) or its bialternate sum is
    singular (a pair through ``+-j w``; before that no two eigenvalues can sum to zero since all
    real parts are negative). Both operators are invertible at ``t = 0`` and affine in ``t``:
    ``det(L0 + t L(E)) = 0  <=>  -1/t in eig(L0^-1 L(E))``, and ``L0^-1 L(E_k)`` is
    ``cos theta_k W + sin theta_k V`` with ``W``, ``V`` computed once. So the crossings of
    all rays come from two batched eigenvalue calls. ``inf`` where there is none.
    """
    La = _antisymmetric_operator(A0)
    Wa = np.linalg.solve(La, _antisymmetric_operator(BDp))
    Va = np.linalg.solve(La, _antisymmetric_operator(BDd))
    Wd = np.linalg.solve(A0, BDp)
    Vd = np.linalg.solve(A0, BDd)
    c, s = u[:, 0, None, None], u[:, 1, None, None]
    mu = np.concatenate([np.linalg.eigvals(c * Wa + s * Va), np.linalg.eigvals(c * Wd + s * Vd)], axis=1)
    # A real crossing gives a real eigenvalue; rounding may leave a tiny imaginary part.
    real_neg = (np.abs(mu.imag) <= 1e-8 * np.abs(mu)) & (mu.real < 0)
    t = np.where(real_neg, -1.0 / np.where(real_neg, mu.real, -1.0), np.inf)
    return t.min(axis=1)


def stabilizing_region(system, center=None, *, angles: tuple[float, float] = DEFAULT_ANGLES,
                       step_deg: float = DEFAULT_STEP_DEG, radius: float = DEFAULT_RADIUS,
                       scale: float = DEFAULT_SCALE, max_scale_ups: int = DEFAULT_MAX_SCALE_UPS,
                       tol: float = DEFAULT_TOL, method: str = "crossing",
                       max_rounds: int = 400) -> Region:
    """Stabilizing region of ``F = [pI, dI]`` along rays, all rays batched.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        ``n`` even, ``m = n/2`` (positions then velocities).
    center : array_like (2,), optional
        Stabilizing ``(p, d)``; default :func:`default_center`.
    angles : (float, float)
        First and last ray angle in degrees (thesis: -45, 180).
    step_deg : float
        Angle step (thesis: 0.125).
    radius, scale, max_scale_ups
        First bracket end at ``radius``; multiplied by ``scale`` while stable, at most
        ``max_scale_ups`` times (thesis: 100, x1000). Rays stable at the last distance are
        reported unbounded.
    tol : float
        Final bracket width (thesis: 1e-6), in the units of (p, d).
    method : {"crossing", "bisection"}
        ``"bisection"``: the thesis's rule, all rays bisecting together with batched
        eigenvalue tests. ``"crossing"`` (default): the first crossing of each ray computed
        directly (:func:`_first_crossings`), then a bracket of width ``0.9 tol`` around it
        verified by two batched eigenvalue tests; rays whose verification fails (a tangency,
        or a crossing within rounding of the Hurwitz margin) are bisected as in
        ``"bisection"``. On a ray that leaves and re-enters the region, ``"crossing"`` returns
        the first exit, bisection some sign change.
    max_rounds : int
        Safety cap on bisection rounds (about ``log2(max_radius / tol)`` are needed).

    Returns
    -------
    Region
    """
    if method not in ("crossing", "bisection"):
        raise ValueError(f"method must be 'crossing' or 'bisection', got {method!r}")
    A0, BDp, BDd, c, ang, u = _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol)
    g = _margin_fn(A0, BDp, BDd)
    k = ang.size
    max_radius = float(radius * scale ** int(max_scale_ups))

    if method == "bisection":
        hi, bounded, evals = _bracket_far_end(g, u, radius, scale, max_scale_ups)
        lo = np.zeros(k)
        idx = np.nonzero(bounded)[0]
        lo[idx], e = _bisect(g, u[idx], lo[idx], hi[idx], tol, max_rounds)
        evals += e
    else:
        t = _first_crossings(A0, BDp, BDd, u)
        bounded = t <= max_radius
        lo = np.zeros(k)
        evals = 0
        fallback = np.zeros(k, dtype=bool)
        idx = np.nonzero(bounded)[0]
        if idx.size:
            a = np.maximum(t[idx] - 0.45 * tol, 0.0)
            b = t[idx] + 0.45 * tol
            ok = (g(a, u[idx]) < 0) & (g(b, u[idx]) >= 0)
            evals += 2 * idx.size
            lo[idx] = a
            fallback[idx[~ok]] = True
        idx = np.nonzero(~bounded)[0]
        if idx.size:  # no crossing found: the far end must be stable
            ok = g(np.full(idx.size, max_radius), u[idx]) < 0
            evals += idx.size
            fallback[idx[~ok]] = True
        # Where the +-0.45 tol bracket does not verify (the eigenvalue test cannot resolve the
        # crossing that finely, e.g. a slowly moving eigenvalue on a stiff plant, or the margin
        # of the stability test shifts it), widen the bracket about t by factors of 10 and bisect
        # it down once it has a stable and an unstable end.
        idx = np.nonzero(fallback & bounded)[0]
        w = np.full(idx.size, 0.45 * tol)
        for _ in range(8):
            if idx.size == 0:
                break
            w *= 10.0
            a = np.maximum(t[idx] - w, 0.0)
            b = t[idx] + w
            ok = (g(a, u[idx]) < 0) & (g(b, u[idx]) >= 0)
            evals += 2 * idx.size
            if ok.any():
                j = idx[ok]
                lo[j], e = _bisect(g, u[j], a[ok], b[ok], tol, max_rounds)
                evals += e
                fallback[j] = False
            idx, w = idx[~ok], w[~ok]
        idx = np.nonzero(fallback)[0]
        if idx.size:  # last resort: the thesis's procedure from scratch on these rays
            hi, bnd, e = _bracket_far_end(g, u[idx], radius, scale, max_scale_ups)
            evals += e
            bounded[idx] = bnd
            j = idx[bnd]
            lo[j], e = _bisect(g, u[j], np.zeros(j.size), hi[bnd], tol, max_rounds)
            evals += e

    radii = np.where(bounded, lo, np.inf)
    points = np.where(bounded[:, None], c + lo[:, None] * u, np.nan)
    return Region(system=str(getattr(system, "name", "")), center=c, angles_deg=ang, radii=radii,
                  points=points, bounded=bounded, tol=float(tol), max_radius=max_radius, method=method,
                  evaluations=int(evals))


def stabilizing_region_loop(system, center=None, *, angles: tuple[float, float] = DEFAULT_ANGLES,
                            step_deg: float = DEFAULT_STEP_DEG, radius: float = DEFAULT_RADIUS,
                            scale: float = DEFAULT_SCALE, max_scale_ups: int = DEFAULT_MAX_SCALE_UPS,
                            tol: float = DEFAULT_TOL) -> Region:
    """Reference: the thesis's procedure ported literally, one ray and one test at a time.

    Same parameters, stability rule and output as :func:`stabilizing_region` with
    ``method="bisection"`` (the boundary points agree to ``tol``); it exists to test and
    benchmark the batched version.
    """
    A, B, Q, R = system_matrices(system)
    m = B.shape[1]
    _, _, _, c, ang, _ = _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol)
    I = np.eye(m)
    evals = 0

    def stable(p: float, d: float) -> bool:
        F = np.hstack([p * I, d * I])
        AF = A + B @ F
        return bool(np.linalg.eigvals(AF).real.max() < -hurwitz_margin(AF))

    radii = np.empty(ang.size)
    bounded = np.ones(ang.size, dtype=bool)
    for i, th in enumerate(np.deg2rad(ang)):
        u = np.array([math.cos(th), math.sin(th)])
        r = float(radius)
        ok = stable(*(c + r * u))
        evals += 1
        ups = 0
        while ok and ups < int(max_scale_ups):
            r *= scale
            ups += 1
            ok = stable(*(c + r * u))
            evals += 1
        if ok:
            bounded[i] = False
            radii[i] = np.inf
            continue
        lo, hi = 0.0, r
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            evals += 1
            if stable(*(c + mid * u)):
                lo = mid
            else:
                hi = mid
        radii[i] = lo
    th = np.deg2rad(ang)
    uu = np.stack([np.cos(th), np.sin(th)], axis=1)
    points = np.where(bounded[:, None], c + np.where(bounded, radii, 0.0)[:, None] * uu, np.nan)
    return Region(system=str(getattr(system, "name", "")), center=c, angles_deg=ang, radii=radii,
                  points=points, bounded=bounded, tol=float(tol),
                  max_radius=float(radius * scale ** int(max_scale_ups)), method="loop", evaluations=evals)


def plot_region(region: Region, path, *, marks: dict[str, tuple[float, float]] | None = None,
                title: str | None = None, view_radius: float | None = None) -> list[Path]:
    """Draw the region and write it as PNG and SVG.

    Parameters
    ----------
    region : Region
    path : str or Path
        Output file; its suffix (if any) is replaced by ``.png`` and ``.svg``.
    marks : dict of label -> (p, d), optional
        Points to mark (e.g. the PD2p optimum); the center is always marked.
    title : str, optional
    view_radius : float, optional
        Half-width of a square window around the center. Default: the 5-95 % range of each
        coordinate of the boundary points (a few rays may reach far out, e.g. along
        d = const; they are clipped, not dropped).

    Returns
    -------
    list of Path
        The two files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    stem = path.with_suffix("") if path.suffix.lower() in (".png", ".svg", ".pdf") else path
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    b = region.bounded
    pts = region.points[b]
    if pts.shape[0] >= 2:
        poly = np.vstack([region.center, pts, region.center])
        ax.fill(poly[:, 0], poly[:, 1], color="tab:blue", alpha=0.18, lw=0, label="stabilizing (sampled rays)")
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="tab:blue", label="boundary points")
    if (~b).any():
        th = np.deg2rad(region.angles_deg[~b])
        L = 10.0 * (np.nanmax(np.abs(pts - region.center)) if pts.size else 1.0)
        for t in th[:: max(1, th.size // 24)]:
            ax.plot([region.center[0], region.center[0] + L * math.cos(t)],
                    [region.center[1], region.center[1] + L * math.sin(t)], color="tab:green", lw=0.5, alpha=0.6)
        ax.plot([], [], color="tab:green", lw=0.8,
                label=f"{int((~b).sum())} rays stable to {region.max_radius:.0e}")
    ax.plot(*region.center, "k+", ms=10, label=f"center ({region.center[0]:.4g}, {region.center[1]:.4g})")
    for label, (p, d) in (marks or {}).items():
        ax.plot(p, d, "o", ms=5, label=f"{label} ({p:.4g}, {d:.4g})")
    if view_radius is not None:
        cx, cy = region.center
        ax.set_xlim(cx - view_radius, cx + view_radius)
        ax.set_ylim(cy - view_radius, cy + view_radius)
    elif pts.shape[0] >= 2:
        # p and d may differ by orders of magnitude (prototype: p ~ 1e4, d ~ 1e1), and a few
        # rays reach far out: frame the 5-95 % range of each coordinate, with the center.
        allp = np.vstack([pts, region.center])
        lo_, hi_ = np.percentile(allp, 5, axis=0), np.percentile(allp, 95, axis=0)
        lo_, hi_ = np.minimum(lo_, region.center), np.maximum(hi_, region.center)
        pad = 0.15 * np.maximum(hi_ - lo_, 1e-12)
        ax.set_xlim(lo_[0] - pad[0], hi_[0] + pad[0])
        ax.set_ylim(lo_[1] - pad[1], hi_[1] + pad[1])
    ax.set_xlabel("p (proportional gain)")
    ax.set_ylabel("d (derivative gain)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"Stabilizing region of F = [pI, dI] ({region.system})")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    out = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(out[0], dpi=130)
    fig.savefig(out[1])
    plt.close(fig)
    return out
