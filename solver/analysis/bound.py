"""The constrained optimal bound: the lowest cost any controller can reach from one ``x0``.

Problem
-------
For the plant ``x' = A x + B(t) u`` (``B(t) = B`` on the averaged model [5.6], the generated
``B_t`` on the time-periodic model [5.4], the generated right-hand side ``x' = f(x, u, t)`` on
the nonlinear model) and an initial state ``x0``, the open-loop optimal control problem::

    min  J_T(u) = int_0^T (x'Qx + u'Ru) dt + x(T)' P_T x(T)
    s.t. |u_i(t)| <= I_max                          (every input, every t)
         r_j(x(t)) <= gap_fraction * h              (every bearing j; radial, as in simulate)

is solved by direct multiple shooting with CasADi and IPOPT, with inputs constant on ``N``
equal intervals of ``[0, T]``. ``r_j`` is the radial displacement ``sqrt(x_j^2 + y_j^2)`` at
bearing ``j`` (``z_B = T_S^-1 z_S``, generated ``sensor_to_bearing``; optionally also at the
sensors). ``Q``, ``R`` are the system's weights (``Q = diag(I, 0)``, ``R = I`` on the
prototype); ``I_max`` defaults to the bias ``I_0`` (a coil amplitude ``I_0 -+ u_i`` may not
change sign) and ``gap_fraction`` to 0.8.

Why it is a lower bound (LTI model)
-----------------------------------
Let ``P`` be the stabilizing solution of the unconstrained Riccati equation, so that
``V(x) = x'Px`` is the *unconstrained* infinite-horizon optimal cost from ``x``, and take
``P_T = P``. Let any controller (state or output feedback, linear or not, continuous or
sampled, with any internal states) drive the LTI plant from ``x0`` along a trajectory
``(x, u)`` that respects the limits for all ``t >= 0``, with cost
``J_inf = int_0^inf l dt``, ``l = x'Qx + u'Ru``. Split the integral at ``T``:

* the tail ``int_T^inf l dt`` is the cost of *some* input from ``x(T)``, so it is at least the
  infimum over all inputs, constrained or not: ``>= V(x(T)) = x(T)' P x(T)``;
* the restriction of ``u`` to ``[0, T]`` is feasible for the problem above (the limits hold on
  ``[0, T]``).

Hence ``J_inf >= int_0^T l dt + x(T)'P x(T) = J_T(u|[0,T]) >= J_T*``, the optimum of the
problem: ``J_T*`` is below the infinite-horizon cost of every admissible controller. It is
non-decreasing in ``T`` (the optimum on ``[0, T']`` restricted to ``[0, T]`` is feasible there,
and by dynamic programming its cost on ``[T, T']`` plus ``V(x(T'))`` is ``>= V(x(T))``), so a
longer horizon only tightens it; when the limits are inactive it equals ``x0' P x0``, the LQR
cost, for every ``T``.

Time-periodic model
-------------------
The same argument with ``V(x, t) = x' P(t) x``, ``P(t)`` the stabilizing ``pi/w``-periodic
solution of the Riccati differential equation
``-P' = A'P + PA + Q - P B(t) R^-1 B(t)' P`` (the unconstrained optimal cost from ``x`` at
time ``t``), and ``P_T = P(T)``. It is computed by integrating the equation backwards, one
period at a time, from ``P = 0`` until it repeats (:func:`periodic_riccati`): every iterate is a
finite-horizon cost with zero terminal weight, hence *below* ``P(T)``, and the iterates increase
to it; the last one is used, so the tail bound stays a lower bound even before convergence.

Discretization: the number reported is a dual lower bound
---------------------------------------------------------
With piecewise-constant inputs the NLP minimizes over a *smaller* set than all measurable
inputs, so its optimum (``discrete_cost``) is an *upper* approximation of ``J_T*`` (and the
limits are imposed at the ``N`` nodes only, a relaxation of the path constraint). The value
reported as ``cost`` on the LTI and time-periodic models is instead a lower bound on the
continuous-time problem with measurable inputs, built from the discrete solution ``u_bar``
(nothing in it assumes ``u_bar`` optimal):

1. Relax the gap limit to the nodes and dualize it with the NLP's multipliers ``mu_k >= 0``:
   ``L(u) = J_T(u) + sum_k mu_k g_k(x(t_k))`` (``g_k <= 0`` the node constraints) satisfies
   ``L(u) <= J_T(u)`` for every admissible ``u``, so ``min_{|u|<=I_max} L <= J_T*``.
2. ``x`` is affine in ``u`` and ``g_k`` convex, so ``L`` is convex with second variation at
   least ``int du' R du dt``: ``L(u_bar + d) >= L(u_bar) + int G(t)' d(t) dt + r int |d|^2 dt``,
   ``r = lambda_min(R)``, where ``G(t) = 2 R u_bar(t) + B(t)' p(t)`` is the L2 gradient, ``p``
   the adjoint ``-p' = A'p + 2Qx``, ``p(T) = 2 P_T x(T) + nu_N``, jumping by
   ``nu_k = mu_k grad g_k`` at the nodes.
3. Minimizing the right-hand side pointwise over the box gives
   ``LB = L(u_bar) + sum_i int_0^T min_{|v| <= I_max} [G_i (v - u_bar_i) + r (v - u_bar_i)^2] dt``.

So ``LB <= J_T*``: a bound for all measurable inputs, hence for every admissible controller.
``L(u_bar)``, ``x`` and ``p`` are exact (matrix exponentials of the interval dynamics; the
``2w`` ripple is carried exactly by two oscillator states per input); the time integral is
Gauss-Legendre quadrature of a C^1 integrand, evaluated with 8 and 16 points per interval and
the difference subtracted as a margin. The gap ``discrete_cost - LB`` shrinks as ``O(dt^2)``
where the input is interior and ``O(dt)`` at switches; ``refinements`` re-solves on doubled
grids and reports the sequence (every ``LB`` is valid, the largest is reported).

Nonlinear model
---------------
The problem is nonconvex; IPOPT returns a local optimum (started from the time-periodic
solution) of the piecewise-constant problem, integrated with fixed-step RK4 (at least 32 steps
per ripple period), with the time-periodic ``P(T)`` as terminal weight (the nonlinear tail
has no such bound). It is *not* a certified bound: ``certified`` is false and ``claim`` says so.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla

from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.laws.cost import check_x0
from mancal.laws.dispatch import design
from mancal.laws.lqr import lqr_gain
from mancal.model.systems import load_system
from mancal.simulation.mechanics import casadi_rhs
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.simulate import require_physical, physical_limits, natural_frequency, simulate

__all__ = [
    "BOUND_MODELS",
    "DEFAULT_GAP_FRACTION",
    "BoundTrajectory",
    "Bound",
    "periodic_riccati",
    "optimal_bound",
    "compare_designs",
    "compare_controller",
]

BOUND_MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")

#: Default fraction of the gap ``h`` the rotor may use at each bearing.
DEFAULT_GAP_FRACTION = 0.8

#: Default horizon in time constants ``1/|alpha|`` of the LQR closed loop (``alpha`` its
#: spectral abscissa): 10 of them (21.6 ms on the prototype) let the unconstrained LQR state
#: decay by ``e^-10``, so that the limits are inactive well before ``T``.
DEFAULT_HORIZON_TIME_CONSTANTS = 10.0

#: Default number of input intervals.
DEFAULT_INTERVALS = 120

#: Gauss-Legendre points per interval of the dual bound's quadrature (and twice that for its
#: error margin).
_QUAD_POINTS = 8

#: RK4 steps of the nonlinear model: at least this many per ripple period ``pi/w``.
_RK4_STEPS_PER_RIPPLE = 32


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class BoundTrajectory:
    """The optimal open-loop trajectory of the discrete problem.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Node times (s), ``0`` to ``T``.
    x : ndarray, shape (N + 1, n)
        States at the nodes (m, m/s on a motor-bearing).
    u : ndarray, shape (N, m)
        Inputs (A), constant on ``[t[k], t[k + 1])``.
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"t": self.t.tolist(), "x": self.x.tolist(), "u": self.u.tolist()}


