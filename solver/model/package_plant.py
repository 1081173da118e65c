"""A model package at a parameter set: its parameters, its plant, and parameter files that name it.

See :mod:`mancal.model.package` for the package contract.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.model.coils import PlantCoils, plant_coils
from mancal.model.package_loader import (ModelPackage, checked_value, finite_value, load_model_package, parameter_rule,
                                         weight_matrix)
from mancal.model.plant import batch_call, bind_casadi
from mancal.model.tomlfile import check_keys, in_range

__all__ = ["PackageParameters", "PackagePlant", "parse_package_file"]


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
            where = f"model package {self.package.name!r}"
            values[self.package.index(key)] = checked_value(finite_value(value, key, where, ArgumentError), key,
                                                            where, ArgumentError)
        return PackageParameters(package=self.package, values=values, name=self.name, description=self.description,
                                 Q=self.Q, R=self.R, source=self.source)


class PackagePlant:
    """The physical model of a package at a parameter set (the :class:`System`'s ``plant``).

    An implementation of the :class:`~mancal.model.plant.Plant` protocol: ``A``, ``B``,
    ``B_t(t)``, ``rhs(x, u, t)``, ``rhs_jacobian``, ``casadi(name)`` (the package's
    ``casadi_model.py`` with ``p`` bound), ``sensor_to_bearing``, ``gap``, ``bias_current``,
    ``omega`` (electrical frequency or ``None``), ``time_periodic``, ``period`` (``pi/omega``
    or ``None``), ``coils`` (the coil equation, or ``None``), the signal names and units, and
    the packed parameters for sweeps.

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
        self.p = np.array(params.values, dtype=float)
        self.p.setflags(write=False)
        self._cache: dict = {}

    def __getstate__(self):
        # The CasADi functions are rebuilt where needed; the package travels as its folder.
        return {"parameters": self.parameters, "package": self.package, "p": self.p, "_cache": {}}

    def call(self, what: str, *args) -> np.ndarray:
        """The package function ``what`` at ``args``, as a float array, refused (ParameterError) unless finite."""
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
    def omega_parameter(self) -> str | None:
        """Name of the electrical-frequency parameter in the packed vector, or ``None``."""
        return self.package.omega_parameter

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
    def parameter_names(self) -> tuple[str, ...]:
        """The packed order of ``p`` (the manifest's ``parameters``)."""
        return self.package.parameter_names

    @property
    def packed(self) -> np.ndarray:
        """The packed parameter vector (k,), read-only."""
        return self.p

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.package.state_names

    @property
    def state_units(self) -> tuple[str, ...]:
        return self.package.state_units

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.package.input_names

    @property
    def input_units(self) -> tuple[str, ...]:
        return self.package.input_units

    def _matrix(self, name: str) -> np.ndarray:
        if name not in self._cache:
            value = self.call(name, self.p)
            value.setflags(write=False)
            self._cache[name] = value
        return self._cache[name]

    @property
    def A(self) -> np.ndarray:
        """``numpy_model.A(p)`` (n, n), evaluated once."""
        return self._matrix("A")

    @property
    def B(self) -> np.ndarray:
        """``numpy_model.B(p)`` (n, m), evaluated once."""
        return self._matrix("B")

    def B_t(self, t) -> np.ndarray:
        """Input matrix at times ``t``: shape ``t.shape + (n, m)``."""
        t = np.asarray(t, dtype=float)
        return self.call("B_t", self.p, t)

    def rhs(self, x, u, t) -> np.ndarray:
        """Nonlinear ``x'`` at states ``x`` (..., n), inputs ``u`` (..., m), time ``t`` (s)."""
        fn = self.package.function("rhs")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return np.asarray(fn(x, u, t, self.p))

    def rhs_jacobian(self, x, u, t) -> tuple[np.ndarray, np.ndarray]:
        """``(d rhs/dx, d rhs/du)`` at ``x`` (..., n), ``u`` (..., m), ``t``: shapes (..., n, n), (..., n, m)."""
        fn = self.package.function("rhs_jacobian")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            J_x, J_u = fn(x, u, t, self.p)
        return np.asarray(J_x), np.asarray(J_u)

    def casadi(self, name: str):
        """The package's CasADi function ``name`` with ``p`` bound: ``"rhs"`` ``(x, u, t) -> dx``,
        ``"rhs_jacobian"`` ``(x, u, t) -> (J_x, J_u)``, ``"B_t"`` ``(t) -> B_t``, ...

        Raises
        ------
        ParameterError
            The package has no (verifiable) ``casadi_model.py``.
        ArgumentError
            It has no function of that name.
        """
        key = ("casadi", name)
        if key not in self._cache:
            module = self.package.casadi_model
            try:
                fn = module.function(name)
            except KeyError:
                raise ArgumentError(f"model package {self.package.name!r} has no function {name!r} in "
                                    "casadi_model.py") from None
            self._cache[key] = bind_casadi(fn, self.p)
        return self._cache[key]

    def state_space_batch(self, P) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (..., n, n) and ``B`` (..., n, m) at stacked packed vectors ``P`` (..., k).

        Non-finite entries (a meaningless parameter set) are returned, not refused.
        """
        return self.evaluate_batch("A", P), self.evaluate_batch("B", P)

    def evaluate_batch(self, name: str, P, *args) -> np.ndarray:
        """The package's NumPy function ``name`` at stacked packed vectors ``P`` (..., k), e.g.
        ``evaluate_batch("B_t", P, t)``; ``args`` are its other arguments in order."""
        return batch_call(self.package.function(name), P, len(self.package.parameter_names), args,
                          f"model package {self.package.name!r}")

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
            return self.call("sensor_to_bearing", self.p).reshape(half, half)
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
    def coils(self) -> PlantCoils | None:
        """The coil equation of the bearings at these parameters (:class:`~mancal.model.coils.PlantCoils`).

        ``None`` for a package without one: a magnetizing circuit's (time-periodic) or one
        written before the coil equation (:func:`~mancal.model.coils.require_coils` says which).
        """
        if "coils" not in self._cache:
            self._cache["coils"] = plant_coils(self.package, self.p)
        return self._cache["coils"]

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
        The package, its packed parameter vector with the file's values, and the weights.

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
        values[pkg.index(key)] = in_range(finite_value(value, f"parameters.{key}", src), f"parameters.{key}", src,
                                          parameter_rule(key))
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
                W = weight_matrix(np.diag([finite_value(v, f"weights.{key}_diag", src) for v in diag]),
                            f"weights.{key}_diag", size, definite, src)
            elif key in w:
                W = weight_matrix(w[key], f"weights.{key}", size, definite, src)
            else:
                continue
            Q, R = (W, R) if key == "Q" else (Q, W)
    name = data.get("name", pkg.name)
    if not isinstance(name, str):
        raise ParameterError(f"{src}: name must be a string")
    return PackageParameters(package=pkg, values=values, name=name,
                             description=str(data.get("description", pkg.description)), Q=Q, R=R, source=src)
