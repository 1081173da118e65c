"""Sweeps on real Dask processes (127.0.0.1 only): a lost worker, a replaced worker, Ctrl-C.

Each test starts its scheduler and workers as separate processes and stops them; the sweep is
the Floquet envelope in chunks of 100 (about 0.1 s each on a worker), so that a worker can be
killed while chunks are still to do.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest

import mancal
from mancal.sweep import load_spec, prepare_sweep, run_sweep

pytestmark = pytest.mark.slow  # real scheduler and worker processes: tens of seconds

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def prep():
    return prepare_sweep(load_spec("prototype-envelope-floquet").with_options(count=1000, chunk_size=100))


@pytest.fixture(scope="module")
def reference(prep):
    return run_sweep(prep, scheduler="synchronous").table


def _stop(procs):
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=2)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class Cluster:
    """A scheduler process and worker processes started on demand."""

    def __init__(self, folder: Path):
        self.procs: list[subprocess.Popen] = []
        sched_file = folder / "scheduler.json"
        self.procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.exists(), "the dask scheduler did not start"
        time.sleep(0.3)  # the file is written whole, then the scheduler serves
        self.address = json.loads(sched_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")

    def worker(self, nanny: bool) -> subprocess.Popen:
        from distributed import Client

        p = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nthreads", "1",
                              "--no-dashboard", "--host", "127.0.0.1"] + ([] if nanny else ["--no-nanny"]),
                             env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.procs.append(p)
        with Client(self.address, timeout=30) as c:
            c.wait_for_workers(sum(q.poll() is None for q in self.procs[1:]), timeout=30)
        return p


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        _stop(c.procs)


class KillOnFirstChunk:
    """A progress stream that kills a process when the first chunk is reported done."""

    def __init__(self, kill):
        self.kill, self.fired = kill, False

    def write(self, text: str) -> None:
        if not self.fired and "chunks" in text:
            self.fired = True
            self.kill()

    def flush(self) -> None:
        pass


def test_losing_the_only_worker_is_a_resource_error_and_a_rerun_resumes(prep, reference, cluster, tmp_path,
                                                                         monkeypatch):
    import mancal.sweep.execute as ex

    monkeypatch.setattr(ex, "NO_WORKER_S", 3.0)  # how long a sweep waits for a worker to come back
    worker = cluster.worker(nanny=False)
    out = tmp_path / "o"
    bar = KillOnFirstChunk(worker.kill)
    with pytest.raises(mancal.ResourceError, match="no worker for 3 s .* are kept: start workers and rerun"):
        run_sweep(prep, out, scheduler=cluster.address, progress=bar, plots=False)
    assert bar.fired
    kept = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    assert 1 <= len(kept) < 10 and not (out / "scenarios.parquet").exists()
    cluster.worker(nanny=False)
    res = run_sweep(prep, out, scheduler=cluster.address, plots=False)
    assert res.summary["chunks"]["resumed"] == len(kept) and res.summary["chunks"]["rejected"] == []
    pd.testing.assert_frame_equal(res.table, reference)


def test_a_killed_worker_is_replaced_and_its_chunk_rescheduled(prep, reference, cluster, tmp_path):
    nanny = cluster.worker(nanny=True)

    def kill_worker_process():
        for child in psutil.Process(nanny.pid).children(recursive=True):
            child.kill()

    bar = KillOnFirstChunk(kill_worker_process)
    res = run_sweep(prep, tmp_path / "o", scheduler=cluster.address, progress=bar, plots=False)
    assert bar.fired and res.summary["chunks"]["computed"] == 10
    pd.testing.assert_frame_equal(res.table, reference)


@pytest.mark.parametrize("second", [False, True], ids=["once", "twice"])
def test_ctrl_c_on_a_local_cluster_exits_130_with_one_line(tmp_path, second):
    out = tmp_path / "o"
    cmd = [sys.executable, "-c", "import sys; from mancal.cli.main import main; sys.exit(main())", "sweep", "--spec",
           "prototype-envelope-floquet", "--count", "3000", "--chunk-size", "100", "--out", str(out),
           "--scheduler", "local", "--workers", "1", "--no-plots", "--quiet"]
    # A process group of its own: the signal goes to the whole group, as a terminal's Ctrl-C does.
    # The child's SIGINT as a terminal's job has it (the default action): a test run started as
    # a background job of a non-interactive shell inherits SIGINT ignored, and a Python started
    # so never raises KeyboardInterrupt.
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("chunks/*.parquet"))) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children  # the local cluster's processes
        os.killpg(proc.pid, signal.SIGINT)
        if second:
            time.sleep(0.2)  # while the cluster stops
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130
    kept = len(list(out.glob("chunks/*.parquet")))
    assert stderr.splitlines() == [f"mancal sweep: interrupted; {kept} chunk file(s) are kept in {out}/chunks: "
                                   "rerun the same command to resume"], stderr
    assert stdout == ""
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [p.pid for p in alive]


def test_workers_beyond_the_cores_start_one_per_core_and_leave_nothing(tmp_path, capsys):
    from mancal.cli.main import main
    from mancal.sweep.execute import default_workers

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    out = tmp_path / "o"
    assert main(["sweep", "--spec", "prototype-envelope", "--count", "600", "--chunk-size", "200", "--out", str(out),
                 "--scheduler", "local", "--workers", "64", "--no-plots", "--json"]) == 0
    cap = capsys.readouterr()
    cores = default_workers()
    warned = [s for s in cap.err.splitlines() if "--workers 64" in s]
    assert len(warned) == 1 and f"gives this process {cores} core(s)" in warned[0]
    timing = json.loads(cap.out)["timing"]
    assert timing["scheduler"] == "local" and timing["workers"] == min(cores, 3)
    # multiprocessing's resource tracker serves this (test) process for its lifetime and ends with it;
    # every process of the cluster must be gone.
    left = [p for p in psutil.Process().children(recursive=True)
            if p.pid not in before and "multiprocessing.resource_tracker" not in " ".join(p.cmdline())]
    gone, alive = psutil.wait_procs(left, timeout=10)
    assert not alive, [p.cmdline() for p in alive]
