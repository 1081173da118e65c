"""Running a sweep: chunks of scenarios evaluated in-process or on a Dask cluster, written as they finish.

Execution
---------
``scheduler="local"`` (the default) starts a :class:`distributed.LocalCluster` sized to the
machine: one single-threaded worker *process* per core (the figures are batched small-matrix
LAPACK calls that hold the GIL), on ``127.0.0.1``, no dashboard, BLAS limited to one thread in
the workers. An address (``"tcp://host:8786"``) uses an existing cluster; ``"synchronous"``
runs every chunk in the calling process, in order (for debugging and for small sweeps). The
local cluster is always stopped, also on errors and Ctrl-C.

Output folder
-------------
::

    DIR/spec.json          the spec as run, its hash, the scenario and chunk counts
    DIR/chunks/*.parquet   one file per chunk, written (atomically) as the chunk finishes
    DIR/scenarios.parquet  the whole table (or scenarios.csv), rows in scenario order
    DIR/summary.json       yield, worst scenarios, quantiles, timings (mancal.sweep.summary)
    DIR/plots/*.png        histograms of the figures, a map over two parameters

Rerunning with the same spec and folder skips the chunks already written (an interrupted
sweep resumes); a folder holding a sweep of another spec (another hash) is refused. The chunk
files are the same whatever the scheduler or the number of workers (see
:mod:`mancal.sweep.scenarios` for the seeding).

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
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable, Mapping

import numpy as np

from mancal.errors import ArgumentError, NumericalError, OutputPathError
from mancal.sweep.spec import SweepSpec, load_spec, parse_spec

__all__ = ["FORMAT", "PreparedSweep", "SweepResult", "prepare_sweep", "evaluate_range", "evaluate_chunk",
           "run_sweep", "default_workers"]

#: ``format`` of DIR/spec.json.
FORMAT = "mancal-sweep/1"
#: Environment of the local cluster's workers: one BLAS thread each (the work is many small
#: matrices; threads only contend for the two cores).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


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


def default_workers() -> int:
    """Cores this process may use (the local cluster's worker count).

    Examples
    --------
    >>> default_workers() >= 1
    True
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def prepare_sweep(spec: "SweepSpec | Mapping[str, Any] | str | Path") -> PreparedSweep:
    """Load the system, check the parameters, and fix the gain of a sweep.

    Parameters
    ----------
    spec : SweepSpec, a spec's name or path, or a spec as a dict (:func:`parse_spec`)

    Returns
    -------
    PreparedSweep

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
    from mancal.errors import ParameterError
    from mancal.model.systems import load_system
    from mancal.sweep.scenarios import check_parameters, model_of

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
    if "design" in spec.gain:
        from mancal.laws.dispatch import design

        d = design(system, spec.gain["design"], spec.gain.get("method"))
        F = np.asarray(d.F, dtype=float)
        source = f"{spec.gain['design']} design on the nominal system"
    elif "controller" in spec.gain:
        from mancal.loop.controller import load_controller
        from mancal.sweep.loops import loop_template

        try:
            ctl = load_controller(spec.gain["controller"])
            loop = loop_template(system, ctl)
        except ArgumentError as exc:
            raise ParameterError(f"{spec.source}: gain.controller: {exc}") from None
        F = loop.K
        source = (f"{'sampled' if loop.sampled else 'continuous'} controller file "
                  f"{Path(spec.gain['controller']).name} (order {ctl.nk}, realistic loop)")
    else:
        from mancal.laws.dispatch import load_gain

        try:
            F = load_gain(spec.gain["file"], shape=(m, n), name=f"{spec.source}: gain.file")
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        source = f"gain file {Path(spec.gain['file']).name}"
    from mancal.linalg.stability import is_hurwitz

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
    elif getattr(system, "plant", None) is not None:
        try:
            I0 = float(system.plant.bias_current)
        except (ArithmeticError, ValueError, TypeError, AttributeError):
            I0 = None
    grid = None
    if "sensitivity" in spec.figures:
        from mancal.sweep.figures import sensitivity_grid

        grid = sensitivity_grid(system.A + system.B @ F, spec.sensitivity_points)
    scale = None
    if "floquet" in spec.figures:
        from mancal.simulation.simulate import natural_frequency

        model.ripple(model.nominal[None])  # refuses a system without a ripple model, before any work
        p = n // 2
        scale = np.r_[np.ones(p), np.full(n - p, 1.0 / natural_frequency(system.A))]
    return PreparedSweep(spec=spec, model=model, F=F, Q=np.asarray(system.Q, dtype=float),
                         R=np.asarray(system.R, dtype=float), x0=x0, I0=I0, gain_source=source, grid=grid,
                         scale=scale, loop=loop)


def loop_figures_nominal(system: Any, loop: Any) -> bool:
    """Whether a controller's loop template is stable on the nominal system."""
    from mancal.sweep.loops import loop_figures

    return bool(loop_figures(np.asarray(system.A)[None], np.asarray(system.B)[None], loop)["stable"][0])


def _figures(prep: "PreparedSweep", A: np.ndarray, B: np.ndarray, I0: Any, ripple: Any) -> dict[str, np.ndarray]:
    """The figures of a stack of plants: the controller's loop, or the state feedback's figures."""
    if prep.loop is not None:
        from mancal.sweep.loops import loop_figures

        return loop_figures(A, B, prep.loop)
    from mancal.sweep.figures import closed_loop_figures

    spec = prep.spec
    return closed_loop_figures(A, B, prep.F, prep.Q, prep.R, x0=prep.x0, I0=I0, figures=spec.figures,
                               criterion=spec.criterion, grid=prep.grid, ripple=ripple, scale=prep.scale,
                               floquet_tol=spec.floquet_tol)


def evaluate_range(prep: PreparedSweep, start: int, stop: int):
    """The table rows of scenarios ``start <= i < stop`` (a :class:`pandas.DataFrame`).

    Examples
    --------
    >>> prep = prepare_sweep(load_spec("prototype-envelope").with_options(gain={"design": "lqr"}))
    >>> df = evaluate_range(prep, 0, 4)
    >>> list(df.columns)[:5], len(df)
    (['scenario', 'w', 'h', 'I_0', 'valid'], 4)
    """
    import pandas as pd

    from mancal.sweep.scenarios import packed_parameters, scenario_values, valid_mask

    spec, model = prep.spec, prep.model
    size = stop - start
    values = scenario_values(spec, model, start, stop)
    P = packed_parameters(model, values, size)
    ok = valid_mask(model, values, size)
    A, B = model.matrices(P)
    A[~ok] = np.nan
    ripple = model.ripple(P) if "floquet" in spec.figures else None
    I0 = values.get("I_0", prep.I0) if prep.I0 is not None else None
    figs = _figures(prep, A, B, I0, ripple)
    cols: dict[str, Any] = {"scenario": np.arange(start, stop, dtype=np.int64)}
    cols.update(values)
    cols.update(figs)
    return pd.DataFrame(cols)


def evaluate_chunk(prep: PreparedSweep, k: int):
    """The rows of chunk ``k`` (scenarios ``k * chunk_size`` up to the next chunk).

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


def _chunk_path(out: Path, k: int) -> Path:
    return out / "chunks" / f"chunk-{k:06d}.parquet"


def _write_parquet(df, path: Path) -> None:
    # Written under a temporary name and renamed: a chunk file is either complete or absent,
    # also when the sweep is interrupted while writing it.
    tmp = path.with_name(path.name + ".part")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def _chunk_done(path: Path, rows: int) -> bool:
    if not path.is_file():
        return False
    try:
        import pyarrow.parquet as pq

        return pq.read_metadata(path).num_rows == rows
    except Exception:  # an unreadable leftover is recomputed
        return False


def _check_out(out: Path, spec: SweepSpec, digest: str, flag: str) -> None:
    from mancal.guards import prepare_output_dir

    prepare_output_dir(out, flag=flag)
    meta_path = out / "spec.json"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
            old = meta["spec_hash"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ArgumentError(f"{flag} {out}: spec.json is unreadable; it is not a sweep folder written by mancal "
                                "(give another folder)") from None
        if old != digest:
            raise ArgumentError(f"{flag} {out} holds a sweep of another spec ({meta.get('source', '?')}, hash "
                                f"{str(old)[:12]}); this spec ({spec.source}) has hash {digest[:12]}: give another "
                                f"{flag} or remove the folder")
    else:
        # Empty, or left by a run that stopped before writing spec.json (chunks/ with at most partial files).
        stray = [p.name for p in out.iterdir()
                 if not (p.name == "chunks" and p.is_dir() and all(f.suffix == ".part" for f in p.iterdir()))]
        if stray:
            raise OutputPathError(f"{flag} {out} is not empty and holds no sweep ({', '.join(stray[:3])}"
                                  f"{', ...' if len(stray) > 3 else ''}): give an empty or new folder")
    chunks = out / "chunks"
    chunks.mkdir(exist_ok=True)
    for part in chunks.glob("*.part"):  # a chunk being written when the last run stopped
        part.unlink()


def _check_gain(out: Path, prep: PreparedSweep, flag: str) -> None:
    """Refuse to resume chunks computed with another gain (a design that changed between versions)."""
    meta_path = out / "spec.json"
    if not meta_path.exists():
        return
    try:
        old = np.asarray(json.loads(meta_path.read_text())["F"], dtype=float)
    except (OSError, ValueError, KeyError, TypeError):
        return
    if old.shape != prep.F.shape or not np.allclose(old, prep.F, rtol=1e-10, atol=0.0):
        raise NumericalError(f"{flag} {out}: its chunks were computed with another gain than this run's "
                             f"({prep.gain_source}); give another {flag} or remove the folder")


def _warm_up() -> None:
    """Import what a chunk needs, on a worker, while the client still designs the gain."""
    import pandas  # noqa: F401

    import mancal.generated.numpy_model  # noqa: F401
    import mancal.sweep.figures  # noqa: F401
    import mancal.linalg.lyapunov  # noqa: F401


def _ignore_interrupt() -> None:
    """On a local cluster's worker: leave Ctrl-C to the command (the terminal signals the whole
    process group); the command stops the workers itself, without their tracebacks."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Executor:
    """Where chunks run: this process, a local cluster (started on entry, always stopped on exit) or a
    running scheduler. Use as a context manager; :meth:`run` evaluates chunks and hands each result
    to a callback as it arrives."""

    def __init__(self, scheduler: str, workers: int | None, flag: str):
        self.scheduler, self.workers, self.flag = scheduler, workers, flag
        self.cluster: Any = None
        self.client: Any = None
        self.info: dict[str, Any] = {"scheduler": scheduler, "workers": 1}
        self._warm: list[Any] = []

    def __enter__(self) -> "_Executor":
        if self.scheduler == "synchronous":
            return self
        t0 = time.perf_counter()
        from distributed import Client, LocalCluster

        try:
            if self.scheduler == "local":
                n = default_workers() if self.workers is None else int(self.workers)
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address=None, scheduler_port=0, env=dict(WORKER_ENV))
                self.client = Client(self.cluster)
                self.client.run(_ignore_interrupt)  # on each worker's event loop (its main thread)
                self.info.update(workers=n)
            else:
                try:
                    self.client = Client(self.scheduler, timeout=10)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise ArgumentError(f"{self.flag} {self.scheduler}: cannot connect to a Dask scheduler there "
                                        f"({type(exc).__name__}: {exc})") from None
                self.info.update(workers=len(self.client.scheduler_info().get("workers", {})))
            # One warm-up task per worker (kept referenced so that it is not cancelled).
            self._warm = [self.client.submit(_warm_up, pure=False, workers=[w], allow_other_workers=False)
                          for w in self.client.scheduler_info().get("workers", {})]
        except BaseException:
            self._close()
            raise
        self.info["cluster_start_s"] = time.perf_counter() - t0
        return self

    def _close(self) -> None:
        t1 = time.perf_counter()
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        if self.client is not None:
            self.info["cluster_stop_s"] = time.perf_counter() - t1
        self.client = self.cluster = None
        self._warm = []

    def __exit__(self, *exc: Any) -> None:
        self._close()

    def run(self, prep: PreparedSweep, todo: list[int], on_result: Callable[[int, Any], None],
            started: Callable[[], None] = lambda: None) -> None:
        t0 = time.perf_counter()
        if self.client is None:
            started()
            for k in todo:
                on_result(k, evaluate_chunk(prep, k))
        elif todo:
            from distributed import as_completed

            shared = self.client.scatter(prep, broadcast=True)
            started()
            futures = {self.client.submit(evaluate_chunk, shared, k, pure=False): k for k in todo}
            try:
                for fut, df in as_completed(futures, with_results=True):
                    on_result(futures[fut], df)
                    fut.release()
            except ImportError as exc:  # a worker of an existing cluster without mancal (or its version)
                raise ArgumentError(f"{self.flag} {self.scheduler}: a worker cannot import what a chunk needs "
                                    f"({exc}); every worker needs the same mancal installed") from None
        self.info["compute_s"] = time.perf_counter() - t0


