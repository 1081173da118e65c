"""Specifications of the realistic loop's elements: sensors, amplifiers, digital controller.

The thesis's loop is ideal (all states measured, instantaneous amplifier, continuous
controller). A bearing's loop is not: SPEC section 9.2 gives the elements and the defaults
used for the prototype where the thesis is silent (``T_s = 100 us``, a one-sample
computation delay, amplifier bandwidth 1.5 kHz, sensor bandwidth 10 kHz). Every value is a
field of a frozen dataclass, checked when it is built, so a loop is never assembled from a
meaningless value.

Bandwidths are in hertz (the -3 dB frequency of a first-order low-pass); the pole is at
``-2 pi f`` rad/s.

Two amplifiers: :class:`AmplifierSpec`, the first-order current source of SPEC section 9.2,
and :class:`VoltageAmplifierSpec`, a voltage source on the coil (inductance ``L``, resistance
``R``, back-EMF ``k_e``) closed by a PI current loop, with the bus voltage as its limit. Its
default PI gains ``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R`` cancel the coil's pole, so without
back-EMF and below the bus limit its current follows the reference exactly as the first-order
amplifier of bandwidth ``f_c`` (:mod:`mancal.loop.plant`).

Examples
--------
>>> from mancal.loop.elements import LoopSpec
>>> spec = LoopSpec()
>>> spec.sensor.bandwidth_hz, spec.amplifier.bandwidth_hz, spec.digital.Ts, spec.digital.delay_samples
(10000.0, 1500.0, 0.0001, 1)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mancal.errors import ParameterError

__all__ = ["SensorSpec", "AmplifierSpec", "VoltageAmplifierSpec", "DigitalSpec", "LoopSpec", "loop_spec_to_dict",
           "loop_spec_from_dict"]


def _positive(value: float, name: str) -> float:
    """``value`` as a finite positive float, else a :class:`ParameterError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise ParameterError(f"{name} must be finite and > 0, got {value!r}")
    return x


def _nonnegative(value: float, name: str) -> float:
    """``value`` as a finite float ``>= 0``, else a :class:`ParameterError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0:
        raise ParameterError(f"{name} must be finite and >= 0, got {value!r}")
    return x


@dataclass(frozen=True)
class SensorSpec:
    """A position sensor: first-order low-pass ``s' = w_s (g y_true - s)``, ``w_s = 2 pi f_s``.

    Parameters
    ----------
    bandwidth_hz : float
        -3 dB bandwidth ``f_s`` in Hz (eddy-current probes: 5-20 kHz), default 10 kHz.
    gain : float
        Static gain ``g`` (sensor units per metre; 1.0: the output is in metres).
    noise_rms : float
        Additive white noise level (RMS, sensor units), ``>= 0``; kept for the noise-aware
        criteria and simulation, not used by the LQ cost.

    Raises
    ------
    ParameterError
        A non-finite or non-positive bandwidth or gain, a negative noise level.

    Examples
    --------
    >>> from mancal.loop.elements import SensorSpec
    >>> round(SensorSpec().pole, 1)
    -62831.9
    """

    bandwidth_hz: float = 10e3
    gain: float = 1.0
    noise_rms: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "bandwidth_hz", _positive(self.bandwidth_hz, "sensor bandwidth_hz"))
        object.__setattr__(self, "gain", _positive(self.gain, "sensor gain"))
        object.__setattr__(self, "noise_rms", _nonnegative(self.noise_rms, "sensor noise_rms"))

    @property
    def pole(self) -> float:
        """The sensor's pole ``-2 pi f_s`` in rad/s."""
        return -2.0 * math.pi * self.bandwidth_hz


@dataclass(frozen=True)
class AmplifierSpec:
    """A current amplifier: first-order current loop ``i' = w_a (g u - i)``, ``w_a = 2 pi f_a``.

    Parameters
    ----------
    bandwidth_hz : float
        Current-loop bandwidth ``f_a`` in Hz (1-3 kHz typical), default 1.5 kHz.
    gain : float
        Static gain ``g`` (A per unit command; 1.0: the command is the current in A).
    current_limit : float or None
        ``I_max`` in A: the amplifier's current reference ``g u`` is clipped to
        ``[-I_max, I_max]`` (so the current that flows never leaves that band), ``None``
        (default): unlimited. Used by the realistic-loop simulation
        (:mod:`mancal.simulation.realistic`); the linear design layer ignores it.

    Raises
    ------
    ParameterError
        A non-finite or non-positive bandwidth, gain or current limit.

    Examples
    --------
    >>> from mancal.loop.elements import AmplifierSpec
    >>> round(AmplifierSpec(bandwidth_hz=2e3).pole, 2)
    -12566.37
    """

    bandwidth_hz: float = 1.5e3
    gain: float = 1.0
    current_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bandwidth_hz", _positive(self.bandwidth_hz, "amplifier bandwidth_hz"))
        object.__setattr__(self, "gain", _positive(self.gain, "amplifier gain"))
        if self.current_limit is not None:
            object.__setattr__(self, "current_limit", _positive(self.current_limit, "amplifier current_limit"))

    @property
    def pole(self) -> float:
        """The amplifier's pole ``-2 pi f_a`` in rad/s."""
        return -2.0 * math.pi * self.bandwidth_hz


