"""Machine files: a whole plant -- a rotor on one or more radial bearings -- described in TOML.

A machine file names the rotor (mass, inertias, spin), its bearings (each a bearing topology,
see :mod:`mancal.model.topology`, at an axial position), the sensor planes, optional passive
supports and the excitation of the coils. ``mancal derive --topology FILE --out DIR`` derives
it (:mod:`mancal.derive.machine`) and writes a model package into ``DIR``
(:mod:`mancal.derive.package`). This module only reads and validates; it needs no SymPy.

Format
------
A TOML document with ``kind = "machine"``::

    kind = "machine"
    name = "eight_pole_rotor"            # optional, defaults to the file's stem
    description = "rigid rotor on two 8-pole AMBs"

    [rotor]
    mass = 10.0                          # kg
    I_xx = 0.10                          # kg m^2, transverse inertias (omit both: point mass)
    I_yy = 0.10
    I_zz = 0.01                          # kg m^2, polar inertia (default 0)
    spin = 0.0                           # rad/s, rotor speed (DC excitation only)

    [[bearings]]
    name = "a"                           # a name (letters, digits, _)
    position = -0.12                     # m, axial position from the centre of gravity
    topology = "eight_pole"              # shipped name, path relative to this file, a name
                                         # of [topologies.NAME] below, or an inline table
    load = [0.0, -40.0]                  # optional: N, a constant external force (f_x, f_y) on
                                         # the rotor at the bearing's plane
    # phases = [{ topology = "...", waveform = "sin" }, ...]   # instead of topology: several
                                         # separately solved networks whose forces add

    [[sensors]]                          # a rigid rotor needs exactly two sensor planes
    name = "c"
    position = -0.15                     # m

    [[supports]]                         # optional passive radial supports (isotropic)
    name = "axial"
    position = -0.2                      # m
    stiffness = 1.0e3                    # N/m
    damping = 3.0                        # N s/m

    [gravity]                            # optional: the rotor's weight at its centre of gravity
    g = 9.80665                          # m/s^2 (the default)
    direction = [0, -1]                  # (x, y) radial direction of gravity, normalised

    [excitation]                         # optional; kind = "dc" (the default) or:
    kind = "magnetizing"                 # the thesis's AC supply (SPEC 2.1)
    w = 753.98                           # rad/s, electrical supply frequency
    slip = 0.05
    tau_r = 2.45e-3                      # s, L_r / R_r
    tau_mag = 2.508e-2                   # s, L_mag / R_r
    pole_pairs = 2                       # rotor speed (1 - slip) w / pole_pairs

    [topologies.phase_b]                 # optional named inline topologies
    # ... the keys of a topology file (kind may be left out)

A ``[rotor]`` with ``mass`` alone (no ``I_xx``, ``I_yy``, ``I_zz``, ``spin``) is a point mass: two
degrees of freedom ``[x, y]`` (states ``[x, y, x', y']``), ``m q'' = f(q, i)`` with the force of
its one ``[[bearings]]`` entry (whose ``position`` may be left out) and of its supports (whose
``position`` may be left out too: a support acts at the mass wherever it is; by default the
bearing's); at most one ``[[sensors]]`` plane, which reads ``(x, y)`` (``position`` optional, by default the
bearing's). The shipped ``three_pole_mass`` and ``eight_pole_mass`` are such machines.

With ``kind = "magnetizing"`` every coil's magnetizing current is
``alpha (bias + C u) wave(w t + beta)``, ``alpha = |H(j w)|``, ``beta = arg H(j w)`` of the
magnetizing circuit, ``wave`` the phase's waveform (``sin``, the default, or ``cos``: phases in
quadrature). Gravity and the bearings' ``load`` become parameters of the derived package
(``gravity.g``, ``gravity.direction_x``, ``gravity.direction_y``, ``<bearing>.load_x``,
``<bearing>.load_y``), so that they can be varied like any other; the loaded operating point is
:mod:`mancal.model.operating_point`. A bearing topology file (``kind = "topology"``) is also accepted: a single bearing
on a point mass (2 DOF), whose mass is the required key ``[rotor] mass`` of that file.

Every error is a :class:`~mancal.errors.ParameterError` whose message starts with the file and
names the key (``bearings[1].position``, ``rotor.I_xx``, ``topologies.phase_b: poles[0].area``).

Examples
--------
>>> m = load_machine("eight_pole_rotor")
>>> [b.name for b in m.bearings], m.dof, [s.name for s in m.sensors]
(['a', 'b'], 4, ['c', 'd'])
>>> m.bearings[0].phases[0].topology.name
'eight_pole'
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from mancal.errors import ParameterError
from mancal.model.tomlfile import (array, check_keys, choice, nonnegative, number, numbers, read_toml, required,
                                   resolve_file, table)
from mancal.model.tomlfile import identifier as _identifier, in_range, positive as _positive, string as _string
from mancal.model.topology import TOPOLOGY_DIR, Topology, parse_topology, topology_path

__all__ = [
    "Phase", "BearingSpec", "SensorPlane", "Support", "Excitation", "Rotor", "Gravity", "Machine",
    "load_machine", "parse_machine", "machine_path", "shipped_machines", "MACHINE_DIR", "WAVEFORMS",
]

#: Folder of the shipped machine files (``mancal/model/data/machines/*.toml``).
MACHINE_DIR = Path(__file__).parent / "data" / "machines"
#: Waveforms of a phase's magnetizing current, as functions of the electrical angle.
WAVEFORMS = ("sin", "cos")

_TOP_KEYS = {"kind", "name", "description", "rotor", "bearings", "sensors", "supports",
             "excitation", "topologies", "gravity"}
_ROTOR_KEYS = {"mass", "I_xx", "I_yy", "I_zz", "spin"}
_BEARING_KEYS = {"name", "position", "topology", "phases", "load"}
_GRAVITY_KEYS = {"g", "direction"}
#: Standard gravity (m/s^2), the default of ``[gravity] g``.
STANDARD_GRAVITY = 9.80665
_PHASE_KEYS = {"name", "topology", "waveform"}
_SENSOR_KEYS = {"name", "position"}
_SUPPORT_KEYS = {"name", "position", "stiffness", "damping"}
_EXCITATION_KEYS = {"kind", "w", "slip", "tau_r", "tau_mag", "pole_pairs"}


@dataclass(frozen=True)
class Phase:
    """One separately solved network of a bearing: a topology and its current waveform."""

    name: str
    topology: Topology
    waveform: str = "sin"


@dataclass(frozen=True)
class BearingSpec:
    """A radial bearing: ``phases`` (one or more networks) acting at axial ``position`` (m)."""

    name: str
    position: float
    phases: tuple[Phase, ...]
    #: Constant external force (f_x, f_y) (N) on the rotor at the bearing's plane, or ``None``.
    load: tuple[float, float] | None = None

    @property
    def inputs(self) -> tuple[str, ...]:
        """The bearing's control inputs: every phase's, in order of first appearance."""
        out: list[str] = []
        for ph in self.phases:
            out += [u for u in ph.topology.inputs if u not in out]
        return tuple(out)


@dataclass(frozen=True)
class SensorPlane:
    """A displacement sensor plane at axial ``position`` (m) reading x and y."""

    name: str
    position: float


@dataclass(frozen=True)
class Support:
    """A passive isotropic radial support: ``stiffness`` (N/m), ``damping`` (N s/m) at ``position``."""

    name: str
    position: float
    stiffness: float
    damping: float


@dataclass(frozen=True)
class Excitation:
    """How the coils are fed: ``"dc"``, or ``"magnetizing"`` (SPEC 2.1) with its constants.

    ``w`` rad/s, ``slip``, ``tau_r`` and ``tau_mag`` s, ``pole_pairs``; all zero for DC.
    """

    kind: str = "dc"
    w: float = 0.0
    slip: float = 0.0
    tau_r: float = 0.0
    tau_mag: float = 0.0
    pole_pairs: float = 0.0


@dataclass(frozen=True)
class Rotor:
    """Rotor mass (kg), transverse inertias ``I_xx``, ``I_yy`` (kg m^2; ``None``: a point mass),
    polar inertia ``I_zz`` (kg m^2) and spin (rad/s, DC excitation)."""

    mass: float
    I_xx: float | None = None
    I_yy: float | None = None
    I_zz: float = 0.0
    spin: float = 0.0


@dataclass(frozen=True)
class Gravity:
    """Gravity on the rotor's mass at its centre of gravity: ``g`` (m/s^2) along the unit
    radial ``direction`` (x, y)."""

    g: float = STANDARD_GRAVITY
    direction: tuple[float, float] = (0.0, -1.0)


@dataclass(frozen=True)
class Machine:
    """A validated machine (SI units).

    Attributes
    ----------
    name, description, source : str
    kind : str
        ``"machine"`` or ``"topology"`` (a topology file on a point mass).
    rotor : Rotor
    bearings : tuple of BearingSpec
    sensors : tuple of SensorPlane
    supports : tuple of Support
    excitation : Excitation
    sha256 : str
        Hex digest of the source file's bytes.
    includes : tuple of (str, str)
        ``(file name, sha256)`` of every topology file the machine references.
    gravity : Gravity or None
        The ``[gravity]`` table, ``None`` without one (the rotor's weight is not modelled).
    """

    name: str
    description: str
    source: str
    kind: str
    rotor: Rotor
    bearings: tuple[BearingSpec, ...]
    sensors: tuple[SensorPlane, ...]
    supports: tuple[Support, ...]
    excitation: Excitation
    sha256: str
    includes: tuple[tuple[str, str], ...] = ()
    gravity: Gravity | None = None

    @property
    def loaded(self) -> bool:
        """Whether the machine states gravity or a bearing load (its model has a loaded operating point)."""
        return self.gravity is not None or any(b.load is not None for b in self.bearings)

    @property
    def dof(self) -> int:
        """Degrees of freedom: 4 for a rigid rotor, 2 for a point mass."""
        return 2 if self.rotor.I_xx is None else 4


def shipped_machines() -> list[str]:
    """Names of the shipped machine files.

    Returns
    -------
    list of str
        The names, sorted, as :func:`load_machine` accepts them.

    Examples
    --------
    >>> shipped_machines()
    ['eight_pole_horizontal', 'eight_pole_mass', 'eight_pole_rotor', 'thesis', 'three_pole_mass']
    """
    return sorted(p.stem for p in MACHINE_DIR.glob("*.toml"))


def machine_path(name: str) -> Path:
    """Path of a shipped machine (or, failing that, shipped topology) file by name.

    Parameters
    ----------
    name : str
        The shipped name (no ``.toml`` suffix).

    Returns
    -------
    pathlib.Path
        The machine file, or the topology file of that name.

    Raises
    ------
    ParameterError
        Neither a shipped machine nor a shipped topology has that name.

    Examples
    --------
    >>> machine_path("thesis").name
    'thesis.toml'
    """
    path = MACHINE_DIR / f"{name}.toml"
    if path.is_file():
        return path
    try:
        return topology_path(name)
    except ParameterError:
        raise ParameterError(f"unknown machine {name!r}: shipped machines are "
                             f"{', '.join(shipped_machines())} (shipped topologies are accepted "
                             "too), or give the path of a TOML file") from None


def load_machine(machine: str | Path) -> Machine:
    """Load and validate a machine file (or a topology file with ``[rotor] mass``).

    Parameters
    ----------
    machine : str or Path
        A shipped machine's name (see :func:`shipped_machines`) or the path of a TOML file.

    Returns
    -------
    Machine
        The rotor, its bearings with their topologies, the sensors, supports and excitation.

    Raises
    ------
    ParameterError
        The file is missing or unreadable, or its content is invalid; the message names the
        file and the key.

    Examples
    --------
    >>> m = load_machine("thesis")
    >>> m.excitation.kind, [ph.waveform for ph in m.bearings[0].phases]
    ('magnetizing', ['sin', 'cos'])
    """
    path, shown = resolve_file(machine, "machine file", machine_path)
    data = read_toml(path, shown, "machine file")
    return parse_machine(data, source=str(path), base=path.parent,
                         sha256=hashlib.sha256(path.read_bytes()).hexdigest())


def parse_machine(data: Mapping[str, Any], source: str = "<machine>", base: Path | None = None,
                  sha256: str = "") -> Machine:
    """Validate a parsed machine (or topology) document and build the :class:`Machine`.

    Parameters
    ----------
    data : mapping
        The document, as :func:`tomllib.loads` returns it.
    source : str
        Where it came from; every error message starts with it.
    base : Path, optional
        Folder that relative topology paths are resolved against (default: the current one).
    sha256 : str
        Digest of the file's bytes, recorded in the result.

    Returns
    -------
    Machine
        The rotor, its bearings with their topologies, the sensors, supports and excitation.

    Raises
    ------
    ParameterError
        A missing, unknown or invalid key, named as ``table.key`` or ``bearings[k].key``.

    Examples
    --------
    >>> doc = {"kind": "machine", "rotor": {"mass": 2.0},
    ...        "bearings": [{"name": "b", "position": 0.0, "topology": "three_pole"}]}
    >>> parse_machine(doc, source="inline").dof
    2
    >>> try:
    ...     parse_machine({**doc, "rotor": {"mass": -2.0}}, source="inline")
    ... except ParameterError as exc:
    ...     print(exc)
    inline: rotor.mass must be positive, got -2.0
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: a machine document must be a table")
    kind = data.get("kind")
    if kind == "topology":
        return _from_topology(data, source, sha256)
    if kind != "machine":
        raise ParameterError(f"{source}: key 'kind' must be \"machine\" (or \"topology\" for a single "
                             f"bearing on a point mass), got {kind!r}")
    check_keys(data, _TOP_KEYS, "", source)
    name = _string(data.get("name", Path(source).stem), "name", source)
    description = _string(data.get("description", ""), "description", source)
    rotor = _rotor(table(data, "rotor", source), source)
    excitation = _excitation(data.get("excitation", {"kind": "dc"}), source)
    if excitation.kind == "magnetizing" and "spin" in data["rotor"]:
        raise ParameterError(f"{source}: rotor.spin is set by the magnetizing excitation "
                             "((1 - slip) w / pole_pairs); remove it")
    local = data.get("topologies", {})
    if not isinstance(local, Mapping):
        raise ParameterError(f"{source}: topologies must be a table of named topology tables")
    topologies = _TopologyResolver(local, Path(".") if base is None else base, source)
    bearings = _bearings(data.get("bearings"), rotor, excitation, topologies, source)
    # A point mass's one sensor plane reads its (x, y) wherever it is: by default at the bearing.
    at = None if rotor.I_xx is not None else bearings[0].position
    sensors = _unique(tuple(_sensor(e, f"sensors[{k}]", source, at)
                            for k, e in enumerate(array(data, "sensors", source))), "sensors", "sensor", source)
    supports = _unique(tuple(_support(e, f"supports[{k}]", source, at)
                             for k, e in enumerate(array(data, "supports", source))), "supports", "support", source)
    _check_planes(rotor, bearings, sensors, source)
    names = [b.name for b in bearings] + [s.name for s in supports] + [s.name for s in sensors]
    for n in names:
        if names.count(n) > 1:
            raise ParameterError(f"{source}: the name {n!r} is used by more than one bearing, sensor or "
                                 "support (names prefix the parameters)")
    return Machine(name=name, description=description, source=source, kind="machine", rotor=rotor,
                   bearings=bearings, sensors=sensors, supports=supports, excitation=excitation,
                   sha256=sha256, includes=tuple(sorted(topologies.includes.items())),
                   gravity=_gravity(data, source))


class _TopologyResolver:
    """A bearing's ``topology`` value (a table, a ``[topologies]`` name, a shipped name or a path)
    as a :class:`Topology`, each parsed once; the included files' digests kept in ``includes``."""

    def __init__(self, local: Mapping[str, Any], base: Path, source: str):
        self.local, self.base, self.source = local, base, source
        self.includes: dict[str, str] = {}
        self.cache: dict[str, Topology] = {}

    def __call__(self, value: Any, where: str) -> Topology:
        source, local = self.source, self.local
        if isinstance(value, Mapping):
            return _inline(value, f"{source}: {where}", Path(source).stem)
        if not isinstance(value, str) or not value:
            raise ParameterError(f"{source}: {where} must be a topology name, a path or a table, "
                                 f"got {value!r}")
        if value in self.cache:
            return self.cache[value]
        if value in local:
            if not isinstance(local[value], Mapping):
                raise ParameterError(f"{source}: topologies.{value} must be a table")
            top = _inline(local[value], f"{source}: topologies.{value}", value)
        else:
            looks_like_path = value.endswith(".toml") or "/" in value or "\\" in value
            try:
                if looks_like_path:
                    path, shown = resolve_file(self.base / value, "topology file", topology_path)
                else:
                    path, shown = topology_path(value), value
                doc = read_toml(path, shown, "topology file")
            except ParameterError as exc:
                raise ParameterError(f"{source}: {where}: {exc}") from None
            top = parse_topology(doc, source=f"{source}: {where} ({path.name})")
            self.includes[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
        self.cache[value] = top
        return top


def _bearings(raw: Any, rotor: Rotor, excitation: Excitation, topology: _TopologyResolver,
              source: str) -> tuple[BearingSpec, ...]:
    """The ``[[bearings]]`` entries, each with one topology or several phases."""
    if not isinstance(raw, list) or not raw:
        raise ParameterError(f"{source}: bearings must be a non-empty array of tables ([[bearings]])")
    bearings: list[BearingSpec] = []
    for k, entry in enumerate(raw):
        where = f"bearings[{k}]"
        if not isinstance(entry, Mapping):
            raise ParameterError(f"{source}: {where} must be a table")
        check_keys(entry, _BEARING_KEYS, f"{where}.", source)
        bname = _identifier(required(entry, "name", f"{where}.", source), f"{where}.name", source)
        if any(b.name == bname for b in bearings):
            raise ParameterError(f"{source}: {where}.name {bname!r} is used by an earlier bearing")
        # a point mass has one bearing, at 0 unless given; a rigid rotor needs each position
        position = in_range(number(entry.get("position", 0.0) if rotor.I_xx is None
                                   else required(entry, "position", f"{where}.", source), f"{where}.position",
                                   source), f"{where}.position", source, "position")
        if ("topology" in entry) == ("phases" in entry):
            raise ParameterError(f"{source}: {where} needs exactly one of topology (one network) "
                                 "or phases (several networks)")
        phases = ((Phase("", topology(entry["topology"], f"{where}.topology"), "sin"),) if "topology" in entry
                  else _phases(entry["phases"], where, topology, source))
        if excitation.kind == "dc" and any(p.waveform != "sin" for p in phases):
            raise ParameterError(f"{source}: {where}.phases: a waveform needs excitation.kind = "
                                 "\"magnetizing\" (DC coils carry their currents as given)")
        load = _force(entry["load"], f"{where}.load", source) if "load" in entry else None
        bearings.append(BearingSpec(bname, position, phases, load))
    return tuple(bearings)


def _phases(rawp: Any, where: str, topology: _TopologyResolver, source: str) -> tuple[Phase, ...]:
    """A bearing's ``phases`` array; one phase is the bearing's one network (no name)."""
    if not isinstance(rawp, list) or not rawp:
        raise ParameterError(f"{source}: {where}.phases must be a non-empty array of tables")
    plist: list[Phase] = []
    for j, ph in enumerate(rawp):
        pw = f"{where}.phases[{j}]"
        if not isinstance(ph, Mapping):
            raise ParameterError(f"{source}: {pw} must be a table")
        check_keys(ph, _PHASE_KEYS, f"{pw}.", source)
        pname = _identifier(ph.get("name", "ABCDEFGH"[j] if j < 8 else f"P{j}"), f"{pw}.name", source)
        if any(p.name == pname for p in plist):
            raise ParameterError(f"{source}: {pw}.name {pname!r} is used by an earlier phase")
        wave = choice(ph.get("waveform", "sin"), f"{pw}.waveform", source, WAVEFORMS)
        plist.append(Phase(pname, topology(required(ph, "topology", f"{pw}.", source), f"{pw}.topology"), wave))
    return tuple(plist) if len(plist) > 1 else (Phase("", plist[0].topology, plist[0].waveform),)


def _unique(entries: tuple, key: str, what: str, source: str) -> tuple:
    """``entries`` (sensors or supports), refusing a name used twice."""
    for k, e in enumerate(entries):
        if any(o.name == e.name for o in entries[:k]):
            raise ParameterError(f"{source}: {key}[{k}].name {e.name!r} is used by an earlier {what}")
    return entries


def _check_planes(rotor: Rotor, bearings: tuple[BearingSpec, ...], sensors: tuple[SensorPlane, ...],
                  source: str) -> None:
    """A rigid rotor needs two sensor planes at two heights; a point mass one bearing, one plane at most."""
    if rotor.I_xx is not None:
        if len(sensors) != 2:
            raise ParameterError(f"{source}: sensors: a rigid rotor (4 DOF) needs exactly two sensor "
                                 f"planes, got {len(sensors)}")
        if sensors[0].position == sensors[1].position:
            raise ParameterError(f"{source}: sensors[1].position equals sensors[0].position: two "
                                 "planes at one height cannot tell tilt from translation")
        return
    if len(bearings) != 1:
        raise ParameterError(f"{source}: rotor.I_xx and rotor.I_yy are missing: a rotor without transverse "
                             f"inertias is a point-mass rotor, which carries exactly one bearing, and "
                             f"bearings has {len(bearings)}; give rotor.I_xx and rotor.I_yy (kg m^2) for a "
                             "rigid rotor on several bearings")
    if len(sensors) > 1:
        raise ParameterError(f"{source}: sensors: a point-mass rotor has at most one sensor plane, "
                             f"got {len(sensors)}")


def _from_topology(data: Mapping[str, Any], source: str, sha256: str) -> Machine:
    """A topology file alone: its bearing on a point mass, ``[rotor] mass`` required."""
    rest = {k: v for k, v in data.items() if k != "rotor"}
    if "rotor" not in data and Path(source).parent == TOPOLOGY_DIR:
        name = Path(source).stem
        raise ParameterError(f"{name!r} is a shipped bearing topology, which has no rotor: derive a machine that "
                             f"carries it, a machine file (kind = \"machine\", [rotor] mass = ..., [[bearings]] "
                             f"name = \"a\", topology = \"{name}\") or a copy of {source} with [rotor] mass = ... "
                             "(kg), or a shipped machine (" + ", ".join(shipped_machines()) + ")")
    if "rotor" not in data:
        raise ParameterError(f"{source}: missing table [rotor] (with key mass): a topology alone is "
                             "derived as one bearing on a point mass; add [rotor] mass = ... (kg) or "
                             "write a machine file (kind = \"machine\")")
    rot = data["rotor"]
    if not isinstance(rot, Mapping):
        raise ParameterError(f"{source}: rotor must be a table")
    check_keys(rot, {"mass"}, "rotor.", source)
    mass = in_range(_positive(required(rot, "mass", "rotor.", source), "rotor.mass", source), "rotor.mass", source)
    top = parse_topology(rest, source=source)
    bearing = BearingSpec(top.name if top.name.isidentifier() else "bearing", 0.0,
                          (Phase("", top, "sin"),))
    return Machine(name=top.name, description=top.description, source=source, kind="topology",
                   rotor=Rotor(mass=mass), bearings=(bearing,), sensors=(), supports=(),
                   excitation=Excitation(), sha256=sha256)


def _inline(value: Mapping[str, Any], source: str, default_name: str) -> Topology:
    doc = dict(value)
    doc.setdefault("kind", "topology")
    doc.setdefault("name", default_name)
    return parse_topology(doc, source=source)


def _rotor(rot: Mapping[str, Any], source: str) -> Rotor:
    check_keys(rot, _ROTOR_KEYS, "rotor.", source)
    mass = in_range(_positive(required(rot, "mass", "rotor.", source), "rotor.mass", source), "rotor.mass", source)
    if ("I_xx" in rot) != ("I_yy" in rot):
        raise ParameterError(f"{source}: rotor: give both I_xx and I_yy (a rigid rotor) or neither "
                             "(a point mass)")
    if "I_xx" not in rot:
        for key in ("I_zz", "spin"):
            if key in rot:
                raise ParameterError(f"{source}: rotor.{key} needs a rigid rotor (rotor.I_xx, I_yy)")
        return Rotor(mass=mass)
    ixx = in_range(_positive(rot["I_xx"], "rotor.I_xx", source), "rotor.I_xx", source)
    iyy = in_range(_positive(rot["I_yy"], "rotor.I_yy", source), "rotor.I_yy", source)
    izz = in_range(nonnegative(rot.get("I_zz", 0.0), "rotor.I_zz", source), "rotor.I_zz", source, "machine.rotor.I_zz")
    spin = in_range(number(rot.get("spin", 0.0), "rotor.spin", source), "rotor.spin", source)
    return Rotor(mass=mass, I_xx=ixx, I_yy=iyy, I_zz=izz, spin=spin)


def _excitation(value: Any, source: str) -> Excitation:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{source}: excitation must be a table")
    check_keys(value, _EXCITATION_KEYS, "excitation.", source)
    kind = value.get("kind", "dc")
    if kind == "dc":
        extra = sorted(set(value) - {"kind"})
        if extra:
            raise ParameterError(f"{source}: excitation.{extra[0]} needs excitation.kind = \"magnetizing\"")
        return Excitation()
    if kind != "magnetizing":
        raise ParameterError(f"{source}: excitation.kind must be \"dc\" or \"magnetizing\", got {kind!r}")
    vals = {}
    for key in ("w", "slip", "tau_r", "tau_mag", "pole_pairs"):
        vals[key] = in_range(_positive(required(value, key, "excitation.", source), f"excitation.{key}", source),
                             f"excitation.{key}", source)
    if vals["slip"] >= 1:
        raise ParameterError(f"{source}: excitation.slip must be below 1, got {vals['slip']!r}")
    return Excitation(kind="magnetizing", **vals)


def _force(value: Any, key: str, source: str) -> tuple[float, float]:
    """A constant radial force ``[f_x, f_y]`` (N)."""
    fx, fy = numbers(value, key, source, 2)
    return (fx, fy)


def _gravity(data: Mapping[str, Any], source: str) -> Gravity | None:
    """The optional ``[gravity]`` table: ``g`` (m/s^2, default standard gravity) along ``direction``."""
    if "gravity" not in data:
        return None
    grav = table(data, "gravity", source)
    check_keys(grav, _GRAVITY_KEYS, "gravity.", source)
    g = in_range(nonnegative(grav.get("g", STANDARD_GRAVITY), "gravity.g", source), "gravity.g", source)
    dx, dy = numbers(required(grav, "direction", "gravity.", source), "gravity.direction", source, 2)
    norm = math.hypot(dx, dy)
    if not norm > 0 or not math.isfinite(norm):
        raise ParameterError(f"{source}: gravity.direction must be a non-zero (x, y) vector, got {[dx, dy]!r}")
    if abs(norm - 1.0) > 1e-6:
        # A direction, not a magnitude: g carries the size; a vector far from unit length is a slip.
        raise ParameterError(f"{source}: gravity.direction must be a unit vector (its length is {norm:.6g}); "
                             "give the size in gravity.g")
    return Gravity(g=g, direction=(dx / norm, dy / norm))


def _sensor(entry: Any, where: str, source: str, default_position: float | None = None) -> SensorPlane:
    """A ``[[sensors]]`` entry; ``position`` is required unless ``default_position`` is given."""
    if not isinstance(entry, Mapping):
        raise ParameterError(f"{source}: {where} must be a table")
    check_keys(entry, _SENSOR_KEYS, f"{where}.", source)
    name = _identifier(required(entry, "name", f"{where}.", source), f"{where}.name", source)
    raw = (required(entry, "position", f"{where}.", source) if default_position is None
           else entry.get("position", default_position))
    position = number(raw, f"{where}.position", source)
    return SensorPlane(name, in_range(position, f"{where}.position", source, "position"))


def _support(entry: Any, where: str, source: str, default_position: float | None = None) -> Support:
    """A ``[[supports]]`` entry; ``position`` is required unless ``default_position`` is given (a point mass)."""
    if not isinstance(entry, Mapping):
        raise ParameterError(f"{source}: {where} must be a table")
    check_keys(entry, _SUPPORT_KEYS, f"{where}.", source)
    name = _identifier(entry.get("name", f"support{where[9:-1]}"), f"{where}.name", source)
    raw = (required(entry, "position", f"{where}.", source) if default_position is None
           else entry.get("position", default_position))
    pos = in_range(number(raw, f"{where}.position", source), f"{where}.position", source, "position")
    k, c = (in_range(nonnegative(entry.get(key, 0.0), f"{where}.{key}", source), f"{where}.{key}", source,
                     f"supports.{key}") for key in ("stiffness", "damping"))
    return Support(name, pos, k, c)
