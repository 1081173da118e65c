"""The synchronous response to rotor unbalance and sensor runout over a speed range.

A mass eccentricity ``e`` (m) of a rotor plane of mass ``m_k`` at phase ``phi`` (rad) spinning at
``Omega`` (rad/s) pulls the rotor with ``F = U Omega^2 [cos(Omega t + phi), sin(Omega t + phi)]``
on ``x``, ``y``, ``U = m_k e`` the unbalance (kg m). As a phasor (``x(t) = Re(X e^{j Omega t})``)
that is ``U Omega^2 e^{j phi} [1, -j]``: a forward-whirling force. The force enters the state by
the disturbance input ``B_d(l)`` of its axial plane ``l`` (the machine package's generated
``disturbance_input(p, l)``, by the same virtual work as the bearing forces; for the shipped
prototype the same rigid-body kinematics: see :func:`mancal.model.unbalance.disturbance_input`;
:mod:`mancal.model.unbalance` is the home of the unbalance and its forcing, which the time
simulations take too).

Sensor runout (the target's eccentricity, a surface or electrical defect) adds a synchronous
signal ``r`` to what a sensor reads, not to where the rotor is: with state feedback the
controller sees ``x + [r; j Omega r]``; on the realistic loop ``r`` enters the sensor.

The steady state at each speed is a frequency response of the closed loop at ``s = j Omega``:

- state feedback ``u = F x``: ``X = (j Omega I - A(Omega) - B F)^-1 (B_d f + B F rho)``;
- a continuous controller on the realistic loop: the augmented closed loop likewise;
- a sampled controller: the exact discretization of a sinusoidal input over one sample,
  ``Gamma(Omega) = int_0^Ts e^{A (Ts - tau)} E e^{j Omega tau} dtau`` (the top-right block of
  ``expm([[A, E], [0, j Omega I]] Ts)``), and the discrete closed loop at ``z = e^{j Omega Ts}``:
  ``X_k = (z I - Phi_cl)^-1 Gamma w`` at the sampling instants;
- a controller with a generalized notch (``notch=``, :mod:`mancal.loop.notch`): the loop of
  the composed controller, tuned at one speed or at each speed of the range (scheduled). In
  force mode the synchronous current vanishes at the notch speed, in displacement mode the
  synchronous sensor signal (at the sampling instants of a sampled loop; the displacement keeps
  what the held command puts between them).

The gyroscopic terms follow the speed where the system has a spin parameter (``rotor.spin`` of a
machine package: ``A`` is affine in it); otherwise ``A`` stays at the system's own speed, and the
result says so. The displacement at a plane is the orbit's largest radius (semi-major axis of
the ellipse that the ``x`` and ``y`` phasors trace), judged against ISO 14839-2's zones
(:func:`mancal.iso.displacement_zone`); the control currents against the current limit (by
default the bias: a coil current stays non-negative while ``|u| <= I_0``).

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.analysis.unbalance import grade_unbalance, synchronous_response
>>> system = mancal.load_system("prototype")
>>> F = mancal.design(system, "pd2p").F
>>> imb = grade_unbalance(system, 2.5)               # G 2.5 at the rotor's speed, on the bearing planes
>>> res = synchronous_response(system, imb, np.linspace(50.0, 400.0, 8), gain=F)
>>> res.bearing_amplitude.shape, res.worst_zone in "ABCD"
((8, 2), True)
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.linalg import expm

from mancal.errors import ArgumentError, NumericalError
from mancal.iso import balance_eccentricity, displacement_zone
from mancal.loop.augment import augment_plant
from mancal.loop.controller_loop import controller_loop
from mancal.loop.notch import NotchSpec, notch_controller
from mancal.loop.sampled import discrete_augment, sampled_plant
from mancal.model.evaluate import magnetics
from mancal.model.loaded_plant import LoadedPlant
from mancal.model.unbalance import (Runout, Unbalance, bearing_planes, disturbance_input, service_speed,
                                     unbalance_forcing)

__all__ = ["Unbalance", "Runout", "grade_unbalance", "disturbance_input", "rotor_mass", "service_speed",
           "bearing_planes", "orbit_radius", "spin_matrices", "SynchronousResponse", "synchronous_response",
           "parse_speed_range"]

_ZONES = "ABCD"


def rotor_mass(system: Any) -> float:
    """The rotor's mass (kg): ``rotor.mass`` of a machine package, ``m`` of the prototype.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.

    Returns
    -------
    float
        The mass (kg).

    Raises
    ------
    ArgumentError
        A system given by its matrices (no mass).

    Examples
    --------
    >>> import mancal
    >>> rotor_mass(mancal.load_system("prototype"))
    4.91
    """
    params = system.parameters
    if system.is_package:
        if "rotor.mass" in system.plant.parameter_names:
            return float(params["rotor.mass"])
    elif system.is_physical:
        return float(params.m)
    raise ArgumentError(f"system {system.name!r} has no rotor mass: an unbalance needs a physical rotor "
                        "(a machine package or the prototype)")


def grade_unbalance(system: Any, grade: float, *, speed: float | None = None, planes: Sequence[float] | None = None,
                    couple: bool = False) -> Unbalance:
    """The permissible residual unbalance of ISO 1940 grade ``G`` on two planes.

    ``U = m G / Omega`` (kg m) with the rotor's mass and its maximum service ``speed``, split
    between the ``planes`` (default the bearing planes) so that the resultant acts at the centre
    of gravity, ``U_1 = U l_2 / (l_2 - l_1)``, ``U_2 = U (-l_1) / (l_2 - l_1)`` (ISO 1940-1's
    allocation by the distances). ``couple=True`` turns the second plane's phase by 180 deg
    (a moment unbalance of the same amounts), else both are in phase (a static unbalance).

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype (its rotor mass and bearing planes).
    grade : float
        ``G`` (mm/s), positive.
    speed : float, optional
        Maximum service speed (rad/s); default :func:`service_speed`.
    planes : sequence of float, optional
        Two axial positions (m), either side of the centre of gravity (one for a point mass).
    couple : bool
        A moment unbalance (second plane at 180 deg) instead of a static one.

    Returns
    -------
    Unbalance
        The planes (m), the amounts ``U_k`` (kg m) and the phases (rad).

    Raises
    ------
    ArgumentError
        A grade or speed that is not positive, or planes not either side of the centre of gravity.

    Examples
    --------
    >>> import mancal
    >>> u = grade_unbalance(mancal.load_system("prototype"), 2.5)
    >>> round(sum(u.amounts) * 1e6, 3)                       # g mm: m G / Omega
    34.274
    """
    speed = service_speed(system) if speed is None else float(speed)
    U = rotor_mass(system) * balance_eccentricity(grade, speed)
    planes = tuple(bearing_planes(system) if planes is None else (float(v) for v in planes))
    if len(planes) == 1:
        return Unbalance(planes, (U,), (0.0,))
    if len(planes) != 2 or not planes[0] < 0.0 < planes[1]:
        raise ArgumentError(f"a balance grade is split between two planes either side of the centre of gravity "
                            f"(l_1 < 0 < l_2), got planes {planes}")
    l1, l2 = planes
    return Unbalance(planes, (U * l2 / (l2 - l1), U * -l1 / (l2 - l1)), (0.0, math.pi if couple else 0.0))


def orbit_radius(X: Any, Y: Any) -> np.ndarray:
    """Largest radius of the orbit ``(Re(X e^{jwt}), Re(Y e^{jwt}))``: the ellipse's semi-major axis.

    Parameters
    ----------
    X, Y : complex or array_like of complex
        The phasors of the x and y displacement (broadcast together).

    Returns
    -------
    ndarray
        The semi-major axis (units of ``X``), of the broadcast shape.

    Examples
    --------
    >>> float(orbit_radius(1.0, -1j)), float(orbit_radius(1.0, 1.0))   # a circle; a line at 45 deg
    (1.0, 1.4142135623730951)
    """
    X, Y = np.asarray(X, dtype=complex), np.asarray(Y, dtype=complex)
    s = np.abs(X) ** 2 + np.abs(Y) ** 2
    return np.sqrt(np.maximum((s + np.abs(X**2 + Y**2)) / 2, 0.0))


def parse_speed_range(text: str, flag: str = "--speed") -> tuple[float, float]:
    """``"FROM,TO"`` (rpm) -> ``(from, to)`` in rad/s, refusing what is not ``0 < FROM < TO``.

    Parameters
    ----------
    text : str
        ``"FROM,TO"`` in rpm.
    flag : str
        The name to give in the message.

    Returns
    -------
    (float, float)
        The range in rad/s.

    Raises
    ------
    ArgumentError
        Not two numbers, or not ``0 < FROM < TO``.

    Examples
    --------
    >>> [round(w, 4) for w in parse_speed_range("300,3000")]
    [31.4159, 314.1593]
    """
    parts = str(text).split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ArgumentError(f"{flag} must be FROM,TO in rpm (two numbers), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ArgumentError(f"{flag} must satisfy 0 < FROM < TO (rpm), got {text!r}")
    return lo * math.pi / 30, hi * math.pi / 30


@dataclass(frozen=True, eq=False)
class SynchronousResponse:
    """The synchronous steady state over speed (phasors: ``x(t) = Re(X e^{j Omega t})``).

    Attributes
    ----------
    speeds : ndarray, shape (s,)
        Spin speeds ``Omega`` (rad/s).
    sensor : ndarray (complex), shape (s, p)
        Rotor displacement at the sensor planes (m), ordered as the position states.
    bearing : ndarray (complex), shape (s, p)
        Rotor displacement at the bearings (m): ``x`` of each bearing, then ``y``.
    current : ndarray (complex), shape (s, m)
        Control currents (A): ``u`` of state feedback, the amplifier currents of the realistic loop.
    force : ndarray (complex), shape (s, p) or None
        Linearised bearing forces (N), ``x`` of each bearing then ``y`` (``None`` where the
        bearings' figures are not known).
    bearing_amplitude, sensor_amplitude : ndarray, shape (s, planes)
        Orbit radius (m) per bearing / sensor plane.
    clearance : float
        Minimum touchdown clearance ``C_min`` (m) of the zones.
    current_limit : float
        Largest allowed ``|u|`` (A).
    zones : tuple of str
        ISO 14839-2 zone of the worst bearing at each speed.
    speed_dependent : bool
        Whether the gyroscopic terms follow the speed (else ``A`` is the system's own).
    loop : str
        ``"state feedback"``, ``"continuous controller"`` or ``"sampled controller"``.
    names : dict
        ``bearings``, ``sensors``, ``currents``: labels of the columns.
    notch : dict or None
        The notch of the loop, if any: mode, gain (``None``: the default at each speed), speed
        (``None``: scheduled), coupling, and the worst closed-loop margin over the notches
        designed (``-max Re s`` in 1/s, or ``1 - max |z|`` when ``sampled``) with its speed.
    """

    speeds: np.ndarray = field(repr=False)
    sensor: np.ndarray = field(repr=False)
    bearing: np.ndarray = field(repr=False)
    current: np.ndarray = field(repr=False)
    force: np.ndarray | None = field(repr=False)
    bearing_amplitude: np.ndarray = field(repr=False)
    sensor_amplitude: np.ndarray = field(repr=False)
    clearance: float
    current_limit: float
    zones: tuple[str, ...] = field(repr=False)
    speed_dependent: bool
    loop: str
    names: dict = field(repr=False)
    notch: dict | None = field(default=None, repr=False)

    @property
    def worst_zone(self) -> str:
        """The worst ISO 14839-2 zone over the speed range."""
        return max(self.zones, key=_ZONES.index)

    @property
    def peak_displacement(self) -> float:
        """Largest orbit radius at any bearing over the range (m)."""
        return float(np.max(self.bearing_amplitude))

    @property
    def peak_current(self) -> float:
        """Largest control-current amplitude over the range (A)."""
        return float(np.max(np.abs(self.current)))

    @property
    def within_current_limit(self) -> bool:
        return self.peak_current <= self.current_limit

    def to_dict(self, curves: bool = True) -> dict:
        """JSON-ready summary (and with ``curves`` the amplitudes over speed)."""
        k = int(np.argmax(np.max(self.bearing_amplitude, axis=1)))
        out = {
            "loop": self.loop, "speed_dependent_gyroscopics": self.speed_dependent,
            "speed_range_rad_s": [float(self.speeds[0]), float(self.speeds[-1])], "points": int(self.speeds.size),
            "clearance_m": self.clearance, "zone_limits_m": [f * self.clearance for f in (0.3, 0.4, 0.5)],
            "worst_zone": self.worst_zone, "peak_displacement_m": self.peak_displacement,
            "peak_displacement_speed_rad_s": float(self.speeds[k]),
            "peak_current_A": self.peak_current, "current_limit_A": self.current_limit,
            "within_current_limit": self.within_current_limit, "names": self.names, "notch": self.notch,
        }
        if curves:
            out["curves"] = {
                "speed_rad_s": self.speeds.tolist(), "bearing_amplitude_m": self.bearing_amplitude.tolist(),
                "sensor_amplitude_m": self.sensor_amplitude.tolist(),
                "current_amplitude_A": np.abs(self.current).tolist(), "zones": list(self.zones),
                **({} if self.force is None else {"force_amplitude_N": np.abs(self.force).tolist()}),
            }
        return out


def _speeds(speeds: Any) -> np.ndarray:
    w = np.atleast_1d(np.asarray(speeds, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ArgumentError(f"speeds must be positive finite spin speeds (rad/s), got {speeds!r}")
    return w


def spin_matrices(system: Any) -> tuple[np.ndarray, np.ndarray | None, float]:
    """``A(Omega) = A_ref + (Omega - Omega_ref) A_1`` where the system has the parameter ``rotor.spin``.

    ``A`` is affine in the spin (only the gyroscopic matrix ``I_zz Omega`` holds it), so two
    evaluations give ``A_1`` exactly.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.

    Returns
    -------
    tuple
        ``(A_ref (n, n), A_1 (n, n) or None, Omega_ref (rad/s, nan without a spin parameter))``.

    Examples
    --------
    >>> import mancal
    >>> spin_matrices(mancal.load_system("prototype"))[1] is None    # its speed is w_r, set by the excitation
    True
    """
    A = np.asarray(system.A, dtype=float)
    if system.is_package and "rotor.spin" in system.plant.parameter_names:
        w0 = float(system.parameters["rotor.spin"])
        step = max(abs(w0), 1.0)
        A2 = np.asarray(system.with_parameters(**{"rotor.spin": w0 + step}).A, dtype=float)
        return A, (A2 - A) / step, w0
    return A, None, float("nan")


def _bearing_forces(system: Any, zb: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Linearised bearing forces ``K_b q_b + K_i,b u_b`` (N), columns as ``zb``."""
    nb = zb.shape[1] // 2
    out = np.zeros_like(zb)
    if system.is_package:
        pkg, plant = system.plant.package, system.plant
        if len(pkg.bearings) != nb:
            return None
        # a loaded plant's bearings are linearised at its operating point, not at the centre
        states = plant.bearings() if isinstance(plant, LoadedPlant) else None
        for k, b in enumerate(pkg.bearings):
            if states is None:
                K = plant.call(b.functions["stiffness"], plant.packed)
                G = plant.call(b.functions["current_gain"], plant.packed)
            else:
                K, G = states[k].stiffness, states[k].gain
            idx = [pkg.input_names.index(n) for n in b.inputs]
            f = zb[:, [k, nb + k]] @ K.T + u[:, idx] @ G.T
            out[:, k], out[:, nb + k] = f[:, 0], f[:, 1]
        return out
    if system.is_physical:
        mag = magnetics(system.parameters)
        # the prototype's bearing: 2 k_p (both phases' mean stiffness) and k_i per axis,
        # inputs [a.u_x, b.u_x, a.u_y, b.u_y]
        return 2 * mag.k_p * zb + mag.k_i * u
    return None


def _state_feedback(system, F, unbalance, runout, w, A_ref, A1, w0):
    n, half = system.n, system.n // 2
    B = np.asarray(system.B, dtype=float)
    F = np.asarray(F, dtype=float)
    if F.shape != (system.m, n):
        raise ArgumentError(f"gain F must have shape {(system.m, n)}, got {F.shape}")
    r = np.zeros(half, dtype=complex) if runout is None else _runout_vector(runout, half)
    X = np.empty((w.size, n), dtype=complex)
    U = np.empty((w.size, system.m), dtype=complex)
    for k, om in enumerate(w):
        A = A_ref if A1 is None else A_ref + (om - w0) * A1
        rho = np.concatenate([r, 1j * om * r])          # the measured velocity is the reading's derivative
        rhs = unbalance_forcing(system, unbalance, om).phasor + B @ (F @ rho)
        X[k] = np.linalg.solve(1j * om * np.eye(n) - A - B @ F, rhs)
        U[k] = F @ (X[k] + rho)
    return X, U


def _runout_vector(runout: Runout, q: int) -> np.ndarray:
    r = runout.readings()
    if r.size != q:
        raise ArgumentError(f"runout: {r.size // 2} sensor plane(s) given, the system has {q // 2}")
    return r


def _controller_response(system, ctl, unbalance, runout, w, A_ref, A1, w0):
    """The realistic loop of a controller: continuous (``s = j Omega``) or sampled (``z = e^{j Omega Ts}``)."""
    cl = controller_loop(system, ctl)
    if not cl.stabilizing:
        raise NumericalError("the controller does not stabilize the realistic loop: it has no synchronous "
                             "steady state")
    plant, n, m, q = cl.plant, system.n, system.m, cl.plant.q
    N = plant.N
    r = np.zeros(q, dtype=complex) if runout is None else _runout_vector(runout, q)
    sen = plant.spec.sensor
    # the sensor reads position + runout: s' = -ws s + ws g (C_p x + r)
    Er = np.zeros((N, q))
    Er[plant.sensors] = -sen.pole * sen.gain * np.eye(q)
    X = np.empty((w.size, n), dtype=complex)
    I = np.empty((w.size, m), dtype=complex)
    for k, om in enumerate(w):
        if A1 is None:
            pl = plant
        else:
            Ap = np.array(plant.A)
            Ap[:n, :n] = A_ref + (om - w0) * A1
            pl = dataclasses.replace(plant, A=Ap)
        E = np.zeros(N, dtype=complex)
        E[:n] = unbalance_forcing(system, unbalance, om).phasor
        E += Er @ r
        if cl.Ts is None:
            loop = cl.loop if A1 is None else augment_plant(pl, ctl.nk)
            Acl = loop.Abar + loop.Bbar @ cl.K @ loop.Cbar
            Eb = np.zeros(Acl.shape[0], dtype=complex)
            Eb[:N] = E
            xb = np.linalg.solve(1j * om * np.eye(Acl.shape[0]) - Acl, Eb)
        else:
            Ts = cl.Ts
            loop = cl.loop if A1 is None else discrete_augment(sampled_plant(pl, ctl.loop.digital), ctl.nk)
            Phi = loop.closed_loop(cl.K)
            Mx = np.zeros((N + 1, N + 1), dtype=complex)
            Mx[:N, :N] = pl.A
            Mx[:N, N] = E
            Mx[N, N] = 1j * om
            Eb = np.zeros(Phi.shape[0], dtype=complex)
            Eb[:N] = expm(Mx * Ts)[:N, N]
            xb = np.linalg.solve(np.exp(1j * om * Ts) * np.eye(Phi.shape[0]) - Phi, Eb)
        X[k], I[k] = xb[:n], xb[plant.currents]
    return X, I, ("sampled controller" if cl.Ts is not None else "continuous controller")


def synchronous_response(system: Any, unbalance: Unbalance, speeds: Any, *, gain: Any = None, controller: Any = None,
                         runout: Runout | None = None, clearance: float | None = None,
                         current_limit: float | None = None, notch: NotchSpec | None = None) -> SynchronousResponse:
    """The synchronous steady state to ``unbalance`` (and ``runout``) at each spin speed.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.
    unbalance : Unbalance
        The unbalances (:func:`grade_unbalance`): planes, amounts (kg m), phases.
    speeds : array_like, shape (s,)
        Spin speeds (rad/s), positive; the unbalance force grows as ``Omega^2``.
    gain : array_like, shape (m, n), optional
        State feedback ``u = F x`` (closed loop ``A + B F``).
    controller : mancal.loop.controller.Controller, optional
        An output feedback on its realistic loop (sampled: at ``z = e^{j Omega Ts}``). Exactly
        one of ``gain`` and ``controller``.
    runout : Runout, optional
        Synchronous runout per sensor plane.
    clearance : float, optional
        ``C_min`` (m) of the ISO 14839-2 zones; default the smallest magnetic air gap (the
        touchdown clearance of a real machine is smaller: give it).
    current_limit : float, optional
        Largest allowed ``|u|`` (A); default the bias current.
    notch : NotchSpec, optional
        With ``controller`` only: add the generalized notch (:mod:`mancal.loop.notch`), fixed
        at ``notch.speed`` or (``speed=None``) tuned at each speed of ``speeds``.

    Returns
    -------
    SynchronousResponse
        Per speed (shape (s,)): the displacement phasors at the sensors and bearings (m), the
        control currents (A), the orbit radii (m) and the ISO 14839-2 zone of the worst bearing.

    Raises
    ------
    ArgumentError
        Not exactly one of ``gain``/``controller``, bad speeds or a system without a rotor.
    NumericalError
        The loop is not stable (no steady state exists).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> s = mancal.load_system("prototype")
    >>> res = synchronous_response(s, grade_unbalance(s, 6.3), [100.0, 300.0], gain=mancal.design(s, "pd2p").F)
    >>> res.loop, res.current.shape
    ('state feedback', (2, 4))
    """
    if (gain is None) == (controller is None):
        raise ArgumentError("give exactly one of gain (state feedback u = F x) and controller")
    if not isinstance(unbalance, Unbalance):
        raise ArgumentError(f"unbalance must be an Unbalance, got {type(unbalance).__name__}")
    if notch is not None and not isinstance(notch, NotchSpec):
        raise ArgumentError(f"notch must be a mancal.loop.notch.NotchSpec, got {type(notch).__name__}")
    if notch is not None and controller is None:
        raise ArgumentError("a notch is added to an output-feedback controller: give controller (a controller "
                            "file), not a state-feedback gain")
    w = _speeds(speeds)
    A_ref, A1, w0 = spin_matrices(system)
    margins: dict = {}
    if gain is not None:
        F = np.asarray(gain, dtype=float)
        for om in (w if A1 is not None else w[:1]):
            A = A_ref if A1 is None else A_ref + (om - w0) * A1
            if np.max(np.linalg.eigvals(A + system.B @ F).real) >= 0:
                raise NumericalError(f"the gain does not stabilize the loop at {om:.6g} rad/s: it has no "
                                     "synchronous steady state")
        X, I = _state_feedback(system, F, unbalance, runout, w, A_ref, A1, w0)
        loop = "state feedback"
    elif notch is not None:
        X, I, loop, margins = _notched_response(system, controller, notch, unbalance, runout, w, A_ref, A1, w0)
    else:
        X, I, loop = _controller_response(system, controller, unbalance, runout, w, A_ref, A1, w0)
    half = system.n // 2
    zs = X[:, :half]
    T = np.asarray(system.plant.sensor_to_bearing, dtype=float)
    zb = zs @ T.T
    nb, ns = zb.shape[1] // 2, half // 2
    amp_b = orbit_radius(zb[:, :nb], zb[:, nb:])
    amp_s = orbit_radius(zs[:, :ns], zs[:, ns:])
    c = float(system.plant.gap) if clearance is None else float(clearance)
    lim = float(system.plant.bias_current) if current_limit is None else float(current_limit)
    if not (math.isfinite(lim) and lim > 0):
        raise ArgumentError(f"current limit must be a positive current (A), got {current_limit!r}")
    zones = tuple(max((displacement_zone(a, c) for a in row), key=_ZONES.index) for row in amp_b)
    names = {"bearings": [str(v) for v in _plane_names(system, nb)],
             "sensors": [n.split("_", 1)[-1] for n in system.state_names[:ns]], "currents": list(system.input_names)}
    return SynchronousResponse(speeds=w, sensor=zs, bearing=zb, current=I, force=_bearing_forces(system, zb, I),
                               bearing_amplitude=amp_b, sensor_amplitude=amp_s, clearance=c, current_limit=lim,
                               zones=zones, speed_dependent=A1 is not None, loop=loop, names=names,
                               notch=None if notch is None else {"mode": notch.mode, "gain_1_s": notch.gain,
                                                                 "speed_rad_s": notch.speed,
                                                                 "coupling": notch.coupling, **margins})


def _notched_response(system, controller, notch, unbalance, runout, w, A_ref, A1, w0):
    """The loop with the notch: one controller (a fixed notch) or one per speed (scheduled)."""
    kw = {"mode": notch.mode, "gain": notch.gain, "coupling": notch.coupling}
    if notch.speed is not None:
        design = notch_controller(system, controller, notch.speed, **kw)
        X, I, loop = _controller_response(system, design.controller, unbalance, runout, w, A_ref, A1, w0)
        return X, I, f"{loop} with a {notch.mode} notch at {notch.speed:.6g} rad/s", _margins([design])
    X = np.empty((w.size, system.n), dtype=complex)
    I = np.empty((w.size, system.m), dtype=complex)
    designs = []
    for k, om in enumerate(w):
        designs.append(notch_controller(system, controller, om, **kw))
        Xk, Ik, loop = _controller_response(system, designs[-1].controller, unbalance, runout, w[k:k + 1], A_ref,
                                            A1, w0)
        X[k], I[k] = Xk[0], Ik[0]
    return X, I, f"{loop} with a {notch.mode} notch scheduled with the speed", _margins(designs)


def _margins(designs) -> dict:
    """The worst closed-loop margin of the notch designs and its speed; the gain at it."""
    k = int(np.argmin([d.margin for d in designs]))
    return {"worst_margin": designs[k].margin, "worst_margin_speed_rad_s": designs[k].speed,
            "gain_at_worst_1_s": designs[k].gain, "sampled": designs[k].Ts is not None}


def _plane_names(system: Any, nb: int) -> list[str]:
    if system.is_package:
        return [b.name for b in system.plant.package.bearings][:nb] or ["rotor"]
    return ["a", "b"][:nb]
