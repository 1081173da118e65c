"""Parameter files: loading, validation and the packed parameter vector.

A parameter file is TOML with a top-level ``kind``:

``motor-bearing``
    Physical parameters of the rotor on two identical motor-bearings (SPEC section 7.1),
    grouped in tables ``geometry``, ``rotor``, ``axial_bearing``, ``winding``,
    ``magnetic``, ``motor`` and ``weights``.
``second-order``
    A system ``q'' = A21 q + A22 q' + B2 u`` given directly (table ``second_order``).
``state-space``
    A system ``x' = A x + B u`` given directly (table ``state_space``).

Every file has a ``weights`` table with ``Q`` (or ``Q_diag``) and ``R`` (or ``R_diag``).
Errors name the offending key as ``table.key``; soft inconsistencies are reported with
:class:`ParameterWarning`.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mancal.errors import ParameterError, ParameterWarning
from mancal.model.tomlfile import check_keys as _check_keys, number as _number, read_toml, required, resolve_file
from mancal.model.tomlfile import table as _table
from mancal.linalg.weights import check_weight
from mancal.model.catalog import SYSTEM_DIR, shipped_systems
from mancal.model.machine import MACHINE_DIR, load_machine, shipped_machines
from mancal.model.plausibility import MATRIX_ENTRY_LIMIT, check_range, check_spin_inertia
from mancal.model.topology import TOPOLOGY_DIR

__all__ = [
    "ParameterError",
    "ParameterWarning",
    "MotorBearingParameters",
    "MatrixSystemParameters",
    "load_parameters",
    "parse_parameters",
    "shipped_systems",
    "shipped_path",
]

DATA_DIR = SYSTEM_DIR
MU0 = 4e-7 * math.pi
#: ``winding.R_coil`` of a motor-bearing file that gives none (ohm): the resistance of
#: ``n = 165`` turns of 0.8 mm copper wire (1.72e-8 ohm m at 20 C) of mean turn length 0.30 m,
#: ``rho n l / (pi d^2 / 4)``. An assumption (the thesis gives no resistance), as prototype.toml's.
DEFAULT_R_COIL = 1.72e-8 * 165 * 0.30 / (math.pi * 0.8e-3 ** 2 / 4)




# table -> key -> (required, rule). Rules: "pos" > 0, "nonneg" >= 0, "real" finite,
# "slip" in (0, 1), "frac" in (0, 1], "posint" positive integer.
_MOTOR_BEARING_SCHEMA: dict[str, dict[str, tuple[bool, str]]] = {
    "geometry": {k: (True, "real") for k in ("a", "b", "c", "d", "g")},
    "rotor": {"m": (True, "pos"), "I_xx": (True, "pos"), "I_yy": (True, "pos"), "I_zz": (True, "pos")},
    "axial_bearing": {"K_h": (True, "nonneg"), "C_h": (True, "nonneg")},
    "winding": {"gamma": (True, "frac"), "n": (True, "pos"), "n_e": (False, "pos"), "R_coil": (False, "pos")},
    "magnetic": {"h": (True, "pos"), "S_a": (True, "pos"), "I_0": (True, "pos"), "mu0": (False, "pos")},
    "motor": {
        "L_r": (True, "pos"),
        "L_mag": (True, "pos"),
        "R_r": (True, "pos"),
        "tau_r": (False, "pos"),
        "tau_mag": (False, "pos"),
        "w": (True, "pos"),
        "sigma": (True, "slip"),
        "pole_pairs": (True, "posint"),
    },
}
_TOP_KEYS = {"name", "kind", "description", "acknowledged"}
_SIGNAL_KEYS = {"states": "n", "state_units": "n", "inputs": "m", "input_units": "m"}


@dataclass(frozen=True)
class MotorBearingParameters:
    """Physical parameters of the prototype-like rotor (SI units).

    ``tau_r`` and ``tau_mag`` are the time constants the model uses: the printed ones when
    the file gives them (as the thesis did), else ``L_r/R_r`` and ``L_mag/R_r``.
    Each value was checked against :data:`mancal.model.plausibility.RANGES` when loaded (fail
    outside the meaningful range, warn outside the plausible one unless the file's
    ``[acknowledged]`` table accepts that exact value).

    Examples
    --------
    >>> import mancal
    >>> p = mancal.load_parameters("prototype")
    >>> round(p.w_r, 2), p.n_eq, p.acknowledged
    (358.14, 99.0, (('rotor.I_zz', 2.26e-06),))
    """

    name: str
    a: float
    b: float
    c: float
    d: float
    g: float
    m: float
    I_xx: float
    I_yy: float
    I_zz: float
    K_h: float
    C_h: float
    gamma: float
    n: float
    h: float
    S_a: float
    I_0: float
    mu0: float
    L_r: float
    L_mag: float
    R_r: float
    tau_r: float
    tau_mag: float
    w: float
    sigma: float
    pole_pairs: int
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    description: str = ""
    #: ``(table.key, value)`` pairs of the file's ``[acknowledged]`` table: plausibility warnings
    #: the file acknowledges, silent while the parameter keeps exactly that value.
    acknowledged: tuple[tuple[str, float], ...] = ()
    #: Resistance of one pole's winding (ohm): not in the thesis, an assumption of the parameter
    #: file (``winding.R_coil``; :data:`DEFAULT_R_COIL` when the file gives none).
    R_coil: float = DEFAULT_R_COIL

    @property
    def n_eq(self) -> float:
        """Equivalent turns ``gamma * n``."""
        return self.gamma * self.n

    @property
    def w_r(self) -> float:
        """Rotor mechanical speed ``(1 - sigma) w / pole_pairs`` (rad/s)."""
        return (1.0 - self.sigma) * self.w / self.pole_pairs

    def replace(self, **changes: Any) -> "MotorBearingParameters":
        """Copy with some parameters changed, validated again.

        Parameters
        ----------
        **changes
            Field names and new values, e.g. ``w=2 * np.pi * 60``.

        Returns
        -------
        MotorBearingParameters
            The modified copy.

        Notes
        -----
        The time constants follow the circuit they come from (SPEC 2.1): ``tau_r = L_r/R_r``
        and ``tau_mag = L_mag/R_r``. When a change touches ``L_r`` or ``R_r`` and does not give
        ``tau_r`` in the same call, ``tau_r`` is recomputed as ``L_r/R_r`` from the new values;
        likewise ``tau_mag`` from ``L_mag/R_r`` when ``L_mag`` or ``R_r`` changes. A time
        constant given explicitly is used as given, and one whose circuit values did not change
        keeps its value (a printed ``tau`` that only rounds to ``L/R`` stays printed). So a
        sweep over ``L_r``, ``L_mag`` or ``R_r`` moves ``alpha`` and ``beta`` as the circuit says.

        Examples
        --------
        >>> from mancal.model.params import load_parameters
        >>> p = load_parameters("prototype")
        >>> q = p.replace(L_r=2 * p.L_r)
        >>> round(q.tau_r / (q.L_r / q.R_r), 12), q.tau_mag == p.tau_mag
        (1.0, True)
        """
        data = _to_document(self)
        for key, value in changes.items():
            for table, keys in _MOTOR_BEARING_SCHEMA.items():
                if key in keys:
                    data[table][key] = value
                    break
            else:
                if key in ("Q", "R"):
                    data["weights"].pop(f"{key}_diag", None)
                    data["weights"][key] = np.asarray(value).tolist()
                elif key == "name":
                    data["name"] = value
                else:
                    raise ParameterError(f"unknown parameter {key!r}")
        # A time constant whose inductance or resistance changed, and that was not given
        # itself, is dropped from the document so that the loader derives it as L/R; keeping
        # the old value would leave alpha unchanged by the sweep.
        for tau, circuit in (("tau_r", ("L_r", "R_r")), ("tau_mag", ("L_mag", "R_r"))):
            if tau not in changes and any(k in changes for k in circuit):
                data["motor"].pop(tau, None)
        # Consistency warnings were already given when the file was loaded; a sweep that
        # changes one parameter would otherwise repeat them at every point.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ParameterWarning)
            return parse_parameters(data, source=f"{self.name} (modified)")


@dataclass(frozen=True)
class MatrixSystemParameters:
    """A linear system given directly by its matrices.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    kind : str
        ``"second-order"`` (states ``[q; q']``) or ``"state-space"``, as the file's ``kind``.
    signals : dict
        The file's optional ``[signals]`` table: ``states``, ``state_units`` (n entries),
        ``inputs``, ``input_units`` (m entries), as tuples of strings.

    Examples
    --------
    >>> import mancal
    >>> p = mancal.load_parameters("amb-axis")
    >>> p.kind, p.A.shape, p.B.shape, p.signals["state_units"]
    ('state-space', (3, 3), (3, 1), ('m', 'm/s', 'A'))
    """

    name: str
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    description: str = ""
    kind: str = "state-space"
    signals: dict = field(default_factory=dict, repr=False)


def _machines_carrying(topology: str) -> list[str]:
    """The shipped machines with a bearing of the shipped ``topology`` (by name), sorted."""
    # By path: a folder in the working directory may bear a machine's name (its derived package).
    return [m for m in shipped_machines() if any(
        ph.topology.name == topology for b in load_machine(MACHINE_DIR / f"{m}.toml").bearings for ph in b.phases)]


def shipped_path(name: str) -> Path:
    """Path of a shipped parameter file, by name.

    Parameters
    ----------
    name : str
        The shipped name (no ``.toml`` suffix).

    Returns
    -------
    pathlib.Path
        The parameter file.

    Raises
    ------
    ParameterError
        No shipped file has that name (the message lists the names).

    Examples
    --------
    >>> shipped_path("academic").name
    'academic.toml'
    """
    path = DATA_DIR / f"{name}.toml"
    if not path.is_file():
        # A shipped machine is a system once derived: its model package is generated code, which
        # the runtime (no SymPy) does not write behind the user's back; say the command instead.
        if (MACHINE_DIR / f"{name}.toml").is_file():
            raise ParameterError(
                f"{name!r} is a shipped machine, not a system: derive its model package first, "
                f"`mancal derive --topology {name} --out {name}`, then use the folder "
                f"(--system {name}, mancal.load_system({name!r}))")
        if (TOPOLOGY_DIR / f"{name}.toml").is_file():
            carriers = _machines_carrying(name)
            shipped = (f"a shipped machine that carries it, {', '.join(carriers)}: `mancal derive --topology "
                       f"{carriers[0]} --out {carriers[0]}`" if carriers else
                       "the shipped eight_pole_rotor: "
                       "`mancal derive --topology eight_pole_rotor --out eight_pole_rotor`")
            raise ParameterError(
                f"{name!r} is a shipped bearing topology, not a system: a system needs a rotor; derive a "
                f"machine that carries it (a machine file with [[bearings]] topology = {name!r}, or "
                f"{shipped})")
        raise ParameterError(
            f"unknown system {name!r}: shipped systems are {', '.join(shipped_systems())}, "
            "or give the path of a TOML file, or the folder of a model package"
        )
    return path


#: Largest parameter file read (bytes): a parameter file is a few kB; anything larger is not one.


def load_parameters(system: str | Path) -> MotorBearingParameters | MatrixSystemParameters:
    """Load and validate a parameter file.

    Parameters
    ----------
    system : str or Path
        A shipped system's name (see :func:`shipped_systems`) or a path to a TOML file.

    Returns
    -------
    MotorBearingParameters or MatrixSystemParameters
        The parameters, validated (keys, units, ranges), with the plausibility warnings issued.

    Raises
    ------
    ParameterError
        The name is unknown, the path is missing, not a regular file (a directory,
        ``/dev/null``), unreadable, not UTF-8 text, not TOML, or the content is invalid; the
        message names the file (and the key).

    Examples
    --------
    >>> import mancal
    >>> p = mancal.load_parameters("prototype")
    >>> p.m, p.h
    (4.91, 0.0004)
    >>> try:
    ...     mancal.load_parameters("/dev/null")
    ... except mancal.ParameterError as exc:
    ...     print(exc)
    parameter file '/dev/null' is not a regular file
    """
    hint = f" (shipped systems: {', '.join(shipped_systems())})"
    path, shown = resolve_file(system, "parameter file", shipped_path, hint)
    data = read_toml(path, shown, "parameter file")
    return parse_parameters(data, source=str(path))


def parse_parameters(
    data: Mapping[str, Any], source: str = "<parameters>"
) -> MotorBearingParameters | MatrixSystemParameters:
    """Validate a parsed parameter document (a TOML mapping) and build the parameters.

    Parameters
    ----------
    data : mapping
        The document, as :func:`tomllib.loads` returns it.
    source : str
        Where it came from; every error and warning message starts with it.

    Returns
    -------
    MotorBearingParameters or MatrixSystemParameters
        The checked parameters: a motor-bearing model, or the matrices of a second-order or state-space system.

    Raises
    ------
    ParameterError
        A missing, unknown or invalid key (named as ``table.key``), or a value outside the
        range where the model has a meaning (:mod:`mancal.model.plausibility`).

    Examples
    --------
    >>> p = parse_parameters({"kind": "state-space", "state_space": {"A": [[0, 1], [0, 0]], "B": [[0], [1]]},
    ...                       "weights": {"Q_diag": [1, 0], "R_diag": [1]}}, source="inline")
    >>> p.name, p.A.shape
    ('inline', (2, 2))
    """
    kind = data.get("kind")
    if kind is None:
        raise ParameterError(f"{source}: missing key 'kind' (motor-bearing, second-order or state-space)")
    name = str(data.get("name", Path(source).stem))
    description = str(data.get("description", ""))
    if kind == "motor-bearing":
        return _parse_motor_bearing(data, source, name, description)
    if kind in ("second-order", "state-space"):
        return _parse_matrix_system(data, source, name, description, kind)
    raise ParameterError(
        f"{source}: key 'kind' is {kind!r}; expected motor-bearing, second-order or state-space"
    )




def _check_rule(value: float, rule: str, key: str, source: str) -> None:
    bad = {
        "pos": value <= 0,
        "nonneg": value < 0,
        "real": False,
        "slip": not (0.0 < value < 1.0),
        "frac": not (0.0 < value <= 1.0),
        "posint": value <= 0 or value != int(value),
    }[rule]
    if bad:
        need = {
            "pos": "positive",
            "nonneg": "non-negative",
            "slip": "in the open interval (0, 1)",
            "frac": "in (0, 1]",
            "posint": "a positive integer",
        }[rule]
        raise ParameterError(f"{source}: {key} must be {need}, got {value!r}")






def _matrix(value: Any, key: str, source: str) -> np.ndarray:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [[value]]
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) == 0:
        raise ParameterError(f"{source}: {key} must be a non-empty matrix (list of rows)")
    rows = [list(r) if isinstance(r, (list, tuple, np.ndarray)) else None for r in value]
    if any(r is None for r in rows):
        raise ParameterError(f"{source}: {key} must be a list of rows (a list of lists)")
    if len({len(r) for r in rows}) != 1 or len(rows[0]) == 0:
        raise ParameterError(f"{source}: {key} has rows of different lengths")
    out = np.array(
        [[_entry(v, f"{key}[{i}][{j}]", source) for j, v in enumerate(r)] for i, r in enumerate(rows)]
    )
    return out


def _entry(value: Any, key: str, source: str) -> float:
    """A matrix entry: a finite number whose products cannot overflow (see MATRIX_ENTRY_LIMIT)."""
    value = _number(value, key, source)
    if abs(value) > MATRIX_ENTRY_LIMIT:
        raise ParameterError(
            f"{source}: {key} = {value:.3g} exceeds {MATRIX_ENTRY_LIMIT:.0e} in magnitude: the designs "
            "multiply entries, and such products overflow double precision (rescale the units)")
    return value


def _vector(value: Any, key: str, source: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise ParameterError(f"{source}: {key} must be a non-empty list of numbers")
    return np.array([_entry(v, f"{key}[{i}]", source) for i, v in enumerate(value)])


def _weights(data: Mapping[str, Any], n: int, m: int, source: str) -> tuple[np.ndarray, np.ndarray]:
    table = _table(data, "weights", source)
    _check_keys(table, {"Q", "Q_diag", "R", "R_diag"}, "weights.", source)
    out = []
    for name, size, definite in (("Q", n, False), ("R", m, True)):
        if (name in table) == (f"{name}_diag" in table):
            raise ParameterError(f"{source}: give exactly one of weights.{name} and weights.{name}_diag")
        if name in table:
            W = _matrix(table[name], f"weights.{name}", source)
        else:
            W = np.diag(_vector(table[f"{name}_diag"], f"weights.{name}_diag", source))
        if W.shape != (size, size):
            raise ParameterError(f"{source}: weights.{name} must be {size}x{size}, got {W.shape[0]}x{W.shape[1]}")
        # The package's one weight rule (mancal.linalg.weights), with the file named.
        W = check_weight(W, f"weights.{name}", definite=definite, error=ParameterError, prefix=f"{source}: ")
        out.append(W)
    return out[0], out[1]


def _acknowledged(data: Mapping[str, Any], source: str) -> dict[str, float]:
    """The ``[acknowledged]`` table: ``"table.key" = value`` for each warning the file accepts."""
    table = data.get("acknowledged", {})
    if not isinstance(table, Mapping):
        raise ParameterError(f"{source}: acknowledged must be a table of \"table.key\" = value")
    known = {f"{t}.{k}" for t, keys in _MOTOR_BEARING_SCHEMA.items() for k in keys}
    out = {}
    for key, value in table.items():
        if key not in known:
            raise ParameterError(f"{source}: acknowledged.{key} is not a parameter (write \"table.key\" = value, "
                                 "e.g. \"rotor.I_zz\" = 2.26e-6)")
        out[key] = _number(value, f"acknowledged.{key}", source)
    return out


def _warn_unless_acknowledged(key: str, value: float, acknowledged: Mapping[str, float], source: str,
                              message: str) -> None:
    # An acknowledgement names the value it accepts: a file that changes the value warns again.
    if acknowledged.get(key) == value:
        return
    warnings.warn(f"{source}: {message}", ParameterWarning, stacklevel=4)


def _parse_motor_bearing(data, source, name, description) -> MotorBearingParameters:
    _check_keys(data, _TOP_KEYS | set(_MOTOR_BEARING_SCHEMA) | {"weights"}, "", source)
    acknowledged = _acknowledged(data, source)
    values: dict[str, float] = {}
    for table_name, schema in _MOTOR_BEARING_SCHEMA.items():
        table = _table(data, table_name, source)
        _check_keys(table, set(schema), f"{table_name}.", source)
        for key, (needed, rule) in schema.items():
            full = f"{table_name}.{key}"
            if key not in table:
                if needed:
                    raise ParameterError(f"{source}: missing key {full}")
                continue
            value = _number(table[key], full, source)
            _check_rule(value, rule, full, source)
            verdict = check_range(full, value)
            if verdict.verdict == "meaningless":
                raise ParameterError(f"{source}: {verdict.message}")
            if verdict.verdict == "implausible":
                _warn_unless_acknowledged(full, value, acknowledged, source,
                                          f"{verdict.message} (a unit slip?); kept as given")
            values[key] = value
    if values["a"] == values["b"]:
        raise ParameterError(
            f"{source}: geometry.a and geometry.b are equal ({values['a']!r}): coincident bearings "
            "make the bearing-coordinate map T_B singular"
        )
    if values["c"] == values["d"]:
        raise ParameterError(
            f"{source}: geometry.c and geometry.d are equal ({values['c']!r}): coincident sensors "
            "make the sensor-coordinate map T_D singular"
        )
    values.setdefault("mu0", MU0)
    values.setdefault("R_coil", DEFAULT_R_COIL)
    for tau, L in (("tau_r", "L_r"), ("tau_mag", "L_mag")):
        derived = values[L] / values["R_r"]
        if tau not in values:
            values[tau] = derived
        elif abs(values[tau] - derived) > 0.01 * derived:
            warnings.warn(
                f"{source}: motor.{tau} = {values[tau]:.6g} s differs from motor.{L}/motor.R_r = "
                f"{derived:.6g} s by {100 * abs(values[tau] / derived - 1):.2f} % (> 1 %); "
                f"the model uses motor.{tau} as given",
                ParameterWarning,
                stacklevel=3,
            )
    if "n_e" in values:
        ne = values.pop("n_e")
        derived = values["gamma"] * values["n"]
        if abs(ne - derived) > 0.01 * derived:
            warnings.warn(
                f"{source}: winding.n_e = {ne:.6g} differs from winding.gamma*winding.n = {derived:.6g}; "
                "the model uses gamma*n",
                ParameterWarning,
                stacklevel=3,
            )
    if abs(values["mu0"] / MU0 - 1) > 1e-6:
        warnings.warn(f"{source}: magnetic.mu0 = {values['mu0']:.6g} is not 4 pi 1e-7", ParameterWarning, stacklevel=3)
    # The spin inertia has a computed criterion of its own, shared with the derivation audit.
    verdict = check_spin_inertia(values["m"], min(values["I_xx"], values["I_yy"]), values["I_zz"],
                                 (1.0 - values["sigma"]) * values["w"] / values["pole_pairs"])
    if not verdict.plausible:
        _warn_unless_acknowledged(
            "rotor.I_zz", values["I_zz"], acknowledged, source,
            f"rotor.I_zz is implausible: {verdict.criterion}; the gyroscopic coupling is "
            f"{'negligible' if verdict.ratio < 1 else 'overstated'} with it (kept as given)")
    Q, R = _weights(data, 8, 4, source)
    values["pole_pairs"] = int(values["pole_pairs"])
    return MotorBearingParameters(name=name, description=description, Q=Q, R=R,
                                  acknowledged=tuple(sorted(acknowledged.items())), **values)


def _parse_matrix_system(data, source, name, description, kind) -> MatrixSystemParameters:
    table_name = kind.replace("-", "_")
    _check_keys(data, (_TOP_KEYS - {"acknowledged"}) | {table_name, "weights", "signals"}, "", source)
    table = _table(data, table_name, source)
    if kind == "second-order":
        _check_keys(table, {"A21", "A22", "B2"}, f"{table_name}.", source)
        mats = {}
        for key in ("A21", "A22", "B2"):
            mats[key] = _matrix(required(table, key, f"{table_name}.", source), f"{table_name}.{key}", source)
        p = mats["A21"].shape[0]
        for key in ("A21", "A22"):
            if mats[key].shape != (p, p):
                raise ParameterError(f"{source}: {table_name}.{key} must be square {p}x{p}, got {mats[key].shape}")
        if mats["B2"].shape[0] != p:
            raise ParameterError(f"{source}: {table_name}.B2 must have {p} rows, got {mats['B2'].shape[0]}")
        m = mats["B2"].shape[1]
        A = np.block([[np.zeros((p, p)), np.eye(p)], [mats["A21"], mats["A22"]]])
        B = np.vstack([np.zeros((p, m)), mats["B2"]])
    else:
        _check_keys(table, {"A", "B"}, f"{table_name}.", source)
        A, B = (_matrix(required(table, key, f"{table_name}.", source), f"{table_name}.{key}", source)
                for key in ("A", "B"))
        if A.shape[0] != A.shape[1]:
            raise ParameterError(f"{source}: {table_name}.A must be square, got {A.shape}")
        if B.shape[0] != A.shape[0]:
            raise ParameterError(f"{source}: {table_name}.B must have {A.shape[0]} rows, got {B.shape[0]}")
    Q, R = _weights(data, A.shape[0], B.shape[1], source)
    signals = _signals(data, A.shape[0], B.shape[1], source)
    return MatrixSystemParameters(name=name, description=description, A=A, B=B, Q=Q, R=R, kind=kind,
                                  signals=signals)


def _signals(data: Mapping[str, Any], n: int, m: int, source: str) -> dict[str, tuple[str, ...]]:
    """The optional ``[signals]`` table: names and units of the states and inputs."""
    if "signals" not in data:
        return {}
    table = _table(data, "signals", source)
    _check_keys(table, set(_SIGNAL_KEYS), "signals.", source)
    out = {}
    for key, size in _SIGNAL_KEYS.items():
        if key not in table:
            continue
        value, want = table[key], {"n": n, "m": m}[size]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"{source}: signals.{key} must be a list of strings, got {value!r}")
        if len(value) != want:
            raise ParameterError(f"{source}: signals.{key} must have {want} entries "
                                 f"(one per {'state' if size == 'n' else 'input'}), got {len(value)}")
        out[key] = tuple(value)
    return out


def _to_document(p: MotorBearingParameters) -> dict[str, Any]:
    doc: dict[str, Any] = {"name": p.name, "kind": "motor-bearing", "description": p.description}
    for table, keys in _MOTOR_BEARING_SCHEMA.items():
        doc[table] = {k: getattr(p, k) for k in keys if k != "n_e"}
    doc["weights"] = {"Q": p.Q.tolist(), "R": p.R.tolist()}
    if p.acknowledged:
        doc["acknowledged"] = dict(p.acknowledged)
    return doc
