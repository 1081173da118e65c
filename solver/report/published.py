"""The thesis's published numbers, read from ``data/published.toml``.

The file holds every number of the academic system the report compares against (thesis
Examples 5.1, 5.3, 6.1, 6.3), as the printed strings, and MATLAB's legacy ``rand`` stream from
which the thesis's random starts of Ex. 6.3 were drawn.

Examples
--------
>>> pub = published()
>>> pub["academic"]["lqr"]["cost_trace"], pub["academic"]["lqrd"]["iterations"]
('3.1307', 40)
>>> len(MATLAB_RAND_STATE0)
16
"""
from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["published", "published_path", "MATLAB_RAND_STATE0"]


def published_path() -> Path:
    """Path of the shipped ``published.toml``."""
    return Path(str(resources.files("mancal.report") / "data" / "published.toml"))


@lru_cache(maxsize=1)
def _load() -> dict[str, Any]:
    return tomllib.loads(published_path().read_text(encoding="utf-8"))


def published() -> dict[str, Any]:
    """The published numbers as nested dicts (a fresh copy each call; the file is read once)."""
    import copy

    return copy.deepcopy(_load())


#: MATLAB's ``rand('state', 0)`` stream, first 16 values (see ``published.toml``).
MATLAB_RAND_STATE0: tuple[float, ...] = tuple(float(v) for v in _load()["matlab"]["rand_state0"])