@dataclass(frozen=True, eq=False)
class Bound:
    """Result of :func:`optimal_bound`.

    Attributes
    ----------
    cost : float
        The bound: the dual lower bound ``lower_bound`` on the LTI and time-periodic models, the
        discrete local optimum on the nonlinear model (see ``certified`` and ``claim``).
    horizon_s : float
        ``T`` (s).
    max_abs_input : ndarray, shape (m,)
        Largest ``|u_i|`` of the optimal trajectory (A).
    trajectory : BoundTrajectory
    model : str
        ``"lti"``, ``"ltp"`` or ``"nonlinear"``.
    certified : bool
        True when ``cost`` is a proven lower bound on the cost of every admissible controller
        from ``x0`` (LTI; time-periodic when the periodic Riccati solution was obtained).
    claim : str
        What ``cost`` is, in words.
    discrete_cost : float
        Optimum of the piecewise-constant NLP (exact cost of its input on the linear models).
    lower_bound : float or None
        The dual bound of the continuous-time problem (linear models), else ``None``.
    unconstrained_cost : float
        ``x0' P_T(0) x0``: the unconstrained optimal cost (LQR on the LTI model, periodic LQR at
        ``t = 0`` on the others); ``cost`` is at least this up to the discretization.
    I_max : float
        Input limit (A); ``inf`` when none.
    gap_limit : float or None
        Radial displacement limit (m) at the constrained points; ``None`` when none.
    max_gap_ratio : float or None
        Largest radial displacement over ``gap_limit`` at the nodes (``<= 1`` when feasible).
    intervals : int
    active : dict
        Numbers of node/interval values at the limits: ``{"current": ..., "gap": ...}``.
    convergence : tuple of dict
        One entry per grid solved: ``intervals``, ``discrete_cost``, ``lower_bound``.
    terminal : str
        ``"riccati"`` (LTI) or ``"periodic-riccati"``.
    solver : dict
        IPOPT's ``return_status``, ``iterations``, ``success``, ``time_s``, ``variables``,
        ``constraints``, and ``quadrature_margin`` of the dual bound.
    system : str
    x0 : ndarray, shape (n,)
    gap_points : str
        Where the gap limit applies: ``"bearings"``, ``"sensors"`` or ``"both"``.
    """

    cost: float
    horizon_s: float
    max_abs_input: np.ndarray = field(repr=False)
    trajectory: BoundTrajectory = field(repr=False)
    model: str
    certified: bool
    claim: str
    discrete_cost: float
    lower_bound: float | None
    unconstrained_cost: float
    I_max: float
    gap_limit: float | None
    max_gap_ratio: float | None
    intervals: int
    active: dict = field(repr=False)
    convergence: tuple = field(repr=False)
    terminal: str
    solver: dict = field(repr=False)
    system: str
    x0: np.ndarray = field(repr=False)
    gap_points: str = "bearings"

    def ratio(self, cost: float) -> float:
        """``cost / self.cost``: how far a design's cost is above the bound (``>= 1`` if certified)."""
        return float(cost) / self.cost

    def to_dict(self, trajectory: bool = False) -> dict[str, Any]:
        """Plain-JSON form (non-finite numbers become ``None``); the trajectory on request."""
        def num(v):
            return None if v is None or not math.isfinite(v) else float(v)

        d = {
            "cost": num(self.cost), "horizon_s": self.horizon_s, "max_abs_input": self.max_abs_input.tolist(),
            "model": self.model, "certified": self.certified, "claim": self.claim,
            "discrete_cost": num(self.discrete_cost), "lower_bound": num(self.lower_bound),
            "unconstrained_cost": num(self.unconstrained_cost), "I_max": num(self.I_max),
            "gap_limit": num(self.gap_limit), "max_gap_ratio": num(self.max_gap_ratio),
            "intervals": self.intervals, "active": dict(self.active),
            "convergence": [dict(c) for c in self.convergence], "terminal": self.terminal,
            "solver": dict(self.solver), "system": self.system, "x0": self.x0.tolist(),
            "gap_points": self.gap_points,
        }
        if trajectory:
            d["trajectory"] = self.trajectory.to_dict()
        return d


# --------------------------------------------------------------------------- model pieces


@dataclass(frozen=True, eq=False)
class _Plant:
    """``x' = A x + (B0 + Bc cos(W t) + Bs sin(W t)) u`` (``W = 0``: no ripple)."""

    A: np.ndarray
    B0: np.ndarray
    Bc: np.ndarray
    Bs: np.ndarray
    W: float
    Q: np.ndarray
    R: np.ndarray

    @property
    def ripple(self) -> bool:
        return self.W > 0 and bool(np.any(self.Bc) or np.any(self.Bs))

    def B(self, t: float) -> np.ndarray:
        return self.B0 + self.Bc * math.cos(self.W * t) + self.Bs * math.sin(self.W * t)


