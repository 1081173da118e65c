"""Cost of the coil equation on the shipped 8-pole rotor's package, against the force it sits beside.

Times, best of five, the generated ``flux_linkage_jacobian_a`` (the coil equation's ``L`` and
``d psi/dq``) against ``force_jacobian_a`` (the rotor's side of the same network), for one point
(the scalar path) and a batch of 1000 points; the coil equation's current rates
(:meth:`BearingCoils.current_rate`, a Jacobian and a 4x4 solve); and the saturated current
step of ``tests/test_coils.py`` (:func:`simulate_coil_drive`). Ratios are against the force
Jacobian measured in the same run.

    python benchmarks/bench_coil_equation.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def main() -> None:
    import mancal
    from mancal.derive.package import package_files
    from mancal.model.coils import CurrentLoop
    from mancal.simulation.coil_drive import simulate_coil_drive

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "eight"
        folder.mkdir()
        for name, text in package_files("eight_pole_rotor").items():
            (folder / name).write_text(text)
        system = mancal.load_system(folder)
        pkg, p = system.parameters.package, system.plant.packed
        coils = system.plant.coils.bearing("a")
        rng = np.random.default_rng(0)
        q1, i1 = np.array([1e-4, -5e-5]), np.array([2.5, 1.5, 2.0, 2.2])
        qb, ib = rng.uniform(-1e-4, 1e-4, (1000, 2)), rng.uniform(0.0, 4.0, (1000, 4))
        fj, lj = pkg.function("force_jacobian_a"), pkg.function("flux_linkage_jacobian_a")
        rows = []
        for label, args in (("one point", (q1, i1)), ("1000 points", (qb, ib))):
            t_f, _ = best_of(lambda: fj(*args, p), number=200 if label == "one point" else 5)
            t_l, _ = best_of(lambda: lj(*args, p), number=200 if label == "one point" else 5)
            t_r, _ = best_of(lambda: coils.current_rate(args[0], 0 * args[0], args[1], 0 * args[1]),
                             number=200 if label == "one point" else 5)
            rows.append((label, t_f, t_l, t_r))
        print(f"{'':12s} {'force_jacobian':>16s} {'flux_linkage_jacobian':>22s} {'current_rate':>16s}")
        for label, t_f, t_l, t_r in rows:
            print(f"{label:12s} {t_f * 1e6:13.1f} us {t_l * 1e6:13.1f} us ({t_l / t_f:4.2f}x) "
                  f"{t_r * 1e6:10.1f} us ({t_r / t_f:4.2f}x)")
        ch = system.plant.coils.channel("a.u_x")
        loop = CurrentLoop.for_bandwidth(ch.inductance, ch.resistance, 2 * np.pi * 1000.0, 150.0)
        t_s, res = best_of(lambda: simulate_coil_drive(coils, loop, coils.currents([1.0, 0.0]), 1.5e-3), repeat=3)
        bandwidth = loop.bandwidth(ch.inductance, ch.resistance) / (2 * np.pi)
        print(f"\nsaturated 1 A step of a.u_x, 1.5 ms (simulate_coil_drive): {t_s * 1e3:.0f} ms; "
              f"L = {ch.inductance * 1e3:.1f} mH, R = {ch.resistance:g} ohm, slew at 150 V "
              f"{ch.slew_rate(150.0):.0f} A/s, PI bandwidth {bandwidth:.0f} Hz, "
              f"leaves the limit at {res.switches[0][0] * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
