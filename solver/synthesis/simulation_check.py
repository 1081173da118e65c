"""The simulation check of a spec design: the realistic loop simulated from the spec's initial set.

Limits on the time-periodic model (``model = "ltp"`` or ``"both"`` in a spec's ``current`` or
``gap`` table) bound the sampled LTV loop's response over the LTP horizon only. With a
``verify_model`` the realistic loop (:mod:`mancal.simulation.fast_realistic`, one batched run
per model from every initial point of the limits) is simulated and, while a peak exceeds the
limit, the LTP rows are tightened (:func:`tighten_ltp_rows`); the final check on the three
models over twice the horizon is :func:`simulation_check` (SPEC 9.3). Used by
:func:`mancal.synthesis.spec_design.design_from_spec`; the simulations are a higher layer, imported when
run.

Examples
--------
>>> from mancal.loop.spec import load_spec
>>> from mancal.synthesis.simulation_check import ltp_tables
>>> [k for k, _ in ltp_tables(load_spec("proto-pd-current-ltp"))]
['current']
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Mapping, cast

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.constraint_specs import CurrentLimitSpec, GapLimitSpec, OutputLimitSpec
from mancal.loop.phase_grid import ripple_period
from mancal.model.plant import operating_offsets
from mancal.simulation.fast_realistic import FastRealisticLoop
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.realistic_compiled import c_compiler
from mancal.simulation.simulate import physical_limits

__all__ = ["ltp_tables", "limit_values", "simulated_peaks", "peak_ratios", "simulation_check", "tighten_ltp_rows"]


def ltp_tables(spec: Any) -> list[tuple[str, OutputLimitSpec]]:
    """The spec's limits (``current``, ``gap``) that hold on a time-varying model (LTP, nonlinear).

    Examples
    --------
    >>> from mancal.loop.spec import load_spec
    >>> from mancal.synthesis.simulation_check import ltp_tables
    >>> ltp_tables(load_spec("proto-pd"))
    []
    """
    return [(k, t) for k, t in (("current", spec.current), ("gap", spec.gap)) if t is not None and t.time_varying]


def limit_values(setup: Any) -> dict[str, float]:
    """The spec's physical limit of each kind (A for the currents, m for the gap)."""
    out = {}
    for kind, t in ltp_tables(setup.spec):
        if isinstance(t, CurrentLimitSpec):
            out[kind] = t.amperes(setup.system, setup.spec.source)
        else:

            out[kind] = float(cast(GapLimitSpec, t).fraction * physical_limits(setup.system, contact="axis").gap)
    return out


