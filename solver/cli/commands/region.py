"""``mancal region``: the stabilizing region of F = [pI, dI] in the (p, d) plane."""
from __future__ import annotations

import argparse
import sys

from mancal.analysis.region import stabilizing_region, DEFAULT_RADIUS
from mancal.cli.commands._common import figure_output, parse_vector, print_json
from mancal.cli.commands._flags import flag_spelling
from mancal.cli.commands.region_args import FIGURE_ANGLES, THESIS_ANGLES
from mancal.errors import ArgumentError
from mancal.guards import check_region_budget
from mancal.model.systems import load_system
from mancal.plot.region import plot_region

#: Smallest --tol: below it a bracket is within the rounding error of a boundary distance.
MIN_TOL = 1e-10


def run(args: argparse.Namespace) -> int:
    # Refuse from the arguments alone, before any work: the figure's path, the angles, the budget.
    out = figure_output(args.out if args.out is not None or args.json else "region.png",
                        flag=flag_spelling(args, "out", "--figure"))
    text = args.angles or (FIGURE_ANGLES if out is not None else THESIS_ANGLES)
    angles = parse_vector(text, "--angles", 2, what="first and last angle in degrees")
    if not angles[0] < angles[1]:
        raise ArgumentError(f"--angles must be FROM,TO with FROM < TO, got {text!r}")
    check_region_budget((angles[0], angles[1]), args.step_deg, flag="--step-deg")

    # The bracket must be narrower than the first bracket end, and wider than the rounding of
    # a boundary distance (bisection cannot halve below it).
    if not MIN_TOL <= args.tol < DEFAULT_RADIUS:
        raise ArgumentError(f"--tol must be in [{MIN_TOL:g}, {DEFAULT_RADIUS:g}) (the bracket width in units of "
                            f"(p, d)), got {args.tol:g}")
    center = None if args.center is None else parse_vector(args.center, "--center", 2, what="p and d")
    system = load_system(args.system)
    if system.n != 2 * system.m:
        raise ArgumentError(f"F = [pI, dI] needs n = 2 m (positions then velocities, one input per position); "
                            f"system {system.name!r} has n = {system.n}, m = {system.m}")
    region = stabilizing_region(system, center, angles=(angles[0], angles[1]), step_deg=args.step_deg,
                                tol=args.tol, method=args.method)
    files = []
    if out is not None:
        files = plot_region(region, out)
    if args.json:
        print_json(region.to_dict() | {"files": [str(f) for f in files]})
    else:
        pu, du = (" A/m", " A s/m") if system.is_physical else ("", "")
        print(f"{region.angles_deg.size} rays from (p, d) = ({region.center[0]:.6g}{pu}, {region.center[1]:.6g}{du}), "
              f"{region.n_unbounded} unbounded (stable to distance {region.max_radius:.3g} in the (p, d) plane); "
              f"wrote {', '.join(str(f) for f in files) or 'no figure'}")
    if region.n_unbounded:
        print(f"note: {region.n_unbounded} ray(s) stay stable out to distance {region.max_radius:.3g}",
              file=sys.stderr)
    return 0
