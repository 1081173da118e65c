"""The coil equation of a model package's bearings: voltage-driven coils, ``v = R i + d psi/dt``.

A coil's voltage is its resistive drop plus the rate of its flux linkage,

    v = R i + d psi/dt = R i + L(q, i) di/dt + (d psi/dq) q',

with ``psi(q, i)`` the package's generated ``flux_linkage_<b>`` (the turns times the flux of the
bearing's reluctance network, from the nodal solution of the force) and ``L = d psi/d i``,
``d psi/dq`` the two blocks of its generated Jacobian ``flux_linkage_jacobian_<b>``. Nothing
here is written by hand: at the centre ``L`` is ``inductance_<b>``, and the motional block is
the transposed current-force map ``(df/di)'`` (the co-energy's mixed second derivatives: the
tests check both on the generated code).

:class:`BearingCoils` holds one bearing's coils at a parameter set: the voltages from
``(q, q', i, i')``, the current rates from a voltage, and the per-input-channel linear figures
(:class:`CoilChannel`: inductance, resistance, back-EMF gain, at the centre or at an operating
point) that a loop's amplifier model needs. :class:`PlantCoils` is what ``plant.coils`` answers
for a model package of DC coils; :func:`require_coils` names what is missing otherwise.
:class:`WindingCoils` is the same for windings fed through a magnetizing circuit (the thesis's
prototype, :func:`winding_coils`): their time-periodic flux linkage ``psi(q, u, t)``, the
winding voltage, and the figures of the current amplitude ``u`` over the ripple period.
:class:`CurrentLoop` is the PI current loop of a voltage amplifier, ``v = sat(Kp e + Ki int e,
+-V_bus)``, its gains from a bandwidth and the bandwidth of given gains.

Examples
--------
>>> import numpy as np
>>> loop = CurrentLoop.for_bandwidth(0.058, 0.6, 2 * np.pi * 500.0, v_bus=150.0)
>>> print(f"Kp = {loop.kp:.1f} V/A, Ki = {loop.ki:.1f} V/(A s), "
...       f"bandwidth {loop.bandwidth(0.058, 0.6) / (2 * np.pi):.1f} Hz")
Kp = 182.2 V/A, Ki = 1885.0 V/(A s), bandwidth 500.0 Hz
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.model.package_loader import COIL_FUNCTIONS, ModelPackage

__all__ = ["CoilChannel", "BearingCoils", "WindingCoils", "PlantCoils", "CurrentLoop", "plant_coils", "winding_coils",
           "require_coils"]


@dataclass(frozen=True)
class CoilChannel:
    """The linear figures of one input channel's coils, per coil and per unit control coefficient.

    A channel ``u_j`` drives its bearing's coils ``i = i_b + c u_j`` (``c`` the control column).
    Each coil ``k`` of the channel has its own amplifier; its voltage is

        v_k = R_k i_k + c_k (inductance u_j' + back_emf . q') + (coupling terms),

    so the figures are the projections ``c' X c / c' c`` of the coil equation's matrices on
    ``c``: exact for a channel of identical coils whose inductance column ``L c`` is parallel to
    ``c`` (``coupling = 0``, the 8-pole bearing at the centre).

    Attributes
    ----------
    input : str
        The plant input (``a.u_x``).
    bearing : str
    coils : tuple of str
        The bearing's coils with a non-zero coefficient in ``c``.
    control : ndarray, shape (n_coils,)
        ``c`` over all the bearing's coils (A per unit input).
    inductance : float
        ``c' L c / c' c`` (H).
    resistance : float
        ``c' diag(R) c / c' c`` (ohm).
    back_emf : ndarray, shape (2,)
        ``c' (d psi/dq) / c' c`` (V s/m = N/A): by reciprocity the channel's current-gain column
        over ``c' c``.
    bias_voltage : float
        ``max_k R_k |i_k|`` over the channel's coils at the operating point (V): the part of the
        bus a coil's resistance takes before any control.
    coupling : float
        ``|L c - inductance c| / |L c|``: how far ``L c`` is from parallel to ``c``
        (mutual inductance with other channels' coils).
    """

    input: str
    bearing: str
    coils: tuple[str, ...]
    control: np.ndarray = field(repr=False)
    inductance: float
    resistance: float
    back_emf: np.ndarray
    bias_voltage: float
    coupling: float

    @property
    def time_constant(self) -> float:
        """``L / R`` (s): the coil's electrical time constant."""
        return self.inductance / self.resistance

    @property
    def corner(self) -> float:
        """``R / L`` (rad/s): the coil's electrical pole, the bandwidth of a bare voltage-driven coil."""
        return self.resistance / self.inductance

    def slew_rate(self, v_bus: float) -> float:
        """Largest ``|u_j'|`` (A/s) a bus of ``v_bus`` (V) drives: ``(v_bus - bias_voltage) / inductance``.

        Raises
        ------
        ArgumentError
            ``v_bus`` does not exceed :attr:`bias_voltage` (the bus cannot even hold the bias).
        """
        v_bus = float(v_bus)
        if not v_bus > self.bias_voltage:
            raise ArgumentError(f"v_bus = {v_bus:g} V does not exceed the {self.bias_voltage:.4g} V that "
                                f"{self.input}'s coil resistance takes at its current")
        return (v_bus - self.bias_voltage) / self.inductance

    def voltage_bandwidth(self, v_bus: float, amplitude: float) -> float:
        """Highest frequency (rad/s) of a sinusoidal ``u_j`` of ``amplitude`` (A) the bus drives.

        The coil needs ``|R + j w L| amplitude`` on top of :attr:`bias_voltage`; the bus
        ``v_bus`` (V) allows ``w = sqrt(((v_bus - bias_voltage) / amplitude)^2 - R^2) / L``,
        the large-signal limit a current loop's small-signal bandwidth cannot pass.

        Raises
        ------
        ArgumentError
            A non-positive amplitude, or a bus that cannot hold ``R amplitude`` beside the bias.
        """
        headroom = float(v_bus) - self.bias_voltage
        if not amplitude > 0:
            raise ArgumentError(f"the amplitude must be positive, got {amplitude!r} A")
        if not headroom > self.resistance * amplitude:
            raise ArgumentError(f"v_bus = {v_bus:g} V cannot hold {amplitude:g} A in {self.input}'s coils "
                                f"({self.resistance:.4g} ohm, {self.bias_voltage:.4g} V taken by the bias)")
        return math.sqrt((headroom / amplitude) ** 2 - self.resistance ** 2) / self.inductance


@dataclass(frozen=True, eq=False)
class BearingCoils:
    """One bearing's coils at a parameter set: the coil equation ``v = R i + L(q, i) i' + (d psi/dq) q'``.

    Attributes
    ----------
    name : str
        The bearing.
    coils : tuple of str
    inputs : tuple of str
        The plant inputs that drive the coils.
    bias : ndarray, shape (n_coils,)
        Bias currents (A).
    control : ndarray, shape (n_coils, len(inputs))
        ``i = bias + control @ u_b``.
    resistance : ndarray, shape (n_coils,)
        Each coil's resistance (ohm).
    flux_function, jacobian_function : callable
        ``(q, i) -> psi`` (..., n_coils) and ``(q, i) -> J`` (..., n_coils, 2 + n_coils): the
        package's generated functions with ``p`` bound.
    """

    name: str
    coils: tuple[str, ...]
    inputs: tuple[str, ...]
    bias: np.ndarray = field(repr=False)
    control: np.ndarray = field(repr=False)
    resistance: np.ndarray = field(repr=False)
    flux_function: Callable[[Any, Any], np.ndarray] = field(repr=False)
    jacobian_function: Callable[[Any, Any], np.ndarray] = field(repr=False)

    def currents(self, u: Any = None) -> np.ndarray:
        """Coil currents ``bias + control @ u`` (A) at the bearing's inputs ``u`` (..., m_b); bias at ``None``."""
        if u is None:
            return self.bias.copy()
        return self.bias + np.asarray(u, dtype=float) @ self.control.T

    def flux_linkage(self, q: Any, i: Any) -> np.ndarray:
        """``psi(q, i)`` (..., n_coils) in Wb-turns (V s), at displacements ``q`` (..., 2) m and currents ``i`` (A)."""
        return np.asarray(self.flux_function(q, i), dtype=float)

    def jacobian(self, q: Any, i: Any) -> np.ndarray:
        """``[d psi/dq | d psi/d i]`` (..., n_coils, 2 + n_coils): V s/m and H."""
        return np.asarray(self.jacobian_function(q, i), dtype=float)

    def inductance(self, q: Any = None, i: Any = None) -> np.ndarray:
        """``L(q, i) = d psi/d i`` (..., n_coils, n_coils) in H; at the centre and bias by default."""
        q = np.zeros(2) if q is None else q
        return self.jacobian(q, self.bias if i is None else i)[..., 2:]

    def motional(self, q: Any = None, i: Any = None) -> np.ndarray:
        """``d psi/dq`` (..., n_coils, 2) in V s/m: the back-EMF per unit rotor velocity."""
        q = np.zeros(2) if q is None else q
        return self.jacobian(q, self.bias if i is None else i)[..., :2]

    def voltage(self, q: Any, dq: Any, i: Any, di: Any) -> np.ndarray:
        """Coil voltages ``R i + L(q, i) i' + (d psi/dq) q'`` (..., n_coils) in V.

        Parameters
        ----------
        q, dq : array_like, shape (..., 2)
            Rotor displacement (m) and velocity (m/s) at the bearing.
        i, di : array_like, shape (..., n_coils)
            Coil currents (A) and their rates (A/s).

        Returns
        -------
        ndarray, shape (..., n_coils)
        """
        J = self.jacobian(q, i)
        i, di, dq = (np.asarray(v, dtype=float) for v in (i, di, dq))
        return (self.resistance * i + np.einsum("...kc,...c->...k", J[..., 2:], di)
                + np.einsum("...kr,...r->...k", J[..., :2], dq))

    def current_rate(self, q: Any, dq: Any, i: Any, v: Any) -> np.ndarray:
        """Current rates ``i' = L(q, i)^-1 (v - R i - (d psi/dq) q')`` (..., n_coils) in A/s.

        Parameters
        ----------
        q, dq : array_like, shape (..., 2)
            Rotor displacement (m) and velocity (m/s) at the bearing.
        i, v : array_like, shape (..., n_coils)
            Coil currents (A) and voltages (V).

        Returns
        -------
        ndarray, shape (..., n_coils)

        Raises
        ------
        NumericalError
            ``L(q, i)`` is singular (a coil that links no flux).
        """
        J = self.jacobian(q, i)
        i, v, dq = (np.asarray(x, dtype=float) for x in (i, v, dq))
        rhs = v - self.resistance * i - np.einsum("...kr,...r->...k", J[..., :2], dq)
        try:
            return np.linalg.solve(J[..., 2:], rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise NumericalError(f"bearing {self.name}: the coil inductance matrix is singular at this "
                                 "displacement and current") from None

    def channel(self, j: int, q: Any = None, u: Any = None, input_name: str | None = None) -> CoilChannel:
        """The :class:`CoilChannel` figures of the bearing's input ``j`` at ``q`` (m) and inputs ``u`` (A).

        Parameters
        ----------
        j : int
            Position of the input in :attr:`inputs`.
        q : array_like, shape (2,), optional
            Rotor displacement at the bearing (default the centre).
        u : array_like, shape (len(inputs),), optional
            The bearing's inputs (default 0: the coils at bias).
        input_name : str, optional
            The name the figures carry (default ``inputs[j]``).

        Returns
        -------
        CoilChannel

        Raises
        ------
        ArgumentError
            ``j`` is not an input position, or the input drives no coil.
        """
        if not 0 <= j < len(self.inputs):
            raise ArgumentError(f"bearing {self.name} has inputs 0..{len(self.inputs) - 1}, not {j}")
        c = self.control[:, j]
        if not np.any(c):
            raise ArgumentError(f"input {self.inputs[j]} drives no coil of bearing {self.name}")
        q = np.zeros(2) if q is None else np.asarray(q, dtype=float)
        i = self.currents(u)
        J = self.jacobian(q, i)
        L, Psi_q = J[:, 2:], J[:, :2]
        cc = float(c @ c)
        Lc = L @ c
        ind = float(c @ Lc) / cc
        used = c != 0
        return CoilChannel(
            input=input_name or self.inputs[j], bearing=self.name,
            coils=tuple(n for n, k in zip(self.coils, used) if k), control=c.copy(), inductance=ind,
            resistance=float(c @ (self.resistance * c)) / cc, back_emf=(c @ Psi_q) / cc,
            bias_voltage=float(np.max(np.abs(self.resistance[used] * i[used]))),
            coupling=float(np.linalg.norm(Lc - ind * c) / np.linalg.norm(Lc)))


def _first_harmonic(values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """``(2/N) sum_k x_k e^{-j phase_k}`` over N samples of one period (axis 0): the complex amplitude
    of the fundamental, exact for a sinusoid sampled at N >= 3 equally spaced points."""
    w = np.exp(-1j * phase).reshape((-1,) + (1,) * (values.ndim - 1))
    return 2.0 * np.mean(values * w, axis=0)


@dataclass(frozen=True, eq=False)
class WindingCoils:
    """One bearing's windings fed through the magnetizing circuit: ``v = R i_e + d psi(q, u, t)/dt``.

    Each winding carries the stator current ``i_e = (bias + control @ u) wave(w t)`` (``wave`` its
    phase's sin or cos); the network sees the magnetizing current ``alpha i_e`` shifted by
    ``beta``, so the winding's flux linkage ``psi(q, u, t)`` is the package's time-periodic
    ``winding_flux_linkage_<b>`` (period ``2 pi / w``) and its voltage

        v = R i_e + (d psi/dq) q' + (d psi/du) u' + d psi/dt.

    The control input ``u`` is the amplitude of the winding's current, not a current of its own:
    :meth:`channel` gives the figures of that amplitude (the envelope), the fundamental of the
    ripple-period terms (see its docstring).

    Attributes
    ----------
    name : str
    coils : tuple of str
    inputs : tuple of str
    bias : ndarray, shape (n_coils,)
        Bias amplitudes of the winding currents (A).
    control : ndarray, shape (n_coils, len(inputs))
    resistance : ndarray, shape (n_coils,)
        Winding resistances (ohm).
    cosine : ndarray of bool, shape (n_coils,)
        The windings whose current is ``cos(w t)``-shaped (the others ``sin``).
    omega : float
        ``w`` (rad/s).
    flux_function, jacobian_function : callable
        ``(q, u, t) -> psi`` (..., n_coils) and ``(q, u, t) -> (J, dpsi_dt)``, ``J`` (..., n_coils,
        2 + len(inputs)) and ``dpsi_dt`` (..., n_coils): the package's functions with ``p`` bound.
    """

    name: str
    coils: tuple[str, ...]
    inputs: tuple[str, ...]
    bias: np.ndarray = field(repr=False)
    control: np.ndarray = field(repr=False)
    resistance: np.ndarray = field(repr=False)
    cosine: np.ndarray = field(repr=False)
    omega: float
    flux_function: Callable[[Any, Any, Any], np.ndarray] = field(repr=False)
    jacobian_function: Callable[[Any, Any, Any], Any] = field(repr=False)

    def currents(self, u: Any, t: Any) -> np.ndarray:
        """Winding currents ``(bias + control @ u) wave(w t)`` (A), shape (..., n_coils), at inputs
        ``u`` (..., m_b) A and times ``t`` (...) s."""
        amp = self.bias + np.asarray(u, dtype=float) @ self.control.T
        th = self.omega * np.asarray(t, dtype=float)[..., None]
        return amp * np.where(self.cosine, np.cos(th), np.sin(th))

    def flux_linkage(self, q: Any, u: Any, t: Any) -> np.ndarray:
        """``psi(q, u, t)`` (..., n_coils) in Wb-turns (V s)."""
        return np.asarray(self.flux_function(q, u, t), dtype=float)

    def voltage(self, q: Any, dq: Any, u: Any, du: Any, t: Any) -> np.ndarray:
        """Winding voltages ``R i_e + (d psi/dq) q' + (d psi/du) u' + d psi/dt`` (..., n_coils) in V.

        Parameters
        ----------
        q, dq : array_like, shape (..., 2)
            Rotor displacement (m) and velocity (m/s) at the bearing.
        u, du : array_like, shape (..., len(inputs))
            Control inputs (A) and their rates (A/s).
        t : float or array_like, shape (...)
            Time (s).

        Returns
        -------
        ndarray, shape (..., n_coils)
        """
        J, dt = (np.asarray(a, dtype=float) for a in self.jacobian_function(q, u, t))
        dq, du = np.asarray(dq, dtype=float), np.asarray(du, dtype=float)
        return (self.resistance * self.currents(u, t) + np.einsum("...kr,...r->...k", J[..., :2], dq)
                + np.einsum("...kr,...r->...k", J[..., 2:], du) + dt)

    def harmonics(self, q: Any = None, u: Any = None, samples: int = 16) -> tuple[np.ndarray, np.ndarray]:
        """The fundamentals over one period ``2 pi / w`` at fixed ``q`` (2,) m and ``u`` (m_b,) A.

        Returns
        -------
        J : ndarray, complex, shape (n_coils, 2 + len(inputs))
            Of ``[d psi/dq | d psi/du]`` (V s/m, H): exact, as the linear network's linkage is
            ``wave(w t + beta)`` times a function of ``q`` and ``u``.
        v : ndarray, complex, shape (n_coils,)
            Of the voltage at rest (``q' = u' = 0``): the carrier the currents alone ask for (V).
        """
        q = np.zeros(2) if q is None else np.asarray(q, dtype=float)
        u = np.zeros(len(self.inputs)) if u is None else np.asarray(u, dtype=float)
        t = np.arange(samples) * (2.0 * math.pi / self.omega / samples)
        Q, U = np.broadcast_to(q, (samples, 2)), np.broadcast_to(u, (samples, len(u)))
        J, dt = (np.asarray(a, dtype=float) for a in self.jacobian_function(Q, U, t))
        v = self.resistance * self.currents(U, t) + dt
        return _first_harmonic(J, self.omega * t), _first_harmonic(v, self.omega * t)

    def channel(self, j: int, q: Any = None, u: Any = None, input_name: str | None = None) -> CoilChannel:
        """The :class:`CoilChannel` figures of the amplitude ``u_j`` at ``q`` (2,) m and inputs ``u`` (A).

        Averaged over the ripple period: with ``a`` the fundamental of ``d psi/du_j`` (complex),
        ``inductance = |c' a| / c' c`` (the amplitude of the incremental inductance the envelope
        ``u_j`` sees), ``back_emf`` the fundamental of ``c' d psi/dq / c' c`` in phase with
        ``c' a`` (the two are in phase at the centre), ``resistance = c' diag(R) c / c' c`` and
        ``bias_voltage`` the largest amplitude of the carrier voltage of the channel's windings
        at rest (``|R + j w alpha e^{j beta} L| I`` at the centre): the share of the bus the
        currents take before any control. The carrier's own part of a change of ``u_j``
        (``j w alpha e^{j beta} L c u_j``) is not in these figures (docs/reference/coils.rst).

        Raises
        ------
        ArgumentError
            ``j`` is not an input position, or the input drives no winding.
        """
        if not 0 <= j < len(self.inputs):
            raise ArgumentError(f"bearing {self.name} has inputs 0..{len(self.inputs) - 1}, not {j}")
        c = self.control[:, j]
        if not np.any(c):
            raise ArgumentError(f"input {self.inputs[j]} drives no winding of bearing {self.name}")
        hJ, hv = self.harmonics(q, u)
        a = hJ[:, 2 + j]
        cc = float(c @ c)
        ca = complex(c @ a)
        rot = np.exp(-1j * np.angle(ca))
        used = c != 0
        return CoilChannel(
            input=input_name or self.inputs[j], bearing=self.name,
            coils=tuple(n for n, k in zip(self.coils, used) if k), control=c.copy(), inductance=abs(ca) / cc,
            resistance=float(c @ (self.resistance * c)) / cc, back_emf=np.real((c @ hJ[:, :2]) * rot) / cc,
            bias_voltage=float(np.max(np.abs(hv[used]))),
            coupling=float(np.linalg.norm(a - ca / cc * c) / np.linalg.norm(a)))


@dataclass(frozen=True, eq=False)
class PlantCoils:
    """The coils of a model package's bearings at a parameter set (what ``plant.coils`` answers).

    Attributes
    ----------
    bearings : tuple of BearingCoils or WindingCoils
    input_names : tuple of str
        The plant's inputs, in order.
    operating_input : ndarray, shape (m,), or None
        The inputs (A) the channels' figures are taken at by default: a loaded plant's operating
        input ``u_op``; ``None`` for the bias alone.

    Examples
    --------
    >>> import mancal                                              # doctest: +SKIP
    >>> coils = mancal.load_system("my_bearing").plant.coils      # doctest: +SKIP
    >>> ch = coils.channel("a.u_x")                               # doctest: +SKIP
    >>> round(ch.inductance * 1e3, 1), ch.resistance               # doctest: +SKIP
    (57.9, 0.6)
    """

    bearings: tuple[BearingCoils | WindingCoils, ...]
    input_names: tuple[str, ...]
    operating_input: np.ndarray | None = None

    def bearing(self, name: str) -> BearingCoils | WindingCoils:
        """The bearing called ``name``.

        Raises
        ------
        ArgumentError
            No bearing of that name (the message lists them).
        """
        for b in self.bearings:
            if b.name == name:
                return b
        raise ArgumentError(f"no bearing {name!r}; the bearings: {', '.join(b.name for b in self.bearings)}")

    def channel(self, input: str | int, q: Any = None, u: Any = None) -> CoilChannel:
        """The :class:`CoilChannel` of a plant input (name or index), at the bearing displacement
        ``q`` (2,) m and the plant inputs ``u`` (m,) A (defaults: the centre, and
        :attr:`operating_input`, which is the bias alone unless the plant is loaded).

        Raises
        ------
        ArgumentError
            Not an input of the plant.
        """
        name = self.input_names[input] if isinstance(input, int) and 0 <= input < len(self.input_names) else input
        if u is None:
            u = self.operating_input
        for b in self.bearings:
            if name in b.inputs:
                ub = None
                if u is not None:
                    u = np.asarray(u, dtype=float)
                    ub = np.array([u[self.input_names.index(n)] for n in b.inputs])
                return b.channel(b.inputs.index(str(name)), q, ub, input_name=str(name))
        raise ArgumentError(f"{input!r} is not an input of the plant; its inputs: {', '.join(self.input_names)}")

    def channels(self) -> tuple[CoilChannel, ...]:
        """Every input's :class:`CoilChannel` at the centre and the operating input (the bias alone
        for an unloaded plant), in the order of the plant's inputs."""
        return tuple(self.channel(n) for n in self.input_names)


@dataclass(frozen=True)
class CurrentLoop:
    """A voltage amplifier's PI current loop: ``v = sat(kp e + ki int e, +-v_bus)``, ``e = i_ref - i``.

    Anti-windup by back-calculation: the integral state ``z`` (A s) obeys
    ``z' = e + (v - w) / (ki T_t)`` with ``w = kp e + ki z`` the unsaturated command and ``v``
    the applied one, so while the command saturates ``ki z`` is pulled back towards the limit
    with the tracking time ``T_t`` instead of winding up; unsaturated ``v = w`` and ``z' = e``.
    The law is continuous in the state (no switching of the integrator), which a simulation
    integrates without chattering at the limit.

    Attributes
    ----------
    kp : float
        Proportional gain (V/A).
    ki : float
        Integral gain (V/(A s)); 0 for a proportional loop.
    v_bus : float
        Bus voltage (V): the command saturates at ``+-v_bus``.
    tracking_time : float or None
        ``T_t`` (s); ``None``: the integral time ``kp / ki``. With the pole-cancelling gains of
        :meth:`for_bandwidth` the integrator then follows the resistive drop while the command
        saturates -- ``d(ki z)/dt = (R/L)(V - ki z)`` against ``d(R i)/dt = (R/L)(V - R i)``,
        from ``ki z = R i`` at rest -- so the loop leaves the limit on its first-order response,
        without the slow tail (time constant ``L/R``) that a wound-up or frozen integrator leaves.
    """

    kp: float
    ki: float
    v_bus: float
    tracking_time: float | None = None

    def __post_init__(self):
        for name in ("kp", "ki", "v_bus"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ArgumentError(f"CurrentLoop.{name} must be a finite number, got {value!r}")
        if self.kp <= 0 or self.ki < 0 or self.v_bus <= 0:
            raise ArgumentError(f"CurrentLoop needs kp > 0, ki >= 0 and v_bus > 0 (got kp = {self.kp:g} V/A, "
                                f"ki = {self.ki:g} V/(A s), v_bus = {self.v_bus:g} V)")
        tt = self.tracking_time
        if tt is not None and not (isinstance(tt, (int, float)) and math.isfinite(tt) and tt > 0):
            raise ArgumentError(f"CurrentLoop.tracking_time must be a positive number of seconds, got {tt!r}")

    @property
    def tracking(self) -> float:
        """The tracking time ``T_t`` in use (s); ``inf`` without integral action."""
        if self.ki == 0.0:
            return math.inf
        return self.tracking_time if self.tracking_time is not None else self.kp / self.ki

    @classmethod
    def for_bandwidth(cls, inductance: float, resistance: float, bandwidth: float, v_bus: float) -> "CurrentLoop":
        """The PI gains that cancel the coil's pole: ``kp = L w_b``, ``ki = R w_b``.

        With ``ki / kp = R / L`` the loop ``(kp s + ki) / (s (L s + R))`` is ``w_b / s`` and the
        closed loop the first-order ``w_b / (s + w_b)``: bandwidth ``w_b`` (rad/s) while the
        voltage does not saturate.

        Raises
        ------
        ArgumentError
            A non-positive inductance, resistance or bandwidth.
        """
        if not (inductance > 0 and resistance > 0 and bandwidth > 0):
            raise ArgumentError(f"CurrentLoop.for_bandwidth needs inductance, resistance and bandwidth > 0 "
                                f"(got {inductance!r} H, {resistance!r} ohm, {bandwidth!r} rad/s)")
        return cls(kp=float(inductance * bandwidth), ki=float(resistance * bandwidth), v_bus=float(v_bus))

    def bandwidth(self, inductance: float, resistance: float) -> float:
        """The unsaturated closed loop's -3 dB bandwidth (rad/s) on a coil ``1 / (L s + R)``.

        ``T = (kp s + ki) / (L s^2 + (R + kp) s + ki)``; ``|T(jw)|^2 = 1/2`` is the quadratic
        ``L^2 W^2 + ((R + kp)^2 - 2 ki L - 2 kp^2) W - ki^2 = 0`` in ``W = w^2``, whose positive
        root is the bandwidth (one positive root: the constant term is negative). Without
        integral action (``ki = 0``) the closed loop is ``kp / (L s + R + kp)``, whose -3 dB
        point is where ``|T|^2`` falls to half its DC value.
        """
        L, R, kp, ki = float(inductance), float(resistance), self.kp, self.ki
        if ki == 0.0:
            return (R + kp) / L
        b = (R + kp) ** 2 - 2.0 * ki * L - 2.0 * kp ** 2
        W = (-b + math.sqrt(b * b + 4.0 * L * L * ki * ki)) / (2.0 * L * L)
        return math.sqrt(W)

    def unsaturated(self, error: Any, integral: Any) -> np.ndarray:
        """``w = kp error + ki integral`` (V), elementwise: the command before the limit."""
        return self.kp * np.asarray(error, dtype=float) + self.ki * np.asarray(integral, dtype=float)

    def command(self, error: Any, integral: Any) -> np.ndarray:
        """``v = sat(kp error + ki integral, +-v_bus)`` (V), elementwise."""
        return np.clip(self.unsaturated(error, integral), -self.v_bus, self.v_bus)

    def integral_rate(self, error: Any, integral: Any) -> np.ndarray:
        """``z' = e + (v - w) / (ki T_t)`` (A), the back-calculated integrator; ``0`` when ``ki = 0``."""
        e = np.asarray(error, dtype=float)
        if self.ki == 0.0:
            return np.zeros_like(e)
        w = self.unsaturated(e, integral)
        return e + (np.clip(w, -self.v_bus, self.v_bus) - w) / (self.ki * self.tracking)


def _bound(fn: Callable[..., Any], p: np.ndarray) -> Callable[[Any, Any], np.ndarray]:
    return lambda q, i: fn(q, i, p)


def _bound_timed(fn: Callable[..., Any], p: np.ndarray) -> Callable[[Any, Any, Any], Any]:
    return lambda q, u, t: fn(q, u, t, p)


def plant_coils(package: ModelPackage, p: np.ndarray) -> PlantCoils | None:
    """The coils of ``package`` at the packed parameters ``p``, or ``None`` without a coil equation.

    ``None`` for a package with no bearings, a time-periodic one (its windings are fed through
    the magnetizing circuit and it carries no winding resistance: :func:`winding_coils` builds
    their equation given one, as the prototype's plant does) or one written before the coil
    equation (no ``flux_linkage`` functions).

    Parameters
    ----------
    package : ModelPackage
        The loaded model package.
    p : ndarray, shape (k,)
        Its packed parameters (SI units, in the manifest's order).

    Returns
    -------
    PlantCoils or None
        Every bearing's coils (resistance in ohm, flux linkage in Wb) and current law.

    Raises
    ------
    ParameterError
        A bearing lists the coil functions but no coil resistances or no current law.

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> pkg = mancal.load_system(write_test_package(tempfile.mkdtemp())).parameters.package
    >>> plant_coils(pkg, pkg.pack()) is None          # the prototype's package: no winding resistance
    True
    """
    if package.time_periodic or not package.bearings:
        return None
    if not all(all(role in b.functions for role in COIL_FUNCTIONS) for b in package.bearings):
        return None
    out = []
    for b in package.bearings:
        if b.resistance is None or b.bias is None or b.control is None:
            raise ParameterError(f"model package {package.name!r}: bearing {b.name} has flux_linkage functions but "
                                 "no coil resistances or current law (coils[*].resistance_parameter, bias_parameter)")
        value = lambda names: np.array([p[package.index(n)] for n in names], dtype=float)  # noqa: E731
        out.append(BearingCoils(
            name=b.name, coils=b.coils, inputs=b.inputs, bias=value(b.bias), control=np.array(b.control, dtype=float),
            resistance=value(b.resistance),
            flux_function=_bound(package.function(b.functions["flux_linkage"]), p),
            jacobian_function=_bound(package.function(b.functions["flux_linkage_jacobian"]), p)))
    return PlantCoils(bearings=tuple(out), input_names=package.input_names)


def winding_coils(manifest: Mapping[str, Any], functions: Callable[[str], Callable[..., Any]], p: np.ndarray,
                  resistance: float) -> PlantCoils:
    """The windings of a magnetizing-circuit package's bearings (:class:`WindingCoils`) at ``p``.

    Parameters
    ----------
    manifest : mapping
        The package's parsed ``manifest.json`` (its bearings' coils, current law and
        ``winding_flux_linkage`` functions, the excitation's frequency parameter).
    functions : callable
        ``name -> NumPy function`` of the package.
    p : ndarray, shape (k,)
        The package's packed parameters.
    resistance : float
        Every winding's resistance (ohm): a package of a magnetizing circuit carries none.

    Returns
    -------
    PlantCoils
        Every bearing's windings, their flux linkage (Wb) and the common resistance.

    Raises
    ------
    ParameterError
        A time-independent package, or one without the windings' flux linkage (written before it).

    Examples
    --------
    >>> import mancal
    >>> coils = mancal.load_system("prototype").plant.coils
    >>> type(coils.bearing("a")).__name__, coils.bearing("a").coils
    ('WindingCoils', ('A.r', 'A.u', 'A.l', 'A.d', 'B.B'))
    """
    names = [str(e["name"]) for e in manifest["parameters"]]
    if not manifest.get("time_periodic"):
        raise ParameterError(f"model package {manifest.get('name')!r}: winding_coils needs a magnetizing circuit")
    omega = float(p[names.index(manifest["excitation"]["omega"])])
    out = []
    for b in manifest["bearings"]:
        fn = b["functions"]
        if "winding_flux_linkage" not in fn:
            raise ParameterError(f"model package {manifest.get('name')!r}: bearing {b['name']} has no "
                                 "winding_flux_linkage function (regenerate it with mancal derive)")
        coils = b["coils"]
        psi, jac = functions(fn["winding_flux_linkage"]), functions(fn["winding_flux_linkage_jacobian"])
        out.append(WindingCoils(
            name=str(b["name"]), coils=tuple(str(c["name"]) for c in coils), inputs=tuple(b["inputs"]),
            bias=np.array([p[names.index(c["bias_parameter"])] for c in coils], dtype=float),
            control=np.array([c["control"] for c in coils], dtype=float),
            resistance=np.full(len(coils), float(resistance)),
            cosine=np.array([c["waveform"] == "cos" for c in coils]), omega=omega,
            flux_function=_bound_timed(psi, p), jacobian_function=_bound_timed(jac, p)))
    return PlantCoils(bearings=tuple(out), input_names=tuple(str(e["name"]) for e in manifest["inputs"]))


def require_coils(plant: Any, what: str = "the coil equation") -> PlantCoils:
    """``plant.coils``, or a clear error naming why the plant has none.

    Parameters
    ----------
    plant : Plant
        The plant of a system (``system.plant``).
    what : str
        What needed the coils (named in the message).

    Returns
    -------
    PlantCoils
        ``plant.coils``, not ``None``.

    Raises
    ------
    ArgumentError
        The plant has no coil data: a system given by its matrices, a user's time-periodic
        package (its windings' resistance is in no package; the prototype's is an assumption of
        its parameter file), or a package written before the coil equation (regenerate it).

    Examples
    --------
    >>> import mancal
    >>> try:
    ...     require_coils(mancal.load_system("academic").plant)
    ... except mancal.ArgumentError as exc:
    ...     print(str(exc)[:51])
    the coil equation needs a model package of DC coils
    """
    coils = getattr(plant, "coils", None)
    if coils is not None:
        return coils
    package = getattr(plant, "package", None)
    if package is not None and not package.time_periodic and package.bearings:
        raise ArgumentError(f"{what}: model package {package.name!r} has no flux_linkage functions (written before "
                            "the coil equation): regenerate it with mancal derive --topology FILE --out DIR")
    raise ArgumentError(f"{what} needs a model package of DC coils (mancal derive --topology FILE --out DIR); "
                        "this plant has no coil data (a matrix system or a magnetizing-circuit package)")
