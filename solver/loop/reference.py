"""The full-order reference of a fixed-order design: the H2-optimal (LQG) controller of the
sampled loop, and the price of the fixed order ``J_fixed / J_LQG``.

The problem
-----------
The sampled plant (:mod:`mancal.loop.sampled`) ``xi(k+1) = A xi + B v + w``,
``y(k) = C xi + e`` with the stage cost ``xi' Q xi + 2 xi' S v + v' R v`` of the loop (the Van
Loan weights of the continuous ``Q``, ``R``: the cost of the fixed-order design, between samples
included), the process noise ``w`` of covariance ``Wp`` -- the fixed-order design's
initial-state weight on the plant states (its ``W`` restricted to the sampled plant: the
initial states the design is judged from, as a noise that keeps exciting them) -- and the
sensor noise ``e`` of covariance ``V = noise_rms^2 I`` per sample (the loop's sensor noise).
The H2-optimal output feedback is the LQG controller (separation):

* the state feedback ``v = -F xh`` of the discrete Riccati equation of ``(A, B, Q, R, S)``;
* the predictor-form Kalman filter ``xh(k+1) = A xh + B v + L (y - C xh)``, ``L`` of the dual
  Riccati equation of ``(A', C', Wp, V)``;

a discrete controller with ``Nd`` states (the sampled plant's order, delay line included),
``z(k+1) = (A - B F - L C) z + L y``, ``v = -F z``, i.e. the static output feedback
``K = [[0, -F], [L, A - B F - L C]]`` on the plant augmented with ``nk = Nd`` controller
states. Both Riccati equations are solved by :func:`scipy.linalg.solve_discrete_are`; the
tests cross-check the gains with python-control's ``dlqr`` and ``dlqe``.

Like for like
-------------
The LQG cost is then evaluated by the same engine as any fixed-order design
(:func:`mancal.loop.sampled.discrete_cost`: ``J = tr(P W)`` on the augmented sampled loop) with
the plant's initial weight ``Wp`` and the controller (the filter's estimate) at rest, so that
``J_fixed / J_LQG`` compares two controllers on one criterion. The LQG controller is optimal
for the stochastic problem above, not for the deterministic initial-state criterion the
fixed-order design minimizes, so the ratio can fall below one; the full-state optimum
``J_sf = tr(X Wp)`` (``X`` the control Riccati solution) is a lower bound of every controller's
cost from ``Wp``, and ``J_fixed / J_sf >= 1`` always.

The sensitivity peak
--------------------
For the sensitivity at the sensor point the reference is the best achievable peak
``inf ||S||_inf`` over every stabilizing LTI controller, stated as "between L and U":
:func:`mancal.loop.peak_reference.peak_reference` synthesizes a full-order H-infinity
controller of a regularized problem and certifies its peak on the real loop (U), and bounds the
infimum from below by the interpolation conditions that the unstable poles, the zeros outside
the unit circle and the computation delay's zero at infinity put on ``S`` (L). Its sibling of
:func:`fixed_order_price`, :func:`mancal.loop.peak_reference.peak_price`, reports a designed
controller's ``peak_fixed / peak_best`` and ``peak_fixed / L``; the values on the prototype
and the ROSS rotor are printed by ``benchmarks/bench_peak_reference.py``.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop.plant import realistic_plant
>>> from mancal.loop.sampled import sampled_plant
>>> from mancal.loop.reference import lqg_reference
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> sp = sampled_plant(plant)
>>> T = plant.embedding()
>>> ref = lqg_reference(sp, T @ T.T / T.shape[1], sensor_noise_rms=1e-6)
>>> ref.order, bool(ref.spectral_radius < 1), bool(ref.J >= ref.J_state_feedback)
(20, True, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import ControllerParametrization
from mancal.loop.sampled import DiscreteAugmented, SampledPlant, discrete_augment, discrete_cost, spectral_radius

__all__ = ["LQGReference", "lqg_reference", "FixedOrderPrice", "fixed_order_price"]


@dataclass(frozen=True)
class LQGReference:
    """The LQG controller of a sampled plant and its cost on the loop's engine.

    Attributes
    ----------
    F : ndarray, shape (m, Nd)
        State feedback ``v = -F xh``.
    L : ndarray, shape (Nd, q)
        Predictor-form Kalman gain.
    K : ndarray, shape (m + Nd, q + Nd)
        The controller as static output feedback on ``loop``.
    loop : DiscreteAugmented
        The sampled plant augmented with ``Nd`` controller states.
    J : float
        ``tr(P W)`` of the LQG loop, ``W`` = ``Wp`` with the controller at rest.
    J_state_feedback : float
        ``tr(X Wp)``: the full-state optimum from ``Wp``, a lower bound of any controller's cost.
    spectral_radius : float
        Of the closed LQG loop.
    process_noise : ndarray, shape (Nd, Nd)
    sensor_noise : ndarray, shape (q, q)
    order : int
        Controller states (``Nd``).
    """

    F: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    loop: DiscreteAugmented = field(repr=False)
    J: float
    J_state_feedback: float
    spectral_radius: float
    process_noise: np.ndarray = field(repr=False)
    sensor_noise: np.ndarray = field(repr=False)
    order: int

    @property
    def blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_K, B_K, C_K, D_K)`` of the discrete LQG controller ``z+ = A_K z + B_K y``,
        ``v = C_K z + D_K y``."""
        m, q = self.F.shape[0], self.L.shape[1]
        K = self.K
        return K[m:, q:], K[m:, :q], K[:m, q:], K[:m, :q]


