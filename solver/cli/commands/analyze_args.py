"""The parser of ``mancal analyze`` (its run: :mod:`mancal.cli.commands.analyze`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import SpelledAs, add_system_argument, positive_float, positive_int
from mancal.cli.commands._unbalance_args import add_unbalance_arguments
from mancal.cli.commands.simulate_args import add_gain_arguments


NAME = "analyze"
HELP = ("Floquet stability of the 2w ripple, ISO 14839-3 margins, nonlinear region of attraction; "
        "--controller FILE: the realistic loop at the sensor point")
DESCRIPTION = (
    "floquet: monodromy of the time-periodic loop [5.4] over one ripple period pi/w, largest "
    "multiplier, equivalent exponent, within-period amplification, and (motor-bearing) a sweep of "
    "the electrical frequency giving the lowest w where the loop stays stable / below the "
    "amplification threshold. margins: input sensitivity of the state feedback u = F x per channel "
    "(loop broken at each plant input, the others closed), zone, gain and phase margins, MIMO peak -- "
    "with state feedback this is not the standard's measurement point. --controller FILE (no analysis "
    "name, or margins): an output feedback on the realistic loop, closed-loop eigenvalues (sampled: "
    "spectral radius) and the ISO 14839-3 sensitivity at the sensor point (disturbance injected into "
    "each sensor signal, the other loops closed), per channel and MIMO. attraction: "
    "largest initial displacement per direction from which the nonlinear loop recovers without "
    "contact or current violation. Directions: x_c, x_d, y_c, y_d along one sensor axis (sensor c "
    "the lower, d the upper); c@30deg (d@30deg) radial at 30 deg in the lower (upper) sensor plane, "
    "the other sensor at zero; cyl@30deg a translation (both sensors displaced alike), con@30deg "
    "a tilt (the sensors displaced oppositely). unbalance: synchronous response to an ISO 1940 balance grade "
    "over a speed range (state feedback or --controller FILE), ISO 14839-2 zones at the bearings, currents.")
ORDER = 45


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("analysis", choices=("floquet", "margins", "attraction", "unbalance"), nargs="?",
                        help="the analysis (required with --law/--gain; with --controller omit it or give margins)")
    add_system_argument(parser)
    add_gain_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--figure", "--out", dest="out", metavar="FILE", action=SpelledAs,
                        help="plot to FILE.png and FILE.svg (FILE may end in .png or .svg; --out is an alias)")
    g = parser.add_argument_group("floquet")
    g.add_argument("--omega", type=positive_float,
                   help="electrical frequency w (rad/s) of a matrix system (a motor-bearing uses its own; "
                        "change it in the parameter file)")
    g.add_argument("--no-sweep", action="store_true", default=None, help="skip the frequency sweep")
    g.add_argument("--points", "--count", dest="count", type=positive_int, action=SpelledAs,
                   help="frequency sweep points (default 200; --count is an alias)")
    g.add_argument("--w-min", type=positive_float, help="sweep start (rad/s; default w/20)")
    g.add_argument("--w-max", type=positive_float, help="sweep end (rad/s; default 4 w)")
    g.add_argument("--curves", action="store_true", default=None, help="with --json: include the sweep curves")
    a = parser.add_argument_group("attraction")
    a.add_argument("--model", choices=("nonlinear", "ltp", "lti"),
                   help="model for the region of attraction (default nonlinear)")
    a.add_argument("--iterations", type=positive_int, help="bisection halvings (default 12)")
    a.add_argument("--t-end", type=positive_float, help="horizon in s (default from the decay rate)")
    add_unbalance_arguments(parser)
