"""mancal's exceptions: one hierarchy, one exit status per branch.

Every error mancal raises on purpose is a :class:`MancalError`. The command line maps each
branch to a one-line message and an exit status (see :data:`EXIT_STATUS`); anything else that
escapes is a bug. The branches also derive from the built-in exception a caller would expect
(``ValueError`` for bad values, ``OSError`` for paths), so ``except ValueError`` keeps working.

Examples
--------
>>> import mancal
>>> try:
...     mancal.load_system("no-such-system")
... except mancal.ParameterError as exc:
...     print(type(exc).__name__, isinstance(exc, mancal.MancalError))
ParameterError True
"""
from __future__ import annotations

__all__ = [
    "MancalError", "ParameterError", "ArgumentError", "ResourceError", "NumericalError",
    "OutputPathError", "MancalWarning", "ParameterWarning", "EXIT_STATUS", "exit_status",
]


class MancalError(Exception):
    """Base of every error mancal raises on purpose."""


class ParameterError(MancalError, ValueError):
    """A parameter, topology, gain or structure file (or its in-memory form) is invalid.

    The message names the file and the key.
    """


class ArgumentError(MancalError, ValueError):
    """A function argument or command-line flag is invalid; the message names it."""


class ResourceError(ArgumentError):
    """A call would need more samples, rays, steps or memory than its stated budget."""


class NumericalError(MancalError, ValueError):
    """A computation could not produce a trustworthy answer (unstable loop, no stabilizing
    gain, a residual check failed, a design did not converge where convergence was required)."""


class OutputPathError(MancalError, OSError):
    """An output location cannot be created or written; raised before any work is done."""


class MancalWarning(UserWarning):
    """Base of mancal's warnings."""


class ParameterWarning(MancalWarning):
    """A parameter is valid but suspicious (printed values that disagree, implausible magnitudes)."""


#: Exit status of the ``mancal`` command for each outcome (documented in the README).
EXIT_STATUS = {
    "ok": 0,
    "failed result": 1,       # the command ran but its result failed: stale derive --check, a failed
                              # reproduce section, a design that did not converge or stabilize
    "bad input": 2,           # ArgumentError, ParameterError, argparse usage errors
    "numerical failure": 3,   # NumericalError
    "output error": 4,        # OutputPathError and other OSError
    "interrupted": 130,       # Ctrl-C (the shell's 128 + SIGINT)
}


def exit_status(exc: BaseException) -> int:
    """Exit status of the ``mancal`` command for an exception (see :data:`EXIT_STATUS`).

    Examples
    --------
    >>> exit_status(ArgumentError("--t-end must be positive"))
    2
    >>> exit_status(NumericalError("not stabilizing"))
    3
    """
    if isinstance(exc, NumericalError):
        return EXIT_STATUS["numerical failure"]
    if isinstance(exc, (ArgumentError, ParameterError)):
        return EXIT_STATUS["bad input"]
    if isinstance(exc, OSError):
        return EXIT_STATUS["output error"]
    if isinstance(exc, MancalError):
        return EXIT_STATUS["bad input"]
    raise TypeError(f"not a mancal error: {exc!r}")
