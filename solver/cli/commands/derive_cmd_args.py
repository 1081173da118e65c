"""The parser of ``mancal derive`` (its run: :mod:`mancal.cli.commands.derive_cmd`)."""
from __future__ import annotations

import argparse

from mancal.model.machine import shipped_machines


NAME = "derive"
HELP = "regenerate generated/ from the SymPy derivations (needs the 'derive' extra: sympy)"
ORDER = 10


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", action="store_true",
                        help="exit 1 and name the stale files when the output is out of date; write nothing")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="folder for the generated modules (default: generated/ of the source "
                             "checkout; required when mancal is installed, not a checkout)")
    parser.add_argument("--topology", default=None, metavar="FILE",
                        help="a machine file, a topology file with [rotor] mass, or a shipped machine's "
                             f"name ({', '.join(shipped_machines())}): derive it into a model package in "
                             "--out DIR (a package folder is code: load only packages you trust, as any "
                             "Python package)")
