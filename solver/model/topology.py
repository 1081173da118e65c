"""Topology files: a radial bearing's magnetic circuit, described in TOML (SPEC section 9.1).

A topology file says which poles a bearing has, where they are, how they are wound and how the
coils are fed. :mod:`mancal.derive.topology` turns it into a model from first principles
(reluctance network, co-energy, forces, linearisation, inductances). This module only reads
and validates the file; it needs no SymPy.

Format
------
A TOML document with ``kind = "topology"``::

    kind = "topology"
    name = "horseshoe-pair"              # optional, defaults to the file's stem
    description = "two opposite horseshoes along x"   # optional
    inputs = ["u_x"]                     # names of the control inputs (may be empty)

    [magnetic]
    gap = 5.0e-4                         # m, nominal air gap h (rotor centred)
    B_sat = 1.2                          # T, saturation flux density bounding every pole
    mu0 = 1.2566370614359173e-06         # H/m, optional (default 4 pi 1e-7)
    leakage_factor = 1.0                 # optional, >= 1: flux linked by a coil / its gap flux
    leakage_permeance = 1.0e-7           # H, optional: between neighbouring pole tips
    fringing_factor = 1.0                # optional, >= 1: effective gap area / pole face area

    [[coils]]
    name = "x+"
    bias = 2.0                           # A, bias current
    control = { u_x = 1.0 }              # A per unit input: i = bias + sum_j c_j u_j
    resistance = 1.0                     # ohm, optional (default DEFAULT_COIL_RESISTANCE)

    [[coils]]
    name = "x-"
    bias = 2.0
    control = { u_x = -1.0 }

    [[poles]]                            # any number (>= 2), any angles
    angle = -22.5                        # degrees, pole axis from the x axis
    area = 8.0e-4                        # m^2, pole face area
    turns = 120                          # turns on this pole
    coil = "x+"                          # the coil whose current drives it
    polarity = 1                         # winding sense s = +1 (N) or -1 (S)
    # iron = { length = 0.03, area = 8.0e-4, mu_r = 4000 }   # optional pole body

    # ... further [[poles]]; every coil drives at least one pole.

    # [yoke]                             # optional: the back iron joining the pole roots
    # length = 0.2                       # m, mean yoke path length (whole circumference)
    # area = 6.0e-4                      # m^2, yoke cross-section
    # mu_r = 4000

Conventions: the gap of pole ``k`` at rotor displacement ``(x, y)`` is
``h - x cos(theta_k) - y sin(theta_k)``; a pole's MMF is ``polarity * turns * i_coil``; the
coil current is ``bias + sum_j control[j] * u_j`` (so differential pairs, the thesis's phases,
3-pole and bias-free schemes are all expressible). Neighbours are taken around the stator in
the order of the pole angles (modulo 360 degrees): the yoke is split into one segment per pair of
neighbouring poles, each of the whole ``yoke.length`` times its angular spacing over 360 degrees;
``leakage_permeance`` (Wb/A = H) joins the tips of each pair of neighbouring poles. Every error is a
:class:`~mancal.errors.ParameterError` whose message starts with the file and names the key
(``poles[3].turns``, ``coils[0].control.u_q``, ``magnetic.gap``).

Examples
--------
>>> import mancal.model.topology as topo
>>> t = topo.load_topology("eight_pole")
>>> len(t.poles), t.inputs, [c.name for c in t.coils][:2]
(8, ('u_x', 'u_y'), ['x+', 'y+'])
>>> t.poles[0].angle, t.poles[0].polarity
(-22.5, 1)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from mancal.errors import ParameterError
from mancal.model.tomlfile import check_keys as _check_keys, number as _number, read_toml, resolve_file, table as _table
from mancal.model.tomlfile import identifier as _identifier, in_range, positive as _positive, required
from mancal.model.tomlfile import string as _string

__all__ = [
    "IronPath", "Pole", "Coil", "Topology", "DEFAULT_COIL_RESISTANCE",
    "load_topology", "parse_topology", "shipped_topologies", "topology_path", "TOPOLOGY_DIR",
]

#: Folder of the shipped topology files (``mancal/model/data/topologies/*.toml``).
TOPOLOGY_DIR = Path(__file__).parent / "data" / "topologies"
MU0 = 4e-7 * math.pi
#: A coil's resistance (ohm) when its file gives none: a 240-turn horseshoe coil of 1 mm^2
#: copper with 0.15 m per turn has 36 m of wire, 0.017 ohm mm^2/m * 36 m / 1 mm^2 = 0.62 ohm;
#: 1 ohm is the round figure of that size (a small industrial AMB coil, a few tenths to a few ohm).
DEFAULT_COIL_RESISTANCE = 1.0
#: Largest topology file read (bytes); a topology is a few kB.

_TOP_KEYS = {"kind", "name", "description", "inputs", "magnetic", "coils", "poles", "yoke"}
_MAGNETIC_KEYS = {"gap", "B_sat", "mu0", "leakage_factor", "leakage_permeance", "fringing_factor"}
_COIL_KEYS = {"name", "bias", "control", "resistance"}
_POLE_KEYS = {"angle", "area", "turns", "coil", "polarity", "iron"}
_IRON_KEYS = {"length", "area", "mu_r"}


@dataclass(frozen=True)
class IronPath:
    """An iron path: ``length`` (m), cross-section ``area`` (m^2), relative permeability ``mu_r``.

    Its reluctance is ``length / (mu0 mu_r area)``.
    """

    length: float
    area: float
    mu_r: float


@dataclass(frozen=True)
class Pole:
    """One pole: axis ``angle`` (degrees), face ``area`` (m^2), ``turns``, driving ``coil``,
    winding sense ``polarity`` (+1 or -1) and an optional pole body ``iron``."""

    angle: float
    area: float
    turns: float
    coil: str
    polarity: int
    iron: IronPath | None = None

    @property
    def theta(self) -> float:
        """Axis angle in radians."""
        return math.radians(self.angle)


@dataclass(frozen=True)
class Coil:
    """One coil: its current is ``bias + sum_j control[j] * u_j`` (A), ``control`` aligned
    with :attr:`Topology.inputs`; ``resistance`` (ohm) is its winding's DC resistance, the
    ``R`` of the coil equation ``v = R i + d psi/dt`` (default :data:`DEFAULT_COIL_RESISTANCE`)."""

    name: str
    bias: float
    control: tuple[float, ...]
    resistance: float = DEFAULT_COIL_RESISTANCE


@dataclass(frozen=True)
class Topology:
    """A validated topology file (SI units; angles in degrees).

    Attributes
    ----------
    name, description, source : str
    inputs : tuple of str
        Control input names, in order (``m`` of them).
    coils : tuple of Coil
    poles : tuple of Pole
    gap : float
        Nominal air gap ``h`` (m).
    B_sat : float
        Saturation flux density (T).
    mu0 : float
        Vacuum permeability (H/m).
    leakage_factor : float
        Flux linked by a coil over the gap flux of its poles (>= 1; forces do not depend on it).
    fringing_factor : float
        Effective gap area over pole face area (>= 1).
    yoke : IronPath or None
        The back iron: ``length`` is the whole mean circumference.
    leakage_permeance : float or None
        Permeance (H) of the leakage path between the tips of two neighbouring poles.
    """

    name: str
    description: str
    source: str
    inputs: tuple[str, ...]
    coils: tuple[Coil, ...]
    poles: tuple[Pole, ...]
    gap: float
    B_sat: float
    mu0: float = MU0
    leakage_factor: float = 1.0
    fringing_factor: float = 1.0
    yoke: IronPath | None = None
    leakage_permeance: float | None = None

    def neighbours(self) -> tuple[tuple[int, int, float], ...]:
        """Pairs of neighbouring poles around the stator and their angular spacing.

        Returns
        -------
        tuple of (k, l, spacing)
            Pole ``l`` follows pole ``k`` counter-clockwise (file positions, 0-based); the
            spacing is in degrees, in (0, 360], and the spacings sum to 360.

        Examples
        --------
        >>> load_topology("three_pole").neighbours()
        ((0, 1, 120.0), (1, 2, 120.0), (2, 0, 120.0))
        """
        order = sorted(range(len(self.poles)), key=lambda k: self.poles[k].angle % 360.0)
        out = []
        for j, k in enumerate(order):
            nxt = order[(j + 1) % len(order)]
            spacing = (self.poles[nxt].angle - self.poles[k].angle) % 360.0
            out.append((k, nxt, spacing if spacing > 0 else 360.0))
        return tuple(out)

    def coil_index(self, name: str) -> int:
        """Position of the coil called ``name`` in :attr:`coils`."""
        for i, coil in enumerate(self.coils):
            if coil.name == name:
                return i
        raise KeyError(name)


def shipped_topologies() -> list[str]:
    """Names of the shipped topology files.

    Returns
    -------
    list of str
        The names, sorted, as :func:`load_topology` accepts them.

    Examples
    --------
    >>> shipped_topologies()
    ['eight_pole', 'eight_pole_iron', 'thesis_phase_a', 'three_pole']
    """
    return sorted(p.stem for p in TOPOLOGY_DIR.glob("*.toml"))


def topology_path(name: str) -> Path:
    """Path of a shipped topology file by name.

    Parameters
    ----------
    name : str
        The shipped name (no ``.toml`` suffix).

    Returns
    -------
    pathlib.Path
        The topology file.

    Raises
    ------
    ParameterError
        No shipped topology has that name.

    Examples
    --------
    >>> topology_path("three_pole").name
    'three_pole.toml'
    """
    path = TOPOLOGY_DIR / f"{name}.toml"
    if not path.is_file():
        raise ParameterError(f"unknown topology {name!r}: shipped topologies are "
                             f"{', '.join(shipped_topologies())}, or give the path of a TOML file")
    return path


def load_topology(topology: str | Path) -> Topology:
    """Load and validate a topology file.

    Parameters
    ----------
    topology : str or Path
        A shipped topology's name (see :func:`shipped_topologies`) or the path of a TOML file.

    Returns
    -------
    Topology
        The poles (angle in degrees, area in m^2, turns), coils, gap (m) and saturation flux density (T).

    Raises
    ------
    ParameterError
        The file is missing, not a regular file, not UTF-8 TOML, or its content is invalid;
        the message names the file and the key.

    Examples
    --------
    >>> t = load_topology("three_pole")
    >>> [p.angle for p in t.poles], t.gap
    ([90.0, 210.0, 330.0], 0.0005)
    """
    path, shown = resolve_file(topology, "topology file", topology_path)
    data = read_toml(path, shown, "topology file")
    return parse_topology(data, source=str(path))


def parse_topology(data: Mapping[str, Any], source: str = "<topology>") -> Topology:
    """Validate a parsed topology document (a TOML mapping) and build the :class:`Topology`.

    Parameters
    ----------
    data : mapping
        The document, as :func:`tomllib.loads` returns it.
    source : str
        Where it came from; every error message starts with it.

    Returns
    -------
    Topology
        The poles (angle in degrees, area in m^2, turns), coils, gap (m) and saturation flux density (T).

    Raises
    ------
    ParameterError
        A missing, unknown or invalid key, named as ``table.key`` or ``poles[k].key``.

    Examples
    --------
    >>> doc = {"kind": "topology", "inputs": [],
    ...        "magnetic": {"gap": 1e-3, "B_sat": 1.2},
    ...        "coils": [{"name": "c", "bias": 1.0}],
    ...        "poles": [{"angle": 0, "area": 1e-3, "turns": 50, "coil": "c", "polarity": 1},
    ...                  {"angle": 180, "area": 1e-3, "turns": 50, "coil": "c", "polarity": -1}]}
    >>> parse_topology(doc, source="inline").poles[1].angle
    180.0
    >>> try:
    ...     parse_topology({**doc, "magnetic": {"gap": -1e-3, "B_sat": 1.2}}, source="inline")
    ... except ParameterError as exc:
    ...     print(exc)
    inline: magnetic.gap must be positive, got -0.001
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: a topology document must be a table")
    kind = data.get("kind")
    if kind != "topology":
        raise ParameterError(f"{source}: key 'kind' must be \"topology\", got {kind!r}")
    _check_keys(data, _TOP_KEYS, "", source)
    name = _string(data.get("name", Path(source).stem), "name", source)
    description = _string(data.get("description", ""), "description", source)

    raw_inputs = data.get("inputs", [])
    if not isinstance(raw_inputs, list):
        raise ParameterError(f"{source}: inputs must be a list of names")
    inputs = tuple(_identifier(v, f"inputs[{i}]", source) for i, v in enumerate(raw_inputs))
    if len(set(inputs)) != len(inputs):
        raise ParameterError(f"{source}: inputs has a repeated name ({', '.join(inputs)})")

    mag = _table(data, "magnetic", source)
    _check_keys(mag, _MAGNETIC_KEYS, "magnetic.", source)
    # Every value within the range where the model means something (plausibility.BEARING_RANGES):
    # a gap of 1e300 m or 1e200 turns derives a model of zeros or overflows.
    gap = in_range(_positive(required(mag, "gap", "magnetic.", source), "magnetic.gap", source),
                   "magnetic.gap", source)
    b_sat = in_range(_positive(required(mag, "B_sat", "magnetic.", source), "magnetic.B_sat", source),
                     "magnetic.B_sat", source)
    mu0 = in_range(_positive(mag.get("mu0", MU0), "magnetic.mu0", source), "magnetic.mu0", source)
    leakage = in_range(_at_least_one(mag.get("leakage_factor", 1.0), "magnetic.leakage_factor", source),
                       "magnetic.leakage_factor", source)
    fringing = in_range(_at_least_one(mag.get("fringing_factor", 1.0), "magnetic.fringing_factor", source),
                        "magnetic.fringing_factor", source)
    leak_perm = None
    if "leakage_permeance" in mag:
        leak_perm = in_range(_positive(mag["leakage_permeance"], "magnetic.leakage_permeance", source),
                             "magnetic.leakage_permeance", source)

    coils = _coils(data, inputs, source)
    poles = _poles(data, {c.name for c in coils}, source)
    driven = {p.coil for p in poles}
    for i, coil in enumerate(coils):
        if coil.name not in driven:
            raise ParameterError(f"{source}: coils[{i}] ({coil.name!r}) drives no pole")
    yoke = None
    if "yoke" in data:
        yoke = _iron(data["yoke"], "yoke", source)
    return Topology(name=name, description=description, source=source, inputs=inputs,
                    coils=coils, poles=poles, gap=gap, B_sat=b_sat, mu0=mu0,
                    leakage_factor=leakage, fringing_factor=fringing, yoke=yoke,
                    leakage_permeance=leak_perm)


