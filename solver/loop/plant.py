"""The realistic plant: the averaged model with current amplifiers and position sensors.

From any :class:`mancal.System` ``x' = A x + B i`` (``i`` the coil control currents), the
realistic plant of SPEC section 9.2 adds

* a first-order current amplifier on every input: ``i' = w_a (g_a u - i)`` (``u`` the
  commanded current, ``w_a = 2 pi f_a``);
* a first-order low-pass position sensor on every position output:
  ``s' = w_s (g_s C_p x - s)`` (``C_p`` selects the positions);

and measures only the sensor outputs: ``y = s``. The state is ``xp = [x; i; s]``
(``n + m + q`` states).

With a voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) every input
channel is a coil driven by a PI current loop instead:
``L_j i_j' = Kp_j (g u_j - i_j) + Ki_j xi_j - R_j i_j - k_e z_b,j'``, ``xi_j' = g u_j - i_j``
(``z_b,j'`` the velocity of the bearing axis of channel ``j``), and the PI integrators are
appended: ``xp = [x; i; s; xi]`` (``n + 2 m + q`` states), so that every linear design
(sampled, time-periodic, constrained) takes the amplifier with the plant. The control voltage
``v = Kp (g u - i) + Ki xi`` is an output of the loop (:meth:`RealisticPlant.voltage_output`).
With the default gains (``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R``) and no back-EMF the PI zero
cancels the coil's pole: the current follows the reference as the first-order amplifier of
bandwidth ``f_c`` does, and the loop has the first-order loop's eigenvalues plus ``-R/L``.
The coil figures (:func:`coil_figures`): each of ``L``, ``R``, ``k_e`` the spec's, else the
model's (``plant.coils``, :mod:`mancal.model.coils`: the coil equation of a model package at
the centre and the operating input -- ``L`` the coil inductance ``inductance_<b>``, projected
on the channel ``c' L c / c' c`` for the differential pair ``I_0 +- u_j``, ``R`` the winding
resistance, ``k_e`` the flux linkage's motional derivative, by reciprocity the current-force
map), and the bias drop (:func:`bias_drops`): the channel's ``bias_voltage``, ``R I_0`` at
the bias, ``R (I_0 + |u_op|)`` of the more loaded coil on a loaded package, and on the
prototype's windings (fed through the magnetizing circuit, :class:`mancal.model.coils.WindingCoils`)
the amplitude of the carrier voltage the currents take at rest. The headroom ``V_bus`` less
the drop bounds the loop's deviation ``v`` from the operating control voltage in either sense.

The LQ weight on the plant state weights the mechanical states with the system's
``Q`` and the *actual* coil currents ``i`` (amplifier states) with ``current_weight``
(default the system's ``R``: the thesis's input weight moved onto the currents that flow);
the commanded current ``u`` has the weight ``command_weight`` (default zero).

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> plant.A.shape, plant.B.shape, plant.C.shape
((16, 16), (16, 4), (4, 16))
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.linalg.second_order import second_order_blocks
from mancal.loop.elements import LoopSpec, SensorSpec, VoltageAmplifierSpec
from mancal.model.coils import WindingCoils
from mancal.model.plant import operating_offsets
from mancal.model.systems import load_system

__all__ = ["RealisticPlant", "CoilFigures", "coil_figures", "bias_drops", "bias_drop_name", "realistic_plant",
           "position_selector"]


@dataclass(frozen=True, eq=False)
class CoilFigures:
    """The per-channel coil and current-loop figures of a voltage amplifier, SI units.

    Attributes
    ----------
    inductance, resistance : ndarray, shape (m,)
        ``L`` (H), ``R`` (Ohm).
    emf : ndarray or None, shape (m, n)
        The back-EMF map: ``emf @ x`` the motional voltage of each channel's coil (V) at the
        mechanical state ``x``; ``None``: no back-EMF.
    kp, ki : ndarray, shape (m,)
        PI gains (V/A, V/(A s)).
    gain : float
        ``g`` (A per unit command).
    headroom : ndarray or None, shape (m,)
        ``V_bus`` less the bias drop (V): the largest ``|v|`` the bus leaves to the control
        deviation ``v`` in either sense; ``None`` without a bus limit.
    bias_drop : ndarray, shape (m,)
        What each channel's coils take from the bus before any control (V,
        :func:`bias_drops`): ``R I_0`` at the bias, ``R (I_0 + |u_op|)`` (the more loaded coil)
        on a loaded package, the carrier voltage on the prototype's windings.
    current_limit : float or None
        ``I_max`` (A) of the current reference ``r = clip(g u, -I_max, I_max)``.
    source : str
        Where ``L``, ``R`` and ``k_e`` came from (``"spec"`` or ``"model"`` each).
    drop_name : str
        ``"R I_0"`` where the drop is that, else ``"bias voltage"`` (what the texts call it).
    """

    inductance: np.ndarray
    resistance: np.ndarray
    emf: np.ndarray | None
    kp: np.ndarray
    ki: np.ndarray
    gain: float
    headroom: np.ndarray | None
    bias_drop: np.ndarray
    current_limit: float | None
    source: str
    drop_name: str = "R I_0"

    def reference(self, u: Any) -> Any:
        """The current reference ``r = clip(g u, -I_max, I_max)`` (A) of commands ``u``.

        Examples
        --------
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0, current_limit=1.0)
        >>> float(coil_figures("academic", amp).reference(3.0))
        1.0
        """
        r = self.gain * np.asarray(u, dtype=float)
        return r if self.current_limit is None else np.clip(r, -self.current_limit, self.current_limit)

    def voltage(self, u: Any, i: Any, xi: Any) -> np.ndarray:
        """The control voltage ``v`` (V, clipped to the headroom) at commands ``u``, currents
        ``i`` and integrators ``xi`` (arrays of shape (..., m)).

        Examples
        --------
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> c = coil_figures("academic", VoltageAmplifierSpec(inductance=0.05, resistance=1.0, kp=100.0, ki=1.0))
        >>> c.voltage([0.5, 0.0], [0.0, 0.0], [0.0, 2.0]).tolist()
        [50.0, 2.0]
        """
        return np.asarray(self.rates(self.reference(u), np.asarray(i, dtype=float), np.asarray(xi, dtype=float))[0])

    def rates(self, r: Any, i: Any, xi: Any, emf: Any = None, *, clip: Any = None,
              lift: Any = np.asarray) -> tuple[Any, Any, Any]:
        """``(v, i', xi')`` of the coils: the control voltage (clipped to the headroom, V) and the
        rates of the currents and PI integrators.

        The law of :class:`mancal.model.coils.CurrentLoop` (back-calculation anti-windup with
        the tracking time ``Kp/Ki``: ``xi' = e + (v - v_unclipped) / Kp``), per channel, in a
        form CasADi can trace too.

        Parameters
        ----------
        r, i, xi : array_like, shape (m,) or (..., m)
            Current references (A), coil currents (A), integrators (A s).
        emf : array_like, optional
            The motional voltages ``emf @ x`` (V); ``None``: none.
        clip : callable ``(v, lo, hi) -> v``, optional
            The clipping (default :func:`numpy.clip`; CasADi passes ``fmin``/``fmax``).
        lift : callable
            Turns the figures into the arithmetic's constants (NumPy arrays, or ``casadi.DM``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0, kp=100.0, ki=1.0, bus_voltage=10.0)
        >>> c = coil_figures("academic", amp)
        >>> [round(float(a[0]), 9) for a in c.rates(np.ones(2), np.zeros(2), np.zeros(2))]  # 100 V asked, 10 V given
        [10.0, 200.0, 0.1]
        """
        kp, ki, R, L = lift(self.kp), lift(self.ki), lift(self.resistance), lift(self.inductance)
        e = r - i
        vu = kp * e + ki * xi
        v = vu
        if self.headroom is not None:
            H = lift(self.headroom)
            v = (clip or np.clip)(vu, -H, H)
        drop = v - R * i
        if emf is not None:
            drop = drop - emf
        return v, drop / L, e + (v - vu) / kp


def _model_channels(system: Any) -> tuple[Any, ...] | None:
    """The model's per-input coil figures at the centre and bias (``plant.coils``), or ``None``."""
    if not getattr(system, "is_physical", False):
        return None
    coils = getattr(system.plant, "coils", None)
    return None if coils is None else coils.channels()


def _model_emf(system: Any, channels: tuple[Any, ...]) -> np.ndarray:
    """The back-EMF map (m, n) of the model's channels: ``k_e . z_b'`` on each channel's bearing."""
    n = np.asarray(system.A).shape[0]
    tsb = np.asarray(system.plant.sensor_to_bearing, dtype=float)
    bearings = list(dict.fromkeys(ch.bearing for ch in channels))
    p = tsb.shape[0] // 2
    if len(bearings) != p:
        raise ParameterError(f"system {system.name!r}: {len(bearings)} bearings with coils, {p} in its "
                             "sensor_to_bearing map: the back-EMF cannot be placed")
    E = np.zeros((len(channels), n))
    for j, ch in enumerate(channels):
        k = bearings.index(ch.bearing)
        E[j, n // 2:n // 2 + tsb.shape[1]] = ch.back_emf[0] * tsb[k] + ch.back_emf[1] * tsb[p + k]
    return E


def coil_figures(system: Any, amp: VoltageAmplifierSpec) -> CoilFigures:
    """The coil figures of ``amp`` on ``system``'s input channels (see the module docstring).

    Each of ``L``, ``R``, ``k_e`` is the spec's when given, else the model's
    (:attr:`mancal.model.coils.PlantCoils.channels` at the centre and bias: the coil equation
    of a model package); a system without coil data needs ``L`` and ``R`` in the spec and has
    no back-EMF unless the spec gives ``k_e``.

    Parameters
    ----------
    system : mancal.System or anything :func:`mancal.load_system` takes
    amp : VoltageAmplifierSpec

    Returns
    -------
    CoilFigures

    Raises
    ------
    ParameterError
        ``L`` or ``R`` not given for a system without coil data; a bus voltage at or below
        the bias drop.

    Examples
    --------
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> from mancal.loop.plant import coil_figures
    >>> c = coil_figures("prototype", VoltageAmplifierSpec(inductance=0.05, resistance=1.0, bus_voltage=100.0))
    >>> c.inductance.tolist(), round(float(c.headroom[0]), 2), c.source      # 100 V less the windings' carrier
    ([0.05, 0.05, 0.05, 0.05], 28.56, 'inductance: spec, resistance: spec, back_emf: model')
    """
    system = load_system(system)
    m = np.asarray(system.B).shape[1]
    chans = _model_channels(system)
    for name in ("inductance", "resistance"):
        if getattr(amp, name) is None and chans is None:
            raise ParameterError(f"loop.amplifier.{name} is needed: system {system.name!r} carries no coil data "
                                 "(a model package with the coil equation has it)")
    L = np.full(m, amp.inductance) if amp.inductance is not None else np.array([c.inductance for c in chans or ()])
    R = np.full(m, amp.resistance) if amp.resistance is not None else np.array([c.resistance for c in chans or ()])
    if amp.back_emf is not None:
        emf = amp.back_emf * axis_velocities(system, m) if amp.back_emf > 0 else None
        emf_src = "spec"
    else:
        emf = None if chans is None else _model_emf(system, chans)
        emf_src = "none" if chans is None else "model"
    kp, ki = (np.array(v) for v in zip(*(amp.gains(float(L[j]), float(R[j])) for j in range(m))))
    drop, drop_name = bias_drops(system, amp.resistance)
    headroom = None
    if amp.bus_voltage is not None:
        headroom = amp.bus_voltage - drop
        if np.any(headroom <= 0.0):
            raise ParameterError(f"loop.amplifier.bus_voltage = {amp.bus_voltage:g} V leaves no headroom over the "
                                 f"bias drop {'R I_0' if drop_name == 'R I_0' else '(the bias voltage)'} = "
                                 f"{float(np.max(drop)):.4g} V")
    src = ", ".join(f"{k}: {'spec' if getattr(amp, k) is not None else 'model'}" for k in ("inductance", "resistance"))
    return CoilFigures(inductance=L, resistance=R, emf=emf, kp=kp, ki=ki, gain=float(amp.gain), headroom=headroom,
                       bias_drop=drop, current_limit=amp.current_limit, source=f"{src}, back_emf: {emf_src}",
                       drop_name=drop_name)


def bias_drops(system: Any, resistance: float | None = None) -> tuple[np.ndarray, str]:
    """The share of the bus each input channel's coils take before any control, and its name.

    A differential pair carries ``I_0 + u_op + i`` and ``I_0 - u_op - i``: its coil voltages are
    ``R (I_0 + u_op) + v`` and ``R (I_0 - u_op) - v`` about the loop's deviation ``v``, so a bus
    of ``V_bus`` holds both in either sense of ``v`` while ``|v| <= V_bus - R (I_0 + |u_op|)``,
    the drop of the more loaded coil. In general the drop is the channel's ``bias_voltage``
    (:class:`mancal.model.coils.CoilChannel`: ``max_k R_k |i_k|`` over its coils at the plant's
    operating input, ``u_op`` on a loaded package), and for the prototype's windings the
    amplitude of their carrier voltage at rest, ``|R + j w alpha e^(j beta) L_self| I_0``, not
    ``R I_0``.

    Parameters
    ----------
    system : mancal.System
    resistance : float, optional
        The spec's coil resistance (ohm) in place of the model's: the model's coils recomputed
        with it (the carrier's reactive part stays the model's); ``None``: the model's. A
        system without coil data needs it, and takes ``R (I_0 + |u_op,j|)``.

    Returns
    -------
    drop : ndarray, shape (m,)
        V per input channel.
    name : str
        ``"R I_0"`` where the drop is that (DC coils, or no coil data, at the bias alone),
        else ``"bias voltage"``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import bias_drops
    >>> drop, name = bias_drops(mancal.load_system("prototype"))
    >>> round(float(drop[0]), 2), name                          # the windings' carrier at rest
    (71.98, 'bias voltage')
    >>> drop, name = bias_drops(mancal.load_system("academic"), 2.0)
    >>> drop.tolist(), name                                     # no bias current in a matrix system
    ([0.0, 0.0], 'R I_0')
    """
    system = load_system(system)
    physical = getattr(system, "is_physical", False)
    u_op = operating_offsets(system.plant)[1] if physical else np.zeros(np.asarray(system.B).shape[1])
    coils = getattr(system.plant, "coils", None) if physical else None
    name = bias_drop_name(system)
    if coils is None:
        if resistance is None:
            raise ParameterError(f"loop.amplifier.resistance is needed: system {system.name!r} carries no coil data")
        bias = float(getattr(system.plant, "bias_current", None) or 0.0) if physical else 0.0
        return resistance * (bias + np.abs(u_op)), name
    if resistance is not None:          # the same coils with the spec's resistance
        coils = replace(coils, bearings=tuple(replace(b, resistance=np.full(len(b.coils), float(resistance)))
                                              for b in coils.bearings))
    return np.array([c.bias_voltage for c in coils.channels()]), name


def bias_drop_name(system: Any) -> str:
    """What the texts call a system's bias drop (:func:`bias_drops`): ``"R I_0"`` for DC coils
    (or none) at the bias alone, ``"bias voltage"`` on a loaded package or on windings.

    Examples
    --------
    >>> from mancal.loop.plant import bias_drop_name
    >>> bias_drop_name("prototype"), bias_drop_name("academic")
    ('bias voltage', 'R I_0')
    """
    system = load_system(system)
    if not getattr(system, "is_physical", False):
        return "R I_0"
    coils = getattr(system.plant, "coils", None)
    windings = coils is not None and any(isinstance(b, WindingCoils) for b in coils.bearings)
    return "bias voltage" if windings or bool(np.any(operating_offsets(system.plant)[1] != 0.0)) else "R I_0"


@dataclass(frozen=True)
class RealisticPlant:
    """``xp' = A xp + B u``, ``y = C xp`` with LQ weights, state ``xp = [x; i; s]`` (``[x; i; s; xi]``
    with a voltage amplifier).

    Attributes
    ----------
    A : ndarray, shape (N, N)
        ``N = n + m + q`` (``n + 2 m + q`` with a voltage amplifier).
    B : ndarray, shape (N, m)
        Commanded currents (A) into the amplifiers.
    C : ndarray, shape (q, N)
        The sensor outputs.
    Q : ndarray, shape (N, N)
        State weight ``blkdiag(Q_system, current_weight, 0_q)``.
    R : ndarray, shape (m, m)
        Weight on the commanded current (``command_weight``), possibly zero.
    n, m, q : int
        Mechanical states, inputs, position outputs.
    positions : ndarray, shape (q, n)
        ``C_p``: the positions the sensors read.
    state_names : tuple of str
    spec : LoopSpec
    coils : CoilFigures or None
        The voltage amplifier's coil figures (``None``: the first-order current amplifier).
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    n: int
    m: int
    q: int
    positions: np.ndarray = field(repr=False)
    state_names: tuple[str, ...] = field(repr=False)
    spec: LoopSpec = field(repr=False)
    coils: CoilFigures | None = field(default=None, repr=False)

    @property
    def N(self) -> int:
        """Number of plant states ``n + m + q`` (``n + 2 m + q`` with a voltage amplifier)."""
        return self.A.shape[0]

    @property
    def mechanical(self) -> slice:
        """Slice of the mechanical states ``x`` in ``xp``."""
        return slice(0, self.n)

    @property
    def currents(self) -> slice:
        """Slice of the amplifier (coil current) states ``i`` in ``xp``."""
        return slice(self.n, self.n + self.m)

    @property
    def sensors(self) -> slice:
        """Slice of the sensor states ``s`` in ``xp``."""
        return slice(self.n + self.m, self.n + self.m + self.q)

    @property
    def integrators(self) -> slice:
        """Slice of the voltage amplifier's PI integrator states ``xi`` (empty without one)."""
        return slice(self.n + self.m + self.q, self.N)

    def voltage_output(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Cv, Dv)``, shapes (m, N), (m, m): the control voltage ``v = Cv xp + Dv u`` (V).

        Raises
        ------
        ArgumentError
            The loop's amplifier is the first-order current source (no voltage).

        Examples
        --------
        >>> from mancal.loop.elements import LoopSpec, VoltageAmplifierSpec
        >>> from mancal.loop.plant import realistic_plant
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0)
        >>> plant = realistic_plant("academic", LoopSpec(amplifier=amp))
        >>> Cv, Dv = plant.voltage_output()
        >>> Cv.shape, round(float(Dv[0, 0]), 2)
        ((2, 10), 471.24)
        """
        if self.coils is None:
            raise ArgumentError("the loop's amplifier is a first-order current source: it has no coil voltage "
                                "(loop.amplifier.kind = \"voltage\" models one)")
        c, m = self.coils, self.m
        Cv = np.zeros((m, self.N))
        Cv[:, self.currents] = -np.diag(c.kp)
        Cv[:, self.integrators] = np.diag(c.ki)
        return Cv, np.diag(c.kp * c.gain)

    def embed(self, x0: Any, *, sensors_settled: bool = True) -> np.ndarray:
        """The plant state ``xp0`` of a mechanical initial state ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        sensors_settled : bool
            ``True`` (default): the sensors read the initial displacement already
            (``s0 = g_s C_p x0``, as after a long rest there); ``False``: ``s0 = 0``. The
            amplifier currents start at zero either way.

        Returns
        -------
        ndarray, shape (N,)

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> plant = realistic_plant(mancal.load_system("prototype"))
        >>> plant.embed([1e-4, 0, 0, 0, 0, 0, 0, 0])[[0, 8, 12]].tolist()
        [0.0001, 0.0, 0.0001]
        """
        return self.embedding(sensors_settled=sensors_settled) @ _vector(x0, self.n, "x0")

    def embedding(self, *, sensors_settled: bool = True) -> np.ndarray:
        """The matrix ``T``, shape (N, n), with ``xp0 = T x0`` (see :meth:`embed`).

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> realistic_plant(mancal.load_system("academic")).embedding().shape
        (8, 4)
        """
        T = np.zeros((self.N, self.n))
        T[self.mechanical] = np.eye(self.n)
        if sensors_settled:
            T[self.sensors] = self.spec.sensor.gain * self.positions
        return T


def _vector(v: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be {n} finite numbers, got shape {np.shape(v)}")
    return arr


def position_selector(system: Any, positions: Any = None) -> np.ndarray:
    """``C_p``, shape (q, n): the rows selecting the measured positions.

    Parameters
    ----------
    system : mancal.System
    positions : None, sequence of int, or array_like of shape (q, n)
        ``None``: the first ``n/2`` states of a second-order model ``A = [[0, I], [A21, A22]]``
        (positions then velocities, as every motor-bearing model); a sequence of state
        indices; or the matrix itself.

    Raises
    ------
    ArgumentError
        ``None`` for a system not in second-order form; indices out of range; a matrix of
        the wrong width.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import position_selector
    >>> position_selector(mancal.load_system("academic")).tolist()
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]
    """
    n = system.A.shape[0]
    if positions is None:
        blocks = second_order_blocks(system.A)
        if blocks is None:
            raise ArgumentError(
                f"system {system.name!r} is not in second-order form (positions then velocities); "
                "pass positions= (state indices or a (q, n) matrix) to say what the sensors read")
        return np.eye(n)[: blocks.p]
    arr = np.asarray(positions)
    if arr.ndim == 1:
        idx = [int(i) for i in arr]
        if any(i < 0 or i >= n for i in idx) or not idx:
            raise ArgumentError(f"positions must be state indices in 0..{n - 1}, got {list(arr)}")
        return np.eye(n)[idx]
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] == 0 or not np.all(np.isfinite(arr)):
        raise ArgumentError(f"positions as a matrix must be finite of shape (q, {n}), got {arr.shape}")
    return arr


def _weight(W: Any, size: int, name: str) -> np.ndarray:
    arr = np.asarray(W, dtype=float)
    if arr.ndim == 1:
        arr = np.diag(arr)
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be a finite ({size}, {size}) matrix or {size} diagonal entries")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ParameterError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(0.5 * (arr + arr.T)).min() < -1e-12 * max(1.0, np.abs(arr).max()):
        raise ParameterError(f"{name} must be positive semidefinite")
    return 0.5 * (arr + arr.T)


def realistic_plant(system: Any, spec: LoopSpec | None = None, *, positions: Any = None,
                    current_weight: Any = None, command_weight: Any = None) -> RealisticPlant:
    """Assemble the realistic plant of a system (amplifiers on the inputs, sensors on positions).

    Parameters
    ----------
    system : mancal.System or anything :func:`mancal.load_system` takes
    spec : LoopSpec, optional
        The loop's elements; default :class:`LoopSpec` (SPEC section 9.2 defaults). Only the
        sensor and amplifier are used here; the digital part is :mod:`mancal.loop.sampled`.
    positions : optional
        What the sensors read (:func:`position_selector`).
    current_weight : array_like, shape (m, m) or (m,), optional
        Weight on the coil currents ``i``; default the system's ``R``.
    command_weight : array_like, shape (m, m) or (m,), optional
        Weight on the commanded currents ``u``; default zero.

    Returns
    -------
    RealisticPlant

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> plant = realistic_plant(mancal.load_system("academic"))
    >>> np.round(np.diag(plant.A)[4:], 1).tolist()
    [-9424.8, -9424.8, -62831.9, -62831.9]
    """
    system = load_system(system)
    spec = LoopSpec() if spec is None else spec
    if not isinstance(spec, LoopSpec):
        raise ArgumentError(f"spec must be a LoopSpec, got {type(spec).__name__}")
    sen: SensorSpec = spec.sensor
    A = np.asarray(system.A, dtype=float)
    B = np.asarray(system.B, dtype=float)
    n, m = B.shape
    Cp = position_selector(system, positions)
    q = Cp.shape[0]
    coils = coil_figures(system, spec.amplifier) if isinstance(spec.amplifier, VoltageAmplifierSpec) else None
    N = n + m + q + (0 if coils is None else m)
    ws = -sen.pole
    Ap = np.zeros((N, N))
    Ap[:n, :n] = A
    Ap[:n, n:n + m] = B                       # the force comes from the current that flows
    Ap[n + m:n + m + q, :n] = ws * sen.gain * Cp
    Ap[n + m:n + m + q, n + m:n + m + q] = -ws * np.eye(q)
    Bp = np.zeros((N, m))
    if coils is None:
        wa = -spec.amplifier.pole
        Ap[n:n + m, n:n + m] = -wa * np.eye(m)
        Bp[n:n + m] = wa * spec.amplifier.gain * np.eye(m)
    else:
        _coil_dynamics(Ap, Bp, coils, system, n, m, q)
    Cy = np.zeros((q, N))
    Cy[:, n + m:n + m + q] = np.eye(q)
    Qi = _weight(system.R if current_weight is None else current_weight, m, "current_weight")
    Ru = _weight(np.zeros((m, m)) if command_weight is None else command_weight, m, "command_weight")
    Qp = np.zeros((N, N))
    Qp[:n, :n] = system.Q
    Qp[n:n + m, n:n + m] = Qi
    names = tuple(system.state_names) + tuple(f"i({u})" for u in system.input_names)
    names += tuple(f"s{k + 1}" for k in range(q))
    if coils is not None:
        names += tuple(f"xi({u})" for u in system.input_names)
    return RealisticPlant(A=Ap, B=Bp, C=Cy, Q=Qp, R=Ru, n=n, m=m, q=q, positions=Cp,
                          state_names=names, spec=spec, coils=coils)


def _coil_dynamics(Ap: np.ndarray, Bp: np.ndarray, c: CoilFigures, system: Any, n: int, m: int, q: int) -> None:
    """Fill the PI current loop of every coil into ``Ap``, ``Bp`` (module docstring)."""
    cur, integ = slice(n, n + m), slice(n + m + q, n + 2 * m + q)
    invL = 1.0 / c.inductance
    Ap[cur, cur] = -np.diag(invL * (c.kp + c.resistance))
    Ap[cur, integ] = np.diag(invL * c.ki)
    Ap[integ, cur] = -np.eye(m)
    Bp[cur] = np.diag(invL * c.kp * c.gain)
    Bp[integ] = c.gain * np.eye(m)
    if c.emf is not None:
        Ap[cur, :n] = -invL[:, None] * c.emf


def axis_velocities(system: Any, m: int) -> np.ndarray:
    """``V``, shape (m, n): ``V x`` the velocity of the bearing axis each input channel acts on (m/s).

    The channels are the bearing axes in the order ``[x_a, x_b, ..., y_a, y_b, ...]`` of the
    model's ``sensor_to_bearing`` map (every motor-bearing model and package orders its inputs
    so); the velocities are the second half of the state.

    Raises
    ------
    ParameterError
        A system without bearing geometry (given by its matrices), or whose bearing axes do
        not match its inputs one to one.

    Examples
    --------
    >>> from mancal.loop.plant import axis_velocities
    >>> axis_velocities("prototype", 4).shape
    (4, 8)
    """
    system = load_system(system)
    tsb = None
    if getattr(system, "is_physical", False):
        tsb = getattr(system.plant, "sensor_to_bearing", None)
    if tsb is None or np.asarray(tsb).shape[0] != m:
        raise ParameterError(f"loop.amplifier.back_emf needs the bearing axes of system {system.name!r} "
                             f"({m} inputs, one per axis); give back_emf = 0 for a system without them")
    tsb = np.asarray(tsb, dtype=float)
    n = np.asarray(system.A).shape[0]
    V = np.zeros((m, n))
    V[:, n // 2:n // 2 + tsb.shape[1]] = tsb
    return V
