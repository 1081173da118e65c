"""Structured-LQ NLPs against the classical fixed points, and how they scale.

Run: ``python benchmarks/bench_nlp.py [--repeat N] [--sizes 2,5,10,25,50,100] [--skip-scaling]``.

Table 1 -- each method on the shipped systems (the prototype when its generated model is
available; otherwise a prototype-like stiff stand-in, labelled as such): best wall time over
``N`` runs of the optimization (``StructuredDesign.time_s``: LQR start, scaling,
stabilization, optimizer; the fixed points' times include their LQR start too), iterations,
and the final relative stationarity ``||grad J|| ||theta|| / J`` -- computed for the fixed
points' results with the same exact gradient.

Table 2 -- scaling on random second-order plants with ``p`` inputs (``n = 2p`` states),
``pd2p`` structure, trace criterion: the reduced Newton method's time per iteration divided
by the time of two Bartels-Stewart Lyapunov solves of that size (``scipy``'s
``solve_continuous_lyapunov`` at the optimum's closed loop -- the floor any gradient needs),
and total times of the reduced method and of the PD2p fixed point at its default tolerance.

Table 3 -- growth with many parameters: ``decentralized`` structure (``k = n``) on the same
plants, ``n = 16 .. 128``: the design's time (``time_s``) against a plain SciPy BFGS with the
same exact gradient, from the same stabilizing start, to the same relative stationarity (the
certificate's exact Hessian, computed once at the end, is timed apart), and against the same
Newton method with the dense exact Hessian at every iteration (the step used for every
``k <= 60`` before Hessian-vector products replaced it above ``HESSIAN_LIMIT``).

Table 4 -- stabilization on a seeded random family (unstable ``A``, random sparse masks of
1..4 free entries, ``n = 2..6``): refusals ("no stabilizing gain found"), their times, and the
times of the designs returned.
"""
from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import scipy.linalg as sla
import scipy.optimize

from mancal.nlp.certificate import relative_stationarity
from mancal.nlp.lqcost import evaluate, scale_problem
from mancal.laws.lqr import lqr_gain
from mancal.laws.lqrd import lqrd
from mancal.nlp.reduced_space import newton
from mancal.nlp.stabilization import stabilize
from mancal.laws.pd2p import pd2p
from mancal.laws.structure import from_mask, preset
from mancal.nlp.certificate import certify
from mancal.nlp.lqcost import TraceCost
from mancal.laws.structured import StructuredDesignError, design_structured

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def stationarity_of(system, structure: str, theta, W) -> float:
    """Relative stationarity of a gain with the exact (adjoint) gradient."""
    A, B, Q, R = system
    s = preset(structure, B.shape[1], A.shape[0])
    sp, sc = scale_problem(A, B, Q, R, W, s.basis, s.offset)
    e = evaluate(sp, sc.to_scaled(np.asarray(theta, float)), 1)
    return relative_stationarity(sc, e) if e.stable else float("inf")


def stiff_standin():
    """Prototype-like 4-input plant (stiffness ~2e5 1/s^2, inputs ~20 m/s^2/A)."""
    rng = np.random.default_rng(3)
    p = 4
    G = rng.standard_normal((p, p))
    A21 = 2e5 * (np.eye(p) + 0.3 * (G + G.T) / np.linalg.norm(G + G.T, 2))
    B2 = 20.0 * (np.eye(p) + 0.2 * rng.standard_normal((p, p)))
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, -0.5 * np.eye(p)]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p)


def systems():
    from mancal.model.systems import load_system

    out = {"academic": load_system("academic")}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out["prototype"] = load_system("prototype")
    except Exception as exc:  # the generated model may not exist yet
        print(f"# prototype not available ({type(exc).__name__}: {exc}); using a stiff stand-in")
        out["stiff stand-in"] = stiff_standin()
    return out


