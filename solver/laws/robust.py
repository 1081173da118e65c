"""Multi-model robust design: one structured gain for a set of scenarios.

Each scenario ``s`` is a linear plant ``(A_s, B_s)`` (the same machine at another speed, gap,
bias, mass: a point of an operating envelope or a sample of its tolerances) with the same
weights. For a structured gain ``F(theta) = F0 + sum_k theta_k E_k``
(:class:`mancal.laws.structure.GainStructure`) and each scenario's LQ cost
``J_s(theta) = tr(P_s W)`` (``A_Fs' P_s + P_s A_Fs + Q + F'RF = 0``), the risk measures are

``"mean"``
    ``sum_s w_s J_s`` (``w_s = 1/N`` by default), minimized by the globalized Newton method of
    :func:`mancal.nlp.reduced_space.newton` with the exact gradient and Hessian summed over
    scenarios (:mod:`mancal.nlp.lqcost`, two Lyapunov solves per scenario for the gradient,
    two more per direction for the Hessian). Every accepted iterate stabilizes *every*
    scenario: the line search rejects a step that destabilizes any one of them (its cost is
    infinite), so the result is stabilizing on the whole set by construction.
``"worst"``
    ``max_s J_s``.
``"cvar"``
    The conditional value at risk at level ``alpha``, the mean of the worst ``(1 - alpha)``
    fraction of the costs (Rockafellar and Uryasev: ``min_eta eta + sum_s w_s (J_s - eta)_+ /
    (1 - alpha)``). ``alpha = 0`` is the mean, ``alpha -> 1`` the worst case.

The last two are minimax problems ``min_theta max_{lambda in Lambda} sum_s lambda_s J_s``
(``Lambda`` the simplex, or CVaR's dual set ``0 <= lambda_s <= w_s / (1 - alpha)``,
``sum lambda_s = 1``), solved from the mean-optimal gain by sequential quadratic programming
with the exact gradients and the exact Hessian ``sum_s lambda_s nabla^2 J_s``; every accepted
step decreases the risk and keeps every scenario stable. All problems are solved in the well-conditioned variables of
:func:`mancal.nlp.lqcost.scale_problem`, computed once from the first scenario (the nominal)
and applied to every scenario, so the parameters and costs of all scenarios share one scale.

Examples
--------
Two prototypes, the nominal and one with a 10 % larger gap: the mean-optimal PD2p gain.

>>> import mancal
>>> from mancal.laws.robust import robust_design
>>> proto = mancal.load_system("prototype")
>>> wide = proto.with_parameters(h=1.1 * proto.parameters.h)
>>> rd = robust_design([proto, wide], "pd2p")
>>> rd.converged, rd.stabilizing, rd.costs.shape
(True, True, (2,))
>>> bool(rd.cost <= rd.costs.max())
True
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.laws.cost import evaluate_gain, system_matrices
from mancal.laws.structure import GainStructure, resolve_structure
from mancal.laws.structured import criterion_weight, design_structured
from mancal.linalg.stability import is_hurwitz
from mancal.nlp.lqcost import (Evaluation, LQProblem, Scaling, cost_error, derivatives, evaluate, hessian_vector,
                               scale_problem)
from mancal.nlp.reduced_space import newton

__all__ = ["RISKS", "RobustDesign", "robust_design", "risk_value", "scenario_costs"]

RISKS: tuple[str, ...] = ("mean", "worst", "cvar")


@dataclass(frozen=True)
class RobustDesign:
    """A structured gain designed for a set of scenarios.

    Attributes
    ----------
    F : ndarray, shape (m, n)
        The gain (A/m, A s/m for a motor-bearing).
    theta : ndarray, shape (k,)
        Its structure parameters.
    structure : str
    risk : str
        ``"mean"``, ``"worst"`` or ``"cvar"``.
    alpha : float or None
        The CVaR level (``cvar`` only).
    cost : float
        The risk measure at ``F`` (the same units as each scenario's cost).
    costs : ndarray, shape (N,)
        Each scenario's cost at ``F``.
    abscissas : ndarray, shape (N,)
        Each scenario's closed-loop spectral abscissa (1/s).
    stabilizing : bool
        ``F`` stabilizes every scenario.
    converged : bool
        The optimizer's stopping rule was met.
    iterations : int
    message : str
    """

    F: np.ndarray = field(repr=False)
    theta: np.ndarray
    structure: str
    risk: str
    alpha: float | None
    cost: float
    costs: np.ndarray = field(repr=False)
    abscissas: np.ndarray = field(repr=False)
    stabilizing: bool
    converged: bool
    iterations: int
    message: str

    def to_dict(self) -> dict:
        """JSON-ready summary (the per-scenario arrays as lists)."""
        return {"F": self.F.tolist(), "theta": self.theta.tolist(), "structure": self.structure, "risk": self.risk,
                "alpha": self.alpha, "cost": self.cost, "costs": self.costs.tolist(),
                "worst_cost": float(np.max(self.costs)), "abscissas": self.abscissas.tolist(),
                "worst_abscissa": float(np.max(self.abscissas)), "stabilizing": self.stabilizing,
                "converged": self.converged, "iterations": self.iterations, "message": self.message}


# ----------------------------------------------------------------------------------------------
# Scenario problems in one common scaling.

def _scaled_like(scaling: Scaling, ref: LQProblem, A: np.ndarray, B: np.ndarray) -> LQProblem:
    """Scenario ``(A, B)`` in the nominal's variables (weights and structure are shared)."""
    S, Si = scaling.S, 1.0 / scaling.S
    As = (Si[:, None] * A * S[None, :]) / scaling.omega0
    Bs = scaling.sigma_u * (Si[:, None] * B) / scaling.omega0
    return replace(ref, A=As, B=Bs)


def _problems(systems: Sequence[Any], structure: GainStructure, W: np.ndarray) -> tuple[list[LQProblem], Scaling]:
    A0, B0, Q, R = system_matrices(systems[0])
    ref, scaling = scale_problem(A0, B0, Q, R, W, structure.basis, structure.offset)
    problems = [ref]
    for i, s in enumerate(systems[1:], start=1):
        A, B, Qs, Rs = system_matrices(s)
        if A.shape != A0.shape or B.shape != B0.shape:
            raise ArgumentError(f"scenario {i} has A {A.shape}, B {B.shape}; the first has A {A0.shape}, B {B0.shape}")
        if not (np.allclose(Qs, Q, rtol=1e-12, atol=0) and np.allclose(Rs, R, rtol=1e-12, atol=0)):
            raise ArgumentError(f"scenario {i} has other weights Q, R than the first: a robust design needs one cost")
        problems.append(_scaled_like(scaling, ref, A, B))
    return problems, scaling


class _MeanCost:
    """``sum_s w_s J_s(theta)`` as a cost model for :func:`mancal.nlp.reduced_space.newton`.

    The combined :class:`Evaluation` keeps the per-scenario evaluations in its ``T`` slot so
    that derivatives at the same point reuse their Schur forms.
    """

    def __init__(self, problems: list[LQProblem], weights: np.ndarray):
        self.problems = problems
        self.weights = weights

    @property
    def k(self) -> int:
        return self.problems[0].k

    def _combine(self, theta: np.ndarray, parts: list[Evaluation]) -> Evaluation:
        stable = all(e.stable for e in parts)
        worst = max(parts, key=lambda e: e.abscissa)
        J = float(sum(w * e.J for w, e in zip(self.weights, parts))) if stable else math.inf
        grad = hess = None
        if stable and all(e.gradient is not None for e in parts):
            grad = sum(w * e.gradient for w, e in zip(self.weights, parts))
        if stable and all(e.hessian is not None for e in parts):
            hess = sum(w * e.hessian for w, e in zip(self.weights, parts))
        return Evaluation(theta=theta, F=parts[0].F, eigenvalues=worst.eigenvalues, abscissa=worst.abscissa,
                          stable=stable, J=J, gradient=grad, hessian=hess, T=parts)

    def evaluate(self, theta: np.ndarray, order: int = 0) -> Evaluation:
        theta = np.asarray(theta, dtype=float)
        parts = []
        for p in self.problems:
            e = evaluate(p, theta, 0)
            parts.append(e)
            if not e.stable:  # one unstable scenario makes the point infeasible: stop early
                return self._combine(theta, parts)
        if order:
            parts = [derivatives(p, e, order) for p, e in zip(self.problems, parts)]
        return self._combine(theta, parts)

    def derivatives(self, e: Evaluation, order: int = 2) -> Evaluation:
        parts = [derivatives(p, ei, order) for p, ei in zip(self.problems, e.T)]
        return self._combine(e.theta, parts)

    def hessian_vector(self, e: Evaluation, v: np.ndarray) -> np.ndarray:
        return np.sum([w * hessian_vector(p, ei, v) for w, p, ei in zip(self.weights, self.problems, e.T)], axis=0)

    def cost_error(self, e: Evaluation) -> float:
        return float(sum(w * cost_error(p, ei) for w, p, ei in zip(self.weights, self.problems, e.T)))


def _per_scenario(problems: list[LQProblem], theta: np.ndarray, order: int) -> list[Evaluation]:
    out = []
    for p in problems:
        e = evaluate(p, theta, 0)
        out.append(derivatives(p, e, order) if (order and e.stable) else e)
    return out


def risk_value(J, w, risk: str, alpha: float = 0.9) -> float:
    """A risk measure of scenario costs: ``inf`` when any is infinite (a scenario not stabilized).

    Parameters
    ----------
    J : array_like, shape (N,)
        The scenarios' costs.
    w : array_like, shape (N,)
        Their probabilities (summing to one).
    risk : {"mean", "worst", "cvar"}
        The measure: expectation, worst case, or conditional value at risk.
    alpha : float
        CVaR level.

    Returns
    -------
    float
        The mean, the largest, or the CVaR (mean of the worst ``1 - alpha`` probability) of
        ``J``, in the units of ``J``; ``inf`` when any cost is.

    Examples
    --------
    >>> from mancal.laws.robust import risk_value
    >>> [risk_value([1.0, 2.0, 3.0, 4.0], [0.25] * 4, r, 0.5) for r in ("mean", "worst", "cvar")]
    [2.5, 4.0, 3.5]
    """
    J, w = np.asarray(J, dtype=float), np.asarray(w, dtype=float)
    if not np.all(np.isfinite(J)):
        return math.inf
    if risk == "mean":
        return float(w @ J)
    return float(np.max(J)) if risk == "worst" else _cvar(J, w, alpha)



def _qp_step(J: np.ndarray, G: np.ndarray, H: np.ndarray, weights: np.ndarray, risk: str,
             alpha: float) -> tuple[np.ndarray, float, np.ndarray]:
    """The SQP subproblem: ``min_d risk(J + G d) + 1/2 d'H d``, with its multipliers.

    Worst case: ``min tau + 1/2 d'H d`` s.t. ``J_s + g_s'd <= tau`` (``k + 1`` variables).
    CVaR: Rockafellar-Uryasev, ``min eta + sum_s w_s z_s / (1 - alpha) + 1/2 d'H d`` s.t.
    ``z_s >= J_s + g_s'd - eta``, ``z_s >= 0``. SLSQP; the costs are scaled to order one.

    Returns ``d``, the model's value, and the scenario weights ``lambda`` (the multipliers of the
    linearized cost constraints, summing to one).
    """
    from scipy.optimize import minimize

    N, k = G.shape
    c = max(float(np.max(np.abs(J))), 1e-300)
    Js, Gs, Hs = J / c, G / c, H / c
    if risk == "worst":
        def f(v):
            return v[k] + 0.5 * v[:k] @ Hs @ v[:k]

        def df(v):
            return np.concatenate([Hs @ v[:k], [1.0]])

        cons = [{"type": "ineq", "fun": lambda v: v[k] - Js - Gs @ v[:k],
                 "jac": lambda v: np.hstack([-Gs, np.ones((N, 1))])}]
        v0 = np.concatenate([np.zeros(k), [float(np.max(Js))]])
        bounds = None
    else:
        u = weights / (1.0 - alpha)

        def f(v):
            return v[k] + u @ v[k + 1:] + 0.5 * v[:k] @ Hs @ v[:k]

        def df(v):
            return np.concatenate([Hs @ v[:k], [1.0], u])

        cons = [{"type": "ineq", "fun": lambda v: v[k + 1:] - Js - Gs @ v[:k] + v[k],
                 "jac": lambda v: np.hstack([-Gs, np.ones((N, 1)), np.eye(N)])}]
        eta0 = float(np.quantile(Js, alpha))
        v0 = np.concatenate([np.zeros(k), [eta0], np.maximum(Js - eta0, 0.0)])
        bounds = [(None, None)] * (k + 1) + [(0.0, None)] * N
    res = minimize(f, v0, jac=df, method="SLSQP", constraints=cons, bounds=bounds,
                   options={"ftol": 1e-16, "maxiter": 500})
    d = res.x[:k]
    lam = np.clip(np.asarray(res.multipliers[0] if isinstance(res.multipliers, (list, tuple)) else
                             res.multipliers, dtype=float)[:N], 0.0, None)
    lam = lam / lam.sum() if lam.sum() > 0 else np.eye(N)[int(np.argmax(Js + Gs @ d))]
    return d, c * float(res.fun), lam


def _minimax(problems: list[LQProblem], weights: np.ndarray, theta0: np.ndarray, risk: str, alpha: float,
             tol: float, max_iter: int) -> tuple[np.ndarray, bool, int, str]:
    """``worst`` and ``cvar`` as ``min_theta max_{lambda in Lambda} sum lambda_s J_s(theta)``, by SQP.

    ``Lambda`` is the simplex (worst case) or ``{0 <= lambda_s <= w_s/(1 - alpha), sum = 1}``
    (CVaR's dual representation). Each iteration solves the quadratic model
    (:func:`_qp_step`) with the exact Hessian ``sum lambda_s nabla^2 J_s`` of the previous
    multipliers (floored to positive definite) and backtracks on the risk value itself,
    rejecting steps that destabilize any scenario. Stops when the predicted decrease is below
    ``tol`` times the risk.
    """
    N = len(problems)
    theta = np.asarray(theta0, dtype=float)
    parts = _per_scenario(problems, theta, 2)
    J = np.array([e.J for e in parts])
    phi = risk_value(J, weights, risk, alpha)
    lam = np.zeros(N)
    lam[int(np.argmax(J))] = 1.0
    for it in range(1, max_iter + 1):
        G = np.array([e.gradient for e in parts])
        H = np.sum([l * e.hessian for l, e in zip(lam, parts) if l > 0], axis=0)
        ev, V = np.linalg.eigh(0.5 * (H + H.T))
        floor = 1e-8 * max(float(np.max(np.abs(ev))), 1e-300)
        Hpd = (V * np.maximum(ev, floor)) @ V.T
        d, model, lam = _qp_step(J, G, Hpd, weights, risk, alpha)
        predicted = phi - model
        if predicted <= tol * abs(phi):
            return theta, True, it - 1, f"converged: predicted decrease {predicted / abs(phi):.2e} of the risk"
        step, accepted = 1.0, False
        for _ in range(40):
            trial = theta + step * d
            tparts = _per_scenario(problems, trial, 0)
            if all(e.stable for e in tparts):
                Jt = np.array([e.J for e in tparts])
                phit = risk_value(Jt, weights, risk, alpha)
                if phit <= phi - 1e-4 * step * predicted:
                    accepted = True
                    break
            step *= 0.5
        if not accepted:
            return theta, False, it - 1, "line search failed (no stabilizing decrease of the risk)"
        theta = trial
        parts = _per_scenario(problems, theta, 2)
        J = np.array([e.J for e in parts])
        phi = risk_value(J, weights, risk, alpha)
    return theta, False, max_iter, "maximum number of iterations reached"


def scenario_costs(systems: Sequence[Any], F, *, criterion: str = "trace", x0=None,
                   W=None) -> tuple[np.ndarray, np.ndarray]:
    """Each scenario's LQ cost and closed-loop spectral abscissa for one gain.

    Parameters
    ----------
    systems : sequence of System
        The ``N`` scenarios (or ``(A, B, Q, R)`` tuples), all of the same sizes.
    F : array_like, shape (m, n)
        The gain of ``u = F x`` (A/m, A s/m for a motor-bearing).
    criterion : {"trace", "x0"}
        Each scenario's cost ``tr(P W)`` or ``x0' P x0``.
    x0 : array_like, shape (n,), optional
        Needed by ``x0``.
    W : array_like, shape (n, n), optional
        ``trace`` only (default ``I/n``).

    Returns
    -------
    costs : ndarray, shape (N,)
        ``inf`` where ``F`` does not stabilize.
    abscissas : ndarray, shape (N,)
        Largest real part of the closed-loop eigenvalues (1/s).

    Examples
    --------
    >>> import mancal
    >>> from mancal.laws.robust import scenario_costs
    >>> proto = mancal.load_system("prototype")
    >>> J, a = scenario_costs([proto], mancal.design(proto, "pd2p").F)
    >>> bool(J[0] > 0 and a[0] < 0)
    True
    """
    if not systems:
        raise ArgumentError("systems: no scenario given")
    n = system_matrices(systems[0])[0].shape[0]
    Wm = criterion_weight(criterion, n, x0=None if x0 is None else np.asarray(x0, float), W=W)
    costs, absc = [], []
    for s in systems:
        A, B, _, _ = system_matrices(s)
        AF = A + B @ np.asarray(F, float)
        absc.append(float(np.max(np.linalg.eigvals(AF).real)))
        if is_hurwitz(AF):
            costs.append(float(np.sum(evaluate_gain(s, F).P * Wm)))
        else:
            costs.append(math.inf)
    return np.array(costs), np.array(absc)


def robust_design(systems: Sequence[Any], structure: "str | GainStructure" = "pd2p", *, criterion: str = "trace",
                  x0=None, W=None, risk: str = "mean", alpha: float = 0.9, weights=None, init=None,
                  tol: float = 1e-9, max_iter: int = 100) -> RobustDesign:
    """One structured gain minimizing a risk measure of the scenarios' costs, stabilizing all.

    Parameters
    ----------
    systems : sequence of System
        The scenarios; the first is the nominal (it sets the scaling). Same sizes and weights.
    structure : str or GainStructure
        As :func:`mancal.design` ``structured`` (``"pd2p"``, ``"decentralized"``, ...).
    criterion : {"trace", "x0"}
        Each scenario's cost ``tr(P W)`` with ``W = I/n`` (or ``W``) or ``W = x0 x0'``.
    x0 : array_like, shape (n,), optional
        Initial state (m, m/s for a motor-bearing) of the ``"x0"`` criterion; needed by it.
    W : array_like, shape (n, n), optional
        State weight of the ``"trace"`` criterion, ``tr(P W)`` (default ``I/n``).
    risk : {"mean", "worst", "cvar"}
        See the module docstring.
    alpha : float
        CVaR level in ``[0, 1)``.
    weights : array_like, shape (N,), optional
        Scenario probabilities (nonnegative, normalized here); default uniform.
    init : array_like, optional
        Starting gain ``(m, n)`` or parameters ``(k,)``; default the nominal's optimal
        structured gain. Must stabilize every scenario.
    tol : float
        Relative stationarity to reach.
    max_iter : int
        Iteration limit of the Newton solve of the mean, and again of the SQP solve of the
        worst case or CVaR that starts from it.

    Returns
    -------
    RobustDesign
        The gain ``F`` (shape (m, n)) and its structure parameters, the risk measure ``cost``
        and each scenario's cost and closed-loop spectral abscissa (1/s, shape (N,)), with the
        optimizer's convergence flag, iteration count and message.

    Raises
    ------
    ArgumentError
        Bad arguments, scenarios of different sizes or weights.
    NumericalError
        The start does not stabilize every scenario (naming the first it does not).

    Examples
    --------
    >>> import mancal
    >>> from mancal.laws.robust import robust_design
    >>> proto = mancal.load_system("prototype")
    >>> scen = [proto.with_parameters(I_0=f * proto.parameters.I_0) for f in (1.0, 0.95, 1.05)]
    >>> rd = robust_design(scen, "pd2p", risk="worst")
    >>> rd.stabilizing, rd.risk, bool(abs(rd.cost - rd.costs.max()) <= 1e-6 * rd.cost)
    (True, 'worst', True)
    """
    systems = list(systems)
    _check_risk(systems, criterion, risk, alpha)
    A0, B0, _, _ = system_matrices(systems[0])
    n, m = B0.shape
    struct = resolve_structure(structure, m, n)
    w = _scenario_weights(weights, len(systems))
    x0a = None if x0 is None else np.asarray(x0, dtype=float)
    Wm = criterion_weight(criterion, n, x0=x0a, W=W)
    problems, scaling = _problems(systems, struct, Wm)
    theta0, start = _start(systems[0], struct, init, criterion=criterion, x0=x0a, W=W)
    theta_s = scaling.to_scaled(theta0)
    for i, e in enumerate(_per_scenario(problems, theta_s, 0)):
        if not e.stable:
            raise NumericalError(f"the start ({start}) does not stabilize scenario {i} (spectral abscissa "
                                 f"{e.abscissa * scaling.omega0:.4g} 1/s): give init= a gain that stabilizes all")

    mean = _MeanCost(problems, w)
    r = newton(mean, theta_s, tol=tol, max_iter=max_iter)
    theta_s, converged, iterations, message = r.theta, r.converged, r.iterations, f"mean: Newton {r.message}"
    if risk != "mean":
        th, ok, it, msg = _minimax(problems, w, theta_s, risk, float(alpha), tol, max_iter)
        theta_s, converged, iterations = th, ok, iterations + it
        message += f"; {risk}: SQP {msg} after {it} iterations"
    theta = scaling.from_scaled(theta_s)
    F = struct.gain(theta)
    costs, absc = scenario_costs(systems, F, criterion=criterion, x0=x0a, W=W)
    value = risk_value(costs, w, risk, float(alpha))
    stabilizing = bool(np.all(np.isfinite(costs)))
    if not stabilizing:  # cannot happen by construction; never report it as a solution
        raise NumericalError("the robust design does not stabilize every scenario")
    return RobustDesign(F=F, theta=theta, structure=struct.name, risk=risk,
                        alpha=float(alpha) if risk == "cvar" else None,
                        cost=value, costs=costs, abscissas=absc, stabilizing=stabilizing, converged=converged,
                        iterations=iterations, message=message)


def _check_risk(systems: list, criterion: str, risk: str, alpha: float) -> None:
    """Refuse an empty scenario set, an unknown risk or criterion, an ``alpha`` outside ``[0, 1)``."""
    if not systems:
        raise ArgumentError("systems: no scenario given")
    if risk not in RISKS:
        raise ArgumentError(f"risk must be one of {', '.join(RISKS)}, got {risk!r}")
    if criterion not in ("trace", "x0"):
        raise ArgumentError(f"criterion must be 'trace' or 'x0' for a robust design, got {criterion!r}")
    if not (isinstance(alpha, (int, float)) and 0.0 <= alpha < 1.0):
        raise ArgumentError(f"alpha must be in [0, 1), got {alpha!r}")


def _scenario_weights(weights, N: int) -> np.ndarray:
    """The scenario probabilities, shape (N,), normalized (default uniform)."""
    if weights is None:
        return np.full(N, 1.0 / N)
    w = np.asarray(weights, dtype=float).reshape(-1)
    if w.shape != (N,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ArgumentError(f"weights must be {N} nonnegative finite numbers, not all zero")
    return w / w.sum()


def _start(nominal_system, struct: GainStructure, init, *, criterion: str, x0, W) -> tuple[np.ndarray, str]:
    """The starting parameters (unscaled) and how to name them: ``init``, or the nominal's optimum."""
    if init is None:
        nominal = design_structured(nominal_system, struct, criterion=criterion, x0=x0, W=W, global_check_grid=0)
        return np.asarray(nominal.theta, dtype=float), "the nominal scenario's optimal gain"
    arr = np.asarray(init, dtype=float)
    theta0 = arr if arr.shape == (struct.k,) else struct.project(arr).theta
    return theta0, "the given gain"


def _cvar(costs: np.ndarray, w: np.ndarray, alpha: float) -> float:
    """CVaR_alpha of a discrete distribution (Rockafellar-Uryasev, exact for atoms)."""
    order = np.argsort(costs)
    c, p = costs[order], w[order]
    cum = np.cumsum(p)
    eta = float(c[np.searchsorted(cum, alpha, side="left").clip(max=c.size - 1)])
    return eta + float(p @ np.maximum(c - eta, 0.0)) / (1.0 - alpha)
