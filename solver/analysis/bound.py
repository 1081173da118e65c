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

Voltage-driven coils
--------------------
With ``bus_voltage`` (LTI model) the plant is augmented with the coil currents, ``z = [x; i]``,
``L i' = v - R i - k_e z_b'``; the input is the control voltage with ``|v_j| <= V_bus`` less the
channel's bias drop, ``|i_j| <= I_max`` becomes a state limit at the nodes and the cost gains a
small ``v'R_v v`` (:mod:`mancal.analysis.bound_coils`). The argument above holds word for word
on the augmented LTI plant, with its Riccati solution as the tail.

Nonlinear model
---------------
The problem is nonconvex; IPOPT returns a local optimum (started from the time-periodic
solution) of the piecewise-constant problem, integrated with fixed-step RK4 (at least 32 steps
per ripple period), with the time-periodic ``P(T)`` as terminal weight (the nonlinear tail
has no such bound). It is *not* a certified bound: ``certified`` is false and ``claim`` says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla

from mancal.analysis.bound_coils import (DEFAULT_VOLTAGE_WEIGHT, VoltageBoundProblem, coil_augmentation,
                                         voltage_activity, voltage_bound_problem)
from mancal.analysis.bound_transcription import (BoundProblem, GapRows, Tail, bound_plant, dual_bound, gap_rows,
                                                 periodic_riccati, radial, solve_nlp)
from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.laws.cost import check_x0
from mancal.laws.dispatch import design
from mancal.laws.lqr import lqr_gain
from mancal.model.plant import operating_offsets
from mancal.model.systems import load_system
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.simulate import require_physical, natural_frequency, simulate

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
        Largest ``|u_i|`` of the optimal trajectory (A); on a loaded system (inputs ``u``
        deviations from the operating input ``u_op``, as in ``trajectory``) of the total
        ``|u_op,i + u_i|``, the current that ``I_max`` limits.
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
    bus_voltage : float or None
        ``V_bus`` (V) of the voltage-driven coils (:mod:`mancal.analysis.bound_coils`); ``None``:
        the current is the input. With it the trajectory's states are ``[x; i]`` (n + m), its
        inputs the control voltages (V), ``max_abs_input`` the largest ``|i_j|`` at the nodes
        and ``active`` also counts the intervals at the voltage limit.
    max_abs_voltage : ndarray, shape (m,), or None
        Largest ``|v_j|`` (V) of the optimum; ``None`` without ``bus_voltage``.
    voltage_limit : ndarray, shape (m,), or None
        The headroom ``V_bus`` less each channel's bias drop (V).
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
    bus_voltage: float | None = None
    max_abs_voltage: np.ndarray | None = field(default=None, repr=False)
    voltage_limit: np.ndarray | None = field(default=None, repr=False)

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
            "gap_points": self.gap_points, "bus_voltage": num(self.bus_voltage),
            "max_abs_voltage": None if self.max_abs_voltage is None else self.max_abs_voltage.tolist(),
            "voltage_limit": None if self.voltage_limit is None else self.voltage_limit.tolist(),
        }
        if trajectory:
            d["trajectory"] = self.trajectory.to_dict()
        return d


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


