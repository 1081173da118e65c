"""``mancal simulate``: a design's closed loop on the averaged, time-periodic and nonlinear models.

Also resolves the gain source (``--law`` / ``--gain``) shared with ``mancal analyze``, whose flags
are in :mod:`mancal.cli.commands.simulate_args`.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mancal.analysis.unbalance import grade_unbalance, service_speed
from mancal.cli.commands._common import figure_output, parse_vector, print_json
from mancal.errors import ArgumentError, MancalWarning, NumericalError, ResourceError
from mancal.guards import SIMULATION_MAX_SAMPLES
from mancal.laws import dispatch
from mancal.laws.dispatch import load_gain, sign_convention_hint
from mancal.loop.controller import controller_loop, load_controller
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.plant import bias_drop_name
from mancal.model.systems import load_system
from mancal.plot.simulation import plot_responses
from mancal.simulation.budget import check_simulation_budget
from mancal.simulation.closed_loop import Limits, physical_limits
from mancal.simulation.events import contact_channel_name
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.simulate import simulate

# ----------------------------------------------------------------------------- gain source


def require_gain_source(args) -> None:
    """Refuse a call without ``--law``, ``--gain`` or ``--controller``."""
    if not (args.law or args.gain or getattr(args, "controller", None)):
        raise ArgumentError("one of the arguments --law --gain is required (or --controller FILE for an output "
                            "feedback on the realistic loop)")
    if getattr(args, "controller", None) and args.design_x0:
        raise ArgumentError("--design-x0 applies to --law (a controller read with --controller is not designed)")


def load_gain_file(path: str, m: int, n: int) -> np.ndarray:
    """Read a gain matrix (m, n) from ``.npy``, ``.csv`` or ``.json``; errors name ``--gain``."""
    return load_gain(path, (m, n), name="--gain")


def resolve_gain(args, system) -> tuple[np.ndarray, str]:
    """The gain from ``--law`` (designed now, as ``mancal design`` would) or ``--gain``.

    Returns the gain and a line saying where it came from. ``--law`` calls
    :func:`mancal.laws.dispatch.design` with the same defaults as ``mancal design LAW``
    (``--design-x0`` is passed as its ``x0``), so both commands design the same gain.
    """
    if args.gain:
        if args.design_x0:
            raise ArgumentError("--design-x0 applies to --law (a gain read with --gain is not designed)")
        return load_gain_file(args.gain, system.m, system.n), f"gain read from {args.gain}"
    x0, note = None, " (criterion tr(P)/n: no --design-x0)"
    if args.design_x0:
        x0 = parse_vector(args.design_x0, "--design-x0", system.n)
        note = f" (criterion x0' P x0 for --design-x0 {args.design_x0})"
    # looked up in its module when it runs, so that a replacement there is the one called
    d = dispatch.design(system, args.law, x0=x0)
    if not d.ok:
        # A design that did not converge or does not stabilize is never used as a gain.
        raise NumericalError(f"the {args.law} design failed ({d.message}); nothing to analyse")
    return np.asarray(d.F, dtype=float), f"{args.law} design{note}"


def warn_if_not_stabilizing(system, F, source: str) -> float:
    """Warn (one line on stderr) when ``A + B F`` is not Hurwitz; return its spectral abscissa."""
    absc = float(np.max(np.linalg.eigvals(system.A + system.B @ F).real))
    if absc >= 0:
        hint = sign_convention_hint(system, F)
        warnings.warn(f"the {source} does not stabilize the averaged model: spectral abscissa of A + B F "
                      f"is {absc:+.4g} 1/s, the response grows{'; ' + hint if hint else ''}", MancalWarning,
                      stacklevel=2)
    return absc


# ----------------------------------------------------------------------------- command


def _default_t_end(system, F) -> float:
    if system.is_physical:
        return 0.02
    absc = float(np.max(np.linalg.eigvals(system.A + system.B @ F).real))
    return 5 * math.log(100) / -absc if absc < 0 else 10.0


def run(args) -> int:
    # Everything that can be refused from the arguments alone is refused before any work.
    require_gain_source(args)
    if args.samples and not args.json:
        raise ArgumentError("--samples applies with --json only (the text output has no samples)")
    if args.controller:
        return _run_controller(args)
    extra = [f for k, f in (("controller_init", "--controller-init"), ("noise", "--noise"), ("seed", "--seed"))
             if getattr(args, k) is not None]
    if extra:
        raise ArgumentError(f"{', '.join(extra)} applies to --controller (the realistic loop) only")
    out = figure_output(args.out)
    system = load_system(args.system)
    imb = _unbalance(args, system)
    if args.contact != "radial" and not system.is_physical:
        raise ArgumentError("--contact applies to motor-bearing systems only")
    if args.model in ("ltp", "nonlinear") and not system.is_physical:
        raise ArgumentError(f"--model {args.model} needs a motor-bearing system; {system.name!r} is given by "
                            "its matrices (use --model lti)")
    x0 = parse_vector(args.x0, "--x0", system.n) if args.x0 else np.eye(system.n)[0] * 1e-4
    if args.t_end is not None:
        check_simulation_budget(system, args.t_end, flag="--t-end")
    F, source = resolve_gain(args, system)
    absc = warn_if_not_stabilizing(system, F, source)
    t_end = args.t_end if args.t_end is not None else _default_t_end(system, F)
    try:
        check_simulation_budget(system, t_end, F=F, flag="--t-end")
    except ResourceError as exc:
        if args.t_end is not None:
            raise
        raise ResourceError(f"{exc} (the default horizon, 5 decay times of the closed loop; give --t-end)") from None
    if args.model:
        models = [args.model]
    else:
        models = ["lti", "ltp", "nonlinear"] if system.is_physical else ["lti"]
    limits = physical_limits(system, args.contact) if system.is_physical else None
    terminal = {"contact": ("contact",), "any": True, "none": False}[args.stop]
    results = {m: simulate(system, F, x0, t_end, model=m, limits=limits, terminal=terminal, **imb.kwargs)
               for m in models}
    # A loaded system's commands are deviations du from its operating input u_op; its current
    # limit, the text and the plot speak of the total u_op + du.
    u_op = None if limits is None else limits.input_offset
    files = []
    if out is not None:
        label = args.law or Path(args.gain).stem
        totals = results if u_op is None else {m: dataclasses.replace(r, u=r.u + u_op) for m, r in results.items()}
        files = plot_responses({label: totals}, out, title=f"{system.name}: {source}",
                               gap=limits.gap if limits else None, state_names=system.state_names,
                               bias_current=limits.bias_current if limits else None, input_names=system.input_names)
    if args.json:
        print_json({
            "system": system.name, "gain_source": source, "F": F, "x0": x0, "t_end": t_end,
            "stabilizing": absc < 0, "spectral_abscissa": absc,
            "limits": None if limits is None else {
                "gap_m": limits.gap, "bias_current_A": limits.bias_current, "contact": limits.contact,
                "operating_input_A": None if u_op is None else dict(zip(system.input_names, u_op.tolist()))},
            "results": {m: r.to_dict(samples=args.samples) for m, r in results.items()},
            "unbalance": imb.to_dict(), "files": [str(f) for f in files],
        })
        return 0
    print(f"system {system.name}: {source}; t_end = {_quantity(t_end, 's')}")
    print(f"  x0: {_state_text(system, x0)}")
    if imb.text:
        print(f"  {imb.text}")
    for m, r in results.items():
        ev = _events_text(r.events, system, limits)
        if absc >= 0:
            ev += f"; the loop is UNSTABLE (spectral abscissa {absc:+.3g} 1/s)"
        peaks = _peaks_text(system, r.x, r.u, limits.bias_current if limits else None, u_op)
        print(f"  {m} ({r.method}): {peaks}, "
              f"|positions(t_end)| = {_quantity(np.linalg.norm(r.x[-1, : system.n // 2]), system.state_units[0])}; "
              f"{ev}")
    for f in files:
        print(f"wrote {f}")
    return 0


# ----------------------------------------------------------------------------- text output
# One unit system for every number printed: the system's own units (SI for a motor-bearing:
# s, m, m/s, A), named after the system's states and inputs.


def _quantity(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}" if unit else f"{value:.4g}"


def _state_text(system, x) -> str:
    """``x_c = 0.0001 m, ...`` for the nonzero entries of a state (all zero: ``0``)."""
    parts = [f"{name} = {_quantity(v, unit)}" for name, unit, v in zip(system.state_names, system.state_units, x)
             if v != 0]
    if not parts:
        return "all states 0"
    return ", ".join(parts) + ("" if len(parts) == system.n else " (the other states 0)")


def _solved(value: float, scale: float | None) -> float:
    """An operating input as solved: zero below ``1e-9`` of the bias current (the Newton solve
    balances the forces to ``1e-10`` of their scale; below that a printed digit means nothing)."""
    return 0.0 if scale is not None and abs(value) < 1e-9 * scale else float(value)


def _peaks_text(system, x, u, bias_current: float | None, u_op: np.ndarray | None = None) -> str:
    """Peak displacement (of the largest state) and peak current, by name, with units.

    ``u`` (N, m) are the commands; on a loaded system (``u_op`` (m,), its operating input) they
    are deviations and the peak, and its verdict against ``I_0``, are of the total ``u_op + u``.
    """
    p = system.n // 2 or system.n
    j = int(np.argmax(np.max(np.abs(x[:, :p]), axis=0)))
    total = np.asarray(u, dtype=float) if u_op is None else np.asarray(u, dtype=float) + u_op
    k = int(np.argmax(np.max(np.abs(total), axis=0)))
    peak_u = float(np.max(np.abs(total[:, k])))
    unit = system.input_units[k]
    notes = [] if u_op is None else [f"the total u_op + du, u_op = {_quantity(_solved(u_op[k], bias_current), unit)}"]
    if bias_current is not None:
        notes.append(f"within I_0 = {_quantity(bias_current, 'A')}" if peak_u < bias_current
                     else f"EXCEEDS I_0 = {_quantity(bias_current, 'A')}")
    within = f" ({'; '.join(notes)})" if notes else ""
    return (f"max|{system.state_names[j]}| = {_quantity(float(np.max(np.abs(x[:, j]))), system.state_units[j])}, "
            f"max|{system.input_names[k]}| = {_quantity(peak_u, unit)}{within}")


def _events_text(events, system, limits: Limits | None) -> str:
    """The events by channel name (an input, or a bearing for contact) with values and times in units."""
    if limits is None:
        return "no limits watched (a matrix system has none)"
    if not events:
        return "no limit reached"
    out = []
    for e in events:
        when = f"t = {_quantity(e.time, 's')}"
        if e.kind == "current":
            name, unit = system.input_names[e.channel], system.input_units[e.channel]
            if limits.input_offset is None:
                out.append(f"current: |{name}| reached I_0 ({name} = {_quantity(e.value, unit)}) at {when}")
            else:
                # The event's value is the command du; the limit is on the total current.
                u_op = _solved(limits.input_offset[e.channel], limits.bias_current)
                out.append(f"current: |{name}| reached I_0 ({name} = u_op + du = {_quantity(u_op + e.value, unit)}, "
                           f"u_op = {_quantity(u_op, unit)}) at {when}")
        elif e.kind == "voltage":             # a voltage amplifier's control voltage at the bus headroom
            name = system.input_names[e.channel]
            out.append(f"voltage: |v({name})| reached the bus headroom {_quantity(e.value, 'V')} at {when}")
        else:
            where, value = contact_channel_name(limits, e.channel), _quantity(e.value, system.state_units[0])
            out.append(f"contact: {where} = {value} at {when}" if limits.contact == "axis"
                       else f"contact at {where}: radial displacement {value} at {when}")
    return "; ".join(out)


# ----------------------------------------------------------------------------- realistic loop

#: Sample intervals an ODE model (ltp, nonlinear) may integrate in one call (about 3 ms each).
ODE_MAX_SAMPLES = 20_000


def _run_controller(args) -> int:
    """``simulate --controller FILE``: the realistic loop of the file's controller."""
    out = figure_output(args.out)
    _check_controller_flags(args)
    ctl = load_controller(args.controller)
    system = load_system(args.system)
    if ctl.system and ctl.system != system.name:
        warnings.warn(f"{args.controller} was designed for system {ctl.system!r}, simulated on {system.name!r}",
                      MancalWarning, stacklevel=2)
    if args.model in ("ltp", "nonlinear") and not system.is_physical:
        raise ArgumentError(f"--model {args.model} needs a motor-bearing system; {system.name!r} is given by "
                            "its matrices (use --model lti)")
    x0 = parse_vector(args.x0, "--x0", system.n) if args.x0 else np.eye(system.n)[0] * 1e-4
    imb = _unbalance(args, system)
    try:
        cl = controller_loop(system, ctl)
    except ArgumentError as exc:
        other = ctl.system and ctl.system != system.name
        hint = f" (the file names system {ctl.system!r}: give --system)" if other else ""
        raise ArgumentError(f"{args.controller}: {exc}{hint}") from None
    if not cl.stabilizing:
        what = (f"spectral radius {cl.spectral_radius:.6g}" if cl.Ts is not None
                else f"spectral abscissa {cl.spectral_abscissa:+.4g} 1/s")
        warnings.warn(f"the controller of {args.controller} does not stabilize the linear realistic loop ({what}); "
                      "the response grows", MancalWarning, stacklevel=2)
    models = [args.model] if args.model else (["lti", "ltp", "nonlinear"] if system.is_physical else ["lti"])
    t_end = _controller_horizon(args, system, ctl, cl, models)
    init = args.controller_init or ctl.results.get("initial_controller_state") or "zero"
    if init not in ("zero", "settled"):
        raise ArgumentError(f"{args.controller}: initial_controller_state must be 'zero' or 'settled', got {init!r}")
    results = {m: simulate_realistic(system, ctl, x0, t_end, model=m, controller_init=init, noise=bool(args.noise),
                                     seed=0 if args.seed is None else args.seed, stop_at_contact=args.stop != "none",
                                     **imb.kwargs)
               for m in models}
    source = f"controller {args.controller}"
    bias = next(iter(results.values())).bias_current
    files = []
    if out is not None:
        files = plot_responses({Path(args.controller).stem: results}, out, title=f"{system.name}: {source}",
                               gap=float(system.parameters.h) if system.is_physical else None,
                               state_names=system.state_names, input_names=system.input_names, bias_current=bias)
    run = _RealisticRun(system=system, ctl=ctl, cl=cl, x0=x0, t_end=t_end, init=init, results=results,
                        bias=bias, files=tuple(files), unbalance=imb)
    if args.json:
        print_json(_controller_json(args, run))
    else:
        _print_controller_text(args, run)
    return 0


