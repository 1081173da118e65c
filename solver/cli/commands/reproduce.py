"""``mancal reproduce``: recompute the thesis's results and write the comparison report."""
from __future__ import annotations

import argparse
import os
import sys

from mancal.cli.progress import StageProgress
from mancal.errors import EXIT_STATUS
from mancal.report.beyond import beyond_section
from mancal.report.machine import machine_section
from mancal.report.structured import structured_section
from mancal.report.thesis import build_report, prepare_report_dir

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


def run(args: argparse.Namespace) -> int:
    # Refuse a bad output location before the ~20 s of work (build_report checks again).
    prepare_report_dir(args.out, flag="--out")

    extra = () if args.thesis_only else (structured_section, beyond_section, machine_section)
    say = StageProgress("reproduce")
    jobs = args.jobs if args.jobs is not None else max(1, min(3, (os.cpu_count() or 1) - 1))
    res = build_report(args.out, progress=say, extra_sections=extra, jobs=jobs)
    say.done(f"{say.stages} steps, {len(res.figures)} figure files, "
             f"{len(res.failed_sections)} failed section(s)")
    print(f"wrote {res.markdown} and {res.merit} with {len(res.figures)} figure files in {res.seconds:.1f} s")
    if res.failed_sections:
        print(f"mancal reproduce: error: {len(res.failed_sections)} section(s) failed: "
              + "; ".join(res.failed_sections) + f" (see {res.markdown} and {res.merit})", file=sys.stderr)
        return EXIT_STATUS["failed result"]
    return EXIT_STATUS["ok"]
