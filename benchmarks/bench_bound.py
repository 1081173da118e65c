"""Solve times and values of the constrained optimal bound on the three models of the prototype.

From the thesis's ``x0 = 1e-4 e1`` with the default limits (``|u_i| <= I_0 = 1.17 A``, radial
displacement at the bearings ``<= 0.8 h``) and, on the LTI model, also with ``I_max = 0.5 A``
(active). For each: the wall time of :func:`mancal.analysis.bound.optimal_bound` (best of
``--repeat``, and its CPU time, which a loaded machine inflates less; it includes building the
NLP, the periodic Riccati solution and the dual bound),
IPOPT's own time and iterations, the bound, the discrete optimum and their relative gap, and
the largest input. With ``--designs``, each state-feedback design's cost on the same model as
a ratio to the bound (:func:`mancal.analysis.bound.compare_designs`).

Run: ``python benchmarks/bench_bound.py [--intervals 120] [--repeat 3] [--designs]``.
"""
from __future__ import annotations

import os

# Small dense linear algebra: OpenBLAS threads only add contention.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import math  # noqa: E402

import numpy as np  # noqa: E402

from _timing import best_of  # noqa: E402
from mancal.analysis.bound import compare_designs, optimal_bound  # noqa: E402
from mancal.model.systems import load_system  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--intervals", type=int, default=120)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--designs", action="store_true")
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = load_system("prototype")
    x0 = 1e-4 * np.eye(system.n)[0]
    cases = [("lti", None), ("lti", 0.5), ("ltp", None), ("nonlinear", None)]
    print(f"prototype, x0 = 1e-4 e1, N = {args.intervals} intervals, best of {args.repeat} "
          f"(OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')})")
    print(f"{'model':10s} {'I_max':>6s} {'wall s':>8s} {'cpu s':>7s} {'ipopt s':>8s} {'iter':>5s} {'bound':>12s} "
          f"{'discrete':>12s} {'gap':>9s} {'max|u|':>7s} {'certified':>9s}")
    for model, i_max in cases:
        repeat = 1 if model == "nonlinear" else args.repeat
        cpu = [math.inf]

        def solve():
            t0 = time.process_time()
            out = optimal_bound(system, x0, model, I_max=i_max, intervals=args.intervals)
            cpu[0] = min(cpu[0], time.process_time() - t0)
            return out

        wall, b = best_of(solve, repeat=repeat)
        gap = (b.discrete_cost - b.cost) / b.cost
        print(f"{model:10s} {b.I_max:6.3g} {wall:8.3f} {cpu[0]:7.3f} {b.solver['time_s']:8.3f} "
              f"{b.solver['iterations']:5d} {b.cost:12.6e} {b.discrete_cost:12.6e} {gap:9.2e} "
              f"{np.max(b.max_abs_input):7.4f} {str(b.certified):>9s}")
        if args.designs:
            for r in compare_designs(system, b):
                adm = "admissible" if r["admissible"] else "violates the limits"
                mu = "-" if r["max_abs_input"] is None else f"{max(r['max_abs_input']):.3g} A"
                print(f"    {r['law']:5s} cost {r['cost']:.6e}  ratio {r['ratio']:.4f}  max|u| {mu}  {adm}")


if __name__ == "__main__":
    main()
