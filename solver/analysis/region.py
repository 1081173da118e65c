"""The stabilizing region of PD2p gains ``F = [p I, d I]`` in the (p, d) plane (SPEC section 5.3).

The thesis's procedure (ch. 6.2): from a stabilizing point ``c = (p0, d0)``, for each ray angle
``theta`` in [-45 deg, 180 deg] (0.125 deg steps), bracket the boundary between ``c`` (stable) and
the point at distance 100 along the ray (scaled up x1000 while still stable), then bisect until
the bracket is below 1e-6. The boundary points outline the region.

A point is stable when ``max Re eig(A_F) < -margin`` with the margin of
:func:`mancal.linalg.lyapunov.hurwitz_margin` (``100 n eps ||A_F||_F``); every method here, and the loop
port, decides stability by that rule, and every returned bracket ``[r, r + w]``, ``w < tol``, has
been checked by it: stable at ``r``, unstable at ``r + w``. Along ray ``k`` the closed loop is
affine in the distance, ``A_F(t) = A0 + t E_k``, ``A0 = A + B F(c)``,
``E_k = B (cos theta_k Delta_p + sin theta_k Delta_d)``. Two methods, all rays batched:

``"bisection"``
    The thesis's rule: every round forms one ``(rays, n, n)`` stack of closed loops at the
    bracket midpoints and decides all of them with one batched :func:`numpy.linalg.eigvals`
    (~30 rounds). Batching buys only a factor of 3-10 over a per-ray loop: LAPACK's ``geev``
    costs ~5 us (n = 4) to ~14 us (n = 8) per small matrix even in a batch.
``"crossing"`` (default)
    Locate the boundary with polynomial arithmetic, then spend only two eigenvalue tests per
    ray on verifying it. For the second-order plants of this project,
    ``A = [[0, I], [A21, A22]]``, ``B = [0; B2]``, the closed-loop characteristic polynomial is
    ``det(s^2 I - s (A22 + d B2) - (A21 + p B2))``, whose coefficients are polynomials of degree
    ``<= m`` in ``(p, d)``; they are expanded once (:mod:`mancal.analysis.region_crossing`), and on each
    ray become polynomials in ``t``. A Hurwitz test of ``p(s - margin)`` from the coefficients
    (:func:`~mancal.analysis.region_crossing.ray_polynomials`, a Routh / Hermite-Biehler recursion, in the time scale
    ``s = w0 x``, ``w0 ~ sqrt(||A21||)``) costs ~0.1 us per ray, about 100 times less than an
    eigenvalue test, so the far-end rule, a scan for the first exit and a bisection down to
    ``tol / 20`` are done with it. The bracket ``[t - 0.45 tol, t + 0.45 tol]`` around the
    located point is then checked with one batched eigenvalue call (both ends), which is most
    of the cost: two eigenvalue tests per ray against the loop's ~31 bound the speed-up (to
    about 30x for n = 8, where the loop's Python overhead per test is about one batched
    eigenvalue call).
    Rays where that check fails fall back to eigenvalue bisection (a bracket widened about
    ``t``, and as a last resort the thesis's procedure from scratch), so the result is a
    verified bracket in every case; plants without the second-order form are handled by the
    fallback alone.

Why the polynomial route is accurate enough: an isotropic rotor (the prototype) has pairs of
nearly equal closed-loop eigenvalues (the x and y motions, split only by the gyroscopic
coupling), and near-double roots are ill-conditioned functions of the coefficients: the real
characteristic polynomial of the prototype locates the boundary too coarsely for the
``0.9 tol`` check on about 2/3 of the rays. When ``A21``, ``A22`` and ``B2`` have the form
``[[X, -Y], [Y, X]]`` on the (x, y) halves of the positions, the plant is a complex one of half
the size in ``x + j y`` (the real spectrum is the complex one and its conjugate), and the
locator uses that complex polynomial, whose roots are simple.

The region between the sampled rays is assumed star-shaped about ``c`` (the thesis's
assumption too). On a ray that leaves and re-enters the region, ``"crossing"`` returns the
first exit it sees on an 8-point scan of each far-end interval, the thesis's bisection some
sign change. :func:`stabilizing_region_loop` is a straightforward per-ray, per-step port of the
thesis's procedure, kept as the reference the batched code is tested and benchmarked against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mancal.analysis.region_crossing import locate_crossings, ray_polynomials
from mancal.errors import ArgumentError
from mancal.guards import check_region_budget
from mancal.laws.cost import system_matrices
from mancal.laws.pd2p import pd2p_selectors, pd2p
from mancal.linalg.lyapunov import UnstableError, hurwitz_margin, is_hurwitz

__all__ = ["Region", "default_center", "gain_units", "margin_limited", "ray_angles", "stabilizing_region",
           "stabilizing_region_loop"]

DEFAULT_RADIUS = 100.0
DEFAULT_SCALE = 1000.0
DEFAULT_MAX_SCALE_UPS = 2
DEFAULT_TOL = 1e-6
DEFAULT_ANGLES = (-45.0, 180.0)
DEFAULT_STEP_DEG = 0.125

# Widenings (x10 each) of a bracket that failed to verify before starting over on that ray.
_WIDENINGS = 8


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
        ``"crossing"``, ``"bisection"`` or ``"loop"``.
    evaluations : int
        Number of closed-loop eigenvalue tests performed.
    polynomial_tests : int
        Number of Hurwitz tests from characteristic-polynomial coefficients (``"crossing"``).
    fallback_rays : int
        Rays whose located boundary did not verify and were bisected with eigenvalues
        (``"crossing"``; all rays for a plant without the second-order form).
    units : (str, str)
        Units of p and d (:func:`gain_units`); empty strings for a dimensionless system.

    Examples
    --------
    >>> import mancal
    >>> reg = mancal.stabilizing_region(mancal.load_system("prototype"), step_deg=15.0)
    >>> reg.units, reg.method, reg.bounded.shape, len(reg.to_dict()["points"])
    (('A/m', 'A s/m'), 'crossing', (16,), 16)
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
    polynomial_tests: int = 0
    fallback_rays: int = 0
    units: tuple[str, str] = ("", "")

    @property
    def n_unbounded(self) -> int:
        return int(np.count_nonzero(~self.bounded))

    def to_dict(self) -> dict:
        pts = [[float(x), float(y)] if b else None for (x, y), b in zip(self.points, self.bounded)]
        return {"system": self.system, "center": self.center.tolist(), "angles_deg": self.angles_deg.tolist(),
                "radii": [float(r) if math.isfinite(r) else None for r in self.radii], "points": pts,
                "bounded": self.bounded.tolist(), "tol": self.tol, "max_radius": self.max_radius,
                "method": self.method, "evaluations": self.evaluations,
                "polynomial_tests": self.polynomial_tests, "fallback_rays": self.fallback_rays,
                "unbounded_rays": self.n_unbounded, "units": list(self.units)}


def gain_units(system) -> tuple[str, str]:
    """Units of ``(p, d)`` in ``F = [pI, dI]``: input units per state unit.

    A motor-bearing's inputs are differential coil currents (A) and its states displacements
    (m) and velocities (m/s), so p is in A/m and d in A s/m; a system given by its matrices
    (or as a tuple) is taken as dimensionless.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The system of the region.

    Returns
    -------
    (str, str)
        The units of ``p`` and ``d``; empty strings for a dimensionless system.

    Examples
    --------
    >>> import mancal
    >>> gain_units(mancal.load_system("academic")), gain_units(mancal.load_system("prototype"))
    (('', ''), ('A/m', 'A s/m'))
    """
    return ("A/m", "A s/m") if getattr(system, "is_physical", False) else ("", "")


def ray_angles(angles: tuple[float, float] = DEFAULT_ANGLES, step_deg: float = DEFAULT_STEP_DEG) -> np.ndarray:
    """Ray angles in degrees from ``angles[0]`` to ``angles[1]`` inclusive, ``step_deg`` apart.

    Parameters
    ----------
    angles : (float, float)
        First and last angle (degrees), first below last.
    step_deg : float
        Angle step (degrees), positive; the last angle is included when the step divides the
        range.

    Returns
    -------
    ndarray, shape (k,)
        The angles (degrees), increasing.

    Raises
    ------
    ArgumentError
        Angles that are not finite and increasing, or a step that is not positive.

    Examples
    --------
    >>> ray_angles((0.0, 90.0), 30.0).tolist()
    [0.0, 30.0, 60.0, 90.0]
    """
    lo, hi = float(angles[0]), float(angles[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ArgumentError(f"angles must be two finite numbers, first < second, got {angles}")
    if not (math.isfinite(step_deg) and step_deg > 0):
        raise ArgumentError(f"step_deg must be a positive number, got {step_deg}")
    k = math.floor((hi - lo) / step_deg + 1e-9)
    return lo + step_deg * np.arange(k + 1)


def default_center(system) -> np.ndarray:
    """The PD2p Case II optimum (from the LQR gain), the natural stabilizing point to start from.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        ``n`` even, ``m = n/2`` (positions then velocities).

    Returns
    -------
    ndarray, shape (2,)
        ``(p, d)`` of ``F = [pI, dI]`` (A/m and A s/m for a motor-bearing).

    Raises
    ------
    ValueError
        If that iteration does not reach a stabilizing fixed point (give a center then).

    Examples
    --------
    >>> import mancal
    >>> default_center(mancal.load_system("academic")).round(4).tolist()
    [-3.6959, -4.3791]
    """
    d = pd2p(system)
    if not d.ok:
        raise ArgumentError(f"no default center: the PD2p iteration from the LQR gain did not reach a "
                         f"stabilizing fixed point ({d.message}); give a stabilizing center (p, d)")
    return np.array([d.p, d.d])


def _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol):
    A, B, _, _ = system_matrices(system)
    n, m = B.shape
    Dp, Dd = pd2p_selectors(n, m)
    c = default_center(system) if center is None else np.asarray(center, dtype=float).ravel()
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ArgumentError(f"center must be two finite numbers (p, d), got {center!r}")
    A0 = A + B @ (c[0] * Dp + c[1] * Dd)
    if not is_hurwitz(A0):
        raise UnstableError(f"center (p, d) = ({c[0]:.6g}, {c[1]:.6g}) does not stabilize the system; "
                            f"the rays must start inside the region", np.linalg.eigvals(A0))
    for val, name in ((radius, "radius"), (tol, "tol")):
        if not (math.isfinite(val) and val > 0):
            raise ArgumentError(f"{name} must be a positive number, got {val}")
    if not (math.isfinite(scale) and scale > 1):
        raise ArgumentError(f"scale must be a number > 1, got {scale}")
    if int(max_scale_ups) < 0:
        raise ArgumentError(f"max_scale_ups must be >= 0, got {max_scale_ups}")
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


def _verify_or_bisect(g, u, t, bounded, levels, tol, max_rounds, radius, scale, max_scale_ups):
    """Check each located boundary with eigenvalues; bisect (eigenvalues) where it fails.

    Returns ``(lo, bounded, evaluations, fallback_rays)``: ``[lo, lo + w]``, ``w < tol``, is
    stable/unstable by the eigenvalue rule on every bounded ray; an unbounded ray is stable at
    every far end.
    """
    k = u.shape[0]
    lo = np.zeros(k)
    evals = 0
    fallback = np.zeros(k, dtype=bool)
    idx = np.nonzero(bounded)[0]
    if idx.size:
        a = np.maximum(t[idx] - 0.45 * tol, 0.0)
        b = t[idx] + 0.45 * tol
        gg = g(np.concatenate([a, b]), np.concatenate([u[idx], u[idx]]))  # one batched call
        ok = (gg[: idx.size] < 0) & (gg[idx.size:] >= 0)
        evals += 2 * idx.size
        lo[idx] = a
        fallback[idx[~ok]] = True
    idx = np.nonzero(~bounded)[0]
    if idx.size:  # no boundary found: the far ends must all be stable (the thesis's rule)
        R = np.repeat(np.asarray(levels), idx.size)
        ok = (g(R, np.tile(u[idx], (len(levels), 1))) < 0).reshape(len(levels), idx.size).all(axis=0)
        evals += R.size
        fallback[idx[~ok]] = True
    n_fallback = int(fallback.sum())
    # Where the +-0.45 tol bracket does not verify (the locator missed, e.g. close eigenvalues
    # it could not separate), widen the bracket about t by factors of 10 and bisect it down
    # once it has a stable and an unstable end.
    idx = np.nonzero(fallback & bounded)[0]
    w = np.full(idx.size, 0.45 * tol)
    for _ in range(_WIDENINGS):
        if idx.size == 0:
            break
        w *= 10.0
        a = np.maximum(t[idx] - w, 0.0)
        b = t[idx] + w
        gg = g(np.concatenate([a, b]), np.concatenate([u[idx], u[idx]]))
        ok = (gg[: idx.size] < 0) & (gg[idx.size:] >= 0)
        evals += 2 * idx.size
        if ok.any():
            j = idx[ok]
            lo[j], e = _bisect(g, u[j], a[ok], b[ok], tol, max_rounds)
            evals += e
            fallback[j] = False
        idx, w = idx[~ok], w[~ok]
    idx = np.nonzero(fallback)[0]
    bounded = bounded.copy()
    if idx.size:  # last resort: the thesis's procedure from scratch on these rays
        hi, bnd, e = _bracket_far_end(g, u[idx], radius, scale, max_scale_ups)
        evals += e
        bounded[idx] = bnd
        j = idx[bnd]
        lo[j], e = _bisect(g, u[j], np.zeros(j.size), hi[bnd], tol, max_rounds)
        evals += e
    return lo, bounded, evals, n_fallback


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
        eigenvalue tests. ``"crossing"`` (default): the boundary located on all rays with the
        polynomial Hurwitz test (second-order plants; see the module notes), then a bracket
        of width ``0.9 tol`` about it verified by eigenvalues, with eigenvalue bisection on
        the rays where that fails (and on every ray of a plant without the second-order
        form). Both return brackets verified by the same eigenvalue rule.
    max_rounds : int
        Safety cap on bisection rounds (about ``log2(max_radius / tol)`` are needed).

    Returns
    -------
    Region
        Per ray (shape (k,)): its angle (degrees), the distance from ``center`` to the stable
        end of the final bracket (``inf`` when unbounded) and the boundary point (shape (k, 2),
        in the units of (p, d), ``units``); with the eigenvalue and polynomial test counts.

    Raises
    ------
    ArgumentError
        Bad angles, step, radius, scale or tolerance, or an unknown method.
    ResourceError
        More rays than :data:`mancal.guards.REGION_MAX_RAYS`.
    UnstableError
        ``center`` does not stabilize the system.

    Examples
    --------
    The academic system from the thesis's center (-4, -4.5), over the full circle: the region
    is open towards negative p and d (the rays stay stable out to ``max_radius``) and bounded
    by ``p = -2`` on the right.

    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> reg = mancal.stabilizing_region(acad, (-4.0, -4.5), angles=(-180.0, 180.0), step_deg=1.0)
    >>> reg.angles_deg.size, reg.n_unbounded, reg.units
    (361, 91, ('', ''))
    >>> k = int(np.argmin(np.abs(reg.angles_deg)))   # the ray along +p
    >>> [round(float(v), 4) for v in reg.points[k]]
    [-2.0, -4.5]
    """
    check_region_budget(angles, step_deg)
    if method not in ("crossing", "bisection"):
        raise ArgumentError(f"method must be 'crossing' or 'bisection', got {method!r}")
    A0, BDp, BDd, c, ang, u = _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol)
    g = _margin_fn(A0, BDp, BDd)
    k = ang.size
    max_radius = float(radius * scale ** int(max_scale_ups))
    poly_tests = 0
    poly = None
    if method == "crossing":
        _, B, _, _ = system_matrices(system)
        poly = ray_polynomials(A0, B, BDp, BDd, u)
    if poly is None:
        hi, bounded, evals = _bracket_far_end(g, u, radius, scale, max_scale_ups)
        lo = np.zeros(k)
        idx = np.nonzero(bounded)[0]
        lo[idx], e = _bisect(g, u[idx], lo[idx], hi[idx], tol, max_rounds)
        evals += e
        n_fallback = k if method == "crossing" else 0
    else:
        t, bounded, levels = locate_crossings(poly, u, radius, scale, max_scale_ups, tol, max_rounds)
        poly_tests = poly.tests
        lo, bounded, evals, n_fallback = _verify_or_bisect(g, u, t, bounded, levels, tol, max_rounds,
                                                            radius, scale, max_scale_ups)
    radii = np.where(bounded, lo, np.inf)
    points = np.where(bounded[:, None], c + lo[:, None] * u, np.nan)
    return Region(system=str(getattr(system, "name", "")), center=c, angles_deg=ang, radii=radii,
                  points=points, bounded=bounded, tol=float(tol), max_radius=max_radius, method=method,
                  evaluations=int(evals), polynomial_tests=int(poly_tests), fallback_rays=n_fallback,
                  units=gain_units(system))


