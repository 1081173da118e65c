"""``mancal sweep``: operating-envelope and tolerance sweeps of a fixed gain, on Dask."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mancal.cli.commands._common import positive_int, print_json
from mancal.errors import EXIT_STATUS, ArgumentError
from mancal.sweep.run import run_sweep
from mancal.sweep.spec import load_spec, shipped_specs
from mancal.sweep.summary import format_summary

NAME = "sweep"
HELP = "evaluate a gain over an operating envelope or tolerance sample (grid or Monte Carlo, on Dask)"
DESCRIPTION = """Evaluate every scenario of a sweep spec (TOML; see mancal.sweep.spec for the
format; shipped: """ + ", ".join(shipped_specs()) + """): the model through
the batched generated code, the closed loop's spectral abscissa, H2 cost, current-limit figure
and, where the spec asks, the Floquet multiplier of the ripple loop and the plant-input
sensitivity peak (for a controller file: the stability of its realistic loop). Chunks run in this
process, or on a local Dask cluster (one worker process per core) where one pays off (at least
three cores and enough work; --scheduler local forces one), or on a running scheduler. Writes
DIR/chunks/*.parquet as chunks finish (their sha256, scenario range and columns in
DIR/manifest.json), then DIR/scenarios.parquet (or .csv), DIR/summary.json and DIR/plots/*.png.
Rerun with the same spec and --out to resume an interrupted sweep (chunks that fail their check
are recomputed, and said so), or with a larger --count to extend it."""
ORDER = 45


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spec", required=True, metavar="NAME|FILE",
                        help=f"sweep spec: a shipped name ({', '.join(shipped_specs())}) or a TOML file")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder (default sweep-NAME in the working directory, NAME the spec's name)")
    parser.add_argument("--scheduler", default="auto", metavar="ADDRESS",
                        help="'auto' (default: this process, or a local cluster where one pays off), 'local' (a "
                             "local cluster), 'synchronous' (this process) or the address of a running Dask "
                             "scheduler (tcp://host:port)")
    parser.add_argument("--workers", type=positive_int, default=None, metavar="N",
                        help="workers of a local cluster (default and most: one per core)")
    parser.add_argument("--count", type=positive_int, default=None, metavar="N",
                        help="override the spec's scenarios.count (Monte Carlo samples); a larger count than the "
                             "one in --out extends that sweep")
    parser.add_argument("--chunk-size", type=positive_int, default=None, metavar="N",
                        help="override the spec's scenarios.chunk_size (does not change the results)")
    parser.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                        help="format of DIR/scenarios.* (default parquet; chunks are always parquet)")
    parser.add_argument("--no-plots", action="store_true", help="do not write DIR/plots/*.png")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout (no progress)")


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
