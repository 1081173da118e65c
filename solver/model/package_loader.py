"""Model package folders: reading, verifying and importing them (see :mod:`mancal.model.package`).

The manifest is checked key by key and its values against the loader's plausibility ranges
(:mod:`mancal.model.plausibility`); every listed file is read once, its sha256 compared with the
manifest's, and the very bytes that matched are compiled (:func:`compile`) and executed in a
fresh module: no cached bytecode (``__pycache__``) is ever read, so the code that runs is the
code whose hash was checked.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.linalg.weights import check_weight
from mancal.model.plausibility import BEARING_RANGES, RANGES, check_range
from mancal.model.tomlfile import boolean, in_range

__all__ = [
    "FORMAT", "MANIFEST", "BEARING_FUNCTIONS", "COIL_FUNCTIONS", "ModelPackage", "PackageBearing", "load_model_package",
    "is_model_package", "finite_value", "weight_matrix", "parameter_rule", "checked_value", "read_verified",
    "exec_module",
]

#: The ``format`` value this runtime reads.
FORMAT = "mancal-model-package/1"
#: The manifest's file name inside a package folder.
MANIFEST = "manifest.json"
#: Keys every manifest must have.
_REQUIRED_KEYS = ("format", "name", "parameters", "states", "inputs", "weights", "time_periodic",
                  "bearings", "functions", "files")
#: Functions every numpy_model.py must define.
_CORE_FUNCTIONS = ("A", "B", "B_t", "rhs")
#: Per-bearing functions of the contract (``bearings[*].functions``).
BEARING_FUNCTIONS = ("stiffness", "current_gain", "inductance", "flux_density", "bias_force", "force",
                     "pole_flux_density")
#: Per-bearing functions of the coil equation (``bearings[*].functions``), with each coil's
#: ``resistance_parameter``: optional, since packages of a magnetizing circuit and those written
#: before the coil equation have none; :mod:`mancal.model.coils` asks for them.
COIL_FUNCTIONS = ("flux_linkage", "flux_linkage_jacobian")
#: Largest manifest read (bytes); a manifest is a few kB.
_MAX_MANIFEST_BYTES = 4 << 20


def is_model_package(path: str | Path) -> bool:
    """Whether ``path`` is a folder (a model package is one; :func:`load_model_package` checks the rest).

    Parameters
    ----------
    path : str or pathlib.Path
        A parameter file's path or name, or a package folder.

    Returns
    -------
    bool
        ``True`` for an existing folder.

    Examples
    --------
    >>> is_model_package("prototype"), is_model_package(".")
    (False, True)
    """
    try:
        return Path(path).is_dir()
    except (OSError, ValueError):
        return False


@dataclass(frozen=True)
class PackageBearing:
    """One radial bearing of a package (``manifest.json`` ``bearings[*]``).

    Attributes
    ----------
    name : str
    inputs : tuple of str
        The plant inputs this bearing's coils are driven by (a subset of the package's inputs).
    coils : tuple of str
    poles : tuple of dict
        ``{"angle" (deg), "coil", "polarity"}`` per pole, in the order of ``flux_density``.
    B_sat : float
        Saturation flux density (T) of the checks.
    functions : dict
        Contract role (``stiffness``, ``current_gain``, ``inductance``, ``flux_density``,
        ``bias_force``, ``force``, ``pole_flux_density``) -> function name in ``numpy_model.py``.
    gap : str or None
        Name of the parameter that is this bearing's nominal air gap (m), if the manifest says.
    bias : tuple of str or None
        Per coil, the parameter name of its bias current (A) (``current_law.bias``).
    control : ndarray, shape (n_coils, len(inputs)) or None
        ``i_coil = bias + control @ u_b`` (``current_law.control``).
    resistance : tuple of str or None
        Per coil, the parameter name of its resistance (ohm; ``coils[*].resistance_parameter``),
        ``None`` when the manifest gives none (no coil equation).
    """

    name: str
    inputs: tuple[str, ...]
    coils: tuple[str, ...]
    poles: tuple[dict, ...]
    B_sat: float
    functions: Mapping[str, str] = field(repr=False)
    gap: str | None = None
    bias: tuple[str, ...] | None = None
    control: np.ndarray | None = field(default=None, repr=False)
    resistance: tuple[str, ...] | None = None


@dataclass(frozen=True, eq=False)
class ModelPackage:
    """A verified model package folder with its NumPy model imported.

    Attributes
    ----------
    path : Path
        The folder (resolved).
    name, description : str
    manifest : dict
        The parsed ``manifest.json``.
    parameter_names : tuple of str
        Packed order of ``p`` (the manifest's ``parameters``, equal to ``numpy_model.PARAMETERS``).
    parameter_values : ndarray, shape (N,)
        SI values from the source file.
    parameter_units : tuple of str
    state_names, state_units, input_names, input_units : tuple of str
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
        Default LQ weights (manifest ``weights``).
    time_periodic : bool
        Whether ``B_t``/``rhs`` depend on ``t``.
    omega_parameter : str or None
        Name of the electrical-frequency parameter of a time-periodic package (rad/s;
        ``B_t`` has period ``pi / w``).
    bearings : tuple of PackageBearing
    numpy_model : module
        The imported ``numpy_model.py``.

    Examples
    --------
    A package is a folder written by ``mancal derive --topology FILE --out DIR``; here one is
    assembled from the shipped prototype's generated code (the test suite's way of having a
    package without running the generator):

    >>> import tempfile, mancal
    >>> from mancal.model.package import load_model_package, write_test_package
    >>> folder = write_test_package(tempfile.mkdtemp())
    >>> pkg = load_model_package(folder)
    >>> pkg.name, pkg.parameter_names[:3], pkg.time_periodic, pkg.numpy_model.A(pkg.pack()).shape
    ('prototype-package', ('a', 'b', 'c'), True, (8, 8))
    """

    path: Path
    name: str
    description: str
    manifest: dict = field(repr=False)
    parameter_names: tuple[str, ...] = field(repr=False)
    parameter_values: np.ndarray = field(repr=False)
    parameter_units: tuple[str, ...] = field(repr=False)
    state_names: tuple[str, ...] = field(repr=False)
    state_units: tuple[str, ...] = field(repr=False)
    input_names: tuple[str, ...] = field(repr=False)
    input_units: tuple[str, ...] = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    time_periodic: bool
    omega_parameter: str | None = field(repr=False)
    bearings: tuple[PackageBearing, ...] = field(repr=False)
    numpy_model: ModuleType = field(repr=False)
    _lazy: dict = field(default_factory=dict, repr=False)

    def __reduce__(self):
        # Module objects do not pickle: a package travels (e.g. to a dask worker) as its folder
        # and is loaded and verified again there.
        return (load_model_package, (str(self.path),))

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def casadi_model(self) -> ModuleType:
        """The package's ``casadi_model.py``, imported on first use (it needs CasADi).

        Raises
        ------
        ParameterError
            The package has no ``casadi_model.py`` or it cannot be imported.
        """
        if "casadi" not in self._lazy:
            src = f"model package {str(self.path)!r}"
            if not (self.path / "casadi_model.py").is_file():
                raise ParameterError(f"{src} has no casadi_model.py")
            digest = self.manifest["files"].get("casadi_model.py")
            if digest is None:
                # Unhashed code is not run: the manifest vouches for every module executed.
                raise ParameterError(f"{src}: casadi_model.py has no sha256 in {MANIFEST} files")
            code = read_verified(self.path, "casadi_model.py", digest, src)
            self._lazy["casadi"] = exec_module(code, self.path / "casadi_model.py", self.path)
        return self._lazy["casadi"]

    def function(self, name: str) -> Callable[..., Any]:
        """The NumPy function ``name`` of ``numpy_model.py``.

        Raises
        ------
        ArgumentError
            No such function in the package.

        Examples
        --------
        >>> import tempfile
        >>> from mancal.model.package import load_model_package, write_test_package
        >>> pkg = load_model_package(write_test_package(tempfile.mkdtemp()))
        >>> pkg.function("B_t")(pkg.pack(), 0.0).shape
        (8, 4)
        """
        fn = getattr(self.numpy_model, name, None)
        if not callable(fn):
            raise ArgumentError(f"model package {self.name!r} has no function {name!r} in numpy_model.py")
        return fn

    def pack(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        """The packed parameter vector ``p`` (SI), shape ``(N,)``, with ``values`` replaced by name.

        Raises
        ------
        ArgumentError
            ``values`` names a parameter the package does not have, or a value is not a finite number.

        Examples
        --------
        >>> import tempfile
        >>> from mancal.model.package import load_model_package, write_test_package
        >>> pkg = load_model_package(write_test_package(tempfile.mkdtemp()))
        >>> float(pkg.pack({"h": 5e-4})[pkg.parameter_names.index("h")])
        0.0005
        """
        p = np.array(self.parameter_values, dtype=float)
        for key, value in (values or {}).items():
            p[self.index(key)] = checked_value(finite_value(value, key, f"model package {self.name!r}", ArgumentError),
                                               key, f"model package {self.name!r}", ArgumentError)
        return p

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in ``p``; unknown names are refused, listing the known ones."""
        try:
            return self.parameter_names.index(name)
        except ValueError:
            raise ArgumentError(f"model package {self.name!r} has no parameter {name!r}; its parameters: "
                                f"{', '.join(self.parameter_names)}") from None


