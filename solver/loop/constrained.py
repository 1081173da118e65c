"""The constrained LQR: a fixed-order controller minimizing the loop's LQ cost
subject to current, gap, sensitivity and parameter limits, solved with CasADi's IPOPT.

Problem
-------
For a controller structure ``K(theta) = K0 + sum_j theta_j E_j`` (:mod:`mancal.loop.augment`)
on the continuous augmented loop (``Acl = Abar + Bbar K Cbar``) or the sampled one
(``Phi = Abar + Bbar K Cbar``, :mod:`mancal.loop.sampled`)::

    minimize    J(theta) = tr(P W)          (trace / x0 criteria)   or  lambda_max(G' P G)
    subject to  rho(theta) c' P(theta)^-1 c <= z_max^2     for every limited output c
                |S_ii(w_k)|^2 <= S_max^2                 on a frequency grid w_k
                zeta(s_k) >= zeta_min, Re s_k <= -sigma_min  every closed-loop mode s_k
                lo <= theta <= hi

with ``P`` the cost's Lyapunov matrix (``Acl' P + P Acl + Qcl = 0``, or
``P = Phi' P Phi + Qcl``).

Why the output constraint is a guarantee (the invariant-ellipsoid argument)
---------------------------------------------------------------------------
Let the loop be stabilizing and ``P`` positive definite. On the continuous loop
``d/dt (x' P x) = x' (Acl' P + P Acl) x = -x' Qcl x <= 0`` because ``Qcl = Qbar + C'K'RKC`` is
positive semidefinite; on the sampled loop ``V(k+1) - V(k) = -(stage cost) <= 0``. So
``V = x' P x`` never increases and the set ``E_rho = {x : x' P x <= rho}`` is invariant. If
every initial state ``x0`` of the set ``X0`` has ``x0' P x0 <= rho`` (``rho = x0' P x0`` for
one point, the largest over the vertices of a box since ``V`` is convex, and
``lambda_max(G' P G)`` for an ellipsoid ``{G e : |e| <= 1}``), the whole trajectory stays in
``E_rho``. On ``E_rho``, by Cauchy-Schwarz in the ``P`` metric,
``|c' x| = |(P^-1/2 c)' (P^1/2 x)| <= sqrt(c' P^-1 c) sqrt(x' P x) <= sqrt(rho c' P^-1 c)``.
Hence ``rho c' P^-1 c <= z_max^2`` implies ``|c' x(t)| <= z_max`` for all ``t >= 0`` and all
``x0`` in ``X0``, on the LTI loop. QED.

For the sampled loop the discrete ``P`` bounds the state at the sampling instants. For the
coil currents the bound extends between samples: with the first-order amplifier of gain
``g`` and the command ``u_k`` held over ``[t_k, t_k + Ts)``,
``i(t) = e^{-w_a (t - t_k)} i_k + (1 - e^{-w_a (t - t_k)}) g u_k`` is a convex combination of
``i_k`` and ``g u_k``, so bounding both (the held command is a delay state, or with no delay
the controller's output ``v_k = (K Cbar x_k)_j``, linear in ``K``) bounds the current at all
times. Bearing displacements are bounded at the sampling instants only. The argument is for
the LTI loop: on the time-periodic and nonlinear models it is not a proof (simulate).

The bound is conservative: the ellipsoid ``E_rho`` contains every trajectory from ``X0`` and
``sqrt(rho c' P^-1 c)`` is the largest ``|c' x|`` on all of it.

On the time-periodic model
--------------------------
The LTI guarantee does not carry over to the ``2 w`` ripple of the control gain (``B(t)`` of
[5.4]): the prototype's filtered PD whose currents stay below 0.97 A on the LTI loop from the
thesis's ``x0`` reaches 1.70 A on the LTP model. :class:`PeriodicTrajectoryLimit` bounds the
sampled response of the LTP loop itself, ``x_{k+1} = F_k(theta) x_k`` with the exact
transition matrices of the plant with ``B(t)`` (:mod:`mancal.loop.periodic`), at every sample
of a horizon; since the amplifier is LTI on that model too, the convexity argument above
extends the current bound between samples. The rows are exact in ``theta`` (forward
sensitivities of the LTV recursion: ``d2x_{k+1} = F_k d2x_k + D_ki dx_kj + D_kj dx_ki``, plus
``D2_kij x_k`` for a nonaffine (block) map, its curvature through ``B_k d2K_ij C``,
:mod:`mancal.loop.ltv_step`). After the horizon there is no proof on
the LTP model (no invariant set of a periodic Lyapunov matrix is used): SPEC 9.3's "verify by
simulation" applies. The same rows on the nonlinear model (the model's network forces, the
sampled loop integrated by Lawson's RK4 around the LTI plant, :mod:`mancal.loop.nonlinear_loop`)
bound the discretized nonlinear response over their horizon, with exact derivatives of that
recursion; they are about ten times dearer per evaluation. :mod:`mancal.loop.spec` can also
tighten the LTP rows until the simulation on the nonlinear model keeps the limit
(``verify_model``): a check by simulation, not a proof.

Every ripple phase. A machine does not choose the ripple phase ``t0`` at which it starts:
on a :class:`mancal.loop.phase_grid.PeriodicPhaseGrid` the rows are the response from each of
``n`` start phases over the ripple period, each widened by half the grid spacing times its exact
derivative in ``t0`` (a first-order Lipschitz margin), so the limit holds at every phase up to
the second-order remainder, which the report re-checks on a grid four times finer
(``verified``). The rows of the time-varying models enter the problem by constraint
generation: those near binding (a phase grid's first phase at the start), then after each solve
any row over its limit with those near binding there, until none is; the reports and the
certificate use every row.

Modules: :mod:`mancal.loop.loop_derivatives` (``P`` and its derivatives),
:mod:`mancal.loop.requirements` (damping and decay rows from the eigenvalues),
:mod:`mancal.loop.output_limits` (ellipsoid limits, criterion, sensitivity),
:mod:`mancal.loop.trajectory_limits` (LTI samples and tail), :mod:`mancal.loop.periodic_limits`
(LTP and nonlinear rows), :mod:`mancal.loop.constrained_problem` (the NLP and its results);
this module holds the solve and re-exports them.

Derivatives
-----------
Exact first and second derivatives in ``theta``, from forward sensitivities of ``P``: with
``dA_i = Bbar E_i Cbar`` each ``dP_i`` solves one Lyapunov equation (continuous
``Acl' dP_i + dP_i Acl + dA_i' P + P dA_i + dQ_i = 0``; discrete
``dP_i = Phi' dP_i Phi + dA_i' P Phi + Phi' P dA_i + dQ_i``), and a second derivative is only
ever needed contracted with a fixed symmetric ``Y``: ``tr(d2P_ij Y) = tr(M_ij L_Y)`` where
``M_ij`` is the right-hand side of the ``d2P_ij`` equation (built from ``dP_i``, ``dP_j``,
``dA_i``, ``dA_j``) and ``L_Y`` the Gramian of ``Y`` (one solve). The rest is the product,
inverse and simple-eigenvalue rules. The sensitivity ``S = I + Ce (zI - Acl)^-1 Bbar K Ibar``
has ``dS = U E_j V`` and ``d2S = U (E_i X E_j + E_j X E_i) V`` with ``U = Ce R Bbar``,
``X = Cbar R Bbar``, ``V = Cbar R Bbar K Ibar + Ibar``, ``R = (zI - Acl)^-1``.

IPOPT receives the values, the gradient, the constraint Jacobian and the Hessian of the
Lagrangian through CasADi callbacks (``grad_f``, ``jac_g``, ``hess_lag``), all from these
formulas; the tests compare them with finite differences and with CasADi's own AD.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop import realistic_plant, pd2p, augment_plant
>>> from mancal.loop.constrained import LoopDerivatives
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> par = pd2p(4, 4, tau=1e-4)
>>> aug = augment_plant(plant, par.nk)
>>> ev = LoopDerivatives(aug, par, [-11155.7, -21.733])
>>> ev.P.shape, len(ev.dP)
((20, 20), 2)
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, Sequence, cast

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.loop.command_output import output_at
from mancal.loop.constrained_problem import (ConstrainedDesign, ConstrainedProblem, ConstraintReport,
                                             casadi_callback_class, physical_value)
from mancal.loop.loop_derivatives import LoopDerivatives
from mancal.loop.output_limits import (InitialSet, OutputLimit, SensitivityLimit, criterion_value, output_constraint,
                                       sensitivity_constraint)
from mancal.loop.periodic_limits import PeriodicTrajectoryLimit, periodic_trajectory_constraint
from mancal.loop.requirements import ModalRequirement, attained, requirement_spectra
from mancal.loop.sampled import DiscreteAugmented
from mancal.loop.sensitivity import sensor_sensitivity_peaks
from mancal.loop.trajectory_limits import TrajectoryLimit, trajectory_constraint, verify_continuous

__all__ = ["LoopDerivatives", "InitialSet", "OutputLimit", "SensitivityLimit", "ConstraintReport",
           "ConstrainedDesign", "design_constrained", "output_constraint", "sensitivity_constraint",
           "criterion_value", "PeriodicTrajectoryLimit", "periodic_trajectory_constraint", "TrajectoryLimit",
           "trajectory_constraint", "ModalRequirement"]


def _bounds(par: ControllerParametrization, bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    p = par.size
    lo, hi = np.full(p, -np.inf), np.full(p, np.inf)
    if bounds is None:
        return lo, hi
    if isinstance(bounds, dict):
        for name, (a, b) in bounds.items():
            if name not in par.names:
                raise ArgumentError(f"bound on unknown parameter {name!r} (parameters: {', '.join(par.names)})")
            j = par.names.index(name)
            lo[j] = -np.inf if a is None else float(a)
            hi[j] = np.inf if b is None else float(b)
    else:
        lo_, hi_ = bounds
        lo, hi = np.asarray(lo_, dtype=float).reshape(p), np.asarray(hi_, dtype=float).reshape(p)
    if np.any(lo > hi):
        j = int(np.flatnonzero(lo > hi)[0])
        raise ArgumentError(f"bounds on {par.names[j]} are empty: [{lo[j]:g}, {hi[j]:g}]")
    return lo, hi


def design_constrained(loop: AugmentedPlant | DiscreteAugmented, par: ControllerParametrization, theta0: Any, *,
                       criterion: str = "x0", W: Any = None, G: Any = None,
                       outputs: Sequence[OutputLimit] = (), trajectories: Sequence[TrajectoryLimit] = (),
                       periodic: Sequence[PeriodicTrajectoryLimit] = (),
                       sensitivity: SensitivityLimit | None = None, bounds: Any = None,
                       requirements: Sequence[ModalRequirement] = (), tol: float = 1e-9, max_iter: int = 300,
                       refine_rounds: int = 8,
                       verify_points: int = 4000) -> ConstrainedDesign:
    """Minimize the loop's criterion over ``theta`` subject to the given limits (IPOPT via CasADi).

    Parameters
    ----------
    loop : AugmentedPlant or DiscreteAugmented
    par : ControllerParametrization
        Continuous for ``AugmentedPlant``; discrete (e.g.
        :func:`mancal.loop.sampled.discretize_parametrization`) for ``DiscreteAugmented``.
    theta0 : array_like, shape (p,)
        A stabilizing start (it need not satisfy the limits).
    criterion : {"x0", "trace", "lambda_max"}
        ``tr(P W)`` for ``x0`` and ``trace``; ``lambda_max(G' P G)``.
    W, G : ndarray
    outputs : sequence of OutputLimit
        Invariant-ellipsoid limits (SPEC 9.3).
    trajectories : sequence of TrajectoryLimit
        Sampled-response limits with the ellipsoid tail. On a continuous loop a limit whose
        response the re-check on an 8 times finer grid finds over the limit between the
        grid's points is solved again on a grid of half the step (6 times at most).
    periodic : sequence of PeriodicTrajectoryLimit
        Sampled-response limits on the time-periodic model over a horizon (a sampled loop;
        no tail: verify by simulation).
    sensitivity : SensitivityLimit, optional
        Per-channel peak on a frequency grid; after each solve the peaks are re-checked on a
        fine grid with refinement, and a channel's peak frequency above the limit joins the grid
        (``refine_rounds`` times at most).
    bounds : dict name -> (lo, hi) or (lo array, hi array), optional
    requirements : sequence of ModalRequirement
        A minimum damping ratio or decay rate of every closed-loop mode
        (:mod:`mancal.loop.requirements`; on a sampled loop of ``s = log(z) / Ts``). Their
        reports give the attained minimum, the margin to the limit and the multiplier; the
        certificate lists them under ``requirements``.
    tol, max_iter : IPOPT's tolerance and iteration limit.

    Returns
    -------
    ConstrainedDesign

    Raises
    ------
    ArgumentError
        ``theta0`` does not stabilize the loop, or an argument is malformed.
    NumericalError
        The limits cannot be met from this start (the message names the most violated
        constraint), or IPOPT ended at a non-stabilizing point.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import design_constrained, TrajectoryLimit
    >>> aug = augment([[1.0, 0.0], [1.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], nk=0, Q=np.eye(2), R=[[1.0]])
    >>> x0 = np.array([1.0, 0.0])
    >>> free = design_constrained(aug, decentralized_p(1, 1), [-3.0], W=np.outer(x0, x0))
    >>> u = TrajectoryLimit("u", np.zeros(2), 2.5, x0[None], 200, step=0.02, dc=np.array([[1.0, 0.0]]))
    >>> lim = design_constrained(aug, decentralized_p(1, 1), [-3.0], W=np.outer(x0, x0), trajectories=[u])
    >>> bool(abs(free.theta[0]) > 2.5), round(float(lim.theta[0]), 4), lim.constraints[0].active
    (True, -2.5, True)
    """
    t_start = time.perf_counter()
    periodic = list(periodic)
    theta0, W, G, ev0, J0, d, lo, hi = _start(loop, par, theta0, criterion, W, G, bounds, periodic)
    sens = sensitivity
    xi0 = theta0 / d
    lam0 = None
    rounds = screens = halvings = 0
    total_iter = 0
    opts = {"ipopt.tol": tol, "ipopt.max_iter": max_iter}
    used, _ = _screen_rows(ev0, periodic, None)
    while True:
        prob = ConstrainedProblem(loop, par, criterion, W, G, outputs, trajectories, sens, d, J0, used,
                                  requirements)
        xi, lam_g, lam_x, stats = _solve_ipopt(prob, xi0, lo / d, hi / d, lam0, opts)
        total_iter += int(stats.get("iter_count", 0))
        # the rows change in either step below: restart the multipliers but keep the (stabilizing) point
        wider = None
        if sens is not None and rounds < refine_rounds:
            wider = _refined_sensitivity(loop, par, d * xi, sens, verify_points)
        used, more = _screen_rows_at(loop, par, d * xi, periodic, used) if screens < 8 else (used, False)
        finer = _refined_trajectories(loop, par, d * xi, trajectories) if halvings < 6 else None
        if wider is None and not more and finer is None:
            break
        sens, xi0, lam0 = (wider or sens), xi, None
        trajectories = finer or trajectories
        rounds, screens, halvings = rounds + (wider is not None), screens + more, halvings + (finer is not None)
    full = ConstrainedProblem(loop, par, criterion, W, G, outputs, trajectories, sens, d, J0, periodic, requirements)
    return _finish(loop, par, d * xi, J0, full, _expand(prob, full, lam_g), lam_x, lo, hi, d,
                   str(stats.get("return_status", "")), total_iter, time.perf_counter() - t_start, sens,
                   verify_points)


def _start(loop: Any, par: ControllerParametrization, theta0: Any, criterion: str, W: Any, G: Any,
           bounds: Any, periodic: Sequence[PeriodicTrajectoryLimit]) -> tuple:
    """The checked start of :func:`design_constrained`: ``theta0``, ``W``, ``G``, the loop at
    ``theta0``, the criterion there, the scaling ``d`` and the bounds (the periodic limits
    checked against the loop on the way)."""
    theta0 = np.asarray(theta0, dtype=float).reshape(-1)
    if theta0.shape != (par.size,):
        raise ArgumentError(f"theta0 must have {par.size} entries ({', '.join(par.names)}), got {theta0.size}")
    W = None if W is None else np.asarray(W, dtype=float)
    G = None if G is None else np.asarray(G, dtype=float)
    _check_periodic(loop, par, periodic)
    try:
        ev0 = LoopDerivatives(loop, par, theta0)
    except NumericalError as exc:
        raise ArgumentError(f"the initial parameters do not stabilize the loop: {exc}") from None
    J0 = criterion_value(ev0, criterion, W, G, hessian=False)[0]
    if not (math.isfinite(J0) and J0 > 0):
        raise NumericalError(f"the criterion at the start is {J0!r}; it must be finite and > 0")
    d = np.where(theta0 != 0.0, np.abs(theta0), 1.0)
    lo, hi = _bounds(par, bounds)
    # a start from an earlier optimum on a bound may sit a rounding outside it: clip that
    slack = 1e-9 * np.maximum(1.0, np.abs(theta0))
    theta0 = np.where((theta0 < lo) & (theta0 >= lo - slack), lo, theta0)
    theta0 = np.where((theta0 > hi) & (theta0 <= hi + slack), hi, theta0)
    if np.any((theta0 < lo) | (theta0 > hi)):
        j = int(np.flatnonzero((theta0 < lo) | (theta0 > hi))[0])
        raise ArgumentError(f"theta0 {par.names[j]} = {theta0[j]:g} is outside its bounds [{lo[j]:g}, {hi[j]:g}]")
    return theta0, W, G, ev0, J0, d, lo, hi


def _screen_rows_at(loop: Any, par: ControllerParametrization, theta: np.ndarray,
                    periodic: Sequence[PeriodicTrajectoryLimit], used: Any) -> tuple[Any, bool]:
    """:func:`_screen_rows` at ``theta`` after a solve; a point whose loop cannot be evaluated
    keeps the rows it had."""
    if not periodic:
        return used, False
    try:
        return _screen_rows(LoopDerivatives(loop, par, theta), periodic, used)
    except NumericalError:
        return used, False


def _screen_rows(ev: LoopDerivatives, periodic: Sequence[PeriodicTrajectoryLimit],
                 used: Sequence[PeriodicTrajectoryLimit] | None,
                 keep: float = 0.5) -> tuple[list[PeriodicTrajectoryLimit], bool]:
    """The limits on the time-varying models with only the rows that can bind in the problem:
    those at ``keep`` of their limit or more at this point, with the rows kept before.
    Returns them and whether some row left out is over its limit here (then the problem is
    solved again with it). The reports and the certificate use every row (constraint
    generation: the rows left out are checked, not assumed)."""
    out, more = [], False
    cache: dict = {}                    # the limits of one model share its response at this point
    for a, lim in enumerate(periodic):
        v = np.abs(periodic_trajectory_constraint(ev, replace(lim, rows_used=None), hessian=False, cache=cache)[0])
        old = np.zeros(0, dtype=int) if used is None or used[a].rows_used is None else used[a].rows_used
        miss = np.setdiff1d(np.flatnonzero(v > 1.0 + 1e-7), old)
        more = more or (used is not None and miss.size > 0)
        cand = v >= keep
        first = getattr(lim.model, "first_phase_rows", None)
        if used is None and first is not None:
            # a phase grid starts from its first phase only (the rows of t0 = 0: a design close to
            # the one without the grid, from which the other phases' rows are added as they bind;
            # from far away the grid's margin rows lead IPOPT astray)
            cand &= np.tile(first(), lim.points.shape[0])
        idx = np.union1d(old, np.flatnonzero(cand))
        if idx.size == 0:
            idx = np.array([int(np.argmax(v))])
        out.append(replace(lim, rows_used=idx.astype(int)))
    return out, more


def _expand(prob: ConstrainedProblem, full: ConstrainedProblem, lam_g: np.ndarray) -> np.ndarray:
    """The multipliers of ``prob``'s rows placed on the rows of ``full`` (the same limits with
    every row): zero on the rows left out of the problem."""
    out = np.zeros(full.ng)
    r_red, r_full = np.arange(prob.ng), np.arange(full.ng)
    for (_, rs, _, _, lim), (_, fs, _, _, _) in zip(prob.groups(), full.groups()):
        dst = r_full[fs]
        if getattr(lim, "rows_used", None) is not None:
            dst = dst[lim.rows_used]
        out[dst] = lam_g[r_red[rs]]
    return out


def _check_periodic(loop: Any, par: ControllerParametrization, periodic: Sequence[PeriodicTrajectoryLimit]) -> None:
    """Refuse limits on the time-periodic loop that do not fit the sampled loop."""
    for lim in periodic:
        if not isinstance(loop, DiscreteAugmented):
            raise ArgumentError(f"{lim.name}: a limit on the time-periodic sampled loop needs a sampled loop "
                                "(DiscreteAugmented)")
        if lim.model.nbar != loop.Abar.shape[0] or lim.model.nk != par.nk:
            raise ArgumentError(f"{lim.name}: its periodic loop has {lim.model.nbar} states, the loop "
                                f"{loop.Abar.shape[0]}")


def _solve_ipopt(prob: ConstrainedProblem, xi0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lam0: Any,
                 extra: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """One IPOPT solve of the scaled problem from ``xi0``: ``(xi, lam_g, lam_x, stats)``."""
    import casadi as ca

    CB = casadi_callback_class()
    p, ng = prob.d.size, prob.ng

    def fg(x):
        f, g, _, _ = prob.rows(x.ravel())
        return [np.array([[f]]), g.reshape(-1, 1)]

    def fg_jac(x):
        _, _, gf, jg = prob.rows(np.asarray(x).ravel())
        return [gf.reshape(1, -1), jg]

    def grad_f(x, _p):
        f, _, gf, _ = prob.rows(x.ravel())
        return [np.array([[f]]), gf.reshape(-1, 1)]

    def jac_g(x, _p):
        _, g, _, jg = prob.rows(x.ravel())
        return [g.reshape(-1, 1), jg]

    def hess_l(x, _p, lf, lg):
        return [np.triu(prob.hessian(x.ravel(), float(np.asarray(lf).item()), np.asarray(lg).ravel()))]

    cb_fg = CB("mancal_fg", fg, [(p, 1)], [(1, 1), (ng, 1)], jac=fg_jac)
    cb_gf = CB("mancal_grad_f", grad_f, [(p, 1), (0, 1)], [(1, 1), (p, 1)])
    cb_jg = CB("mancal_jac_g", jac_g, [(p, 1), (0, 1)], [(ng, 1), (ng, p)])
    cb_hl = CB("mancal_hess_l", hess_l, [(p, 1), (0, 1), (1, 1), (ng, 1)], [(p, p)],
               sparsity_out=[ca.Sparsity.upper(p)])
    x = ca.MX.sym("xi", p)
    out = cb_fg(x)
    opts = {"grad_f": cb_gf, "jac_g": cb_jg, "hess_lag": cb_hl, "print_time": False, "calc_lam_p": False,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive",
            "ipopt.constr_viol_tol": 1e-9, "ipopt.acceptable_iter": 0,
            # IPOPT's line search tries points where the LTP rows are NaN and backtracks: not news
            "show_eval_warnings": False, **extra}
    if lam0 is not None:
        opts["ipopt.warm_start_init_point"] = "yes"
    solver = ca.nlpsol("mancal_constrained", "ipopt", {"x": x, "f": out[0], "g": out[1]}, opts)
    glo, ghi = prob.bounds()
    args = dict(x0=xi0, lbx=lbx, ubx=ubx, lbg=glo, ubg=ghi)
    if lam0 is not None and lam0[0].size == ng:
        args.update(lam_x0=lam0[1], lam_g0=lam0[0])
    sol = solver(**args)
    return (np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel(),
            solver.stats())


def _refined_sensitivity(loop: Any, par: ControllerParametrization, theta: np.ndarray, sens: SensitivityLimit,
                         verify_points: int) -> SensitivityLimit | None:
    """The grid with the frequencies where the fine-grid peaks exceed the limit, or ``None``
    when none does (or the check cannot be made)."""
    try:
        pk = _certified_peaks(loop, par, theta, sens.Ts, verify_points)
    except (NumericalError, np.linalg.LinAlgError):
        return None
    over = [(v, f) for v, f in zip(pk.peaks, pk.peak_hz) if v > sens.peak * (1 + 1e-6)]
    if sens.mimo is not None and pk.mimo_peak > sens.mimo * (1 + 1e-6):
        over.append((pk.mimo_peak, pk.mimo_peak_hz))
    bad = [2 * math.pi * f * r for _, f in over for r in (0.99, 0.998, 1.0, 1.002, 1.01)]
    if not bad:
        return None
    return replace(sens, omega=np.unique(np.r_[sens.omega, bad]))


def _refined_trajectories(loop: Any, par: ControllerParametrization, theta: np.ndarray,
                          trajectories: Sequence[TrajectoryLimit]) -> list[TrajectoryLimit] | None:
    """The limits of a continuous loop with the time grid halved where the finer re-check
    (:func:`mancal.loop.trajectory_limits.verify_continuous`) finds the response over the limit
    between the grid's points while the grid's rows hold, or ``None`` when none is (or the loop
    is sampled). The peak
    between points of a grid ``h`` is off the sampled one by ``O(h^2)``: a few halvings close it."""
    if not any(t.step is not None for t in trajectories):
        return None
    try:
        ev = LoopDerivatives(loop, par, theta)
    except NumericalError:
        return None
    out, changed = [], False
    for t in trajectories:
        # only a limit its grid rows keep: one they break is infeasible here, not under-resolved
        if (t.step is not None and verify_continuous(ev, t, theta) > t.limit * (1 + 1e-6)
                and float(np.max(np.abs(trajectory_constraint(ev, t, hessian=False)[0]))) <= 1 + 1e-6):
            t, changed = replace(t, step=t.step / 2.0, steps=2 * t.steps), True
        out.append(t)
    return out if changed else None


def _certified_peaks(loop: Any, par: ControllerParametrization, theta: np.ndarray, Ts: float | None,
                     points: int) -> Any:
    """The sensitivity peaks at the sensor point, certified by the Hamiltonian iteration
    (:func:`mancal.loop.sensitivity.hinf_peak`: a sharp peak between grid points is found), or
    on the refined grid where that iteration does not converge."""
    K = par.K(theta)
    try:
        return sensor_sensitivity_peaks(loop, K, Ts=Ts, points=points, method="hamiltonian")
    except NumericalError:
        return sensor_sensitivity_peaks(loop, K, Ts=Ts, points=points)


_HOLDS = {"ellipsoid": ("lti", "all phases (time-invariant model), all time (invariant ellipsoid)"),
          "trajectory": ("lti", "all phases (time-invariant model), all time (samples + ellipsoid tail)"),
          "frequency-grid": ("lti", ""), "frequency-grid-mimo": ("lti", "")}


def _verified(loop: Any, par: ControllerParametrization, ev: LoopDerivatives, name: str, method: str, lim: Any,
              theta: np.ndarray, sens: SensitivityLimit | None, verify_points: int,
              cache: dict | None = None) -> float | None:
    """The independent re-check of a constraint group after the solve, when there is one
    (``cache`` keeps the certified sensitivity peaks between the groups of one point)."""
    if method in ("frequency-grid", "frequency-grid-mimo"):
        cache = {} if cache is None else cache
        if "peaks" not in cache:
            cache["peaks"] = _certified_peaks(loop, par, theta, cast(Any, sens).Ts, verify_points)
        pk = cache["peaks"]
        return float(pk.mimo_peak if method == "frequency-grid-mimo" else pk.peaks[int(name.rsplit(" ", 1)[1]) - 1])
    if method == "trajectory" and lim.step is not None:
        return verify_continuous(ev, lim, theta)
    if method == "ltp-phase-grid":
        c = output_at(lim, ev)[0]
        return float(np.max(lim.model.peaks(par, theta, lim.points, c)))
    return None


def _group_reports(loop, par, ev, prob, g, lam_g, J0, theta, sens, verify_points) -> list[ConstraintReport]:
    """One report per named constraint group (value, limit, multiplier, re-check, where it holds)."""
    glo, ghi = prob.bounds()
    reports = []
    cache: dict = {}
    for name, rows, kind, method, lim in prob.groups():
        gv = g[rows]
        if method == "eigenvalue":
            reports.append(_requirement_report(lim, ev, gv, ghi[rows], lam_g[rows], J0))
            continue
        value = physical_value(kind, method, lim, gv)
        limit = float(lim.peak if method == "frequency-grid" else lim.mimo if method == "frequency-grid-mimo"
                      else lim.limit)
        mult = float(np.sum(np.abs(lam_g[rows]))) * J0
        at = float(np.max(np.maximum(gv - ghi[rows], glo[rows] - gv))) > -1e-5 if gv.size else False
        verified = _verified(loop, par, ev, name, method, lim, theta, sens, verify_points, cache)
        shown = value if verified is None else max(value, verified)
        model, phases = _HOLDS.get(method) or (lim.model_name, lim.phases)
        reports.append(ConstraintReport(name=name, value=value, limit=limit,
                                        satisfied=bool(shown <= limit * (1 + 1e-6)),
                                        active=bool(at and mult > 1e-9 * J0), multiplier=mult, kind=kind,
                                        method=method, verified=verified, model=model, phases=phases,
                                        unit=str(getattr(lim, "unit", ""))))
    return reports


def _requirement_report(req: ModalRequirement, ev: LoopDerivatives, gv: np.ndarray, ghi: np.ndarray,
                        lam: np.ndarray, J0: float) -> ConstraintReport:
    """The report of a modal requirement: the attained minimum against its (lower) limit, the
    multiplier of its rows in units of the cost, active when a row is at its bound with a
    positive multiplier."""
    value, _ = attained(req, requirement_spectra(ev, req))
    mult = float(np.sum(np.abs(lam))) * J0
    at = bool(gv.size and float(np.max(gv - ghi)) > -1e-5)
    return ConstraintReport(name=req.name, value=value, limit=req.limit,
                            satisfied=bool(value >= req.limit * (1 - 1e-6)), active=bool(at and mult > 1e-9 * J0),
                            multiplier=mult, kind=req.kind, method="eigenvalue", model="lti",
                            phases="all phases (time-invariant model)", unit=req.unit)


def _requirement_entry(req: ModalRequirement, r: ConstraintReport, ev: LoopDerivatives) -> dict:
    """The certificate's entry of a modal requirement: value, limit, margin, multiplier, whether
    active, and the mode that attains the value (its eigenvalue, frequency and damping; over the
    scenario models too)."""
    _, s = attained(req, requirement_spectra(ev, req))
    finite = math.isfinite(s.real)
    return {"name": r.name, "value": r.value, "limit": r.limit, "margin": r.value - r.limit,
            "multiplier": r.multiplier, "active": r.active, "unit": r.unit,
            "mode": {"s": [s.real, s.imag] if finite else None,
                     "frequency_hz": abs(s.imag) / (2 * math.pi) if finite else None,
                     "damping": -s.real / abs(s) if finite and abs(s) > 0 else 1.0}}


def _bound_reports(par, theta, lam_x, lo, hi, d, J0) -> list[ConstraintReport]:
    """The reports of the finite parameter bounds (a block structure's in its parameters' units)."""
    reports = []
    unit = (lambda j, x: x) if par.affine else par.physical
    for j, nm in enumerate(par.names):
        for side, b in (("lower", lo[j]), ("upper", hi[j])):
            if math.isfinite(b):
                mult = abs(float(lam_x[j])) * J0 / d[j] if (lam_x[j] < 0) == (side == "lower") else 0.0
                ok = theta[j] >= b - 1e-9 * abs(b) if side == "lower" else theta[j] <= b + 1e-9 * abs(b)
                at_bound = abs(theta[j] - b) <= 1e-6 * max(1, abs(b))
                reports.append(ConstraintReport(name=f"{side} bound on {nm}", value=unit(j, float(theta[j])),
                                                limit=unit(j, float(b)),
                                                satisfied=bool(ok), active=bool(at_bound and mult > 0),
                                                multiplier=mult, kind="bound", method="bound"))
    return reports


def _finish(loop, par, theta, J0, prob, lam_g, lam_x, lo, hi, d, status, iterations, elapsed, sens,
            verify_points) -> ConstrainedDesign:
    try:
        ev = LoopDerivatives(loop, par, theta)
    except NumericalError as exc:
        raise NumericalError(f"the constrained design ended at a non-stabilizing point ({status}): {exc}") from None
    xi = theta / d
    f, g, _, _ = prob.rows(xi)
    glo, ghi = prob.bounds()
    reports = _group_reports(loop, par, ev, prob, g, lam_g, J0, theta, sens, verify_points)
    worst_rep, worst = None, 0.0
    for r in reports:
        over = max(r.value, r.value if r.verified is None else r.verified) / r.limit - 1
        if r.method == "eigenvalue":            # a lower bound: how far below its limit
            over = 1 - r.value / r.limit
        if not r.satisfied and over > worst:
            worst_rep, worst = r, over
    reports += _bound_reports(par, theta, lam_x, lo, hi, d, J0)
    if worst_rep is not None and worst > 1e-4:
        lower = worst_rep.method == "eigenvalue"
        how = (f"it is {worst_rep.value:.4g}, {worst * 100:.3g} % short of its limit" if lower
               else f"it is {worst * 100:.3g} % over its limit")
        raise NumericalError(f"the constraint {worst_rep.name!r} cannot be met from this start: at the best point "
                             f"IPOPT found ({status}) {how}")
    cert = _certificate(prob, xi, lam_g, lam_x, lo / d, hi / d, glo, ghi, J0, theta, status, iterations, ev)
    cert["active"] = [r.name for r in reports if r.active]
    reqs = {lim.name: lim for _, _, _, method, lim in prob.groups() if method == "eigenvalue"}
    cert["requirements"] = [_requirement_entry(reqs[r.name], r, ev) for r in reports if r.method == "eigenvalue"]
    converged = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and all(r.satisfied for r in reports)
    return ConstrainedDesign(theta=theta, names=par.names, J=float(f * J0), J0=float(J0), constraints=tuple(reports),
                             stabilizing=True, stability=float(ev.stability), certificate=cert, converged=converged,
                             time_s=float(elapsed), omega=None if sens is None else sens.omega)


def _certificate(prob, xi, lam_g, lam_x, lo, hi, glo, ghi, J0, theta, status, iterations, ev) -> dict:
    f, g, gf, jg = prob.rows(xi)
    gradL = gf + jg.T @ lam_g + lam_x
    H = prob.hessian(xi, 1.0, lam_g)
    act_rows = [r for r in range(g.size) if abs(lam_g[r]) > 1e-8 and min(abs(g[r] - ghi[r]), abs(g[r] - glo[r])) < 1e-5]
    act_x = [j for j in range(xi.size) if abs(lam_x[j]) > 1e-8]
    A = np.vstack([jg[act_rows]] + [np.eye(xi.size)[act_x]]) if (act_rows or act_x) else np.zeros((0, xi.size))
    if A.shape[0]:
        _, sv, Vt = np.linalg.svd(A)
        rank = int(np.sum(sv > 1e-10 * max(sv.max(), 1e-300)))
        Z = Vt[rank:].T
    else:
        Z = np.eye(xi.size)
    red = np.linalg.eigvalsh(Z.T @ H @ Z) if Z.shape[1] else np.zeros(0)
    top = float(np.max(np.abs(np.linalg.eigvalsh(H)))) if H.size else 0.0
    viol = float(max(0.0, np.max(np.maximum(g - ghi, glo - g)))) if g.size else 0.0
    comp = float(np.max(np.abs(lam_g * np.minimum(np.abs(g - ghi), np.abs(g - glo))))) if g.size else 0.0
    return {
        "lagrangian_gradient_norm": float(np.linalg.norm(gradL / prob.d) * J0),
        "stationarity": float(np.linalg.norm(gradL) * max(1.0, float(np.linalg.norm(xi))) / max(abs(f), 1e-300)),
        "max_violation": viol,
        "complementarity": comp,
        "reduced_hessian_eigenvalues": [float(v) for v in red],
        "second_order": bool(red.size == 0 or red.min() > 1e-10 * max(top, 1e-300)),
        "active_rows": len(act_rows) + len(act_x),
        "status": status,
        "iterations": int(iterations),
        "stability": float(ev.stability),
        "scaled": "theta = |theta0| * xi, cost / J0, rows value / limit",
    }
