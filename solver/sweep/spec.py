"""Sweep specification files (TOML, ``kind = "sweep"``): what varies, which gain, which figures.

Format
------
::

    kind = "sweep"
    name = "prototype-envelope"          # optional, defaults to the file's stem
    description = "speed x gap x bias"   # optional
    system = "prototype"                 # shipped name, parameter file or model-package folder
                                         # (a relative path is relative to this file)

    [gain]                               # exactly one of:
    design = "pd2p"                      # a law of mancal.design, designed on the nominal system
    # method = "fixed-point"             #   optional method of that law
    # file = "gain.json"                 # a gain file (.npy, .csv, .json as `mancal design --json`)
    # controller = "ctrl.json"           # a controller file (mancal.loop.controller): its realistic
                                         #   loop, stability figure only

    [scenarios]
    count = 100000                       # Monte Carlo samples (per grid point when a grid is given)
    seed = 20261215                      # root of numpy.random.SeedSequence
    chunk_size = 5000                    # scenarios per chunk (does not change the results)

    [parameters]                         # one entry per varied parameter, by its name
    w = { uniform = [0.25, 2.0], scale = "nominal" }   # factors of the nominal value
    h = { relative = 0.10 }              # uniform on nominal * (1 -+ 0.10)
    I_0 = { normal = [1.17, 0.01] }      # mean and standard deviation, SI
    # m = { values = [4.5, 4.91, 5.5] }  # a grid axis (values)
    # sigma = { linspace = [0.01, 0.1, 10] }   # a grid axis (start, stop, count)
    # R_r = { log_uniform = [10.0, 20.0] }

    [figures]
    compute = ["abscissa", "cost", "current_limit"]   # also "floquet", "sensitivity"
    cost = "x0"                          # "x0" (x0' P x0) or "trace" (tr(P)/n)
    x0 = [1e-4, 0, 0, 0, 0, 0, 0, 0]     # state units; default 1e-4 m on the first state
    sensitivity_points = 160             # frequencies of the sensitivity grid
    floquet_tol = 1e-6                   # relative error of the monodromy

    [plots]
    map = ["w", "h"]                     # the two parameters of the map (default: the two varied)
    bins = 40

Grid axes (``values``, ``linspace``) form a Cartesian product; random parameters (``uniform``,
``normal``, ``relative``, ``log_uniform``) are drawn ``count`` times at each grid point. Numbers
are SI unless ``scale = "nominal"`` makes them factors of the nominal value (``relative`` is
always a fraction of it). Every error is a :class:`~mancal.errors.ParameterError` that starts
with the file and names the key (``parameters.w.uniform``, ``scenarios.count``).

Examples
--------
>>> from mancal.sweep.spec import load_spec
>>> spec = load_spec("prototype-envelope")
>>> spec.n_scenarios, [p.name for p in spec.parameters], spec.figures
(100000, ['w', 'h', 'I_0'], ('abscissa', 'cost', 'current_limit'))
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, cast

import numpy as np

from mancal.errors import ParameterError
from mancal.laws.registry import LAWS
from mancal.model.catalog import SWEEP_SPEC_DIR, shipped_sweep_specs as shipped_specs
from mancal.model.params import shipped_path
from mancal.model.tomlfile import check_keys, choice, number, numbers, read_toml, resolve_file, string, table, whole

__all__ = ["SPEC_DIR", "FIGURES", "GRID_KINDS", "RANDOM_KINDS", "MAX_SCENARIOS", "ParameterSpec", "GainSpec",
           "SweepSpec", "load_spec", "parse_spec", "shipped_specs", "spec_path"]

#: Folder of the shipped sweep specifications (``mancal/sweep/data/*.toml``).
SPEC_DIR = SWEEP_SPEC_DIR

#: Figures a sweep can compute, by their ``[figures] compute`` name.
FIGURES = ("abscissa", "cost", "current_limit", "floquet", "sensitivity")
GRID_KINDS = ("values", "linspace")
RANDOM_KINDS = ("uniform", "normal", "relative", "log_uniform")
#: Most scenarios one sweep may hold (10^8: about 2 h on two cores, GiB of table).
MAX_SCENARIOS = 100_000_000
#: Most points of one grid axis given by ``linspace``.
MAX_AXIS = 1_000_000

_TOP = {"kind", "name", "description", "system", "gain", "scenarios", "parameters", "figures", "plots"}


@dataclass(frozen=True)
class ParameterSpec:
    """One varied parameter.

    Attributes
    ----------
    name : str
        The parameter's name (the packed name of the generated model, e.g. ``"w"``, ``"h"``).
    kind : str
        ``"values"``, ``"linspace"`` (grid axes) or ``"uniform"``, ``"normal"``, ``"relative"``,
        ``"log_uniform"`` (random).
    args : tuple of float
        As written (``[low, high]``, ``[mean, std]``, ``[fraction]``, the values, or
        ``[start, stop, count]``).
    scale : str
        ``"absolute"`` (SI) or ``"nominal"`` (factors of the nominal value).
    """

    name: str
    kind: str
    args: tuple[float, ...]
    scale: str = "absolute"

    @property
    def is_grid(self) -> bool:
        """True for a grid axis (``values`` or ``linspace``)."""
        return self.kind in GRID_KINDS

    def grid_values(self, nominal: float) -> np.ndarray:
        """The grid axis in SI units, shape ``(k,)``.

        Examples
        --------
        >>> ParameterSpec("h", "linspace", (0.9, 1.1, 3), "nominal").grid_values(4e-4).tolist()
        [0.00036, 0.0004, 0.00044000000000000007]
        """
        if self.kind == "values":
            v = np.asarray(self.args, dtype=float)
        else:
            v = np.linspace(self.args[0], self.args[1], int(self.args[2]))
        return v * nominal if self.scale == "nominal" else v

    def draw(self, rng: np.random.Generator, size: int, nominal: float) -> np.ndarray:
        """``size`` random values in SI units, shape ``(size,)``.

        Examples
        --------
        >>> import numpy as np
        >>> v = ParameterSpec("h", "relative", (0.1,)).draw(np.random.default_rng(0), 1000, 4e-4)
        >>> bool(v.min() >= 3.6e-4 and v.max() <= 4.4e-4)
        True
        """
        a = self.args
        if self.kind == "uniform":
            v = rng.uniform(a[0], a[1], size)
        elif self.kind == "normal":
            v = rng.normal(a[0], a[1], size)
        elif self.kind == "log_uniform":
            v = np.exp(rng.uniform(math.log(a[0]), math.log(a[1]), size))
        elif self.kind == "relative":
            return nominal * (1.0 + rng.uniform(-a[0], a[0], size))
        else:
            raise ParameterError(f"parameter {self.name!r} is a grid axis, not a distribution")
        return v * nominal if self.scale == "nominal" else v

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for spec.json and the hash)."""
        return {"name": self.name, "kind": self.kind, "args": list(self.args), "scale": self.scale}


