"""Running a sweep: chunks of scenarios evaluated in-process or on a Dask cluster, written as they finish.

Execution
---------
:mod:`mancal.sweep.execute` decides where the chunks run: ``scheduler="auto"`` (the default)
runs them in this process unless a local Dask cluster pays off (at least three cores and enough
work), ``"local"`` starts one, ``"synchronous"`` is this process, an address uses a running
scheduler. The summary's ``timing`` says which ran and why.

Output folder
-------------
::

    DIR/spec.json          the spec as run, its hashes, the gain, the scenario and chunk counts
    DIR/manifest.json      sha256, scenario range and columns of every chunk file
    DIR/chunks/*.parquet   one file per chunk, written (atomically) as the chunk finishes
    DIR/scenarios.parquet  the whole table (or scenarios.csv), rows in scenario order
    DIR/summary.json       yield, worst scenarios, quantiles, timings (mancal.sweep.summary)
    DIR/plots/*.png        histograms of the figures, a map over two parameters

Rerunning with the same spec and folder keeps the chunks that pass their check against the
manifest and recomputes (and reports) the others (:mod:`mancal.sweep.store`): an interrupted
sweep resumes, and a larger ``count`` of the same spec extends it (the smaller sweep is a
prefix of the larger). A folder holding a sweep of another spec, or another gain, is refused,
and so is a folder another sweep is writing. The chunk files are the same whatever the
scheduler or the number of workers (see :mod:`mancal.sweep.scenarios` for the seeding).

Examples
--------
>>> import mancal, tempfile
>>> from mancal.sweep import load_spec, run_sweep
>>> spec = load_spec("prototype-envelope").with_options(count=600, chunk_size=250, gain={"design": "lqr"})
>>> res = run_sweep(spec, tempfile.mkdtemp(), scheduler="synchronous", plots=False)
>>> len(res.table), res.summary["chunks"]["computed"], 0.0 <= res.summary["stable_fraction"] <= 1.0
(600, 3, True)
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Mapping, cast

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.jsonable import to_jsonable
from mancal.laws.dispatch import design, load_gain
from mancal.linalg.stability import is_hurwitz
from mancal.loop.controller import load_controller
from mancal.model.systems import load_system
from mancal.sweep.execute import WORKER_ENV, Executor, choose_execution, default_workers
from mancal.sweep.figures import monodromy_scale, scenario_figures, sensitivity_grid
from mancal.sweep.loops import loop_figures, loop_template
from mancal.sweep.scenarios import check_parameters, model_of, packed_parameters, scenario_values, valid_mask
from mancal.sweep.spec import SweepSpec, load_spec, parse_spec
from mancal.sweep.store import FORMAT, SweepFolder, write_atomic
from mancal.sweep.summary import summarize, write_plots

__all__ = ["FORMAT", "WORKER_ENV", "PreparedSweep", "SweepResult", "prepare_sweep", "evaluate_range",
           "evaluate_chunk", "scenario_figures", "run_sweep", "default_workers"]

@dataclass(frozen=True, eq=False)
class PreparedSweep:
    """Everything a worker needs to evaluate chunks: the spec, the batched model and the gain.

    Attributes
    ----------
    spec : SweepSpec
    model : mancal.sweep.scenarios.BatchedModel
    F : ndarray, shape (m, n)
        The state-feedback gain; for a controller file, its SOF gain ``K`` (see ``loop``).
    Q, R : ndarray
    x0 : ndarray, shape (n,)
    I0 : float or None
        Nominal bias current (A), or ``None`` when the system has none.
    gain_source : str
    grid : ndarray or None
        Frequencies of the sensitivity figure.
    scale : ndarray, shape (n,)
        Norm scale of the Floquet monodromy.
    loop : mancal.sweep.loops.LoopTemplate or None
        A controller file's realistic loop (then only the stability figure is computed).
    """

    spec: SweepSpec
    model: Any
    F: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    x0: np.ndarray = field(repr=False)
    I0: float | None
    gain_source: str
    grid: np.ndarray | None = field(default=None, repr=False)
    scale: np.ndarray | None = field(default=None, repr=False)
    loop: Any = field(default=None, repr=False)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The outcome of :func:`run_sweep`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per scenario, in scenario order: ``scenario``, the varied parameters (SI),
        ``valid``, the figures (:mod:`mancal.sweep.figures`).
    summary : dict
        :func:`mancal.sweep.summary.summarize` plus timings and files.
    out : Path or None
    files : list of Path
    """

    table: Any = field(repr=False)
    summary: dict = field(repr=False)
    out: Path | None
    files: list = field(default_factory=list)


