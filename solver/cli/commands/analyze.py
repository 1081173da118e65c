"""``mancal analyze {floquet,margins,attraction}``: what the averaged model does not tell."""
from __future__ import annotations

import math

import numpy as np

from mancal.analysis.attraction import check_attraction_budget, region_of_attraction
from mancal.analysis.floquet import floquet_analysis
from mancal.analysis.floquet_sweep import floquet_sweep
from mancal.analysis.margins import stability_margins
from mancal.cli.commands._common import eigen_pairs, figure_output, print_json
from mancal.cli.commands._flags import flag_spelling
from mancal.cli.commands._unbalance import run_unbalance
from mancal.cli.commands._unbalance_args import UNBALANCE_FLAGS
from mancal.cli.commands.simulate import (require_gain_source, resolve_gain,
                                          warn_if_not_stabilizing)
from mancal.cli.progress import StageProgress
from mancal.errors import ArgumentError, MancalWarning
from mancal.guards import check_floquet_budget, check_sweep_budget
from mancal.loop.controller import controller_loop, load_controller
from mancal.loop.sensitivity import sensor_sensitivity_peaks
from mancal.model.systems import load_system
from mancal.plot.attraction import plot_attraction
from mancal.plot.floquet import plot_multipliers
from mancal.plot.margins import plot_sensitivities

#: Flags of one analysis only; given with another, they are refused rather than ignored.
_ONLY = {
    "floquet": {"omega": "--omega", "no_sweep": "--no-sweep", "count": "--points", "w_min": "--w-min",
                "w_max": "--w-max", "curves": "--curves"},
    "attraction": {"model": "--model", "iterations": "--iterations", "t_end": "--t-end"},
    "unbalance": UNBALANCE_FLAGS,
}
#: Legend of the direction names of ``analyze attraction`` (printed with the text output).
DIRECTION_LEGEND = ("x_c, x_d, y_c, y_d: along one sensor axis (c lower, d upper sensor); c@/d@<deg>: "
                    "radial in the lower/upper sensor plane; cyl@<deg>: translation (sensors alike); "
                    "con@<deg>: tilt (sensors opposite)")


def _check_flags(args, system) -> None:
    """Refuse, before any work, flags of another analysis and combinations that cannot be honoured."""
    for analysis, flags in _ONLY.items():
        if analysis != args.analysis:
            given = [flag_spelling(args, key, flag) for key, flag in flags.items() if getattr(args, key) is not None]
            if given:
                raise ArgumentError(f"{', '.join(given)} applies to analyze {analysis} only, not {args.analysis}")
    if args.analysis == "floquet":
        if args.curves and not args.json:
            raise ArgumentError("--curves applies with --json only (the text output has no curves)")
        if args.omega is not None and system.is_physical:
            raise ArgumentError("--omega applies to matrix systems; a motor-bearing's w is a parameter "
                                "(motor.w in its TOML file), and the sweep covers other values")
        if args.omega is None and not system.is_physical:
            raise ArgumentError(f"system {system.name!r} is given by its matrices: give omega (--omega, the "
                                "electrical frequency in rad/s) for its ripple")
        sweeps = system.is_physical and bool(system.plant.period) and not args.no_sweep
        if not sweeps:
            extra = [flag_spelling(args, k, f) for k, f in (("count", "--points"), ("w_min", "--w-min"),
                                                            ("w_max", "--w-max"), ("curves", "--curves"))
                     if getattr(args, k) is not None]
            if extra:
                raise ArgumentError(f"{', '.join(extra)} configure the frequency sweep, which "
                                    f"{'--no-sweep skips' if args.no_sweep else 'a matrix system has not'}")
            if args.out:
                raise ArgumentError(f"{flag_spelling(args, 'out', '--figure')} plots the frequency sweep: it needs a "
                                    "motor-bearing system and no --no-sweep")
        else:
            count = 200 if args.count is None else args.count
            if count < 2:
                raise ArgumentError(f"{flag_spelling(args, 'count', '--points')} must be at least 2, got {count}")
            check_sweep_budget(count, flag=flag_spelling(args, "count", "--points"))
            w0 = float(system.plant.omega)
            lo = args.w_min if args.w_min is not None else w0 / 20
            hi = args.w_max if args.w_max is not None else 4 * w0
            if not lo < hi:
                raise ArgumentError(f"--w-min/--w-max must satisfy w-min < w-max, got {lo:g}, {hi:g} rad/s")
    if args.analysis == "attraction" and not system.is_physical:
        raise ArgumentError(f"analyze attraction needs a motor-bearing system; {system.name!r} is given by its "
                            "matrices")


