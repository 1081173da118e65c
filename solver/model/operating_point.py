"""The loaded operating point of a model package: the inputs that balance the static loads.

A machine file's ``[gravity]`` and bearing ``load`` (:mod:`mancal.model.machine`) are parameters
of its package (``gravity.g``, ``gravity.direction_x``, ``gravity.direction_y``,
``<bearing>.load_x``, ``<bearing>.load_y``) and forces in its nonlinear ``rhs``; a bearing's own
bias force (a 3-pole bearing's 115.8 N) is in ``rhs`` too. With the rotor held at a position
``x_op`` (the centre by default) the control inputs ``u_op`` that make every acceleration row of
``rhs`` vanish are found by a damped Newton iteration on the generated ``rhs`` and
``rhs_jacobian`` (:func:`operating_point`); :func:`equilibrium_position` solves the converse, the
rotor's position for given inputs. A time-periodic (magnetizing) package is balanced on average
over its period.

At that point :func:`bearing_states` gives each bearing's coil currents, pole flux densities
(``pole_flux_density_<b>``) against ``B_sat``, and its stiffness and current gain
(``force_jacobian_<b>``) beside the centre's; :func:`remaining_capacity` the largest extra force in
+x, -x, +y, -y before a pole saturates or a coil current reaches zero (the bias current is used
up), by a 1-D root find on that margin; :func:`loaded_operating_point` refuses loads beyond the
capacity, naming the bearing and the direction.

Examples
--------
>>> import mancal
>>> from mancal.model.package_plant import PackagePlant
>>> plant = PackagePlant(mancal.load_system(mancal.model.package.write_test_package(
...     __import__("tempfile").mkdtemp())).parameters)
>>> op = operating_point(plant)
>>> op.u.shape, op.converged
((4,), True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.model.package_plant import PackageParameters, PackagePlant

__all__ = ["OperatingPoint", "BearingState", "Capacity", "LOAD_DIRECTIONS", "load_parameter_names", "is_loaded",
           "operating_point", "equilibrium_position", "bearing_states", "remaining_capacity", "loaded_operating_point",
           "capacity_exceeded", "LoadedStateSpace", "loaded_state_space"]

#: The directions of :func:`remaining_capacity`: name and unit (x, y) vector.
LOAD_DIRECTIONS: tuple[tuple[str, tuple[float, float]], ...] = (
    ("+x", (1.0, 0.0)), ("-x", (-1.0, 0.0)), ("+y", (0.0, 1.0)), ("-y", (0.0, -1.0)))
#: Samples per period of a time-periodic package's average: the forces are quadratic in
#: sin/cos of the electrical angle, whose mean 8 equally spaced samples give exactly.
_PERIOD_SAMPLES = 8
_MAX_ITER = 60


@dataclass(frozen=True)
class OperatingPoint:
    """A balanced state: the rotor at ``x`` (n,) (m, m/s; velocities zero) with inputs ``u`` (m,) (A).

    Attributes
    ----------
    x : ndarray, shape (n,)
    u : ndarray, shape (m,)
    residual : float
        Largest remaining acceleration (m/s^2) of the balance.
    iterations : int
        Newton steps taken.
    converged : bool
    """

    x: np.ndarray = field(repr=False)
    u: np.ndarray
    residual: float
    iterations: int
    converged: bool = True


@dataclass(frozen=True)
class BearingState:
    """One bearing at an operating point.

    Attributes
    ----------
    name : str
    inputs : tuple of str
    u : ndarray
        The bearing's inputs (A).
    coils : tuple of str
    currents : ndarray
        Coil currents ``bias + control u`` (A).
    bias : ndarray
        The coils' bias currents (A).
    flux_density : ndarray
        Pole flux densities (T).
    B_sat : float
        Saturation flux density (T).
    force : ndarray, shape (2,)
        The bearing's magnetic force (N) on the rotor.
    stiffness, stiffness_centre : ndarray, shape (2, 2)
        ``df/dq`` (N/m) at the point and at the centre with bias currents.
    gain, gain_centre : ndarray, shape (2, len(inputs))
        ``df/du`` (N/A) at the point and at the centre.
    """

    name: str
    inputs: tuple[str, ...]
    u: np.ndarray
    coils: tuple[str, ...]
    currents: np.ndarray
    bias: np.ndarray
    flux_density: np.ndarray
    B_sat: float
    force: np.ndarray
    stiffness: np.ndarray
    stiffness_centre: np.ndarray
    gain: np.ndarray
    gain_centre: np.ndarray

    @property
    def current_margin(self) -> float:
        """Smallest ``i_c / bias_c`` over the biased coils: 0 where a coil's current reaches zero."""
        biased = self.bias > 0
        return float(np.min(self.currents[biased] / self.bias[biased])) if np.any(biased) else math.inf

    @property
    def flux_margin(self) -> float:
        """``1 - max|B| / B_sat``: 0 where a pole saturates."""
        return 1.0 - float(np.max(np.abs(self.flux_density))) / self.B_sat

    @property
    def margin(self) -> float:
        """How far from a limit: the smaller of :attr:`flux_margin` and :attr:`current_margin`."""
        return min(self.flux_margin, self.current_margin)

    def limit(self) -> str:
        """The limit nearest: which pole's flux density or which coil's current, in words."""
        k = int(np.argmax(np.abs(self.flux_density)))
        if self.current_margin < self.flux_margin:
            ratio = np.where(self.bias > 0, self.currents / np.where(self.bias > 0, self.bias, 1.0), np.inf)
            c = int(np.argmin(ratio))
            value = self.currents[c] if abs(self.currents[c]) > 1e-6 * self.bias[c] else 0.0
            return (f"coil {self.coils[c]} of bearing {self.name!r} reaches {value:.4g} A "
                    f"(its bias {self.bias[c]:.4g} A used up)")
        return (f"pole {k} of bearing {self.name!r} reaches {abs(float(self.flux_density[k])):.4g} T "
                f"(B_sat = {self.B_sat:.4g} T)")


