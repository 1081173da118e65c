"""The checked continuous-time algebraic Riccati equation (CARE) of LQR.

Sign convention: ``care(A, B, Q, R)`` returns the stabilizing ``P`` with
``A'P + PA - P B R^-1 B' P + Q = 0``; the LQR gain for ``u = F x`` is then
``F = -R^-1 B' P`` (python-control's ``K`` is ``-F`` because it uses ``u = -K x``).
A CARE without a stabilizing solution is refused (:class:`NotStabilizableError` from a PBH
test, or :class:`~mancal.linalg.lyapunov.UnstableError` if the computed closed loop is not
Hurwitz, e.g. when ``(Q, A)`` has an unobservable mode on the imaginary axis).

How the solution is computed
----------------------------
*Riccati*: :func:`scipy.linalg.solve_continuous_are` (Schur method on the balanced
Hamiltonian), then Newton-Kleinman steps ``A_k' dP + dP A_k = -Res(P_k)``,
``A_k = A - B R^-1 B' P_k``, with the residual in compensated arithmetic. The Schur method
is not backward stable in general (on random systems its relative residual reached ``1e-6``
where the refined solution's is ``1e-12``, and its ``P`` was off by up to ``6e-6``
relative against a 40-digit solution, the refined one by ``2e-16``); one to three Newton
steps fix that. The residual that drives them is that of the given data: the quadratic
term is ``(P B) R^-1 (P B)'`` with ``R^-1 (P B)'`` solved and corrected in compensated
arithmetic (a residual with the rounded ``B R^-1/2`` is the residual of a perturbed
equation, whose solution is ``cond * eps`` away). :func:`care_cost` gives the optimal cost
``tr(P W)`` with an error estimate. Where a solve fails, :func:`hamiltonian_diagnosis` says
whether a stabilizing solution exists and whether double precision can resolve it.

Residual checks that do not refuse good answers
-----------------------------------------------
For the Riccati equation the residual is formed without the rounding error of forming
``P (B R^-1 B') P``: with ``R = L L'`` and ``B~ = B L^-T``,
``Res = S + S' - (P B~)(P B~)' + Q``, ``S = A' P`` (exactly symmetric), and the relative
residual is ``||Res||_F / (2 ||A||_F ||P||_F + ||P B~||_F^2 + ||Q||_F)``. Even the exactly
rounded solution ``P* + E``, ``|E| <= eps |P*|``, has residual ``A_cl' E + E A_cl``, and
``||A_cl||`` can exceed ``||A||`` by orders of magnitude (a large gain, ``P`` large in
directions ``B`` does not reach). The tolerance is therefore scaled by the conditioning of
the residual at ``P``::

    kappa = || |A'||P| + |P||A| + |P B~||P B~|' + |Q| + |A_cl'||P| + |P||A_cl| ||_F / denominator
    tolerance = rtol * max(1, kappa)

(``kappa`` is the componentwise size of everything rounding can put into the residual,
relative to its normwise scale). On 1400 random systems (n = 2..12, m = 1..n, seven
structures) the refined residual was at most ``0.22 n eps kappa`` -- a factor of 4000 below
the tolerance -- while a ``P`` wrong by ``1e-8`` relative is refused. A
:class:`RiccatiResidualError` names the residual, the tolerance, ``kappa`` and the
refinement steps tried.
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import NumericalError
from mancal.linalg.compensated import DD_EPS, add_correction, dd_sum, matmul_dd
from mancal.linalg.lyapunov import (LyapunovCost, LyapunovResidualError, ResidualCheck, UnstableError, check_matrix,
                                    default_rtol)
# The Newton-Kleinman refinement reuses the Lyapunov solver's Schur-form operator.
from mancal.linalg.schur_lyapunov import LyapunovOperator
from mancal.linalg.stability import hurwitz_margin, is_hurwitz
from mancal.linalg.weights import check_weight

__all__ = [
    "NotStabilizableError",
    "RiccatiResidualError",
    "care",
    "care_refine",
    "care_cost",
    "care_residual",
    "care_check",
    "check_stabilizable",
    "hamiltonian_diagnosis",
]

_EPS = float(np.finfo(float).eps)
#: Largest ratio of successive Newton-Kleinman corrections for a step to be kept.
NEWTON_CONTRACTION = 0.5
#: A Newton-Kleinman step is also kept when it reduces the compensated residual this much.
RESIDUAL_DROP = 0.25
#: Newton-Kleinman steps of :func:`care` at most.
CARE_REFINE_STEPS = 8


class NotStabilizableError(NumericalError):
    """``(A, B)`` is not stabilizable: some eigenvalue with ``Re >= 0`` is uncontrollable.

    Attributes
    ----------
    eigenvalue : complex
        An uncontrollable eigenvalue in the closed right half-plane.
    """

    def __init__(self, message: str, eigenvalue: complex):
        self.eigenvalue = complex(eigenvalue)
        super().__init__(message)


class RiccatiResidualError(LyapunovResidualError):
    """The Riccati solution stays inaccurate after Newton-Kleinman refinement.

    Attributes
    ----------
    residual, rtol : float
        Relative residual and the tolerance it exceeded (already scaled by ``kappa``).
    kappa : float
        Conditioning factor of the residual (see the module docstring).
    refinements : int
        Newton-Kleinman steps tried.
    """

    def __init__(self, message: str, residual: float, rtol: float, kappa: float, refinements: int):
        self.kappa = float(kappa)
        self.refinements = int(refinements)
        super().__init__(message, residual, rtol)


def _input_factor(B: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``B~ = B L^-T`` with ``R = L L'``, so that ``B R^-1 B' = B~ B~'``."""
    L = np.linalg.cholesky(0.5 * (R + R.T))
    return np.asarray(scipy.linalg.solve_triangular(L, B.T, lower=True).T)


