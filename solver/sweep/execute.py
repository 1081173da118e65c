"""Where a sweep's chunks run: this process, a local Dask cluster, or a running Dask scheduler.

Choosing
--------
``scheduler="auto"`` (the default) runs in this process unless a local cluster pays off: it
needs at least :data:`MIN_CLUSTER_WORKERS` cores (with two, one worker per core was measured
2.2x *slower* than this process on 10^5 envelope scenarios: the workers and the client share
the cores) and an estimated in-process time whose parallel saving exceeds twice the cluster's
start (:data:`CLUSTER_START_S`). ``"local"`` always starts a :class:`distributed.LocalCluster`:
single-threaded worker processes on ``127.0.0.1``, no dashboard, one BLAS thread each, at most
one per core and per chunk to do (more is refused with a warning: they only contend, and each
holds semaphores and memory). ``"synchronous"`` is this process; an address
(``"tcp://host:8786"``) uses a running scheduler. :attr:`Executor.info` says which ran and why.

Failures
--------
A task that raises is retried (:data:`RETRIES`); a worker that dies is replaced by its nanny and
its task rescheduled up to :data:`ALLOWED_FAILURES` times (local cluster). A chunk that cannot
be computed -- its worker died too often, the scheduler cancelled it, or no worker is left for
:data:`NO_WORKER_S` seconds -- stops the sweep with a :class:`~mancal.errors.ResourceError`; the
chunks already handed to the callback (written) are kept, so a rerun resumes. The local cluster
is always stopped, also on errors and Ctrl-C; a second Ctrl-C during the stop is deferred until
the workers are gone, so that no process is left behind.

Examples
--------
>>> mode, n, why = choose_execution("auto", None, todo_chunks=1, todo_scenarios=100, floquet=False)
>>> mode, n
('synchronous', 1)
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
import warnings
from concurrent.futures import CancelledError
from typing import Any, Callable, Sequence

from mancal.errors import ArgumentError, MancalWarning, ResourceError
# The modules a chunk needs, loaded with this one on a worker that unpickles warm_up.
from mancal.sweep import figures, scenarios  # noqa: F401

__all__ = ["WORKER_ENV", "MIN_CLUSTER_WORKERS", "CLUSTER_START_S", "RETRIES", "ALLOWED_FAILURES", "NO_WORKER_S",
           "default_workers", "choose_execution", "Executor"]

#: Environment of the local cluster's workers: one BLAS thread each (the work is many small
#: matrices; threads only contend for the cores).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Fewest workers for which ``auto`` starts a local cluster (see the module docstring).
MIN_CLUSTER_WORKERS = 3
#: Start plus stop of a local cluster with its imports (s; measured 2-3 s on a 2-core machine).
CLUSTER_START_S = 3.0
#: In-process cost per scenario (s) used by ``auto``'s estimate: the batched figures (22 us
#: measured by bench_sweep.py, rounded up) and the Floquet figure (0.5-3 ms, the lower end).
SCENARIO_S = 2.5e-5
FLOQUET_S = 5e-4
#: Reruns of a chunk task that raised (``Client.submit(retries=...)``).
RETRIES = 2
#: Deaths of a worker running a chunk before the local scheduler gives the chunk up.
ALLOWED_FAILURES = 3
#: Seconds without any worker after which a sweep on a cluster stops.
NO_WORKER_S = 20.0


def default_workers() -> int:
    """Cores this process may use (the most workers a local cluster gets).

    Returns
    -------
    int
        The number of CPU cores this process may run on (its affinity; the machine's count
        where affinity is not available), at least 1.

    Examples
    --------
    >>> default_workers() >= 1
    True
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def choose_execution(scheduler: str, workers: int | None, *, todo_chunks: int, todo_scenarios: int,
                     floquet: bool, flag: str = "workers") -> tuple[str, int, str]:
    """Decide where the chunks run.

    Parameters
    ----------
    scheduler : str
        ``"auto"``, ``"local"``, ``"synchronous"`` or a scheduler's address.
    workers : int or None
        Workers asked for (local cluster); ``None``: one per core.
    todo_chunks, todo_scenarios : int
        The work left (after a resume).
    floquet : bool
        Whether the sweep computes the (expensive) Floquet figure.
    flag : str
        How a warning names ``workers``.

    Returns
    -------
    mode : str
        ``"synchronous"``, ``"local"`` or the address.
    n : int
        Workers of a local cluster (1 in this process; for an address, the workers asked for or 0).
    reason : str
        Why, in a few words (printed with the timing).

    Warns
    -----
    MancalWarning
        ``workers`` exceeds the cores (the cluster gets one worker per core).

    Examples
    --------
    >>> choose_execution("synchronous", None, todo_chunks=20, todo_scenarios=10**5, floquet=False)[0]
    'synchronous'
    """
    cores = default_workers()
    if scheduler == "synchronous":
        return "synchronous", 1, "asked for"
    if scheduler not in ("auto", "local"):
        return scheduler, 0, "a running scheduler"
    n = cores if workers is None else int(workers)
    if n > cores:
        warnings.warn(f"{flag} {n}: this machine gives this process {cores} core(s); more workers than cores "
                      f"only contend: using {cores}", MancalWarning, stacklevel=2)
        n = cores
    n = max(1, min(n, todo_chunks))
    if scheduler == "local":
        return "local", n, f"asked for; {n} worker(s) for {cores} core(s) and {todo_chunks} chunk(s) to do"
    if n < MIN_CLUSTER_WORKERS:
        return "synchronous", 1, (f"in this process: {n} worker(s) would be possible ({cores} core(s), "
                                  f"{todo_chunks} chunk(s) to do); a cluster needs {MIN_CLUSTER_WORKERS} to pay off")
    serial = todo_scenarios * (SCENARIO_S + (FLOQUET_S if floquet else 0.0))
    if serial * (1.0 - 1.0 / n) <= 2.0 * CLUSTER_START_S:
        return "synchronous", 1, (f"in this process: about {serial:.1f} s of work, too little for a cluster "
                                  f"(start {CLUSTER_START_S:.0f} s)")
    return "local", n, f"a local cluster of {n} worker(s) ({cores} cores, about {serial:.0f} s of work)"


