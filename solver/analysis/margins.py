"""Stability margins of a state-feedback loop in the style of ISO 14839-3.

Loop-break point
----------------
With ``u = F x`` the only scalar signals a channel of the controller shares with the plant are
the plant inputs ``u_k`` (the differential current amplitudes): the controller's "output" is
the full state, not one measured signal per channel. ISO 14839-3 measures the sensitivity of
each axis by adding a test signal to that axis's control current with all the other loops
closed, so the loop is broken at plant input ``k`` (the other three loops closed). This is also
where the classical LQR robustness statement holds (Kalman's inequality: with ``R = I`` the
input return difference satisfies ``(I + L)^H (I + L) >= I``, so ``sigma_max(S) <= 1``).

Sign convention
---------------
Negative feedback with ``u = -K x`` and ``K = -F``: the loop transfer at the plant input is
``L(s) = -F (sI - A)^-1 B`` and the input sensitivity is

    S(s) = (I + L(s))^-1 = (I - F (sI - A)^-1 B)^-1 = I + F (sI - A - B F)^-1 B,

the last form (push-through identity) being what is evaluated: it needs only the closed-loop
matrix, so open-loop poles on or near the imaginary axis cause no trouble. The SISO
sensitivity of channel ``k`` with the other loops closed equals the diagonal entry
``S_kk = 1 / (1 + L_k)``, where ``L_k(s) = -F_k (sI - A - B_{-k} F_{-k})^-1 b_k`` is the loop
transfer seen at input ``k`` when only that loop is broken.

Zones (peak of ``|S_k(jw)|``, linear magnitude): A below 3 (9.5 dB), B from 3 to 4 (12 dB),
C from 4 to 5 (14 dB), D above 5.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mancal.errors import ArgumentError
from mancal.iso import ZONE_LIMITS, iso_zone
from mancal.jsonable import to_jsonable
from mancal.linalg.stability import is_hurwitz

__all__ = [
    "ZONE_LIMITS",
    "iso_zone",
    "LoopMargins",
    "MarginsResult",
    "frequency_grid",
    "input_sensitivity",
    "loop_transfer",
    "loop_gain_interval",
    "stability_margins",
]

@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop broken at plant input ``channel`` (the other loops closed).

    Attributes
    ----------
    channel : int
        0-based plant input.
    sensitivity_peak : float
        ``max_w |S_k(jw)|`` (linear).
    peak_frequency : float
        Where it occurs (rad/s); ``inf`` when the supremum is the high-frequency limit
        ``|S_kk(j inf)| = 1`` (no resonant peak, as for LQR by Kalman's inequality).
    zone : str
        ISO 14839-3 zone of the peak.
    gain_margin_db : float
        Factor (dB) by which the loop gain of this channel can be *raised* before the loop
        goes unstable; ``inf`` if it never does.
    gain_reduction_margin_db : float
        Factor (dB, <= 0) by which it can be *lowered*; ``-inf`` if the loop stays stable down
        to zero gain (the channel is not needed for stability).
    phase_margin_deg : float
        Smallest ``|180 + arg L_k(j w_c)|`` over the gain crossovers ``|L_k(j w_c)| = 1``,
        signed as python-control does (``180 + arg L`` wrapped to (-180, 180]); ``inf`` if
        ``|L_k|`` never crosses 1.
    gain_crossover : float
        Frequency (rad/s) of the phase margin (nan if none).
    """

    channel: int
    sensitivity_peak: float
    peak_frequency: float
    zone: str
    gain_margin_db: float
    gain_reduction_margin_db: float
    phase_margin_deg: float
    gain_crossover: float

    def to_dict(self) -> dict:
        """Plain types; infinite margins/frequencies as the strings ``"inf"``/``"-inf"`` (JSON has none)."""
        return {
            "channel": self.channel,
            "sensitivity_peak": self.sensitivity_peak,
            "sensitivity_peak_db": 20 * math.log10(self.sensitivity_peak),
            "peak_frequency_rad_s": to_jsonable(self.peak_frequency, infinity="string"),
            "peak_frequency_hz": to_jsonable(self.peak_frequency / (2 * math.pi), infinity="string"),
            "zone": self.zone,
            "gain_margin_db": to_jsonable(self.gain_margin_db, infinity="string"),
            "gain_reduction_margin_db": to_jsonable(self.gain_reduction_margin_db, infinity="string"),
            "phase_margin_deg": to_jsonable(self.phase_margin_deg, infinity="string"),
            "gain_crossover_rad_s": to_jsonable(self.gain_crossover, infinity="string"),
        }


