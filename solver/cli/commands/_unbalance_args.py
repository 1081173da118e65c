"""The flags of ``mancal analyze unbalance`` (their run: :mod:`mancal.cli.commands._unbalance`)."""
from __future__ import annotations

import argparse

__all__ = ["UNBALANCE_FLAGS", "add_unbalance_arguments"]

#: Flags of ``analyze unbalance`` only (refused with the other analyses).
UNBALANCE_FLAGS = {"grade": "--grade", "speed": "--speed", "clearance": "--clearance", "couple": "--couple",
                   "current_limit": "--current-limit", "speed_points": "--speed-points", "notch": "--notch",
                   "notch_gain": "--notch-gain", "notch_speed": "--notch-speed"}


def add_unbalance_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``unbalance`` group of ``mancal analyze``."""
    g = parser.add_argument_group("unbalance")
    g.add_argument("--grade", metavar="G", help="ISO 1940 balance grade G (mm/s): e = G / Omega at the rotor's "
                                               "own speed, split between the bearing planes")
    g.add_argument("--speed", metavar="FROM,TO", help="speed range in rpm (default 10 %%..120 %% of the rotor's speed)")
    g.add_argument("--speed-points", metavar="N", help="speeds in the range (default 400)")
    g.add_argument("--couple", action="store_true", default=None,
                   help="the two planes' unbalances 180 deg apart (default in phase)")
    g.add_argument("--clearance", metavar="M", help="touchdown clearance C_min (m) of the ISO 14839-2 zones "
                                                   "(default the magnetic air gap)")
    g.add_argument("--current-limit", metavar="A", help="largest control current |u| (A; default the bias current)")
    g.add_argument("--notch", metavar="MODE", help="add a generalized notch at the rotor speed to --controller: "
                                                  "force (no synchronous current) or displacement (no synchronous "
                                                  "sensor signal); scheduled with the speed unless --notch-speed")
    g.add_argument("--notch-gain", metavar="EPS", help="notch gain eps (1/s): its poles at j Omega - eps/2 "
                                                      "(default 0.1 Omega at each speed)")
    g.add_argument("--notch-speed", metavar="RPM", help="a fixed notch at this speed (rpm) instead of one scheduled "
                                                       "with the speed")