def prepare_sweep(spec: "SweepSpec | Mapping[str, Any] | str | Path") -> PreparedSweep:
    """Load the system, check the parameters, and fix the gain of a sweep.

    Parameters
    ----------
    spec : SweepSpec, a spec's name or path, or a spec as a dict (:func:`parse_spec`)
        The sweep: its system, parameter distributions, gain and figures.

    Returns
    -------
    PreparedSweep
        The spec, the batched model of its system, the gain ``F`` (the state feedback, shape
        (m, n); a controller file's SOF gain with its loop template) and where it came from,
        the weights, ``x0`` (shape (n,)) and the nominal bias current (A).

    Raises
    ------
    ParameterError
        The spec varies a parameter the system lacks (naming ``parameters.NAME``), a gain file
        of the wrong shape (naming ``gain.file``), an ``x0`` of the wrong length.
    NumericalError
        The gain does not stabilize the nominal system (the sweep would be all failures).

    Examples
    --------
    >>> prep = prepare_sweep("prototype-envelope")
    >>> prep.F.shape, prep.gain_source
    ((4, 8), 'pd2p design on the nominal system')
    """
    if isinstance(spec, Mapping):
        spec = parse_spec(spec)
    elif not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    try:
        system = load_system(spec.system_path)
    except ParameterError as exc:
        raise ParameterError(f"{spec.source}: system: {exc}") from None
    model = model_of(system)
    check_parameters(spec, model)
    n, m = system.n, system.m
    loop = None
    if spec.x0 is None:
        x0 = np.zeros(n)
        x0[0] = 1e-4
    else:
        x0 = np.asarray(spec.x0, dtype=float)
        if x0.size != n:
            raise ParameterError(f"{spec.source}: figures.x0 must have {n} entries (one per state), got {x0.size}")
    if spec.gain.design is not None:
        d = design(system, spec.gain.design, spec.gain.method)
        F = np.asarray(d.F, dtype=float)
        source = f"{spec.gain.design} design on the nominal system"
    elif spec.gain.controller is not None:
        try:
            ctl = load_controller(spec.gain.controller)
            loop = loop_template(system, ctl)
        except ArgumentError as exc:
            raise ParameterError(f"{spec.source}: gain.controller: {exc}") from None
        F = loop.K
        source = (f"{'sampled' if loop.sampled else 'continuous'} controller file "
                  f"{Path(spec.gain.controller).name} (order {ctl.nk}, realistic loop)")
    else:
        try:
            F = load_gain(spec.gain.file, shape=(m, n), name=f"{spec.source}: gain.file")
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        source = f"gain file {Path(cast(str, spec.gain.file)).name}"

    if loop is not None:
        if not bool(loop_figures_nominal(system, loop)):
            raise NumericalError(f"{spec.source}: the controller ({source}) does not stabilize the nominal "
                                 f"system {system.name!r}")
    elif not is_hurwitz(system.A + system.B @ F):
        raise NumericalError(f"{spec.source}: the gain ({source}) does not stabilize the nominal system "
                             f"{system.name!r}")
    I0: float | None = None
    if "I_0" in model.names:
        I0 = model.nominal_value("I_0")
    elif system.is_physical:
        try:
            I0 = float(system.plant.bias_current)
        except (ArithmeticError, ValueError, TypeError, AttributeError):
            I0 = None
    grid = None
    if "sensitivity" in spec.figures:
        grid = sensitivity_grid(system.A + system.B @ F, spec.sensitivity_points)
    scale = None
    if "floquet" in spec.figures:
        model.ripple(model.nominal[None])  # refuses a system without a ripple model, before any work
        scale = monodromy_scale(system.A)
    return PreparedSweep(spec=spec, model=model, F=F, Q=np.asarray(system.Q, dtype=float),
                         R=np.asarray(system.R, dtype=float), x0=x0, I0=I0, gain_source=source, grid=grid,
                         scale=scale, loop=loop)