def _plant(system, model: str) -> _Plant:
    A, Q, R = (np.asarray(M, dtype=float) for M in (system.A, system.Q, system.R))
    B = np.asarray(system.B, dtype=float)
    zero = np.zeros_like(B)
    if model == "lti":
        return _Plant(A, B, zero, zero, 0.0, Q, R)
    phys = system.plant
    if not getattr(phys, "time_periodic", False) or not phys.period:
        # A model without a ripple (e.g. a DC-biased package): its time-periodic model is the LTI one.
        return _Plant(A, B, zero, zero, 0.0, Q, R)
    # The generated B_t holds the harmonics 0 and 2w only (SPEC [5.4]); find them from samples
    # and check that they reproduce B_t, so that the exact interval maps below describe it.
    period = float(phys.period)
    W = 2 * math.pi / period
    ts = np.arange(8) * period / 8
    Bt = np.asarray(phys.B_t(ts), dtype=float)
    B0 = Bt.mean(axis=0)
    Bc = 2 * np.mean(Bt * np.cos(W * ts)[:, None, None], axis=0)
    Bs = 2 * np.mean(Bt * np.sin(W * ts)[:, None, None], axis=0)
    plant = _Plant(A, B0, Bc, Bs, W, Q, R)
    check = 0.37 * period
    err = np.max(np.abs(plant.B(check) - np.asarray(phys.B_t(check), dtype=float)))
    if err > 1e-9 * max(np.max(np.abs(Bt)), 1e-300):
        raise NumericalError(f"the B_t of system {system.name!r} is not of the form B0 + a harmonic at 2w "
                             f"(residual {err:.3g}); the time-periodic bound needs it")
    return plant


def periodic_riccati(system, t: float = 0.0, *, tol: float = 1e-10, max_periods: int = 200) -> tuple[np.ndarray, dict]:
    """The stabilizing periodic Riccati solution ``P(t)`` of the time-periodic model [5.4].

    ``-P' = A'P + PA + Q - P B(t) R^-1 B(t)' P`` is integrated backwards one ripple period
    ``pi/w`` at a time from ``P = 0`` (SciPy ``DOP853``, ``rtol = 1e-11``): the ``k``-th iterate is
    the unconstrained optimal cost over ``k`` periods with no terminal weight, so the iterates
    increase to ``P(t)`` and each is a lower bound of it.

    Parameters
    ----------
    system : System
        A motor-bearing system.
    t : float
        Time (s) at which ``P`` is wanted (only ``t mod pi/w`` matters).
    tol : float
        Stop when an iterate changes by less than ``tol`` relative (Frobenius norm).
    max_periods : int
        Iteration limit.

    Returns
    -------
    P : ndarray, shape (n, n)
        Last iterate (a lower bound of ``P(t)``; equal to it to ``tol`` when converged).
    info : dict
        ``periods``, ``converged``, ``change`` (last relative change).

    Raises
    ------
    ArgumentError
        ``system`` is given by its matrices.

    Examples
    --------
    >>> import numpy as np, mancal
    >>> from mancal.analysis.bound import periodic_riccati
    >>> s = mancal.load_system("prototype")
    >>> P, info = periodic_riccati(s)
    >>> _, P_lti = mancal.lqr_gain(s.A, s.B, s.Q, s.R)
    >>> info["converged"], bool(P[0, 0] > P_lti[0, 0])   # the ripple costs control authority
    (True, True)
    """
    from scipy.integrate import solve_ivp

    require_physical(system, "the periodic Riccati solution")
    plant = _plant(system, "ltp")
    A, Q = plant.A, plant.Q
    if not plant.ripple:  # no ripple: the periodic solution is the algebraic one
        return lqr_gain(A, plant.B0, Q, plant.R)[1], {"periods": 0, "converged": True, "change": 0.0}
    Rinv = np.linalg.inv(plant.R)
    n = A.shape[0]
    period = 2 * math.pi / plant.W
    t0 = float(t)

    def rhs(tau, y):
        # tau runs forward while time runs backwards: time = t0 + period - tau.
        P = y.reshape(n, n)
        Bt = plant.B(t0 + period - tau)
        dP = A.T @ P + P @ A + Q - P @ Bt @ Rinv @ Bt.T @ P
        return ((dP + dP.T) / 2).ravel()

    P = np.zeros((n, n))

    scale = float(np.linalg.norm(lqr_gain(A, plant.B0, Q, plant.R)[1]))
    change = math.inf
    k = 0
    for k in range(1, int(max_periods) + 1):
        sol = solve_ivp(rhs, (0.0, period), P.ravel(), method="DOP853", rtol=1e-11, atol=1e-13 * scale)
        if not sol.success:
            raise NumericalError(f"periodic Riccati integration failed: {sol.message}")
        Pn = sol.y[:, -1].reshape(n, n)
        change = float(np.linalg.norm(Pn - P)) / max(float(np.linalg.norm(Pn)), 1e-300)
        P = (Pn + Pn.T) / 2
        if change < tol:
            break
    return P, {"periods": k, "converged": bool(change < tol), "change": change}


def _interval_maps(plant: _Plant, dt: float):
    """Exact interval maps with the input constant on ``[t_k, t_k + dt]``.

    The augmented state ``z = [x, u, u cos(W t), u sin(W t)]`` obeys ``z' = M z`` (the
    oscillator pair carries the ripple exactly); ``z(t_k) = S_k [x_k; u_k]``. Returns ``E =
    expm(M dt)`` and the Van Loan cost matrix ``C = int_0^dt expm(M s)' Wz expm(M s) ds``
    (``Wz = diag(Q, R, 0, 0)``) with the size of ``z``.
    """
    A, Q, R = plant.A, plant.Q, plant.R
    n, m = plant.B0.shape
    rip = plant.ripple
    nz = n + (3 * m if rip else m)
    M = np.zeros((nz, nz))
    M[:n, :n] = A
    M[:n, n:n + m] = plant.B0
    if rip:
        M[:n, n + m:n + 2 * m] = plant.Bc
        M[:n, n + 2 * m:] = plant.Bs
        I = np.eye(m)
        M[n + m:n + 2 * m, n + 2 * m:] = -plant.W * I
        M[n + 2 * m:, n + m:n + 2 * m] = plant.W * I
    Wz = np.zeros((nz, nz))
    Wz[:n, :n] = Q
    Wz[n:n + m, n:n + m] = R
    # Van Loan: expm([[-M', Wz], [0, M]] dt) = [[., F12], [0, E]] and int = E' F12.
    big = np.zeros((2 * nz, 2 * nz))
    big[:nz, :nz] = -M.T
    big[:nz, nz:] = Wz
    big[nz:, nz:] = M
    F = sla.expm(big * dt)
    E = F[nz:, nz:]
    C = E.T @ F[:nz, nz:]
    return M, E, (C + C.T) / 2


