"""The prototype envelope sweep (issue 11 done-when): 10^5 seeded Monte Carlo scenarios on Dask.

Runs the shipped ``prototype-envelope`` spec (supply frequency w/4 .. 2w x gap +-10 % x bias
+-5 %, the nominal PD2p gain; figures: spectral abscissa, x0 cost, current-limit bound) end to
end, as ``mancal sweep`` does, into fresh temporary folders:

1. the default (``scheduler="auto"``: in this process unless a local cluster pays off, which
   needs at least three cores; it prints which it chose and why),
2. a local cluster of one worker process per core (``"local"``),
3. a local cluster of 1 worker and of 2 workers (the ratio is the parallel speed-up, whole
   run and, separately, the evaluation alone without the cluster's start and stop),
4. in this process (``scheduler="synchronous"``, one core, no cluster), the baseline of the
   ratios,

and checks that the tables are identical. Then it times the plain per-scenario loop a user
would write without the batched code: ``load_system("prototype").with_parameters(w=, h=,
I_0=)`` then ``numpy.linalg.eigvals(A + B F)`` (the abscissa alone), and with
``mancal.evaluate_gain`` added (abscissa and cost), on a sample of the same scenarios, and
compares the batched figures with it.

Run: ``python benchmarks/bench_sweep.py [--count 100000] [--loop-sample 300]``.
"""
from __future__ import annotations

import os

# Small-matrix work: OpenBLAS threads only contend for the cores (the workers get the same).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--count", type=int, default=100_000)
    ap.add_argument("--loop-sample", type=int, default=300)
    args = ap.parse_args()

    import pandas as pd

    import mancal
    from mancal.sweep import load_spec, run_sweep
    from mancal.sweep.run import default_workers

    spec = load_spec("prototype-envelope")
    if args.count != spec.count:
        spec = spec.with_options(count=args.count)
    cores = default_workers()
    print(f"prototype-envelope: {spec.n_scenarios} scenarios in {spec.n_chunks} chunks of {spec.chunk_size}; "
          f"{cores} core(s) available; load average {os.getloadavg()[0]:.2f}")
    run_sweep(spec.with_options(count=1000), scheduler="synchronous")  # warm-up: imports, caches
    tables = {}
    rows = []
    runs = (("auto (default)", "auto", None), ("local, 1 per core", "local", None), ("local, 1 worker", "local", 1),
            ("local, 2 workers", "local", 2), ("synchronous (1 core)", "synchronous", None))
    for label, scheduler, workers in runs:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_sweep(spec, Path(d) / "out", scheduler=scheduler, workers=workers)
            wall = time.perf_counter() - t0
            tables[label] = res.table
            rows.append((label, wall, res.summary))
    print(f"{'run':24s} {'workers':>7s} {'wall s':>7s} {'design':>7s} {'start':>6s} {'compute':>8s} {'stop':>6s} "
          f"{'scen/s':>8s}   (seconds; scen/s of the compute phase)")
    for label, wall, s in rows:
        t = s["timing"]
        print(f"{label:24s} {t['workers']:7d} {wall:7.2f} {t['prepare_s']:7.2f} {t.get('cluster_start_s', 0):6.2f} "
              f"{t['compute_s']:8.2f} {t.get('cluster_stop_s', 0):6.2f} {t['scenarios_per_s']:8.0f}")
    one, two, sync = rows[2], rows[3], rows[4]
    print(f"1 worker / 2 workers: wall {one[1] / two[1]:.2f}x, compute phase "
          f"{one[2]['timing']['compute_s'] / two[2]['timing']['compute_s']:.2f}x")
    print(f"auto chose {rows[0][2]['timing']['scheduler']} ({rows[0][2]['timing']['reason']})")
    for label, wall, _ in rows[:4]:
        print(f"{label} / synchronous, wall: {wall / sync[1]:.2f}x")
    ref = tables["synchronous (1 core)"]
    same = all(t.equals(ref) for t in tables.values())
    print(f"tables identical across runs: {same}")
    s = rows[0][2]
    print(f"yield {s['yield']:.6g} ({s['n_yield']}/{s['n_valid']})"
          f"; stable fraction {s['stable_fraction']:.6g} ({s['n_stable']}/{s['n_valid']}); worst abscissa "
          f"{s['worst']['spectral_abscissa']['spectral_abscissa']:.4g} 1/s at scenario "
          f"{s['worst']['spectral_abscissa']['scenario']}; worst cost {s['worst']['cost']['cost']:.4g}; "
          f"worst current bound / I_0 {s['worst']['current_limit']['current_limit']:.4g}")

    # The plain loop on a sample of the same scenarios.
    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "pd2p").F
    x0 = 1e-4 * np.eye(proto.n)[0]
    sample = ref.iloc[np.linspace(0, len(ref) - 1, args.loop_sample).astype(int)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for r in sample.iloc[:3].itertuples():  # warm-up (first calls import and cache)
            mancal.evaluate_gain(proto.with_parameters(w=r.w, h=r.h, I_0=r.I_0), F, x0=x0)
        t0 = time.perf_counter()
        alpha = [np.linalg.eigvals((s := proto.with_parameters(w=r.w, h=r.h, I_0=r.I_0)).A + s.B @ F).real.max()
                 for r in sample.itertuples()]
        t_eig = (time.perf_counter() - t0) / len(sample)
        t0 = time.perf_counter()
        cost = [mancal.evaluate_gain(proto.with_parameters(w=r.w, h=r.h, I_0=r.I_0), F, x0=x0).cost_x0
                for r in sample.itertuples()]
        t_cost = (time.perf_counter() - t0) / len(sample)
    da = np.max(np.abs(np.asarray(alpha) - sample["spectral_abscissa"].to_numpy()) / np.abs(alpha))
    dc = np.max(np.abs(np.asarray(cost) / sample["cost"].to_numpy() - 1))
    batched = rows[0][1] / spec.n_scenarios
    single = sync[2]["timing"]["compute_s"] / spec.n_scenarios
    print(f"plain loop over {len(sample)} scenarios: load_system+with_parameters+eig {1e3 * t_eig:.3f} ms/scenario "
          f"({t_eig * spec.n_scenarios:.0f} s for {spec.n_scenarios}); with evaluate_gain (cost) "
          f"{1e3 * t_cost:.3f} ms/scenario")
    print(f"batched, all three figures: {1e6 * single:.1f} us/scenario on one core (synchronous compute), "
          f"{1e6 * batched:.1f} us/scenario whole default run; eig-only loop / batched one core "
          f"{t_eig / single:.0f}x")
    print(f"batched vs loop: max relative difference abscissa {da:.2e}, cost {dc:.2e}")
    _ = pd  # the tables are pandas DataFrames


if __name__ == "__main__":
    main()
