"""A claim's formula read as a SymPy expression, safely: tokenized first, never run as Python.

Numbers, the operators of arithmetic, parentheses, commas and known names pass (the names a
system gives, the constants ``pi`` and ``E`` and the functions of :data:`FUNCTIONS`); ``^`` is
a power like ``**``; decimal numbers are read as exact decimals.
"""
from __future__ import annotations

import tokenize
from io import StringIO
from typing import Mapping

import sympy as sp
from sympy.parsing.sympy_parser import (convert_xor, parse_expr, rationalize,
                                        standard_transformations)

from mancal.errors import ParameterError

__all__ = ["parse_formula", "FUNCTIONS"]

#: The functions and constants every formula may use.
FUNCTIONS = {"sqrt": sp.sqrt, "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp,
             "log": sp.log, "Abs": sp.Abs, "pi": sp.pi, "E": sp.E}
_ALLOWED_OPS = {"+", "-", "*", "/", "**", "^", "(", ")", ","}

# The names SymPy's parser itself emits (auto_number, rationalize, auto_symbol).
_PARSER_GLOBALS = {"Integer": sp.Integer, "Float": sp.Float, "Rational": sp.Rational,
                   "Symbol": sp.Symbol}


def parse_formula(text: str, names: Mapping[str, sp.Expr], key: str, source: str) -> sp.Expr:
    """``text`` as a SymPy expression over ``names`` (and the allowed functions), safely.

    The text is tokenized first: only numbers, the operators of arithmetic, parentheses,
    commas and known names pass, so no Python (attributes, calls of other functions, strings)
    reaches the parser.

    Parameters
    ----------
    text : str
        The formula.
    names : mapping
        The names it may use, besides :data:`FUNCTIONS`, to their SymPy values.
    key, source : str
        Where the formula is (``claims[2].formula``) and the file, for messages.

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ParameterError
        Unknown names (listed with the known ones), a character or operator outside the
        grammar, or text that does not parse to a scalar expression.

    Examples
    --------
    >>> h = sp.Symbol("h", positive=True)
    >>> parse_formula("2*mu0/gap^2 + 0.5", {"gap": h, "mu0": sp.Integer(1)}, "claims[0].formula", "f.toml")
    1/2 + 2/h**2
    >>> try:
    ...     parse_formula("__import__('os')", {}, "claims[0].formula", "f.toml")
    ... except ParameterError as exc:
    ...     print(str(exc).split(";")[0])
    f.toml: claims[0].formula: unknown name(s) __import__ in "__import__('os')"
    """
    allowed = {**FUNCTIONS, **names}
    try:
        tokens = list(tokenize.generate_tokens(StringIO(text).readline))
    except (tokenize.TokenError, IndentationError, SyntaxError) as exc:
        raise ParameterError(f"{source}: {key}: cannot read {text!r}: {exc}") from None
    unknown, bad = [], []
    for tok in tokens:
        if tok.type == tokenize.NAME:
            if tok.string not in allowed and tok.string not in unknown:
                unknown.append(tok.string)
        elif tok.type == tokenize.OP:
            if tok.string not in _ALLOWED_OPS:
                bad.append(tok.string)
        elif tok.type not in (tokenize.NUMBER, tokenize.NEWLINE, tokenize.NL, tokenize.ENDMARKER):
            bad.append(tok.string)
    if unknown:
        known = ", ".join(sorted(names))
        raise ParameterError(f"{source}: {key}: unknown name(s) {', '.join(unknown)} in {text!r}; "
                             f"known: {known} (and pi, E, sqrt, sin, cos, tan, exp, log, Abs)")
    if bad:
        raise ParameterError(f"{source}: {key}: {text!r} uses {' '.join(repr(b) for b in bad)}; a formula "
                             "has numbers, names, + - * / ** ^ and parentheses only")
    try:
        expr = parse_expr(text, local_dict=dict(allowed), global_dict={"__builtins__": {}, **_PARSER_GLOBALS},
                          transformations=standard_transformations + (convert_xor, rationalize))
    except (SyntaxError, TypeError, ValueError, ZeroDivisionError, AttributeError) as exc:
        raise ParameterError(f"{source}: {key}: cannot parse {text!r}: {exc}") from None
    if not isinstance(expr, sp.Expr):
        raise ParameterError(f"{source}: {key}: {text!r} is not a scalar expression")
    return expr

