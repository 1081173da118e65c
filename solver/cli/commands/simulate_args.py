"""The parser of ``mancal simulate`` and the gain-source flags it shares with ``mancal analyze``
(the run: :mod:`mancal.cli.commands.simulate`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import add_system_argument, positive_float


NAME = "simulate"
HELP = "simulate u = F x on the averaged (LTI), time-periodic (LTP) or nonlinear model"
DESCRIPTION = (
    "Closed-loop response of a design's gain on the averaged model [5.6], the time-periodic model "
    "[5.4] (2w ripple of the control gain) and the nonlinear four-pole network model, with bearing "
    "contact (radial displacement reaching the gap h) and coil current amplitude I_0 -+ u going "
    "negative reported as events. Without --model, every model the system supports is simulated "
    "and overlaid. States of a motor-bearing: x_c, x_d, y_c, y_d = horizontal displacements (m) at "
    "the lower sensor c and the upper sensor d, then their velocities (m/s); inputs a.u_x, b.u_x, "
    "a.u_y, b.u_y = control currents (A) of the lower bearing a and the upper bearing b "
    "(mancal model lists any system's states).")
ORDER = 40

LAWS = ("lqr", "lqrd", "pd2p")

_X0_HELP = ("comma-separated, one value per state in the order of `mancal model`: for a motor-bearing "
            "x_c, x_d, y_c, y_d (m: displacements at the lower sensor c and the upper sensor d) then "
            "x_c', x_d', y_c', y_d' (m/s)")


def add_gain_arguments(parser: argparse.ArgumentParser) -> None:
    """``--law LAW | --gain FILE | --controller FILE`` and ``--design-x0`` (the design's ``--x0``).

    The group is not ``required`` for argparse: :func:`require_gain_source` refuses a call
    without any of them (so that the message can say which ones exist).
    """
    src = parser.add_mutually_exclusive_group(required=False)
    src.add_argument("--law", choices=LAWS,
                     help="design the gain with this law, exactly as `mancal design LAW` does (same "
                          "method and criterion defaults; --design-x0 is design's --x0)")
    src.add_argument("--gain", metavar="FILE",
                     help="read the gain F (m x n, u = F x) from .npy, .csv or .json "
                          "(a matrix, or an object with key 'F' such as mancal design --json output)")
    src.add_argument("--controller", metavar="FILE",
                     help="a controller file (JSON, kind mancal-controller, e.g. from mancal design controller "
                          "--spec F --json): an output feedback from the sensors on the realistic loop (sensor "
                          "and amplifier dynamics, sampled controller with its delay) that the file specifies")
    parser.add_argument("--design-x0", metavar="X0",
                        help="initial state the design optimizes for (as `mancal design --x0`), " + _X0_HELP
                             + "; without it the design minimizes tr(P)/n, as `mancal design` does")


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
    parser.add_argument("--figure", "--out", dest="out", metavar="FILE",
                        help="plot states 1 and 2 and the largest command against +-I_0 to FILE.png and "
                             "FILE.svg (FILE may end in .png or .svg; --out is an alias)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--samples", action="store_true", help="with --json: include t, x, u samples")
    c = parser.add_argument_group("realistic loop (--controller)")
    c.add_argument("--controller-init", choices=("zero", "settled"),
                   help="initial controller state: zero, or settled on the first sensor reading (default: the "
                        "file's initial_controller_state, what its design assumed; else zero)")
    c.add_argument("--noise", action="store_true", default=None,
                   help="add the sensors' noise_rms (from the controller file's loop) to the samples")
    c.add_argument("--seed", type=int, help="seed of the sensor noise (default 0)")
    g = parser.add_argument_group("unbalance")
    g.add_argument("--unbalance-grade", type=positive_float, metavar="G",
                   help="force the rotor with the residual unbalance of ISO 1940 balance grade G (mm/s): e = G / "
                        "Omega at the rotor's own speed, split between the bearing planes (as analyze unbalance "
                        "--grade), spinning at --speed")
    g.add_argument("--speed", type=positive_float, metavar="RPM",
                   help="spin speed of the unbalance in rpm (default the rotor's own; the model's gyroscopic terms "
                        "stay those of its own speed)")
