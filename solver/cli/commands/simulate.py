"""``mancal simulate``: a design's closed loop on the averaged, time-periodic and nonlinear models.

Also holds the gain-source arguments (``--law`` / ``--gain``) shared with ``mancal analyze``.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from mancal.cli.commands._common import add_system_argument, parse_vector, print_json
from mancal.errors import ArgumentError

NAME = "simulate"
HELP = "simulate u = F x on the averaged (LTI), time-periodic (LTP) or nonlinear model"
DESCRIPTION = (
    "Closed-loop response of a design's gain on the averaged model [5.6], the time-periodic model "
    "[5.4] (2w ripple of the control gain) and the nonlinear four-pole network model, with bearing "
    "contact (radial displacement reaching the gap h) and coil current amplitude I_0 -+ u going "
    "negative reported as events. Without --model, every model the system supports is simulated "
    "and overlaid.")
ORDER = 40

LAWS = ("lqr", "lqrd", "pd2p")


# ----------------------------------------------------------------------------- gain source


def add_gain_arguments(parser: argparse.ArgumentParser) -> None:
    """``--law LAW | --gain FILE`` and ``--design-x0`` (for lqrd)."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--law", choices=LAWS, help="design the gain with this law (as mancal design)")
    src.add_argument("--gain", metavar="FILE",
                     help="read the gain F (m x n, u = F x) from .npy, .csv or .json "
                          "(a matrix, or an object with key 'F' such as mancal design --json output)")
    parser.add_argument("--design-x0", metavar="X0",
                        help="initial state the lqrd design optimizes for, comma-separated "
                             "(default 1e-4 on every position, 0 on velocities — SPEC 8.1.1)")


def load_gain_file(path: str, m: int, n: int) -> np.ndarray:
    """Read a gain matrix (m, n) from ``.npy``, ``.csv`` or ``.json``; errors name ``--gain``."""
    from mancal.design.dispatch import load_gain

    return load_gain(path, (m, n), name="--gain")


def default_design_x0(system) -> np.ndarray:
    """``1e-4`` on every position, 0 on the velocities (the thesis's lqrd initial state)."""
    p = system.n // 2
    return np.r_[np.full(p, 1e-4), np.zeros(system.n - p)]


def resolve_gain(args, system) -> tuple[np.ndarray, str]:
    """The gain from ``--law`` (designed now) or ``--gain``, and a line saying where it came from."""
    if args.gain:
        return load_gain_file(args.gain, system.m, system.n), f"gain read from {args.gain}"
    x0, note = None, ""
    if args.law == "lqrd":
        if args.design_x0:
            x0 = parse_vector(args.design_x0, "--design-x0", system.n)
            note = f" (design x0 = {args.design_x0})"
        else:
            x0 = default_design_x0(system)
            note = " (design x0 not given: using 1e-4 on every position, 0 on velocities, as the thesis's Ex. 6.4)"
    elif args.design_x0:
        raise ArgumentError(f"--design-x0 applies to --law lqrd only, not {args.law}")
    from mancal.design.dispatch import design

    d = design(system, args.law, x0=x0)
    if not d.ok:
        # A design that did not converge or does not stabilize is never used as a gain.
        raise ArgumentError(f"the {args.law} design failed ({d.message}); nothing to analyse")
    return np.asarray(d.F, dtype=float), f"{args.law} design{note}"


# ----------------------------------------------------------------------------- command


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    add_gain_arguments(parser)
    parser.add_argument("--model", choices=("lti", "ltp", "nonlinear"),
                        help="model to simulate (default: all the system supports, overlaid)")
    parser.add_argument("--x0", metavar="X0",
                        help="initial state, comma-separated (default 1e-4 e1: 1e-4 m on state 1, SPEC 6)")
    parser.add_argument("--t-end", type=float, metavar="T",
                        help="final time in s (default 0.02 for a motor-bearing, else 5 decay times)")
    parser.add_argument("--contact", choices=("radial", "axis"), default="radial",
                        help="contact criterion at the bearings (default radial)")
    parser.add_argument("--stop", choices=("contact", "any", "none"), default="contact",
                        help="which limit event ends the simulation (default contact: a coil current "
                             "violation is reported and the response integrated on)")
    parser.add_argument("--out", metavar="FILE", help="plot states 1 and 2 to FILE (.png and .svg)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--samples", action="store_true", help="with --json: include t, x, u samples")


def _default_t_end(system, F) -> float:
    if system.is_physical:
        return 0.02
    absc = float(np.max(np.linalg.eigvals(system.A + system.B @ F).real))
    return 5 * math.log(100) / -absc if absc < 0 else 10.0


def run(args) -> int:
    from mancal.simulation.simulate import physical_limits, plot_responses, simulate
    from mancal.model.systems import load_system

    system = load_system(args.system)
    F, source = resolve_gain(args, system)
    x0 = parse_vector(args.x0, "--x0", system.n) if args.x0 else np.eye(system.n)[0] * 1e-4
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise ArgumentError(f"--t-end must be a positive number of seconds, got {args.t_end}")
    t_end = args.t_end if args.t_end is not None else _default_t_end(system, F)
    if args.model:
        models = [args.model]
    else:
        models = ["lti", "ltp", "nonlinear"] if system.is_physical else ["lti"]
    if args.contact != "radial" and not system.is_physical:
        raise ArgumentError("--contact applies to motor-bearing systems only")
    limits = physical_limits(system, args.contact) if system.is_physical else None
    terminal = {"contact": ("contact",), "any": True, "none": False}[args.stop]
    results = {m: simulate(system, F, x0, t_end, model=m, limits=limits, terminal=terminal) for m in models}
    files = []
    if args.out:
        label = args.law or Path(args.gain).stem
        files = plot_responses({label: results}, args.out,
                               title=f"{system.name}: {source}", gap=limits.gap if limits else None)
    if args.json:
        print_json({
            "system": system.name, "gain_source": source, "F": F, "x0": x0, "t_end": t_end,
            "limits": None if limits is None else {"gap_m": limits.gap, "bias_current_A": limits.bias_current,
                                                   "contact": limits.contact},
            "results": {m: r.to_dict(samples=args.samples) for m, r in results.items()},
            "files": [str(f) for f in files],
        })
        return 0
    x0_text = ", ".join(f"{v:.3g}" for v in x0)
    print(f"system {system.name}: {source}; x0 = [{x0_text}]; t_end = {t_end:g} s")
    for m, r in results.items():
        if r.events:
            ev = "; ".join(f"{e.kind} (channel {e.channel}, value {e.value:.4g}) at t = {1e3 * e.time:.3f} ms"
                           for e in r.events)
        else:
            ev = "no limit reached"
        print(f"  {m:9s}: max|x1| = {np.max(np.abs(r.x[:, 0])):.4e} m, max|u| = {np.max(np.abs(r.u)):.4e} A, "
              f"|x(t_end)| = {np.linalg.norm(r.x[-1, : system.n // 2]):.3e} m; {ev}")
    for f in files:
        print(f"wrote {f}")
    return 0
