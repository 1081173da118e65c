"""The ROSS example rotor's damping controller (an observer controller per bearing plane) against
the decentralized filtered PD of the same rotor, in the same process.

Measured: the design time of each (best of ``--repeat``; the damping controller's checks --
closed-loop eigenvalues, certified sensitivity peaks, the untruncated plant, the LQG reference
-- timed apart), the operations per sample of each exported controller (the embedded plan's
count: multiplications, additions), and what each design attains (the damping controller at its
full observer order, 24 states per plane, and truncated to 20) (least damping ratio, MIMO
sensitivity peak, LQ cost against the 48-state LQG controller).

Run: ``python benchmarks/bench_ross_fixed_order.py [--repeat 3]`` (needs ``mancal[ross]``).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from _timing import best_of  # noqa: E402
from mancal.embedded import embedded_plan  # noqa: E402
from mancal.interop.ross import BearingCoefficients, design_filtered_pd, example_rotor, rotor_plant  # noqa: E402
from mancal.interop.ross_fixed_order import design_damping_controller  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # ROSS's own deprecation chatter
        ex = example_rotor()
    brg = [BearingCoefficients(n, np.diag([1e6, 1e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    flex = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=1500.0)
    t_pd, pd = best_of(lambda: design_filtered_pd(flex), repeat=args.repeat)
    ops_pd = embedded_plan(pd.controller).operations
    print(f"filtered PD (baseline): design {t_pd:.3f} s, {pd.controller.nk} controller states, "
          f"{ops_pd['mul']} multiplications and {ops_pd['add']} additions per sample")
    for order in (None, 20):
        t_dc, dc = best_of(lambda k=order: design_damping_controller(flex, states_per_plane=k),
                           repeat=args.repeat)
        ops = embedded_plan(dc.controller).operations
        print(f"damping controller, {dc.structure}: design and checks {t_dc:.3f} s ({t_dc / t_pd:.2f} x the "
              f"filtered PD; of the last run {dc.design_time:.3f} s design, {dc.check_time:.3f} s checks), "
              f"{ops['mul']} multiplications and {ops['add']} additions per sample "
              f"({ops['mul'] / max(ops_pd['mul'], 1):.1f} x)")
        print("  " + dc.sentence())
        print(f"  meets zeta >= {dc.zeta} and zone A/B on the truncated and the untruncated plant: {dc.meets}")


if __name__ == "__main__":
    main()
