"""Batched stabilizing-region tracing against a per-ray loop port of the thesis's procedure.

Same rays (thesis grid: -45..180 deg, 0.125 deg steps), same bracket rule (100, x1000 while
stable), same tolerance (1e-6), same run. Each method is timed ``--repeat`` times, the runs of
the loop and of the batched methods interleaved so that a change in the machine's load hits
all of them alike; the table gives the median wall time of each, the eigenvalue tests (and
the polynomial Hurwitz tests of ``"crossing"``), the rays that needed the eigenvalue
fallback, the speed-up over the loop (ratio of the medians) and the largest difference of the
boundary distances from the loop's, which must stay below the tolerance.

Run: ``python benchmarks/bench_region.py [--step-deg 0.125] [--repeat 3]``.
"""
from __future__ import annotations

import os

# These are small-matrix workloads: OpenBLAS's thread pool only adds overhead (and on a busy
# machine, spin-wait contention of 10x or more), so pin it to one thread unless told otherwise.
# Must happen before NumPy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time
import warnings

import numpy as np

from mancal.laws.pd2p import pd2p
from mancal.analysis.region import stabilizing_region, stabilizing_region_loop
from mancal.model.systems import load_system

METHODS = ("loop", "bisection", "crossing")


def _run(method: str, system, center, step_deg: float):
    if method == "loop":
        return stabilizing_region_loop(system, center, step_deg=step_deg)
    return stabilizing_region(system, center, method=method, step_deg=step_deg)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--step-deg", type=float, default=0.125)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"median of {args.repeat} interleaved runs")
    centers = {"academic": (-4.0, -4.5), "prototype": None}
    print(f"{'system':10s} {'method':22s} {'rays':>5s} {'seconds':>9s} {'eig tests':>10s} {'poly tests':>10s} "
          f"{'fallback':>8s} {'speed-up':>9s} {'max |dr| vs loop':>17s}")
    for name, center in centers.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                system = load_system(name)
        except (ImportError, OSError, ValueError) as exc:  # e.g. no generated model yet
            print(f"{name:10s} skipped: cannot load the system ({exc})")
            continue
        if center is None:
            d = pd2p(system)
            center = (d.p, d.d)
        times: dict[str, list[float]] = {m: [] for m in METHODS}
        result = {}
        for _ in range(args.repeat):
            for method in METHODS:
                t = time.perf_counter()
                result[method] = _run(method, system, center, args.step_deg)
                times[method].append(time.perf_counter() - t)
        t_loop = statistics.median(times["loop"])
        loop = result["loop"]
        for method in METHODS:
            reg, t = result[method], statistics.median(times[method])
            if method == "loop":
                label, dr, note = "per-ray loop (thesis)", "-", ""
            else:
                label = "batched " + method
                b = loop.bounded & reg.bounded
                dr = f"{np.abs(reg.radii[b] - loop.radii[b]).max() if b.any() else 0.0:.2e}"
                note = "" if (reg.bounded == loop.bounded).all() else "  (bounded flags differ!)"
            print(f"{name:10s} {label:22s} {reg.angles_deg.size:5d} {t:9.4f} {reg.evaluations:10d} "
                  f"{reg.polynomial_tests:10d} {reg.fallback_rays:8d} {t_loop / t:9.1f} {dr:>17s}{note}")


if __name__ == "__main__":
    main()