def _check_controller_flags(args) -> None:
    """Refuse the flags of ``--law``/``--gain`` that the realistic loop does not take."""
    if args.contact != "radial":
        raise ArgumentError("--contact axis applies to --law/--gain; the realistic loop watches radial contact")
    if args.stop == "any":
        raise ArgumentError("--stop any applies to --law/--gain; with --controller a current above I_0 is "
                            "reported and the loop integrated on (--stop contact or none)")
    if args.seed is not None and not args.noise:
        raise ArgumentError("--seed applies with --noise only")


def _controller_horizon(args, system, ctl, cl, models) -> float:
    """The horizon (s): ``--t-end``, else 20 ms for a motor-bearing or five decay times; budget-checked."""
    if args.t_end is not None:
        t_end = args.t_end
    elif system.is_physical:
        t_end = 0.02
    else:  # five decay times of the linear loop
        rate = (-math.log(cl.spectral_radius) / cl.Ts if cl.Ts is not None and cl.spectral_radius
                else -(cl.spectral_abscissa or 0.0))
        t_end = 5 * math.log(100) / rate if rate > 0 else 10.0
    Ts = ctl.loop.digital.Ts if ctl.loop.digital is not None else None
    samples = t_end / Ts if Ts is not None else t_end / 1e-5
    how = "" if args.t_end is not None else " (the default horizon; give --t-end)"
    if samples * (4 if Ts is not None else 1) > SIMULATION_MAX_SAMPLES:
        raise ResourceError(f"--t-end {t_end:g} s would need {samples:.3g} sample intervals{how}; the budget is "
                            f"{SIMULATION_MAX_SAMPLES / 4:.0f}")
    if any(m != "lti" for m in models) and samples > ODE_MAX_SAMPLES:
        raise ResourceError(f"--t-end {t_end:g} s would integrate {samples:.3g} sample intervals of the "
                            f"{'/'.join(m for m in models if m != 'lti')} model{how}; the budget is "
                            f"{ODE_MAX_SAMPLES}: at most --t-end {ODE_MAX_SAMPLES * (Ts or 1e-5):g} s")
    return t_end


