"""The parser of ``mancal audit`` (its run: :mod:`mancal.cli.commands.audit`)."""
from __future__ import annotations

import argparse

from mancal.model.catalog import AUDIT_STATUSES


NAME = "audit"
HELP = ("print the derivation audit (each printed equation of the thesis against the derivation), "
        "or check a claims file against a topology (--claims)")
ORDER = 30


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the findings as a JSON list")
    parser.add_argument("--status", choices=AUDIT_STATUSES, help="only the findings with this status")
    parser.add_argument("--brief", action="store_true", help="one line per finding, no evidence")
    parser.add_argument("--claims", metavar="FILE|NAME", default=None,
                        help="check this claims file (or shipped name, e.g. eight_pole) instead; exit 1 "
                             "when a claim does not hold as claimed")
    parser.add_argument("--system", metavar="TOPOLOGY|MACHINE", default=None,
                        help="with --claims: the topology (shipped name or file) or machine file the "
                             "claims are about (default: the claims file's system)")
