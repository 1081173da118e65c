"""``mancal reproduce``: recompute the thesis's results and write the comparison report."""
from __future__ import annotations

import argparse

NAME = "reproduce"
HELP = "recompute the thesis's numbers and figures and write a report (Markdown, PNG, JSON)"
DESCRIPTION = """Write report.md, merit.json and the figures to --out: every published number of the
academic system beside ours, the stabilizing regions and closed-loop responses of both systems,
and the prototype's model, gains and costs. Progress goes to stderr."""
ORDER = 90


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="report", metavar="DIR", help="output directory (default ./report)")


def run(args: argparse.Namespace) -> int:
    from ..report import build_report

    res = build_report(args.out)
    print(f"wrote {res.markdown} and {res.merit} with {len(res.figures)} figure files in {res.seconds:.1f} s")
    return 0
