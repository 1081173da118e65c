"""Structured optimal state feedback: any linear gain structure, three criteria, certified.

:func:`design_structured` is the one entry point. It

1. resolves the structure (:mod:`mancal.design.structure`) and the criterion's weight ``W``:
   ``trace`` minimizes ``tr(P W)`` (default ``W = I/n``, the thesis's Case II ``tr(P)/n``),
   ``x0`` minimizes ``x0' P x0`` (``W = x0 x0'``, Case I), ``lambda_max`` minimizes the
   largest eigenvalue of ``P`` (the worst ``x0`` on the unit sphere);
2. projects the initial gain (default: the LQR gain) onto the structure by least squares;
3. rescales the problem (:func:`mancal.nlp.lqcost.scale_problem`: time by ``omega0``, velocities
   by ``omega0``, inputs to ``||B~|| = 1``, normalized parameters);
4. if the start does not stabilize, finds a stabilizing gain *inside the structure*
   (:func:`mancal.nlp.reduced_space.stabilize`), or raises :class:`StructuredDesignError`;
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
   structures a global grid check.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError

from mancal.nlp.certificate import Certificate, GlobalCheck, certify, global_check, relative_stationarity
from mancal.design.cost import check_x0, evaluate_gain, system_matrices
from mancal.nlp.lambda_max import LambdaMaxCost
from mancal.nlp.lqcost import TraceCost, scale_problem
from mancal.design.lqr import lqr_gain
from mancal.linalg.lyapunov import check_matrix, is_hurwitz
from mancal.design.results import _num, core_dict
from mancal.nlp.full_space import solve_full_space
from mancal.nlp.reduced_space import newton, stabilize
from mancal.design.structure import GainStructure, resolve_structure

__all__ = ["StructuredDesign", "StructuredDesignError", "design_structured", "CRITERIA", "METHODS"]

CRITERIA = ("trace", "x0", "lambda_max")
POLISH_ITERATIONS = 5
# A returned gain must be stabilizing with a margin that survives rounding: its spectral
# abscissa (in the scaled time unit, 1/omega0) must be below -MIN_MARGIN.
MIN_MARGIN = 1e-8
METHODS = ("nlp-reduced", "nlp")


class StructuredDesignError(NumericalError):
    """No stabilizing structured gain could be produced (the message says why)."""


@dataclass(frozen=True)
class StructuredDesign:
    """A certified structured gain ``u = F x``.

    Attributes
    ----------
    law : str
        ``"structured"``.
    structure : str
        Name of the structure (preset or file).
    parameter_names : tuple of str
    F : ndarray, shape (m, n)
    theta : ndarray, shape (k,)
        ``F = F0 + sum_k theta_k E_k`` (physical units).
    criterion : str
        ``"trace"``, ``"x0"`` or ``"lambda_max"``.
    method : str
        ``"nlp-reduced"`` or ``"nlp"`` -- the method that produced the gain.
    cost_trace : float
        ``tr(P)/n`` (always).
    cost_x0 : float or None
        ``x0' P x0`` when ``x0`` was given.
    cost_lambda_max : float or None
        ``lambda_max(P)`` for the ``lambda_max`` criterion.
    cost : float
        The criterion's value (``tr(P W)``, ``x0'Px0`` or ``lambda_max(P)``).
    x0 : ndarray or None
    eigenvalues : ndarray of complex, shape (n,)
        Of ``A + B F``.
    iterations : int
        Iterations of the optimization phase (Newton or IPOPT).
    converged : bool
        The optimizer met its stopping rule and the relative stationarity is ``<= tol``.
    stabilizing : bool
        Always True for a returned design (checked by the eigenvalues).
    gradient : ndarray, shape (k,)
        Projected gradient ``<dJ/dF, E_k>`` of the criterion.
    gradient_norm : float
    stationarity : float
        ``||grad J|| ||theta|| / J``.
    hessian_eigenvalues : ndarray, shape (k,)
        Of the reduced Hessian (physical units); all positive = strict local minimum.
    second_order : bool
        Reduced Hessian positive definite (second-order sufficient condition, with zero
        gradient).
    spectral_abscissa : float
        ``max Re eig(A + B F)`` (1/s).
    time_s : float
        Wall time of the start (LQR gain when ``init`` is None), scaling, stabilization and
        optimization; not the certificate or the global check.
    projection_residual : float or None
        Frobenius residual of projecting a full ``init`` gain onto the structure.
    stabilization : dict
        ``needed``, ``success``, ``iterations``, ``shifts``, ``message``.
    global_check : GlobalCheck or None
        Two-parameter structures only.
    history : tuple of dict
        Per optimization iteration (Newton: ``J``, ``gradient_norm``, ``stationarity``, ``step``).
    message : str
    system : str
    P : ndarray, shape (n, n)
    scaling : dict
        ``omega0``, ``sigma_u``, ``state_scale`` used internally.
    """

    law: str
    structure: str
    parameter_names: tuple
    F: np.ndarray = field(repr=False)
    theta: np.ndarray
    criterion: str
    method: str
    cost_trace: float
    cost_x0: float | None
    cost_lambda_max: float | None
    cost: float
    x0: np.ndarray | None = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    iterations: int
    converged: bool
    stabilizing: bool
    gradient: np.ndarray = field(repr=False)
    gradient_norm: float
    stationarity: float
    hessian_eigenvalues: np.ndarray
    second_order: bool
    spectral_abscissa: float
    time_s: float
    projection_residual: float | None
    stabilization: dict = field(repr=False)
    global_check: GlobalCheck | None = field(repr=False)
    history: tuple = field(repr=False)
    message: str
    system: str = ""
    P: np.ndarray | None = field(repr=False, default=None)
    scaling: dict = field(repr=False, default_factory=dict)

    @property
    def ok(self) -> bool:
        """Converged and stabilizing."""
        return bool(self.converged and self.stabilizing)

    def to_dict(self, history: bool = False) -> dict[str, Any]:
        """Plain-JSON form: the keys of :meth:`mancal.design.results.Design.to_dict` plus the NLP's."""
        out = core_dict(self)
        out.update({
            "structure": self.structure,
            "criterion": self.criterion,
            "parameters": dict(zip(self.parameter_names, map(float, self.theta))),
            "theta": [float(t) for t in self.theta],
            "cost": _num(self.cost),
            "gradient": [float(g) for g in self.gradient],
            "gradient_norm": _num(self.gradient_norm),
            "stationarity": _num(self.stationarity),
            "hessian_eigenvalues": [float(h) for h in self.hessian_eigenvalues],
            "second_order": bool(self.second_order),
            "spectral_abscissa": _num(self.spectral_abscissa),
            "time_s": float(self.time_s),
            "projection_residual": _num(self.projection_residual),
            "stabilization": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.stabilization.items()},
        })
        if self.cost_lambda_max is not None:
            out["cost_lambda_max"] = _num(self.cost_lambda_max)
        if self.structure == "pd2p":
            out["p"], out["d"] = float(self.theta[0]), float(self.theta[1])
        if self.global_check is not None:
            out["global_check"] = self.global_check.to_dict()
        if history:
            out["history"] = [dict(h) for h in self.history]
        return out


