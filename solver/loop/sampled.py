"""The sampled loop: exact zero-order-hold discretization, computation delay, discrete cost.

The controller samples the sensor outputs at ``t_k = k T_s`` and its command, computed from
the sample at ``t_k``, is held (zero-order hold) from ``t_{k+d}`` (``d`` the computation
delay in samples, SPEC section 9.2: one by default).

* Plant under ZOH, exactly: ``expm([[A, B], [0, 0]] T_s) = [[Ad, Bd], [0, I]]``.
* Delay: ``d`` blocks of ``m`` extra states ``w_1 .. w_d`` with ``w_1(k+1) = v(k)``,
  ``w_l(k+1) = w_{l-1}(k)``, and the held input ``u(k) = w_d(k)``. The sampled plant's state
  is ``xi = [xp; w_1; ...; w_d]``, its input the controller's output ``v``.
* Cost: the continuous integral over one sample with ``u`` held,
  ``int_0^Ts [xp; u]' blkdiag(Q, R) [xp; u] dt = [xp_k; u_k]' Wd [xp_k; u_k]``, exactly by
  Van Loan's method (``Wd = F22' F12`` from ``expm([[-F', W], [0, F]] T_s)``,
  ``F = [[A, B], [0, 0]]``); the sum over samples is then the continuous cost of the sampled
  loop (between samples included), not an approximation of it.
* A discrete fixed-order controller ``z(k+1) = A_K z + B_K y``, ``v = C_K z + D_K y`` is the
  same static output feedback ``ubar = K ybar`` on the discrete augmented plant; the closed
  loop is ``Phi = Abar + Bbar K Cbar`` and the cost ``J = tr(P W)`` with the discrete
  Lyapunov equation ``P = Phi' P Phi + Qcl(K)``; its gradient is
  ``dJ/dK = 2 (Rbar K Cbar + Sbar' + Bbar' P Phi) L Cbar'``, ``L = Phi L Phi' + W``.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.sampled import zoh
>>> Ad, Bd = zoh([[0.0]], [[1.0]], 0.5)
>>> Ad.tolist(), Bd.tolist()
([[1.0]], [[0.5]])
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.stein import stein_doubling
from mancal.loop.augment import AugmentedLoop, ControllerParametrization, augment_blocks, check_order
from mancal.loop.elements import DigitalSpec
from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop, LQPoint

__all__ = ["zoh", "van_loan", "SampledPlant", "sampled_plant", "DiscreteAugmented", "discrete_augment",
           "discretize_parametrization", "discrete_cost", "spectral_radius", "is_schur",
           "DiscreteLoopCost", "discrete_hessian", "sampled_engine"]


def _ts(Ts: float) -> float:
    t = float(Ts)
    if not np.isfinite(t) or t <= 0.0:
        raise ArgumentError(f"Ts must be finite and > 0 (s), got {Ts!r}")
    return t


def zoh(A: Any, B: Any, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``(Ad, Bd)`` from ``expm([[A, B], [0, 0]] Ts)``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Ts : float
        Sampling period in s.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.sampled import zoh
    >>> Ad, Bd = zoh([[-1.0]], [[1.0]], 1.0)
    >>> bool(np.isclose(Ad[0, 0], np.exp(-1))), bool(np.isclose(Bd[0, 0], 1 - np.exp(-1)))
    (True, True)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n:
        raise ArgumentError(f"A must be square and B have as many rows, got {A.shape} and {B.shape}")
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * _ts(Ts))
    return E[:n, :n], E[:n, n:]


def van_loan(A: Any, B: Any, Q: Any, R: Any, Ts: float, S: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH discretization with the exact sampled cost weight (Van Loan 1978).

    For ``x' = A x + B u`` with ``u`` held over ``[0, Ts]``::

        int_0^Ts (x'Q x + 2 x'S u + u'R u) dt = [x0; u]' Wd [x0; u]

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
    Q : array_like, shape (n, n)
    R : array_like, shape (m, m)
    Ts : float
    S : array_like, shape (n, m), optional
        Cross weight (default zero).

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
    Wd : ndarray, shape (n + m, n + m)
        Symmetric positive semidefinite when the continuous weight is.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.sampled import van_loan
    >>> Ad, Bd, Wd = van_loan([[0.0]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    >>> np.round(Wd, 6).tolist()     # x(t) = x0 + t u: int (x0 + t u)^2 dt
    [[1.0, 0.5], [0.5, 0.333333]]
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    Ad, Bd = zoh(A, B, Ts)
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A
    F[:n, n:] = B
    W = np.zeros((n + m, n + m))
    W[:n, :n] = np.asarray(Q, dtype=float)
    W[n:, n:] = np.asarray(R, dtype=float)
    if S is not None:
        W[:n, n:] = np.asarray(S, dtype=float)
        W[n:, :n] = W[:n, n:].T
    k = n + m
    C = np.zeros((2 * k, 2 * k))
    C[:k, :k] = -F.T
    C[:k, k:] = W
    C[k:, k:] = F
    # A sample long against the open loop's unstable time constants (Ts = 0.1 s on the
    # prototype: exp(600 * 0.1) ~ 1e26) overflows the weight integral; the check below says so
    # instead of NumPy's overflow warnings.
    with np.errstate(over="ignore", invalid="ignore"):
        E = scipy.linalg.expm(C * _ts(Ts))
    if not np.all(np.isfinite(E)):
        grow = float(np.max(np.linalg.eigvals(A).real)) * _ts(Ts)
        raise ArgumentError(f"Ts = {_ts(Ts):g} s is too long for this plant: the open loop grows by "
                            f"exp({grow:.3g}) over one sample, beyond what the sampled cost can represent")
    # E[:k, k:] = int_0^T e^{-F'(T-s)} W e^{Fs} ds and E[k:, k:] = e^{FT}, so
    # e^{F'T} E[:k, k:] = int_0^T e^{F's} W e^{Fs} ds (substituting s -> T - s is not needed).
    Wd = E[k:, k:].T @ E[:k, k:]
    return Ad, Bd, 0.5 * (Wd + Wd.T)


@dataclass(frozen=True)
class SampledPlant:
    """``xi(k+1) = A xi + B v``, ``y(k) = C xi``, stage cost ``[xp; u]' Wd [xp; u]`` with
    ``[xp; u] = Gx xi + Gv v``.

    Attributes
    ----------
    A : ndarray, shape (Nd, Nd)
        ``Nd = N + d m``.
    B : ndarray, shape (Nd, m)
    C : ndarray, shape (q, Nd)
    Wd : ndarray, shape (N + m, N + m)
        Van Loan weight of the continuous plant over one sample.
    Gx : ndarray, shape (N + m, Nd)
    Gv : ndarray, shape (N + m, m)
    Ts : float
    delay : int
    N, m, q : int
        Continuous plant states, inputs, outputs.
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Wd: np.ndarray = field(repr=False)
    Gx: np.ndarray = field(repr=False)
    Gv: np.ndarray = field(repr=False)
    Ts: float
    delay: int
    N: int
    m: int
    q: int

    @property
    def Nd(self) -> int:
        """Number of sampled-plant states ``N + delay m``."""
        return self.A.shape[0]


