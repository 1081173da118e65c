"""The embedded C of every controller kind: operations, instructions and time per sample.

Kinds: the shipped proto-pd design (the baseline of the ratios), proto-pd-notch (block
structure: proto-pd's filter free after a 240 Hz notch block), proto-pd with a force notch
composed at 300 rad/s (mancal.loop.notch), a decentralized PID with a 3 A limit (integrators:
the anti-windup's comparisons), and the ROSS example rotor's filtered PD and damping controller
(when ROSS is installed). For each, in ``double`` and ``float``: the operation count per ``step`` the
generator states in the header, the instructions per ``step`` measured by ``valgrind
--tool=callgrind`` (only inside the step function, when valgrind is installed), and the time per
``step`` of a C loop of ``--steps`` samples (``-O2``, readings cycled from the controller's own
closed-loop response so that nothing is constant-folded, the state restarted by ``init`` at each
cycle of 1000; a random walk for ROSS), against the
Python controller's per-sample NumPy recursion (what ``simulate_realistic`` runs) in the same
process. Also the generation time of proto-pd, and the software-in-the-loop run on the
nonlinear realistic loop (mancal.embedded.in_the_loop, the compiled plant interval) against
``simulate_realistic(..., model="nonlinear")``, per sample.

Run: ``python benchmarks/bench_embedded.py [--steps 1000000] [--repeat 5] [--no-ross]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from _timing import best_of  # noqa: E402
import mancal  # noqa: E402
from mancal.embedded import (STRICT_FLAGS, compile_controller, embedded_plan, export_c, find_c_compiler,  # noqa: E402
                             generate_c, simulate_in_the_loop)
from mancal.loop.augment import pid  # noqa: E402
from mancal.loop.controller import controller_from_parametrization  # noqa: E402
from mancal.loop.notch import notch_controller  # noqa: E402
from mancal.simulation.fast_realistic import FastRealisticLoop  # noqa: E402
from mancal.simulation.realistic import simulate_realistic  # noqa: E402
from mancal.synthesis.spec_design import design_from_spec  # noqa: E402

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
        /* the readings are a closed-loop response: restart the controller with them (an open-loop
           unstable controller, a notched one, would otherwise diverge on the repeated cycle) */
        if (k % N_READINGS == 0) NAME_init(&s, readings[0]);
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


def _build(plan, precision: str, folder: Path, Y: np.ndarray, cc: str, name: str) -> Path:
    name = f"{name}_{precision}"
    for fname, text in generate_c(plan, precision=precision, name=name).items():
        (folder / fname).write_text(text)
    (folder / f"readings_{name}.h").write_text(_readings_header(Y, precision))
    main = _DRIVER.replace('"readings.h"', f'"readings_{name}.h"').replace("UNAME", name.upper()).replace("NAME", name)
    (folder / f"main_{name}.c").write_text(main)
    exe = folder / f"bench_{name}"
    # -O2 and no FMA contraction: the arithmetic the tests bound
    cmd = [cc, *STRICT_FLAGS, "-O2", "-ffp-contract=off", "-g", str(folder / f"main_{name}.c"),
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


def _kinds(pd, with_ross: bool) -> dict:
    """name -> (controller, readings (K, q))."""
    proto = mancal.load_system("prototype")
    kinds = {"proto-pd": pd,
             "proto-pd-notch": design_from_spec("proto-pd-notch").controller,
             "force notch": notch_controller(proto, pd, 300.0, mode="force", gain=60.0).controller,
             "PID 3 A": _with_limit(controller_from_parametrization(
                 pid(4, 4, tau=1e-4), np.tile([-11155.7, -21.733, -2.0e5], 4), system="prototype"), 3.0)}
    out = {k: (c, simulate_realistic("prototype", c, 1e-4 * np.eye(8)[0], 0.1, substeps=1).y_samples)
           for k, c in kinds.items()}
    if with_ross:
        try:
            rc, dc = _ross_controllers()
        except ImportError:
            print("ROSS not installed: no flexible-rotor figures")
        else:
            walk = 2e-6 * np.cumsum(np.random.default_rng(11).standard_normal((1000, rc.q)), axis=0)
            out["ROSS filtered PD"] = (rc, walk)
            out["ROSS damping controller"] = (dc, walk)
    return out


def _with_limit(ctl, limit: float):
    amp = dataclasses.replace(ctl.loop.amplifier, current_limit=limit)
    return dataclasses.replace(ctl, loop=dataclasses.replace(ctl.loop, amplifier=amp))


def _ross_controllers():
    """The ROSS example rotor's filtered PD and its damping controller (an observer controller per
    bearing plane, 24 states each, exported in its real modal realization)."""
    import warnings

    from mancal.interop.ross import (BearingCoefficients, design_damping_controller, design_filtered_pd,
                                     example_rotor, rotor_plant)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    bearings = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    flex = rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)
    return design_filtered_pd(flex).controller, design_damping_controller(flex).controller


def _python_ns(ctl, Y: np.ndarray, repeat: int) -> float:
    """ns per sample of the Python controller's recursion (simulate_realistic's loop body)."""
    dc = ctl.discrete
    n_py = 20_000

    def python_steps():
        z = np.zeros(dc.nk)
        for k in range(n_py):
            y = Y[k % len(Y)]
            v = dc.C @ z + dc.D @ y
            z = dc.A @ z + dc.B @ y
        return v

    return best_of(python_steps, repeat=repeat)[0] / n_py * 1e9


def _in_the_loop(pd, folder: Path, repeat: int) -> None:
    """Software in the loop on the nonlinear plant against the Python loop, per sample."""
    x0, T = 1e-4 * np.eye(8)[0], 0.1
    code = compile_controller(embedded_plan(pd), folder, name="pd_sil")
    simulate_in_the_loop("prototype", pd, code, x0, 0.001, cache_dir=folder)        # compile the plant once
    t_sil, res = best_of(lambda: simulate_in_the_loop("prototype", pd, code, x0, T, cache_dir=folder),
                         repeat=repeat)
    loop = FastRealisticLoop("prototype", pd, model="nonlinear", compiled=True, cache_dir=folder)
    t_py, ref = best_of(lambda: simulate_realistic("prototype", pd, x0, T, model="nonlinear", loop=loop),
                        repeat=repeat)
    K = len(res.t_samples)
    dev = float(np.max(np.abs(res.x - ref.x)) / np.max(np.abs(ref.x)))
    print(f"in the loop, nonlinear plant, proto-pd, {K} samples: C controller + compiled plant interval "
          f"{t_sil / K * 1e6:.1f} us per sample, simulate_realistic (compiled sample function) "
          f"{t_py / K * 1e6:.1f} us per sample ({t_sil / t_py:.1f}x); largest state deviation {dev:.1e} of "
          "its range")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-ross", action="store_true", help="skip the ROSS rotor (its design takes seconds)")
    args = ap.parse_args()
    cc = find_c_compiler()
    t0 = time.perf_counter()
    ctl = design_from_spec("proto-pd").controller
    kinds = _kinds(ctl, not args.no_ross)
    print(f"controllers designed in {time.perf_counter() - t0:.2f} s (not part of the figures below)")

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        src = ctl.write(folder / "proto-pd.json")
        for precision in ("double", "float"):
            t_gen, _ = best_of(lambda: generate_c(embedded_plan(ctl), precision=precision, name="pd"),
                               repeat=args.repeat, number=20)
            t_exp, _ = best_of(lambda: export_c(src, folder / "out", precision=precision, name="pd"),
                               repeat=args.repeat, number=5)
            print(f"proto-pd {precision:6s} generation: plan + text {t_gen * 1e3:.2f} ms, export_c from the file "
                  f"{t_exp * 1e3:.2f} ms")
        base: dict[str, float] = {}
        for label, (c, Y) in kinds.items():
            plan = embedded_plan(c)
            ops = plan.operations
            ops_pd = embedded_plan(ctl).operations
            print(f"{label}: nk = {plan.nk}, q = {plan.q}, m = {plan.m}, integrators {len(plan.integrators)}, "
                  f"limit {plan.command_limit}; per step {ops['mul']} mul, {ops['add']} add, {ops['cmp']} cmp "
                  f"({(ops['mul'] + ops['add']) / (ops_pd['mul'] + ops_pd['add']):.1f}x proto-pd's mul + add)")
            ns_py = _python_ns(c, Y, args.repeat)
            print(f"  Python NumPy recursion: {ns_py:.0f} ns per sample")
            if cc is None:
                continue
            for precision in ("double", "float"):
                slug = re.sub(r"[^a-z0-9]", "_", label.lower())
                exe = _build(plan, precision, folder, Y, cc, slug)
                times = [float(subprocess.run([str(exe), str(args.steps)], check=True, capture_output=True,
                                              text=True).stdout) for _ in range(args.repeat)]
                ns = min(times)
                base.setdefault(precision, ns)
                ir = _instructions(exe, f"{slug}_{precision}", 10_000)
                ir_text = f"{ir:.1f} instructions per step (callgrind)" if ir is not None else "no valgrind"
                print(f"  {precision:6s} C step: {ns:.2f} ns per sample ({ns / base[precision]:.1f}x proto-pd; "
                      f"best of {args.repeat} loops of {args.steps}), {ns_py / ns:.0f}x faster than the Python "
                      f"recursion; {ir_text}")
        if cc is None:
            print("no C compiler: no C timings")
            return
        _in_the_loop(ctl, folder, args.repeat)


if __name__ == "__main__":
    main()