def _floquet(args, system, F, source):
    check_floquet_budget(system, F, args.omega, flag="--omega" if args.omega is not None else "motor.w")
    if system.is_physical and bool(system.plant.period) and not args.no_sweep:
        lo = args.w_min if args.w_min is not None else float(system.plant.omega) / 20
        check_floquet_budget(system, F, lo, flag="--w-min" if args.w_min is not None else "the sweep start w/20")
    res = floquet_analysis(system, F, omega=args.omega)
    out = {"system": system.name, "gain_source": source, **res.to_dict()}
    sweep = None
    if system.is_physical and bool(system.plant.period) and not args.no_sweep:
        w0 = float(system.plant.omega)
        lo = args.w_min if args.w_min is not None else w0 / 20
        hi = args.w_max if args.w_max is not None else 4 * w0
        sweep = floquet_sweep(system, F, w_range=(lo, hi), count=200 if args.count is None else args.count)
        out["sweep"] = sweep.to_dict(curves=bool(args.curves))
    files = []
    if args.out:
        files = plot_multipliers({args.law or "gain": sweep}, args.out, title=f"{system.name}: {source}")
    out["files"] = [str(f) for f in files]
    if args.json:
        print_json(out)
        return
    print(f"system {system.name}: {source}")
    print(f"  ripple period T = pi/w = {res.period_s:.6g} s (w = {res.omega:.6g} rad/s)")
    print(f"  largest Floquet multiplier |mu| = {res.max_abs_multiplier:.6g} "
          f"({'stable' if res.stable else 'UNSTABLE'}); equivalent exponent ln|mu|/T = "
          f"{res.equivalent_exponent:.6g} 1/s")
    print(f"  averaged (LTI) spectral abscissa = {res.lti_spectral_abscissa:.6g} 1/s")
    print(f"  amplification in one period (velocities / {res.scale_frequency:.4g} rad/s): "
          f"{res.max_amplification:.4g} from t = 0, {res.worst_phase_amplification:.4g} worst start phase, "
          f"{res.peak_amplification:.4g} over all t; averaged loop {res.lti_amplification:.4g}")
    if sweep is not None:
        d = sweep.to_dict()
        def fmt(w, below):
            if not math.isfinite(w):
                return "fails even at the top of the sweep"
            return (f"<= {w:.5g} rad/s (holds on the whole sweep)" if below
                    else f"{w:.5g} rad/s ({w / (2 * math.pi):.4g} Hz)")
        print(f"  sweep {d['w_range_rad_s'][0]:.4g}..{d['w_range_rad_s'][1]:.4g} rad/s, {d['points']} points:")
        print("    lowest w with Floquet stability above it: "
              f"{fmt(sweep.critical_w_stability, sweep.below_sweep_stability)}")
        print(f"    lowest w with amplification < {sweep.threshold:.3g} above it: "
              f"{fmt(sweep.critical_w_amplification, sweep.below_sweep_amplification)}")
    for f in files:
        print(f"wrote {f}")