@dataclass(frozen=True)
class _RealisticRun:
    """One ``simulate --controller`` run, as the text and JSON outputs report it."""

    system: object
    ctl: object                 # the controller file
    cl: object                  # its linear realistic loop
    x0: np.ndarray              # (n,) initial state
    t_end: float                # s
    init: str                   # initial controller state
    results: dict               # model -> realistic result
    bias: float | None          # A
    files: tuple
    unbalance: "_UnbalanceRun"  # the rotor's unbalance forcing (none: no --unbalance-grade)

    @property
    def Ts(self) -> float | None:
        """Sample interval (s) of a sampled controller; ``None`` for a continuous one."""
        return self.ctl.loop.digital.Ts if self.ctl.loop.digital is not None else None


def _controller_json(args, run: _RealisticRun) -> dict:
    """The JSON document of ``simulate --controller --json``."""
    ctl, system = run.ctl, run.system
    return {
        "system": system.name, "gain_source": f"controller {args.controller}",
        "controller_file": str(args.controller),
        "controller": {"states": ctl.nk, "inputs": list(ctl.input_names), "outputs": list(ctl.output_names),
                       "sampled": ctl.sampled, "Ts": run.Ts,
                       "delay_samples": None if ctl.loop.digital is None else ctl.loop.digital.delay_samples,
                       "parameters": ctl.parameters},
        "loop": ctl.to_dict()["loop"], "x0": run.x0, "t_end": run.t_end, "controller_init": run.init,
        "noise": bool(args.noise), "stabilizing": run.cl.stabilizing,
        "spectral_radius": run.cl.spectral_radius, "spectral_abscissa": run.cl.spectral_abscissa,
        "limits": None if run.bias is None else {"gap_m": float(system.parameters.h), "bias_current_A": run.bias,
                                                 "contact": "radial"},
        "results": {m: r.to_dict(samples=args.samples) for m, r in run.results.items()},
        "unbalance": run.unbalance.to_dict(), "files": [str(f) for f in run.files],
    }


