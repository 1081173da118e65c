"""Argument helpers shared by subcommands."""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np
from mancal.errors import ArgumentError


def add_system_argument(parser: argparse.ArgumentParser, default: str = "prototype") -> None:
    parser.add_argument(
        "--system",
        default=default,
        metavar="NAME|FILE",
        help=f"shipped system name (prototype, academic) or a TOML parameter file (default: {default})",
    )


def to_jsonable(obj: Any) -> Any:
    """Convert NumPy arrays/scalars (complex as [re, im]) to plain JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            return [[float(z.real), float(z.imag)] for z in obj.ravel()]
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj


def eigen_pairs(eigenvalues: np.ndarray) -> list[list[float]]:
    """Eigenvalues as ``[re, im]`` pairs, sorted by real part then imaginary part."""
    ev = np.asarray(eigenvalues, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return [[float(z.real), float(z.imag)] for z in ev]


def print_json(obj: Any) -> None:
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def parse_vector(text: str, name: str, n: int | None = None) -> np.ndarray:
    """Parse ``v1,v2,...`` into a float vector; errors name the argument."""
    try:
        values = np.array([float(v) for v in text.split(",") if v.strip() != ""])
    except ValueError:
        raise ArgumentError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if values.size == 0:
        raise ArgumentError(f"{name} is empty")
    if not np.all(np.isfinite(values)):
        raise ArgumentError(f"{name} must be finite, got {text!r}")
    if n is not None and values.size != n:
        raise ArgumentError(f"{name} must have {n} entries (one per state), got {values.size}")
    return values