def loop_figures_nominal(system: Any, loop: Any) -> bool:
    """Whether a controller's loop template is stable on the nominal system."""
    return bool(loop_figures(np.asarray(system.A)[None], np.asarray(system.B)[None], loop)["stable"][0])


def evaluate_range(prep: PreparedSweep, start: int, stop: int):
    """The table rows of scenarios ``start <= i < stop`` (a :class:`pandas.DataFrame`).

    Parameters
    ----------
    prep : PreparedSweep
        The prepared sweep (:func:`prepare_sweep`).
    start, stop : int
        The scenario range, ``0 <= start < stop <= prep.spec.n_scenarios``.

    Returns
    -------
    pandas.DataFrame
        One row per scenario: ``scenario``, the varied parameters (SI), ``valid`` and the
        figures; for a model package with static loads also ``operating_current`` (A, the
        largest ``|u_op|`` of the scenario's operating point) and ``load_failure`` (``""``, or
        why the scenario's loads are not balanced within the bearings' capacity: then it is
        not ``valid``).

    Examples
    --------
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> df = evaluate_range(prep, 0, 4)
    >>> list(df.columns)[:5], len(df)
    (['scenario', 'w', 'h', 'I_0', 'valid'], 4)
    """
    import pandas as pd

    spec, model = prep.spec, prep.model
    size = stop - start
    values = scenario_values(spec, model, start, stop)
    P = packed_parameters(model, values, size)
    ok = valid_mask(model, values, size)
    lin = model.linearised(P)
    A = lin.A
    A[~ok] = np.nan
    ripple = model.ripple(P) if "floquet" in spec.figures else None
    I0 = None
    if prep.I0 is not None:
        # The limit each scenario's current is judged against: its own where the sweep varies it.
        I0 = model.bias_currents(P, tuple(values))
        I0 = values.get("I_0", prep.I0) if I0 is None else I0
    figs = scenario_figures(prep, A, lin.B, I0, ripple, lin.u, values)
    cols: dict[str, Any] = {"scenario": np.arange(start, stop, dtype=np.int64)}
    cols.update(values)
    cols.update(figs)
    if model.loaded:
        # Each scenario's own operating point: the largest operating input, and why a scenario
        # has none (its loads beyond a bearing's capacity), which leaves it invalid.
        cols["operating_current"] = np.abs(lin.u).max(axis=-1)
        cols["load_failure"] = lin.failure
    return pd.DataFrame(cols)


def evaluate_chunk(prep: PreparedSweep, k: int):
    """The rows of chunk ``k`` (scenarios ``k * chunk_size`` up to the next chunk).

    Parameters
    ----------
    prep : PreparedSweep
        The prepared sweep (:func:`prepare_sweep`).
    k : int
        The chunk, ``0 <= k < prep.spec.n_chunks``.

    Returns
    -------
    pandas.DataFrame
        The rows of :func:`evaluate_range` over the chunk's scenarios.

    Examples
    --------
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> len(evaluate_chunk(prep, prep.spec.n_chunks - 1)) == prep.spec.n_scenarios - 5000 * (prep.spec.n_chunks - 1)
    True
    """
    cs = prep.spec.chunk_size
    return evaluate_range(prep, k * cs, min((k + 1) * cs, prep.spec.n_scenarios))