def _weight(criterion: str, n: int, x0v, W) -> np.ndarray:
    if criterion == "x0":
        if x0v is None:
            raise ArgumentError("criterion 'x0' needs an initial state x0")
        if W is not None:
            raise ArgumentError("give either x0 (criterion 'x0') or W (criterion 'trace'), not both")
        return np.outer(x0v, x0v)
    if criterion == "lambda_max":
        if W is not None:
            raise ArgumentError("W is used only by criterion 'trace'; lambda_max does not depend on it")
        return np.eye(n) / n
    if W is None:
        return np.eye(n) / n
    W = check_matrix(W, "W", (n, n))
    if not np.allclose(W, W.T, rtol=1e-12, atol=1e-14 * np.abs(W).max()):
        raise ArgumentError("W must be symmetric")
    lam = np.linalg.eigvalsh(0.5 * (W + W.T))
    if lam[-1] <= 0 or lam[0] < -1e-12 * lam[-1]:
        raise ArgumentError(f"W must be positive semidefinite and nonzero (eigenvalues {lam[0]:.3g} .. {lam[-1]:.3g})")
    return 0.5 * (W + W.T)


def _initial_theta(structure: GainStructure, init, A, B, Q, R) -> tuple[np.ndarray, float | None, str]:
    if init is None:
        F = lqr_gain(A, B, Q, R)[0]
        proj = structure.project(F)
        return proj.theta, proj.residual, "LQR gain projected onto the structure"
    arr = np.asarray(init, dtype=float) if not isinstance(init, np.ndarray) else init.astype(float)
    if arr.shape == (structure.k,):
        if not np.all(np.isfinite(arr)):
            raise ArgumentError("init must be finite")
        return arr.copy(), None, "given parameters"
    m, n = structure.shape
    F = check_matrix(arr, "init", (m, n)) if arr.ndim == 2 else None
    if F is None:
        raise ArgumentError(f"init must be a gain of shape {m}x{n} or {structure.k} structure parameters, got shape {arr.shape}")
    proj = structure.project(F)
    return proj.theta, proj.residual, "given gain projected onto the structure"


