"""The ``mancal`` command line.

Each subcommand lives in its own module under :mod:`mancal.cli.commands`, which defines
``NAME`` (the subcommand), ``HELP`` (one line), ``ORDER`` (position in ``--help``),
``configure(parser)`` and ``run(args) -> int``.

Errors: a :class:`mancal.MancalError` or an ``OSError`` becomes one line on stderr,
``mancal COMMAND: error: ...``, and the exit status of :data:`mancal.errors.EXIT_STATUS`
(2 bad input, 3 numerical failure, 4 output error). Anything else is a bug and shows its
traceback.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import warnings

from mancal.cli import commands

__all__ = ["main", "build_parser"]


def _command_modules():
    mods = [importlib.import_module(f"{commands.__name__}.{info.name}")
            for info in pkgutil.iter_modules(commands.__path__) if not info.name.startswith("_")]
    return sorted((m for m in mods if hasattr(m, "NAME")), key=lambda m: (getattr(m, "ORDER", 100), m.NAME))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mancal`` command, with every subcommand."""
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


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # One line on stderr, so that --json on stdout stays clean.
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the ``mancal`` command with ``argv`` (default ``sys.argv[1:]``); return its exit status."""
    if "numpy" not in sys.modules:
        # The designs solve many small (8x8 .. 28x28) Lyapunov and eigenvalue problems, for which
        # a multithreaded BLAS is slower (measured 10x on 2 shared cores). Only the command, which
        # owns its process, sets this, and only before NumPy loads; a user's setting wins.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from mancal.errors import MancalError, exit_status

    args = build_parser().parse_args(argv)
    saved = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return int(args._run(args) or 0)
    except BrokenPipeError:
        # stdout closed early (``mancal ... --json | head``): not an error of ours. Point stdout
        # at devnull so that the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (MancalError, OSError) as exc:
        where = f" {exc.filename}" if isinstance(exc, OSError) and getattr(exc, "filename", None) \
            and str(exc.filename) not in str(exc) else ""
        print(f"mancal {args.command}: error: {exc}{where}", file=sys.stderr)
        return exit_status(exc)
    except ValueError as exc:  # TRANSITIONAL: until every raise site uses the mancal hierarchy
        print(f"mancal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = saved


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