def _coils(data: Mapping[str, Any], inputs: tuple[str, ...], source: str) -> tuple[Coil, ...]:
    raw = data.get("coils")
    if not isinstance(raw, list) or not raw:
        raise ParameterError(f"{source}: coils must be a non-empty array of tables ([[coils]])")
    coils: list[Coil] = []
    for i, entry in enumerate(raw):
        where = f"coils[{i}]"
        if not isinstance(entry, Mapping):
            raise ParameterError(f"{source}: {where} must be a table")
        _check_keys(entry, _COIL_KEYS, f"{where}.", source)
        name = _string(required(entry, "name", f"{where}.", source), f"{where}.name", source)
        if not name:
            raise ParameterError(f"{source}: {where}.name must not be empty")
        if any(c.name == name for c in coils):
            raise ParameterError(f"{source}: {where}.name {name!r} is used by an earlier coil")
        bias = in_range(_number(entry.get("bias", 0.0), f"{where}.bias", source), f"{where}.bias", source,
                        "coils.bias")
        control = entry.get("control", {})
        if not isinstance(control, Mapping):
            raise ParameterError(f"{source}: {where}.control must be a table of input = coefficient")
        for key in control:
            if key not in inputs:
                raise ParameterError(f"{source}: {where}.control.{key} names no input "
                                     f"(inputs: {', '.join(inputs) or 'none'})")
        coeffs = tuple(in_range(_number(control.get(u, 0.0), f"{where}.control.{u}", source),
                                f"{where}.control.{u}", source, "coils.control") for u in inputs)
        resistance = in_range(_number(entry.get("resistance", DEFAULT_COIL_RESISTANCE), f"{where}.resistance",
                                      source), f"{where}.resistance", source, "coils.resistance")
        coils.append(Coil(name=name, bias=bias, control=coeffs, resistance=resistance))
    return tuple(coils)


