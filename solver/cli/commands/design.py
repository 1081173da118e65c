"""``mancal design {lqr,lqrd,pd2p,structured}``: design a static state feedback and print it."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from mancal.cli.commands._common import add_system_argument, eigen_pairs, parse_vector, print_json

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
    from mancal.design.dispatch import LAWS, available_methods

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
    parser.add_argument("--x0", metavar="v1,...,vn", help="initial state (required for lqrd)")
    parser.add_argument("--init", metavar="lqr|decentralized|FILE",
                        help="starting gain: lqr, decentralized, or a .npy/.csv/.json matrix file")
    parser.add_argument("--tol", type=float, help="stopping tolerance (law's rule; default: the law's)")
    parser.add_argument("--max-iter", type=int, help="iteration limit")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from mancal.design.dispatch import design
    from mancal.model.systems import load_system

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
        _print_text(d)
    if not d.ok:
        reason = d.message or ("the gain does not stabilize" if not d.stabilizing else "did not converge")
        print(f"mancal design: failed: {reason}", file=sys.stderr)
        return 1
    return 0


def _print_text(d) -> None:
    out = sys.stdout
    data = d.to_dict()
    print(f"law {data['law']} ({data.get('method')}) on {data.get('system')}: {data.get('message', '')}", file=out)
    with np.printoptions(precision=6, suppress=False, linewidth=120):
        print("F =", file=out)
        print(np.asarray(d.F), file=out)
    if data.get("p") is not None:
        print(f"p = {data['p']:.8g}   d = {data['d']:.8g}", file=out)
    print(f"tr(P)/n = {data['cost_trace']:.8g}", file=out)
    if data.get("cost_x0") is not None:
        print(f"x0' P x0 = {data['cost_x0']:.8g}", file=out)
    if data.get("cost_lambda_max") is not None:
        print(f"lambda_max(P) = {data['cost_lambda_max']:.8g}", file=out)
    ev = ", ".join(f"{re:.5g}{im:+.5g}j" if im else f"{re:.5g}" for re, im in eigen_pairs(d.eigenvalues))
    print(f"closed-loop eigenvalues: {ev}", file=out)
    print(f"iterations {data['iterations']}, converged {data['converged']}, stabilizing {data['stabilizing']}",
          file=out)
    if "gradient_norm" in data:
        hess = ", ".join(f"{h:.4g}" for h in data["hessian_eigenvalues"])
        print(f"certificate ({data['criterion']}): |grad| = {data['gradient_norm']:.3g}, relative stationarity "
              f"{data['stationarity']:.3g}, reduced Hessian eigenvalues [{hess}] "
              f"({'positive definite' if data['second_order'] else 'NOT positive definite'}), "
              f"spectral abscissa {data['spectral_abscissa']:.5g}, {data['time_s'] * 1e3:.1f} ms", file=out)
        if data.get("global_check"):
            print(f"global check: {data['global_check']['message']}", file=out)