def _care_parts(A: np.ndarray, Bt: np.ndarray, Q: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Residual (rounding-aware form), its scale, and the conditioning factor kappa."""
    PB = P @ Bt
    S = A.T @ P
    res = S + S.T - PB @ PB.T + Q
    res = 0.5 * (res + res.T)
    scale = 2.0 * float(np.linalg.norm(A)) * float(np.linalg.norm(P)) + float(np.linalg.norm(PB)) ** 2 \
        + float(np.linalg.norm(Q))
    aP, aPB = np.abs(P), np.abs(PB)
    Acl = A - Bt @ PB.T
    t = np.abs(A.T) @ aP
    c = np.abs(Acl.T) @ aP
    terms = t + t.T + aPB @ aPB.T + np.abs(Q) + c + c.T
    kappa = float(np.linalg.norm(terms)) / scale if scale > 0 else 1.0
    return res, scale, kappa


def care_residual(A: Any, B: Any, Q: Any, R: Any, P: Any) -> float:
    """Relative residual of ``A'P + PA - P B R^-1 B' P + Q = 0`` (rounding-aware form).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight.
    R : array_like, shape (m, m)
        Positive definite.
    P : array_like, shape (n, n)
        The computed solution to check.

    Returns
    -------
    float
        ``||Res||_F / (2 ||A||_F ||P||_F + ||P B~||_F^2 + ||Q||_F)`` with
        ``Res = A'P + PA - (P B~)(P B~)' + Q``, ``B~ = B L^-T``, ``R = L L'``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.riccati import care_residual
    >>> # x' = u, cost x^2 + u^2: P = 1.
    >>> care_residual([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]])
    0.0
    """
    A, B, Q, R, P = (np.asarray(M, dtype=float) for M in (A, B, Q, R, P))
    res, scale, _ = _care_parts(A, _input_factor(B, R), Q, P)
    return float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))


def care_check(A: Any, B: Any, Q: Any, R: Any, P: Any, rtol: float | None = None) -> ResidualCheck:
    """Residual check of a Riccati solution, tolerance scaled by the conditioning ``kappa``.

    Parameters
    ----------
    A, B, Q, R, P : array_like, shapes (n, n), (n, m), (n, n), (m, m), (n, n)
        As in :func:`care_residual`.
    rtol : float, optional
        Default :func:`default_rtol`; the tolerance is ``rtol * max(1, kappa)``.

    Returns
    -------
    ResidualCheck
        The relative residual, the conditioning ``kappa`` and the tolerance applied.

    Examples
    --------
    >>> from mancal.linalg.riccati import care_check
    >>> care_check([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]]).ok
    True
    >>> care_check([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.001]]).ok
    False
    """
    A, B, Q, R, P = (np.asarray(M, dtype=float) for M in (A, B, Q, R, P))
    res, scale, kappa = _care_parts(A, _input_factor(B, R), Q, P)
    r = float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))
    tol = (default_rtol(A.shape[0]) if rtol is None else float(rtol)) * max(1.0, kappa)
    return ResidualCheck(r, kappa, tol)


class _QuadraticTerm:
    """``P B R^-1 B' P`` of the exact ``B`` and ``R``, for compensated Riccati residuals.

    ``B~ = B L^-T`` (:func:`_input_factor`) is rounded: a residual formed with it is the
    residual of a Riccati equation with a perturbed ``B R^-1 B'``, whose solution differs
    from the true one by ``cond * eps``. On a smallR system (``R ~ 1e-6``, cost ``2.4e9``)
    that moved the refined ``P`` and the optimal cost by ``2.5e-12`` relative, five times the
    stated error estimate. Here ``Z = R^-1 (P B)'`` is solved and corrected once with a
    compensated residual, so the term is accurate to about ``eps^2 + (m cond(R) eps)^2``.
    """

    def __init__(self, B: np.ndarray, R: np.ndarray):
        self.B = B
        self.R = 0.5 * (R + R.T)
        self.factor = scipy.linalg.cho_factor(self.R, lower=True)
        m = R.shape[0]
        #: Relative accuracy of ``Z`` after the one correction.
        self.z_eps = (4.0 * m * float(np.linalg.cond(self.R)) * _EPS) ** 2

    def parts(self, Ph: np.ndarray, Pl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(qh, ql, extra)`` with ``qh + ql + extra = P B R^-1 B' P`` for ``P = Ph + Pl``."""
        kh, kl = matmul_dd(Ph, self.B)
        kl = kl + Pl @ self.B  # P B = kh + kl
        z0 = scipy.linalg.cho_solve(self.factor, kh.T)
        rh, rl = matmul_dd(self.R, z0)
        z1 = scipy.linalg.cho_solve(self.factor, dd_sum([kh.T, kl.T, -rh, -rl]))  # Z = z0 + z1
        qh, ql = matmul_dd(kh, z0)
        return qh, ql, kh @ z1 + kl @ z0


