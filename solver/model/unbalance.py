"""Rotor unbalance and sensor runout: the synchronous disturbances and how they enter the state.

A mass eccentricity ``e`` (m) of a rotor plane of mass ``m_k`` at phase ``phi`` (rad) spinning at
``Omega`` (rad/s) pulls the rotor with ``F = U Omega^2 [cos(Omega t + phi), sin(Omega t + phi)]``
on ``x``, ``y``, ``U = m_k e`` the unbalance (kg m). As a phasor (``x(t) = Re(X e^{j Omega t})``)
that is ``U Omega^2 e^{j phi} [1, -j]``: a forward-whirling force. The force enters the state by
the disturbance input ``B_d(l)`` of its axial plane ``l`` (:func:`disturbance_input`), so the
whole unbalance adds ``d(t) = Re(E e^{j Omega t})``, ``E = sum_k B_d(l_k) f_k(Omega)``, to
``x'`` (:func:`unbalance_forcing`). This is the one home of that forcing: the frequency
response (:mod:`mancal.analysis.unbalance`) takes its phasor ``E``, the time simulations
(:mod:`mancal.simulation`) its :class:`SynchronousForcing`, a sinusoid of the time or the
state of a two-state exosystem that the exact (matrix-exponential, Floquet) paths append.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.model.unbalance import Unbalance, unbalance_forcing
>>> s = mancal.load_system("prototype")
>>> d = unbalance_forcing(s, Unbalance((0.0,), (1e-5,), (0.0,)), 300.0)
>>> d.phasor.shape, bool(np.allclose(d.at(0.0), d.phasor.real))
((8,), True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.evaluate import magnetics

__all__ = ["Unbalance", "Runout", "service_speed", "bearing_planes", "disturbance_input", "SynchronousForcing",
           "unbalance_forcing", "resolve_forcing"]


def _finite(values: Any, name: str, *, nonnegative: bool = False) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or (nonnegative and np.any(arr < 0)):
        what = "finite non-negative" if nonnegative else "finite"
        raise ArgumentError(f"{name} must be a list of {what} numbers, got {values!r}")
    return arr


@dataclass(frozen=True)
class Unbalance:
    """Unbalances ``U_k = m_k e_k`` (kg m) at axial planes ``l_k`` (m from the centre of gravity),
    phases ``phi_k`` (rad).

    Examples
    --------
    >>> u = Unbalance(planes=(-0.1, 0.1), amounts=(1e-5, 1e-5), phases=(0.0, math.pi))   # a couple
    >>> np.round(u.forces(100.0), 6).tolist()      # phasors (x, y) per plane at 100 rad/s (N)
    [[(0.1+0j), -0.1j], [(-0.1+0j), 0.1j]]
    """

    planes: tuple[float, ...]
    amounts: tuple[float, ...]
    phases: tuple[float, ...]

    def __post_init__(self) -> None:
        planes = _finite(self.planes, "unbalance planes")
        amounts = _finite(self.amounts, "unbalance amounts (kg m)", nonnegative=True)
        phases = _finite(self.phases, "unbalance phases (rad)")
        if not planes.size == amounts.size == phases.size:
            raise ArgumentError(f"unbalance: {planes.size} planes, {amounts.size} amounts and {phases.size} phases; "
                                "give one of each per plane")
        for key, arr in (("planes", planes), ("amounts", amounts), ("phases", phases)):
            object.__setattr__(self, key, tuple(float(v) for v in arr))

    def forces(self, omega: float) -> np.ndarray:
        """Force phasors (k, 2) (N) on ``x``, ``y`` of each plane at spin ``omega`` (rad/s)."""
        amp = np.asarray(self.amounts) * omega**2 * np.exp(1j * np.asarray(self.phases))
        return amp[:, None] * np.array([1.0, -1j])


@dataclass(frozen=True)
class Runout:
    """Synchronous runout of amplitude ``amplitudes[k]`` (m) at phase ``phases[k]`` (rad) in sensor plane ``k``.

    The runout rotates with the rotor (an eccentric target): phasors ``rho e^{j psi} [1, -j]`` on
    the plane's ``x`` and ``y`` readings.

    Examples
    --------
    >>> np.round(Runout((1e-6,), (0.0,)).readings(), 9).tolist()   # (x, y) of one plane
    [(1e-06+0j), -1e-06j]
    """

    amplitudes: tuple[float, ...]
    phases: tuple[float, ...]

    def __post_init__(self) -> None:
        amp = _finite(self.amplitudes, "runout amplitudes (m)", nonnegative=True)
        ph = _finite(self.phases, "runout phases (rad)")
        if amp.size != ph.size:
            raise ArgumentError(f"runout: {amp.size} amplitudes and {ph.size} phases; give one of each per plane")
        object.__setattr__(self, "amplitudes", tuple(float(v) for v in amp))
        object.__setattr__(self, "phases", tuple(float(v) for v in ph))

    def readings(self) -> np.ndarray:
        """Phasors of the readings, ordered as the position states: all ``x`` by plane, then all ``y``."""
        c = np.asarray(self.amplitudes) * np.exp(1j * np.asarray(self.phases))
        return np.concatenate([c, -1j * c])


def service_speed(system: Any) -> float:
    """The rotor's own spin (rad/s): ``rotor.spin`` of a package, else the prototype's ``w_r``.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.

    Returns
    -------
    float
        The spin speed (rad/s).

    Raises
    ------
    ArgumentError
        The system states no spin (give the service speed explicitly).

    Examples
    --------
    >>> import mancal
    >>> round(service_speed(mancal.load_system("prototype")), 2)
    358.14
    """
    if system.is_package:
        if "rotor.spin" in system.plant.parameter_names:
            return float(system.parameters["rotor.spin"])
    elif system.is_physical:
        return float(system.parameters.w_r)
    raise ArgumentError(f"system {system.name!r} states no spin speed: give the service speed (--speed)")


def bearing_planes(system: Any) -> tuple[float, ...]:
    """Axial positions (m from the centre of gravity) of the bearings, in the order of ``sensor_to_bearing``.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.

    Returns
    -------
    tuple of float
        One position (m) per bearing.

    Raises
    ------
    ArgumentError
        The system states no bearing positions (a matrix system, or a package without them).

    Examples
    --------
    >>> import mancal
    >>> bearing_planes(mancal.load_system("prototype"))
    (-0.0689, 0.0828)
    """
    if system.is_package:
        pkg = system.plant.package
        names = [f"{b.name}.position" for b in pkg.bearings]
        if all(n in pkg.parameter_names for n in names):
            return tuple(float(system.parameters[n]) for n in names)
        if system.n == 4:
            return (0.0,)
    elif system.is_physical:
        return (float(system.parameters.a), float(system.parameters.b))
    raise ArgumentError(f"system {system.name!r} states no bearing positions")


def disturbance_input(system: Any, plane: float) -> np.ndarray:
    """``B_d`` (n, 2): how a radial force ``(f_x, f_y)`` (N) at axial ``plane`` (m) enters ``x'``.

    A machine package's generated ``disturbance_input(p, l)``. The prototype's generated code
    predates it: there a force at ``l`` is replaced by its statically equivalent pair at the two
    bearings, ``f (b - l)/(b - a)`` at ``a`` and ``f (l - a)/(b - a)`` at ``b`` (the same
    generalized force ``T(l)' f`` on a rigid body, ``T`` affine in the height), and the bearing
    forces' input matrix is ``B / k_i`` (the averaged ``B`` of unit current gain).

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype.
    plane : float
        Axial position of the force (m from the centre of gravity).

    Returns
    -------
    ndarray, shape (n, 2)
        ``x' = ... + B_d [f_x, f_y]`` (state-derivative units per N).

    Raises
    ------
    ArgumentError
        A system given by its matrices, or a package derived before the function existed.

    Examples
    --------
    >>> import mancal
    >>> Bd = disturbance_input(mancal.load_system("prototype"), 0.0)
    >>> Bd.shape, round(float(Bd[4, 0] + Bd[5, 0]) * 4.91, 6)     # a force at the centre: 2/m on x_c + x_d
    ((8, 2), 2.0)
    """
    plane = float(plane)
    if not math.isfinite(plane):
        raise ArgumentError(f"unbalance plane must be a finite axial position (m), got {plane!r}")
    if system.is_package:
        try:
            # a loaded package's LoadedPlant: B_d depends on no state, its absolute-coordinate base has it
            plant = getattr(system.plant, "base", system.plant)
            return plant.call("disturbance_input", plant.packed, plane)
        except ArgumentError:
            raise ArgumentError(f"model package {system.name!r} has no disturbance_input(p, l): derive it again "
                                "with this mancal (mancal derive --topology FILE --out DIR)") from None
    if not system.is_physical:
        raise ArgumentError(f"system {system.name!r} is given by its matrices: no rotor for an unbalance")
    a, b = bearing_planes(system)
    wa, wb = (b - plane) / (b - a), (plane - a) / (b - a)
    # inputs [a.u_x, b.u_x, a.u_y, b.u_y]: x force to the two x inputs, y force to the two y inputs
    W = np.array([[wa, 0.0], [wb, 0.0], [0.0, wa], [0.0, wb]])
    return np.asarray(system.B, dtype=float) @ W / magnetics(system.parameters).k_i


@dataclass(frozen=True, eq=False)
class SynchronousForcing:
    """A synchronous forcing ``d(t) = Re(E e^{j Omega t})`` of the state derivative at a constant speed.

    Attributes
    ----------
    phasor : ndarray (complex), shape (n,)
        ``E`` (state-derivative units: m/s^2 on the velocity states for a force).
    omega : float
        Spin speed ``Omega`` (rad/s).

    Notes
    -----
    ``d(t) = G w(t)`` with ``G = [Re E, -Im E]`` (n, 2) and ``w = [cos Omega t, sin Omega t]``,
    the state of ``w' = W w``, ``W = [[0, -Omega], [Omega, 0]]``, ``w(0) = [1, 0]``: appended to a
    linear (or periodic) closed loop it keeps the exact paths exact.

    Examples
    --------
    >>> import numpy as np
    >>> f = SynchronousForcing(np.array([0.0, 1.0 - 1.0j]), 100.0)
    >>> np.round(f.at(0.0), 6).tolist(), f.exosystem().tolist()
    ([0.0, 1.0], [[0.0, -100.0], [100.0, 0.0]])
    """

    phasor: np.ndarray = field(repr=False)
    omega: float

    def __post_init__(self) -> None:
        E = np.asarray(self.phasor, dtype=complex).reshape(-1)
        om = float(self.omega)
        if not np.all(np.isfinite(E)) or not (math.isfinite(om) and om > 0):
            raise ArgumentError(f"a synchronous forcing needs a finite phasor and a positive speed (rad/s), "
                                f"got speed {self.omega!r}")
        object.__setattr__(self, "phasor", E)
        object.__setattr__(self, "omega", om)

    @property
    def n(self) -> int:
        """Number of states it acts on."""
        return int(self.phasor.size)

    def at(self, t: Any) -> np.ndarray:
        """``d(t)`` (real): shape (n,) for a scalar ``t``, (N, n) for ``N`` times.

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Times (s).

        Returns
        -------
        ndarray
            The forcing of the state derivative at each time.

        Examples
        --------
        >>> import numpy as np
        >>> SynchronousForcing(np.array([1.0j]), np.pi).at([0.0, 0.5]).round(12).tolist()
        [[0.0], [-1.0]]
        """
        t = np.asarray(t, dtype=float)
        return (np.multiply.outer(np.exp(1j * self.omega * t), self.phasor)).real

    def input_matrix(self) -> np.ndarray:
        """``G = [Re E, -Im E]`` (n, 2): ``d = G [cos Omega t, sin Omega t]``.

        Returns
        -------
        ndarray, shape (n, 2)
            The exosystem's input to the state derivative.

        Examples
        --------
        >>> SynchronousForcing([2.0 + 3.0j], 1.0).input_matrix().tolist()
        [[2.0, -3.0]]
        """
        return np.column_stack([self.phasor.real, -self.phasor.imag])

    def exosystem(self) -> np.ndarray:
        """``W`` (2, 2) of ``w' = W w``, ``w = [cos Omega t, sin Omega t]``.

        Returns
        -------
        ndarray, shape (2, 2)
            The rotation generator at ``Omega``.

        Examples
        --------
        >>> SynchronousForcing([1.0], 2.0).exosystem().tolist()
        [[0.0, -2.0], [2.0, 0.0]]
        """
        return np.array([[0.0, -self.omega], [self.omega, 0.0]])

    def augment(self, A: np.ndarray) -> np.ndarray:
        """``[[A, G], [0, W]]`` (N + 2, N + 2): a linear system ``x' = A x`` driven by this forcing,
        on ``[x; w]``; ``G`` (:meth:`input_matrix`, n rows) enters the first ``n`` of its ``N``
        states (the mechanical ones of a loop whose state continues with amplifiers and sensors).

        Parameters
        ----------
        A : array_like, shape (N, N)
            The system matrix, ``N >= n``.

        Returns
        -------
        ndarray, shape (N + 2, N + 2)

        Examples
        --------
        >>> SynchronousForcing([1.0], 2.0).augment(np.diag([-1.0, -2.0, -3.0])).tolist()[0]
        [-1.0, 0.0, 0.0, 1.0, -0.0]
        """
        A = np.asarray(A, dtype=float)
        N, G = A.shape[0], self.input_matrix()
        M = np.zeros((N + 2, N + 2))
        M[:N, :N], M[:G.shape[0], N:], M[N:, N:] = A, G, self.exosystem()
        return M

    def exo_state(self, t: float = 0.0) -> np.ndarray:
        """``w(t) = [cos Omega t, sin Omega t]`` (2,).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        ndarray, shape (2,)
            The exosystem's state at ``t``.

        Examples
        --------
        >>> SynchronousForcing([1.0], 1.0).exo_state(0.0).tolist()
        [1.0, 0.0]
        """
        return np.array([math.cos(self.omega * t), math.sin(self.omega * t)])


def unbalance_forcing(system: Any, unbalance: Unbalance, omega: float) -> SynchronousForcing:
    """The forcing ``Re(E e^{j Omega t})``, ``E = sum_k B_d(l_k) f_k(Omega)``, of ``unbalance`` at ``omega``.

    Parameters
    ----------
    system : mancal.System
        A machine package or the prototype (its disturbance input).
    unbalance : Unbalance
        Planes (m), amounts (kg m), phases (rad).
    omega : float
        Spin speed (rad/s), positive.

    Returns
    -------
    SynchronousForcing
        ``E`` (n,) complex and the speed.

    Raises
    ------
    ArgumentError
        Not an :class:`Unbalance`, a speed that is not positive, or a system without a rotor.

    Examples
    --------
    >>> import mancal
    >>> s = mancal.load_system("prototype")
    >>> f = unbalance_forcing(s, Unbalance((0.0,), (1e-5,), (0.0,)), 100.0)
    >>> round(float(f.phasor[4].real + f.phasor[5].real) * 4.91, 6)   # 2 U Omega^2 / m on x_c + x_d, times m
    0.2
    """
    if not isinstance(unbalance, Unbalance):
        raise ArgumentError(f"unbalance must be an Unbalance, got {type(unbalance).__name__}")
    om = float(omega)
    if not (math.isfinite(om) and om > 0):
        raise ArgumentError(f"the unbalance speed must be a positive spin speed (rad/s), got {omega!r}")
    f = unbalance.forces(om)
    E = sum((disturbance_input(system, l) @ fk for l, fk in zip(unbalance.planes, f)),
            np.zeros(system.n, dtype=complex))
    return SynchronousForcing(E, om)


def resolve_forcing(system: Any, unbalance: Any, speed: float | None = None) -> SynchronousForcing | None:
    """What a time simulation adds to ``x'``: ``None``, a :class:`SynchronousForcing` as given, or that of an unbalance.

    Parameters
    ----------
    system : mancal.System
        The plant (its disturbance input; ``n`` states).
    unbalance : Unbalance, SynchronousForcing or None
        The unbalance (at ``speed``), a forcing already built (``speed`` must then be ``None``),
        or nothing.
    speed : float, optional
        Spin speed (rad/s) of an :class:`Unbalance`; default :func:`service_speed`. The
        system's own gyroscopic terms are not changed by it (set ``rotor.spin`` of a package).

    Returns
    -------
    SynchronousForcing or None
        The forcing (``n`` states), or ``None`` without an unbalance.

    Raises
    ------
    ArgumentError
        Not one of those types, a forcing of the wrong size, a speed with a forcing or without
        an unbalance, or a speed that is not positive.

    Examples
    --------
    >>> import mancal
    >>> s = mancal.load_system("prototype")
    >>> resolve_forcing(s, None) is None, round(resolve_forcing(s, Unbalance((0.0,), (1e-5,), (0.0,))).omega, 2)
    (True, 358.14)
    """
    if unbalance is None:
        if speed is not None:
            raise ArgumentError("a speed was given without an unbalance")
        return None
    if isinstance(unbalance, SynchronousForcing):
        if speed is not None:
            raise ArgumentError("a SynchronousForcing carries its speed: give no speed with it")
        if unbalance.n != system.n:
            raise ArgumentError(f"the synchronous forcing acts on {unbalance.n} states, the system has {system.n}")
        return unbalance
    if not isinstance(unbalance, Unbalance):
        raise ArgumentError(f"unbalance must be an Unbalance or a SynchronousForcing, got {type(unbalance).__name__}")
    return unbalance_forcing(system, unbalance, service_speed(system) if speed is None else speed)
