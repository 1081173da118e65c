"""``mancal design {lqr,lqrd,pd2p}``: design a static state feedback and print it."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from ._common import add_system_argument, eigen_pairs, parse_vector, print_json

NAME = "design"
HELP = "design a gain: centralized LQR, decentralized LQRd, or two-parameter PD (PD2p)"
DESCRIPTION = """Design u = F x for a system. lqr: Riccati. lqrd: decentralized fixed point for an
initial state (--x0 required). pd2p: F = [pI, dI], Case II fixed point (tr(P)/n).
A design that does not converge, or converges to a non-stabilizing gain, exits with status 1
and a one-line reason on stderr (with --json the result, stabilizing false, is still printed)."""
ORDER = 20


def configure(parser: argparse.ArgumentParser) -> None:
    from ..designs import LAWS, available_methods

    parser.add_argument("law", choices=LAWS, help="control law")
    add_system_argument(parser)
    parser.add_argument("--method", default="fixed-point",
                        help=f"algorithm (available: {', '.join(available_methods())}; default fixed-point)")
    parser.add_argument("--x0", metavar="v1,...,vn", help="initial state (required for lqrd)")
    parser.add_argument("--init", metavar="lqr|decentralized|FILE",
                        help="starting gain: lqr, decentralized, or a .npy/.csv/.json matrix file")
    parser.add_argument("--tol", type=float, help="stopping tolerance (law's rule; default: the law's)")
    parser.add_argument("--max-iter", type=int, help="iteration limit")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from ..designs import design
    from ..systems import load_system

    system = load_system(args.system)
    x0 = None if args.x0 is None else parse_vector(args.x0, "--x0", system.n)
    d = design(system, args.law, method=args.method, x0=x0, init=args.init, tol=args.tol,
               max_iter=args.max_iter)
    if args.json:
        print_json(d.to_dict())
    else:
        _print_text(d)
    if not d.ok:
        reason = d.message or ("the gain does not stabilize" if not d.stabilizing else "did not converge")
        print(f"mancal design: failed: {reason}", file=sys.stderr)
        return 1
    return 0


def _print_text(d) -> None:
    out = sys.stdout
    print(f"law {d.law} ({d.method}) on {d.system}: {d.message}", file=out)
    with np.printoptions(precision=6, suppress=False, linewidth=120):
        print("F =", file=out)
        print(np.asarray(d.F), file=out)
    if d.p is not None:
        print(f"p = {d.p:.6g}   d = {d.d:.6g}", file=out)
    print(f"tr(P)/n = {d.cost_trace:.6g}", file=out)
    if d.cost_x0 is not None:
        print(f"x0' P x0 = {d.cost_x0:.6g}", file=out)
    ev = ", ".join(f"{re:.5g}{im:+.5g}j" if im else f"{re:.5g}" for re, im in eigen_pairs(d.eigenvalues))
    print(f"closed-loop eigenvalues: {ev}", file=out)
    print(f"iterations {d.iterations}, converged {d.converged}, stabilizing {d.stabilizing}", file=out)