def sampled_plant(plant: Any, digital: DigitalSpec | None = None) -> SampledPlant:
    """Sample a (realistic) plant: ZOH, computation delay states, Van Loan weights.

    Parameters
    ----------
    plant : RealisticPlant or any object with ``A, B, C, Q, R``
    digital : DigitalSpec, optional
        Default the plant's ``spec.digital`` if it has one, else :class:`DigitalSpec`.

    Returns
    -------
    SampledPlant

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.sampled import sampled_plant
    >>> sp = sampled_plant(realistic_plant(mancal.load_system("prototype")))
    >>> sp.A.shape, sp.delay, sp.Ts
    ((20, 20), 1, 0.0001)
    """
    if digital is None:
        spec = getattr(plant, "spec", None)
        digital = getattr(spec, "digital", None) or DigitalSpec()
    if not isinstance(digital, DigitalSpec):
        raise ArgumentError(f"digital must be a DigitalSpec, got {type(digital).__name__}")
    A = np.asarray(plant.A, dtype=float)
    B = np.asarray(plant.B, dtype=float)
    C = np.asarray(plant.C, dtype=float)
    N, m = B.shape
    q = C.shape[0]
    Ad, Bd, Wd = van_loan(A, B, plant.Q, plant.R, digital.Ts)
    d = digital.delay_samples
    Nd = N + d * m
    Phi = np.zeros((Nd, Nd))
    Phi[:N, :N] = Ad
    Gam = np.zeros((Nd, m))
    Gx = np.zeros((N + m, Nd))
    Gx[:N, :N] = np.eye(N)
    Gv = np.zeros((N + m, m))
    if d == 0:
        Gam[:N] = Bd
        Gv[N:] = np.eye(m)
    else:
        last = slice(N + (d - 1) * m, Nd)
        Phi[:N, last] = Bd                     # the held input is the oldest command
        for lag in range(1, d):                # shift register w_{l+1}(k+1) = w_l(k)
            Phi[N + lag * m:N + (lag + 1) * m, N + (lag - 1) * m:N + lag * m] = np.eye(m)
        Gam[N:N + m] = np.eye(m)
        Gx[N:, last] = np.eye(m)
    Cd = np.zeros((q, Nd))
    Cd[:, :N] = C
    return SampledPlant(A=Phi, B=Gam, C=Cd, Wd=Wd, Gx=Gx, Gv=Gv, Ts=digital.Ts, delay=d, N=N, m=m, q=q)


