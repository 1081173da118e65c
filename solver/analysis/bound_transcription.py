"""The bound's optimal-control problem, transcribed: plant pieces, constraints, NLP, dual bound.

:func:`mancal.analysis.bound.optimal_bound` states the problem and why its value bounds every
controller's cost (see that module's docstring); this module holds its numerical pieces:

* :class:`BoundPlant`, the plant ``x' = A x + (B0 + Bc cos(W t) + Bs sin(W t)) u`` with the
  generated ``B_t``'s harmonics, and :func:`periodic_riccati`, the tail weight of the
  time-periodic model;
* :func:`interval_maps` and :func:`lift`, the exact interval maps of a piecewise-constant input
  (Van Loan);
* :func:`gap_rows` and :func:`radial`, the radial gap constraints;
* :func:`solve_nlp`, the direct multiple-shooting NLP (CasADi, IPOPT);
* :func:`dual_bound`, the certified lower bound at the NLP's solution.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from mancal.linalg.rk4 import rk4_step
from mancal.errors import NumericalError
from mancal.laws.lqr import lqr_gain
from mancal.simulation.simulate import physical_limits, require_physical

__all__ = ["QUAD_POINTS", "RK4_STEPS_PER_RIPPLE", "BoundPlant", "bound_plant", "periodic_riccati", "interval_maps",
           "lift", "GapRows", "gap_rows", "radial", "Tail", "BoundProblem", "solve_nlp", "dual_bound"]

#: Gauss-Legendre points per interval of the dual bound's quadrature (and twice that for its
#: error margin).
QUAD_POINTS = 8

#: RK4 steps of the nonlinear model: at least this many per ripple period ``pi/w``.
RK4_STEPS_PER_RIPPLE = 32


# --------------------------------------------------------------------------- model pieces


@dataclass(frozen=True, eq=False)
class BoundPlant:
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


def bound_plant(system, model: str) -> BoundPlant:
    """The plant of the ``model`` bound: ``B`` alone (LTI, or no ripple), or ``B_t``'s harmonics 0 and ``2w``.

    Parameters
    ----------
    system : System
        The system (a motor-bearing or a model package for ``"ltp"``/``"nonlinear"``).
    model : {"lti", "ltp", "nonlinear"}
        The bound's model.

    Returns
    -------
    BoundPlant
        ``A``, the mean input matrix ``B0``, the ripple's cosine and sine parts ``Bc``, ``Bs``
        at ``W = 2w`` (rad/s; ``W = 0``: no ripple) and the weights ``Q``, ``R``.

    Raises
    ------
    NumericalError
        The generated ``B_t`` is not of the form ``B0 + a harmonic at 2w``.

    Examples
    --------
    >>> import mancal
    >>> p = bound_plant(mancal.load_system("prototype"), "ltp")
    >>> p.ripple, p.B0.shape
    (True, (8, 4))
    """
    A, Q, R = (np.asarray(M, dtype=float) for M in (system.A, system.Q, system.R))
    B = np.asarray(system.B, dtype=float)
    zero = np.zeros_like(B)
    if model == "lti":
        return BoundPlant(A, B, zero, zero, 0.0, Q, R)
    phys = system.plant
    if not getattr(phys, "time_periodic", False) or not phys.period:
        # A model without a ripple (e.g. a DC-biased package): its time-periodic model is the LTI one.
        return BoundPlant(A, B, zero, zero, 0.0, Q, R)
    # The generated B_t holds the harmonics 0 and 2w only (SPEC [5.4]); find them from samples
    # and check that they reproduce B_t, so that the exact interval maps below describe it.
    period = float(phys.period)
    W = 2 * math.pi / period
    ts = np.arange(8) * period / 8
    Bt = np.asarray(phys.B_t(ts), dtype=float)
    B0 = Bt.mean(axis=0)
    Bc = 2 * np.mean(Bt * np.cos(W * ts)[:, None, None], axis=0)
    Bs = 2 * np.mean(Bt * np.sin(W * ts)[:, None, None], axis=0)
    plant = BoundPlant(A, B0, Bc, Bs, W, Q, R)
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
    plant = bound_plant(system, "ltp")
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


def interval_maps(plant: BoundPlant, dt: float):
    """Exact interval maps with the input constant on ``[t_k, t_k + dt]``.

    The augmented state ``z = [x, u, u cos(W t), u sin(W t)]`` obeys ``z' = M z`` (the
    oscillator pair carries the ripple exactly); ``z(t_k) = S_k [x_k; u_k]``. Returns ``E =
    expm(M dt)`` and the Van Loan cost matrix ``C = int_0^dt expm(M s)' Wz expm(M s) ds``
    (``Wz = diag(Q, R, 0, 0)``) with the size of ``z``.

    Parameters
    ----------
    plant : BoundPlant
        The plant (:func:`bound_plant`).
    dt : float
        Interval length (s).

    Returns
    -------
    M : ndarray, shape (nz, nz)
        The augmented dynamics, ``nz = n + 3m`` with a ripple, ``n + m`` without.
    E : ndarray, shape (nz, nz)
        ``expm(M dt)``.
    C : ndarray, shape (nz, nz)
        The cost of the interval, symmetric (cost units per squared state unit).

    Examples
    --------
    >>> import numpy as np, scipy.linalg, mancal
    >>> M, E, C = interval_maps(bound_plant(mancal.load_system("academic"), "lti"), 0.1)
    >>> M.shape, bool(np.allclose(E, scipy.linalg.expm(0.1 * M))), bool(np.allclose(C, C.T))
    ((6, 6), True, True)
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