def design_structured(
    system,
    structure: "str | GainStructure",
    criterion: str = "trace",
    method: str = "nlp-reduced",
    x0=None,
    W=None,
    init=None,
    tol: float = 1e-10,
    max_iter: int = 200,
    global_check_grid: int | None = None,
) -> StructuredDesign:
    """Optimal gain within a linear structure, certified and guaranteed stabilizing.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
    structure : str or GainStructure
        Preset (``full``, ``decentralized``, ``pd2p``, ``diagonal-blocks[:b]``), a
        ``.json``/``.npy``/``.csv`` file (see :func:`mancal.design.structure.load_structure`), or a
        :class:`mancal.design.structure.GainStructure`.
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
        Relative stationarity ``||grad J|| ||theta|| / J`` to reach.
    max_iter : int
        Newton iterations (``nlp-reduced``); IPOPT gets ``5 * max_iter``.
    global_check_grid : int, optional
        Points per axis of the global check (two-parameter structures only); default 121
        for ``k = 2``; ``0`` disables it.

    Returns
    -------
    StructuredDesign

    Raises
    ------
    ValueError
        Bad arguments (shapes, criterion, method, structure), naming them.
    StructuredDesignError
        No stabilizing gain in the structure was found, or the optimizer ended at a gain that
        is not stabilizing (never returned as a solution).
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    if criterion not in CRITERIA:
        raise ArgumentError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if method not in METHODS:
        raise ArgumentError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ArgumentError(f"tol must be a positive number, got {tol!r}")
    if int(max_iter) < 1:
        raise ArgumentError(f"max_iter must be a positive integer, got {max_iter!r}")
    st = resolve_structure(structure, m, n)
    x0v = None if x0 is None else check_x0(x0, n)
    Wm = _weight(criterion, n, x0v, W)
    t_start = time.perf_counter()  # includes the default LQR start, as the fixed points' times do
    theta0, residual, init_text = _initial_theta(st, init, A, B, Q, R)
    sp, sc = scale_problem(A, B, Q, R, Wm, st.basis, st.offset)
    D = 1.0 / sc.S  # scaled -> physical P, up to c_q
    th = sc.to_scaled(theta0)
    stab = stabilize(sp, th)
    if not stab.success:
        raise StructuredDesignError(
            f"structure {st.name!r}: {stab.message}; spectral abscissa {stab.abscissa * sc.omega0:.6g} 1/s "
            f"at theta = {np.array2string(sc.from_scaled(stab.theta), precision=6)}")
    stab_info = {"needed": bool(stab.shifts), "success": True, "iterations": stab.iterations,
                 "shifts": tuple(float(s * sc.omega0) for s in stab.shifts), "message": stab.message}
    th = stab.theta

    def measure(e):
        return relative_stationarity(sc, e)

    used = method
    notes = []
    if criterion == "lambda_max":
        model = LambdaMaxCost(sp, D)
    else:
        model = TraceCost(sp)
    history: tuple = ()
    if method == "nlp-reduced":
        r = newton(model, th, tol=tol, max_iter=int(max_iter), stationarity=measure)
        th_opt, iterations, converged, history = r.theta, r.iterations, r.converged, r.history
        notes.append(f"Newton: {r.message} after {r.iterations} iterations")
        if criterion == "lambda_max" and r.converged and model.multiplicity(r.evaluation) > 1:
            notes.append(f"the {model.multiplicity(r.evaluation)} largest eigenvalues of P coincide at the "
                         "solution and their mean is stationary with a positive definite Hessian: since the "
                         "mean is <= lambda_max with equality there, the point is a local minimum of lambda_max")
        if criterion == "lambda_max" and not r.converged:
            fr = solve_full_space(sp, th_opt, criterion="lambda_max", lambda_scale=D, max_iter=int(max_iter) * 5)
            notes.append("Newton did not converge (lambda_max is nonsmooth where the largest eigenvalues "
                         f"cross): re-solved by the full-space epigraph NLP ({fr.status}, "
                         f"{fr.iterations} iterations)")
            used = "nlp"
            th_opt, iterations = fr.theta, fr.iterations
            converged = fr.success
    else:
        fr = solve_full_space(sp, th, criterion="lambda_max" if criterion == "lambda_max" else "trace",
                              lambda_scale=D, max_iter=int(max_iter) * 5)
        th_opt, iterations, converged = fr.theta, fr.iterations, fr.success
        notes.append(f"IPOPT: {fr.status} after {fr.iterations} iterations "
                     f"({fr.n_variables} variables, {fr.n_constraints} constraints; "
                     f"certificate lambda_min/eps = {fr.margin_ratio:.3g})")
        e_ip = model.evaluate(th_opt, 1)
        if e_ip.stable:
            stat_ip = relative_stationarity(sc, e_ip)
            # The exact certificate decides: IPOPT may stop with e.g. "search direction too
            # small" at a point that is stationary to 1e-13.
            converged = bool(converged or stat_ip <= tol)
            if stat_ip > tol:
                # IPOPT's tolerances are absolute in its own scaling; on ill-conditioned problems
                # they stop short of the relative stationarity asked for. A few Newton steps of
                # the reduced problem from IPOPT's point (inside the quadratic convergence
                # region) finish the job; reported, never hidden, and discarded if they fail.
                r = newton(model, th_opt, tol=tol, max_iter=POLISH_ITERATIONS, stationarity=measure)
                if r.converged:
                    th_opt, history, converged = r.theta, r.history, True
                notes.append(f"IPOPT's relative stationarity {stat_ip:.2e} > tol: "
                             + (f"polished by {r.iterations} reduced Newton iteration(s) to {r.stationarity:.2e}"
                                if r.converged else f"{POLISH_ITERATIONS} reduced Newton iterations did not "
                                                    "reach it; IPOPT's point is kept"))
    elapsed = time.perf_counter() - t_start

    theta = sc.from_scaled(th_opt)
    F = st.gain(theta)
    AF = A + B @ F
    e_final = model.evaluate(th_opt, 0)
    if not (is_hurwitz(AF) and e_final.stable and e_final.abscissa < -MIN_MARGIN):
        hint = (" The x0 criterion with a rank-one W = x0 x0' can have no minimizer among stabilizing "
                "gains: the cost stays bounded while an eigenvalue whose mode x0 does not excite "
                "approaches the imaginary axis; use the trace criterion or a full-rank W."
                if criterion == "x0" else "")
        raise StructuredDesignError(
            f"the {used} optimizer ended at a gain with spectral abscissa "
            f"{np.linalg.eigvals(AF).real.max():.3g} 1/s: not stabilizing with a usable margin; no design "
            f"is returned.{hint}")
    cert: Certificate = certify(model, sc, th_opt)
    converged = bool(converged and cert.stationarity <= tol)
    if not converged and criterion == "x0":
        notes.append("with a rank-one W = x0 x0' the x0 criterion may have no minimizer (the cost can keep "
                     "decreasing toward infinite gains along directions that x0 does not excite); consider "
                     "the trace criterion or a full-rank W")
    if not cert.smooth:
        notes.append("the largest eigenvalue of P is multiple at the solution (a nonsmooth point): the "
                     "gradient reported is the minimal-norm subgradient, the Hessian that of the cluster mean")
    gc = None
    grid = 121 if global_check_grid is None else int(global_check_grid)
    if st.k == 2 and grid > 0:
        gc = global_check(sp, sc, th_opt, lambda_scale=D if criterion == "lambda_max" else None, grid=grid)
        notes.append(gc.message)
    ge = evaluate_gain((A, B, Q, R), F, x0v)
    P = ge.P
    cost_lmax = float(np.linalg.eigvalsh(P)[-1]) if criterion == "lambda_max" else None
    cost = {"trace": float(np.sum(P * Wm)), "x0": ge.cost_x0, "lambda_max": cost_lmax}[criterion]
    head = (f"{'converged' if converged else 'NOT converged'} ({used}, {criterion}) from the {init_text}"
            f"{' after a stabilization phase' if stab_info['needed'] else ''}; relative stationarity "
            f"{cert.stationarity:.2e}, reduced Hessian {'positive definite' if cert.positive_definite else 'NOT positive definite'}")
    return StructuredDesign(
        law="structured",
        structure=st.name,
        parameter_names=st.parameter_names,
        F=F,
        theta=theta,
        criterion=criterion,
        method=used,
        cost_trace=ge.cost_trace,
        cost_x0=ge.cost_x0,
        cost_lambda_max=cost_lmax,
        cost=cost,
        x0=x0v,
        eigenvalues=ge.eigenvalues,
        iterations=int(iterations),
        converged=converged,
        stabilizing=True,
        gradient=cert.gradient,
        gradient_norm=cert.gradient_norm,
        stationarity=cert.stationarity,
        hessian_eigenvalues=cert.hessian_eigenvalues,
        second_order=cert.positive_definite,
        spectral_abscissa=float(np.max(ge.eigenvalues.real)),
        time_s=float(elapsed),
        projection_residual=residual,
        stabilization=stab_info,
        global_check=gc,
        history=tuple(history),
        message="; ".join([head] + notes),
        system=str(getattr(system, "name", "")),
        P=P,
        scaling={"omega0": sc.omega0, "sigma_u": sc.sigma_u, "state_scale": sc.S.tolist()},
    )
