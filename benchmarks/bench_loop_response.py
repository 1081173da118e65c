"""The response engine (:mod:`mancal.loop.response`) from a batch of initial states against one
state at a time, in the same process (``python benchmarks/bench_loop_response.py``): the LTI
sampled loop, the LTP phase grid of proto-pd-current-ltp (16 phases, 300 samples) and the
nonlinear sampled loop, with second derivatives. Prints one line per model with the ratio."""
from __future__ import annotations

import numpy as np

import mancal
from mancal.loop import discrete_augment, discretize_parametrization, filtered_pd, realistic_plant, sampled_plant
from mancal.loop.constrained import LoopDerivatives
from mancal.loop.elements import DigitalSpec
from mancal.loop.nonlinear_loop import NonlinearSampledLoop
from mancal.loop.phase_grid import periodic_phase_grid
from mancal.loop.response import LinearStep, propagate
from mancal.loop.spec import tie_channels

from _timing import best_of

TH = np.array([-11155.7, -21.733, -11155.7, -21.733])


def _points(plant, nbar: int, b: int) -> np.ndarray:
    """``b`` initial states: 1e-4 m on the rotor's positions in turn, the filter at rest."""
    X = np.zeros((b, nbar))
    for a in range(b):
        X[a, : plant.N] = plant.embed(1e-4 * np.eye(8)[a % 4])
    return X


def main() -> None:
    system = mancal.load_system("prototype")
    plant = realistic_plant(system)
    par = discretize_parametrization(tie_channels(filtered_pd(4, 4, tau=1e-4), [[1, 3], [2, 4]]), 1e-4)
    loop = discrete_augment(sampled_plant(plant), par.nk)
    ev = LoopDerivatives(loop, par, TH)
    step = LinearStep(ev.Acl, np.array(ev.dA))
    grid = periodic_phase_grid(plant, system, None, phases=16, nk=par.nk, horizon_s=0.03)
    nl = NonlinearSampledLoop(system, plant, loop, par, DigitalSpec(), steps=200)
    b = 8
    X0 = _points(plant, loop.Abar.shape[0], b)
    cases = {
        "LTI, 200 samples": (lambda X: propagate(step, X, 200), 5),
        "LTP phase grid, 16 x 300 samples": (lambda X: grid.response(par, TH, X), 2),
        "nonlinear, 200 samples": (lambda X: nl.response(par, TH, X), 2),
    }
    for name, (fn, repeat) in cases.items():
        batch, _ = best_of(lambda: fn(X0), repeat=repeat)
        single, _ = best_of(lambda: [fn(x) for x in X0], repeat=repeat)
        print(f"{name}: {b} states batched {batch * 1e3:8.1f} ms, one at a time {single * 1e3:8.1f} ms, "
              f"ratio {single / batch:.2f}x")


if __name__ == "__main__":
    main()
