"""Figures of a closed loop ``u = F x`` for a stack of plants, in batched NumPy.

For each scenario ``k`` with ``A_k`` (n, n), ``B_k`` (n, m) and the fixed gain ``F`` (m, n),
``A_F = A_k + B_k F``:

``spectral_abscissa``
    ``max Re eig(A_F)`` (1/s); ``stable`` is :func:`mancal.linalg.stability.abscissa_is_hurwitz`
    of it, the package's one definition of stable.
``cost``
    ``x0' P x0`` (criterion ``"x0"``) or ``tr(P)/n`` (``"trace"``) with
    ``A_F' P + P A_F + Q + F' R F = 0`` (:mod:`mancal.laws.cost`); ``inf`` when not stable.
    ``P`` is solved through the eigendecomposition ``A_F = V diag(lam) V^-1``:
    ``P = V^-T Pt V^-1``, ``Pt_ij = -(V' K V)_ij / (lam_i + lam_j)``, a handful of batched 8x8
    products; every solution is checked by its relative residual
    ``||A_F' P + P A_F + K|| / (2 ||A_F|| ||P|| + ||K||)`` and the few that miss
    :data:`LYAPUNOV_RTOL` (nearly defective ``A_F``) are solved again one by one with
    :func:`mancal.linalg.lyapunov.solve_lyapunov` (Bartels-Stewart with refinement).
``current_limit``
    The invariant-ellipsoid bound (SPEC 9.3) on the largest control current from ``x0``:
    ``max_i (|u_op,i| + sqrt(rho f_i' P^-1 f_i))`` with ``rho = x0' P x0`` and ``f_i`` the rows
    of ``F`` -- the largest ``|u_op,i + du_i|`` over the ellipsoid ``x' P x <= rho``, where
    ``du = F x`` and ``u_op`` is the scenario's operating input (zero but on a loaded package,
    whose current limit applies to ``u_op + du``, as in
    :func:`mancal.simulation.closed_loop.current_margin`) -- divided by the bias ``I_0`` (a value
    above 1 means a coil current could reverse on the linear loop); ``current_bound`` is the
    bound in amperes. ``P`` is the cost matrix above.
``floquet_multiplier``
    Largest modulus of the Floquet multipliers of the ripple loop
    ``x' = (A + B (1 - cos(2 w t + 2 beta)) F) x`` (:mod:`mancal.analysis.floquet`, batched
    RK4 monodromy with Richardson extrapolation); ``floquet_stable`` when below 1. NaN where the
    ripple period would need more than :data:`mancal.guards.FLOQUET_MAX_STEPS` RK4 steps.
``sensitivity_peak``
    Peak over frequency of the largest singular value of the sensitivity **of the state
    feedback broken at the plant input**, ``S(jw) = (I - F (jw I - A)^-1 B)^-1 =
    I + F (jw I - A_F)^-1 B``. It is not the ISO 14839-3 sensor-point figure (SPEC 9.5): an LQR
    gain has ``S <= 1`` here by Kalman's inequality. Evaluated on a log grid plus the moduli and
    imaginary parts of the scenario's eigenvalues, then refined around the largest sample
    (three bracketing passes).

Examples
--------
>>> import mancal, numpy as np
>>> s = mancal.load_system("prototype")
>>> F = mancal.design(s, "lqr").F
>>> out = closed_loop_figures(s.A[None], s.B[None], F, s.Q, s.R, x0=1e-4 * np.eye(8)[0], I0=s.parameters.I_0)
>>> ev = mancal.evaluate_gain(s, F, x0=1e-4 * np.eye(8)[0])
>>> bool(out["stable"][0]), bool(np.isclose(out["cost"][0], ev.cost_x0, rtol=1e-9))
(True, True)
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from mancal.analysis.floquet import fundamental_matrix, periodic_loop
from mancal.errors import ArgumentError, NumericalError
from mancal.guards import FLOQUET_MAX_STEPS
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.simulation.simulate import natural_frequency
from mancal.sweep.loops import loop_figures

__all__ = ["LYAPUNOV_RTOL", "closed_loop_figures", "monodromy_scale", "lyapunov_stack", "sensitivity_grid",
           "sensitivity_peaks", "floquet_multipliers", "scenario_figures"]

#: Relative residual below which an eigendecomposition Lyapunov solution is accepted.
LYAPUNOV_RTOL = 1e-10


def lyapunov_stack(Acl: np.ndarray, K: np.ndarray, lam: np.ndarray | None = None,
                   V: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``Acl' P + P Acl + K = 0`` for a stack of Hurwitz ``Acl`` (N, n, n).

    Parameters
    ----------
    Acl : ndarray, shape (N, n, n)
        Hurwitz closed loops.
    K : ndarray, shape (n, n) or (N, n, n)
        Symmetric.
    lam, V : ndarray, optional
        Eigenvalues (N, n) and eigenvectors (N, n, n) of ``Acl`` if already at hand.

    Returns
    -------
    P : ndarray, shape (N, n, n)
        Symmetric.
    residual : ndarray, shape (N,)
        Relative residual of each solution (after any fallback solve).

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[[-1.0, 1.0], [0.0, -2.0]], [[-3.0, 0.0], [1.0, -1.0]]])
    >>> P, res = lyapunov_stack(A, np.eye(2))
    >>> bool(np.allclose(np.swapaxes(A, 1, 2) @ P + P @ A, -np.eye(2))), bool(res.max() < 1e-14)
    (True, True)
    """
    N, n = Acl.shape[0], Acl.shape[-1]
    K = np.broadcast_to(K, (N, n, n))
    if lam is None or V is None:
        lam, V = np.linalg.eig(Acl)
    with np.errstate(all="ignore"):
        Vi = np.linalg.inv(V)
        Kt = np.swapaxes(V, 1, 2) @ K @ V
        Pt = -Kt / (lam[:, :, None] + lam[:, None, :])
        P = (np.swapaxes(Vi, 1, 2) @ Pt @ Vi).real
    P = 0.5 * (P + np.swapaxes(P, 1, 2))
    res = _residual(Acl, P, K)
    bad = np.nonzero(~(res <= LYAPUNOV_RTOL))[0]
    if bad.size:
        for k in bad:
            try:
                P[k] = solve_lyapunov(Acl[k], K[k], transpose=True, name="closed loop A + B F")
            except (NumericalError, ValueError):
                P[k] = np.nan
        res[bad] = _residual(Acl[bad], P[bad], K[bad])
    return P, res