def _dd_care_residual(A: np.ndarray, quad: _QuadraticTerm, Q: np.ndarray, Ph: np.ndarray,
                      Pl: np.ndarray) -> np.ndarray:
    """``A'P + PA - P B R^-1 B' P + Q`` for ``P = Ph + Pl``, compensated, rounded to double."""
    sh, sl = matmul_dd(A.T, Ph)
    small = A.T @ Pl
    qh, ql, extra = quad.parts(Ph, Pl)
    R = dd_sum([sh, sh.T, -qh, Q, sl, sl.T, small, small.T, -ql, -extra])
    return 0.5 * (R + R.T)


def care_refine(A: Any, B: Any, Q: Any, R: Any, P0: Any, *, steps: int = CARE_REFINE_STEPS,
                rtol: float | None = None) -> tuple[np.ndarray, ResidualCheck]:
    """Newton-Kleinman refinement of an approximate stabilizing Riccati solution.

    Each step solves ``A_k' dP + dP A_k = -Res(P_k)``, ``A_k = A - B R^-1 B' P_k``, with the
    residual in compensated arithmetic; it stops when the correction is below the rounding of
    ``P``, when it stops contracting, or when ``A_k`` is not Hurwitz. The iterate with the
    smallest residual is returned.

    Parameters
    ----------
    A, B, Q, R : array_like, shapes (n, n), (n, m), (n, n), (m, m)
        As in :func:`care`.
    P0 : array_like, shape (n, n)
        Starting approximation (e.g. from the Schur method).
    steps : int
        Newton steps at most.
    rtol : float, optional
        For the returned check.

    Returns
    -------
    P : ndarray, shape (n, n)
        The iterate with the smallest residual, symmetric.
    check : ResidualCheck
        Of ``P``, with ``refinements`` the number of steps that produced it.

    Examples
    --------
    >>> from mancal.linalg.riccati import care_refine
    >>> P, chk = care_refine([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.2]])
    >>> round(float(P[0, 0]), 15), chk.ok, chk.refinements > 0
    (1.0, True, True)
    """
    A, B, Q, R = (np.asarray(M, dtype=float) for M in (A, B, Q, R))
    P0 = 0.5 * (np.asarray(P0, dtype=float) + np.asarray(P0, dtype=float).T)
    P = P0
    Bt = _input_factor(B, R)
    quad = _QuadraticTerm(B, R)
    n = A.shape[0]
    base = default_rtol(n) if rtol is None else float(rtol)

    def check(Pc: np.ndarray, k: int) -> ResidualCheck:
        res, scale, kappa = _care_parts(A, Bt, Q, Pc)
        r = float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))
        return ResidualCheck(r if np.isfinite(r) else np.inf, kappa, base * max(1.0, kappa), k)

    first = check(P, 0)
    # Newton-Kleinman with compensated residuals. As in the Lyapunov refinement, a step is
    # kept once the next correction confirms the contraction (quadratic far from the
    # solution, about cond * eps near it); a correction that does not contract is noise.
    # Far from the solution a Newton step is confirmed by a large drop of the (accurately
    # formed) residual instead: the first step from a P wrong by 1e-8 moved it by 1e-4, and
    # so did the second, before quadratic convergence set in.
    Ph, Pl = P, np.zeros_like(P)
    used = 0
    pending: np.ndarray | None = None
    last = np.inf
    last_res = np.inf
    for _ in range(int(steps) + 1):
        bh, bl = (Ph, Pl) if pending is None else add_correction(Ph, Pl, pending)
        Pc = bh + bl
        Acl = A - Bt @ (Bt.T @ Pc)
        if not np.all(np.isfinite(Acl)) or not is_hurwitz(Acl):
            break  # Newton-Kleinman needs a stabilizing iterate; a pending step is dropped
        Res = _dd_care_residual(A, quad, Q, bh, bl)
        res_norm = float(np.linalg.norm(Res))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            dP = LyapunovOperator(Acl.T).solve(-Res)
        dP = 0.5 * (dP + dP.T)
        size = float(np.linalg.norm(dP))
        if not np.isfinite(size):
            break
        if pending is not None:
            if not (size <= NEWTON_CONTRACTION * last or res_norm <= RESIDUAL_DROP * last_res):
                break
            Ph, Pl, used = bh, bl, used + 1
            pending = None
        last_res = res_norm
        if size <= 4.0 * _EPS * float(np.linalg.norm(Pc)):
            Ph, Pl = add_correction(Ph, Pl, dP)
            used += 1
            break
        if used >= steps:
            break
        pending, last = dP, size
    P = Ph + Pl
    P = 0.5 * (P + P.T)
    final = check(P, used)
    if not final.ok and first.residual < final.residual:
        return np.asarray(P0, dtype=float), first
    return P, final


