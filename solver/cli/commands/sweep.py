"""``mancal sweep``: operating-envelope and tolerance sweeps of a fixed gain, on Dask."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mancal.cli.commands._common import print_json
from mancal.errors import EXIT_STATUS, ArgumentError
from mancal.sweep.run import run_sweep
from mancal.sweep.spec import load_spec
from mancal.sweep.summary import format_summary

def run(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    changes = {k: v for k, v in (("count", args.count), ("chunk_size", args.chunk_size)) if v is not None}
    if "count" in changes and not spec.random:
        raise ArgumentError(f"--count: spec {spec.source} has no random parameter (a grid of "
                            f"{spec.n_scenarios} scenarios)")
    if changes:
        spec = spec.with_options(**changes)
    out = args.out if args.out is not None else f"sweep-{spec.name}"
    progress = None if (args.quiet or args.json) else sys.stderr
    try:
        res = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers, fmt=args.format,
                        progress=progress, plots=not args.no_plots,
                        flags={"out": "--out", "scheduler": "--scheduler", "workers": "--workers",
                               "format": "--format"})
    except KeyboardInterrupt:
        n = len(list(Path(out, "chunks").glob("*.parquet"))) if Path(out, "chunks").is_dir() else 0
        print(f"mancal sweep: interrupted; {n} chunk file(s) are kept in {out}/chunks: rerun the same command "
              "to resume", file=sys.stderr)
        return EXIT_STATUS["interrupted"]
    if args.json:
        print_json(res.summary | {"out": str(res.out)})
    else:
        print(format_summary(res.summary))
        print(done_line(res.summary, res.out))
    return 0


def done_line(summary: dict, out: Path) -> str:
    """The last line: what was computed, resumed and recomputed, and what was written where.

    Examples
    --------
    >>> done_line({"n_scenarios": 10, "chunks": {"total": 2, "computed": 1, "resumed": 1, "rejected": []},
    ...            "files": ["scenarios.parquet"]}, Path("o"))
    'done: 10 scenarios in 2 chunks (1 computed, 1 resumed); wrote o/ (scenarios.parquet)'
    """
    c = summary["chunks"]
    parts = [f"{c['computed']} computed", f"{c['resumed']} resumed"]
    if c.get("rejected"):
        parts.append(f"{len(c['rejected'])} recomputed after failing their check: "
                     + ", ".join(r["file"] for r in c["rejected"]))
    if c.get("extended_from") is not None:
        parts.append(f"extending the {c['extended_from']} scenarios found there")
    return (f"done: {summary['n_scenarios']} scenarios in {c['total']} chunks ({', '.join(parts)}); "
            f"wrote {out}/ ({', '.join(summary['files'])})")
