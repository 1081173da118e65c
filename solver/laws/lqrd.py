"""Decentralized LQR (LQRd, SPEC section 5.2): Bleuler's fixed-point iteration for a given ``x0``.

The gain ``F`` (``u = F x``) is restricted to a 0/1 pattern ``S`` (``F[i, j] = 0`` where
``S[i, j] = 0``); the default is the PD pattern of thesis [5.9], in which input ``i`` sees
position ``i`` and its velocity ``p + i``. The cost is ``J = x0' P x0``; its stationarity
conditions over the free entries [5.13-5.15] are, with ``X0 = x0 x0'``,

    A_F X + X A_F' + X0 = 0,     A_F' P + P A_F + Q + F'RF = 0,
    (R F X + B' P X)[i, j] = 0   for every free (i, j).

For fixed ``X`` and ``P`` the last line is linear in the free entries. With ``R`` diagonal it
separates by input into Bleuler's ``F_i = -r_i^-1 B_i' P X C_i' (C_i X C_i')^-1`` (``C_i``
selects the states input ``i`` sees); this module solves the linear system over all free
entries at once, which is the same thing for diagonal ``R`` and also right for a coupled ``R``.

The iteration starts from a stabilizing gain (default the LQR gain), solves the two Lyapunov
equations with the current gain, updates ``F`` and stops when the spectral norm of the change
is below ``tol`` (the thesis's rule: 40 iterations at 1.3457e-6 on the academic system). It is
not a descent method; it stops, with ``converged=False`` and a message saying why, when an
iterate loses stability, the gain grows without bound, ``C_i X C_i'`` becomes singular, or
``max_iter`` is reached (SPEC 8.1 item 1: from ``x0 = e1`` the academic iteration loses
stability on its first update).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from mancal.laws.cost import check_max_iter, check_tol, check_x0, system_matrices
from mancal.laws.lqr import lqr_gain
from mancal.laws.results import Design, IterationRecord, design_from_gain
from mancal.laws.structure import GainStructure, from_mask, preset
from mancal.errors import ArgumentError
from mancal.linalg.lyapunov import (LyapunovResidualError, UnstableError, check_matrix, controllability_lyapunov,
                                    observability_lyapunov)
from mancal.linalg.second_order import positions_for_inputs
from mancal.linalg.stability import format_eigenvalues, is_hurwitz

__all__ = ["pd_mask", "check_mask", "mask_structure", "masked_stationary_gain", "lqrd"]

DEFAULT_MAX_ITER = 1000
# Relative size of the default tolerance (times max(1, ||F_init||_2)); --tol overrides it with
# the thesis's absolute rule.
DEFAULT_RTOL = 1e-8
# An iterate this many times larger than the start is taken as divergence.
DIVERGENCE_FACTOR = 1e8


def pd_mask(n: int, m: int) -> np.ndarray:
    """The PD pattern [5.9]: ``S[i, i] = S[i, p + i] = 1`` with ``p = n / 2`` positions.

    Parameters
    ----------
    n : int
        Number of states (positions then velocities); must be even.
    m : int
        Number of inputs; must equal ``n / 2``.

    Returns
    -------
    ndarray of bool, shape (m, n)
        True at input ``i``'s own position ``i`` and velocity ``p + i``.

    Examples
    --------
    >>> pd_mask(4, 2).astype(int)
    array([[1, 0, 1, 0],
           [0, 1, 0, 1]])
    """
    p = positions_for_inputs(n, m, what="the PD pattern")
    S = np.zeros((m, n), dtype=bool)
    idx = np.arange(p)
    S[idx, idx] = True
    S[idx, p + idx] = True
    return S


def check_mask(mask, m: int, n: int) -> np.ndarray:
    """Validate a 0/1 gain pattern of shape ``(m, n)``; row ``i`` is input ``i``'s block.

    Parameters
    ----------
    mask : array_like, shape (m, n)
        1 where the gain entry is free, 0 where it is held at zero.
    m, n : int
        Numbers of inputs and states.

    Returns
    -------
    ndarray of bool, shape (m, n)
        ``mask`` as booleans.

    Raises
    ------
    ArgumentError
        Wrong shape, an entry other than 0 and 1, or no free entry.

    Examples
    --------
    >>> int(check_mask([[1, 0, 1, 0], [0, 1, 0, 1]], 2, 4).sum())
    4
    """
    S = check_matrix(mask, "mask", (m, n))
    if not np.all((S == 0) | (S == 1)):
        raise ArgumentError("mask must contain only 0 and 1 (1 = free gain entry)")
    S = S.astype(bool)
    if not S.any():
        raise ArgumentError("mask has no free entry")
    return S


def mask_structure(mask) -> GainStructure:
    """The gain structure of an lqrd mask: ``decentralized`` for the PD pattern, else ``mask``.

    Parameters
    ----------
    mask : ndarray of bool, shape (m, n)
        The free entries of the gain.

    Returns
    -------
    GainStructure
        The ``decentralized`` preset (parameters ``p1..pm, d1..dm``) when ``mask`` is
        :func:`pd_mask`, otherwise one parameter ``F[i,j]`` per free entry.

    Examples
    --------
    >>> mask_structure(pd_mask(4, 2)).parameter_names
    ('p1', 'p2', 'd1', 'd2')
    """
    S = np.asarray(mask, dtype=bool)
    m, n = S.shape
    if n % 2 == 0 and m == n // 2 and np.array_equal(S, pd_mask(n, m)):
        return preset("decentralized", m, n)
    return from_mask(S.astype(float), name="mask")


def masked_stationary_gain(B, R, P, X, mask) -> np.ndarray:
    """The gain on ``mask`` that zeroes the free entries of ``R F X + B' P X``.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Input matrix.
    R : ndarray, shape (m, m)
        Input weight.
    P, X : ndarray, shape (n, n)
        The cost matrix (observability Gramian of the closed loop with weight
        ``Q + F' R F``) and the state covariance (controllability Gramian with ``x0 x0'``)
        of the current gain.
    mask : ndarray of bool, shape (m, n)
        The free entries of the gain.

    Returns
    -------
    F : ndarray, shape (m, n)
        Zero outside ``mask``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the linear system is singular (``C_i X C_i'`` singular for diagonal ``R``).

    Examples
    --------
    With every entry free the stationary gain is the unconstrained ``-R^-1 B' P``:

    >>> import numpy as np, mancal
    >>> A, B, Q, R = (np.asarray(M) for M in mancal.laws.cost.system_matrices(mancal.load_system("academic")))
    >>> F, P = mancal.lqr_gain(A, B, Q, R)
    >>> G = masked_stationary_gain(B, R, P, np.eye(4), np.ones((2, 4), dtype=bool))
    >>> bool(np.allclose(G, F))
    True
    """
    rows, cols = np.nonzero(mask)
    # (R F X)[i, j] = sum_{k, l} R[i, k] F[k, l] X[l, j]; keep free (i, j) and free (k, l).
    G = R[np.ix_(rows, rows)] * X[np.ix_(cols, cols)].T
    rhs = -(B.T @ P @ X)[rows, cols]
    cond = np.linalg.cond(G)
    if not np.isfinite(cond) or cond > 1.0 / (1e3 * np.finfo(float).eps):
        raise np.linalg.LinAlgError(f"the gain equations are singular (condition number {cond:.3g}): "
                                    f"x0 does not excite every state the inputs see (C_i X C_i' singular)")
    f = np.linalg.solve(G, rhs)
    F = np.zeros(mask.shape)
    F[rows, cols] = f
    return F


@dataclass(frozen=True)
class _Iteration:
    """Where the fixed-point iteration stopped: the last gain, the records, and why."""

    F: np.ndarray               # (m, n) last gain
    history: tuple              # IterationRecord per update
    converged: bool
    message: str
    updates: int                # updates made


def _iterate(matrices, S: np.ndarray, F: np.ndarray, x0v: np.ndarray, *, tol: float, max_iter: int,
             scale0: float) -> _Iteration:
    """The LQRd updates ``F <- masked stationary gain of (P(F), X(F))`` from ``F`` until ``||dF||_2 < tol``."""
    A, B, Q, R = matrices
    X0 = np.outer(x0v, x0v)
    history: list[IterationRecord] = []
    converged = False
    message = ""
    k = 0
    for k in range(1, max_iter + 1):
        AF = A + B @ F
        if not is_hurwitz(AF):
            message = (f"LQRd iteration lost stability: the iterate after {k - 1} update(s) does not "
                       f"stabilize (eigenvalues {format_eigenvalues(np.linalg.eigvals(AF))}); it does not "
                       f"converge from this x0")
            k -= 1
            break
        try:
            # Plain (residual-checked) solves for the iterates; the final cost is refined in
            # mancal.laws.cost.
            X = controllability_lyapunov(AF, X0, name="closed loop A + B F", refine=0)
            P = observability_lyapunov(AF, Q + F.T @ R @ F, name="closed loop A + B F", refine=0)
            F_new = masked_stationary_gain(B, R, P, X, S)
        except (LyapunovResidualError, np.linalg.LinAlgError) as exc:
            message = f"LQRd iteration broke down at update {k}: {exc}"
            k -= 1
            break
        step = float(np.linalg.norm(F_new - F, 2))
        history.append(IterationRecord(k, float(x0v @ P @ x0v), step, float(np.linalg.eigvals(AF).real.max())))
        F = F_new
        if not np.all(np.isfinite(F)) or np.linalg.norm(F, 2) > DIVERGENCE_FACTOR * scale0:
            message = f"LQRd iteration diverged: ||F||_2 = {np.linalg.norm(F, 2):.3g} at update {k}"
            break
        if step < tol:
            converged = True
            break
    else:
        message = (f"LQRd iteration did not converge in {max_iter} updates "
                   f"(last step {history[-1].step:.3g} >= tol {tol:.3g})")

    return _Iteration(F=F, history=tuple(history), converged=converged, message=message, updates=k)


def lqrd(system, x0, *, mask=None, init=None, tol: float | None = None,
         max_iter: int = DEFAULT_MAX_ITER) -> Design:
    """Decentralized LQR gain for an initial state, by the fixed-point iteration.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    x0 : array_like, shape (n,)
        Initial state (``X0 = x0 x0'``); its scale does not change the gain.
    mask : array_like of 0/1, shape (m, n), optional
        Free entries of ``F``; default :func:`pd_mask`.
    init : array_like, shape (m, n), optional
        Starting gain; must stabilize. Default: the LQR gain. Entries outside ``mask`` are
        used only for the first Lyapunov solves (as the thesis starts from the full ``F_c``).
    tol : float, optional
        Stop when ``||F_new - F||_2 < tol`` (spectral norm; the thesis's rule). Default
        ``1e-8 * max(1, ||init||_2)``.
    max_iter : int
        Limit on the fixed-point updates.

    Returns
    -------
    Design
        ``law="lqrd"``. ``converged`` is ``True`` only if the stopping rule was met; the
        ``message`` says why the iteration stopped otherwise. ``history[k]`` holds the cost
        ``x0'Px0`` and spectral abscissa of the iterate update ``k+1`` started from, and the
        step of that update.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values, bad ``mask``, ``max_iter < 1`` or ``tol <= 0``.
    UnstableError
        ``init`` does not stabilize.
    NotStabilizableError
        Default ``init``: ``(A, B)`` is not stabilizable.

    Examples
    --------
    >>> import mancal
    >>> d = lqrd(mancal.load_system("academic"), [1.0, 1.0, 0.0, 0.0])
    >>> d.law, d.converged, d.stabilizing, bool((d.F[~pd_mask(4, 2)] == 0).all())
    ('lqrd', True, True, True)
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    x0v = check_x0(x0, n)
    S = pd_mask(n, m) if mask is None else check_mask(mask, m, n)
    max_iter = check_max_iter(max_iter)
    if tol is not None:
        tol = check_tol(tol)
    t_start = time.perf_counter()  # includes the default LQR start
    if init is None:
        F, _ = lqr_gain(A, B, Q, R)
    else:
        F = check_matrix(init, "init", (m, n))
    if not is_hurwitz(A + B @ F):
        raise UnstableError("init does not stabilize the system (A + B F is not Hurwitz); the LQRd "
                            "iteration must start from a stabilizing gain", np.linalg.eigvals(A + B @ F))
    scale0 = max(1.0, float(np.linalg.norm(F, 2)))
    if tol is None:
        tol = DEFAULT_RTOL * scale0

    run = _iterate((A, B, Q, R), S, F, x0v, tol=tol, max_iter=int(max_iter), scale0=scale0)
    F, history, converged, message, k = run.F, list(run.history), run.converged, run.message, run.updates

    elapsed = time.perf_counter() - t_start
    st = mask_structure(S)
    proj = st.project(F)
    # No update made (a breakdown on the first one): F is the start, not a gain of the structure.
    theta = proj.theta if proj.relative_residual <= 1e-12 else None
    start_only = not history  # stopped before its first update: F is still the start
    if start_only:
        message += f"; no LQRd gain was reached (the {'LQR' if init is None else 'init'} start gain is not one)"
    d = design_from_gain((A, B, Q, R), F, law="lqrd", x0=x0v, iterations=k, converged=converged,
                         history=tuple(history), method="fixed-point", structure=st.name,
                         parameter_names=st.parameter_names, theta=theta, criterion="x0", time_s=elapsed,
                         start_gain_only=start_only)
    if converged and not d.stabilizing:  # a converged iterate whose successor test was skipped
        converged = False
        message = ("LQRd iteration converged to a non-stabilizing gain "
                   f"(eigenvalues {format_eigenvalues(d.eigenvalues)})")
    elif converged:
        message = f"stopping rule met in {k} updates (||dF||_2 = {history[-1].step:.3g} < tol {tol:.3g})"
    return replace(d, converged=converged, message=message, system=str(getattr(system, "name", "")))
