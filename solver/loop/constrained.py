"""The constrained LQR of issue 10: a fixed-order controller minimizing the loop's LQ cost
subject to current, gap, sensitivity and parameter limits, solved with CasADi's IPOPT.

Problem
-------
For a controller structure ``K(theta) = K0 + sum_j theta_j E_j`` (:mod:`mancal.loop.augment`)
on the continuous augmented loop (``Acl = Abar + Bbar K Cbar``) or the sampled one
(``Phi = Abar + Bbar K Cbar``, :mod:`mancal.loop.sampled`)::

    minimize    J(theta) = tr(P W)          (trace / x0 criteria)   or  lambda_max(G' P G)
    subject to  rho(theta) c' P(theta)^-1 c <= z_max^2     for every limited output c
                |S_ii(w_k)|^2 <= S_max^2                 on a frequency grid w_k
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
sensitivities of the LTV recursion; ``F_k`` is affine in ``theta``, so
``d2x_{k+1} = F_k d2x_k + D_ki dx_kj + D_kj dx_ki``). After the horizon there is no proof on
the LTP model (no invariant set of a periodic Lyapunov matrix is used): SPEC 9.3's "verify by
simulation" applies. The same rows on the nonlinear model (the model's network forces, the
sampled loop integrated by Lawson's RK4 around the LTI plant, :mod:`mancal.loop.nonlinear_loop`)
bound the discretized nonlinear response over their horizon, with exact derivatives of that
recursion; they are about ten times dearer per evaluation. :mod:`mancal.loop.spec` can also
tighten the LTP rows until the simulation on the nonlinear model keeps the limit
(``verify_model``).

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
from dataclasses import dataclass, field
from typing import Any, cast, Sequence

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.linalg.lyapunov import solve_lyapunov
from mancal.loop.augment import AugmentedPlant, ControllerParametrization
from mancal.loop.sampled import DiscreteAugmented, _dlyap, spectral_radius

__all__ = ["LoopDerivatives", "InitialSet", "OutputLimit", "SensitivityLimit", "ConstraintReport",
           "ConstrainedDesign", "design_constrained", "output_constraint", "sensitivity_constraint",
           "criterion_value", "PeriodicTrajectoryLimit",
           "periodic_trajectory_constraint"]

_NAME = "closed loop Abar + Bbar K Cbar"


def _sym(X: np.ndarray) -> np.ndarray:
    return 0.5 * (X + X.T)


class LoopDerivatives:
    """``P(theta)``, its first derivatives ``dP_i`` and contracted second derivatives, for the
    continuous (:class:`AugmentedPlant`) or sampled (:class:`DiscreteAugmented`) loop.

    Parameters
    ----------
    loop : AugmentedPlant or DiscreteAugmented
    par : ControllerParametrization
        Continuous for an ``AugmentedPlant``, discrete for a ``DiscreteAugmented``.
    theta : array_like, shape (p,)

    Raises
    ------
    NumericalError
        The loop is not stable (not Hurwitz, or not Schur for a sampled loop); it has no cost.

    Attributes
    ----------
    discrete : bool
    K, Acl, P : ndarray
        ``Acl`` is ``Phi`` for a sampled loop.
    dP : list of ndarray
        ``dP/dtheta_i``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> float(ev.P[0, 0]), np.round(ev.trace_hessian(np.eye(1)), 6).tolist()
    (0.5, [[0.25]])
    """

    def __init__(self, loop: AugmentedPlant | DiscreteAugmented, par: ControllerParametrization, theta: Any):
        self.loop = loop
        self.par = par
        self.discrete = isinstance(loop, DiscreteAugmented)
        if (par.m, par.q, par.nk) != (loop.m, loop.q, loop.nk):
            raise ArgumentError(f"parametrization (m, q, nk) = {(par.m, par.q, par.nk)} does not fit the loop's "
                                f"{(loop.m, loop.q, loop.nk)}")
        self.theta = np.asarray(theta, dtype=float).reshape(-1)
        K = par.K(self.theta)
        self.K = K
        B, C, Rb = loop.Bbar, loop.Cbar, loop.Rbar
        A = loop.Abar + B @ K @ C
        self.Acl = A
        if not np.all(np.isfinite(A)):
            raise NumericalError("the closed loop has non-finite entries")
        if self.discrete:
            r = spectral_radius(A)
            if not r < 1.0:
                raise NumericalError(f"the sampled closed loop is not Schur-stable (spectral radius {r:.6g})")
            self.stability = r
        else:
            a = float(np.max(np.linalg.eigvals(A).real))
            if not a < 0.0:
                raise NumericalError(f"the closed loop is not Hurwitz (spectral abscissa {a:.6g} 1/s)")
            self.stability = a
        KC = K @ C
        Qcl = loop.Qbar + KC.T @ Rb @ KC
        if self.discrete:
            S = loop.Sbar
            Qcl = Qcl + S @ KC + KC.T @ S.T
        self.P = self._solve_cost(_sym(Qcl))
        self.EC = [Ei @ C for Ei in par.E]
        self.dA = [B @ ec for ec in self.EC]
        self.dP = []
        for ec, dA in zip(self.EC, self.dA):
            dQ = ec.T @ Rb @ KC + KC.T @ Rb @ ec
            if self.discrete:
                dQ = dQ + S @ ec + ec.T @ S.T
                rhs = dA.T @ self.P @ A + A.T @ self.P @ dA + dQ
            else:
                rhs = dA.T @ self.P + self.P @ dA + dQ
            self.dP.append(self._solve_cost(_sym(rhs)))
        self._chol: np.ndarray | None = None

    # -- Lyapunov solves -------------------------------------------------------------------
    def _solve_cost(self, M: np.ndarray) -> np.ndarray:
        """``X`` with ``Acl' X + X Acl + M = 0`` (or ``X = Phi' X Phi + M``)."""
        if self.discrete:
            return _dlyap(self.Acl.T, M, "the cost")
        return solve_lyapunov(self.Acl, M, transpose=True, name=_NAME)

    def gramian(self, Y: Any) -> np.ndarray:
        """``L_Y`` with ``Acl L + L Acl' + Y = 0`` (or ``L = Phi L Phi' + Y``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).gramian([[4.0]]).tolist()
        [[1.0]]
        """
        Y = _sym(np.asarray(Y, dtype=float))
        if self.discrete:
            return _dlyap(self.Acl, Y, "the Gramian")
        return solve_lyapunov(self.Acl, Y, name=_NAME)

    # -- tr(P Y) and its derivatives -------------------------------------------------------
    def trace_gradient(self, Y: Any) -> np.ndarray:
        """``d tr(P Y) / dtheta``, shape (p,).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> np.round(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).trace_gradient([[1.0]]), 6).tolist()
        [-0.25]
        """
        Y = np.asarray(Y, dtype=float)
        return np.array([float(np.sum(dP * Y)) for dP in self.dP])

    def trace_hessian(self, Y: Any, L: np.ndarray | None = None) -> np.ndarray:
        """``d2 tr(P Y) / dtheta2``, shape (p, p), from the Gramian ``L_Y`` (one solve).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> np.round(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).trace_hessian([[1.0]]), 6).tolist()
        [[0.25]]
        """
        if L is None:
            L = self.gramian(Y)
        Rb = self.loop.Rbar
        p = len(self.dP)
        if self.discrete:
            G = [dA @ L @ self.Acl.T for dA in self.dA]
        else:
            G = [dA @ L for dA in self.dA]
        # T[i, j] = tr(dP_j G_i)
        T = np.array([[float(np.sum(self.dP[j] * G[i].T)) for j in range(p)] for i in range(p)])
        H = 2.0 * (T + T.T)
        for i in range(p):
            ri = Rb @ self.EC[i] @ L
            for j in range(i, p):
                v = 2.0 * float(np.sum(self.EC[j] * ri))          # 2 tr(EC_i' R EC_j L)
                if self.discrete:
                    v += 2.0 * float(np.sum((self.dA[i].T @ self.P @ self.dA[j]) * L.T))
                H[i, j] += v
                if j != i:
                    H[j, i] += v
        return _sym(H)

    # -- P^-1 -----------------------------------------------------------------------------
    def P_solve(self, v: np.ndarray) -> np.ndarray:
        """``P^-1 v`` (Cholesky; refuses a singular ``P``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.constrained import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]).P_solve(np.array([2.0])).round(9).tolist()
        [4.0]
        """
        if self._chol is None:
            try:
                self._chol = np.linalg.cholesky(_sym(self.P))
            except np.linalg.LinAlgError:
                raise NumericalError("the loop's cost matrix P is not positive definite: some loop state is not "
                                     "seen by the cost, and no ellipsoid of P bounds it") from None
        Lc = self._chol
        return np.linalg.solve(Lc.T, np.linalg.solve(Lc, v))


# ------------------------------------------------------------------ initial sets and rho

@dataclass(frozen=True)
class InitialSet:
    """A set of initial loop states (controller and delay line at rest).

    Attributes
    ----------
    kind : {"points", "ellipsoid"}
        ``"points"``: the rows of ``states`` (a single point, or a box's vertices up to sign);
        ``"ellipsoid"``: ``{G e : |e| <= 1}`` with ``G = states.T``.
    states : ndarray, shape (k, nbar)
    label : str
        How the set was given (``"x0"``, ``"box"``, ``"ellipsoid"``).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.constrained import InitialSet
    >>> InitialSet.box(np.eye(3)[:, :2], [1.0, 2.0]).states.tolist()
    [[1.0, 2.0, 0.0], [1.0, -2.0, 0.0]]
    """

    kind: str
    states: np.ndarray = field(repr=False)
    label: str = "x0"

    @staticmethod
    def point(x: Any, label: str = "x0") -> "InitialSet":
        """One initial state."""
        return InitialSet("points", np.asarray(x, dtype=float).reshape(1, -1), label)

    @staticmethod
    def box(T: Any, half_widths: Any, label: str = "box") -> "InitialSet":
        """The vertices (one of each ``+-`` pair: ``V`` is even) of ``{T h : |h_j| <= w_j}``.

        ``T``, shape (nbar, r), maps the box coordinates into loop states.
        """
        T = np.asarray(T, dtype=float)
        w = np.asarray(half_widths, dtype=float).reshape(-1)
        if T.ndim != 2 or T.shape[1] != w.size:
            raise ArgumentError(f"a box needs one half-width per column of T ({T.shape[1]}), got {w.size}")
        if np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ArgumentError("box half-widths must be finite and >= 0")
        idx = np.flatnonzero(w > 0)
        if idx.size == 0:
            raise ArgumentError("a box needs at least one positive half-width")
        verts = []
        for k in range(2 ** (idx.size - 1)):
            h = np.zeros(w.size)
            h[idx[0]] = w[idx[0]]
            for b, j in enumerate(idx[1:]):
                h[j] = w[j] * (-1.0 if (k >> (idx.size - 2 - b)) & 1 else 1.0)
            verts.append(T @ h)
        return InitialSet("points", np.array(verts), label)

    @staticmethod
    def ellipsoid(T: Any, semi_axes: Any, label: str = "ellipsoid") -> "InitialSet":
        """``{T diag(semi_axes) e : |e| <= 1}``."""
        T = np.asarray(T, dtype=float)
        a = np.asarray(semi_axes, dtype=float).reshape(-1)
        if T.ndim != 2 or T.shape[1] != a.size or np.any(~np.isfinite(a)) or np.any(a < 0):
            raise ArgumentError(f"an ellipsoid needs {T.shape[1]} finite semi-axes >= 0, got {a.size}")
        G = T * a
        return InitialSet("ellipsoid", G.T.copy(), label)


def _rho(ev: LoopDerivatives, Xset: InitialSet, hessian: bool) -> list[tuple[float, np.ndarray, np.ndarray | None]]:
    """``(rho, grad, hess)`` of each member of the set: one per point, one for an ellipsoid."""
    out = []
    if Xset.kind == "points":
        for x in Xset.states:
            Y = np.outer(x, x)
            out.append((float(x @ ev.P @ x), ev.trace_gradient(Y), ev.trace_hessian(Y) if hessian else None))
        return out
    G = Xset.states.T
    out.append(_lambda_max(ev, G, hessian))
    return out


def _lambda_max(ev: LoopDerivatives, G: np.ndarray, hessian: bool) -> tuple[float, np.ndarray, np.ndarray | None]:
    """``lambda_max(G' P G)`` with its gradient and Hessian (simple eigenvalue)."""
    M = _sym(G.T @ ev.P @ G)
    lam, U = np.linalg.eigh(M)
    if lam.size > 1 and lam[-1] - lam[-2] <= 1e-10 * abs(lam[-1]):
        raise NumericalError("the largest eigenvalue of the initial ellipsoid in the P metric is not simple; "
                             "its bound is not differentiable there")
    v = U[:, -1]
    y = G @ v
    Y = np.outer(y, y)
    g = ev.trace_gradient(Y)
    if not hessian:
        return float(lam[-1]), g, None
    H = ev.trace_hessian(Y)
    # second-order eigenvalue perturbation: 2 sum_k (v' dM_i u_k)(u_k' dM_j v) / (lam - lam_k)
    D = np.array([U[:, :-1].T @ (G.T @ dP @ y) for dP in ev.dP])         # (p, r-1)
    if D.size:
        H = H + 2.0 * (D / (lam[-1] - lam[:-1])) @ D.T
    return float(lam[-1]), g, _sym(H)


def criterion_value(ev: LoopDerivatives, criterion: str, W: np.ndarray | None = None, G: np.ndarray | None = None,
                    hessian: bool = True) -> tuple[float, np.ndarray, np.ndarray | None]:
    """The design criterion ``J`` with its gradient and Hessian.

    Parameters
    ----------
    ev : LoopDerivatives
    criterion : {"trace", "x0", "lambda_max"}
        ``trace``/``x0``: ``tr(P W)``; ``lambda_max``: ``lambda_max(G' P G)``.
    W : ndarray, shape (nbar, nbar)
    G : ndarray, shape (nbar, r)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives, criterion_value
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> J, g, H = criterion_value(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0]), "x0", W=np.eye(1))
    >>> J, np.round(g, 6).tolist()
    (0.5, [-0.25])
    """
    if criterion == "lambda_max":
        if G is None:
            raise ArgumentError("criterion lambda_max needs G")
        return _lambda_max(ev, G, hessian)
    if criterion not in ("trace", "x0"):
        raise ArgumentError(f"criterion must be trace, x0 or lambda_max, got {criterion!r}")
    if W is None:
        raise ArgumentError(f"criterion {criterion} needs W")
    J = float(np.sum(ev.P * W))
    return J, ev.trace_gradient(W), ev.trace_hessian(W) if hessian else None


# ------------------------------------------------------------------ output limits

@dataclass(frozen=True)
class OutputLimit:
    """``|c(theta)' x(t)| <= limit`` for all ``t >= 0`` from every state of ``initial``.

    Attributes
    ----------
    name : str
        E.g. ``"current i(u_ax)"``.
    c : ndarray, shape (nbar,)
        The output's fixed part.
    limit : float
        ``z_max`` (physical units of the output).
    initial : InitialSet
    dc : ndarray, shape (p, nbar), optional
        ``dc/dtheta`` of an output linear in ``theta`` (the held command of a sampled loop with
        no delay); ``None``: ``c`` fixed.
    kind : str
        ``"current"``, ``"gap"`` or ``"output"`` (what the report groups by).
    unit : str
    """

    name: str
    c: np.ndarray = field(repr=False)
    limit: float
    initial: InitialSet = field(repr=False)
    dc: np.ndarray | None = field(default=None, repr=False)
    kind: str = "output"
    unit: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")


def output_constraint(ev: LoopDerivatives, lim: OutputLimit, c0: np.ndarray | None = None,
                      hessian: bool = True) -> list[tuple[float, np.ndarray, np.ndarray | None]]:
    """``g = rho c' P^-1 c`` with gradient and Hessian, one per member of the initial set.

    ``c0`` overrides ``lim.c`` (the value of ``c(theta)`` at ``ev.theta`` when ``dc`` is given).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives, OutputLimit, InitialSet, output_constraint
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> lim = OutputLimit("x", np.ones(1), 1.0, InitialSet.point([2.0]))
    >>> [round(g, 6) for g, _, _ in output_constraint(ev, lim)]      # |x(t)| <= |x0| = 2
    [4.0]
    """
    c = (lim.c if lim.dc is None else lim.c + ev.theta @ lim.dc) if c0 is None else c0
    y = ev.P_solve(c)
    s = float(c @ y)
    dPy = np.array([dP @ y for dP in ev.dP])                       # (p, nbar)
    ds = -dPy @ y
    if lim.dc is not None:
        ds = ds + 2.0 * lim.dc @ y
    Hs = None
    if hessian:
        Pinv_dPy = np.array([ev.P_solve(v) for v in dPy])           # (p, nbar)
        Hs = 2.0 * dPy @ Pinv_dPy.T - ev.trace_hessian(np.outer(y, y))
        if lim.dc is not None:
            Pinv_dc = np.array([ev.P_solve(v) for v in lim.dc])
            cross = lim.dc @ Pinv_dPy.T                              # dc_i' P^-1 dP_j y
            Hs = Hs + 2.0 * lim.dc @ Pinv_dc.T - 2.0 * cross - 2.0 * cross.T
        Hs = _sym(Hs)
    out = []
    for rho, drho, Hrho in _rho(ev, lim.initial, hessian):
        g = rho * s
        grad = drho * s + rho * ds
        H = None if not hessian else _sym(cast(Any, Hrho) * s + np.outer(drho, ds) + np.outer(ds, drho)
                                          + rho * cast(Any, Hs))
        out.append((g, grad, H))
    return out


# ------------------------------------------------------------------ sensitivity limits

@dataclass(frozen=True)
class SensitivityLimit:
    """``|S_ii(w)| <= peak`` for every channel ``i`` on the grid ``omega`` (rad/s).

    Attributes
    ----------
    peak : float
        3.0 for ISO 14839-3 zone A.
    omega : ndarray, shape (k,)
    Ts : float or None
        Sampling period of a sampled loop (evaluate at ``z = exp(j w Ts)``).
    """

    peak: float
    omega: np.ndarray = field(repr=False)
    Ts: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.peak) and self.peak > 0):
            raise ArgumentError(f"sensitivity peak limit must be finite and > 0, got {self.peak!r}")


