"""Reading and checking the project's TOML input files (parameter files, topology files).

One reader and one set of small validators, so that every input file fails the same way: the
message starts with the file (as the user wrote it) and names the key.
"""
from __future__ import annotations

import math
import tomllib
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping

from mancal.errors import ParameterError, ParameterWarning
from mancal.model.plausibility import check_range

__all__ = ["MAX_FILE_BYTES", "resolve_file", "read_toml", "check_keys", "table", "required", "array", "number",
           "positive", "nonnegative", "whole", "numbers", "boolean", "choice", "string", "identifier", "in_range"]

#: Largest input file read (1 MiB): parameter and topology files are a few kB.
MAX_FILE_BYTES = 1 << 20


def resolve_file(given: str | Path, what: str, shipped: Callable[[str], Path],
                 hint: str = "") -> tuple[Path, str]:
    """The path of an input file given by path or by shipped name, and its name as written.

    A value that looks like a path (a ``.toml`` suffix, an existing file, a separator) is a
    path; anything else is a shipped name, looked up by ``shipped`` (which raises when unknown).

    Parameters
    ----------
    given : str or pathlib.Path
        A path or a shipped name.
    what : str
        What the file is (``"parameter file"``), for the messages.
    shipped : callable
        ``shipped(name) -> Path`` of a shipped file; raises for an unknown name.
    hint : str
        Appended to the message for a missing path without a ``.toml`` suffix.

    Returns
    -------
    path : pathlib.Path
        The file to read.
    shown : str
        The name as given, for messages.

    Raises
    ------
    ParameterError
        The path does not exist, is a directory or is not a regular file (and whatever
        ``shipped`` raises for an unknown name).

    Examples
    --------
    >>> from mancal.model.params import shipped_path
    >>> path, shown = resolve_file("academic", "parameter file", shipped_path)
    >>> path.name, shown
    ('academic.toml', 'academic')
    """
    path = Path(given)
    shown = given if isinstance(given, str) else str(path)
    if path.suffix == ".toml" or path.exists() or path.is_symlink() or "/" in shown or "\\" in shown:
        if not path.exists():
            raise ParameterError(f"{what} {shown!r} does not exist{'' if path.suffix == '.toml' else hint}")
        if path.is_dir():
            raise ParameterError(f"{what} {shown!r} is a directory, not a TOML file")
        if not path.is_file():
            raise ParameterError(f"{what} {shown!r} is not a regular file")
        return path, shown
    return shipped(shown), shown


def read_toml(path: Path, shown: str, what: str) -> dict[str, Any]:
    """The parsed TOML document of ``path``, refusing oversized, binary, non-UTF-8 or empty files.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    shown : str
        Its name as the user gave it, for the messages.
    what : str
        What the file is (``"parameter file"``), for the messages.

    Returns
    -------
    dict
        The TOML document.

    Raises
    ------
    ParameterError
        The file cannot be read, is over :data:`MAX_FILE_BYTES`, binary, not UTF-8, empty or not
        valid TOML.

    Examples
    --------
    >>> from mancal.model.params import shipped_path
    >>> read_toml(shipped_path("academic"), "academic", "parameter file")["kind"]
    'second-order'
    """
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ParameterError(f"{what} {shown!r} has {size} bytes; a {what} is a few kB "
                                 f"(the limit is {MAX_FILE_BYTES} bytes)")
        raw = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"{what} {shown!r} cannot be read: {exc.strerror or exc}") from None
    if b"\0" in raw:
        raise ParameterError(f"{what} {shown!r} is binary, not a TOML text file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{what} {shown!r} is not UTF-8 text (byte {exc.start}); "
                             "a TOML file is UTF-8") from None
    if not text.strip():
        raise ParameterError(f"{what} {shown!r} is empty")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None


def check_keys(data: Mapping[str, Any], allowed: set[str], where: str, source: str) -> None:
    """Refuse keys of ``data`` outside ``allowed``, naming them as ``where + key``.

    Parameters
    ----------
    data : mapping
        The table read.
    allowed : set of str
        Its known keys.
    where : str
        The table's key with its dot (``"magnetic."``), for the messages.
    source : str
        The file, first in every message.

    Raises
    ------
    ParameterError
        A key is unknown; the message names it and the allowed keys.

    Examples
    --------
    >>> check_keys({"gap": 1.0}, {"gap", "B_sat"}, "magnetic.", "f.toml")
    """
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ParameterError(f"{source}: unknown key(s) {', '.join(where + k for k in unknown)}; "
                             f"allowed: {', '.join(sorted(allowed))}")


