"""The ``mancal`` command line.

Each subcommand is a pair of modules under :mod:`mancal.cli.commands`: ``NAME_args`` (the
parser: ``NAME``, the subcommand; ``HELP``, one line; ``ORDER``, its position in ``--help``;
``configure(parser)``; argparse and the light checks of flag values only) and ``NAME`` (the
run: ``run(args) -> int``, and what it needs of the numerics). ``mancal --help``, ``mancal
COMMAND --help`` and a usage error load the parsers only; the command's run module is imported
when it runs.

Errors: a :class:`mancal.MancalError` or an ``OSError`` becomes one line on stderr,
``mancal COMMAND: error: ...``, and an exit status of :data:`mancal.errors.EXIT_STATUS`.
Anything else is a bug and shows its traceback.

====== =====================================================================================
status meaning
====== =====================================================================================
0      success
1      the command ran and its result is a failure: ``derive --check`` found stale files,
       a design did not converge or converged to a non-stabilizing gain (``design`` prints
       the result, then the reason on stderr), ``reproduce`` had a failed section
2      bad input, refused *as read*, before any computation: a usage error (unknown flag,
       malformed or out-of-range value; argparse's message names the flag), a parameter,
       gain or structure file that is missing, unreadable or invalid (the message names the
       file and the key), an argument the library refuses (:class:`mancal.ArgumentError`), a
       request above a resource budget (:class:`mancal.ResourceError`, names the flag)
3      numerical failure: the input is well formed, but a computation on it shows that it
       cannot be used (:class:`mancal.NumericalError`): a user-supplied ``--init`` gain or
       ``--center`` that does not stabilize, a system that is not stabilizable, a design
       that a command needs (``simulate --law``) failing, a residual check that fails
4      output error: an output location cannot be created or written
       (:class:`mancal.OutputPathError`, any other ``OSError``); checked before computing
130    interrupted (Ctrl-C)
====== =====================================================================================

The line between 2 and 3 is deliberate: 2 means "rejected on reading, fix the argument";
3 means "the argument is legal, and the computation found it unusable" — a non-stabilizing
``--center`` or ``--init`` is a 3 because deciding it takes an eigenvalue computation, and the
same gain may stabilize another system. ``mancal simulate --gain`` with a non-stabilizing gain
is not an error at all (a simulation may show why it fails); it warns.

``--json`` writes only JSON on stdout; warnings and errors go to stderr. A closed stdout
(``mancal ... --json | head``) ends the command quietly with status 0.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import sys
import warnings

from mancal.cli import commands
from mancal.errors import EXIT_STATUS, MancalError, exit_status

__all__ = ["main", "build_parser", "join_negative_values", "run_module_name", "VOCABULARY"]

#: The name ending of a command's parser module (``model_args``; its run module: ``model``).
_PARSER_SUFFIX = "_args"

#: The flag names every command uses with one meaning (printed by ``mancal --help``).
VOCABULARY = """
Flags mean the same in every command:
  --system NAME|FILE|DIR  the system (shipped name, TOML file, model package folder)
  --x0 V1,...,VN          initial state of the response or cost, one value per state (m, then
                          m/s on a motor-bearing); negative values: --x0 -1e-4,0,... works
  --design-x0 V1,...,VN   the x0 that a --law design optimizes for (design's --x0)
  --t-end S               time horizon in s (simulate, analyze attraction, bound; bound's
                          --horizon is an alias)
  --figure FILE           a figure: FILE.png and FILE.svg (region, analyze, simulate; --out is
                          an alias there)
  --out FILE|DIR          the file or folder the command's result is written to: design, a JSON
                          file; derive, sweep, reproduce, a folder
  --count N               scenarios drawn (sweep, design --scenarios)
  --points N              points of a frequency sweep (analyze floquet; --count is an alias)
  --json                  one JSON object on stdout, nothing else
"""


def _command_modules(command: str | None = None) -> list:
    """The parser modules (``*_args``), in ``--help`` order; with ``command``, only the one that defines it.

    The parsers import no numerics, so building every one costs little; the dispatch imports
    the chosen command's run module only when it runs (:func:`run_module_name`).
    """
    names = [info.name for info in pkgutil.iter_modules(commands.__path__)
             if not info.name.startswith("_") and info.name.endswith(_PARSER_SUFFIX)]
    if command is not None:
        # A module is named for its command, or NAME_cmd where the name is taken (derive_cmd).
        for name in (f"{command}{_PARSER_SUFFIX}", f"{command}_cmd{_PARSER_SUFFIX}"):
            if name in names:
                mod = importlib.import_module(f"{commands.__name__}.{name}")
                if getattr(mod, "NAME", None) == command:
                    return [mod]
    mods = [importlib.import_module(f"{commands.__name__}.{name}") for name in names]
    return sorted((m for m in mods if hasattr(m, "NAME")), key=lambda m: (getattr(m, "ORDER", 100), m.NAME))


def run_module_name(parser_module: str) -> str:
    """The run module of a command, named for its parser module without ``_args``.

    Examples
    --------
    >>> run_module_name("mancal.cli.commands.derive_cmd_args")
    'mancal.cli.commands.derive_cmd'
    """
    return parser_module.removesuffix(_PARSER_SUFFIX)


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named in ``argv``: its first token that is not an option (the top-level
    options take no value)."""
    return next((tok for tok in argv if not tok.startswith("-")), None)


#: A token that is a number or a comma-separated list of numbers starting with a minus sign
#: (``-1e-4``, ``-1e-4,0,0``, ``-.5,2``): argparse takes it for an option.
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf\b|nan\b)[^\s]*", re.IGNORECASE)