def _poles(data: Mapping[str, Any], coil_names: set[str], source: str) -> tuple[Pole, ...]:
    raw = data.get("poles")
    if not isinstance(raw, list) or len(raw) < 2:
        raise ParameterError(f"{source}: poles must be an array of at least two tables ([[poles]]): "
                             "a single pole has no return path for its flux")
    poles: list[Pole] = []
    for i, entry in enumerate(raw):
        where = f"poles[{i}]"
        if not isinstance(entry, Mapping):
            raise ParameterError(f"{source}: {where} must be a table")
        _check_keys(entry, _POLE_KEYS, f"{where}.", source)
        angle = in_range(_number(required(entry, "angle", f"{where}.", source), f"{where}.angle", source),
                         f"{where}.angle", source, "poles.angle")
        for j, other in enumerate(poles):
            # Two poles on one axis would occupy the same stator slot: a typing error, not a design.
            if abs((angle - other.angle + 180.0) % 360.0 - 180.0) < 1e-9:
                raise ParameterError(f"{source}: {where}.angle {angle} coincides with poles[{j}].angle")
        area = in_range(_positive(required(entry, "area", f"{where}.", source), f"{where}.area", source),
                        f"{where}.area", source, "poles.area")
        turns = in_range(_positive(required(entry, "turns", f"{where}.", source), f"{where}.turns", source),
                         f"{where}.turns", source, "poles.turns")
        coil = _string(required(entry, "coil", f"{where}.", source), f"{where}.coil", source)
        if coil not in coil_names:
            raise ParameterError(f"{source}: {where}.coil {coil!r} is not a coil "
                                 f"(coils: {', '.join(sorted(coil_names))})")
        polarity = required(entry, "polarity", f"{where}.", source)
        if isinstance(polarity, bool) or polarity not in (1, -1):
            raise ParameterError(f"{source}: {where}.polarity must be 1 or -1, got {polarity!r}")
        iron = _iron(entry["iron"], f"{where}.iron", source) if "iron" in entry else None
        poles.append(Pole(angle=angle, area=area, turns=turns, coil=coil, polarity=int(polarity),
                          iron=iron))
    return tuple(poles)


def _iron(value: Any, where: str, source: str) -> IronPath:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{source}: {where} must be a table with length, area, mu_r")
    _check_keys(value, _IRON_KEYS, f"{where}.", source)
    length = in_range(_positive(required(value, "length", f"{where}.", source), f"{where}.length", source),
                      f"{where}.length", source, "iron.length")
    area = in_range(_positive(required(value, "area", f"{where}.", source), f"{where}.area", source),
                    f"{where}.area", source, "iron.area")
    mu_r = in_range(_at_least_one(required(value, "mu_r", f"{where}.", source), f"{where}.mu_r", source),
                    f"{where}.mu_r", source, "iron.mu_r")
    return IronPath(length=length, area=area, mu_r=mu_r)


def _at_least_one(value: Any, key: str, source: str) -> float:
    value = _number(value, key, source)
    if value < 1.0:
        raise ParameterError(f"{source}: {key} must be at least 1, got {value!r}")
    return value