@dataclass(frozen=True)
class GainSpec:
    """The ``[gain]`` table: what the sweep evaluates, exactly one of ``design``, ``file``, ``controller``.

    Attributes
    ----------
    design : str or None
        A law of :mod:`mancal.laws.dispatch`, designed on the nominal system.
    method : str or None
        The law's method (with ``design`` only).
    file : str or None
        A gain file (resolved path).
    controller : str or None
        A controller file (resolved path): its realistic loop.

    Examples
    --------
    >>> GainSpec(design="pd2p").kind, GainSpec(file="F.json").to_dict()
    ('design', {'file': 'F.json'})
    """

    design: str | None = None
    method: str | None = None
    file: str | None = None
    controller: str | None = None

    @property
    def kind(self) -> str:
        """``"design"``, ``"file"`` or ``"controller"``."""
        return "design" if self.design is not None else "file" if self.file is not None else "controller"

    @property
    def path(self) -> str | None:
        """The gain or controller file (``None`` for a design)."""
        return self.file if self.file is not None else self.controller

    def to_dict(self) -> dict[str, Any]:
        """The ``[gain]`` table (``method`` kept, ``None`` included, beside ``design``)."""
        if self.design is not None:
            return {"design": self.design, "method": self.method}
        return {self.kind: self.path}


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep specification.

    Attributes
    ----------
    name, description : str
    system : str
        As written in the file (a shipped name or a path).
    system_path : str
        The name to give :func:`mancal.load_system`: a shipped name as it is, a path resolved
        against the spec's folder.
    gain : GainSpec
        A law designed on the nominal system, a gain file or a controller file (resolved paths).
    parameters : tuple of ParameterSpec
        In the file's order (grid axes first vary slowest, in their order).
    count : int
        Random samples per grid point (1 when nothing is random).
    seed : int
    chunk_size : int
    figures : tuple of str
        In the order of :data:`FIGURES`.
    criterion : str
        ``"x0"`` or ``"trace"``.
    x0 : tuple of float or None
        ``None``: ``1e-4`` on the first state.
    sensitivity_points : int
    floquet_tol : float
    map : tuple of str or None
        The two parameters of the map plot.
    bins : int
    source : str
        The file the spec came from (``"<memory>"`` for a dict).
    """

    name: str
    description: str
    system: str
    system_path: str
    gain: GainSpec
    parameters: tuple[ParameterSpec, ...]
    count: int
    seed: int
    chunk_size: int
    figures: tuple[str, ...]
    criterion: str = "x0"
    x0: tuple[float, ...] | None = None
    sensitivity_points: int = 160
    floquet_tol: float = 1e-6
    map: tuple[str, str] | None = None
    bins: int = 40
    source: str = "<memory>"
    inputs: tuple[tuple[str, str], ...] = field(default=(), repr=False)

    @property
    def grid(self) -> tuple[ParameterSpec, ...]:
        """The grid axes."""
        return tuple(p for p in self.parameters if p.is_grid)

    @property
    def random(self) -> tuple[ParameterSpec, ...]:
        """The random parameters."""
        return tuple(p for p in self.parameters if not p.is_grid)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Points of each grid axis."""
        return tuple(len(p.args) if p.kind == "values" else int(p.args[2]) for p in self.grid)

    @property
    def n_scenarios(self) -> int:
        """Grid points times samples per point."""
        return int(math.prod(self.grid_shape)) * self.count

    @property
    def n_chunks(self) -> int:
        """Chunks of at most :attr:`chunk_size` scenarios."""
        return -(-self.n_scenarios // self.chunk_size)

    def with_options(self, **changes: Any) -> "SweepSpec":
        """A copy with ``count``, ``chunk_size``, ``seed``, ``figures`` or ``gain`` changed (validated).

        ``gain`` is a ``[gain]`` table as a dict (``{"design": "lqr"}``, ``{"file": path}``).

        Examples
        --------
        >>> s = load_spec("prototype-envelope").with_options(count=1000, chunk_size=300, gain={"design": "lqr"})
        >>> s.n_scenarios, s.n_chunks, s.gain.design
        (1000, 4, 'lqr')
        """
        allowed = {"count", "chunk_size", "seed", "figures", "gain"}
        unknown = sorted(set(changes) - allowed)
        if unknown:
            raise ParameterError(f"{self.source}: cannot change {', '.join(unknown)}; allowed: "
                                 f"{', '.join(sorted(allowed))}")
        data = self.to_dict()
        for key in ("count", "chunk_size", "seed"):
            if key in changes:
                data["scenarios"][key] = changes[key]
        if "figures" in changes:
            data["figures"]["compute"] = list(changes["figures"])
        if "gain" in changes:
            data["gain"] = dict(changes["gain"])
        data["gain"] = {k: v for k, v in data["gain"].items() if v is not None}
        return replace(parse_spec(data, source=self.source, base=None), system=self.system)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data, in the file's layout (resolved paths).

        Examples
        --------
        >>> d = load_spec("prototype-envelope").to_dict()
        >>> d["scenarios"]["count"], sorted(d["parameters"])
        (100000, ['I_0', 'h', 'w'])
        """
        params = {}
        for p in self.parameters:
            entry: dict[str, Any] = {p.kind: (list(p.args) if p.kind != "relative" else p.args[0])}
            if p.scale != "absolute":
                entry["scale"] = p.scale
            params[p.name] = entry
        figures: dict[str, Any] = {"compute": list(self.figures), "cost": self.criterion,
                                   "sensitivity_points": self.sensitivity_points, "floquet_tol": self.floquet_tol}
        if self.x0 is not None:
            figures["x0"] = list(self.x0)
        plots: dict[str, Any] = {"bins": self.bins}
        if self.map is not None:
            plots["map"] = list(self.map)
        return {"kind": "sweep", "name": self.name, "description": self.description, "system": self.system_path,
                "gain": self.gain.to_dict(), "parameters": params,
                "scenarios": {"count": self.count, "seed": self.seed, "chunk_size": self.chunk_size},
                "figures": figures, "plots": plots}

    def spec_hash(self) -> str:
        """SHA-256 of the canonical spec and of the input files it names (system, gain file).

        Two specs with the same hash give the same table; comments and key order do not count.
        The plot options do not change the table and are left out.

        Examples
        --------
        >>> s = load_spec("prototype-envelope")
        >>> s.spec_hash() == s.with_options(count=s.count).spec_hash(), len(s.spec_hash())
        (True, 64)
        """
        return self._digest(self._canonical())

    def prefix_hash(self) -> str:
        """SHA-256 of the spec without its ``count`` and ``chunk_size``.

        Without a grid axis, two specs with the same prefix hash give the same row ``i`` for every
        ``i`` below both counts (the seeding of :mod:`mancal.sweep.scenarios`), whatever the chunk
        size: the smaller sweep is a prefix of the larger. With a grid, ``count`` is per grid point
        and changing it moves every row.

        Examples
        --------
        >>> s = load_spec("prototype-envelope")
        >>> t = s.with_options(count=2 * s.count, chunk_size=700)
        >>> s.prefix_hash() == t.prefix_hash(), s.spec_hash() == t.spec_hash()
        (True, False)
        """
        data = self._canonical()
        data["scenarios"].pop("count")
        data["scenarios"].pop("chunk_size")
        return self._digest(data)

    def _canonical(self) -> dict[str, Any]:
        data = self.to_dict()
        data.pop("plots")
        data.pop("name")
        data.pop("description")
        # Files count by content, not by where they are or how the path was written.
        data["system"] = self.system
        for key in ("file", "controller"):
            if key in data["gain"]:
                data["gain"][key] = Path(data["gain"][key]).name
        data["inputs"] = [list(x) for x in self.inputs]
        return data

    @staticmethod
    def _digest(data: dict[str, Any]) -> str:
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def spec_path(name: str) -> Path:
    """Path of a shipped sweep specification, by name.

    Parameters
    ----------
    name : str
        One of :func:`shipped_specs`.

    Returns
    -------
    Path
        The spec's TOML file in the package.

    Examples
    --------
    >>> spec_path("prototype-envelope").name
    'prototype-envelope.toml'
    """
    path = SPEC_DIR / f"{name}.toml"
    if not path.is_file():
        raise ParameterError(f"unknown sweep spec {name!r}: shipped specs are {', '.join(shipped_specs())}, "
                             "or give the path of a TOML file")
    return path


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    if path.is_dir():  # a model package: its manifest fixes every file by hash
        for f in sorted(path.glob("*")):
            if f.is_file():
                h.update(f.name.encode() + b"\0" + f.read_bytes())
    else:
        h.update(path.read_bytes())
    return h.hexdigest()


def load_spec(spec: str | Path) -> SweepSpec:
    """Read and validate a sweep specification file.

    Parameters
    ----------
    spec : str or Path
        A shipped spec's name (:func:`shipped_specs`) or the path of a TOML file.

    Returns
    -------
    SweepSpec
        The validated spec: system, gain, parameter distributions, grid, scenario count and
        seed, chunking, figures.

    Raises
    ------
    ParameterError
        Unknown name, unreadable file, or invalid content; the message names the file and the key.

    Examples
    --------
    >>> import mancal, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "bad.toml")
    >>> _ = open(path, "w").write('kind = "sweep"\\nsystem = "prototype"\\n[gain]\\ndesign = "pd2p"\\n'
    ...                           '[parameters]\\nw = { uniform = [2.0, 1.0] }\\n')
    >>> try:
    ...     load_spec(path)
    ... except mancal.ParameterError as exc:
    ...     print(str(exc).split(": ", 1)[1])
    parameters.w.uniform must be [low, high] with low < high, got [2.0, 1.0]
    """
    path, shown = resolve_file(spec, "sweep spec", spec_path, f" (shipped specs: {', '.join(shipped_specs())})")
    data = read_toml(path, shown, "sweep spec")
    data.setdefault("name", path.stem)
    return parse_spec(data, source=shown, base=path.parent)


def _parameter(name: str, entry: Any, source: str) -> ParameterSpec:
    where = f"parameters.{name}"
    if not isinstance(entry, Mapping):
        raise ParameterError(f"{source}: {where} must be a table such as {{ uniform = [low, high] }}, got {entry!r}")
    kinds = [k for k in entry if k in GRID_KINDS + RANDOM_KINDS]
    check_keys(entry, set(GRID_KINDS + RANDOM_KINDS) | {"scale"}, f"{where}.", source)
    if len(kinds) != 1:
        raise ParameterError(f"{source}: {where} needs exactly one of {', '.join(GRID_KINDS + RANDOM_KINDS)}, "
                             f"got {', '.join(kinds) or 'none'}")
    kind = kinds[0]
    key = f"{where}.{kind}"
    scale = choice(entry.get("scale", "absolute"), f"{where}.scale", source, ("absolute", "nominal"))
    raw = entry[kind]
    if kind == "relative":
        if scale != "absolute":
            raise ParameterError(f"{source}: {where}.scale does not apply to relative (always a fraction "
                                 "of the nominal value)")
        frac = number(raw, key, source)
        if not 0.0 < frac < 1.0:
            raise ParameterError(f"{source}: {key} must be a fraction in (0, 1) (0.1 for +-10 %), got {frac!r}")
        args: tuple[float, ...] = (frac,)
    elif kind == "values":
        args = numbers(raw, key, source)
    elif kind == "linspace":
        args = numbers(raw, key, source, 3)
        whole(args[2], f"{key}[2] (count)", source, 1, MAX_AXIS)
    elif kind == "normal":
        args = numbers(raw, key, source, 2)
        if not args[1] > 0:
            raise ParameterError(f"{source}: {key} must be [mean, std] with std > 0, got {list(args)}")
    else:  # uniform, log_uniform
        args = numbers(raw, key, source, 2)
        if not args[0] < args[1]:
            raise ParameterError(f"{source}: {key} must be [low, high] with low < high, got {list(args)}")
        if kind == "log_uniform" and not args[0] > 0:
            raise ParameterError(f"{source}: {key} must be [low, high] with 0 < low, got {list(args)}")
    return ParameterSpec(name, kind, args, scale)


def _resolve(value: str, base: Path | None) -> tuple[str, Path | None]:
    """(name for the loader, the file or folder it reads or None for a shipped name)."""
    p = Path(value)
    written_as_path = p.suffix == ".toml" or "/" in value or "\\" in value
    if written_as_path:
        p = base / p if base is not None and not p.is_absolute() else p
        return str(p), p
    # A bare name: a file or folder beside the spec, else one in the working directory (a
    # derived package such as ``eight_pole_horizontal``, the name load_system resolves the
    # same way; made absolute, as a worker process need not share the directory), else a
    # shipped name.
    if base is not None and (base / p).exists():
        return str(base / p), base / p
    if p.exists():
        return str(p.resolve()), p.resolve()

    try:
        return value, shipped_path(value)
    except ParameterError:
        return value, None


def parse_spec(data: Mapping[str, Any], *, source: str = "<memory>", base: Path | None = None) -> SweepSpec:
    """Validate a sweep specification given as a parsed TOML document.

    Parameters
    ----------
    data : mapping
        As :func:`tomllib.loads` returns it.
    source : str
        How messages name the spec.
    base : Path, optional
        Folder against which relative paths (system, gain file) are resolved; ``None`` leaves
        them as they are.

    Returns
    -------
    SweepSpec
        The validated spec.

    Examples
    --------
    >>> spec = parse_spec({"kind": "sweep", "system": "prototype", "gain": {"design": "pd2p"},
    ...                    "parameters": {"w": {"linspace": [0.5, 2.0, 4], "scale": "nominal"},
    ...                                   "h": {"relative": 0.1}},
    ...                    "scenarios": {"count": 10, "seed": 1}})
    >>> spec.grid_shape, spec.count, spec.n_scenarios
    ((4,), 10, 40)
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: a sweep spec must be a table")
    check_keys(data, _TOP, "", source)
    if data.get("kind") != "sweep":
        raise ParameterError(f"{source}: kind must be \"sweep\", got {data.get('kind')!r}")
    name = string(data.get("name", "sweep"), "name", source)
    description = string(data.get("description", ""), "description", source)
    if not name or any(c in name for c in "/\\\0"):
        raise ParameterError(f"{source}: name must be a non-empty name without path separators, got {name!r}")
    system = data.get("system")
    if not isinstance(system, str) or not system:
        raise ParameterError(f"{source}: system must be a shipped system name, a parameter file or a "
                             f"model-package folder, got {system!r}")
    system_path, system_file = _resolve(system, base)
    inputs: list[tuple[str, str]] = []
    if system_file is not None and system_file.exists():
        inputs.append(("system", _file_hash(system_file)))
    gain = _gain(table(data, "gain", source), source, base)
    if gain.kind != "design":
        inputs.append(("gain", _file_hash(Path(cast(str, gain.path)))))
    params_t = table(data, "parameters", source)
    if not params_t:
        raise ParameterError(f"{source}: [parameters] is empty: name at least one parameter to vary")
    parameters = tuple(_parameter(str(k), v, source) for k, v in params_t.items())
    count, seed, chunk_size = _scenarios(table(data, "scenarios", source, required=False),
                                         any(not p.is_grid for p in parameters), source)
    figures, criterion, x0, points, ftol = _figures(table(data, "figures", source, required=False),
                                                    gain.kind == "controller", source)
    map_, bins = _plots(table(data, "plots", source, required=False), [p.name for p in parameters], source)
    spec = SweepSpec(name=name, description=description, system=system, system_path=system_path, gain=gain,
                     parameters=parameters, count=count, seed=seed, chunk_size=chunk_size, figures=figures,
                     criterion=criterion, x0=x0, sensitivity_points=points, floquet_tol=ftol, map=map_, bins=bins,
                     source=source, inputs=tuple(inputs))
    if spec.n_scenarios > MAX_SCENARIOS:
        raise ParameterError(f"{source}: the spec holds {spec.n_scenarios} scenarios (grid {spec.grid_shape} x "
                             f"count {count}); the limit is {MAX_SCENARIOS}")
    return spec