# --------------------------------------------------------------------------- loading


def read_verified(folder: Path, fname: str, digest: Any, src: str) -> bytes:
    """The bytes of ``folder / fname``, read once and refused unless their sha256 is ``digest``.

    The caller uses these bytes and only these (:func:`exec_module`): reading the file again,
    or letting the import system read a cached ``.pyc``, would run code that was not checked.

    Parameters
    ----------
    folder : pathlib.Path
        The package folder.
    fname : str
        The file's name, as the manifest lists it.
    digest : str
        Its expected sha256, in hex.
    src : str
        The package, first in the messages.

    Returns
    -------
    bytes
        The file's content, verified.

    Raises
    ------
    ParameterError
        A name that is not a plain file of the folder, a missing or unreadable file, or a hash
        mismatch; the message names the package and the file.

    Examples
    --------
    >>> import tempfile, pathlib, hashlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "m.py").write_bytes(b"X = 1\\n")
    >>> read_verified(d, "m.py", hashlib.sha256(b"X = 1\\n").hexdigest(), "pkg")
    b'X = 1\\n'
    """
    if not isinstance(fname, str) or Path(fname).name != fname or fname in ("", ".", ".."):
        raise ParameterError(f"{src}: {MANIFEST} files names {fname!r}, not a file of the folder")
    fpath = folder / fname
    if not fpath.is_file():
        raise ParameterError(f"{src}: {fname} is missing (listed in {MANIFEST})")
    try:
        data = fpath.read_bytes()
    except OSError as exc:
        raise ParameterError(f"{src}: {fname} cannot be read ({exc.strerror or exc})") from None
    if hashlib.sha256(data).hexdigest() != digest:
        raise ParameterError(f"{src}: {fname} does not match its sha256 in {MANIFEST} (edited after "
                             "generation? regenerate the package)")
    return data


