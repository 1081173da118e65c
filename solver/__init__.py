"""mancal: magnetic motor-bearings from first principles to certified controllers.

The public API. Names load on first use, so that ``import mancal`` is cheap (it imports neither
NumPy nor SciPy) and the command line can configure the process before NumPy loads.

=====================  ===============================================================
area                   names
=====================  ===============================================================
systems                :func:`load_system`, :class:`System`, :func:`load_parameters`,
                       :func:`shipped_systems`, :class:`MotorBearingParameters`,
                       :class:`MatrixSystemParameters`
the generated model    :func:`pack` (the packed parameter vector of
                       :mod:`mancal.generated.numpy_model`), :func:`magnetics`,
                       :func:`state_space`
designs                ``design(system, law, ...)``, :class:`Design`, :class:`IterationRecord`,
                       :func:`evaluate_gain`, :func:`lqr_gain`, :class:`GainStructure`,
                       :func:`preset`
analysis, simulation   :func:`stabilizing_region`, :class:`Region`, :func:`simulate`,
                       :class:`SimulationResult`, :func:`physical_limits`,
                       :func:`floquet_analysis`, :func:`floquet_sweep`,
                       :func:`stability_margins`, :func:`region_of_attraction`
report                 :func:`build_report`
errors                 :class:`MancalError` and its branches (:mod:`mancal.errors`)
=====================  ===============================================================

The subpackages (``mancal.model``, ``mancal.laws``, ``mancal.errors``, ``mancal.generated``, ...)
are reachable as attributes too, loaded on first use. :func:`mancal.design` is the one entry
point of every design (:func:`mancal.laws.dispatch.design`); the design algorithms live in the
subpackage :mod:`mancal.laws` (control laws), so the two names never collide.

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
    "design": "mancal.laws.dispatch", "Design": "mancal.laws.results",
    "IterationRecord": "mancal.laws.results", "evaluate_gain": "mancal.laws.cost",
    "lqr_gain": "mancal.laws.lqr", "GainStructure": "mancal.laws.structure",
    "preset": "mancal.laws.structure",
    # analysis and simulation
    "stabilizing_region": "mancal.analysis.region", "Region": "mancal.analysis.region",
    "simulate": "mancal.simulation.simulate", "SimulationResult": "mancal.simulation.simulate",
    "physical_limits": "mancal.simulation.simulate",
    "floquet_analysis": "mancal.analysis.floquet", "floquet_sweep": "mancal.analysis.floquet_sweep",
    "stability_margins": "mancal.analysis.margins", "region_of_attraction": "mancal.analysis.attraction",
    # report
    "build_report": "mancal.report.thesis",
    # beyond one design on the ideal loop
    "load_model_package": "mancal.model.package",
    "load_controller": "mancal.loop.controller", "Controller": "mancal.loop.controller",
    "design_from_spec": "mancal.synthesis.spec_design", "simulate_realistic": "mancal.simulation.realistic",
    "optimal_bound": "mancal.analysis.bound", "simulate_batch": "mancal.simulation.fast",
    "robust_design": "mancal.laws.robust",
    "scenario_set": "mancal.sweep.validation", "validate_gain": "mancal.sweep.validation",
    "run_sweep": "mancal.sweep.run",
}

#: Subpackages reachable as attributes (``mancal.errors.EXIT_STATUS``), loaded on first use.
_SUBMODULES = ("analysis", "cli", "derive", "errors", "generated", "interop", "laws", "linalg", "loop", "model",
               "nlp", "plot", "report", "simulation", "sweep")

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module == f"{__name__}.{name}":  # the export is the (callable) subpackage itself
        value = importlib.import_module(module)
    elif module is not None:
        value = getattr(importlib.import_module(module), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    elif name == "__version__":
        value = _installed_version()
    else:
        raise AttributeError(f"module 'mancal' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    # The API only: the exports, the subpackages and the version, not this module's internals.
    return sorted({*__all__, *_SUBMODULES, "__version__"})


def _installed_version() -> str:
    """The installed distribution's version (``"unknown"`` in a source tree that is not installed);
    read on first use of ``mancal.__version__``, since importlib.metadata costs start-up time."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mancal")
    except PackageNotFoundError:
        return "unknown"
