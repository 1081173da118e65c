"""Operating-envelope and tolerance sweeps (SPEC 9.6), on Dask.

A sweep varies parameters of a physical system -- supply frequency ``w`` and slip ``sigma``
(through the magnetizing circuit), gap ``h``, bias ``I_0``, masses, any parameter of a model
package -- over grids or seeded Monte Carlo distributions, keeps one gain fixed (a design on
the nominal system or a gain file), and evaluates for every scenario the closed loop's
spectral abscissa, the H2 cost, the current-limit figure, and where asked the Floquet
multiplier of the ripple loop and the plant-input sensitivity peak
(:mod:`mancal.sweep.figures`). The models are built in chunks through the batched generated
code and the figures in batched NumPy; chunks run in this process or on a Dask cluster
(:mod:`mancal.sweep.run`), and the table, the summary and the plots are written to a folder
that an interrupted sweep resumes from.

========================  ================================================================
name                      what it does
========================  ================================================================
:func:`load_spec`         read a spec file (:mod:`mancal.sweep.spec` has the format)
:func:`parse_spec`        validate a spec given as a dict
:func:`shipped_specs`     names of the shipped specs (``prototype-envelope``, ...)
:func:`prepare_sweep`     load the system, fix the gain (what the workers receive)
:func:`evaluate_range`    the table rows of a range of scenarios, in this process
:func:`run_sweep`         the whole sweep: chunks, Dask, files, summary
:func:`summarize`         yield, worst scenarios, quantiles of a table
========================  ================================================================

Examples
--------
>>> import mancal.sweep as sweep
>>> spec = sweep.load_spec("prototype-envelope").with_options(count=300, gain={"design": "lqr"})
>>> res = sweep.run_sweep(spec, scheduler="synchronous")
>>> len(res.table), res.summary["stable_fraction"] <= 1.0
(300, True)
"""
from __future__ import annotations

from mancal.sweep.run import PreparedSweep, SweepResult, evaluate_chunk, evaluate_range, prepare_sweep, run_sweep
from mancal.sweep.spec import ParameterSpec, SweepSpec, load_spec, parse_spec, shipped_specs
from mancal.sweep.summary import format_summary, summarize

__all__ = ["ParameterSpec", "SweepSpec", "load_spec", "parse_spec", "shipped_specs", "PreparedSweep",
           "SweepResult", "prepare_sweep", "evaluate_range", "evaluate_chunk", "run_sweep", "summarize",
           "format_summary"]