def join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """Write ``--flag -1e-4,0`` as ``--flag=-1e-4,0`` for every flag of ``parser`` that takes a value.

    argparse reads a token that starts with ``-`` as an option unless it is a plain negative
    number (``-5``, ``-.5``), so ``--x0 -1e-4,0,0,0`` fails with "expected one argument". This
    pre-pass joins a value-taking flag (of the top-level parser or any subcommand) with a
    following token that looks like a number list; everything else is left to argparse.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    argv : list of str

    Returns
    -------
    list of str
        ``argv`` with such pairs joined.

    Examples
    --------
    >>> parser = build_parser("design")
    >>> join_negative_values(parser, ["design", "lqrd", "--x0", "-1e-4,0,0,0", "--json"])
    ['design', 'lqrd', '--x0=-1e-4,0,0,0', '--json']
    """
    takes_value = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings and action.nargs is None and action.const is None:
                takes_value.update(s for s in action.option_strings if s.startswith("--"))
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if (tok in takes_value and i + 1 < len(argv) and _NEGATIVE_VALUE.fullmatch(argv[i + 1])
                and argv[i + 1] != "--"):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


# The module's documentation (the API pages) shows the same vocabulary as the help.
__doc__ = (__doc__ or "") + ("\nThe flags that several commands share mean the same in each (``mancal --help``, "
                             "and the end of every ``mancal COMMAND --help``)::\n"
                             + "".join(f"    {line}" if line.strip() else line
                                       for line in VOCABULARY.splitlines(keepends=True)))

#: The exit statuses, as ``mancal --help`` lists them (the table of this module's docstring).
EXIT_STATUS_HELP = """
Exit status:
  0    success
  1    a failed result: stale derive --check, a design that did not converge or stabilize
  2    bad input (usage, file, argument, resource budget)
  3    numerical failure (e.g. a gain or --center that does not stabilize)
  4    an output location that cannot be written
  130  interrupted (Ctrl-C)
"""


class _Formatter(argparse.HelpFormatter):
    """Wraps descriptions as usual; keeps a text that starts with a newline (a table) as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("\n"):
            return "".join(indent + line for line in text.strip("\n").splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage is one ``--help`` away) and no ``sys.exit``."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``mancal`` command, with every subcommand.

    Parameters
    ----------
    command : str, optional
        Configure only this subcommand (what :func:`main` does); default every one. Either way
        only the parser modules are imported: the command's run module loads when it runs. An
        unknown name configures every one (argparse then lists them).

    Examples
    --------
    >>> args = build_parser().parse_args(["model", "--system", "academic"])
    >>> args.command, args.system
    ('model', 'academic')
    """
    parser = _Parser(
        prog="mancal",
        description="Magnetic motor-bearings: derived models, structured optimal control, analysis.",
        epilog=EXIT_STATUS_HELP + VOCABULARY,
        formatter_class=_Formatter,
    )
    try:
        from importlib.metadata import version

        ver = version("mancal")
    except Exception:  # running from a source tree that is not installed
        ver = "unknown (not installed)"
    parser.add_argument("--version", action="version", version=f"mancal {ver}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in _command_modules(command):
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           epilog=VOCABULARY, formatter_class=_Formatter)
        mod.configure(p)
        p.set_defaults(_run_module=run_module_name(mod.__name__))
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # One line on stderr, so that --json on stdout stays clean.
    print(f"warning: {message}", file=sys.stderr)


def _silence_stdout() -> None:
    # Point stdout at devnull so that the interpreter's final flush does not raise again.
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout without a file descriptor (captured in tests)
        pass


def main(argv: list[str] | None = None) -> int:
    """Run the ``mancal`` command with ``argv`` (default ``sys.argv[1:]``); return its exit status.

    Examples
    --------
    >>> main(["model", "--system", "no-such-system"])
    2
    """
    if "numpy" not in sys.modules:
        # The designs solve many small (8x8 .. 28x28) Lyapunov and eigenvalue problems, for which
        # a multithreaded BLAS is slower (measured 10x on 2 shared cores). Only the command, which
        # owns its process, sets this, and only before NumPy loads; a user's setting wins.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser(_command_of(argv))
        args = parser.parse_args(join_negative_values(parser, argv))
    except SystemExit as exc:  # usage error (2), --help or --version (0)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    # The command's warnings are printed as one line each; the caller's warning state (filters,
    # showwarning, the once-per-location registry) is restored afterwards.
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    try:
        # The subcommand dispatch: the one import of the command's numerics, for the command run.
        command = importlib.import_module(args._run_module)
        code = int(command.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at exit
        return code
    except BrokenPipeError:
        # stdout closed early (``mancal ... --json | head``): not an error of ours.
        _silence_stdout()
        return 0
    except (MancalError, OSError) as exc:
        where = f" {exc.filename}" if isinstance(exc, OSError) and getattr(exc, "filename", None) \
            and str(exc.filename) not in str(exc) else ""
        text = " ".join(f"{exc}{where}".split())  # one line, whatever the message holds
        print(f"mancal {args.command}: error: {text}", file=sys.stderr)
        return exit_status(exc)
    except KeyboardInterrupt:
        print(f"mancal {args.command}: interrupted", file=sys.stderr)
        return EXIT_STATUS["interrupted"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
