"""Exact numbers and exact zero tests: what the audit and the claims checks call "exactly".

- :func:`exact_rational`: a file's decimal number as the rational it spells;
- :func:`exactly_zero`: identically zero in the field of rational functions of an expression's
  generators (a proof when it says so);
- :func:`algebraic_value`, :func:`reduced_constant`, :func:`number_is_zero`: a constant built
  from rationals and radicals, reduced exactly in its number field (the value of a network's
  expression at a sample point), or, for other constants, to 50 digits (and said so).
"""
from __future__ import annotations

from typing import Any

import sympy as sp
from sympy.polys.fields import sfield

__all__ = ["exact_rational", "exactly_zero", "NotAlgebraic", "algebraic_value", "reduced_constant",
           "number_is_zero"]


def exact_rational(value: float) -> sp.Rational:
    """A file's number as an exact rational (its decimal value), so that angles like 22.5
    degrees give ``cos(pi/8)`` and integer coefficients stay integers.

    Examples
    --------
    >>> exact_rational(22.5), exact_rational(0.1), exact_rational(3.0)
    (45/2, 1/10, 3)
    """
    return sp.Rational(repr(float(value)))


def exactly_zero(expr: sp.Expr) -> bool:
    """Whether ``expr`` is identically zero as a rational function of its generators.

    The generators are its symbols and its non-rational parts (``sin(theta)``, ``sqrt(2)``, ...)
    taken as independent indeterminates; in that field every element has one reduced form, so
    ``True`` is exact. ``False`` only means "not shown zero this way" (it ignores identities
    such as ``sin^2 + cos^2 = 1``, and expressions outside the field): callers then simplify
    or evaluate.

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> exactly_zero(1 / (a - b) - 1 / a - b / (a * (a - b)))
    True
    >>> exactly_zero(sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1)
    False
    """
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    try:
        # Over one denominator first: sfield converts a sum of nested fractions far more slowly.
        _, element = sfield(sp.together(expr))
    except (sp.PolynomialError, sp.polys.polyerrors.CoercionFailed):
        return False
    return element == 0


class NotAlgebraic(Exception):
    """A constant outside the rationals and their radicals (pi, cos(1), ...)."""


def algebraic_value(value: sp.Expr) -> Any:
    """``value`` (a constant built from rationals and radicals by + - * / and integer powers)
    as an element of the number field its radicals generate, evaluated node by node.

    Exact, and linear in the size of the expression tree: the pole angles of a topology put
    radicals such as ``sqrt(sqrt(2)/4 + 1/2)`` (``cos(pi/8)``) into the network's expressions,
    and a sample point makes everything else rational. Raises :class:`NotAlgebraic` for
    anything else.

    Returns
    -------
    field : sympy.polys.domains.Domain
        ``QQ``, or ``QQ`` with the radicals adjoined.
    element
        ``value`` in that field.

    Examples
    --------
    >>> field, v = algebraic_value(sp.sqrt(2) * (1 + sp.sqrt(2)))
    >>> field.to_sympy(v)
    sqrt(2) + 2
    """
    radicals = sorted({a for a in value.atoms(sp.Pow) if a.is_number and not a.exp.is_Integer},
                      key=sp.default_sort_key)
    field = sp.QQ.algebraic_field(*radicals) if radicals else sp.QQ
    memo: dict[sp.Expr, Any] = {}

    def ev(e: sp.Expr) -> Any:
        if e in memo:
            return memo[e]
        if e.is_Rational or e in radicals:
            r = field.from_sympy(e)
        elif e.is_Add:
            r = field.zero
            for a in e.args:
                r = r + ev(a)
        elif e.is_Mul:
            r = field.one
            for a in e.args:
                r = r * ev(a)
        elif e.is_Pow and e.exp.is_Integer:
            b = ev(e.base)
            n = int(e.exp)
            if n < 0 and b == field.zero:
                raise NotAlgebraic("division by zero")
            r = b**n if n >= 0 else field.one / b**(-n)
        else:
            raise NotAlgebraic(str(e))
        memo[e] = r
        return r

    return field, ev(value)


def reduced_constant(value: sp.Expr) -> tuple[sp.Expr, bool]:
    """A constant expression in a small form, and whether that form is exact.

    Rationals and radicals: exact, reduced in their number field (:func:`algebraic_value`),
    so zero is ``0``. Anything else: a 50-digit evaluation (the caller says so).

    Examples
    --------
    >>> reduced_constant(sp.sqrt(2) * (1 + sp.sqrt(2)) - 2 - sp.sqrt(2))
    (0, True)
    >>> value, exact = reduced_constant(sp.pi / 4)
    >>> round(float(value), 6), exact
    (0.785398, False)
    """
    if value.is_Rational:
        return value, True
    try:
        field, v = algebraic_value(value)
        return field.to_sympy(v), True
    except NotAlgebraic:
        approx = sp.N(value, 50)
        return (sp.Integer(0) if abs(approx) < sp.Float(10) ** -45 else approx), False


def number_is_zero(value: sp.Expr) -> tuple[bool, bool]:
    """Whether a constant expression is zero, and whether that answer is exact.

    Examples
    --------
    >>> number_is_zero(sp.sqrt(8) - 2 * sp.sqrt(2)), number_is_zero(sp.sin(1) ** 2 + sp.cos(1) ** 2 - 1)
    ((True, True), (True, False))
    """
    small, exact = reduced_constant(value)
    return small == 0, exact