def _print_controller_text(args, run: _RealisticRun) -> None:
    """The text output of ``simulate --controller``."""
    ctl, system, Ts = run.ctl, run.system, run.Ts
    loop_txt = (f"sampled Ts = {_quantity(Ts, 's')}, delay {ctl.loop.digital.delay_samples} sample(s)"
                if Ts is not None and ctl.loop.digital is not None else "continuous controller")
    print(f"system {system.name}: controller {args.controller} ({ctl.nk} states; {loop_txt}; "
          f"{_amplifier_text(ctl.loop.amplifier)}; sensor {ctl.loop.sensor.bandwidth_hz:g} Hz)")
    print(f"  x0: {_state_text(system, run.x0)}; t_end = {_quantity(run.t_end, 's')}; controller state {run.init}"
          f"{'; sensor noise on' if args.noise else ''}")
    if run.unbalance.text:
        print(f"  {run.unbalance.text}")
    watched = physical_limits(system) if run.bias is not None else None  # the realistic loop tests radial contact
    # I_0 bounds the coil currents that flow (the amplifier outputs, as the current events and
    # within_bias_current judge them), not the held commands; a loaded package's currents are
    # deviations from its operating input: the peak is of the total
    u_op = None if watched is None else watched.input_offset
    for m, r in run.results.items():
        ev = _events_text(r.events, system, watched)
        print(f"  {m}: {_peaks_text(system, r.x, r.i, run.bias, u_op)}{_voltage_text(system, r)}; {ev}")
    for f in run.files:
        print(f"wrote {f}")


