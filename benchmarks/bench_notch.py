"""The generalized notch over 400 speeds (``python benchmarks/bench_notch.py``).

The prototype's sampled PD2p controller on the realistic loop: the synchronous response
without the notch (the baseline, timed in the same process), with a force notch scheduled with
the speed (a notch designed, composed and checked at every speed, then the response of that
loop) and the scheduled notch's stability check alone; and one fixed notch over the range.
Printed: the times, their ratios to the baseline, the worst margin and what the notch leaves of
the synchronous current.
"""
from __future__ import annotations

import numpy as np

import mancal
from mancal.analysis.unbalance import grade_unbalance, synchronous_response
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization
from mancal.loop.notch import NotchSpec, notch_stability

from _timing import best_of

SPEEDS = 400


def main() -> None:
    proto = mancal.load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    w = np.linspace(0.1, 1.2, SPEEDS) * proto.parameters.w_r
    imb = grade_unbalance(proto, 2.5)
    t_base, base = best_of(lambda: synchronous_response(proto, imb, w, controller=ctl), repeat=3)
    t_sched, res = best_of(lambda: synchronous_response(proto, imb, w, controller=ctl,
                                                        notch=NotchSpec("force", 60.0)), repeat=1)
    t_stab, st = best_of(lambda: notch_stability(proto, ctl, w, mode="force", gain=60.0), repeat=1)
    t_fixed, _ = best_of(lambda: synchronous_response(proto, imb, w, controller=ctl,
                                                      notch=NotchSpec("force", 60.0, speed=float(w[SPEEDS // 2]))),
                         repeat=3)
    left = float(np.max(np.abs(res.current)) / np.max(np.abs(base.current)))
    print(f"prototype sampled PD2p, {SPEEDS} speeds: without the notch {1e3 * t_base:.1f} ms; force notch scheduled "
          f"with the speed {1e3 * t_sched:.0f} ms ({t_sched / t_base:.1f}x); its stability check alone "
          f"{1e3 * t_stab:.0f} ms ({t_stab / t_base:.1f}x); one fixed notch {1e3 * t_fixed:.1f} ms "
          f"({t_fixed / t_base:.1f}x)")
    print(f"  worst margin 1 - max|z| = {st.worst_margin:.4g} at {st.worst_speed:.4g} rad/s; largest synchronous "
          f"current with the notch {left:.1e} of the largest without")


if __name__ == "__main__":
    main()
