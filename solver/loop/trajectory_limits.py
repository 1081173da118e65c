"""Limits on the sampled (or finely stepped) response of the LTI loop from initial points, with
the invariant-ellipsoid tail (:mod:`mancal.loop.constrained`): rows, exact derivatives and the
finer-grid re-check of a continuous loop; the rows of a voltage amplifier's coil voltage
(:func:`voltage_rows`).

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
from mancal.loop.command_output import CommandRow, output_at, output_curvature
from mancal.loop.loop_derivatives import LoopDerivatives, sym
from mancal.loop.response import LinearStep, SampledResponse, output_rows, propagate, transition_derivatives

__all__ = ["TrajectoryLimit", "check_offset", "curvature_transition", "trajectory_constraint", "verify_continuous",
           "voltage_rows"]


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
        ``c`` linear in ``theta``.
    command : CommandRow, optional
        Adds the controller's command ``g (K(theta) Cbar x)_j`` to the output (the held command
        of a sampled loop without delay; :mod:`mancal.loop.command_output`).
    offset : float
        The output's value at the operating point, in its unit: the limit is on
        ``offset + c' x_k`` (a coil current ``u_op + du`` of a loaded plant, whose loop states
        are deviations, :func:`mancal.model.plant.operating_offsets`); ``|offset| < limit``.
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
    offset: float = 0.0
    command: CommandRow | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")
        if int(self.steps) < 1:
            raise ArgumentError(f"steps of {self.name} must be >= 1, got {self.steps!r}")
        check_offset(self.name, self.offset, self.limit, self.unit)

    @property
    def room(self) -> float:
        """``limit - |offset|``: what a symmetric set of deviations (the ellipsoid tail) may use."""
        return self.limit - abs(self.offset)


def check_offset(name: str, offset: float, limit: float, unit: str = "") -> None:
    """Refuse an operating value that leaves no room within the limit, naming the output.

    Parameters
    ----------
    name : str
        The output (``"current i(a.u_y)"``).
    offset : float
        Its value at the operating point.
    limit : float
        The bound on ``|offset + deviation|``.
    unit : str

    Raises
    ------
    ArgumentError
        ``|offset| >= limit`` or not finite.

    Examples
    --------
    >>> check_offset("current i(a.u_y)", 0.09, 2.0, "A")
    >>> try:
    ...     check_offset("current i(a.u_y)", 2.5, 2.0, "A")
    ... except Exception as exc:
    ...     print(exc)
    current i(a.u_y): the operating value 2.5 A already reaches the limit 2 A: no room for the control
    """
    if not (math.isfinite(offset) and abs(offset) < limit):
        raise ArgumentError(f"{name}: the operating value {offset:.4g}{' ' + unit if unit else ''} already "
                            f"reaches the limit {limit:.4g}{' ' + unit if unit else ''}: no room for the control")


def _response(ev: LoopDerivatives, lim: TrajectoryLimit, second: bool, cache: dict) -> SampledResponse:
    """The response from the limit's points on its grid (shared between the limits of one
    evaluation point through ``cache``)."""
    key = ("x", np.asarray(lim.points, dtype=float).tobytes(), lim.steps, lim.step)
    got = cache.get(key + (True,)) or (None if second else cache.get(key + (False,)))
    if got is not None:
        return got
    skey = ("phi", lim.step, second)
    if skey not in cache:
        if ev.discrete:
            cache[skey] = LinearStep(ev.Acl, np.array(ev.dA), ev.d2A if second else None)
        else:
            if lim.step is None:
                raise ArgumentError("a continuous loop's trajectory limit needs a time step")
            Phi, D, D2 = transition_derivatives(ev.Acl, ev.dA, float(lim.step), second)
            d2A = ev.d2A if second else None
            if d2A is not None and D2 is not None:
                D2 = D2 + curvature_transition(ev.Acl, d2A, float(lim.step))
            cache[skey] = LinearStep(Phi, D, D2)
    got = propagate(cache[skey], lim.points, lim.steps, second)
    cache[key + (second,)] = got
    return got


def curvature_transition(A: np.ndarray, d2A: np.ndarray, h: float) -> np.ndarray:
    """The part of ``d^2 e^{A(theta) h} / dtheta_i dtheta_j`` that a nonaffine ``A(theta)``
    adds to the affine one of :func:`mancal.loop.response.transition_derivatives`: the
    exponential's Frechet derivative at ``A h`` along ``(d^2 A / dtheta_i dtheta_j) h``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    d2A : ndarray, shape (p, p, n, n)
        Symmetric in ``(i, j)`` (a block structure's ``Bbar d^2K Cbar``,
        :attr:`mancal.loop.loop_derivatives.LoopDerivatives.d2A`).
    h : float
        Step (s).

    Returns
    -------
    ndarray, shape (p, p, n, n)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.trajectory_limits import curvature_transition
    >>> round(float(curvature_transition(np.array([[-1.0]]), np.full((1, 1, 1, 1), 2.0), 0.5)[0, 0, 0, 0]), 6)
    0.606531
    """
    p = d2A.shape[0]
    out = np.zeros_like(d2A, dtype=float)
    for i in range(p):
        for j in range(i, p):
            if np.any(d2A[i, j]):
                out[i, j] = out[j, i] = scipy.linalg.expm_frechet(A * h, d2A[i, j] * h, compute_expm=False)
    return out


def s_terms(ev: LoopDerivatives, c: np.ndarray, dc: np.ndarray | None, hessian: bool,
            lim: Any = None) -> tuple[float, np.ndarray, np.ndarray | None]:
    """``s = c' P^-1 c`` with gradient and Hessian, for ``c(theta)`` with ``dc/dtheta`` (``None``:
    fixed) and, when ``lim`` has a command row (:mod:`mancal.loop.command_output`), its curvature.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.trajectory_limits import s_terms
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> round(s_terms(ev, np.ones(1), None, False)[0] * float(ev.P[0, 0]), 12)      # c' P^-1 c P
    1.0
    """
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
    curv = None if lim is None else output_curvature(lim, ev, 2.0 * y)
    if curv is not None:
        Hs = Hs + curv
    return s, ds, sym(Hs)


def trajectory_constraint(ev: LoopDerivatives, lim: TrajectoryLimit, hessian: bool = True,
                          weights: np.ndarray | None = None, cache: dict | None = None) -> tuple:
    """Rows ``(offset + y_k) / limit`` (for ``k = 0..steps``, every point) and the tail rows.

    The tail's ellipsoid is symmetric about the operating point, so its deviations keep
    ``limit - |offset|`` (:attr:`TrajectoryLimit.room`): ``|offset| + sqrt(rho s) <= limit``.

    Returns
    -------
    values : ndarray, shape (r,)
        First the samples (``points x (steps + 1)``, bounds ``[-1, 1]``), then one tail row
        per point (``rho s / room^2``, bound ``<= 1``).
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
    c0, dc = output_at(lim, ev)
    s, ds, Hs = s_terms(ev, c0, dc, hessian, lim)
    tails, tjacs = [], []
    H = np.zeros((p, p)) if hessian else None
    npts = lim.points.shape[0]
    per = lim.steps + 1
    wts = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    tr = _response(ev, lim, hessian, cache)
    w_s = None if wts is None else wts[:npts * per].reshape(npts, per)
    y, dy, Hy = output_rows(tr, c0, dc, w_s, hessian)
    vals, jacs = [(lim.offset + y.reshape(-1)) / lim.limit], [dy.reshape(-1, p) / lim.limit]
    if hessian:
        H += cast(Any, Hy) / lim.limit
        ws = np.ones(y.shape) if w_s is None else np.broadcast_to(w_s, y.shape)
        curv = output_curvature(lim, ev, np.tensordot(ws, tr.X, axes=(tuple(range(ws.ndim)), tuple(range(ws.ndim)))))
        if curv is not None:
            H += curv / lim.limit
    L2 = lim.room ** 2
    for a in range(npts):
        xN, dxN = tr.X[a, -1], tr.dX[a, -1]
        PxN = ev.P @ xN
        rho = float(xN @ PxN)
        drho = 2.0 * dxN @ PxN + np.array([xN @ dP @ xN for dP in ev.dP])
        tails.append(rho * s / L2)
        tjacs.append((drho * s + rho * ds) / L2)
        w_t = 1.0 if wts is None else wts[npts * per + a]
        if hessian and w_t != 0.0:
            d2xN = cast(Any, tr.d2X)[a, -1]
            dPx = np.array([dP @ xN for dP in ev.dP])           # (p, n)
            Hrho = (2.0 * dxN @ ev.P @ dxN.T + 2.0 * np.einsum("pqn,n->pq", d2xN, PxN)
                    + 2.0 * dPx @ dxN.T + 2.0 * dxN @ dPx.T + ev.trace_hessian(np.outer(xN, xN)))
            Hg = Hrho * s + np.outer(drho, ds) + np.outer(ds, drho) + rho * cast(Any, Hs)
            H += w_t * sym(Hg) / L2
    values = np.concatenate(vals + [np.array(tails)])
    jac = np.vstack(jacs + [np.array(tjacs)])
    return values, jac, None if H is None else sym(H), npts


