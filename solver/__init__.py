"""mancal: magnetic motor-bearings from first principles to certified controllers.

The public API. Names load on first use, so that ``import mancal`` is cheap and the command
line can configure the process before NumPy loads.

Examples
--------
>>> import mancal
>>> system = mancal.load_system("academic")
>>> result = mancal.design(system, "pd2p")
>>> round(result.p, 4), round(result.d, 4)
(-3.6959, -4.3791)
"""
from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it
_EXPORTS = {
    # errors
    "MancalError": "mancal.errors", "ParameterError": "mancal.errors", "ArgumentError": "mancal.errors",
    "ResourceError": "mancal.errors", "NumericalError": "mancal.errors", "OutputPathError": "mancal.errors",
    "MancalWarning": "mancal.errors", "ParameterWarning": "mancal.errors",
    # model
    "load_system": "mancal.model.systems", "System": "mancal.model.systems",
    "load_parameters": "mancal.model.params", "MotorBearingParameters": "mancal.model.params",
    "MatrixSystemParameters": "mancal.model.params", "shipped_systems": "mancal.model.params",
    "pack": "mancal.model.evaluate", "magnetics": "mancal.model.evaluate", "state_space": "mancal.model.evaluate",
    # designs
    "design": "mancal.design.dispatch", "Design": "mancal.design.results",
    "IterationRecord": "mancal.design.results", "evaluate_gain": "mancal.design.cost",
    "lqr_gain": "mancal.design.lqr", "GainStructure": "mancal.design.structure",
    "preset": "mancal.design.structure",
    # analysis and simulation
    "stabilizing_region": "mancal.analysis.region", "Region": "mancal.analysis.region",
    "simulate": "mancal.simulation.simulate", "SimulationResult": "mancal.simulation.simulate",
    "physical_limits": "mancal.simulation.simulate",
    "floquet_analysis": "mancal.analysis.floquet", "floquet_sweep": "mancal.analysis.floquet",
    "stability_margins": "mancal.analysis.margins", "region_of_attraction": "mancal.analysis.attraction",
    # report
    "build_report": "mancal.report.thesis",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mancal' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


try:
    from importlib.metadata import PackageNotFoundError, version as _version

    __version__: str = _version("mancal")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "unknown"