def _optional_positive(value: float | None, name: str) -> float | None:
    """``None``, or ``value`` checked by :func:`_positive`."""
    return None if value is None else _positive(value, name)


@dataclass(frozen=True)
class VoltageAmplifierSpec:
    """A voltage amplifier: a PI current loop driving each channel's coil from a DC bus.

    Per input channel ``j`` (its coil current deviation ``i_j`` from the bias ``I_0``)::

        L i' = v - R i - k_e z_b'        v = Kp e + Ki xi,   xi' = e,   e = g u - i

    (``z_b'`` the velocity of the bearing axis the channel acts on, ``u`` the command, ``g``
    the gain in A per unit command). ``v`` is the control voltage, the coil voltage less the
    bias drop ``R I_0`` that the bias current takes from the bus: each coil of a differential
    pair carries ``I_0 +- i``, so the headroom left to the control is ``V_bus - R I_0`` either
    way, and the simulations clip ``v`` to ``[-(V_bus - R I_0), V_bus - R I_0]`` with
    back-calculation anti-windup ``xi' = e + (v_clipped - v) / Kp`` (the integrator stops
    winding up while the bus is the limit; continuous in the state, so the integrators see no
    switch). The switching ripple of the PWM stage is averaged out (``v`` is its mean over a
    period). The linear designs use the unclipped dynamics; a ``[constraints.voltage]`` row
    keeps ``|v|`` within the headroom there.

    Parameters
    ----------
    inductance, resistance : float or None
        ``L`` in H and ``R`` in Ohm; ``None`` (default): the model's (the coil equation of a
        model package, :func:`mancal.loop.plant.coil_figures`: the coil inductance at the
        centre and the winding resistance); a system without coil data needs both given.
    back_emf : float or None
        ``k_e`` in V s/m, ``>= 0``, on the velocity of the channel's own bearing axis;
        ``None`` (default): the model's (the flux linkage's motional derivative, by reciprocity
        the current-force map of the coil), none for a system without coil data.
    bandwidth_hz : float
        The current loop's design bandwidth ``f_c`` in Hz (default 1.5 kHz, the first-order
        amplifier's): the default gains are ``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R``.
    kp, ki : float or None
        PI gains in V/A and V/(A s); ``None``: the defaults above.
    bus_voltage : float or None
        ``V_bus`` in V; ``None`` (default): unlimited.
    gain : float
        ``g`` (A per unit command; 1.0: the command is the current reference in A).
    current_limit : float or None
        ``I_max`` in A: the current reference ``g u`` is clipped to ``[-I_max, I_max]``
        (as :class:`AmplifierSpec`); ``None``: unlimited.

    Raises
    ------
    ParameterError
        A non-finite or non-positive inductance, resistance, bandwidth, gain, PI gain, bus
        voltage or current limit; a negative back-EMF gain.

    Examples
    --------
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> amp = VoltageAmplifierSpec(inductance=0.058, bus_voltage=150.0)
    >>> round(amp.gains(0.058, 1.0)[0], 1), round(amp.pole, 1)
    (546.6, -9424.8)
    """

    inductance: float | None = None
    resistance: float | None = None
    back_emf: float | None = None
    bandwidth_hz: float = 1.5e3
    kp: float | None = None
    ki: float | None = None
    bus_voltage: float | None = None
    gain: float = 1.0
    current_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "inductance", _optional_positive(self.inductance, "amplifier inductance"))
        object.__setattr__(self, "resistance", _optional_positive(self.resistance, "amplifier resistance"))
        if self.back_emf is not None:
            object.__setattr__(self, "back_emf", _nonnegative(self.back_emf, "amplifier back_emf"))
        object.__setattr__(self, "bandwidth_hz", _positive(self.bandwidth_hz, "amplifier bandwidth_hz"))
        object.__setattr__(self, "kp", _optional_positive(self.kp, "amplifier kp"))
        object.__setattr__(self, "ki", _optional_positive(self.ki, "amplifier ki"))
        object.__setattr__(self, "bus_voltage", _optional_positive(self.bus_voltage, "amplifier bus_voltage"))
        object.__setattr__(self, "gain", _positive(self.gain, "amplifier gain"))
        object.__setattr__(self, "current_limit", _optional_positive(self.current_limit, "amplifier current_limit"))

    @property
    def pole(self) -> float:
        """The current loop's design pole ``-2 pi f_c`` in rad/s."""
        return -2.0 * math.pi * self.bandwidth_hz

    def gains(self, inductance: float, resistance: float) -> tuple[float, float]:
        """``(Kp, Ki)`` for a coil of ``inductance`` (H) and ``resistance`` (Ohm): the given
        gains, else ``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R`` (the PI zero on the coil's pole, as
        :meth:`mancal.model.coils.CurrentLoop.for_bandwidth`).

        Examples
        --------
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> VoltageAmplifierSpec(kp=100.0).gains(0.05, 2.0)[0]
        100.0
        """
        wc = -self.pole
        return (wc * inductance if self.kp is None else self.kp,
                wc * resistance if self.ki is None else self.ki)


