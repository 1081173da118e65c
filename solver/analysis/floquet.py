"""Floquet analysis of the time-periodic closed loop [5.4] under ``u = F x``.

The loop is ``x' = (A + B(t) F) x`` with ``B(t) = B (1 - cos(2wt + 2beta))``, i.e.

    x' = (A0 - cos(2 pi t/T + phi) A1) x,   A0 = A + B F,  A1 = B F,  T = pi/w,  phi = 2 beta.

The ripple is read from the system's own model: ``B0``, ``B1`` and ``phi`` of
``B_t = B0 - B1 cos(2wt + phi)`` are the harmonics of ``system.plant.B_t`` over one period
(:func:`package_ripple`; for the shipped model ``B0 = B1 = B`` and ``phi = 2 beta``), and
``A0 = A + B0 F``, ``A1 = B1 F``. A system given by its matrices has no ripple of its own: it is
analysed with ``B0 = B1 = B`` at a given ``omega`` and ``phase``.

Monodromy
---------
The fundamental matrix ``Phi(t, 0)`` is integrated over one period in the normalised time
``tau = t/T`` (so that every frequency of a sweep shares one grid and the whole sweep is one
batched computation) with the classical fourth-order Runge-Kutta method at a fixed step, run
twice (``K`` and ``2K`` steps) and Richardson-extrapolated: ``M = Phi_2K + (Phi_2K - Phi_K)/15``.
The difference of the two runs is the error estimate of the fine run (the extrapolated
result is more accurate still: on the prototype sweep, 1e-7 true error for a 6e-7 estimate);
``K`` (a power of two, at least 32) starts from ``h T rho <= 0.8`` with ``rho`` the largest
eigenvalue modulus of the coefficient (well inside RK4's stability interval, ``|h lambda| < 2.78``)
and is doubled until the estimate is below ``tol`` (default ``1e-9`` relative for one loop,
``1e-6`` in a sweep, where the multiplier moduli only decide stability and draw a curve). A fixed
step suits the problem: the coefficients are smooth and periodic (one harmonic), there is no
stiffness (``|eig| T`` of order 10 at the nominal ``w``), and a common grid makes a sweep a
handful of batched 8x8 products — frequencies needing the same step count (longer periods
need more) are integrated together, and within a pass all step matrices of a block are formed
at once and multiplied pairwise (see :func:`_rk4`), so that the Python loop runs over 128
blocks, not over the steps.

Amplification
-------------
``max_{0 <= t <= T} ||S Phi(t, 0) S^-1||_2`` with ``S = diag(I_p, I_p / w_n)``: displacements in
metres, velocities divided by ``w_n = sqrt(max |eig(A21)|)``, the open-loop negative-stiffness
frequency of the plant (about 620 rad/s for the prototype). The scale is a property of the
plant, not of the gain, so the amplification of different designs is measured in the same norm,
and a state at rest has the norm of its displacement. It is sampled at 128 equally spaced
points of the period, a relative sampling error of order ``(T rho / 128)^2 / 8`` (about 1e-3
at the nominal ``w``; the tests compare it with a dense independent evaluation). The all-time
peak ``sup_{t >= 0}`` and the worst over the ripple phase at the start are also reported by
:func:`floquet_analysis`.

Threshold
---------
An initial displacement ``z0`` at rest has ``||S x0|| = ||z0||``; the radial displacement at
bearing ``j`` is ``||T_j z_S|| <= ||T_j||_2 ||S x(t)||`` (``T_j`` the two rows of the
sensor-to-bearing map for ``x_j, y_j``). So an amplification below
``h / (max_j ||T_j||_2 ||z0||)`` guarantees that no initial displacement of norm ``||z0||`` (the
thesis's ``1e-4 m``) reaches the gap ``h = 4e-4 m`` in the linearised loop. With the bearings
between the sensors ``||T_j|| < 1``, so the threshold is above ``h/||z0|| = 4`` (5.08 for the
prototype, whose bearing rows are ``[0.746, 0.254]`` and ``[0.258, 0.742]``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from mancal.errors import ArgumentError, ParameterError
from mancal.guards import check_floquet_budget
from mancal.model.loaded_plant import LoadedPlant
from mancal.model.operating_point import loaded_state_space
from mancal.simulation.simulate import natural_frequency, physical_limits

__all__ = [
    "PeriodicLoop",
    "periodic_loop",
    "FloquetResult",
    "fundamental_matrix",
    "floquet_analysis",
    "amplification_threshold",
    "package_ripple",
    "models_at",
    "amplification_scale",
]


@dataclass(frozen=True, eq=False)
class PeriodicLoop:
    """The closed loop ``x' = (A0 - cos(2 pi t / T + phi) A1) x``, batched.

    Attributes
    ----------
    A0 : ndarray, shape (N, n, n)
        Averaged closed-loop matrix ``A + B F``.
    A1 : ndarray, shape (N, n, n)
        Ripple amplitude ``B F``.
    phase : ndarray, shape (N,)
        ``phi = 2 beta`` (rad).
    period : ndarray, shape (N,)
        ``T = pi / w`` (s).
    """

    A0: np.ndarray
    A1: np.ndarray
    phase: np.ndarray
    period: np.ndarray


def periodic_loop(A, B, F, omega, phase) -> PeriodicLoop:
    """Build a :class:`PeriodicLoop` from (stacks of) ``A``, ``B``, a gain and the ripple data.

    Parameters
    ----------
    A : array_like, shape (n, n) or (N, n, n)
        Averaged state matrices of the ``N`` plants.
    B : array_like, shape (n, m) or (N, n, m)
        Their averaged input matrices (the ripple is ``B cos(2wt + phi)``).
    F : array_like, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    omega : float or array_like, shape (N,)
        Electrical frequency ``w`` (rad/s); the ripple is at ``2w``, period ``pi/w``.
    phase : float or array_like, shape (N,)
        ``2 beta`` (rad).

    Returns
    -------
    PeriodicLoop
        ``A0 = A + B F`` and ``A1 = B F`` (shape (N, n, n)), the phases (rad) and the periods
        ``pi / w`` (s), shape (N,).

    Raises
    ------
    ArgumentError
        Shapes that do not fit, or a frequency that is not positive.

    Examples
    --------
    >>> import mancal
    >>> from mancal.model.evaluate import magnetics
    >>> proto = mancal.load_system("prototype")
    >>> loop = periodic_loop(proto.A, proto.B, mancal.design(proto, "lqr").F, proto.parameters.w,
    ...                      2 * magnetics(proto.parameters).beta)
    >>> loop.A0.shape, round(float(loop.period[0]) * 1e3, 4)        # period in ms
    ((1, 8, 8), 4.1667)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    F = np.asarray(F, dtype=float)
    if A.ndim == 2:
        A = A[None]
    if B.ndim == 2:
        B = B[None]
    n = A.shape[-1]
    if A.shape[-2] != n:
        raise ArgumentError(f"A must be square, got shape {A.shape}")
    if B.shape[-2] != n:
        raise ArgumentError(f"B must have {n} rows, got shape {B.shape}")
    m = B.shape[-1]
    if F.shape != (m, n):
        raise ArgumentError(f"gain F must have shape ({m}, {n}) (inputs x states), got {F.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(F))):
        raise ArgumentError("A, B and F must be finite")
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if np.any(~np.isfinite(omega)) or np.any(omega <= 0):
        raise ArgumentError(f"omega (electrical frequency, rad/s) must be positive, got {omega}")
    phase = np.atleast_1d(np.asarray(phase, dtype=float))
    N = max(A.shape[0], B.shape[0], omega.size, phase.size)
    A1 = np.broadcast_to(B @ F, (N, n, n))
    A0 = np.broadcast_to(A, (N, n, n)) + A1
    return PeriodicLoop(A0=np.ascontiguousarray(A0), A1=np.ascontiguousarray(A1),
                        phase=np.broadcast_to(phase, (N,)).copy(),
                        period=np.broadcast_to(math.pi / omega, (N,)).copy())


def _scaled_norm(X: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``||S X S^-1||_2`` for a stack X (..., n, n) and the diagonal of S, s (n,).

    Through the largest eigenvalue of the Gram matrix (symmetric eigensolver, faster than an
    SVD for small stacked matrices; the square root keeps the relative accuracy ~1e-15 that
    matters here, far below the 1e-3 sampling error of the amplification).
    """
    Y = X * (s[:, None] / s[None, :])
    G = np.swapaxes(Y, -1, -2) @ Y
    return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[..., -1], 0.0))


#: Samples per period at which the within-period amplification is evaluated (at most; every
#: step when a pass has fewer steps).
AMPLIFICATION_SAMPLES = 128


def _rk4(loop: PeriodicLoop, steps: int, s: np.ndarray | None = None, store: bool = False):
    """One RK4 pass over a period, vectorised over the steps.

    For a linear ODE one classical RK4 step is the matrix
    ``P = I + h/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k1 = M0``, ``k2 = Mh (I + h/2 k1)``,
    ``k3 = Mh (I + h/2 k2)``, ``k4 = M1 (I + h k3)`` (``M0, Mh, M1`` the coefficient at the
    step's start, middle and end), independent of the state. The period is cut into
    ``nb = min(steps, AMPLIFICATION_SAMPLES)`` blocks; within a block all step matrices are
    formed at once and multiplied by a pairwise (tree) reduction, and the blocks are chained in
    a short loop, which gives ``Phi`` at the block ends — where the amplification is sampled.

    Returns
    -------
    (Phi(T) (N, n, n), max scaled norm over the samples (N,) or None, Phi at the nb + 1 block
    boundaries (N, nb + 1, n, n) or None)
    """
    N, n = loop.A0.shape[0], loop.A0.shape[-1]
    h = 1.0 / steps
    nb = min(steps, AMPLIFICATION_SAMPLES)
    b = steps // nb  # steps is a power of two, so is b
    T = loop.period[:, None, None, None]
    TA0, TA1 = (T * loop.A0[:, None]), (T * loop.A1[:, None])  # (N, 1, n, n)
    eye = np.eye(n)
    j = np.arange(b)
    Phi = np.broadcast_to(eye, (N, n, n)).copy()
    amp = np.ones(N) if s is not None else None
    stored = [Phi.copy()] if store else None
    for blk in range(nb):
        tau0 = (blk * b + j) * h  # (b,)
        ang = 2 * math.pi * tau0[None, :] + loop.phase[:, None]  # (N, b)
        c0 = np.cos(ang)[..., None, None]
        ch = np.cos(ang + math.pi * h)[..., None, None]
        c1 = np.cos(ang + 2 * math.pi * h)[..., None, None]
        M0 = TA0 - c0 * TA1
        Mh = TA0 - ch * TA1
        M1 = TA0 - c1 * TA1
        k2 = Mh + (0.5 * h) * (Mh @ M0)
        k3 = Mh + (0.5 * h) * (Mh @ k2)
        k4 = M1 + h * (M1 @ k3)
        P = eye + (h / 6.0) * (M0 + 2.0 * k2 + 2.0 * k3 + k4)  # (N, b, n, n)
        while P.shape[1] > 1:  # later steps multiply on the left
            P = P[:, 1::2] @ P[:, 0::2]
        Phi = P[:, 0] @ Phi
        if s is not None:
            np.maximum(amp, _scaled_norm(Phi, s), out=amp)
        if store:
            stored.append(Phi.copy())
    return Phi, amp, (np.stack(stored, axis=1) if store else None)


def _initial_steps(loop: PeriodicLoop) -> np.ndarray:
    """Starting coarse RK4 steps per period for each loop: ``h T rho <= 0.8`` (power of two, >= 32).

    ``rho`` is the largest eigenvalue modulus of the coefficient over the period (its extremes
    ``A0 -+ A1`` and its mean ``A0``); the Richardson loop then doubles the count as needed.
    """
    rho = np.max(np.stack([np.max(np.abs(np.linalg.eigvals(M)), axis=-1)
                           for M in (loop.A0, loop.A0 - loop.A1, loop.A0 + loop.A1)]), axis=0)
    size = loop.period * rho / 0.8
    return np.left_shift(1, np.maximum(5, np.ceil(np.log2(np.maximum(size, 1.0)))).astype(int))


def _subset(loop: PeriodicLoop, idx: np.ndarray) -> PeriodicLoop:
    return PeriodicLoop(A0=loop.A0[idx], A1=loop.A1[idx], phase=loop.phase[idx], period=loop.period[idx])


def fundamental_matrix(loop: PeriodicLoop, *, scale=None, steps: int | None = None, tol: float = 1e-9,
                       max_steps: int = 1 << 16, store: bool = False):
    """Monodromy ``Phi(T, 0)`` of a batch of periodic loops, with the within-period amplification.

    Parameters
    ----------
    loop : PeriodicLoop
        The batch of ``N`` periodic closed loops (:func:`periodic_loop`).
    scale : array_like, shape (n,), optional
        Diagonal of ``S``; default ``[1]*p + [1/w_n]*p`` with :func:`natural_frequency` of
        the first ``A0 - A1`` (the plant ``A``).
    steps : int, optional
        RK4 steps per period for the coarse pass (the fine pass uses twice as many), for every
        loop of the batch. Default: per loop, from ``T rho`` (:func:`_initial_steps`), loops
        needing the same count integrated together, the count doubled until the Richardson
        error estimate is below ``tol``.
    tol : float
        Relative error target for the monodromy (fine pass).
    max_steps : int
        Upper limit for the automatic fine-pass step count.
    store : bool
        Also return ``Phi`` at the amplification samples of the fine pass (needs a single step
        count: a batch of one loop, or ``steps`` given).

    Returns
    -------
    monodromy : ndarray, shape (N, n, n)
        Richardson-extrapolated.
    amplification : ndarray, shape (N,)
        ``max_t ||S Phi(t, 0) S^-1||`` sampled on at least :data:`AMPLIFICATION_SAMPLES` points
        of the fine pass.
    error : ndarray, shape (N,)
        Richardson estimate of the relative error of the fine pass (the extrapolated monodromy
        is more accurate still).
    steps : ndarray of int, shape (N,)
        Fine-pass steps per period used for each loop.
    stored : ndarray, shape (N, min(2*steps, AMPLIFICATION_SAMPLES) + 1, n, n) or None
        At ``t = k T / (samples)``, ``k = 0 .. samples``.

    Examples
    --------
    The prototype's LQR loop: the largest Floquet multiplier is the spectral radius of the
    monodromy.

    >>> import numpy as np, mancal
    >>> from mancal.model.evaluate import magnetics
    >>> proto = mancal.load_system("prototype")
    >>> loop = periodic_loop(proto.A, proto.B, mancal.design(proto, "lqr").F, proto.parameters.w,
    ...                      2 * magnetics(proto.parameters).beta)
    >>> M, amplification, error, steps, stored = fundamental_matrix(loop)
    >>> M.shape, round(float(np.abs(np.linalg.eigvals(M[0])).max()), 4), bool(error[0] < 1e-9), stored
    ((1, 8, 8), 0.1459, True, None)
    """
    N, n = loop.A0.shape[0], loop.A0.shape[-1]
    if scale is None:
        p = n // 2
        wn = natural_frequency(loop.A0[0] - loop.A1[0])
        scale = np.r_[np.ones(p), np.full(n - p, 1.0 / wn)]
    s = np.asarray(scale, dtype=float)
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 2):
        raise ArgumentError(f"max_steps must be an integer >= 2, got {max_steps!r}")
    if s.shape != (n,) or np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise ArgumentError(f"scale must be {n} positive numbers")
    auto = steps is None
    if auto:
        k0 = _initial_steps(loop)
    elif isinstance(steps, (int, np.integer)) and steps >= 1:
        k0 = np.full(N, int(steps))
    else:
        raise ArgumentError(f"steps must be a positive integer, got {steps!r}")
    if store and np.unique(k0).size > 1:
        raise ArgumentError("store needs one step count for the whole batch (give steps)")
    M = np.empty((N, n, n))
    amp = np.empty(N)
    err = np.empty(N)
    used = np.empty(N, dtype=int)
    stored = None
    for k in np.unique(k0):
        idx = np.nonzero(k0 == k)[0]
        sub, K = _subset(loop, idx), int(k)
        while True:
            coarse, _, _ = _rk4(sub, K)
            fine, a, st = _rk4(sub, 2 * K, s, store)
            diff = fine - coarse
            e = _scaled_norm(diff, s) / 15.0 / np.maximum(_scaled_norm(fine, s), 1e-300)
            if not auto or np.all(e <= tol) or 4 * K > max_steps:
                break
            K *= 2
        M[idx], amp[idx], err[idx], used[idx] = fine + diff / 15.0, a, e, 2 * K
        stored = st
    return M, amp, err, used, stored


@dataclass(frozen=True, eq=False)
class FloquetResult:
    """Floquet stability of one periodic closed loop.

    Attributes
    ----------
    multipliers : ndarray of complex, shape (n,)
        Eigenvalues of the monodromy, by decreasing modulus.
    max_abs_multiplier : float
    equivalent_exponent : float
        ``ln(max |mu|) / T`` (1/s): the averaged growth rate; < 0 is stable.
    lti_spectral_abscissa : float
        ``max Re eig(A + B F)`` of the averaged model.
    period_s : float
        ``T = pi/w``.
    max_amplification : float
        ``max_{0<=t<=T} ||S Phi(t, 0) S^-1||`` (ripple phase of ``t = 0`` as in the simulations).
    peak_amplification : float
        ``sup_{t >= 0} ||S Phi(t, 0) S^-1||`` over at most 1000 periods (``inf`` if not
        Floquet-stable).
    worst_phase_amplification : float
        ``max`` over start times ``t0`` (16 per period) of ``max_{0<=s<=T} ||S Phi(t0+s, t0) S^-1||``
        (each start integrated directly, as a loop with the ripple phase advanced).
    lti_amplification : float
        ``max_{0<=t<=T} ||S exp(A_F t) S^-1||`` of the averaged loop, for comparison.
    scale_frequency : float
        ``w_n`` dividing the velocities in ``S`` (rad/s).
    omega : float
        Electrical frequency ``w`` (rad/s).
    monodromy : ndarray, shape (n, n)
    error_estimate : float
        Relative error estimate of the monodromy.
    steps : int
        RK4 steps per period.
    """

    multipliers: np.ndarray = field(repr=False)
    max_abs_multiplier: float
    equivalent_exponent: float
    lti_spectral_abscissa: float
    period_s: float
    max_amplification: float
    peak_amplification: float
    worst_phase_amplification: float
    lti_amplification: float
    scale_frequency: float
    omega: float
    monodromy: np.ndarray = field(repr=False)
    error_estimate: float
    steps: int

    @property
    def stable(self) -> bool:
        """Floquet-stable: every multiplier inside the unit circle."""
        return self.max_abs_multiplier < 1.0

    def to_dict(self) -> dict:
        return {
            "max_abs_multiplier": self.max_abs_multiplier,
            "equivalent_exponent": self.equivalent_exponent,
            "lti_spectral_abscissa": self.lti_spectral_abscissa,
            "period_s": self.period_s,
            "max_amplification": self.max_amplification,
            "peak_amplification": self.peak_amplification,
            "worst_phase_amplification": self.worst_phase_amplification,
            "lti_amplification": self.lti_amplification,
            "floquet_stable": self.stable,
            "multipliers": self.multipliers,
            "scale_frequency_rad_s": self.scale_frequency,
            "omega_rad_s": self.omega,
            "monodromy_error_estimate": self.error_estimate,
            "steps_per_period": self.steps,
        }


def package_ripple(system, samples: int = 16) -> tuple[np.ndarray, np.ndarray, float]:
    """``(B0, B1, phi)`` with ``B_t(t) = B0 - B1 cos(2 w t + phi)`` of a time-periodic model.

    The shipped motor-bearing or a model package: the harmonics of ``system.plant.B_t`` over
    one period ``pi/w`` (``samples`` equally spaced points: the trapezoidal rule is exact for
    the harmonics 0 and ``2w``); the mean is ``B0`` and the ``2w`` harmonic must be one real
    matrix times a phase (as in [5.4], where ``B0 = B1 = B`` and ``phi = 2 beta``), checked at
    the samples to 1e-9 relative.

    Parameters
    ----------
    system : System
        The shipped motor-bearing or a model package with a time-periodic model.
    samples : int
        Points per period of the harmonic analysis.

    Returns
    -------
    B0 : ndarray, shape (n, m)
        The mean input matrix.
    B1 : ndarray, shape (n, m)
        The amplitude of the ``2w`` harmonic.
    phi : float
        Its phase (rad).

    Raises
    ------
    ArgumentError
        Not a time-periodic model, or its ``B_t`` is not of that form (higher harmonics, or
        entries rippling with different phases): the Floquet analysis here does not apply.

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> s = mancal.load_system(write_test_package(tempfile.mkdtemp()))
    >>> B0, B1, phi = package_ripple(s)
    >>> bool(np.allclose(B0, s.B)), bool(np.allclose(B1, s.B)), round(phi, 4)
    (True, True, -1.4237)
    """
    plant = system.plant
    if not getattr(plant, "time_periodic", False) or not plant.period:
        raise ArgumentError(f"system {system.name!r} is not time-periodic: its model has no ripple "
                            "to analyse (the averaged model is the model)")
    w = np.array([float(plant.omega)])
    t = np.arange(samples)[None, :] * (math.pi / w[:, None]) / samples
    Bs = np.asarray(plant.B_t(t), dtype=float)                    # (1, samples, n, m)
    B0, B1, phi = _harmonics(Bs, w, t, system.name)
    return B0[0], B1[0], float(phi[0])


def _harmonics(Bs: np.ndarray, w: np.ndarray, t: np.ndarray, name: str):
    """Stacks ``(B0, B1, phi)`` of ``B_t = B0 - B1 cos(2 w t + phi)`` from samples ``Bs`` (N, S, n, m)
    at times ``t`` (N, S) over one period of each ``w`` (N,); see :func:`package_ripple`."""
    S = Bs.shape[1]
    B0 = Bs.mean(axis=1)
    z = np.exp(-2j * w[:, None] * t)                               # (N, S)
    C = 2 * np.einsum("ks,ksij->kij", z, Bs - B0[:, None]) / S     # B_t - B0 = Re(C e^{2iwt})
    flat = np.abs(C).reshape(C.shape[0], -1)
    k = np.argmax(flat, axis=1)
    Ck = C.reshape(C.shape[0], -1)[np.arange(C.shape[0]), k]
    phi = np.where(np.abs(Ck) > 0, np.angle(-Ck), 0.0)
    B1c = -C * np.exp(-1j * phi)[:, None, None]                   # = B1 (real) for the one-phase form
    B1 = B1c.real
    fit = B0[:, None] - B1[:, None] * np.cos(2 * w[:, None] * t + phi[:, None])[..., None, None]
    scale = np.max(np.abs(Bs), axis=(1, 2, 3))
    bad = (np.max(np.abs(B1c.imag), axis=(1, 2)) > 1e-9 * scale) | (np.max(np.abs(fit - Bs), axis=(1, 2, 3))
                                                                    > 1e-9 * scale)
    if np.any(bad):
        raise ArgumentError(f"system {name!r}: the model's B_t is not B0 - B1 cos(2wt + phi) (one "
                            "harmonic, one phase); the Floquet analysis of [5.4] does not apply")
    return B0, B1, phi


def _packed_at(system, w: np.ndarray) -> np.ndarray:
    """The system's packed parameter vector repeated, shape (w.size, k), with the electrical
    frequency parameter replaced by ``w`` (what ``system.with_parameters`` would give point by point)."""
    plant = system.plant
    P = np.tile(plant.packed, (w.size, 1))
    P[:, plant.parameter_names.index(plant.omega_parameter)] = w
    return P


def models_at(system, w: np.ndarray, samples: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B0, B1, phi) stacks of a time-periodic model at each electrical frequency ``w``.

    The model's functions on packed parameters that differ only in the frequency parameter
    (what ``system.with_parameters`` would give point by point; the tests check it), in one
    call of the broadcasting model; ``B0``, ``B1``, ``phi`` are the harmonics of ``B_t`` as in
    :func:`package_ripple`.

    Parameters
    ----------
    system : System
        A time-periodic motor-bearing system or model package.
    w : ndarray, shape (N,)
        Electrical frequencies (rad/s).
    samples : int
        Samples of ``B_t`` over one period from which the harmonics are read.

    Returns
    -------
    A : ndarray, shape (N, n, n)
        State matrices (SI).
    B0, B1 : ndarray, shape (N, n, m)
        Mean and ripple amplitude of ``B_t = B0 - B1 cos(2 w t + phi)``.
    phi : ndarray, shape (N,)
        Ripple phase (rad).

    Raises
    ------
    ArgumentError
        The model's ``B_t`` is not one harmonic of one phase.

    Examples
    --------
    >>> import numpy as np
    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> A, B0, B1, phi = models_at(proto, np.array([0.5, 1.0]) * proto.plant.omega)
    >>> A.shape, B0.shape, phi.shape
    ((2, 8, 8), (2, 8, 4), (2,))
    """
    P = _packed_at(system, w)
    t = np.arange(samples)[None, :] * (math.pi / w[:, None]) / samples
    plant = system.plant
    if isinstance(plant, LoadedPlant):
        A, Bs = _loaded_models(system, P, w, t)
    else:
        A, _ = plant.state_space_batch(P)
        Bs = plant.evaluate_batch("B_t", P[:, None, :], t)
    B0, B1, phi = _harmonics(Bs, w, t, system.name)
    return A, B0, B1, phi


def _loaded_models(system, P: np.ndarray, w: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (N, n, n) and ``B_t`` (N, S, n, m) of a loaded package at the operating point of each
    frequency: the inputs that balance the loads depend on ``w`` (the magnetizing currents'
    forces do), and ``B_t`` is the input Jacobian there, not the generated one at zero inputs."""
    plant = system.plant
    lin = loaded_state_space(plant.package, P, u0=plant.operating_input)
    bad = np.flatnonzero(lin.failure != "")
    if bad.size:
        raise ParameterError(f"system {system.name!r} at {plant.omega_parameter} = {w[bad[0]]:g} rad/s: "
                             f"{lin.failure[bad[0]]}")
    x = np.broadcast_to(plant.operating_state, t.shape + plant.operating_state.shape)
    u = np.broadcast_to(lin.u[:, None, :], t.shape + lin.u.shape[-1:])
    return lin.A, np.asarray(plant.base.evaluate_batch("rhs_jacobian", P[:, None, :], x, u, t)[1], dtype=float)


def _ripple_model(system, omega, phase):
    """``(A, B0, B1, w, phase)`` of the loop on ``B_t = B0 - B1 cos(2 w t + phase)``.

    A model with a ripple: the harmonics of its own ``B_t`` at its own frequency (another
    ``omega`` is refused: the model depends on it). A system given by its matrices:
    ``B0 = B1 = B`` at the given ``omega`` and ``phase`` (default 0).
    """
    plant = system.plant
    if plant.time_periodic and plant.period:
        w = float(plant.omega)
        if omega is not None and not math.isclose(float(omega), w, rel_tol=1e-12):
            name = plant.omega_parameter
            raise ArgumentError(f"omega differs from the model's electrical frequency {name} = {w:g} rad/s, on "
                                f"which the model depends: analyse system.with_parameters({name}=omega) instead")
        B0, B1, phi = package_ripple(system)
        return system.A, B0, B1, w, phi if phase is None else float(phase)
    if getattr(system, "is_physical", False):
        raise ArgumentError(f"system {system.name!r} is not time-periodic: its model has no ripple to analyse "
                            "(the averaged model is the model)")
    if omega is None:
        raise ArgumentError(f"system {system.name!r} has no electrical frequency: give omega (rad/s)")
    return system.A, system.B, system.B, float(omega), 0.0 if phase is None else float(phase)


def amplification_scale(A, omega_n: float | None = None) -> tuple[np.ndarray, float]:
    """The diagonal of ``S = diag(I_p, I_p / w_n)``, the norm of the amplification, and ``w_n``.

    Displacements stay in metres, velocities are divided by ``w_n`` (by default the plant's
    :func:`~mancal.simulation.closed_loop.natural_frequency`), so that the norm of a state at
    rest is that of its displacement (see the module's notes on the amplification).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix of the second-order plant (``n = 2p``).
    omega_n : float, optional
        Velocity scale (rad/s); default the natural frequency of ``A``.

    Returns
    -------
    s : ndarray, shape (n,)
        The diagonal of ``S`` (1, then ``1/w_n`` in s/rad).
    omega_n : float
        The velocity scale used (rad/s).

    Raises
    ------
    ArgumentError
        ``omega_n`` is not positive and finite.

    Examples
    --------
    >>> import mancal
    >>> s, wn = amplification_scale(mancal.load_system("prototype").A)
    >>> s[:4].tolist(), round(wn)          # rad/s
    ([1.0, 1.0, 1.0, 1.0], 627)
    """
    n = A.shape[0]
    p = n // 2
    wn = natural_frequency(A) if omega_n is None else float(omega_n)
    if not (math.isfinite(wn) and wn > 0):
        raise ArgumentError(f"omega_n must be positive, got {omega_n!r}")
    return np.r_[np.ones(p), np.full(n - p, 1.0 / wn)], wn


def floquet_analysis(system, F, *, omega: float | None = None, phase: float | None = None,
                     omega_n: float | None = None, steps: int | None = None, tol: float = 1e-9) -> FloquetResult:
    """Floquet multipliers and within-period amplification of ``u = F x`` on [5.4].

    Parameters
    ----------
    system : System
        A time-periodic model (the motor-bearing or a model package: the ripple of its own
        ``plant.B_t``), or a matrix system with ``omega`` given (ripple
        ``B (1 - cos(2 omega t + phase))``).
    F : array_like, shape (m, n)
        The gain of ``u = F x`` (SI: A/m and A s/m for a motor-bearing).
    omega : float, optional
        Electrical frequency (rad/s) of a matrix system. A motor-bearing uses its own ``w``
        (to analyse another, re-derive it: ``system.with_parameters(w=...)``).
    phase : float, optional
        The ripple phase ``phi`` (rad); default that of the model's ``B_t`` (``2 beta`` for the
        motor-bearing; 0 for a matrix system).
    omega_n : float, optional
        Velocity scale of the norm; default ``sqrt(max |eig(A21)|)``.
    steps, tol
        See :func:`fundamental_matrix`.

    Returns
    -------
    FloquetResult
        The multipliers, the equivalent exponent, the within-period amplification and the verdict.

    Examples
    --------
    The prototype's LQR gain on the time-periodic model at its own 120 Hz: every multiplier
    is inside the unit circle, and the decay rate equals the averaged model's.

    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> res = mancal.floquet_analysis(proto, mancal.design(proto, "lqr").F)
    >>> res.stable, round(res.max_abs_multiplier, 4), round(1e3 * res.period_s, 4)   # period in ms
    (True, 0.1459, 4.1667)
    """
    A, B, B1, omega, phase = _ripple_model(system, omega, phase)
    check_floquet_budget(system, F, omega)
    F = np.asarray(F, dtype=float)
    base = periodic_loop(A, B, F, omega, phase)
    loop = PeriodicLoop(A0=base.A0, A1=np.ascontiguousarray((B1 @ F)[None]), phase=base.phase, period=base.period)
    s, wn = amplification_scale(A, omega_n)
    M, amp, err, used, stored = fundamental_matrix(loop, scale=s, steps=steps, tol=tol, store=True)
    M, Phis = M[0], stored[0]  # Phis: (samples + 1, n, n) on [0, T]
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    mu_max = float(np.abs(mu[0]))
    T = float(loop.period[0])
    AF = A + B @ F
    # All-time peak: sup over k of max_j ||S Phi_j M^k S^-1||; stop when the bound
    # max_j ||S Phi_j S^-1|| * ||S M^k S^-1|| cannot beat the best value found.
    peak = float(amp[0])
    if mu_max < 1.0:
        grid_max = float(np.max(_scaled_norm(Phis, s)))
        Mk = M.copy()
        for _ in range(1000):  # periods; a loop decaying slower than that is reported as computed
            mk = float(_scaled_norm(Mk, s))
            if grid_max * mk <= peak:
                break
            peak = max(peak, float(np.max(_scaled_norm(Phis @ Mk, s))))
            Mk = M @ Mk
    else:
        peak = math.inf
    # Worst start phase: the loop started at t0 is the same loop with the phase advanced by
    # 2 pi t0 / T; integrating those directly avoids inverting Phi(t0), which the transient
    # growth can make numerically singular at low w.
    shifts = np.arange(16) / 16.0
    shifted = PeriodicLoop(A0=np.repeat(loop.A0, 16, axis=0), A1=np.repeat(loop.A1, 16, axis=0),
                           phase=phase + 2 * math.pi * shifts, period=np.full(16, loop.period[0]))
    _, amp_shift, _, _, _ = fundamental_matrix(shifted, scale=s, steps=used[0] // 2, tol=tol)
    worst = float(max(np.max(amp_shift), amp[0]))
    # The averaged loop over the same window, for comparison.
    ts = np.linspace(0.0, T, 65)
    lti_amp = float(np.max(_scaled_norm(np.stack([expm(AF * t) for t in ts]), s)))
    return FloquetResult(multipliers=mu, max_abs_multiplier=mu_max,
                         equivalent_exponent=math.log(mu_max) / T if mu_max > 0 else -math.inf,
                         lti_spectral_abscissa=float(np.max(np.linalg.eigvals(AF).real)), period_s=T,
                         max_amplification=float(amp[0]), peak_amplification=peak,
                         worst_phase_amplification=worst, lti_amplification=lti_amp, scale_frequency=wn,
                         omega=omega, monodromy=M, error_estimate=float(err[0]), steps=int(used[0]))


def amplification_threshold(system, displacement: float = 1e-4) -> float:
    """Amplification below which no initial displacement of norm ``displacement`` reaches the gap.

    ``h / (max_j ||T_j||_2 * displacement)``, see the module docstring.

    Parameters
    ----------
    system : System
        A motor-bearing system.
    displacement : float
        Norm (m) of the initial sensor displacement (at rest); the thesis's ``1e-4``.

    Returns
    -------
    float
        The amplification ``||S Phi(t, 0) S^-1||`` (dimensionless) that the loop may reach
        within a period with no such start touching the gap.

    Raises
    ------
    ArgumentError
        A displacement that is not positive, or a system given by its matrices.

    Examples
    --------
    >>> import mancal
    >>> round(amplification_threshold(mancal.load_system("prototype")), 4)
    5.0772
    """
    if not (math.isfinite(displacement) and displacement > 0):
        raise ArgumentError(f"displacement must be positive (m), got {displacement!r}")
    lim = physical_limits(system)
    T = lim.sensor_to_bearing
    half = T.shape[0] // 2
    kappa = max(np.linalg.norm(T[[j, half + j]], 2) for j in range(half))
    return float(lim.gap / (kappa * displacement))
