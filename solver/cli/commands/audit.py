"""``mancal audit``: the derivation audit (computed by ``mancal derive``)."""
from __future__ import annotations

import argparse
import shutil
import textwrap

from mancal.cli.commands._common import print_json

NAME = "audit"
HELP = "print the derivation audit: each printed equation of the thesis against the derivation"
ORDER = 30


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the findings as a JSON list")
    from mancal.generated.audit import STATUSES

    parser.add_argument("--status", choices=STATUSES, help="only the findings with this status")
    parser.add_argument("--brief", action="store_true", help="one line per finding, no evidence")


def run(args: argparse.Namespace) -> int:
    from mancal.generated.audit import AUDIT

    findings = [f for f in AUDIT if args.status is None or f["status"] == args.status]
    if args.json:
        print_json(list(findings))
        return 0
    width = max(80, min(shutil.get_terminal_size((110, 20)).columns, 140))
    idw = max(len(f["id"]) for f in findings)
    stw = max(len(f["status"]) for f in findings)
    print(f"{'equation':<{idw}}  {'status':<{stw}}  what")
    print("-" * width)
    for f in findings:
        # A verdict that rests on SPEC's word rather than on a computation says so.
        basis = "" if f.get("basis", "computed") == "computed" else f"  [basis: {f['basis']}]"
        print(f"{f['id']:<{idw}}  {f['status']:<{stw}}  {f['title']}{basis}")
        if args.brief:
            continue
        pad = " " * (idw + stw + 4)
        for label in ("evidence", "corrected"):
            if f[label]:
                body = textwrap.wrap(f"{label}: {f[label]}", width - len(pad))
                print("\n".join(pad + line for line in body))
    counts = {}
    for f in AUDIT:
        counts[f["status"]] = counts.get(f["status"], 0) + 1
    print("-" * width)
    print(", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {sum(f.get('basis', 'computed') != 'computed' for f in AUDIT)} resting on SPEC's word")
    return 0