def _noise(q: int, sensor_noise_rms: Any) -> np.ndarray:
    """``V`` from a scalar RMS, one RMS per channel, or a covariance matrix."""
    v = np.asarray(sensor_noise_rms, dtype=float)
    V = v ** 2 * np.eye(q) if v.ndim == 0 else (np.diag(v ** 2) if v.ndim == 1 else v)
    if V.shape != (q, q) or not np.all(np.isfinite(V)):
        raise ArgumentError(f"sensor_noise_rms must be a scalar, {q} RMS values or a {q} x {q} covariance")
    if np.min(np.linalg.eigvalsh(0.5 * (V + V.T))) <= 0:
        raise ArgumentError("sensor_noise_rms must be positive: the Kalman filter of noise-free sensors is singular "
                            "(give the loop's sensor noise_rms, sensor units per sample)")
    return 0.5 * (V + V.T)


def _riccati(A, B, Q, R, S=None) -> np.ndarray:
    """The stabilizing solution of the discrete Riccati equation, or a named failure."""
    try:
        X = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(f"the discrete Riccati equation of the LQG reference has no stabilizing solution "
                             f"({exc})") from None
    return 0.5 * (X + X.T)


def lqg_reference(sp: SampledPlant, Wp: Any, sensor_noise_rms: Any) -> LQGReference:
    """The H2-optimal (LQG) controller of the sampled plant (module docstring) and its cost.

    Parameters
    ----------
    sp : SampledPlant
        With the loop's Van Loan weights (``sampled_plant``).
    Wp : array_like, shape (N, N) or (Nd, Nd)
        The initial-state weight on the plant states (the fixed-order design's ``W``
        restricted to them; zero on the delay line when given for the ``N`` plant states
        only); also the process noise covariance.
    sensor_noise_rms : float, array_like of q, or (q, q)
        The sensor noise (RMS per channel per sample, sensor units), or its covariance.

    Returns
    -------
    LQGReference

    Raises
    ------
    ArgumentError
        A weight of the wrong shape, or no sensor noise.
    NumericalError
        A Riccati equation has no stabilizing solution, or the closed loop is not Schur.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.sampled import SampledPlant
    >>> from mancal.loop.reference import lqg_reference
    >>> sp = SampledPlant(A=np.array([[1.1]]), B=np.array([[1.0]]), C=np.array([[1.0]]), Wd=np.eye(2),
    ...                   Gx=np.array([[1.0], [0.0]]), Gv=np.array([[0.0], [1.0]]), Ts=1.0, delay=0, N=1, m=1, q=1)
    >>> ref = lqg_reference(sp, [[1.0]], 0.1)
    >>> ref.order, bool(ref.J > ref.J_state_feedback > 0)
    (1, True)
    """
    A, B, C = sp.A, sp.B, sp.C
    Nd, m, q = sp.Nd, sp.m, sp.q
    W0 = np.asarray(Wp, dtype=float)
    if W0.shape == (sp.N, sp.N) and sp.N != Nd:
        W0 = np.pad(W0, (0, Nd - sp.N))
    if W0.shape != (Nd, Nd) or not np.all(np.isfinite(W0)):
        raise ArgumentError(f"Wp must be {sp.N} x {sp.N} or {Nd} x {Nd} (plant, or plant and delay line), "
                            f"got {W0.shape}")
    W0 = 0.5 * (W0 + W0.T)
    V = _noise(q, sensor_noise_rms)
    Q = sp.Gx.T @ sp.Wd @ sp.Gx
    S = sp.Gx.T @ sp.Wd @ sp.Gv
    R = sp.Gv.T @ sp.Wd @ sp.Gv
    X = _riccati(A, B, 0.5 * (Q + Q.T), 0.5 * (R + R.T), S)
    F = np.linalg.solve(B.T @ X @ B + R, B.T @ X @ A + S.T)
    Pe = _riccati(A.T, C.T, W0, V)
    L = A @ Pe @ C.T @ np.linalg.inv(C @ Pe @ C.T + V)
    K = np.zeros((m + Nd, q + Nd))
    K[:m, q:] = -F
    K[m:, :q] = L
    K[m:, q:] = A - B @ F - L @ C
    loop = discrete_augment(sp, nk=Nd)
    rho = spectral_radius(loop.Abar + loop.Bbar @ K @ loop.Cbar)
    if not rho < 1.0:
        raise NumericalError(f"the LQG loop is not Schur-stable (spectral radius {rho:.6g})")
    J = discrete_cost(loop, K, loop.initial_weight(W0)).J
    return LQGReference(F=F, L=L, K=K, loop=loop, J=float(J), J_state_feedback=float(np.sum(X * W0)),
                        spectral_radius=float(rho), process_noise=W0, sensor_noise=V, order=Nd)


