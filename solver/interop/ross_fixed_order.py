"""Flexible rotors from ROSS: a model-based controller per bearing plane that damps the bending
modes the sensors see through a node (non-collocated), on the sampled loop.

The structure
-------------
On a rotor at rest with axially symmetric bearings the lateral plant splits into two planes
(x and y) that do not couple: each plane is a two-input (the plane's bearing axes), two-output
(the plane's sensor readings) sampled plant of ``n_p`` states (its modes, amplifiers, sensors
and delay line; 24 on the ROSS example rotor with 18 kept modes). The controller is one
observer-based MIMO controller per plane, of the plane's sampled-plant order: ``n_p`` states
serving two bearing axes (``n_p / 2`` per axis), the two planes' controllers side by side.

The design
----------
* State feedback ``v = -F xh``: the discrete LQ regulator of the plane with the loop's own
  (Van Loan) weights, a stiffness weight ``q_s`` on the sensor displacements (a bearing stiff
  enough for a low sensitivity at low frequency) and weights ``q_i`` on the modal velocities
  of the modes whose closed-loop damping stays below the target. The ``q_i`` start at zero
  and are raised by a factor 3 for the mode that dominates (largest modal-velocity entry of
  the eigenvector) each regulator eigenvalue below the target, until none is.
* Observer ``xh+ = A xh + B v + L (y - C xh)`` (predictor form): the observer eigenvalues are
  placed (the robust Tits-Yang placement of :func:`scipy.signal.place_poles`) at the
  plant's own, with every oscillatory mode's damping ratio raised to ``observer_damping`` at the
  same natural frequency, the unstable real (rigid-body) ones mirrored into the left half plane
  and the fast amplifier, sensor and delay poles left where they are. A Kalman filter cannot do
  this here: a sensor sum that reads two symmetric modes (921 and 1009 Hz on the example rotor)
  nearly cancels between them, and for every process noise tried (bearing forces, modal
  velocities, all modal states) the filter leaves one eigenvalue near the transmission zero
  there (damping about 0.04); placement moves it.

The y plane is the x plane up to the signs of some mode shapes (:func:`plane_symmetry`), so
the x plane's controller serves it; each controller is exported in its real modal
realization (:func:`modal_realization`: two products per state and sample).

By separation, the closed-loop eigenvalues are the regulator's and the observer's, so both
sets are damped by construction on the model the controller was built on; the checks then
evaluate the loop independently: the eigenvalues of the closed sampled loop (``s = log z /
Ts``), the sensitivity peaks at the sensor point certified on the Hamiltonian
(:func:`mancal.loop.sensitivity.sensor_sensitivity_peaks`), the same controller on the
untruncated plant (spillover) and the cost against the full-order LQG reference
(:func:`mancal.loop.reference.fixed_order_price`).

Examples
--------
See ``tests/test_ross_fixed_order.py`` and :doc:`/reference/flexible_rotor_control`.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.signal

from mancal.errors import ArgumentError, NumericalError
from mancal.interop.ross_plant import FlexiblePlant
from mancal.linalg.bilinear import tustin_to_continuous
from mancal.iso import iso_zone
from mancal.loop.augment import ControllerParametrization
from mancal.loop.controller import Controller, controller_from_gain
from mancal.loop.elements import DigitalSpec, LoopSpec
from mancal.loop.plant import realistic_plant
from mancal.loop.reference import FixedOrderPrice, fixed_order_price, lqg_reference
from mancal.loop.requirements import ModalRequirement, attained, modal_spectrum
from mancal.loop.sampled import DiscreteAugmented, SampledPlant, discrete_augment, sampled_plant, spectral_radius
from mancal.loop.sensitivity import SensorSensitivity, sensor_sensitivity_peaks

__all__ = ["PlaneSplit", "plane_split", "least_damped", "plane_symmetry",
           "modal_realization", "modal_truncation", "DampingDesign", "design_damping_controller"]


@dataclass(frozen=True)
class PlaneSplit:
    """The sampled plant's states and channels of each bearing plane.

    Attributes
    ----------
    states : tuple of ndarray of int
        Per plane, the sampled-plant state indices: modal positions, modal velocities, coil
        currents, sensor states, delay line (in that order; ``modes`` of each kind first).
    inputs, outputs : tuple of ndarray of int
        Per plane, the plant inputs (bearing axes) and sensor readings.
    modes : tuple of ndarray of int
        Per plane, the kept modes' indices.
    """

    states: tuple[np.ndarray, ...]
    inputs: tuple[np.ndarray, ...]
    outputs: tuple[np.ndarray, ...]
    modes: tuple[np.ndarray, ...]


def plane_split(flex: FlexiblePlant, sp: SampledPlant) -> PlaneSplit:
    """Split the sampled realistic plant of a rotor at rest into its x and y planes.

    A mode belongs to the plane whose inputs act on it (its modal input row); the inputs and
    sensors are ordered x then y (:func:`mancal.interop.ross_plant.rotor_plant`).

    Parameters
    ----------
    flex : FlexiblePlant
        With one input per bearing axis and two sensor readings per sensor node.
    sp : SampledPlant
        Of ``realistic_plant(flex.system, ...)`` (states: modes, velocities, currents, sensors,
        delay line).

    Returns
    -------
    PlaneSplit

    Raises
    ------
    ArgumentError
        Inputs not one per bearing axis, or a sampled plant of another shape.
    NumericalError
        The planes couple (a spinning rotor's gyroscopics, or anisotropic bearings): more than
        ``1e-9`` of the plant's scale between them.

    Examples
    --------
    See ``tests/test_ross_fixed_order.py``.
    """
    B = np.asarray(flex.system.B, dtype=float)
    k = B.shape[0] // 2
    m, q = B.shape[1], flex.positions.shape[0]
    if m % 2 or q % 2 or sp.m != m or sp.q != q:
        raise ArgumentError(f"plane_split needs x and y inputs and readings in pairs (got {m} inputs, {q} readings)")
    if sp.Nd != 2 * k + m + q + sp.delay * m:
        raise ArgumentError(f"the sampled plant has {sp.Nd} states; a realistic plant of this rotor has "
                            f"{2 * k + m + q + sp.delay * m}")
    chans = (np.arange(m // 2), np.arange(m // 2, m))
    reads = (np.arange(q // 2), np.arange(q // 2, q))
    rows = np.abs(B[k:])
    mode_sets = tuple(np.array([i for i in range(k) if rows[i, c].sum() > rows[i, np.setdiff1d(np.arange(m), c)].sum()])
                      for c in chans)
    states = []
    for modes, c, r in zip(mode_sets, chans, reads):
        idx = list(modes) + [k + i for i in modes] + [2 * k + j for j in c] + [2 * k + m + j for j in r]
        idx += [2 * k + m + q + d * m + j for d in range(sp.delay) for j in c]
        states.append(np.array(idx, dtype=int))
    a, b = states
    scale = float(np.abs(sp.A).max())
    coupling = max(float(np.abs(sp.A[np.ix_(a, b)]).max()), float(np.abs(sp.A[np.ix_(b, a)]).max()))
    if coupling > 1e-9 * scale:
        raise NumericalError(f"the x and y planes couple (largest entry {coupling:.3g} of {scale:.3g}): a controller "
                             f"per plane needs a rotor at rest on axially symmetric bearings")
    return PlaneSplit(states=tuple(states), inputs=chans, outputs=reads, modes=mode_sets)


def least_damped(Phi: Any, Ts: float) -> tuple[float, float]:
    """The smallest damping ratio of a sampled loop's eigenvalues (``s = log z / Ts``, by
    :func:`mancal.loop.requirements.modal_spectrum`) and its natural frequency ``|Im s| / 2 pi`` (Hz).

    Parameters
    ----------
    Phi : array_like, shape (n, n)
        The closed sampled loop.
    Ts : float
        Sampling period (s).

    Returns
    -------
    zeta : float
    frequency : float

    Examples
    --------
    >>> import numpy as np
    >>> a = np.exp(1e-3 * (-0.1 + 1j) * 2 * np.pi * 50)
    >>> Phi = np.array([[a.real, -a.imag], [a.imag, a.real]])
    >>> [round(v, 6) for v in least_damped(Phi, 1e-3)]
    [0.099504, 50.0]
    """
    zeta, s = attained(ModalRequirement("damping", 0.5), modal_spectrum(Phi, [], Ts))
    return zeta, float(abs(s.imag) / (2 * math.pi))


def modal_realization(A: Any, B: Any, C: Any, *, max_condition: float = 1e8) -> tuple[np.ndarray, ...] | None:
    """The real block-diagonal (modal) realization of ``(A, B, C)``, or None if ill-conditioned.

    ``A`` becomes one ``[[a, b], [-b, a]]`` block per complex pair ``a +- jb`` and one entry per
    real eigenvalue (``A T = T A_m``, the columns of ``T`` the real and imaginary parts of the
    eigenvectors, each pair scaled so that its rows of ``T^-1 B`` have unit norm), so that a
    sample costs two products per state instead of ``n``; the input-output map is unchanged.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, q)
    C : array_like, shape (m, n)
    max_condition : float
        Largest condition number of ``T`` accepted (a near-defective ``A`` has none usable).

    Returns
    -------
    (A_m, B_m, C_m, T) or None

    Examples
    --------
    >>> import numpy as np
    >>> A, B, C = np.array([[0.0, 1.0], [-4.0, -0.4]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    >>> Am, Bm, Cm, T = modal_realization(A, B, C)
    >>> np.round(Am, 4).tolist(), bool(np.allclose(Cm @ Bm, C @ B)), bool(np.allclose(Cm @ Am @ Bm, C @ A @ B))
    ([[-0.2, 1.99], [-1.99, -0.2]], True, True)
    """
    A, B, C = (np.asarray(x, dtype=float) for x in (A, B, C))
    w, V = np.linalg.eig(A)
    cols, done = [], np.zeros(w.size, dtype=bool)
    for j in np.argsort(np.abs(w), kind="stable"):
        if done[j] or w[j].imag < 0:
            continue
        if w[j].imag == 0:
            cols.append(V[:, j].real[:, None])
            done[j] = True
            continue
        mate = int(np.argmin(np.where(done, np.inf, np.abs(w - np.conj(w[j])))))
        done[j] = done[mate] = True
        cols.append(np.column_stack([V[:, j].real, V[:, j].imag]))
    if not cols or int(done.sum()) != w.size:
        return None
    T = np.hstack(cols)
    if np.linalg.cond(T) > max_condition:
        return None
    Bm = np.linalg.solve(T, B)
    at = 0
    for c in cols:                           # scale each mode by its input gain
        k = c.shape[1]
        g = float(np.linalg.norm(Bm[at:at + k]))
        if g > 0:
            T[:, at:at + k] *= g
        at += k
    Ti = np.linalg.inv(T)
    Am = Ti @ A @ T
    blocks = np.zeros_like(Am)
    at = 0
    for c in cols:                           # zero what is round-off outside the blocks
        k = c.shape[1]
        blocks[at:at + k, at:at + k] = Am[at:at + k, at:at + k]
        at += k
    return blocks, Ti @ B, C @ T, T


def modal_truncation(A: Any, B: Any, C: Any, order: int, Ts: float,
                     points: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep the ``order`` states of a modal realization whose modes weigh most.

    A mode's weight is the peak over ``points`` frequencies (log-spaced from ``1e-3`` rad per
    sample to Nyquist) of the largest singular value of its own term ``C_i (z I - A_i)^-1 B_i``;
    the lightest modes are dropped, a complex pair as a whole (so ``order`` may come out one
    lower). A ranking, not a bound: the truncated controller must be checked on its loop.

    Parameters
    ----------
    A, B, C : array_like
        A discrete realization in the form :func:`modal_realization` returns (shapes
        ``(n, n)``, ``(n, q)``, ``(m, n)``).
    order : int
        States to keep, ``1 <= order <= n``.
    Ts : float
        Sampling period (s), for the frequencies' scale only.
    points : int

    Returns
    -------
    (A_r, B_r, C_r)

    Raises
    ------
    ArgumentError
        ``order`` out of range, or ``A`` not block-diagonal with blocks of one or two states.

    Examples
    --------
    >>> import numpy as np
    >>> A, B, C = np.diag([0.5, 0.01]), np.array([[1.0], [1.0]]), np.array([[1.0, 0.1]])
    >>> Ar, Br, Cr = modal_truncation(A, B, C, 1, 1e-3)
    >>> Ar.tolist(), Br.tolist(), Cr.tolist()
    ([[0.5]], [[1.0]], [[1.0]])
    """
    A, B, C = (np.asarray(x, dtype=float) for x in (A, B, C))
    n = A.shape[0]
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= n):
        raise ArgumentError(f"order must be an integer in 1..{n}, got {order!r}")
    blocks, i = [], 0
    while i < n:
        k = 2 if i + 1 < n and A[i, i + 1] != 0.0 else 1
        off = np.delete(A[i:i + k], np.arange(i, i + k), axis=1)
        if np.any(off != 0.0):
            raise ArgumentError("A must be block-diagonal with blocks of one or two states (modal_realization)")
        blocks.append(np.arange(i, i + k))
        i += k
    zs = np.exp(1j * np.logspace(-3, math.log10(math.pi), points))
    weight = [max(float(np.linalg.norm(C[:, b] @ np.linalg.solve(z * np.eye(b.size) - A[np.ix_(b, b)], B[b]), 2))
                  for z in zs) for b in blocks]
    kept, count = [], 0
    for j in np.argsort(weight)[::-1]:
        if count + blocks[j].size <= order:
            kept.append(j)
            count += blocks[j].size
    idx = np.concatenate([blocks[j] for j in sorted(kept)])
    return A[np.ix_(idx, idx)], B[idx], C[:, idx]


def _plane_weights(sp: SampledPlant, idx: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop's stage weights ``(Q, S, R)`` of the sampled plant restricted to one plane."""
    Q = sp.Gx.T @ sp.Wd @ sp.Gx
    S = sp.Gx.T @ sp.Wd @ sp.Gv
    R = sp.Gv.T @ sp.Wd @ sp.Gv
    Qp = Q[np.ix_(idx, idx)]
    return 0.5 * (Qp + Qp.T), S[np.ix_(idx, u)], R[np.ix_(u, u)]


def _regulator(A: np.ndarray, B: np.ndarray, weights: tuple, Cy: np.ndarray, nm: int, Ts: float,
               stiffness_weight: float, target: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """LQ state feedback of one plane whose modal-velocity weights are raised until every
    regulator eigenvalue has damping ``>= target`` (module docstring); ``(F, q_v)``."""
    Q0, S, R = weights
    Q0 = Q0.copy()
    Q0[:nm, :nm] += stiffness_weight * Ts * Cy.T @ Cy
    qv = np.zeros(nm)
    zmin = -math.inf
    for _ in range(max_iter):
        Q = Q0.copy()
        Q[nm:2 * nm, nm:2 * nm] += np.diag(qv) * Ts
        try:
            X = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise NumericalError(f"the plane's regulator Riccati equation has no stabilizing solution "
                                 f"({exc})") from None
        F = np.linalg.solve(B.T @ X @ B + R, B.T @ X @ A + S.T)
        spec = modal_spectrum(A - B @ F, [], Ts)
        zeta = spec.zeta
        zmin = float(np.min(zeta[spec.carries]))
        low = np.flatnonzero(spec.carries & (zeta < target))
        if low.size == 0:
            return F, qv
        V = np.asarray(spec.right)
        for j in low:                       # the mode whose velocity dominates the eigenvector
            i = int(np.argmax(np.abs(V[nm:2 * nm, j])))
            qv[i] = max(3.0 * qv[i], 1.0)
    raise NumericalError(f"the regulator reached damping ratio {zmin:.4g} < {target:.4g} after {max_iter} weight "
                         f"updates; lower the target or raise max_iter")


def _observer(A: np.ndarray, C: np.ndarray, Ts: float, damping: float) -> np.ndarray:
    """Predictor-observer gain ``L`` placing ``eig(A - L C)`` at the plant's eigenvalues with the
    oscillatory ones damped to ``damping`` and unstable real ones mirrored (module docstring)."""
    z0 = np.linalg.eigvals(A)
    poles = []
    for z in z0:
        if abs(z) < 0.2:                    # fast amplifier, sensor and delay poles stay
            poles.append(z.real if abs(z.imag) < 1e-12 else z)
            continue
        s = np.log(complex(z)) / Ts
        if abs(s.imag) < 1e-9 * max(abs(s), 1.0):
            poles.append(math.exp(-abs(s.real) * Ts))
            continue
        w = abs(s)
        zeta = max(-s.real / w, damping)
        poles.append(np.exp(Ts * w * complex(-zeta, math.copysign(math.sqrt(1.0 - zeta ** 2), s.imag))))
    p = np.array(poles, dtype=complex)
    real = np.abs(p.imag) < 1e-12
    p[real] = p[real].real
    # place_poles refuses more than rank(C) coincident poles: separate exact repeats slightly
    for i in range(p.size):
        for j in range(i):
            if abs(p[i] - p[j]) < 1e-9 and real[i]:
                p[i] = p[i].real * (1.0 + 1e-4 * (i + 1)) if p[i].real else 1e-6 * (i + 1)
    try:
        with warnings.catch_warnings():
            # YT's stopping test is on the eigenvector conditioning it optimizes, not on the
            # placement; the placed eigenvalues are checked below
            warnings.simplefilter("ignore", UserWarning)
            res = scipy.signal.place_poles(A.T, C.T, p, method="YT", maxiter=200)
    except ValueError as exc:
        raise NumericalError(f"the observer poles of a plane could not be placed ({exc})") from None
    L = np.asarray(res.gain_matrix).T
    got = np.linalg.eigvals(A - L @ C)
    miss = max(float(np.min(np.abs(got - pk))) for pk in p)
    if miss > 1e-6:
        raise NumericalError(f"the observer poles of a plane were placed only to {miss:.3g} (in z)")
    return L


def plane_symmetry(A0: np.ndarray, B0: np.ndarray, C0: np.ndarray, A1: np.ndarray, B1: np.ndarray, C1: np.ndarray,
                   nm: int) -> np.ndarray | None:
    """The signs ``t`` with ``A1 = T A0 T``, ``B1 = T B0``, ``C1 = C0 T`` (``T = diag(t)``), or None.

    The y plane of an axially symmetric rotor is the x plane with some mode shapes' signs
    flipped (the eigenvectors of a repeated eigenvalue come with arbitrary signs): a state
    similarity that leaves the inputs and outputs alone, so both planes have one transfer
    matrix and one controller serves both.

    Examples
    --------
    >>> import numpy as np
    >>> A0, B0, C0 = np.array([[0.0, 1.0], [-4.0, -0.1]]), np.array([[0.0], [2.0]]), np.array([[1.0, 0.0]])
    >>> T = np.diag([-1.0, -1.0])
    >>> plane_symmetry(A0, B0, C0, T @ A0 @ T, T @ B0, C0 @ T, 1).tolist()
    [-1.0, -1.0]
    """
    t = np.ones(A0.shape[0])
    # a mode's sign shows in how it is driven: its velocity row's entries on the inputs and on
    # the states that are not modal (coil currents of a realistic plant)
    drive0, drive1 = np.hstack([A0[:, 2 * nm:], B0]), np.hstack([A1[:, 2 * nm:], B1])
    for i in range(nm):
        dot = float(drive0[nm + i] @ drive1[nm + i])
        if dot == 0.0:
            return None
        t[i] = t[nm + i] = math.copysign(1.0, dot)
    T = np.diag(t)
    ok = all(np.allclose(x, y, rtol=1e-10, atol=1e-12 * max(float(np.abs(y).max()), 1e-300))
             for x, y in ((T @ A0 @ T, A1), (T @ B0, B1), (C0 @ T, C1)))
    return t if ok else None


def _assemble(planes: list[tuple[np.ndarray, np.ndarray, np.ndarray]], split: PlaneSplit, m: int,
              q: int) -> np.ndarray:
    """The SOF gain ``[[0, C_K], [B_K, A_K]]`` of the planes' observer controllers side by side."""
    nk = sum(F.shape[1] for F, _, _ in planes)
    K = np.zeros((m + nk, q + nk))
    at = 0
    for (F, L, Ak), u, y in zip(planes, split.inputs, split.outputs):
        n = Ak.shape[0]
        K[np.ix_(u, q + at + np.arange(n))] = -F
        K[np.ix_(m + at + np.arange(n), y)] = L
        K[m + at:m + at + n, q + at:q + at + n] = Ak
        at += n
    return K


@dataclass(frozen=True)
class DampingDesign:
    """A damping controller of a flexible rotor and its checks (module docstring).

    Attributes
    ----------
    controller : mancal.loop.controller.Controller
        Discrete realization exact (the design's), continuous the Tustin equivalent.
    K : ndarray, shape (m + nk, q + nk)
        The discrete SOF gain on ``loop``.
    loop : DiscreteAugmented
        The sampled truncated plant augmented with the ``nk`` controller states.
    structure : str
        The controller's structure in words.
    states_per_plane : tuple of int
    min_zeta : float
        Smallest damping ratio of the closed sampled loop's eigenvalues (``s = log z / Ts``).
    min_zeta_hz : float
        Its natural frequency ``|Im s| / 2 pi`` (Hz).
    sensitivity : SensorSensitivity
        Per-channel and MIMO peaks at the sensor point, certified on the Hamiltonian.
    mimo_zone : str
        ISO 14839-3 zone of the MIMO peak.
    full_order_min_zeta, full_order_min_zeta_hz : float
        The same on the untruncated plant (spillover check).
    full_order_spectral_radius : float
        Of the closed loop on the untruncated plant (``< 1``: stable).
    price : FixedOrderPrice
        The LQ cost of the loop against the full-order LQG controller and the full-state optimum.
    regulator_weights : ndarray, shape (planes, modes)
        The modal-velocity weights ``q_i`` the regulator ended with.
    zeta : float
        The damping target.
    design_time : float
        Wall-clock seconds of the design (checks not included).
    check_time : float
        Wall-clock seconds of the checks.
    """

    controller: Controller = field(repr=False)
    K: np.ndarray = field(repr=False)
    loop: DiscreteAugmented = field(repr=False)
    structure: str
    states_per_plane: tuple[int, ...]
    min_zeta: float
    min_zeta_hz: float
    sensitivity: SensorSensitivity = field(repr=False)
    mimo_zone: str
    full_order_min_zeta: float
    full_order_min_zeta_hz: float
    full_order_spectral_radius: float
    price: FixedOrderPrice = field(repr=False)
    regulator_weights: np.ndarray = field(repr=False)
    zeta: float
    design_time: float
    check_time: float

    @property
    def meets(self) -> bool:
        """Damping ``>= zeta`` on the truncated and the untruncated plant, every peak in zone A or B."""
        zones = tuple(self.sensitivity.zones) + (self.mimo_zone,)
        return (self.min_zeta >= self.zeta and self.full_order_min_zeta >= self.zeta
                and self.full_order_spectral_radius < 1.0 and all(z in "AB" for z in zones))

    def sentence(self) -> str:
        """The result in words, from the computed values.

        Examples
        --------
        See ``tests/test_ross_fixed_order.py``.
        """
        sens = self.sensitivity
        chans = ", ".join(f"{p:.3g} ({z})" for p, z in zip(sens.peaks, sens.zones))
        return (f"{self.structure}: least damping ratio {self.min_zeta:.4f} at {self.min_zeta_hz:.1f} Hz "
                f"({self.full_order_min_zeta:.4f} at {self.full_order_min_zeta_hz:.1f} Hz on the untruncated plant), "
                f"sensitivity peaks {chans}, MIMO {sens.mimo_peak:.3g} at {sens.mimo_peak_hz:.1f} Hz "
                f"(zone {self.mimo_zone}). {self.price.sentence()}")


def _flex_loop(flex: FlexiblePlant, spec: LoopSpec, digital: DigitalSpec):
    """Realistic and sampled plant of the truncated model and its plant-state weight."""
    rp = realistic_plant(flex.system, spec, positions=flex.positions)
    T = rp.embedding()
    return rp, sampled_plant(rp, digital), T @ T.T / T.shape[1]


def _plane_controller(flex: FlexiblePlant, sp: SampledPlant, split: PlaneSplit, p: int, *, stiffness_weight: float,
                      regulator_damping: float, observer_damping: float, max_iter: int,
                      order: int | None) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """``((-C_K, B_K, A_K), q_v)`` of plane ``p`` (``order`` states kept, None: all)."""
    idx, u, y, modes = split.states[p], split.inputs[p], split.outputs[p], split.modes[p]
    A, B, C = sp.A[np.ix_(idx, idx)], sp.B[np.ix_(idx, u)], sp.C[np.ix_(y, idx)]
    Cy = np.asarray(flex.positions)[np.ix_(y, modes)]
    F, qv = _regulator(A, B, _plane_weights(sp, idx, u), Cy, modes.size, sp.Ts, stiffness_weight,
                       regulator_damping, max_iter)
    L = _observer(A, C, sp.Ts, observer_damping)
    Ak = A - B @ F - L @ C
    modal = modal_realization(Ak, L, -F)
    if modal is None:                        # keep the observer's own coordinates
        if order is not None and order < Ak.shape[0]:
            raise NumericalError("the plane's controller has no well-conditioned modal realization to truncate")
        return (F, L, Ak), qv
    Am, Bm, Cm, _ = modal
    if order is not None and order < Am.shape[0]:
        Am, Bm, Cm = modal_truncation(Am, Bm, Cm, order, sp.Ts)
    return (-Cm, Bm, Am), qv


def _mirrors(sp: SampledPlant, split: PlaneSplit, p: int) -> np.ndarray | None:
    """:func:`plane_symmetry` of plane ``p`` against plane 0."""
    blocks = [(sp.A[np.ix_(i, i)], sp.B[np.ix_(i, u)], sp.C[np.ix_(y, i)])
              for i, u, y in zip(split.states, split.inputs, split.outputs)]
    if blocks[p][0].shape != blocks[0][0].shape:
        return None
    return plane_symmetry(*blocks[0], *blocks[p], split.modes[0].size)


def _checks(flex: FlexiblePlant, spec: LoopSpec, digital: DigitalSpec, sp: SampledPlant, Wp: np.ndarray,
            K: np.ndarray, sensor_noise_rms: float) -> dict[str, Any]:
    """The independent evaluations of the loop: damping, certified peaks, spillover, price."""
    nk = K.shape[0] - sp.m
    loop = discrete_augment(sp, nk)
    Phi = loop.Abar + loop.Bbar @ K @ loop.Cbar
    rho = spectral_radius(Phi)
    if not rho < 1.0:
        raise NumericalError(f"the designed controller does not stabilize the sampled loop (spectral radius {rho:.6g})")
    zmin, zhz = least_damped(Phi, sp.Ts)
    sens = sensor_sensitivity_peaks(loop, K, Ts=sp.Ts, method="hamiltonian")
    full, Cpos = flex.full_order()
    fl = discrete_augment(sampled_plant(realistic_plant(full, spec, positions=Cpos), digital), nk)
    Phi_f = fl.Abar + fl.Bbar @ K @ fl.Cbar
    zf, zfhz = least_damped(Phi_f, sp.Ts)
    ref = lqg_reference(sp, Wp, sensor_noise_rms)
    par = ControllerParametrization(K0=K, E=np.zeros((0,) + K.shape), names=(), m=sp.m, q=sp.q, nk=nk,
                                    form="custom")
    price = fixed_order_price(ref, loop, par, np.zeros(0), loop.initial_weight(Wp))
    return dict(loop=loop, min_zeta=zmin, min_zeta_hz=zhz, sensitivity=sens, mimo_zone=iso_zone(sens.mimo_peak),
                full_order_min_zeta=zf, full_order_min_zeta_hz=zfhz, full_order_spectral_radius=spectral_radius(Phi_f),
                price=price)


def _targets(zeta: float, regulator_damping: float | None, observer_damping: float, stiffness_weight: float) -> float:
    """The regulator's target after checking the design's arguments (names each bad one)."""
    if not 0.0 < zeta < 1.0:
        raise ArgumentError(f"zeta must be in (0, 1), got {zeta!r}")
    reg = 1.25 * zeta if regulator_damping is None else float(regulator_damping)
    if not zeta <= reg < 1.0 or not zeta < observer_damping < 1.0:
        raise ArgumentError(f"regulator_damping ({reg!r}) and observer_damping ({observer_damping!r}) must lie in "
                            f"[zeta, 1) = [{zeta}, 1)")
    if not (math.isfinite(stiffness_weight) and stiffness_weight >= 0.0):
        raise ArgumentError(f"stiffness_weight must be finite and >= 0, got {stiffness_weight!r}")
    return reg


def _exported(K: np.ndarray, m: int, q: int, spec: LoopSpec, digital: DigitalSpec) -> Controller:
    """The :class:`Controller` of a discrete SOF gain: exact discrete, Tustin-equivalent continuous."""
    Kc = np.zeros_like(K)
    Kc[m:, q:], Kc[m:, :q], Kc[:m, q:], Kc[:m, :q] = tustin_to_continuous(K[m:, q:], K[m:, :q], K[:m, q:], K[:m, :q],
                                                                      digital.Ts)
    loop_spec = LoopSpec(sensor=spec.sensor, amplifier=spec.amplifier, digital=digital)
    return controller_from_gain(Kc, m, q, loop=loop_spec, system="ross-modal", discrete_K=K,
                                input_names=tuple(f"y{j + 1}" for j in range(q)),
                                output_names=tuple(f"u{j + 1}" for j in range(m)))


def design_damping_controller(flex: FlexiblePlant, *, spec: LoopSpec | None = None,
                              digital: DigitalSpec | None = None, zeta: float = 0.05,
                              regulator_damping: float | None = None, observer_damping: float = 0.06,
                              stiffness_weight: float = 1e10, sensor_noise_rms: float = 1e-6,
                              states_per_plane: int | None = None, max_iter: int = 60) -> DampingDesign:
    """A sampled observer-based controller per bearing plane that damps every mode (module docstring).

    Parameters
    ----------
    flex : FlexiblePlant
        A rotor at rest on axially symmetric bearings (the planes must not couple), one input
        per bearing axis.
    spec : LoopSpec, optional
        Amplifier and sensor (default :class:`LoopSpec`).
    digital : DigitalSpec, optional
        Sampling and computation delay; default ``spec.digital`` (10 kHz, one sample).
    zeta : float
        The damping ratio every closed-loop eigenvalue must reach (``meets`` reports it).
    regulator_damping : float, optional
        The regulator's target, default ``1.25 zeta`` (a margin for the observer's coupling
        through the truncation and the untruncated plant).
    observer_damping : float
        Damping ratio of the placed observer eigenvalues (> ``zeta``). The LQ cost grows with
        it (larger observer gains); the default leaves a margin over 0.05 on the untruncated
        example rotor (:doc:`/reference/flexible_rotor_control`).
    stiffness_weight : float
        ``q_s`` on the sensor displacements (1/(m^2 s) against the coil currents' unit weight):
        the bearing's stiffness and the low-frequency sensitivity.
    sensor_noise_rms : float
        Sensor noise of the LQG reference's Kalman filter (m per sample).
    states_per_plane : int, optional
        Truncate each plane's controller to this many states (:func:`modal_truncation`: the
        lightest modes of its modal realization dropped); default the full observer order.
        The checks are made on the truncated controller.
    max_iter : int
        Regulator weight updates at most.

    Returns
    -------
    DampingDesign

    Raises
    ------
    ArgumentError
        A target outside ``(0, 1)`` or an observer damping below it.
    NumericalError
        Coupled planes, a regulator that cannot reach its target, a failed placement, or a
        closed loop that is not stable.

    Examples
    --------
    See ``tests/test_ross_fixed_order.py`` (a design and its checks take about two seconds).
    """
    reg = _targets(zeta, regulator_damping, observer_damping, stiffness_weight)
    spec = LoopSpec() if spec is None else spec
    digital = (spec.digital or DigitalSpec()) if digital is None else digital
    t0 = time.perf_counter()
    _, sp, Wp = _flex_loop(flex, spec, digital)
    split = plane_split(flex, sp)
    top = int(split.states[0].size)
    if states_per_plane is not None and not (isinstance(states_per_plane, (int, np.integer))
                                             and 1 <= states_per_plane <= top):
        raise ArgumentError(f"states_per_plane must be an integer in 1..{top} (the plane's observer order), "
                            f"got {states_per_plane!r}")
    planes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    weights: list[np.ndarray] = []
    for p in range(len(split.states)):
        t = _mirrors(sp, split, p) if planes else None
        if t is not None:                    # the same transfer matrix as plane 0: the same controller
            planes.append(planes[0])
            weights.append(weights[0])
            continue
        blocks, qv = _plane_controller(flex, sp, split, p, stiffness_weight=stiffness_weight, regulator_damping=reg,
                                       observer_damping=observer_damping, max_iter=max_iter, order=states_per_plane)
        planes.append(blocks)
        weights.append(qv)
    K = _assemble(planes, split, sp.m, sp.q)
    design_time = time.perf_counter() - t0
    t1 = time.perf_counter()
    ck = _checks(flex, spec, digital, sp, Wp, K, sensor_noise_rms)
    check_time = time.perf_counter() - t1
    ctrl = _exported(K, sp.m, sp.q, spec, digital)
    n = tuple(int(b[2].shape[0]) for b in planes)
    structure = (f"one {n[0]}-state observer controller per bearing plane ({len(n)} planes, two bearing axes each: "
                 f"{n[0] / 2:g} states per axis)")
    return DampingDesign(controller=ctrl, K=K, structure=structure, states_per_plane=n,
                         regulator_weights=np.array(weights), zeta=float(zeta), design_time=design_time,
                         check_time=check_time, **ck)
