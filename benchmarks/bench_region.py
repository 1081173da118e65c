"""Batched stabilizing-region tracing against a per-ray loop port of the thesis's procedure.

Same rays (thesis grid: -45..180 deg, 0.125 deg steps), same bracket rule (100, x1000 while
stable), same tolerance (1e-6), same run. Prints wall times, eigenvalue tests, the speed-up
of each batched method over the loop, and the largest difference of the boundary distances.

Run: ``python benchmarks/bench_region.py [--step-deg 0.125] [--repeat 3]``.
"""
from __future__ import annotations

import os

# These are small-matrix workloads: OpenBLAS's thread pool only adds overhead (and on a busy
# machine, spin-wait contention of 10x or more), so pin it to one thread unless told otherwise.
# Must happen before NumPy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
import warnings

import numpy as np

from solver.pd2p import pd2p
from solver.region import stabilizing_region, stabilizing_region_loop
from solver.systems import load_system


def _best(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--step-deg", type=float, default=0.125)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    centers = {"academic": (-4.0, -4.5), "prototype": None}
    print(f"{'system':10s} {'method':22s} {'rays':>5s} {'seconds':>9s} {'eig tests':>10s} {'speed-up':>9s} "
          f"{'max |dr| vs loop':>17s}")
    for name, center in centers.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                system = load_system(name)
        except Exception as exc:
            print(f"{name:10s} skipped: cannot load the system ({exc})")
            continue
        if center is None:
            d = pd2p(system)
            center = (d.p, d.d)
        kw = dict(step_deg=args.step_deg)
        # The loop is slow; one run is enough for it to dominate any timing noise.
        t_loop, loop = _best(lambda: stabilizing_region_loop(system, center, **kw), 1)
        print(f"{name:10s} {'per-ray loop (thesis)':22s} {loop.angles_deg.size:5d} {t_loop:9.3f} "
              f"{loop.evaluations:10d} {1.0:9.1f} {'-':>17s}")
        for method in ("bisection", "crossing"):
            t, reg = _best(lambda: stabilizing_region(system, center, method=method, **kw), args.repeat)
            same = (reg.bounded == loop.bounded).all()
            b = loop.bounded & reg.bounded
            dr = np.abs(reg.radii[b] - loop.radii[b]).max() if b.any() else 0.0
            print(f"{name:10s} {'batched ' + method:22s} {reg.angles_deg.size:5d} {t:9.3f} {reg.evaluations:10d} "
                  f"{t_loop / t:9.1f} {dr:17.2e}{'' if same else '  (bounded flags differ!)'}")


if __name__ == "__main__":
    main()
