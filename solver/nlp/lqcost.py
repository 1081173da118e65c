"""The structured LQ cost ``J(theta) = tr(P W)``, its exact gradient and Hessian, and scaling.

For a gain ``F(theta) = F0 + sum_k theta_k E_k`` and closed loop ``A_F = A + B F``,

    A_F' P + P A_F + Q + F' R F = 0,      J = tr(P W),
    A_F L + L A_F' + W = 0,               dJ/dF = 2 (R F + B' P) L,   g_k = <dJ/dF, E_k>,

(Yudilevitch's gradient, SPEC section 5.3). The Hessian comes from the second-order adjoint:
along a direction ``D = sum_l v_l E_l``, with ``dA = B D``,

    A_F' dP + dP A_F + dA' P + P dA + D' R F + F' R D = 0,
    A_F dL + dL A_F' + dA L + L dA' = 0,
    d(dJ/dF) = 2 (R D + B' dP) L + 2 (R F + B' P) dL,      (H v)_k = <d(dJ/dF), E_k>,

two more Lyapunov solves per direction; the full Hessian comes from the forward sensitivities
``dP_k`` (``k + 1`` solves). All of it is the one LQ engine
(:class:`mancal.nlp.lq_engine.LQEngine`, state feedback ``C = I``, continuous, ``"schur"``
solver): the solves at one ``theta`` share a single real Schur form ``A_F = U T U'`` and are
done *in the Schur basis* (``P = U P^ U'`` etc.; traces and inner products are invariant under
the orthogonal change), so each solve is one quasi-triangular Sylvester solve (LAPACK
``dtrsyl``) and no back-transformation is needed. The Schur form also gives the closed-loop
eigenvalues, hence the stability test, for free. This module keeps the problem container, the
:class:`Evaluation` record and the scaling.

:func:`scale_problem` rescales time, states and inputs so that the prototype's ``1e5 s^-2``
stiffnesses do not ruin the conditioning; the parameters keep their physical meaning up to a
per-parameter factor and the cost is invariant up to a known constant.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from mancal.errors import ArgumentError
from mancal.linalg.lyapunov import compensated_lyapunov_residual
from mancal.linalg.second_order import second_order_blocks
from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop, LQPoint, schur_lyapunov_solve

_EPS = float(np.finfo(float).eps)

__all__ = [
    "LQProblem",
    "Evaluation",
    "Scaling",
    "evaluate",
    "hessian_vector",
    "cost_sensitivities",
    "derivatives",
    "TraceCost",
    "scale_problem",
    "closed_loop_eigenvalues",
    "cost_error",
    "schur_lyapunov_solve",
]


@dataclass(frozen=True)
class LQProblem:
    """Data of a structured LQ problem.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    W : ndarray, shape (n, n)
        Weight of the initial states, ``E[x0 x0']``; PSD, may be rank one.
    basis : ndarray, shape (k, m, n)
    offset : ndarray, shape (m, n)
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    W: np.ndarray = field(repr=False)
    basis: np.ndarray = field(repr=False)
    offset: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def k(self) -> int:
        return self.basis.shape[0]

    def gain(self, theta: np.ndarray) -> np.ndarray:
        """``F(theta)``, shape (m, n)."""
        return self.offset + np.tensordot(theta, self.basis, axes=1)

    def shifted(self, s: float) -> "LQProblem":
        """The same problem for ``A - s I`` (used by the stabilization phase)."""
        return replace(self, A=self.A - s * np.eye(self.n))

    @cached_property
    def engine(self) -> LQEngine:
        """The LQ engine of this problem: state feedback, continuous, Schur-basis solves (built
        once per problem).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.nlp.lqcost import LQProblem
        >>> pb = LQProblem(A=np.array([[-1.0]]), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
        ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
        >>> eng = pb.engine
        >>> eng.cost(eng.point([-1.0]), pb.W)
        0.5
        """
        return LQEngine(LQLoop(A=self.A, B=self.B, C=None, Q=self.Q, R=self.R),
                        AffineGain(offset=self.offset, basis=self.basis), solver="schur",
                        name="closed loop A + B F")


@dataclass(frozen=True)
class Evaluation:
    """Everything known at one ``theta``.

    Attributes
    ----------
    theta : ndarray, shape (k,)
    F : ndarray, shape (m, n)
    eigenvalues : ndarray, shape (n,), complex
    abscissa : float
        Largest real part of the closed-loop eigenvalues.
    stable : bool
        ``A + B F`` Hurwitz by the package's one definition
        (:func:`mancal.linalg.stability.abscissa_is_hurwitz`) and the cost finite.
    J : float
        ``tr(P W)``; ``inf`` when not stable.
    gradient : ndarray, shape (k,) or None
    hessian : ndarray, shape (k, k) or None
    """

    theta: np.ndarray
    F: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    abscissa: float
    stable: bool
    J: float
    gradient: np.ndarray | None = None
    hessian: np.ndarray | None = field(default=None, repr=False)
    # Schur-basis quantities kept for further derivatives at the same point (ndarrays; None
    # where not computed -- typed Any because every use is behind a stability or order check).
    T: Any = field(default=None, repr=False)
    U: Any = field(default=None, repr=False)
    Bh: Any = field(default=None, repr=False)
    Fh: Any = field(default=None, repr=False)
    Eh: Any = field(default=None, repr=False)
    Ph: Any = field(default=None, repr=False)
    Lh: Any = field(default=None, repr=False)
    Nh: Any = field(default=None, repr=False)
    point: LQPoint | None = field(default=None, repr=False)

    def P(self) -> np.ndarray:
        """The Lyapunov solution ``P`` in the problem's coordinates, shape (n, n)."""
        return self.U @ self.Ph @ self.U.T

    def L(self) -> np.ndarray:
        """The adjoint ``L`` (``A_F L + L A_F' + W = 0``), shape (n, n)."""
        return self.U @ self.Lh @ self.U.T


def closed_loop_eigenvalues(A: np.ndarray, B: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``A + B F``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Input matrix.
    F : ndarray, shape (m, n)
        State-feedback gain, ``u = F x``.

    Returns
    -------
    ndarray, shape (n,), complex
        The closed-loop eigenvalues (in the time unit of ``A``, e.g. 1/s), unordered.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import closed_loop_eigenvalues
    >>> closed_loop_eigenvalues(np.zeros((1, 1)), np.eye(1), np.array([[-2.0]]))
    array([-2.])
    """
    return np.linalg.eigvals(A + B @ F)


def evaluate(problem: LQProblem, theta: np.ndarray, order: int = 0) -> Evaluation:
    """Cost (``order=0``), gradient (1) and Hessian (2) at ``theta``.

    Unstable gains get ``J = inf`` and no derivatives.

    Parameters
    ----------
    problem : LQProblem
        The structured LQ problem.
    theta : ndarray, shape (k,)
        The gain parameters, ``F = offset + sum_k theta_k basis[k]``.
    order : {0, 1, 2}
        Highest derivative wanted.

    Returns
    -------
    Evaluation
        The gain, the closed-loop eigenvalues, the cost and (for a stable gain) the
        derivatives asked for.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> # x' = u, u = theta x, cost int x^2 + u^2 from x0 = 1: J = -(1 + theta^2) / (2 theta).
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> e = evaluate(pb, np.array([-2.0]), order=2)
    >>> e.J, e.gradient.tolist(), e.hessian.tolist()
    (1.25, [-0.375], [[0.125]])
    >>> evaluate(pb, np.array([1.0])).J
    inf
    """
    theta = np.asarray(theta, dtype=float)
    engine = problem.engine
    pt = engine.point(theta)
    if not np.all(np.isfinite(pt.Acl)):
        return Evaluation(theta, pt.F, pt.eigenvalues, float("inf"), False, float("inf"), point=pt)
    J = engine.cost(pt, problem.W)
    if not (pt.stable and np.isfinite(J)):
        return Evaluation(theta, pt.F, pt.eigenvalues, pt.stability, False, float("inf"), T=pt.T, U=pt.U,
                          point=pt)
    e = Evaluation(theta, pt.F, pt.eigenvalues, pt.stability, True, J, T=pt.T, U=pt.U, Bh=pt.Bh, Fh=pt.Fh,
                   Ph=pt.Ph, point=pt)
    return derivatives(problem, e, order) if order > 0 else e


def _engine_point(problem: LQProblem, e: Evaluation) -> tuple[LQEngine, LQPoint]:
    """The engine and its point behind a stable evaluation (recomputed for a hand-made one)."""
    engine = problem.engine
    pt = e.point if e.point is not None else engine.point(e.theta)
    return engine, pt


def derivatives(problem: LQProblem, e: Evaluation, order: int = 2) -> Evaluation:
    """Add the gradient (``order >= 1``) and Hessian (``order == 2``) to a stable evaluation.

    The gradient costs one Lyapunov solve (the adjoint ``L``), the Hessian ``k`` more (the
    forward sensitivities, :meth:`mancal.nlp.lq_engine.LQEngine.hessian`).

    Parameters
    ----------
    problem : LQProblem
        The problem ``e`` was evaluated on.
    e : Evaluation
        A stable evaluation (derivatives already present are kept).
    order : {1, 2}
        Highest derivative wanted (``0`` returns ``e`` as it is).

    Returns
    -------
    Evaluation
        ``e`` with ``gradient`` (shape (k,)) and, for ``order == 2``, ``hessian`` (shape (k, k)).

    Raises
    ------
    ArgumentError
        ``e`` is not a stabilizing gain.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> # x' = u, u = theta x, cost int x^2 + u^2 from x0 = 1: J = -(1 + theta^2) / (2 theta).
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> e = derivatives(pb, evaluate(pb, np.array([-2.0])), order=2)
    >>> e.gradient.tolist(), e.hessian.tolist()
    ([-0.375], [[0.125]])
    """
    if not e.stable:
        raise ArgumentError("derivatives need a stabilizing gain")
    if order <= 0 or (order == 1 and e.gradient is not None) or (order == 2 and e.hessian is not None):
        return e
    engine, pt = _engine_point(problem, e)
    if e.Lh is None:
        Lh = engine.adjoint(pt, problem.W)
        Nh = engine.multiplier(pt)
        e = replace(e, Lh=Lh, Eh=pt.Dh, Nh=Nh, gradient=engine.gradient(pt, Lh, Nh), point=pt)
    if order >= 2 and e.hessian is None:
        e = replace(e, hessian=engine.hessian(pt, e.Lh))
    return e


def cost_sensitivities(problem: LQProblem, e: Evaluation) -> np.ndarray:
    """``dP/dtheta_k`` in the problem's coordinates (one Lyapunov solve per parameter).

    Parameters
    ----------
    problem : LQProblem
        The problem ``e`` was evaluated on.
    e : Evaluation
        A stable evaluation.

    Returns
    -------
    ndarray, shape (k, n, n)
        The derivative of ``P`` with respect to each parameter.

    Raises
    ------
    ArgumentError
        ``e`` is not a stabilizing gain.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> # x' = u, u = theta x, cost int x^2 + u^2 from x0 = 1: J = -(1 + theta^2) / (2 theta).
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> cost_sensitivities(pb, evaluate(pb, np.array([-2.0]))).tolist()  # dJ/dtheta, W = 1
    [[[-0.375]]]
    """
    if not e.stable:
        raise ArgumentError("sensitivities need a stabilizing gain")
    engine, pt = _engine_point(problem, e)
    return pt.U @ engine.sensitivities(pt) @ pt.U.T


def hessian_vector(problem: LQProblem, e: Evaluation, v: np.ndarray) -> np.ndarray:
    """Hessian-vector product ``H v`` at a stable evaluation (two Lyapunov solves).

    Parameters
    ----------
    problem : LQProblem
        The problem ``e`` was evaluated on.
    e : Evaluation
        A stable evaluation (its adjoint is computed if missing).
    v : ndarray, shape (k,)
        The direction in parameter space.

    Returns
    -------
    ndarray, shape (k,)
        ``H v``, with ``H`` the Hessian of ``J`` in ``theta``.

    Raises
    ------
    ArgumentError
        ``e`` is not a stabilizing gain.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> # x' = u, u = theta x, cost int x^2 + u^2 from x0 = 1: J = -(1 + theta^2) / (2 theta).
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> hessian_vector(pb, evaluate(pb, np.array([-2.0])), np.array([1.0])).tolist()
    [0.125]
    """
    e = derivatives(problem, e, 1)
    engine, pt = _engine_point(problem, e)
    return engine.hessian_vector(pt, e.Lh, v, e.Nh)


def cost_error(problem: LQProblem, e: Evaluation) -> float:
    """Absolute first-order error estimate of ``e.J`` (``inf`` when not stable).

    ``J - J_exact = <L, Res>`` exactly for the linear Lyapunov equation, with ``L`` the
    adjoint (``A_F L + L A_F' + W = 0``) and ``Res = A_F' P + P A_F + Q + F'RF`` the residual
    of the computed ``P``, formed here in compensated arithmetic
    (:func:`mancal.linalg.lyapunov.compensated_lyapunov_residual`). On ill-conditioned loops
    this is the noise level of ``J``: an optimizer cannot resolve cost differences below it.

    Parameters
    ----------
    problem : LQProblem
        The problem ``e`` was evaluated on.
    e : Evaluation
        A stable evaluation (the adjoint is computed if missing).

    Returns
    -------
    float
        The error estimate, in the units of ``J``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate
    >>> # x' = u, u = theta x, cost int x^2 + u^2 from x0 = 1: J = -(1 + theta^2) / (2 theta).
    >>> pb = LQProblem(A=np.zeros((1, 1)), B=np.eye(1), Q=np.eye(1), R=np.eye(1), W=np.eye(1),
    ...                basis=np.ones((1, 1, 1)), offset=np.zeros((1, 1)))
    >>> e = evaluate(pb, np.array([-2.0]))
    >>> bool(cost_error(pb, e) < 1e-14 * e.J), cost_error(pb, evaluate(pb, np.array([1.0])))
    (True, inf)
    """
    if not e.stable:
        return float("inf")
    e = derivatives(problem, e, 1)
    P, L = e.P(), e.L()
    P = 0.5 * (P + P.T)
    AF = problem.A + problem.B @ e.F
    K = problem.Q + e.F.T @ problem.R @ e.F
    Res = compensated_lyapunov_residual(AF, P, 0.5 * (K + K.T), transpose=True)
    n = problem.n
    return float(abs(np.sum(L * Res)) + n * _EPS * np.sum(np.abs(P) * np.abs(problem.W)))


@dataclass(frozen=True)
class Scaling:
    """Change of variables between a physical problem and its well-conditioned form.

    With ``x = S z`` (``S`` diagonal), ``t = tau / omega0``, ``u = sigma_u v``:

        A~ = S^-1 A S / omega0        B~ = sigma_u S^-1 B / omega0
        Q~ = S Q S / (omega0 c_q)     R~ = sigma_u^2 R / (omega0 c_q)
        W~ = S^-1 W S^-1 / c_w        F~ = F S / sigma_u

    and ``P~ = S P S / c_q``, so that ``tr(P W) = c_q c_w tr(P~ W~)`` exactly (the cost is the
    same integral, measured in the new time unit). The parameters are normalized too,
    ``theta~_k = d_k theta_k`` with ``d_k = ||E_k S / sigma_u||_F``, so every scaled basis
    matrix has unit Frobenius norm.

    Attributes
    ----------
    S : ndarray, shape (n,)
        Diagonal of the state scaling.
    omega0 : float
        Time scale (rad/s).
    sigma_u : float
        Input scaling.
    c_q, c_w : float
        Cost and initial-state normalization.
    d : ndarray, shape (k,)
        Parameter normalization.
    """

    S: np.ndarray
    omega0: float
    sigma_u: float
    c_q: float
    c_w: float
    d: np.ndarray

    @property
    def cost_factor(self) -> float:
        """``J_physical = cost_factor * J_scaled``."""
        return self.c_q * self.c_w

    def to_scaled(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(theta, dtype=float) * self.d

    def from_scaled(self, theta_s: np.ndarray) -> np.ndarray:
        return np.asarray(theta_s, dtype=float) / self.d

    def gradient(self, g_s: np.ndarray) -> np.ndarray:
        """Gradient with respect to the physical parameters."""
        return self.cost_factor * self.d * g_s

    def hessian(self, H_s: np.ndarray) -> np.ndarray:
        """Hessian with respect to the physical parameters."""
        return self.cost_factor * (self.d[:, None] * H_s * self.d[None, :])

    def P(self, P_s: np.ndarray) -> np.ndarray:
        """Physical ``P`` from the scaled one."""
        Si = 1.0 / self.S
        return self.c_q * (Si[:, None] * P_s * Si[None, :])


def scale_problem(A, B, Q, R, W, basis, offset) -> tuple[LQProblem, Scaling]:
    """Well-conditioned form of a structured LQ problem (see :class:`Scaling`).

    For a second-order state ``x = [q; q']`` the time scale is ``omega0 = sqrt(||A21||_2)``
    (the natural frequency of the stiffness, about 4e2 rad/s on the prototype) and the
    velocities are measured in ``omega0`` units of position per second (``S = diag(I, omega0 I)``),
    which makes ``A~ = [[0, I], [A21/omega0^2, A22/omega0]]`` of order one. Other systems get
    ``S`` from LAPACK's diagonal balancing of ``A`` and ``omega0 = ||S^-1 A S||_2``. The input
    scale makes ``||B~||_2 = 1``; ``c_q`` makes ``||Q~||_2 + ||R~||_2 = 1`` and ``c_w`` makes
    ``tr(W~) = 1``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (1/s).
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight.
    R : array_like, shape (m, m)
        Input weight.
    W : array_like, shape (n, n)
        Initial-state weight, positive semidefinite and nonzero.
    basis : array_like, shape (k, m, n)
        The gain's basis matrices ``E_k``.
    offset : array_like, shape (m, n)
        The gain's fixed part ``F0``.

    Returns
    -------
    problem : LQProblem
        The scaled problem.
    scaling : Scaling
        The change of variables back to the physical problem.

    Raises
    ------
    ArgumentError
        ``W`` has a trace that is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lqcost import LQProblem, evaluate, scale_problem
    >>> A, B = np.array([[0.0, 1.0], [4e4, 0.0]]), np.array([[0.0], [100.0]])
    >>> E = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])
    >>> scaled, sc = scale_problem(A, B, np.eye(2), np.eye(1), np.eye(2), E, np.zeros((1, 2)))
    >>> sc.omega0, scaled.A.tolist()
    (200.0, [[0.0, 1.0], [1.0, 0.0]])
    >>> theta = np.array([-800.0, -4.0])
    >>> physical = LQProblem(A=A, B=B, Q=np.eye(2), R=np.eye(1), W=np.eye(2), basis=E,
    ...                      offset=np.zeros((1, 2)))
    >>> J, Js = evaluate(physical, theta).J, evaluate(scaled, sc.to_scaled(theta)).J
    >>> bool(abs(sc.cost_factor * Js - J) < 1e-12 * J)  # the same cost up to rounding
    True
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    blocks = second_order_blocks(A)
    if blocks is not None:
        p = blocks.p
        w2 = np.linalg.norm(blocks.A21, 2)
        omega0 = float(np.sqrt(w2)) if w2 > 0 else max(float(np.linalg.norm(blocks.A22, 2)), 1.0)
        S = np.concatenate([np.ones(p), omega0 * np.ones(n - p)])
    else:
        _, (scale, _perm) = sla.matrix_balance(A, permute=False, separate=True)
        S = np.asarray(scale, dtype=float)
        omega0 = float(np.linalg.norm(A * (S[None, :] / S[:, None]), 2)) or 1.0
    Si = 1.0 / S
    As = (Si[:, None] * A * S[None, :]) / omega0
    Bs0 = (Si[:, None] * B) / omega0
    nb = float(np.linalg.norm(Bs0, 2))
    sigma_u = 1.0 / nb if nb > 0 else 1.0
    Bs = sigma_u * Bs0
    Qs0 = (S[:, None] * np.asarray(Q, float) * S[None, :]) / omega0
    Rs0 = sigma_u**2 * np.asarray(R, float) / omega0
    c_q = float(np.linalg.norm(Qs0, 2) + np.linalg.norm(Rs0, 2))
    Ws0 = Si[:, None] * np.asarray(W, float) * Si[None, :]
    c_w = float(np.trace(Ws0))
    if not c_w > 0:
        raise ArgumentError("W must be positive semidefinite and nonzero")
    Es = np.asarray(basis, float) * (S[None, None, :] / sigma_u)
    d = np.linalg.norm(Es.reshape(Es.shape[0], -1), axis=1)
    problem = LQProblem(
        A=As,
        B=Bs,
        Q=Qs0 / c_q,
        R=Rs0 / c_q,
        W=Ws0 / c_w,
        basis=Es / d[:, None, None],
        offset=np.asarray(offset, float) * (S[None, :] / sigma_u),
    )
    return problem, Scaling(S=S, omega0=omega0, sigma_u=sigma_u, c_q=c_q, c_w=c_w, d=d)


class TraceCost:
    """``J(theta) = tr(P W)`` of an :class:`LQProblem` as a cost model for :func:`mancal.nlp.reduced_space.newton`."""

    def __init__(self, problem: LQProblem):
        self.problem = problem

    @property
    def k(self) -> int:
        return self.problem.k

    def evaluate(self, theta: np.ndarray, order: int = 0) -> Evaluation:
        return evaluate(self.problem, theta, order)

    def derivatives(self, e: Evaluation, order: int = 2) -> Evaluation:
        return derivatives(self.problem, e, order)

    def hessian_vector(self, e: Evaluation, v: np.ndarray) -> np.ndarray:
        return hessian_vector(self.problem, e, v)

    def cost_error(self, e: Evaluation) -> float:
        """See :func:`cost_error`."""
        return cost_error(self.problem, e)
