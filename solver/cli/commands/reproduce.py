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
