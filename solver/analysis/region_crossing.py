"""The polynomial boundary locator of :func:`mancal.analysis.region.stabilizing_region`.

The ``"crossing"`` method of the stabilizing region: for a second-order plant
``A = [[0, I], [A21, A22]]``, ``B = [0; B2]`` under ``F = [p I, d I]`` the closed-loop
characteristic polynomial ``det(s^2 I - s (A22 + d B2) - (A21 + p B2))`` is expanded once in
``(s, p, d)`` (:func:`_pencil_charpoly`, on the complex plant of half the size when the rotor is
isotropic, :func:`_complex_form`), restricted to every ray at once (:class:`RayPolynomials`)
and tested for the Hurwitz property from its coefficients (:func:`_hurwitz_from_coefficients`,
a Routh / Hermite-Biehler recursion) at ~0.1 us per ray. :func:`locate_crossings` finds each
ray's first exit with that test alone; the caller verifies the result with eigenvalues (see
:mod:`mancal.analysis.region`, which also explains the accuracy of the route).

Examples
--------
>>> import numpy as np
>>> import mancal
>>> from mancal.analysis.region import default_center
>>> from mancal.laws.pd2p import pd2p_selectors
>>> acad = mancal.load_system("academic")
>>> Dp, Dd = pd2p_selectors(4, 2)
>>> c = default_center(acad)
>>> A0 = acad.A + acad.B @ (c[0] * Dp + c[1] * Dd)
>>> u = np.array([[1.0, 0.0], [-1.0, 0.0]])          # rays +p and -p from the center
>>> poly = ray_polynomials(A0, acad.B, acad.B @ Dp, acad.B @ Dd, u)
>>> t, bounded, levels = locate_crossings(poly, u, 100.0, 1000.0, 2, 1e-6, 400)
>>> round(float(t[0]), 3), bounded.tolist()
(1.696, [True, False])
"""
from __future__ import annotations

import math

import numpy as np

from mancal.linalg.second_order import second_order_blocks

__all__ = ["RayPolynomials", "ray_polynomials", "locate_crossings"]

_EPS = np.finfo(float).eps
# Samples per far-end interval in the scan for the first exit (polynomial tests: cheap).
_SCAN = 8
# Width (in units of tol) to which the polynomial test narrows the boundary before the
# eigenvalue check of [t - 0.45 tol, t + 0.45 tol].
_LOCATE_WIDTH = 0.05
# Largest pencil size for the exact expansion of the characteristic polynomial (q 2^(q-1)
# products); larger plants use eigenvalue bisection.
_MAX_EXPANSION = 10


def _second_order_blocks(A0: np.ndarray, B: np.ndarray):
    """``(K0, D0, B2)`` when ``A0 = [[0, I], [K0, D0]]`` and ``B = [0; B2]`` exactly, else ``None``."""
    b = second_order_blocks(A0, B)  # the package's one second-order split
    return None if b is None else (b.A21, b.A22, b.B2)


def _complex_form(blocks, rtol: float = 1e-12):
    """The blocks as complex matrices of half the size, if each is ``[[X, -Y], [Y, X]]``.

    A real matrix of that form acts on ``(x, y)`` as ``X + jY`` acts on ``x + j y``; its
    eigenvalues are those of ``X + jY`` and their conjugates. ``None`` if any block (to
    ``rtol`` relative to its largest entry) is not of that form or the size is odd. Only the
    locator uses the result, so a near miss of the structure costs speed, not correctness.
    """
    m = blocks[0].shape[0]
    if m % 2:
        return None
    h = m // 2
    out = []
    for M in blocks:
        X, Y = M[:h, :h], M[h:, :h]
        big = np.abs(M).max()
        if max(np.abs(M[h:, h:] - X).max(), np.abs(M[:h, h:] + Y).max()) > rtol * big:
            return None
        out.append(X + 1j * Y)
    return tuple(out)


