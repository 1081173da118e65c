"""Batched simulation (mancal.simulation.fast) against the DOP853 reference (method="DOP853"), in the same run.

1. One second of the prototype's nonlinear closed loop (PD2p gain, x0 = 1e-4 e1 scaled to 5e-5):
   mancal.simulate (DOP853, Python right-hand side) against simulate_batch (CVODES on the generated
   CasADi right-hand side). Target: under 0.1 s.
2. 1000 initial states of the time-periodic loop over 0.1 s: simulate_batch (Floquet fundamental
   matrix) against DOP853, whose per-state time is measured on a sample and multiplied out (1000
   DOP853 runs would take minutes). Target: under 5 s.
Each line gives the largest deviation between the two methods relative to the state's range.

Run: python benchmarks/bench_fast_simulation.py [--states 1000] [--sample 10]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from _timing import best_of  # benchmarks/ is the script directory


def _deviation(fast: np.ndarray, ref: np.ndarray) -> float:
    span = np.maximum(np.max(np.abs(ref), axis=0), 1e-30)
    return float(np.max(np.abs(fast - ref) / span))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--sample", type=int, default=10, help="DOP853 runs timed for the LTP baseline")
    args = ap.parse_args()

    import mancal
    from mancal.simulation.fast import output_grid, simulate_batch
    from mancal.simulation.simulate import simulate

    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "pd2p").F
    x0 = 5e-5 * np.eye(proto.n)[0]

    t = output_grid(proto, 1.0)
    t_ref, ref = best_of(lambda: simulate(proto, F, x0, 1.0, model="nonlinear", t_eval=t, terminal=False,
                                                   method="DOP853"), repeat=1)
    simulate_batch(proto, F, x0, 1.0, model="nonlinear", t_eval=t)  # CasADi builds its integrator once
    t_fast, fast = best_of(lambda: simulate_batch(proto, F, x0, 1.0, model="nonlinear", t_eval=t), repeat=3)
    print(f"nonlinear, 1 s, {t.size} samples: DOP853 {t_ref:.3f} s, CVODES {t_fast:.4f} s, "
          f"ratio {t_ref / t_fast:.0f}x, deviation {_deviation(fast.x[:, 0], ref.x):.1e}")

    rng = np.random.default_rng(1)
    X0 = np.zeros((args.states, proto.n))
    X0[:, : proto.n // 2] = 5e-5 * rng.uniform(-1, 1, (args.states, proto.n // 2))
    t = output_grid(proto, 0.1)
    t_batch, batch = best_of(lambda: simulate_batch(proto, F, X0, 0.1, model="ltp", t_eval=t), repeat=3)
    start = time.perf_counter()
    devs = []
    for b in range(args.sample):
        r = simulate(proto, F, X0[b], 0.1, model="ltp", t_eval=t, terminal=False, method="DOP853")
        devs.append(_deviation(batch.x[:, b], r.x))
    per_state = (time.perf_counter() - start) / args.sample
    print(f"ltp, {args.states} initial states over 0.1 s ({t.size} samples): Floquet {t_batch:.3f} s; "
          f"DOP853 {per_state:.3f} s per state (mean of {args.sample}), {per_state * args.states:.0f} s for all, "
          f"ratio {per_state * args.states / t_batch:.0f}x; largest deviation {max(devs):.1e}")


if __name__ == "__main__":
    main()
