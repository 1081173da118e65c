"""The constrained design's nonlinear program: its rows (criterion and limits, scaled), their
derivatives for IPOPT through CasADi callbacks, and the result types.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from mancal.errors import NumericalError
from mancal.loop.loop_derivatives import LoopDerivatives
from mancal.loop.output_limits import criterion_value, output_constraint, sensitivity_constraint
from mancal.loop.periodic_limits import periodic_trajectory_constraint
from mancal.loop.requirements import requirement_rows
from mancal.loop.sensitivity import mimo_sensitivity_rows
from mancal.loop.trajectory_limits import trajectory_constraint

__all__ = ["ConstraintReport", "ConstrainedDesign", "ConstrainedProblem", "casadi_callback_class", "physical_value"]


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
        ``value <= limit`` up to ``1e-6`` relative (``value >= limit`` for the lower bounds of
        kind ``"damping"`` and ``"decay"``).
    active : bool
        The constraint is at its limit (``1e-5`` relative) with a positive multiplier.
    multiplier : float
        The sum of its rows' multipliers for the normalized rows ``value/limit <= 1``, in
        units of the cost: ``dJ*/d limit ~ -multiplier / limit``.
    kind : str
        ``"current"``, ``"gap"``, ``"sensitivity"``, ``"bound"``, ``"output"``, ``"damping"``
        or ``"decay"``.
    method : str
        ``"trajectory"`` (samples plus the ellipsoid tail), ``"ellipsoid"`` (the invariant
        ellipsoid of the initial set), ``"frequency-grid"`` (``"frequency-grid-mimo"`` for
        ``sigma_max``), ``"eigenvalue"`` (the closed-loop modes), ``"bound"``.
    verified : float or None
        The value re-checked independently after the solve (a fine frequency grid with
        refinement; a finer time grid on a continuous loop; four times as many start phases,
        without margin, on an LTP phase grid), when there is one.
    model : str
        The model the limit holds on: ``"lti"``, ``"ltp"`` or ``"nonlinear"`` (``""`` for a
        parameter bound).
    phases : str
        The ripple phases it holds at, in words (every phase on the time-invariant model; the
        grid and its margin, or the one start phase, on the time-periodic ones).
    unit : str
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
    model: str = ""
    phases: str = ""
    unit: str = ""

    @property
    def holds(self) -> str:
        """Where the limit holds, in words: ``"on ltp, all phases (16-point grid + Lipschitz margin)"``.

        Examples
        --------
        >>> from mancal.loop.constrained import ConstraintReport
        >>> ConstraintReport("x", 1.0, 2.0, True, False, 0.0, model="lti", phases="all phases").holds
        'on lti, all phases'
        """
        if not self.model:
            return ""
        return f"on {self.model}" + (f", {self.phases}" if self.phases else "")

    def to_dict(self) -> dict:
        """JSON-ready form (CONTROLLER.md's ``constraints`` entries plus ``kind``, ``method``,
        ``verified``, ``model``, ``phases`` and ``holds``).

        Examples
        --------
        >>> from mancal.loop.constrained import ConstraintReport
        >>> sorted(ConstraintReport("x", 1.0, 2.0, True, False, 0.0).to_dict())[:3]
        ['active', 'holds', 'kind']
        """
        return {"name": self.name, "value": self.value, "limit": self.limit, "satisfied": self.satisfied,
                "active": self.active, "multiplier": self.multiplier, "kind": self.kind, "method": self.method,
                "verified": self.verified, "model": self.model, "phases": self.phases, "holds": self.holds,
                "unit": self.unit}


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


def casadi_callback_class() -> type:
    """The CasADi callback class through which IPOPT evaluates the NumPy rows and derivatives
    (CasADi is imported on first use).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.constrained_problem import casadi_callback_class
    >>> cb = casadi_callback_class()("square", lambda x: [x * x], [(1, 1)], [(1, 1)])
    >>> float(cb(3.0))
    9.0
    """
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


class ConstrainedProblem:
    """Values and derivatives of the scaled NLP at ``xi`` (``theta = d * xi``), cached.

    The criterion is ``J / Js``, the rows ``value / limit`` in the order outputs, trajectories,
    periodic (time-varying models), sensitivity, then the modal requirements' rows
    (:mod:`mancal.loop.requirements`, ``<= 0``, one per loop state each); :meth:`groups` names them.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.constrained_problem import ConstrainedProblem
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> pr = ConstrainedProblem(aug, decentralized_p(1, 1), "x0", np.eye(1), None, (), (), None, np.ones(1), 0.5)
    >>> round(pr.rows(np.array([-1.0]))[0], 6), pr.ng
    (1.0, 0)
    """

    def __init__(self, loop, par, criterion, W, G, outputs, trajectories, sensitivity, d, Js, periodic=(),
                 requirements=()):
        self.loop, self.par, self.criterion, self.W, self.G = loop, par, criterion, W, G
        self.requirements = list(requirements)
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
                    g.append(np.array([val / lim.room ** 2]))
                    jac.append(grad[None, :] / lim.room ** 2)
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
                if self.sensitivity.mimo is not None:
                    mv, mj, _ = mimo_sensitivity_rows(ev, self.sensitivity.omega, self.sensitivity.Ts)
                    g.append(mv / self.sensitivity.mimo ** 2)
                    jac.append(mj / self.sensitivity.mimo ** 2)
            if self.requirements:
                rv, rj, _ = requirement_rows(ev, self.requirements)
                g.append(rv)
                jac.append(rj)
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
                        H += lam_g[r] * Hg / lim.room ** 2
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
                nr = self.sensitivity.omega.size * self.loop.q
                w = lam_g[r:r + nr]
                if np.any(w != 0.0):
                    H += sensitivity_constraint(ev, self.sensitivity, hessian=True, weights=w)[2] / \
                        self.sensitivity.peak ** 2
                r += nr
                if self.sensitivity.mimo is not None:
                    nr = self.sensitivity.omega.size
                    w = lam_g[r:r + nr]
                    if np.any(w != 0.0):
                        H += cast(Any, mimo_sensitivity_rows(ev, self.sensitivity.omega, self.sensitivity.Ts,
                                                             hessian=True, weights=w)[2]) / self.sensitivity.mimo ** 2
                    r += nr
            if self.requirements and np.any(lam_g[r:] != 0.0):
                H += cast(Any, requirement_rows(ev, self.requirements, hessian=True, weights=lam_g[r:])[2])
        except NumericalError:
            return np.full((p, p), math.nan)
        return self.d[:, None] * H * self.d[None, :]

    @property
    def ng(self) -> int:
        n = sum(lim.initial.states.shape[0] if lim.initial.kind == "points" else 1 for lim in self.outputs)
        n += sum(lim.points.shape[0] * (lim.steps + 2) for lim in self.trajectories)
        n += sum(lim.rows for lim in self.periodic)
        if self.sensitivity is not None:
            n += self.sensitivity.omega.size * (self.loop.q + (self.sensitivity.mimo is not None))
        n += sum(req.row_count(self.loop.Abar.shape[0]) for req in self.requirements)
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
            k = self.sensitivity.omega.size * (self.loop.q + (self.sensitivity.mimo is not None))
            lo += [-np.inf] * k
            hi += [1.0] * k
        k = sum(req.row_count(self.loop.Abar.shape[0]) for req in self.requirements)
        lo += [-np.inf] * k
        hi += [0.0] * k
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
            out.append((lim.name, slice(r, r + lim.rows), lim.kind, lim.method, lim))
            r += lim.rows
        if self.sensitivity is not None:
            q = self.loop.q
            nw = self.sensitivity.omega.size
            for i in range(q):
                out.append((f"sensitivity peak, channel {i + 1}", slice(r + i, r + nw * q, q), "sensitivity",
                            "frequency-grid", self.sensitivity))
            r += nw * q
            if self.sensitivity.mimo is not None:
                out.append(("sensitivity peak, MIMO", slice(r, r + nw), "sensitivity", "frequency-grid-mimo",
                            self.sensitivity))
                r += nw
        n = self.loop.Abar.shape[0]
        for req in self.requirements:
            out.append((req.name, slice(r, r + req.row_count(n)), req.kind, "eigenvalue", req))
            r += req.row_count(n)
        return out


def physical_value(group_kind: str, method: str, lim: Any, g: np.ndarray) -> float:
    """The physical value of a constraint group from its normalized rows (on a phase grid the
    bound with its margin, ``max |y| + (Delta / 2) |y'|``).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.constrained_problem import physical_value
    >>> class Lim:
    ...     limit = 2.0
    >>> physical_value("current", "ltp-trajectory", Lim(), np.array([0.5, -0.75]))
    1.5
    """
    # the ellipsoid rows bound the deviation by room = limit - |offset| (an operating value)
    offset = abs(float(getattr(lim, "offset", 0.0)))
    if method == "ellipsoid":
        return float(offset + math.sqrt(max(float(np.max(g)), 0.0)) * lim.room)
    if method in ("ltp-trajectory", "ltp-phase-grid", "nonlinear-trajectory"):
        return float(np.max(np.abs(g)) * lim.limit)
    if method == "trajectory":
        npts = lim.points.shape[0]
        samples = g[: npts * (lim.steps + 1)]
        tail = g[npts * (lim.steps + 1):]
        return float(max(float(np.max(np.abs(samples))) * lim.limit,
                         offset + math.sqrt(max(float(np.max(tail)), 0.0)) * lim.room))
    if method == "frequency-grid-mimo":
        return float(math.sqrt(max(float(np.max(g)), 0.0)) * lim.mimo)
    return float(math.sqrt(max(float(np.max(g)), 0.0)) * lim.peak)