def sensitivity_constraint(ev: LoopDerivatives, lim: SensitivityLimit, hessian: bool = True,
                           weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``h_ki = |S_ii(w_k)|^2`` on the grid, with Jacobian and (weighted) Hessian.

    Returns
    -------
    h : ndarray, shape (k * q,)
        Ordered frequency-major (``h[k q + i]``).
    jac : ndarray, shape (k * q, p)
    hess : ndarray, shape (p, p) or None
        ``sum weights[r] d2 h_r`` (the Lagrangian's share; ``weights`` default ones).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives, SensitivityLimit, sensitivity_constraint
    >>> aug = augment([[0.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-2.0])
    >>> h, J, H = sensitivity_constraint(ev, SensitivityLimit(3.0, np.array([2.0])))
    >>> round(float(h[0]), 6)                                # |2j / (2j + 2)|^2
    0.5
    """
    loop, par = ev.loop, ev.par
    q = loop.q
    B, C = loop.Bbar, loop.Cbar
    Ibar = np.zeros((C.shape[0], q))
    Ibar[:q] = np.eye(q)
    Bd = B @ ev.K @ Ibar
    Ce = C[:q]
    n = ev.Acl.shape[0]
    w = np.asarray(lim.omega, dtype=float).reshape(-1)
    lam = np.exp(1j * w * lim.Ts) if lim.Ts is not None else 1j * w
    E = par.E
    p = E.shape[0]
    h = np.empty((w.size, q))
    jac = np.empty((w.size, q, p))
    H = np.zeros((p, p)) if hessian else None
    wts = np.ones(w.size * q) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    rhs = np.hstack([B, Bd])
    mk = B.shape[1]
    for k, z in enumerate(lam):
        sol = np.linalg.solve(z * np.eye(n) - ev.Acl, rhs)
        RB, RBd = sol[:, :mk], sol[:, mk:]
        U = Ce @ RB
        X = C @ RB
        V = C @ RBd + Ibar
        S = Ibar.T @ V                                               # I + Ce R Bd
        Sd = np.diag(S)
        UE = np.einsum("ia,pab->pib", U, E)                          # (p, q, q+nk)
        EV = np.einsum("pab,bi->pai", E, V)                          # (p, m+nk, q)
        dS = np.einsum("pib,bi->pi", UE, V)                          # (p, q): dS_ii / dtheta_p
        h[k] = np.abs(Sd) ** 2
        jac[k] = (2.0 * (np.conj(Sd)[None, :] * dS).real).T
        if hessian:
            wk = wts[k * q:(k + 1) * q]
            if np.any(wk != 0):
                UEX = UE @ X                                         # (p, q, m+nk)
                d2 = np.einsum("aic,bci->abi", UEX, EV)              # (U E_a X E_b V)_ii
                d2 = d2 + np.transpose(d2, (1, 0, 2))
                term = np.conj(dS).T[:, :, None] * dS.T[:, None, :]  # (q, p, p): conj(dS_a) dS_b
                tot = 2.0 * (np.transpose(term, (1, 2, 0)) + np.conj(Sd)[None, None, :] * d2).real
                H += np.einsum("abi,i->ab", tot, wk)
    return h.reshape(-1), jac.reshape(-1, p), None if H is None else _sym(H)


# ------------------------------------------------------------------ trajectory limits

@dataclass(frozen=True)
class TrajectoryLimit:
    """``|c(theta)' x_k| <= limit`` at the steps ``k = 0..steps`` of the loop's response from
    each initial point, and beyond them by the invariant ellipsoid through ``x_steps``.

    On a sampled loop the steps are the sampling instants and ``x_k = Phi^k x0`` exactly; on
    a continuous loop ``x_k = x(k h)`` with ``h = step`` (the grid is verified afterwards on
    a finer one). For ``k > steps`` the tail row ``(x_N' P x_N) (c' P^-1 c) <= limit^2``
    holds the limit for all later times by the invariance argument of the module docstring.

    Attributes
    ----------
    name, kind, unit : str
    c : ndarray, shape (nbar,)
    limit : float
    points : ndarray, shape (k, nbar)
        Initial loop states.
    steps : int
    step : float or None
        ``h`` (s) for a continuous loop; ``None`` on a sampled one.
    dc : ndarray, shape (p, nbar), optional
        ``c`` linear in ``theta`` (held command of a sampled loop without delay).
    """

    name: str
    c: np.ndarray = field(repr=False)
    limit: float
    points: np.ndarray = field(repr=False)
    steps: int
    step: float | None = None
    dc: np.ndarray | None = field(default=None, repr=False)
    kind: str = "output"
    unit: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")
        if int(self.steps) < 1:
            raise ArgumentError(f"steps of {self.name} must be >= 1, got {self.steps!r}")


def _expm_derivatives(A: np.ndarray, dA: list[np.ndarray], h: float,
                      second: bool) -> tuple[np.ndarray, list[np.ndarray], list[list[np.ndarray]] | None]:
    """``e^{A h}``, its derivatives along ``dA_i`` and (``second``) the mixed second ones,
    from block-triangular exponentials (Van Loan 1978)."""
    import scipy.linalg

    n = A.shape[0]
    p = len(dA)
    Phi = scipy.linalg.expm(A * h)
    d1 = []
    for Ei in dA:
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n] = A
        M[n:, n:] = A
        M[:n, n:] = Ei
        d1.append(scipy.linalg.expm(M * h)[:n, n:])
    if not second:
        return Phi, d1, None
    d2: list[list[np.ndarray]] = [[np.zeros((n, n))] * p for _ in range(p)]
    for i in range(p):
        for j in range(p):
            M = np.zeros((3 * n, 3 * n))
            for b in range(3):
                M[b * n:(b + 1) * n, b * n:(b + 1) * n] = A
            M[:n, n:2 * n] = dA[i]
            M[n:2 * n, 2 * n:] = dA[j]
            d2[i][j] = scipy.linalg.expm(M * h)[:n, 2 * n:]
    sym = [[d2[i][j] + d2[j][i] for j in range(p)] for i in range(p)]
    return Phi, d1, sym


class _Trajectory:
    """The response ``x_k`` from one point with its first and second derivatives in ``theta``."""

    def __init__(self, ev: LoopDerivatives, x0: np.ndarray, steps: int, step: float | None, second: bool,
                 cache: dict):
        key = ("phi", step, second)
        if key not in cache:
            if ev.discrete:
                p = len(ev.dA)
                n = ev.Acl.shape[0]
                cache[key] = (ev.Acl, ev.dA, [[np.zeros((n, n))] * p for _ in range(p)] if second else None)
            else:
                if step is None:
                    raise ArgumentError("a continuous loop's trajectory limit needs a time step")
                cache[key] = _expm_derivatives(ev.Acl, ev.dA, float(step), second)
        Phi, d1, d2 = cache[key]
        p = len(d1)
        n = Phi.shape[0]
        D1 = np.array(d1)                                   # (p, n, n)
        X = np.empty((steps + 1, n))
        dX = np.empty((steps + 1, p, n))
        d2X: Any = np.empty((steps + 1, p, p, n)) if second else None
        x = np.asarray(x0, dtype=float).copy()
        dx = np.zeros((p, n))
        d2x = np.zeros((p, p, n)) if second else None
        D2 = np.array([[d2[i][j] for j in range(p)] for i in range(p)]) if second else None
        discrete = ev.discrete
        for k in range(steps + 1):
            X[k], dX[k] = x, dx
            if second:
                d2X[k] = d2x
            Dx = D1 @ x                                     # (p, n): dPhi_i x
            if second:
                cross = np.einsum("pab,qb->pqa", D1, dx)
                nd2 = d2x @ Phi.T + cross + np.transpose(cross, (1, 0, 2))
                if not discrete:
                    nd2 = nd2 + D2 @ x
                d2x = nd2
            dx = dx @ Phi.T + Dx
            x = Phi @ x
        self.X, self.dX, self.d2X = X, dX, d2X


def _s_terms(ev: LoopDerivatives, c: np.ndarray, dc: np.ndarray | None,
             hessian: bool) -> tuple[float, np.ndarray, np.ndarray | None]:
    """``s = c' P^-1 c`` with gradient and Hessian (``c`` possibly linear in theta)."""
    y = ev.P_solve(c)
    s = float(c @ y)
    dPy = np.array([dP @ y for dP in ev.dP])
    ds = -dPy @ y
    if dc is not None:
        ds = ds + 2.0 * dc @ y
    if not hessian:
        return s, ds, None
    Pinv_dPy = np.array([ev.P_solve(v) for v in dPy])
    Hs = 2.0 * dPy @ Pinv_dPy.T - ev.trace_hessian(np.outer(y, y))
    if dc is not None:
        Pinv_dc = np.array([ev.P_solve(v) for v in dc])
        cross = dc @ Pinv_dPy.T
        Hs = Hs + 2.0 * dc @ Pinv_dc.T - 2.0 * cross - 2.0 * cross.T
    return s, ds, _sym(Hs)


def trajectory_constraint(ev: LoopDerivatives, lim: TrajectoryLimit, hessian: bool = True,
                          weights: np.ndarray | None = None, cache: dict | None = None) -> tuple:
    """Rows ``y_k / limit`` (for ``k = 0..steps``, every point) and the tail rows.

    Returns
    -------
    values : ndarray, shape (r,)
        First the samples (``points x (steps + 1)``, bounds ``[-1, 1]``), then one tail row
        per point (``rho s / limit^2``, bound ``<= 1``).
    jac : ndarray, shape (r, p)
    hess : ndarray, shape (p, p) or None
        ``sum_r weights[r] d2 values_r``.
    n_tail : int

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives, TrajectoryLimit, trajectory_constraint
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> v, J, H, nt = trajectory_constraint(ev, TrajectoryLimit("x", np.ones(1), 4.0, np.array([[2.0]]), 2, step=0.5))
    >>> np.round(v, 4).tolist()                 # 2 e^{-2t} / 4 at t = 0, 0.5, 1; then the tail
    [0.5, 0.1839, 0.0677, 0.0046]
    """
    cache = {} if cache is None else cache
    p = len(ev.dP)
    c0 = lim.c if lim.dc is None else lim.c + ev.theta @ lim.dc
    s, ds, Hs = _s_terms(ev, c0, lim.dc, hessian)
    vals, jacs = [], []
    tails, tjacs = [], []
    H = np.zeros((p, p)) if hessian else None
    npts = lim.points.shape[0]
    per = lim.steps + 1
    wts = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    for a, x0 in enumerate(lim.points):
        # the response depends on the point and the grid only: share it between the limits
        key = ("x", np.asarray(x0, dtype=float).tobytes(), lim.steps, lim.step)
        tr = cache.get(key + (True,)) or (None if hessian else cache.get(key + (False,)))
        if tr is None:
            tr = _Trajectory(ev, x0, lim.steps, lim.step, hessian, cache)
            cache[key + (hessian,)] = tr
        y = tr.X @ c0
        dy = tr.dX @ c0                                          # (steps+1, p)
        if lim.dc is not None:
            dy = dy + tr.X @ lim.dc.T
        vals.append(y / lim.limit)
        jacs.append(dy / lim.limit)
        xN, dxN = tr.X[-1], tr.dX[-1]
        PxN = ev.P @ xN
        rho = float(xN @ PxN)
        drho = 2.0 * dxN @ PxN + np.array([xN @ dP @ xN for dP in ev.dP])
        L2 = lim.limit ** 2
        tails.append(rho * s / L2)
        tjacs.append((drho * s + rho * ds) / L2)
        if hessian:
            w_s = np.ones(per) if wts is None else wts[a * per:(a + 1) * per]
            d2X: Any = tr.d2X
            d2y = np.einsum("kpqn,n,k->pq", d2X, c0, w_s)
            if lim.dc is not None:
                t1 = np.einsum("kpn,qn,k->pq", tr.dX, lim.dc, w_s)
                d2y = d2y + t1 + t1.T
            H += d2y / lim.limit
            w_t = 1.0 if wts is None else wts[npts * per + a]
            if w_t != 0.0:
                d2xN = d2X[-1]
                dPx = np.array([dP @ xN for dP in ev.dP])           # (p, n)
                Hrho = (2.0 * dxN @ ev.P @ dxN.T + 2.0 * np.einsum("pqn,n->pq", d2xN, PxN)
                        + 2.0 * dPx @ dxN.T + 2.0 * dxN @ dPx.T + ev.trace_hessian(np.outer(xN, xN)))
                Hg = Hrho * s + np.outer(drho, ds) + np.outer(ds, drho) + rho * cast(Any, Hs)
                H += w_t * _sym(Hg) / L2
    values = np.concatenate(vals + [np.array(tails)])
    jac = np.vstack(jacs + [np.array(tjacs)])
    return values, jac, None if H is None else _sym(H), npts


# ------------------------------------------------------------------ limits on the time-periodic loop

@dataclass(frozen=True)
class PeriodicTrajectoryLimit:
    """``|c(theta)' x_k| <= limit`` at the samples ``k = 0..steps`` of the sampled loop's
    response on the time-periodic (LTP) model from each initial point.

    ``x_k`` follows the linear time-varying recursion ``x_{k+1} = F_k(theta) x_k`` of
    :mod:`mancal.loop.periodic` (exact transition matrices of the plant with ``B(t)``, the
    amplifier, sensors, hold, delay and the discrete controller). For the coil currents the
    between-sample bound follows from the samples of ``i`` and of the held command by the
    amplifier's convexity (module docstring; the amplifier is LTI on the LTP model too). The
    rows hold over the horizon only: there is no invariance argument on the LTP model (SPEC
    9.3), so the horizon must cover the response's decay and the result is checked by
    simulation.

    Attributes
    ----------
    name, kind, unit : str
    c : ndarray, shape (nbar,)
    limit : float
    points : ndarray, shape (k, nbar)
        Initial loop states.
    model : PeriodicAugmented or NonlinearSampledLoop
        The LTV sampled loop over the horizon (``model.steps`` samples), or the nonlinear one
        (:mod:`mancal.loop.nonlinear_loop`): anything with ``steps``, ``nbar``, ``nk`` and
        ``response(par, theta, x0, second)``.
    dc : ndarray, shape (p, nbar), optional
        ``c`` linear in ``theta`` (the held command of a loop without computation delay).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.periodic import periodic_sampled_plant, periodic_augment
    >>> from mancal.loop.constrained import PeriodicTrajectoryLimit
    >>> s = mancal.load_system("prototype")
    >>> pa = periodic_augment(periodic_sampled_plant(realistic_plant(s), s, steps=4), nk=4)
    >>> PeriodicTrajectoryLimit("i", np.eye(24)[8], 1.17, np.eye(24)[:1] * 1e-4, pa).steps
    4
    """

    name: str
    c: np.ndarray = field(repr=False)
    limit: float
    points: np.ndarray = field(repr=False)
    model: Any = field(repr=False)
    dc: np.ndarray | None = field(default=None, repr=False)
    kind: str = "output"
    unit: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")
        if np.asarray(self.points).ndim != 2 or np.asarray(self.points).shape[1] != np.asarray(self.c).size:
            raise ArgumentError(f"points of {self.name} must have shape (k, {np.asarray(self.c).size})")

    @property
    def steps(self) -> int:
        """Samples after the initial one (the horizon is ``steps Ts``)."""
        return int(self.model.steps)

    @property
    def rows(self) -> int:
        """Number of constraint rows ``points x (steps + 1)``."""
        return int(self.points.shape[0] * (self.steps + 1))


def periodic_trajectory_constraint(ev: LoopDerivatives, lim: PeriodicTrajectoryLimit, hessian: bool = True,
                                   weights: np.ndarray | None = None, cache: dict | None = None) -> tuple:
    """Rows ``c(theta)' x_k / limit`` on the LTP loop (every point, ``k = 0..steps``).

    Exact derivatives by forward sensitivities of the LTV recursion
    (:func:`mancal.loop.periodic.periodic_response`); the responses are cached per point in
    ``cache`` (shared by the limits of one evaluation point).

    Returns
    -------
    values : ndarray, shape (points * (steps + 1),)
        Bounds ``[-1, 1]``.
    jac : ndarray, shape (rows, p)
    hess : ndarray, shape (p, p) or None
        ``sum_r weights[r] d2 values_r``.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.sampled import discretize_parametrization, sampled_plant, discrete_augment
    >>> from mancal.loop.periodic import periodic_sampled_plant, periodic_augment
    >>> from mancal.loop.constrained import LoopDerivatives, PeriodicTrajectoryLimit, periodic_trajectory_constraint
    >>> s = mancal.load_system("prototype")
    >>> plant = realistic_plant(s)
    >>> par = discretize_parametrization(filtered_pd(4, 4, tau=1e-4, tied=True), 1e-4)
    >>> ev = LoopDerivatives(discrete_augment(sampled_plant(plant), par.nk), par, [-11155.7, -21.733])
    >>> pa = periodic_augment(periodic_sampled_plant(plant, s, steps=3), par.nk)
    >>> lim = PeriodicTrajectoryLimit("i", np.eye(24)[8], 1.17, np.eye(24)[:1] * 1e-4, pa)
    >>> v, J, H = periodic_trajectory_constraint(ev, lim)
    >>> v.shape, J.shape, H.shape
    ((4,), (4, 2), (2, 2))
    """
    cache = {} if cache is None else cache
    p = len(ev.dP)
    c0 = lim.c if lim.dc is None else lim.c + ev.theta @ lim.dc
    per = lim.steps + 1
    wts = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    vals, jacs = [], []
    H = np.zeros((p, p)) if hessian else None
    for a, x0 in enumerate(lim.points):
        key = ("ltp", id(lim.model), np.asarray(x0, dtype=float).tobytes())
        tr = cache.get(key + (True,)) or (None if hessian else cache.get(key + (False,)))
        if tr is None:
            tr = lim.model.response(ev.par, ev.theta, x0, second=hessian)
            cache[key + (hessian,)] = tr
        y = tr.X @ c0
        dy = tr.dX @ c0
        if lim.dc is not None:
            dy = dy + tr.X @ lim.dc.T
        vals.append(y / lim.limit)
        jacs.append(dy / lim.limit)
        if hessian:
            w = np.ones(per) if wts is None else wts[a * per:(a + 1) * per]
            d2y = np.einsum("kpqn,n,k->pq", tr.d2X, c0, w)
            if lim.dc is not None:
                t1 = np.einsum("kpn,qn,k->pq", tr.dX, lim.dc, w)
                d2y = d2y + t1 + t1.T
            H += d2y / lim.limit
    return np.concatenate(vals), np.vstack(jacs), None if H is None else _sym(H)


# ------------------------------------------------------------------ the NLP

@dataclass(frozen=True)
class ConstraintReport:
    """One named constraint at the design's point.

    Attributes
    ----------
    name : str
    value : float
        The constrained quantity in physical units (a current bound in A, a displacement in
        m, a sensitivity peak, a parameter).
    limit : float
    satisfied : bool
        ``value <= limit`` up to ``1e-6`` relative.
    active : bool
        The constraint is at its limit (``1e-5`` relative) with a positive multiplier.
    multiplier : float
        The sum of its rows' multipliers for the normalized rows ``value/limit <= 1``, in
        units of the cost: ``dJ*/d limit ~ -multiplier / limit``.
    kind : str
        ``"current"``, ``"gap"``, ``"sensitivity"``, ``"bound"`` or ``"output"``.
    method : str
        ``"trajectory"`` (samples plus the ellipsoid tail), ``"ellipsoid"`` (the invariant
        ellipsoid of the initial set), ``"frequency-grid"``, ``"bound"``.
    verified : float or None
        The value re-checked independently after the solve (a fine frequency grid with
        refinement; a finer time grid on a continuous loop), when there is one.
    """

    name: str
    value: float
    limit: float
    satisfied: bool
    active: bool
    multiplier: float
    kind: str = "output"
    method: str = ""
    verified: float | None = None

    def to_dict(self) -> dict:
        """JSON-ready form (CONTROLLER.md's ``constraints`` entries plus ``kind``, ``method``, ``verified``).

        Examples
        --------
        >>> from mancal.loop.constrained import ConstraintReport
        >>> sorted(ConstraintReport("x", 1.0, 2.0, True, False, 0.0).to_dict())[:3]
        ['active', 'kind', 'limit']
        """
        return {"name": self.name, "value": self.value, "limit": self.limit, "satisfied": self.satisfied,
                "active": self.active, "multiplier": self.multiplier, "kind": self.kind, "method": self.method,
                "verified": self.verified}


@dataclass(frozen=True)
class ConstrainedDesign:
    """Result of :func:`design_constrained`.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    names : tuple of str
    J, J0 : float
        Criterion at the result and at the start.
    constraints : tuple of ConstraintReport
    stabilizing : bool
    stability : float
        Spectral abscissa (1/s, continuous) or spectral radius (sampled).
    certificate : dict
        KKT certificate: ``lagrangian_gradient_norm``, ``stationarity`` (relative),
        ``max_violation``, ``complementarity``, ``reduced_hessian_eigenvalues`` (on the
        tangent space of the active constraints), ``second_order`` (positive definite there:
        with the first-order conditions and strict complementarity, a strict local minimum),
        ``active`` (names), ``status`` (IPOPT's), ``iterations``.
    converged : bool
        IPOPT succeeded, the point is feasible and stabilizing.
    time_s : float
    omega : ndarray or None
        The sensitivity grid finally used (rad/s).
    """

    theta: np.ndarray = field(repr=False)
    names: tuple[str, ...]
    J: float
    J0: float
    constraints: tuple[ConstraintReport, ...]
    stabilizing: bool
    stability: float
    certificate: dict = field(repr=False)
    converged: bool
    time_s: float
    omega: np.ndarray | None = field(default=None, repr=False)


def _casadi_callback_classes():
    import casadi as ca

    class _CB(ca.Callback):
        # A CasADi function evaluated by NumPy (values only; derivatives come from other callbacks)
        def __init__(self, name, fun, shapes_in, shapes_out, sparsity_out=None, jac=None):
            ca.Callback.__init__(self)
            self._fun, self._in, self._out = fun, shapes_in, shapes_out
            self._sp, self._jacfun, self._refs = sparsity_out, jac, []
            self.construct(name, {})

        def get_n_in(self):
            return len(self._in)

        def get_n_out(self):
            return len(self._out)

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(*self._in[i])

        def get_sparsity_out(self, i):
            if self._sp is not None and self._sp[i] is not None:
                return self._sp[i]
            return ca.Sparsity.dense(*self._out[i])

        def eval(self, args):
            return [ca.DM(r) for r in self._fun(*[np.array(a) for a in args])]

        def has_jacobian(self):
            return self._jacfun is not None

        def get_jacobian(self, name, inames, onames, opts):
            shapes = list(self._in) + list(self._out)
            outs = [(self._out[o][0] * self._out[o][1], self._in[0][0]) for o in range(len(self._out))]
            cb = _CB(name, lambda *a: self._jacfun(a[0]), shapes, outs)
            self._refs.append(cb)           # CasADi holds a raw pointer: keep the object alive
            return cb

    return _CB


class _Problem:
    """Values and derivatives of the scaled NLP at ``xi`` (``theta = d * xi``), cached."""

    def __init__(self, loop, par, criterion, W, G, outputs, trajectories, sensitivity, d, Js, periodic=()):
        self.loop, self.par, self.criterion, self.W, self.G = loop, par, criterion, W, G
        self.outputs, self.trajectories, self.sensitivity = list(outputs), list(trajectories), sensitivity
        self.periodic = list(periodic)
        self.d, self.Js = d, Js
        self._cache: dict = {}
        self.evaluations = 0

    def _ev(self, xi: np.ndarray):
        key = xi.tobytes()
        hit = self._cache.get(key)
        if hit is None:
            if len(self._cache) > 8:
                self._cache.clear()
            try:
                hit = {"ev": LoopDerivatives(self.loop, self.par, self.d * xi), "traj": {}}
            except NumericalError:
                hit = {"ev": None}
            self._cache[key] = hit
            self.evaluations += 1
        return hit

    def rows(self, xi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, g, grad_f, jac_g)`` scaled; NaN when the loop is unstable (IPOPT backtracks)."""
        h = self._ev(xi)
        if "rows" in h:
            return h["rows"]
        ev = h["ev"]
        ng = self.ng
        p = self.d.size
        if ev is None:
            out = (math.nan, np.full(ng, math.nan), np.full(p, math.nan), np.full((ng, p), math.nan))
            h["rows"] = out
            return out
        try:
            J, gJ, _ = criterion_value(ev, self.criterion, self.W, self.G, hessian=False)
            g, jac = [], []
            for lim in self.outputs:
                for val, grad, _ in output_constraint(ev, lim, hessian=False):
                    g.append(np.array([val / lim.limit ** 2]))
                    jac.append(grad[None, :] / lim.limit ** 2)
            for lim in self.trajectories:
                v, Jt, _, _ = trajectory_constraint(ev, lim, hessian=False, cache=h["traj"])
                g.append(v)
                jac.append(Jt)
            for lim in self.periodic:
                v, Jt, _ = periodic_trajectory_constraint(ev, lim, hessian=False, cache=h["traj"])
                g.append(v)
                jac.append(Jt)
            if self.sensitivity is not None:
                hv, hj, _ = sensitivity_constraint(ev, self.sensitivity, hessian=False)
                g.append(hv / self.sensitivity.peak ** 2)
                jac.append(hj / self.sensitivity.peak ** 2)
            gv = np.concatenate(g) if g else np.zeros(0)
            jv = np.vstack(jac) if jac else np.zeros((0, p))
            out = (J / self.Js, gv, gJ * self.d / self.Js, jv * self.d[None, :])
        except NumericalError:
            out = (math.nan, np.full(ng, math.nan), np.full(p, math.nan), np.full((ng, p), math.nan))
        h["rows"] = out
        return out

    def hessian(self, xi: np.ndarray, lam_f: float, lam_g: np.ndarray) -> np.ndarray:
        """Hessian of ``lam_f f + lam_g' g`` in ``xi``."""
        h = self._ev(xi)
        ev = h["ev"]
        p = self.d.size
        if ev is None:
            return np.full((p, p), math.nan)
        try:
            H = np.zeros((p, p))
            if lam_f != 0.0:
                H += lam_f * cast(Any, criterion_value(ev, self.criterion, self.W, self.G)[2]) / self.Js
            r = 0
            for lim in self.outputs:
                for _, _, Hg in output_constraint(ev, lim, hessian=True):
                    if lam_g[r] != 0.0:
                        H += lam_g[r] * Hg / lim.limit ** 2
                    r += 1
            for lim in self.trajectories:
                nr = lim.points.shape[0] * (lim.steps + 2)
                w = lam_g[r:r + nr]
                if np.any(w != 0.0):
                    H += trajectory_constraint(ev, lim, hessian=True, weights=w, cache=h["traj"])[2]
                r += nr
            for lim in self.periodic:
                nr = lim.rows
                w = lam_g[r:r + nr]
                if np.any(w != 0.0):
                    H += periodic_trajectory_constraint(ev, lim, hessian=True, weights=w, cache=h["traj"])[2]
                r += nr
            if self.sensitivity is not None:
                w = lam_g[r:]
                if np.any(w != 0.0):
                    H += sensitivity_constraint(ev, self.sensitivity, hessian=True, weights=w)[2] / \
                        self.sensitivity.peak ** 2
        except NumericalError:
            return np.full((p, p), math.nan)
        return self.d[:, None] * H * self.d[None, :]

    @property
    def ng(self) -> int:
        n = sum(lim.initial.states.shape[0] if lim.initial.kind == "points" else 1 for lim in self.outputs)
        n += sum(lim.points.shape[0] * (lim.steps + 2) for lim in self.trajectories)
        n += sum(lim.rows for lim in self.periodic)
        if self.sensitivity is not None:
            n += self.sensitivity.omega.size * self.loop.q
        return n

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for lim in self.outputs:
            k = lim.initial.states.shape[0] if lim.initial.kind == "points" else 1
            lo += [-np.inf] * k
            hi += [1.0] * k
        for lim in self.trajectories:
            k = lim.points.shape[0]
            lo += [-1.0] * (k * (lim.steps + 1)) + [-np.inf] * k
            hi += [1.0] * (k * (lim.steps + 1)) + [1.0] * k
        for lim in self.periodic:
            lo += [-1.0] * lim.rows
            hi += [1.0] * lim.rows
        if self.sensitivity is not None:
            k = self.sensitivity.omega.size * self.loop.q
            lo += [-np.inf] * k
            hi += [1.0] * k
        return np.array(lo), np.array(hi)

    def groups(self) -> list[tuple[str, slice, str, str, Any]]:
        """``(name, rows, kind, method, limit-object)`` of each named constraint."""
        out = []
        r = 0
        for lim in self.outputs:
            k = lim.initial.states.shape[0] if lim.initial.kind == "points" else 1
            out.append((lim.name, slice(r, r + k), lim.kind, "ellipsoid", lim))
            r += k
        for lim in self.trajectories:
            k = lim.points.shape[0] * (lim.steps + 2)
            out.append((lim.name, slice(r, r + k), lim.kind, "trajectory", lim))
            r += k
        for lim in self.periodic:
            method = "nonlinear-trajectory" if "nonlinear" in type(lim.model).__name__.lower() else "ltp-trajectory"
            out.append((lim.name, slice(r, r + lim.rows), lim.kind, method, lim))
            r += lim.rows
        if self.sensitivity is not None:
            q = self.loop.q
            nw = self.sensitivity.omega.size
            for i in range(q):
                out.append((f"sensitivity peak, channel {i + 1}", slice(r + i, r + nw * q, q), "sensitivity",
                            "frequency-grid", self.sensitivity))
        return out


def _physical(group_kind: str, method: str, lim: Any, g: np.ndarray) -> float:
    """The physical value of a constraint group from its normalized rows."""
    if method == "ellipsoid":
        return float(math.sqrt(max(float(np.max(g)), 0.0)) * lim.limit)
    if method in ("ltp-trajectory", "nonlinear-trajectory"):
        return float(np.max(np.abs(g)) * lim.limit)
    if method == "trajectory":
        npts = lim.points.shape[0]
        samples = g[: npts * (lim.steps + 1)]
        tail = g[npts * (lim.steps + 1):]
        return float(max(float(np.max(np.abs(samples))), math.sqrt(max(float(np.max(tail)), 0.0))) * lim.limit)
    return float(math.sqrt(max(float(np.max(g)), 0.0)) * lim.peak)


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
                       tol: float = 1e-9, max_iter: int = 300, refine_rounds: int = 8,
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
        Sampled-response limits with the ellipsoid tail.
    periodic : sequence of PeriodicTrajectoryLimit
        Sampled-response limits on the time-periodic model over a horizon (a sampled loop;
        no tail: verify by simulation).
    sensitivity : SensitivityLimit, optional
        Per-channel peak on a frequency grid; after each solve the peaks are re-checked on a
        fine grid with refinement, and a channel's peak frequency above the limit joins the grid
        (``refine_rounds`` times at most).
    bounds : dict name -> (lo, hi) or (lo array, hi array), optional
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
    import casadi as ca

    t_start = time.perf_counter()
    theta0 = np.asarray(theta0, dtype=float).reshape(-1)
    if theta0.shape != (par.size,):
        raise ArgumentError(f"theta0 must have {par.size} entries ({', '.join(par.names)}), got {theta0.size}")
    W = None if W is None else np.asarray(W, dtype=float)
    G = None if G is None else np.asarray(G, dtype=float)
    periodic = list(periodic)
    for lim in periodic:
        if not isinstance(loop, DiscreteAugmented):
            raise ArgumentError(f"{lim.name}: a limit on the time-periodic sampled loop needs a sampled loop "
                                "(DiscreteAugmented)")
        if lim.model.nbar != loop.Abar.shape[0] or lim.model.nk != par.nk:
            raise ArgumentError(f"{lim.name}: its periodic loop has {lim.model.nbar} states, the loop "
                                f"{loop.Abar.shape[0]}")
    try:
        ev0 = LoopDerivatives(loop, par, theta0)
    except NumericalError as exc:
        raise ArgumentError(f"the initial parameters do not stabilize the loop: {exc}") from None
    J0 = criterion_value(ev0, criterion, W, G, hessian=False)[0]
    if not (math.isfinite(J0) and J0 > 0):
        raise NumericalError(f"the criterion at the start is {J0!r}; it must be finite and > 0")
    d = np.where(theta0 != 0.0, np.abs(theta0), 1.0)
    lo, hi = _bounds(par, bounds)
    if np.any((theta0 < lo) | (theta0 > hi)):
        j = int(np.flatnonzero((theta0 < lo) | (theta0 > hi))[0])
        raise ArgumentError(f"theta0 {par.names[j]} = {theta0[j]:g} is outside its bounds [{lo[j]:g}, {hi[j]:g}]")
    sens = sensitivity
    CB = _casadi_callback_classes()
    xi0 = theta0 / d
    lam0 = None
    rounds = 0
    total_iter = 0
    while True:
        prob = _Problem(loop, par, criterion, W, G, outputs, trajectories, sens, d, J0, periodic)
        p, ng = par.size, prob.ng

        def fg(x, prob=prob):
            f, g, _, _ = prob.rows(x.ravel())
            return [np.array([[f]]), g.reshape(-1, 1)]

        def fg_jac(x, prob=prob):
            _, _, gf, jg = prob.rows(np.asarray(x).ravel())
            return [gf.reshape(1, -1), jg]

        def grad_f(x, _p, prob=prob):
            f, _, gf, _ = prob.rows(x.ravel())
            return [np.array([[f]]), gf.reshape(-1, 1)]

        def jac_g(x, _p, prob=prob):
            _, g, _, jg = prob.rows(x.ravel())
            return [g.reshape(-1, 1), jg]

        def hess_l(x, _p, lf, lg, prob=prob):
            return [np.triu(prob.hessian(x.ravel(), float(np.asarray(lf).item()), np.asarray(lg).ravel()))]

        cb_fg = CB("mancal_fg", fg, [(p, 1)], [(1, 1), (ng, 1)], jac=fg_jac)
        cb_gf = CB("mancal_grad_f", grad_f, [(p, 1), (0, 1)], [(1, 1), (p, 1)])
        cb_jg = CB("mancal_jac_g", jac_g, [(p, 1), (0, 1)], [(ng, 1), (ng, p)])
        cb_hl = CB("mancal_hess_l", hess_l, [(p, 1), (0, 1), (1, 1), (ng, 1)], [(p, p)],
                   sparsity_out=[ca.Sparsity.upper(p)])
        x = ca.MX.sym("xi", p)
        out = cb_fg(x)
        opts = {"grad_f": cb_gf, "jac_g": cb_jg, "hess_lag": cb_hl, "print_time": False, "calc_lam_p": False,
                "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol, "ipopt.max_iter": max_iter,
                "ipopt.mu_strategy": "adaptive", "ipopt.constr_viol_tol": 1e-9, "ipopt.acceptable_iter": 0,
                # IPOPT's line search tries points where the LTP rows are NaN and backtracks: not news
                "show_eval_warnings": False}
        if lam0 is not None:
            opts["ipopt.warm_start_init_point"] = "yes"
        solver = ca.nlpsol("mancal_constrained", "ipopt", {"x": x, "f": out[0], "g": out[1]}, opts)
        glo, ghi = prob.bounds()
        args = dict(x0=xi0, lbx=lo / d, ubx=hi / d, lbg=glo, ubg=ghi)
        if lam0 is not None and lam0[0].size == ng:
            args.update(lam_x0=lam0[1], lam_g0=lam0[0])
        sol = solver(**args)
        stats = solver.stats()
        total_iter += int(stats.get("iter_count", 0))
        xi = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        if sens is None or rounds >= refine_rounds:
            break
        # re-check the sensitivity peaks on a fine grid; add the frequencies of violations
        from mancal.loop.sensitivity import sensor_sensitivity_peaks

        try:
            pk = sensor_sensitivity_peaks(loop, par.K(d * xi), Ts=sens.Ts, points=verify_points)
        except (NumericalError, np.linalg.LinAlgError):
            break
        bad = [2 * math.pi * f * r for v, f in zip(pk.peaks, pk.peak_hz) if v > sens.peak * (1 + 1e-6)
               for r in (0.99, 0.998, 1.0, 1.002, 1.01)]
        if not bad:
            break
        sens = SensitivityLimit(sens.peak, np.unique(np.r_[sens.omega, bad]), sens.Ts)
        # rows change, so restart the multipliers but keep the point
        xi0, lam0, rounds = xi, None, rounds + 1
        # keep only the trust of the new point: it is stabilizing (IPOPT never accepted NaN)
    theta = d * xi
    return _finish(loop, par, theta, theta0, J0, criterion, W, G, prob, lam_g, lam_x, lo, hi, d,
                   str(stats.get("return_status", "")), total_iter, time.perf_counter() - t_start, sens,
                   verify_points)


def _finish(loop, par, theta, theta0, J0, criterion, W, G, prob, lam_g, lam_x, lo, hi, d, status, iterations,
            elapsed, sens, verify_points) -> ConstrainedDesign:
    try:
        ev = LoopDerivatives(loop, par, theta)
    except NumericalError as exc:
        raise NumericalError(f"the constrained design ended at a non-stabilizing point ({status}): {exc}") from None
    xi = theta / d
    f, g, gf, jg = prob.rows(xi)
    J = f * J0
    glo, ghi = prob.bounds()
    reports = []
    worst_name, worst = None, 0.0
    for name, rows, kind, method, lim in prob.groups():
        gv = g[rows]
        value = _physical(kind, method, lim, gv)
        limit = float(lim.peak if method == "frequency-grid" else lim.limit)
        mult = float(np.sum(np.abs(lam_g[rows]))) * J0
        at = float(np.max(np.maximum(gv - ghi[rows], glo[rows] - gv))) > -1e-5 if gv.size else False
        verified = None
        if method == "frequency-grid":
            from mancal.loop.sensitivity import sensor_sensitivity_peaks

            pk = sensor_sensitivity_peaks(loop, par.K(theta), Ts=sens.Ts, points=verify_points)
            verified = float(pk.peaks[int(name.rsplit(" ", 1)[1]) - 1])
        elif method == "trajectory" and lim.step is not None:
            verified = _verify_continuous(ev, lim, theta)
        shown = value if verified is None else max(value, verified)
        ok = shown <= limit * (1 + 1e-6)
        if not ok and (shown / limit - 1) > worst:
            worst_name, worst = name, shown / limit - 1
        reports.append(ConstraintReport(name=name, value=value, limit=limit, satisfied=bool(ok),
                                        active=bool(at and mult > 1e-9 * J0), multiplier=mult, kind=kind,
                                        method=method, verified=verified))
    for j, nm in enumerate(par.names):
        for side, b in (("lower", lo[j]), ("upper", hi[j])):
            if math.isfinite(b):
                mult = abs(float(lam_x[j])) * J0 / d[j] if (lam_x[j] < 0) == (side == "lower") else 0.0
                ok = theta[j] >= b - 1e-9 * abs(b) if side == "lower" else theta[j] <= b + 1e-9 * abs(b)
                at_bound = abs(theta[j] - b) <= 1e-6 * max(1, abs(b))
                reports.append(ConstraintReport(name=f"{side} bound on {nm}", value=float(theta[j]), limit=float(b),
                                                satisfied=bool(ok), active=bool(at_bound and mult > 0),
                                                multiplier=mult, kind="bound", method="bound"))
    if worst_name is not None and worst > 1e-4:
        raise NumericalError(f"the constraint {worst_name!r} cannot be met from this start: at the best point "
                             f"IPOPT found ({status}) it is {worst * 100:.3g} % over its limit")
    cert = _certificate(prob, xi, lam_g, lam_x, lo / d, hi / d, glo, ghi, J0, theta, status, iterations, ev)
    cert["active"] = [r.name for r in reports if r.active]
    converged = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and all(r.satisfied for r in reports)
    return ConstrainedDesign(theta=theta, names=par.names, J=float(J), J0=float(J0), constraints=tuple(reports),
                             stabilizing=True, stability=float(ev.stability), certificate=cert, converged=converged,
                             time_s=float(elapsed), omega=None if sens is None else sens.omega)


def _verify_continuous(ev: LoopDerivatives, lim: TrajectoryLimit, theta: np.ndarray, refine: int = 8) -> float:
    """The continuous response's peak of ``|c' x|`` on a grid ``refine`` times finer, and the tail."""
    import scipy.linalg

    h = float(cast(Any, lim.step)) / refine
    Phi = scipy.linalg.expm(ev.Acl * h)
    c = lim.c if lim.dc is None else lim.c + theta @ lim.dc
    peak = 0.0
    for x0 in lim.points:
        x = np.asarray(x0, dtype=float)
        for _ in range(lim.steps * refine + 1):
            peak = max(peak, abs(float(c @ x)))
            x = Phi @ x
    return peak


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
