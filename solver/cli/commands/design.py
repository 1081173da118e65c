"""``mancal design {lqr,lqrd,pd2p,structured}``: design a static state feedback and print it;
``mancal design controller --spec FILE``: a fixed-order output-feedback controller on the realistic loop."""
from __future__ import annotations

import argparse
import sys
import textwrap

import numpy as np

from mancal.cli.commands._common import eigen_pairs, parse_vector, print_json, write_json
from mancal.cli.progress import StageProgress
from mancal.errors import EXIT_STATUS, ArgumentError
from mancal.guards import prepare_output_file
from mancal.laws.dispatch import design
from mancal.laws.robust import risk_value, robust_design, scenario_costs
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.plant import coil_figures
from mancal.loop.spec import load_spec as load_design_spec
from mancal.model.coils import CurrentLoop
from mancal.synthesis.spec_design import design_from_spec
from mancal.model.systems import load_system
from mancal.sweep.spec import load_spec as load_sweep_spec
from mancal.sweep.validation import scenario_set, validate_gain

def run(args: argparse.Namespace) -> int:
    if args.law == "controller":
        return _run_controller(args)
    if args.scenarios is not None:
        return _run_robust(args)
    for flag in ("risk", "alpha", "count"):
        if getattr(args, flag) is not None:
            raise ArgumentError(f"--{flag} applies only with --scenarios")
    if args.spec is not None:
        raise ArgumentError("--spec is for law controller")
    out = None if args.out is None else prepare_output_file(args.out, (".json",), flag="--out", bare=False)
    if args.system is None:
        args.system = "prototype"
    if args.tol is not None and args.tol >= 1:
        raise ArgumentError(f"--tol must be below 1, got {args.tol:g} (a relative stationarity or step size: "
                            "1 or more would stop before any iteration)")
    system = load_system(args.system)
    x0 = None if args.x0 is None else parse_vector(args.x0, "--x0", system.n)
    kw = {}
    if args.structure is not None:
        kw["structure"] = args.structure
    if args.criterion is not None:
        kw["criterion"] = args.criterion
    d = design(system, args.law, method=args.method, x0=x0, init=args.init, tol=args.tol,
               max_iter=args.max_iter, **kw)
    if out is not None:
        write_json(d.to_dict(), out)
    if args.json:
        print_json(d.to_dict())
    else:
        _print_text(d, system)
    if not d.ok:
        reason = d.message or ("the gain does not stabilize" if not d.stabilizing else "did not converge")
        print(f"mancal design: failed: {reason}", file=sys.stderr)
        return EXIT_STATUS["failed result"]
    return 0


def _g(value, fmt: str = ".8g", none: str = "inf (the gain does not stabilize)") -> str:
    # Costs of a non-stabilizing gain are infinite: JSON has null for them, the text says why.
    return none if value is None else format(value, fmt)


def certificate_kind(data: dict) -> str:
    """Which certificate stands behind "optimal": the Riccati equation, the local checks, the grid.

    ``data`` is :meth:`mancal.Design.to_dict`.

    Examples
    --------
    >>> certificate_kind({"law": "lqr", "second_order": None, "global_check": None})
    'Riccati equation: the optimum over all gains'
    """
    if data["law"] == "lqr":
        return "Riccati equation: the optimum over all gains"
    parts = []
    if data.get("second_order") is not None:
        parts.append("local: stationary, reduced Hessian positive definite")
    gc = data.get("global_check")
    if gc:
        parts.append(f"global: best minimum on a {gc['grid']}x{gc['grid']} grid")
    elif data.get("second_order") is not None:
        parts.append("no global check (it runs for two-parameter structures)")
    return "; ".join(parts) or "no certificate"


def _verdict(data: dict) -> str:
    """A few words for the first line: what the design is, from its computed flags."""
    if data.get("start_gain_only"):
        return "FAILED, no gain reached (the iteration stopped before its first update)"
    if not data["stabilizing"]:
        return "FAILED, NOT stabilizing"
    if not data["converged"]:
        return "FAILED, NOT converged (the gain is the last iterate)"
    if data.get("optimal") is False:
        return "stabilizing, stopping rule met, NOT certified optimal"
    if data.get("optimal") is True:
        return f"stabilizing, converged, certified optimal ({certificate_kind(data)})"
    return "stabilizing, converged (optimality not checked)"


