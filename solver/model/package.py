"""Generated model packages: a user's bearing or machine as a folder of generated code.

``mancal derive --topology FILE --out DIR`` writes a *model package*::

    DIR/__init__.py        docstring naming the source file
    DIR/manifest.json      format, parameters (packed order), states, inputs, weights, bearings,
                           functions, sha256 of every file
    DIR/numpy_model.py     A(p), B(p), B_t(p, t), rhs(x, u, t, p), per-bearing figures
    DIR/casadi_model.py    the same in CasADi (imported only when asked for)

What the runtime reads of ``manifest.json``: ``format`` (``"mancal-model-package/1"``),
``name``, ``description``, ``parameters`` (``[{name, value, unit}]`` in the packed order of
``p``, equal to ``numpy_model.PARAMETERS``), ``states`` and ``inputs`` (``[{name, unit}]``),
``weights`` (``Q``, ``R``), ``time_periodic`` and, for a time-periodic package,
``excitation.omega`` (the name of the electrical-frequency parameter; ``B_t`` has period
``pi / w``), ``functions`` (every one must exist in ``numpy_model.py``), ``files`` (sha256 of
each file, all checked before anything is imported) and ``bearings``: per bearing its
``name``, ``inputs``, ``coils`` (each ``{name, bias_parameter, control}``: the coil current
``bias + control . u_b``), ``poles`` (``{angle, ...}``), ``B_sat`` and ``functions`` (the
names of its ``stiffness``, ``current_gain``, ``inductance``, ``flux_density``, ``bias_force``,
``force`` and ``pole_flux_density`` functions). A bearing's gap is the parameter
``<bearing>.gap`` (or ``gap`` for a single bearing); the sensor-to-bearing map is
``numpy_model.sensor_to_bearing(p)`` when generated, else the rigid rotor's interpolation between
the parameters ``<plane>.position`` and ``<bearing>.position`` (identity for a point mass).

:func:`load_model_package` reads and verifies such a folder and :func:`mancal.load_system`
turns it into a :class:`~mancal.model.systems.System` (``mancal --system DIR``), whose design
matrices come from the package's ``A``/``B``, whose weights come from the manifest and whose
time-periodic and nonlinear models (simulation, Floquet analysis, region of attraction) are the
package's ``B_t`` and ``rhs``.

Parameter files that point to a package
---------------------------------------
A TOML file with ``kind = "model-package"`` loads a package with some parameters changed::

    kind = "model-package"
    name = "my-bearing-hot"          # optional (default: the package's name)
    description = "..."              # optional
    package = "../my_bearing"        # the folder, relative to this file (or absolute)

    [parameters]                     # optional: new SI values by parameter name
    gap = 6.0e-4
    bias_current = 2.5

    [weights]                        # optional: Q/Q_diag and R/R_diag, as in any parameter file
    R_diag = [1, 1, 1, 1]

Every parameter name must be one of the package's (``manifest.json`` ``parameters``); the
values replace the manifest's in the packed vector ``p``.

Trust
-----
Loading a package *runs its Python code* (the generated modules are imported). The hashes in
the manifest detect a file changed after generation, not a malicious package: load only
packages you generated or trust, as you would any Python module.

Modules are imported by file path with :mod:`importlib` under a name unique to the folder and
its content (``mancal_model_package_<digest>_numpy_model``), without touching ``sys.path`` or
``sys.modules``, so two packages (or two versions of one) can be loaded in the same process.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError

__all__ = [
    "FORMAT", "MANIFEST", "ModelPackage", "PackageBearing", "PackageParameters", "PackagePlant",
    "load_model_package", "is_model_package", "parse_package_file", "BearingReport", "bearing_figures",
    "load_capacity", "write_test_package",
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
#: Largest manifest read (bytes); a manifest is a few kB.
_MAX_MANIFEST_BYTES = 4 << 20


def is_model_package(path: str | Path) -> bool:
    """Whether ``path`` is a folder (a model package is one; :func:`load_model_package` checks the rest).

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
            path = self.path / "casadi_model.py"
            if not path.is_file():
                raise ParameterError(f"model package {str(self.path)!r} has no casadi_model.py")
            self._lazy["casadi"] = _import_module(path, self.path)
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
            p[self.index(key)] = _finite_value(value, key, f"model package {self.name!r}", ArgumentError)
        return p

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in ``p``; unknown names are refused, listing the known ones."""
        try:
            return self.parameter_names.index(name)
        except ValueError:
            raise ArgumentError(f"model package {self.name!r} has no parameter {name!r}; its parameters: "
                                f"{', '.join(self.parameter_names)}") from None


# --------------------------------------------------------------------------- loading


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _import_module(path: Path, folder: Path) -> ModuleType:
    """Import ``path`` as a module of its own, named after the folder and the file's content."""
    digest = hashlib.sha256(str(folder).encode() + b"\0" + path.read_bytes()).hexdigest()[:16]
    name = f"mancal_model_package_{digest}_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ParameterError(f"model package {str(folder)!r}: {path.name} cannot be imported")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # generated code failing to import is the package's error, named
        raise ParameterError(f"model package {str(folder)!r}: importing {path.name} failed "
                             f"({type(exc).__name__}: {exc})") from None
    return module