def table_methods(repeat: int) -> None:
    print("\nTable 1: methods on the systems")
    print(f"{'system':15s} {'problem':22s} {'method':12s} {'best ms':>9s} {'iters':>6s} "
          f"{'stationarity':>13s} {'cost':>14s}")
    for name, sysm in systems().items():
        A, B, Q, R = (sysm.A, sysm.B, sysm.Q, sysm.R) if hasattr(sysm, "A") else sysm
        tup = (A, B, Q, R)
        n, m = B.shape
        x0 = np.zeros(n)
        x0[: n // 2] = 1e-4  # SPEC 8.1 item 1: the thesis's LQRd x0
        x0e1 = np.zeros(n)
        x0e1[0] = 1e-4
        rows = []
        t, fp = best_of(lambda: pd2p(tup), repeat)
        rows.append(("pd2p trace", "fixed-point", t, fp.iterations,
                     stationarity_of(tup, "pd2p", [fp.p, fp.d], np.eye(n) / n) if fp.stabilizing else np.inf,
                     fp.cost_trace))
        for method in ("nlp-reduced", "nlp"):
            _, d = best_of(lambda: design_structured(tup, "pd2p", "trace", method=method, global_check_grid=0), 1)
            t = min(design_structured(tup, "pd2p", "trace", method=method, global_check_grid=0).time_s
                    for _ in range(repeat))
            rows.append(("pd2p trace", method, t, d.iterations, d.stationarity, d.cost))
        t, fd = best_of(lambda: lqrd(tup, x0), repeat)
        th = preset("decentralized", m, n).project(fd.F).theta
        rows.append(("decentralized x0", "fixed-point", t, fd.iterations,
                     stationarity_of(tup, "decentralized", th, np.outer(x0, x0)) if fd.stabilizing else np.inf,
                     fd.cost_x0))
        for structure, crit, xx in (("decentralized", "x0", x0), ("decentralized", "trace", None),
                                    ("pd2p", "x0", x0e1), ("pd2p", "lambda_max", None)):
            for method in ("nlp-reduced", "nlp"):
                try:
                    runs = [design_structured(tup, structure, crit, method=method, x0=xx, global_check_grid=0)
                            for _ in range(repeat)]
                except ValueError as exc:
                    print(f"{name:15s} {structure + ' ' + crit:22s} {method:12s} failed: {exc}")
                    continue
                d = runs[0]
                label = method if d.method == method else f"{method}->{d.method}"
                rows.append((f"{structure} {crit}", label, min(r.time_s for r in runs), d.iterations,
                             d.stationarity, d.cost))
        for prob, meth, t, it, stat, cost in rows:
            print(f"{name:15s} {prob:22s} {meth:12s} {1e3 * t:9.2f} {it:6d} {stat:13.2e} {cost:14.8g}")
        fp_t = [r[2] for r in rows if r[0] == "pd2p trace" and r[1] == "fixed-point"][0]
        red_t = [r[2] for r in rows if r[0] == "pd2p trace" and r[1] == "nlp-reduced"][0]
        print(f"{name:15s} pd2p trace: reduced / fixed-point time = {red_t / fp_t:.2f} "
              f"(target <= 2; fixed point at its default tolerance)")


def random_second_order(p: int, seed: int = 0):
    """Unstable stiff-ish plant that PD2p can stabilize: q'' = A21 q + A22 q' + B2 u."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((p, p))
    A21 = 4.0 * (np.eye(p) + 0.5 * (G + G.T) / np.linalg.norm(G + G.T, 2))
    A22 = -0.1 * np.eye(p) + 0.05 * rng.standard_normal((p, p))
    B2 = np.eye(p) + 0.2 * rng.standard_normal((p, p)) / np.sqrt(p)
    A = np.block([[np.zeros((p, p)), np.eye(p)], [A21, A22]])
    B = np.vstack([np.zeros((p, p)), B2])
    return A, B, np.diag(np.r_[np.ones(p), np.zeros(p)]), np.eye(p)


def table_scaling(sizes, repeat: int) -> None:
    print("\nTable 2: scaling, pd2p / trace on random second-order plants")
    print(f"{'p':>4s} {'n':>4s} {'2 lyap ms':>10s} {'iters':>6s} {'ms/iter':>9s} {'iter/2lyap':>11s} "
          f"{'reduced ms':>11s} {'stat':>9s} {'fp ms':>10s} {'fp iters':>8s} {'fp stat':>9s} {'red/fp':>7s}")
    for p in sizes:
        A, B, Q, R = random_second_order(p)
        n = 2 * p
        s = preset("pd2p", p, n)
        W = np.eye(n) / n
        sp, sc = scale_problem(A, B, Q, R, W, s.basis, s.offset)
        th0 = sc.to_scaled(s.project(lqr_gain(A, B, Q, R)[0]).theta)
        th0 = stabilize(sp, th0).theta
        t_newton, r = best_of(lambda: newton(sp, th0, stationarity=lambda e: relative_stationarity(sc, e)), repeat)
        F = s.gain(sc.from_scaled(r.theta))
        AF = A + B @ F
        K = Q + F.T @ R @ F
        t_lyap, _ = best_of(lambda: (sla.solve_continuous_lyapunov(AF.T, -K), sla.solve_continuous_lyapunov(AF, -W)),
                          max(repeat, 3))
        t_red, d = best_of(lambda: design_structured((A, B, Q, R), "pd2p", global_check_grid=0), 1)
        t_fp, fp = best_of(lambda: pd2p((A, B, Q, R)), 1)
        fp_stat = stationarity_of((A, B, Q, R), "pd2p", [fp.p, fp.d], W) if fp.stabilizing else np.inf
        per_iter = t_newton / max(r.iterations, 1)
        print(f"{p:4d} {n:4d} {1e3 * t_lyap:10.2f} {r.iterations:6d} {1e3 * per_iter:9.2f} {per_iter / t_lyap:11.2f} "
              f"{1e3 * d.time_s:11.1f} {d.stationarity:9.1e} {1e3 * t_fp:10.1f} {fp.iterations:8d} {fp_stat:9.1e} "
              f"{d.time_s / t_fp:7.2f}")


def bfgs_time(problem, scaling, theta0, tol: float) -> tuple[float, int, float]:
    """Wall time, iterations and final stationarity of SciPy BFGS with the exact gradient."""
    J0 = evaluate(problem, theta0, 0).J
    state = {"stat": np.inf}

    def fun(th):
        e = evaluate(problem, th, 1)
        if not e.stable:
            return 1e300, np.zeros_like(th)
        state["stat"] = relative_stationarity(scaling, e)
        if state["stat"] <= tol:
            raise StopIteration
        return e.J / J0, e.gradient / J0

    t0 = time.perf_counter()
    nit = 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            nit = scipy.optimize.minimize(fun, theta0, jac=True, method="BFGS",
                                          options={"maxiter": 5000, "gtol": 0.0}).nit
    except StopIteration:
        pass
    return time.perf_counter() - t0, nit, state["stat"]


def table_growth(sizes) -> None:
    print("\nTable 3: growth, decentralized / trace (k = n) on random second-order plants")
    print(f"{'n':>4s} {'k':>4s} {'design s':>9s} {'iters':>6s} {'stat':>9s} {'bfgs s':>8s} {'bfgs it':>7s} "
          f"{'bfgs stat':>9s} {'design/bfgs':>11s} {'cert s':>7s} {'newton s':>9s} {'dense s':>8s} {'dense/cg':>8s}")
    for n in sizes:
        A, B, Q, R = random_second_order(n // 2)
        d = design_structured((A, B, Q, R), "decentralized", global_check_grid=0)
        s = preset("decentralized", n // 2, n)
        sp, sc = scale_problem(A, B, Q, R, np.eye(n) / n, s.basis, s.offset)
        th0 = stabilize(sp, sc.to_scaled(s.project(lqr_gain(A, B, Q, R)[0]).theta)).theta
        t_b, it_b, stat_b = bfgs_time(sp, sc, th0, 1e-10)
        t_c, _ = best_of(lambda: certify(TraceCost(sp), sc, sc.to_scaled(d.theta)), 1)

        def measure(e):
            return relative_stationarity(sc, e)

        t_n, _ = best_of(lambda: newton(sp, th0, stationarity=measure), 1)
        t_d, _ = best_of(lambda: newton(sp, th0, stationarity=measure, dense_limit=10**6, hessian_limit=10**6), 1)
        print(f"{n:4d} {s.k:4d} {d.time_s:9.2f} {d.iterations:6d} {d.stationarity:9.1e} {t_b:8.2f} {it_b:7d} "
              f"{stat_b:9.1e} {d.time_s / t_b:11.2f} {t_c:7.2f} {t_n:9.2f} {t_d:8.2f} {t_d / t_n:8.2f}")


def stabilization_family(seed: int):
    """An unstable plant and a sparse mask: ``n = 2..6``, ``m <= 3``, 1..4 free entries."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    m = int(rng.integers(1, min(3, n) + 1))
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    k = int(rng.integers(1, min(4, m * n) + 1))
    mask = np.zeros(m * n)
    mask[rng.choice(m * n, k, replace=False)] = 1
    return A, B, from_mask(mask.reshape(m, n))


def table_stabilization(count: int) -> None:
    print(f"\nTable 4: stabilization on {count} random sparse-mask systems (seeds 0..{count - 1})")
    refused, returned = [], []
    for seed in range(count):
        A, B, st = stabilization_family(seed)
        n, m = B.shape
        t0 = time.perf_counter()
        try:
            design_structured((A, B, np.eye(n), np.eye(m)), st, global_check_grid=0)
            returned.append(time.perf_counter() - t0)
        except StructuredDesignError:
            refused.append(time.perf_counter() - t0)
    r = np.array(refused) if refused else np.array([np.nan])
    print(f"refused {len(refused)} of {count}; refusal time median {np.median(r):.3f} s, max {np.max(r):.3f} s; "
          f"returned designs median {np.median(returned):.4f} s, max {np.max(returned):.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", default="2,5,10,25,50,100", help="comma-separated input counts p (n = 2p)")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--growth", default="", help="comma-separated state counts n of Table 3 (e.g. 16,32,64,128)")
    ap.add_argument("--family", type=int, default=0, help="systems of Table 4 (e.g. 200)")
    ap.add_argument("--only", action="store_true", help="run only Tables 3 and 4")
    args = ap.parse_args()
    if not args.only:
        table_methods(args.repeat)
        if not args.skip_scaling:
            table_scaling([int(v) for v in args.sizes.split(",")], max(1, args.repeat // 2))
    if args.growth:
        table_growth([int(v) for v in args.growth.split(",")])
    if args.family:
        table_stabilization(args.family)


if __name__ == "__main__":
    main()
