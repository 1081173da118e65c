"""Argument helpers shared by subcommands.

Flag values are checked by the ``type=`` functions here, so that argparse's one-line message
names the flag (``argument --t-end: must be a positive number, got 'nan'``), and every output
location is checked before the command computes anything (:mod:`mancal.guards`).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError
from mancal.guards import prepare_output_file
from mancal.jsonable import to_jsonable
from mancal.model.params import shipped_systems
from mancal.model.plausibility import MATRIX_ENTRY_LIMIT

__all__ = [
    "add_system_argument", "to_jsonable", "eigen_pairs", "print_json", "write_json", "parse_vector",
    "positive_float", "finite_float", "positive_int", "nonnegative_int", "figure_output", "state_labels",
    "FIGURE_SUFFIXES", "SpelledAs", "flag_spelling",
]

#: Suffixes accepted by ``--out FILE`` of the figure-writing commands (both files are written).
FIGURE_SUFFIXES = (".png", ".svg")


def add_system_argument(parser: argparse.ArgumentParser, default: str = "prototype") -> None:
    parser.add_argument(
        "--system",
        default=default,
        metavar="NAME|FILE|DIR",
        help=f"shipped system name ({', '.join(shipped_systems())}), a TOML parameter file, or the folder "
             f"of a model package written by mancal derive --topology FILE --out DIR (default: {default})",
    )


class SpelledAs(argparse.Action):
    """``action=`` of a flag with aliases: stores the value and which spelling was given.

    Messages then name the flag as the user wrote it (:func:`flag_spelling`).

    Examples
    --------
    >>> p = argparse.ArgumentParser()
    >>> _ = p.add_argument("--points", "--count", dest="count", type=int, action=SpelledAs)
    >>> args = p.parse_args(["--count", "3"])
    >>> args.count, flag_spelling(args, "count", "--points")
    (3, '--count')
    """

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.flag_spelling = {**(getattr(namespace, "flag_spelling", None) or {}), self.dest: option_string}


def flag_spelling(args: argparse.Namespace, dest: str, default: str) -> str:
    """The spelling under which flag ``dest`` was given (``default`` when it was not)."""
    return (getattr(args, "flag_spelling", None) or {}).get(dest) or default


def eigen_pairs(eigenvalues: np.ndarray) -> list[list[float]]:
    """Eigenvalues as ``[re, im]`` pairs, sorted by real part then imaginary part."""
    ev = np.asarray(eigenvalues, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return [[float(z.real), float(z.imag)] for z in ev]


def print_json(obj: Any) -> None:
    """Write ``obj`` as JSON on stdout (valid JSON: non-finite numbers become ``null``)."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def write_json(obj: Any, path: Path) -> None:
    """Write ``obj`` to ``path`` as :func:`print_json` prints it (``path`` checked beforehand).

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "d.json"
    >>> write_json({"F": [[1.0, float("nan")]]}, p); json.loads(p.read_text())
    {'F': [[1.0, None]]}
    """
    Path(path).write_text(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def parse_vector(text: str, name: str, n: int | None = None, what: str = "one per state") -> np.ndarray:
    """Parse ``v1,v2,...`` into a float vector; errors name the argument."""
    try:
        values = np.array([float(v) for v in text.split(",") if v.strip() != ""])
    except ValueError:
        raise ArgumentError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if values.size == 0:
        raise ArgumentError(f"{name} is empty")
    if not np.all(np.isfinite(values)):
        raise ArgumentError(f"{name} must be finite, got {text!r}")

    if np.max(np.abs(values)) > MATRIX_ENTRY_LIMIT:
        raise ArgumentError(f"{name} entries must be at most {MATRIX_ENTRY_LIMIT:.0e} in magnitude (the "
                            f"computations multiply them: products overflow), got {text!r}")
    if n is not None and values.size != n:
        raise ArgumentError(f"{name} must have {n} entries ({what}), got {values.size}")
    return values


def _number_type(check: Callable[[float], bool], need: str, convert=float):
    def parse(text: str):
        try:
            value = convert(text)
        except (TypeError, ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}") from None
        if not check(value):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}")
        return value

    parse.__name__ = need  # argparse names the type in some messages
    return parse


def _int(text: str) -> int:
    # "1e3" is a common way to write an integer; accept it when it is one.
    try:
        return int(text)
    except ValueError:
        v = float(text)
        if not (math.isfinite(v) and v == int(v)):
            raise ValueError(text) from None
        return int(v)


#: ``type=`` for flags that take a finite number.
finite_float = _number_type(math.isfinite, "a finite number")
#: ``type=`` for flags that take a positive finite number.
positive_float = _number_type(lambda v: math.isfinite(v) and v > 0, "a positive number")
#: ``type=`` for flags that take a positive integer.
positive_int = _number_type(lambda v: v >= 1, "a positive integer", _int)
#: ``type=`` for flags that take a non-negative integer.
nonnegative_int = _number_type(lambda v: v >= 0, "a non-negative integer", _int)


def figure_output(path: str | None, flag: str = "--out") -> Path | None:
    """Check a figure's ``--out FILE`` before any work: ``FILE.png`` and ``FILE.svg`` are written.

    Accepted: a name ending in ``.png`` or ``.svg`` or without a suffix; the folder is created.
    Refused: another suffix (it would be silently replaced), a directory, a folder that cannot
    be created or written (see :func:`mancal.guards.prepare_output_file`).
    """
    if path is None:
        return None

    return prepare_output_file(path, FIGURE_SUFFIXES, flag=flag, writes=FIGURE_SUFFIXES)


def state_labels(system) -> tuple[list[str], list[str]]:
    """``name (unit)`` of each state and input, for messages and help (no unit for matrix systems)."""
    def lab(names, units):
        return [f"{n} ({u})" if u else n for n, u in zip(names, units)]

    return lab(system.state_names, system.state_units), lab(system.input_names, system.input_units)