def _finite_value(value: Any, key: str, source: str, error: type[Exception] = ParameterError) -> float:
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


def _weight(W: Any, key: str, size: int, definite: bool, src: str) -> np.ndarray:
    from mancal.linalg.weights import check_weight

    try:
        W = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{src}: {key} must be a matrix of numbers") from None
    if W.shape != (size, size) or not np.all(np.isfinite(W)):
        raise ParameterError(f"{src}: {key} must be a finite {size}x{size} matrix, got shape {W.shape}")
    return check_weight(W, key, definite=definite, error=ParameterError, prefix=f"{src}: ")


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
    return PackageBearing(
        name=str(entry["name"]), inputs=b_inputs, coils=coil_names,
        poles=tuple(dict(p) for p in entry["poles"]),
        B_sat=_finite_value(entry["B_sat"], f"{where}.B_sat", src), functions=fns, gap=gap, bias=bias,
        control=control)


def load_model_package(path: str | Path) -> ModelPackage:
    """Read, verify and import a model package folder.

    Parameters
    ----------
    path : str or Path
        The folder written by ``mancal derive --topology FILE --out DIR``.

    Returns
    -------
    ModelPackage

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
    ('u_ax', 'u_bx', 'u_ay', 'u_by')
    >>> with open(folder / "numpy_model.py", "a") as f:
    ...     _ = f.write("# edited\\n")
    >>> try:
    ...     load_model_package(folder)
    ... except mancal.ParameterError as exc:
    ...     print(str(exc).split(": ", 1)[1][:60])
    numpy_model.py does not match its sha256 in manifest.json (e
    """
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
    # Every hashed file first, so that an edited file is named before anything is imported.
    files = manifest["files"]
    if not isinstance(files, Mapping) or "numpy_model.py" not in files:
        raise ParameterError(f"{src}: {MANIFEST} files must map file names to sha256, numpy_model.py among them")
    for fname, digest in sorted(files.items()):
        fpath = folder / fname
        if Path(fname).name != fname:
            raise ParameterError(f"{src}: {MANIFEST} files names {fname!r}, not a file of the folder")
        if not fpath.is_file():
            raise ParameterError(f"{src}: {fname} is missing (listed in {MANIFEST})")
        if _sha256(fpath) != digest:
            raise ParameterError(f"{src}: {fname} does not match its sha256 in {MANIFEST} (edited after "
                                 "generation? regenerate the package)")

    pars, units = _names(manifest["parameters"], "parameters", src)
    values = np.array([_finite_value(e.get("value"), f"parameters[{k}].value ({e['name']})", src)
                       for k, e in enumerate(manifest["parameters"])])
    states, state_units = _names(manifest["states"], "states", src)
    inputs, input_units = _names(manifest["inputs"], "inputs", src)
    module = _import_module(folder / "numpy_model.py", folder)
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
    Q = _weight(weights["Q"], "weights.Q", len(states), False, src)
    R = _weight(weights["R"], "weights.R", len(inputs), True, src)
    time_periodic = manifest["time_periodic"]
    if not isinstance(time_periodic, bool):
        raise ParameterError(f"{src}: {MANIFEST} time_periodic must be true or false")
    omega = None
    if time_periodic:
        exc_ = manifest.get("excitation") or {}
        fallback = next((k for k in ("w", "excitation.w") if k in pars), None)
        omega = exc_.get("omega", fallback) if isinstance(exc_, Mapping) else fallback
        if omega not in pars:
            raise ParameterError(f"{src}: a time-periodic package needs excitation.omega naming its "
                                 "electrical-frequency parameter (rad/s)")
    if not isinstance(manifest["bearings"], list):
        raise ParameterError(f"{src}: {MANIFEST} bearings must be a list")
    bearings = tuple(_bearing(b, k, pars, inputs, module, src) for k, b in enumerate(manifest["bearings"]))
    return ModelPackage(path=folder, name=str(manifest["name"]), description=str(manifest.get("description", "")),
                        manifest=manifest, parameter_names=pars, parameter_values=values, parameter_units=units,
                        state_names=states, state_units=state_units, input_names=inputs, input_units=input_units,
                        Q=Q, R=R, time_periodic=time_periodic, omega_parameter=omega, bearings=bearings,
                        numpy_model=module)


