"""Fast realistic-loop simulation (mancal.simulation.fast_realistic) against simulate_realistic_reference.

The thesis's PD2p realized from the positions (pd2p(4, 4, tau=1e-4), theta = [-11155.7, -21.733]) in
the default loop (sensor 10 kHz, amplifier 1.5 kHz, Ts = 0.1 ms, one sample of delay), settled
controller state, x0 = 1e-4 e1 on the prototype:

1. One second of the nonlinear loop (10^4 samples): simulate_realistic_reference (DOP853 per sample, rtol 1e-9)
   against the compiled sample function; the compilation (prepare) is timed apart, and again with
   the cache directory filled (what a second process pays).
2. 1000 initial states of the LTP loop over 0.1 s: the batch (Magnus transitions over one
   125-sample cycle, then matrix products) against simulate_realistic_reference, whose per-state time is
   measured on a sample and multiplied out.
3. One second of the LTI loop, one state, both methods (both exact).
4. An ISO 1940 G 6.3 unbalance at the rotor's speed on each model (the exosystem in the LTI and
   LTP transitions, the forcing a function of t in the compiled nonlinear step): the fast run
   with the unbalance against the same run without it, the loop prepared apart (ratio of the
   runs), and its deviation from the reference with the same unbalance at rtol 1e-12 over 5 ms.
Each line gives wall and CPU time (the machine is shared: the CPU time is what the work costs) and
the largest deviation relative to each state's range, against the reference at its defaults and,
on a short horizon, against DOP853 at rtol 1e-12 (the truth to ~1e-11).

The nonlinear line also gives steps=2 (two integration steps per sample, faster, less accurate).

Run: python benchmarks/bench_fast_realistic.py [--states 1000] [--sample 3] [--t-nonlinear 1.0]
[--unbalance-only]
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np


def _deviation(fast: np.ndarray, ref: np.ndarray) -> float:
    span = np.maximum(np.max(np.abs(ref), axis=0), 1e-30)
    return float(np.max(np.abs(fast - ref) / span))


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w, time.process_time() - c, out


def _states_ref(r) -> np.ndarray:
    return np.hstack([r.x, r.i, r.y])


def _states_fast(r, b: int = 0) -> np.ndarray:
    return np.hstack([r.x[:, b], r.i[:, b], r.y[:, b]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--sample", type=int, default=3, help="reference LTP runs timed for the batch baseline")
    ap.add_argument("--t-nonlinear", type=float, default=1.0, help="nonlinear horizon (s)")
    ap.add_argument("--unbalance-only", action="store_true", help="run section 4 alone")
    args = ap.parse_args()
    if args.unbalance_only:
        _unbalance(args)
        return

    import mancal
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization
    from mancal.simulation.fast_realistic import FastRealisticLoop
    from mancal.simulation.realistic_reference import simulate_realistic_reference

    proto = mancal.load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    x0 = 1e-4 * np.eye(proto.n)[0]
    init = "settled"

    # 1. nonlinear
    T = args.t_nonlinear
    with tempfile.TemporaryDirectory() as cache:
        def prepare():
            return FastRealisticLoop(proto, ctl, model="nonlinear", compiled=True, cache_dir=cache)

        w_prep, _, loop = _timed(prepare)
        w_load, _, loop = _timed(prepare)
        half = FastRealisticLoop(proto, ctl, model="nonlinear", compiled=True, cache_dir=cache, steps=2)
    best = (float("inf"), float("inf"), None)
    for _ in range(3):
        run = _timed(lambda: loop.simulate(x0, T, controller_init=init))
        best = min(best, run, key=lambda r: r[0])
    w_fast, c_fast, fast = best
    w_ref, c_ref, ref = _timed(lambda: simulate_realistic_reference(proto, ctl, x0, T, model="nonlinear",
                                                                    controller_init=init))
    dev = _deviation(_states_fast(fast), _states_ref(ref))
    short = 0.005
    tight = simulate_realistic_reference(proto, ctl, x0, short, model="nonlinear", controller_init=init, rtol=1e-12,
                               atol_scale=1e-12)
    dflt = simulate_realistic_reference(proto, ctl, x0, short, model="nonlinear", controller_init=init)
    f_short = loop.simulate(x0, short, controller_init=init)
    print(f"nonlinear, {T:g} s ({int(round(T / 1e-4))} samples): reference {w_ref:.2f} s wall ({c_ref:.2f} CPU), "
          f"fast {w_fast:.3f} s wall ({c_fast:.3f} CPU) [{fast.method}], ratio {w_ref / w_fast:.0f}x wall, "
          f"{c_ref / max(c_fast, 1e-9):.0f}x CPU; prepare (C generation + gcc) {w_prep:.1f} s wall, "
          f"from the cache {w_load:.2f} s")
    print(f"  deviation vs reference (rtol 1e-9) over {T:g} s: {dev:.1e}; over {short * 1e3:g} ms vs DOP853 rtol "
          f"1e-12: fast {_deviation(_states_fast(f_short), _states_ref(tight)):.1e}, reference at its defaults "
          f"{_deviation(_states_ref(dflt), _states_ref(tight)):.1e}; max|i_ax| fast {fast.max_abs_input[0, 0]:.6f} A, "
          f"reference {ref.max_abs_input[0]:.6f} A")

    w_h, c_h, fh = min((_timed(lambda: half.simulate(x0, T, controller_init=init)) for _ in range(3)),
                       key=lambda r: r[0])
    dev_h = _deviation(_states_fast(half.simulate(x0, short, controller_init=init)), _states_ref(tight))
    print(f"  steps=2 (Hermite midpoints): {w_h:.3f} s wall ({c_h:.3f} CPU), over {short * 1e3:g} ms vs DOP853 "
          f"rtol 1e-12: {dev_h:.1e}")

    # 2. LTP batch
    rng = np.random.default_rng(1)
    X0 = np.zeros((args.states, proto.n))
    X0[:, : proto.n // 2] = 1e-4 * rng.uniform(-1, 1, (args.states, proto.n // 2))
    w_b, c_b, batch = _timed(lambda: FastRealisticLoop(proto, ctl, model="ltp").simulate(
        X0, 0.1, controller_init=init, store="summary"))
    grid = FastRealisticLoop(proto, ctl, model="ltp").simulate(X0[: args.sample], 0.1, controller_init=init)
    devs, w_s, c_s = [], 0.0, 0.0
    for b in range(args.sample):
        w, c, r = _timed(lambda: simulate_realistic_reference(proto, ctl, X0[b], 0.1, model="ltp",
                                                              controller_init=init))
        w_s, c_s = w_s + w, c_s + c
        devs.append(_deviation(_states_fast(grid, b), _states_ref(r)))
        np.testing.assert_allclose(batch.max_abs_input[b], r.max_abs_input, rtol=1e-5)
    per_w, per_c = w_s / args.sample, c_s / args.sample
    tight = simulate_realistic_reference(proto, ctl, X0[0], short, model="ltp", controller_init=init, rtol=1e-12,
                               atol_scale=1e-12)
    f_short = FastRealisticLoop(proto, ctl, model="ltp").simulate(X0[0], short, controller_init=init)
    print(f"ltp, {args.states} initial states over 0.1 s: fast {w_b:.2f} s wall ({c_b:.2f} CPU, transitions "
          f"included); reference {per_w:.2f} s wall ({per_c:.2f} CPU) per state on {args.sample}, i.e. "
          f"{per_w * args.states:.0f} s for all, ratio {per_w * args.states / w_b:.0f}x wall, "
          f"{per_c * args.states / max(c_b, 1e-9):.0f}x CPU")
    print(f"  deviation vs reference (rtol 1e-9): {max(devs):.1e}; over {short * 1e3:g} ms vs DOP853 rtol 1e-12: "
          f"{_deviation(_states_fast(f_short), _states_ref(tight)):.1e}")

    # 3. LTI
    w_l, c_l, fl = _timed(lambda: FastRealisticLoop(proto, ctl, model="lti").simulate(x0, 1.0, controller_init=init))
    w_r, c_r, rl = _timed(lambda: simulate_realistic_reference(proto, ctl, x0, 1.0, model="lti", controller_init=init))
    print(f"lti, 1 s: reference {w_r:.3f} s wall ({c_r:.3f} CPU), fast {w_l:.3f} s wall ({c_l:.3f} CPU), "
          f"deviation {_deviation(_states_fast(fl), _states_ref(rl)):.1e}")
    _unbalance(args)


def _unbalance(args) -> None:
    """Section 4: each model's fast run with an unbalance against the same run without it."""
    import mancal
    from mancal.analysis.unbalance import grade_unbalance
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization
    from mancal.simulation.fast_realistic import FastRealisticLoop
    from mancal.simulation.realistic_reference import simulate_realistic_reference

    proto = mancal.load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    imb = grade_unbalance(proto, 6.3)
    rng = np.random.default_rng(1)
    X0 = np.zeros((min(args.states, 100), proto.n))
    X0[:, : proto.n // 2] = 1e-4 * rng.uniform(-1, 1, X0[:, : proto.n // 2].shape)
    cases = (("lti", X0[:1], 1.0), ("ltp", X0, 0.1), ("nonlinear", X0[:1], min(args.t_nonlinear, 0.2)))
    with tempfile.TemporaryDirectory() as cache:
        for model, X, T in cases:
            kw = {"compiled": True, "cache_dir": cache} if model == "nonlinear" else {}
            plain = FastRealisticLoop(proto, ctl, model=model, **kw)
            forced = FastRealisticLoop(proto, ctl, model=model, unbalance=imb, **kw)
            store = "summary" if X.shape[0] > 1 else "grid"
            # best of 3 each, the LTP transitions cached by the first run of each loop (as in use)
            runs = {}
            for name, loop in (("without", plain), ("with", forced)):
                loop.simulate(X, min(T, 0.01), controller_init="settled", store=store)
                runs[name] = min((_timed(lambda: loop.simulate(X, T, controller_init="settled", store=store))
                                  for _ in range(3)), key=lambda r: r[0])
            short = 0.005
            tight = simulate_realistic_reference(proto, ctl, X[0], short, model=model, controller_init="settled",
                                                 rtol=1e-12, atol_scale=1e-12, unbalance=imb)
            dev = _deviation(_states_fast(forced.simulate(X[0], short, controller_init="settled")),
                             _states_ref(tight))
            (w0, c0, _), (w1, c1, _) = runs["without"], runs["with"]
            print(f"unbalance G 6.3, {model} [{forced.method}], {X.shape[0]} state(s) over {T:g} s: with "
                  f"{w1:.3f} s wall ({c1:.3f} CPU), without {w0:.3f} s wall ({c0:.3f} CPU), ratio {w1 / w0:.2f} "
                  f"wall, {c1 / max(c0, 1e-9):.2f} CPU; vs DOP853 rtol 1e-12 over {short * 1e3:g} ms: {dev:.1e}")


if __name__ == "__main__":
    main()