def stabilizing_region_loop(system, center=None, *, angles: tuple[float, float] = DEFAULT_ANGLES,
                            step_deg: float = DEFAULT_STEP_DEG, radius: float = DEFAULT_RADIUS,
                            scale: float = DEFAULT_SCALE, max_scale_ups: int = DEFAULT_MAX_SCALE_UPS,
                            tol: float = DEFAULT_TOL) -> Region:
    """Reference: the thesis's procedure ported literally, one ray and one test at a time.

    Same parameters, stability rule and output as :func:`stabilizing_region` with
    ``method="bisection"`` (the boundary points agree to ``tol``); it exists to test and
    benchmark the batched version.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        ``n`` even, ``m = n/2`` (positions then velocities).
    center : array_like (2,), optional
        Stabilizing ``(p, d)``; default :func:`default_center`.
    angles : (float, float)
        First and last ray angle in degrees.
    step_deg : float
        Angle step (degrees).
    radius, scale, max_scale_ups
        First bracket end at ``radius``, multiplied by ``scale`` while stable, at most
        ``max_scale_ups`` times.
    tol : float
        Final bracket width, in the units of (p, d).

    Returns
    -------
    Region
        As :func:`stabilizing_region`, with ``method="loop"``.

    Examples
    --------
    >>> import numpy as np, mancal
    >>> acad = mancal.load_system("academic")
    >>> ref = stabilizing_region_loop(acad, (-4.0, -4.5), angles=(0.0, 90.0), step_deg=45.0)
    >>> fast = stabilizing_region(acad, (-4.0, -4.5), angles=(0.0, 90.0), step_deg=45.0, method="bisection")
    >>> ref.method, bool(np.allclose(ref.radii, fast.radii, atol=1e-6)), ref.radii.round(4).tolist()
    ('loop', True, [2.0, 2.8284, 3.0685])
    """
    A, B, _, _ = system_matrices(system)
    m = B.shape[1]
    _, _, _, c, ang, _ = _setup(system, center, angles, step_deg, radius, scale, max_scale_ups, tol)
    I = np.eye(m)
    evals = 0

    def stable(p: float, d: float) -> bool:
        F = np.hstack([p * I, d * I])
        AF = A + B @ F
        return bool(is_hurwitz(AF))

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
                  max_radius=float(radius * scale ** int(max_scale_ups)), method="loop", evaluations=evals,
                  units=gain_units(system))


