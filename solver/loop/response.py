"""The sampled response of a loop from a set of initial states, its outputs, and their exact
first and second derivatives in the controller parameters ``theta``: the one engine behind the
trajectory rows of the constrained design.

A sampled loop advances ``x_{k+1} = Phi_k(theta) x_k``: one ``Phi`` on the time-invariant (LTI)
model, one per sample on the time-periodic (LTP) model, or a CasADi step on the nonlinear model.
With ``D_ki = dPhi_k / dtheta_i`` and ``D2_kij = d2 Phi_k / dtheta_i dtheta_j`` the forward
sensitivities are exact for the recursion::

    dx_{k+1,i}    = Phi_k dx_{k,i} + D_ki x_k
    d2x_{k+1,ij}  = Phi_k d2x_{k,ij} + D_ki dx_{k,j} + D_kj dx_{k,i} + D2_kij x_k

(``D2 = 0`` where ``Phi_k`` is affine in ``theta``: every sampled loop ``Abar_k + Bbar_k K(theta)
Cbar``; a continuous loop's ``e^{A(theta) h}`` has both, :func:`transition_derivatives`). A
recursion is described by a *step* object (:class:`LinearStep`, or any object with the same
``apply`` / ``dapply`` / ``d2apply`` / ``batch_shape``, e.g. the phase grid's stacked
recursion of :mod:`mancal.loop.phase_grid`); :func:`propagate` runs it for a batch of initial
states at once, and :func:`output_rows` turns the response into the rows ``y_k = c(theta)' x_k``
whose peaks the constraint rows bound. :class:`CasadiStepResponse` does the same for a
nonlinear step given as CasADi expressions, its sensitivities carried through the step by
``jtimes`` and the samples accumulated by ``mapaccum``.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.response import LinearStep, propagate
>>> r = propagate(LinearStep(np.array([[0.5]]), np.ones((1, 1, 1))), [[1.0], [2.0]], steps=2)
>>> r.X[..., 0].tolist(), r.dX[..., 0, 0].tolist()          # x_k = x0 t^k, dx_k = x0 k t^(k-1)
([[1.0, 0.5, 0.25], [2.0, 1.0, 0.5]], [[0.0, 1.0, 1.0], [0.0, 2.0, 2.0]])
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError

__all__ = ["SampledResponse", "LinearStep", "transition_derivatives", "propagate", "output_rows",
           "CasadiStepResponse"]


@dataclass(frozen=True)
class SampledResponse:
    """The samples ``x_k`` (``k = 0..steps``) of a response with their derivatives in ``theta``.

    ``...`` is the batch shape (that of the initial states, broadcast with the step's own).

    Attributes
    ----------
    X : ndarray, shape (..., steps + 1, n)
    dX : ndarray, shape (..., steps + 1, p, n)
    d2X : ndarray or None, shape (..., steps + 1, p, p, n)
    """

    X: np.ndarray = field(repr=False)
    dX: np.ndarray = field(repr=False)
    d2X: np.ndarray | None = field(repr=False)


def _mul(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``M v`` for row vectors ``v`` (..., e, n) and matrices ``M`` (..., r, n) -> (..., e, r);
    one BLAS product when ``M`` has no batch axes."""
    if M.ndim == 2:
        return (v.reshape(-1, v.shape[-1]) @ M.T).reshape(v.shape[:-1] + (M.shape[0],))
    return v @ np.swapaxes(M, -1, -2)


class LinearStep:
    """``x_{k+1} = F_k x_k`` with ``dF_k / dtheta_i = D_ki`` and (optionally) the second
    derivatives ``D2_kij``, at one ``theta``.

    Parameters
    ----------
    F : ndarray, shape (..., n, n) or (..., steps, n, n)
        One matrix for every sample (``time_varying=False``) or one per sample; ``...`` a batch
        of recursions (e.g. the start phases of the ripple).
    D : ndarray, shape (..., p, n, n) or (..., steps, p, n, n)
    D2 : ndarray, optional, shape (p, p, n, n)
        Constant in ``k`` (the continuous LTI loop's ``e^{A h}``); ``None``: ``F`` affine.
    time_varying : bool
        ``F`` and ``D`` have a time axis (one matrix per sample) before the matrices' axes.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import LinearStep
    >>> st = LinearStep(np.full((3, 2, 2), 0.1), np.ones((3, 1, 2, 2)), time_varying=True)
    >>> st.n, st.p, st.steps, st.batch_shape
    (2, 1, 3, ())
    """

    def __init__(self, F: Any, D: Any, D2: Any = None, *, time_varying: bool = False):
        F, D = np.asarray(F, dtype=float), np.asarray(D, dtype=float)
        if F.ndim < 2 or F.shape[-1] != F.shape[-2] or D.ndim < 3 or D.shape[-2:] != F.shape[-2:]:
            raise ArgumentError(f"F must be (..., n, n) and D (..., p, n, n); got {F.shape} and {D.shape}")
        tv = bool(time_varying)
        if tv and (F.ndim < 3 or D.ndim < 4 or D.shape[-4] != F.shape[-3]):
            raise ArgumentError(f"a time-varying F (..., steps, n, n) needs D (..., steps, p, n, n); "
                                f"got {F.shape} and {D.shape}")
        self.F, self.D, self.time_varying = F, D, tv
        self.D2 = None if D2 is None else np.asarray(D2, dtype=float)
        self.n, self.p = F.shape[-1], D.shape[-3]
        self.steps = F.shape[-3] if tv else None
        self.batch_shape = F.shape[:-3] if tv else F.shape[:-2]
        # D with its p rows stacked: D_i v for all i in one product
        self._Dr = D.reshape(D.shape[:-3] + (self.p * self.n, self.n))

    def _at(self, A: np.ndarray, k: int, axes: int) -> np.ndarray:
        return A[(Ellipsis, k) + (slice(None),) * axes] if self.time_varying else A

    def apply(self, k: int, v: np.ndarray) -> np.ndarray:
        """``F_k v`` for ``v`` (..., e, n) -> (..., e, n)."""
        return _mul(v, self._at(self.F, k, 2))

    def dapply(self, k: int, v: np.ndarray) -> np.ndarray:
        """``D_ki v`` for ``v`` (..., e, n) -> (..., e, p, n)."""
        out = _mul(v, self._at(self._Dr, k, 2))
        return out.reshape(out.shape[:-1] + (self.p, self.n))

    def d2apply(self, k: int, v: np.ndarray) -> np.ndarray | None:
        """``D2_kij v`` for ``v`` (..., n) -> (..., p, p, n), or ``None`` (``F`` affine)."""
        if self.D2 is None:
            return None
        return np.einsum("ijab,...b->...ija", self.D2, v)


def transition_derivatives(A: np.ndarray, dA: list[np.ndarray], h: float,
                           second: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``Phi = e^{A h}``, its derivatives along ``dA_i`` and (``second``) the mixed second ones,
    from block-triangular exponentials (Van Loan 1978): the step of a continuous LTI loop
    sampled every ``h`` seconds.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    dA : sequence of p ndarrays, shape (n, n)
        ``dA / dtheta_i`` (``A`` affine in ``theta``).
    h : float
        Step (s).
    second : bool

    Returns
    -------
    Phi : ndarray, shape (n, n)
    D : ndarray, shape (p, n, n)
    D2 : ndarray, shape (p, p, n, n), or None

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import transition_derivatives
    >>> Phi, D, D2 = transition_derivatives(np.array([[-1.0]]), [np.array([[1.0]])], 0.5, True)
    >>> [round(float(v), 6) for v in (Phi[0, 0], D[0, 0, 0], D2[0, 0, 0, 0])]   # e^-h, h e^-h, h^2 e^-h
    [0.606531, 0.303265, 0.151633]
    """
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
    D = np.array(d1, dtype=float).reshape(p, n, n)
    if not second:
        return Phi, D, None
    d2 = np.zeros((p, p, n, n))
    for i in range(p):
        for j in range(p):
            M = np.zeros((3 * n, 3 * n))
            for b in range(3):
                M[b * n:(b + 1) * n, b * n:(b + 1) * n] = A
            M[:n, n:2 * n] = dA[i]
            M[n:2 * n, 2 * n:] = dA[j]
            d2[i, j] = scipy.linalg.expm(M * h)[:n, 2 * n:]
    return Phi, D, d2 + np.swapaxes(d2, 0, 1)


def propagate(step: Any, x0: Any, steps: int | None = None, second: bool = True) -> SampledResponse:
    """The response of ``step`` from the initial states ``x0`` with its exact derivatives.

    Parameters
    ----------
    step : LinearStep
        Or any object with ``n``, ``p``, ``steps``, ``batch_shape``, ``apply``, ``dapply`` and
        ``d2apply`` of the same meaning.
    x0 : array_like, shape (..., n)
        Initial states; ``...`` broadcasts with ``step.batch_shape``.
    steps : int, optional
        Samples after the initial one; default ``step.steps`` (a time-varying step's length).
    second : bool
        Also the second derivatives.

    Returns
    -------
    SampledResponse
        Batch shape ``broadcast(x0.shape[:-1], step.batch_shape)``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import LinearStep, propagate
    >>> r = propagate(LinearStep(np.full((2, 1, 1), 0.5), np.ones((2, 1, 1, 1)), time_varying=True), [1.0])
    >>> r.X.ravel().tolist(), r.d2X.ravel().tolist()           # x_k = t^k, d2x_k = k (k-1) t^(k-2)
    ([1.0, 0.5, 0.25], [0.0, 0.0, 2.0])
    """
    steps = step.steps if steps is None else steps
    if steps is None or isinstance(steps, bool) or int(steps) != steps or steps < 0:
        raise ArgumentError(f"steps must be a whole number >= 0, got {steps!r}")
    steps = int(steps)
    if step.steps is not None and steps > step.steps:
        raise ArgumentError(f"the step has {step.steps} samples, {steps} asked for")
    n, p = step.n, step.p
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim < 1 or x0.shape[-1] != n:
        raise ArgumentError(f"x0 must have {n} entries (loop states) in its last axis, got shape {x0.shape}")
    batch = np.broadcast_shapes(x0.shape[:-1], tuple(step.batch_shape))
    x = np.broadcast_to(x0, batch + (n,)).reshape(batch + (1, n)).copy()
    dx = np.zeros(batch + (p, n))
    d2x = np.zeros(batch + (p * p, n)) if second else None
    X = np.empty(batch + (steps + 1, n))
    dX = np.empty(batch + (steps + 1, p, n))
    d2X = np.empty(batch + (steps + 1, p, p, n)) if second else None
    for k in range(steps + 1):
        X[..., k, :], dX[..., k, :, :] = x[..., 0, :], dx
        if d2X is not None and d2x is not None:
            d2X[..., k, :, :, :] = d2x.reshape(batch + (p, p, n))
        if k == steps:
            break
        if second:
            cross = step.dapply(k, dx)                        # [j, i] = D_i dx_j
            cross = cross + np.swapaxes(cross, -3, -2)
            nd2 = step.apply(k, d2x) + cross.reshape(batch + (p * p, n))
            extra = step.d2apply(k, x[..., 0, :])
            d2x = nd2 if extra is None else nd2 + extra.reshape(batch + (p * p, n))
        dx = step.apply(k, dx) + step.dapply(k, x)[..., 0, :, :]
        x = step.apply(k, x)
    return SampledResponse(X=X, dX=dX, d2X=d2X)


def output_rows(resp: SampledResponse, c: Any, dc: Any = None, weights: Any = None,
                hessian: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The outputs ``y_k = c(theta)' x_k`` of a response, their gradients, and the weighted sum
    of their Hessians.

    Parameters
    ----------
    resp : SampledResponse
        Batch shape ``...``, ``steps + 1`` samples.
    c : array_like, shape (n,) or (steps + 1, n)
        The output at ``theta`` (one for all samples, or ``C_k`` per sample).
    dc : array_like, optional, shape (p, n)
        ``dc / dtheta`` of an output linear in ``theta`` (``None``: ``c`` fixed).
    weights : array_like, optional, shape (..., steps + 1)
        Of the Hessian sum; default ones.
    hessian : bool

    Returns
    -------
    y : ndarray, shape (..., steps + 1)
    dy : ndarray, shape (..., steps + 1, p)
    hess : ndarray, shape (p, p), or None
        ``sum weights d2 y`` (symmetric).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import LinearStep, propagate, output_rows
    >>> r = propagate(LinearStep(np.array([[0.5]]), np.ones((1, 1, 1))), [2.0], steps=2)
    >>> y, dy, H = output_rows(r, [3.0])
    >>> y.tolist(), dy[:, 0].tolist(), H.tolist()          # 6 t^k, 6 k t^(k-1), 6 sum k (k-1) t^(k-2)
    ([6.0, 3.0, 1.5], [0.0, 6.0, 6.0], [[12.0]])
    """
    c = np.asarray(c, dtype=float)
    if c.ndim == 1:
        y, dy = resp.X @ c, resp.dX @ c
    else:
        y, dy = np.einsum("...kn,kn->...k", resp.X, c), np.einsum("...kpn,kn->...kp", resp.dX, c)
    if dc is not None:
        dc = np.asarray(dc, dtype=float)
        dy = dy + resp.X @ dc.T
    if not hessian:
        return y, dy, None
    if resp.d2X is None:
        raise ArgumentError("the Hessian of the outputs needs a response with second derivatives")
    w = np.ones(y.shape) if weights is None else np.broadcast_to(np.asarray(weights, dtype=float), y.shape)
    if c.ndim == 1:
        wx = np.tensordot(w, resp.d2X, axes=(tuple(range(w.ndim)), tuple(range(w.ndim))))   # (p, p, n)
        H = wx @ c
    else:
        d2 = resp.d2X.reshape((-1,) + resp.d2X.shape[-4:])
        H = np.einsum("akpqn,kn,ak->pq", d2, c, w.reshape(-1, w.shape[-1]))
    if dc is not None:
        t1 = np.tensordot(w, resp.dX, axes=(tuple(range(w.ndim)), tuple(range(w.ndim)))) @ dc.T
        H = H + t1 + t1.T
    return y, dy, 0.5 * (H + H.T)


class CasadiStepResponse:
    """The response of a nonlinear sampled loop ``x_{k+1} = S(x_k, theta, t_k)`` given as CasADi
    expressions, with its exact derivatives in ``theta`` (of the step as discretized).

    The sensitivities are carried through the step: the state is ``[X, dX (n x p), d2X (n x
    p (p+1)/2, pairs a <= b)]`` with ``dX+ = S_z [dX; I]`` and ``d2X+ = S_X d2X + S_zz[Dz_a,
    Dz_b]`` (``z = [X; theta]``), and ``mapaccum`` runs it over the samples, one call per initial
    state.

    Parameters
    ----------
    X, theta, t : casadi.SX
        Symbols of the state (n), the parameters (p) and the sample's time.
    Xn : casadi.SX
        ``S(X, theta, t)``, shape (n,).
    times : array_like, shape (steps,)
        ``t_k`` of the samples (s).

    Examples
    --------
    >>> import casadi as ca, numpy as np
    >>> from mancal.loop.response import CasadiStepResponse
    >>> X, th, t = ca.SX.sym("X", 1), ca.SX.sym("th", 1), ca.SX.sym("t")
    >>> eng = CasadiStepResponse(X, th, t, th * X, np.zeros(2))           # x_k = th^k x0
    >>> r = eng.response([0.5], [[1.0]])
    >>> r.X[0, :, 0].tolist(), r.dX[0, :, 0, 0].tolist(), r.d2X[0, :, 0, 0, 0].tolist()
    ([1.0, 0.5, 0.25], [0.0, 1.0, 1.0], [0.0, 0.0, 2.0])
    """

    def __init__(self, X: Any, theta: Any, t: Any, Xn: Any, times: Any):
        import casadi as ca  # CasADi loads only where a nonlinear step is built

        self.n, self.p = int(X.numel()), int(theta.numel())
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.steps = self.times.size
        if self.steps < 1:
            raise ArgumentError("a nonlinear response needs at least one sample time")
        n, p = self.n, self.p
        z = ca.vertcat(X, theta)
        D = ca.SX.sym("D", n, p)
        Dz = ca.vertcat(D, ca.SX.eye(p))
        G = ca.jtimes(Xn, z, Dz)                                            # (n, p): S_z Dz
        self.pairs = [(a, b) for a in range(p) for b in range(a, p)]
        D2 = ca.SX.sym("D2", n, len(self.pairs))
        T = ca.horzcat(*[ca.jtimes(G[:, a], z, Dz[:, b]) for a, b in self.pairs])  # S_zz[Dz_a, Dz_b]
        H2 = ca.jtimes(Xn, X, D2) + T                                       # S_X d2X + ...
        S1 = ca.Function("mancal_step1", [ca.horzcat(X, D), theta, t], [ca.horzcat(Xn, G)])
        S2 = ca.Function("mancal_step2", [ca.horzcat(X, D, D2), theta, t], [ca.horzcat(Xn, G, H2)])
        self._maps = {1: S1.mapaccum("mancal_traj1", self.steps), 2: S2.mapaccum("mancal_traj2", self.steps)}

    def response(self, theta: Any, x0: Any, second: bool = True) -> SampledResponse:
        """The samples ``k = 0..steps`` from each initial state with their exact derivatives.

        Parameters
        ----------
        theta : array_like, shape (p,)
        x0 : array_like, shape (b, n)
        second : bool

        Returns
        -------
        SampledResponse
            Batch shape (b,).
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        p, K, n = self.p, self.steps, self.n
        if theta.size != p:
            raise ArgumentError(f"theta must have {p} entries, got {theta.size}")
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != n:
            raise ArgumentError(f"x0 must have shape (b, {n}) (loop states), got {x0.shape}")
        b = x0.shape[0]
        order = 2 if second else 1
        w = 1 + p + (len(self.pairs) if second else 0)                 # columns per state
        Z0 = np.zeros((b, n, w))
        Z0[:, :, 0] = x0
        TH = np.repeat(theta[:, None], K, axis=1)
        # one mapaccum call per state: CasADi's map of the accumulated map runs slower than this
        out = [np.asarray(self._maps[order](Z0[a], TH, self.times[None, :])) for a in range(b)]   # (n, K w)
        Z = np.stack(out).reshape(b, n, K, w).transpose(0, 2, 1, 3)      # (b, K, n, w)
        Z = np.concatenate([Z0[:, None], Z], axis=1)                     # (b, K + 1, n, w)
        X = Z[..., 0].copy()
        dX = np.swapaxes(Z[..., 1:1 + p], -1, -2).copy()                 # (b, K + 1, p, n)
        d2X = None
        if second:
            d2X = np.empty((b, K + 1, p, p, n))
            for col, (a, c) in enumerate(self.pairs):
                d2X[:, :, a, c] = Z[..., 1 + p + col]
                d2X[:, :, c, a] = Z[..., 1 + p + col]
        return SampledResponse(X=X, dX=dX, d2X=d2X)