def verify_continuous(ev: LoopDerivatives, lim: TrajectoryLimit, theta: np.ndarray, refine: int = 8) -> float:
    """The continuous response's peak of ``|offset + c' x|`` on a grid ``refine`` times finer
    than the limit's (the re-check of a continuous loop's sampled rows).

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
    Phi, D, _ = transition_derivatives(ev.Acl, [], h, False)
    c = output_at(lim, ev)[0]
    y = output_rows(propagate(LinearStep(Phi, D), lim.points, lim.steps * refine, False), c, hessian=False)[0]
    return float(np.max(np.abs(lim.offset + y)))


def voltage_rows(plant: Any, loop: Any, par: Any, limit: float, delay: int | None,
                 names: tuple[str, ...] = ()) -> list[tuple[str, np.ndarray, float, str, np.ndarray | None]]:
    """The rows ``|v_j| <= limit`` of a voltage amplifier's control voltage on the loop state.

    ``v = Cv xp + Dv u`` (:meth:`mancal.loop.plant.RealisticPlant.voltage_output`) with ``u``
    the command the amplifier holds: with a computation delay it is the delay line's last
    slot of the sampled loop state (the command of the interval starting at the sample, so
    the row is ``v`` just after the sample, where it jumps); without one, and on a continuous
    loop, it is the controller's output ``(K(theta) Cbar x)_j``, linear in ``theta`` (``dc``).

    On a loaded package the loop's ``v`` is the deviation from the operating control voltage
    ``R u_op`` (what holds ``u_op`` against the coil's resistance): the rows bound it in either
    sense, without an offset, as the simulations clip it, within the headroom the more loaded
    coil leaves (``V_bus - R (I_0 + |u_op|)``, :func:`mancal.loop.plant.bias_drops`; the
    default ``limit``). The total ``R u_op + v`` of a differential pair then stays within
    ``V_bus - R I_0`` both ways; the unloading sense's extra ``2 R |u_op|`` is left unused.

    Parameters
    ----------
    plant : mancal.loop.plant.RealisticPlant
        With a voltage amplifier (``plant.coils``).
    loop : augmented loop
        ``Abar``, ``Cbar`` (:func:`mancal.loop.augment.augment_plant` or the discrete one).
    par : mancal.loop.augment.ControllerParametrization
    limit : float
        V, on ``|v_j|`` (the deviation on a loaded package).
    delay : int or None
        The sampled loop's delay in samples (``None``: a continuous loop).
    names : tuple of str
        The input names, for the rows' names.

    Returns
    -------
    list of (name, c, limit, unit, command)
        ``c`` shape (nbar,); ``command`` the :class:`mancal.loop.command_output.CommandRow` of
        ``Dv u`` when ``u`` is the controller's output (no delay), else ``None``.

    Examples
    --------
    >>> from mancal.loop.augment import augment_plant, decentralized_p
    >>> from mancal.loop.elements import LoopSpec, VoltageAmplifierSpec
    >>> from mancal.loop.plant import realistic_plant
    >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0)
    >>> plant = realistic_plant("academic", LoopSpec(amplifier=amp, digital=None))
    >>> par = decentralized_p(2, 2)
    >>> rows = voltage_rows(plant, augment_plant(plant, par.nk), par, 100.0, None)
    >>> [r[0] for r in rows], rows[0][4].row, rows[1][4].row
    (['coil voltage v(1)', 'coil voltage v(2)'], 0, 1)
    """
    Cv, Dv = plant.voltage_output()
    nbar = loop.Abar.shape[0]
    m = plant.m
    out: list[tuple[str, np.ndarray, float, str, CommandRow | None]] = []
    for j in range(m):
        c = np.zeros(nbar)
        c[:plant.N] = Cv[j]
        cmd = None
        if delay:
            c[plant.N + (delay - 1) * m + j] += Dv[j, j]
        else:
            cmd = CommandRow(j, float(Dv[j, j]), loop.Cbar)
        out.append((f"coil voltage v({names[j] if j < len(names) else j + 1})", c, float(limit), "V", cmd))
    return out