def _residual(Acl: np.ndarray, P: np.ndarray, K: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        R = np.swapaxes(Acl, 1, 2) @ P + P @ Acl + K
        num = np.linalg.norm(R, axis=(1, 2))
        den = 2 * np.linalg.norm(Acl, axis=(1, 2)) * np.linalg.norm(P, axis=(1, 2)) + np.linalg.norm(K, axis=(1, 2))
        return num / den


def sensitivity_grid(Acl_nominal: np.ndarray, points: int = 160) -> np.ndarray:
    """Log-spaced frequencies (rad/s), shape ``(points,)``, two decades around the nominal loop's modes.

    Parameters
    ----------
    Acl_nominal : ndarray, shape (n, n)
        The nominal closed loop; its eigenvalue moduli set the range.
    points : int
        Number of frequencies.

    Returns
    -------
    ndarray, shape (points,)
        From a hundredth of the smallest mode modulus to a hundred times the largest (rad/s).

    Examples
    --------
    >>> import numpy as np
    >>> w = sensitivity_grid(np.diag([-10.0, -1000.0]), 5)
    >>> float(w[0]), float(w[-1])
    (0.1, 100000.0)
    """
    mod = np.abs(np.linalg.eigvals(Acl_nominal))
    mod = mod[mod > 0]
    lo, hi = (float(mod.min()), float(mod.max())) if mod.size else (1.0, 1.0)
    return np.logspace(math.log10(lo) - 2, math.log10(hi) + 2, int(points))


def _sigma_max(G: np.ndarray, H: np.ndarray, lam: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sigma_max(I + G diag(1/(jw - lam)) H)`` for G (N, m, n), H (N, n, m), lam (N, n), w (N, W)."""
    m = G.shape[1]
    d = 1.0 / (1j * w[:, :, None] - lam[:, None, :])  # (N, W, n)
    S = np.einsum("bik,bwk,bkj->bwij", G, d, H) + np.eye(m)
    gram = np.swapaxes(S.conj(), -1, -2) @ S
    return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[..., -1], 0.0))


def sensitivity_peaks(Acl: np.ndarray, B: np.ndarray, F: np.ndarray, grid: np.ndarray,
                      lam: np.ndarray | None = None, V: np.ndarray | None = None,
                      batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Peak of ``sigma_max(I + F (jw I - Acl)^-1 B)`` for each loop and the frequency of the peak.

    Parameters
    ----------
    Acl : ndarray, shape (N, n, n)
        Hurwitz closed loops.
    B : ndarray, shape (N, n, m)
        Their input matrices.
    F : ndarray, shape (m, n)
        The gain of ``u = F x``.
    grid : ndarray, shape (W,)
        Frequencies (rad/s), increasing.
    lam, V : ndarray, optional
        Eigenvalues (N, n) and eigenvectors (N, n, n) of ``Acl`` if already at hand.
    batch : int
        Loops evaluated at a time (bounds the memory of the frequency responses).

    Returns
    -------
    peak : ndarray, shape (N,)
        ``max_w sigma_max(S(jw))`` of each loop (linear).
    frequency : ndarray, shape (N,)
        rad/s.

    Examples
    --------
    An unstable mass ``q'' = q + u`` under ``u = -2 q - 0.5 q'``:
    ``S = (s^2 - 1)/(s^2 + 0.5 s + 1)``, whose peak is 4 at ``w = 1`` rad/s.

    >>> import numpy as np
    >>> A, B, F = np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[-2.0, -0.5]])
    >>> pk, w = sensitivity_peaks((A + B @ F)[None], B[None], F, np.logspace(-2, 2, 40))
    >>> round(float(pk[0]), 6), round(float(w[0]), 6)
    (4.0, 1.0)
    """
    N = Acl.shape[0]
    if lam is None or V is None:
        lam, V = np.linalg.eig(Acl)
    peak = np.empty(N)
    freq = np.empty(N)
    for s in range(0, N, batch):
        sl = slice(s, min(s + batch, N))
        Vs, ls = V[sl], lam[sl]
        G = F @ Vs
        H = np.linalg.solve(Vs, B[sl].astype(complex))
        modes = np.concatenate([np.abs(ls), np.abs(ls.imag)], axis=1)
        w = np.sort(np.concatenate([np.broadcast_to(grid, (ls.shape[0], grid.size)), modes], axis=1), axis=1)
        val = _sigma_max(G, H, ls, w)
        rows = np.arange(ls.shape[0])
        k = np.argmax(val, axis=1)
        best_v, best_w = val[rows, k], w[rows, k]
        lo = w[rows, np.maximum(k - 1, 0)]
        hi = w[rows, np.minimum(k + 1, w.shape[1] - 1)]
        # Refine between the neighbours of the best sample: three passes of 16 log-spaced points,
        # each narrowing the bracket to the neighbours of its best point (about 1e-4 of the
        # first bracket; the peak is smooth, so the value is then accurate to ~1e-9).
        t = np.linspace(0.0, 1.0, 16)
        for _ in range(3):
            lo = np.where(lo > 0, lo, hi * 1e-3)
            wr = np.exp(np.log(lo)[:, None] + (np.log(hi) - np.log(lo))[:, None] * t)
            vr = _sigma_max(G, H, ls, wr)
            kr = np.argmax(vr, axis=1)
            better = vr[rows, kr] > best_v
            best_v = np.where(better, vr[rows, kr], best_v)
            best_w = np.where(better, wr[rows, kr], best_w)
            lo = wr[rows, np.maximum(kr - 1, 0)]
            hi = wr[rows, np.minimum(kr + 1, t.size - 1)]
        peak[sl] = best_v
        freq[sl] = best_w
    return peak, freq


def monodromy_scale(A: np.ndarray) -> np.ndarray:
    """Norm scale of a Floquet monodromy (its error control): positions 1, velocities ``1 / omega_n``.

    ``omega_n`` is the open-loop natural frequency of the nominal ``A``
    (:func:`mancal.simulation.simulate.natural_frequency`), so that both halves of the state are
    weighed alike.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        The nominal state matrix (positions then velocities).

    Returns
    -------
    ndarray, shape (n,)
        1 for each position, ``1 / omega_n`` (s) for each velocity.

    Examples
    --------
    >>> import mancal
    >>> s = monodromy_scale(mancal.load_system("prototype").A)
    >>> s.shape, float(s[0]), bool(s[-1] < 1e-2)
    ((8,), 1.0, True)
    """
    n = np.asarray(A).shape[0]
    p = n // 2
    return np.r_[np.ones(p), np.full(n - p, 1.0 / natural_frequency(A))]


def floquet_multipliers(A: np.ndarray, B: np.ndarray, F: np.ndarray, omega: np.ndarray, phase: np.ndarray,
                        scale: np.ndarray, tol: float = 1e-6, batch: int = 128) -> np.ndarray:
    """Largest Floquet multiplier modulus of the ripple loop of each scenario, shape ``(N,)``.

    Scenarios whose ripple period needs more than :data:`mancal.guards.FLOQUET_MAX_STEPS` RK4
    steps (``T rho / 0.8``, a very low ``w``) are not integrated: their entry is NaN. The
    monodromies are integrated ``batch`` scenarios at a time, which bounds the memory of the
    vectorised RK4 passes.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
        Averaged state matrices of the scenarios.
    B : ndarray, shape (N, n, m)
        Their averaged input matrices (the ripple modulates them).
    F : ndarray, shape (m, n)
        The gain of ``u = F x`` (A/m, A s/m).
    omega : ndarray, shape (N,)
        Electrical frequency ``w`` of each scenario (rad/s).
    phase : ndarray, shape (N,)
        Ripple phase ``2 beta`` of each scenario (rad).
    scale : ndarray, shape (n,)
        Norm scale of the monodromy's error control (:func:`monodromy_scale`).
    tol : float
        Tolerance of the monodromy integration.
    batch : int
        Scenarios integrated at a time.

    Returns
    -------
    ndarray, shape (N,)
        The largest multiplier modulus of each scenario's ripple loop (``< 1``: stable); NaN
        where the period was not integrated.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.model.evaluate import magnetics
    >>> s = mancal.load_system("prototype")
    >>> F = mancal.design(s, "lqr").F
    >>> mu = floquet_multipliers(s.A[None], s.B[None], F, np.array([s.parameters.w]),
    ...                          np.array([2 * magnetics(s.parameters).beta]), np.r_[np.ones(4), np.full(4, 1e-3)])
    >>> round(float(mu[0]), 4)
    0.1459
    """
    loop = periodic_loop(A, B, F, omega, phase)
    rho = np.max(np.stack([np.abs(np.linalg.eigvals(M)).max(axis=-1)
                           for M in (loop.A0, loop.A0 - loop.A1, loop.A0 + loop.A1)]), axis=0)
    ok = np.nonzero(loop.period * rho / 0.8 <= FLOQUET_MAX_STEPS)[0]
    mu = np.full(A.shape[0], np.nan)
    for s in range(0, ok.size, batch):
        idx = ok[s:s + batch]
        M, _, _, _, _ = fundamental_matrix(periodic_loop(A[idx], B[idx], F, omega[idx], phase[idx]),
                                           scale=scale, tol=tol)
        mu[idx] = np.abs(np.linalg.eigvals(M)).max(axis=-1)
    return mu


def _lyapunov_figures(Acl: np.ndarray, F: np.ndarray, K: np.ndarray, lam: np.ndarray, V: np.ndarray,
                      valid: np.ndarray, stable: np.ndarray, *, x0: np.ndarray, I0: Any, figures: tuple[str, ...],
                      criterion: str, u_op: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The figures of the closed-loop Lyapunov solutions ``P``: ``cost`` and ``current_limit``.

    ``Acl`` (N, n, n) are the closed loops with eigenpairs ``lam`` (N, n), ``V`` (N, n, n),
    ``K = Q + F' R F`` (n, n) the cost weight of ``u = F x`` (``F`` (m, n)) and ``valid``,
    ``stable`` (N,) the masks of :func:`closed_loop_figures`, ``u_op`` (N, m) the operating inputs
    (``None``: zero). Returns ``cost`` and/or ``current_bound`` (A, on ``|u_op + du|``) and
    ``current_limit`` (per unit of ``I0``), each (N,): ``inf`` where unstable, ``nan`` where invalid.
    """
    N, n = Acl.shape[0], Acl.shape[-1]
    out: dict[str, np.ndarray] = {}
    idx = np.nonzero(stable)[0]
    P = np.full((N, n, n), np.nan)
    if idx.size:
        P[idx], _ = lyapunov_stack(Acl[idx], K, lam[idx], V[idx])
    x0 = np.asarray(x0, dtype=float)
    rho = np.einsum("i,bij,j->b", x0, P, x0)
    inf_or_nan = np.where(valid, np.inf, np.nan)
    if "cost" in figures:
        val = rho if criterion == "x0" else np.trace(P, axis1=1, axis2=2) / n
        out["cost"] = np.where(stable, val, inf_or_nan)
    if "current_limit" in figures:
        bound = np.full(N, np.nan)
        if idx.size:
            with np.errstate(all="ignore"):
                Y = np.linalg.solve(P[idx], np.broadcast_to(F.T, (idx.size, n, F.shape[0])))
                q = np.einsum("ij,bji->bi", F, Y)  # f_i' P^-1 f_i, (N, m)
                # du_i = f_i x spans [-r_i, r_i] on the (symmetric) ellipsoid, so |u_op,i + du_i|
                # reaches |u_op,i| + r_i.
                r = np.sqrt(np.maximum(rho[idx, None], 0.0) * np.maximum(q, 0.0))
                offset = 0.0 if u_op is None else np.abs(np.asarray(u_op, dtype=float)[idx])
                bound[idx] = (offset + r).max(axis=1)
        bound = np.where(stable, bound, inf_or_nan)
        out["current_bound"] = bound
        out["current_limit"] = bound / np.asarray(I0, dtype=float) if I0 is not None else bound
    return out


def closed_loop_figures(A: np.ndarray, B: np.ndarray, F: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
                        x0: np.ndarray, I0: Any = None, figures: tuple[str, ...] = ("abscissa", "cost",
                                                                                      "current_limit"),
                        criterion: str = "x0", grid: np.ndarray | None = None,
                        ripple: tuple[np.ndarray, np.ndarray] | None = None, scale: np.ndarray | None = None,
                        floquet_tol: float = 1e-6, u_op: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Evaluate the figures of ``u = F x`` on a stack of plants.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
        State matrices of the ``N`` scenarios (non-finite: an invalid scenario).
    B : ndarray, shape (N, n, m)
        Their input matrices.
    F : ndarray, shape (m, n)
        The gain of ``u = F x`` shared by all (A/m, A s/m for a motor-bearing).
    Q : ndarray, shape (n, n)
        State weight of the cost.
    R : ndarray, shape (m, m)
        Input weight of the cost.
    x0 : ndarray, shape (n,)
        Initial state (state units) of the ``x0`` cost and of the current bound.
    I0 : float or ndarray (N,), optional
        Bias current (A); without it ``current_limit`` is the bound in amperes.
    figures : tuple of str
        Any of ``"abscissa"`` (always computed), ``"cost"``, ``"current_limit"``, ``"floquet"``,
        ``"sensitivity"``.
    criterion : {"x0", "trace"}
    grid : ndarray, optional
        Frequencies of the sensitivity figure (default :func:`sensitivity_grid` of the first loop).
    ripple : (omega (N,), phase (N,)), optional
        Electrical frequency and ``2 beta`` of each scenario: needed by ``"floquet"``.
    scale : ndarray, shape (n,), optional
        Norm scale of the monodromy (only its error control uses it).
    floquet_tol : float
        Tolerance of the monodromy integration (:func:`floquet_multipliers`).
    u_op : ndarray, shape (N, m), optional
        Each scenario's operating input (A), from which ``u = F x`` is a deviation: the current
        bound is on ``|u_op + F x|`` (default zero: a plant linearised at the centre).

    Returns
    -------
    dict of ndarray, each shape (N,)
        ``valid`` (finite model), ``spectral_abscissa``, ``stable`` and, as asked, ``cost``,
        ``current_limit`` and ``current_bound``, ``floquet_multiplier`` and ``floquet_stable``,
        ``sensitivity_peak`` and ``sensitivity_frequency``. Entries of invalid scenarios are NaN
        (``False`` for the booleans).

    Examples
    --------
    The academic LQR gain on the nominal plant and on one twice as stiff:

    >>> import numpy as np, mancal
    >>> acad = mancal.load_system("academic")
    >>> F = mancal.design(acad, "lqr").F
    >>> f = closed_loop_figures(np.stack([acad.A, 2 * acad.A]), np.stack([acad.B] * 2), F, acad.Q, acad.R,
    ...                         x0=np.array([1.0, 0, 0, 0]), figures=("abscissa", "cost"))
    >>> f["stable"].tolist(), f["cost"].round(4).tolist()
    ([True, True], [3.1015, 15.0372])
    """
    N, n = A.shape[0], A.shape[-1]
    F = np.asarray(F, dtype=float)
    valid = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    Acl = np.where(valid[:, None, None], A + B @ F, 0.0)
    lam, V = np.linalg.eig(Acl)
    alpha = np.where(valid, lam.real.max(axis=1), np.nan)
    stable = abscissa_is_hurwitz(alpha, Acl) & valid
    out: dict[str, np.ndarray] = {"valid": valid, "spectral_abscissa": alpha, "stable": stable}
    if "cost" in figures or "current_limit" in figures:
        out.update(_lyapunov_figures(Acl, F, Q + F.T @ R @ F, lam, V, valid, stable, x0=x0, I0=I0,
                                     figures=figures, criterion=criterion, u_op=u_op))
    if "floquet" in figures:
        if ripple is None:
            raise ArgumentError("the floquet figure needs the ripple data (omega, 2 beta) of each scenario")
        mu = np.full(N, np.nan)
        idx = np.nonzero(valid)[0]
        if idx.size:
            s = np.ones(n) if scale is None else scale
            mu[idx] = floquet_multipliers(A[idx], B[idx], F, ripple[0][idx], ripple[1][idx], s, floquet_tol)
        out["floquet_multiplier"] = mu
        out["floquet_stable"] = valid & (mu < 1.0)
    if "sensitivity" in figures:
        peak = np.where(valid, np.inf, np.nan)
        freq = np.full(N, np.nan)
        idx = np.nonzero(stable)[0]
        if idx.size:
            g = sensitivity_grid(Acl[idx[0]]) if grid is None else grid
            peak[idx], freq[idx] = sensitivity_peaks(Acl[idx], B[idx], F, g, lam[idx], V[idx])
        out["sensitivity_peak"] = peak
        out["sensitivity_frequency"] = freq
    return out


def scenario_figures(prep: Any, A: np.ndarray, B: np.ndarray, I0: Any,
                     ripple: Any, u_op: np.ndarray | None = None,
                     values: Any = None) -> dict[str, np.ndarray]:
    """The figures of a stack of plants: the controller's loop, or the state feedback's figures.

    Parameters
    ----------
    prep : mancal.sweep.run.PreparedSweep
        The prepared sweep: its gain or controller, weights, ``x0`` and the figures asked.
    A : ndarray, shape (N, n, n)
        State matrices of the ``N`` scenarios.
    B : ndarray, shape (N, n, m)
        Their input matrices.
    I0 : float, ndarray (N,) or None
        Bias current (A) of each plant.
    ripple : (omega (N,), phase (N,)) or None
        The ripple data of the Floquet figure (:meth:`BatchedModel.ripple`).
    u_op : ndarray, shape (N, m), optional
        The operating inputs (A) of each scenario (:meth:`BatchedModel.linearised`); the
        current bound is on ``u_op + du``.
    values : mapping of str to ndarray of shape (N,), optional
        The scenarios' parameter values: a controller file's voltage amplifier takes each
        scenario's coil rows from them (:func:`mancal.sweep.loops.loop_figures`).

    Returns
    -------
    dict of ndarray, each shape (N,)
        :func:`closed_loop_figures` or :func:`mancal.sweep.loops.loop_figures`.

    Examples
    --------
    >>> from mancal.sweep.run import prepare_sweep
    >>> from mancal.sweep.spec import load_spec
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> P = prep.model.nominal[None]
    >>> lin = prep.model.linearised(P)
    >>> f = scenario_figures(prep, lin.A, lin.B, prep.I0, None, lin.u)
    >>> bool(f["stable"][0]), sorted(f)[:3]
    (True, ['cost', 'current_bound', 'current_limit'])
    """
    if prep.loop is not None:
        return loop_figures(A, B, prep.loop, values)
    spec = prep.spec
    return closed_loop_figures(A, B, prep.F, prep.Q, prep.R, x0=prep.x0, I0=I0, figures=spec.figures,
                               criterion=spec.criterion, grid=prep.grid, ripple=ripple, scale=prep.scale,
                               floquet_tol=spec.floquet_tol, u_op=u_op)