@dataclass(frozen=True)
class DiscreteAugmented(AugmentedLoop):
    """The sampled plant augmented with a discrete controller of order ``nk`` (SOF form).

    Stage cost ``xbar' Qbar xbar + 2 xbar' Sbar ubar + ubar' Rbar ubar``; ``Nd`` sampled-plant
    states (plant and delay line), ``Ts`` the sampling period (s). ``Abar``, ``Bbar``, ``Cbar``,
    ``m``, ``q``, ``nk``, ``K_shape`` and ``closed_loop`` (``Phi = Abar + Bbar K Cbar``) are those
    of :class:`mancal.loop.augment.AugmentedLoop`.
    """

    Qbar: np.ndarray = field(repr=False)
    Sbar: np.ndarray = field(repr=False)
    Rbar: np.ndarray = field(repr=False)
    Nd: int
    Ts: float = float("nan")

    def lq_loop(self) -> LQLoop:
        """The loop data of the LQ engine (:mod:`mancal.nlp.lq_engine`), sampled with ``dt = Ts``.

        Raises
        ------
        ArgumentError
            The container carries no sampling period.

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.sampled import sampled_plant, discrete_augment
        >>> lp = discrete_augment(sampled_plant(realistic_plant(mancal.load_system("academic"))), nk=0).lq_loop()
        >>> lp.dt, lp.discrete
        (0.0001, True)
        """
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            raise ArgumentError(f"the sampled loop needs its sampling period Ts (s) > 0, got {self.Ts!r}")
        return LQLoop(A=self.Abar, B=self.Bbar, C=self.Cbar, Q=self.Qbar, R=self.Rbar, S=self.Sbar, dt=self.Ts)

    def initial_weight(self, Xp0: Any) -> np.ndarray:
        """``W``: the continuous plant's initial second moment ``Xp0`` (shape (N, N)), delay
        line and controller at rest.

        Examples
        --------
        >>> import mancal, numpy as np
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.sampled import sampled_plant, discrete_augment
        >>> sp = sampled_plant(realistic_plant(mancal.load_system("academic")))
        >>> discrete_augment(sp, nk=2).initial_weight(np.eye(sp.N)).shape
        (12, 12)
        """
        X = np.asarray(Xp0, dtype=float)
        N = X.shape[0]
        if X.shape != (N, N) or N > self.Nd:
            raise ArgumentError(f"Xp0 must be square with at most {self.Nd} rows, got {X.shape}")
        W = np.zeros((self.Nd + self.nk, self.Nd + self.nk))
        W[:N, :N] = X
        return W


