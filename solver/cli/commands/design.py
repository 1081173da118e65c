"""``mancal design {lqr,lqrd,pd2p,structured}``: design a static state feedback and print it."""
from __future__ import annotations

import argparse
import sys
import textwrap

import numpy as np

from mancal.errors import EXIT_STATUS
from mancal.cli.commands._common import (add_system_argument, eigen_pairs, parse_vector, positive_float,
                                         positive_int, print_json)

NAME = "design"
HELP = "design a gain: LQR, decentralized LQRd, two-parameter PD (PD2p), or any structure"
DESCRIPTION = """Design u = F x for a system. lqr: Riccati. lqrd: the decentralized PD pattern [5.9].
pd2p: F = [pI, dI]. structured: any structure (--structure). Methods: nlp-reduced (default;
Newton with exact adjoint gradient and Hessian, certified, never unstable), nlp (full-space
CasADi/IPOPT), fixed-point (the thesis's iterations: lqrd for an x0, pd2p Case II).
Criteria (NLP methods): trace = tr(P)/n, x0 = x0'P x0 (Case I), lambda_max = largest eigenvalue of P;
default x0 when --x0 is given, else trace.
A design that does not converge, or converges to a non-stabilizing gain, exits with status 1
and a one-line reason on stderr (with --json the result, stabilizing false, is still printed)."""
ORDER = 20


def configure(parser: argparse.ArgumentParser) -> None:
    from mancal.laws.dispatch import LAWS, available_methods

    parser.add_argument("law", choices=LAWS, help="control law")
    add_system_argument(parser)
    parser.add_argument("--method", default=None,
                        help=f"algorithm (available: {', '.join(available_methods())}; default nlp-reduced, "
                             "riccati for lqr)")
    parser.add_argument("--structure", metavar="PRESET|FILE",
                        help="gain structure of law structured: full, decentralized, pd2p, diagonal-blocks[:b], "
                             "or a .json/.npy/.csv mask or label matrix")
    parser.add_argument("--criterion", choices=("trace", "x0", "lambda_max"),
                        help="cost to minimize (NLP methods; default x0 with --x0, else trace)")
    parser.add_argument("--x0", metavar="v1,...,vn",
                        help="initial state, one value per state in the order of `mancal model` (a "
                             "motor-bearing: x_c, x_d, y_c, y_d in m, displacements at the lower sensor c and "
                             "the upper sensor d, then their velocities in m/s); required by --method "
                             "fixed-point for lqrd")
    parser.add_argument("--init", metavar="lqr|decentralized|FILE",
                        help="starting gain: lqr, decentralized, or a .npy/.csv/.json matrix file")
    parser.add_argument("--tol", type=positive_float,
                        help="stopping tolerance in (0, 1) (law's rule; default: the law's)")
    parser.add_argument("--max-iter", type=positive_int, help="iteration limit")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from mancal.laws.dispatch import design
    from mancal.errors import ArgumentError
    from mancal.model.systems import load_system

    if args.tol is not None and args.tol >= 1:
        raise ArgumentError(f"--tol must be below 1, got {args.tol:g} (a relative stationarity or step size: "
                            "1 or more would stop before any iteration)")
    system = load_system(args.system)
    x0 = None if args.x0 is None else parse_vector(args.x0, "--x0", system.n)
    kw = {}
    if args.structure is not None:
        kw["structure"] = args.structure
    if args.criterion is not None:
        kw["criterion"] = args.criterion
    d = design(system, args.law, method=args.method, x0=x0, init=args.init, tol=args.tol,
               max_iter=args.max_iter, **kw)
    if args.json:
        print_json(d.to_dict())
    else:
        _print_text(d, system)
    if not d.ok:
        reason = d.message or ("the gain does not stabilize" if not d.stabilizing else "did not converge")
        print(f"mancal design: failed: {reason}", file=sys.stderr)
        return EXIT_STATUS["failed result"]
    return 0


def _g(value, fmt: str = ".8g", none: str = "inf (the gain does not stabilize)") -> str:
    # Costs of a non-stabilizing gain are infinite: JSON has null for them, the text says why.
    return none if value is None else format(value, fmt)


def _verdict(data: dict) -> str:
    """A few words for the first line: what the design is, from its computed flags."""
    if not data["stabilizing"]:
        return "NOT stabilizing"
    if not data["converged"]:
        return "stabilizing, NOT converged"
    if data.get("optimal") is False:
        return "stabilizing, stopping rule met, NOT certified optimal"
    if data.get("optimal") is True:
        return "stabilizing, converged, certified optimal"
    return "stabilizing, converged (optimality not checked)"


def _print_text(d, system=None) -> None:
    out = sys.stdout
    data = d.to_dict()
    criterion = f", {data['criterion']} criterion" if data.get("criterion") else ""
    print(f"{data['law']} on {data.get('system')} ({data.get('method')}{criterion}): {_verdict(data)}", file=out)
    if data.get("message"):
        print("\n".join(textwrap.wrap(data["message"], 100, initial_indent="  ", subsequent_indent="  ")),
              file=out)
    with np.printoptions(precision=6, suppress=False, linewidth=120):
        print("F =", file=out)
        print(np.asarray(d.F), file=out)
    if data.get("p") is not None:
        # u = p x + d x': A per m and A per m/s on a motor-bearing; a matrix system has no units.
        units = (" A/m", " A s/m") if getattr(system, "is_physical", False) else ("", "")
        print(f"p = {_g(data['p'], none='n/a')}{units[0]}   d = {_g(data['d'], none='n/a')}{units[1]}", file=out)
    print(f"tr(P)/n = {_g(data.get('cost_trace'))}", file=out)
    if data.get("cost_x0") is not None or data.get("x0") is not None:
        print(f"x0' P x0 = {_g(data.get('cost_x0'))}", file=out)
    if data.get("cost_lambda_max") is not None:
        print(f"lambda_max(P) = {data['cost_lambda_max']:.8g}", file=out)
    ev = ", ".join(f"{re:.5g}{im:+.5g}j" if im else f"{re:.5g}" for re, im in eigen_pairs(d.eigenvalues))
    print(f"closed-loop eigenvalues: {ev}", file=out)
    optimal = {True: "yes", False: "NO", None: "not checked"}[data.get("optimal")]
    print(f"iterations {data['iterations']}, stopping rule met: {'yes' if data['converged'] else 'NO'}, "
          f"certified optimal: {optimal}, stabilizing: {'yes' if data['stabilizing'] else 'NO'}", file=out)
    if data.get("gradient_norm") is not None:
        hess = ", ".join(f"{h:.4g}" for h in data["hessian_eigenvalues"])
        print(f"certificate ({data['criterion']}): |grad| = {_g(data['gradient_norm'], '.3g', 'n/a')}, "
              f"relative stationarity {_g(data.get('stationarity'), '.3g', 'n/a')}, reduced Hessian eigenvalues "
              f"[{hess}] ({'positive definite' if data['second_order'] else 'NOT positive definite'}), "
              f"spectral abscissa {_g(data.get('spectral_abscissa'), '.5g', 'n/a')}, "
              f"{1e3 * (data.get('time_s') or 0.0):.1f} ms", file=out)
        if data.get("global_check"):
            print(f"global check: {data['global_check']['message']}", file=out)