@dataclass(frozen=True)
class Capacity:
    """The largest extra force (N) a bearing carries in each of :data:`LOAD_DIRECTIONS` beyond the
    operating point, and what limits it (``limits``: direction -> words)."""

    bearing: str
    force: dict[str, float]
    limits: dict[str, str]


def load_parameter_names(package: Any) -> tuple[str, ...]:
    """The package's load parameters (``gravity.*``, ``<bearing>.load_x``, ``<bearing>.load_y``).

    Parameters
    ----------
    package : ModelPackage
        The loaded model package.

    Returns
    -------
    tuple of str
        The names, in the package's parameter order; empty for an unloaded package.

    Examples
    --------
    >>> import tempfile, mancal
    >>> pkg = mancal.model.package.load_model_package(mancal.model.package.write_test_package(tempfile.mkdtemp()))
    >>> load_parameter_names(pkg)
    ()
    """
    names = package.parameter_names
    bearing_loads = {f"{b.name}.load_{a}" for b in package.bearings for a in "xy"}
    return tuple(n for n in names if n.startswith("gravity.") or n in bearing_loads)


def is_loaded(package: Any) -> bool:
    """Whether a package states gravity or a bearing load (:func:`load_parameter_names`).

    Parameters
    ----------
    package : ModelPackage
        The loaded model package.

    Returns
    -------
    bool
        ``True`` when the package has a load parameter.

    Examples
    --------
    >>> import tempfile, mancal
    >>> is_loaded(mancal.model.package.load_model_package(mancal.model.package.write_test_package(tempfile.mkdtemp())))
    False
    """
    return bool(load_parameter_names(package))


def _times(plant: Any) -> np.ndarray:
    """Times (s) the balance averages over: one period of a time-periodic package, else ``[0]``."""
    if not plant.time_periodic or not plant.period:
        return np.zeros(1)
    return plant.period * np.arange(_PERIOD_SAMPLES) / _PERIOD_SAMPLES


