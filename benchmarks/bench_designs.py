"""Time each classical design on both shipped systems.

Run: ``python benchmarks/bench_designs.py [--repeat N]``. Prints one row per (system, design):
best wall time over N runs, iterations, and whether the design succeeded.
"""
from __future__ import annotations

import os

# These are small-matrix workloads: OpenBLAS's thread pool only adds overhead (and on a busy
# machine, spin-wait contention of 10x or more), so pin it to one thread unless told otherwise.
# Must happen before NumPy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import warnings

import numpy as np

from mancal.laws.lqr import lqr
from mancal.laws.lqrd import lqrd
from mancal.laws.pd2p import pd2p
from mancal.model.systems import load_system

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)

X0 = {"academic": 1e-4 * np.array([1.0, 1.0, 0.0, 0.0]),
      "prototype": 1e-4 * np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"{'system':10s} {'design':28s} {'best ms':>9s} {'iters':>6s} {'ok':>4s}  tr(P)/n")
    for name in ("academic", "prototype"):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                system = load_system(name)
        except Exception as exc:  # the generated prototype model may not be built yet
            print(f"{name:10s} skipped: cannot load the system ({exc})")
            continue
        x0 = X0[name]
        cases = [("lqr (Riccati)", lambda: lqr(system)),
                 ("lqrd (fixed point, default tol)", lambda: lqrd(system, x0)),
                 ("pd2p (fixed point from F_c)", lambda: pd2p(system))]
        if name == "academic":
            cases.insert(2, ("lqrd (thesis tol 1.3457e-6)", lambda: lqrd(system, x0, tol=1.3457e-6)))
            cases.append(("pd2p (thesis tol 1e-11)", lambda: pd2p(system, tol=1e-11)))
        for label, fn in cases:
            t, d = best_of(fn, args.repeat)
            print(f"{name:10s} {label:28s} {1e3 * t:9.2f} {d.iterations:6d} {str(d.ok):>4s}  {d.cost_trace:.6g}")


if __name__ == "__main__":
    main()