def run_sweep(spec: "SweepSpec | PreparedSweep | Mapping[str, Any] | str | Path", out: str | Path | None = None, *,
              scheduler: str = "local", workers: int | None = None, fmt: str = "parquet",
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
        ``"local"`` (a local cluster of ``workers`` processes), ``"synchronous"`` (in this
        process) or the address of a running Dask scheduler.
    workers : int, optional
        Workers of the local cluster (default :func:`default_workers`).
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

    Raises
    ------
    ParameterError
        Invalid spec (naming the file and key).
    ArgumentError
        ``out`` holds a sweep of another spec; an unknown ``fmt``; a scheduler that cannot be reached.
    OutputPathError
        ``out`` cannot be created or written, or is a non-empty folder that holds no sweep.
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
    import pandas as pd

    from mancal.sweep.summary import summarize, write_plots

    flags = {"out": "out", "scheduler": "scheduler", "workers": "workers", "format": "fmt", **(flags or {})}
    if fmt not in ("parquet", "csv"):
        raise ArgumentError(f"{flags['format']} must be parquet or csv, got {fmt!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise ArgumentError(f"{flags['workers']} must be a positive integer, got {workers!r}")
    if not isinstance(scheduler, str) or not scheduler:
        raise ArgumentError(f"{flags['scheduler']} must be 'local', 'synchronous' or a scheduler address, "
                            f"got {scheduler!r}")
    prep: PreparedSweep | None = spec if isinstance(spec, PreparedSweep) else None
    if prep is not None:
        spec = prep.spec
    elif isinstance(spec, Mapping):
        spec = parse_spec(spec)
    elif not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    digest = spec.spec_hash()
    out_path = None if out is None else Path(out)
    if out_path is not None:
        _check_out(out_path, spec, digest, flags["out"])  # before any work
    t_start = time.perf_counter()
    n_chunks, cs, total = spec.n_chunks, spec.chunk_size, spec.n_scenarios
    rows = [min(cs, total - k * cs) for k in range(n_chunks)]
    done: dict[int, Any] = {}
    # The cluster starts first, so that its workers import while the gain is designed here; it
    # is stopped when the block ends, whatever happens in it (errors, Ctrl-C).
    with _Executor(scheduler, workers, flags["scheduler"]) as ex:
        t_cluster = time.perf_counter()
        if prep is None:
            prep = prepare_sweep(spec)
        t_prepared = time.perf_counter()
        resumed = 0
        if out_path is not None:
            _check_gain(out_path, prep, flags["out"])
            meta = {"format": FORMAT, "spec_hash": digest, "source": spec.source, "n_scenarios": total,
                    "chunk_size": cs, "n_chunks": n_chunks, "gain": prep.gain_source, "F": prep.F.tolist(),
                    "spec": spec.to_dict()}
            (out_path / "spec.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
            for k in range(n_chunks):
                if _chunk_done(_chunk_path(out_path, k), rows[k]):
                    done[k] = None
            resumed = len(done)
        todo = [k for k in range(n_chunks) if k not in done]
        bar = _Progress(progress, n_chunks, total, resumed, sum(rows[k] for k in done))

        def on_result(k: int, df) -> None:
            if out_path is not None:
                _write_parquet(df, _chunk_path(out_path, k))
                done[k] = None
            else:
                done[k] = df
            bar.update(len(df))

        def started() -> None:  # the rate and ETA count from the first submission
            bar.t0 = time.perf_counter()

        ex.run(prep, todo, on_result, started)
    info = ex.info
    t_computed = time.perf_counter()
    if out_path is not None:
        table = pd.concat([pd.read_parquet(_chunk_path(out_path, k)) for k in range(n_chunks)], ignore_index=True)
    else:
        table = pd.concat([done[k] for k in range(n_chunks)], ignore_index=True)
    summary = summarize(table, prep)
    summary["chunks"] = {"total": n_chunks, "computed": len(todo), "resumed": resumed, "chunk_size": cs}
    n_todo = sum(rows[k] for k in todo)
    summary["timing"] = {"prepare_s": t_prepared - t_cluster, "evaluate_s": t_computed - t_prepared,
                         "scenarios_per_s": (n_todo / info["compute_s"] if todo and info.get("compute_s") else None),
                         **info}
    files: list[Path] = []
    if out_path is not None:
        name = "scenarios.parquet" if fmt == "parquet" else "scenarios.csv"
        target = out_path / name
        if fmt == "parquet":
            _write_parquet(table, target)
        else:
            table.to_csv(target, index=False)
        files.append(target)
        if plots:
            files += write_plots(table, prep, out_path / "plots")
        summary["timing"]["total_s"] = time.perf_counter() - t_start
        summary["files"] = [str(p.relative_to(out_path)) for p in files] + ["summary.json", "spec.json"]
        from mancal.jsonable import to_jsonable

        (out_path / "summary.json").write_text(json.dumps(to_jsonable(summary), indent=1, allow_nan=False) + "\n")
        files.append(out_path / "summary.json")
    else:
        summary["timing"]["total_s"] = time.perf_counter() - t_start
    return SweepResult(table=table, summary=summary, out=out_path, files=files)


