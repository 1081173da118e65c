"""The full-order sensitivity reference on the sampled prototype (and, with ``--ross``, the ROSS
example rotor): its values and its cost.

For each ``eps``: the wall time of :func:`mancal.loop.peak_reference.peak_reference` (best of
``--repeat``) as a ratio to the baseline in the same process, one certified peak of the
synthesized controller on its loop (:func:`mancal.loop.sensitivity.sensor_sensitivity_peaks`,
``method="hamiltonian"``: the check every candidate goes through); the lower bound L, the
achieved peak U and their relative gap; the synthesis' gamma. Then the lower bound alone and the
PD2p's peak against the reference (:func:`mancal.loop.peak_reference.peak_price`).

Run: ``python benchmarks/bench_peak_reference.py [--repeat 3] [--ross]``.
"""
from __future__ import annotations

import os

# Small dense linear algebra: OpenBLAS threads only add contention.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from _timing import best_of  # noqa: E402
import mancal  # noqa: E402
from mancal.loop import filtered_pd, pd2p, realistic_plant  # noqa: E402
from mancal.loop.elements import DigitalSpec, LoopSpec  # noqa: E402
from mancal.loop.peak_reference import peak_price, peak_reference  # noqa: E402
from mancal.loop.sensitivity_bound import sensitivity_lower_bound  # noqa: E402
from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant  # noqa: E402
from mancal.loop.sensitivity import sensor_sensitivity_peaks  # noqa: E402
from mancal.loop.spec import tie_channels  # noqa: E402

TS = 1e-4


def _ross():
    """The ROSS example rotor's sampled loop (as in ``tests/test_peak_reference.py``) and its
    filtered PD with x and y tied per bearing, at ``[-6000, -1.5] * 2``."""
    from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    brg = [BearingCoefficients(n, np.diag([1e6, 1e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    flex = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=1500.0)
    rp = realistic_plant(flex.system, LoopSpec(), positions=flex.positions)
    par = discretize_parametrization(tie_channels(filtered_pd(rp.m, rp.q, 1e-4), [[1, 3], [2, 4]]), TS)
    return sampled_plant(rp, DigitalSpec(Ts=TS, delay_samples=1)), par, [-6000.0, -1.5, -6000.0, -1.5]


def _prototype():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant = realistic_plant(mancal.load_system("prototype"))
    par = discretize_parametrization(pd2p(4, 4, tau=1e-4), TS)
    return sampled_plant(plant, DigitalSpec(Ts=TS, delay_samples=1)), par, [-11155.7, -21.733]


def _report(name: str, sp, par, theta, eps_list, repeat: int) -> None:
    print(f"\n{name}: {sp.Nd} sampled-plant states, Ts = {sp.Ts:g} s, delay {sp.delay}")
    print(f"{'eps':>8s} {'eps used':>9s} {'ref s':>8s} {'peak s':>8s} {'ratio':>7s} {'L':>9s} {'U':>9s} "
          f"{'(U-L)/L':>9s} {'gamma':>9s}")
    ref = None
    for eps in eps_list:
        t_ref, ref = best_of(lambda: peak_reference(sp, eps=eps), repeat=repeat)
        t_peak, _ = best_of(lambda: sensor_sensitivity_peaks(ref.loop, ref.K, Ts=sp.Ts, method="hamiltonian"),
                            repeat=repeat)
        print(f"{eps:8.0e} {ref.eps:9.0e} {t_ref:8.3f} {t_peak:8.3f} {t_ref / t_peak:7.1f} {ref.lower_bound:9.5f} "
              f"{ref.peak:9.5f} {(ref.peak - ref.lower_bound) / ref.lower_bound:9.2e} {ref.gamma:9.5f}")
    t_bound, b = best_of(lambda: sensitivity_lower_bound(sp), repeat=repeat)
    print(f"lower bound alone: {t_bound * 1e3:.2f} ms ({b.unstable_poles.size} unstable poles, {b.zeros.size} zeros "
          f"outside the circle, delay multiplicity {b.delay_multiplicity})")
    print(ref.sentence())
    print(peak_price(ref, discrete_augment(sp, par.nk), par, theta).sentence())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ross", action="store_true")
    args = ap.parse_args()
    print(f"best of {args.repeat} (OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}); ratio = reference "
          f"time / one certified peak of its controller")
    _report("prototype", *_prototype(), (1e-3, 1e-4, 1e-5), args.repeat)
    if args.ross:
        _report("ROSS example rotor", *_ross(), (1e-4,), 1)


if __name__ == "__main__":
    main()
