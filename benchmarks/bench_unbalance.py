"""The synchronous response over 400 speeds (``python benchmarks/bench_unbalance.py``).

One line per loop: the 8-pole machine's package with LQR state feedback (the gyroscopic terms
follow the speed) and the prototype with its sampled PD2p controller on the realistic loop. The
baseline, timed in the same process, is python-control's ``frequency_response`` of the closed
loop re-assembled at every speed from the package re-evaluated there (``with_parameters``),
which is what one writes without the affine spin dependence.
"""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

import mancal
from mancal.analysis.unbalance import disturbance_input, grade_unbalance, synchronous_response
from mancal.derive.package import package_files
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization

from _timing import best_of

SPEEDS = 400


def _package() -> mancal.System:
    folder = Path(tempfile.mkdtemp()) / "eight_pole_rotor"
    folder.mkdir()
    for name, text in package_files("eight_pole_rotor").items():
        (folder / name).write_text(text)
    return mancal.load_system(folder)


def _baseline(system, F, imb, speeds) -> np.ndarray:
    import control

    Bd = np.hstack([disturbance_input(system, l) for l in imb.planes])
    out = []
    for w in speeds:
        A = system.with_parameters(**{"rotor.spin": float(w)}).A
        sys = control.ss(A + system.B @ F, Bd, np.eye(system.n), 0)
        out.append(control.frequency_response(sys, [w]).complex[:, :, 0] @ imb.forces(w).reshape(-1))
    return np.array(out)


def main() -> None:
    rotor = _package()
    F = mancal.design(rotor, "lqr").F
    imb = grade_unbalance(rotor, 2.5)
    w = np.linspace(0.1, 1.2, SPEEDS) * 3000 * math.pi / 30
    t_new, res = best_of(lambda: synchronous_response(rotor, imb, w, gain=F), repeat=3)
    t_base, X = best_of(lambda: _baseline(rotor, F, imb, w), repeat=1)
    err = float(np.max(np.abs(res.sensor - X[:, :4])) / np.max(np.abs(X[:, :4])))
    print(f"eight_pole_rotor LQR, {SPEEDS} speeds: {1e3 * t_new:.1f} ms; per-speed python-control baseline "
          f"{1e3 * t_base:.1f} ms (ratio {t_base / t_new:.1f}); largest difference {err:.1e} relative; "
          f"worst zone {res.worst_zone}, peak {1e6 * res.peak_displacement:.3g} um")
    proto = mancal.load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    wp = np.linspace(0.1, 1.2, SPEEDS) * proto.parameters.w_r
    imb_p = grade_unbalance(proto, 2.5)
    t_s, res_s = best_of(lambda: synchronous_response(proto, imb_p, wp, controller=ctl), repeat=3)
    Fp = mancal.design(proto, "pd2p").F
    t_c, res_c = best_of(lambda: synchronous_response(proto, imb_p, wp, gain=Fp), repeat=3)
    print(f"prototype sampled PD2p controller (24 states), {SPEEDS} speeds: {1e3 * t_s:.1f} ms; the state feedback "
          f"pd2p (8 states) {1e3 * t_c:.1f} ms (ratio {t_s / t_c:.1f}); peaks {1e6 * res_s.peak_displacement:.3g} "
          f"and {1e6 * res_c.peak_displacement:.3g} um, currents {res_s.peak_current:.3g} and "
          f"{res_c.peak_current:.3g} A")


if __name__ == "__main__":
    main()
