"""Structured optimal state feedback: any linear gain structure, three criteria, certified.

:func:`design_structured` is the one entry point. It

1. resolves the structure (:mod:`mancal.laws.structure`) and the criterion's weight ``W``:
   ``trace`` minimizes ``tr(P W)`` (default ``W = I/n``, the thesis's Case II ``tr(P)/n``),
   ``x0`` minimizes ``x0' P x0`` (``W = x0 x0'``, Case I), ``lambda_max`` minimizes the
   largest eigenvalue of ``P`` (the worst ``x0`` on the unit sphere);
2. projects the initial gain (default: the LQR gain) onto the structure by least squares;
3. rescales the problem (:func:`mancal.nlp.lqcost.scale_problem`: time by ``omega0``, velocities
   by ``omega0``, inputs to ``||B~|| = 1``, normalized parameters);
4. if the start does not stabilize, finds a stabilizing gain *inside the structure*
   (:func:`mancal.nlp.stabilization.stabilize`), or raises :class:`StructuredDesignError`;
5. optimizes with ``method="nlp-reduced"`` (Newton on ``theta`` with exact Hessian and a
   stability-preserving line search, :mod:`mancal.nlp.reduced_space`) or ``method="nlp"``
   (full-space CasADi/IPOPT with exact Lagrangian Hessian, :mod:`mancal.nlp.full_space`).
   ``lambda_max`` by ``nlp-reduced`` runs the Newton method on the mean of the top eigenvalue
   cluster (:class:`mancal.nlp.lambda_max.LambdaMaxCost`; a certified local minimum of
   ``lambda_max`` when it converges) and falls back to the full-space epigraph NLP when it
   does not. When IPOPT stops short of ``tol`` (its tolerances are absolute), up to
   ``POLISH_ITERATIONS`` reduced Newton steps finish from its point -- said in the message;
6. verifies that ``A + B F`` is Hurwitz by its eigenvalues -- a gain that is not is never
   returned (:class:`StructuredDesignError`);
7. certifies the result (:mod:`mancal.nlp.certificate`): projected gradient, relative
   stationarity, reduced-Hessian eigenvalues, spectral abscissa, and for two-parameter
   structures a global grid check; ``optimal`` is the certificate's verdict (positive definite
   reduced Hessian, a predicted relative cost excess of at most ``OPTIMALITY_RTOL``, not beaten
   in the global check), reported beside ``converged`` (the stopping rule) and never hidden
   behind it;
8. assembles the one result type of every design, :class:`mancal.laws.results.Design`
   (``StructuredDesign`` is the same class, kept as a name).

:func:`attach_certificate` gives the results of the other methods (the fixed points) the same
certificate, so that ``optimal`` means the same whatever the method.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mancal.laws.cost import check_max_iter, check_tol, check_x0, evaluate_gain, system_matrices
from mancal.laws.lqr import lqr_gain
from mancal.laws.results import Design, IterationRecord
from mancal.laws.structure import GainStructure, resolve_structure
from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import check_matrix
from mancal.linalg.stability import is_hurwitz
from mancal.linalg.weights import check_weight
from mancal.nlp.certificate import Certificate, GlobalCheck, certify, global_check, relative_stationarity
from mancal.nlp.full_space import solve_full_space
from mancal.nlp.lambda_max import LambdaMaxCost
from mancal.nlp.lqcost import LQProblem, Scaling, TraceCost, scale_problem
from mancal.nlp.reduced_space import newton
from mancal.nlp.stabilization import stabilize

__all__ = ["StructuredDesign", "StructuredDesignError", "design_structured", "attach_certificate",
           "criterion_weight", "CRITERIA", "METHODS", "OPTIMALITY_RTOL"]

CRITERIA = ("trace", "x0", "lambda_max")
POLISH_ITERATIONS = 5
# A returned gain must be stabilizing with a margin that survives rounding: its spectral
# abscissa (in the scaled time unit, 1/omega0) must be below -MIN_MARGIN.
MIN_MARGIN = 1e-8
METHODS = ("nlp-reduced", "nlp")
#: ``optimal`` needs a predicted relative cost excess (:attr:`Design.suboptimality`) at most
#: this: below the 8 significant digits to which costs are printed.
OPTIMALITY_RTOL = 1e-8
DEFAULT_GRID = 121
#: Iterations per Newton phase when no ``max_iter`` is given (IPOPT gets five times as many).
PHASE_ITERATIONS = 200

#: The result type of every design; the name is kept for callers of the structured NLPs.
StructuredDesign = Design


class StructuredDesignError(NumericalError):
    """No stabilizing structured gain could be produced (the message says why)."""


# ----------------------------------------------------------------------------------------------
# Phase 1: the criterion's weight.

def criterion_weight(criterion: str, n: int, x0=None, W=None) -> np.ndarray:
    """The initial-state weight ``W`` of a criterion, shape (n, n).

    Parameters
    ----------
    criterion : {"trace", "x0", "lambda_max"}
    n : int
        Number of states.
    x0 : ndarray, shape (n,), optional
        Needed by ``x0`` (``W = x0 x0'``).
    W : array_like, shape (n, n), optional
        ``trace`` only: symmetric positive semidefinite, nonzero (default ``I/n``).

    Returns
    -------
    ndarray, shape (n, n)
        ``x0 x0'`` for ``x0``, ``W`` (symmetrized) or ``I/n`` for ``trace``, ``I/n`` for
        ``lambda_max`` (used only by the scaling; the criterion does not depend on it).

    Raises
    ------
    ArgumentError
        ``x0`` missing for criterion ``x0``; ``W`` with another criterion; ``W`` not
        symmetric positive semidefinite.

    Examples
    --------
    >>> criterion_weight("x0", 2, x0=np.array([1.0, 2.0]))
    array([[1., 2.],
           [2., 4.]])
    """
    if criterion == "x0":
        if x0 is None:
            raise ArgumentError("criterion 'x0' needs an initial state x0")
        if W is not None:
            raise ArgumentError("give either x0 (criterion 'x0') or W (criterion 'trace'), not both")
        return np.outer(x0, x0)
    if criterion == "lambda_max":
        if W is not None:
            raise ArgumentError("W is used only by criterion 'trace'; lambda_max does not depend on it")
        return np.eye(n) / n
    if W is None:
        return np.eye(n) / n
    # The one weight rule of the package (Q, R and W alike).
    return check_weight(check_matrix(W, "W", (n, n)), "W", nonzero=True)


def _check_options(criterion: str, method: str, tol, max_iter) -> tuple[float, int | None]:
    if criterion not in CRITERIA:
        raise ArgumentError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if method not in METHODS:
        raise ArgumentError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    return check_tol(tol), (None if max_iter is None else check_max_iter(max_iter))


# ----------------------------------------------------------------------------------------------
# Phase 2: the initial point, and the scaled problem it lives in.

@dataclass(frozen=True)
class _Start:
    theta: np.ndarray        # physical parameters
    residual: float | None   # of projecting a full gain onto the structure
    text: str                # where it came from, for the message


def _initial_point(structure: GainStructure, init, A, B, Q, R) -> _Start:
    if init is None:
        proj = structure.project(lqr_gain(A, B, Q, R)[0])
        return _Start(proj.theta, proj.residual, "LQR gain projected onto the structure")
    arr = np.asarray(init, dtype=float) if not isinstance(init, np.ndarray) else init.astype(float)
    if arr.shape == (structure.k,):
        if not np.all(np.isfinite(arr)):
            raise ArgumentError("init must be finite")
        return _Start(arr.copy(), None, "given parameters")
    m, n = structure.shape
    if arr.ndim != 2:
        raise ArgumentError(f"init must be a gain of shape {m}x{n} or {structure.k} structure parameters, "
                            f"got shape {arr.shape}")
    proj = structure.project(check_matrix(arr, "init", (m, n)))
    return _Start(proj.theta, proj.residual, "given gain projected onto the structure")


@dataclass(frozen=True)
class _Scaled:
    """The structured problem in its well-conditioned form, with the criterion's cost model."""

    structure: GainStructure
    criterion: str
    W: np.ndarray
    problem: LQProblem
    scaling: Scaling
    D: np.ndarray            # scaled -> physical P, up to c_q
    model: Any               # TraceCost or LambdaMaxCost

    @property
    def cost_factor(self) -> float:
        """Physical criterion = cost_factor * the model's J."""
        # lambda_max of the physical P is c_q lambda_max(D P~ D): no initial-state factor c_w.
        return self.scaling.c_q if self.criterion == "lambda_max" else self.scaling.cost_factor


def _scaled_problem(A, B, Q, R, W: np.ndarray, structure: GainStructure, criterion: str) -> _Scaled:
    sp, sc = scale_problem(A, B, Q, R, W, structure.basis, structure.offset)
    D = 1.0 / sc.S
    model = LambdaMaxCost(sp, D) if criterion == "lambda_max" else TraceCost(sp)
    return _Scaled(structure, criterion, W, sp, sc, D, model)


# ----------------------------------------------------------------------------------------------
# Phase 3: stabilization inside the structure.

def _stabilization_phase(prob: _Scaled, theta_s: np.ndarray) -> tuple[np.ndarray, dict]:
    sc = prob.scaling
    stab = stabilize(prob.problem, theta_s)
    if not stab.success:
        raise StructuredDesignError(
            f"structure {prob.structure.name!r}: {stab.message}; spectral abscissa {stab.abscissa * sc.omega0:.6g} "
            f"1/s at theta = {np.array2string(sc.from_scaled(stab.theta), precision=6)}")
    info = {"needed": bool(stab.attempts), "success": True, "iterations": stab.iterations,
            "shifts": tuple(float(s * sc.omega0) for s in stab.shifts), "message": stab.message}
    return stab.theta, info


# ----------------------------------------------------------------------------------------------
# Phase 4: the optimization.

@dataclass(frozen=True)
class _Solution:
    theta: np.ndarray        # scaled parameters
    iterations: int
    converged: bool          # the optimizer's own stopping rule
    history: tuple           # of IterationRecord
    method: str              # the method that produced theta
    notes: tuple             # sentences for the message


def _records(prob: _Scaled, newton_history) -> tuple[IterationRecord, ...]:
    """Newton's per-iteration dicts as :class:`IterationRecord` in physical units."""
    omega0 = prob.scaling.omega0
    return tuple(
        IterationRecord(i + 1, prob.cost_factor * float(h["J"]), float(h.get("step", math.nan)),
                        float(h.get("abscissa", math.nan)) * omega0, float(h.get("stationarity", math.nan)))
        for i, h in enumerate(newton_history))


def _solve_reduced(prob: _Scaled, theta_s: np.ndarray, tol: float, max_iter: int | None) -> _Solution:
    model, sc = prob.model, prob.scaling

    def measure(e):
        return relative_stationarity(sc, e)

    # An explicit max_iter limits the iterations of all of Newton's phases together.
    r = newton(model, theta_s, tol=tol, max_iter=max_iter or PHASE_ITERATIONS, stationarity=measure,
               max_total=max_iter)
    notes = [f"Newton: {r.message} after {r.iterations} iterations"]
    if prob.criterion == "lambda_max" and r.converged and model.multiplicity(r.evaluation) > 1:
        notes.append(f"the {model.multiplicity(r.evaluation)} largest eigenvalues of P coincide at the "
                     "solution and their mean is stationary with a positive definite Hessian: since the "
                     "mean is <= lambda_max with equality there, the point is a local minimum of lambda_max")
    left = 5 * PHASE_ITERATIONS if max_iter is None else max_iter - r.iterations
    if prob.criterion == "lambda_max" and not r.converged and left > 0:
        fr = solve_full_space(prob.problem, r.theta, criterion="lambda_max", lambda_scale=prob.D, max_iter=left)
        notes.append("Newton did not converge (lambda_max is nonsmooth where the largest eigenvalues "
                     f"cross): re-solved by the full-space epigraph NLP ({fr.status}, "
                     f"{fr.iterations} iterations)")
        return _Solution(fr.theta, fr.iterations, bool(fr.success), _records(prob, r.history), "nlp", tuple(notes))
    return _Solution(r.theta, r.iterations, bool(r.converged), _records(prob, r.history), "nlp-reduced",
                     tuple(notes))


def _solve_ipopt(prob: _Scaled, theta_s: np.ndarray, tol: float, max_iter: int | None) -> _Solution:
    model, sc = prob.model, prob.scaling
    fr = solve_full_space(prob.problem, theta_s, criterion="lambda_max" if prob.criterion == "lambda_max" else "trace",
                          lambda_scale=prob.D, max_iter=5 * PHASE_ITERATIONS if max_iter is None else max_iter)
    theta, converged, history = fr.theta, bool(fr.success), ()
    notes = [f"IPOPT: {fr.status} after {fr.iterations} iterations "
             f"({fr.n_variables} variables, {fr.n_constraints} constraints; "
             f"certificate lambda_min/eps = {fr.margin_ratio:.3g})"]
    e_ip = model.evaluate(theta, 1)
    if e_ip.stable:
        stat_ip = relative_stationarity(sc, e_ip)
        # The exact certificate decides: IPOPT may stop with e.g. "search direction too
        # small" at a point that is stationary to 1e-13.
        converged = bool(converged or stat_ip <= tol)
        polish = POLISH_ITERATIONS if max_iter is None else min(POLISH_ITERATIONS, max_iter - fr.iterations)
        if stat_ip > tol and polish > 0:
            # IPOPT's tolerances are absolute in its own scaling; on ill-conditioned problems
            # they stop short of the relative stationarity asked for. A few Newton steps of
            # the reduced problem from IPOPT's point (inside the quadratic convergence
            # region) finish the job; reported, never hidden, and discarded if they fail.
            r = newton(model, theta, tol=tol, max_iter=polish,
                       stationarity=lambda e: relative_stationarity(sc, e))
            if r.converged:
                theta, history, converged = r.theta, _records(prob, r.history), True
            notes.append(f"IPOPT's relative stationarity {stat_ip:.2e} > tol: "
                         + (f"polished by {r.iterations} reduced Newton iteration(s) to {r.stationarity:.2e}"
                            if r.converged else f"{polish} reduced Newton iterations did not "
                                                "reach it; IPOPT's point is kept"))
    return _Solution(theta, fr.iterations, converged, history, "nlp", tuple(notes))


def _solve_phase(prob: _Scaled, theta_s: np.ndarray, method: str, tol: float, max_iter: int | None) -> _Solution:
    if method == "nlp-reduced":
        return _solve_reduced(prob, theta_s, tol, max_iter)
    return _solve_ipopt(prob, theta_s, tol, max_iter)


def _check_stabilizing(prob: _Scaled, sol: _Solution, A, B) -> tuple[np.ndarray, np.ndarray]:
    """Physical ``theta`` and ``F`` of the solution; raises unless stabilizing with a margin."""
    theta = prob.scaling.from_scaled(sol.theta)
    F = prob.structure.gain(theta)
    AF = A + B @ F
    e_final = prob.model.evaluate(sol.theta, 0)
    if not (is_hurwitz(AF) and e_final.stable and e_final.abscissa < -MIN_MARGIN):
        hint = (" The x0 criterion with a rank-one W = x0 x0' can have no minimizer among stabilizing "
                "gains: the cost stays bounded while an eigenvalue whose mode x0 does not excite "
                "approaches the imaginary axis; use the trace criterion or a full-rank W."
                if prob.criterion == "x0" else "")
        raise StructuredDesignError(
            f"the {sol.method} optimizer ended at a gain with spectral abscissa "
            f"{np.linalg.eigvals(AF).real.max():.3g} 1/s: not stabilizing with a usable margin; no design "
            f"is returned.{hint}")
    return theta, F


# ----------------------------------------------------------------------------------------------
# Phase 5: the certificate (local: first and second order; global: grid, two parameters).

@dataclass(frozen=True)
class _Verdict:
    certificate: Certificate
    global_check: GlobalCheck | None
    suboptimality: float
    optimal: bool
    reasons: tuple           # why not optimal (empty when optimal)
    notes: tuple
    converged: bool          # the stopping rule, confirmed by the certificate's stationarity


def _suboptimality(cert: Certificate, cost: float) -> float:
    """``g' H^-1 g / (2 J)``: the relative decrease a Newton step predicts (``inf`` if H is not PD)."""
    if not cert.positive_definite or not (math.isfinite(cost) and cost > 0):
        return math.inf
    H = np.asarray(cert.hessian, dtype=float)
    # In the coordinates where H has a unit diagonal (the value is invariant): physical units
    # can make H's entries differ by many orders of magnitude.
    s = 1.0 / np.sqrt(np.abs(np.diag(H)))
    Hn = s[:, None] * H * s[None, :]
    gn = s * np.asarray(cert.gradient, dtype=float)
    lam, V = np.linalg.eigh(0.5 * (Hn + Hn.T))
    if lam[0] <= 0:
        return math.inf
    return float(np.sum((V.T @ gn) ** 2 / lam) / (2.0 * cost))


def _certificate_phase(prob: _Scaled, theta_s: np.ndarray, cost: float, grid: int, converged: bool,
                       tol: float | None = None) -> _Verdict:
    """The certificate's verdict on an optimizer's end point.

    ``converged`` is the optimizer's stopping rule, confirmed (when ``tol`` is given) by the
    certificate's relative stationarity ``<= tol``. ``optimal`` needs it as well: a design
    that says "not converged" is never also "certified optimal" (on random sparse-mask
    plants the stationarity can stop at its rounding floor, 1e-9..1e-8, above ``tol``, with a
    predicted cost excess of 1e-24: the certificate alone would call that optimal).
    """
    cert = certify(prob.model, prob.scaling, theta_s)
    converged = bool(converged and (tol is None or cert.stationarity <= tol))
    notes = []
    if not cert.smooth:
        notes.append("the largest eigenvalue of P is multiple at the solution (a nonsmooth point): the "
                     "gradient reported is the minimal-norm subgradient, the Hessian that of the cluster mean")
    gc = None
    if prob.structure.k == 2 and grid > 0:
        gc = global_check(prob.problem, prob.scaling, theta_s,
                          lambda_scale=prob.D if prob.criterion == "lambda_max" else None, grid=grid)
        notes.append(gc.message)
    sub = _suboptimality(cert, cost)
    reasons = []
    if not converged:
        reasons.append("the stopping rule was not met" + (
            f" (relative stationarity {cert.stationarity:.2e} > tol {tol:.3g})"
            if tol is not None and cert.stationarity > tol else ""))
    if not cert.positive_definite:
        reasons.append("reduced Hessian not positive definite")
    elif sub > OPTIMALITY_RTOL:
        reasons.append(f"a Newton step would lower the cost by {sub:.2g} (relative)")
    if gc is not None and not gc.is_global:
        reasons.append("the global check found a better minimum")
    return _Verdict(cert, gc, sub, not reasons, tuple(reasons), tuple(notes), converged)


def _verdict_text(converged: bool, verdict: _Verdict, tol: float) -> tuple[str, str]:
    """Start and end of an NLP's first sentence: never "converged" when the certificate disagrees."""
    if not converged:
        return "NOT converged", f", NOT certified optimal: {' and '.join(verdict.reasons)}"
    if verdict.optimal:
        return "converged and certified optimal", ""
    return f"stopping rule met (tol {tol:.3g})", f", but NOT certified optimal: {' and '.join(verdict.reasons)}"


def _attached_text(verdict: _Verdict) -> str:
    """The head put before a fixed point's own message (which says how its iteration ended)."""
    if verdict.optimal:
        return "converged and certified optimal"
    return f"NOT certified optimal ({' and '.join(verdict.reasons)})"


# ----------------------------------------------------------------------------------------------
# Phase 6: the result.

def _design_message(sol: _Solution, verdict: _Verdict, criterion: str, start: str, stabilized: bool,
                    tol: float) -> str:
    """The design's message: the verdict first, then how the optimizer and certificate ended."""
    cert, converged = verdict.certificate, verdict.converged
    notes = list(sol.notes)
    if not converged and criterion == "x0":
        notes.append("with a rank-one W = x0 x0' the x0 criterion may have no minimizer (the cost can keep "
                     "decreasing toward infinite gains along directions that x0 does not excite); consider "
                     "the trace criterion or a full-rank W")
    notes.extend(verdict.notes)
    first, last = _verdict_text(converged, verdict, tol)
    head = (f"{first} ({sol.method}, {criterion}) from the {start}"
            f"{' after a stabilization phase' if stabilized else ''}{last}; relative stationarity "
            f"{cert.stationarity:.2e}, reduced Hessian "
            f"{'positive definite' if cert.positive_definite else 'NOT positive definite'}")
    return "; ".join([head] + notes)


def _criterion_costs(criterion: str, P: np.ndarray, W: np.ndarray, cost_x0) -> tuple[float, float | None]:
    cost_lmax = float(np.linalg.eigvalsh(P)[-1]) if criterion == "lambda_max" else None
    cost = {"trace": float(np.sum(P * W)), "x0": cost_x0, "lambda_max": cost_lmax}[criterion]
    return cost, cost_lmax


def _certified_fields(prob: _Scaled, theta_s: np.ndarray, P: np.ndarray, cost_x0, global_check_grid: int | None,
                      converged: bool, tol: float | None = None) -> tuple[_Verdict, dict[str, Any]]:
    """The certificate's verdict on the gain at ``theta_s`` and the :class:`Design` fields it fills.

    ``P`` (n, n) is the gain's cost matrix, ``cost_x0`` its cost from ``x0`` (or ``None``);
    ``global_check_grid`` ``None`` is the default grid; ``converged`` and ``tol`` go to
    :func:`_certificate_phase`. The fields are ``cost`` (the criterion's), ``cost_lambda_max``
    (criterion ``lambda_max`` only, else ``None``), ``certificate``, ``global_check``,
    ``optimal`` and ``suboptimality``.
    """
    cost, cost_lmax = _criterion_costs(prob.criterion, P, prob.W, cost_x0)
    grid = DEFAULT_GRID if global_check_grid is None else int(global_check_grid)
    verdict = _certificate_phase(prob, theta_s, cost, grid, converged, tol)
    return verdict, {"cost": cost, "cost_lambda_max": cost_lmax, "certificate": verdict.certificate,
                     "global_check": verdict.global_check, "optimal": verdict.optimal,
                     "suboptimality": verdict.suboptimality}


def design_structured(
    system,
    structure: "str | GainStructure",
    criterion: str = "trace",
    method: str = "nlp-reduced",
    x0=None,
    W=None,
    init=None,
    tol: float = 1e-10,
    max_iter: int | None = None,
    global_check_grid: int | None = None,
) -> Design:
    """Optimal gain within a linear structure, certified and guaranteed stabilizing.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    structure : str or GainStructure
        Preset (``full``, ``decentralized``, ``pd2p``, ``diagonal-blocks[:b]``), a
        ``.json``/``.npy``/``.csv`` file (see :func:`mancal.laws.structure.load_structure`), or a
        :class:`mancal.laws.structure.GainStructure`.
    criterion : {"trace", "x0", "lambda_max"}
    method : {"nlp-reduced", "nlp"}
    x0 : array_like, shape (n,), optional
        Needed by ``x0``; otherwise only used to report ``cost_x0``.
    W : array_like, shape (n, n), optional
        Initial-state weight of ``trace`` (default ``I/n``).
    init : array_like, optional
        Starting gain ``(m, n)`` (projected onto the structure) or parameters ``(k,)``.
        Default: the LQR gain, projected. Need not stabilize.
    tol : float
        Relative stationarity ``||grad J|| ||theta|| / J`` to reach, ``0 < tol < 1``.
    max_iter : int, optional
        Limit on the iterations, all phases together (``nlp-reduced``: Newton, trust region,
        BFGS; ``nlp``: IPOPT and its polishing Newton steps). Default: 200 per Newton phase,
        1000 for IPOPT.
    global_check_grid : int, optional
        Points per axis of the global check (two-parameter structures only); default 121
        for ``k = 2``; ``0`` disables it.

    Returns
    -------
    Design
        ``law="structured"``, with ``structure``, ``parameter_names``, ``theta``,
        ``criterion``, ``cost``, the ``certificate`` (and its flat ``stationarity``,
        ``hessian_eigenvalues``, ``second_order``), ``optimal``, ``suboptimality``,
        ``global_check`` (``k = 2``), ``stabilization``, ``history`` (one
        :class:`~mancal.laws.results.IterationRecord` per Newton iteration) and ``time_s``
        (start, scaling, stabilization and optimization; not the certificate). ``converged``
        is the optimizer's stopping rule confirmed by the certificate's stationarity.

    Raises
    ------
    ArgumentError
        Bad arguments (shapes, criterion, method, structure, ``tol`` outside ``(0, 1)``),
        naming them.
    StructuredDesignError
        No stabilizing gain in the structure was found, or the optimizer ended at a gain that
        is not stabilizing (never returned as a solution).

    Examples
    --------
    >>> import mancal
    >>> r = design_structured(mancal.load_system("academic"), "pd2p")
    >>> r.parameters == {"p": r.p, "d": r.d}, r.converged, r.optimal, r.second_order
    (True, True, True, True)
    >>> r.theta.round(4).tolist(), r.parameter_names
    ([-3.6959, -4.3791], ('p', 'd'))
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    tol, max_iter = _check_options(criterion, method, tol, max_iter)
    st = resolve_structure(structure, m, n)
    x0v = None if x0 is None else check_x0(x0, n)
    Wm = criterion_weight(criterion, n, x0v, W)
    t_start = time.perf_counter()  # includes the default LQR start, as the fixed points' times do
    start = _initial_point(st, init, A, B, Q, R)
    prob = _scaled_problem(A, B, Q, R, Wm, st, criterion)
    theta_s, stab_info = _stabilization_phase(prob, prob.scaling.to_scaled(start.theta))
    sol = _solve_phase(prob, theta_s, method, tol, max_iter)
    elapsed = time.perf_counter() - t_start
    theta, F = _check_stabilizing(prob, sol, A, B)

    ge = evaluate_gain((A, B, Q, R), F, x0v)
    verdict, certified = _certified_fields(prob, sol.theta, ge.P, ge.cost_x0, global_check_grid, sol.converged, tol)
    sc = prob.scaling
    return Design(
        law="structured", F=F, cost_trace=ge.cost_trace, cost_x0=ge.cost_x0, x0=x0v,
        eigenvalues=ge.eigenvalues, iterations=int(sol.iterations), converged=verdict.converged, stabilizing=True,
        history=tuple(sol.history), message=_design_message(sol, verdict, criterion, start.text,
                                                              bool(stab_info["needed"]), tol), method=sol.method,
        system=str(getattr(system, "name", "")), P=ge.P, structure=st.name, parameter_names=st.parameter_names,
        theta=theta, criterion=criterion, **certified, stabilization=stab_info, projection_residual=start.residual,
        time_s=float(elapsed), scaling={"omega0": sc.omega0, "sigma_u": sc.sigma_u, "state_scale": sc.S.tolist()},
    )


def attach_certificate(design: Design, system, structure: "str | GainStructure", criterion: str, *,
                       W=None, global_check_grid: int | None = None) -> Design:
    """A design of another method (a fixed point), with the certificate of the structured NLPs.

    The gain is projected onto ``structure`` (it lies in it for the fixed points) and
    certified for ``criterion`` exactly as :func:`design_structured` certifies its own
    results, so that ``optimal`` and ``suboptimality`` mean the same for every method. A
    non-stabilizing gain gets ``optimal=False`` and no certificate.

    Parameters
    ----------
    design : Design
        The design to certify (its gain ``F``, shape (m, n), and ``x0``).
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    structure : str or GainStructure
        The structure to certify the gain in: a preset name, a file or a structure
        (:func:`mancal.laws.structure.resolve_structure`).
    criterion : {"trace", "x0", "lambda_max"}
        ``x0`` uses ``design.x0``.
    W : array_like, shape (n, n), optional
        Weight of ``trace`` (default ``I/n``).
    global_check_grid : int, optional
        As in :func:`design_structured`.

    Returns
    -------
    Design
        ``design`` with ``structure``, ``parameter_names``, ``theta``, ``criterion``, ``cost``,
        ``certificate``, ``global_check``, ``optimal``, ``suboptimality`` set and the verdict
        prepended to its ``message``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.laws.pd2p import pd2p
    >>> system = mancal.load_system("academic")
    >>> r = attach_certificate(pd2p(system), system, "pd2p", "trace")
    >>> r.optimal, r.stationarity < 1e-6, r.global_check.is_global
    (True, True, True)
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    if criterion not in CRITERIA:
        raise ArgumentError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    st = resolve_structure(structure, m, n)
    proj = st.project(design.F)
    in_structure = proj.relative_residual <= 1e-12
    theta = proj.theta if in_structure else None
    if in_structure and design.structure == st.name and design.theta is not None:
        theta = design.theta  # the method's own parameters: exact, where the projection rounds
    fields: dict[str, Any] = {"structure": st.name, "parameter_names": st.parameter_names,
                              "theta": theta, "criterion": criterion}
    if not design.stabilizing or not in_structure:
        return replace(design, optimal=False, **fields)
    Wm = criterion_weight(criterion, n, design.x0, W)
    prob = _scaled_problem(A, B, Q, R, Wm, st, criterion)
    theta_s = prob.scaling.to_scaled(theta)
    if not prob.model.evaluate(theta_s, 0).stable:  # stable by eigenvalues but without a margin
        return replace(design, optimal=False, **fields)
    verdict, certified = _certified_fields(prob, theta_s, design.P, design.cost_x0, global_check_grid,
                                           design.converged)
    head = _attached_text(verdict)
    cert = verdict.certificate
    tail = (f"certificate ({criterion}): relative stationarity {cert.stationarity:.2e}, reduced Hessian "
            f"{'positive definite' if cert.positive_definite else 'NOT positive definite'}")
    message = "; ".join([head + ": " + design.message if design.message else head, tail, *verdict.notes])
    return replace(design, message=message, **certified, **fields)