def table(data: Mapping[str, Any], name: str, source: str, required: bool = True,
          where: str = "") -> Mapping[str, Any]:
    """The table ``[name]`` of a document (or of the table ``where`` names).

    Parameters
    ----------
    data : mapping
        The document or the enclosing table.
    name : str
        The table's key.
    source : str
        The file, first in every message.
    required : bool
        Refuse a missing table; otherwise a missing table is an empty one.
    where : str
        The enclosing table's key with its dot (``"constraints."``), for the messages.

    Returns
    -------
    mapping
        The table (an empty dict for a missing optional one).

    Raises
    ------
    ParameterError
        The table is missing (when required) or is not a table.

    Examples
    --------
    >>> table({"rotor": {"m": 1.0}}, "rotor", "f.toml")
    {'m': 1.0}
    >>> table({}, "plots", "f.toml", required=False)
    {}
    >>> try:
    ...     table({"zone": 3}, "zone", "f.toml", where="constraints.")
    ... except ParameterError as exc:
    ...     print(exc)
    f.toml: constraints.zone must be a table
    """
    if name not in data:
        if required:
            raise ParameterError(f"{source}: missing table [{where}{name}]")
        return {}
    if not isinstance(data[name], Mapping):
        raise ParameterError(f"{source}: {where}{name} must be a table")
    return data[name]


def required(data: Mapping[str, Any], key: str, where: str, source: str) -> Any:
    """The value of a required ``key`` of a table, named as ``where + key`` when missing.

    Parameters
    ----------
    data : mapping
        The table.
    key : str
        The key wanted.
    where : str
        The table's key with its dot (``"rotor."``), for the messages.
    source : str
        The file, first in every message.

    Returns
    -------
    object
        The value, unchecked.

    Raises
    ------
    ParameterError
        The key is missing.

    Examples
    --------
    >>> required({"gap": 5e-4}, "gap", "magnetic.", "f.toml")
    0.0005
    >>> try:
    ...     required({}, "mass", "rotor.", "f.toml")
    ... except ParameterError as exc:
    ...     print(exc)
    f.toml: missing key rotor.mass
    """
    if key not in data:
        raise ParameterError(f"{source}: missing key {where}{key}")
    return data[key]


def array(data: Mapping[str, Any], key: str, source: str) -> list:
    """The array of tables ``[[key]]`` of a document (empty when absent).

    Parameters
    ----------
    data : mapping
        The document.
    key : str
        The array's key.
    source : str
        The file, first in every message.

    Returns
    -------
    list
        The tables of the array, unchecked.

    Raises
    ------
    ParameterError
        The value is not an array.

    Examples
    --------
    >>> array({"sensors": [{"name": "s"}]}, "sensors", "f.toml")
    [{'name': 's'}]
    >>> array({}, "supports", "f.toml")
    []
    """
    value = data.get(key, [])
    if not isinstance(value, list):
        raise ParameterError(f"{source}: {key} must be an array of tables ([[{key}]])")
    return value


