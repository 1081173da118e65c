"""The ``[constraints]`` tables of a controller spec, parsed once into frozen dataclasses.

A controller spec (:mod:`mancal.loop.spec`) may bound the coil currents
(``[constraints.current]``, :class:`CurrentLimitSpec`), the bearing-axis displacements
(``[constraints.gap]``, :class:`GapLimitSpec`), a voltage amplifier's control voltage
(``[constraints.voltage]``, :class:`VoltageLimitSpec`), the sensitivity peak at the sensor point
(``[constraints.zone]``, :class:`ZoneSpec`), the damping ratio and decay rate of every
closed-loop mode (``[constraints.damping]``, ``[constraints.decay]``, :class:`ModalSpec`) and
the parameters (``[constraints.bounds]``).
:func:`parse_constraints` checks every key once, with the shared validators of
:mod:`mancal.model.tomlfile` (each error names the file and the key); the design reads the
typed fields.

Examples
--------
>>> from mancal.loop.constraint_specs import parse_constraints
>>> c = parse_constraints({"current": {"model": "both", "limit": 1.0}}, "f.toml", x0_given=True, sampled=True)
>>> c.current.models, c.current.model, c.current.ltp_horizon_s
(('lti', 'ltp'), 'lti+ltp', 0.02)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from mancal.errors import ParameterError
from mancal.iso import ZONES
from mancal.loop.requirements import ModalRequirement
from mancal.model.tomlfile import check_keys, choice, number, numbers, positive, table, whole

__all__ = ["MODELS", "OutputLimitSpec", "CurrentLimitSpec", "GapLimitSpec", "VoltageLimitSpec", "ZoneSpec",
           "ModalSpec",
           "ConstraintSpecs", "parse_constraints"]

#: The models a limit row may hold on (``"both"`` in a file is ``lti`` and ``ltp``).
MODELS = ("lti", "ltp", "nonlinear")
_LIMIT_KEYS = {"set", "box", "ellipsoid", "method", "horizon_s", "step_s", "model", "ltp_horizon_s",
               "nonlinear_horizon_s", "verify_model", "verify_rounds", "phases", "verify_phases"}


@dataclass(frozen=True)
class OutputLimitSpec:
    """A bound ``|c' x(t)| <= limit`` on loop outputs from an initial set (the fields shared by
    the current and gap tables).

    Attributes
    ----------
    set : str
        The initial set: ``"x0"`` (the design's ``x0``), ``"box"`` or ``"ellipsoid"`` of
        initial displacements.
    widths : tuple of float or None
        The box's half-widths or the ellipsoid's semi-axes (m, one per position), for a box or
        an ellipsoid.
    method : str
        ``"trajectory"`` (rows at sample times) or ``"ellipsoid"`` (an invariant ellipsoid).
    horizon_s, step_s : float
        Horizon and (continuous loop) time step of the LTI rows, s.
    models : tuple of str
        The models the rows hold on, in the file's order, from :data:`MODELS`.
    ltp_horizon_s, nonlinear_horizon_s : float
        Horizons of the rows on the time-periodic and on the nonlinear model, s.
    verify_model : str
        ``"none"``, or the model (``"ltp"``, ``"nonlinear"``) simulated from the initial set to
        tighten the LTP rows until the peak keeps the limit.
    verify_rounds : int
        Most tightening rounds.
    phases : int
        Ripple start phases of the LTP rows (0: the phase ``t0 = 0`` only).
    verify_phases : int
        Start phases of the ``verify_model`` simulations.
    """

    set: str = "x0"
    widths: tuple[float, ...] | None = None
    method: str = "trajectory"
    horizon_s: float = 0.02
    step_s: float = 5e-5
    models: tuple[str, ...] = ("lti",)
    ltp_horizon_s: float = 0.02
    nonlinear_horizon_s: float = 0.02
    verify_model: str = "none"
    verify_rounds: int = 6
    phases: int = 16
    verify_phases: int = 64

    @property
    def model(self) -> str:
        """The models joined by ``+`` (``"lti+ltp"``), as reports name them."""
        return "+".join(self.models)

    @property
    def time_varying(self) -> bool:
        """Whether some rows hold on the time-periodic or the nonlinear model."""
        return self.models != ("lti",)


@dataclass(frozen=True)
class CurrentLimitSpec(OutputLimitSpec):
    """``[constraints.current]``: ``|i_j(t)| <= limit`` (A) for every coil.

    Attributes
    ----------
    limit : float or None
        A; ``None``: the system's bias current ``I_0``.
    """

    limit: float | None = None

    def amperes(self, system: Any, source: str) -> float:
        """The limit in A: the given one, or the bias current of a physical system (a model
        package's :attr:`~mancal.model.package_plant.PackagePlant.bias_current`, the largest
        ``|u|`` that keeps every coil current nonnegative).

        Examples
        --------
        >>> import mancal
        >>> CurrentLimitSpec().amperes(mancal.load_system("prototype"), "f.toml")
        1.17
        """
        if self.limit is not None:
            return float(self.limit)
        if not getattr(system, "is_physical", False):
            raise ParameterError(f"{source}: constraints.current.limit is needed for a system given by its "
                                 "matrices (it has no bias current)")
        if getattr(system, "is_package", False):
            return float(system.plant.bias_current)
        return float(system.parameters.I_0)


@dataclass(frozen=True)
class GapLimitSpec(OutputLimitSpec):
    """``[constraints.gap]``: ``|z_B,k(t)| <= fraction * h`` at every bearing axis.

    Attributes
    ----------
    fraction : float
        Of the air gap ``h``.
    """

    fraction: float = 0.5


@dataclass(frozen=True)
class VoltageLimitSpec(OutputLimitSpec):
    """``[constraints.voltage]``: ``|v_j| <= limit`` (V) for every coil of a voltage amplifier.

    The rows bound the control voltage ``v = Kp (g u - i) + Ki xi`` at the instants just after
    each sample (the held command changes there and ``v`` jumps with it;
    :func:`mancal.loop.trajectory_limits.voltage_rows`), on the loop without the bus clip.

    Attributes
    ----------
    limit : float or None
        V; ``None``: the amplifier's headroom, its ``bus_voltage`` less the bias voltage (``R I_0``
        for DC coils at the centre; :class:`mancal.loop.elements.VoltageAmplifierSpec`).
    """

    limit: float | None = None

    def volts(self, coils: Any, source: str) -> float:
        """The limit in V: the given one, or the smallest headroom of the amplifier's coils.

        Parameters
        ----------
        coils : mancal.loop.plant.CoilFigures or None
            The realistic plant's coil figures (``None``: a first-order current amplifier).
        source : str
            The spec file, for the messages.

        Raises
        ------
        ParameterError
            The loop has no voltage amplifier; no limit and no bus voltage.

        Examples
        --------
        >>> from mancal.loop.elements import LoopSpec, VoltageAmplifierSpec
        >>> from mancal.loop.plant import realistic_plant
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0, bus_voltage=100.0)
        >>> plant = realistic_plant("prototype", LoopSpec(amplifier=amp))
        >>> round(VoltageLimitSpec().volts(plant.coils, "f.toml"), 2)
        28.56
        """
        if coils is None:
            raise ParameterError(f"{source}: constraints.voltage bounds a voltage amplifier's coil voltage: the "
                                 "loop needs loop.amplifier.kind = \"voltage\"")
        if self.limit is not None:
            return float(self.limit)
        if coils.headroom is None:
            raise ParameterError(f"{source}: constraints.voltage.limit is needed (or loop.amplifier.bus_voltage, "
                                 "whose headroom, V_bus less the bias voltage, is the default)")
        return float(min(coils.headroom))


@dataclass(frozen=True)
class ZoneSpec:
    """``[constraints.zone]``: every channel's sensitivity peak at the sensor point at most ``peak``,
    and optionally the MIMO one, ``sigma_max(S(w)) <= mimo``.

    Attributes
    ----------
    peak : float
        The bound (> 1), given or from an ISO 14839-3 zone (:data:`mancal.iso.ZONES`).
    points : int
        Frequencies of the constraint's grid.
    mimo : float or None
        The bound on the largest singular value of the sensitivity matrix at the sensor point
        on the same grid (:func:`mancal.loop.sensitivity.mimo_sensitivity_rows`): the file's
        ``mimo = true`` is ``peak``, a number its own bound (> 1); ``None`` (``mimo = false``,
        the default): per channel only. Since ``|S_ii| <= sigma_max(S)``, ``mimo <= peak``
        bounds the channels too.
    """

    peak: float = 3.0
    points: int = 150
    mimo: float | None = None


@dataclass(frozen=True)
class ModalSpec:
    """``[constraints.damping] zeta = 0.05`` or ``[constraints.decay] sigma = 5.0``: every
    closed-loop mode damped at least ``zeta`` or decaying at least as fast as ``e^{-sigma t}``
    (:mod:`mancal.loop.requirements`).

    Attributes
    ----------
    kind : {"damping", "decay"}
    limit : float
        ``zeta`` in (0, 1), or ``sigma`` > 0 (1/s).
    """

    kind: str
    limit: float

    def requirement(self) -> Any:
        """The NLP's :class:`mancal.loop.requirements.ModalRequirement`.

        Examples
        --------
        >>> from mancal.loop.constraint_specs import ModalSpec
        >>> ModalSpec("damping", 0.05).requirement().name
        'damping ratio >= 0.05'
        """
        return ModalRequirement(self.kind, self.limit)


@dataclass(frozen=True)
class ConstraintSpecs:
    """The parsed ``[constraints]`` table (``None``: no such constraint)."""

    current: CurrentLimitSpec | None = None
    gap: GapLimitSpec | None = None
    zone: ZoneSpec | None = None
    voltage: VoltageLimitSpec | None = None
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    damping: ModalSpec | None = None
    decay: ModalSpec | None = None

    @property
    def requirements(self) -> tuple[Any, ...]:
        """The modal requirements (damping, then decay) as NLP requirements."""
        return tuple(t.requirement() for t in (self.damping, self.decay) if t is not None)


def parse_constraints(cons: Mapping[str, Any], source: str, *, x0_given: bool, sampled: bool) -> ConstraintSpecs:
    """The ``[constraints]`` table of a controller spec, every key checked.

    Parameters
    ----------
    cons : mapping
        The table as :func:`tomllib.loads` gives it.
    source : str
        The file, first in every message.
    x0_given : bool
        Whether the spec has ``design.x0`` (the default initial set).
    sampled : bool
        Whether the loop is sampled (``loop.digital``): rows on the time-varying models need it.

    Examples
    --------
    >>> c = parse_constraints({"zone": {"zone": "B"}, "bounds": {"kd": [-100, 0]}}, "f.toml",
    ...                       x0_given=False, sampled=False)
    >>> c.zone.peak, c.zone.mimo, c.bounds["kd"], c.current
    (4.0, None, (-100.0, 0.0), None)
    >>> parse_constraints({"zone": {"zone": "A", "mimo": True}}, "f.toml", x0_given=False, sampled=True).zone.mimo
    3.0
    >>> parse_constraints({"zone": {"mimo": "yes"}}, "f.toml", x0_given=False, sampled=True)
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: f.toml: constraints.zone.mimo must be true, false or a bound > 1, got 'yes'
    >>> parse_constraints({"voltage": {"limit": 150.0}}, "f.toml", x0_given=True, sampled=True).voltage.limit
    150.0
    >>> parse_constraints({"damping": {"zeta": 0.05}}, "f.toml", x0_given=False, sampled=True).requirements[0].name
    'damping ratio >= 0.05'
    >>> parse_constraints({"decay": {"sigma": -1}}, "f.toml", x0_given=False, sampled=True)
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: f.toml: constraints.decay.sigma must be positive, got -1.0
    >>> parse_constraints({"gap": {"phases": -1}}, "f.toml", x0_given=True, sampled=True)
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: f.toml: constraints.gap.phases must be a whole number >= 0, got -1
    """
    check_keys(cons, {"current", "gap", "voltage", "zone", "bounds", "damping", "decay"}, "constraints.", source)
    current = gap = zone = voltage = None
    if "current" in cons:
        t = table(cons, "current", source, where="constraints.")
        limit = None if "limit" not in t else positive(t["limit"], "constraints.current.limit", source)
        current = CurrentLimitSpec(**_output_limit(t, "current", {"limit"}, source, x0_given, sampled), limit=limit)
    if "gap" in cons:
        t = table(cons, "gap", source, where="constraints.")
        fraction = positive(t.get("fraction", GapLimitSpec.fraction), "constraints.gap.fraction", source)
        gap = GapLimitSpec(**_output_limit(t, "gap", {"fraction"}, source, x0_given, sampled), fraction=fraction)
    if "voltage" in cons:
        t = table(cons, "voltage", source, where="constraints.")
        limit = None if "limit" not in t else positive(t["limit"], "constraints.voltage.limit", source)
        fields = _output_limit(t, "voltage", {"limit"}, source, x0_given, sampled)
        if fields["verify_model"] != "none":
            raise ParameterError(f"{source}: constraints.voltage.verify_model: the simulation check tightens the "
                                 "current and gap rows; the voltage rows take none")
        voltage = VoltageLimitSpec(**fields, limit=limit)
    if "zone" in cons:
        zone = _zone(table(cons, "zone", source, where="constraints."), source)
    bounds: dict[str, tuple[float, float]] = {}
    for name, v in table(cons, "bounds", source, required=False, where="constraints.").items():
        lo, hi = numbers(v, f"constraints.bounds.{name}", source, 2)
        if lo > hi:
            raise ParameterError(f"{source}: constraints.bounds.{name} is empty: [{lo:g}, {hi:g}]")
        bounds[name] = (lo, hi)
    damping, decay = (_modal(cons, k, source) for k in ("damping", "decay"))
    return ConstraintSpecs(current=current, gap=gap, zone=zone, bounds=bounds, voltage=voltage, damping=damping,
                           decay=decay)


def _modal(cons: Mapping[str, Any], kind: str, source: str) -> ModalSpec | None:
    """The ``damping`` (key ``zeta``, in (0, 1)) or ``decay`` (key ``sigma``, 1/s) table."""
    if kind not in cons:
        return None
    key = "zeta" if kind == "damping" else "sigma"
    t = table(cons, kind, source, where="constraints.")
    check_keys(t, {key}, f"constraints.{kind}.", source)
    if key not in t:
        raise ParameterError(f"{source}: constraints.{kind} needs {key}")
    v = positive(t[key], f"constraints.{kind}.{key}", source)
    if kind == "damping" and v >= 1.0:
        raise ParameterError(f"{source}: constraints.damping.zeta must be < 1 (a damping ratio), got {v!r}")
    return ModalSpec(kind, v)


def _zone(t: Mapping[str, Any], source: str) -> ZoneSpec:
    check_keys(t, {"peak", "zone", "points", "mimo"}, "constraints.zone.", source)
    if "peak" in t and "zone" in t:
        raise ParameterError(f"{source}: constraints.zone: give peak or zone, not both")
    peak = (ZONES[choice(t["zone"], "constraints.zone.zone", source, tuple(ZONES))] if "zone" in t else
            number(t.get("peak", ZoneSpec.peak), "constraints.zone.peak", source))
    if peak <= 1.0:
        raise ParameterError(f"{source}: constraints.zone.peak must be > 1 (a sensitivity peak), got {peak!r}")
    return ZoneSpec(peak=peak, points=whole(t.get("points", ZoneSpec.points), "constraints.zone.points", source, 10),
                    mimo=_zone_mimo(t.get("mimo", False), peak, source))


def _zone_mimo(v: Any, peak: float, source: str) -> float | None:
    """``constraints.zone.mimo``: ``true`` (the channels' ``peak``), ``false`` (none) or a bound > 1."""
    if v is True:
        return peak
    if v is False:
        return None
    bad = f"{source}: constraints.zone.mimo must be true, false or a bound > 1, got {v!r}"
    if not isinstance(v, (int, float)):
        raise ParameterError(bad)
    bound = float(v)
    if not (bound > 1.0 and bound < float("inf")):
        raise ParameterError(bad)
    return bound


def _initial_set(t: Mapping[str, Any], key: str, source: str, x0_given: bool) -> tuple[str, tuple[float, ...] | None]:
    """``(set, widths)``: ``x0``, or a box or an ellipsoid of initial displacements (m)."""
    given = [k for k in ("box", "ellipsoid") if k in t]
    if len(given) > 1 or (given and "set" in t and t["set"] != given[0]):
        raise ParameterError(f"{source}: {key}set: give one initial set (set = \"x0\", box or ellipsoid)")
    if not given:
        choice(t.get("set", "x0"), key + "set", source, ("x0",))
        if not x0_given:
            raise ParameterError(f"{source}: {key}set x0 needs design.x0")
        return "x0", None
    widths = numbers(t[given[0]], key + given[0], source)
    if any(w < 0 for w in widths):
        raise ParameterError(f"{source}: {key}{given[0]} must be >= 0 (m)")
    return given[0], widths


def _models(raw: Any, key: str, source: str) -> tuple[str, ...]:
    """The ``model`` entry (a name, ``"both"`` or a list of them) as distinct models, in order."""
    models: list[str] = []
    for nm in raw if isinstance(raw, list) else [raw]:
        for v in (("lti", "ltp") if nm == "both" else (choice(nm, key + "model", source, MODELS + ("both",)),)):
            if v not in models:
                models.append(v)
    if not models:
        raise ParameterError(f"{source}: {key}model must name at least one model (lti, ltp, nonlinear)")
    return tuple(models)


def _output_limit(t: Mapping[str, Any], name: str, extra: set[str], source: str, x0_given: bool,
                  sampled: bool) -> dict[str, Any]:
    """The fields of :class:`OutputLimitSpec` from the ``current``, ``gap`` or ``voltage`` table."""
    key = f"constraints.{name}."
    check_keys(t, _LIMIT_KEYS | extra, key, source)
    d = OutputLimitSpec
    kind, widths = _initial_set(t, key, source, x0_given)
    method = choice(t.get("method", "ellipsoid" if kind == "ellipsoid" else "trajectory"), key + "method", source,
                    ("trajectory", "ellipsoid"))
    if method == "trajectory" and kind == "ellipsoid":
        raise ParameterError(f"{source}: {key}method trajectory needs points (x0 or a box); an ellipsoid set "
                             "uses method = \"ellipsoid\"")
    horizon = positive(t.get("horizon_s", d.horizon_s), key + "horizon_s", source)
    step = positive(t.get("step_s", d.step_s), key + "step_s", source)
    models = _models(t.get("model", "lti"), key, source)
    ltp_horizon = positive(t.get("ltp_horizon_s", horizon), key + "ltp_horizon_s", source)
    nl_horizon = positive(t.get("nonlinear_horizon_s", ltp_horizon), key + "nonlinear_horizon_s", source)
    if models != ("lti",):
        shown = "+".join(models)
        if method != "trajectory":
            raise ParameterError(f"{source}: {key}model {shown} bounds the sampled response on the time-periodic "
                                 "or nonlinear model: it needs method = \"trajectory\" (no invariant ellipsoid there)")
        if not sampled:
            raise ParameterError(f"{source}: {key}model {shown} is for a sampled loop (loop.digital)")
    verify = choice(t.get("verify_model", d.verify_model), key + "verify_model", source, ("none", "ltp", "nonlinear"))
    if verify != "none" and models == ("lti",):
        raise ParameterError(f"{source}: {key}verify_model tightens the rows on the time-varying models: it "
                             "needs model = \"ltp\", \"nonlinear\" or \"both\"")
    return {"set": kind, "widths": widths, "method": method, "horizon_s": horizon, "step_s": step, "models": models,
            "ltp_horizon_s": ltp_horizon, "nonlinear_horizon_s": nl_horizon, "verify_model": verify,
            "verify_rounds": whole(t.get("verify_rounds", d.verify_rounds), key + "verify_rounds", source, 0),
            "phases": whole(t.get("phases", d.phases), key + "phases", source, 0),
            "verify_phases": whole(t.get("verify_phases", d.verify_phases), key + "verify_phases", source, 1)}