def _claims(model: str, I_max: float, gap_limit: float | None, converged: bool,
            bus: str | None = None) -> tuple[bool, str]:
    limits = []
    if math.isfinite(I_max):
        limits.append(f"|{'i' if bus else 'u'}_i| <= {I_max:g} A")
    if bus:
        limits.append(bus)
    if gap_limit is not None:
        limits.append(f"radial displacement <= {gap_limit:g} m")
    lim = ("keeps " + " and ".join(limits) + " for all t >= 0") if limits else "(no limits imposed)"
    if model == "lti":
        what = ("the LTI model with voltage-driven coils (state [x; i], cost x'Qx + i'Ri + v'R_v v)" if bus
                else "the LTI model")
        return True, (f"certified lower bound: every controller whose trajectory on {what} from x0 "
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
                  bus_voltage: float | None = None, coils=None,
                  voltage_weight: float = DEFAULT_VOLTAGE_WEIGHT) -> Bound:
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
        The plant the trajectory obeys: the LTI linearization, the time-periodic linearization
        (the motor's ripple) or the nonlinear model; only the first two give a certified bound.
    horizon : float, optional
        ``T`` (s); default 10 time constants of the LQR closed loop (21.6 ms on the prototype).
    I_max : float, optional
        Input limit ``|u_i| <= I_max`` (A); default the bias ``I_0`` of a motor-bearing, none
        (``inf``) for a matrix system. ``math.inf`` removes it. On a system linearised at a
        loaded operating point the inputs are deviations from its operating input ``u_op``
        and the limit is ``|u_op,i + u_i| <= I_max``.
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
    bus_voltage : float, optional
        ``V_bus`` (V) of voltage-driven coils (LTI model only): the plant is augmented with the
        coil currents, the input is the control voltage with ``|v_j| <= V_bus`` less the
        channel's bias drop, and ``|i_j| <= I_max`` becomes a state limit at the nodes
        (:mod:`mancal.analysis.bound_coils`). ``None`` (default): the current is the input.
    coils : mancal.loop.elements.VoltageAmplifierSpec, optional
        With ``bus_voltage``: overrides of the coil figures (``inductance``, ``resistance``,
        ``back_emf``); default those of ``system.plant.coils``.
    voltage_weight : float
        With ``bus_voltage``: ``rho`` of the voltage weight ``R_v = rho diag(R_jj / R_coil,j^2)``.

    Returns
    -------
    Bound
        ``cost`` (the bound, cost units of ``x' Q x + u' R u`` integrated over time), whether it
        is ``certified`` and the ``claim`` in words, the optimal ``trajectory`` (states in m and
        m/s, inputs in A), ``max_abs_input`` (A, shape (m,)), the active-limit counts, one
        ``convergence`` entry per grid solved and IPOPT's ``solver`` report.

    Raises
    ------
    ArgumentError
        Bad arguments (the message names the argument), ``x0`` outside the gap limit;
        ``bus_voltage`` on a model other than LTI, on a system without coil data (and no
        ``coils``) or at or below a bias drop.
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
    _check_options(system, model, intervals, refinements, gap_points)
    if I_max is None:
        I_max = float(system.plant.bias_current) if system.is_physical else math.inf
    I_max = _positive(I_max, "I_max", allow_inf=True)
    rows, gap = _gap_constraint(system, x0, gap_points, gap_fraction)
    problem = _bound_problem(system, model, x0, horizon, I_max, rows, gap, max_iter)
    problem = _with_coils(problem, bus_voltage, coils, voltage_weight)
    init = None
    if model == "nonlinear":
        # Start the nonconvex problem from the time-periodic optimum (its linearization at 0):
        # the same plant, tail and scales (bound_plant is the same for both models).
        lin = _refine(replace(problem, model="ltp"), int(intervals), 0, None)[0][-1]
        init = (lin["X"], lin["U"])
    runs, best_lb = _refine(problem, int(intervals), int(refinements), init)
    return _bound_result(problem, runs, best_lb, gap_points)


def _with_coils(problem: BoundProblem, bus_voltage: float | None, coils, voltage_weight: float) -> BoundProblem:
    """``problem`` on the coil-augmented plant when ``bus_voltage`` is given, else itself.

    Raises
    ------
    ArgumentError
        ``bus_voltage`` on a model other than LTI; ``coils`` without ``bus_voltage``.
    """
    if bus_voltage is None:
        if coils is not None:
            raise ArgumentError("coils (the coil figures) needs bus_voltage")
        return problem
    if problem.model != "lti":
        raise ArgumentError(f"bus_voltage needs model 'lti' (the coil-augmented plant is the LTI one); "
                            f"got {problem.model!r}")
    return voltage_bound_problem(problem, coil_augmentation(problem.system, bus_voltage, coils, voltage_weight))


def _bound_problem(system, model: str, x0: np.ndarray, horizon: float | None, I_max: float,
                   rows: GapRows | None, gap: GapRows | None, max_iter: int) -> BoundProblem:
    """The :class:`BoundProblem` of checked arguments: plant, horizon, tail and scales.

    ``horizon`` ``None`` is the default (10 LQR closed-loop time constants); the tail is the LQR
    Riccati solution on the LTI model (or a model without ripple), else the periodic one.

    Raises
    ------
    ArgumentError
        ``horizon`` not a positive number.
    """
    plant = bound_plant(system, model)
    F_lqr, P_lqr = lqr_gain(plant.A, plant.B0, plant.Q, plant.R)
    if horizon is None:
        alpha = float(np.max(np.linalg.eigvals(plant.A + plant.B0 @ F_lqr).real))
        horizon = DEFAULT_HORIZON_TIME_CONSTANTS / abs(alpha)
    T = _positive(horizon, "horizon")
    if model == "lti" or not plant.ripple:
        # (a physical model without a ripple: its time-periodic model is the LTI one)
        tail = Tail(P_T=P_lqr, info={"periods": 0, "change": 0.0, "converged": True}, P_0=P_lqr, kind="riccati")
    else:
        P_T, info_T = periodic_riccati(system, T)
        tail = Tail(P_T=P_T, info=info_T, P_0=periodic_riccati(system, 0.0)[0], kind="periodic-riccati")
    # Scales: displacements by h (or |x0|), velocities by h w_n, inputs by I_max (or 1).
    d = rows[2] if rows is not None else float(np.max(np.abs(x0)))
    p = system.n // 2 if system.n % 2 == 0 else system.n
    x_op, u_op = operating_offsets(system.plant)
    if np.any(x_op):
        # The gap rows measure the deviation from the centre; a loaded plant is balanced there.
        raise ArgumentError(f"system {system.name!r} is linearised off the centre (operating state "
                            f"{x_op.tolist()}): the bound's gap limit is about the centre")
    return BoundProblem(plant=plant, system=system, model=model, x0=x0, T=T, I_max=I_max, gap=gap, tail=tail,
                        xs=np.concatenate([np.full(p, d), np.full(system.n - p, d * natural_frequency(plant.A))]),
                        us=I_max if math.isfinite(I_max) else 1.0, max_iter=max_iter,
                        u_op=u_op if np.any(u_op) else None)


def _check_options(system, model: str, intervals, refinements, gap_points: str) -> None:
    """Refuse a model the system lacks, a grid of under 2 intervals, refinements outside [0, 4], bad points."""
    if model != "lti":
        require_physical(system, f"the {model} bound")
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 2:
        raise ArgumentError(f"intervals must be an integer >= 2, got {intervals!r}")
    if isinstance(refinements, bool) or not isinstance(refinements, (int, np.integer)) or not 0 <= refinements <= 4:
        raise ArgumentError(f"refinements must be an integer in [0, 4], got {refinements!r}")
    if gap_points not in ("bearings", "sensors", "both"):
        raise ArgumentError(f"gap_points must be 'bearings', 'sensors' or 'both', got {gap_points!r}")


def _gap_constraint(system, x0: np.ndarray, gap_points: str,
                    gap_fraction: float | None) -> tuple[GapRows | None, GapRows | None]:
    """The rows of the constrained points with ``h``, and with the limit ``gap_fraction h`` (or None).

    Raises
    ------
    ArgumentError
        ``gap_fraction`` outside ``(0, 1]``, or ``x0`` outside the limit.
    """
    try:
        rows = gap_rows(system, gap_points) if system.is_physical else None
    except ArgumentError:
        if gap_fraction is not None:  # e.g. a package with no sensor_to_bearing: say why
            raise
        rows = None
    if gap_fraction is None or rows is None:
        if gap_fraction is not None:
            _check_gap_fraction(gap_fraction)
        return rows, None
    limit = _check_gap_fraction(gap_fraction) * rows[2]
    r0 = float(np.max(radial(rows, x0)))
    if r0 > limit:
        raise ArgumentError(f"x0 is outside the gap limit: radial displacement {r0:.4g} m > gap_fraction * h "
                            f"= {limit:.4g} m")
    return rows, (rows[0], rows[1], limit)


def _check_gap_fraction(gap_fraction) -> float:
    value = _positive(gap_fraction, "gap_fraction")
    if value > 1:
        raise ArgumentError(f"gap_fraction must be in (0, 1] (a fraction of the gap h), got {gap_fraction!r}")
    return value


def _refine(problem: BoundProblem, intervals: int, refinements: int, init) -> tuple[list[dict[str, Any]], float]:
    """Solve on ``N, 2N, ...`` intervals (each grid warm-started from the last); the runs and the best bound."""
    pb, n = problem, problem.plant.A.shape[0]
    runs: list[dict[str, Any]] = []
    best_lb = -math.inf
    N = intervals
    for level in range(refinements + 1):
        if level > 0:  # warm start from the previous grid: each interval split in two
            Xp, Up = runs[-1]["X"], runs[-1]["U"]
            Xi = np.empty((N + 1, n))
            Xi[0::2] = Xp
            Xi[1::2] = (Xp[:-1] + Xp[1:]) / 2
            init = (Xi, np.repeat(Up, 2, axis=0))
        X, U, fdisc, mu, info = solve_nlp(pb, N, init)
        if not info["success"] and info["return_status"] != "Solved_To_Acceptable_Level":
            what = "the limits cannot be met from x0" if "Infeasible" in info["return_status"] else "IPOPT failed"
            raise NumericalError(f"{pb.model} bound with {N} intervals: {what} ({info['return_status']})")
        lb = None
        if pb.model != "nonlinear":
            lb, X, U, margin = dual_bound(pb, N, X, U, mu)
            best_lb = max(best_lb, lb)
            # The exact cost of U: the NLP's objective up to its tolerance.
            info["quadrature_margin"] = margin
        runs.append({"intervals": N, "discrete_cost": fdisc, "lower_bound": lb, "X": X, "U": U, "info": info})
        N *= 2
    return runs, best_lb


def _bound_result(problem: BoundProblem, runs: list[dict[str, Any]], best_lb: float, gap_points: str) -> Bound:
    """The :class:`Bound` of the finest grid, with its claim and the active limits."""
    pb = problem
    last = runs[-1]
    X, U, info, N = last["X"], last["U"], last["info"], last["intervals"]
    gap = pb.mechanical_gap if isinstance(pb, VoltageBoundProblem) else pb.gap
    gap_limit = gap[2] if gap is not None else None
    bus = None
    if isinstance(pb, VoltageBoundProblem):
        head = np.asarray(pb.voltage_limit)
        span = f"{float(np.min(head)):.4g}" + (f" to {float(np.max(head)):.4g}" if np.ptp(head) > 0 else "")
        bus = f"|v_i| <= V_bus - bias drop = {span} V (bus {pb.bus_voltage:g} V)"
    certified, claim = _claims(pb.model, pb.I_max, gap_limit, pb.tail.info["converged"], bus)
    cost = best_lb if pb.model != "nonlinear" else last["discrete_cost"]
    if pb.model != "lti":
        info = dict(info, riccati_periods=pb.tail.info["periods"], riccati_change=pb.tail.info["change"])
    extra: dict[str, Any] = {}
    if isinstance(pb, VoltageBoundProblem):
        act = voltage_activity(pb, X, U)
        max_abs = act["max_abs_current"]
        active = {"current": act["current"], "gap": 0, "voltage": act["voltage"]}
        extra = {"bus_voltage": pb.bus_voltage, "max_abs_voltage": act["max_abs_voltage"],
                 "voltage_limit": np.asarray(pb.voltage_limit, dtype=float)}
    else:
        tol_u = 1e-6 * (pb.I_max if math.isfinite(pb.I_max) else 1.0)
        total = U if pb.u_op is None else U + pb.u_op   # the limit is on the total current u_op + u
        max_abs = np.max(np.abs(total), axis=0)
        active = {"current": int(np.sum(np.abs(total) >= pb.I_max - tol_u)) if math.isfinite(pb.I_max) else 0,
                  "gap": 0}
    ratio = None
    if gap is not None:
        rad = radial(gap, X[1:]) / gap_limit
        ratio = float(np.max(rad))
        active["gap"] = int(np.sum(rad >= 1 - 1e-6))
    return Bound(
        cost=float(cost), horizon_s=pb.T, max_abs_input=max_abs, model=pb.model,
        trajectory=BoundTrajectory(t=np.linspace(0.0, pb.T, N + 1), x=X, u=U), certified=certified, claim=claim,
        discrete_cost=float(last["discrete_cost"]), lower_bound=None if pb.model == "nonlinear" else float(best_lb),
        unconstrained_cost=float(pb.x0 @ pb.tail.P_0 @ pb.x0), I_max=pb.I_max, gap_limit=gap_limit,
        max_gap_ratio=ratio, intervals=N, active=active,
        convergence=tuple({k: r[k] for k in ("intervals", "discrete_cost", "lower_bound")} for r in runs),
        terminal=pb.tail.kind, solver=info, system=pb.system.name, x0=pb.x0[:pb.system.n], gap_points=gap_points,
        **extra,
    )


def _current_driven(bound: Bound, what: str) -> None:
    """Refuse a bound with voltage-driven coils: the comparisons run on the current-driven plant and cost."""
    if bound.bus_voltage is not None:
        raise ArgumentError(f"{what} compares on the current-driven plant; this bound is for voltage-driven coils "
                            f"(bus_voltage = {bound.bus_voltage:g} V), whose cost also weighs the voltage")


def _lti_samples(system, F: np.ndarray, x0: np.ndarray, t_eval: np.ndarray) -> np.ndarray:
    """The LTI loop ``x' = (A + B F) x`` at the equally spaced ``t_eval`` (samples, n), exactly: its
    transition matrix over the step (no integrator)."""
    step = sla.expm((system.A + system.B @ F) * (t_eval[1] - t_eval[0]))
    xs = np.empty((len(t_eval), system.n))
    xs[0] = x0
    for k in range(1, len(t_eval)):
        xs[k] = step @ xs[k - 1]
    return xs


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
        The system the bound was computed for.
    bound : Bound
        The bound (:func:`optimal_bound`): its ``x0``, model, horizon and limits.
    laws : tuple of str
        The design laws of :func:`mancal.design` to compare.
    t_end : float, optional
        Simulated time (s); default the bound's horizon.
    say : callable(str)
        Told each stage (a design, a simulation).

    Returns
    -------
    list of dict
        ``law``, ``cost``, ``ratio``, ``max_abs_input`` (A, per input; of the total ``u_op + u`` on a
        loaded system), ``admissible``, ``stabilizing`` (of the design on the LTI model), ``converged``, ``failed`` and
        ``note``. A design that did not converge or does not stabilize is ``failed``: its
        ``cost``, ``ratio`` and ``max_abs_input`` are ``None`` (never a result) and ``note``
        says why (the design's message).

    Raises
    ------
    ArgumentError
        A bound with voltage-driven coils (``bus_voltage``): the designs run on the current-driven plant.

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

    _current_driven(bound, "compare_designs")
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
            rx, rt = _lti_samples(system, d.F, bound.x0, t_eval), t_eval
            ru = rx @ d.F.T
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
        u_op = operating_offsets(system.plant)[1]
        ok = bool(np.all(np.abs(ru + u_op) <= bound.I_max * (1 + 1e-9)))   # the total current's limit
        if bound.gap_limit is not None:
            rows_gap = gap_rows(system, bound.gap_points)
            ok = ok and rows_gap is not None and bool(np.max(radial(rows_gap, rx)) <= bound.gap_limit)
        row.update(cost=cost, ratio=bound.ratio(cost), max_abs_input=np.max(np.abs(ru + u_op), axis=0).tolist(),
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
    ``t_end`` left out (so the ratio is if anything too low). ``admissible``: ``|u_op,k + i_k| <=
    I_max`` (``u_op`` the operating input of a loaded package, zero elsewhere: the limit is on the
    total current, as the bound's) and the radial displacement within ``gap_limit`` on the whole
    run. The bound covers this controller exactly when it is admissible (its plant trajectory is
    one of those of the module docstring's argument, whatever the loop's own states).

    Parameters
    ----------
    system : System
        The system the bound was computed for.
    bound : Bound
        The bound (:func:`optimal_bound`): its ``x0``, model, horizon and limits.
    controller : mancal.loop.controller.Controller
        The output-feedback controller and its loop spec.
    t_end : float, optional
        Simulated time (s); default the bound's horizon.
    **simulate_kw
        Passed to ``simulate_realistic`` (e.g. ``controller_init="settled"``).

    Returns
    -------
    dict
        ``cost``, ``ratio``, ``max_abs_input`` (A, of the total ``u_op + i``), ``admissible``,
        ``terminated`` (contact), ``note``.

    Raises
    ------
    ArgumentError
        A bound with voltage-driven coils (``bus_voltage``): the cost here weighs no voltage.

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

    _current_driven(bound, "compare_controller")
    system = load_system(system)
    t_end = bound.horizon_s if t_end is None else _positive(t_end, "t_end")
    res = simulate_realistic(system, controller, bound.x0, t_end, model=bound.model, **simulate_kw)
    x, i = res.x, res.i
    ell = np.einsum("ti,ij,tj->t", x, system.Q, x) + np.einsum("ti,ij,tj->t", i, system.R, i)
    cost = float(trapezoid(ell, res.t))
    # a loaded package's currents are deviations from its operating input: the limit is on the total
    total = i + operating_offsets(system.plant)[1]
    ok = bool(np.all(np.abs(total) <= bound.I_max * (1 + 1e-9))) and not res.terminated
    if bound.gap_limit is not None:
        rows_gap = gap_rows(system, bound.gap_points)
        ok = ok and rows_gap is not None and bool(np.max(radial(rows_gap, x)) <= bound.gap_limit)
    note = f"cost integrated over {float(res.t[-1]):g} s of simulation"
    if res.terminated:
        note += " (stopped at a contact)"
    return {"cost": cost, "ratio": bound.ratio(cost), "max_abs_input": np.max(np.abs(total), axis=0).tolist(),
            "admissible": ok and bool(np.all(np.isfinite(x))), "terminated": bool(res.terminated), "note": note}