def discrete_augment(sp: SampledPlant, nk: int) -> DiscreteAugmented:
    """Augment a :class:`SampledPlant` for a discrete controller of order ``nk``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.sampled import sampled_plant, discrete_augment
    >>> discrete_augment(sampled_plant(realistic_plant(mancal.load_system("prototype"))), nk=4).K_shape
    (8, 8)
    """
    nk = check_order(nk)
    Nd, m, q = sp.Nd, sp.m, sp.q
    Abar, Bbar, Cbar = augment_blocks(sp.A, sp.B, sp.C, nk)
    Qbar = np.zeros_like(Abar)
    Qbar[:Nd, :Nd] = sp.Gx.T @ sp.Wd @ sp.Gx
    Sbar = np.zeros((Nd + nk, m + nk))
    Sbar[:Nd, :m] = sp.Gx.T @ sp.Wd @ sp.Gv
    Rbar = np.zeros((m + nk, m + nk))
    Rbar[:m, :m] = sp.Gv.T @ sp.Wd @ sp.Gv
    return DiscreteAugmented(Abar=Abar, Bbar=Bbar, Cbar=Cbar, Qbar=0.5 * (Qbar + Qbar.T), Sbar=Sbar,
                             Rbar=0.5 * (Rbar + Rbar.T), Nd=Nd, m=m, q=q, nk=nk, Ts=sp.Ts)


def discretize_parametrization(par: ControllerParametrization, Ts: float,
                               method: str = "zoh") -> ControllerParametrization:
    """The discrete controller of a continuous structure whose ``A_K``, ``B_K`` are fixed.

    ``method="zoh"``: the controller's states discretized exactly under zero-order hold of
    its input (the sampled sensor signal held constant): ``A_Kd = e^{A_K Ts}``,
    ``B_Kd = int_0^Ts e^{A_K t} dt B_K``; ``C_K``, ``D_K`` unchanged.

    ``method="tustin"``: the bilinear transform, with ``M = (I - A_K Ts/2)^-1``:
    ``A_Kd = M (I + A_K Ts/2)``, ``B_Kd = M B_K Ts``, ``C_Kd = C_K M``,
    ``D_Kd = D_K + C_K M B_K Ts/2`` (the transfer function of ``control.c2d(..., 'tustin')``).

    Either way ``M`` and the state matrices are fixed, so the discrete structure is affine
    in the same ``theta``.

    Caution: with a derivative filter faster than the sampling (``tau < Ts``) the ZOH form
    multiplies the derivative gain by about ``Ts / tau`` (the sampled output is the filter's
    peak after each step of the held input, not its average), which destabilizes the
    prototype's loop at ``tau = 10 us``; keep ``tau >= Ts/2`` or so.

    Raises
    ------
    ArgumentError
        A parameter enters ``A_K`` or ``B_K`` (the discrete controller would be nonlinear in
        it), or an unknown method.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.sampled import discretize_parametrization
    >>> d = discretize_parametrization(filtered_pd(1, 1, tau=1e-4), 1e-4)
    >>> AK, BK, CK, DK = d.blocks([0.0, 0.0])
    >>> bool(np.isclose(AK[0, 0], np.exp(-1.0))), bool(np.isclose(BK[0, 0], 1 - np.exp(-1.0)))
    (True, True)
    """
    m, q, nk = par.m, par.q, par.nk
    if method not in ("zoh", "tustin"):
        raise ArgumentError(f"method must be 'zoh' or 'tustin', got {method!r}")
    if not par.affine:
        # a block structure holds its own sampled map (the exact hold of each unit)
        return par.discretized(Ts, method)
    if np.any(par.E[:, m:, :] != 0.0):
        raise ArgumentError("discretize_parametrization needs A_K and B_K free of parameters "
                            f"(structure {par.form!r} has parameters in the controller's state equation)")
    T = _ts(Ts)
    K0 = par.K0.copy()
    E = par.E.copy()
    if nk == 0:
        return ControllerParametrization(K0=K0, E=E, names=par.names, m=m, q=q, nk=nk, form=par.form)
    AK, BK = par.K0[m:, q:], par.K0[m:, :q]
    if method == "zoh":
        AKd, BKd = zoh(AK, BK, T)
        K0[m:, q:] = AKd
        K0[m:, :q] = BKd
        return ControllerParametrization(K0=K0, E=E, names=par.names, m=m, q=q, nk=nk, form=par.form)
    M = np.linalg.inv(np.eye(nk) - AK * (T / 2.0))
    K0[m:, q:] = M @ (np.eye(nk) + AK * (T / 2.0))
    K0[m:, :q] = M @ BK * T

    def out(Kj: np.ndarray) -> np.ndarray:
        # the output rows [D, C] map linearly: C -> C M, D -> D + C M B T/2
        Kd = Kj.copy()
        CM = Kj[:m, q:] @ M
        Kd[:m, q:] = CM
        Kd[:m, :q] = Kj[:m, :q] + CM @ BK * (T / 2.0)
        return Kd

    K0[:m] = out(par.K0)[:m]
    E = np.array([out(Ej) for Ej in par.E]) if par.size else E
    return ControllerParametrization(K0=K0, E=E, names=par.names, m=m, q=q, nk=nk, form=par.form)


