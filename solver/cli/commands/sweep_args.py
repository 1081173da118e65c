"""The parser of ``mancal sweep`` (its run: :mod:`mancal.cli.commands.sweep`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import positive_int
from mancal.model.catalog import shipped_sweep_specs


NAME = "sweep"
HELP = "evaluate a gain over an operating envelope or tolerance sample (grid or Monte Carlo, on Dask)"
DESCRIPTION = """Evaluate every scenario of a sweep spec (TOML; see mancal.sweep.spec for the
format; shipped: """ + ", ".join(shipped_sweep_specs()) + """): the model through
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
                        help=f"sweep spec: a shipped name ({', '.join(shipped_sweep_specs())}) or a TOML file")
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
