"""The ``mancal`` command line.

Each subcommand lives in its own module under :mod:`solver.commands`, which defines
``NAME`` (the subcommand), ``HELP`` (one line), ``ORDER`` (position in ``--help``),
``configure(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import warnings

# The designs solve many small (8x8 .. 28x28) Lyapunov and eigenvalue problems, for which a
# multithreaded BLAS is slower (measured 10x on 2 shared cores). Set before NumPy loads; a
# user's explicit setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from . import commands  # noqa: E402

__all__ = ["main", "build_parser"]


def _command_modules():
    mods = [importlib.import_module(f"{commands.__name__}.{info.name}")
            for info in pkgutil.iter_modules(commands.__path__) if not info.name.startswith("_")]
    return sorted((m for m in mods if hasattr(m, "NAME")), key=lambda m: (getattr(m, "ORDER", 100), m.NAME))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mancal",
        description="Magnetic motor-bearings: derived models, structured optimal control, analysis.",
    )
    try:
        from importlib.metadata import version

        ver = version("mancal")
    except Exception:  # running from a source tree that is not installed
        ver = "unknown (not installed)"
    parser.add_argument("--version", action="version", version=f"mancal {ver}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.configure(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # Parameter warnings go to stderr once, in one line, so that --json stdout stays clean.
    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = _show
    from .params import ParameterError

    try:
        return int(args._run(args) or 0)
    except ParameterError as exc:
        print(f"mancal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as exc:
        print(f"mancal {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