def _lift(plant: _Plant, t: float) -> np.ndarray:
    """``S_k``: ``z(t_k) = S_k [x; u]``, shape (nz, n + m)."""
    n, m = plant.B0.shape
    if not plant.ripple:
        return np.eye(n + m)
    S = np.zeros((n + 3 * m, n + m))
    S[:n + m, :n + m] = np.eye(n + m)
    S[n + m:n + 2 * m, n:] = math.cos(plant.W * t) * np.eye(m)
    S[n + 2 * m:, n:] = math.sin(plant.W * t) * np.eye(m)
    return S


# --------------------------------------------------------------------------- constraints


#: ``(Tx, Ty, limit)``: rows of the x and y displacements at the constrained points, and the limit (m).
_GapRows = tuple[np.ndarray, np.ndarray, float]


def _gap_rows(system, points: str) -> _GapRows | None:
    """Rows ``Tx``, ``Ty`` (k, n) of the x and y displacements at the constrained points, and ``h``.

    ``sensor_to_bearing`` maps the sensor displacements ``[x_1..x_q, y_1..y_q]`` (the first
    ``2q`` states) to the bearing ones ``[x_a, x_b, ..., y_a, y_b, ...]``; the radial
    displacement at point ``j`` is ``hypot(Tx[j] x, Ty[j] x)``.
    """
    if getattr(system, "plant", None) is None:
        return None

    lim = physical_limits(system)
    p = lim.sensor_to_bearing.shape[0]
    half = p // 2
    blocks = []
    if points in ("bearings", "both"):
        blocks.append(lim.sensor_to_bearing)
    if points in ("sensors", "both"):
        blocks.append(np.eye(p))
    full = []
    for Tm in blocks:
        F = np.zeros((p, system.n))
        F[:, :Tm.shape[1]] = Tm
        full.append(F)
    Tx = np.vstack([F[:half] for F in full])
    Ty = np.vstack([F[half:] for F in full])
    return Tx, Ty, lim.gap


def _radial(rows: _GapRows, x: np.ndarray) -> np.ndarray:
    """Radial displacements (..., k) of states (..., n) at the points of :func:`_gap_rows`."""
    Tx, Ty, _ = rows
    return np.hypot(x @ Tx.T, x @ Ty.T)


# --------------------------------------------------------------------------- NLP


def _solve_nlp(plant: _Plant, system, model: str, x0: np.ndarray, T: float, N: int, I_max: float,
               gap: _GapRows | None, P_T: np.ndarray, xs: np.ndarray, us: float, Jref: float,
               init: tuple[np.ndarray, np.ndarray] | None, max_iter: int):
    import casadi as ca

    n, m = plant.B0.shape
    dt = T / N
    # SX for the linear models (small dense expressions); MX for the nonlinear one, whose
    # interval map is one mapped function node (building the expanded graph would take minutes).
    sym: Any = ca.MX if model == "nonlinear" else ca.SX
    Xs: Any = sym.sym("X", n, N + 1)  # scaled states
    Us: Any = sym.sym("U", m, N)       # scaled inputs
    f: Any = 0
    g: list[Any] = []
    if model in ("lti", "ltp"):
        _, E, C = _interval_maps(plant, dt)
        Dk = np.concatenate([xs, np.full(m, us)])
        for k in range(N):
            S = _lift(plant, k * dt)
            Phi = (E @ S)[:n]                       # x_{k+1} = Phi [x_k; u_k]
            H = S.T @ C @ S                           # interval cost [x;u]' H [x;u]
            Hs = (Dk[:, None] * H * Dk[None, :]) / Jref
            Phis = Phi * Dk[None, :] / xs[:, None]
            w = ca.vertcat(Xs[:, k], Us[:, k])
            f = f + ca.bilin(ca.DM(Hs), w, w)
            g.append(Xs[:, k + 1] - ca.mtimes(ca.DM(Phis), w))
    else:
        rhs, p_np = casadi_rhs(system)
        par = ca.DM(p_np)
        # RK4 step: 1/32 of the ripple period, and at most 0.25 over the fastest open-loop rate.
        rate = float(np.max(np.abs(np.linalg.eigvals(plant.A))))
        h_max = min(2 * math.pi / plant.W / _RK4_STEPS_PER_RIPPLE if plant.ripple else math.inf,
                    0.25 / rate if rate > 0 else math.inf)
        steps = max(1, math.ceil(dt / h_max)) if math.isfinite(h_max) else 1
        h = dt / steps
        xv = ca.SX.sym("x", n)   # scaled
        uv = ca.SX.sym("u", m)   # scaled
        tv = ca.SX.sym("t")
        Qd, Rd = ca.DM(plant.Q), ca.DM(plant.R)
        u_phys = us * uv

        def dyn(xx, tt):
            return rhs(xx, u_phys, tt, par)

        def ell(xx):
            return ca.bilin(Qd, xx, xx) + ca.bilin(Rd, u_phys, u_phys)

        xx, cost = ca.DM(xs) * xv, 0
        for j in range(steps):
            tt = tv + j * h
            k1 = dyn(xx, tt)
            k2 = dyn(xx + h / 2 * k1, tt + h / 2)
            k3 = dyn(xx + h / 2 * k2, tt + h / 2)
            k4 = dyn(xx + h * k3, tt + h)
            cost = cost + h / 6 * (ell(xx) + 2 * ell(xx + h / 2 * k1) + 2 * ell(xx + h / 2 * k2) + ell(xx + h * k3))
            xx = xx + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step_fn = ca.Function("interval", [xv, uv, tv], [xx / ca.DM(xs), cost / Jref])
        xn, ck = step_fn.map(N, "serial")(Xs[:, :N], Us, ca.DM(np.arange(N) * dt).T)
        f = ca.sum2(ck)
        g.append(ca.vec(Xs[:, 1:] - xn))
        plant_steps = steps
    g.append(Xs[:, 0] - x0 / xs)
    ng_eq = sum(int(gi.numel()) for gi in g)
    f = f + ca.bilin(ca.DM((xs[:, None] * P_T * xs[None, :]) / Jref), Xs[:, N], Xs[:, N])
    n_gap = 0
    if gap is not None:
        Tx, Ty, glim = gap
        Txs = ca.DM(Tx * xs[None, :] / glim)      # scaled: radial^2 / glim^2 <= 1
        Tys = ca.DM(Ty * xs[None, :] / glim)
        for k in range(1, N + 1):
            zx = ca.mtimes(Txs, Xs[:, k])
            zy = ca.mtimes(Tys, Xs[:, k])
            for j in range(Tx.shape[0]):
                g.append(zx[j] ** 2 + zy[j] ** 2)
                n_gap += 1
    w = ca.vertcat(ca.vec(Xs), ca.vec(Us))
    gv = ca.vertcat(*g)
    lbg = np.concatenate([np.zeros(ng_eq), np.full(n_gap, -np.inf)])
    ubg = np.concatenate([np.zeros(ng_eq), np.ones(n_gap)])
    ub_u = I_max / us if math.isfinite(I_max) else np.inf
    lbx = np.concatenate([np.full(n * (N + 1), -np.inf), np.full(m * N, -ub_u)])
    ubx = -lbx
    if init is not None:
        xi, ui = init
        w0 = np.concatenate([(xi / xs).ravel(), np.clip(ui / us, -ub_u, ub_u).ravel()])
    else:
        w0 = np.concatenate([np.tile(x0 / xs, N + 1), np.zeros(m * N)])
    opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
            "ipopt.max_iter": int(max_iter), "ipopt.mu_strategy": "adaptive",
            "show_eval_warnings": False}      # a backtracked NaN trial point is IPOPT's business
    solver = ca.nlpsol("mancal_bound", "ipopt", {"x": w, "f": f, "g": gv}, opts)
    t0 = time.perf_counter()
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - t0
    stats = dict(solver.stats())
    wopt = np.asarray(sol["x"]).ravel()
    # ca.vec is column-major: X[:, k] is contiguous.
    X = wopt[:n * (N + 1)].reshape(N + 1, n) * xs
    U = wopt[n * (N + 1):].reshape(N, m) * us
    lam = np.asarray(sol["lam_g"]).ravel()
    mu = np.maximum(lam[ng_eq:], 0.0) * Jref      # multipliers of radial^2/glim^2 <= 1 (cost units)
    info = {"return_status": str(stats.get("return_status", "")), "iterations": int(stats.get("iter_count", 0)),
            "success": bool(stats.get("success", False)), "time_s": elapsed, "variables": int(w.numel()),
            "constraints": int(gv.numel())}
    if model == "nonlinear":
        info["rk4_steps_per_interval"] = plant_steps
    return X, U, float(sol["f"]) * Jref, mu, info


