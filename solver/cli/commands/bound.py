"""``mancal bound``: the constrained optimal bound, the lowest cost any controller can reach from x0."""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from mancal.analysis.bound import compare_controller, compare_designs, optimal_bound
from mancal.cli.commands._common import parse_vector, print_json
from mancal.cli.progress import StageProgress
from mancal.cli.commands.bound_args import MAX_INTERVALS
from mancal.errors import ArgumentError
from mancal.loop.controller import load_controller
from mancal.model.systems import load_system

def run(args: argparse.Namespace) -> int:
    if args.trajectory and not args.json:
        raise ArgumentError("--trajectory needs --json")
    if args.intervals * 2 ** args.refine > MAX_INTERVALS:
        raise ArgumentError(f"--intervals {args.intervals} with --refine {args.refine} means "
                            f"{args.intervals * 2 ** args.refine} intervals on the finest grid; "
                            f"at most {MAX_INTERVALS}")
    system = load_system(args.system)

    if args.bus_voltage is not None and (args.designs or args.controller):
        # the designs and controller files are compared on the current-driven plant and cost
        raise ArgumentError("--bus-voltage cannot be combined with --designs or --controller: their costs are "
                            "computed on the current-driven plant, which the voltage-limited bound does not cover")
    controllers = [(path, load_controller(path)) for path in args.controller]   # refused before any work
    x0 = parse_vector(args.x0, "--x0", system.n) if args.x0 else np.eye(system.n)[0] * 1e-4
    if not np.any(x0):
        raise ArgumentError("--x0 must not be the zero vector (the bound would be zero)")
    if args.model != "lti" and not system.is_physical:
        raise ArgumentError(f"--model {args.model} needs a physical system; {system.name!r} is given by its "
                            "matrices (use --model lti)")
    if not system.is_physical and args.i_max is None:
        args.i_max = math.inf
    gap_fraction = None if args.gap_fraction == math.inf else args.gap_fraction
    say = StageProgress("bound")
    say(f"the bound on the {args.model} model ({args.intervals} intervals"
        f"{f', {args.refine} refinements' if args.refine else ''})")
    try:
        b = optimal_bound(system, x0, args.model, horizon=args.horizon, I_max=args.i_max, gap_fraction=gap_fraction,
                          intervals=args.intervals, gap_points=args.gap_points, refinements=args.refine,
                          bus_voltage=args.bus_voltage)
    except ArgumentError as exc:
        # The library names its arguments; name the flags here.
        msg = str(exc)
        for arg, flag in (("gap_fraction", "--gap-fraction"), ("I_max", "--i-max"), ("x0", "--x0"),
                          ("horizon", "--horizon"), ("intervals", "--intervals"),
                          ("bus_voltage", "--bus-voltage")):
            msg = msg.replace(arg, flag)
        raise ArgumentError(msg) from None
    rows = compare_designs(system, b, say=say) if args.designs else None
    ctl_rows = []
    for path, c in controllers:
        say(f"simulating the realistic loop of {path}")
        ctl_rows.append(dict(compare_controller(system, b, c), file=str(path)))
    failed = [r["law"] for r in rows or [] if r.get("failed")]
    say.done(f"the bound{f', {len(rows)} designs' if rows else ''}"
             f"{f', {len(ctl_rows)} controller file(s)' if ctl_rows else ''}"
             f"{f' ({len(failed)} design(s) failed: ' + ', '.join(failed) + ')' if failed else ''}")
    if args.json:
        d = b.to_dict(trajectory=args.trajectory)
        if rows is not None:
            d["designs"] = rows
        if ctl_rows:
            d["controllers"] = ctl_rows
        print_json(d)
        return 0
    unit = " A" if system.is_physical else ""
    print(f"system {system.name}, model {b.model}: bound on the cost from x0 = "
          f"[{', '.join(f'{v:.3g}' for v in x0)}]")
    print(f"cost               {b.cost:.8g}")
    print(f"certified          {'yes' if b.certified else 'no'}")
    print(f"horizon_s          {b.horizon_s:.6g}")
    print(f"intervals          {b.intervals}")
    print(f"max_abs_input      {', '.join(f'{v:.4g}' for v in b.max_abs_input)}{unit}  (I_max {b.I_max:g}{unit})")
    if b.bus_voltage is not None and b.max_abs_voltage is not None and b.voltage_limit is not None:
        print(f"max_abs_voltage    {', '.join(f'{v:.4g}' for v in b.max_abs_voltage)} V  (bus {b.bus_voltage:g} V, "
              f"headroom {', '.join(f'{v:.4g}' for v in b.voltage_limit)} V)")
    if b.gap_limit is not None:
        print(f"max_gap_ratio      {b.max_gap_ratio:.4g}  (limit {b.gap_limit:.4g} m at the {b.gap_points})")
    print(f"discrete_cost      {b.discrete_cost:.8g}  (piecewise-constant optimum)")
    print(f"unconstrained_cost {b.unconstrained_cost:.8g}  ({'LQR' if b.model == 'lti' else 'periodic LQR'})")
    if b.bus_voltage is not None:
        print(f"active             current {b.active['current']} nodes, voltage {b.active['voltage']} intervals, "
              f"gap {b.active['gap']} nodes")
    else:
        print(f"active             current {b.active['current']} intervals, gap {b.active['gap']} nodes")
    if len(b.convergence) > 1:
        for c in b.convergence:
            lb = "-" if c["lower_bound"] is None else f"{c['lower_bound']:.8g}"
            print(f"  N = {c['intervals']:5d}: discrete {c['discrete_cost']:.8g}, lower bound {lb}")
    print(f"solver             {b.solver['return_status']}, {b.solver['iterations']} iterations, "
          f"{b.solver['time_s']:.3g} s")
    print(f"claim: {b.claim}")
    if rows is not None:
        for r in rows:
            if r.get("failed"):
                print(f"  {r['law']:5s} FAILED  ({r['note']})")
                continue
            print(f"  {r['law']:5s} cost {r['cost']:.6g}  ratio {r['ratio']:.4g}  "
                  f"{'admissible' if r['admissible'] else 'violates the limits'}"
                  + (f"  ({r['note']})" if r["note"] else ""))
    for r in ctl_rows:
        print(f"  {r['file']}: cost {r['cost']:.6g}  ratio {r['ratio']:.4g}  max|i| {max(r['max_abs_input']):.3g}  "
              f"{'admissible' if r['admissible'] else 'violates the limits'}  ({r['note']})")
    if not b.certified:
        print("note: this bound is not certified (see claim)", file=sys.stderr)
    return 0