@dataclass(frozen=True)
class FixedOrderPrice:
    """A fixed-order controller's cost against the full-order references.

    Attributes
    ----------
    J_fixed, J_lqg, J_state_feedback : float
        Costs on the same engine and weight.
    ratio : float
        ``J_fixed / J_lqg``: the price of the fixed order.
    ratio_state_feedback : float
        ``J_fixed / J_state_feedback >= 1``.
    fixed_order, full_order : int
        Controller states of each.
    """

    J_fixed: float
    J_lqg: float
    J_state_feedback: float
    ratio: float
    ratio_state_feedback: float
    fixed_order: int
    full_order: int

    def sentence(self) -> str:
        """The comparison in words, from the computed values.

        Examples
        --------
        >>> from mancal.loop.reference import FixedOrderPrice
        >>> FixedOrderPrice(2.0, 1.6, 1.0, 1.25, 2.0, 4, 20).sentence()[:60]
        'The 4-state controller costs 1.25 times the 20-state LQG con'
        """
        return (f"The {self.fixed_order}-state controller costs {self.ratio:.4g} times the {self.full_order}-state "
                f"LQG controller ({self.J_fixed:.6g} against {self.J_lqg:.6g}) and {self.ratio_state_feedback:.4g} "
                f"times the full-state optimum {self.J_state_feedback:.6g}, on the same cost and initial weight.")

    def to_dict(self) -> dict:
        """JSON-ready form.

        Examples
        --------
        >>> from mancal.loop.reference import FixedOrderPrice
        >>> sorted(FixedOrderPrice(2.0, 1.6, 1.0, 1.25, 2.0, 4, 20).to_dict())[:3]
        ['J_fixed', 'J_lqg', 'J_state_feedback']
        """
        return {"J_fixed": self.J_fixed, "J_lqg": self.J_lqg, "J_state_feedback": self.J_state_feedback,
                "ratio": self.ratio, "ratio_state_feedback": self.ratio_state_feedback,
                "fixed_order": self.fixed_order, "full_order": self.full_order, "sentence": self.sentence()}


def fixed_order_price(ref: LQGReference, loop: DiscreteAugmented, par: ControllerParametrization, theta: Any,
                      W: Any) -> FixedOrderPrice:
    """The price of the fixed order of a designed controller: its cost on its loop against the
    LQG reference's, by the same engine.

    Parameters
    ----------
    ref : LQGReference
        Built from the same sampled plant, with ``Wp`` the plant block of ``W``.
    loop : DiscreteAugmented
        The fixed-order design's loop (``nk`` controller states).
    par : ControllerParametrization
        Discrete.
    theta : array_like, shape (p,)
    W : array_like, shape (Nd + nk, Nd + nk)
        The design's initial weight; its plant block must be the reference's ``Wp``.

    Returns
    -------
    FixedOrderPrice

    Raises
    ------
    ArgumentError
        The loop or the weight is not the reference's.

    Examples
    --------
    See ``tests/test_reference.py`` (the prototype's PD2p against its 20-state LQG controller).
    """
    W = np.asarray(W, dtype=float)
    Nd = ref.order
    if loop.Nd != Nd or loop.Abar.shape[0] != W.shape[0]:
        raise ArgumentError(f"the fixed-order loop has {loop.Nd} plant states and W {W.shape[0]} rows; the "
                            f"reference {Nd} plant states")
    if not np.allclose(W[:Nd, :Nd], ref.process_noise, rtol=1e-12, atol=1e-12 * max(np.abs(W).max(), 1e-300)):
        raise ArgumentError("the plant block of W is not the reference's initial weight Wp: the costs would not "
                            "compare like for like")
    if not np.allclose(loop.Abar[:Nd, :Nd], ref.loop.Abar[:Nd, :Nd]):
        raise ArgumentError("the fixed-order loop's sampled plant is not the reference's")
    J = float(discrete_cost(loop, par.K(theta), W).J)
    return FixedOrderPrice(J_fixed=J, J_lqg=ref.J, J_state_feedback=ref.J_state_feedback, ratio=J / ref.J,
                           ratio_state_feedback=J / ref.J_state_feedback if ref.J_state_feedback > 0 else math.inf,
                           fixed_order=int(loop.nk), full_order=Nd)