def exec_module(code: bytes, path: Path, folder: Path) -> ModuleType:
    """Compile ``code`` (the verified bytes of ``path``) and run it in a fresh module.

    The module is named after the folder and the content (``mancal_model_package_<digest>_<stem>``)
    and is not entered in ``sys.modules``, so that two packages (or two versions of one) coexist.
    :func:`compile` works from the bytes given: no ``__pycache__`` is read or written.

    Parameters
    ----------
    code : bytes
        The verified source (from :func:`read_verified`).
    path : pathlib.Path
        The file it came from, for tracebacks and messages.
    folder : pathlib.Path
        The package folder, part of the module's name.

    Returns
    -------
    types.ModuleType
        The module, after its code ran.

    Raises
    ------
    ParameterError
        The code does not compile or fails while it runs; the message names the package and file.

    Examples
    --------
    >>> import pathlib
    >>> exec_module(b"X = 2 + 3\\n", pathlib.Path("/pkg/m.py"), pathlib.Path("/pkg")).X
    5
    """
    digest = hashlib.sha256(str(folder).encode() + b"\0" + code).hexdigest()[:16]
    module = ModuleType(f"mancal_model_package_{digest}_{path.stem}")
    module.__file__ = str(path)
    try:
        exec(compile(code, str(path), "exec", dont_inherit=True), module.__dict__)
    except Exception as exc:  # generated code failing to import is the package's error, named
        raise ParameterError(f"model package {str(folder)!r}: importing {path.name} failed "
                             f"({type(exc).__name__}: {exc})") from None
    return module


