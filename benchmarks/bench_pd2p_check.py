"""The global grid check of a two-parameter design: Routh-Hurwitz screen against every point decomposed.

For the PD2p structure of each system the check evaluates the cost on a 121x121 grid of the
parameter box (:func:`mancal.nlp.certificate.grid_costs`). The baseline decomposes every grid
point (``screen=False``); the screened evaluation first drops the points whose interpolated
characteristic polynomial fails the Routh-Hurwitz test. Runs are interleaved and the medians
compared in the same process; the table also gives the whole design (``mancal.design``) with
and without the check, and checks that both evaluations give the same grid: the same
stabilizing points and the same costs (to 1e-12 relative, far below the 1e-9 the check
compares minima at).

Run: ``python benchmarks/bench_pd2p_check.py [--repeat 5]``.
"""
from __future__ import annotations

import os

# Small-matrix workload: pin OpenBLAS to one thread before NumPy loads (see bench_region.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time

import numpy as np

import mancal
from mancal.laws.structure import resolve_structure
from mancal.nlp.certificate import grid_costs
from mancal.nlp.lqcost import scale_problem
from mancal.laws.structured import DEFAULT_GRID as GRID, criterion_weight


def _median_times(fns: dict, repeat: int) -> dict:
    times: dict = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():  # interleaved: a change of load hits every variant alike
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, median of {args.repeat} interleaved runs")
    print(f"{'system':10s} {'all points (ms)':>16s} {'screened (ms)':>14s} {'speed-up':>9s} {'stable':>7s} "
          f"{'same grid':>9s} {'design (ms)':>12s} {'no check (ms)':>14s}")
    for name in ("academic", "prototype"):
        system = mancal.load_system(name)
        A, B, Q, R = system.A, system.B, system.Q, system.R
        n, m = B.shape
        st = resolve_structure("pd2p", m, n)
        d = mancal.design(system, "pd2p", global_check_grid=0)
        problem, scaling = scale_problem(A, B, Q, R, criterion_weight("trace", n, None, None), st.basis, st.offset)
        th = scaling.to_scaled(d.theta)
        rho = 4.0 * max(float(np.max(np.abs(th))), 1.0)  # the check's first box
        axis = np.linspace(-rho, rho, GRID)
        T1, T2 = np.meshgrid(axis, axis, indexing="ij")
        pts = np.column_stack([T1.ravel(), T2.ravel()])
        full = grid_costs(problem, pts, screen=False)
        fast = grid_costs(problem, pts)
        same_mask = np.array_equal(np.isfinite(full), np.isfinite(fast))
        fin = np.isfinite(full)
        same = same_mask and bool(np.all(np.abs(fast[fin] - full[fin]) <= 1e-12 * np.abs(full[fin])))
        t = _median_times({
            "full": lambda: grid_costs(problem, pts, screen=False),
            "fast": lambda: grid_costs(problem, pts),
            "design": lambda: mancal.design(system, "pd2p"),
            "nocheck": lambda: mancal.design(system, "pd2p", global_check_grid=0),
        }, args.repeat)
        print(f"{name:10s} {1e3 * t['full']:16.1f} {1e3 * t['fast']:14.1f} {t['full'] / t['fast']:8.2f}x "
              f"{fin.mean():7.3f} {'yes' if same else 'NO':>9s} {1e3 * t['design']:12.1f} {1e3 * t['nocheck']:14.1f}")


if __name__ == "__main__":
    main()
