"""Time the block-structured design against today's filtered-PD design (proto-pd), same process.

Run: ``python benchmarks/bench_block_design.py [--repeat N]``. On the prototype's sampled loop
(proto-pd's loop, start and criterion) the unconstrained design (IPOPT with the exact gradient
and Hessian of the one LQ engine) of:

* ``proto-pd``: the affine filtered PD (``tau`` fixed), the baseline;
* ``blocks PD, tau fixed``: the same controller from blocks (the nonaffine path: the CasADi map,
  its Jacobian and curvature at every point), which reaches the same optimum;
* ``blocks PD, tau free``: the filter's time constant a design parameter;
* ``proto-pd-notch``: the shipped spec, the free filter after a 240 Hz notch.

Prints best wall time over N runs, the ratio to the baseline, the cost and the parameter count;
then the time of one engine point (cost, gradient, Hessian) of each structure.
"""
from __future__ import annotations

import os

# Small-matrix workloads: OpenBLAS's thread pool only adds overhead. Before NumPy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
from dataclasses import replace

import numpy as np

from mancal.loop.blocks import Block
from mancal.loop.sampled import sampled_engine
from mancal.loop.spec import load_spec
from mancal.model.systems import load_system
from mancal.synthesis.spec_design import DesignSetup

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def _pd_blocks(tau_free: bool) -> tuple[Block, ...]:
    return (Block("gain", {"k": -11155.7}, free=("k",), name="p", parallel="pd"),
            Block("derivative", {"k": -21.733, "tau_s": 1e-4}, free=("k", "tau_s") if tau_free else ("k",),
                  name="d", parallel="pd", bounds={"tau_s": (5e-5, 1e-2)} if tau_free else {}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    system = load_system("prototype")
    pd, notch = load_spec("proto-pd"), load_spec("proto-pd-notch")
    specs = [("proto-pd (baseline)", pd),
             ("blocks PD, tau fixed", replace(notch, blocks=_pd_blocks(False))),
             ("blocks PD, tau free", replace(notch, blocks=_pd_blocks(True))),
             ("proto-pd-notch", notch)]
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"{'structure':24s} {'p':>3s} {'best ms':>9s} {'ratio':>6s} {'cost':>12s} {'vs base':>8s}  "
          f"{'point ms':>9s}  status")
    base = J0 = None
    for label, spec in specs:
        st = DesignSetup(spec, system, True)
        t, res = best_of(lambda: st.design(st.theta0, None, bounds=False), args.repeat)
        eng = sampled_engine(st.loop, st.par.gain_map())

        def point(st=st, eng=eng):
            pt = eng.point(res.theta)
            L = eng.adjoint(pt, st.W)
            return eng.cost(pt, st.W), eng.gradient(pt, L), eng.hessian(pt, L)

        tp, _ = best_of(point, args.repeat, number=5)
        base = t if base is None else base
        J0 = res.J if J0 is None else J0
        gain = 100 * (res.J / J0 - 1)
        print(f"{label:24s} {st.par.size:3d} {1e3 * t:9.1f} {t / base:6.2f} {res.J:12.6g} {gain:+7.2f}%  "
              f"{1e3 * tp:9.2f}  {res.certificate['status']}")
    print("point: one engine point (cost, gradient, Hessian with the map's curvature) at the optimum; "
          f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