def simulated_peaks(setup: Any, ctl: Any, models: tuple[str, ...], t_end: float,
                    phases: int = 1) -> dict[str, Any]:
    """``max |i|``, ``max |u_op + i|`` and ``max |z_B|`` of the realistic-loop simulations from
    every initial point of the LTP limits (the spec's initial set), per model: one batched run
    per model and, on the time-varying models, per ripple start phase (``phases`` of them over
    one period).

    Each model's entry has ``max_abs_input`` (the coil currents ``i`` of the loop, A, per
    input: deviations from ``u_op`` on a loaded package), ``max_abs_total_current`` (``u_op + i``,
    what the current limit bounds; equal to ``max_abs_input`` at the centre), ``loaded`` (the
    plant is linearised at a loaded operating point) and ``max_abs_bearing_displacement``, or
    ``error``; and ``points``, ``phases``."""

    lim = setup.limits(tuple(k for k, _ in ltp_tables(setup.spec)))
    points = {pt.tobytes(): pt for pl in lim["periodic"] for pt in pl.points}
    X0 = np.array([pt[: setup.plant.n] for pt in points.values()])
    loaded = bool(np.any(operating_offsets(setup.system.plant)[1]))       # the limit is on u_op + i
    out: dict[str, Any] = {}
    dc = ctl.discrete
    base = None if dc is None else (float(t_end), int(phases), setup.spec.initial_state, X0.tobytes(),
                                    dc.delay_samples) + tuple(np.asarray(M).tobytes() for M in (dc.A, dc.B, dc.C, dc.D))
    for model in models:
        # the same controller simulated before (the last tightening round's is the final one): its peaks
        key = None if base is None else (model,) + base
        if key is not None and key in setup.sim_peaks:
            out[model] = setup.sim_peaks[key]
            continue
        try:
            if ctl.loop.digital is None:        # a continuous controller: integrated with the plant
                runs = [simulate_realistic(setup.system, ctl, x0, t_end, model=model,
                                           controller_init=setup.spec.initial_state) for x0 in X0]
                out[model] = {"max_abs_input": np.max([r.max_abs_input for r in runs], axis=0).tolist(),
                              "max_abs_total_current": np.max([r.max_abs_total_current for r in runs],
                                                              axis=0).tolist(),
                              "loaded": loaded,
                              "max_abs_bearing_displacement": (
                                  None if runs[0].max_abs_bearing_displacement is None else
                                  np.max([r.max_abs_bearing_displacement for r in runs], axis=0).tolist())}
                continue
            prev = setup.sim_loops.get(model)
            # many short nonlinear runs (one per start phase) pay for the compiled sample function
            # that one of them alone would not reach
            many = model == "nonlinear" and phases > 1 and c_compiler() is not None
            loop = (FastRealisticLoop(setup.system, ctl, model=model, compiled=True if many else None)
                    if prev is None else prev.with_controller(ctl))
            setup.sim_loops[model] = loop
            # a plant without ripple (a DC-biased package) is the same at every start phase
            period = getattr(setup.system.plant, "period", None)
            starts = [0.0] if model == "lti" or phases <= 1 or period is None else \
                [j * ripple_period(setup.system) / phases for j in range(phases)]
            runs = [loop.simulate(X0, t_end, controller_init=setup.spec.initial_state, store="summary", t0=t0)
                    for t0 in starts]
        except (ArgumentError, NumericalError) as exc:
            out[model] = {"error": str(exc)}
            continue
        diverged = [e for r in runs for ev in r.events for e in ev if e.kind == "diverged"]
        if diverged:
            out[model] = {"error": f"the {model} simulation left the finite numbers at t = {diverged[0].time:.6g} s"}
            continue
        bearing = [r.max_abs_bearing_displacement for r in runs if r.max_abs_bearing_displacement is not None]
        out[model] = {"max_abs_input": np.max([np.max(r.max_abs_input, axis=0) for r in runs], axis=0).tolist(),
                      "max_abs_total_current": np.max([np.max(r.max_abs_total_current, axis=0) for r in runs],
                                                      axis=0).tolist(),
                      "loaded": loaded,
                      "max_abs_bearing_displacement": (np.max([np.max(b, axis=0) for b in bearing], axis=0).tolist()
                                                       if bearing else None)}
        if key is not None:
            setup.sim_peaks[key] = out[model]
    out["points"] = len(points)
    out["phases"] = phases
    return out


def peak_ratios(entry: Mapping[str, Any], limits: Mapping[str, float]) -> dict[str, float]:
    """Simulated peak / limit of each kind (``inf`` when the simulation failed).

    The current's peak is of the total current ``u_op + i`` (``max_abs_total_current``; an entry
    without it, of a plant at the centre, has its ``max_abs_input``), the gap's of ``|z_B|``.

    Examples
    --------
    >>> from mancal.synthesis.simulation_check import peak_ratios
    >>> peak_ratios({"max_abs_input": [0.5, 1.17]}, {"current": 1.17})
    {'current': 1.0}
    >>> peak_ratios({"error": "diverged"}, {"current": 1.17})
    {'current': inf}
    """
    if "error" in entry:
        return {k: math.inf for k in limits}
    out = {}
    for kind, lim in limits.items():
        v = (entry.get("max_abs_total_current", entry.get("max_abs_input")) if kind == "current"
             else entry["max_abs_bearing_displacement"])
        out[kind] = math.inf if v is None else float(np.max(v)) / lim
    return out


