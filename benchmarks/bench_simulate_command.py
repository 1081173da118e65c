"""`mancal simulate` on the exact path against the DOP853 reference, in the same process.

1. The command `mancal simulate --law pd2p --model nonlinear --t-end 1` against `--t-end 0.001`:
   the difference is the simulation of the extra second (the PD2p design both run first cancels).
   Target: under 0.1 s.
2. Per model (lti, ltp, nonlinear), one second of the prototype's PD2p loop from x0 = 1e-4 e1
   (contact ends a run, a current violation is recorded), as `mancal simulate` runs it:
   mancal.simulate on the exact path (expm, Floquet, CVODES) against method="DOP853" (the
   reference), their time ratio, the largest deviation of the extrema max_t |x_j| relative to
   each state's range (target 1e-5) and the largest event-time difference.

Run: python benchmarks/bench_simulate_command.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import contextlib
import io

import numpy as np

from _timing import best_of  # benchmarks/ is the script directory


def _command(t_end: str) -> None:
    from mancal.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(["simulate", "--law", "pd2p", "--model", "nonlinear", "--t-end", t_end])
    if rc != 0:
        raise SystemExit(f"mancal simulate --t-end {t_end} returned {rc}")


def _extrema_deviation(fast, ref) -> float:
    span = np.maximum(np.max(np.abs(ref.x), axis=0), 1e-30)
    return float(np.max(np.abs(np.max(np.abs(fast.x), axis=0) - np.max(np.abs(ref.x), axis=0)) / span))


def _event_deviation(fast, ref) -> str:
    a = [(e.kind, e.channel) for e in fast.events]
    b = [(e.kind, e.channel) for e in ref.events]
    if a != b:
        return f"events differ: exact {a}, DOP853 {b}"
    if not a:
        return "no events"
    dt = max(abs(e.time - f.time) for e, f in zip(fast.events, ref.events))
    return f"{len(a)} event(s), times within {dt:.1e} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    import mancal

    _command("0.001")  # imports, CasADi's first integrator
    t_long, _ = best_of(lambda: _command("1"), repeat=args.repeat)
    t_short, _ = best_of(lambda: _command("0.001"), repeat=args.repeat)
    print(f"mancal simulate --law pd2p --model nonlinear: --t-end 1 {t_long:.3f} s, --t-end 0.001 {t_short:.3f} s, "
          f"difference {t_long - t_short:.3f} s (target < 0.1 s)")

    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "pd2p").F
    x0 = 1e-4 * np.eye(proto.n)[0]
    for model in ("lti", "ltp", "nonlinear"):
        def run(method: str, model: str = model):
            return mancal.simulate(proto, F, x0, 1.0, model=model, terminal=("contact",), method=method)

        t_fast, fast = best_of(lambda: run("exact"), repeat=args.repeat)
        t_ref, ref = best_of(lambda: run("DOP853"), repeat=1)
        print(f"{model:9s}, 1 s, {fast.t.size} samples: exact ({fast.method}) {t_fast:.4f} s, DOP853 {t_ref:.3f} s, "
              f"ratio {t_ref / t_fast:.0f}x; extrema within {_extrema_deviation(fast, ref):.1e} of each state's "
              f"range (target 1e-5); {_event_deviation(fast, ref)}")


if __name__ == "__main__":
    main()
