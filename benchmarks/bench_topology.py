"""Regeneration time of a machine's model package (issue 9, item 6: the 8-pole rotor under 10 s).

Times ``mancal derive --topology NAME --out DIR`` as a user runs it (a fresh process: Python,
NumPy and SymPy start-up, the derivation, the code generation and the writing), best of three,
for the shipped 8-pole rotor machine and the thesis machine; then the in-process split of one run
into loading the machine file, deriving it and generating the text.

    python benchmarks/bench_topology.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)

MACHINES = ("eight_pole_rotor", "thesis")


def _cli(name: str, out: Path) -> None:
    subprocess.run([sys.executable, "-m", "mancal.derive", "--topology", name, "--out", str(out)],
                   cwd=ROOT, check=True, capture_output=True)


def _split(name: str) -> tuple[float, float, float]:
    from mancal.derive.machine import derive_machine
    from mancal.derive.package import model_files
    from mancal.model.machine import load_machine

    t0 = time.perf_counter()
    machine = load_machine(name)
    t1 = time.perf_counter()
    model = derive_machine(machine)
    t2 = time.perf_counter()
    model_files(model, name)
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2


def main() -> None:
    print(f"{'machine':20s} {'mancal derive --topology (wall, best of 3)':>44s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in MACHINES:
            out = Path(tmp) / name
            t, _ = best_of(lambda: _cli(name, out), repeat=3)
            print(f"{name:20s} {t:42.2f} s")
    print()
    print(f"{'in-process, one run':20s} {'load':>8s} {'derive':>8s} {'codegen':>8s}")
    for name in MACHINES:
        load, derive, gen = _split(name)
        print(f"{name:20s} {load:7.2f}s {derive:7.2f}s {gen:7.2f}s")


if __name__ == "__main__":
    main()