def simulation_check(setup: Any, ctl: Any) -> dict:
    """The LTI, LTP and nonlinear realistic-loop simulations from the initial points of the
    limits on the time-periodic model, over twice the LTP horizon: the check SPEC 9.3 asks for
    (there is no proof after the horizon, nor on the nonlinear model)."""
    t_end = 2.0 * max(max(t.ltp_horizon_s, t.nonlinear_horizon_s) for _, t in ltp_tables(setup.spec))
    limits = limit_values(setup)
    t0 = time.perf_counter()
    phases = max(t.verify_phases for _, t in ltp_tables(setup.spec))
    sims = simulated_peaks(setup, ctl, ("lti", "ltp", "nonlinear"), t_end, phases)
    models: dict[str, Any] = {}
    for model in ("lti", "ltp", "nonlinear"):
        entry = dict(sims[model])
        if "error" not in entry:
            r = peak_ratios(entry, limits)
            entry["limits"] = dict(limits)
            entry["within_limits"] = bool(all(v <= 1.0 for v in r.values()))
        models[model] = entry
    return {"t_end_s": t_end, "points": sims["points"], "phases": phases, "models": models,
            "time_s": time.perf_counter() - t0,
            "ltp_limit_scale": dict(setup.ltp_scale),
            "note": "the LTP rows hold at the samples over the LTP horizon (between samples too for the "
                    "currents), at every ripple start phase with phases >= 1 (grid + Lipschitz margin); after "
                    f"the horizon, and on the nonlinear model, there is no proof: these simulations at {phases} "
                    "start phases are the check (SPEC 9.3)"}


def tighten_ltp_rows(setup: Any, cons: Any, kinds: tuple[str, ...], make_controller: Any,
             say: Callable[[str], None] = lambda msg: None) -> tuple[Any, list[dict]]:
    """Tighten the LTP rows until the simulation on each limit's ``verify_model`` keeps the
    spec's limit: ``scale <- scale / ratio * (1 - 2e-3)`` and redesign from the last point."""
    spec = setup.spec
    tabs = [(k, t) for k, t in ltp_tables(spec) if t.verify_model != "none"]
    rounds: list[dict] = []
    if not tabs:
        return cons, rounds
    limits = {k: v for k, v in limit_values(setup).items() if k in dict(tabs)}
    t_end = 2.0 * max(max(t.ltp_horizon_s, t.nonlinear_horizon_s) for _, t in tabs)
    max_rounds = max(t.verify_rounds for _, t in tabs)
    while True:
        ratios: dict[str, float] = {}
        say(f"{spec.source}: tightening round {len(rounds) + 1}: simulating "
            f"{', '.join(sorted({t.verify_model for _, t in tabs}))}")
        for kind, t in tabs:
            model = t.verify_model
            sim = simulated_peaks(setup, make_controller(cons.theta), (model,), t_end, t.verify_phases)[model]
            ratios[kind] = peak_ratios(sim, {kind: limits[kind]})[kind]
        rounds.append({"ltp_limit_scale": dict(setup.ltp_scale), "cost": cons.J,
                       "simulated_peak_over_limit": dict(ratios)})
        bad = {k: r for k, r in ratios.items() if r > 1.0}
        if not bad:
            return cons, rounds
        if len(rounds) > max_rounds or any(not math.isfinite(r) for r in bad.values()):
            names = ", ".join(f"{k} ({r:.4g} x its limit on {dict(tabs)[k].verify_model})" for k, r in bad.items())
            raise NumericalError(f"{spec.source}: the {names} is still over its limit after "
                                 f"{len(rounds) - 1} tightening rounds of the LTP rows")
        for k, r in bad.items():
            setup.ltp_scale[k] *= (1.0 - 2e-3) / r
        cons = setup.design(cons.theta, kinds)