# --------------------------------------------------------------------------- dual bound


def _dual_bound(plant: _Plant, x0: np.ndarray, T: float, N: int, Xbar: np.ndarray, Ubar: np.ndarray,
                I_max: float, gap: _GapRows | None, mu: np.ndarray, P_T: np.ndarray):
    """``LB`` of the module docstring at a piecewise-constant input near the NLP's ``Ubar``.

    The NLP meets its dynamics only to its tolerance, and re-simulating ``Ubar`` alone from
    ``x0`` would amplify that error by the open-loop instability (``e^(lambda T)``): the input
    used is ``u_k = Ubar_k + K_k (x_k - Xbar_k)``, still constant on each interval, with ``K_k``
    the time-varying discrete LQR gain of the exact interval maps, so that the exact trajectory
    stays on the NLP's. Returns ``LB``, the exact states (N + 1, n), that input (N, m) and the
    quadrature margin.
    """
    n, m = plant.B0.shape
    dt = T / N
    M, E, C = _interval_maps(plant, dt)
    nz = M.shape[0]
    lifts = [_lift(plant, k * dt) for k in range(N)]
    Phis = [(E @ S)[:n] for S in lifts]
    Hs = [S.T @ C @ S for S in lifts]
    # Backward discrete Riccati recursion of the exact interval problem (terminal P_T).
    K = np.zeros((N, m, n))
    Pn = P_T
    for k in range(N - 1, -1, -1):
        Ax, Bu = Phis[k][:, :n], Phis[k][:, n:]
        H = Hs[k]
        Guu = H[n:, n:] + Bu.T @ Pn @ Bu
        Gux = H[n:, :n] + Bu.T @ Pn @ Ax
        K[k] = -np.linalg.solve(Guu, Gux)
        Pn = H[:n, :n] + Ax.T @ Pn @ Ax + Gux.T @ K[k]
        Pn = (Pn + Pn.T) / 2
    # Exact forward pass and the exact cost L(u) = J_T + sum mu g.
    X = np.zeros((N + 1, n))
    U = np.zeros((N, m))
    X[0] = x0
    J = 0.0
    Z0 = np.zeros((N, nz))
    for k in range(N):
        U[k] = Ubar[k] + K[k] @ (X[k] - Xbar[k])
        zk = lifts[k] @ np.concatenate([X[k], U[k]])
        Z0[k] = zk
        J += float(zk @ C @ zk)
        X[k + 1] = (E @ zk)[:n]
    J += float(X[N] @ P_T @ X[N])
    nu = np.zeros((N + 1, n))
    if gap is not None and mu.size:
        Tx, Ty, glim = gap
        zx, zy = X @ Tx.T, X @ Ty.T
        idx = 0
        for k in range(1, N + 1):   # the NLP's order: node, then point
            for j in range(Tx.shape[0]):
                gk = (zx[k, j] ** 2 + zy[k, j] ** 2) / glim ** 2 - 1.0
                J += mu[idx] * gk
                nu[k] += mu[idx] * 2 * (zx[k, j] * Tx[j] + zy[k, j] * Ty[j]) / glim ** 2
                idx += 1
    # Hamiltonian interval system on [z, p]: p' = -A'p - 2 Q x.
    MH = np.zeros((nz + n, nz + n))
    MH[:nz, :nz] = M
    MH[nz:, :n] = -2 * plant.Q
    MH[nz:, nz:] = -plant.A.T
    EH = sla.expm(MH * dt)
    Epz, Epp = EH[nz:, :nz], EH[nz:, nz:]
    # Backward pass for p(t_k^+).
    Pk = np.zeros((N, n))
    p_end = 2 * P_T @ X[N] + nu[N]
    for k in range(N - 1, -1, -1):
        Pk[k] = np.linalg.solve(Epp, p_end - Epz @ Z0[k])
        p_end = Pk[k] + nu[k]
    r = float(np.linalg.eigvalsh(plant.R)[0])
    lim = I_max if math.isfinite(I_max) else np.inf

    def integral(points: int) -> float:
        s, wts = np.polynomial.legendre.leggauss(points)
        s = (s + 1) * dt / 2
        wts = wts * dt / 2
        total = 0.0
        for sj, wj in zip(s, wts):
            Ej = sla.expm(MH * sj)
            ZH = np.concatenate([Z0, Pk], axis=1) @ Ej.T         # (N, nz + n) at t_k + sj
            tj = np.arange(N) * dt + sj
            p = ZH[:, nz:]
            if plant.ripple:
                G = (2 * U @ plant.R + p @ plant.B0 + np.cos(plant.W * tj)[:, None] * (p @ plant.Bc)
                     + np.sin(plant.W * tj)[:, None] * (p @ plant.Bs))
            else:
                G = 2 * U @ plant.R + p @ plant.B0
            v = np.clip(U - G / (2 * r), -lim, lim)
            d = v - U
            total += wj * float(np.sum(G * d + r * d * d))
        return total

    coarse, fine = integral(_QUAD_POINTS), integral(2 * _QUAD_POINTS)
    margin = abs(fine - coarse)
    return J + fine - margin, X, U, margin


