"""Limits on the sampled (or finely stepped) response of the LTI loop from initial points, with
the invariant-ellipsoid tail (:mod:`mancal.loop.constrained`): rows, exact derivatives and the
finer-grid re-check of a continuous loop.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.trajectory_limits import TrajectoryLimit
>>> TrajectoryLimit("x", np.ones(1), 1.0, np.array([[1.0]]), 3, step=0.1).steps
3
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError
from mancal.loop.loop_derivatives import LoopDerivatives, sym

__all__ = ["TrajectoryLimit", "trajectory_constraint", "verify_continuous"]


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
    return s, ds, sym(Hs)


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
                H += w_t * sym(Hg) / L2
    values = np.concatenate(vals + [np.array(tails)])
    jac = np.vstack(jacs + [np.array(tjacs)])
    return values, jac, None if H is None else sym(H), npts


def verify_continuous(ev: LoopDerivatives, lim: TrajectoryLimit, theta: np.ndarray, refine: int = 8) -> float:
    """The continuous response's peak of ``|c' x|`` on a grid ``refine`` times finer than the
    limit's (the re-check of a continuous loop's sampled rows).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained import LoopDerivatives, TrajectoryLimit
    >>> from mancal.loop.trajectory_limits import verify_continuous
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> verify_continuous(ev, TrajectoryLimit("x", np.ones(1), 4.0, np.array([[2.0]]), 2, step=0.5), ev.theta)
    2.0
    """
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
