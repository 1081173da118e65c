"""Region of attraction of the nonlinear closed loop ``u = F x`` under the physical limits.

For a direction ``d`` of initial sensor displacement (at rest), the radius is the largest
``r`` such that the rotor released from ``z_S = r d`` *recovers*:

* within ``t_end`` the scaled state norm ``||S x|| = sqrt(||z_S||^2 + ||z_S'||^2 / w_n^2)``
  falls below ``recovery`` (1 %) of the initial displacement norm, and
* no event (bearing contact, radial criterion of :mod:`mancal.simulation.simulate`, or a coil amplitude
  ``I_0 -+ u_k`` reaching zero) occurs before that.

Once there the rotor is within a few micrometres of the centre, where the forces are linear to
about 1 % and the loop's transient amplification (a few units, see :mod:`mancal.analysis.floquet`) is far
from the factor 100 it would need to return to the start, so the trajectory is not integrated
further.

The radius of a direction is the largest radial displacement at a sensor,
``max_s sqrt(x_s^2 + y_s^2)``: along a sensor axis it is that axis's displacement.

Directions (24 by default): the four sensor axes ``x_c, x_d, y_c, y_d``; radial directions at
30, 60, 120 and 150 degrees in the lower (``c``) and upper (``d``) sensor planes, the other
sensor at zero; and at 0..150 degrees in 30 degree steps for a translation (``cyl``:
``z_c = z_d``) and a tilt (``con``: ``z_c = -z_d``). Angles 180 degrees apart give the same
radius: the four-pole network is symmetric under a half turn (``f(-x, -u, t) = -f(x, u, t)``).

Integration: all directions of a bisection step are integrated together by a fixed-step RK4
over the batch (the generated right-hand side broadcasts over a leading axis), step
``dt = min(T_ripple/32, 0.2/rho(A + B F))`` (``h rho <= 0.2``: RK4's local error ``~(0.2)^5/120``
per step, well inside its stability region; the ripple ``cos(2wt)`` resolved by 32 steps, a
phase error of RK4 ``~(2 pi/32)^4/120 ~ 1e-5``). Limits are tested
after every step; a trajectory stops being integrated at its first violation. Bisection
between ``0`` and the radius at which the initial state itself violates a limit, ``iterations``
halvings (default 12: the bracket is ``2^-12`` of the initial one, ~0.1 micrometre).

As a reference the same limits are evaluated on the time-periodic *linear* model, where the
radius scales exactly: ``r_lin = min(h / max_t r_j(t), I_0 / max_t |u_k(t)|)`` for the unit
displacement — the difference is what the force nonlinearity costs. About a loaded operating
point (a model package with static loads, :mod:`mancal.model.loaded_plant`) the states and
commands are deviations from ``(x_op, u_op)``: contact is tested at ``x_op + x`` and the current
at ``u_op + u``, so the reference's current term is
``min_k min((I_0 - u_op,k) / max_t u_k(t), (I_0 + u_op,k) / max_t (-u_k(t)))``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from mancal.linalg.rk4 import rk4_step
from mancal.errors import ArgumentError
from mancal.guards import ATTRACTION_MAX_WORK, refuse
from mancal.simulation.simulate import (Limits, closed_loop_rhs, contact_margin, current_margin, natural_frequency,
                                        physical_limits, require_plant)

__all__ = [
    "attraction_horizon",
    "check_attraction_budget",
    "default_directions",
    "AttractionResult",
    "integrate_batch",
    "region_of_attraction",
]

#: Failure reasons, by code.
_REASONS = {0: "recovers", 1: "contact", 2: "current", 3: "no recovery"}


def default_directions(positions: int = 4) -> tuple[tuple[str, ...], np.ndarray]:
    """The default directions, normalised to unit radius (largest sensor radial displacement).

    Parameters
    ----------
    positions : int
        Number of sensor displacements: 4 (two sensor planes, ``[x_c, x_d, y_c, y_d]``: 24
        directions) or 2 (a point mass, e.g. a model package of one bearing, ``[x, y]``: 12
        directions every 30 degrees, both senses, since a bias force may break the symmetry).
        Other counts: the unit vectors.

    Returns
    -------
    names : tuple of str
        One per direction (``x_c``, ``cyl@90deg``, ``30deg``, ...).
    vectors : ndarray, shape (D, positions)
        Sensor displacements.

    Examples
    --------
    >>> names, V = default_directions(2)
    >>> names[:3], V.shape
    (('0deg', '30deg', '60deg'), (12, 2))
    """
    if positions == 2:
        degs = range(0, 360, 30)
        V = np.array([[math.cos(math.radians(d)), math.sin(math.radians(d))] for d in degs])
        return tuple(f"{d}deg" for d in degs), V
    if positions != 4:
        return tuple(f"q{k + 1}" for k in range(positions)), np.eye(positions)
    names, vecs = ["x_c", "x_d", "y_c", "y_d"], list(np.eye(4))
    for plane in ("c", "d"):
        for deg in (30, 60, 120, 150):
            th = math.radians(deg)
            v = np.zeros(4)
            i = 0 if plane == "c" else 1
            v[i], v[2 + i] = math.cos(th), math.sin(th)
            names.append(f"{plane}@{deg}deg")
            vecs.append(v)
    for plane, sign in (("cyl", 1.0), ("con", -1.0)):
        for deg in range(0, 180, 30):
            th = math.radians(deg)
            names.append(f"{plane}@{deg}deg")
            vecs.append(np.array([math.cos(th), sign * math.cos(th), math.sin(th), sign * math.sin(th)]))
    V = np.array(vecs)
    return tuple(names), V / _radius(V)[:, None]


def _radius(Z: np.ndarray) -> np.ndarray:
    """Largest sensor radial displacement of (..., p) sensor displacements ``[x_1..x_k, y_1..y_k]``."""
    k = Z.shape[-1] // 2
    if k == 0 or Z.shape[-1] % 2:
        return np.max(np.abs(Z), axis=-1)
    return np.max(np.hypot(Z[..., :k], Z[..., k:]), axis=-1)


@dataclass(frozen=True, eq=False)
class AttractionResult:
    """Largest recovering initial displacement per direction.

    Attributes
    ----------
    names : tuple of str
    directions : ndarray, shape (D, p)
        Unit-radius sensor displacement directions.
    radius : ndarray, shape (D,)
        Largest recovering radius found (m); 0 if even the smallest tried fails.
    failing_radius : ndarray, shape (D,)
        Smallest radius found not to recover (m) (the bisection's upper bracket).
    limited_by : tuple of str
        Why ``failing_radius`` fails: ``"contact"``, ``"current"``, ``"no recovery"``, or
        ``"initial contact"``/``"initial current"`` when every radius below the one at which the
        initial state itself violates a limit recovers.
    linear_radius : ndarray, shape (D,)
        The same limits on the time-periodic linear model (exact scaling), for reference.
    t_end, dt : float
        Integration horizon and step (s).
    recovery : float
        Recovery ratio.
    model : str
    """

    names: tuple[str, ...]
    directions: np.ndarray = field(repr=False)
    radius: np.ndarray = field(repr=False)
    failing_radius: np.ndarray = field(repr=False)
    limited_by: tuple[str, ...]
    linear_radius: np.ndarray = field(repr=False)
    t_end: float
    dt: float
    recovery: float
    model: str

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "t_end_s": self.t_end,
            "dt_s": self.dt,
            "recovery_ratio": self.recovery,
            "min_radius_m": float(np.min(self.radius)),
            "radii_m": {n: float(r) for n, r in zip(self.names, self.radius)},
            "failing_radius_m": {n: float(r) for n, r in zip(self.names, self.failing_radius)},
            "limited_by": dict(zip(self.names, self.limited_by)),
            "linear_radius_m": {n: float(r) for n, r in zip(self.names, self.linear_radius)},
        }


def integrate_batch(rhs, X0: np.ndarray, t_end: float, dt: float, limits: Limits, F: np.ndarray,
                    scale: np.ndarray, record_peaks: bool = False, settle=None):
    """Fixed-step RK4 of a batch of closed-loop trajectories with limit checks.

    Parameters
    ----------
    rhs : callable ``g(t, X)``, X of shape (D, n)
        The batched closed-loop right-hand side (:func:`mancal.simulation.closed_loop.closed_loop_rhs`),
        returning ``x'`` of each row.
    X0 : ndarray, shape (D, n)
        Initial states (m, m/s).
    t_end, dt : float
        Horizon and RK4 step (s); the step is shortened to divide ``t_end``.
    limits : Limits
        The gap and bias current that end a row (contact, current).
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    scale : ndarray, shape (n,)
        Diagonal of the norm scaling ``S``.
    record_peaks : bool
        Also return the largest radial bearing displacement and the largest ``u_k`` and
        ``-u_k`` over time.
    settle : array_like, shape (D,), optional
        A row whose scaled norm ``||S x||`` falls to ``settle`` stops being integrated (it has
        recovered); its code stays 0 and it is flagged in ``settled``.

    Returns
    -------
    X : ndarray, shape (D, n)
        Final states (state at the violation, or at settling, for rows that stopped early).
    code : ndarray of int, shape (D,)
        0 no violation, 1 contact, 2 current.
    peaks : (ndarray (D, nb), ndarray (D, m), ndarray (D, m)) or None
        With ``record_peaks``: the largest radial displacement at each bearing (m), and the
        largest ``u_k`` and ``-u_k`` (A, at least 0) over the run: the command's two senses,
        which a loaded operating input ``u_op`` leaves different room (``I_0 - u_op`` and
        ``I_0 + u_op``).
    settled : ndarray of bool, shape (D,)
        Rows stopped because they recovered to ``settle``.

    Examples
    --------
    The prototype's LQR loop from 0.1 mm and 0.3 mm on one sensor axis: the second needs more
    current than the bias.

    >>> import numpy as np, mancal
    >>> from mancal.simulation.closed_loop import closed_loop_rhs, physical_limits
    >>> proto = mancal.load_system("prototype")
    >>> F = mancal.design(proto, "lqr").F
    >>> X0 = np.zeros((2, 8)); X0[:, 0] = [1e-4, 3e-4]
    >>> X, code, peaks, settled = integrate_batch(closed_loop_rhs(proto, F, "lti"), X0, 0.01, 1e-5,
    ...                                           physical_limits(proto), F, np.ones(8))
    >>> code.tolist(), peaks, settled.tolist()
    ([0, 2], None, [False, False])
    """
    X = np.array(X0, dtype=float)
    D = X.shape[0]
    code = np.zeros(D, dtype=int)
    active = np.ones(D, dtype=bool)
    settled = np.zeros(D, dtype=bool)
    settle = None if settle is None else np.broadcast_to(np.asarray(settle, dtype=float), (D,))
    steps = max(int(math.ceil(t_end / dt)), 1)
    h = t_end / steps
    pk_c = np.zeros((D, contact_margin(limits, X[:1]).shape[-1])) if record_peaks else None
    pk_u = np.zeros((2, D, F.shape[0])) if record_peaks else None

    def check(rows, Xr):
        bad_c = np.any(contact_margin(limits, Xr) <= 0, axis=-1) | ~np.all(np.isfinite(Xr), axis=-1)
        bad_u = np.any(current_margin(limits, Xr @ F.T) <= 0, axis=-1) & ~bad_c
        code[rows[bad_c]] = 1
        code[rows[bad_u]] = 2
        active[rows[bad_c | bad_u]] = False
        if settle is not None:
            done = ~(bad_c | bad_u) & (np.sqrt(np.sum((Xr * scale) ** 2, axis=-1)) <= settle[rows])
            settled[rows[done]] = True
            active[rows[done]] = False
        if record_peaks:
            good = np.all(np.isfinite(Xr), axis=-1)
            pk_c[rows[good]] = np.maximum(pk_c[rows[good]], limits.gap - contact_margin(limits, Xr[good]))
            u = Xr[good] @ F.T
            pk_u[0, rows[good]] = np.maximum(pk_u[0, rows[good]], u)
            pk_u[1, rows[good]] = np.maximum(pk_u[1, rows[good]], -u)

    check(np.arange(D), X)
    with np.errstate(all="ignore"):
        for i in range(steps):
            rows = np.nonzero(active)[0]
            if rows.size == 0:
                break
            t = i * h
            Y = X[rows]
            Y, _ = rk4_step(rhs, t, Y, h)
            X[rows] = Y
            check(rows, Y)
    return X, code, ((pk_c, pk_u[0], pk_u[1]) if record_peaks else None), settled


def attraction_horizon(system, F, t_end: float | None, dt: float | None, recovery: float) -> tuple[float, float]:
    """Horizon and RK4 step of :func:`region_of_attraction`, defaults filled in (see the module docstring).

    Parameters
    ----------
    system : System
        A motor-bearing system.
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    t_end, dt : float or None
        Horizon and step (s); None: the defaults (three decay times of the averaged loop to
        ``recovery``, at least ten ripple periods and at most 2 s; ``min(T/32, 0.2/rho(A + B F))``).
    recovery : float
        Required ratio of final scaled state norm to initial displacement.

    Returns
    -------
    t_end, dt : float
        Seconds.

    Raises
    ------
    ArgumentError
        A non-positive horizon, or a step that is not in ``(0, t_end]``.

    Examples
    --------
    >>> import math, mancal
    >>> proto = mancal.load_system("prototype")
    >>> T, h = attraction_horizon(proto, mancal.design(proto, "lqr").F, None, None, 0.01)
    >>> ripple = math.pi / proto.parameters.w
    >>> bool(T >= 10 * ripple), bool(h <= ripple / 32)
    (True, True)
    """
    AF = system.A + system.B @ F
    ev = np.linalg.eigvals(AF)
    absc = float(np.max(ev.real))
    T = require_plant(system, "the region of attraction").period
    if T is None:
        # No ripple (a DC-biased model package): the open-loop natural period sets the scale.
        T = 2 * math.pi / natural_frequency(system.A)
    if t_end is None:
        if absc >= 0:
            t_end = 20 * T
        else:
            # Three times the time the slowest averaged mode needs to decay to `recovery`.
            t_end = min(max(3 * math.log(1 / recovery) / -absc, 10 * T), 2.0)
    if dt is None:
        dt = min(T / 32, 0.2 / float(np.max(np.abs(ev))))
    t_end, dt = float(t_end), float(dt)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be positive, got {t_end!r}")
    if not (math.isfinite(dt) and 0 < dt <= t_end):
        raise ArgumentError(f"dt must be positive and at most t_end, got {dt!r}")
    return t_end, dt


def region_of_attraction(system, F, directions=None, *, names: Sequence[str] | None = None,
                         model: str = "nonlinear", t_end: float | None = None, dt: float | None = None,
                         recovery: float = 0.01, iterations: int = 12,
                         limits: Limits | None = None,
                         progress: Callable[[str], None] | None = None) -> AttractionResult:
    """Largest recovering initial displacement along each direction, by vectorised bisection.

    Parameters
    ----------
    system : System
        A motor-bearing system.
    F : array_like, shape (m, n)
        State-feedback gain of ``u = F x`` (A per state unit: A/m, A s/m).
    directions : array_like, shape (D, p), optional
        Sensor displacement directions (any length; normalised to unit radius); default
        :func:`default_directions`.
    names : sequence of str, optional
        One per direction (default ``d0, d1, ...`` for given directions).
    model : {"nonlinear", "ltp", "lti"}
        The plant the trajectories are integrated on: nonlinear (default), time-periodic or
        LTI linearization.
    t_end : float, optional
        Horizon (s); default three times the averaged loop's decay time to ``recovery``, at
        least ten ripple periods.
    dt : float, optional
        RK4 step (s); see the module docstring.
    recovery : float
        Required ratio of final scaled state norm to initial displacement, in (0, 1).
    iterations : int
        Bisection halvings.
    limits : Limits, optional
        Default :func:`mancal.simulation.simulate.physical_limits`.
    progress : callable, optional
        Called with a line of text at the start of each bisection halving (and of the linear
        reference), so that a long run can be shown; default silent.

    Returns
    -------
    AttractionResult
        Per direction (shape (D,)): the largest recovering ``radius`` and the smallest failing
        radius (m), the limit the failing one hits (``limited_by``) and the radius on the
        time-periodic linear model; with the horizon and step used (s).

    Raises
    ------
    ArgumentError
        Not a motor-bearing system, or bad directions, names, horizon, step or recovery.
    ResourceError
        The bisection would need more trajectory steps than :mod:`mancal.guards` allows.

    Examples
    --------
    Two directions of the 24 (the lower sensor's x axis and a translation at 90 degrees),
    three halvings of the bracket:

    >>> import mancal
    >>> from mancal.analysis.attraction import default_directions
    >>> proto = mancal.load_system("prototype")
    >>> names, V = default_directions()
    >>> pick = [names.index("x_c"), names.index("cyl@90deg")]
    >>> roa = mancal.region_of_attraction(proto, mancal.design(proto, "lqr").F, V[pick],
    ...                                   names=[names[i] for i in pick], iterations=3)
    >>> roa.names, roa.limited_by, bool(0 < roa.radius.min() < proto.parameters.h)
    (('x_c', 'cyl@90deg'), ('current', 'current'), True)
    """
    n_directions = 24 if directions is None else len(np.atleast_2d(directions))
    check_attraction_budget(system, F, directions=n_directions, t_end=t_end, dt=dt, iterations=iterations,
                            recovery=recovery)
    F = _check_arguments(system, F, recovery, iterations)
    names, V = _unit_directions(system.n // 2, directions, names)
    limits = physical_limits(system) if limits is None else limits
    t_end, dt = attraction_horizon(system, F, t_end, dt, recovery)
    p = system.n // 2
    wn = natural_frequency(system.A)
    trial = _Trial(rhs=closed_loop_rhs(system, F, model), X=np.hstack([V, np.zeros((V.shape[0], system.n - p))]),
                   F=F, limits=limits, t_end=t_end, dt=dt, recovery=recovery,
                   scale=np.r_[np.ones(p), np.full(system.n - p, 1.0 / wn)])
    lo, hi, reason = _bisect(trial, iterations, progress)
    if progress is not None:
        progress("the linear model's radius (the reference)")
    lin = _linear_radius(trial, closed_loop_rhs(system, F, "ltp"))
    return AttractionResult(names=names, directions=V, radius=lo, failing_radius=hi,
                            limited_by=tuple(str(r) for r in reason), linear_radius=lin,
                            t_end=t_end, dt=dt, recovery=recovery, model=model)


def _check_arguments(system, F, recovery: float, iterations: int) -> np.ndarray:
    """The gain as a float array, after the checks of the system, the recovery and the halvings."""
    if not getattr(system, "is_physical", False):
        raise ArgumentError(f"a region of attraction needs a motor-bearing system; {system.name!r} is given "
                            "by its matrices")
    F = np.asarray(F, dtype=float)
    if F.shape != (system.m, system.n):
        raise ArgumentError(f"gain F must have shape ({system.m}, {system.n}), got {F.shape}")
    if not (0 < recovery < 1):
        raise ArgumentError(f"recovery must be in (0, 1), got {recovery!r}")
    if not (isinstance(iterations, (int, np.integer)) and iterations >= 1):
        raise ArgumentError(f"iterations must be a positive integer, got {iterations!r}")
    return F


def _unit_directions(p: int, directions, names) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and directions of unit radius, shape (D, p): the defaults or the given ones, checked."""
    if directions is None:
        default_names, V = default_directions(p)
        names = default_names if names is None else names
    else:
        V = np.atleast_2d(np.asarray(directions, dtype=float))
        if V.ndim != 2 or V.shape[1] != p:
            raise ArgumentError(f"directions must have shape (D, {p}), got {V.shape}")
        r = _radius(V)
        if np.any(~np.isfinite(r)) or np.any(r <= 0):
            raise ArgumentError("every direction must be a finite non-zero displacement")
        V = V / r[:, None]
        names = tuple(names) if names is not None else tuple(f"d{i}" for i in range(V.shape[0]))
    names = tuple(names)
    if len(names) != V.shape[0]:
        raise ArgumentError(f"names must have one entry per direction ({V.shape[0]}), got {len(names)}")
    return names, V


@dataclass(frozen=True)
class _Trial:
    """What every bisection trial shares: the loop, the unit initial states, the limits, the grid."""

    rhs: object                 # batched closed-loop right-hand side
    X: np.ndarray               # (D, n) unit initial states (displacement, at rest)
    F: np.ndarray               # (m, n) gain
    limits: Limits
    t_end: float                # s
    dt: float                   # s
    recovery: float
    scale: np.ndarray           # (n,) state scaling of the recovery norm

    def codes(self, idx: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Outcome codes (:data:`_REASONS`) of the directions ``idx`` released at radii ``r``."""
        _, code, _, settled = integrate_batch(self.rhs, self.X[idx] * r[:, None], self.t_end, self.dt, self.limits,
                                              self.F, self.scale, settle=self.recovery * r)
        code = code.copy()
        code[(code == 0) & ~settled] = 3
        return code


def _bisect(trial: _Trial, iterations: int,
            progress: Callable[[str], None] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recovering radius, failing radius and reason per direction (``iterations`` halvings)."""
    limits, D = trial.limits, trial.X.shape[0]
    # Radius at which the initial state itself violates a limit (upper bracket).
    # Displacement per unit radius (from the operating point); the loaded operating input
    # shifts each input's room to the limit: bias - u_op towards +, bias + u_op towards -.
    c_unit = limits.gap - contact_margin(dataclasses.replace(limits, state_offset=None), trial.X)
    u_signed = trial.X @ trial.F.T
    u_op = np.zeros(u_signed.shape[-1]) if limits.input_offset is None else limits.input_offset
    with np.errstate(divide="ignore", invalid="ignore"):
        r_c = limits.gap / np.max(c_unit, axis=-1)
        room = limits.bias_current - np.sign(u_signed) * u_op
        r_u = np.min(np.where(u_signed != 0, room / np.abs(u_signed), np.inf), axis=-1)
    upper = np.minimum(r_c, r_u)
    initial_reason = np.where(r_c <= r_u, "initial contact", "initial current")
    # Just below the initial violation: if that recovers, the geometry/current is the limit.
    top = trial.codes(np.arange(D), upper * (1 - 1e-9))
    lo = np.where(top == 0, upper, 0.0)
    hi = upper.copy()
    reason = np.array([initial_reason[i] if top[i] == 0 else _REASONS[top[i]] for i in range(D)], dtype=object)
    todo = top != 0
    for k in range(iterations):
        if not np.any(todo):
            break
        idx = np.nonzero(todo)[0]
        if progress is not None:
            progress(f"bisection {k + 1} of at most {iterations}: {idx.size} direction(s) integrated")
        mid = 0.5 * (lo[idx] + hi[idx])
        code = trial.codes(idx, mid)
        ok = code == 0
        lo[idx[ok]] = mid[ok]
        hi[idx[~ok]] = mid[~ok]
        for j, c in zip(idx[~ok], code[~ok]):
            reason[j] = _REASONS[int(c)]
    return lo, hi, reason


def _linear_radius(trial: _Trial, lin_rhs) -> np.ndarray:
    """The radius on the time-periodic linear model, where it scales exactly (0 where it does not recover)."""
    limits = trial.limits
    X, code, (pk_c, up, down), _ = integrate_batch(lin_rhs, trial.X * 1e-6, trial.t_end, trial.dt,
                                            Limits(1.0, 1.0, limits.sensor_to_bearing, limits.contact),
                                            trial.F, trial.scale, record_peaks=True)
    u_op = np.zeros(up.shape[-1]) if limits.input_offset is None else limits.input_offset
    with np.errstate(divide="ignore"):
        # The command scales with the radius; the operating input leaves I_0 - u_op for its
        # positive sense and I_0 + u_op for its negative one (|u_op + r du| <= I_0).
        r_up = (limits.bias_current - u_op) / (up / 1e-6)
        r_down = (limits.bias_current + u_op) / (down / 1e-6)
        r_u = np.min(np.minimum(r_up, r_down), axis=-1)
        lin = np.minimum(limits.gap / (np.max(pk_c, axis=-1) / 1e-6), r_u)
    final = np.sqrt(np.sum((X * trial.scale) ** 2, axis=-1)) / 1e-6
    return np.where(final <= trial.recovery, lin, 0.0)


def check_attraction_budget(system, F, *, directions: int = 24, t_end=None, dt=None, iterations: int = 12,
                            recovery: float = 0.01, flags: dict[str, str] | None = None) -> float:
    """Refuse a region of attraction above :data:`mancal.guards.ATTRACTION_MAX_WORK`; return the work.

    The work is ``directions x ceil(t_end / dt) x (iterations + 3)`` RK4 steps of one trajectory
    (the bisection halvings, the trial below the initial violation and the linear reference).

    Parameters
    ----------
    system, F
        As :func:`region_of_attraction` takes them.
    directions : int
        Number of directions.
    t_end, dt, iterations, recovery
        As :func:`~mancal.analysis.attraction.region_of_attraction` takes them (``None``: its
        defaults).
    flags : dict, optional
        How the message names ``t_end``, ``dt`` and ``iterations`` (e.g. ``{"t_end": "--t-end"}``).

    Returns
    -------
    float
        The work (0 when the arguments are malformed: the analysis names them).

    Raises
    ------
    ResourceError

    Examples
    --------
    >>> import mancal, numpy as np
    >>> proto = mancal.load_system("prototype")
    >>> F = mancal.design(proto, "lqr").F
    >>> check_attraction_budget(proto, F) < 1e6
    True
    """
    names = {"t_end": "t_end", "dt": "dt", "iterations": "iterations", **(flags or {})}
    try:
        F = np.asarray(F, dtype=float)
        if t_end is not None and dt is None:
            # A horizon shorter than the default step would be refused by the analysis in terms
            # of its own arguments: say it in terms of the caller's.
            _, h0 = attraction_horizon(system, F, None, None, recovery)
            if 0 < float(t_end) < h0:
                raise ArgumentError(f"{names['t_end']} {float(t_end):g} s is shorter than one RK4 step of the "
                                    f"analysis ({h0:.3g} s)")
        T, h = attraction_horizon(system, F, t_end, dt, recovery)
        work = float(directions) * math.ceil(T / h) * (int(iterations) + 3)
    except ArgumentError as exc:
        if str(exc).startswith(names["t_end"]):
            raise
        return 0.0
    except (TypeError, ValueError, AttributeError, OverflowError, np.linalg.LinAlgError):
        return 0.0
    if work > ATTRACTION_MAX_WORK:
        refuse(f"the region of attraction would need {work:.3g} trajectory steps ({directions} directions x "
               f"{math.ceil(T / h)} RK4 steps of {h:.3g} s over {names['t_end']} {T:.4g} s x "
               f"({names['iterations']} {iterations} + 3) trials); the budget is {ATTRACTION_MAX_WORK:.0e}: "
               f"lower {names['t_end']} or {names['iterations']}")
    return work
