"""The prototype's runtime model: the package of thesis.toml (new) against the thesis pipeline (old).

The new runtime is ``ThesisPlant`` (``mancal.generated.prototype`` through
``mancal.model.prototype_map``); the old one is what ``ThesisPlant`` called before, the thesis
pipeline's ``mancal.generated`` at the thesis-packed vector. In the same process, best of five:

1. NumPy ``rhs`` and ``rhs_jacobian`` at one state and at 1000 states, ``B_t`` at one time;
2. ``A``, ``B`` at a batch of 2000 parameter sets (``state_space_batch``, the map included) and
   ``B_t`` at 50 sets x 64 times (``evaluate_batch``), as sweeps and the Floquet sweep call them;
3. the CasADi ``rhs`` and ``rhs_jacobian`` with the parameters bound (what the compiled
   simulations integrate): the SX instruction count, one call from Python, and 1000 points in
   one mapped call (the evaluation cost without Python's overhead);
4. the batched simulations (``mancal.simulation.fast.simulate_batch``) on the prototype with its
   PD2p gain: 1000 initial states of the time-periodic loop over 0.1 s (Floquet: DOP853 on the
   fundamental matrix, ``B_t`` per step) and 1 s of the nonlinear loop (CVODES on the CasADi
   ``rhs``), CPU time, best of four alternating runs; the old runtime is a ``ThesisPlant`` whose
   ``B_t``, ``rhs`` and ``casadi`` are the thesis pipeline's.

Each line gives old, new and new / old.

    python benchmarks/bench_prototype_runtime.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def _line(what: str, old: float, new: float, unit: str = "us", scale: float = 1e6) -> None:
    print(f"{what:<44} old {old * scale:10.2f} {unit}  new {new * scale:10.2f} {unit}  new/old {new / old:5.2f}")


def _numpy_lines(plant, gn, p, rng) -> None:
    x = np.concatenate([rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)])
    u = rng.uniform(-0.5, 0.5, 4)
    X = np.concatenate([rng.uniform(-1e-4, 1e-4, (1000, 4)), rng.uniform(-1e-2, 1e-2, (1000, 4))], axis=1)
    for what, old, new, number in (
            ("rhs, one state", lambda: gn.rhs(x, u, 1e-3, p), lambda: plant.rhs(x, u, 1e-3), 500),
            ("rhs_jacobian, one state", lambda: gn.rhs_jacobian(x, u, 1e-3, p),
             lambda: plant.rhs_jacobian(x, u, 1e-3), 500),
            ("B_t, one time", lambda: gn.B_t(p, 1e-3), lambda: plant.B_t(1e-3), 500),
            ("rhs, 1000 states", lambda: gn.rhs(X, u, 1e-3, p), lambda: plant.rhs(X, u, 1e-3), 20),
            ("rhs_jacobian, 1000 states", lambda: gn.rhs_jacobian(X, u, 1e-3, p),
             lambda: plant.rhs_jacobian(X, u, 1e-3), 5)):
        _line(what, best_of(old, number=number)[0], best_of(new, number=number)[0])


def _batch_lines(plant, gn, p, rng) -> None:
    P = p * rng.uniform(0.95, 1.05, (2000, p.size))
    t = np.linspace(0.0, 0.004, 64)
    _line("A, B at 2000 parameter sets", best_of(lambda: (gn.A(P), gn.B(P)), number=5)[0],
          best_of(lambda: plant.state_space_batch(P), number=5)[0], "ms", 1e3)
    Q = P[:50, None, :]
    _line("B_t at 50 sets x 64 times", best_of(lambda: gn.B_t(Q, t), number=5)[0],
          best_of(lambda: plant.evaluate_batch("B_t", Q, t), number=5)[0], "ms", 1e3)


def _casadi_lines(plant, gc, p, rng) -> None:
    from mancal.model.plant import bind_casadi

    x = np.concatenate([rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)])
    u = rng.uniform(-0.5, 0.5, 4)
    X = np.concatenate([rng.uniform(-1e-4, 1e-4, (4, 1000)), rng.uniform(-1e-2, 1e-2, (4, 1000))])
    U, T = rng.uniform(-0.5, 0.5, (4, 1000)), rng.uniform(0.0, 0.004, (1, 1000))
    for name in ("rhs", "rhs_jacobian"):
        old, new = bind_casadi(gc.function(name), p), plant.casadi(name)
        print(f"CasADi {name}: SX instructions old {old.n_instructions()}, new {new.n_instructions()}, "
              f"new/old {new.n_instructions() / old.n_instructions():.2f}")
        _line(f"CasADi {name}, one call", best_of(lambda: old(x, u, 1e-3), number=500)[0],
              best_of(lambda: new(x, u, 1e-3), number=500)[0])
        old_map, new_map = old.map(1000), new.map(1000)
        _line(f"CasADi {name}, 1000 points in one call", best_of(lambda: old_map(X, U, T), number=20)[0],
              best_of(lambda: new_map(X, U, T), number=20)[0])


def _old_plant_system(system):
    """The system with the old runtime: a ThesisPlant whose calls go to the thesis pipeline."""
    import dataclasses

    from mancal.model import evaluate, shipped
    from mancal.model.plant import bind_casadi

    gn = shipped.numpy_model

    class OldPlant(evaluate.ThesisPlant):
        def B_t(self, t):
            return np.asarray(gn.B_t(self.p, np.asarray(t, dtype=float)))

        def rhs(self, x, u, t):
            return np.asarray(gn.rhs(x, u, t, self.p))

        def casadi(self, name):
            key = ("casadi", name)
            if key not in self._cache:
                self._cache[key] = bind_casadi(shipped.casadi_model.function(name), self.p)
            return self._cache[key]

    old = dataclasses.replace(system)
    object.__setattr__(old, "plant", OldPlant(system.parameters))
    return old


def _simulation_lines(system) -> None:
    import time

    import mancal
    from mancal.simulation.fast import simulate_batch

    old = _old_plant_system(system)
    F = mancal.design(system, "pd2p").F
    X0 = np.zeros((1000, system.n))
    X0[:, 0] = np.linspace(-5e-5, 5e-5, 1000)
    x0 = 5e-5 * np.eye(system.n)[:1]
    for what, model, states, t_end in (("simulate_batch ltp, 1000 states, 0.1 s", "ltp", X0, 0.1),
                                       ("simulate_batch nonlinear, 1 state, 1 s", "nonlinear", x0, 1.0)):
        cpu = {"old": [], "new": []}
        for _ in range(4):
            for name, s in (("old", old), ("new", system)):
                c = time.process_time()
                simulate_batch(s, F, states, t_end, model=model)
                cpu[name].append(time.process_time() - c)
        _line(what + " (CPU)", min(cpu["old"]), min(cpu["new"]), "ms", 1e3)


def main() -> None:
    import mancal
    import mancal.generated.casadi_model as gc
    import mancal.generated.numpy_model as gn

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        system = mancal.load_system("prototype")
    plant = system.plant
    p = np.asarray(plant.packed)
    rng = np.random.default_rng(0)
    print(f"prototype runtime: old = mancal.generated (thesis pipeline), new = {type(plant).__name__} "
          "(mancal.generated.prototype through mancal.model.prototype_map)")
    _numpy_lines(plant, gn, p, rng)
    _batch_lines(plant, gn, p, rng)
    _casadi_lines(plant, gc, p, rng)
    _simulation_lines(system)


if __name__ == "__main__":
    main()
