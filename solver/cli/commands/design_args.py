"""The parser of ``mancal design`` (its run: :mod:`mancal.cli.commands.design`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import add_system_argument, positive_float, positive_int
from mancal.laws.registry import LAWS, available_methods
from mancal.model.catalog import shipped_controller_specs


NAME = "design"
HELP = "design a gain: LQR, decentralized LQRd, two-parameter PD (PD2p), or any structure"
DESCRIPTION = """Design u = F x for a system. lqr: Riccati. lqrd: the decentralized PD pattern [5.9].
pd2p: F = [pI, dI]. structured: any structure (--structure). Methods: nlp-reduced (default;
Newton with exact adjoint gradient and Hessian, certified, never unstable), nlp (full-space
CasADi/IPOPT), fixed-point (the thesis's iterations: lqrd for an x0, pd2p Case II).
Criteria (NLP methods): trace = tr(P)/n, x0 = x0'P x0 (Case I), lambda_max = largest eigenvalue of P;
default x0 when --x0 is given, else trace.
A design that does not converge, or converges to a non-stabilizing gain, says FAILED, exits
with status 1 and a one-line reason on stderr (with --json the result, stabilizing or converged
false, is still printed); one that stopped before reaching any gain prints none (JSON: F null).
"certified optimal" names its certificate: local (stationary, reduced Hessian positive
definite) and, for two-parameter structures, global (the best minimum of a grid search); a
design that did not converge is never certified. --max-iter limits the iterations of all of a
method's phases together.
controller: a fixed-order controller from the sensors on the realistic loop (sensor, amplifier,
sampled controller with delay), from a spec file (TOML: form, loop, criterion, constraints;
the shipped specs are listed under --spec); --json prints the controller file, --out writes it.
A constraint that cannot be met exits with status 3 naming it.
--out FILE.json writes what --json prints (a design file is a --gain file of simulate and
analyze). Gains act as u = F x (F = -K for the K of control.lqr)."""
ORDER = 20


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("law", choices=(*LAWS, "controller"),
                        help="control law (controller: a fixed-order controller from a --spec file)")
    add_system_argument(parser)
    # --system given or not: a controller spec names its own system, which only an explicit
    # --system overrides
    for action in parser._actions:
        if "--system" in action.option_strings:
            action.default = None
    parser.add_argument("--spec", metavar="NAME|FILE",
                        help="controller spec (TOML, or a shipped name) of law controller; shipped: "
                             + ", ".join(shipped_controller_specs()))
    parser.add_argument("--out", metavar="FILE.json",
                        help="write the result to this JSON file: the design (the --json object; a file "
                             "simulate/analyze --gain reads), or for law controller the controller file")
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
    parser.add_argument("--max-iter", type=positive_int, metavar="N",
                        help="iteration limit, all phases of the method together (default: the method's)")
    parser.add_argument("--scenarios", metavar="SPEC",
                        help="laws pd2p and structured: one gain for the scenarios of a sweep spec (TOML or a "
                             "shipped name, e.g. prototype-envelope): robust design, validated on an independent "
                             "sample")
    parser.add_argument("--risk", choices=("mean", "worst", "cvar"), default=None,
                        help="with --scenarios: what to minimize over the scenarios' costs (default mean)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="with --risk cvar: the level in [0, 1) (default 0.9: the mean of the worst 10 %%)")
    parser.add_argument("--count", type=positive_int, default=None,
                        help="with --scenarios: design scenarios drawn (default 200 per grid point)")
    parser.add_argument("--validate", type=positive_int, default=10_000, metavar="N",
                        help="with --scenarios: size of the independent validation sample (default 10000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
