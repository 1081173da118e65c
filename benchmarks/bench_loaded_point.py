"""Cost of the loaded operating point: Newton and the linearisation there, against the centre model.

Derives the shipped ``eight_pole_horizontal`` machine (gravity along -y) and ``eight_pole_rotor``
(the same rotor, no loads) into temporary packages once, then times in the same process, best
of several rounds:

- ``centre``: building today's design model of the unloaded package, ``load_system(DIR)``
  (``PackagePlant``, ``A(p)``, ``B(p)``);
- ``loaded``: ``load_system(DIR)`` of the loaded package (``LoadedPlant``: the Newton solve of
  the operating inputs, the limit check at the operating point and the Jacobians there);
- ``newton``: the Newton solve alone (``operating_point``);
- ``capacity``: the remaining load capacity of every bearing in four directions (what
  ``mancal model`` adds), for scale.

Prints each time and its ratio to ``centre``.

    python benchmarks/bench_loaded_point.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def _derive(name: str, folder: Path) -> Path:
    from mancal.derive.package import package_files

    folder.mkdir(parents=True, exist_ok=True)
    for fname, text in package_files(name).items():
        (folder / fname).write_text(text)
    return folder


def main() -> None:
    import mancal
    from mancal.model.operating_point import operating_point, remaining_capacity

    with tempfile.TemporaryDirectory() as tmp:
        centre_dir = _derive("eight_pole_rotor", Path(tmp) / "centre")
        loaded_dir = _derive("eight_pole_horizontal", Path(tmp) / "loaded")
        mancal.load_system(centre_dir)     # warm-up: package import and verification caches
        system = mancal.load_system(loaded_dir)
        base = system.plant.base
        t_centre, _ = best_of(lambda: mancal.load_system(centre_dir), repeat=7)
        t_loaded, _ = best_of(lambda: mancal.load_system(loaded_dir), repeat=7)
        t_newton, op = best_of(lambda: operating_point(base), repeat=7, number=20)
        t_cap, _ = best_of(lambda: remaining_capacity(base, op), repeat=3)
    print(f"eight_pole_horizontal: u_op = {', '.join(f'{n} = {v:.5g} A' for n, v in zip(system.input_names, op.u))} "
          f"({op.iterations} Newton step(s), {op.residual:.2g} m/s^2 left)")
    print(f"{'what':44s} {'time':>10s} {'/ centre':>9s}")
    for what, t in (("centre model: load_system (no loads)", t_centre),
                    ("loaded model: load_system (Newton + Jacobians)", t_loaded),
                    ("Newton solve alone", t_newton),
                    ("remaining capacity, 2 bearings x 4 directions", t_cap)):
        print(f"{what:44s} {1e3 * t:8.2f} ms {t / t_centre:9.2f}")


if __name__ == "__main__":
    main()