def _gain_units(system) -> tuple[str, str]:
    """Units of a position and a velocity gain (A/m, A s/m on a motor-bearing; none for a matrix system)."""
    if getattr(system, "is_physical", False):
        return " A/m", " A s/m"
    return "", ""


def _print_text(d, system=None) -> None:
    out = sys.stdout
    data = d.to_dict()
    criterion = f", {data['criterion']} criterion" if data.get("criterion") else ""
    print(f"{data['law']} on {data.get('system')} ({data.get('method')}{criterion}): {_verdict(data)}", file=out)
    if data.get("message"):
        print("\n".join(textwrap.wrap(data["message"], 100, initial_indent="  ", subsequent_indent="  ")),
              file=out)
    if data.get("start_gain_only"):
        # Never print the starting gain (LQR by default) as if it were this law's result.
        print(f"F: none (no {data['law']} gain was reached; the starting gain is not shown)", file=out)
    else:
        units = (" (u = F x; A/m for positions, A s/m for velocities)" if getattr(system, "is_physical", False)
                 else " (u = F x)")
        with np.printoptions(precision=6, suppress=False, linewidth=120):
            print(f"F{units} =" if d.ok else f"F{units}, NOT a solution (last iterate) =", file=out)
            print(np.asarray(d.F), file=out)
    if data.get("p") is not None and not data.get("start_gain_only"):
        pu, du = _gain_units(system)
        print(f"p = {_g(data['p'], none='n/a')}{pu}   d = {_g(data['d'], none='n/a')}{du}", file=out)
    if not data.get("start_gain_only"):
        _print_costs(d, data, out)
    optimal = {True: "yes", False: "NO", None: "not checked"}[data.get("optimal")]
    stabilizing = "no gain" if data.get("start_gain_only") else ("yes" if data["stabilizing"] else "NO")
    print(f"iterations {data['iterations']}, stopping rule met: {'yes' if data['converged'] else 'NO'}, "
          f"certified optimal: {optimal}, stabilizing: {stabilizing}", file=out)
    if data.get("gradient_norm") is not None and not data.get("start_gain_only"):
        hess = ", ".join(f"{h:.4g}" for h in data["hessian_eigenvalues"])
        print(f"certificate ({data['criterion']}; {certificate_kind(data)}): |grad| = "
              f"{_g(data['gradient_norm'], '.3g', 'n/a')}, "
              f"relative stationarity {_g(data.get('stationarity'), '.3g', 'n/a')}, reduced Hessian eigenvalues "
              f"[{hess}] ({'positive definite' if data['second_order'] else 'NOT positive definite'}), "
              f"spectral abscissa {_g(data.get('spectral_abscissa'), '.5g', 'n/a')} 1/s, "
              f"{1e3 * (data.get('time_s') or 0.0):.1f} ms", file=out)
        if data.get("global_check"):
            print(f"global check: {data['global_check']['message']}", file=out)


def _print_costs(d, data: dict, out) -> None:
    # The costs are integrals of x'Qx + u'Ru: units of Q times state units squared and s (the
    # thesis's weights make them dimensionless numbers on the prototype), so no unit is printed.
    print(f"tr(P)/n = {_g(data.get('cost_trace'))}", file=out)
    if data.get("cost_x0") is not None or data.get("x0") is not None:
        print(f"x0' P x0 = {_g(data.get('cost_x0'))}", file=out)
    if data.get("cost_lambda_max") is not None:
        print(f"lambda_max(P) = {data['cost_lambda_max']:.8g}", file=out)
    ev = ", ".join(f"{re:.5g}{im:+.5g}j" if im else f"{re:.5g}" for re, im in eigen_pairs(d.eigenvalues))
    print(f"closed-loop eigenvalues (1/s): {ev}", file=out)


