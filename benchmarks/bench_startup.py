"""Start-up of the ``mancal`` commands: CPU time and the heavy libraries each one imports.

Each command runs ``--repeat`` times as ``python -X importtime -m mancal.cli.main ...`` in a
fresh interpreter (interleaved with the baselines, so that a change of the machine's load
hits all alike); the table gives the median CPU time (user + system of the child), its ratio
to the baseline ``python -c "import numpy"`` (what every command needs at least) and the
heavy libraries the command imported (numpy, scipy, matplotlib, pandas, scipy.optimize, dask,
casadi, sympy), read from ``-X importtime``. A command should import only what it uses: no
matplotlib without a figure, pandas only for sweeps, and ``--help`` or a usage error (the
parsers alone) none of them.

``--source DIR`` also runs another checkout's ``solver/`` (e.g. an earlier commit extracted
with ``git archive``), interleaved with this one's runs, for a before/after comparison on the
same machine under the same load.

Run: ``python benchmarks/bench_startup.py [--repeat 5] [--source DIR]``.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HEAVY = ("numpy", "scipy", "matplotlib", "pandas", "scipy.optimize", "dask", "casadi", "sympy")

COMMANDS = (
    ("model", "--system", "prototype"),
    ("model", "--system", "prototype", "--json"),
    ("design", "lqr"),
    ("design", "pd2p", "--system", "academic"),
    ("region", "--system", "academic", "--json", "--step-deg", "5"),
    ("analyze", "margins", "--law", "lqr"),
    ("--help",),
    ("design", "--help"),
    ("model", "--no-such-flag"),
)


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(argv: list[str], env: dict) -> tuple[float, set[str]]:
    """CPU seconds of one run and the heavy top-level libraries it imported."""
    before = _child_cpu()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    cpu = _child_cpu() - before
    imported = set()
    for line in proc.stderr.splitlines():
        if line.startswith("import time:"):
            name = line.rsplit("|", 1)[-1].strip()
            if name in HEAVY:
                imported.add(name)
    return cpu, imported


def _environment(source: str | None) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    if source is not None:
        # A folder holding a package "mancal" that points at the other checkout's solver/.
        shim = Path(tempfile.mkdtemp()) / "mancal"
        shim.symlink_to(Path(source).resolve() / "solver")
        env["PYTHONPATH"] = str(shim.parent)
    return env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--source", default=None, help="another checkout whose solver/ to run as well")
    args = ap.parse_args()
    sources = {"this checkout": _environment(None)}
    if args.source is not None:
        sources[args.source] = _environment(args.source)
    py = sys.executable
    runs = {"python -c pass": [py, "-c", "pass"], "python -c 'import numpy'": [py, "-c", "import numpy"]}
    for cmd in COMMANDS:
        runs["mancal " + " ".join(cmd)] = [py, "-X", "importtime", "-m", "mancal.cli.main", *cmd]
    keys = [(src, label) for label in runs for src in sources]
    times: dict = {k: [] for k in keys}
    heavy: dict = {k: set() for k in keys}
    for _ in range(args.repeat):
        for src, label in keys:  # interleaved: a change of load hits every variant alike
            cpu, imported = _run(runs[label], sources[src])
            times[src, label].append(cpu)
            heavy[src, label] |= imported
    print(f"median CPU (user + system) of {args.repeat} interleaved runs; OPENBLAS_NUM_THREADS=1")
    for src in sources:
        base = statistics.median(times[src, "python -c 'import numpy'"])
        print(f"\nsource: {src}")
        print(f"{'command':58s} {'CPU (s)':>8s} {'x numpy':>8s}  heavy imports")
        for label in runs:
            t = statistics.median(times[src, label])
            print(f"{label:58s} {t:8.3f} {t / base:8.2f}  {', '.join(sorted(heavy[src, label])) or '-'}")


if __name__ == "__main__":
    main()