def _averaged(plant: Any, x: np.ndarray, u: np.ndarray, p: np.ndarray, t: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rhs`` and its Jacobians at ``(x, u)``, averaged over the times ``t``."""
    pkg = plant.package
    X, U = np.broadcast_to(x, t.shape + x.shape), np.broadcast_to(u, t.shape + u.shape)
    with np.errstate(all="ignore"):
        f = np.asarray(pkg.function("rhs")(X, U, t, p), dtype=float)
        Jx, Ju = pkg.function("rhs_jacobian")(X, U, t, p)
    return f.mean(axis=0), np.asarray(Jx, dtype=float).mean(axis=0), np.asarray(Ju, dtype=float).mean(axis=0)


def _newton(residual: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], z0: np.ndarray, scale: float
            ) -> tuple[np.ndarray, float, int, bool]:
    """Damped Newton (minimum-norm steps, halved until the residual norm falls) from ``z0``.

    Converged when the residual is below ``1e-10 scale`` (``scale``: the accelerations the loads
    and a unit step of the unknowns cause, so that the balance is exact to 10 digits of the
    forces involved).
    """
    z = np.array(z0, dtype=float)
    r, J = residual(z)
    norm = float(np.linalg.norm(r))
    tol = 1e-10 * max(scale, 1e-12)
    for it in range(_MAX_ITER):
        if not math.isfinite(norm):
            return z, norm, it, False
        if norm <= tol:
            return z, norm, it, True
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        alpha = 1.0
        while alpha > 1e-6:
            trial = z + alpha * step
            r_t, J_t = residual(trial)
            n_t = float(np.linalg.norm(r_t))
            if math.isfinite(n_t) and n_t < (1.0 - 1e-4 * alpha) * norm:
                break
            alpha *= 0.5
        else:
            return z, norm, it, False
        z, r, J, norm = trial, r_t, J_t, n_t
    return z, norm, _MAX_ITER, norm <= tol


def operating_point(plant: Any, x: Any = None, extra: Any = None, u0: Any = None, p: Any = None,
                    strict: bool = True) -> OperatingPoint:
    """The inputs ``u_op`` that balance the loads with the rotor held at ``x`` (the centre by default).

    Newton on the acceleration rows of the generated ``rhs`` (velocities zero), with the
    Jacobian ``rhs_jacobian``'s input part; a damped step; minimum-norm steps where there are
    more inputs than rows.

    Parameters
    ----------
    plant : PackagePlant
        The package at its parameters (:class:`~mancal.model.package_plant.PackagePlant`).
    x : array_like, shape (n,), optional
        The rotor's state (positions; the velocities are set to zero). Default: the centre.
    extra : array_like, shape (n,), optional
        A further constant ``x'`` term (an extra force through ``disturbance_input``).
    u0 : array_like, shape (m,), optional
        Starting inputs (default zero).
    p : array_like, shape (k,), optional
        Packed parameters (default ``plant.packed``).
    strict : bool
        Raise on no convergence (else return with ``converged`` False).

    Returns
    -------
    OperatingPoint
        The inputs ``u`` (A) and the state ``x`` (m, m/s) of the balance, with the Newton record.

    Raises
    ------
    NumericalError
        Newton does not converge (no inputs balance the loads: beyond what the bearings can carry).

    Examples
    --------
    >>> import tempfile, mancal, numpy as np
    >>> from mancal.model.package_plant import PackagePlant
    >>> s = mancal.load_system(mancal.model.package.write_test_package(tempfile.mkdtemp()))
    >>> bool(np.allclose(operating_point(PackagePlant(s.parameters)).u, 0.0))
    True
    """
    pkg = plant.package
    n, m = pkg.n, pkg.m
    half = n // 2
    p = plant.packed if p is None else np.asarray(p, dtype=float)
    xs = np.zeros(n) if x is None else np.array(x, dtype=float)
    xs[half:] = 0.0
    add = np.zeros(n) if extra is None else np.asarray(extra, dtype=float)
    t = _times(plant)

    def residual(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, _, Ju = _averaged(plant, xs, u, p, t)
        return f[half:] + add[half:], Ju[half:]

    start = np.zeros(m) if u0 is None else np.asarray(u0, dtype=float)
    r0, J0 = residual(np.zeros(m))
    scale = float(np.linalg.norm(r0)) + float(np.linalg.norm(J0))
    u, res, it, ok = _newton(residual, start, scale)
    if not ok and strict:
        raise NumericalError(f"{pkg.name}: no control inputs balance the loads (Newton stopped after {it} steps "
                             f"with {res:.3g} m/s^2 left): the loads exceed what the bearings can carry")
    return OperatingPoint(x=xs, u=u, residual=res, iterations=it, converged=ok)


def equilibrium_position(plant: Any, u: Any, x0: Any = None) -> OperatingPoint:
    """The rotor position where the inputs ``u`` balance the loads (velocities zero).

    The open-loop equilibrium of an active bearing is unstable, but it exists: Newton on the
    position part of ``rhs_jacobian``.

    Parameters
    ----------
    plant : PackagePlant
        The package at its parameters (:class:`~mancal.model.package_plant.PackagePlant`).
    u : array_like, shape (m,)
        Inputs (A).
    x0 : array_like, shape (n,), optional
        Starting state (default the centre).

    Returns
    -------
    OperatingPoint
        The inputs ``u`` (A) and the state ``x`` (m, m/s) of the balance, with the Newton record.

    Raises
    ------
    NumericalError
        No equilibrium found from ``x0``.

    Examples
    --------
    >>> import tempfile, mancal, numpy as np
    >>> from mancal.model.package_plant import PackagePlant
    >>> s = mancal.load_system(mancal.model.package.write_test_package(tempfile.mkdtemp()))
    >>> bool(np.allclose(equilibrium_position(PackagePlant(s.parameters), np.zeros(4)).x, 0.0))
    True
    """
    pkg = plant.package
    n = pkg.n
    half = n // 2
    us = np.asarray(u, dtype=float)
    t = _times(plant)

    def residual(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xs = np.concatenate([z, np.zeros(half)])
        f, Jx, _ = _averaged(plant, xs, us, plant.packed, t)
        return f[half:], Jx[half:, :half]

    start = np.zeros(half) if x0 is None else np.asarray(x0, dtype=float)[:half]
    r0, J0 = residual(np.zeros(half))
    z, res, it, ok = _newton(residual, start, float(np.linalg.norm(r0)) + float(np.linalg.norm(J0)) * 1e-6)
    if not ok:
        raise NumericalError(f"{pkg.name}: no rotor position balances the inputs (Newton stopped after {it} steps "
                             f"with {res:.3g} m/s^2 left)")
    return OperatingPoint(x=np.concatenate([z, np.zeros(half)]), u=us, residual=res, iterations=it)


def _bearing_position(plant: Any, k: int) -> float:
    """Axial position (m) of bearing ``k``: its ``<b>.position`` parameter, else the manifest's."""
    b = plant.package.bearings[k]
    if f"{b.name}.position" in plant.parameter_names:
        return plant.parameters[f"{b.name}.position"]
    return float(plant.package.manifest["bearings"][k].get("position", 0.0))


def _bearing_q(plant: Any, x: np.ndarray) -> list[np.ndarray]:
    """Each bearing's displacement (x, y) (m) at the state ``x``."""
    half = plant.package.n // 2
    zB = plant.sensor_to_bearing @ x[:half]
    nb = len(plant.package.bearings)
    return [np.array([zB[k], zB[nb + k]]) for k in range(nb)]


def bearing_states(plant: Any, op: OperatingPoint, p: Any = None) -> list[BearingState]:
    """Every bearing at the operating point ``op``: currents, flux densities, force, stiffness, gain.

    Parameters
    ----------
    plant : PackagePlant
        The package at its parameters (:class:`~mancal.model.package_plant.PackagePlant`).
    op : OperatingPoint
        The operating point (:func:`operating_point`).
    p : array_like, shape (k,), optional
        Packed parameters (default ``plant.packed``).

    Returns
    -------
    list of BearingState
        One per bearing: coil currents (A), pole flux densities (T), force (N), stiffness
        (N/m) and current gain (N/A).

    Raises
    ------
    ArgumentError
        A time-periodic package (its coil currents are not ``bias + control u``) or one without
        current laws.

    Examples
    --------
    The test package (the prototype's magnetizing model) has time-periodic coil currents:

    >>> import tempfile, mancal
    >>> from mancal.model.package_plant import PackagePlant
    >>> s = mancal.load_system(mancal.model.package.write_test_package(tempfile.mkdtemp()))
    >>> plant = PackagePlant(s.parameters)
    >>> try:
    ...     bearing_states(plant, operating_point(plant))
    ... except ArgumentError as exc:
    ...     print(str(exc)[:60])
    prototype-package: the loaded bearings' currents and flux de
    """
    pkg = plant.package
    if pkg.time_periodic:
        raise ArgumentError(f"{pkg.name}: the loaded bearings' currents and flux densities are those of DC coils; "
                            "a time-periodic package's magnetizing currents are not evaluated here")
    p = plant.packed if p is None else np.asarray(p, dtype=float)
    values = dict(zip(pkg.parameter_names, p))
    out = []
    for b, q in zip(pkg.bearings, _bearing_q(plant, op.x)):
        if b.bias is None or b.control is None:
            raise ArgumentError(f"{pkg.name}: bearing {b.name!r} has no coil current law")
        u_b = np.array([op.u[pkg.input_names.index(name)] for name in b.inputs])
        bias = np.array([values[name] for name in b.bias])
        cur = bias + b.control @ u_b
        fn = b.functions
        call = lambda role, *args: np.asarray(pkg.function(fn[role])(*args), dtype=float)  # noqa: E731
        J = call("force_jacobian", q, cur, p)
        J0 = call("force_jacobian", np.zeros(2), bias, p)
        out.append(BearingState(
            name=b.name, inputs=b.inputs, u=u_b, coils=b.coils, currents=cur, bias=bias,
            flux_density=call("pole_flux_density", q, cur, p),
            B_sat=b.B_sat, force=call("force", q, cur, p), stiffness=J[:, :2], stiffness_centre=J0[:, :2],
            gain=J[:, 2:] @ b.control, gain_centre=J0[:, 2:] @ b.control))
    return out


def _margin(plant: Any, extra: np.ndarray, u0: np.ndarray) -> tuple[float, str, np.ndarray]:
    """``(margin, the limit in words, u)`` of the operating point with the extra ``x'`` term;
    ``-inf`` where no inputs balance."""
    op = operating_point(plant, extra=extra, u0=u0, strict=False)
    if not op.converged:
        return -math.inf, "no control inputs balance the load", u0
    states = bearing_states(plant, op)
    k = int(np.argmin([s.margin for s in states]))
    return states[k].margin, states[k].limit(), op.u


def _largest(margin: Callable[[float], tuple[float, str]], f_start: float) -> tuple[float, str]:
    """The largest ``F >= 0`` with ``margin(F) >= 0`` (``margin(0) >= 0``), by bracketing and ``brentq``."""
    # SciPy's optimizers load here, not with the module: every command that loads a system
    # imports this module, and most never compute a capacity (mancal's start-up budget).
    from scipy.optimize import brentq

    lo, hi = 0.0, f_start
    m_hi, why = margin(hi)
    for _ in range(60):
        if m_hi < 0:
            break
        lo, hi = hi, 2.0 * hi
        m_hi, why = margin(hi)
    else:
        return math.inf, "no limit found"
    for _ in range(60):
        # Where no inputs balance, the margin is -inf: halve towards a finite negative margin,
        # so that brentq sees a continuous function.
        if math.isfinite(m_hi) or hi - lo <= 1e-9 * hi:
            break
        mid = 0.5 * (lo + hi)
        m_mid, w_mid = margin(mid)
        if m_mid >= 0:
            lo = mid
        else:
            hi, m_hi, why = mid, m_mid, w_mid
    if not math.isfinite(m_hi):
        return lo, why
    root = brentq(lambda F: margin(F)[0], lo, hi, xtol=1e-9 * hi, rtol=1e-10)
    return root, margin(root * (1 + 1e-9) + 1e-12)[1]


def remaining_capacity(plant: Any, op: OperatingPoint | None = None) -> list[Capacity]:
    """Each bearing's remaining load capacity in +x, -x, +y, -y beyond the operating point.

    The largest extra force ``F`` (N) at the bearing's plane (entering through
    ``disturbance_input(p, l)``) for which the rebalanced operating point keeps every pole's
    flux density below ``B_sat`` and every coil current non-negative: a 1-D root find
    (``brentq``) on that margin.

    Parameters
    ----------
    plant : PackagePlant
        The package at its parameters (:class:`~mancal.model.package_plant.PackagePlant`).
    op : OperatingPoint, optional
        The loaded operating point (default :func:`operating_point`).

    Returns
    -------
    list of Capacity
        One per bearing.

    Examples
    --------
    For the derived ``eight_pole_horizontal`` machine bearing ``a`` has about 808 N left

    downwards and 886 N upwards (its weight share, 39 N, moves them apart). The capacity needs
    DC coils (``bias + control u``); the test package's are magnetizing:

    >>> import tempfile, mancal
    >>> from mancal.model.package_plant import PackagePlant
    >>> folder = mancal.model.package.write_test_package(tempfile.mkdtemp())
    >>> try:
    ...     remaining_capacity(PackagePlant(mancal.load_system(folder).parameters))
    ... except mancal.ArgumentError as exc:
    ...     print(str(exc)[:50])
    prototype-package: the loaded bearings' currents a
    """
    pkg = plant.package
    op = operating_point(plant) if op is None else op
    base = bearing_states(plant, op)
    out = []
    for k, (b, st) in enumerate(zip(pkg.bearings, base)):
        Bd = np.asarray(pkg.function("disturbance_input")(plant.packed, _bearing_position(plant, k)), dtype=float)
        # Start the bracket at a quarter of the force one ampere of control gives (the
        # bearing's scale); it doubles from there until a limit is passed.
        f_start = max(float(np.max(np.abs(st.gain_centre))), 1e-6) * 0.25
        forces, limits = {}, {}
        for name, d in LOAD_DIRECTIONS:
            last = [op.u]

            def margin(F: float, d=d) -> tuple[float, str]:
                m_, why, u = _margin(plant, Bd @ (F * np.asarray(d)), last[0])
                if math.isfinite(m_):
                    last[0] = u
                return m_, why

            forces[name], limits[name] = _largest(margin, f_start)
        out.append(Capacity(b.name, forces, limits))
    return out


def _direction(force: np.ndarray) -> str:
    """The name of the direction (of :data:`LOAD_DIRECTIONS`) nearest to ``force``."""
    return max(LOAD_DIRECTIONS, key=lambda nd: float(np.dot(nd[1], force)))[0]


def loaded_operating_point(plant: Any) -> OperatingPoint:
    """:func:`operating_point` at the centre, refused where the loads exceed a bearing's capacity.

    Parameters
    ----------
    plant : PackagePlant
        The package at its parameters (:class:`~mancal.model.package_plant.PackagePlant`).

    Returns
    -------
    OperatingPoint
        The inputs ``u`` (A) and the state ``x`` (m, m/s) of the balance, with the Newton record.

    Raises
    ------
    ParameterError
        A pole saturates, a coil current would be negative, or no inputs balance the loads;
        the message names the bearing and the direction of its load (the opposite of the force
        it has to give).

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package_plant import PackagePlant
    >>> plant = PackagePlant(mancal.load_system(mancal.model.package.write_test_package(tempfile.mkdtemp())).parameters)
    >>> loaded_operating_point(plant).converged
    True
    """
    pkg = plant.package
    if pkg.time_periodic:
        # Magnetizing coils: their currents are not bias + control u, the limits are not checked.
        return operating_point(plant)
    try:
        op = operating_point(plant)
    except NumericalError:
        op = None
    if op is not None and capacity_exceeded(bearing_states(plant, op)) is None:
        return op
    # Beyond a limit: scale the loads down to where the first limit is reached, to name the
    # bearing that reaches it and the direction of its load there.
    p0 = np.array(plant.packed)
    names = load_parameter_names(pkg)
    idx = [pkg.parameter_names.index(n) for n in names if not n.startswith("gravity.direction")]
    full = p0[idx].copy()

    def at(lam: float) -> tuple[float, list[BearingState]]:
        p = p0.copy()
        p[idx] = lam * full
        o = operating_point(plant, p=p, strict=False)
        if not o.converged:
            return -math.inf, []
        st = bearing_states(plant, o, p=p)
        return min(s.margin for s in st), st

    lo, hi = 0.0, 1.0
    m0, st0 = at(0.0)
    if m0 < 0:
        # The bearings' own bias forces (a 3-pole bearing's) already need more than the limits allow.
        if not st0:
            raise ParameterError(f"{pkg.name}: no control inputs balance the bearings' bias forces at the centre")
        worst = min(st0, key=lambda s: s.margin)
        raise ParameterError(
            f"{pkg.name}: bearing {worst.name!r} cannot balance the loads: even without them, cancelling its bias "
            f"force needs inputs where {worst.limit()}; the loads ({', '.join(names)}) must carry that force, "
            f"{float(np.linalg.norm(worst.force)):.4g} N towards {_direction(-worst.force)} less what the bearing "
            "may give")
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if at(mid)[0] >= 0:
            lo = mid
        else:
            hi = mid
    _, st = at(lo)
    worst = min(st, key=lambda s: s.margin)
    raise ParameterError(
        f"{pkg.name}: the loads exceed the capacity of bearing {worst.name!r} in {_direction(-worst.force)}: at "
        f"{100 * lo:.1f} % of the loads {worst.limit()}, with the bearing carrying "
        f"{float(np.linalg.norm(worst.force)):.4g} N (reduce the load on bearing {worst.name!r} in "
        f"{_direction(-worst.force)}, or give it more capacity)")


def capacity_exceeded(states: list[BearingState]) -> BearingState | None:
    """The bearing beyond its capacity (a pole past ``B_sat`` or a coil current below zero), or ``None``.

    The one rule of :func:`loaded_operating_point` (which refuses such loads) and of
    :func:`loaded_state_space` (which marks such a scenario as a failure): the bearing of
    smallest :attr:`BearingState.margin` where that margin is negative.

    Parameters
    ----------
    states : list of BearingState
        The bearings at an operating point (:func:`bearing_states`).

    Returns
    -------
    BearingState or None
        The bearing of smallest negative margin; ``None`` when every bearing is within its capacity.

    Examples
    --------
    >>> capacity_exceeded([]) is None
    True
    """
    if not states:
        return None
    worst = min(states, key=lambda st: st.margin)
    return worst if worst.margin < 0 else None


@dataclass(frozen=True, eq=False)
class LoadedStateSpace:
    """A stack of parameter vectors linearised at their operating points (:func:`loaded_state_space`).

    Attributes
    ----------
    A : ndarray, shape (..., n, n)
    B : ndarray, shape (..., n, m)
        The Jacobians at each operating point (period mean); NaN where it failed.
    u : ndarray, shape (..., m)
        The operating inputs ``u_op`` (A); NaN where they failed.
    failure : ndarray of str, shape (...)
        ``""`` where the loads are balanced within the bearings' capacity, else why not (no inputs
        balance them, or the bearing and the limit its capacity reaches).
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    failure: np.ndarray = field(repr=False)


def _scenario_failure(plant: Any, op: OperatingPoint, p: np.ndarray) -> str:
    """Why the operating point ``op`` at the parameters ``p`` is no solution, or ``""``."""
    if not op.converged:
        return (f"no control inputs balance the loads (Newton stopped after {op.iterations} steps with "
                f"{op.residual:.3g} m/s^2 left)")
    if plant.package.time_periodic:
        return ""  # magnetizing coils: the limits are not checked (as loaded_operating_point)
    worst = capacity_exceeded(bearing_states(plant, op, p=p))
    if worst is None:
        return ""
    return (f"the loads exceed the capacity of bearing {worst.name!r} in {_direction(-worst.force)}: "
            f"{worst.limit()}")


def loaded_state_space(package: Any, P: Any, u0: Any = None) -> LoadedStateSpace:
    """``A``, ``B`` and ``u_op`` at the operating point of each packed vector of ``P``.

    One Newton solve (:func:`operating_point`) per vector, each started from the previous
    solution (``u0`` first); the Jacobians ``rhs_jacobian`` there, averaged over the period of
    a time-periodic package. Where no inputs balance the loads, or the balance takes a bearing
    beyond its capacity (:func:`capacity_exceeded`, the rule that :func:`loaded_operating_point`
    refuses by), the matrices and inputs are NaN and ``failure`` says why (a sweep records it).

    Parameters
    ----------
    package : ModelPackage
        The loaded model package.
    P : array_like, shape (..., k)
        Packed parameter vectors (a load, ``gravity.g``, ... varied like any parameter).
    u0 : array_like, shape (m,), optional
        Starting inputs (A) of the first Newton solve (default zero).

    Returns
    -------
    LoadedStateSpace
        ``A`` (..., n, n), ``B`` (..., n, m), ``u`` (..., m) and ``failure`` (...).

    Raises
    ------
    ArgumentError
        ``P``'s last axis is not the package's parameter count.

    Examples
    --------
    Without loads the operating point is the centre, and the matrices are the generated ``A``, ``B``:

    >>> import tempfile, mancal, numpy as np
    >>> from mancal.model.package import load_model_package, write_test_package
    >>> pkg = load_model_package(write_test_package(tempfile.mkdtemp()))
    >>> lin = loaded_state_space(pkg, pkg.pack()[None])
    >>> lin.A.shape, bool(np.allclose(lin.A[0], pkg.numpy_model.A(pkg.pack()), rtol=1e-9, atol=1e-6))
    ((1, 8, 8), True)
    >>> float(np.abs(lin.u).max()), lin.failure.tolist()
    (0.0, [''])
    """
    P = np.asarray(P, dtype=float)
    k = len(package.parameter_names)
    if P.ndim < 1 or P.shape[-1] != k:
        raise ArgumentError(f"model package {package.name!r}: packed parameter vectors must have a last axis of {k}, "
                            f"got shape {P.shape}")
    n, m = package.n, package.m
    flat = P.reshape(-1, k)
    A = np.full((flat.shape[0], n, n), np.nan)
    B = np.full((flat.shape[0], n, m), np.nan)
    U = np.full((flat.shape[0], m), np.nan)
    why = np.full(flat.shape[0], "non-finite parameters", dtype=object)
    start = None if u0 is None else np.asarray(u0, dtype=float)
    for j, p in enumerate(flat):
        if not np.all(np.isfinite(p)):
            continue
        plant = PackagePlant(PackageParameters(package=package, values=p, name=package.name))
        op = operating_point(plant, u0=start, strict=False)
        why[j] = _scenario_failure(plant, op, p)
        if why[j]:
            continue
        start = U[j] = op.u
        _, A[j], B[j] = _averaged(plant, op.x, op.u, p, _times(plant))
    lead = P.shape[:-1]
    return LoadedStateSpace(A=A.reshape(lead + (n, n)), B=B.reshape(lead + (n, m)), u=U.reshape(lead + (m,)),
                            failure=why.astype(str).reshape(lead))
