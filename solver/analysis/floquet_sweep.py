"""The electrical-frequency sweep of the Floquet analysis: a fixed gain against ``w``.

The model is re-derived at each frequency (:func:`mancal.analysis.floquet.models_at`) and the
monodromy of every swept ``w`` is integrated in one batched computation on the common
normalised-time grid of :func:`mancal.analysis.floquet.fundamental_matrix`; the lowest
frequencies above which the loop stays Floquet-stable (and its amplification below the
threshold of :func:`mancal.analysis.floquet.amplification_threshold`) are bisected in
``log w``. The method and its error estimates are described in :mod:`mancal.analysis.floquet`.

Examples
--------
>>> import mancal
>>> from mancal.analysis.floquet_sweep import floquet_sweep
>>> proto = mancal.load_system("prototype")
>>> sw = floquet_sweep(proto, mancal.design(proto, "lqr").F, count=8)
>>> sw.w.size, bool(sw.max_abs_multiplier.max() < 1)
(8, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mancal.analysis.floquet import (PeriodicLoop, amplification_scale, amplification_threshold, fundamental_matrix,
                                     models_at, periodic_loop)
from mancal.errors import ArgumentError
from mancal.guards import check_sweep_budget

__all__ = ["FloquetSweep", "floquet_sweep"]


@dataclass(frozen=True, eq=False)
class FloquetSweep:
    """Floquet quantities of a fixed gain against the electrical frequency ``w``.

    Attributes
    ----------
    w : ndarray, shape (N,)
        Electrical frequencies (rad/s), increasing.
    max_abs_multiplier, equivalent_exponent, lti_spectral_abscissa, max_amplification : ndarray, shape (N,)
    threshold : float
        Amplification limit used for ``critical_w_amplification`` (nan if none).
    nominal_w : float
        The system's own ``w``.
    critical_w_stability : float
        Lowest ``w`` such that the loop is Floquet-stable at every swept ``w`` above it
        (refined by bisection); ``nan`` if it is unstable at the top of the sweep; equal to
        ``w[0]`` (and ``below_sweep_stability``) if stable everywhere.
    critical_w_amplification : float
        The same for "stable and amplification below ``threshold``".
    below_sweep_stability, below_sweep_amplification : bool
        The criterion holds on the whole sweep (the critical ``w`` is at most ``w[0]``).
    """

    w: np.ndarray = field(repr=False)
    max_abs_multiplier: np.ndarray = field(repr=False)
    equivalent_exponent: np.ndarray = field(repr=False)
    lti_spectral_abscissa: np.ndarray = field(repr=False)
    max_amplification: np.ndarray = field(repr=False)
    threshold: float
    nominal_w: float
    critical_w_stability: float
    critical_w_amplification: float
    below_sweep_stability: bool
    below_sweep_amplification: bool

    @property
    def critical_w(self) -> float:
        """The larger (more restrictive) of the two critical frequencies."""
        vals = [v for v in (self.critical_w_stability, self.critical_w_amplification) if math.isfinite(v)]
        return max(vals) if vals else math.nan

    def to_dict(self, curves: bool = False) -> dict:
        d = {
            "nominal_w_rad_s": self.nominal_w,
            "threshold": self.threshold,
            "critical_w_stability_rad_s": self.critical_w_stability,
            "critical_w_amplification_rad_s": self.critical_w_amplification,
            "critical_w_rad_s": self.critical_w,
            "critical_f_hz": self.critical_w / (2 * math.pi),
            "below_sweep_stability": self.below_sweep_stability,
            "below_sweep_amplification": self.below_sweep_amplification,
            "w_range_rad_s": [float(self.w[0]), float(self.w[-1])],
            "points": int(self.w.size),
        }
        if curves:
            d.update(w=self.w, max_abs_multiplier=self.max_abs_multiplier,
                     equivalent_exponent=self.equivalent_exponent,
                     lti_spectral_abscissa=self.lti_spectral_abscissa, max_amplification=self.max_amplification)
        return d


def floquet_sweep(system, F, w=None, *, w_range: tuple[float, float] | None = None, count: int = 200,
                  threshold: float | None = "auto", omega_n: float | None = None, steps: int | None = None,
                  tol: float = 1e-6, refine: int = 12) -> FloquetSweep:
    """Sweep the electrical frequency with the gain fixed (the slip kept).

    Parameters
    ----------
    system : System
        A motor-bearing system; the model is re-derived at each ``w`` (the generated model on
        the packed parameters with ``w`` replaced, as :meth:`System.with_parameters` would), so
        ``alpha``, ``beta``, ``k_p``, ``k_i`` and the rotor speed follow ``w``.
    F : array_like, shape (m, n)
        The gain of ``u = F x``, held fixed over the sweep.
    w : array_like, optional
        Frequencies (rad/s); default ``count`` log-spaced points over ``w_range``.
    w_range : (float, float), optional
        Default ``(w_nom / 20, 4 w_nom)`` (6 Hz to 480 Hz for the prototype; below, the
        within-period growth of the prototype's designs exceeds 1e4 and keeps rising).
    count : int
        Number of frequencies when ``w`` is not given.
    threshold : float, None or "auto"
        Amplification limit; ``"auto"``: :func:`amplification_threshold` with ``1e-4 m``.
    omega_n : float, optional
        Velocity scale of the norm; default that of the nominal system (fixed over the sweep).
    steps, tol
        See :func:`fundamental_matrix` (the sweep uses one step count for all ``w``).
    refine : int
        Bisection steps on each critical frequency (relative bracket ``~ ratio^(2^-refine)``).

    Returns
    -------
    FloquetSweep
        Per frequency: the largest multiplier, the equivalent exponent, the averaged model's
        spectral abscissa, the amplification; the critical frequencies.

    Examples
    --------
    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> sw = mancal.floquet_sweep(proto, mancal.design(proto, "lqr").F, count=8)
    >>> sw.w.size, sw.below_sweep_stability, round(sw.critical_w_amplification / (2 * 3.141592653589793))  # Hz
    (8, True, 50)
    """
    check_sweep_budget(count if w is None else np.size(w))
    w = _sweep_frequencies(system, w, w_range, count)
    if isinstance(threshold, str):
        if threshold != "auto":
            raise ArgumentError(f"threshold must be a number, None or 'auto', got {threshold!r}")
        threshold = amplification_threshold(system)
    s, _ = amplification_scale(system.A, omega_n)

    def evaluate(ws: np.ndarray):
        return _sweep_points(system, F, ws, s, steps, tol)

    mu, amp, absc = evaluate(w)
    T = math.pi / w
    with np.errstate(divide="ignore"):
        expo = np.log(mu) / T

    def ok_stab(m, a):
        return m < 1.0

    def ok_amp(m, a):
        return (m < 1.0) & (a < threshold) if threshold is not None else m < 1.0

    crit_s, below_s = _critical_frequency(w, ok_stab(mu, amp), ok_stab, evaluate, refine)
    crit_a, below_a = (_critical_frequency(w, ok_amp(mu, amp), ok_amp, evaluate, refine)
                       if threshold is not None else (math.nan, False))
    return FloquetSweep(w=w, max_abs_multiplier=mu, equivalent_exponent=expo, lti_spectral_abscissa=absc,
                        max_amplification=amp, threshold=math.nan if threshold is None else float(threshold),
                        nominal_w=float(system.plant.omega), critical_w_stability=crit_s,
                        critical_w_amplification=crit_a, below_sweep_stability=below_s,
                        below_sweep_amplification=below_a)


def _sweep_frequencies(system, w, w_range: tuple[float, float] | None, count: int) -> np.ndarray:
    """The checked frequencies (rad/s), shape (k,), of :func:`floquet_sweep`: ``w`` or
    ``count`` log-spaced points over ``w_range`` (default ``(w_nom / 20, 4 w_nom)``).

    Raises
    ------
    ArgumentError
        The system has no ripple to sweep, or the frequencies are not increasing and positive.
    """
    if not getattr(system, "is_physical", False):
        raise ArgumentError(f"a frequency sweep needs a motor-bearing system; {system.name!r} is given by its matrices")
    if not (system.plant.time_periodic and system.plant.period):
        raise ArgumentError(f"system {system.name!r} is not time-periodic: its model has no ripple to sweep")
    w_nom = float(system.plant.omega)
    if w is None:
        lo, hi = w_range if w_range is not None else (w_nom / 20, 4 * w_nom)
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ArgumentError(f"w_range must satisfy 0 < low < high, got {w_range!r}")
        if not (isinstance(count, (int, np.integer)) and count >= 2):
            raise ArgumentError(f"count must be an integer >= 2, got {count!r}")
        w = np.geomspace(lo, hi, count)
    w = np.asarray(w, dtype=float)
    if w.ndim != 1 or w.size < 1 or np.any(w <= 0) or np.any(np.diff(w) <= 0):
        raise ArgumentError("w must be an increasing 1-D array of positive frequencies (rad/s)")
    return w


def _sweep_points(system, F, ws: np.ndarray, s: np.ndarray, steps: int | None,
                  tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At the frequencies ``ws`` (k,): the largest Floquet multiplier modulus, the within-period
    amplification and the averaged model's spectral abscissa, each shape (k,)."""
    F = np.asarray(F, dtype=float)
    A, B, B1, ph = models_at(system, ws)
    base = periodic_loop(A, B, F, ws, ph)
    loop = PeriodicLoop(A0=base.A0, A1=np.ascontiguousarray(B1 @ F), phase=base.phase, period=base.period)
    M, amp, _, used, _ = fundamental_matrix(loop, scale=s, steps=steps, tol=tol)
    mu = np.max(np.abs(np.linalg.eigvals(M)), axis=-1)
    absc = np.max(np.linalg.eigvals(A + B @ F).real, axis=-1)
    return mu, amp, absc


def _critical_frequency(w: np.ndarray, good: np.ndarray, ok, evaluate, refine: int) -> tuple[float, bool]:
    """The lowest frequency above which every swept point passes ``ok``, bisected in ``log w``
    ``refine`` times between the last failing point and the next; ``(w[0], True)`` when all pass
    (the limit lies below the sweep), ``(nan, False)`` when the highest point fails.

    ``good`` (k,) is ``ok`` at the swept points; ``evaluate(ws)`` gives ``(mu, amp, absc)``.
    """
    if not good[-1]:
        return math.nan, False
    bad = np.nonzero(~good)[0]
    if bad.size == 0:
        return float(w[0]), True
    i = int(bad[-1])  # w[i] fails, w[i+1 ...] all hold
    lo, hi = math.log(w[i]), math.log(w[i + 1])
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        m_, a_, _ = evaluate(np.array([math.exp(mid)]))
        if ok(m_, a_)[0]:
            hi = mid
        else:
            lo = mid
    return math.exp(hi), False