def number(value: Any, key: str, source: str) -> float:
    """``value`` as a finite float (booleans and strings refused), naming ``key``.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    float
        ``value``, finite.

    Raises
    ------
    ParameterError
        ``value`` is not a number or not finite.

    Examples
    --------
    >>> number(3, "rotor.m", "f.toml")
    3.0
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{source}: {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{source}: {key} must be finite, got {value!r}")
    return value


def in_range(value: float, key: str, source: str, rule: str | None = None) -> float:
    """``value`` checked against its plausibility range (:func:`mancal.model.plausibility.check_range`).

    Outside the meaningful range a :class:`~mancal.errors.ParameterError` naming the file and
    the key; outside the plausible one a :class:`~mancal.errors.ParameterWarning` (a unit slip?).

    Parameters
    ----------
    value : float
        The value read, in the SI unit of the key.
    key : str
        The key as the file spells it (``poles[3].turns``).
    source : str
        The file.
    rule : str, optional
        The range entry (``poles.turns``), default ``key``.

    Returns
    -------
    float
        ``value``, unchanged.

    Raises
    ------
    ParameterError
        ``value`` is outside the meaningful range of the key.

    Examples
    --------
    >>> in_range(5e-4, "magnetic.gap", "f.toml")
    0.0005
    >>> try:
    ...     in_range(1e200, "poles[0].turns", "f.toml", "poles.turns")
    ... except ParameterError as exc:
    ...     print(str(exc)[:56])
    f.toml: poles[0].turns = 1e+200 turns is outside 0.001..
    """
    verdict = check_range(key, value, rule)
    if verdict.verdict == "meaningless":
        raise ParameterError(f"{source}: {verdict.message}")
    if verdict.verdict == "implausible":
        warnings.warn(f"{source}: {verdict.message} (a unit slip?); kept as given", ParameterWarning, stacklevel=3)
    return value


def positive(value: Any, key: str, source: str) -> float:
    """``value`` as a finite positive float, naming ``key``.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    float
        ``value``, finite and positive.

    Raises
    ------
    ParameterError
        ``value`` is not a number, not finite or not positive.

    Examples
    --------
    >>> positive(0.5, "magnetic.gap", "f.toml")
    0.5
    """
    value = number(value, key, source)
    if value <= 0:
        raise ParameterError(f"{source}: {key} must be positive, got {value!r}")
    return value


def nonnegative(value: Any, key: str, source: str) -> float:
    """``value`` as a finite float that is not negative, naming ``key``.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    float
        ``value``, finite and not negative.

    Raises
    ------
    ParameterError
        ``value`` is not a number, not finite or negative.

    Examples
    --------
    >>> nonnegative(0, "supports[0].damping", "f.toml")
    0.0
    """
    value = number(value, key, source)
    if value < 0:
        raise ParameterError(f"{source}: {key} must not be negative, got {value!r}")
    return value


def whole(value: Any, key: str, source: str, low: int = 0, high: int | None = None) -> int:
    """``value`` as a whole number in ``low..high`` (an integral float such as ``1e5`` counts).

    Booleans and fractional numbers are refused, naming ``key``.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.
    low : int
        Smallest value allowed.
    high : int, optional
        Largest value allowed (no bound by default).

    Returns
    -------
    int
        ``value`` as an int.

    Raises
    ------
    ParameterError
        ``value`` is not a whole number in ``low..high``.

    Examples
    --------
    >>> whole(1e5, "scenarios.count", "f.toml", 1)
    100000
    >>> try:
    ...     whole(2.5, "scenarios.chunk_size", "f.toml", 1, 1000)
    ... except ParameterError as exc:
    ...     print(exc)
    f.toml: scenarios.chunk_size must be a whole number in 1..1000, got 2.5
    """
    bound = f"in {low}..{high}" if high is not None else f">= {low}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value != int(value) or value < low or (high is not None and value > high):
        raise ParameterError(f"{source}: {key} must be a whole number {bound}, got {value!r}")
    return int(value)


def numbers(value: Any, key: str, source: str, count: int | None = None) -> tuple[float, ...]:
    """``value`` as a non-empty list of finite numbers (``count`` of them when given).

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.
    count : int, optional
        Number of entries required.

    Returns
    -------
    tuple of float
        The entries, each finite.

    Raises
    ------
    ParameterError
        ``value`` is not a non-empty list of finite numbers, or has the wrong length.

    Examples
    --------
    >>> numbers([1, 2.5], "bounds.kd", "f.toml", 2)
    (1.0, 2.5)
    >>> try:
    ...     numbers([1.0], "bounds.kd", "f.toml", 2)
    ... except ParameterError as exc:
    ...     print(exc)
    f.toml: bounds.kd must have 2 entries, got 1
    """
    if not isinstance(value, (list, tuple)):
        raise ParameterError(f"{source}: {key} must be a list of numbers, got {value!r}")
    if not value:
        raise ParameterError(f"{source}: {key} is empty: give a list of numbers")
    out = tuple(number(v, f"{key}[{i}]", source) for i, v in enumerate(value))
    if count is not None and len(out) != count:
        raise ParameterError(f"{source}: {key} must have {count} entries, got {len(out)}")
    return out


def boolean(value: Any, key: str, source: str) -> bool:
    """``value`` if it is ``true`` or ``false`` (numbers and strings refused), naming ``key``.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    bool
        ``value``.

    Raises
    ------
    ParameterError
        ``value`` is not a boolean.

    Examples
    --------
    >>> boolean(False, "design.continuous_reference", "f.toml")
    False
    """
    if not isinstance(value, bool):
        raise ParameterError(f"{source}: {key} must be true or false, got {value!r}")
    return value


def choice(value: Any, key: str, source: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of the strings ``choices``, naming ``key`` and the choices otherwise.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.
    choices : tuple of str
        The values allowed.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    ParameterError
        ``value`` is not one of ``choices``.

    Examples
    --------
    >>> choice("x0", "figures.cost", "f.toml", ("x0", "trace"))
    'x0'
    >>> try:
    ...     choice("h2", "figures.cost", "f.toml", ("x0", "trace"))
    ... except ParameterError as exc:
    ...     print(exc)
    f.toml: figures.cost must be one of x0, trace, got 'h2'
    """
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{source}: {key} must be one of {', '.join(choices)}, got {value!r}")
    return value


def string(value: Any, key: str, source: str) -> str:
    """``value`` if it is a string, naming ``key`` otherwise.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    ParameterError
        ``value`` is not a string.

    Examples
    --------
    >>> string("eight_pole", "bearings[0].topology", "f.toml")
    'eight_pole'
    """
    if not isinstance(value, str):
        raise ParameterError(f"{source}: {key} must be a string, got {value!r}")
    return value


def identifier(value: Any, key: str, source: str) -> str:
    """``value`` if it is a Python identifier: names become symbols, parameter and function names.

    Parameters
    ----------
    value : object
        The value read from the file.
    key : str
        The key as the file spells it (``rotor.mass``), named in the message.
    source : str
        The file, first in every message.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    ParameterError
        ``value`` is not a Python identifier.

    Examples
    --------
    >>> identifier("u_x", "inputs[0]", "f.toml")
    'u_x'
    """
    if not isinstance(value, str) or not value.isidentifier():
        raise ParameterError(f"{source}: {key} must be a name (letters, digits, _), got {value!r}")
    return value