def lift(plant: BoundPlant, t: float) -> np.ndarray:
    """``S_k``: ``z(t_k) = S_k [x; u]``, shape (nz, n + m).

    Parameters
    ----------
    plant : BoundPlant
        The plant (:func:`bound_plant`).
    t : float
        The node time ``t_k`` (s): the phase of the oscillator pair.

    Returns
    -------
    ndarray, shape (nz, n + m)
        The identity without a ripple; with one, ``u`` also fills ``u cos(W t)`` and
        ``u sin(W t)``.

    Examples
    --------
    >>> import mancal
    >>> lift(bound_plant(mancal.load_system("prototype"), "ltp"), 0.0).shape
    (20, 12)
    """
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
GapRows = tuple[np.ndarray, np.ndarray, float]


def gap_rows(system, points: str) -> GapRows | None:
    """Rows ``Tx``, ``Ty`` (k, n) of the x and y displacements at the constrained points, and ``h``.

    ``sensor_to_bearing`` maps the sensor displacements ``[x_1..x_q, y_1..y_q]`` (the first
    ``2q`` states) to the bearing ones ``[x_a, x_b, ..., y_a, y_b, ...]``; the radial
    displacement at point ``j`` is ``hypot(Tx[j] x, Ty[j] x)``.

    Parameters
    ----------
    system : System
        The system; ``None`` is returned for one given by its matrices.
    points : {"bearings", "sensors", "both"}
        The constrained points.

    Returns
    -------
    GapRows or None
        ``(Tx, Ty, h)``: the rows (k, n) and the air gap ``h`` (m).

    Examples
    --------
    >>> import mancal
    >>> Tx, Ty, h = gap_rows(mancal.load_system("prototype"), "bearings")
    >>> Tx.shape, Ty.shape, h
    ((2, 8), (2, 8), 0.0004)
    """
    if not system.is_physical:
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


def radial(rows: GapRows, x: np.ndarray) -> np.ndarray:
    """Radial displacements (..., k) of states (..., n) at the points of :func:`gap_rows`.

    Parameters
    ----------
    rows : GapRows
        ``(Tx, Ty, h)`` of :func:`gap_rows`.
    x : ndarray, shape (..., n)
        States (m, m/s).

    Returns
    -------
    ndarray, shape (..., k)
        The radial displacement at each point (m).

    Examples
    --------
    0.1 mm at the upper sensor's x axis moves the bearings by the sensor-to-bearing map:

    >>> import numpy as np, mancal
    >>> x = 1e-4 * np.eye(8)[0]
    >>> (radial(gap_rows(mancal.load_system("prototype"), "bearings"), x) * 1e6).round(3).tolist()
    [74.566, 25.788]
    """
    Tx, Ty, _ = rows
    return np.hypot(x @ Tx.T, x @ Ty.T)


