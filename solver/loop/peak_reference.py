"""The best achievable sensitivity peak by full-order design: the reference that a fixed-order
controller's peak is reported against, stated as "between L and U".

The sensitivity is the one at the sensor point (:mod:`mancal.loop.sensitivity`, ISO 14839-3):
``S = (I - G K)^-1`` with the controller ``u = K e`` acting on ``e = y + d``. The reference is
``inf ||S||_inf`` over every LTI controller (of any order) that stabilizes the loop, for the
sampled plant with its computation delay (:class:`~mancal.loop.sampled.SampledPlant`, ``S`` on
the unit circle) or a continuous plant (``S`` on the imaginary axis).

Upper bound U: a synthesized controller
---------------------------------------
``min ||S||_inf`` alone is a singular H-infinity problem (no weight on the control, no noise
on the plant): its infimum is approached by controllers whose gain grows without bound. The
regularized problem::

    min over K of || [[S,        eps S G / g],
                      [eps g K S, eps^2 K S G]] ||_inf

(``g = sigma_max(G)`` at zero frequency, so that ``eps`` is dimensionless: a control weight
``eps g`` and a plant-input disturbance ``eps / g``) is regular -- ``D12 = [0; eps g I]`` has
full column rank, ``D21 = [I, 0]`` full row rank -- and its optimal ``gamma(eps)`` decreases to
``inf ||S||`` as ``eps -> 0``. SLICOT's ``SB10FD`` (through ``slycot``, the ``hinf`` extra)
gives the central controller at a given gamma from Glover and Doyle's two Riccati equations;
gamma is bisected from the lower bound L (``gamma(eps) >= inf ||S|| >= L``) down to the
smallest at which the Riccati conditions hold and the controller stabilizes the real loop.
The sampled problem is solved as a continuous one: the bilinear map ``z = (1 + s) / (1 - s)``
(:func:`~mancal.linalg.bilinear.bilinear_to_continuous`) takes the unit circle onto
the imaginary axis, so it leaves every H-infinity norm and the stability of every
interconnection unchanged, and the continuous controller maps back exactly
(:func:`~mancal.linalg.bilinear.bilinear_to_discrete`); a continuous plant's time is
scaled by its fastest mode instead. The cheap-control Riccati equations are
ill-conditioned in the plant's SI states, so the synthesis runs in three state coordinates
(two balancings and the plant's own), and near the optimal gamma the central controller is
near singular, so controllers are also built at ``gamma (1 + margin)``. Each candidate is
closed on the real loop (:func:`~mancal.loop.sampled.discrete_augment` with ``nk`` = the
plant's order), its stability checked from the closed-loop eigenvalues and its sensitivity
peak certified by the Hamiltonian peak finder (:func:`~mancal.loop.sensitivity.hinf_peak`);
a candidate whose peak exceeds its own gamma (``||S|| <= gamma`` holds exactly) is one the
rounding has spoiled and is dropped, and the smallest certified peak is U. U is achieved, not
estimated: the peak of a controller in hand, independently of the synthesis' gamma.

Lower bound L
-------------
:func:`mancal.loop.sensitivity_bound.sensitivity_lower_bound`: the bitangential Pick matrix
of the interpolation conditions that the unstable poles, the zeros in the unstable region and
(sampled) the computation delay's zero at infinity put on ``S``.

The per-channel peaks ``|S_ii|`` of the synthesized controller are reported too; they are
those of the MIMO-optimal controller, not each channel's own optimum (the pole conditions
``S(p) u_p = 0`` bind the channels together and give no bound on one entry alone beyond
``|S_ii(inf)| = 1``).

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> from mancal.loop.sampled import sampled_plant
>>> from mancal.loop.peak_reference import peak_reference
>>> ref = peak_reference(sampled_plant(realistic_plant(mancal.load_system("prototype"))))
>>> ref.order, round(ref.lower_bound, 4), bool(ref.lower_bound <= ref.peak < 1.01 * ref.lower_bound)
(20, 1.1794, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.loop.augment import AugmentedLoop, augment
from mancal.loop.sampled import discrete_augment, spectral_radius
from mancal.loop.sensitivity import sensor_sensitivity, sensor_sensitivity_peaks
from mancal.linalg.bilinear import bilinear_to_continuous, bilinear_to_discrete
from mancal.loop.sensitivity_bound import SensitivityLowerBound, plant_matrices, sensitivity_lower_bound

__all__ = ["PeakReference", "peak_reference", "PeakPrice", "peak_price"]

#: Margins above the synthesis' optimal gamma at which candidate controllers are built (the
#: central controller at the optimum itself is near singular).
GAMMA_MARGINS = (1e-3, 1e-2, 1e-1)
#: A certified peak above the candidate's gamma by more than this (relative) marks a
#: controller spoiled by rounding: exactly, ``||S|| <= gamma``; the sound candidates on the
#: prototype exceed it by about ``1e-6``.
SPOILED = 1e-3


def _slycot() -> Any:
    try:
        import slycot  # optional extra: the H-infinity synthesis is SLICOT's SB10FD
    except ImportError:
        raise ResourceError("the full-order sensitivity reference needs slycot: pip install 'mancal[hinf]'") from None
    return slycot


def _gain_scale(A: np.ndarray, B: np.ndarray, C: np.ndarray, discrete: bool) -> float:
    """``g = sigma_max(G)`` at zero frequency (at half the Nyquist frequency, or at the
    spectrum's median modulus for a continuous plant, when ``G`` has a pole at zero
    frequency): the scale that makes ``eps`` dimensionless."""
    n = A.shape[0]
    mags = np.abs(np.linalg.eigvals(A))
    w_mid = float(np.median(mags[mags > 0])) if np.any(mags > 0) else 1.0
    for lam in ((1.0, 1j) if discrete else (0.0, 1j * w_mid)):
        try:
            g = float(np.linalg.norm(C @ np.linalg.solve(lam * np.eye(n) - A, B), 2))
        except np.linalg.LinAlgError:
            continue
        if math.isfinite(g) and g > 0.0:
            return g
    raise NumericalError("the plant's gain is zero or infinite at zero frequency and mid-band: no scale for eps")


def _generalized_plant(A: np.ndarray, B: np.ndarray, C: np.ndarray, eps: float,
                       g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``P`` of the regularized problem: inputs ``[d; d_u; u]`` (sensor and scaled input
    disturbances, control), outputs ``[e; eps g u; e]`` (the last the measurement)."""
    n, m = B.shape
    q = C.shape[0]
    Bp = np.hstack([np.zeros((n, q)), (eps / g) * B, B])
    Cp = np.vstack([C, np.zeros((m, n)), C])
    Dp = np.zeros((2 * q + m, q + 2 * m))
    Dp[:q, :q] = np.eye(q)
    Dp[q:q + m, q + m:] = eps * g * np.eye(m)
    Dp[q + m:, :q] = np.eye(q)
    return A, Bp, Cp, Dp