def _gain(gain_t: Mapping[str, Any], source: str, base: Path | None) -> GainSpec:
    """The ``[gain]`` table: a law (and its method), or a gain or controller file that exists."""
    check_keys(gain_t, {"design", "method", "file", "controller"}, "gain.", source)
    given = [k for k in ("design", "file", "controller") if k in gain_t]
    if len(given) != 1:
        raise ParameterError(f"{source}: [gain] needs exactly one of design, file, controller; got "
                             f"{', '.join(given) or 'none'}")
    if "design" in gain_t:
        law = choice(gain_t["design"], "gain.design", source, tuple(LAWS))
        method = gain_t.get("method")
        return GainSpec(design=law, method=None if method is None else string(method, "gain.method", source))
    if "method" in gain_t:
        raise ParameterError(f"{source}: gain.method applies only to gain.design")
    key = given[0]
    value = gain_t[key]
    if not isinstance(value, str) or not value:
        raise ParameterError(f"{source}: gain.{key} must be a file name, got {value!r}")
    p = Path(value)
    if base is not None and not p.is_absolute():
        p = base / p
    if not p.is_file():
        raise ParameterError(f"{source}: gain.{key}: no such file {str(p)!r}")
    return GainSpec(**{key: str(p)})


def _scenarios(sc: Mapping[str, Any], has_random: bool, source: str) -> tuple[int, int, int]:
    """``(count, seed, chunk_size)`` of the ``[scenarios]`` table; a random parameter needs count and seed."""
    check_keys(sc, {"count", "seed", "chunk_size"}, "scenarios.", source)
    if has_random and "count" not in sc:
        raise ParameterError(f"{source}: scenarios.count is required when a parameter is random "
                             "(the number of Monte Carlo samples)")
    if has_random and "seed" not in sc:
        raise ParameterError(f"{source}: scenarios.seed is required when a parameter is random "
                             "(so that the sweep can be repeated)")
    count = whole(sc.get("count", 1), "scenarios.count", source, 1, MAX_SCENARIOS)
    if not has_random and count != 1:
        raise ParameterError(f"{source}: scenarios.count is the number of Monte Carlo samples per grid point; "
                             f"no parameter is random here (give a distribution or drop count), got {count}")
    seed = whole(sc.get("seed", 0), "scenarios.seed", source, 0, 2**63 - 1)
    return count, seed, whole(sc.get("chunk_size", 5000), "scenarios.chunk_size", source, 1, 1_000_000)


