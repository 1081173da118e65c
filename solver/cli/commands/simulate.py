"""``mancal simulate``: a design's closed loop on the averaged, time-periodic and nonlinear models.

Also holds the gain-source arguments (``--law`` / ``--gain``) shared with ``mancal analyze``.
"""
from __future__ import annotations

import argparse
import math
import warnings
from pathlib import Path

import numpy as np

from mancal.cli.commands._common import (add_system_argument, figure_output, parse_vector, positive_float,
                                         print_json, state_labels)
from mancal.errors import ArgumentError, MancalWarning, NumericalError, ResourceError

NAME = "simulate"
HELP = "simulate u = F x on the averaged (LTI), time-periodic (LTP) or nonlinear model"
DESCRIPTION = (
    "Closed-loop response of a design's gain on the averaged model [5.6], the time-periodic model "
    "[5.4] (2w ripple of the control gain) and the nonlinear four-pole network model, with bearing "
    "contact (radial displacement reaching the gap h) and coil current amplitude I_0 -+ u going "
    "negative reported as events. Without --model, every model the system supports is simulated "
    "and overlaid. States of a motor-bearing: x_c, x_d, y_c, y_d = horizontal displacements (m) at "
    "the lower sensor c and the upper sensor d, then their velocities (m/s); inputs u_ax, u_bx, "
    "u_ay, u_by = control currents (A) of the lower bearing a and the upper bearing b "
    "(mancal model lists any system's states).")
ORDER = 40

LAWS = ("lqr", "lqrd", "pd2p")

_X0_HELP = ("comma-separated, one value per state in the order of `mancal model`: for a motor-bearing "
            "x_c, x_d, y_c, y_d (m: displacements at the lower sensor c and the upper sensor d) then "
            "x_c', x_d', y_c', y_d' (m/s)")


# ----------------------------------------------------------------------------- gain source


def add_gain_arguments(parser: argparse.ArgumentParser) -> None:
    """``--law LAW | --gain FILE`` and ``--design-x0`` (the design's ``--x0``)."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--law", choices=LAWS,
                     help="design the gain with this law, exactly as `mancal design LAW` does (same "
                          "method and criterion defaults; --design-x0 is design's --x0)")
    src.add_argument("--gain", metavar="FILE",
                     help="read the gain F (m x n, u = F x) from .npy, .csv or .json "
                          "(a matrix, or an object with key 'F' such as mancal design --json output)")
    parser.add_argument("--design-x0", metavar="X0",
                        help="initial state the design optimizes for (as `mancal design --x0`), " + _X0_HELP
                             + "; without it the design minimizes tr(P)/n, as `mancal design` does")


def load_gain_file(path: str, m: int, n: int) -> np.ndarray:
    """Read a gain matrix (m, n) from ``.npy``, ``.csv`` or ``.json``; errors name ``--gain``."""
    from mancal.laws.dispatch import load_gain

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
    from mancal.laws.dispatch import design

    d = design(system, args.law, x0=x0)
    if not d.ok:
        # A design that did not converge or does not stabilize is never used as a gain.
        raise NumericalError(f"the {args.law} design failed ({d.message}); nothing to analyse")
    return np.asarray(d.F, dtype=float), f"{args.law} design{note}"


def warn_if_not_stabilizing(system, F, source: str) -> float:
    """Warn (one line on stderr) when ``A + B F`` is not Hurwitz; return its spectral abscissa."""
    absc = float(np.max(np.linalg.eigvals(system.A + system.B @ F).real))
    if absc >= 0:
        warnings.warn(f"the {source} does not stabilize the averaged model: spectral abscissa of A + B F "
                      f"is {absc:+.4g} 1/s, the response grows", MancalWarning, stacklevel=2)
    return absc


# ----------------------------------------------------------------------------- command


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    add_gain_arguments(parser)
    parser.add_argument("--model", choices=("lti", "ltp", "nonlinear"),
                        help="model to simulate (default: all the system supports, overlaid)")
    parser.add_argument("--x0", metavar="X0",
                        help="initial state, " + _X0_HELP + " (default 1e-4 on state 1, e.g. x_c = 0.1 mm, "
                             "SPEC 6)")
    parser.add_argument("--t-end", type=positive_float, metavar="T",
                        help="final time in s (default 0.02 for a motor-bearing, else 5 decay times)")
    parser.add_argument("--contact", choices=("radial", "axis"), default="radial",
                        help="contact criterion at the bearings (default radial)")
    parser.add_argument("--stop", choices=("contact", "any", "none"), default="contact",
                        help="which limit event ends the simulation (default contact: a coil current "
                             "violation is reported and the response integrated on)")
    parser.add_argument("--out", metavar="FILE",
                        help="plot states 1 and 2 to FILE.png and FILE.svg (FILE may end in .png or .svg)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--samples", action="store_true", help="with --json: include t, x, u samples")


def _default_t_end(system, F) -> float:
    if system.is_physical:
        return 0.02
    absc = float(np.max(np.linalg.eigvals(system.A + system.B @ F).real))
    return 5 * math.log(100) / -absc if absc < 0 else 10.0


def run(args) -> int:
    from mancal.guards import check_simulation_budget
    from mancal.model.systems import load_system
    from mancal.plot.simulation import plot_responses
    from mancal.simulation.simulate import physical_limits, simulate

    # Everything that can be refused from the arguments alone is refused before any work.
    if args.samples and not args.json:
        raise ArgumentError("--samples applies with --json only (the text output has no samples)")
    out = figure_output(args.out)
    system = load_system(args.system)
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
    results = {m: simulate(system, F, x0, t_end, model=m, limits=limits, terminal=terminal) for m in models}
    files = []
    if out is not None:
        label = args.law or Path(args.gain).stem
        files = plot_responses({label: results}, out,
                               title=f"{system.name}: {source}", gap=limits.gap if limits else None)
    if args.json:
        print_json({
            "system": system.name, "gain_source": source, "F": F, "x0": x0, "t_end": t_end,
            "stabilizing": absc < 0, "spectral_abscissa": absc,
            "limits": None if limits is None else {"gap_m": limits.gap, "bias_current_A": limits.bias_current,
                                                   "contact": limits.contact},
            "results": {m: r.to_dict(samples=args.samples) for m, r in results.items()},
            "files": [str(f) for f in files],
        })
        return 0
    states, _ = state_labels(system)
    unit_x, unit_u = system.state_units[0], system.input_units[0]
    sx, su = (f" {unit_x}" if unit_x else ""), (f" {unit_u}" if unit_u else "")
    x0_text = ", ".join(f"{v:.3g}" for v in x0)
    print(f"system {system.name}: {source}; x0 = [{x0_text}] (states {', '.join(states)}); t_end = {t_end:g} s")
    for m, r in results.items():
        if r.events:
            ev = "; ".join(f"{e.kind} (channel {e.channel}, value {e.value:.4g}) at t = {1e3 * e.time:.3f} ms"
                           for e in r.events)
        elif limits is None:
            ev = "no limits watched (a matrix system has none)"
        else:
            ev = "no limit reached"
        if absc >= 0:
            ev += f"; the loop is UNSTABLE (spectral abscissa {absc:+.3g} 1/s)"
        print(f"  {m:9s}: max|{system.state_names[0]}| = {np.max(np.abs(r.x[:, 0])):.4e}{sx}, "
              f"max|u| = {np.max(np.abs(r.u)):.4e}{su}, "
              f"|positions(t_end)| = {np.linalg.norm(r.x[-1, : system.n // 2]):.3e}{sx}; {ev}")
    for f in files:
        print(f"wrote {f}")
    return 0