@dataclass(frozen=True, eq=False)
class MarginsResult:
    """Input sensitivities of a closed loop ``A + B F`` and their margins.

    Attributes
    ----------
    loops : tuple of LoopMargins
        One per plant input.
    mimo_sensitivity_peak : float
        ``max_w sigma_max(S(jw))``.
    mimo_peak_frequency : float
        Where it occurs (rad/s).
    frequencies : ndarray, shape (K,)
        The grid (rad/s) on which the curves below are sampled.
    siso_magnitude : ndarray, shape (K, m)
        ``|S_kk(jw)|``.
    mimo_magnitude : ndarray, shape (K,)
        ``sigma_max(S(jw))``.
    """

    loops: tuple[LoopMargins, ...]
    mimo_sensitivity_peak: float
    mimo_peak_frequency: float
    frequencies: np.ndarray = field(repr=False)
    siso_magnitude: np.ndarray = field(repr=False)
    mimo_magnitude: np.ndarray = field(repr=False)

    @property
    def worst_zone(self) -> str:
        """The worst zone over the loops."""
        return max(loop.zone for loop in self.loops)

    def to_dict(self) -> dict:
        return {
            "channels": [loop.to_dict() for loop in self.loops],
            "mimo_sensitivity_peak": self.mimo_sensitivity_peak,
            "mimo_sensitivity_peak_db": 20 * math.log10(self.mimo_sensitivity_peak),
            "mimo_peak_frequency_rad_s": to_jsonable(self.mimo_peak_frequency, infinity="string"),
            "worst_zone": self.worst_zone,
            "zone_limits": list(ZONE_LIMITS),
            "loop_break": "plant input (current amplitude) k, other loops closed",
        }


def _check_loop(A, B, F) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    F = np.asarray(F, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ArgumentError(f"A must be square, got shape {A.shape}")
    n = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n:
        raise ArgumentError(f"B must have shape ({n}, m), got {B.shape}")
    m = B.shape[1]
    if F.shape != (m, n):
        raise ArgumentError(f"gain F must have shape ({m}, {n}) (inputs x states), got {F.shape}")
    for name, M in (("A", A), ("B", B), ("F", F)):
        if not np.all(np.isfinite(M)):
            raise ArgumentError(f"{name} has non-finite entries")
    return A, B, F


def _closed_loop(A, B, F) -> np.ndarray:
    AF = A + B @ F
    abscissa = float(np.max(np.linalg.eigvals(AF).real))
    if not is_hurwitz(AF):  # the package's one definition of stable
        raise ArgumentError(
            f"the gain does not stabilize the loop (spectral abscissa of A + B F = {abscissa:.4g}); "
            "sensitivity margins are defined only for a stable closed loop")
    return AF


def frequency_grid(A_F, points_per_decade: int = 200, decades_beyond: float = 2.0) -> np.ndarray:
    """Log-spaced grid (rad/s) covering the closed-loop dynamics.

    From ``10^-decades_beyond`` times the smallest non-zero closed-loop eigenvalue modulus to
    ``10^decades_beyond`` times the largest.

    Parameters
    ----------
    A_F : array_like, shape (n, n)
        The closed loop ``A + B F`` (1/s).
    points_per_decade : int
        Grid density.
    decades_beyond : float
        How many decades the grid reaches below the slowest and above the fastest mode.

    Returns
    -------
    ndarray, shape (K,)
        Increasing frequencies (rad/s).

    Examples
    --------
    The academic LQR loop's modes have moduli from 0.93 to 2.2 rad/s:

    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> w = frequency_grid(acad.A + acad.B @ mancal.design(acad, "lqr").F, points_per_decade=10)
    >>> round(float(w[0]), 5), round(float(w[-1]), 2), w.size
    (0.0093, 220.31, 50)
    """
    mags = np.abs(np.linalg.eigvals(np.asarray(A_F, dtype=float)))
    mags = mags[mags > 0]
    if mags.size == 0:
        mags = np.array([1.0])
    lo = math.log10(mags.min()) - decades_beyond
    hi = math.log10(mags.max()) + decades_beyond
    return np.logspace(lo, hi, max(int(math.ceil((hi - lo) * points_per_decade)), 50))


def input_sensitivity(A, B, F, omega) -> np.ndarray:
    """Input sensitivity ``S(jw) = I + F (jwI - A - B F)^-1 B`` of ``u = F x``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        The plant's state matrix.
    B : array_like, shape (n, m)
        Its input matrix.
    F : array_like, shape (m, n)
        State-feedback gain.
    omega : array_like, shape (K,)
        Frequencies (rad/s).

    Returns
    -------
    ndarray of complex, shape (K, m, m)
        ``S(jw)`` at each frequency (dimensionless).

    Examples
    --------
    ``S`` tends to the identity at high frequency:

    >>> import numpy as np, mancal
    >>> acad = mancal.load_system("academic")
    >>> S = input_sensitivity(acad.A, acad.B, mancal.design(acad, "lqr").F, [1e6])
    >>> S.shape, bool(np.allclose(S[0], np.eye(2), atol=1e-5))
    ((1, 2, 2), True)
    """
    A, B, F = _check_loop(A, B, F)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    AF = A + B @ F
    n, m = B.shape
    M = 1j * omega[:, None, None] * np.eye(n) - AF  # (K, n, n)
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omega.size, n, m)))
    return np.eye(m) + F @ X


