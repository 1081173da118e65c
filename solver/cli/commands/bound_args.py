"""The parser of ``mancal bound`` (its run: :mod:`mancal.cli.commands.bound`)."""
from __future__ import annotations

import argparse
import math

from mancal.cli.commands._flags import add_system_argument, positive_float


NAME = "bound"
HELP = "lower bound on the cost of every controller from x0 under the current and gap limits"
DESCRIPTION = """Solve the open-loop optimal control problem from x0 -- min int_0^T (x'Qx + u'Ru) dt +
x(T)'P_T x(T) with |u_i| <= I_max (default the bias I_0) and the radial displacement at the bearings
within a fraction of the gap (default 0.8 h) -- by direct multiple shooting (CasADi, IPOPT) on the
averaged (lti), time-periodic (ltp) or nonlinear model. On lti and ltp, with P_T the (periodic)
Riccati solution, the printed cost is a certified lower bound on the infinite-horizon cost of every
controller that keeps the limits from x0 (a dual bound that also covers the input discretization);
on the nonlinear model it is a local optimum, not a certified bound (see `certified` and `claim`)."""
ORDER = 42

_X0_HELP = ("comma-separated, one value per state in the order of `mancal model` (for a motor-bearing "
            "x_c, x_d, y_c, y_d in m, then their velocities in m/s); default 1e-4 on state 1")


def _limit(name: str, upper: float | None = None):
    """``type=``: a positive number (at most ``upper``), or ``none`` for no limit."""
    def parse(text: str):
        if text.strip().lower() in ("none", "inf"):
            return math.inf
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a positive number or 'none', got {text!r}") from None
        if not (math.isfinite(v) and v > 0 and (upper is None or v <= upper)):
            rng = f"in (0, {upper:g}]" if upper is not None else "a positive number"
            raise argparse.ArgumentTypeError(f"must be {rng} or 'none', got {text!r}")
        return v

    parse.__name__ = name
    return parse


def _intervals(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2, got {text!r}")
    return v


def _refine(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 4], got {text!r}") from None
    if not 0 <= v <= 4:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 4], got {text!r}")
    return v


#: Most intervals one solve may use (an NLP of (n + m) * N variables; 4000 intervals take minutes).
MAX_INTERVALS = 4000


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    parser.add_argument("--x0", metavar="X0", help="initial state, " + _X0_HELP)
    parser.add_argument("--model", choices=("lti", "ltp", "nonlinear"), default="lti",
                        help="model (default lti; ltp and nonlinear need a physical system: a motor-bearing or a "
                             "model package)")
    parser.add_argument("--t-end", "--horizon", dest="horizon", type=positive_float, metavar="S",
                        help="horizon T in s (default 10 time constants of the LQR loop, 21.6 ms on the prototype; "
                             "--horizon is an alias)")
    parser.add_argument("--i-max", type=_limit("current limit"), metavar="A",
                        help="input limit |u_i| <= A (default the bias I_0; 'none' for no limit)")
    parser.add_argument("--bus-voltage", type=positive_float, metavar="V",
                        help="voltage-driven coils on a bus of V volts (lti only): the coil currents become states "
                             "(L, R and back-EMF from the model package's coil equation), |v| <= V less each "
                             "channel's bias drop is the input limit and --i-max a limit on the current state")
    parser.add_argument("--gap-fraction", type=_limit("gap fraction", 1.0), default=0.8, metavar="F",
                        help="radial displacement limit as a fraction of the gap h, in (0, 1] (default 0.8; "
                             "'none' for no limit)")
    parser.add_argument("--gap-points", choices=("bearings", "sensors", "both"), default="bearings",
                        help="where the gap limit applies (default bearings)")
    parser.add_argument("--intervals", type=_intervals, default=120, metavar="N",
                        help=f"input intervals (default 120, at most {MAX_INTERVALS} on the finest grid)")
    parser.add_argument("--refine", type=_refine, default=0, metavar="K",
                        help="also solve on 2N, ..., 2^K N intervals and report the convergence (default 0)")
    parser.add_argument("--designs", action="store_true",
                        help="also design LQR, LQRd and PD2p for x0 and report each cost as a ratio to the bound")
    parser.add_argument("--controller", action="append", metavar="FILE", default=[],
                        help="also simulate this controller file (`mancal design controller --json`) on its "
                             "realistic loop from x0 and report its cost as a ratio to the bound (repeatable)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--trajectory", action="store_true", help="with --json: include t, x, u")