#: Range rules (:mod:`mancal.model.plausibility`) of the generator's parameter names, by the
#: name's last part (``a.B.turns_per_pole`` -> ``turns_per_pole``, per-pole suffixes dropped).
_PARAMETER_RULES = {
    "mass": "rotor.mass", "I_xx": "rotor.I_xx", "I_yy": "rotor.I_yy", "I_zz": "machine.rotor.I_zz",
    "spin": "rotor.spin",
    "position": "position", "gap": "magnetic.gap", "mu0": "magnetic.mu0",
    "fringing_factor": "magnetic.fringing_factor", "leakage_factor": "magnetic.leakage_factor",
    "leakage_permeance": "magnetic.leakage_permeance", "yoke_reluctance": "iron.reluctance",
    "iron_reluctance": "iron.reluctance", "pole_area": "poles.area", "turns_per_pole": "poles.turns",
    "turns": "poles.turns", "bias_current": "coils.bias", "coil_resistance": "coils.resistance",
    "stiffness": "supports.stiffness",
    "damping": "supports.damping",
}


def parameter_rule(name: str) -> str | None:
    """The plausibility range that applies to a package parameter, or ``None`` if none does.

    Generated names (``rotor.mass``, ``a.gap``, ``a.B.turns_per_pole``, ``b.pole_area_3``,
    ``excitation.w``) map to the topology and machine files' ranges
    (:data:`~mancal.model.plausibility.BEARING_RANGES`); the names of the thesis's model
    (``h``, ``m``, ``I_0``: a package of the shipped prototype) to the parameter file's
    (:data:`~mancal.model.plausibility.RANGES`).

    Parameters
    ----------
    name : str
        The package parameter's name.

    Returns
    -------
    str or None
        The key of the range in :mod:`mancal.model.plausibility`.

    Examples
    --------
    >>> parameter_rule("a.B.turns_per_pole"), parameter_rule("b.pole_area_3"), parameter_rule("h")
    ('poles.turns', 'poles.area', 'magnetic.h')
    >>> parameter_rule("excitation.w"), parameter_rule("rotor.I_zz"), parameter_rule("something_else") is None
    ('excitation.w', 'machine.rotor.I_zz', True)
    """
    if name in BEARING_RANGES:
        return name
    last = name.rsplit(".", 1)[-1]
    base = last.rsplit("_", 1)[0] if "_" in last and last.rsplit("_", 1)[1].isdigit() else last
    if base in _PARAMETER_RULES:
        return _PARAMETER_RULES[base]
    if "." not in name:
        found = [key for key in RANGES if key.endswith("." + name)]
        if len(found) == 1:
            return found[0]
    return None


def checked_value(value: float, name: str, source: str, error: type[Exception] = ParameterError) -> float:
    """``value`` of parameter ``name`` refused (``error``) outside its meaningful range.

    Only the meaningful range (:func:`parameter_rule`): a parameter changed by a sweep or
    :meth:`PackageParameters.replace` may well be implausible, and warning there would repeat.

    Parameters
    ----------
    value : float
        The parameter's value, in its SI unit.
    name : str
        The parameter's name (see :func:`parameter_rule`).
    source : str
        The package, first in the message.
    error : type of Exception
        The exception raised (a :mod:`mancal.errors` class).

    Returns
    -------
    float
        ``value``, unchanged.

    Raises
    ------
    ParameterError
        ``value`` is outside the meaningful range (or ``error``, where given).

    Examples
    --------
    >>> checked_value(8.0, "rotor.mass", "pkg")
    8.0
    >>> try:
    ...     checked_value(-8.0, "rotor.mass", "pkg")
    ... except ParameterError as exc:
    ...     print(str(exc)[:41])
    pkg: rotor.mass = -8 kg is outside 1e-09.
    """
    rule = parameter_rule(name)
    if rule is not None:
        verdict = check_range(name, value, rule)
        if verdict.verdict == "meaningless":
            raise error(f"{source}: {verdict.message}")
    return value