class _Progress:
    """Chunks done / total, rate and ETA on a stream (one updating line on a terminal)."""

    def __init__(self, stream: IO[str] | None, total_chunks: int, total: int, done_chunks: int, done: int):
        self.stream, self.total_chunks, self.total = stream, total_chunks, total
        self.chunks, self.done, self.start_done = done_chunks, done, done
        self.t0 = time.perf_counter()
        self.last = -math.inf
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def update(self, rows: int, final: bool = False) -> None:
        self.chunks += 0 if final else 1
        self.done += 0 if final else rows
        if self.stream is None:
            return
        now = time.perf_counter()
        if not (final or self.tty or now - self.last >= 1.0 or self.chunks == self.total_chunks):
            return
        self.last = now
        dt = now - self.t0
        rate = (self.done - self.start_done) / dt if dt > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        line = (f"sweep: {self.chunks}/{self.total_chunks} chunks, {self.done}/{self.total} scenarios, "
                f"{rate:.0f} scenarios/s, ETA {eta:.1f} s" if math.isfinite(eta) else
                f"sweep: {self.chunks}/{self.total_chunks} chunks, {self.done}/{self.total} scenarios")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if final or self.chunks == self.total_chunks else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def run_sweep(spec: "SweepSpec | PreparedSweep | Mapping[str, Any] | str | Path", out: str | Path | None = None, *,
              scheduler: str = "auto", workers: int | None = None, fmt: str = "parquet",
              progress: IO[str] | None = None, plots: bool = True, flags: dict[str, str] | None = None) -> SweepResult:
    """Evaluate every scenario of a sweep; write the chunks, the table, the summary and the plots.

    Parameters
    ----------
    spec : SweepSpec, PreparedSweep, a spec's name or path, or a spec as a dict
        A :class:`PreparedSweep` (from :func:`prepare_sweep`) skips loading the system and
        designing the gain again.
    out : str or Path, optional
        Output folder (see the module docstring). ``None`` keeps everything in memory (no
        resume, no plots).
    scheduler : str
        ``"auto"`` (this process, or a local cluster where one pays off), ``"local"`` (a local
        cluster of ``workers`` processes), ``"synchronous"`` (this process) or the address of a
        running Dask scheduler (:mod:`mancal.sweep.execute`).
    workers : int, optional
        Workers of the local cluster (default and most: :func:`default_workers`).
    fmt : {"parquet", "csv"}
        Format of the final table.
    progress : file, optional
        Where to report progress (e.g. ``sys.stderr``); ``None`` is quiet.
    plots : bool
        Write the PNG plots.
    flags : dict, optional
        How messages name ``out`` and ``scheduler`` (``{"out": "--out"}`` on the command line).

    Returns
    -------
    SweepResult
        The ``table`` (one row per scenario: the varied parameters in SI units, ``valid`` and
        the figures), the ``summary`` (yields, quantiles, timings in s, the files), the output
        folder (``None`` in memory) and the files written.

    Raises
    ------
    ParameterError
        Invalid spec (naming the file and key).
    ArgumentError
        ``out`` holds a sweep of another spec (or more scenarios of this one); an unknown ``fmt``;
        a scheduler that cannot be reached.
    OutputPathError
        ``out`` cannot be created or written, is a non-empty folder that holds no sweep, or
        another sweep is writing it.
    ResourceError
        A chunk was lost on the cluster (its worker died repeatedly, no worker left); the chunks
        written so far are kept.
    NumericalError
        ``out`` holds chunks of another gain; a chunk file changed while the sweep ran.
    KeyboardInterrupt
        The chunks written so far are kept; rerun to resume.

    Examples
    --------
    In memory, in this process:

    >>> res = run_sweep(load_spec("prototype-envelope").with_options(count=100, gain={"design": "lqr"}),
    ...                 scheduler="synchronous")
    >>> res.out is None, len(res.table), res.summary["n_scenarios"]
    (True, 100, 100)
    """
    flags = {"out": "out", "scheduler": "scheduler", "workers": "workers", "format": "fmt", **(flags or {})}
    if fmt not in ("parquet", "csv"):
        raise ArgumentError(f"{flags['format']} must be parquet or csv, got {fmt!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise ArgumentError(f"{flags['workers']} must be a positive integer, got {workers!r}")
    if not isinstance(scheduler, str) or not scheduler:
        raise ArgumentError(f"{flags['scheduler']} must be 'auto', 'local', 'synchronous' or a scheduler address, "
                            f"got {scheduler!r}")
    prep: PreparedSweep | None = spec if isinstance(spec, PreparedSweep) else None
    if prep is not None:
        spec = prep.spec
    elif isinstance(spec, Mapping):
        spec = parse_spec(spec)
    elif not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    if out is None:
        return _run(spec, prep, None, scheduler, workers, fmt, progress, plots, flags)
    with SweepFolder(out, spec, flags["out"]) as folder:  # before any work: refuses a wrong folder, holds its lock
        return _run(spec, prep, folder, scheduler, workers, fmt, progress, plots, flags)


def _run(spec: SweepSpec, prep: "PreparedSweep | None", folder: "SweepFolder | None", scheduler: str,
         workers: int | None, fmt: str, progress: IO[str] | None, plots: bool, flags: dict[str, str]) -> SweepResult:
    """The body of :func:`run_sweep`, with its folder open and locked."""
    import pandas as pd

    t_start = time.perf_counter()
    n_chunks, cs, total = spec.n_chunks, spec.chunk_size, spec.n_scenarios
    ranges = [(k * cs, min((k + 1) * cs, total)) for k in range(n_chunks)]
    rows = [b - a for a, b in ranges]
    likely = folder.recorded(ranges) if folder is not None else set()
    mode, n_workers, reason = choose_execution(
        scheduler, workers, todo_chunks=n_chunks - len(likely), floquet="floquet" in spec.figures,
        todo_scenarios=total - sum(rows[k] for k in likely), flag=flags["workers"])
    where = f"the chunks written to {folder.chunks}" if folder is not None else "no chunks (no folder)"
    done: dict[int, Any] = {}
    # The cluster starts first, so that its workers import while the gain is designed here; it
    # is stopped when the block ends, whatever happens in it (errors, Ctrl-C).
    with Executor(mode, n_workers, flags["scheduler"], where) as ex:
        t_cluster = time.perf_counter()
        if prep is None:
            prep = prepare_sweep(spec)
        t_prepared = time.perf_counter()
        if folder is not None:
            folder.check_gain(prep.F, prep.gain_source)
            folder.write_meta({"gain": prep.gain_source, "F": prep.F.tolist()})
            columns = [str(c) for c in evaluate_range(prep, 0, 1).columns]
            done = dict.fromkeys(sorted(folder.verified_chunks(ranges, columns)))
        resumed = len(done)
        todo = [k for k in range(n_chunks) if k not in done]
        bar = _Progress(progress, n_chunks, total, resumed, sum(rows[k] for k in done))
        if folder is not None and folder.rejected and progress is not None:
            progress.write(f"sweep: recomputing {len(folder.rejected)} chunk file(s) that failed their check: "
                           + "; ".join(f"{name}: {why}" for name, why in folder.rejected) + "\n")

        def on_result(k: int, df) -> None:
            if folder is not None:
                folder.write_chunk(k, df)
                done[k] = None
            else:
                done[k] = df
            bar.update(len(df))

        def started() -> None:  # the rate and ETA count from the first submission
            bar.t0 = time.perf_counter()

        ex.run(evaluate_chunk, prep, todo, on_result, started)
    info = {**ex.info, "reason": reason}
    t_computed = time.perf_counter()
    if folder is not None:
        table = folder.read_table(n_chunks, total)
    else:
        table = pd.concat([done[k] for k in range(n_chunks)], ignore_index=True)
    summary = summarize(table, prep)
    summary["chunks"] = {"total": n_chunks, "computed": len(todo), "resumed": resumed, "chunk_size": cs}
    if folder is not None:
        summary["chunks"]["rejected"] = [{"file": name, "reason": why} for name, why in folder.rejected]
        if folder.extends is not None:
            summary["chunks"]["extended_from"] = folder.extends
    n_todo = sum(rows[k] for k in todo)
    summary["timing"] = {"prepare_s": t_prepared - t_cluster, "evaluate_s": t_computed - t_prepared,
                         "scenarios_per_s": (n_todo / info["compute_s"] if todo and info.get("compute_s") else None),
                         **info}
    files: list[Path] = []
    if folder is not None:
        out_path = folder.out
        target = out_path / ("scenarios.parquet" if fmt == "parquet" else "scenarios.csv")
        write_atomic(target, (lambda t: table.to_parquet(t, index=False)) if fmt == "parquet"
                     else (lambda t: table.to_csv(t, index=False)))
        files.append(target)
        if plots:
            files += write_plots(table, prep, out_path / "plots")
        summary["timing"]["total_s"] = time.perf_counter() - t_start
        summary["files"] = [str(p.relative_to(out_path)) for p in files] + ["summary.json", "spec.json",
                                                                            "manifest.json"]

        text = json.dumps(to_jsonable(summary), indent=1, allow_nan=False) + "\n"
        write_atomic(out_path / "summary.json", lambda t: t.write_text(text))
        files.append(out_path / "summary.json")
    else:
        summary["timing"]["total_s"] = time.perf_counter() - t_start
    return SweepResult(table=table, summary=summary, out=None if folder is None else folder.out, files=files)