def _amplifier_text(amp) -> str:
    """The amplifier as the text output names it: a first-order current amplifier, or a voltage
    amplifier's PI current loop and bus."""
    limit = "" if amp.current_limit is None else f", limit {amp.current_limit:g} A"
    if not isinstance(amp, VoltageAmplifierSpec):
        return f"amplifier {amp.bandwidth_hz:g} Hz{limit}"
    bus = "unlimited bus" if amp.bus_voltage is None else f"V_bus = {amp.bus_voltage:g} V"
    return f"voltage amplifier (PI current loop {amp.bandwidth_hz:g} Hz, {bus}{limit})"


def _voltage_text(system, r) -> str:
    """``, max|v(name)| = .. V (..)`` of a voltage amplifier's run (empty for a current amplifier)."""
    if r.max_abs_voltage is None:
        return ""
    k = int(np.argmax(r.max_abs_voltage))
    v = float(r.max_abs_voltage[k])
    peak = f", max|v({system.input_names[k]})| = {_quantity(v, 'V')}"
    if r.voltage_headroom is None:
        return peak + " (no bus limit)"
    H = float(r.voltage_headroom[k])
    # the clip holds |v| at the headroom exactly: reaching it (to rounding) is saturation
    verdict = "at the bus headroom" if v >= H * (1 - 1e-9) else "within the bus headroom"
    return peak + f" ({verdict} {_quantity(H, 'V')} = V_bus - {bias_drop_name(system)})"