def _closed_loop_siso(A, B, F, omega) -> np.ndarray:
    """``g_k(jw) = F_k (jwI - A_F)^-1 b_k`` for every channel: shape (K, m). ``S_kk = 1 + g_k``."""
    S = input_sensitivity(A, B, F, omega)
    return np.diagonal(S, axis1=1, axis2=2) - 1.0


def loop_transfer(A, B, F, channel: int, omega) -> np.ndarray:
    """Loop transfer ``L_k(jw)`` at plant input ``channel`` with the other loops closed.

    ``L_k = -F_k (sI - A - B_{-k} F_{-k})^-1 b_k`` (negative-feedback convention), evaluated
    directly from the broken loop (not through ``S``) so that it can serve as a second
    formulation.

    Parameters
    ----------
    A, B, F : array_like
        Shapes (n, n), (n, m), (m, n).
    channel : int
        The plant input (0-based) at which the loop is broken.
    omega : array_like, shape (K,)
        Frequencies (rad/s).

    Returns
    -------
    ndarray of complex, shape (K,)
        ``L_k(jw)`` (dimensionless).

    Examples
    --------
    The second formulation: ``S_kk = 1 / (1 + L_k)``.

    >>> import numpy as np, mancal
    >>> acad = mancal.load_system("academic")
    >>> F = mancal.design(acad, "lqr").F
    >>> L = loop_transfer(acad.A, acad.B, F, 0, [0.5, 2.0])
    >>> S = input_sensitivity(acad.A, acad.B, F, [0.5, 2.0])[:, 0, 0]
    >>> bool(np.allclose(S, 1 / (1 + L)))
    True
    """
    A, B, F = _check_loop(A, B, F)
    m = B.shape[1]
    if not (isinstance(channel, (int, np.integer)) and 0 <= channel < m):
        raise ArgumentError(f"channel must be an integer in [0, {m - 1}], got {channel!r}")
    others = [j for j in range(m) if j != channel]
    A_k = A + B[:, others] @ F[others, :]
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = A.shape[0]
    M = 1j * omega[:, None, None] * np.eye(n) - A_k
    x = np.linalg.solve(M, np.broadcast_to(B[:, channel].astype(complex)[:, None], (omega.size, n, 1)))
    return -(F[channel] @ x)[:, 0]


def _refine_peak(fun, omega: np.ndarray, values: np.ndarray,
                 high_value: float | None = None) -> tuple[float, float]:
    """Refine a grid maximum of ``fun`` (a positive scalar function of w) in log w.

    ``high_value`` is the limit of ``fun`` as w -> infinity, if known.
    """
    from scipy.optimize import minimize_scalar  # loaded on use: ~0.1 s of start-up

    i = int(np.argmax(values))
    best_w, best_v = float(omega[i]), float(values[i])
    if 0 < i < omega.size - 1:
        lo, hi = math.log(omega[i - 1]), math.log(omega[i + 1])
        res = minimize_scalar(lambda s: -fun(math.exp(s)), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10})
        if -res.fun > best_v:
            best_w, best_v = math.exp(res.x), float(-res.fun)
    # The static value (w = 0) may be the supremum when the curve decreases with w, and the
    # value at infinite frequency (S -> I, so 1) when it increases towards it.
    v0 = float(fun(0.0))
    if v0 > best_v:
        best_w, best_v = 0.0, v0
    if high_value is not None and high_value >= best_v:
        best_w, best_v = math.inf, float(high_value)
    return best_w, best_v