def margin_limited(region: Region, system, factor: float = 2.0) -> np.ndarray:
    """Which bounded rays end because of the stability margin rather than an eigenvalue crossing.

    A ray's boundary is where ``max Re eig(A_F) >= -margin`` (:func:`is_hurwitz`'s rule,
    ``margin = 100 n eps ||A_F||_F``). Far out along a ray ``||A_F||`` grows with the distance
    and so does the margin; where the slowest eigenvalue tends to zero from below (e.g. a
    derivative gain growing without bound) the rule ends the ray although the loop is still
    stable in exact arithmetic. Such a ray is flagged here when the loop at ``factor`` times
    the boundary distance still has all eigenvalues in the open left half-plane (a crossing
    into instability would have them there no longer).

    Parameters
    ----------
    region : Region
        The region (:func:`stabilizing_region`) whose rays are examined.
    system : System or tuple (A, B, Q, R)
        The system the region was computed for.
    factor : float
        How far past the boundary to look (> 1).

    Returns
    -------
    ndarray of bool, shape (k,)
        False for unbounded rays.

    Examples
    --------
    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> reg = stabilizing_region(acad, (-4.0, -4.5), angles=(-90.0, 0.0), step_deg=45.0)
    >>> margin_limited(reg, acad).tolist()   # straight down in d: the margin ends the ray
    [True, False, False]
    """
    if not (math.isfinite(factor) and factor > 1):
        raise ArgumentError(f"factor must be a number > 1, got {factor}")
    A, B, _, _ = system_matrices(system)
    n, m = B.shape
    Dp, Dd = pd2p_selectors(n, m)
    out = np.zeros(region.angles_deg.size, dtype=bool)
    idx = np.nonzero(region.bounded)[0]
    if idx.size == 0:
        return out
    th = np.deg2rad(region.angles_deg[idx])
    r = factor * region.radii[idx]
    p = region.center[0] + r * np.cos(th)
    d = region.center[1] + r * np.sin(th)
    stack = A + p[:, None, None] * (B @ Dp) + d[:, None, None] * (B @ Dd)
    # The bare test (no margin): is the loop stable in exact arithmetic past the margin-ended ray?
    out[idx] = is_hurwitz(stack, margin=0.0)
    return out