def _margins(args, system, F, source):
    res = stability_margins(system, F)
    names = list(system.input_names)
    files = []
    if args.out:
        files = plot_sensitivities({args.law or "gain": res}, args.out, channel_names=names,
                                   title=f"{system.name}: {source}", physical=system.is_physical)
    if args.json:
        d = res.to_dict()
        for ch, name in zip(d["channels"], names):
            ch["name"] = name
        print_json({"system": system.name, "gain_source": source,
                    "point": "plant input (state feedback u = F x, loop broken at each plant input)", **d,
                    "files": [str(f) for f in files]})
        return
    print(f"system {system.name}: {source}; state feedback, loop broken at each plant input (the others "
          "closed) -- not the ISO 14839-3 sensor point (see --controller)")
    print("  channel  peak |S|   dB     zone  GM up (dB)  GM down (dB)  PM (deg)")
    for lp, name in zip(res.loops, names):
        print(f"  {name:7s} {lp.sensitivity_peak:8.4f} {20 * math.log10(lp.sensitivity_peak):6.2f}   {lp.zone}"
              f"   {lp.gain_margin_db:10.3f}  {lp.gain_reduction_margin_db:12.3f}  {lp.phase_margin_deg:8.2f}")
    print(f"  MIMO input sensitivity peak sigma_max = {res.mimo_sensitivity_peak:.4f} "
          f"({20 * math.log10(res.mimo_sensitivity_peak):.2f} dB)")
    for f in files:
        print(f"wrote {f}")


def _attraction(args, system, F, source):
    model = args.model or "nonlinear"
    iterations = 12 if args.iterations is None else args.iterations
    check_attraction_budget(system, F, t_end=args.t_end, iterations=iterations,
                            flags={"t_end": "--t-end", "iterations": "--iterations"})
    say = StageProgress("analyze attraction")
    res = region_of_attraction(system, F, model=model, t_end=args.t_end, iterations=iterations, progress=say)
    say.done(f"radii along {len(res.names)} directions")
    files = []
    if args.out:
        files = plot_attraction({args.law or "gain": res}, args.out, gap=float(system.plant.gap),
                                title=f"{system.name}: {source}")
    if args.json:
        print_json({"system": system.name, "gain_source": source, **res.to_dict(), "files": [str(f) for f in files]})
        return
    print(f"system {system.name}: {source}; model {res.model}, horizon {res.t_end:.4g} s, step {res.dt:.3g} s")
    print(f"  directions: {DIRECTION_LEGEND}")
    print("  direction     radius (um)  fails at (um)  limited by        linear model (um)")
    for n, r, f, why, lin in zip(res.names, res.radius, res.failing_radius, res.limited_by, res.linear_radius):
        print(f"  {n:12s} {1e6 * r:11.2f} {1e6 * f:14.2f}  {why:16s} {1e6 * lin:10.2f}")
    print(f"  smallest radius {1e6 * float(np.min(res.radius)):.2f} um (gap h = {1e6 * system.plant.gap:.0f} um)")
    for f in files:
        print(f"wrote {f}")