def _run_controller(args: argparse.Namespace) -> int:
    if args.spec is None:
        raise ArgumentError("law controller needs --spec FILE (or a shipped spec name)")
    for flag in ("structure", "criterion", "x0", "init", "tol", "max_iter", "method"):
        if getattr(args, flag) is not None:
            raise ArgumentError(f"--{flag.replace('_', '-')} does not apply to law controller (the spec says it)")
    out = None if args.out is None else prepare_output_file(args.out, (".json",), flag="--out", bare=False)
    spec = load_design_spec(args.spec)

    # loaded once here: the controller file records the system's name, which for a model
    # package is not a path load_system could reopen
    system = load_system(spec.system if args.system is None else args.system)
    say = StageProgress("design")
    res = design_from_spec(spec, system=system, say=say)
    say.done(f"{spec.source}: {'designed' if res.ok else 'FAILED'}")
    if out is not None:
        res.controller.write(out)
    data = res.to_dict()
    if args.json:
        print_json(data)
    else:
        _print_controller(data, physical=bool(getattr(system, "is_physical", False)),
                          amplifier=amplifier_figures(system, res.controller.loop.amplifier))
    if not res.ok:
        print(f"mancal design: failed: {res.message or 'a constraint is not satisfied'}", file=sys.stderr)
        return EXIT_STATUS["failed result"]
    return 0


#: Units of a fixed-order controller's gains by name prefix (sensor signals in m, currents in A).
_CONTROLLER_UNITS = {"kp": " A/m", "kd": " A s/m", "ki": " A/(m s)", "p": " A/m", "d": " A s/m", "tau": " s"}


def _controller_unit(name: str) -> str:
    """The unit of a controller parameter (``kp2`` -> `` A/m``); ``""`` for a name not known."""
    base = name.rstrip("0123456789")
    return _CONTROLLER_UNITS.get(base, "")


def amplifier_figures(system, amp) -> dict:
    """What a loop's amplifier is on ``system``, as plain data for ``mancal design controller``.

    Parameters
    ----------
    system : mancal.System
    amp : mancal.loop.elements.AmplifierSpec or VoltageAmplifierSpec

    Returns
    -------
    dict
        ``kind`` ``"current"`` with ``bandwidth_hz``; or ``"voltage"`` with ``v_bus`` (V or
        ``None``), per input channel ``inductance`` (H), ``resistance`` (ohm), ``kp`` (V/A),
        ``ki`` (V/(A s)), ``bandwidth_hz`` (the unsaturated PI current loop's -3 dB bandwidth on
        the coil, Hz) and ``headroom`` (``V_bus`` less the bias drop, V, or ``None``), ``drop``
        (what the bias drop is called: ``"R I_0"`` or ``"bias voltage"``) and ``source``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bus_voltage=100.0)
    >>> f = amplifier_figures(mancal.load_system("prototype"), amp)
    >>> round(f["bandwidth_hz"][0], 6), round(f["headroom"][0], 2)
    (1500.0, 27.78)
    """
    if not isinstance(amp, VoltageAmplifierSpec):
        return {"kind": "current", "bandwidth_hz": amp.bandwidth_hz}
    c = coil_figures(system, amp)
    # the small-signal bandwidth does not depend on the bus; CurrentLoop needs one to exist
    bw = [CurrentLoop(kp=float(kp), ki=float(ki), v_bus=amp.bus_voltage or 1.0).bandwidth(float(L), float(R))
          / (2.0 * np.pi) for kp, ki, L, R in zip(c.kp, c.ki, c.inductance, c.resistance)]
    return {"kind": "voltage", "v_bus": amp.bus_voltage, "inductance": c.inductance.tolist(),
            "resistance": c.resistance.tolist(), "kp": c.kp.tolist(), "ki": c.ki.tolist(), "bandwidth_hz": bw,
            "headroom": None if c.headroom is None else c.headroom.tolist(), "drop": c.drop_name,
            "source": c.source}


def _span(values, fmt: str, scale: float = 1.0) -> str:
    """One value, or ``min..max`` when the channels differ (at the printed precision)."""
    shown = [format(scale * v, fmt) for v in values]
    lo, hi = format(scale * min(values), fmt), format(scale * max(values), fmt)
    return shown[0] if len(set(shown)) == 1 else f"{lo}..{hi}"