def _roots_on_grid(fun, omega: np.ndarray, values: np.ndarray) -> list[float]:
    """Roots of a real function of w bracketed by sign changes on the grid (brentq)."""
    from scipy.optimize import brentq  # loaded on use: ~0.1 s of start-up

    roots = []
    s = np.sign(values)
    for i in np.nonzero(s[:-1] * s[1:] < 0)[0]:
        roots.append(brentq(fun, omega[i], omega[i + 1], xtol=1e-12 * omega[i], rtol=1e-13))
    roots.extend(float(w) for w in omega[values == 0])
    return sorted(roots)


def loop_gain_interval(A, B, F, channel: int, omega=None) -> tuple[float, float]:
    """Range of real gain factors ``kappa`` on loop ``channel`` that keep the loop stable.

    The loop ``u_k = kappa F_k x`` (others unchanged) has closed-loop matrix
    ``A_F + (kappa - 1) b_k F_k``. By the rank-one determinant identity it has an eigenvalue
    ``jw`` exactly when ``kappa = 1 + 1/g_k(jw)`` with ``g_k(jw) = F_k (jwI - A_F)^-1 b_k``
    real, i.e. at the zeros of ``Im g_k`` (including ``w = 0``); those are the only values at
    which stability can change. Between consecutive candidates the number of unstable
    eigenvalues is constant, so the stable interval containing ``kappa = 1`` is bounded by the
    nearest candidates — each confirmed by the eigenvalues just inside and outside it.

    Parameters
    ----------
    A, B, F : array_like
        The plant ``(A, B)`` (shapes (n, n), (n, m)) and the stabilizing gain ``F`` (m, n).
    channel : int
        The plant input (0-based) whose loop gain is scaled.
    omega : array_like, optional
        Grid that brackets the zeros of ``Im g_k``; default :func:`frequency_grid`.

    Returns
    -------
    (kappa_low, kappa_high) : tuple of float
        ``kappa_low`` may be ``-inf`` or negative (stable down to zero gain and beyond),
        ``kappa_high`` may be ``inf``.

    Examples
    --------
    The academic LQR loop: the gain on input 0 may grow without bound (LQR's infinite gain
    margin), and be lowered to a quarter of its value:

    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> low, high = loop_gain_interval(acad.A, acad.B, mancal.design(acad, "lqr").F, 0)
    >>> round(low, 4), high
    (0.2532, inf)
    """
    A, B, F = _check_loop(A, B, F)
    AF = _closed_loop(A, B, F)
    if omega is None:
        omega = frequency_grid(AF)
    omega = np.asarray(omega, dtype=float)
    b = B[:, channel]
    f = F[channel]

    def g(w: float) -> complex:
        return complex(f @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - AF, b))

    im = _closed_loop_siso(A, B, F, omega)[:, channel].imag
    ws = [0.0] + _roots_on_grid(lambda w: g(w).imag, omega, im)
    candidates = []
    for w in ws:
        gw = g(w).real
        if gw != 0.0:
            candidates.append(1.0 + 1.0 / gw)
    cand = np.array(sorted(candidates))
    low = float(cand[cand < 1].max()) if np.any(cand < 1) else -math.inf
    high = float(cand[cand > 1].min()) if np.any(cand > 1) else math.inf

    def stable(kappa: float) -> bool:
        Ak = AF + (kappa - 1.0) * np.outer(b, f)
        return bool(is_hurwitz(Ak))

    # Confirm the bracket with eigenvalues: stable just inside, unstable just outside. A
    # candidate where the eigenvalue only touches the axis would not bound the interval.
    for _ in range(len(cand) + 1):
        if math.isfinite(high) and stable(high * (1 + 1e-6) + 1e-12):
            above = cand[cand > high * (1 + 1e-9)]
            high = float(above.min()) if above.size else math.inf
        else:
            break
    for _ in range(len(cand) + 1):
        if math.isfinite(low) and stable(low - 1e-6 * abs(low) - 1e-12):
            below = cand[cand < low - 1e-9 * abs(low)]
            low = float(below.max()) if below.size else -math.inf
        else:
            break
    return low, high


def _db(kappa: float) -> float:
    if kappa == math.inf:
        return math.inf
    if kappa <= 0:
        return -math.inf
    return 20.0 * math.log10(kappa)


