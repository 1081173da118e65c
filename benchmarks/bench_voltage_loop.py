"""Simulation cost of the voltage-driven realistic loop against the current-source loop, same process.

The thesis's PD2p from the positions (pd2p(4, 4, tau=1e-4), theta = [-11155.7, -21.733]) on the
prototype, settled controller, x0 = 1e-4 e1, default loop (sensor 10 kHz, Ts = 0.1 ms, one sample
of delay). Baseline: the first-order current amplifier of 1.5 kHz. Against it, the voltage
amplifier (L = 50 mH, R = 2 Ohm, default PI gains for 1.5 kHz, back-EMF 20 V s/m) without a bus
limit (LTI, LTP: the same exact transitions, a larger state) and with a 100 V bus (nonlinear
model: the coil currents and integrators in the DOP853 steps, the clip active at the start).
Each line: best wall time of the baseline and of the voltage loop and their ratio, plus the
preparation (transitions / compilation) timed apart.

Run: python benchmarks/bench_voltage_loop.py [--t-end 0.1] [--states 200] [--repeat 3]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import best_of  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=0.1, help="horizon (s)")
    ap.add_argument("--states", type=int, default=200, help="initial states of the LTP batch")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization
    from mancal.loop.elements import VoltageAmplifierSpec
    from mancal.simulation.fast_realistic import FastRealisticLoop

    base = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    amp = VoltageAmplifierSpec(inductance=0.05, resistance=2.0, back_emf=20.0)
    x0 = 1e-4 * np.eye(8)[0]
    rng = np.random.default_rng(0)
    batch = np.zeros((args.states, 8))
    batch[:, :4] = rng.uniform(-1e-4, 1e-4, (args.states, 4))
    cache = tempfile.mkdtemp(prefix="bench-voltage-")
    cases = [("lti", None, x0), ("ltp", None, batch), ("nonlinear", 100.0, x0)]
    print(f"prototype, PD2p, horizon {args.t_end:g} s; best of {args.repeat}")
    for model, bus, X0 in cases:
        volt = replace(base, loop=replace(base.loop, amplifier=replace(amp, bus_voltage=bus)))
        line = []
        loops = []
        for ctl in (base, volt):
            t0 = time.perf_counter()
            fl = FastRealisticLoop("prototype", ctl, model=model, compiled=True if model == "nonlinear" else None,
                                   cache_dir=cache)
            fl.simulate(X0, args.t_end, controller_init="settled", store="summary")     # transitions, warm-up
            prep = time.perf_counter() - t0
            best, res = best_of(lambda fl=fl: fl.simulate(X0, args.t_end, controller_init="settled",
                                                          store="summary"), repeat=args.repeat)
            line.append((prep, best))
            loops.append(res)
        (p0, t0_), (p1, t1) = line
        peak = loops[1].max_abs_voltage.max()
        states = 1 if np.ndim(X0) == 1 else len(X0)
        print(f"{model:9s} ({states} state{'s' if states > 1 else ''}): current source {t0_ * 1e3:8.2f} ms, "
              f"voltage amplifier {t1 * 1e3:8.2f} ms, ratio {t1 / t0_:5.2f} (first run incl. preparation "
              f"{p0:.2f} s / {p1:.2f} s; peak |v| {peak:.1f} V{'' if bus is None else f', bus {bus:g} V'})")


if __name__ == "__main__":
    main()
