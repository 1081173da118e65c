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

__all__ = ["MAX_FILE_BYTES", "resolve_file", "read_toml", "check_keys", "table", "number", "positive", "string",
           "identifier", "in_range"]

#: Largest input file read (1 MiB): parameter and topology files are a few kB.
MAX_FILE_BYTES = 1 << 20


def resolve_file(given: str | Path, what: str, shipped: Callable[[str], Path],
                 hint: str = "") -> tuple[Path, str]:
    """The path of an input file given by path or by shipped name, and its name as written.

    A value that looks like a path (a ``.toml`` suffix, an existing file, a separator) is a
    path; anything else is a shipped name, looked up by ``shipped`` (which raises when unknown).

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

    Examples
    --------
    >>> check_keys({"gap": 1.0}, {"gap", "B_sat"}, "magnetic.", "f.toml")
    """
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ParameterError(f"{source}: unknown key(s) {', '.join(where + k for k in unknown)}; "
                             f"allowed: {', '.join(sorted(allowed))}")


def table(data: Mapping[str, Any], name: str, source: str) -> Mapping[str, Any]:
    """The table ``[name]`` of a document, required.

    Examples
    --------
    >>> table({"rotor": {"m": 1.0}}, "rotor", "f.toml")
    {'m': 1.0}
    """
    if name not in data:
        raise ParameterError(f"{source}: missing table [{name}]")
    if not isinstance(data[name], Mapping):
        raise ParameterError(f"{source}: {name} must be a table")
    return data[name]


def number(value: Any, key: str, source: str) -> float:
    """``value`` as a finite float (booleans and strings refused), naming ``key``.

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
    key : str
        The key as the file spells it (``poles[3].turns``).
    source : str
        The file.
    rule : str, optional
        The range entry (``poles.turns``), default ``key``.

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

    Examples
    --------
    >>> positive(0.5, "magnetic.gap", "f.toml")
    0.5
    """
    value = number(value, key, source)
    if value <= 0:
        raise ParameterError(f"{source}: {key} must be positive, got {value!r}")
    return value


def string(value: Any, key: str, source: str) -> str:
    """``value`` if it is a string, naming ``key`` otherwise.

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

    Examples
    --------
    >>> identifier("u_x", "inputs[0]", "f.toml")
    'u_x'
    """
    if not isinstance(value, str) or not value.isidentifier():
        raise ParameterError(f"{source}: {key} must be a name (letters, digits, _), got {value!r}")
    return value