def _phase_margin(A, B, F, channel: int, omega: np.ndarray) -> tuple[float, float]:
    """Phase margin of ``L_k`` from the gain crossovers ``|L_k| = 1`` (i.e. ``Re g_k = -1/2``)."""
    AF = A + B @ F
    b, f = B[:, channel], F[channel]
    n = A.shape[0]

    def g(w: float) -> complex:
        return complex(f @ np.linalg.solve(1j * w * np.eye(n) - AF, b))

    # |L| = |g|/|1+g| = 1  <=>  |g|^2 = |1+g|^2  <=>  Re g = -1/2.
    re = _closed_loop_siso(A, B, F, omega)[:, channel].real + 0.5
    crossings = _roots_on_grid(lambda w: g(w).real + 0.5, omega, re)
    best_pm, best_w = math.inf, math.nan
    for w in crossings:
        gw = g(w)
        L = -gw / (1 + gw)
        pm = math.degrees(math.atan2(L.imag, L.real)) + 180.0
        pm = (pm + 180.0) % 360.0 - 180.0  # wrap to [-180, 180)
        if abs(pm) < abs(best_pm):
            best_pm, best_w = pm, w
    return best_pm, best_w


def stability_margins(system, F, *, omega=None, points_per_decade: int = 200) -> MarginsResult:
    """ISO 14839-3 style margins of ``u = F x`` on the averaged (LTI) model.

    Parameters
    ----------
    system : System or tuple (A, B)
        The LTI plant ``x' = A x + B u``.
    F : array_like, shape (m, n)
        Stabilizing state-feedback gain.
    omega : array_like, optional
        Frequency grid (rad/s); default :func:`frequency_grid` of the closed loop. Peaks are
        refined by a bounded scalar search between the neighbours of the grid maximum, so the
        grid need only separate the peaks.
    points_per_decade : int
        Density of the default grid.

    Returns
    -------
    MarginsResult
        Per plant input (``m`` loops): the input-sensitivity peak, its frequency (rad/s) and
        ISO zone, the gain margins (dB) and the phase margin (degrees); the MIMO peak
        ``max_w sigma_max(S(jw))`` and its frequency; the curves sampled on the grid
        (shape (K,) rad/s, (K, m) and (K,)).

    Raises
    ------
    ArgumentError
        Bad shapes, non-finite entries, or a gain that does not stabilize the loop.

    Examples
    --------
    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> res = mancal.stability_margins(acad, mancal.design(acad, "lqr").F)
    >>> res.worst_zone, [lp.zone for lp in res.loops], round(res.mimo_sensitivity_peak, 3)
    ('A', ['A', 'A'], 1.0)
    """
    A, B = (system.A, system.B) if hasattr(system, "A") else system
    A, B, F = _check_loop(A, B, F)
    AF = _closed_loop(A, B, F)
    if omega is None:
        omega = frequency_grid(AF, points_per_decade=points_per_decade)
    omega = np.asarray(omega, dtype=float)
    if omega.ndim != 1 or omega.size < 3 or np.any(omega <= 0) or np.any(np.diff(omega) <= 0):
        raise ArgumentError("omega must be an increasing 1-D grid of at least 3 positive frequencies")
    S = input_sensitivity(A, B, F, omega)
    siso = np.abs(np.diagonal(S, axis1=1, axis2=2))
    mimo = np.linalg.norm(S, ord=2, axis=(1, 2))

    def sens_kk(k):
        return lambda w: float(abs(input_sensitivity(A, B, F, [w])[0, k, k]))

    loops = []
    for k in range(B.shape[1]):
        w_pk, peak = _refine_peak(sens_kk(k), omega, siso[:, k], high_value=1.0)
        low, high = loop_gain_interval(A, B, F, k, omega)
        pm, w_c = _phase_margin(A, B, F, k, omega)
        loops.append(LoopMargins(channel=k, sensitivity_peak=peak, peak_frequency=w_pk,
                                 zone=iso_zone(peak), gain_margin_db=_db(high),
                                 gain_reduction_margin_db=_db(low), phase_margin_deg=pm,
                                 gain_crossover=w_c))
    w_m, mimo_peak = _refine_peak(
        lambda w: float(np.linalg.norm(input_sensitivity(A, B, F, [w])[0], 2)), omega, mimo,
        high_value=1.0)
    return MarginsResult(loops=tuple(loops), mimo_sensitivity_peak=mimo_peak, mimo_peak_frequency=w_m,
                         frequencies=omega, siso_magnitude=siso, mimo_magnitude=mimo)