def spectral_radius(A: Any) -> float:
    """Largest eigenvalue modulus.

    Examples
    --------
    >>> from mancal.loop.sampled import spectral_radius
    >>> spectral_radius([[0.5, 1.0], [0.0, -0.9]])
    0.9
    """
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(A, dtype=float)))))


def is_schur(A: Any, margin: float = 1e-12) -> bool:
    """Whether every eigenvalue has modulus ``< 1 - margin``.

    Examples
    --------
    >>> from mancal.loop.sampled import is_schur
    >>> is_schur([[0.5]]), is_schur([[1.0]])
    (True, False)
    """
    A = np.asarray(A, dtype=float)
    return bool(np.all(np.isfinite(A)) and spectral_radius(A) < 1.0 - margin)


@dataclass(frozen=True)
class DiscreteLoopCost:
    """Cost of the sampled loop, its Lyapunov matrices and gradient (see module docstring)."""

    J: float
    P: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    grad_K: np.ndarray = field(repr=False)
    Phi: np.ndarray = field(repr=False)
    rho: float


def _stein_doubling(Phi: np.ndarray, Q: np.ndarray) -> np.ndarray:
    # kept for callers of the old private name; the solver lives in mancal.linalg.stein
    return stein_doubling(Phi, Q)


def sampled_engine(da: DiscreteAugmented, gain: AffineGain) -> LQEngine:
    """The LQ engine of the sampled augmented loop under ``gain`` (Stein solves).

    Parameters
    ----------
    da : DiscreteAugmented
    gain : AffineGain
        ``K(theta)`` of shape ``da.K_shape``.

    Returns
    -------
    LQEngine

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.augment import decentralized_p
    >>> from mancal.loop.sampled import sampled_plant, discrete_augment, sampled_engine
    >>> da = discrete_augment(sampled_plant(realistic_plant(mancal.load_system("academic"))), nk=0)
    >>> sampled_engine(da, decentralized_p(2, 2, tied=True).affine_gain()).k
    1
    """
    return LQEngine(da.lq_loop(), gain, name="sampled closed loop Abar + Bbar K Cbar")


