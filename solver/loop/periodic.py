"""The sampled realistic loop on the time-periodic (LTP) model: a linear time-varying recursion.

On the time-periodic model [5.4] the coil currents act on the rotor through ``B(t)``
(the ``2 w`` ripple of the control gain), so the realistic plant of
:mod:`mancal.loop.plant` becomes ``xp' = A(t) xp + B u`` with::

    A(t) = [[A,          B(t),       0    ],        xp = [x; i; s]
            [0,          -w_a I,     0    ],
            [w_s g_s C_p, 0,        -w_s I]]

(amplifier and sensor unchanged, LTI). With the command ``u`` held over each sample
``[t_k, t_k + T_s]`` the exact sampled plant is the recursion::

    xp(t_{k+1}) = Phi_k xp(t_k) + Gamma_k u_k,     [Phi_k, Gamma_k] = first N rows of
                                                   U(t_k + T_s, t_k) of [[A(t), B], [0, 0]]

(``U`` the transition matrix). ``Phi_k`` and ``Gamma_k`` do not depend on the controller:
they are computed once for the horizon by a product of fourth-order Magnus steps (two
Gauss points per substep,
``Omega = h/2 (M_1 + M_2) + sqrt(3)/12 h^2 [M_2, M_1]``, ``U ~ prod expm(Omega)``); only the
ripple varies in time, slowly against a substep (``2 w h`` about 0.02 rad at the defaults),
so the local error is tiny (the tests compare with ``solve_ivp`` at ``rtol = 1e-12``). The
computation delay, the discrete controller and the augmented static-output-feedback form are
those of :mod:`mancal.loop.sampled`, with the sampled plant's blocks now indexed by ``k``::

    xbar_{k+1} = F_k(theta) xbar_k,    F_k = Abar_k + Bbar_k K(theta) Cbar.

The response from ``xbar_0`` and its derivatives follow exactly by the forward sensitivities
of :mod:`mancal.loop.response` (``D_ki = Bbar_k E_i Cbar``, ``E_i = dK/dtheta_i`` at ``theta``;
``D2_kij = Bbar_k (d^2K / dtheta_i dtheta_j) Cbar``, zero for an affine structure, the curvature
of a block structure's map, :mod:`mancal.loop.ltv_step`)::

    dx_{k+1,i}    = F_k dx_{k,i} + D_ki x_k
    d2x_{k+1,ij}  = F_k d2x_{k,ij} + D_ki dx_{k,j} + D_kj dx_{k,i} + D2_kij x_k

(:func:`periodic_response`). The loop starts at ``t = t0`` (default 0, the phase of the
ripple the simulations start from).

What this proves: the sampled response on the LTP model over the horizon, hence with the
convexity argument of :mod:`mancal.loop.constrained` the coil currents over the horizon.
After the horizon there is no proof on the LTP model (SPEC 9.3): the horizon is chosen for
the response to have decayed, and the result is verified by simulation.

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> from mancal.loop.periodic import periodic_sampled_plant
>>> system = mancal.load_system("prototype")
>>> psp = periodic_sampled_plant(realistic_plant(system), system, steps=3)
>>> psp.A.shape, psp.B.shape, psp.delay
((3, 20, 20), (3, 20, 4), 1)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable, TypeAlias, cast

import numpy as np

from mancal.errors import ArgumentError
from mancal.loop.augment import AugmentedLoop, ControllerParametrization, augment_blocks, check_order
from mancal.loop.elements import DigitalSpec
from mancal.loop.ltv_step import ltv_loop_step
from mancal.loop.response import SampledResponse, propagate

__all__ = ["time_varying_input", "interval_transitions", "periodic_transitions", "PeriodicTransitions",
           "PeriodicSampledPlant", "periodic_sampled_plant", "PeriodicAugmented", "periodic_augment",
           "PeriodicResponse", "periodic_response", "rows_horizon", "ripple_cycle"]

_G = math.sqrt(3.0) / 6.0


def time_varying_input(system: Any) -> Callable[[Any], np.ndarray]:
    """``B(t)`` of a system's time-periodic model: a function of ``t`` (s, array) returning
    shape ``t.shape + (n, m)``.

    The system's own model through the plant protocol (``system.plant.B_t``: the shipped
    motor-bearing or a model package).

    Raises
    ------
    ArgumentError
        The system has no time-periodic model (a system given by its matrices).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.periodic import time_varying_input
    >>> system = mancal.load_system("prototype")
    >>> Bt = time_varying_input(system)
    >>> Bt(np.zeros(2)).shape
    (2, 8, 4)
    """
    plant = getattr(system, "plant", None)
    fn = getattr(plant, "B_t", None) if getattr(system, "is_physical", False) else None
    if fn is None:
        raise ArgumentError(f"system {getattr(system, 'name', '?')!r} has no time-periodic model (B(t)); "
                            "the LTP constraint needs one")
    return lambda t: np.asarray(fn(np.asarray(t, dtype=float)), dtype=float)


def _generator(plant: Any, Bt: np.ndarray) -> np.ndarray:
    """``[[A(t), B], [0, 0]]`` at the times of ``Bt`` (shape (k, n, m)) -> (k, N+m, N+m)."""
    N, m = plant.B.shape
    n = plant.n
    M = np.zeros((Bt.shape[0], N + m, N + m))
    M[:, :N, :N] = plant.A
    M[:, :n, n:n + m] = Bt                      # the current that flows drives the rotor through B(t)
    M[:, :N, N:] = plant.B
    return M


def _expm_small(Om: np.ndarray) -> np.ndarray:
    """``expm`` of a stack of matrices (k, n, n) by a Taylor polynomial after scaling to a
    1-norm ``theta`` of at most 1/2 (then squaring), of the lowest degree ``d`` whose remainder
    bound ``theta^(d+1) / (d+1)!`` is within that of degree 14 at 1/2 (``2e-17``): the rounding of
    the products is the error. The Magnus steps have norms near ``w_s dt`` (0.2 at the defaults:
    degree 11, no squaring; the realistic loop's output intervals, a quarter of that: degree 9)."""
    norm = float(np.max(np.sum(np.abs(Om), axis=-2))) if Om.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = Om / (2.0 ** squarings)
    theta = norm / (2.0 ** squarings)
    bound = 0.5 ** 15 / math.factorial(15)
    degree = next(d for d in range(1, 15) if theta ** (d + 1) / math.factorial(d + 1) <= bound) if theta else 1
    eye = np.eye(Om.shape[-1])
    E = eye + X / degree
    for k in range(degree - 1, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(squarings):
        E = E @ E
    return E


def _check_counts(Ts: float, steps: int, substeps: int) -> tuple[float, int, int]:
    Ts = float(Ts)
    if not math.isfinite(Ts) or Ts <= 0:
        raise ArgumentError(f"Ts must be finite and > 0 (s), got {Ts!r}")
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ArgumentError(f"steps must be a whole number >= 1, got {steps!r}")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
    return Ts, int(steps), int(substeps)


def interval_transitions(plant: Any, B_t: Callable[[Any], np.ndarray], starts: Any, Ts: float,
                         substeps: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """``Phi``, ``Gamma`` of the realistic plant on the LTP model over the intervals
    ``[s, s + Ts]`` for each start time ``s`` (any order, not necessarily consecutive).

    Each interval is a product of ``substeps`` fourth-order Magnus steps (module docstring);
    the intervals are computed in groups of a few thousand exponentials (the memory stays
    bounded for the thousands of intervals of a table of start phases).

    Parameters
    ----------
    plant : RealisticPlant
    B_t : callable
        ``t`` (array, s) -> ``B(t)``, shape ``t.shape + (n, m)``.
    starts : array_like, shape (S,)
        Start times (s).
    Ts : float
        Interval length (s).
    substeps : int

    Returns
    -------
    Phi : ndarray, shape (S, N, N)
    Gamma : ndarray, shape (S, N, m)

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import interval_transitions, periodic_transitions, time_varying_input
    >>> s = mancal.load_system("prototype")
    >>> plant, Bt = realistic_plant(s), time_varying_input(s)
    >>> P1, _ = interval_transitions(plant, Bt, [2e-4], 1e-4)
    >>> P3, _ = periodic_transitions(plant, Bt, 1e-4, 3)
    >>> bool(np.allclose(P1[0], P3[2], rtol=0, atol=1e-13))
    True
    """
    starts = np.asarray(starts, dtype=float).reshape(-1)
    N, m = plant.B.shape
    n = plant.n
    h = float(Ts) / substeps
    Phi = np.empty((starts.size, N, N))
    Gam = np.empty((starts.size, N, m))
    group = max(1, 4096 // substeps)
    for g in range(0, starts.size, group):
        sub = (starts[g:g + group, None] + h * np.arange(substeps)[None, :]).ravel()
        tg = np.concatenate([sub + h * (0.5 - _G), sub + h * (0.5 + _G)])
        Bt = np.asarray(B_t(tg), dtype=float)
        if Bt.shape != (tg.size, n, m):
            raise ArgumentError(f"B_t must return shape (k, {n}, {m}) for k times, got {Bt.shape}")
        M = _generator(plant, Bt)
        M1, M2 = M[: sub.size], M[sub.size:]
        Om = 0.5 * h * (M1 + M2) + (math.sqrt(3.0) / 12.0) * h * h * (M2 @ M1 - M1 @ M2)
        # all the exponentials of the group at once, then the products over the substeps
        # vectorized across the intervals
        E = _expm_small(Om).reshape(-1, substeps, N + m, N + m)
        U = E[:, 0]
        for j in range(1, substeps):
            U = E[:, j] @ U
        Phi[g:g + group], Gam[g:g + group] = U[:, :N, :N], U[:, :N, N:]
    return Phi, Gam


def periodic_transitions(plant: Any, B_t: Callable[[Any], np.ndarray], Ts: float, steps: int, *,
                         t0: float = 0.0, substeps: int = 8,
                         period: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``Phi_k``, ``Gamma_k`` of the realistic plant on the LTP model over ``steps`` samples.

    Parameters
    ----------
    plant : RealisticPlant
        Its ``A`` block ``[:n, n:n+m]`` (the averaged ``B``) is replaced by ``B(t)``.
    B_t : callable
        ``t`` (array, s) -> ``B(t)``, shape ``t.shape + (n, m)`` (:func:`time_varying_input`).
    Ts : float
        Sampling period (s).
    steps : int
        Number of sample intervals ``[t0 + k Ts, t0 + (k+1) Ts]``, ``k = 0..steps-1``.
    t0 : float
        Time of the first sample (s): the ripple's phase.
    substeps : int
        Magnus steps per sample (fourth order, two Gauss points each).
    period : float, optional
        The period (s) of ``B_t``: each interval is then computed once modulo the period
        (:class:`PeriodicTransitions`; a horizon of several periods repeats its intervals).

    Returns
    -------
    Phi : ndarray, shape (steps, N, N)
    Gamma : ndarray, shape (steps, N, m)

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.sampled import zoh
    >>> from mancal.loop.periodic import periodic_transitions
    >>> plant = realistic_plant(mancal.load_system("academic"))
    >>> const = lambda t: np.broadcast_to(plant.A[:4, 4:6], np.shape(t) + (4, 2))
    >>> Phi, Gam = periodic_transitions(plant, const, 1e-4, 2)      # constant B(t): plain ZOH
    >>> Ad, Bd = zoh(plant.A, plant.B, 1e-4)
    >>> bool(np.allclose(Phi[1], Ad, atol=1e-12)), bool(np.allclose(Gam[0], Bd, atol=1e-12))
    (True, True)
    """
    Ts, steps, substeps = _check_counts(Ts, steps, substeps)
    if period is not None:
        Phi, Gam = PeriodicTransitions(plant, B_t, Ts, period, substeps).sequences([t0], steps)
        return Phi[0], Gam[0]
    return interval_transitions(plant, B_t, float(t0) + Ts * np.arange(steps), Ts, substeps)


#: Largest common denominator (of the start phases and the interval, as fractions of the period)
#: for which :class:`PeriodicTransitions` shares intervals; finer grids are computed directly.
_MAX_GRID = 10 ** 9


def _period_fraction(t: float, period: float) -> Fraction | None:
    """``t / period`` as a fraction of denominator <= 10**6 that reproduces it to 1e-12 (else None)."""
    r = t / period
    f = Fraction(r).limit_denominator(10 ** 6)
    return f if abs(float(f) - r) <= 1e-12 * max(1.0, abs(r)) else None


def ripple_cycle(Ts: float, period: float | None, cap: int) -> int:
    """Smallest ``L <= cap`` with ``L Ts`` a whole number of ripple periods (else ``cap``): the
    samples after which the LTP plant's transitions repeat (1 without a ripple).

    Examples
    --------
    >>> from mancal.loop.periodic import ripple_cycle
    >>> ripple_cycle(1e-4, 1.0 / 240.0, 10_000), ripple_cycle(1e-4, 1.0 / 240.0, 50), ripple_cycle(1e-4, None, 9)
    (125, 50, 1)
    """
    if not period:
        return 1
    f = _period_fraction(Ts, period)
    return cap if f is None else min(cap, f.denominator)


class PeriodicTransitions:
    """A table of the LTP plant's transitions over intervals of one length ``Ts``: each
    interval's start time is taken modulo the ripple period and computed once.

    ``B(t)`` has the period ``P``, so ``U(s + Ts, s)`` depends on ``s mod P`` only. Start phases
    ``t0_j`` and the interval that are rational multiples of ``P`` (as fractions of denominator up
    to 10**6, to 1e-12) put every interval start ``t0_j + k Ts`` on one grid ``P / D`` (``D`` the
    least common multiple of the denominators): the distinct starts number at most ``D``, against
    ``phases x steps`` (16 phases of 300 samples at ``Ts / P = 3/125``: 2000 instead of 4800;
    the 64 phases of the check after the design add 6000 more instead of 19200). Each interval is
    computed at the reduced start ``r P / D`` in ``[0, P)``: the same product of Magnus steps as at
    ``t0_j + k Ts``, the two differing only by the rounding of the times (``1e-16`` relative of
    the phase ``2 w t``). Phases off such a grid are computed directly, interval by interval.

    Parameters
    ----------
    plant : RealisticPlant
    B_t : callable
    Ts : float
        Interval length (s).
    period : float
        The period of ``B_t`` (s).
    substeps : int
        Magnus steps per interval.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import PeriodicTransitions, periodic_transitions, time_varying_input
    >>> s = mancal.load_system("prototype")
    >>> plant, Bt, P = realistic_plant(s), time_varying_input(s), s.plant.period
    >>> table = PeriodicTransitions(plant, Bt, 1e-4, P)
    >>> Phi, Gam = table.sequences([0.0, P / 4], 300)
    >>> Phi.shape, table.computed                          # 125 + 125 distinct intervals, not 600
    ((2, 300, 16, 16), 250)
    >>> P0, _ = periodic_transitions(plant, Bt, 1e-4, 300, t0=P / 4)
    >>> bool(np.allclose(Phi[1], P0, rtol=0, atol=1e-12))
    True
    """

    def __init__(self, plant: Any, B_t: Callable[[Any], np.ndarray], Ts: float, period: float, substeps: int = 8):
        period = float(period)
        if not (math.isfinite(period) and period > 0):
            raise ArgumentError(f"period must be finite and > 0 (s), got {period!r}")
        self.Ts, _, self.substeps = _check_counts(Ts, 1, substeps)
        self.plant, self.B_t, self.period = plant, B_t, period
        self._rows: dict[Fraction, int] = {}            # reduced start (fraction of P) -> row of the table
        N, m = plant.B.shape
        self._Phi, self._Gam = np.empty((0, N, N)), np.empty((0, N, m))

    @property
    def computed(self) -> int:
        """Distinct intervals computed so far."""
        return len(self._rows)

    def _grid(self, t0s: np.ndarray) -> tuple[int, np.ndarray, int] | None:
        """``(D, a, b)``: ``t0_j = a_j P / D`` and ``Ts = b P / D``, or None (no common grid)."""
        fr = [_period_fraction(float(t), self.period) for t in t0s] + [_period_fraction(self.Ts, self.period)]
        if any(f is None for f in fr):
            return None
        D = 1
        for f in fr:
            D = D * cast(Fraction, f).denominator // math.gcd(D, cast(Fraction, f).denominator)
            if D > _MAX_GRID:
                return None
        nums = [int(cast(Fraction, f) * D) for f in fr]
        return D, np.array(nums[:-1], dtype=np.int64), nums[-1]

    def sequences(self, t0s: Any, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``Phi_k``, ``Gamma_k`` from each start time over ``steps`` intervals.

        Parameters
        ----------
        t0s : array_like, shape (J,)
            Start times (s).
        steps : int

        Returns
        -------
        Phi : ndarray, shape (J, steps, N, N)
        Gamma : ndarray, shape (J, steps, N, m)
        """
        t0s = np.asarray(t0s, dtype=float).reshape(-1)
        _, steps, _ = _check_counts(self.Ts, steps, self.substeps)
        grid = self._grid(t0s)
        if grid is None:
            out = [interval_transitions(self.plant, self.B_t, t + self.Ts * np.arange(steps), self.Ts, self.substeps)
                   for t in t0s]
            return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])
        D, a, b = grid
        res = (a[:, None] + b * np.arange(steps, dtype=np.int64)[None, :]) % D        # (J, steps)
        uniq, inv = np.unique(res, return_inverse=True)
        keys = [Fraction(int(r), D) for r in uniq]
        new = [k for k in keys if k not in self._rows]
        if new:
            Phi, Gam = interval_transitions(self.plant, self.B_t, self.period * np.array([float(k) for k in new]),
                                            self.Ts, self.substeps)
            base = self._Phi.shape[0]
            self._rows.update({k: base + i for i, k in enumerate(new)})
            self._Phi, self._Gam = np.concatenate([self._Phi, Phi]), np.concatenate([self._Gam, Gam])
        rows = np.array([self._rows[k] for k in keys], dtype=np.int64)[inv.reshape(res.shape)]
        return self._Phi[rows], self._Gam[rows]


@dataclass(frozen=True)
class PeriodicSampledPlant:
    """``xi_{k+1} = A_k xi_k + B_k v_k``, ``y_k = C xi_k`` over ``steps`` samples (LTP model).

    The state ``xi = [xp; w_1; ...; w_d]`` and the delay line are those of
    :class:`mancal.loop.sampled.SampledPlant`.

    Attributes
    ----------
    A : ndarray, shape (steps, Nd, Nd)
    B : ndarray, shape (steps, Nd, m)
    C : ndarray, shape (q, Nd)
    Ts, t0 : float
    delay, N, m, q : int
    dA, dB : ndarray or None, shapes as ``A``, ``B``
        ``dA_k / dt0`` and ``dB_k / dt0``, the blocks' derivatives in the start phase
        (:func:`phase_derivative`), when asked for.
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Ts: float
    t0: float
    delay: int
    N: int
    m: int
    q: int
    dA: np.ndarray | None = field(default=None, repr=False)
    dB: np.ndarray | None = field(default=None, repr=False)

    @property
    def steps(self) -> int:
        """Number of sample intervals."""
        return self.A.shape[0]

    @property
    def Nd(self) -> int:
        """States ``N + delay m``."""
        return self.A.shape[1]


def periodic_sampled_plant(plant: Any, system: Any = None, digital: DigitalSpec | None = None, *,
                           steps: int | None = None, horizon_s: float = 0.02, t0: float = 0.0,
                           substeps: int = 8, B_t: Callable[[Any], np.ndarray] | None = None,
                           phase_sensitivity: bool = False,
                           transitions: PeriodicTransitions | None = None) -> PeriodicSampledPlant:
    """Sample the realistic plant on the LTP model: ZOH, delay line, ``steps`` intervals.

    Parameters
    ----------
    plant : RealisticPlant
    system : mancal.System, optional
        Where ``B(t)`` comes from (:func:`time_varying_input`) unless ``B_t`` is given.
    digital : DigitalSpec, optional
        Default the plant's ``spec.digital``, else :class:`DigitalSpec`.
    steps : int, optional
        Sample intervals; default ``ceil(horizon_s / Ts)``.
    horizon_s, t0 : float
        Horizon and start time (s).
    substeps : int
        Magnus steps per sample (:func:`periodic_transitions`).
    B_t : callable, optional
    phase_sensitivity : bool
        Also the blocks' derivatives in ``t0`` (:func:`phase_derivative`).
    transitions : PeriodicTransitions, optional
        The table the intervals come from (shared by the start phases of a grid); default one
        of this horizon alone when the system's plant has a period (``system.plant.period``),
        else the intervals one by one. Its interval and Magnus steps must be ``Ts`` and
        ``substeps``.

    Returns
    -------
    PeriodicSampledPlant

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import periodic_sampled_plant
    >>> system = mancal.load_system("prototype")
    >>> periodic_sampled_plant(realistic_plant(system), system, horizon_s=1e-3).steps
    10
    """
    if digital is None:
        spec = getattr(plant, "spec", None)
        digital = getattr(spec, "digital", None) or DigitalSpec()
    if not isinstance(digital, DigitalSpec):
        raise ArgumentError(f"digital must be a DigitalSpec, got {type(digital).__name__}")
    period = None
    if B_t is None:
        if system is None:
            raise ArgumentError("periodic_sampled_plant needs the system (for B(t)) or B_t")
        B_t = time_varying_input(system)
        # the period of the system's own B(t) (the plant protocol's), not of a B_t given
        period = getattr(system.plant, "period", None)
    Ts = digital.Ts
    if steps is None:
        hz = float(horizon_s)
        if not math.isfinite(hz) or hz <= 0:
            raise ArgumentError(f"horizon_s must be finite and > 0 (s), got {horizon_s!r}")
        steps = max(1, int(math.ceil(hz / Ts - 1e-9)))
    if transitions is not None:
        if (transitions.Ts, transitions.substeps) != (float(Ts), substeps):
            raise ArgumentError(f"transitions: a table of {transitions.Ts:g} s intervals in {transitions.substeps} "
                                f"Magnus steps cannot serve Ts = {Ts:g} s in {substeps}")
        Phi, Gam = transitions.sequences([t0], steps)
        Phi_c, Gam_c = Phi[0], Gam[0]
    else:
        Phi_c, Gam_c = periodic_transitions(plant, B_t, Ts, steps, t0=t0, substeps=substeps,
                                            period=period if period else None)
    N, m = plant.B.shape
    q = plant.C.shape[0]
    d = digital.delay_samples
    A, B = _delay_line(Phi_c, Gam_c, d, m, True)
    dA = dB = None
    if phase_sensitivity:
        dA, dB = _delay_line(*phase_derivative(plant, B_t, Ts, t0, Phi_c, Gam_c), d, m, False)
    C = np.zeros((q, A.shape[1]))
    C[:, :N] = plant.C
    return PeriodicSampledPlant(A=A, B=B, C=C, Ts=Ts, t0=float(t0), delay=d, N=N, m=m, q=q, dA=dA, dB=dB)


def _delay_line(Phi_c: np.ndarray, Gam_c: np.ndarray, d: int, m: int, shift: bool) -> tuple[np.ndarray, np.ndarray]:
    """``A_k``, ``B_k`` of the plant with a delay line of ``d`` commands from ``Phi_k``, ``Gamma_k``
    (``shift``: with the line's shift register and command input; without them for the
    blocks' derivatives in ``t0``, where those constant parts vanish)."""
    steps, N = Phi_c.shape[0], Phi_c.shape[1]
    Nd = N + d * m
    A = np.zeros((steps, Nd, Nd))
    A[:, :N, :N] = Phi_c
    B = np.zeros((steps, Nd, m))
    if d == 0:
        B[:, :N] = Gam_c
        return A, B
    A[:, :N, N + (d - 1) * m:] = Gam_c              # the held input is the oldest command
    if shift:
        for lag in range(1, d):
            A[:, N + lag * m:N + (lag + 1) * m, N + (lag - 1) * m:N + lag * m] = np.eye(m)
        B[:, N:N + m] = np.eye(m)
    return A, B


def phase_derivative(plant: Any, B_t: Callable[[Any], np.ndarray], Ts: float, t0: float, Phi: np.ndarray,
                     Gam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``dPhi_k / dt0`` and ``dGamma_k / dt0``: how the sampled LTP plant's blocks move with the
    ripple phase at which the loop starts.

    ``U_k = U(t0 + (k+1) Ts, t0 + k Ts)`` of the generator ``M(t) = [[A(t), B], [0, 0]]`` obeys
    ``d U_k / dt0 = M(t_{k+1}) U_k - U_k M(t_k)`` (differentiate ``U(b, a)`` in both ends), with
    ``U_k = [[Phi_k, Gamma_k], [0, I]]``; exact for the true transitions, so the Magnus error of
    ``Phi_k`` is the only error.

    Parameters
    ----------
    plant : RealisticPlant
    B_t : callable
    Ts, t0 : float
        Sampling period and start time (s).
    Phi : ndarray, shape (steps, N, N)
    Gam : ndarray, shape (steps, N, m)
        From :func:`periodic_transitions` at ``t0``.

    Returns
    -------
    dPhi : ndarray, shape (steps, N, N)
    dGam : ndarray, shape (steps, N, m)

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import periodic_transitions, phase_derivative, time_varying_input
    >>> s = mancal.load_system("prototype")
    >>> plant, Bt = realistic_plant(s), time_varying_input(s)
    >>> P0, G0 = periodic_transitions(plant, Bt, 1e-4, 2, t0=1e-3)
    >>> dP, dG = phase_derivative(plant, Bt, 1e-4, 1e-3, P0, G0)
    >>> P1, _ = periodic_transitions(plant, Bt, 1e-4, 2, t0=1e-3 + 1e-7)
    >>> bool(np.allclose((P1 - P0) / 1e-7, dP, rtol=1e-3, atol=1e-6 * np.abs(dP).max()))
    True
    """
    steps, N = Phi.shape[0], Phi.shape[1]
    m = Gam.shape[2]
    tb = float(t0) + float(Ts) * np.arange(steps + 1)
    M = _generator(plant, np.asarray(B_t(tb), dtype=float))
    U = np.zeros((steps, N + m, N + m))
    U[:, :N, :N], U[:, :N, N:] = Phi, Gam
    U[:, N:, N:] = np.eye(m)
    dU = M[1:] @ U - U @ M[:-1]
    return np.ascontiguousarray(dU[:, :N, :N]), np.ascontiguousarray(dU[:, :N, N:])


@dataclass(frozen=True)
class PeriodicAugmented(AugmentedLoop):
    """The LTP sampled plant augmented with a discrete controller of order ``nk``.

    ``xbar_{k+1} = (Abar_k + Bbar_k K Cbar) xbar_k`` with the blocks of
    :func:`mancal.loop.sampled.discrete_augment` at each sample (the fields and
    ``closed_loop`` of :class:`mancal.loop.augment.AugmentedLoop`, with one ``Abar_k``,
    ``Bbar_k`` per sample).

    Attributes
    ----------
    Abar : ndarray, shape (steps, nbar, nbar)
    Bbar : ndarray, shape (steps, nbar, m + nk)
    Cbar : ndarray, shape (q + nk, nbar)
    Nd, m, q, nk : int
    Ts, t0 : float
    dAbar, dBbar : ndarray or None
        ``dAbar_k / dt0``, ``dBbar_k / dt0`` (a plant sampled with ``phase_sensitivity``).
    """

    Nd: int
    Ts: float
    t0: float
    dAbar: np.ndarray | None = field(default=None, repr=False)
    dBbar: np.ndarray | None = field(default=None, repr=False)

    @property
    def steps(self) -> int:
        """Number of sample intervals."""
        return self.Abar.shape[0]

    @property
    def samples(self) -> int:
        """Constraint rows per initial point: the samples ``k = 0..steps``."""
        return self.steps + 1

    #: :meth:`response` takes ``steps`` (a shorter horizon: the rows a problem keeps end early)
    partial_response = True

    def response(self, par: ControllerParametrization, theta: Any, x0: Any, second: bool = True,
                 steps: int | None = None) -> "PeriodicResponse":
        """:func:`periodic_response` of this loop (the interface the constraint rows use), over
        the first ``steps`` samples (default all).

        Examples
        --------
        >>> import mancal, numpy as np
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.augment import decentralized_p
        >>> from mancal.loop.sampled import discretize_parametrization
        >>> from mancal.loop.periodic import periodic_sampled_plant, periodic_augment
        >>> s = mancal.load_system("prototype")
        >>> pa = periodic_augment(periodic_sampled_plant(realistic_plant(s), s, steps=2), nk=0)
        >>> pa.response(decentralized_p(4, 4, tied=True), [-1e4], np.eye(pa.nbar)[0]).X.shape
        (3, 20)
        """
        return periodic_response(self, par, theta, x0, second, steps)


def periodic_augment(psp: PeriodicSampledPlant, nk: int) -> PeriodicAugmented:
    """Augment a :class:`PeriodicSampledPlant` for a discrete controller of order ``nk``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import periodic_sampled_plant, periodic_augment
    >>> s = mancal.load_system("prototype")
    >>> periodic_augment(periodic_sampled_plant(realistic_plant(s), s, steps=2), nk=4).Abar.shape
    (2, 24, 24)
    """
    nk = check_order(nk)
    Nd, m, q = psp.Nd, psp.m, psp.q
    Abar, Bbar, Cbar = augment_blocks(psp.A, psp.B, psp.C, nk)
    dAbar = dBbar = None
    if psp.dA is not None and psp.dB is not None:
        dAbar = np.zeros_like(Abar)
        dAbar[:, :Nd, :Nd] = psp.dA
        dBbar = np.zeros_like(Bbar)
        dBbar[:, :Nd, :m] = psp.dB
    return PeriodicAugmented(Abar=Abar, Bbar=Bbar, Cbar=Cbar, Nd=Nd, m=m, q=q, nk=nk, Ts=psp.Ts, t0=psp.t0,
                             dAbar=dAbar, dBbar=dBbar)


def rows_horizon(rows: Any, steps: int, block: int = 64) -> tuple[int, np.ndarray]:
    """The horizon a set of constraint rows needs and their indices in a response over it.

    The rows of a response come in blocks of ``steps + 1`` samples (a point, a start phase and
    sign of a phase grid: ``row = block (steps + 1) + k``). Rows that end at sample ``k_max``
    need the recursion up to there only: the horizon is ``k_max`` rounded up to a multiple of
    ``block`` (the limits of one problem then share a response), at most ``steps``.

    Parameters
    ----------
    rows : array_like of int
        Row indices in the full response.
    steps : int
        The full response's samples after the initial one.
    block : int

    Returns
    -------
    horizon : int
    rows : ndarray of int
        The same rows in a response over ``horizon`` samples.

    Examples
    --------
    >>> from mancal.loop.periodic import rows_horizon
    >>> h, r = rows_horizon([3, 301 + 40], 300)           # sample 3 of block 0, 40 of block 1
    >>> h, r.tolist()
    (64, [3, 105])
    """
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    per = int(steps) + 1
    k = rows % per
    horizon = int(steps) if k.size == 0 else min(int(steps), block * (int(np.max(k)) // block + 1))
    return horizon, (rows // per) * (horizon + 1) + k


#: The sampled response with its ``theta`` derivatives (:class:`mancal.loop.response.SampledResponse`):
#: ``X`` (..., steps + 1, nbar), ``dX`` (..., steps + 1, p, nbar), ``d2X`` (..., steps + 1, p, p, nbar).
PeriodicResponse: TypeAlias = SampledResponse


def periodic_response(loop: PeriodicAugmented, par: ControllerParametrization, theta: Any, x0: Any,
                      second: bool = True, steps: int | None = None) -> PeriodicResponse:
    """The LTV loop's response from ``x0`` and its exact first (and second) derivatives.

    Parameters
    ----------
    loop : PeriodicAugmented
    par : ControllerParametrization or BlockStructure
        The discrete structure (:func:`mancal.loop.sampled.discretize_parametrization`); a
        nonaffine one (blocks) enters with its Jacobian at ``theta`` and its curvature.
    theta : array_like, shape (p,)
    x0 : array_like, shape (nbar,) or (b, nbar)
        One initial state or a batch (the results then have a leading axis b).
    second : bool
        Also the second derivatives.
    steps : int, optional
        Only the first ``steps`` samples after the initial one (default all ``loop.steps``).

    Returns
    -------
    PeriodicResponse

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.sampled import discretize_parametrization
    >>> from mancal.loop.periodic import periodic_sampled_plant, periodic_augment, periodic_response
    >>> s = mancal.load_system("prototype")
    >>> par = discretize_parametrization(filtered_pd(4, 4, tau=1e-4, tied=True), 1e-4)
    >>> pa = periodic_augment(periodic_sampled_plant(realistic_plant(s), s, steps=5), par.nk)
    >>> r = periodic_response(pa, par, [-11155.7, -21.733], np.eye(24)[0] * 1e-4)
    >>> r.X.shape, r.dX.shape, r.d2X.shape
    ((6, 24), (6, 2, 24), (6, 2, 2, 24))
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if (par.m, par.q, par.nk) != (loop.m, loop.q, loop.nk):
        raise ArgumentError(f"parametrization (m, q, nk) = {(par.m, par.q, par.nk)} does not fit the loop's "
                            f"{(loop.m, loop.q, loop.nk)}")
    if steps is None:
        steps = loop.steps
    if isinstance(steps, bool) or int(steps) != steps or not 0 <= steps <= loop.steps:
        raise ArgumentError(f"steps must be a whole number in [0, {loop.steps}], got {steps!r}")
    steps = int(steps)
    # dF_k/dtheta at theta (E of an affine structure, a block structure's local Jacobian) and a
    # nonaffine map's curvature Bbar_k d2K Cbar in the second derivatives
    step = ltv_loop_step(loop.Abar[:steps], loop.Bbar[:steps], loop.Cbar, par, theta, second)
    x = np.asarray(x0, dtype=float)
    if x.ndim < 1 or x.shape[-1] != step.n:
        raise ArgumentError(f"x0 must have {step.n} entries (loop states), got {x.shape[-1] if x.ndim else 1}")
    return propagate(step, x, second=second)