def finite_value(value: Any, key: str, source: str, error: type[Exception] = ParameterError) -> float:
    """``value`` as a finite float (numbers only, booleans refused), naming ``key`` and ``source``.

    Parameters
    ----------
    value : object
        The value read (from a manifest or a replacement).
    key : str
        Its name, in the message.
    source : str
        The package, first in the message.
    error : type of Exception
        The exception raised (a :mod:`mancal.errors` class).

    Returns
    -------
    float
        ``value``, finite.

    Raises
    ------
    ParameterError
        ``value`` is not a number or not finite (or ``error``, where given).

    Examples
    --------
    >>> finite_value(2, "gap", "pkg")
    2.0
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise error(f"{source}: {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise error(f"{source}: {key} must be finite, got {value!r}")
    return value


def _names(entries: Any, key: str, src: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"{src}: {key} must be a non-empty list of {{name, unit}} objects")
    names, units = [], []
    for k, e in enumerate(entries):
        if not isinstance(e, Mapping) or not isinstance(e.get("name"), str):
            raise ParameterError(f"{src}: {key}[{k}] must be an object with a string 'name'")
        names.append(e["name"])
        units.append(str(e.get("unit", "")))
    if len(set(names)) != len(names):
        raise ParameterError(f"{src}: {key} has repeated names")
    return tuple(names), tuple(units)


def weight_matrix(W: Any, key: str, size: int, definite: bool, src: str) -> np.ndarray:
    """A ``size x size`` LQ weight, finite and checked by :func:`mancal.linalg.weights.check_weight`.

    Parameters
    ----------
    W : array_like, shape (size, size)
        The weight as the manifest holds it.
    key : str
        Its name (``weights.Q``), in the messages.
    size : int
        Number of states (``Q``) or inputs (``R``).
    definite : bool
        Require positive definite (``R``); else positive semidefinite (``Q``).
    src : str
        The package, first in the messages.

    Returns
    -------
    ndarray, shape (size, size)
        The weight, symmetric.

    Raises
    ------
    ParameterError
        Not a finite ``size x size`` matrix of numbers, or not symmetric (semi)definite.

    Examples
    --------
    >>> weight_matrix([[2.0]], "weights.R", 1, True, "pkg").tolist()
    [[2.0]]
    """
    try:
        W = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{src}: {key} must be a matrix of numbers") from None
    if W.shape != (size, size) or not np.all(np.isfinite(W)):
        raise ParameterError(f"{src}: {key} must be a finite {size}x{size} matrix, got shape {W.shape}")
    return check_weight(W, key, definite=definite, error=ParameterError, prefix=f"{src}: ")


def _manifest_value(entry: Mapping[str, Any], k: int, src: str) -> float:
    # Hashes protect the code, not the values: every value gets the file loaders' range checks.
    name = entry["name"]
    key = f"{MANIFEST} parameters[{k}].value ({name})"
    value = finite_value(entry.get("value"), key, src)
    rule = parameter_rule(name)
    return value if rule is None else in_range(value, f"{MANIFEST} parameters[{k}] {name}", src, rule)


def _bearing(entry: Any, k: int, pars: tuple[str, ...], inputs: tuple[str, ...], module: ModuleType,
             src: str) -> PackageBearing:
    where = f"bearings[{k}]"
    if not isinstance(entry, Mapping):
        raise ParameterError(f"{src}: {where} must be an object")
    for key in ("name", "inputs", "coils", "poles", "B_sat", "functions"):
        if key not in entry:
            raise ParameterError(f"{src}: {where} has no key {key!r}")
    b_inputs = tuple(str(u) for u in entry["inputs"])
    unknown = [u for u in b_inputs if u not in inputs]
    if unknown:
        raise ParameterError(f"{src}: {where}.inputs names {', '.join(unknown)}, not inputs of the package")
    fns = dict(entry["functions"])
    for role, fname in fns.items():
        if not callable(getattr(module, str(fname), None)):
            raise ParameterError(f"{src}: {where}.functions.{role} is {fname!r}, which numpy_model.py does not define")
    gap = entry.get("gap")
    if gap is not None and gap not in pars:
        raise ParameterError(f"{src}: {where}.gap names {gap!r}, not a parameter of the package")
    if gap is None:
        # The generator's naming: "<bearing>.gap" or "<bearing>.<phase>.gap" (one bearing: "gap").
        bname = str(entry["name"])
        found = [n for n in pars if n.endswith(".gap") and n.startswith(bname + ".")]
        gap = found[0] if found else None
    coils = entry["coils"]
    if not isinstance(coils, list) or not coils:
        raise ParameterError(f"{src}: {where}.coils must be a non-empty list")
    coil_names = tuple(str(c.get("name")) if isinstance(c, Mapping) else str(c) for c in coils)
    bias = control = None
    law = entry.get("current_law")
    if law is None and all(isinstance(c, Mapping) and "bias_parameter" in c and "control" in c for c in coils):
        # The generator's form: each coil {"name", "bias_parameter", "control": [per bearing input]}.
        law = {"bias": [c["bias_parameter"] for c in coils], "control": [c["control"] for c in coils]}
    if law is not None:
        try:
            bias = tuple(str(b) for b in law["bias"])
            control = np.array(law["control"], dtype=float).reshape(len(coil_names), len(b_inputs))
        except (KeyError, TypeError, ValueError):
            raise ParameterError(f"{src}: {where}.current_law must be {{bias: [parameter per coil], "
                                 "control: [[coefficient per input] per coil]}") from None
        missing = [b for b in bias if b not in pars]
        if missing or len(bias) != len(coil_names):
            raise ParameterError(f"{src}: {where}.current_law.bias must name one parameter per coil")
    resistance = _coil_resistances(coils, pars, where, src)
    return PackageBearing(
        name=str(entry["name"]), inputs=b_inputs, coils=coil_names, resistance=resistance,
        poles=tuple(dict(p) for p in entry["poles"]),
        B_sat=in_range(finite_value(entry["B_sat"], f"{where}.B_sat", src), f"{MANIFEST} {where}.B_sat", src,
                       "magnetic.B_sat"), functions=fns, gap=gap, bias=bias,
        control=control)


def _coil_resistances(coils: list, pars: tuple[str, ...], where: str, src: str) -> tuple[str, ...] | None:
    """Each coil's ``resistance_parameter`` (all or none), each a parameter of the package."""
    given = [c.get("resistance_parameter") if isinstance(c, Mapping) else None for c in coils]
    if all(g is None for g in given):
        return None
    for c, g in enumerate(given):
        if not isinstance(g, str) or g not in pars:
            raise ParameterError(f"{src}: {where}.coils[{c}].resistance_parameter is {g!r}, not a parameter of "
                                 "the package (every coil names one, or none does)")
    return tuple(str(g) for g in given)