def _pencil_charpoly(K0: np.ndarray, D0: np.ndarray, B2: np.ndarray) -> np.ndarray:
    """Coefficients of ``det(s^2 I - s (D0 + d B2) - (K0 + p B2))`` in ``(s, p, d)``.

    Parameters
    ----------
    K0, D0, B2 : ndarray, shape (q, q), real or complex

    Returns
    -------
    ndarray, shape (2q + 1, q + 1, q + 1)
        ``C[k, i, j]`` multiplies ``s^k p^i d^j``. Exact expansion (Laplace along the rows,
        minors memoised by their column set: ``q 2^(q-1)`` polynomial products), so the only
        errors are the roundings of the sums of products.
    """
    q = K0.shape[0]
    shape = (2 * q + 1, q + 1, q + 1)
    dtype = np.result_type(K0, D0, B2, float)

    def entry(a: int, b: int):
        terms = [((0, 0, 0), -K0[a, b]), ((0, 1, 0), -B2[a, b]), ((1, 0, 0), -D0[a, b]),
                 ((1, 0, 1), -B2[a, b]), ((2, 0, 0), 1.0 if a == b else 0.0)]
        return [(e, c) for e, c in terms if c != 0]

    rows = [[entry(a, b) for b in range(q)] for a in range(q)]
    one = np.zeros(shape, dtype=dtype)
    one[0, 0, 0] = 1.0
    memo: dict[tuple[int, ...], np.ndarray] = {(): one}

    def minor(cols: tuple[int, ...]) -> np.ndarray:
        # Determinant of rows q - len(cols) .. q - 1 restricted to the columns ``cols``.
        if cols in memo:
            return memo[cols]
        row = q - len(cols)
        acc = np.zeros(shape, dtype=dtype)
        for pos, col in enumerate(cols):
            sub = minor(cols[:pos] + cols[pos + 1:])
            sign = -1.0 if pos % 2 else 1.0
            for (ks, ip, jd), c in rows[row][col]:
                acc[ks:, ip:, jd:] += (sign * c) * sub[: shape[0] - ks, : shape[1] - ip, : shape[2] - jd]
        memo[cols] = acc
        return acc

    return minor(tuple(range(q)))