def _controller_analysis(args, system) -> None:
    """``analyze --controller FILE``: closed-loop eigenvalues and the sensitivity at the sensor point."""
    import warnings

    ctl = load_controller(args.controller)
    if ctl.system and ctl.system != system.name:
        warnings.warn(f"{args.controller} was designed for system {ctl.system!r}, analysed on {system.name!r}",
                      MancalWarning, stacklevel=2)
    try:
        cl = controller_loop(system, ctl)
    except ArgumentError as exc:
        other = ctl.system and ctl.system != system.name
        hint = f" (the file names system {ctl.system!r}: give --system)" if other else ""
        raise ArgumentError(f"{args.controller}: {exc}{hint}") from None
    sens = None
    if cl.stabilizing:   # the sensitivity of an unstable loop is no margin
        sens = sensor_sensitivity_peaks(cl.loop, cl.K, Ts=cl.Ts, method="hamiltonian")
    names = list(ctl.input_names)
    if names == [f"y{k + 1}" for k in range(ctl.q)] and ctl.q <= system.n:
        # default names: say which position each sensor reads (positions come first in the state)
        names = [f"y{k + 1}({system.state_names[k]})" for k in range(ctl.q)]
    point = ("sensor (output feedback; disturbance injected into each sensor signal between sensor and "
             "controller, the other loops closed; ISO 14839-3); peaks certified by the Hamiltonian (H-infinity "
             "norm to 1e-10)")
    out = {
        "system": system.name, "controller_file": str(args.controller), "gain_source": f"controller {args.controller}",
        "sampled": cl.Ts is not None, "Ts": cl.Ts, "loop": ctl.to_dict()["loop"], "states": int(cl.eigenvalues.size),
        "stabilizing": cl.stabilizing, "spectral_radius": cl.spectral_radius,
        "spectral_abscissa": cl.spectral_abscissa,
        "closed_loop_eigenvalues": eigen_pairs(cl.eigenvalues),
        "eigenvalue_plane": "z" if cl.Ts is not None else "s",
        "sensitivity": None if sens is None else {"point": point, **sens.to_dict(names)},
    }
    if args.json:
        print_json(out)
        return
    if cl.Ts is not None:
        dig = ctl.loop.digital
        head = (f"sampled loop (Ts = {1e6 * cl.Ts:g} us, delay {dig.delay_samples if dig else 0} sample(s)): "
                f"spectral radius {cl.spectral_radius:.6g} ({'stable' if cl.stabilizing else 'UNSTABLE'})")
    else:
        head = (f"continuous loop: spectral abscissa {cl.spectral_abscissa:+.6g} 1/s "
                f"({'stable' if cl.stabilizing else 'UNSTABLE'})")
    print(f"system {system.name}: controller {args.controller} ({ctl.nk} states); {head}")
    ev = cl.eigenvalues[np.argsort(-np.abs(cl.eigenvalues) if cl.Ts is not None else -cl.eigenvalues.real)]
    shown = ", ".join(f"{z.real:.5g}{z.imag:+.5g}j" for z in ev[:6])
    print(f"  {cl.eigenvalues.size} closed-loop eigenvalues ({'z' if cl.Ts is not None else 's'}-plane), "
          f"least damped first: {shown}{', ...' if ev.size > 6 else ''}")
    if sens is None:
        print("  the loop is not stable: no sensitivity reported")
        return
    print("  ISO 14839-3 sensitivity at the sensor point (output feedback; each sensor signal, the others closed)")
    print("  channel   peak |S|   dB     f (Hz)    zone")
    for name, pk, f, z in zip(names, sens.peaks, sens.peak_hz, sens.zones):
        print(f"  {name:9s}{pk:8.4f} {20 * math.log10(pk):6.2f} {f:10.1f}    {z}")
    print(f"  MIMO sensitivity peak sigma_max = {sens.mimo_peak:.4f} ({20 * math.log10(sens.mimo_peak):.2f} dB) at "
          f"{sens.mimo_peak_hz:.1f} Hz")


def run(args) -> int:
    require_gain_source(args)
    if args.analysis == "unbalance":   # state feedback or a controller file alike
        _check_flags(args, None)
        return run_unbalance(args)
    if args.controller:
        if args.analysis not in (None, "margins"):
            raise ArgumentError(f"analyze {args.analysis} needs a state feedback (--law/--gain); --controller "
                                "analyses the realistic loop at the sensor point (omit the analysis or give margins)")
        if args.out:
            raise ArgumentError(f"{flag_spelling(args, 'out', '--figure')} applies to --law/--gain (no plot of the "
                                "controller analysis yet)")
        system = load_system(args.system)
        args.analysis = "margins"
        _check_flags(args, system)
        _controller_analysis(args, system)
        return 0
    if args.analysis is None:
        raise ArgumentError("give the analysis (floquet, margins or attraction) with --law/--gain")
    out = figure_output(args.out, flag=flag_spelling(args, "out", "--figure"))
    system = load_system(args.system)
    _check_flags(args, system)
    args.out = None if out is None else str(out)
    F, source = resolve_gain(args, system)
    warn_if_not_stabilizing(system, F, source)
    {"floquet": _floquet, "margins": _margins, "attraction": _attraction}[args.analysis](args, system, F, source)
    return 0