# --------------------------------------------------------------------------- the problem


@dataclass(frozen=True)
class Tail:
    """The terminal weight ``P_T`` (at ``T``) and the unconstrained value ``P_0`` (at 0)."""

    P_T: np.ndarray             # (n, n)
    info: dict                  # periods, change, converged of the periodic Riccati iteration
    P_0: np.ndarray             # (n, n)
    kind: str                   # "riccati" or "periodic-riccati"


@dataclass(frozen=True)
class BoundProblem:
    """One bound's problem: the plant, the start, the horizon, the limits, the tail, the scales.

    What :func:`solve_nlp` transcribes and :func:`dual_bound` bounds.
    """

    plant: BoundPlant
    system: Any
    model: str
    x0: np.ndarray              # (n,) m, m/s
    T: float                    # s
    I_max: float                # A (inf: none)
    gap: GapRows | None         # rows and limit (m) of the gap constraint
    tail: Tail
    xs: np.ndarray              # (n,) state scales
    us: float                   # input scale (A)
    max_iter: int
    #: (m,) A: the operating input the plant's inputs are deviations from (a loaded package's
    #: ``u_op``; ``None``: zero). The current limit applies to ``u_op + u``.
    u_op: np.ndarray | None = None

    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``lo``, ``hi`` (m,) (A) on the input ``u``: ``|u_op + u| <= I_max`` (``inf``: none).

        Examples
        --------
        >>> import numpy as np, mancal
        >>> s = mancal.load_system("academic")
        >>> pb = BoundProblem(plant=bound_plant(s, "lti"), system=s, model="lti", x0=np.ones(4), T=1.0, I_max=2.0,
        ...                   gap=None, tail=Tail(P_T=np.eye(4), info={}, P_0=np.eye(4), kind="none"),
        ...                   xs=np.ones(4), us=1.0, max_iter=10, u_op=np.array([0.5, 0.0]))
        >>> [v.tolist() for v in pb.input_box()]
        [[-2.5, -2.0], [1.5, 2.0]]
        """
        m = self.plant.B0.shape[1]
        u_op = np.zeros(m) if self.u_op is None else np.asarray(self.u_op, dtype=float)
        return -self.I_max - u_op, self.I_max - u_op

    @property
    def Jref(self) -> float:
        """The cost scale: the unconstrained optimal cost from ``x0``."""
        return max(float(self.x0 @ self.tail.P_0 @ self.x0), 1e-300)


# --------------------------------------------------------------------------- NLP


def _linear_intervals(plant: BoundPlant, N: int, dt: float, xs: np.ndarray, us: float, Jref: float,
                      Xs, Us) -> tuple[Any, list]:
    """The linear models' exact interval maps (Van Loan), scaled, over the grid.

    Returns the scaled cost of the intervals and the list of continuity constraints
    ``X_{k+1} - Phi_k [X_k; U_k]`` (one (n,) expression per interval).
    """
    import casadi as ca

    n, m = plant.B0.shape
    _, E, C = interval_maps(plant, dt)
    Dk = np.concatenate([xs, np.full(m, us)])
    f: Any = 0
    g: list[Any] = []
    for k in range(N):
        S = lift(plant, k * dt)
        Phi = (E @ S)[:n]                       # x_{k+1} = Phi [x_k; u_k]
        H = S.T @ C @ S                           # interval cost [x;u]' H [x;u]
        Hs = (Dk[:, None] * H * Dk[None, :]) / Jref
        Phis = Phi * Dk[None, :] / xs[:, None]
        w = ca.vertcat(Xs[:, k], Us[:, k])
        f = f + ca.bilin(ca.DM(Hs), w, w)
        g.append(Xs[:, k + 1] - ca.mtimes(ca.DM(Phis), w))
    return f, g


def _nonlinear_intervals(plant: BoundPlant, system, N: int, dt: float, xs: np.ndarray, us: float, Jref: float,
                         Xs, Us):
    """The nonlinear model's interval maps (RK4 on the generated right-hand side), mapped over the grid.

    Returns the scaled cost of the intervals, the continuity constraints and the RK4 steps per interval.
    """
    import casadi as ca

    n, m = plant.B0.shape
    rhs = system.plant.casadi("rhs")  # (x, u, t) -> dx, the parameters bound
    # RK4 step: 1/32 of the ripple period, and at most 0.25 over the fastest open-loop rate.
    rate = float(np.max(np.abs(np.linalg.eigvals(plant.A))))
    h_max = min(2 * math.pi / plant.W / RK4_STEPS_PER_RIPPLE if plant.ripple else math.inf,
                0.25 / rate if rate > 0 else math.inf)
    steps = max(1, math.ceil(dt / h_max)) if math.isfinite(h_max) else 1
    h = dt / steps
    xv = ca.SX.sym("x", n)   # scaled
    uv = ca.SX.sym("u", m)   # scaled
    tv = ca.SX.sym("t")
    Qd, Rd = ca.DM(plant.Q), ca.DM(plant.R)
    u_phys = us * uv

    def dyn(xx, tt):
        return rhs(xx, u_phys, tt)

    def ell(xx):
        return ca.bilin(Qd, xx, xx) + ca.bilin(Rd, u_phys, u_phys)

    xx, cost = ca.DM(xs) * xv, 0
    for j in range(steps):
        tt = tv + j * h
        x_next, (y1, y2, y3, y4) = rk4_step(lambda t_, x_: dyn(x_, t_), tt, xx, h)
        cost = cost + h / 6 * (ell(y1) + 2 * ell(y2) + 2 * ell(y3) + ell(y4))
        xx = x_next
    step_fn = ca.Function("interval", [xv, uv, tv], [xx / ca.DM(xs), cost / Jref])
    xn, ck = step_fn.map(N, "serial")(Xs[:, :N], Us, ca.DM(np.arange(N) * dt).T)
    return ca.sum2(ck), ca.vec(Xs[:, 1:] - xn), steps


def _gap_constraints(gap: GapRows | None, xs: np.ndarray, Xs, N: int) -> list:
    """The scaled radial constraints ``radial^2 / limit^2`` at every point and node ``1..N`` (bounded by 1)."""
    import casadi as ca

    if gap is None:
        return []
    Tx, Ty, glim = gap
    Txs = ca.DM(Tx * xs[None, :] / glim)      # scaled: radial^2 / glim^2 <= 1
    Tys = ca.DM(Ty * xs[None, :] / glim)
    out = []
    for k in range(1, N + 1):
        zx = ca.mtimes(Txs, Xs[:, k])
        zy = ca.mtimes(Tys, Xs[:, k])
        out.extend(zx[j] ** 2 + zy[j] ** 2 for j in range(Tx.shape[0]))
    return out


def solve_nlp(problem: BoundProblem, N: int, init: tuple[np.ndarray, np.ndarray] | None):
    """The direct multiple-shooting NLP of ``problem`` on ``N`` intervals, solved by IPOPT.

    States are scaled by ``problem.xs`` (n,), inputs by ``problem.us`` and the cost by
    ``problem.Jref``; the terminal weight is the tail's ``P_T`` (n, n), the inputs are bounded by
    :meth:`BoundProblem.input_box` (``|u_op + u| <= I_max``, A) and ``gap`` adds the radial
    constraints at the nodes. ``init`` is a warm start ``(X (N + 1, n), U (N, m))``.

    Parameters
    ----------
    problem : BoundProblem
        The plant, start, horizon, limits, tail and scales.
    N : int
        Number of input intervals.
    init : (ndarray (N + 1, n), ndarray (N, m)) or None
        Warm start; ``None`` starts from zero inputs.

    Returns
    -------
    X : ndarray, shape (N + 1, n)
        The states at the nodes (m, m/s).
    U : ndarray, shape (N, m)
        The input on each interval (A).
    cost : float
        The discrete objective (unscaled).
    mu : ndarray
        Multipliers of the gap constraints (cost units).
    info : dict
        IPOPT's status, iterations, time and problem sizes.

    Examples
    --------
    >>> import numpy as np, mancal
    >>> s = mancal.load_system("academic")
    >>> zero = np.zeros((4, 4))
    >>> pb = BoundProblem(plant=bound_plant(s, "lti"), system=s, model="lti", x0=np.array([1.0, 0, 0, 0]), T=5.0,
    ...                   I_max=np.inf, gap=None, tail=Tail(P_T=zero, info={}, P_0=np.eye(4), kind="none"),
    ...                   xs=np.ones(4), us=1.0, max_iter=200)
    >>> X, U, J, mu, info = solve_nlp(pb, 20, None)
    >>> X.shape, U.shape, info["success"]
    ((21, 4), (20, 2), True)
    """
    import casadi as ca

    plant, system, model, x0, T, gap = (problem.plant, problem.system, problem.model, problem.x0, problem.T,
                                         problem.gap)
    P_T, xs, us, Jref, max_iter = problem.tail.P_T, problem.xs, problem.us, problem.Jref, problem.max_iter
    n, m = plant.B0.shape
    dt = T / N
    # SX for the linear models (small dense expressions); MX for the nonlinear one, whose
    # interval map is one mapped function node (building the expanded graph would take minutes).
    sym: Any = ca.MX if model == "nonlinear" else ca.SX
    Xs: Any = sym.sym("X", n, N + 1)  # scaled states
    Us: Any = sym.sym("U", m, N)       # scaled inputs
    g: list[Any]
    if model in ("lti", "ltp"):
        f, g = _linear_intervals(plant, N, dt, xs, us, Jref, Xs, Us)
    else:
        f, g_dyn, plant_steps = _nonlinear_intervals(plant, system, N, dt, xs, us, Jref, Xs, Us)
        g = [g_dyn]
    g.append(Xs[:, 0] - x0 / xs)
    ng_eq = sum(int(gi.numel()) for gi in g)
    f = f + ca.bilin(ca.DM((xs[:, None] * P_T * xs[None, :]) / Jref), Xs[:, N], Xs[:, N])
    gap_rows_scaled = _gap_constraints(gap, xs, Xs, N)
    g.extend(gap_rows_scaled)
    n_gap = len(gap_rows_scaled)
    w = ca.vertcat(ca.vec(Xs), ca.vec(Us))
    gv = ca.vertcat(*g)
    lbg = np.concatenate([np.zeros(ng_eq), np.full(n_gap, -np.inf)])
    ubg = np.concatenate([np.zeros(ng_eq), np.ones(n_gap)])
    # ca.vec(Us) stacks the intervals' inputs: the (m,) box repeats N times.
    lo_u, hi_u = (v / us for v in problem.input_box())
    lbx = np.concatenate([np.full(n * (N + 1), -np.inf), np.tile(lo_u, N)])
    ubx = np.concatenate([np.full(n * (N + 1), np.inf), np.tile(hi_u, N)])
    if init is not None:
        xi, ui = init
        w0 = np.concatenate([(xi / xs).ravel(), np.clip(ui / us, lo_u, hi_u).ravel()])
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


def _interval_lqr_gains(Phis: list[np.ndarray], Hs: list[np.ndarray], P_T: np.ndarray) -> np.ndarray:
    """The time-varying discrete LQR gains ``K_k`` (N, m, n) of the exact interval problem.

    Backward Riccati recursion on the interval maps ``x_{k+1} = Phis[k] [x_k; u_k]``
    (each (n, n + m)) with interval costs ``[x; u]' Hs[k] [x; u]`` and terminal weight ``P_T``
    (n, n); ``u_k = K_k x_k`` is the optimal feedback.
    """
    n = P_T.shape[0]
    N, m = len(Phis), Phis[0].shape[1] - n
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
    return K


def _gap_penalty(gap: GapRows | None, mu: np.ndarray, X: np.ndarray) -> tuple[float, np.ndarray]:
    """The gap constraints' Lagrangian term ``sum mu g(x_k)`` on the states ``X`` (N + 1, n).

    Returns that term (cost units) and its gradient ``nu`` (N + 1, n) at each node, the jump of
    the costate there. ``mu`` is ordered as :func:`solve_nlp` orders the constraints.
    """
    N = X.shape[0] - 1
    nu = np.zeros_like(X)
    J = 0.0
    if gap is None or not mu.size:
        return J, nu
    Tx, Ty, glim = gap
    zx, zy = X @ Tx.T, X @ Ty.T
    idx = 0
    for k in range(1, N + 1):   # the NLP's order: node, then point
        for j in range(Tx.shape[0]):
            gk = (zx[k, j] ** 2 + zy[k, j] ** 2) / glim ** 2 - 1.0
            J += mu[idx] * gk
            nu[k] += mu[idx] * 2 * (zx[k, j] * Tx[j] + zy[k, j] * Ty[j]) / glim ** 2
            idx += 1
    return J, nu


def _costates(plant: BoundPlant, M: np.ndarray, dt: float, Z0: np.ndarray, p_T: np.ndarray,
              nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Hamiltonian interval system and the state-costate pair at the start of each interval.

    ``M`` is the lifted interval generator (nz, nz) of :func:`interval_maps`, ``Z0`` (N, nz) the
    lifted states at ``t_k``, ``p_T`` (n,) the terminal costate and ``nu`` (N + 1, n) the costate
    jumps of the gap terms. Returns ``MH`` (nz + n, nz + n), the generator of ``[z, p]`` with
    ``p' = -A'p - 2 Q x``, and ``[Z0, p(t_k^+)]`` (N, nz + n).
    """
    n = plant.A.shape[0]
    N, nz = Z0.shape
    MH = np.zeros((nz + n, nz + n))
    MH[:nz, :nz] = M
    MH[nz:, :n] = -2 * plant.Q
    MH[nz:, nz:] = -plant.A.T
    EH = sla.expm(MH * dt)
    Epz, Epp = EH[nz:, :nz], EH[nz:, nz:]
    Pk = np.zeros((N, n))
    p_end = p_T + nu[N]
    for k in range(N - 1, -1, -1):   # backward pass for p(t_k^+)
        Pk[k] = np.linalg.solve(Epp, p_end - Epz @ Z0[k])
        p_end = Pk[k] + nu[k]
    return MH, np.concatenate([Z0, Pk], axis=1)