def _taylor_shift(a: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Coefficients of ``p(x + h)``: ``a`` shape (N + 1, k), highest power first; ``h`` (k,)."""
    a = a.copy()
    N = a.shape[0] - 1
    for i in range(N):
        for j in range(1, N - i + 1):
            a[j] += h * a[j - 1]
    return a


def _hurwitz_from_coefficients(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether each monic polynomial has all its roots in the open left half-plane.

    Parameters
    ----------
    a : ndarray, shape (N + 1, k), real or complex
        Coefficients of ``k`` polynomials, highest power first, ``a[0] == 1``.

    Returns
    -------
    stable : ndarray of bool, shape (k,)
    r : ndarray, shape (N, k)
        The recursion's normalised leading coefficients; ``stable`` is ``all(r > 0)``.

    Notes
    -----
    Hermite-Biehler in Routh form, valid for complex coefficients: with ``s = j w``,
    ``p(j w) / j^N = U(w) + j V(w)`` (``U`` monic of degree ``N``, ``V`` of degree ``N - 1``,
    both real), ``p`` is Hurwitz iff the Euclidean sequence ``F0 = U``, ``F1 = V``,
    ``F_{i+1} = q_i F_i - F_{i-1}`` runs ``N`` steps with linear quotients ``q_i`` whose
    leading coefficients ``lc(F_{i-1}) / lc(F_i)`` are all negative, i.e. iff
    ``r_i = (-1)^i lc(F_i) > 0`` for ``i = 1..N``. For a real polynomial the ``r_i`` are the
    first column of the Routh array (``r_i = Delta_i / Delta_{i-1}``, Hurwitz determinants),
    and ``r_N = a_N``. Operations on rows of ``k`` values: all polynomials at once.
    """
    N = a.shape[0] - 1
    b = a * ((-1j) ** np.arange(N + 1))[:, None]  # coefficient of w^(N - i) in p(j w) / j^N
    F0 = [row for row in b.real]
    F1 = [row for row in b.imag[1:]]
    r = np.empty((N, a.shape[1]))
    sign = -1.0
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        for i in range(N):
            lead = F1[0]
            r[i] = sign * lead
            if len(F1) == 1:
                break
            alpha = F0[0] / lead
            beta = (F0[1] - alpha * F1[1]) / lead
            nxt = [beta * F1[j + 1] - F0[j + 2] for j in range(len(F1) - 1)]
            for j in range(len(F1) - 2):
                nxt[j] += alpha * F1[j + 2]
            F0, F1 = F1, nxt
            sign = -sign
    return np.all(r > 0, axis=0), r


class RayPolynomials:
    """The closed loop's characteristic polynomial along every ray, and its Hurwitz test.

    Parameters
    ----------
    C : ndarray, shape (2q + 1, q + 1, q + 1)
        :func:`_pencil_charpoly` about the center (so ``p``, ``d`` are offsets ``t u``).
    u : ndarray, shape (k, 2)
        Ray directions.
    norms : tuple of 6 floats
        ``||A0||^2, <A0, B Dp>, <A0, B Dd>, ||B Dp||^2, <B Dp, B Dd>, ||B Dd||^2`` (Frobenius),
        for the margin ``100 n eps ||A0 + t E||_F`` of the real closed loop.
    n : int
        Order of the real closed loop (for the margin).
    w0 : float
        Time scale, a power of two: ``s = w0 x`` makes the coefficients O(1) near the
        center; a power of two so that the scaling is exact (it changes no rounding).
    """

    def __init__(self, C: np.ndarray, u: np.ndarray, norms, n: int, w0: float):
        q = C.shape[1] - 1
        self.q = q
        N = C.shape[0] - 1
        cp = u[:, 0] ** np.arange(q + 1)[:, None]
        sp = u[:, 1] ** np.arange(q + 1)[:, None]
        # coef[l, i, ray]: coefficient of t^l x^(N - i) on the ray, x = s / w0.
        coef = np.zeros((q + 1, N + 1, u.shape[0]), dtype=C.dtype)
        powers = w0 ** np.arange(N, -1, -1.0)  # s^k = w0^k x^k; divided by w0^N: monic in x
        Cx = C[::-1] * (powers / w0 ** N)[:, None, None]
        for l in range(q + 1):
            for i in range(l + 1):
                coef[l] += Cx[:, i, l - i, None] * (cp[i] * sp[l - i])[None, :]
        self.coef = coef
        a0, ap, ad, pp, pd, dd = norms
        self.norm_c = (a0, 2.0 * (u[:, 0] * ap + u[:, 1] * ad),
                       u[:, 0] ** 2 * pp + 2.0 * u[:, 0] * u[:, 1] * pd + u[:, 1] ** 2 * dd)
        self.margin_factor = 100.0 * n * _EPS / w0
        self.tests = 0

    def test(self, t: np.ndarray, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stability (with the margin) of ray ``idx[i]`` at distance ``t[i]`` (all rays if
        ``idx`` is None), and the recursion coefficients ``r`` of
        :func:`_hurwitz_from_coefficients`."""
        co = self.coef if idx is None else self.coef[:, :, idx]
        a = co[self.q]
        for l in range(self.q - 1, -1, -1):
            a = a * t + co[l]
        a0, a1, a2 = self.norm_c
        if idx is not None:
            a1, a2 = a1[idx], a2[idx]
        mu = self.margin_factor * np.sqrt(np.maximum(a0 + t * (a1 + t * a2), 0.0))
        self.tests += t.size
        # Roots of p(s) left of -mu  <=>  roots of p(x - mu) in the open left half-plane.
        return _hurwitz_from_coefficients(_taylor_shift(a, -mu))


def ray_polynomials(A0, B, BDp, BDd, u) -> RayPolynomials | None:
    """:class:`RayPolynomials` for a second-order plant, or ``None`` (no fast locator).

    Parameters
    ----------
    A0 : ndarray, shape (n, n)
        The closed loop at the center, ``A + B F(c)``.
    B : ndarray, shape (n, m)
        Input matrix of the plant.
    BDp, BDd : ndarray, shape (n, n)
        ``B Dp`` and ``B Dd``: the change of the closed loop per unit of ``p`` and of ``d``.
    u : ndarray, shape (k, 2)
        Ray directions in the (p, d) plane.

    Returns
    -------
    RayPolynomials or None
        ``None`` when the plant is not of the second-order form or its pencil is larger
        than the exact expansion allows; the caller then uses eigenvalue bisection.

    Examples
    --------
    >>> import numpy as np
    >>> import mancal
    >>> from mancal.laws.pd2p import pd2p_selectors
    >>> acad = mancal.load_system("academic")
    >>> Dp, Dd = pd2p_selectors(4, 2)
    >>> A0 = acad.A + acad.B @ (-3.7 * Dp - 4.4 * Dd)
    >>> poly = ray_polynomials(A0, acad.B, acad.B @ Dp, acad.B @ Dd, np.array([[1.0, 0.0]]))
    >>> poly.test(np.array([0.0, 10.0]), np.array([0, 0]))[0].tolist()   # stable at c, not at c + 10 e_p
    [True, False]
    """
    blocks = _second_order_blocks(A0, B)
    if blocks is None:
        return None
    K0, D0, B2 = blocks
    cplx = _complex_form((K0, D0, B2))
    if cplx is not None:
        K0, D0, B2 = cplx
    if K0.shape[0] > _MAX_EXPANSION:
        return None
    # Offsets (p, d) = t u from the center: the center's gains are already in K0 and D0.
    C = _pencil_charpoly(K0, D0, B2)
    norms = (np.vdot(A0, A0), np.vdot(A0, BDp), np.vdot(A0, BDd), np.vdot(BDp, BDp), np.vdot(BDp, BDd),
             np.vdot(BDd, BDd))
    # Closed-loop frequencies scale like sqrt(||K||) (the brief's omega0 ~ sqrt(||A21||)).
    w0 = 2.0 ** round(0.5 * math.log2(max(np.abs(K0).max(), np.abs(D0).max() ** 2, 1e-300)))
    return RayPolynomials(C, u, norms, A0.shape[0], w0)


def locate_crossings(poly: RayPolynomials, u: np.ndarray, radius: float, scale: float, max_scale_ups: int,
            tol: float, max_rounds: int):
    """Boundary estimates from the polynomial test alone: ``(t, bounded, levels)``.

    The thesis's far-end rule, then on each bounded ray a scan of each far-end interval
    (``_SCAN`` points, to catch an earlier exit than bisection would), then bisection of the
    first stable/unstable pair of samples down to ``_LOCATE_WIDTH * tol`` (or a few ulps of ``t``).
    ``t`` is the final bracket's midpoint; ``nan`` where unbounded. (Each test costs ~0.2 us
    per ray, so ~40 bisection rounds cost less than one batched eigenvalue call; regula falsi
    on the recursion coefficients was tried and is not worth its complexity: near the
    x/y eigenvalue pairs several coefficients change sign within a tiny interval.)

    Parameters
    ----------
    poly : RayPolynomials
        The rays' characteristic polynomials (:func:`ray_polynomials`).
    u : ndarray, shape (k, 2)
        Ray directions, those of ``poly``.
    radius : float
        First far end of every ray (gain units).
    scale : float
        Factor of each scale-up of a far end still stable.
    max_scale_ups : int
        Scale-ups before a ray is declared unbounded.
    tol : float
        Bracket width the caller verifies; the locator narrows to ``_LOCATE_WIDTH * tol``.
    max_rounds : int
        Bisection rounds allowed.

    Returns
    -------
    t : ndarray, shape (k,)
        Boundary estimate per ray (distance from the center); ``nan`` where unbounded.
    bounded : ndarray of bool, shape (k,)
        An unstable far end was found.
    levels : list of float
        The far ends tried, ``radius * scale ** j``.

    Raises
    ------
    RuntimeError
        The bisection did not finish in ``max_rounds`` rounds.

    Examples
    --------
    >>> import numpy as np
    >>> import mancal
    >>> from mancal.laws.pd2p import pd2p_selectors
    >>> acad = mancal.load_system("academic")
    >>> Dp, Dd = pd2p_selectors(4, 2)
    >>> A0 = acad.A + acad.B @ (-3.7 * Dp - 4.4 * Dd)
    >>> u = np.array([[1.0, 0.0]])
    >>> poly = ray_polynomials(A0, acad.B, acad.B @ Dp, acad.B @ Dd, u)
    >>> t, bounded, levels = locate_crossings(poly, u, 100.0, 1000.0, 2, 1e-6, 400)
    >>> bool(bounded[0]), levels[0]
    (True, 100.0)
    """
    k = u.shape[0]
    levels = [float(radius * scale ** j) for j in range(int(max_scale_ups) + 1)]
    level = np.full(k, -1)
    pending = np.arange(k)
    for j, R in enumerate(levels):
        st, _ = poly.test(np.full(pending.size, R), pending)
        level[pending[~st]] = j
        pending = pending[st]
        if pending.size == 0:
            break
    bounded = level >= 0
    lo, hi = np.zeros(k), np.full(k, np.nan)
    frac = np.arange(_SCAN + 1) / _SCAN
    for j in range(len(levels)):
        rays = np.nonzero(level == j)[0]
        if rays.size == 0:
            continue
        grid = np.unique(np.concatenate([R * frac for R in levels[: j + 1]]))[1:]  # (0, levels[j]]
        st, _ = poly.test(np.tile(grid, rays.size), np.repeat(rays, grid.size))
        # The last grid point is the far end found unstable above (same test, same answer).
        first = np.argmin(st.reshape(rays.size, grid.size), axis=1)
        hi[rays] = grid[first]
        lo[rays] = np.where(first > 0, grid[first - 1], 0.0)
    act = np.nonzero(bounded)[0]
    rounds = 0
    while act.size:
        act = act[hi[act] - lo[act] > np.maximum(_LOCATE_WIDTH * tol, 8.0 * _EPS * hi[act])]
        if act.size == 0:
            break
        rounds += 1
        if rounds > max_rounds:
            raise RuntimeError(f"ray bisection did not finish in {max_rounds} rounds")
        mid = 0.5 * (lo[act] + hi[act])
        st, _ = poly.test(mid, None if act.size == k else act)  # all rays: no gather needed
        lo[act] = np.where(st, mid, lo[act])
        hi[act] = np.where(st, hi[act], mid)
    return np.where(bounded, 0.5 * (lo + hi), np.nan), bounded, levels