def care_cost(A: Any, B: Any, Q: Any, R: Any, P: Any, W: Any) -> LyapunovCost:
    """Optimal LQ cost ``tr(P W)`` of a Riccati solution, with an a-posteriori error estimate.

    The Riccati map's derivative at ``P`` is the Lyapunov operator of the closed loop
    ``A_cl = A - B R^-1 B' P``, so ``tr(P W) - tr(P* W) = <M, Res>`` to first order, with
    ``A_cl M + M A_cl' = W`` and ``Res`` the (compensated) Riccati residual of ``P``.

    This is the infimum of the cost over all gains. The cost of the computed LQR gain
    ``F = -R^-1 B' P`` itself (:func:`lyapunov_cost` of ``A + B F``) is larger by
    ``tr((F - F*)' R (F - F*) L)``: on an ill-conditioned loop (``||A_F|| ~ 1e7``) the mere
    rounding of ``F`` to double precision raises it by ``1e-7`` relative, so a structured
    ("full") gain found by minimizing the cost directly may be cheaper than the LQR gain --
    but never cheaper than this value, beyond the two error estimates.

    Parameters
    ----------
    A, B, Q, R : array_like, shapes (n, n), (n, m), (n, n), (m, m)
        As in :func:`care`.
    P : array_like, shape (n, n)
        Stabilizing Riccati solution (from :func:`care`).
    W : array_like, shape (n, n)
        Initial-state weight (``I/n`` for ``tr(P)/n``).

    Returns
    -------
    LyapunovCost
        ``M`` is the adjoint above; ``refinements`` is 0.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.riccati import care, care_cost
    >>> A, B = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]
    >>> P = care(A, B, np.eye(2), [[1.0]])
    >>> c = care_cost(A, B, np.eye(2), [[1.0]], P, np.eye(2) / 2)
    >>> round(c.value, 12), bool(c.rel_error < 1e-14)  # tr(P)/2 = sqrt(3)
    (1.732050807569, True)
    """
    A, B, Q, R, P, W = (np.asarray(X, dtype=float) for X in (A, B, Q, R, P, W))
    n = A.shape[0]
    Bt = _input_factor(B, R)
    PB = P @ Bt
    Acl = A - Bt @ PB.T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        M = LyapunovOperator(Acl.T).solve(W, adjoint=True)
    quad = _QuadraticTerm(B, R)
    Res = _dd_care_residual(A, quad, Q, P, np.zeros_like(P))
    aP, aPB, aM = np.abs(P), np.abs(PB), np.abs(M)
    t = np.abs(A.T) @ aP
    terms = t + t.T + aPB @ aPB.T + np.abs(Q)
    value = float(np.sum(P * W))
    # First order <M, Res> plus the rounding of Res itself: the compensated products
    # (4 n eps^2 of the terms) and the solve of R^-1 (P B)' (z_eps of the quadratic term).
    err = (abs(float(np.sum(M * Res))) + 4.0 * n * DD_EPS * float(np.sum(aM * terms))
           + quad.z_eps * float(np.sum(aM * (aPB @ aPB.T))) + n * _EPS * float(np.sum(aP * np.abs(W))))
    rel = err / abs(value) if value != 0 else (0.0 if err == 0 else float("inf"))
    return LyapunovCost(value=value, rel_error=float(rel) if np.isfinite(rel) else float("inf"), P=P, M=M,
                        refinements=0)


