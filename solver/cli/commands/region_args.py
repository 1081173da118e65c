"""The parser of ``mancal region`` (its run: :mod:`mancal.cli.commands.region`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import SpelledAs, add_system_argument, positive_float


NAME = "region"
HELP = "draw the stabilizing region of the two-parameter PD gain F = [pI, dI]"
DESCRIPTION = """Trace the boundary of the (p, d) region where F = [pI, dI] stabilizes, along rays
from a stabilizing center (thesis ch. 6.2), and write it as PNG and SVG (region.png and
region.svg in the working directory unless --figure is given; with --json, a figure is written
only when --figure is given). Gains act as u = F x; p in A/m and d in A s/m on a motor-bearing."""
ORDER = 30

#: Default rays of the boundary data (the thesis's ch. 6.2) and of a figure: the thesis's range
#: leaves the lower-left quadrant (more negative p and d, where the region extends) unsampled,
#: so a figure gets the full circle.
THESIS_ANGLES = "-45,180"
FIGURE_ANGLES = "-180,180"


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    parser.add_argument("--figure", "--out", dest="out", default=None, metavar="FILE", action=SpelledAs,
                        help="output figure: FILE.png and FILE.svg are written (FILE may end in .png or .svg; "
                             "default region.png without --json, no figure with --json; --out is an alias)")
    parser.add_argument("--step-deg", type=positive_float, default=0.125,
                        help="ray angle step in degrees (default 0.125)")
    parser.add_argument("--angles", default=None, metavar="FROM,TO",
                        help=f"first and last ray angle in degrees (default: {FIGURE_ANGLES} -- the full circle "
                             f"-- when a figure is written, else the thesis's {THESIS_ANGLES})")
    parser.add_argument("--center", metavar="p,d",
                        help="stabilizing point (p, d) the rays start from (A/m, A s/m on a motor-bearing), e.g. "
                             "--center -4,-4.5 (default: the PD2p optimum)")
    parser.add_argument("--tol", type=positive_float, default=1e-6, help="bracket width on each ray (default 1e-6)")
    parser.add_argument("--method", choices=("crossing", "bisection"), default="crossing",
                        help="crossing (default; boundary located from the characteristic polynomial, verified "
                             "by eigenvalues) or bisection (thesis rule)")
    parser.add_argument("--json", action="store_true", help="print the boundary points as JSON on stdout")