# --------------------------------------------------------------------------- parameters and plant


@dataclass(frozen=True, eq=False)
class PackageParameters:
    """A model package at a parameter set: what a :class:`~mancal.model.systems.System` of a package holds.

    Attributes
    ----------
    package : ModelPackage
    values : ndarray, shape (N,)
        The packed parameter vector ``p`` (SI), in ``package.parameter_names`` order.
    name, description : str
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    source : str
        The folder, or the ``kind = "model-package"`` parameter file that named it.

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> s = mancal.load_system(write_test_package(tempfile.mkdtemp()))
    >>> s.parameters["h"], s.parameters.replace(h=5e-4)["h"]
    (0.0004, 0.0005)
    """

    package: ModelPackage = field(repr=False)
    values: np.ndarray = field(repr=False)
    name: str
    description: str = ""
    Q: np.ndarray | None = field(default=None, repr=False)
    R: np.ndarray | None = field(default=None, repr=False)
    source: str = ""

    def __post_init__(self):
        values = np.array(self.values, dtype=float)
        values.setflags(write=False)
        object.__setattr__(self, "values", values)
        if self.Q is None:
            object.__setattr__(self, "Q", self.package.Q)
        if self.R is None:
            object.__setattr__(self, "R", self.package.R)

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.package.index(name)])

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` (SI) in the packed order."""
        return {k: float(v) for k, v in zip(self.package.parameter_names, self.values)}

    def replace(self, **changes: float) -> "PackageParameters":
        """Copy with parameters changed by name (SI values).

        Raises
        ------
        ArgumentError
            An unknown name (the message lists the package's parameters) or a non-finite value.

        Examples
        --------
        >>> import tempfile, mancal
        >>> from mancal.model.package import write_test_package
        >>> p = mancal.load_system(write_test_package(tempfile.mkdtemp())).parameters
        >>> p.replace(I_0=1.5)["I_0"]
        1.5
        """
        values = np.array(self.values)
        for key, value in changes.items():
            values[self.package.index(key)] = _finite_value(value, key, f"model package {self.package.name!r}",
                                                            ArgumentError)
        return PackageParameters(package=self.package, values=values, name=self.name, description=self.description,
                                 Q=self.Q, R=self.R, source=self.source)


class PackagePlant:
    """The physical model of a package at a parameter set (the :class:`System`'s ``plant``).

    The same interface as :class:`mancal.model.evaluate.ThesisPlant`: ``A``, ``B``,
    ``B_t(t)``, ``rhs(x, u, t)``, ``sensor_to_bearing``, ``gap``, ``bias_current``, ``omega``
    (electrical frequency or ``None``), ``time_periodic``, ``period`` (``pi/omega`` or ``None``).

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> plant = mancal.load_system(write_test_package(tempfile.mkdtemp())).plant
    >>> plant.B_t(0.0).shape, plant.gap, round(plant.period * 1e3, 4)   # period in ms
    ((8, 4), 0.0004, 4.1667)
    """

    def __init__(self, params: PackageParameters):
        self.parameters = params
        self.package = params.package
        self.p = np.asarray(params.values, dtype=float)

    def _call(self, what: str, *args):
        fn = self.package.function(what)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                value = np.asarray(fn(*args), dtype=float)
            except (ArithmeticError, ValueError) as exc:
                raise ParameterError(f"{self.parameters.name}: the package's {what} cannot be evaluated "
                                     f"({type(exc).__name__}: {exc})") from None
        if not np.all(np.isfinite(value)):
            raise ParameterError(f"{self.parameters.name}: the package's {what} is not finite at these parameters")
        return value

    @property
    def time_periodic(self) -> bool:
        return self.package.time_periodic

    @property
    def omega(self) -> float | None:
        """Electrical frequency (rad/s) of a time-periodic package, else ``None``."""
        name = self.package.omega_parameter
        return None if name is None else self.parameters[name]

    @property
    def period(self) -> float | None:
        """Period ``pi / omega`` (s) of ``B_t``, or ``None`` when the model is not time-periodic."""
        w = self.omega
        return math.pi / w if w else None

    @property
    def A(self) -> np.ndarray:
        return self._call("A", self.p)

    @property
    def B(self) -> np.ndarray:
        return self._call("B", self.p)

    def B_t(self, t) -> np.ndarray:
        """Input matrix at times ``t``: shape ``t.shape + (n, m)``."""
        t = np.asarray(t, dtype=float)
        return self._call("B_t", self.p, t)

    def rhs(self, x, u, t) -> np.ndarray:
        """Nonlinear ``x'`` at states ``x`` (..., n), inputs ``u`` (..., m), time ``t`` (s)."""
        fn = self.package.function("rhs")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return np.asarray(fn(x, u, t, self.p))

    @property
    def sensor_to_bearing(self) -> np.ndarray:
        """``z_B = T z_S`` (p, p), ``z_B = [x_<b1>, x_<b2>, ..., y_<b1>, y_<b2>, ...]``.

        The package's ``sensor_to_bearing(p)`` when it has one. Otherwise: the identity for a
        point mass (2 positions, one bearing); for a rigid rotor (positions ``x_<plane>`` for two
        sensor planes, then ``y_<plane>``) the linear interpolation of the rigid rotor's
        displacement between the planes, at the parameters ``<plane>.position`` and
        ``<bearing>.position`` (m) -- the generator's names.
        """
        pkg = self.package
        half = pkg.n // 2
        if callable(getattr(pkg.numpy_model, "sensor_to_bearing", None)):
            return self._call("sensor_to_bearing", self.p).reshape(half, half)
        nb = len(pkg.bearings)
        if half == 2 and nb <= 1:
            return np.eye(2)
        names = pkg.state_names[:half]
        planes = [n.split("_", 1)[1] if "_" in n else "" for n in names[:half // 2]]
        try:
            zs = [self.parameters[f"{pl}.position"] for pl in planes]
            zb = [self.parameters[f"{b.name}.position"] for b in pkg.bearings]
        except ArgumentError:
            zs = zb = None
        if half == 4 and nb == 2 and zs is not None and zs[0] != zs[1]:
            # x(z) = x_1 + (z - z_1)/(z_2 - z_1) (x_2 - x_1) for the rigid rotor, per axis.
            W = np.array([[(zs[1] - z) / (zs[1] - zs[0]), (z - zs[0]) / (zs[1] - zs[0])] for z in zb])
            return np.kron(np.eye(2), W)
        raise ArgumentError(f"model package {pkg.name!r} has no sensor_to_bearing(p): the bearing displacements "
                            "(contact limits) are unknown")

    @property
    def gap(self) -> float:
        """The smallest nominal air gap of the bearings (m)."""
        names = [b.gap for b in self.package.bearings if b.gap]
        if not names:
            names = [k for k in ("gap", "h") if k in self.package.parameter_names][:1]
        if not names:
            names = [k for k in self.package.parameter_names if k.endswith(".gap")]
        if not names:
            raise ArgumentError(f"model package {self.package.name!r} names no gap parameter (bearings[*].gap)")
        return min(self.parameters[k] for k in names)

    @property
    def bias_current(self) -> float:
        """The largest ``|u_k|`` (A) that keeps every biased coil current non-negative.

        From the current laws ``i_c = b_c + sum_j C_cj u_j``: ``min_c b_c / sum_j |C_cj|`` over
        the coils with a positive bias (exact for differential pairs ``b +- u``). Without
        current laws: the parameter ``bias_current`` or ``I_0``.
        """
        limits = []
        for b in self.package.bearings:
            if b.bias is None or b.control is None:
                continue
            for name, row in zip(b.bias, b.control):
                bias, gain = self.parameters[name], float(np.sum(np.abs(row)))
                if bias > 0 and gain > 0:
                    limits.append(bias / gain)
        if limits:
            return min(limits)
        for k in ("bias_current", "I_0"):
            if k in self.package.parameter_names:
                return self.parameters[k]
        raise ArgumentError(f"model package {self.package.name!r} gives no coil current law (bearings[*]."
                            "current_law) nor a bias_current parameter: current limits are unknown")


# --------------------------------------------------------------------------- bearing figures


@dataclass(frozen=True, eq=False)
class BearingReport:
    """A package bearing's figures at the centre and bias (issue 9 item 4), SI units.

    Attributes
    ----------
    name : str
    stiffness : ndarray, shape (2, 2)
        ``df/dq`` (N/m; positive diagonal: the magnets pull the rotor off centre).
    current_gain : ndarray, shape (2, m_b)
        ``df/du`` (N/A).
    inductance : ndarray, shape (n_coils, n_coils)
        Coil inductance matrix (H).
    flux_density : ndarray, shape (n_poles,)
        Signed pole flux density at bias (T).
    bias_force : ndarray, shape (2,)
        Force at the centre with the bias currents (N).
    load_capacity : float
        Largest force (N) the centred bearing can produce in its weakest direction with every
        pole at ``|B_k| <= B_sat`` (see :func:`load_capacity`); ``nan`` without the bearing's
        ``force``/``pole_flux_density`` functions.
    load_capacity_over : str
        ``"inputs"`` (coil currents by the bearing's current law) or ``"coil currents"``
        (free coil currents: no current law in the manifest, or a time-periodic package, whose
        ``force_<b>`` takes the instantaneous magnetizing currents).
    B_sat : float
        Saturation flux density (T).
    """

    name: str
    stiffness: np.ndarray
    current_gain: np.ndarray
    inductance: np.ndarray
    flux_density: np.ndarray
    bias_force: np.ndarray
    load_capacity: float
    load_capacity_over: str
    B_sat: float

    def to_dict(self) -> dict:
        return {"name": self.name, "stiffness": self.stiffness, "current_gain": self.current_gain,
                "inductance": self.inductance, "flux_density": self.flux_density, "bias_force": self.bias_force,
                "load_capacity": self.load_capacity, "load_capacity_over": self.load_capacity_over,
                "B_sat": self.B_sat}


def _quadratic_structure(force, flux, n_coils: int, scale: float, src: str):
    """``f_r(i) = 1/2 i' H_r i`` and ``B(i) = D i`` at the centre, read off the package's functions.

    At the centre the network is linear in the MMFs, so the pole flux densities are linear and
    the forces quadratic in the coil currents: ``H_r[a, b] = f_r(e_a + e_b) - f_r(e_a) - f_r(e_b)``
    and ``H_r[a, a] = 2 f_r(e_a)`` (unit currents ``scale`` A, then rescaled). The structure is
    checked at random currents (1e-8 relative); ``None`` when it does not hold.
    """
    E = np.eye(n_coils) * scale
    f1 = np.array([force(E[a]) for a in range(n_coils)])                    # (c, 2)
    H = np.zeros((2, n_coils, n_coils))
    for a in range(n_coils):
        H[:, a, a] = 2 * f1[a]
        for c in range(a + 1, n_coils):
            H[:, a, c] = H[:, c, a] = force(E[a] + E[c]) - f1[a] - f1[c]
    H /= scale ** 2
    D = np.array([flux(E[a]) for a in range(n_coils)]).T / scale                # (poles, c)
    rng = np.random.default_rng(1)
    for _ in range(3):
        i = rng.normal(0, scale, n_coils)
        f_true, b_true = force(i), flux(i)
        f_fit = 0.5 * np.einsum("a,rab,b->r", i, H, i)
        if (np.max(np.abs(f_fit - f_true)) > 1e-8 * (np.max(np.abs(f_true)) + 1e-300)
                or np.max(np.abs(D @ i - b_true)) > 1e-8 * (np.max(np.abs(b_true)) + 1e-300)):
            return None
    return H, D


def load_capacity(force, flux, bias: np.ndarray, control: np.ndarray, B_sat: float, directions: int = 72,
                  starts: int = 4, seed: int = 0) -> tuple[float, np.ndarray]:
    """Largest centred-rotor force in each direction with every pole at ``|B_k| <= B_sat`` (N).

    For each direction ``d`` maximizes ``d . f(bias + C u)`` over ``u`` subject to
    ``|B_k(bias + C u)| <= B_sat``, by SLSQP from ``u = 0`` and ``starts`` random points (as
    :meth:`mancal.derive.topology.TopologyModel.load_capacity`, on the package's NumPy functions,
    no SymPy). When the force is quadratic and the flux densities linear in the currents (a
    linear network at the centre, checked), the objective and constraints use that structure
    with exact gradients; otherwise the functions directly, with finite-difference gradients.
    The problem is not convex in general: the figures are the best found, a lower bound.

    Parameters
    ----------
    force : callable ``i -> (2,)``
        Force (N) at the centre for coil currents ``i`` (A).
    flux : callable ``i -> (n_poles,)``
        Pole flux densities (T) at the centre.
    bias : ndarray, shape (n_coils,)
    control : ndarray, shape (n_coils, k)
        ``i = bias + control @ u``; the identity with zero bias optimizes the coil currents freely.
    B_sat : float
    directions, starts, seed : int
        Evenly spaced directions; random starts per direction and their seed.

    Returns
    -------
    capacity : float
        The minimum over the directions (N).
    per_direction : ndarray, shape (directions,)

    Examples
    --------
    One pole pair on the x axis (unit areas and gaps, no y force): the force is
    ``(i_1^2 - i_2^2) / 2`` and ``B_k = i_k``, so with ``B_sat = 1`` it reaches ``1/2`` N along
    ``+x`` and ``-x`` and nothing along ``y``:

    >>> force = lambda i: np.array([0.5 * (i[0] ** 2 - i[1] ** 2), 0.0])
    >>> cap, per = load_capacity(force, lambda i: np.asarray(i, float), np.zeros(2), np.eye(2), 1.0, directions=4)
    >>> [round(float(v), 6) + 0.0 for v in per]
    [0.5, 0.0, 0.5, 0.0]
    """
    from scipy.optimize import minimize

    bias = np.asarray(bias, dtype=float)
    C = np.asarray(control, dtype=float)
    scale = max(1.0, float(np.max(np.abs(bias))) if bias.size else 1.0)
    structure = _quadratic_structure(force, flux, bias.size, scale, "")
    free = not np.any(bias)
    if free:
        # No bias: u = 0 is a stationary point of the quadratic force (zero gradient), where
        # SLSQP stops at once. Start instead from random currents of the size that brings a
        # pole to about B_sat, and try more of them.
        D0 = structure[1] if structure is not None else np.array(
            [flux(scale * e) for e in np.eye(bias.size)]).T / scale
        gain = float(np.max(np.linalg.norm(D0 @ C, axis=1))) if D0.size else 0.0
        scale = B_sat / gain if gain > 0 else scale
        starts = max(starts, 8)
    rng = np.random.default_rng(seed)
    out = np.empty(directions)
    for j in range(directions):
        a = 2 * np.pi * j / directions
        dvec = np.array([np.cos(a), np.sin(a)])
        if structure is not None:
            H = np.tensordot(dvec, structure[0], axes=(0, 0))
            D = structure[1]
            obj = (lambda u, H=H: -0.5 * (bias + C @ u) @ H @ (bias + C @ u))
            jac = (lambda u, H=H: -(C.T @ H @ (bias + C @ u)))
            Bf = (lambda u: D @ (bias + C @ u))
            cons = [{"type": "ineq", "fun": lambda u: B_sat - Bf(u), "jac": lambda u: -D @ C},
                    {"type": "ineq", "fun": lambda u: B_sat + Bf(u), "jac": lambda u: D @ C}]
        else:
            obj = (lambda u, dvec=dvec: -float(dvec @ force(bias + C @ u)))
            jac = None
            Bf = (lambda u: np.asarray(flux(bias + C @ u), dtype=float))
            cons = [{"type": "ineq", "fun": lambda u: B_sat - Bf(u)},
                    {"type": "ineq", "fun": lambda u: B_sat + Bf(u)}]
        best = -np.inf
        for s in range(starts + 1):
            u0 = np.zeros(C.shape[1]) if s == 0 and not free else rng.normal(0, scale, C.shape[1])
            res = minimize(obj, u0, jac=jac, constraints=cons, method="SLSQP", options={"maxiter": 200})
            # SLSQP meets its constraints to about 1e-8 relative; 1e-6 accepts that.
            if np.all(np.abs(Bf(res.x)) <= B_sat * (1 + 1e-6)):
                best = max(best, -float(res.fun))
        out[j] = best
    return float(np.min(out)), out


def bearing_figures(system, directions: int = 72) -> list[BearingReport]:
    """Figures of every bearing of a model-package system at the centre and bias.

    Parameters
    ----------
    system : System
        A system of a model package (``mancal.load_system(DIR)``).
    directions : int
        Directions of the load-capacity search.

    Returns
    -------
    list of BearingReport

    Raises
    ------
    ArgumentError
        ``system`` is not a model package.
    ParameterError
        A pole's flux density at bias exceeds the bearing's ``B_sat`` (the message names the
        bearing and the pole), or a figure is not finite.

    Examples
    --------
    The prototype assembled as a package has no per-bearing functions (a generated package has):

    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> bearing_figures(mancal.load_system(write_test_package(tempfile.mkdtemp())))
    []
    """
    params = getattr(system, "parameters", None)
    if not getattr(system, "is_package", False):
        raise ArgumentError(f"bearing figures need a model-package system, not {getattr(system, 'name', system)!r}")
    pkg, p = params.package, np.asarray(params.values, dtype=float)
    plant = PackagePlant(params)
    out = []
    for b in pkg.bearings:
        def fig(role: str, *args, b=b):
            fname = b.functions.get(role)
            if fname is None:
                raise ParameterError(f"model package {pkg.name!r}: bearing {b.name!r} lists no {role} function")
            return plant._call(fname, *args)

        Bk = fig("flux_density", p).reshape(-1)
        over = [f"poles[{k}] ({b.poles[k].get('angle', '?')} deg) has |B| = {abs(v):.3g} T at bias"
                for k, v in enumerate(Bk) if abs(v) > b.B_sat]
        if over:
            raise ParameterError(f"{params.name}: bearing {b.name!r}: {'; '.join(over)}, above B_sat = {b.B_sat:g} T")
        cap, over_what = math.nan, "inputs"
        if "force" in b.functions and "pole_flux_density" in b.functions:
            q0 = np.zeros(2)
            fforce = (lambda i, b=b: fig("force", q0, np.asarray(i, dtype=float), p).reshape(2))
            fflux = (lambda i, b=b: fig("pole_flux_density", q0, np.asarray(i, dtype=float), p).reshape(-1))
            # Through the magnetizing circuit the currents that enter force_<b> are the
            # instantaneous magnetizing currents, not bias + C u: search over them freely.
            if b.bias is not None and b.control is not None and not pkg.time_periodic:
                bias = np.array([params[name] for name in b.bias])
                control = b.control
            else:
                bias, control, over_what = np.zeros(len(b.coils)), np.eye(len(b.coils)), "coil currents"
            cap = load_capacity(fforce, fflux, bias, control, b.B_sat, directions=directions)[0]
        out.append(BearingReport(
            name=b.name, stiffness=fig("stiffness", p).reshape(2, 2),
            current_gain=fig("current_gain", p).reshape(2, -1), inductance=fig("inductance", p).reshape(
                len(b.coils), len(b.coils)), flux_density=Bk, bias_force=fig("bias_force", p).reshape(2),
            load_capacity=cap, load_capacity_over=over_what, B_sat=b.B_sat))
    return out


# --------------------------------------------------------------------------- parameter files


def parse_package_file(data: Mapping[str, Any], path: Path) -> PackageParameters:
    """The parameters of a ``kind = "model-package"`` parameter file (see the module docstring).

    Parameters
    ----------
    data : dict
        The parsed TOML document.
    path : Path
        The file (``package`` is relative to its folder).

    Returns
    -------
    PackageParameters

    Raises
    ------
    ParameterError
        An unknown key, a missing or bad ``package``, an unknown parameter name, a bad value or
        weight; the message names the file and the key.

    Examples
    --------
    >>> import tempfile, pathlib, mancal
    >>> from mancal.model.package import write_test_package
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = write_test_package(d / "pkg")
    >>> _ = (d / "hot.toml").write_text('kind = "model-package"\\npackage = "pkg"\\n[parameters]\\nh = 5e-4\\n')
    >>> s = mancal.load_system(d / "hot.toml")
    >>> s.name, s.parameters["h"]
    ('prototype-package', 0.0005)
    """
    from mancal.model.tomlfile import check_keys

    src = str(path)
    check_keys(data, {"kind", "name", "description", "package", "parameters", "weights"}, "", src)
    given = data.get("package")
    if not isinstance(given, str) or not given.strip():
        raise ParameterError(f"{src}: package must be the folder of a model package (a string)")
    folder = Path(given)
    if not folder.is_absolute():
        folder = Path(path).parent / folder
    try:
        pkg = load_model_package(folder)
    except ParameterError as exc:
        raise ParameterError(f"{src}: package: {exc}") from None
    values = pkg.pack()
    changes = data.get("parameters", {})
    if not isinstance(changes, Mapping):
        raise ParameterError(f"{src}: parameters must be a table of name = value")
    for key, value in changes.items():
        if key not in pkg.parameter_names:
            raise ParameterError(f"{src}: parameters.{key} is not a parameter of the package; its parameters: "
                                 f"{', '.join(pkg.parameter_names)}")
        values[pkg.index(key)] = _finite_value(value, f"parameters.{key}", src)
    Q, R = pkg.Q, pkg.R
    if "weights" in data:
        w = data["weights"]
        if not isinstance(w, Mapping):
            raise ParameterError(f"{src}: weights must be a table")
        check_keys(w, {"Q", "Q_diag", "R", "R_diag"}, "weights.", src)
        for key, size, definite in (("Q", pkg.n, False), ("R", pkg.m, True)):
            if key in w and f"{key}_diag" in w:
                raise ParameterError(f"{src}: give at most one of weights.{key} and weights.{key}_diag")
            if f"{key}_diag" in w:
                diag = w[f"{key}_diag"]
                if not isinstance(diag, list) or len(diag) != size:
                    raise ParameterError(f"{src}: weights.{key}_diag must be a list of {size} numbers")
                W = _weight(np.diag([_finite_value(v, f"weights.{key}_diag", src) for v in diag]),
                            f"weights.{key}_diag", size, definite, src)
            elif key in w:
                W = _weight(w[key], f"weights.{key}", size, definite, src)
            else:
                continue
            Q, R = (W, R) if key == "Q" else (Q, W)
    name = data.get("name", pkg.name)
    if not isinstance(name, str):
        raise ParameterError(f"{src}: name must be a string")
    return PackageParameters(package=pkg, values=values, name=name,
                             description=str(data.get("description", pkg.description)), Q=Q, R=R, source=src)


# --------------------------------------------------------------------------- a package from the shipped model


def write_test_package(folder: str | Path, name: str = "prototype-package") -> str:
    """Write the shipped prototype model (``mancal.generated``) as a model package in ``folder``.

    A package by the contract built without the generator: ``numpy_model.py`` and
    ``casadi_model.py`` are the shipped generated modules, the manifest carries the prototype's
    parameter values, weights and names (no per-bearing figures). It is what the tests and
    examples use to exercise the runtime on a model known to 1e-12; a real package comes
    from ``mancal derive --topology FILE --out DIR``.

    Returns
    -------
    str
        ``folder``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = write_test_package(tempfile.mkdtemp())
    >>> sorted(p.name for p in pathlib.Path(folder).iterdir())
    ['__init__.py', 'casadi_model.py', 'manifest.json', 'numpy_model.py']
    """
    import shutil

    import mancal.generated as generated
    from mancal.model.evaluate import PARAMETERS, pack
    from mancal.model.params import load_parameters
    from mancal.model.systems import load_system

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    gen_dir = Path(generated.__file__).parent
    for fname in ("numpy_model.py", "casadi_model.py"):
        shutil.copyfile(gen_dir / fname, folder / fname)
    (folder / "__init__.py").write_text('"""Model package of the shipped prototype (mancal.generated)."""\n')
    params = load_parameters("prototype")
    system = load_system(params)
    units = {"a": "m", "b": "m", "c": "m", "d": "m", "g": "m", "h": "m", "m": "kg", "w": "rad/s", "I_0": "A"}
    fns = ("A", "B", "B_t", "rhs", "rhs_jacobian", "sensor_to_bearing")
    manifest = {
        "format": FORMAT, "generator": "mancal (test package)", "sympy": "", "name": name,
        "description": "the shipped prototype model as a package",
        "source": {"file": "prototype.toml", "sha256": "", "kind": "machine"}, "includes": [],
        "parameters": [{"name": k, "value": float(v), "unit": units.get(k, "")}
                       for k, v in zip(PARAMETERS, pack(params))],
        "states": [{"name": s, "unit": u} for s, u in zip(system.state_names, system.state_units)],
        "inputs": [{"name": s, "unit": u} for s, u in zip(system.input_names, system.input_units)],
        "weights": {"Q": system.Q.tolist(), "R": system.R.tolist()},
        "time_periodic": True, "excitation": {"omega": "w"}, "bearings": [],
        "functions": {f: {"args": [], "shape": []} for f in fns},
        "files": {f: _sha256(folder / f) for f in ("numpy_model.py", "casadi_model.py", "__init__.py")},
    }
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return str(folder)