def amplifier_text(amp: dict) -> tuple[str, list[str]]:
    """The words for a loop's amplifier in the first line of a controller's text, and its own lines.

    Parameters
    ----------
    amp : dict
        :func:`amplifier_figures`.

    Returns
    -------
    words : str
        ``"amplifier 1500 Hz"`` (a current amplifier) or ``"voltage amplifier 1500 Hz"``.
    lines : list of str
        For a voltage amplifier the bus, the PI loop's bandwidth and gains, the coil's ``L``
        and ``R`` and the headroom; none for a current amplifier.

    Examples
    --------
    >>> amplifier_text({"kind": "current", "bandwidth_hz": 1500.0})
    ('amplifier 1500 Hz', [])
    >>> words, lines = amplifier_text({"kind": "voltage", "v_bus": 150.0, "bandwidth_hz": [564.0, 564.0],
    ...                                "kp": [200.0] * 2, "ki": [2e4] * 2, "inductance": [0.0579] * 2,
    ...                                "resistance": [0.6] * 2, "headroom": [148.8] * 2, "source": "spec"})
    >>> words, lines[1]
    ('voltage amplifier 564 Hz', '  headroom V_bus - R I_0 = 148.8 V per coil')
    """
    if amp["kind"] == "current":
        return f"amplifier {amp['bandwidth_hz']:g} Hz", []
    bus = "unlimited bus" if amp["v_bus"] is None else f"V_bus {amp['v_bus']:g} V"
    lines = [f"voltage amplifier: {bus}; PI current loop bandwidth {_span(amp['bandwidth_hz'], '.5g')} Hz "
             f"(Kp {_span(amp['kp'], '.5g')} V/A, Ki {_span(amp['ki'], '.5g')} V/(A s)) on coils of "
             f"L {_span(amp['inductance'], '.5g', 1e3)} mH, R {_span(amp['resistance'], '.5g')} ohm "
             f"({amp['source']})"]
    if amp["headroom"] is not None:
        lines.append(f"  headroom V_bus - {amp.get('drop', 'R I_0')} = {_span(amp['headroom'], '.5g')} V per coil")
    return f"voltage amplifier {_span(amp['bandwidth_hz'], '.4g')} Hz", lines


def _voltage_peaks(d: dict, amp: dict) -> list[str]:
    """The design's voltage peaks (its ``[constraints.voltage]`` rows) against the headroom."""
    rows = [c for c in d["constraints"] if c.get("kind") == "voltage"]
    when = "just after each sample" if d.get("discrete") is not None else "on the continuous loop"
    out = []
    for model in dict.fromkeys(r.get("model", "lti") for r in rows):
        peak = max(r["value"] for r in rows if r.get("model", "lti") == model)
        against = ""
        if amp.get("headroom") is not None:
            room = min(amp["headroom"])
            left = f"{room - peak:.4g} V left" if peak <= room else f"OVER it by {peak - room:.4g} V: the bus clips"
            against = f" against the headroom {room:.5g} V ({left})"
        out.append(f"  coil voltage |v| at most {peak:.6g} V on the {model} model (the largest of the design's rows, "
                   f"v {when}){against}")
    return out