@dataclass(frozen=True)
class DigitalSpec:
    """A digital controller: sampling period, zero-order hold, computation delay.

    Parameters
    ----------
    Ts : float
        Sampling period in s (5-20 kHz sampling typical), default 100 us.
    delay_samples : int
        Computation delay in whole samples (the command computed from the sample at ``k``
        is applied at ``k + delay_samples``), ``>= 0``, default 1.

    Raises
    ------
    ParameterError
        A non-positive ``Ts``; a negative or non-integer delay.

    Examples
    --------
    >>> from mancal.loop.elements import DigitalSpec
    >>> DigitalSpec(Ts=5e-5, delay_samples=2).delay_s
    0.0001
    """

    Ts: float = 1e-4
    delay_samples: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "Ts", _positive(self.Ts, "digital Ts"))
        d = self.delay_samples
        if isinstance(d, bool) or not isinstance(d, int) and not (isinstance(d, float) and d.is_integer()):
            raise ParameterError(f"digital delay_samples must be a whole number of samples, got {d!r}")
        if int(d) < 0:
            raise ParameterError(f"digital delay_samples must be >= 0, got {d!r}")
        object.__setattr__(self, "delay_samples", int(d))

    @property
    def delay_s(self) -> float:
        """The computation delay in seconds."""
        return self.delay_samples * self.Ts


@dataclass(frozen=True)
class LoopSpec:
    """The realistic loop: one sensor spec for every position channel, one amplifier spec for
    every input (the first-order :class:`AmplifierSpec` or the :class:`VoltageAmplifierSpec`),
    and the digital controller (``None``: a continuous controller).

    Examples
    --------
    >>> from mancal.loop.elements import LoopSpec, DigitalSpec
    >>> LoopSpec(digital=None).digital is None
    True
    """

    sensor: SensorSpec = field(default_factory=SensorSpec)
    amplifier: AmplifierSpec | VoltageAmplifierSpec = field(default_factory=AmplifierSpec)
    digital: DigitalSpec | None = field(default_factory=DigitalSpec)

    def __post_init__(self) -> None:
        if not isinstance(self.sensor, SensorSpec):
            raise ParameterError(f"loop sensor must be a SensorSpec, got {type(self.sensor).__name__}")
        if not isinstance(self.amplifier, (AmplifierSpec, VoltageAmplifierSpec)):
            raise ParameterError(f"loop amplifier must be an AmplifierSpec or a VoltageAmplifierSpec, got "
                                 f"{type(self.amplifier).__name__}")
        if self.digital is not None and not isinstance(self.digital, DigitalSpec):
            raise ParameterError(f"loop digital must be a DigitalSpec or None, got {type(self.digital).__name__}")