def _read_manifest(path: str | Path) -> tuple[Path, str, dict]:
    """``(folder, how messages name it, manifest)`` of a model package: the folder's manifest read
    as JSON of this format with every required key, the folder resolved."""
    shown = str(path)
    folder = Path(path)
    if not folder.exists():
        raise ParameterError(f"model package {shown!r} does not exist")
    if not folder.is_dir():
        raise ParameterError(f"model package {shown!r} is not a folder")
    folder = folder.resolve()
    src = f"model package {shown!r}"
    mpath = folder / MANIFEST
    if not mpath.is_file():
        # Worded for --system, where a folder may also have been meant as a parameter file.
        raise ParameterError(f"{shown!r} is a directory, not a TOML file, and not a model package: no {MANIFEST} "
                             "(a package is written by mancal derive --topology FILE --out DIR)")
    try:
        raw = mpath.read_bytes()
        if len(raw) > _MAX_MANIFEST_BYTES:
            raise ParameterError(f"{src}: {MANIFEST} has {len(raw)} bytes, more than a manifest has")
        manifest = json.loads(raw.decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{src}: {MANIFEST} is not readable JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ParameterError(f"{src}: {MANIFEST} must hold a JSON object")
    if manifest.get("format") != FORMAT:
        raise ParameterError(f"{src}: {MANIFEST} format is {manifest.get('format')!r}; this mancal reads {FORMAT!r}")
    missing = [k for k in _REQUIRED_KEYS if k not in manifest]
    if missing:
        raise ParameterError(f"{src}: {MANIFEST} lacks the key(s) {', '.join(missing)}")
    return folder, src, manifest


def _omega_parameter(manifest: Mapping[str, Any], pars: tuple[str, ...], src: str) -> str:
    """The electrical-frequency parameter (rad/s) of a time-periodic package."""
    exc_ = manifest.get("excitation") or {}
    fallback = next((k for k in ("w", "excitation.w") if k in pars), None)
    omega = exc_.get("omega", fallback) if isinstance(exc_, Mapping) else fallback
    if omega not in pars:
        raise ParameterError(f"{src}: a time-periodic package needs excitation.omega naming its "
                             "electrical-frequency parameter (rad/s)")
    return omega


def load_model_package(path: str | Path) -> ModelPackage:
    """Read, verify and import a model package folder.

    Parameters
    ----------
    path : str or Path
        The folder written by ``mancal derive --topology FILE --out DIR``.

    Returns
    -------
    ModelPackage
        The package: its manifest, the verified NumPy and CasADi modules, the parameters, states and inputs.

    Raises
    ------
    ParameterError
        Not a folder, no ``manifest.json`` (not a model package), a manifest that is not JSON,
        of another ``format`` or missing a required key, a file whose sha256 differs from the
        manifest's (named: the folder was edited after generation, regenerate it), parameters
        that differ from ``numpy_model.PARAMETERS``, or a function the manifest lists and the
        module lacks. Every message names the folder (and the file or key).

    Examples
    --------
    >>> import tempfile, pathlib, mancal
    >>> from mancal.model.package import load_model_package, write_test_package
    >>> folder = pathlib.Path(write_test_package(tempfile.mkdtemp()))
    >>> load_model_package(folder).input_names
    ('a.u_x', 'b.u_x', 'a.u_y', 'b.u_y')
    >>> with open(folder / "numpy_model.py", "a") as f:
    ...     _ = f.write("# edited\\n")
    >>> try:
    ...     load_model_package(folder)
    ... except mancal.ParameterError as exc:
    ...     print(str(exc).split(": ", 1)[1][:60])
    numpy_model.py does not match its sha256 in manifest.json (e
    """
    folder, src, manifest = _read_manifest(path)
    # Every hashed file first, so that an edited file is named before anything is run; the
    # module runs from the bytes whose hash matched.
    files = manifest["files"]
    if not isinstance(files, Mapping) or "numpy_model.py" not in files:
        raise ParameterError(f"{src}: {MANIFEST} files must map file names to sha256, numpy_model.py among them")
    contents = {fname: read_verified(folder, fname, digest, src) for fname, digest in sorted(files.items())}

    pars, units = _names(manifest["parameters"], "parameters", src)
    values = np.array([_manifest_value(e, k, src) for k, e in enumerate(manifest["parameters"])])
    states, state_units = _names(manifest["states"], "states", src)
    inputs, input_units = _names(manifest["inputs"], "inputs", src)
    module = exec_module(contents["numpy_model.py"], folder / "numpy_model.py", folder)
    declared = tuple(getattr(module, "PARAMETERS", ()))
    if declared != pars:
        raise ParameterError(f"{src}: numpy_model.PARAMETERS differs from {MANIFEST} parameters")
    for fname in (*_CORE_FUNCTIONS, *manifest["functions"]):
        if not callable(getattr(module, fname, None)):
            raise ParameterError(f"{src}: numpy_model.py does not define {fname}() (listed in the contract or "
                                 f"{MANIFEST} functions)")
    weights = manifest["weights"]
    if not isinstance(weights, Mapping) or "Q" not in weights or "R" not in weights:
        raise ParameterError(f"{src}: {MANIFEST} weights must have Q and R")
    Q = weight_matrix(weights["Q"], "weights.Q", len(states), False, src)
    R = weight_matrix(weights["R"], "weights.R", len(inputs), True, src)
    time_periodic = boolean(manifest["time_periodic"], f"{MANIFEST} time_periodic", src)
    omega = _omega_parameter(manifest, pars, src) if time_periodic else None
    if not isinstance(manifest["bearings"], list):
        raise ParameterError(f"{src}: {MANIFEST} bearings must be a list")
    bearings = tuple(_bearing(b, k, pars, inputs, module, src) for k, b in enumerate(manifest["bearings"]))
    return ModelPackage(path=folder, name=str(manifest["name"]), description=str(manifest.get("description", "")),
                        manifest=manifest, parameter_names=pars, parameter_values=values, parameter_units=units,
                        state_names=states, state_units=state_units, input_names=inputs, input_units=input_units,
                        Q=Q, R=R, time_periodic=time_periodic, omega_parameter=omega, bearings=bearings,
                        numpy_model=module)
