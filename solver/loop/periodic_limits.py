"""Limits on the sampled response of the time-periodic (LTP) and nonlinear loops over a horizon
(:mod:`mancal.loop.periodic`, :mod:`mancal.loop.nonlinear_loop`): rows and exact derivatives.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.loop.command_output import CommandRow, output_at, output_curvature
from mancal.loop.loop_derivatives import LoopDerivatives, sym
from mancal.loop.periodic import rows_horizon
from mancal.loop.response import output_rows
from mancal.loop.trajectory_limits import check_offset

__all__ = ["PeriodicTrajectoryLimit", "periodic_trajectory_constraint"]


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
        ``response(par, theta, x0, second)`` taking a batch of initial states ``x0`` (b, nbar)
        (a :class:`mancal.loop.response.SampledResponse` of batch shape (b,)).
    dc : ndarray, shape (p, nbar), optional
        ``c`` linear in ``theta``.
    command : CommandRow, optional
        Adds the controller's command ``g (K(theta) Cbar x)_j`` to the output (the held command
        of a loop without computation delay; :mod:`mancal.loop.command_output`).
    offset : float
        The output's value at the operating point: the rows bound ``offset + c' x_k`` (a coil
        current ``u_op + du`` of a loaded plant).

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
    rows_used: np.ndarray | None = field(default=None, repr=False)
    offset: float = 0.0
    command: CommandRow | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ArgumentError(f"limit of {self.name} must be finite and > 0, got {self.limit!r}")
        check_offset(self.name, self.offset, self.limit, self.unit)
        if np.asarray(self.points).ndim != 2 or np.asarray(self.points).shape[1] != np.asarray(self.c).size:
            raise ArgumentError(f"points of {self.name} must have shape (k, {np.asarray(self.c).size})")

    @property
    def all_rows(self) -> int:
        """Rows of the whole limit, ``points x model.samples``."""
        return int(self.points.shape[0] * self.model.samples)

    @property
    def steps(self) -> int:
        """Samples after the initial one (the horizon is ``steps Ts``)."""
        return int(self.model.steps)

    @property
    def rows(self) -> int:
        """Number of constraint rows in use: ``rows_used`` (the rows a design keeps in its
        problem, indices into the whole limit), else all ``points x model.samples`` (``steps + 1``
        samples; on a :class:`mancal.loop.phase_grid.PeriodicPhaseGrid` those of every phase and
        sign)."""
        return self.all_rows if self.rows_used is None else int(len(self.rows_used))

    @property
    def method(self) -> str:
        """``"ltp-trajectory"``, ``"ltp-phase-grid"`` or ``"nonlinear-trajectory"``."""
        return str(getattr(self.model, "method", "ltp-trajectory"))

    @property
    def model_name(self) -> str:
        """The model the rows hold on: ``"ltp"`` or ``"nonlinear"``."""
        return "nonlinear" if self.method.startswith("nonlinear") else "ltp"

    @property
    def phases(self) -> str:
        """The ripple phases the rows hold at, in words."""
        describe = getattr(self.model, "describe", None)
        if describe is not None:
            return str(describe())
        return f"phase t0 = {float(getattr(self.model, 't0', 0.0)):g} s only"


def periodic_trajectory_constraint(ev: LoopDerivatives, lim: PeriodicTrajectoryLimit, hessian: bool = True,
                                   weights: np.ndarray | None = None, cache: dict | None = None) -> tuple:
    """Rows ``c(theta)' x_k / limit`` on the LTP loop (every point, ``k = 0..steps``; only
    ``lim.rows_used`` when set, ``weights`` then one per row in use).

    Exact derivatives by forward sensitivities of the LTV recursion
    (:func:`mancal.loop.periodic.periodic_response`, :mod:`mancal.loop.response`), all points in
    one batch; the responses are cached in ``cache`` (shared by the limits of one evaluation
    point).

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
    c0, dc = output_at(lim, ev)
    points = np.asarray(lim.points, dtype=float)
    rows, horizon = lim.rows_used, lim.steps
    if rows is not None and getattr(lim.model, "partial_response", False):
        # the rows in use end early (the peak, not the decayed tail): the recursion stops at the
        # last sample they need; the rows left out are not part of the problem
        horizon = rows_horizon(rows, lim.steps)[0]
    # the responses at this point, any over at least this horizon serving (computed for another limit)
    blocks = lim.model.samples // (lim.steps + 1)                     # of steps + 1 samples per point
    kept = cache.setdefault(("ltp", id(lim.model), points.tobytes()), [])
    tr = next((t for t in kept if t.X.shape[-2] // blocks > horizon and (t.d2X is not None or not hessian)), None)
    if tr is None:
        # a phase grid's second derivatives: computed at once, for the Hessian IPOPT asks for at the same point
        second = hessian or getattr(lim.model, "margin", False)
        tr = (lim.model.response(ev.par, ev.theta, points, second=second, steps=horizon) if horizon < lim.steps
              else lim.model.response(ev.par, ev.theta, points, second=second))
        kept.append(tr)
    per = tr.X.shape[-2]
    if rows is not None:
        rows = (rows // (lim.steps + 1)) * (per // blocks) + rows % (lim.steps + 1)
    w: np.ndarray | None = None
    if weights is not None:
        flat = np.asarray(weights, dtype=float).reshape(-1)
        if rows is not None:
            flat = np.zeros(points.shape[0] * per)
            flat[rows] = np.asarray(weights, dtype=float).reshape(-1)
        w = flat.reshape(points.shape[0], per)
    y, dy, H = output_rows(tr, c0, dc, w, hessian)
    if H is not None:
        ws = np.ones(y.shape) if w is None else w
        curv = output_curvature(lim, ev, np.tensordot(ws, tr.X, axes=(tuple(range(ws.ndim)), tuple(range(ws.ndim)))))
        H = H if curv is None else H + curv
    v, J = (lim.offset + y.reshape(-1)) / lim.limit, dy.reshape(-1, p) / lim.limit
    if rows is not None:
        v, J = v[rows], J[rows]
    return v, J, None if H is None else sym(H / lim.limit)