def _print_controller(d: dict, physical: bool = True, amplifier: dict | None = None) -> None:
    out = sys.stdout
    sampled = d.get("discrete") is not None
    loop = d["loop"]
    amp = amplifier or {"kind": "current", "bandwidth_hz": loop["amplifier"]["bandwidth_hz"]}
    amp_words, amp_lines = amplifier_text(amp)
    where = (f"sampled Ts = {loop['digital']['Ts'] * 1e6:g} us, delay {loop['digital']['delay_samples']}"
             if sampled else "continuous controller")
    print(f"{d['form']} controller from spec {d['spec']} on {d['system']} ({where}; sensor "
          f"{loop['sensor']['bandwidth_hz']:g} Hz, {amp_words}), "
          f"{d['criterion']} criterion: {'stabilizing' if d['stabilizing'] else 'NOT stabilizing'}", file=out)
    for line in amp_lines + _voltage_peaks(d, amp):
        print(line, file=out)
    print("parameters: " + ", ".join(f"{k} = {v:.6g}{_controller_unit(k) if physical else ''}"
                                     for k, v in d["parameters"].items()), file=out)
    print(f"cost {d['cost']:.8g} (unconstrained {d['unconstrained']['cost']:.8g})", file=out)
    if d.get("penalty"):
        p = d["penalty"]
        print(f"cost penalty of the constraints: {p['total']:.4g} ({100 * p['relative']:.3g} %)", file=out)
        for k, v in (p.get("per_constraint") or {}).items():
            print(f"  {k} alone: {v:.4g}", file=out)
    if d.get("sampling"):
        s = d["sampling"]
        print(f"sampling + delay: cost {s['sampled_cost']:.6g} against {s['continuous_cost']:.6g} on the continuous "
              f"loop (x{s['ratio']:.4f})", file=out)
    for c in d["constraints"]:
        ver = "" if c.get("verified") is None else f", verified {c['verified']:.6g}"
        where = f"; {c['holds']}" if c.get("holds") else ""
        print(f"  {c['name']}: {c['value']:.6g} <= {c['limit']:.6g} [{c['method']}{where}]{ver}: "
              f"{'ok' if c['satisfied'] else 'VIOLATED'}{', active' if c['active'] else ''}, "
              f"multiplier {c['multiplier']:.3g}", file=out)
    check = d.get("simulation_check") or {}
    for model, e in (check.get("models") or {}).items():
        if "max_abs_input" in e:
            at = "every phase (time-invariant)" if model == "lti" else f"{check.get('phases', 1)} start phases"
            print(f"  {model}: checked by simulation (not a proof) at {at}, "
                  f"{check['points']} initial point(s), {check['t_end_s']:g} s: "
                  f"{'max |u_op + i|' if e.get('loaded') else 'max |i|'} "
                  f"{max(e.get('max_abs_total_current', e['max_abs_input'])):.6g} A"
                  f"{'' if e.get('within_limits') else ' (OVER the limit)'}", file=out)
    sens = d["sensitivity"]
    print("sensitivity at the sensor point: " + ", ".join(
        f"{c['output']} {c['peak']:.4g} at {c['frequency_hz']:.4g} Hz (zone {c['zone']})" for c in sens["channels"])
          + f"; MIMO {sens['mimo_peak']:.4g}", file=out)
    cert = d["certificate"]
    print(f"certificate: {cert['status']}, {cert['iterations']} iterations, relative stationarity "
          f"{cert['stationarity']:.3g}, reduced Hessian of the Lagrangian "
          f"{'positive definite' if cert['second_order'] else 'NOT positive definite'}, active: "
          f"{', '.join(cert['active']) or 'none'}; {d['time_s']:.2f} s", file=out)


