"""The embedded C of the shipped proto-pd design: operations, instructions and time per sample.

For ``double`` and ``float``: the operation count per ``step`` the generator states in the
header, the instructions per ``step`` measured by ``valgrind --tool=callgrind`` (only inside
the step function, when valgrind is installed), and the time per ``step`` of a C loop of
``--steps`` samples (``-O2``, readings cycled from the recorded sensor samples of the
realistic loop's response so that nothing is constant-folded), against the Python controller's
per-sample NumPy recursion (what ``simulate_realistic`` runs) in the same process. Also the
generation time (plan and text; and ``export_c`` from the file, reading and validation
included).

Run: ``python benchmarks/bench_embedded.py [--steps 1000000] [--repeat 5]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from _timing import best_of  # noqa: E402
from mancal.embedded import STRICT_FLAGS, embedded_plan, export_c, find_c_compiler, generate_c  # noqa: E402
from mancal.synthesis.spec_design import design_from_spec  # noqa: E402
from mancal.simulation.realistic import simulate_realistic  # noqa: E402

_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"
#include "readings.h"

int main(int argc, char **argv)
{
    long steps = argc > 1 ? atol(argv[1]) : 1000000L;
    NAME_state s;
    NAME_real u[UNAME_M];
    volatile NAME_real sink = 0;
    struct timespec t0, t1;
    long k;
    NAME_init(&s, readings[0]);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < steps; ++k) {
        NAME_step(&s, readings[k % N_READINGS], u);
        sink += u[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.6f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)steps);
    return sink != sink;  /* a NaN command fails the run */
}
"""


def _readings_header(Y: np.ndarray, precision: str) -> str:
    rows = ",\n".join("    {" + ", ".join(repr(float(v)) for v in y) + "}" for y in Y)
    return (f"static const {precision} readings[{len(Y)}][{Y.shape[1]}] = {{\n{rows}\n}};\n"
            f"#define N_READINGS {len(Y)}\n")


def _build(plan, precision: str, folder: Path, Y: np.ndarray, cc: str) -> Path:
    name = f"pd_{precision}"
    for fname, text in generate_c(plan, precision=precision, name=name).items():
        (folder / fname).write_text(text)
    (folder / "readings.h").write_text(_readings_header(Y, precision))
    (folder / f"main_{precision}.c").write_text(_DRIVER.replace("UNAME", name.upper()).replace("NAME", name))
    exe = folder / f"bench_{precision}"
    # -O2 and no FMA contraction: the arithmetic the tests bound
    cmd = [cc, *STRICT_FLAGS, "-O2", "-ffp-contract=off", "-g", str(folder / f"main_{precision}.c"),
           str(folder / f"{name}.c"), "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"compiling the benchmark driver failed: {proc.stderr.strip()}")
    return exe


def _instructions(exe: Path, name: str, steps: int) -> float | None:
    """Instructions per call of ``NAME_step`` (callgrind, collection toggled on inside it)."""
    if shutil.which("valgrind") is None:
        return None
    out = exe.parent / f"callgrind.{exe.name}"
    proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                           f"--toggle-collect={name}_step", str(exe), str(steps)], capture_output=True, text=True)
    m = re.search(r"Collected\s*:\s*(\d+)", proc.stderr)
    return int(m.group(1)) / steps if m else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    cc = find_c_compiler()
    t0 = time.perf_counter()
    ctl = design_from_spec("proto-pd").controller
    print(f"proto-pd designed in {time.perf_counter() - t0:.2f} s (not part of the figures below)")
    res = simulate_realistic("prototype", ctl, 1e-4 * np.eye(8)[0], 0.1, substeps=1)
    Y = res.y_samples                                    # 1000 recorded sensor samples, cycled
    plan = embedded_plan(ctl)
    ops = plan.operations
    print(f"operations per step (generator): {ops['mul']} mul, {ops['add']} add, {ops['cmp']} cmp "
          f"(nk = {plan.nk}, q = {plan.q}, m = {plan.m}, delay {plan.delay_samples})")

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        src = ctl.write(folder / "proto-pd.json")
        for precision in ("double", "float"):
            t_gen, _ = best_of(lambda: generate_c(embedded_plan(ctl), precision=precision, name="pd"),
                               repeat=args.repeat, number=20)
            t_exp, _ = best_of(lambda: export_c(src, folder / "out", precision=precision, name="pd"),
                               repeat=args.repeat, number=5)
            print(f"{precision:6s} generation: plan + text {t_gen * 1e3:.2f} ms, export_c from the file "
                  f"{t_exp * 1e3:.2f} ms")

        # the Python controller's per-sample recursion (simulate_realistic's loop body)
        dc = ctl.discrete
        n_py = 20_000

        def python_steps():
            z = np.zeros(dc.nk)
            for k in range(n_py):
                y = Y[k % len(Y)]
                v = dc.C @ z + dc.D @ y
                z = dc.A @ z + dc.B @ y
            return v

        t_py, _ = best_of(python_steps, repeat=args.repeat)
        ns_py = t_py / n_py * 1e9
        print(f"Python NumPy recursion: {ns_py:.0f} ns per sample (baseline)")
        if cc is None:
            print("no C compiler: no C timings")
            return
        for precision in ("double", "float"):
            exe = _build(plan, precision, folder, Y, cc)
            times = [float(subprocess.run([str(exe), str(args.steps)], check=True, capture_output=True,
                                          text=True).stdout) for _ in range(args.repeat)]
            ns = min(times)
            ir = _instructions(exe, f"pd_{precision}", 10_000)
            ir_text = f"{ir:.1f} instructions per step (callgrind)" if ir is not None else "valgrind not installed"
            print(f"{precision:6s} C step: {ns:.2f} ns per sample (best of {args.repeat} loops of {args.steps}), "
                  f"{ns_py / ns:.0f}x the Python recursion; {ir_text}")


if __name__ == "__main__":
    main()