def _stable_point(engine: LQEngine, theta: np.ndarray, W: Any) -> tuple[LQPoint, np.ndarray]:
    """The engine's point and the checked ``W``; refuses a loop that is not Schur-stable."""
    n = engine.loop.n
    W = np.asarray(W, dtype=float)
    if W.shape != (n, n):
        raise ArgumentError(f"W must have shape {(n, n)}, got {W.shape}")
    pt = engine.point(theta)
    if not pt.stable:
        raise NumericalError(f"the sampled closed loop is not Schur-stable (spectral radius {pt.stability:.6g}); "
                             "it has no cost")
    return pt, W


def discrete_cost(da: DiscreteAugmented, K: Any, W: Any) -> DiscreteLoopCost:
    """``J = tr(P W)`` of the sampled loop with gain ``K`` and ``dJ/dK``.

    Parameters
    ----------
    da : DiscreteAugmented
    K : array_like, shape (m + nk, q + nk)
    W : array_like, shape (Nd + nk, Nd + nk)

    Raises
    ------
    mancal.errors.NumericalError
        The sampled loop is not Schur-stable (the message gives its spectral radius).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.sampled import sampled_plant, discrete_augment, discrete_cost
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.sampled import discretize_parametrization
    >>> plant = realistic_plant(mancal.load_system("prototype"))
    >>> par = discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4)
    >>> da = discrete_augment(sampled_plant(plant), nk=par.nk)
    >>> res = discrete_cost(da, par.K([-11155.7, -21.733]), da.initial_weight(np.eye(plant.N)))
    >>> bool(res.J > 0), round(res.rho, 3)
    (True, 0.983)
    """
    K = np.asarray(K, dtype=float)
    if K.shape != da.K_shape:
        raise ArgumentError(f"K must have shape {da.K_shape}, got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ArgumentError("K must be finite")
    engine = sampled_engine(da, AffineGain(offset=K, basis=np.zeros((0,) + K.shape)))
    pt, W = _stable_point(engine, np.zeros(0), W)
    L = engine.adjoint(pt, W)
    return DiscreteLoopCost(J=engine.cost(pt, W), P=pt.P, L=L, grad_K=engine.gain_gradient(pt, L), Phi=pt.Acl,
                            rho=pt.stability)


def discrete_hessian(da: DiscreteAugmented, par: ControllerParametrization, theta: Any, W: Any) -> np.ndarray:
    """The exact Hessian ``d^2 J / dtheta^2``, shape (p, p), of the sampled loop's cost.

    With ``dPhi_i = Bbar E_i Cbar``, ``dQ_i`` the derivative of ``Qcl`` along ``E_i`` and the
    forward sensitivities ``dP_i = Phi' dP_i Phi + dPhi_i' P Phi + Phi' P dPhi_i + dQ_i``::

        H_ij = 2 tr(dP_j dPhi_i L Phi') + 2 tr(dP_i dPhi_j L Phi')
               + 2 tr(E_i' Rbar E_j Cbar L Cbar') + 2 tr(dPhi_i' P dPhi_j L)

    (:meth:`mancal.nlp.lq_engine.LQEngine.hessian`: one Stein solve per parameter and the Gramian).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.sampled import sampled_plant, discrete_augment, discretize_parametrization, discrete_hessian
    >>> plant = realistic_plant(mancal.load_system("prototype"))
    >>> par = discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4)
    >>> da = discrete_augment(sampled_plant(plant), nk=par.nk)
    >>> H = discrete_hessian(da, par, [-11155.7, -21.733], da.initial_weight(np.eye(plant.N)))
    >>> H.shape, bool(np.all(np.linalg.eigvalsh(H) > 0))
    ((2, 2), True)
    """
    par.K(theta)        # checks the length of theta against the parameter names
    engine = sampled_engine(da, par.gain_map())
    pt, W = _stable_point(engine, np.asarray(theta, dtype=float).reshape(-1), W)
    return engine.hessian(pt, engine.adjoint(pt, W))
