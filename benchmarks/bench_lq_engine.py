"""Cost growth of the structured LQ cost and its derivatives (state feedback, continuous).

Run: ``python benchmarks/bench_lq_engine.py [--repeat N] [--sizes 16,32,64,128] [--k 8]``.

For random stable plants with ``n`` states, ``m = n / 4`` inputs and ``k`` parameters, the
best wall time of each operation of :mod:`mancal.nlp.lqcost` (the state-feedback adapter of
the LQ engine) at one ``theta``:

* ``cost``: ``evaluate(order=0)`` -- one real Schur form and one Lyapunov solve;
* ``grad``: the adjoint and the gradient from a cost evaluation (one solve);
* ``Hv``: one Hessian-vector product (two solves);
* ``hess``: the full Hessian (``k`` forward sensitivities);

each also as a ratio to one SciPy Bartels-Stewart Lyapunov solve (``solve_continuous_lyapunov``)
of the same closed loop, in the same process: the ``O(n^3)`` floor. The last columns are the
growth exponents ``log2(t(2n) / t(n))`` of the cost and of the Hessian-vector product (3 for
``O(n^3)`` once the cubic terms dominate).

Table 2 -- the prototype's realistic loop (``--skip-loop`` to leave it out): the continuous
(:func:`mancal.loop.cost.parametrized_cost`, :func:`~mancal.loop.cost.parametrized_hessian`)
and the sampled loop (:func:`mancal.loop.sampled.discrete_cost`,
:func:`~mancal.loop.sampled.discrete_hessian`) under the tied PD2p (``k = 2``) and the
decentralized filtered PD (``k = 8``), as ratios to one cost of the same loop.

The script uses only public names that every version of these modules has, so it times any
of them.
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.linalg as sla

import mancal
from mancal.loop import (augment_plant, discrete_augment, discrete_cost, discrete_hessian, discretize_parametrization,
                         filtered_pd, parametrized_cost, parametrized_hessian, pd2p, realistic_plant, sampled_plant)
from mancal.nlp.lqcost import LQProblem, derivatives, evaluate, hessian_vector

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def random_problem(n: int, k: int, seed: int = 0) -> tuple[LQProblem, np.ndarray]:
    """A stable plant (the gain's offset is zero) with ``k`` random gain directions."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n)) / np.sqrt(n)
    A = M - (np.max(np.linalg.eigvals(M).real) + 1.0) * np.eye(n)
    m = max(1, n // 4)
    B = rng.standard_normal((n, m)) / np.sqrt(n)
    G = rng.standard_normal((n, n))
    x0 = rng.standard_normal((n, 1))
    pb = LQProblem(A=A, B=B, Q=G @ G.T / n + np.eye(n), R=np.eye(m), W=x0 @ x0.T,
                   basis=0.05 * rng.standard_normal((k, m, n)), offset=np.zeros((m, n)))
    return pb, 0.1 * rng.standard_normal(k)


def loop_table(repeat: int) -> None:
    """Table 2: the realistic prototype loop's cost and Hessian, continuous and sampled."""
    plant = realistic_plant(mancal.load_system("prototype"))
    T = plant.embedding()
    print(f"\n{'loop':>10} {'k':>3} {'cost ms':>8} {'hess ms':>8} {'hess/cost':>9}")
    for label, par in (("pd2p", pd2p(4, 4, tau=1e-4)), ("pd", filtered_pd(4, 4, tau=1e-4))):
        theta = np.array([-11155.7, -21.733] * (par.size // 2))
        aug = augment_plant(plant, par.nk)
        W = aug.initial_weight(T @ T.T / 8)
        tc, _ = best_of(lambda: parametrized_cost(aug, par, theta, W), repeat)
        th, _ = best_of(lambda: parametrized_hessian(aug, par, theta, W), repeat)
        print(f"{'cont ' + label:>10} {par.size:3d} {1e3 * tc:8.2f} {1e3 * th:8.2f} {th / tc:9.2f}")
        dpar = discretize_parametrization(par, 1e-4)
        da = discrete_augment(sampled_plant(plant), dpar.nk)
        Wd = da.initial_weight(T @ T.T / 8)
        tc, _ = best_of(lambda: discrete_cost(da, dpar.K(theta), Wd), repeat)
        th, _ = best_of(lambda: discrete_hessian(da, dpar, theta, Wd), repeat)
        print(f"{'samp ' + label:>10} {par.size:3d} {1e3 * tc:8.2f} {1e3 * th:8.2f} {th / tc:9.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", default="16,32,64,128")
    ap.add_argument("--k", type=int, default=8)
    ap.add_argument("--skip-loop", action="store_true")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'n':>5} {'lyap ms':>8} {'cost ms':>8} {'grad ms':>8} {'Hv ms':>8} {'hess ms':>8} "
          f"{'cost/ly':>8} {'grad/ly':>8} {'Hv/ly':>7} {'hess/ly':>8} {'exp cost':>8} {'exp Hv':>7}")
    prev = None
    for n in sizes:
        pb, theta = random_problem(n, args.k, seed=n)
        e0 = evaluate(pb, theta)
        if not e0.stable:
            raise SystemExit(f"n = {n}: the random plant is not stable at theta (seed {n})")
        Acl = pb.A + pb.B @ pb.gain(theta)
        Qcl = pb.Q + pb.gain(theta).T @ pb.R @ pb.gain(theta)
        t_ly, _ = best_of(lambda: sla.solve_continuous_lyapunov(Acl.T, -Qcl), args.repeat)
        t_cost, _ = best_of(lambda: evaluate(pb, theta), args.repeat)
        t_grad, _ = best_of(lambda: derivatives(pb, e0, 1), args.repeat)
        e1 = derivatives(pb, e0, 1)
        v = np.ones(args.k)
        t_hv, _ = best_of(lambda: hessian_vector(pb, e1, v), args.repeat)
        t_h, _ = best_of(lambda: derivatives(pb, e1, 2), args.repeat)
        exps = ("", "")
        if prev is not None and n == 2 * prev[0]:
            exps = (f"{np.log2(t_cost / prev[1]):.2f}", f"{np.log2(t_hv / prev[2]):.2f}")
        print(f"{n:5d} {1e3 * t_ly:8.3f} {1e3 * t_cost:8.3f} {1e3 * t_grad:8.3f} {1e3 * t_hv:8.3f} "
              f"{1e3 * t_h:8.3f} {t_cost / t_ly:8.2f} {t_grad / t_ly:8.2f} {t_hv / t_ly:7.2f} {t_h / t_ly:8.2f} "
              f"{exps[0]:>8} {exps[1]:>7}")
        prev = (n, t_cost, t_hv)
    if not args.skip_loop:
        loop_table(args.repeat)


if __name__ == "__main__":
    main()