@dataclass(frozen=True)
class _UnbalanceRun:
    """``--unbalance-grade`` / ``--speed`` resolved: the unbalance, its speed and how the outputs name it."""

    grade: float | None = None          # mm/s
    unbalance: object = None            # mancal.model.unbalance.Unbalance
    speed: float | None = None          # rad/s

    @property
    def kwargs(self) -> dict:
        """What the simulators take (nothing without an unbalance)."""
        return {} if self.unbalance is None else {"unbalance": self.unbalance, "speed": self.speed}

    @property
    def text(self) -> str:
        """One line for the text output (empty without an unbalance)."""
        if self.unbalance is None or self.speed is None:
            return ""
        amounts = ", ".join(f"{1e6 * a:.4g}" for a in self.unbalance.amounts)
        planes = ", ".join(f"{p:g}" for p in self.unbalance.planes)
        return (f"unbalance: ISO 1940 G {self.grade:g} mm/s, {amounts} g mm at {planes} m, spinning at "
                f"{self.speed * 30 / math.pi:.5g} rpm")

    def to_dict(self) -> dict | None:
        """The JSON entry (``None`` without an unbalance)."""
        if self.unbalance is None:
            return None
        return {"grade_mm_s": self.grade, "speed_rad_s": self.speed, "planes_m": list(self.unbalance.planes),
                "amounts_kg_m": list(self.unbalance.amounts), "phases_rad": list(self.unbalance.phases)}


def _unbalance(args, system) -> _UnbalanceRun:
    """The ISO 1940 unbalance of ``--unbalance-grade`` at ``--speed`` (rpm), as ``analyze unbalance`` sizes it."""
    if args.unbalance_grade is None:
        if args.speed is not None:
            raise ArgumentError("--speed applies with --unbalance-grade (the speed the unbalance spins at)")
        return _UnbalanceRun()
    if not system.is_physical:
        raise ArgumentError(f"--unbalance-grade needs a rotor; system {system.name!r} is given by its matrices")
    speed = None if args.speed is None else args.speed * math.pi / 30
    try:
        w0 = service_speed(system)
    except ArgumentError:
        if speed is None:
            raise ArgumentError(f"--unbalance-grade: system {system.name!r} states no spin speed: give --speed RPM "
                                "(the grade's e = G / Omega is then taken at that speed)") from None
        w0 = speed
    imb = grade_unbalance(system, args.unbalance_grade, speed=w0)
    return _UnbalanceRun(float(args.unbalance_grade), imb, float(w0 if speed is None else speed))
