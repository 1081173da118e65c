"""Software in the loop on the time-periodic (LTP) plant (``python benchmarks/bench_ltp_in_the_loop.py
[--t-end 1.0]``): the whole run of :func:`mancal.embedded.in_the_loop.simulate_in_the_loop` with
the transitions of one ripple cycle from the shared table, against the Magnus transitions of every
output interval of the run (what a run computed before reusing the cycle), in the same process.
Needs a C compiler; prints one line per timing and their ratio."""
from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace

import numpy as np

from mancal.embedded import compile_controller, embedded_plan, find_c_compiler
from mancal.embedded.in_the_loop import simulate_in_the_loop
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization
from mancal.loop.periodic import periodic_transitions, time_varying_input
from mancal.simulation.fast_realistic import FastRealisticLoop


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=1.0)
    args = ap.parse_args()
    if not find_c_compiler():
        print("no C compiler: nothing to measure")
        return
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    x0 = np.zeros(8)
    x0[0] = 1e-4
    with tempfile.TemporaryDirectory() as folder:
        code = compile_controller(embedded_plan(ctl), folder)
        t = time.perf_counter()
        simulate_in_the_loop("prototype", ctl, code, x0, args.t_end, model="ltp")
        t_run = time.perf_counter() - t
    lp = FastRealisticLoop("prototype", ctl, model="ltp", compiled=False)
    k_total, sub = int(round(args.t_end / lp.Ts)), lp.substeps
    t = time.perf_counter()
    periodic_transitions(replace(lp.plant, B=lp.Br), time_varying_input(lp.system), lp.Ts / sub, k_total * sub,
                         substeps=lp.magnus_steps)
    t_all = time.perf_counter() - t
    print(f"in the loop, LTP, {args.t_end:g} s ({k_total} samples): whole run {t_run:.2f} s")
    print(f"the transitions of every interval alone ({k_total * sub}): {t_all:.2f} s "
          f"({t_all / t_run:.1f} times the whole run)")


if __name__ == "__main__":
    main()
