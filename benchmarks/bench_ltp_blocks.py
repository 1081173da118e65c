"""The LTP current rows of a block-structured controller (``python benchmarks/bench_ltp_blocks.py``):
one evaluation of the rows with their Jacobian and weighted Hessian on proto-pd-notch's loop (10
parameters, 16 start phases with the margin, 200 samples), for the block map (its local Jacobian
and curvature) against its tangent affine structure at the same point (no curvature), in the same
process; then the design of proto-pd-notch under an LTP current limit of 1.7 A. Prints one line each."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from _timing import best_of

import mancal
from mancal.loop.constrained import LoopDerivatives, PeriodicTrajectoryLimit, periodic_trajectory_constraint
from mancal.loop.phase_grid import periodic_phase_grid
from mancal.loop.spec import load_spec
from mancal.synthesis.spec_design import DesignSetup, design_from_spec


def main() -> None:
    st = DesignSetup(load_spec("proto-pd-notch"), mancal.load_system("prototype"), True)
    g = periodic_phase_grid(st.plant, st.system, st.spec.loop.digital, phases=16, nk=st.par.nk, horizon_s=0.02)
    c = np.eye(st.nbar)[st.plant.currents.start]
    lim = PeriodicTrajectoryLimit("current", c, 1.7, st.x0[None], g)
    th = st.theta0
    w = np.ones(lim.rows)
    times = {}
    for label, par in (("blocks", st.par), ("tangent affine", st.par.local(th))):
        def rows(par=par):
            return periodic_trajectory_constraint(LoopDerivatives(st.loop, par, th), lim, weights=w)
        times[label] = best_of(rows, repeat=3)[0]
    print(f"LTP rows + Jacobian + Hessian, p = {st.par.size}, {g.samples} rows: blocks {times['blocks'] * 1e3:.0f} ms, "
          f"tangent affine {times['tangent affine'] * 1e3:.0f} ms "
          f"({times['blocks'] / times['tangent affine']:.2f}x)")
    cur = replace(load_spec("proto-pd-current-ltp").current, models=("ltp",), ltp_horizon_s=0.02, phases=16,
                  verify_model="ltp", verify_phases=16, limit=1.7)
    spec = replace(load_spec("proto-pd-notch"), current=cur, continuous_reference=False)
    t = time.perf_counter()
    d = design_from_spec(spec, penalties=False, simulate_check=False)
    print(f"proto-pd-notch, |i| <= 1.7 A on the LTP model: {time.perf_counter() - t:.1f} s, cost "
          f"{d.constrained.J:.6g} ({d.constrained.J / d.unconstrained.J - 1:+.2%} on the free design), ok {d.ok}")


if __name__ == "__main__":
    main()