def check_stabilizable(A: Any, B: Any) -> None:
    """PBH test: raise :class:`NotStabilizableError` if ``(A, B)`` is not stabilizable.

    For every eigenvalue ``lam`` of ``A`` with ``Re(lam) >= -margin`` (see
    :func:`mancal.linalg.stability.hurwitz_margin`), ``[A - lam I, B]`` must have full row
    rank ``n``; rank is decided by the smallest singular value against ``n eps ||[A, B]||``
    scaled by 1e3 (the accuracy of a computed eigenvalue limits how small that singular value
    can be made).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.

    Raises
    ------
    NotStabilizableError
        An eigenvalue of ``A`` on or right of ``-margin`` is uncontrollable; the message names it
        and the PBH singular value.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.riccati import check_stabilizable
    >>> check_stabilizable(np.diag([1.0, -1.0]), np.array([[1.0], [0.0]]))  # fine: returns None
    >>> check_stabilizable(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mancal.linalg.riccati.NotStabilizableError: (A, B) is not stabilizable: eigenvalue 1+0j of A is ...
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    eigs = np.linalg.eigvals(A)
    margin = hurwitz_margin(A)
    scale = max(float(np.linalg.norm(np.hstack([A, B]))), 1.0)
    tol = 1e3 * n * _EPS * scale
    for lam in eigs[eigs.real >= -margin]:
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin <= tol:
            raise NotStabilizableError(
                f"(A, B) is not stabilizable: eigenvalue {lam.real:.6g}{lam.imag:+.6g}j of A is "
                f"uncontrollable (PBH: smallest singular value of [A - lam I, B] is {smin:.3g})", lam)


def care(A: Any, B: Any, Q: Any, R: Any, *, rtol: float | None = None,
         refine: int = CARE_REFINE_STEPS) -> np.ndarray:
    """Stabilizing solution of the continuous algebraic Riccati equation.

    Solves ``A'P + PA - P B R^-1 B' P + Q = 0`` with :func:`scipy.linalg.solve_continuous_are`,
    refines it by Newton-Kleinman steps (:func:`care_refine`) and checks: ``(A, B)``
    stabilizable (PBH), residual (:func:`care_check`), ``A - B R^-1 B' P`` Hurwitz.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Symmetric positive definite.
    rtol : float, optional
        Relative residual tolerance, default :func:`default_rtol`; scaled by ``kappa``.
    refine : int
        Newton-Kleinman steps at most (``0``: the Schur solution as it is).

    Returns
    -------
    P : ndarray, shape (n, n)
        Symmetric; the optimal gain for ``u = F x`` is ``F = -R^-1 B' P``.

    Raises
    ------
    ArgumentError
        Bad shapes, non-finite entries, non-symmetric or indefinite weights.
    NotStabilizableError
        An unstable (or marginal) eigenvalue of ``A`` is uncontrollable.
    UnstableError
        The computed closed loop is not Hurwitz (no stabilizing solution, e.g. ``(Q, A)``
        has an unobservable mode on the imaginary axis).
    RiccatiResidualError
        The residual stays above the tolerance after the refinement (a
        :class:`LyapunovResidualError`).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.riccati import care
    >>> # Double integrator, Q = I, R = 1: P = [[sqrt(3), 1], [1, sqrt(3)]].
    >>> P = care([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    >>> bool(np.allclose(P, [[np.sqrt(3), 1.0], [1.0, np.sqrt(3)]], rtol=1e-14))
    True
    """
    A = check_matrix(A, "A", square=True)
    n = A.shape[0]
    B = check_matrix(B, "B", (n, None))
    m = B.shape[1]
    Q = check_weight(check_matrix(Q, "Q", (n, n)), "Q")
    R = check_weight(check_matrix(R, "R", (m, m)), "R", definite=True)
    check_stabilizable(A, B)
    try:
        P0 = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise UnstableError(f"the Riccati equation has no stabilizing solution ({exc}; "
                            f"{hamiltonian_diagnosis(A, B, Q, R)})", np.linalg.eigvals(A)) from None
    P, chk = care_refine(A, B, Q, R, P0, steps=int(refine), rtol=rtol)
    if not chk.ok:
        raise RiccatiResidualError(
            f"Riccati solve failed its residual check after {chk.refinements} Newton-Kleinman "
            f"refinement step(s): relative residual {chk.residual:.3g} > tolerance {chk.tolerance:.3g} "
            f"(rtol {chk.tolerance / max(1.0, chk.kappa):.3g} times the residual's conditioning "
            f"factor {max(1.0, chk.kappa):.3g}); {hamiltonian_diagnosis(A, B, Q, R)}",
            chk.residual, chk.tolerance, chk.kappa, chk.refinements)
    Acl = A - B @ np.linalg.solve(R, B.T @ P)
    if not is_hurwitz(Acl):
        raise UnstableError("the Riccati solution does not stabilize (is (Q, A) detectable?); "
                            f"{hamiltonian_diagnosis(A, B, Q, R)}", np.linalg.eigvals(Acl))
    return P


def hamiltonian_diagnosis(A: Any, B: Any, Q: Any, R: Any) -> str:
    """Why a Riccati solve failed, read off the Hamiltonian ``[[A, -B R^-1 B'], [-Q, -A']]``.

    The stabilizing solution exists when no eigenvalue of the Hamiltonian lies on the imaginary
    axis (for stabilizable ``(A, B)``); it is ``P = U21 U11^-1`` with ``[U11; U21]`` an
    orthonormal basis of the stable invariant subspace (from the ordered Schur form of the
    symplectically balanced Hamiltonian). ``cond(U11)`` near ``1/eps`` means that ``P`` is not
    resolved in double precision whatever the method: for ``lqr_hard_n12m1`` (``n = 12``,
    ``m = 1``, six unstable modes) the exact ``P`` has ``||P|| = 2e19`` and condition number
    ``4e21`` (``5e18`` diagonally scaled), rounded to double it is indefinite, and the closed
    loop's eigenvector matrix has condition number ``3e18``: its double-precision eigenvalues
    (of the correctly rounded optimal gain's closed loop, exactly Hurwitz) reach ``+20``.

    Parameters
    ----------
    A, B, Q, R : array_like, shapes (n, n), (n, m), (n, n), (m, m)
        As in :func:`care` (checked there).

    Returns
    -------
    str
        One sentence: the Hamiltonian's distance from the imaginary axis and, where the
        solution exists, ``cond(U11)`` and what it means.

    Examples
    --------
    >>> from mancal.linalg.riccati import hamiltonian_diagnosis
    >>> hamiltonian_diagnosis([[0.0]], [[1.0]], [[1.0]], [[1.0]])  # doctest: +ELLIPSIS
    'the Hamiltonian eigenvalues are at least 1 from the imaginary axis, so the stabilizing solution exists; ...'
    """
    A, B, Q, R = (np.asarray(X, dtype=float) for X in (A, B, Q, R))
    n = A.shape[0]
    Bt = _input_factor(B, R)
    H = np.block([[A, -Bt @ Bt.T], [-Q, -A.T]])
    ev = np.linalg.eigvals(H)
    gap = float(np.min(np.abs(ev.real)))
    # Imaginary-axis eigenvalues of a Hamiltonian come in coalescing pairs (a Jordan block),
    # which rounding splits by about sqrt(eps ||H||): closer than that is "on the axis".
    if gap <= np.sqrt(_EPS) * max(float(np.linalg.norm(H)), 1.0):
        return (f"the Hamiltonian has an eigenvalue {gap:.3g} from the imaginary axis (within sqrt(eps) ||H|| of "
                f"it): there is no stabilizing solution, or none that double precision can tell from a marginal one")
    # Symplectic balancing diag(D, D^-1) keeps the Hamiltonian structure (and U11's meaning).
    _, (s, _) = scipy.linalg.matrix_balance(H, permute=False, separate=True)
    e = np.round((np.log2(s[n:]) - np.log2(s[:n])) / 2)
    d = 2.0 ** np.r_[-e, e]
    _, U, _ = scipy.linalg.schur((H / d[:, None]) * d[None, :], sort="lhp")
    cond = float(np.linalg.cond(U[:n, :n]))
    head = (f"the Hamiltonian eigenvalues are at least {gap:.3g} from the imaginary axis, so the stabilizing "
            f"solution exists; ")
    if not np.isfinite(cond) or cond >= 1e-2 / _EPS:
        return head + (f"its invariant-subspace basis has cond(U11) = {cond:.2g}, at the limit of double precision "
                       f"(1/eps = {1 / _EPS:.2g}): P and the closed loop A - B R^-1 B'P are not resolved in double "
                       f"precision")
    return head + f"its invariant-subspace basis has cond(U11) = {cond:.2g}"
