"""Design time of the prototype's filtered PD on the default realistic loop, with and without
constraints (``python benchmarks/bench_loop.py``). Prints one line per design."""
from __future__ import annotations

import time

from mancal.loop.spec import load_spec
from mancal.synthesis.spec_design import design_from_spec


def main() -> None:
    for name in ("proto-pd", "proto-pd-current", "proto-pd-zone-a", "proto-pd2p", "proto-pd2p-current"):
        spec = load_spec(name)
        t = time.perf_counter()
        res = design_from_spec(spec, penalties=False)
        wall = time.perf_counter() - t
        d = res.to_dict()
        print(f"{name:22s} total {wall:6.2f} s (final design {d['design_time_s']:.2f} s, unconstrained "
              f"{d['unconstrained']['time_s']:.2f} s): cost {d['cost']:.6g}, ok {res.ok}")


if __name__ == "__main__":
    main()
