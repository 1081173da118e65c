"""The one parametrized LQ engine: ``J(theta) = tr(P W)`` of ``Acl = A + B K(theta) C`` with
its exact gradient, Hessian and Hessian-vector products, continuous or sampled.

The loop (:class:`LQLoop`) is ``x' = A x + B u`` (``dt`` None) or ``x_{k+1} = A x_k + B u_k``
(``dt`` the sampling period), ``u = K y``, ``y = C x`` (``C`` None: state feedback), with the
stage weight ``x'Q x + 2 x'S u + u'R u``. With the state-feedback gain ``F = K C``::

    Qcl = Q + S F + F'S' + F'R F
    continuous:  Acl'P + P Acl + Qcl = 0,      Acl L + L Acl' + W = 0
    sampled:     P = Acl'P Acl + Qcl,          L = Acl L Acl' + W
    J = tr(P W),     dJ/dF = 2 N L,   N = R F + S' + B'P      (sampled: B'P Acl)

``K(theta) = K0 + sum_k theta_k E_k`` (:class:`AffineGain`), so ``dJ/dK = dJ/dF C'`` and
``g_k = <dJ/dK, E_k> = <dJ/dF, D_k>`` with ``D_k = E_k C``. A nonaffine map (a
:class:`GainMap`: e.g. :class:`mancal.loop.blocks.BlockStructure`) is its local affine gain
at each point, ``E_k = dK/dtheta_k`` there, which gives the exact gradient; its exact Hessian
is the affine one plus the curvature ``sum_ab (dJ/dK)_ab d^2 K_ab / dtheta^2``. Along a direction
``D = sum v_k D_k`` (``dA = B D``, ``dQ = S D + D'S' + D'R F + F'R D``) the second-order
adjoint gives the Hessian-vector product with two more solves::

    continuous:  Acl'dP + dP Acl + dA'P + P dA + dQ = 0,   Acl dL + dL Acl' + dA L + L dA' = 0
                 dG = 2 (R D + B'dP) L + 2 N dL
    sampled:     dP = Acl'dP Acl + dA'P Acl + Acl'P dA + dQ,   dL = Acl dL Acl' + dA L Acl' + Acl L dA'
                 dG = 2 (R D + B'dP Acl + B'P dA) L + 2 N dL
    (H v)_k = <dG, D_k>

and the full Hessian comes from the forward sensitivities ``dP_k`` (one solve each, reusable
for any weight) and ``L``::

    H_ij = 2 tr(dP_j G_i) + 2 tr(dP_i G_j) + 2 tr(D_i'R D_j L)  [+ 2 tr(dA_i'P dA_j L) sampled]
    G_i = dA_i L  (sampled: dA_i L Acl')

(``k + 1`` solves, against ``2 k`` for ``k`` Hessian-vector products).

The solves are done in a *frame*: for the ``"schur"`` solver the real Schur basis of the
continuous closed loop, ``Acl = U T U'`` (every quantity ``X`` is kept as ``U'X U``; traces and
inner products are invariant under the orthogonal change), so each solve is one
quasi-triangular Sylvester solve (LAPACK ``dtrsyl``) and the Schur form also gives the
eigenvalues. The ``"refined"`` solver keeps the problem's coordinates and solves with
:func:`mancal.linalg.lyapunov.solve_lyapunov` (compensated refinement and a residual check:
for the unscaled stiff loops of :mod:`mancal.loop`). A sampled loop is solved in its own
coordinates by :func:`mancal.linalg.stein.solve_stein`. Every solve is ``O(n^3)``.

Examples
--------
>>> import numpy as np
>>> from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop
>>> loop = LQLoop(A=[[-1.0]], B=[[1.0]], C=None, Q=[[1.0]], R=[[1.0]])
>>> eng = LQEngine(loop, AffineGain(offset=[[0.0]], basis=[[[1.0]]]))
>>> pt = eng.point([-1.0])
>>> L = eng.adjoint(pt, [[1.0]])
>>> eng.cost(pt, [[1.0]]), eng.gradient(pt, L).tolist(), eng.hessian(pt, L).tolist()
(0.5, [-0.25], [[0.25]])
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dtrsyl

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.linalg.stein import solve_stein

__all__ = ["LQLoop", "GainMap", "AffineGain", "LQPoint", "LQEngine", "schur_lyapunov_solve", "schur_eigenvalues",
           "sym"]

Solver = Literal["schur", "refined"]


def sym(X: np.ndarray) -> np.ndarray:
    """The symmetric part ``(X + X') / 2`` (Lyapunov right-hand sides and Hessians are symmetric
    up to rounding; the solvers and eigenvalue routines want them exactly so).

    Parameters
    ----------
    X : ndarray, shape (n, n)
        A square matrix.

    Returns
    -------
    ndarray, shape (n, n)
        Its symmetric part, exactly symmetric.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lq_engine import sym
    >>> sym(np.array([[0.0, 2.0], [0.0, 0.0]])).tolist()
    [[0.0, 1.0], [1.0, 0.0]]
    """
    return 0.5 * (X + X.T)


def _matrix(value: Any, name: str, shape: tuple[int, int]) -> np.ndarray:
    X = np.asarray(value, dtype=float)
    if X.shape != shape:
        raise ArgumentError(f"{name} must have shape {shape}, got {X.shape}")
    return X


@dataclass(frozen=True)
class LQLoop:
    """The data of an LQ loop ``u = K C x`` (see the module docstring).

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (q, n), or None
        Output map; None for state feedback (``C = I``, ``q = n``, never formed).
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    S : ndarray, shape (n, m), or None
        Cross weight of ``2 x'S u`` (None: zero).
    dt : float or None
        None: continuous loop (Lyapunov equations); a sampling period in s: sampled loop
        (Stein equations; ``A``, ``B``, the weights are then those of one sample).
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray | None = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    S: np.ndarray | None = field(default=None, repr=False)
    dt: float | None = None

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ArgumentError(f"A must be square, got shape {A.shape}")
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float)
        if B.ndim != 2 or B.shape[0] != n:
            raise ArgumentError(f"B must have {n} rows, got shape {B.shape}")
        m = B.shape[1]
        C = None if self.C is None else np.asarray(self.C, dtype=float)
        if C is not None and (C.ndim != 2 or C.shape[1] != n):
            raise ArgumentError(f"C must have {n} columns, got shape {C.shape}")
        S = None if self.S is None else _matrix(self.S, "S", (n, m))
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ArgumentError(f"dt must be None (continuous) or a finite sampling period > 0 s, got {self.dt!r}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "Q", _matrix(self.Q, "Q", (n, n)))
        object.__setattr__(self, "R", _matrix(self.R, "R", (m, m)))
        object.__setattr__(self, "S", S)

    @property
    def n(self) -> int:
        """Number of loop states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def q(self) -> int:
        """Number of measured outputs (``n`` for state feedback)."""
        return self.n if self.C is None else self.C.shape[0]

    @property
    def discrete(self) -> bool:
        """Whether the loop is sampled (``dt`` given)."""
        return self.dt is not None

    def state_gain(self, K: np.ndarray) -> np.ndarray:
        """``F = K C``, shape (m, n)."""
        return K if self.C is None else K @ self.C

    def closed_loop(self, K: Any) -> np.ndarray:
        """``Acl = A + B K C``, shape (n, n).

        Examples
        --------
        >>> from mancal.nlp.lq_engine import LQLoop
        >>> LQLoop(A=[[0.0, 1.0], [1.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], Q=[[1.0, 0.0], [0.0, 1.0]],
        ...        R=[[1.0]]).closed_loop([[-2.0]]).tolist()
        [[0.0, 1.0], [-1.0, 0.0]]
        """
        K = _matrix(K, "K", (self.m, self.q))
        return self.A + self.B @ self.state_gain(K)


@runtime_checkable
class GainMap(Protocol):
    """A differentiable gain ``theta -> K(theta)`` the engine accepts.

    ``affine`` True: ``jacobian`` does not depend on ``theta`` and ``curvature`` is zero (the
    engine then skips it).

    Examples
    --------
    >>> from mancal.nlp.lq_engine import AffineGain, GainMap
    >>> isinstance(AffineGain(offset=[[0.0]], basis=[[[1.0]]]), GainMap)
    True
    """

    affine: bool

    @property
    def k(self) -> int:
        """Number of parameters."""

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(m, q)`` of ``K``."""

    def K(self, theta: Any) -> np.ndarray:
        """``K(theta)``, shape (m, q)."""

    def jacobian(self, theta: Any) -> np.ndarray:
        """``dK/dtheta_k``, shape (k, m, q)."""

    def curvature(self, theta: Any, G: Any) -> np.ndarray:
        """``sum_ab G_ab d^2 K_ab / dtheta^2``, shape (k, k), for ``G`` of shape (m, q)."""


@dataclass(frozen=True)
class AffineGain:
    """``K(theta) = offset + sum_k theta_k basis[k]`` (a :class:`GainMap` with no curvature).

    Attributes
    ----------
    offset : ndarray, shape (m, q)
    basis : ndarray, shape (k, m, q)
        One matrix per parameter (``k`` may be zero: a fixed gain).
    """

    offset: np.ndarray = field(repr=False)
    basis: np.ndarray = field(repr=False)
    affine = True

    def __post_init__(self) -> None:
        K0 = np.asarray(self.offset, dtype=float)
        if K0.ndim != 2:
            raise ArgumentError(f"the gain offset must be a matrix, got shape {K0.shape}")
        E = np.asarray(self.basis, dtype=float).reshape((-1,) + K0.shape)
        object.__setattr__(self, "offset", K0)
        object.__setattr__(self, "basis", E)

    @property
    def k(self) -> int:
        """Number of parameters."""
        return self.basis.shape[0]

    def K(self, theta: Any) -> np.ndarray:
        """The gain at ``theta`` (shape (k,)), shape (m, q)."""
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.shape != (self.k,):
            raise ArgumentError(f"theta must have {self.k} entries, got {theta.size}")
        return self.offset + np.tensordot(theta, self.basis, axes=1)

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(m, q)`` of ``K``."""
        return self.offset.shape

    def jacobian(self, theta: Any) -> np.ndarray:
        """``basis``, shape (k, m, q), whatever ``theta``."""
        return self.basis

    def curvature(self, theta: Any, G: Any) -> np.ndarray:
        """Zero, shape (k, k): an affine map has no second derivative."""
        return np.zeros((self.k, self.k))


@dataclass(frozen=True)
class LQPoint:
    """The loop at one ``theta``: stability and ``P``, in the solve frame.

    Attributes
    ----------
    theta : ndarray, shape (k,)
    K : ndarray, shape (m, q)
    F : ndarray, shape (m, n)
        ``K C``.
    Acl : ndarray, shape (n, n)
    eigenvalues : ndarray, shape (n,), complex
    stability : float
        Spectral abscissa (continuous) or spectral radius (sampled).
    stable : bool
        Hurwitz (:func:`mancal.linalg.stability.abscissa_is_hurwitz`) or Schur (radius ``< 1``),
        and ``P`` finite.
    U : ndarray, shape (n, n), or None
        The frame (orthogonal Schur vectors); None: the problem's coordinates.
    T, Bh, Fh, Dh, Ph : ndarray or None
        ``U'Acl U``, ``U'B``, ``F U``, ``D_k U`` (shape (k, m, n)) and ``U'P U``; None when
        not stable.
    D : ndarray, shape (k, m, n), or None
        The parameter directions ``D_k = (dK/dtheta_k) C`` at this point, problem coordinates
        (None when not stable).
    """

    theta: np.ndarray
    K: np.ndarray = field(repr=False)
    F: np.ndarray = field(repr=False)
    Acl: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    stability: float
    stable: bool
    U: Any = field(default=None, repr=False)
    T: Any = field(default=None, repr=False)
    Bh: Any = field(default=None, repr=False)
    Fh: Any = field(default=None, repr=False)
    Dh: Any = field(default=None, repr=False)
    Ph: Any = field(default=None, repr=False)
    D: Any = field(default=None, repr=False)

    def to_problem(self, Xh: np.ndarray) -> np.ndarray:
        """A frame matrix ``U'X U`` back in the problem's coordinates, shape (n, n)."""
        return Xh if self.U is None else self.U @ Xh @ self.U.T

    def to_frame(self, X: Any) -> np.ndarray:
        """``U'X U`` of a problem-coordinate matrix, shape (n, n)."""
        X = np.asarray(X, dtype=float)
        return X if self.U is None else self.U.T @ X @ self.U

    @property
    def P(self) -> np.ndarray:
        """The cost matrix in the problem's coordinates, shape (n, n)."""
        if not self.stable:
            raise NumericalError("the loop is not stable: it has no cost matrix")
        return self.to_problem(self.Ph)


def schur_eigenvalues(T: np.ndarray) -> np.ndarray:
    """Eigenvalues of a standardized real quasi-triangular Schur factor.

    Parameters
    ----------
    T : ndarray, shape (n, n)
        Real Schur factor as LAPACK returns it: 1x1 blocks and standardized 2x2 blocks
        (equal diagonal entries, off-diagonal entries of opposite sign) on the diagonal.

    Returns
    -------
    ndarray, shape (n,), complex
        The eigenvalues in the order of the diagonal blocks, each complex pair with the
        positive imaginary part first.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lq_engine import schur_eigenvalues
    >>> np.round(schur_eigenvalues(np.array([[-1.0, 2.0], [-2.0, -1.0]])), 12).tolist()
    [(-1+2j), (-1-2j)]
    """
    n = T.shape[0]
    ev = np.empty(n, dtype=complex)
    i = 0
    while i < n:
        if i + 1 < n and T[i + 1, i] != 0.0:
            a, b, c, d = T[i, i], T[i, i + 1], T[i + 1, i], T[i + 1, i + 1]
            tr, det = 0.5 * (a + d), a * d - b * c
            disc = complex(tr * tr - det) ** 0.5
            ev[i], ev[i + 1] = tr + disc, tr - disc
            i += 2
        else:
            ev[i] = T[i, i]
            i += 1
    return ev


def schur_lyapunov_solve(T: np.ndarray, C: np.ndarray, transpose_first: bool) -> np.ndarray:
    """Solve a Lyapunov equation in the Schur basis of the closed loop.

    Solves ``T' X + X T = C`` (``transpose_first``) or ``T X + X T' = C`` for a real
    quasi-triangular Schur factor ``T`` (LAPACK ``dtrsyl``, ``O(n^3)`` with no
    factorization), and symmetrizes the result.

    Parameters
    ----------
    T : ndarray, shape (n, n)
        Real Schur factor of a Hurwitz matrix (``A_F = U T U'``).
    C : ndarray, shape (n, n)
        Symmetric right-hand side.
    transpose_first : bool
        ``True`` for the observability form ``T' X + X T = C`` (``P``), ``False`` for the
        controllability form ``T X + X T' = C`` (``L``).

    Returns
    -------
    ndarray, shape (n, n)
        The symmetric solution ``X``.

    Examples
    --------
    >>> import numpy as np
    >>> T = np.array([[-1.0, 2.0], [0.0, -3.0]])
    >>> X = schur_lyapunov_solve(T, -np.eye(2), transpose_first=True)
    >>> bool(np.allclose(T.T @ X + X @ T, -np.eye(2)))
    True
    """
    if transpose_first:
        X, scale, info = dtrsyl(T, T, C, trana="T", tranb="N")
    else:
        X, scale, info = dtrsyl(T, T, C, trana="N", tranb="T")
    if info < 0:
        raise RuntimeError(f"dtrsyl: illegal argument {-info}")
    if scale != 1.0:
        X = X / scale
    return 0.5 * (X + X.T)


class LQEngine:
    """``J = tr(P W)`` of an :class:`LQLoop` under an :class:`AffineGain`, with derivatives.

    Parameters
    ----------
    loop : LQLoop
    gain : GainMap
        An :class:`AffineGain` or any map with the :class:`GainMap` methods, of shape
        ``(loop.m, loop.q)``.
    solver : {"schur", "refined"}
        Continuous loops only (see the module docstring); a sampled loop uses the Stein solver.
    name : str
        The closed loop's name in error messages.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop
    >>> loop = LQLoop(A=[[0.5]], B=[[1.0]], C=None, Q=[[1.0]], R=[[0.0]], dt=0.1)
    >>> eng = LQEngine(loop, AffineGain(offset=[[0.0]], basis=[[[1.0]]]))
    >>> round(eng.cost(eng.point([0.0]), [[1.0]]), 6)       # 1 / (1 - 0.25)
    1.333333
    """

    def __init__(self, loop: LQLoop, gain: GainMap, *, solver: Solver = "schur",
                 name: str = "closed loop A + B K C"):
        if tuple(gain.shape) != (loop.m, loop.q):
            raise ArgumentError(f"the gain must have shape {(loop.m, loop.q)}, got {tuple(gain.shape)}")
        if solver not in ("schur", "refined"):
            raise ArgumentError(f"solver must be 'schur' or 'refined', got {solver!r}")
        self.loop = loop
        self.gain = gain
        self.solver = solver
        self.name = name
        # an affine gain's parameter directions in state-feedback form, D_k = E_k C, once
        self.D = self._directions(gain.jacobian(None)) if gain.affine else None

    @property
    def k(self) -> int:
        """Number of parameters."""
        return self.gain.k

    def _directions(self, E: np.ndarray) -> np.ndarray:
        """``D_k = E_k C``, shape (k, m, n)."""
        E = np.asarray(E, dtype=float).reshape((-1, self.loop.m, self.loop.q))
        return E if self.loop.C is None else E @ self.loop.C

    # -- the point and its solves ---------------------------------------------------------
    def point(self, theta: Any) -> LQPoint:
        """Stability and ``P`` at ``theta`` (one solve; ``P`` None when not stable).

        Raises
        ------
        mancal.errors.NumericalError
            A sampled or refined solve fails its residual check.
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        K = self.gain.K(theta)
        lp = self.loop
        F = lp.state_gain(K)
        Acl = lp.A + lp.B @ F
        if not np.all(np.isfinite(Acl)):
            ev = np.full(lp.n, np.nan + 0j)
            return LQPoint(theta, K, F, Acl, ev, float("inf"), False)
        U = None
        if lp.discrete:
            T = Acl
            ev = np.linalg.eigvals(Acl)
            stability = float(np.max(np.abs(ev))) if ev.size else 0.0
            stable = stability < 1.0
        elif self.solver == "schur":
            T, U = sla.schur(Acl, output="real")
            ev = schur_eigenvalues(T)
            stability = float(np.max(np.diag(T))) if lp.n else -np.inf
            stable = bool(abscissa_is_hurwitz(stability, Acl))
        else:
            T = Acl
            ev = np.linalg.eigvals(Acl)
            stability = float(np.max(ev.real)) if ev.size else -np.inf
            stable = bool(abscissa_is_hurwitz(stability, Acl))
        if not stable:
            return LQPoint(theta, K, F, Acl, ev, stability, False, U=U, T=T)
        Bh = lp.B if U is None else U.T @ lp.B
        Fh = F if U is None else F @ U
        Qcl = (lp.Q if U is None else U.T @ lp.Q @ U) + Fh.T @ lp.R @ Fh
        if lp.S is not None:
            SF = self._Sh(U) @ Fh
            Qcl = Qcl + SF + SF.T
        Ph = self._solve_cost(T, sym(Qcl), "the cost")
        if not np.all(np.isfinite(Ph)):
            return LQPoint(theta, K, F, Acl, ev, stability, False, U=U, T=T)
        D = self.D if self.D is not None else self._directions(self.gain.jacobian(theta))
        return LQPoint(theta, K, F, Acl, ev, stability, True, U=U, T=T, Bh=Bh, Fh=Fh,
                       Dh=D if U is None else D @ U, Ph=Ph, D=D)

    def _Sh(self, U: np.ndarray | None) -> np.ndarray:
        """The cross weight in the frame, shape (n, m)."""
        S = self.loop.S
        if S is None:
            return np.zeros((self.loop.n, self.loop.m))
        return S if U is None else U.T @ S

    def _require(self, pt: LQPoint) -> None:
        if not pt.stable:
            raise NumericalError(f"the {self.name} is not stable (stability measure {pt.stability:.6g}): "
                                 "it has no cost")

    def _solve_cost(self, T: np.ndarray, M: np.ndarray, what: str) -> np.ndarray:
        """``X`` with ``T'X + X T + M = 0`` (sampled: ``X = T'X T + M``) in the frame."""
        if self.loop.discrete:
            return solve_stein(T.T, M, what)
        if self.solver == "schur":
            return schur_lyapunov_solve(T, -M, transpose_first=True)
        return solve_lyapunov(T, M, transpose=True, name=self.name)

    def _solve_gramian(self, T: np.ndarray, Y: np.ndarray, what: str) -> np.ndarray:
        """``X`` with ``T X + X T' + Y = 0`` (sampled: ``X = T X T' + Y``) in the frame."""
        if self.loop.discrete:
            return solve_stein(T, Y, what)
        if self.solver == "schur":
            return schur_lyapunov_solve(T, -Y, transpose_first=False)
        return solve_lyapunov(T, Y, name=self.name)

    # -- cost and first derivatives -------------------------------------------------------
    def cost(self, pt: LQPoint, W: Any) -> float:
        """``tr(P W)`` (``inf`` when not stable); ``W`` of shape (n, n) in problem coordinates."""
        if not pt.stable:
            return float("inf")
        return float(np.sum(pt.Ph * pt.to_frame(W)))

    def adjoint(self, pt: LQPoint, W: Any) -> np.ndarray:
        """The Gramian ``L`` for ``W`` (one solve), in the frame, shape (n, n)."""
        self._require(pt)
        return self._solve_gramian(pt.T, sym(pt.to_frame(W)), "the Gramian")

    def multiplier(self, pt: LQPoint) -> np.ndarray:
        """``N = R F + S' + B'P`` (sampled: ``B'P Acl``) in the frame, shape (m, n)."""
        self._require(pt)
        BP = pt.Bh.T @ pt.Ph
        N = self.loop.R @ pt.Fh + (BP @ pt.T if self.loop.discrete else BP)
        return N if self.loop.S is None else N + self._Sh(pt.U).T

    def gain_gradient(self, pt: LQPoint, Lh: np.ndarray) -> np.ndarray:
        """``dJ/dK = 2 N L C'`` in problem coordinates, shape (m, q)."""
        GF = 2.0 * self.multiplier(pt) @ Lh
        GF = GF if pt.U is None else GF @ pt.U.T
        return GF if self.loop.C is None else GF @ self.loop.C.T

    def gradient(self, pt: LQPoint, Lh: np.ndarray, N: np.ndarray | None = None) -> np.ndarray:
        """``dJ/dtheta``, shape (k,), from the Gramian ``Lh`` of :meth:`adjoint`."""
        N = self.multiplier(pt) if N is None else N
        return np.einsum("mn,kmn->k", 2.0 * N @ Lh, pt.Dh)

    # -- second derivatives ---------------------------------------------------------------
    def _dQ(self, pt: LQPoint, Dh: np.ndarray) -> np.ndarray:
        """Derivative of ``Qcl`` along the frame direction ``Dh`` (not symmetrized)."""
        dQ = Dh.T @ (self.loop.R @ pt.Fh)
        if self.loop.S is not None:
            dQ = dQ + Dh.T @ self._Sh(pt.U).T
        return dQ + dQ.T

    def direction_sensitivity(self, pt: LQPoint, Dh: np.ndarray) -> np.ndarray:
        """``dP`` along the frame direction ``Dh`` (shape (m, n)), one solve, in the frame."""
        self._require(pt)
        dA = pt.Bh @ Dh
        if self.loop.discrete:
            S = dA.T @ pt.Ph @ pt.T
        else:
            S = dA.T @ pt.Ph
        return self._solve_cost(pt.T, sym(S + S.T + self._dQ(pt, Dh)), "the cost derivative")

    def sensitivities(self, pt: LQPoint) -> np.ndarray:
        """``dP/dtheta_k`` in the frame, shape (k, n, n) (one solve per parameter)."""
        self._require(pt)
        out = np.empty((self.k, self.loop.n, self.loop.n))
        for q in range(self.k):
            out[q] = self.direction_sensitivity(pt, pt.Dh[q])
        return out

    def hessian(self, pt: LQPoint, Lh: np.ndarray, dP: np.ndarray | None = None) -> np.ndarray:
        """The exact Hessian of ``tr(P W)``, shape (k, k), from the forward sensitivities.

        Parameters
        ----------
        pt : LQPoint
        Lh : ndarray, shape (n, n)
            The Gramian of ``W`` (:meth:`adjoint`).
        dP : ndarray, shape (k, n, n), optional
            :meth:`sensitivities` (computed when not given; they do not depend on ``W``).
        """
        self._require(pt)
        dP = self.sensitivities(pt) if dP is None else dP
        dA = pt.Bh @ pt.Dh                              # (k, n, n), stacked matmul: O(k m n^2)
        G = dA @ Lh
        if self.loop.discrete:
            G = G @ pt.T.T
        Tm = np.einsum("jab,iba->ij", dP, G)
        RDL = (self.loop.R @ pt.Dh) @ Lh
        V = 2.0 * np.einsum("imn,jmn->ij", pt.Dh, RDL)
        if self.loop.discrete:
            V = V + 2.0 * np.einsum("iab,jab->ij", dA, pt.Ph @ dA @ Lh)
        return sym(2.0 * (Tm + Tm.T) + V + self.curvature(pt, Lh))

    def curvature(self, pt: LQPoint, Lh: np.ndarray) -> np.ndarray:
        """The Hessian's term of a nonaffine gain, ``sum_ab (dJ/dK)_ab d^2 K_ab / dtheta^2``,
        shape (k, k) (zero for an affine gain), from the Gramian ``Lh``.

        Examples
        --------
        >>> from mancal.nlp.lq_engine import AffineGain, LQEngine, LQLoop
        >>> eng = LQEngine(LQLoop(A=[[-1.0]], B=[[1.0]], C=None, Q=[[1.0]], R=[[1.0]]),
        ...                AffineGain(offset=[[0.0]], basis=[[[1.0]]]))
        >>> pt = eng.point([-1.0])
        >>> eng.curvature(pt, eng.adjoint(pt, [[1.0]])).tolist()
        [[0.0]]
        """
        if self.gain.affine:
            return np.zeros((self.k, self.k))
        return np.asarray(self.gain.curvature(pt.theta, self.gain_gradient(pt, Lh)), dtype=float)

    def hessian_vector(self, pt: LQPoint, Lh: np.ndarray, v: Any, N: np.ndarray | None = None) -> np.ndarray:
        """``H v``, shape (k,), by the second-order adjoint (two solves)."""
        self._require(pt)
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.shape != (self.k,):
            raise ArgumentError(f"v must have {self.k} entries, got {v.size}")
        Dh = np.tensordot(v, pt.Dh, axes=1)
        N = self.multiplier(pt) if N is None else N
        return np.einsum("mn,kmn->k", self.direction_gradient(pt, Lh, Dh, N), pt.Dh) + self.curvature(pt, Lh) @ v

    def direction_gradient(self, pt: LQPoint, Lh: np.ndarray, Dh: np.ndarray, N: np.ndarray) -> np.ndarray:
        """``d(dJ/dF)`` along the frame direction ``Dh``, in the frame, shape (m, n) (two solves)."""
        dA = pt.Bh @ Dh
        dP = self.direction_sensitivity(pt, Dh)
        T = pt.T
        if self.loop.discrete:
            S = dA @ Lh @ T.T
            dL = self._solve_gramian(pt.T, sym(S + S.T), "the Gramian derivative")
            inner = self.loop.R @ Dh + pt.Bh.T @ dP @ T + pt.Bh.T @ pt.Ph @ dA
        else:
            S = dA @ Lh
            dL = self._solve_gramian(pt.T, sym(S + S.T), "the Gramian derivative")
            inner = self.loop.R @ Dh + pt.Bh.T @ dP
        return 2.0 * inner @ Lh + 2.0 * N @ dL
