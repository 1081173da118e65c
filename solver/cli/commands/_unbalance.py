"""``mancal analyze unbalance``: the synchronous response to an ISO 1940 balance grade over speed.

Registered by :mod:`mancal.cli.commands.analyze` (the dispatch; the flags are in
:mod:`mancal.cli.commands._unbalance_args`); the work is
:func:`mancal.analysis.unbalance.synchronous_response`.
"""
from __future__ import annotations

import math

from mancal.analysis.unbalance import grade_unbalance, parse_speed_range, service_speed, synchronous_response
from mancal.cli.commands._common import figure_output, print_json
from mancal.cli.commands._flags import flag_spelling
from mancal.cli.commands.simulate import resolve_gain
from mancal.errors import ArgumentError
from mancal.iso import DISPLACEMENT_ZONE_LIMITS
from mancal.loop.controller import load_controller
from mancal.loop.notch import NOTCH_MODES, NotchSpec
from mancal.model.systems import load_system
from mancal.plot.unbalance import plot_runup

__all__ = ["run_unbalance"]


def _number(text, flag: str, *, integer: bool = False) -> float:
    try:
        value = int(text) if integer else float(text)
    except (TypeError, ValueError):
        raise ArgumentError(f"{flag} must be a {'whole ' if integer else ''}number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ArgumentError(f"{flag} must be positive, got {text!r}")
    return value


def _notch_spec(args) -> NotchSpec | None:
    """``--notch``, ``--notch-gain``, ``--notch-speed`` checked (the notch needs ``--controller``)."""
    extra = [flag for key, flag in (("notch_gain", "--notch-gain"), ("notch_speed", "--notch-speed"))
             if getattr(args, key, None) is not None]
    if args.notch is None:
        if extra:
            raise ArgumentError(f"{extra[0]} applies with --notch force|displacement")
        return None
    if args.notch not in NOTCH_MODES:
        raise ArgumentError(f"--notch must be one of {', '.join(NOTCH_MODES)}, got {args.notch!r}")
    if not args.controller:
        raise ArgumentError("--notch is added to an output-feedback controller: give --controller FILE "
                            "(not --law/--gain, a state feedback)")
    gain = None if args.notch_gain is None else _number(args.notch_gain, "--notch-gain")
    speed = None if args.notch_speed is None else _number(args.notch_speed, "--notch-speed") * math.pi / 30
    return NotchSpec(args.notch, gain, speed)


def _print_notch(res, base) -> None:
    """The notch's line: its margin and the synchronous current and displacement with and without."""
    n = res.notch
    where = "scheduled with the speed" if n["speed_rad_s"] is None else f"at {n['speed_rad_s'] * 30 / math.pi:.5g} rpm"
    unit = "" if n["sampled"] else " 1/s"
    margin = "1 - max|z|" if n["sampled"] else "-max Re(s)"
    print(f"  {n['mode']} notch {where}: worst closed-loop margin ({margin}) {n['worst_margin']:.4g}{unit} at "
          f"{n['worst_margin_speed_rad_s'] * 30 / math.pi:.5g} rpm (gain {n['gain_at_worst_1_s']:.4g} 1/s)")
    print(f"  without the notch: largest orbit radius {1e6 * base.peak_displacement:.4g} um, largest current "
          f"{base.peak_current:.4g} A; with it {1e6 * res.peak_displacement:.4g} um, {res.peak_current:.4g} A")


def run_unbalance(args) -> int:
    """Run ``analyze unbalance`` from parsed arguments; refuses bad input before any work."""
    # The analysis modules load when the command runs, not when the CLI starts (as in analyze.py).
    import numpy as np

    if args.grade is None:
        raise ArgumentError("analyze unbalance needs --grade G (the ISO 1940 balance grade, mm/s)")
    grade = _number(args.grade, "--grade")
    points = 400 if args.speed_points is None else int(_number(args.speed_points, "--speed-points", integer=True))
    if not 2 <= points <= 100_000:
        raise ArgumentError(f"--speed-points must be between 2 and 100000, got {points}")
    clearance = None if args.clearance is None else _number(args.clearance, "--clearance")
    limit = None if args.current_limit is None else _number(args.current_limit, "--current-limit")
    lo_hi = None if args.speed is None else parse_speed_range(args.speed)
    notch = _notch_spec(args)
    out = figure_output(args.out, flag=flag_spelling(args, "out", "--figure"))
    system = load_system(args.system)
    w0 = service_speed(system)
    lo, hi = lo_hi if lo_hi is not None else (0.1 * w0, 1.2 * w0)
    imb = grade_unbalance(system, grade, speed=w0, couple=bool(args.couple))
    if args.controller:
        kw = {"controller": load_controller(args.controller)}
        source = f"controller {args.controller}"
    else:
        F, source = resolve_gain(args, system)
        kw = {"gain": F}
    speeds = np.linspace(lo, hi, points)
    res = synchronous_response(system, imb, speeds, clearance=clearance, current_limit=limit, notch=notch, **kw)
    base = None if notch is None else synchronous_response(system, imb, speeds, clearance=clearance,
                                                           current_limit=limit, **kw)
    files = []
    if out is not None:
        files = plot_runup(res, out, title=f"{system.name}: {source}; G {grade:g} "
                                            f"({'couple' if args.couple else 'static'})", baseline=base)
    doc = {"system": system.name, "gain_source": source, "grade_mm_s": grade, "service_speed_rad_s": w0,
           "unbalance": {"planes_m": list(imb.planes), "amounts_kg_m": list(imb.amounts),
                         "phases_rad": list(imb.phases)},
           **res.to_dict(curves=bool(args.json)), "files": [str(f) for f in files]}
    if base is not None:
        doc["without_notch"] = base.to_dict(curves=bool(args.json))
    if args.json:
        print_json(doc)
        return 0
    k = int(np.argmax(np.max(res.bearing_amplitude, axis=1)))
    gyro = "follow the speed" if res.speed_dependent else "at the system's own speed"
    print(f"system {system.name}: {source}; {res.loop}")
    print(f"  G {grade:g} at {w0 * 30 / math.pi:.5g} rpm: unbalance "
          + ", ".join(f"{1e6 * u:.4g} g mm at {l:+.4g} m" for u, l in zip(imb.amounts, imb.planes))
          + (" (180 deg apart)" if args.couple else " (in phase)"))
    print(f"  speeds {lo * 30 / math.pi:.5g}..{hi * 30 / math.pi:.5g} rpm, {points} points; gyroscopics "
          f"{gyro}")
    print(f"  largest orbit radius at a bearing {1e6 * res.peak_displacement:.4g} um at "
          f"{res.speeds[k] * 30 / math.pi:.5g} rpm: ISO 14839-2 zone {res.worst_zone} "
          f"(C_min = {1e6 * res.clearance:.4g} um; A/B/C below "
          f"{', '.join(f'{1e6 * z * res.clearance:.4g}' for z in DISPLACEMENT_ZONE_LIMITS)} um)")
    print(f"  largest control current {res.peak_current:.4g} A, limit {res.current_limit:.4g} A: "
          f"{'within' if res.within_current_limit else 'EXCEEDED'}")
    if res.force is not None:
        print(f"  largest bearing force (linearised) {float(np.max(np.abs(res.force))):.4g} N")
    if base is not None and res.notch is not None:
        _print_notch(res, base)
    for f in files:
        print(f"wrote {f}")
    return 0
