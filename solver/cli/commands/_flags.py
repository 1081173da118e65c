"""The light half of the subcommands' argument helpers: what the parsers need, argparse only.

Flag values are checked by the ``type=`` functions here, so that argparse's one-line message
names the flag (``argument --t-end: must be a positive number, got 'nan'``). Nothing here loads
the numerics: ``mancal --help`` and a usage error import these and the ``*_args`` modules only
(:mod:`mancal.cli.main`).
"""
from __future__ import annotations

import argparse
import math
from typing import Callable

from mancal.model.catalog import shipped_systems

__all__ = ["add_system_argument", "SpelledAs", "flag_spelling", "positive_float", "finite_float", "positive_int",
           "nonnegative_int"]


def add_system_argument(parser: argparse.ArgumentParser, default: str = "prototype") -> None:
    parser.add_argument(
        "--system",
        default=default,
        metavar="NAME|FILE|DIR",
        help=f"shipped system name ({', '.join(shipped_systems())}), a TOML parameter file, or the folder "
             f"of a model package written by mancal derive --topology FILE --out DIR (default: {default})",
    )


class SpelledAs(argparse.Action):
    """``action=`` of a flag with aliases: stores the value and which spelling was given.

    Messages then name the flag as the user wrote it (:func:`flag_spelling`).

    Examples
    --------
    >>> p = argparse.ArgumentParser()
    >>> _ = p.add_argument("--points", "--count", dest="count", type=int, action=SpelledAs)
    >>> args = p.parse_args(["--count", "3"])
    >>> args.count, flag_spelling(args, "count", "--points")
    (3, '--count')
    """

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.flag_spelling = {**(getattr(namespace, "flag_spelling", None) or {}), self.dest: option_string}


def flag_spelling(args: argparse.Namespace, dest: str, default: str) -> str:
    """The spelling under which flag ``dest`` was given (``default`` when it was not)."""
    return (getattr(args, "flag_spelling", None) or {}).get(dest) or default


def _number_type(check: Callable[[float], bool], need: str, convert=float):
    def parse(text: str):
        try:
            value = convert(text)
        except (TypeError, ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}") from None
        if not check(value):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}")
        return value

    parse.__name__ = need  # argparse names the type in some messages
    return parse


def _int(text: str) -> int:
    # "1e3" is a common way to write an integer; accept it when it is one.
    try:
        return int(text)
    except ValueError:
        v = float(text)
        if not (math.isfinite(v) and v == int(v)):
            raise ValueError(text) from None
        return int(v)


#: ``type=`` for flags that take a finite number.
finite_float = _number_type(math.isfinite, "a finite number")
#: ``type=`` for flags that take a positive finite number.
positive_float = _number_type(lambda v: math.isfinite(v) and v > 0, "a positive number")
#: ``type=`` for flags that take a positive integer.
positive_int = _number_type(lambda v: v >= 1, "a positive integer", _int)
#: ``type=`` for flags that take a non-negative integer.
nonnegative_int = _number_type(lambda v: v >= 0, "a non-negative integer", _int)
