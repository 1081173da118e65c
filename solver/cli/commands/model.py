"""``mancal model``: the model at a parameter set, through the generated code."""
from __future__ import annotations

import argparse

import numpy as np

from mancal.model.systems import load_system
from mancal.cli.commands._common import add_system_argument, eigen_pairs, print_json

NAME = "model"
HELP = "print the model (alpha, beta, k_p, k_i, A, B, open-loop eigenvalues) at a parameter set"
ORDER = 20


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")


def model_dict(system) -> dict:
    """The model as plain data: the keys of ``mancal model --json``."""
    out: dict = {}
    if system.is_physical:
        from mancal.model.evaluate import magnetics

        mag = magnetics(system.parameters)
        out.update(alpha=mag.alpha, beta=mag.beta, k_p=mag.k_p, k_i=mag.k_i)
    out.update(A=system.A.tolist(), B=system.B.tolist(), eigenvalues=eigen_pairs(np.linalg.eigvals(system.A)))
    return out


def run(args: argparse.Namespace) -> int:
    system = load_system(args.system)
    data = model_dict(system)
    if args.json:
        print_json(data)
        return 0
    np.set_printoptions(precision=5, linewidth=130, suppress=False)
    print(f"system: {system.name} ({system.n} states, {system.m} inputs)")
    if system.is_physical:
        p = system.parameters
        print(f"  alpha = {data['alpha']:.6g}   (|H(jw)| at w = {p.w:.6g} rad/s, sigma = {p.sigma:g})")
        print(f"  beta  = {data['beta']:.6g} rad ({np.degrees(data['beta']):.4g} deg)")
        print(f"  k_p   = {data['k_p']:.6g} N/m   (bearing stiffness 2 k_p = {2 * data['k_p']:.6g} N/m)")
        print(f"  k_i   = {data['k_i']:.6g} N/A")
    print("A =")
    print(system.A)
    print("B =")
    print(system.B)
    print("open-loop eigenvalues:")
    for re, im in data["eigenvalues"]:
        print(f"  {re: .6g} {'+' if im >= 0 else '-'} {abs(im):.6g}j")
    return 0