def _coordinates(slycot: Any, A: np.ndarray, B: np.ndarray,
                 C: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """State coordinates to run the synthesis in: SLICOT's ``TB01ID`` balancing of
    ``[[A, B], [C, 0]]``, a diagonal scaling of ``A`` alone (``scipy.linalg.matrix_balance``),
    and the plant's own. The plant's SI states span many decades and the cheap-control Riccati
    equations are ill-conditioned; which coordinates keep them accurate depends on the plant
    (on the ROSS rotor the first, on the prototype all three), so each is tried."""
    _, At, Bt, Ct, _ = slycot.tb01id(A.shape[0], B.shape[1], C.shape[0], 0.0, A.copy(), B.copy(), C.copy(), job="A")
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return [(At, Bt, Ct), (A * sc[None, :] / sc[:, None], B / sc[:, None], C * sc[None, :]), (A, B, C)]


def _central(slycot: Any, P: tuple[np.ndarray, ...], m: int, q: int,
             gamma: float) -> tuple[np.ndarray, ...] | None:
    """SLICOT's ``SB10FD``: the central controller ``(A_K, B_K, C_K, D_K)`` at ``gamma``, or
    ``None`` where its Riccati conditions fail (``gamma`` below the optimum, or rounding)."""
    A, B, C, D = P
    try:
        out = slycot.sb10fd(A.shape[0], q + 2 * m, 2 * q + m, m, q, gamma, A, B, C, D)
    except slycot.exceptions.SlycotError:
        return None
    return tuple(np.asarray(X, dtype=float) for X in out[:4])


def _bisect(admissible: Any, lo: float, margins: tuple[float, ...],
            rtol: float = 1e-4) -> tuple[float, list[tuple[float, np.ndarray]]] | None:
    """The smallest admissible gamma above ``lo`` by bisection (to ``rtol``), and the
    controllers there and at ``(1 + margin)`` above it (the central controller at the optimum
    is near singular): ``(gamma_optimal, [(gamma, K), ...])``. ``admissible(gamma)`` is the
    stabilizing loop gain at ``gamma`` or ``None``."""
    found = next(((g, K) for g in (1.5 * lo, 3.0 * lo, 10.0 * lo, 1e2 * lo, 1e4 * lo)
                  if (K := admissible(g)) is not None), None)
    if found is None:
        return None
    hi, K_hi = found
    while hi - lo > rtol * lo:
        mid = 0.5 * (lo + hi)
        K_mid = admissible(mid)
        if K_mid is None:
            lo = mid
        else:
            hi, K_hi = mid, K_mid
    cands = [(hi, K_hi)] + [(g, K) for mu in margins if (K := admissible(g := hi * (1.0 + mu))) is not None]
    return hi, cands


def _loop_gain(blocks: tuple[np.ndarray, ...], discrete: bool, w0: float) -> np.ndarray:
    """The controller as static output feedback ``K = [[D_K, C_K], [B_K, A_K]]``, mapped back
    from the bilinear image (sampled) or from the time scale ``t' = w0 t`` (continuous)."""
    if discrete:
        Ak, Bk, Ck, Dk = bilinear_to_discrete(*blocks)
    else:
        Ak, Bk, Ck, Dk = w0 * blocks[0], w0 * blocks[1], blocks[2], blocks[3]
    return np.block([[Dk, Ck], [Bk, Ak]])


def _stability(loop: AugmentedLoop, K: np.ndarray, discrete: bool) -> float:
    Acl = loop.closed_loop(K)
    return spectral_radius(Acl) if discrete else float(np.max(np.linalg.eigvals(Acl).real))


def _is_stable(stability: float, discrete: bool) -> bool:
    return stability < 1.0 if discrete else stability < 0.0


@dataclass(frozen=True)
class PeakReference:
    """The best achievable sensitivity peak of a plant, between ``lower_bound`` and ``peak``.

    Attributes
    ----------
    peak : float
        U: the certified ``max_w sigma_max(S)`` of the synthesized controller on the real loop.
    peak_hz : float
        Where it is, Hz.
    channel_peaks : tuple of float
        ``max_w |S_ii|`` of the same controller, per sensor channel.
    channel_peak_hz : tuple of float
    lower_bound : float
        L: no stabilizing LTI controller has a smaller peak
        (:func:`~mancal.loop.sensitivity_bound.sensitivity_lower_bound`).
    bound : SensitivityLowerBound
        The data of L.
    gamma : float
        The synthesis' gamma of the chosen controller (``>= peak``: it bounds the whole
        regularized matrix).
    gamma_optimal : float
        The smallest admissible gamma of the bisection (relative accuracy ``1e-4``): the
        regularized problem's optimum.
    eps : float
        The regularization.
    K : ndarray, shape (m + order, q + order)
        The controller as static output feedback on ``loop``.
    loop : DiscreteAugmented or AugmentedPlant
        The plant augmented with ``order`` controller states.
    order : int
        Controller states (the plant's, delay line included).
    stability : float
        The closed loop's spectral radius (sampled, ``< 1``) or spectral abscissa
        (continuous, ``< 0``).
    Ts : float or None
        Sampling period (s) of a sampled loop.
    """

    peak: float
    peak_hz: float
    channel_peaks: tuple[float, ...]
    channel_peak_hz: tuple[float, ...]
    lower_bound: float
    bound: SensitivityLowerBound = field(repr=False)
    gamma: float
    gamma_optimal: float
    eps: float
    K: np.ndarray = field(repr=False)
    loop: AugmentedLoop = field(repr=False)
    order: int
    stability: float
    Ts: float | None

    @property
    def blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_K, B_K, C_K, D_K)`` of the controller (discrete for a sampled loop)."""
        m, q = self.loop.m, self.loop.q
        return self.K[m:, q:], self.K[m:, :q], self.K[:m, q:], self.K[:m, :q]

    def sentence(self) -> str:
        """The reference in words, from the computed values.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment
        >>> from mancal.loop.peak_reference import PeakReference
        >>> from mancal.loop.sensitivity_bound import SensitivityLowerBound
        >>> b = SensitivityLowerBound(1.1, np.zeros(0), np.zeros(0), 2, True)
        >>> ref = PeakReference(1.2, 50.0, (1.1,), (40.0,), 1.1, b, 1.21, 1.2, 1e-4, np.zeros((2, 2)),
        ...                     augment([[0.0]], [[1.0]], [[1.0]], nk=1), 1, 0.9, 1e-4)
        >>> ref.sentence()[:72]
        'The smallest sensitivity peak a full-order controller achieves lies betw'
        """
        db = 20.0 * math.log10(self.peak)
        return (f"The smallest sensitivity peak a full-order controller achieves lies between {self.lower_bound:.4f} "
                f"(interpolation bound) and {self.peak:.4f} ({db:.2f} dB at {self.peak_hz:.4g} Hz, reached by the "
                f"{self.order}-state H-infinity controller of eps = {self.eps:.3g}).")

    def to_dict(self) -> dict:
        """JSON-ready form.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment
        >>> from mancal.loop.peak_reference import PeakReference
        >>> from mancal.loop.sensitivity_bound import SensitivityLowerBound
        >>> b = SensitivityLowerBound(1.1, np.zeros(0), np.zeros(0), 2, True)
        >>> ref = PeakReference(1.2, 50.0, (1.1,), (40.0,), 1.1, b, 1.21, 1.2, 1e-4, np.zeros((2, 2)),
        ...                     augment([[0.0]], [[1.0]], [[1.0]], nk=1), 1, 0.9, 1e-4)
        >>> sorted(ref.to_dict())[:4]
        ['channel_peak_hz', 'channel_peaks', 'delay_multiplicity', 'eps']
        """
        return {"peak": self.peak, "peak_hz": self.peak_hz, "channel_peaks": list(self.channel_peaks),
                "channel_peak_hz": list(self.channel_peak_hz), "lower_bound": self.lower_bound,
                "delay_multiplicity": self.bound.delay_multiplicity, "gamma": self.gamma,
                "gamma_optimal": self.gamma_optimal, "eps": self.eps, "order": self.order,
                "stability": self.stability, "sentence": self.sentence()}


def _check_eps(eps: Any) -> float:
    e = float(eps)
    if not (math.isfinite(e) and 0.0 < e < 1.0):
        raise ArgumentError(f"eps must be in (0, 1) (the dimensionless control and input-noise weight), got {eps!r}")
    return e


def peak_reference(plant: Any, *, eps: float = 1e-4, margins: tuple[float, ...] = GAMMA_MARGINS) -> PeakReference:
    """The best achievable sensitivity peak by full-order design, as "between L and U"
    (module docstring).

    Parameters
    ----------
    plant : SampledPlant or object with ``A, B, C``
        The sampled plant with its delay line (:func:`~mancal.loop.sampled.sampled_plant`), or
        a continuous strictly proper plant (e.g. a
        :class:`~mancal.loop.plant.RealisticPlant`).
    eps : float
        The regularization in ``(0, 1)``: U decreases towards the infimum as ``eps -> 0``, but
        the Riccati equations grow ill-conditioned (a continuous plant, whose infimum needs an
        unbounded bandwidth, sooner than a sampled one). Where the synthesis at ``eps`` yields
        no stabilizing controller, ``10 eps``, ``100 eps``, ... below ``1`` are tried; the
        result's ``eps`` is the one used.
    margins : tuple of float
        Relative margins above the optimal gamma at which further candidates are built.

    Returns
    -------
    PeakReference

    Raises
    ------
    ResourceError
        slycot (the ``hinf`` extra) is not installed.
    ArgumentError
        A bad plant or ``eps``.
    NumericalError
        No ``eps`` below ``1`` gives a controller that stabilizes the real loop.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> import numpy as np
    >>> from mancal.loop.peak_reference import peak_reference
    >>> # G = (4 - s) / ((s - 1)(s + 1)): inf ||S|| = (4 + 1) / (4 - 1)
    >>> plant = SimpleNamespace(A=[[0.0, 1.0], [1.0, 0.0]], B=[[0.0], [1.0]], C=[[4.0, -1.0]])
    >>> ref = peak_reference(plant, eps=1e-3)
    >>> round(ref.lower_bound, 6), bool(ref.lower_bound <= ref.peak < 1.01 * ref.lower_bound)
    (1.666667, True)
    """
    e = _check_eps(eps)
    slycot = _slycot()
    A, B, C, Ts = plant_matrices(plant)
    discrete = Ts is not None
    n = A.shape[0]
    loop = discrete_augment(plant, n) if discrete else augment(A, B, C, n)
    bound = sensitivity_lower_bound(plant)
    # eps, 10 eps, ... while below one: the first at which the synthesis yields a controller
    ladder = [e * 10.0 ** k for k in range(int(math.floor(-math.log10(e) + 1e-9)) + 1) if e * 10.0 ** k < 1.0 - 1e-9]
    tried, found = [], None
    for e in ladder:
        tried.append(e)
        found = _candidates_at(slycot, (A, B, C), loop, Ts, e, bound.value, margins)
        if found is not None:
            break
    if found is None:
        raise NumericalError(f"the H-infinity synthesis (SB10FD) found no controller that stabilizes the loop at eps = "
                             f"{', '.join(f'{t:g}' for t in tried)} (is the plant stabilizable and detectable?)")
    res, gamma, gamma_opt, K, stab = found
    return PeakReference(peak=float(res.mimo_peak), peak_hz=float(res.mimo_peak_hz), channel_peaks=res.peaks,
                         channel_peak_hz=res.peak_hz, lower_bound=bound.value, bound=bound, gamma=gamma,
                         gamma_optimal=gamma_opt, eps=e, K=K, loop=loop, order=n, stability=float(stab), Ts=Ts)


def _candidates_at(slycot: Any, plant: tuple[np.ndarray, ...], loop: AugmentedLoop, Ts: float | None, eps: float,
                   lower: float, margins: tuple[float, ...]) -> tuple[Any, float, float, np.ndarray, float] | None:
    """The controller with the smallest certified peak among the synthesis' stabilizing
    candidates at ``eps`` (over the coordinates of :func:`_coordinates`):
    ``(peaks, gamma, gamma_optimal, K, stability)``."""
    A, B, C = plant
    discrete = Ts is not None
    m, q = B.shape[1], C.shape[0]
    P = _generalized_plant(A, B, C, eps, _gain_scale(A, B, C, discrete))
    # the synthesis on a spectrum of modulus about one: the bilinear image of a sampled plant
    # is one already; a continuous plant's time is scaled by its fastest mode (norms unchanged)
    w0 = 1.0 if discrete else max(float(np.max(np.abs(np.linalg.eigvals(A)))), 1e-300)
    P = bilinear_to_continuous(*P) if discrete else (P[0] / w0, P[1] / w0, P[2], P[3])
    hi = math.pi / Ts if Ts is not None else 10.0 * w0
    grid = np.logspace(math.log10(hi) - 6.0, math.log10(hi), 300)
    cands, gamma_opt = [], math.inf
    for coords in _coordinates(slycot, *P[:3]):
        def admissible(gamma: float, Pc: tuple = (*coords, P[3])) -> np.ndarray | None:
            blocks = _central(slycot, Pc, m, q, gamma)
            if blocks is None or not np.all(np.isfinite(blocks[0])):
                return None
            K = _loop_gain(blocks, discrete, w0)
            if not _is_stable(_stability(loop, K, discrete), discrete):
                return None
            # ||S|| <= gamma for every controller the synthesis admits: a grid peak above it
            # is a controller the rounding has spoiled
            S = sensor_sensitivity(loop, K, grid, Ts=Ts)
            return K if np.linalg.norm(S, ord=2, axis=(1, 2)).max() <= gamma * (1.0 + SPOILED) else None
        found = _bisect(admissible, lower, margins)
        if found is not None:
            gamma_opt = min(gamma_opt, found[0])
            cands += found[1]
    best = None
    for gamma, K in sorted(cands, key=lambda c: c[0]):
        # the peak is at most the candidate's gamma (to rounding): one above the best
        # certified peak cannot beat it
        if best is not None and gamma > best[0].mimo_peak * (1.0 + 1e-3):
            break
        try:
            res = sensor_sensitivity_peaks(loop, K, Ts=Ts, method="hamiltonian")
        except NumericalError:
            continue
        if res.mimo_peak > gamma * (1.0 + SPOILED):
            continue
        if best is None or res.mimo_peak < best[0].mimo_peak:
            best = (res, gamma, gamma_opt, K, _stability(loop, K, discrete))
    return best


@dataclass(frozen=True)
class PeakPrice:
    """A fixed-order controller's sensitivity peak against the full-order reference.

    Attributes
    ----------
    peak_fixed : float
        Its certified MIMO peak on its loop.
    peak_fixed_hz : float
    channel_peaks : tuple of float
        Its per-channel peaks.
    peak_best : float
        U of the reference.
    lower_bound : float
        L of the reference.
    ratio : float
        ``peak_fixed / peak_best``: the price of the fixed order in the peak.
    ratio_lower : float
        ``peak_fixed / lower_bound >= 1`` for every stabilizing controller.
    fixed_order, full_order : int
    """

    peak_fixed: float
    peak_fixed_hz: float
    channel_peaks: tuple[float, ...]
    peak_best: float
    lower_bound: float
    ratio: float
    ratio_lower: float
    fixed_order: int
    full_order: int

    def sentence(self) -> str:
        """The comparison in words, from the computed values.

        Examples
        --------
        >>> from mancal.loop.peak_reference import PeakPrice
        >>> PeakPrice(1.5, 300.0, (1.4,), 1.2, 1.1, 1.25, 1.5 / 1.1, 4, 20).sentence()[:64]
        'The 4-state controller peaks at 1.5 (3.52 dB, 300 Hz): 1.25 time'
        """
        return (f"The {self.fixed_order}-state controller peaks at {self.peak_fixed:.4g} "
                f"({20.0 * math.log10(self.peak_fixed):.2f} dB, {self.peak_fixed_hz:.4g} Hz): {self.ratio:.4g} times "
                f"the {self.full_order}-state H-infinity reference's {self.peak_best:.5g} and {self.ratio_lower:.4g} "
                f"times the bound {self.lower_bound:.5g} below which no controller reaches.")

    def to_dict(self) -> dict:
        """JSON-ready form.

        Examples
        --------
        >>> from mancal.loop.peak_reference import PeakPrice
        >>> sorted(PeakPrice(1.5, 300.0, (1.4,), 1.2, 1.1, 1.25, 1.5 / 1.1, 4, 20).to_dict())[:3]
        ['channel_peaks', 'fixed_order', 'full_order']
        """
        return {"peak_fixed": self.peak_fixed, "peak_fixed_hz": self.peak_fixed_hz,
                "channel_peaks": list(self.channel_peaks), "peak_best": self.peak_best,
                "lower_bound": self.lower_bound, "ratio": self.ratio, "ratio_lower": self.ratio_lower,
                "fixed_order": self.fixed_order, "full_order": self.full_order, "sentence": self.sentence()}


def peak_price(ref: PeakReference, loop: AugmentedLoop, par: Any, theta: Any) -> PeakPrice:
    """The price of the fixed order in the sensitivity peak: a designed controller's
    certified peak against the reference's ``peak / lower_bound`` (the sibling of
    :func:`mancal.loop.reference.fixed_order_price` for the cost).

    Parameters
    ----------
    ref : PeakReference
        Of the same plant.
    loop : DiscreteAugmented or AugmentedPlant
        The fixed-order design's loop (``nk`` controller states), of the reference's kind.
    par : ControllerParametrization
        Discrete for a sampled loop.
    theta : array_like, shape (p,)

    Returns
    -------
    PeakPrice

    Raises
    ------
    ArgumentError
        The loop is not the reference's plant (kind, sampling period or plant matrices).
    NumericalError
        The fixed-order controller does not stabilize its loop (it has no sensitivity peak).

    Examples
    --------
    See ``tests/test_peak_reference.py`` (the prototype's PD2p against its 20-state reference).
    """
    n = ref.order
    same_kind = type(loop) is type(ref.loop) and (ref.Ts is None or math.isclose(getattr(loop, "Ts", 0.0), ref.Ts))
    if not same_kind or loop.Abar.shape[-1] < n or not np.allclose(loop.Abar[:n, :n], ref.loop.Abar[:n, :n]) \
            or not np.allclose(loop.Cbar[:loop.q, :n], ref.loop.Cbar[:ref.loop.q, :n]):
        raise ArgumentError("the fixed-order loop's plant is not the reference's (kind, Ts, or plant matrices): the "
                            "peaks would not compare like for like")
    K = par.K(theta)
    discrete = ref.Ts is not None
    stab = _stability(loop, K, discrete)
    if not _is_stable(stab, discrete):
        what = "spectral radius" if discrete else "spectral abscissa"
        raise NumericalError(f"the fixed-order controller does not stabilize its loop ({what} {stab:.6g})")
    res = sensor_sensitivity_peaks(loop, K, Ts=ref.Ts, method="hamiltonian")
    return PeakPrice(peak_fixed=float(res.mimo_peak), peak_fixed_hz=float(res.mimo_peak_hz), channel_peaks=res.peaks,
                     peak_best=ref.peak, lower_bound=ref.lower_bound, ratio=float(res.mimo_peak) / ref.peak,
                     ratio_lower=float(res.mimo_peak) / ref.lower_bound, fixed_order=int(loop.nk), full_order=n)
