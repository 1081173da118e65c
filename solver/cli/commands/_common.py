"""Helpers shared by the subcommands' run modules: vectors, JSON output, output locations.

Every output location is checked before the command computes anything (:mod:`mancal.guards`);
the flags' ``type=`` checks, which the parsers need, are in :mod:`mancal.cli.commands._flags`.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.guards import prepare_output_file
from mancal.jsonable import to_jsonable
from mancal.model.plausibility import MATRIX_ENTRY_LIMIT

__all__ = ["to_jsonable", "eigen_pairs", "print_json", "write_json", "parse_vector", "figure_output", "state_labels",
           "FIGURE_SUFFIXES"]

#: Suffixes accepted by ``--out FILE`` of the figure-writing commands (both files are written).
FIGURE_SUFFIXES = (".png", ".svg")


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
