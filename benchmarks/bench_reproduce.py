"""What ``mancal reproduce`` spends its time on, and the LTP phase check the old way against the
new way in the same process (``python benchmarks/bench_reproduce.py [--report]``).

The phase-robust spec proto-pd-current-ltp dominates the report: its LTP rows over a 16-phase
grid with the Lipschitz margin (mancal.loop.phase_grid) and its simulation check at 64 start
phases. Measured here, each as best of a few rounds (CPU seconds of this process, and wall):

- the grid's response with first and second theta derivatives: the stacked recursion of
  PhaseStep run by mancal.loop.response.propagate (the old way) against the column kernel of
  PeriodicPhaseGrid.response, and that response over the 65 samples the design's rows in use
  need against the whole 301;
- the transitions of the 16-phase grid and of its 64-phase check, and of the realistic loop's
  64 start phases: computed phase by phase (the old way) against one table shared modulo the
  ripple period (mancal.loop.periodic.PeriodicTransitions).

With ``--report`` the report itself is built once into a temporary folder (every section in
turn, ``jobs = 1``) and each stage's seconds are printed.
"""
from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

from _timing import best_of
from mancal.loop.periodic import PeriodicTransitions, interval_transitions, time_varying_input
from mancal.loop.response import propagate
from mancal.loop.spec import load_spec
from mancal.model.systems import load_system
from mancal.simulation.fast_realistic import FastRealisticLoop
from mancal.synthesis.spec_design import DesignSetup


def _cpu_best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def _line(what: str, old: float, new: float) -> None:
    print(f"{what:58s} old {old * 1e3:8.1f} ms  new {new * 1e3:8.1f} ms  ratio {old / new:5.1f}x")


def phase_check() -> None:
    spec = load_spec("proto-pd-current-ltp")
    system = load_system(spec.system)
    setup = DesignSetup(spec, system, True)
    grid = setup.periodic_loop(spec.current.ltp_horizon_s, spec.current.phases)
    par, theta, x0 = setup.par, setup.theta0, setup.x0
    z0 = np.r_[x0, np.zeros(x0.size)]
    h = 0.5 * grid.spacing

    def old_response():
        r = propagate(grid.phase_step(par, theta), z0, second=True)
        n = x0.size
        return [np.stack([A[..., :n] + h * A[..., n:], A[..., :n] - h * A[..., n:]], axis=1)
                for A in (r.X, r.dX, r.d2X)]

    print(f"proto-pd-current-ltp: {len(grid.loops)} phases x {grid.steps + 1} samples, p = {par.size} "
          "(CPU, best of 3)")
    _line("grid response, 2nd derivatives (propagate -> columns)",
          _cpu_best(old_response), _cpu_best(lambda: grid.response(par, theta, x0, second=True)))
    _line("grid response, 2nd derivatives (301 -> 65 samples)",
          _cpu_best(lambda: grid.response(par, theta, x0, second=True)),
          _cpu_best(lambda: grid.response(par, theta, x0, second=True, steps=64)))

    plant, Bt, P, Ts = setup.plant, time_varying_input(system), system.plant.period, spec.loop.digital.Ts
    starts = [P * np.arange(n) / n for n in (16, 64)]
    steps = grid.steps

    def old_grid():
        for t0s in starts:
            for t in t0s:
                interval_transitions(plant, Bt, t + Ts * np.arange(steps), Ts)

    def new_grid():
        table = PeriodicTransitions(plant, Bt, Ts, P)
        for t0s in starts:
            table.sequences(t0s, steps)
    _line("grid transitions, 16 + 64 phases (per phase -> table)", _cpu_best(old_grid, 1), _cpu_best(new_grid, 1))

    ctl = setup_controller(setup)
    loop = FastRealisticLoop(system, ctl, model="ltp")
    sub = loop.substeps
    hs, rp = Ts / sub, replace(loop.plant, B=loop.Br)
    L = 125                                     # samples of a whole number of ripple periods (3 P)
    t64 = starts[1]

    def old_sim():
        for t in t64:
            interval_transitions(rp, Bt, t + hs * np.arange(L * sub), hs, loop.magnus_steps)

    def new_sim():
        table = PeriodicTransitions(rp, Bt, hs, P, loop.magnus_steps)
        for t in t64:
            table.sequences([t], L * sub)
    _line("realistic-loop LTP transitions, 64 phases (per phase -> table)", _cpu_best(old_sim, 1),
          _cpu_best(new_sim, 1))


def setup_controller(setup):
    from mancal.loop.controller import controller_from_parametrization

    return controller_from_parametrization(setup.cpar, setup.theta0, loop=setup.spec.loop,
                                           system=setup.system.name, discrete_par=setup.par)


def report_stages() -> None:
    from mancal.report.beyond import beyond_section
    from mancal.report.machine import machine_section
    from mancal.report.structured import structured_section
    from mancal.report.thesis import build_report

    marks: list[tuple[float, float, str]] = []

    def progress(msg: str) -> None:
        marks.append((time.perf_counter(), time.process_time(), msg))

    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as out:
        c0, t0 = time.process_time(), time.perf_counter()
        build_report(out, progress=progress, extra_sections=(structured_section, beyond_section, machine_section),
                     jobs=1)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ends = [(t, c) for t, c, _ in marks[1:]] + [(t0 + wall, c0 + cpu)]
    slow = sorted(((e[1] - c, e[0] - t, m) for (t, c, m), e in zip(marks, ends)), reverse=True)
    print(f"mancal reproduce (jobs = 1): {wall:.1f} s wall, {cpu:.1f} s CPU; the steps of most CPU:")
    for dc, dt, msg in slow[:12]:
        print(f"  {dc:6.2f} s CPU {dt:6.2f} s wall  {msg}")


if __name__ == "__main__":
    t, _ = best_of(phase_check, repeat=1)
    print(f"(phase check benchmark {t:.1f} s)")
    if "--report" in sys.argv[1:]:
        report_stages()