def _run_robust(args: argparse.Namespace) -> int:
    """``--scenarios``: one gain for a set of scenarios, its price and its validated yield."""
    if args.law not in ("pd2p", "structured"):
        raise ArgumentError(f"--scenarios works with laws pd2p and structured, not {args.law}")
    for flag in ("method", "init", "tol", "spec", "out"):
        if getattr(args, flag) is not None:
            raise ArgumentError(f"--{flag} does not apply with --scenarios (--json prints the result)")
    if args.alpha is not None and args.risk != "cvar":
        raise ArgumentError("--alpha applies only with --risk cvar")
    alpha = 0.9 if args.alpha is None else args.alpha
    if not 0.0 <= alpha < 1.0:
        raise ArgumentError(f"--alpha must be in [0, 1), got {alpha:g}")
    risk = args.risk or "mean"
    structure = "pd2p" if args.law == "pd2p" else (args.structure or None)
    if structure is None:
        raise ArgumentError("law structured needs --structure")
    spec = load_sweep_spec(args.scenarios)
    if args.system is not None:
        raise ArgumentError("--system does not apply with --scenarios: the sweep spec names the system")
    criterion = args.criterion or ("x0" if args.x0 is not None else "trace")
    if criterion == "lambda_max":
        raise ArgumentError("--criterion lambda_max is not available with --scenarios (trace or x0)")
    train = scenario_set(spec, count=args.count or 200)
    if train.size == 0:
        raise ArgumentError(f"{args.scenarios}: no valid scenario drawn")
    x0 = None if args.x0 is None else parse_vector(args.x0, "--x0", train.A.shape[1])
    systems = train.systems()
    rd = robust_design(systems, structure, criterion=criterion, x0=x0, risk=risk, alpha=alpha,
                       max_iter=args.max_iter or 100)
    nominal = design(train.system, "structured", structure=structure, criterion=criterion, x0=x0)
    J_nom, _ = scenario_costs(systems, nominal.F, criterion=criterion, x0=x0)
    w = np.full(train.size, 1.0 / train.size)

    nominal_risk = risk_value(J_nom, w, risk, alpha)
    if not np.isfinite(nominal_risk):
        nominal_risk = None  # the nominal gain does not stabilize every design scenario
    # The price of robustness: what the robust gain costs on the nominal machine, against the
    # nominal optimum (>= 1); the gain on the set is the ratio of the risks (<= 1).
    J_rob_nom, _ = scenario_costs([train.system], rd.F, criterion=criterion, x0=x0)
    J_nom_nom, _ = scenario_costs([train.system], nominal.F, criterion=criterion, x0=x0)
    price = float(J_rob_nom[0] / J_nom_nom[0])
    val = scenario_set(spec, count=args.validate, seed=train.seed + 1)
    v_rob, v_nom = validate_gain(rd.F, val), validate_gain(nominal.F, val)
    data = {"robust": rd.to_dict(), "nominal": {"F": nominal.F.tolist(), "theta": nominal.to_dict().get("theta"),
                                                "risk_on_design_set": nominal_risk,
                                                "stabilizes_design_set": bool(np.all(np.isfinite(J_nom)))},
            "scenarios": {"spec": spec.name, "design_count": train.size, "design_seed": train.seed,
                          "dropped": train.dropped, "validation_count": val.size, "validation_seed": val.seed},
            "price_of_robustness": price,
            "nominal_cost": {"robust": float(J_rob_nom[0]), "nominal": float(J_nom_nom[0])},
            "risk_ratio": None if nominal_risk is None else rd.cost / nominal_risk,
            "validation": {"robust": v_rob.to_dict(), "nominal": v_nom.to_dict()}}
    data["robust"].pop("costs", None)
    data["robust"].pop("abscissas", None)
    if args.json:
        print_json(data)
    else:
        _print_robust(rd, train, spec.name, structure=structure, risk=risk, alpha=alpha, criterion=criterion,
                      nominal_risk=nominal_risk, nominal_costs=(float(J_rob_nom[0]), float(J_nom_nom[0])),
                      validations=(("robust", v_rob), ("nominal", v_nom)))
    if not (rd.stabilizing and rd.converged):
        print("mancal design: failed: the robust design did not converge", file=sys.stderr)
        return EXIT_STATUS["failed result"]
    return 0


def _print_robust(rd, train, spec_name: str, *, structure: str, risk: str, alpha: float, criterion: str,
                  nominal_risk: float | None, nominal_costs: tuple[float, float], validations) -> None:
    """The text of ``design --scenarios``: the gain (with units), its risk, price and validated yield."""
    out = sys.stdout
    print(f"robust {structure} over {train.size} scenarios of {spec_name} (seed {train.seed}), risk {risk}"
          + (f" (alpha {alpha:g})" if risk == "cvar" else "") + f", {criterion} criterion: "
          f"{'stabilizes every design scenario' if rd.stabilizing else 'NOT stabilizing'}, "
          f"{'converged' if rd.converged else 'NOT converged'}", file=out)
    if structure == "pd2p":
        pu, du = _gain_units(train.system)
        print(f"p = {rd.theta[0]:.8g}{pu}   d = {rd.theta[1]:.8g}{du}", file=out)
    else:
        print("theta = " + ", ".join(f"{t:.8g}" for t in rd.theta), file=out)
    if nominal_risk is None:
        print(f"risk {rd.cost:.8g}; the nominal design does not stabilize every design scenario", file=out)
    else:
        print(f"risk {rd.cost:.8g} against {nominal_risk:.8g} for the nominal design on the same scenarios "
              f"(ratio {rd.cost / nominal_risk:.4f})", file=out)
    robust_cost, nominal_cost = nominal_costs
    print(f"price of robustness: on the nominal machine the robust gain costs {robust_cost:.8g} against the "
          f"nominal optimum {nominal_cost:.8g} (ratio {robust_cost / nominal_cost:.4f})", file=out)
    for name, v in validations:
        print(v.describe(name), file=out)
    print(rd.message, file=out)