def _minimized_hamiltonian_gap(plant: BoundPlant, MH: np.ndarray, ZP: np.ndarray, U: np.ndarray, dt: float,
                               box: tuple[np.ndarray, np.ndarray], points: int) -> float:
    """Step 3's ``sum_i int_0^T min_{lo <= v <= hi} [G_i (v - u_i) + r (v - u_i)^2] dt`` by quadrature.

    ``points``-point Gauss-Legendre on each interval; ``ZP`` (N, nz + n) holds ``[z, p]`` at each
    interval's start, ``U`` (N, m) the input (A), ``box`` the bounds ``(lo, hi)`` (m,) on ``v``
    (A; :meth:`BoundProblem.input_box`, infinite: none) and ``r = lambda_min(R)``. The value is
    <= 0 (``v = u`` is admissible). The box need not be symmetric (a loaded operating input
    shifts it): the minimum over a box is still the clipped unconstrained minimizer, each input
    on its own (the quadratic term is ``r |v - u|^2``).
    """
    N = ZP.shape[0]
    nz = MH.shape[0] - plant.A.shape[0]
    r = float(np.linalg.eigvalsh(plant.R)[0])
    s, wts = np.polynomial.legendre.leggauss(points)
    s = (s + 1) * dt / 2
    wts = wts * dt / 2
    total = 0.0
    for sj, wj in zip(s, wts):
        ZH = ZP @ sla.expm(MH * sj).T         # (N, nz + n) at t_k + sj
        tj = np.arange(N) * dt + sj
        p = ZH[:, nz:]
        if plant.ripple:
            G = (2 * U @ plant.R + p @ plant.B0 + np.cos(plant.W * tj)[:, None] * (p @ plant.Bc)
                 + np.sin(plant.W * tj)[:, None] * (p @ plant.Bs))
        else:
            G = 2 * U @ plant.R + p @ plant.B0
        v = np.clip(U - G / (2 * r), box[0], box[1])
        d = v - U
        total += wj * float(np.sum(G * d + r * d * d))
    return total


