"""The one converter from mancal's results to plain JSON types.

Every ``--json`` output and every JSON file mancal writes goes through :func:`to_jsonable`,
so that NumPy scalars and arrays, complex numbers, non-finite floats and paths are written the
same way everywhere.

Examples
--------
>>> import json, numpy as np
>>> json.dumps(to_jsonable({"F": np.eye(2), "ok": np.bool_(True), "cost": np.inf}))
'{"F": [[1.0, 0.0], [0.0, 1.0]], "ok": true, "cost": null}'
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["to_jsonable"]


def _float(v: float, infinity: str) -> float | str | None:
    if math.isfinite(v):
        return v
    if math.isnan(v) or infinity == "null":
        return None
    return "inf" if v > 0 else "-inf"


def to_jsonable(obj: Any, *, infinity: str = "null") -> Any:
    """Convert ``obj`` to types :func:`json.dumps` writes as valid JSON (no NaN, no Infinity).

    Parameters
    ----------
    obj
        Any nesting of dicts, lists, tuples, NumPy arrays and scalars, Python numbers,
        strings, paths, ``None``, and objects with a ``to_dict()`` method.
    infinity : {"null", "string"}
        How ``inf`` is written: ``None`` (JSON ``null``, the default, as for ``nan``), or the
        strings ``"inf"`` / ``"-inf"`` where an infinite value means something (an infinite gain
        margin). ``nan`` is always ``None``.

    Returns
    -------
    object
        Dicts with string keys, lists, ``bool``, ``int``, ``float``, ``str`` and ``None``.
        A complex number becomes ``[re, im]``; a complex array becomes the list of ``[re, im]``
        pairs of its entries in C order (eigenvalue lists).

    Examples
    --------
    >>> to_jsonable(np.array([1 + 2j, 3 - 1j]))
    [[1.0, 2.0], [3.0, -1.0]]
    >>> to_jsonable([np.float64(np.inf), np.nan], infinity="string")
    ['inf', None]
    >>> to_jsonable({1: np.int64(3)})
    {'1': 3}
    """
    if infinity not in ("null", "string"):
        raise ArgumentError(f"infinity must be 'null' or 'string', got {infinity!r}")
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, infinity=infinity) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, infinity=infinity) for v in obj]
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            return [[_float(float(z.real), infinity), _float(float(z.imag), infinity)] for z in obj.ravel()]
        return to_jsonable(obj.tolist(), infinity=infinity)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj), infinity)
    if isinstance(obj, (complex, np.complexfloating)):
        return [_float(float(obj.real), infinity), _float(float(obj.imag), infinity)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None or isinstance(obj, str):
        return obj
    to_dict = getattr(obj, "to_dict", None)
    if callable(to_dict):
        return to_jsonable(to_dict(), infinity=infinity)
    raise TypeError(f"to_jsonable: cannot convert {type(obj).__name__} to JSON")
