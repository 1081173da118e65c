"""The parser of ``mancal reproduce`` (its run: :mod:`mancal.cli.commands.reproduce`)."""
from __future__ import annotations

import argparse


NAME = "reproduce"
HELP = "recompute the thesis's numbers and figures and write a report (Markdown, PNG, JSON)"
DESCRIPTION = """Write report.md, merit.json and the figures to --out: every published number of the
academic system beside ours, the stabilizing regions and closed-loop responses of both systems,
the prototype's model, gains and costs, and (unless --thesis-only) what goes beyond the thesis:
its open problems solved by the structured NLPs (Case I, second-order and global certificates,
lambda_max, the random starts), time-periodic and nonlinear responses, Floquet multipliers against the electrical
frequency, ISO 14839-3 sensitivities, the region of attraction, and the thesis's and the shipped
output-feedback designs on the realistic loop against the optimal bound. Progress goes to stderr.
Exit status 1 when a section failed (it is named; the other sections are still written)."""
ORDER = 90


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return n


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="report", metavar="DIR", help="output directory (default ./report)")
    parser.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                        help="worker processes for the beyond-the-thesis sections, run beside the thesis's "
                             "(default: up to 3, one per core beyond the first; 1 runs everything in turn)")
    parser.add_argument("--thesis-only", action="store_true",
                        help="skip the beyond-the-thesis sections (structured NLPs, time-periodic and nonlinear "
                             "models, margins)")
