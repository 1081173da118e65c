"""The names of what mancal ships: parameter files, sweep specs, controller specs, audit statuses.

Paths and names only, without NumPy: the command line's parsers list these names in their
``--help`` (and check ``--status`` against them), and a parser should start in a fraction of
the time the numerics take to load. The modules that read the files
(:mod:`mancal.model.params`, :mod:`mancal.sweep.spec`, :mod:`mancal.loop.spec`) take their
folders and names from here.

Examples
--------
>>> from mancal.model.catalog import shipped_systems, shipped_sweep_specs
>>> shipped_systems()
['academic', 'amb-axis', 'prototype']
>>> "prototype-envelope" in shipped_sweep_specs()
True
"""
from __future__ import annotations

from pathlib import Path

from mancal.generated.audit import STATUSES as AUDIT_STATUSES

__all__ = ["SYSTEM_DIR", "SWEEP_SPEC_DIR", "CONTROLLER_SPEC_DIR", "AUDIT_STATUSES", "shipped_names",
           "shipped_systems", "shipped_sweep_specs", "shipped_controller_specs"]

_PACKAGE = Path(__file__).resolve().parent.parent
#: Folder of the shipped parameter files (``NAME.toml``, ``--system NAME``).
SYSTEM_DIR: Path = Path(__file__).parent / "data"
#: Folder of the shipped sweep specs (``mancal sweep --spec NAME``).
SWEEP_SPEC_DIR: Path = _PACKAGE / "sweep" / "data"
#: Folder of the shipped controller specs (``mancal design controller --spec NAME``).
CONTROLLER_SPEC_DIR: Path = _PACKAGE / "loop" / "data" / "specs"


def shipped_names(folder: Path) -> list[str]:
    """The names (file stems) of the TOML files in ``folder``, sorted.

    Parameters
    ----------
    folder : pathlib.Path
        One of this module's folders.

    Returns
    -------
    list of str
        The stems of ``folder/*.toml``, sorted (empty for a folder without any).

    Examples
    --------
    >>> shipped_names(SYSTEM_DIR)
    ['academic', 'amb-axis', 'prototype']
    """
    return sorted(p.stem for p in Path(folder).glob("*.toml"))


def shipped_systems() -> list[str]:
    """Names of the parameter files shipped with mancal (``mancal/model/data/*.toml``).

    Returns
    -------
    list of str
        Sorted names, each usable as ``--system NAME`` and by :func:`mancal.load_parameters`.

    Examples
    --------
    >>> import mancal
    >>> mancal.shipped_systems()
    ['academic', 'amb-axis', 'prototype']
    """
    return shipped_names(SYSTEM_DIR)


def shipped_sweep_specs() -> list[str]:
    """Names of the shipped sweep specifications.

    Returns
    -------
    list of str
        The names, sorted (each one :func:`mancal.sweep.spec.load_spec` takes).

    Examples
    --------
    >>> shipped_sweep_specs()
    ['eight-pole-load-envelope', 'prototype-envelope', 'prototype-envelope-floquet', 'prototype-map']
    """
    return shipped_names(SWEEP_SPEC_DIR)


def shipped_controller_specs() -> tuple[str, ...]:
    """Names of the shipped controller specs (:func:`mancal.loop.spec.load_spec` takes each).

    Returns
    -------
    tuple of str
        Sorted.

    Examples
    --------
    >>> "proto-pd2p-current" in shipped_controller_specs()
    True
    """
    return tuple(shipped_names(CONTROLLER_SPEC_DIR))
