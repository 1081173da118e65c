"""Design time of proto-pd-current-ltp with its LTP rows at one start phase (``phases = 0``, the
rows of t0 = 0 only) and over the ripple phases (the shipped ``phases``), in the same process
(``python benchmarks/bench_ltp_phases.py``). Prints one line per design and their ratio."""
from __future__ import annotations

import time
from dataclasses import replace

from mancal.loop.spec import load_spec
from mancal.synthesis.spec_design import design_from_spec


def main() -> None:
    base = replace(load_spec("proto-pd-current-ltp"), continuous_reference=False)
    walls = {}
    for phases in (0, base.current.phases):
        spec = replace(base, current=replace(base.current, phases=phases))
        t = time.perf_counter()
        res = design_from_spec(spec, penalties=False, simulate_check=False)
        walls[phases] = time.perf_counter() - t
        d = res.to_dict()
        ltp = max((c for c in d["constraints"] if c["model"] == "ltp"), key=lambda c: c["value"])
        print(f"phases = {phases:2d}: total {walls[phases]:6.2f} s (final design {d['design_time_s']:.2f} s): "
              f"cost {d['cost']:.6g}, LTP bound {ltp['value']:.5f} A ({ltp['phases']}), ok {res.ok}")
    lo, hi = sorted(walls)
    print(f"ratio {walls[hi] / walls[lo]:.1f}x")


if __name__ == "__main__":
    main()