def _figures(fig: Mapping[str, Any], controller: bool,
             source: str) -> tuple[tuple[str, ...], str, tuple[float, ...] | None, int, float]:
    """``(figures, criterion, x0, sensitivity_points, floquet_tol)`` of the ``[figures]`` table."""
    check_keys(fig, {"compute", "cost", "x0", "sensitivity_points", "floquet_tol"}, "figures.", source)
    compute = fig.get("compute", ["abscissa"] if controller else ["abscissa", "cost", "current_limit"])
    if not isinstance(compute, list) or not all(isinstance(c, str) for c in compute) or not compute:
        raise ParameterError(f"{source}: figures.compute must be a non-empty list of names "
                             f"({', '.join(FIGURES)}), got {compute!r}")
    unknown = sorted(set(compute) - set(FIGURES))
    if unknown:
        raise ParameterError(f"{source}: figures.compute: unknown figure(s) {', '.join(unknown)}; "
                             f"known: {', '.join(FIGURES)}")
    figures = tuple(f for f in FIGURES if f in compute or f == "abscissa")
    if controller and figures != ("abscissa",):
        raise ParameterError(f"{source}: figures.compute: a controller file's realistic loop gives the stability "
                             f"figure (abscissa) only; {', '.join(f for f in figures if f != 'abscissa')} are "
                             "figures of a state-feedback gain")
    criterion = choice(fig.get("cost", "x0"), "figures.cost", source, ("x0", "trace"))
    x0 = numbers(fig["x0"], "figures.x0", source) if "x0" in fig else None
    if x0 is not None and not any(x0):
        raise ParameterError(f"{source}: figures.x0 must not be the zero vector")
    points = whole(fig.get("sensitivity_points", 160), "figures.sensitivity_points", source, 8, 100_000)
    ftol = number(fig.get("floquet_tol", 1e-6), "figures.floquet_tol", source)
    if not 1e-12 <= ftol < 1e-1:
        raise ParameterError(f"{source}: figures.floquet_tol must be in [1e-12, 0.1), got {ftol!r}")
    return figures, criterion, x0, points, ftol


def _plots(pl: Mapping[str, Any], names: list[str], source: str) -> tuple[tuple[str, str] | None, int]:
    """``(map, bins)`` of the ``[plots]`` table; the map defaults to the two varied parameters."""
    check_keys(pl, {"map", "bins"}, "plots.", source)
    pmap = pl.get("map")
    if pmap is None:
        map_ = (names[0], names[1]) if len(names) == 2 else None
    else:
        if not (isinstance(pmap, list) and len(pmap) == 2 and all(isinstance(v, str) for v in pmap)
                and pmap[0] != pmap[1]):
            raise ParameterError(f"{source}: plots.map must name two different parameters, got {pmap!r}")
        missing = [v for v in pmap if v not in names]
        if missing:
            raise ParameterError(f"{source}: plots.map names {', '.join(missing)}, which [parameters] does not vary")
        map_ = (pmap[0], pmap[1])
    return map_, whole(pl.get("bins", 40), "plots.bins", source, 2, 1000)
