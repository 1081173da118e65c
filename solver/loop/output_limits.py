"""Limits whose proof is the invariant ellipsoid of the loop's cost matrix (outputs over all
time, :mod:`mancal.loop.constrained`), the design criterion, and the sensitivity peaks on a
frequency grid: their values with exact gradients and Hessians in ``theta``.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.output_limits import InitialSet
>>> InitialSet.point([1.0, 2.0]).states.shape
(1, 2)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.loop_derivatives import LoopDerivatives, sym
from mancal.loop.command_output import CommandRow, output_at
from mancal.loop.trajectory_limits import check_offset, s_terms

__all__ = ["InitialSet", "criterion_value", "OutputLimit", "output_constraint", "SensitivityLimit",
           "sensitivity_constraint"]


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
    M = sym(G.T @ ev.P @ G)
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
    return float(lam[-1]), g, sym(H)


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
        E.g. ``"current i(a.u_x)"``.
    c : ndarray, shape (nbar,)
        The output's fixed part.
    limit : float
        ``z_max`` (physical units of the output).
    initial : InitialSet
    dc : ndarray, shape (p, nbar), optional
        ``dc/dtheta`` of an output linear in ``theta``; ``None``: ``c`` fixed.
    command : CommandRow, optional
        Adds the controller's command ``g (K(theta) Cbar x)_j`` to the output (the held command
        of a sampled loop with no delay; :mod:`mancal.loop.command_output`).
    kind : str
        ``"current"``, ``"gap"`` or ``"output"`` (what the report groups by).
    unit : str
    offset : float
        The output's value at the operating point: the limit is on ``offset + c' x(t)`` (a coil
        current ``u_op + du`` of a loaded plant); the ellipsoid, symmetric about the operating
        point, bounds ``|c' x|`` by :attr:`room` ``= limit - |offset|``.
    """

    name: str
    c: np.ndarray = field(repr=False)
    limit: float
    initial: InitialSet = field(repr=False)
    dc: np.ndarray | None = field(default=None, repr=False)
    kind: str = "output"
    unit: str = ""
    offset: float = 0.0
    command: CommandRow | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")
        check_offset(self.name, self.offset, self.limit, self.unit)

    @property
    def room(self) -> float:
        """``limit - |offset|``: the bound on ``|c' x(t)|`` (the row ``rho c' P^-1 c <= room^2``)."""
        return self.limit - abs(self.offset)


def output_constraint(ev: LoopDerivatives, lim: OutputLimit,
                      hessian: bool = True) -> list[tuple[float, np.ndarray, np.ndarray | None]]:
    """``g = rho c' P^-1 c`` with gradient and Hessian, one per member of the initial set.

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
    c, dc = output_at(lim, ev)
    s, ds, Hs = s_terms(ev, c, dc, hessian, lim)
    out = []
    for rho, drho, Hrho in _rho(ev, lim.initial, hessian):
        g = rho * s
        grad = drho * s + rho * ds
        H = None if not hessian else sym(cast(Any, Hrho) * s + np.outer(drho, ds) + np.outer(ds, drho)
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
    mimo : float or None
        A bound on ``sigma_max(S(w))`` on the same grid as well
        (:func:`mancal.loop.sensitivity.mimo_sensitivity_rows`); ``None``: none.
    """

    peak: float
    omega: np.ndarray = field(repr=False)
    Ts: float | None = None
    mimo: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.peak) and self.peak > 0):
            raise ArgumentError(f"sensitivity peak limit must be finite and > 0, got {self.peak!r}")
        if self.mimo is not None and not (math.isfinite(self.mimo) and self.mimo > 0):
            raise ArgumentError(f"MIMO sensitivity peak limit must be finite and > 0, got {self.mimo!r}")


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
    E = par.jacobian(ev.theta)            # E_j = dK/dtheta_j here (everywhere for an affine structure)
    p = E.shape[0]
    GK = np.zeros(E.shape[1:]) if hessian and not par.affine else None   # sum_r w_r dh_r/dK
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
                if GK is not None:
                    # dS_ii/dK_ab = U_ia V_bi: the weight of a nonaffine map's curvature
                    GK += 2.0 * np.einsum("i,ia,bi->ab", wk * np.conj(Sd), U, V).real
    if GK is not None and H is not None:
        H += par.curvature(ev.theta, GK)
    return h.reshape(-1), jac.reshape(-1, p), None if H is None else sym(H)
