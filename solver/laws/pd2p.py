"""Two-parameter PD (PD2p, SPEC section 5.3), Case II: the fixed point of [6.70-6.71].

``F = [p I, d I]`` (one proportional and one derivative gain shared by all ``m = n/2``
channels; the first ``n/2`` states are positions). Case II minimizes ``Jbar = tr(P)/n``. With

    A_F M + M A_F' + I = 0,     A_F' P + P A_F + Q + F'RF = 0,

the stationarity conditions ``tr[D' (R F + B' P) M] = 0`` for ``D = Delta_p = [I, 0]`` and
``D = Delta_d = [0, I]`` [6.63-6.64] are, for fixed ``M`` and ``P``, two linear equations in
``(p, d)``::

    [tr(Dp' R Dp M)  tr(Dp' R Dd M)] [p]     [tr(Dp' B' P M)]
    [tr(Dd' R Dp M)  tr(Dd' R Dd M)] [d] = - [tr(Dd' B' P M)]

which for ``B = [0; B2]`` are exactly the thesis's block form [6.70-6.71]
(``tr(Dp' R Dp M) = tr(R M1)``, ``tr(Dp' B' P M) = tr(B2' P2' M1) + tr(B2' P3 M2')``, ...).
This module uses the trace form, valid for any ``B``.

The fixed-point iteration starts from any ``F`` (the LQR gain by default), solves the two
Lyapunov equations, solves the 2x2 system and repeats until ``||(p,d)_new - (p,d)_old||^2``
is below ``tol``. From a non-stabilizing start the "Lyapunov solutions" are only solutions of
the linear equations (the thesis iterated with them anyway); they are used to reproduce the
thesis, never reported as a cost. The iteration may converge to a **non-stabilizing** fixed
point (SPEC 7.2, Ex. 6.3): the result then has ``converged=True``, ``stabilizing=False``,
infinite ``cost_trace`` and a message saying that it is not an optimum.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from mancal.laws.cost import check_max_iter, check_tol, check_x0, system_matrices
from mancal.laws.lqr import lqr_gain
from mancal.laws.results import Design, IterationRecord, design_from_gain
from mancal.linalg.lyapunov import LyapunovResidualError, check_matrix, controllability_lyapunov, observability_lyapunov
from mancal.linalg.second_order import positions_for_inputs
from mancal.linalg.stability import format_eigenvalues, is_hurwitz

__all__ = ["pd2p_gain", "pd2p_selectors", "pd2p_update", "pd2p"]

DEFAULT_MAX_ITER = 1000
# Default tolerance on ||(p,d)_new - (p,d)_old||^2, relative to the squared size of the first
# iterate: steps below 1e-7 of |(p,d)|, whatever the scale of the gains (1 on the academic
# system, 1e4 on the prototype). An explicit tol is used as is (absolute, as in the thesis,
# which used 1e-11).
DEFAULT_TOL = 1e-14
DIVERGENCE_LIMIT = 1e12


def pd2p_selectors(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """``Delta_p = [I, 0]`` and ``Delta_d = [0, I]``, shape (m, n); need ``m = n/2``.

    Parameters
    ----------
    n : int
        Number of states (positions then velocities), even.
    m : int
        Number of inputs, ``n / 2``.

    Returns
    -------
    Delta_p : ndarray, shape (m, n)
        Selects the positions: ``Delta_p x = q``.
    Delta_d : ndarray, shape (m, n)
        Selects the velocities: ``Delta_d x = q'``.

    Raises
    ------
    ArgumentError
        ``n`` odd or ``m != n / 2``.

    Examples
    --------
    >>> Dp, Dd = pd2p_selectors(4, 2)
    >>> Dp.astype(int).tolist(), Dd.astype(int).tolist()
    ([[1, 0, 0, 0], [0, 1, 0, 0]], [[0, 0, 1, 0], [0, 0, 0, 1]])
    """
    p = positions_for_inputs(n, m, what="PD2p F = [pI, dI]")
    I, Z = np.eye(p), np.zeros((p, p))
    return np.hstack([I, Z]), np.hstack([Z, I])


def pd2p_gain(p: float, d: float, n: int, m: int | None = None) -> np.ndarray:
    """``F = [p I, d I]``, shape (n/2, n).

    Parameters
    ----------
    p : float
        Position gain (A/m for a motor-bearing).
    d : float
        Velocity gain (A s/m for a motor-bearing).
    n : int
        Number of states (positions then velocities), even.
    m : int, optional
        Number of inputs; default (and the only value allowed) ``n / 2``.

    Returns
    -------
    ndarray, shape (n/2, n)
        The gain of ``u = F x``.

    Examples
    --------
    >>> pd2p_gain(-4.0, -4.5, 4)
    array([[-4. ,  0. , -4.5,  0. ],
           [ 0. , -4. ,  0. , -4.5]])
    """
    Dp, Dd = pd2p_selectors(n, n // 2 if m is None else m)
    return p * Dp + d * Dd + 0.0  # + 0.0 turns the -0.0 of p * 0 into 0.0 (cleaner output)


def pd2p_update(A, B, Q, R, F, *, require_hurwitz: bool = False) -> tuple[float, float]:
    """One fixed-point update: ``(p, d)`` solving [6.70-6.71] with ``M``, ``P`` of ``F``.

    Parameters
    ----------
    A, B, Q, R : ndarray
        Shapes (n, n), (n, m), (n, n), (m, m).
    F : ndarray, shape (m, n)
        Any gain (need not be of PD2p form nor stabilizing, unless ``require_hurwitz``).
    require_hurwitz : bool
        Refuse a gain ``F`` whose closed loop ``A + B F`` is not Hurwitz (the Gramians of an
        unstable loop solve the Lyapunov equations but are no costs).

    Returns
    -------
    p : float
        The next position gain (units of ``F``'s position block).
    d : float
        The next velocity gain (units of ``F``'s velocity block).

    Raises
    ------
    numpy.linalg.LinAlgError
        The 2x2 system is singular.
    LyapunovResidualError, UnstableError
        See :func:`mancal.linalg.lyapunov.solve_lyapunov`.

    Examples
    --------
    The update moves ``(-4, -4.5)`` towards the fixed point (about ``(-3.70, -4.38)``):

    >>> import mancal
    >>> A, B, Q, R = mancal.laws.cost.system_matrices(mancal.load_system("academic"))
    >>> [round(v, 4) for v in pd2p_update(A, B, Q, R, pd2p_gain(-4.0, -4.5, 4))]
    [-3.6376, -4.3047]
    """
    p, d, _ = _pd2p_step(A, B, Q, R, F, require_hurwitz)
    return p, d


def _pd2p_step(A, B, Q, R, F, require_hurwitz: bool) -> tuple[float, float, np.ndarray]:
    """:func:`pd2p_update` that also returns the Lyapunov ``P`` of ``F`` (for the cost)."""
    n, m = B.shape
    Dp, Dd = pd2p_selectors(n, m)
    AF = A + B @ F
    # The iterates need the backward-stable plain solve only (residual-checked); the reported
    # cost of the final gain is evaluated with the refined solve (mancal.laws.cost).
    M = controllability_lyapunov(AF, np.eye(n), name="closed loop A + B F", require_hurwitz=require_hurwitz,
                                 refine=0)
    P = observability_lyapunov(AF, Q + F.T @ R @ F, name="closed loop A + B F", require_hurwitz=require_hurwitz,
                               refine=0)
    D = (Dp, Dd)
    G = np.array([[np.trace(Di.T @ R @ Dj @ M) for Dj in D] for Di in D])
    h = -np.array([np.trace(Di.T @ B.T @ P @ M) for Di in D])
    if not np.all(np.isfinite(G)) or np.linalg.cond(G) > 1e12:
        raise np.linalg.LinAlgError(f"the 2x2 PD2p equations are singular (matrix {G.tolist()})")
    p, d = np.linalg.solve(G, h)
    return float(p), float(d), P


def _fixed_point(A, B, Q, R, F: np.ndarray, tol: float | None,
                 max_iter: int) -> tuple[np.ndarray, np.ndarray | None, int, bool, str, list[IterationRecord]]:
    """The fixed-point iteration [6.70-6.71] of :func:`pd2p` from the gain ``F`` (m, n).

    ``tol`` ``None`` is the default rule, fixed after the first iteration. Returns the last gain
    (m, n), its ``(p, d)`` (``None`` if the first iteration broke down), the iterations done,
    whether the stopping rule was met, the message of a breakdown, divergence or iteration
    limit (empty otherwise) and the history.
    """
    n, m = B.shape
    history: list[IterationRecord] = []
    old: np.ndarray | None = None
    converged = False
    message = ""
    pd = None
    k = 0
    for k in range(1, int(max_iter) + 1):
        AF = A + B @ F
        stable = bool(is_hurwitz(AF))
        try:
            p_new, d_new, P = _pd2p_step(A, B, Q, R, F, require_hurwitz=False)
        except (LyapunovResidualError, np.linalg.LinAlgError) as exc:
            message = f"PD2p iteration broke down at iteration {k}: {exc}"
            k -= 1
            break
        pd_new = np.array([p_new, d_new])
        cost = float(np.trace(P)) / n if stable else math.inf  # P is a cost only when stable
        step = math.nan if old is None else float(np.sum((pd_new - old) ** 2))
        history.append(IterationRecord(k, cost, step, float(np.linalg.eigvals(AF).real.max())))
        pd = pd_new
        F = pd2p_gain(pd[0], pd[1], n, m)
        if not np.all(np.isfinite(pd)) or np.abs(pd).max() > DIVERGENCE_LIMIT:
            message = f"PD2p iteration diverged: (p, d) = ({pd[0]:.3g}, {pd[1]:.3g}) at iteration {k}"
            break
        if old is None and tol is None:
            tol = DEFAULT_TOL * max(1.0, float(pd @ pd))
        if old is not None and tol is not None and step < tol:
            converged = True
            break
        old = pd
    else:
        last = history[-1].step
        # The rule compares two iterates: one iteration has no step to test yet.
        why = (f"last step {last:.3g} >= tol {tol:.3g}" if math.isfinite(last)
               else "the stopping rule compares two iterates, so it needs at least 2")
        message = f"PD2p iteration did not converge in {max_iter} iteration(s) ({why})"
    return F, pd, k, converged, message, history


def pd2p(system, *, init=None, tol: float | None = None, max_iter: int = DEFAULT_MAX_ITER,
         x0=None) -> Design:
    """PD2p Case II gain ``F = [pI, dI]`` by the fixed-point iteration [6.70-6.71].

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        ``n`` even, ``m = n/2``; states are positions then velocities.
    init : array_like, shape (m, n), optional
        Starting gain, any (stabilizing or not, PD2p form or not). Default: the LQR gain.
    tol : float, optional
        Stop when ``||(p,d)_k - (p,d)_{k-1}||^2 < tol`` (the thesis's rule; 1e-11 there).
        Default ``1e-14 * max(1, ||(p,d)_1||^2)`` (relative steps below 1e-7).
    max_iter : int
        Limit on the fixed-point iterations.
    x0 : array_like, shape (n,), optional
        Only to report ``cost_x0``; Case II does not depend on it.

    Returns
    -------
    Design
        ``law="pd2p"`` with ``p``, ``d``. Iteration ``k`` computes ``(p,d)_k`` from the gain of
        iteration ``k-1`` (``init`` for ``k = 1``); the rule is tested from ``k = 2`` on (the
        count that gives the thesis's 37 from ``F_c``). ``history[k-1]`` holds the criterion and
        abscissa of the gain iteration ``k`` started from and the step of iteration ``k``
        (``nan`` for ``k = 1``). A converged but non-stabilizing fixed point has
        ``converged=True``, ``stabilizing=False``, ``cost_trace=inf``.

    Raises
    ------
    ValueError
        Bad shapes/values, ``m != n/2``.

    Examples
    --------
    The academic system from the LQR gain (the thesis's Case II: ``p = -3.6959``,
    ``d = -4.3791``):

    >>> import mancal
    >>> r = pd2p(mancal.load_system("academic"))
    >>> r.law, r.converged, r.stabilizing, round(r.p, 4), round(r.d, 4)
    ('pd2p', True, True, -3.6959, -4.3791)
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    pd2p_selectors(n, m)  # shape check with a clear message
    x0v = None if x0 is None else check_x0(x0, n)
    max_iter = check_max_iter(max_iter)
    if tol is not None:
        tol = check_tol(tol)
    t_start = time.perf_counter()  # includes the default LQR start
    F = lqr_gain(A, B, Q, R)[0] if init is None else check_matrix(init, "init", (m, n))
    init_stabilizing = bool(is_hurwitz(A + B @ F))

    F, pd, k, converged, message, history = _fixed_point(A, B, Q, R, F, tol, max_iter)
    elapsed = time.perf_counter() - t_start
    if pd is None:  # broke down on the first iteration: no PD2p gain was reached
        return design_from_gain((A, B, Q, R), F, law="pd2p", x0=x0v, iterations=0, converged=False,
                                history=tuple(history), message=f"{message}; no PD2p gain was reached",
                                structure="pd2p", parameter_names=("p", "d"), criterion="trace",
                                time_s=elapsed, system=str(getattr(system, "name", "")), start_gain_only=True)
    d = design_from_gain((A, B, Q, R), F, law="pd2p", x0=x0v, iterations=k, converged=converged,
                         history=tuple(history), p=pd[0], d=pd[1], criterion="trace", time_s=elapsed)
    start = "stabilizing" if init_stabilizing else "non-stabilizing"
    if converged and d.stabilizing:
        message = (f"stopping rule met in {k} iterations from a {start} start at a stabilizing fixed point "
                   f"p = {pd[0]:.6g}, d = {pd[1]:.6g}")
    elif converged:
        message = (f"stopping rule met in {k} iterations from a {start} start at a NON-stabilizing fixed point "
                   f"p = {pd[0]:.6g}, d = {pd[1]:.6g} (eigenvalues {format_eigenvalues(d.eigenvalues)}); "
                   f"it satisfies the stationarity equations but is not an optimum")
    return replace(d, message=message, system=str(getattr(system, "name", "")))