def warm_up() -> None:
    """Import what a chunk needs, on a worker, while the client still designs the gain.

    A worker that runs this function imports this module first, and with it the chunk's
    modules imported at its top (:mod:`mancal.sweep.figures`, :mod:`mancal.sweep.scenarios`:
    the generated model and the Lyapunov solver); pandas, which this process imports only
    for a table, is imported here.
    """
    import pandas  # noqa: F401


def ignore_interrupt() -> None:
    """On a local cluster's worker: leave Ctrl-C to the command (the terminal signals the whole
    process group); the command stops the workers itself, without their tracebacks."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class Executor:
    """Runs chunks where :func:`choose_execution` decided; a context manager.

    Parameters
    ----------
    mode : str
        ``"synchronous"``, ``"local"`` or a scheduler's address.
    workers : int
        Workers of a local cluster.
    flag : str
        How messages name the scheduler (``"--scheduler"``).
    where : str
        What the caller keeps of finished chunks, for messages (``"the chunks written to DIR"``).

    Attributes
    ----------
    info : dict
        ``scheduler``, ``workers``, ``cluster_start_s``, ``cluster_stop_s``, ``compute_s``.
    """

    def __init__(self, mode: str, workers: int, flag: str = "scheduler", where: str = "the chunks done"):
        self.mode, self.workers, self.flag, self.where = mode, workers, flag, where
        self.cluster: Any = None
        self.client: Any = None
        self.info: dict[str, Any] = {"scheduler": mode, "workers": 1}
        self._warm: list[Any] = []
        self._quiet = contextlib.ExitStack()

    def __enter__(self) -> "Executor":
        if self.mode == "synchronous":
            return self
        t0 = time.perf_counter()
        import dask
        from distributed import Client, LocalCluster
        from distributed.utils import silence_logging_cmgr

        # Dask's own log lines (unresponsive event loops, closing comms, lost workers) stay out of
        # the command's output while the cluster is in use: what matters is reported as errors.
        self._quiet.enter_context(silence_logging_cmgr(logging.CRITICAL))
        try:
            if self.mode == "local":
                with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
                    self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                                host="127.0.0.1", dashboard_address=None, scheduler_port=0,
                                                env=dict(WORKER_ENV), silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster)
                self.client.run(ignore_interrupt)  # on each worker's event loop (its main thread)
                self.info.update(workers=self.workers)
            else:
                try:
                    self.client = Client(self.mode, timeout=10)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise ArgumentError(f"{self.flag} {self.mode}: cannot connect to a Dask scheduler there "
                                        f"({type(exc).__name__}: {exc})") from None
                self.info.update(workers=len(self.client.scheduler_info().get("workers", {})))
            # One warm-up task per worker (kept referenced so that it is not cancelled).
            self._warm = [self.client.submit(warm_up, pure=False, workers=[w], allow_other_workers=False)
                          for w in self.client.scheduler_info().get("workers", {})]
        except BaseException:
            self.close()
            raise
        self.info["cluster_start_s"] = time.perf_counter() - t0
        return self

    def close(self, interrupted: bool = False) -> None:
        """Stop the local cluster (or leave the running scheduler); Ctrl-C meanwhile is deferred.

        After an interrupt (``interrupted``, or a Ctrl-C deferred here) the run is ending: a
        further Ctrl-C is then ignored rather than let kill the process while it reports what
        it kept (the previous handler is not restored)."""
        if self.client is None and self.cluster is None:
            self._quiet.close()
            return
        t1 = time.perf_counter()
        deferred: list[int] = []
        old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.signal(signal.SIGINT, lambda *_: deferred.append(1))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Dask's notes about the futures cancelled by the stop
                if self.client is not None:
                    self.client.close()
                if self.cluster is not None:
                    self.cluster.close()
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, signal.SIG_IGN if (interrupted or deferred) else old)
            self.info["cluster_stop_s"] = time.perf_counter() - t1
            self.client = self.cluster = None
            self._warm = []
            self._quiet.close()
        if deferred:
            raise KeyboardInterrupt

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(interrupted=exc_type is not None and issubclass(exc_type, KeyboardInterrupt))

    def run(self, evaluate: Callable[[Any, int], Any], prep: Any, todo: Sequence[int],
            on_result: Callable[[int, Any], None], started: Callable[[], None] = lambda: None) -> None:
        """Evaluate ``evaluate(prep, k)`` for each ``k`` in ``todo``; hand each result to ``on_result`` as it arrives.

        Raises
        ------
        ResourceError
            A chunk was lost (worker deaths, cancellation, no worker left); the results handed
            over so far stand.
        ArgumentError
            A worker of a running cluster cannot import what a chunk needs.
        """
        t0 = time.perf_counter()
        if self.client is None:
            started()
            for k in todo:
                on_result(k, evaluate(prep, k))
        elif todo:
            self._run_cluster(evaluate, prep, list(todo), on_result, started)
        self.info["compute_s"] = time.perf_counter() - t0

    def _run_cluster(self, evaluate: Callable[[Any, int], Any], prep: Any, todo: list[int],
                     on_result: Callable[[int, Any], None], started: Callable[[], None]) -> None:
        from distributed import wait
        from distributed.client import FuturesCancelledError

        started()
        # The prepared sweep (a few kB) travels in each task rather than scattered once: scattered
        # data dies with its worker, a task's arguments stay with the scheduler, so a replacement
        # worker can compute any chunk.
        futures = {self.client.submit(evaluate, prep, k, pure=False, retries=RETRIES): k for k in todo}
        pending = set(futures)
        idle_since: float | None = None
        try:
            while pending:
                try:
                    done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                except (FuturesCancelledError, CancelledError) as exc:
                    raise ResourceError(f"{self.flag} {self.mode}: the Dask cluster cancelled {len(pending)} chunk(s) "
                                        f"({type(exc).__name__}: a lost worker or scheduler); {self.where} are "
                                        "kept: rerun the same command to resume") from None
                for fut in done:
                    on_result(futures[fut], self._result(fut, futures[fut]))
                    fut.release()
                if done:
                    idle_since = None
                    continue
                if self.client.scheduler_info().get("workers"):
                    idle_since = None
                elif idle_since is None:
                    idle_since = time.monotonic()
                elif time.monotonic() - idle_since > NO_WORKER_S:
                    raise ResourceError(f"{self.flag} {self.mode}: the Dask cluster has had no worker for "
                                        f"{NO_WORKER_S:.0f} s ({len(pending)} chunk(s) left); {self.where} are kept: "
                                        "start workers and rerun the same command to resume")
        finally:
            if pending:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    self.client.cancel(list(pending))

    def _result(self, fut: Any, k: int) -> Any:
        """A finished future's table, or the error that says why chunk ``k`` has none."""
        import pandas as pd
        from distributed import KilledWorker

        status = fut.status
        if status == "finished":
            df = fut.result()
            if isinstance(df, pd.DataFrame):
                return df
            why = f"returned a {type(df).__name__}, not a table"
        elif status == "error":
            exc = fut.exception()
            if isinstance(exc, KilledWorker):
                why = f"its worker died {ALLOWED_FAILURES} time(s) while computing it (Dask KilledWorker)"
            elif isinstance(exc, ImportError):  # a worker of a running cluster without mancal (or its version)
                raise ArgumentError(f"{self.flag} {self.mode}: a worker cannot import what a chunk needs ({exc}); "
                                    "every worker needs the same mancal installed") from None
            else:
                raise exc
        else:  # cancelled or lost: the scheduler or the workers went away
            why = f"the Dask cluster {status} it (a lost worker or scheduler)"
        raise ResourceError(f"{self.flag} {self.mode}: chunk {k} could not be computed: {why}; {self.where} are kept "
                            "(rerun the same command to resume)")