def loop_spec_to_dict(spec: LoopSpec) -> dict:
    """The JSON form of a :class:`LoopSpec` (SI units; ``digital`` is ``None`` when continuous).

    Examples
    --------
    >>> from mancal.loop.elements import LoopSpec, loop_spec_to_dict
    >>> sorted(loop_spec_to_dict(LoopSpec()))
    ['amplifier', 'digital', 'sensor']
    >>> loop_spec_to_dict(LoopSpec())["digital"]
    {'Ts': 0.0001, 'delay_samples': 1}
    """
    amp = spec.amplifier
    if isinstance(amp, VoltageAmplifierSpec):
        amp_d: dict = {"kind": "voltage", **{f: getattr(amp, f) for f in _VOLTAGE_FIELDS}}
    else:
        amp_d = {"bandwidth_hz": amp.bandwidth_hz, "gain": amp.gain, "current_limit": amp.current_limit}
    return {
        "sensor": {"bandwidth_hz": spec.sensor.bandwidth_hz, "gain": spec.sensor.gain,
                   "noise_rms": spec.sensor.noise_rms},
        "amplifier": amp_d,
        "digital": None if spec.digital is None else {"Ts": spec.digital.Ts,
                                                      "delay_samples": spec.digital.delay_samples},
    }


_VOLTAGE_FIELDS = ("inductance", "resistance", "back_emf", "bandwidth_hz", "kp", "ki", "bus_voltage", "gain",
                   "current_limit")
_FIELDS = {"sensor": ("bandwidth_hz", "gain", "noise_rms"),
           "amplifier": ("bandwidth_hz", "gain", "current_limit"),
           "digital": ("Ts", "delay_samples")}


def loop_spec_from_dict(data: object, source: str = "loop", key: str = "loop") -> LoopSpec:
    """A :class:`LoopSpec` from its dict form; absent tables/fields take the defaults.

    ``digital`` may be absent (default :class:`DigitalSpec`) or ``None``/``false`` (a
    continuous controller). ``amplifier.kind = "voltage"`` selects the
    :class:`VoltageAmplifierSpec` (its fields: ``inductance``, ``resistance``, ``back_emf``,
    ``bandwidth_hz``, ``kp``, ``ki``, ``bus_voltage``, ``gain``, ``current_limit``);
    ``"current"`` (default) the first-order :class:`AmplifierSpec`.

    Parameters
    ----------
    data : mapping
        ``{"sensor": {...}, "amplifier": {...}, "digital": {...} | None}``.
    source : str
        What to name in error messages (a file name).
    key : str
        The key path of ``data`` in that source.

    Raises
    ------
    ParameterError
        Not a mapping, an unknown table or field, or an invalid value; the message names
        ``source`` and the key (``loop.amplifier.bandwidth_hz``).

    Examples
    --------
    >>> from mancal.loop.elements import loop_spec_from_dict
    >>> spec = loop_spec_from_dict({"amplifier": {"bandwidth_hz": 2000.0}, "digital": None})
    >>> spec.amplifier.bandwidth_hz, spec.digital is None, spec.sensor.bandwidth_hz
    (2000.0, True, 10000.0)
    >>> loop_spec_from_dict({"amplifier": {"kind": "voltage", "bus_voltage": 150.0}}).amplifier.bus_voltage
    150.0
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: {key} must be a table/object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise ParameterError(f"{source}: unknown key {key}.{unknown[0]} (expected {', '.join(_FIELDS)})")
    parts: dict[str, object] = {}
    classes: tuple[tuple[str, Any], ...] = (("sensor", SensorSpec), ("amplifier", AmplifierSpec),
                                            ("digital", DigitalSpec))
    for name, cls in classes:
        if name not in data:
            continue
        sub = data[name]
        if name == "digital" and (sub is None or sub is False):
            parts[name] = None
            continue
        if not isinstance(sub, dict):
            raise ParameterError(f"{source}: {key}.{name} must be a table/object, got {type(sub).__name__}")
        fields: tuple[str, ...] = _FIELDS[name]
        if name == "amplifier":
            sub = dict(sub)
            kind = sub.pop("kind", "current")
            if kind not in ("current", "voltage"):
                raise ParameterError(f"{source}: {key}.amplifier.kind must be \"current\" (first-order) or "
                                     f"\"voltage\" (PI current loop on the coil), got {kind!r}")
            if kind == "voltage":
                cls, fields = VoltageAmplifierSpec, _VOLTAGE_FIELDS
        bad = sorted(set(sub) - set(fields))
        if bad:
            raise ParameterError(f"{source}: unknown key {key}.{name}.{bad[0]} "
                                 f"(expected {', '.join(fields)})")
        try:
            parts[name] = cls(**sub)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {key}.{name}: {exc}") from None
        except TypeError as exc:  # a value of the wrong kind for a field
            raise ParameterError(f"{source}: {key}.{name}: {exc}") from None
    return LoopSpec(**parts)  # type: ignore[arg-type]
