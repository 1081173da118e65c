"""Timing of the beyond-the-averaged-model numerics on the prototype.

1. One closed-loop nonlinear simulation of 0.1 s (DOP853, the tolerances of mancal.simulation.simulate),
   beside the same simulation on the LTI and LTP models.
2. The Floquet sweep over 200 electrical frequencies: the batched fixed-step RK4 monodromy of
   mancal.analysis.floquet against a naive baseline measured in the same run (one solve_ivp DOP853
   fundamental-matrix integration per frequency, rtol 1e-10), with the largest difference of
   the multiplier moduli between the two.
3. The region of attraction (24 directions, vectorised bisection).

Run: /work/venv/bin/python benchmarks/bench_simulation.py [--law lqr|lqrd|pd2p]
"""
from __future__ import annotations

import argparse
import math
import warnings

import numpy as np
from scipy.integrate import solve_ivp

from _timing import best_of  # benchmarks/ is the script directory


def naive_monodromy(A, B, F, w, phase):
    """Baseline: one adaptive solve_ivp of the 8x8 fundamental matrix over pi/w."""
    n = A.shape[0]
    AF0, BF = A + B @ F, B @ F

    def f(t, y):
        return ((AF0 - math.cos(2 * w * t + phase) * BF) @ y.reshape(n, n)).ravel()

    sol = solve_ivp(f, (0.0, math.pi / w), np.eye(n).ravel(), method="DOP853", rtol=1e-10, atol=1e-12)
    return sol.y[:, -1].reshape(n, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", default="lqr", choices=("lqr", "lqrd", "pd2p"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")

    from mancal.analysis.attraction import region_of_attraction
    from mancal.report.beyond import LQRD_X0
    from mancal.analysis.floquet import models_at, periodic_loop, fundamental_matrix
    from mancal.analysis.floquet_sweep import floquet_sweep
    from mancal.simulation.simulate import simulate
    from mancal.model.systems import load_system

    system = load_system("prototype")
    try:
        from mancal.laws.dispatch import design

        F = design(system, args.law, x0=LQRD_X0 if args.law == "lqrd" else None).F
    except ImportError:
        if args.law != "lqr":
            raise
        from mancal.laws.lqr import lqr_gain

        F = lqr_gain(system.A, system.B, system.Q, system.R)[0]
    x0 = 1e-4 * np.eye(8)[0]
    print(f"prototype, law {args.law}; best of {args.repeat}")
    print()
    print("closed-loop simulation, 0.1 s from x0 = 1e-4 e1 (DOP853, rtol 1e-8, max_step = T_ripple/16)")
    print(f"  {'model':10s} {'time (s)':>9s} {'samples':>10s} {'ratio to LTI':>13s}")
    base = None
    for model in ("lti", "ltp", "nonlinear"):
        # Limits watched, a current violation recorded but not stopping the run (contact would).
        t, res = best_of(lambda: simulate(system, F, x0, 0.1, model=model, terminal=("contact",),
                                                    method="DOP853"), args.repeat)
        base = base or t
        print(f"  {model:10s} {t:9.3f} {res.t.size:10d} {t / base:13.1f}   events: {len(res.events)}")
    print()

    w = np.geomspace(system.parameters.w / 20, 4 * system.parameters.w, 200)
    print("Floquet sweep, 200 electrical frequencies, gain fixed")
    t_models, (A, B, _, ph) = best_of(lambda: models_at(system, w), 1)
    print(f"  model re-derivation at 200 w (generated A, B, beta on a parameter stack): {t_models * 1e3:.2f} ms")
    loop = periodic_loop(A, B, F, w, ph)
    t_rk, (M, amp, err, steps, _) = best_of(lambda: fundamental_matrix(loop, tol=1e-6), args.repeat)
    mu_rk = np.max(np.abs(np.linalg.eigvals(M)), axis=-1)
    t_naive, Ms = best_of(lambda: [naive_monodromy(A[k], B[k], F, w[k], ph[k]) for k in range(w.size)], 1)
    mu_naive = np.array([np.max(np.abs(np.linalg.eigvals(Mk))) for Mk in Ms])
    print(f"  batched RK4 + Richardson, tol 1e-6 ({steps.min()}..{steps.max()} steps/period, with amplification): "
          f"{t_rk:8.3f} s")
    print(f"  naive solve_ivp DOP853 per frequency (monodromy only):              {t_naive:8.3f} s")
    print(f"  speed-up: {t_naive / t_rk:.1f}x; max |mu| difference: {np.max(np.abs(mu_rk - mu_naive)):.2e}; "
          f"max RK error estimate {np.max(err):.1e}")
    t_sweep, sw = best_of(lambda: floquet_sweep(system, F, count=200), 1)
    print(f"  complete floquet_sweep (200 points + critical-w bisections): {t_sweep:.3f} s; "
          f"critical w (stability) {sw.critical_w_stability:.2f} rad/s, (amplification < {sw.threshold:.3f}) "
          f"{sw.critical_w_amplification:.2f} rad/s")
    print()
    t_roa, roa = best_of(lambda: region_of_attraction(system, F, iterations=10), 1)
    print(f"region of attraction, 24 directions, 10 bisections, batched RK4: {t_roa:.2f} s; "
          f"smallest radius {1e6 * roa.radius.min():.1f} um")


if __name__ == "__main__":
    main()