def dual_bound(problem: BoundProblem, N: int, Xbar: np.ndarray, Ubar: np.ndarray, mu: np.ndarray):
    """``LB`` of the module docstring at a piecewise-constant input near the NLP's ``Ubar``.

    The NLP meets its dynamics only to its tolerance, and re-simulating ``Ubar`` alone from
    ``x0`` would amplify that error by the open-loop instability (``e^(lambda T)``): the input
    used is ``u_k = Ubar_k + K_k (x_k - Xbar_k)``, still constant on each interval, with ``K_k``
    the time-varying discrete LQR gain of the exact interval maps, so that the exact trajectory
    stays on the NLP's. Returns ``LB``, the exact states (N + 1, n), that input (N, m) and the
    quadrature margin.

    Parameters
    ----------
    problem : BoundProblem
        The problem :func:`solve_nlp` solved.
    N : int
        Number of input intervals.
    Xbar : ndarray, shape (N + 1, n)
        The NLP's states at the nodes.
    Ubar : ndarray, shape (N, m)
        The NLP's inputs (A).
    mu : ndarray
        The NLP's multipliers of the gap constraints (cost units).

    Returns
    -------
    LB : float
        The lower bound (cost units), less the quadrature margin.
    X : ndarray, shape (N + 1, n)
        The exact states of the input used.
    U : ndarray, shape (N, m)
        That input (A).
    margin : float
        The quadrature error margin subtracted from the bound.

    Examples
    --------
    On the academic LTI problem without limits the optimum is the LQR cost ``x0' P x0``: the
    bound lies below it (within 0.01 %), the piecewise-constant optimum above it:

    >>> import numpy as np, mancal
    >>> s = mancal.load_system("academic")
    >>> P = mancal.evaluate_gain(s, mancal.design(s, "lqr").F).P
    >>> pb = BoundProblem(plant=bound_plant(s, "lti"), system=s, model="lti", x0=np.array([1.0, 0, 0, 0]), T=5.0,
    ...                   I_max=np.inf, gap=None, tail=Tail(P_T=P, info={}, P_0=P, kind="riccati"),
    ...                   xs=np.ones(4), us=1.0, max_iter=200)
    >>> X, U, J, mu, info = solve_nlp(pb, 40, None)
    >>> LB, Xe, Ue, margin = dual_bound(pb, 40, X, U, mu)
    >>> bool(LB <= P[0, 0] <= J), bool(P[0, 0] - LB < 1e-4 * P[0, 0]), Xe.shape, Ue.shape
    (True, True, (41, 4), (40, 2))
    """
    plant, x0, T, gap, P_T = problem.plant, problem.x0, problem.T, problem.gap, problem.tail.P_T
    n, m = plant.B0.shape
    dt = T / N
    M, E, C = interval_maps(plant, dt)
    nz = M.shape[0]
    lifts = [lift(plant, k * dt) for k in range(N)]
    Phis = [(E @ S)[:n] for S in lifts]
    Hs = [S.T @ C @ S for S in lifts]
    K = _interval_lqr_gains(Phis, Hs, P_T)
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
    J_gap, nu = _gap_penalty(gap, mu, X)
    J += J_gap
    MH, ZP = _costates(plant, M, dt, Z0, 2 * P_T @ X[N], nu)
    box = problem.input_box()
    coarse = _minimized_hamiltonian_gap(plant, MH, ZP, U, dt, box, QUAD_POINTS)
    fine = _minimized_hamiltonian_gap(plant, MH, ZP, U, dt, box, 2 * QUAD_POINTS)
    margin = abs(fine - coarse)
    return J + fine - margin, X, U, margin
