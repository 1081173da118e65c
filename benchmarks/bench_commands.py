"""The commands on the one realistic-loop simulator, against the reference path, same process.

1. ``mancal simulate --controller F`` (the thesis's PD2p written to a file, x0 = 1e-4 e1, the
   default horizon 0.02 s, the three models): the simulations of the command as it runs them
   (:func:`mancal.simulation.realistic.simulate_realistic`) against the same three runs of the
   Python reference (:func:`mancal.simulation.realistic_reference.simulate_realistic_reference`,
   DOP853 per sample, the path the command took before), and the deviation of the current
   peaks relative to their range.
2. The whole command in this process (argument parsing, file, simulations, printing).
3. With ``--reproduce DIR``: ``mancal reproduce`` of this checkout and of the checkout at DIR
   (its own virtual environment, ``DIR/.venv/bin/mancal``), one after the other, CPU seconds
   of the child processes (the machine is shared: wall time is printed too).

Each figure is the best of ``--repeat`` rounds (CPU seconds; wall in parentheses).

Run: python benchmarks/bench_commands.py [--repeat 3] [--reproduce /path/to/baseline/checkout]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _best(fn, repeat: int):
    best_c, best_w, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        best_c, best_w = min(best_c, time.process_time() - c), min(best_w, time.perf_counter() - w)
    return best_c, best_w, out


def _child_cpu(cmd: list[str], env: dict) -> tuple[float, float, int]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w = time.perf_counter()
    rc = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
    wall = time.perf_counter() - w
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall, rc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--reproduce", metavar="DIR", help="baseline checkout with its own .venv")
    args = ap.parse_args()

    from mancal.cli.main import main as cli
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization
    from mancal.model.systems import load_system
    from mancal.simulation.realistic import simulate_realistic
    from mancal.simulation.realistic_reference import simulate_realistic_reference

    proto = load_system("prototype")
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733], system="prototype")
    x0, T, models = 1e-4 * np.eye(8)[0], 0.02, ("lti", "ltp", "nonlinear")

    def one() -> dict:
        return {m: simulate_realistic(proto, ctl, x0, T, model=m) for m in models}

    def ref() -> dict:
        return {m: simulate_realistic_reference(proto, ctl, x0, T, model=m) for m in models}

    c_new, w_new, new = _best(one, args.repeat)
    c_ref, w_ref, old = _best(ref, args.repeat)
    dev = max(float(np.max(np.abs(new[m].max_abs_input - old[m].max_abs_input)
                           / np.max(np.abs(old[m].i)))) for m in models)
    print(f"simulate --controller, simulations (3 models, {T:g} s): {c_new:.3f} s CPU ({w_new:.3f} s wall) "
          f"against the reference's {c_ref:.3f} s ({w_ref:.3f} s): {c_ref / c_new:.1f}x; current peaks "
          f"{dev:.1e} of their range apart")
    for m in models:
        c1, w1, _ = _best(lambda: simulate_realistic(proto, ctl, x0, T, model=m), args.repeat)
        c2, w2, _ = _best(lambda: simulate_realistic_reference(proto, ctl, x0, T, model=m), args.repeat)
        print(f"  {m:9s}: {c1:.3f} s CPU ({w1:.3f} s wall) against {c2:.3f} s ({w2:.3f} s): {c2 / c1:.1f}x")
    with tempfile.TemporaryDirectory() as tmp:
        path = ctl.write(Path(tmp) / "pd2p.json")

        def command() -> int:
            with contextlib.redirect_stdout(io.StringIO()):
                return cli(["simulate", "--controller", str(path)])

        c_cmd, w_cmd, rc = _best(command, args.repeat)
        print(f"the whole command in this process: {c_cmd:.3f} s CPU ({w_cmd:.3f} s wall), exit {rc}")
    if args.reproduce:
        here = Path(__file__).resolve().parents[1]
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        with tempfile.TemporaryDirectory() as tmp:
            runs = {}
            for name, root in (("this checkout", here), ("baseline", Path(args.reproduce))):
                exe = str(root / ".venv" / "bin" / "mancal")
                runs[name] = _child_cpu([exe, "reproduce", "--out", str(Path(tmp) / name.replace(" ", "-"))], env)
            (c1, w1, r1), (c0, w0, r0) = runs["this checkout"], runs["baseline"]
            print(f"mancal reproduce: {c1:.1f} s CPU ({w1:.1f} s wall, exit {r1}) against the baseline's "
                  f"{c0:.1f} s CPU ({w0:.1f} s wall, exit {r0}): {c0 / c1:.2f}x")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