# --------------------------------------------------------------------------- driver


def _check_model(model: str) -> str:
    if model not in BOUND_MODELS:
        raise ArgumentError(f"model must be one of {', '.join(BOUND_MODELS)}; got {model!r}")
    return model


def _positive(value, name: str, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{name} must be a positive number, got {value!r}") from None
    if not (v > 0 and (math.isfinite(v) or (allow_inf and v == math.inf))):
        raise ArgumentError(f"{name} must be a positive{'' if allow_inf else ' finite'} number, got {value!r}")
    return v


def _claims(model: str, I_max: float, gap_limit: float | None, converged: bool) -> tuple[bool, str]:
    limits = []
    if math.isfinite(I_max):
        limits.append(f"|u_i| <= {I_max:g} A")
    if gap_limit is not None:
        limits.append(f"radial displacement <= {gap_limit:g} m")
    lim = ("keeps " + " and ".join(limits) + " for all t >= 0") if limits else "(no limits imposed)"
    if model == "lti":
        return True, ("certified lower bound: every controller whose trajectory on the LTI model from x0 "
                      f"{lim} has an infinite-horizon cost >= cost (dual bound of the continuous-time "
                      "problem over all measurable inputs; tail beyond T bounded by the unconstrained LQR value "
                      "x(T)'P x(T))")
    if model == "ltp":
        if converged:
            return True, ("certified lower bound: every controller whose trajectory on the time-periodic model from "
                          f"x0 {lim} has an infinite-horizon cost >= cost (dual bound of the "
                          "continuous-time problem over all measurable inputs; tail bounded by the periodic Riccati "
                          "value x(T)'P(T)x(T), P(T) from below)")
        return True, ("certified lower bound with a weaker tail: the periodic Riccati iteration did not converge; "
                      "its last iterate (a finite-horizon cost, below the periodic solution) bounds the tail, so "
                      f"cost is still below the cost of every controller that {lim}, but not tight")
    at_nodes = " and ".join(limits) or "no limits"
    return False, ("not certified: a local optimum of the nonconvex nonlinear problem with piecewise-constant "
                   f"inputs ({at_nodes} at the nodes), RK4-integrated, with the time-periodic Riccati value as "
                   "terminal weight (not a bound on the nonlinear tail); an estimate of the best achievable "
                   "cost, not a lower bound")


def optimal_bound(system, x0, model: str = "lti", horizon: float | None = None, I_max: float | None = None,
                  gap_fraction: float | None = DEFAULT_GAP_FRACTION, intervals: int = DEFAULT_INTERVALS, *,
                  gap_points: str = "bearings", refinements: int = 0, max_iter: int = 1000,
                  _riccati: tuple | None = None) -> Bound:
    """The constrained open-loop optimal cost from ``x0``: a lower bound for every controller.

    See the module docstring for the problem, the proof that it bounds every admissible
    controller's cost (LTI and time-periodic) and the dual treatment of the discretization.

    Parameters
    ----------
    system : System, str or parameters
        Anything :func:`mancal.load_system` accepts. ``"ltp"`` and ``"nonlinear"``, the default
        ``I_max`` and the gap limit need a motor-bearing.
    x0 : array_like, shape (n,)
        Initial state (m, m/s), not zero.
    model : {"lti", "ltp", "nonlinear"}
    horizon : float, optional
        ``T`` (s); default 10 time constants of the LQR closed loop (21.6 ms on the prototype).
    I_max : float, optional
        Input limit ``|u_i| <= I_max`` (A); default the bias ``I_0`` of a motor-bearing, none
        (``inf``) for a matrix system. ``math.inf`` removes it.
    gap_fraction : float or None
        Radial displacement limit as a fraction of ``h`` (default 0.8); ``None`` removes it
        (always none for a matrix system).
    intervals : int
        Number ``N`` of input intervals (``>= 2``).
    gap_points : {"bearings", "sensors", "both"}
        Where the gap limit applies (default the bearings).
    refinements : int
        Re-solve on ``2N, 4N, ...`` this many times; ``convergence`` lists every grid, the
        finest is reported (its dual bound, or the largest of all, which are all valid).
    max_iter : int
        IPOPT iteration limit.

    Returns
    -------
    Bound

    Raises
    ------
    ArgumentError
        Bad arguments (the message names the argument), ``x0`` outside the gap limit.
    NumericalError
        IPOPT fails, or the limits cannot be met from ``x0`` (infeasible).

    Examples
    --------
    >>> import numpy as np, mancal
    >>> from mancal.analysis.bound import optimal_bound
    >>> s = mancal.load_system("prototype")
    >>> x0 = 1e-4 * np.eye(8)[0]
    >>> b = optimal_bound(s, x0, intervals=60)
    >>> lqr = mancal.design(s, "lqr", x0=x0).cost_x0
    >>> b.certified, bool(b.cost <= lqr), round(b.cost / lqr, 3)   # the limits are inactive here
    (True, True, 1.0)
    """
    system = load_system(system)
    model = _check_model(model)
    x0 = check_x0(x0, system.n)
    if model != "lti":
        require_physical(system, f"the {model} bound")
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 2:
        raise ArgumentError(f"intervals must be an integer >= 2, got {intervals!r}")
    if isinstance(refinements, bool) or not isinstance(refinements, (int, np.integer)) or not 0 <= refinements <= 4:
        raise ArgumentError(f"refinements must be an integer in [0, 4], got {refinements!r}")
    if gap_points not in ("bearings", "sensors", "both"):
        raise ArgumentError(f"gap_points must be 'bearings', 'sensors' or 'both', got {gap_points!r}")
    if I_max is None:
        I_max = float(system.plant.bias_current) if system.plant is not None else math.inf
    I_max = _positive(I_max, "I_max", allow_inf=True)
    gap: _GapRows | None = None
    gap_limit = None
    try:
        gap_rows = _gap_rows(system, gap_points) if system.plant is not None else None
    except ArgumentError:
        if gap_fraction is not None:  # e.g. a package with no sensor_to_bearing: say why
            raise
        gap_rows = None
    if gap_fraction is not None:
        gap_fraction = _positive(gap_fraction, "gap_fraction")
        if gap_fraction > 1:
            raise ArgumentError(f"gap_fraction must be in (0, 1] (a fraction of the gap h), got {gap_fraction!r}")
        rows = gap_rows
        if rows is not None:
            gap_limit = gap_fraction * rows[2]
            gap = (rows[0], rows[1], gap_limit)
            r0 = float(np.max(_radial(rows, x0)))
            if r0 > gap_limit:
                raise ArgumentError(f"x0 is outside the gap limit: radial displacement {r0:.4g} m > gap_fraction * h "
                                    f"= {gap_limit:.4g} m")
    plant = _plant(system, model)
    F_lqr, P_lqr = lqr_gain(plant.A, plant.B0, plant.Q, plant.R)
    if horizon is None:
        alpha = float(np.max(np.linalg.eigvals(plant.A + plant.B0 @ F_lqr).real))
        horizon = DEFAULT_HORIZON_TIME_CONSTANTS / abs(alpha)
    T = _positive(horizon, "horizon")
    converged = True
    if model == "lti" or not plant.ripple:
        # (a physical model without a ripple: its time-periodic model is the LTI one)
        P_T, P_0, terminal = P_lqr, P_lqr, "riccati"
        info_T = {"periods": 0, "change": 0.0, "converged": True}
    else:
        # (the nonlinear model passes its own to the time-periodic start: computed once)
        P_T, info_T, P_0 = _riccati if _riccati is not None else (*periodic_riccati(system, T),
                                                                    periodic_riccati(system, 0.0)[0])
        converged = info_T["converged"]
        terminal = "periodic-riccati"
    unconstrained = float(x0 @ P_0 @ x0)
    Jref = max(unconstrained, 1e-300)
    # Scales: displacements by h (or |x0|), velocities by h w_n, inputs by I_max (or 1).

    d = gap_rows[2] if gap_rows is not None else float(np.max(np.abs(x0)))
    p = system.n // 2 if system.n % 2 == 0 else system.n
    xs = np.concatenate([np.full(p, d), np.full(system.n - p, d * natural_frequency(plant.A))])
    us = I_max if math.isfinite(I_max) else 1.0
    init = None
    if model == "nonlinear":
        # Start the nonconvex problem from the time-periodic optimum (its linearization at 0).
        lin = optimal_bound(system, x0, "ltp", T, I_max, gap_fraction, int(intervals), gap_points=gap_points,
                            max_iter=max_iter, _riccati=(P_T, info_T, P_0))
        init = (lin.trajectory.x, lin.trajectory.u)
    runs: list[dict[str, Any]] = []
    best_lb = -math.inf
    N = int(intervals)
    for level in range(int(refinements) + 1):
        if level > 0:  # warm start from the previous grid: each interval split in two
            Xp, Up = runs[-1]["X"], runs[-1]["U"]
            Xi = np.empty((N + 1, system.n))
            Xi[0::2] = Xp
            Xi[1::2] = (Xp[:-1] + Xp[1:]) / 2
            init = (Xi, np.repeat(Up, 2, axis=0))
        X, U, fdisc, mu, info = _solve_nlp(plant, system, model, x0, T, N, I_max, gap, P_T, xs, us, Jref,
                                           init, max_iter)
        if not info["success"] and info["return_status"] != "Solved_To_Acceptable_Level":
            what = "the limits cannot be met from x0" if "Infeasible" in info["return_status"] else "IPOPT failed"
            raise NumericalError(f"{model} bound with {N} intervals: {what} ({info['return_status']})")
        lb = None
        margin = None
        if model != "nonlinear":
            lb, X, U, margin = _dual_bound(plant, x0, T, N, X, U, I_max, gap, mu, P_T)
            best_lb = max(best_lb, lb)
            # The exact cost of U: the NLP's objective up to its tolerance.
            info["quadrature_margin"] = margin
        runs.append({"intervals": N, "discrete_cost": fdisc, "lower_bound": lb, "X": X, "U": U, "info": info})
        N *= 2
    last = runs[-1]
    X, U, info = last["X"], last["U"], last["info"]
    N = last["intervals"]
    certified, claim = _claims(model, I_max, gap_limit, converged)
    cost = best_lb if model != "nonlinear" else last["discrete_cost"]
    if model != "lti":
        info = dict(info, riccati_periods=info_T["periods"], riccati_change=info_T["change"])
    tol_u = 1e-6 * (I_max if math.isfinite(I_max) else 1.0)
    active = {"current": int(np.sum(np.abs(U) >= I_max - tol_u)) if math.isfinite(I_max) else 0, "gap": 0}
    ratio = None
    if gap is not None:
        radial = _radial(gap, X[1:]) / gap_limit
        ratio = float(np.max(radial))
        active["gap"] = int(np.sum(radial >= 1 - 1e-6))
    return Bound(
        cost=float(cost), horizon_s=T, max_abs_input=np.max(np.abs(U), axis=0), model=model,
        trajectory=BoundTrajectory(t=np.linspace(0.0, T, N + 1), x=X, u=U), certified=certified, claim=claim,
        discrete_cost=float(last["discrete_cost"]), lower_bound=None if model == "nonlinear" else float(best_lb),
        unconstrained_cost=unconstrained, I_max=I_max, gap_limit=gap_limit, max_gap_ratio=ratio, intervals=N,
        active=active,
        convergence=tuple({k: r[k] for k in ("intervals", "discrete_cost", "lower_bound")} for r in runs),
        terminal=terminal, solver=info, system=system.name, x0=x0, gap_points=gap_points,
    )


def compare_designs(system, bound: Bound, laws: tuple[str, ...] = ("lqr", "lqrd", "pd2p"),
                    t_end: float | None = None,
                    say: Callable[[str], None] = lambda msg: None) -> list[dict[str, Any]]:
    """Each state-feedback design's cost from the bound's ``x0`` on its model, as a ratio to it.

    The designs are :func:`mancal.design` with ``x0`` (criterion ``x0'Px0``). On the LTI model
    the cost is exact (``x0' P_F x0``); on the others it is ``int_0^t_end (x'Qx + u'Ru) dt`` of
    :func:`mancal.simulate` (trapezoidal, at least 4001 samples; the tail beyond
    ``t_end`` is left out, so the ratio is if anything too low); the LTI trajectory is sampled
    exactly (transition matrix). ``admissible`` says whether the
    simulated trajectory keeps the bound's limits (``|u_i| <= I_max``, radial displacement within
    ``gap_limit``); the bound holds for admissible controllers only, so only their ratios are
    certainly ``>= 1``.

    Parameters
    ----------
    system : System
    bound : Bound
    laws : tuple of str
    t_end : float, optional
        Simulated time (s); default the bound's horizon.
    say : callable(str)
        Told each stage (a design, a simulation).

    Returns
    -------
    list of dict
        ``law``, ``cost``, ``ratio``, ``max_abs_input`` (A, per input), ``admissible``,
        ``stabilizing`` (of the design on the LTI model), ``converged``, ``failed`` and
        ``note``. A design that did not converge or does not stabilize is ``failed``: its
        ``cost``, ``ratio`` and ``max_abs_input`` are ``None`` (never a result) and ``note``
        says why (the design's message).

    Examples
    --------
    >>> import numpy as np, mancal
    >>> from mancal.analysis.bound import optimal_bound, compare_designs
    >>> s = mancal.load_system("prototype")
    >>> b = optimal_bound(s, 1e-4 * np.eye(8)[0], intervals=40)
    >>> rows = compare_designs(s, b, laws=("lqr", "pd2p"))
    >>> [(r["law"], r["admissible"], bool(r["ratio"] >= 1 - 1e-9)) for r in rows]
    [('lqr', True, True), ('pd2p', True, True)]
    """
    from scipy.integrate import trapezoid

    system = load_system(system)
    t_end = bound.horizon_s if t_end is None else _positive(t_end, "t_end")
    rows = []
    for law in laws:
        say(f"designing {law} for x0")
        d = design(system, law, x0=bound.x0)
        row: dict[str, Any] = {"law": law, "stabilizing": bool(d.stabilizing), "converged": bool(d.converged),
                               "failed": not d.ok, "note": ""}
        if not d.ok:
            why = "did not converge" if not d.converged else "does not stabilize"
            row.update(cost=None, ratio=None, max_abs_input=None, admissible=False,
                       note=f"design failed: {why} ({d.message})")
            rows.append(row)
            continue
        period = system.plant.period if system.plant is not None else None
        samples = max(4001, int(20 * t_end / period) if period else 4001)
        t_eval = np.linspace(0, t_end, samples)
        if bound.model == "lti":
            # The LTI loop exactly, by its transition matrix over the sample step (no integrator).
            AF = system.A + system.B @ d.F
            step = sla.expm(AF * (t_eval[1] - t_eval[0]))
            xs = np.empty((samples, system.n))
            xs[0] = bound.x0
            for k in range(1, samples):
                xs[k] = step @ xs[k - 1]

            rx, rt, ru = xs, t_eval, xs @ d.F.T
        else:
            say(f"simulating {law} on the {bound.model} model")
            try:
                r = simulate(system, d.F, bound.x0, t_end, model=bound.model, t_eval=t_eval, terminal=False)
                rx, rt, ru = r.x, r.t, r.u
            except (ArgumentError, NumericalError, ResourceError) as exc:  # e.g. a contact; a budget
                row.update(cost=None, ratio=None, max_abs_input=None, admissible=False, failed=True,
                           note=f"simulation failed: {exc}")
                rows.append(row)
                continue
        if bound.model == "lti" and d.stabilizing:
            cost = float(d.cost_x0)
        else:
            ell = np.einsum("ti,ij,tj->t", rx, system.Q, rx) + np.einsum("ti,ij,tj->t", ru, system.R, ru)
            cost = float(trapezoid(ell, rt))
            row["note"] = f"cost integrated over {t_end:g} s of simulation"
        ok = bool(np.all(np.abs(ru) <= bound.I_max * (1 + 1e-9)))
        if bound.gap_limit is not None:
            rows_gap = _gap_rows(system, bound.gap_points)
            ok = ok and rows_gap is not None and bool(np.max(_radial(rows_gap, rx)) <= bound.gap_limit)
        row.update(cost=cost, ratio=bound.ratio(cost), max_abs_input=np.max(np.abs(ru), axis=0).tolist(),
                   admissible=ok and bool(np.all(np.isfinite(rx))))
        rows.append(row)
    return rows


def compare_controller(system, bound: Bound, controller, t_end: float | None = None,
                       **simulate_kw) -> dict[str, Any]:
    """An output-feedback controller's cost on its realistic loop from the bound's ``x0``, as a ratio.

    The loop (sensors, amplifiers, sampled controller: :func:`mancal.simulation.realistic.simulate_realistic`
    on the bound's model) is simulated from ``x0``; the cost is
    ``int_0^t_end (x'Qx + i'Ri) dt`` with ``i`` the coil control currents that flow (the amplifier
    outputs: the plant input of the bound), trapezoidal on the output grid, the tail beyond
    ``t_end`` left out (so the ratio is if anything too low). ``admissible``: ``|i_k| <= I_max``
    and the radial displacement within ``gap_limit`` on the whole run. The bound covers this
    controller exactly when it is admissible (its plant trajectory is one of those of the
    module docstring's argument, whatever the loop's own states).

    Parameters
    ----------
    system : System
    bound : Bound
    controller : mancal.loop.controller.Controller
    t_end : float, optional
        Simulated time (s); default the bound's horizon.
    **simulate_kw
        Passed to ``simulate_realistic`` (e.g. ``controller_init="settled"``).

    Returns
    -------
    dict
        ``cost``, ``ratio``, ``max_abs_input`` (A), ``admissible``, ``terminated`` (contact),
        ``note``.

    Examples
    --------
    >>> import numpy as np, mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.analysis.bound import optimal_bound, compare_controller
    >>> s = mancal.load_system("prototype")
    >>> b = optimal_bound(s, 1e-4 * np.eye(8)[0], intervals=40)
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> r = compare_controller(s, b, ctl)
    >>> r["admissible"], bool(r["ratio"] > 1)     # its derivative kick takes 14 A
    (False, True)
    """
    from scipy.integrate import trapezoid

    system = load_system(system)
    t_end = bound.horizon_s if t_end is None else _positive(t_end, "t_end")
    res = simulate_realistic(system, controller, bound.x0, t_end, model=bound.model, **simulate_kw)
    x, i = res.x, res.i
    ell = np.einsum("ti,ij,tj->t", x, system.Q, x) + np.einsum("ti,ij,tj->t", i, system.R, i)
    cost = float(trapezoid(ell, res.t))
    ok = bool(np.all(np.abs(i) <= bound.I_max * (1 + 1e-9))) and not res.terminated
    if bound.gap_limit is not None:
        rows_gap = _gap_rows(system, bound.gap_points)
        ok = ok and rows_gap is not None and bool(np.max(_radial(rows_gap, x)) <= bound.gap_limit)
    note = f"cost integrated over {float(res.t[-1]):g} s of simulation"
    if res.terminated:
        note += " (stopped at a contact)"
    return {"cost": cost, "ratio": bound.ratio(cost), "max_abs_input": np.max(np.abs(i), axis=0).tolist(),
            "admissible": ok and bool(np.all(np.isfinite(x))), "terminated": bool(res.terminated), "note": note}
