"""Checking one's own hand derivations against a topology's derived model.

A *claims file* states printed formulas for named derived quantities of a bearing topology (a
force, a stiffness, a current gain, an inductance, a flux density) -- or of a machine, an entry
of its state-space ``A`` or ``B`` -- as expressions in the topology's parameter names.
:func:`check_claims` derives the quantity from first principles
(:func:`mancal.derive.topology.derive_topology`) and reports, for each claim, what the
comparison found, with the rules of the thesis audit (:mod:`mancal.derive.audit`): a status is
computed, never typed in, and the evidence is what the computation returned.

``holds``
    derived minus printed is identically zero: shown exactly in the field of rational
    functions of its symbols (radicals such as ``sqrt(2)`` as extra indeterminates), or by
    ``sympy.simplify``; otherwise (expressions too large to simplify) exactly zero at every
    sample point, which moves all parameters and variables, in exact arithmetic (rationals
    and the radicals of the pole angles; other constants: to 45 digits). The evidence says
    which;
``holds to first order``
    the two differ, but their values and first derivatives in ``x``, ``y`` and the inputs
    agree exactly at the centred rotor with zero control (only for quantities that depend on
    them, such as ``force[0]``);
``differs``
    neither; the evidence gives the simplified difference (when short), the ratio printed /
    derived when it is a constant, and the residuals at the sample points.

Format
------
A TOML document with ``kind = "claims"``::

    kind = "claims"
    system = "eight_pole"          # optional: the topology (shipped name, or a path relative
                                   # to this file) that `mancal audit --claims` uses by default
    description = "..."            # optional
    seed = 0                       # optional: seed of the random sample points

    [define]                       # optional: names for exact constants or sub-expressions,
    alpha = "pi/8"                 # usable in every formula (in terms of parameter names,
    N_c = "2*turns_per_pole"       # x, y, the inputs and earlier definitions)

    [assume]                       # optional: values put into BOTH sides before comparing,
    fringing_factor = 1            # i.e. the limit in which the claims are made (a number
    leakage_factor = 1             # or an expression string); the evidence states them

    [[claims]]
    name = "k_i, textbook"
    quantity = "current_gain[x, u_x]"   # see below
    formula = "4*mu0*turns_per_pole**2*pole_area*bias_current*cos(alpha)/gap**2"
    order = 1                      # optional: claimed only to first order (quantities that
                                   # depend on x, y or the inputs)
    points = [{ gap = 4e-4 }]      # optional: extra sample points (names -> numbers); names
                                   # not given take the topology's values (parameters) or 0
    note = "Schweitzer & Maslen"   # optional, copied to the result

Quantities: ``stiffness[r, c]`` (``df_r/dq_c`` at the centre and bias, N/m; ``r``, ``c`` in
``x, y`` or ``0, 1``), ``current_gain[r, u]`` (N/A; ``u`` an input name or index),
``bias_force[r]`` (N), ``inductance[a, b]`` (H; coil names or indices), ``flux_density[k]``
(T, pole ``k`` at bias, signed), ``force[r]`` (the nonlinear force in ``x``, ``y`` and the
inputs, N); and for a machine file ``A[i, j]``, ``B[i, j]`` (the averaged model).

Names in formulas: the topology's parameter names, those of ``mancal model --json`` and of its
model package (:func:`mancal.derive.topology.parameter_aliases`): ``gap``, ``mu0``,
``fringing_factor``, ``leakage_factor``, with a yoke or leakage paths ``yoke_reluctance`` and
``leakage_permeance``, and for identical poles with one bias ``pole_area``, ``turns_per_pole``,
``bias_current`` (else per pole ``pole_area_k``, ``turns_k``, ``iron_reluctance_k`` and per
coil ``bias_current_c``, ``k`` and ``c`` 0-based positions in the file); for a machine its
parameters with ``_`` for ``.`` (``rotor_mass``, ``a_position``); ``x``, ``y``, the topology's
input names, the ``[define]`` names, the constants ``pi`` and
``E`` and the functions ``sqrt``, ``sin``, ``cos``, ``tan``, ``exp``, ``log``, ``Abs``. ``^``
is a power, like ``**``; decimal numbers are read as exact decimals. Anything else is refused
with the unknown names listed: formulas are parsed, never evaluated as Python.

Examples
--------
>>> from mancal.model.topology import load_topology
>>> claims = parse_claims({"kind": "claims", "define": {"alpha": "pi/8"}, "claims": [
...     {"name": "k_i", "quantity": "current_gain[x, u_x]",
...      "formula": "4*fringing_factor*mu0*turns_per_pole^2*pole_area*bias_current*cos(alpha)/gap^2"}]},
...     "mine.toml")
>>> [r.status for r in check_claims(claims, load_topology("eight_pole"))]
['holds']
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import sympy as sp

from mancal.errors import ParameterError

from .claim_systems import ClaimSystem, claim_system
from .claims_file import (CLAIMS_DIR, Claim, Claims, claims_path, load_claims, parse_claims, shipped_claims,
                          split_quantity)
from .exact import exactly_zero, number_is_zero, reduced_constant
from .formula import FUNCTIONS, parse_formula

__all__ = ["Claim", "Claims", "ClaimResult", "load_claims", "parse_claims", "check_claims",
           "shipped_claims", "claims_path", "CLAIMS_DIR", "STATUSES"]

HOLDS, FIRST_ORDER, DIFFERS = "holds", "holds to first order", "differs"
STATUSES = (HOLDS, FIRST_ORDER, DIFFERS)

#: Above this many operations a difference is not handed to sympy.simplify (minutes); the
#: exact sample-point evaluation decides instead.
_SIMPLIFY_OPS = 200
#: Only shorter expressions are cancelled and factored for display, or divided for a ratio.
_FACTOR_OPS = 60
#: Above this many, not even the field test (its expansion grows too): sample points only.
_FIELD_OPS = 1500
_SHOW_CHARS = 300


@dataclass(frozen=True)
class ClaimResult:
    """What :func:`check_claims` found for one claim.

    Attributes
    ----------
    name, quantity, formula : str
        The claim's, as written.
    status : str
        One of :data:`STATUSES`, computed.
    derived : str
        The derived quantity (cancelled and factored when short; otherwise its size).
    evidence : str
        What the comparison computed, in words and numbers.
    points : tuple of dict
        The sample points used (name -> exact value as text), stated and seeded.
    residuals : tuple of float
        ``derived - printed`` at each point (same order as ``points``; SI units of the quantity).
    as_claimed : bool
        ``holds``, or ``holds to first order`` for a claim with ``order = 1``.
    note : str
    """

    name: str
    quantity: str
    formula: str
    status: str
    derived: str
    evidence: str
    points: tuple[dict[str, str], ...]
    residuals: tuple[float, ...]
    as_claimed: bool
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready).

        Examples
        --------
        >>> r = ClaimResult("k", "stiffness[0, 0]", "1", "holds", "1", "0", (), (), True)
        >>> sorted(r.to_dict())[:4]
        ['as_claimed', 'derived', 'evidence', 'formula']
        """
        return {"name": self.name, "quantity": self.quantity, "formula": self.formula,
                "status": self.status, "as_claimed": self.as_claimed, "derived": self.derived,
                "evidence": self.evidence, "points": [dict(p) for p in self.points],
                "residuals": list(self.residuals), "note": self.note}



def _zero(expr: sp.Expr) -> tuple[bool, str]:
    """Whether ``expr`` is shown identically zero symbolically, and how (``False`` for an
    expression too large to try: the caller evaluates it at the sample points instead)."""
    ops = sp.count_ops(expr)
    if ops <= _FIELD_OPS and exactly_zero(expr):
        return True, "exactly (rational-function arithmetic)"
    if ops <= _SIMPLIFY_OPS and sp.simplify(expr) == 0:
        return True, "by sympy.simplify"
    return False, ""


def _zero_at(expr: sp.Expr, points: list[dict[sp.Symbol, sp.Expr]]) -> tuple[bool, bool]:
    """Whether ``expr`` vanishes at every point, and whether all the evaluations were exact."""
    exact_all = True
    for pt in points:
        zero, exact = number_is_zero(expr.xreplace(pt))
        exact_all = exact_all and exact
        if not zero:
            return False, exact_all
    return True, exact_all


def _show(expr: sp.Expr) -> str:
    ops = sp.count_ops(expr)
    if ops > _SIMPLIFY_OPS:
        return f"(an expression of {ops} operations)"
    # Factoring is for reading: only short expressions (a nonlinear force of a few hundred
    # operations in ten symbols can take minutes to factor).
    tidy = sp.factor(sp.cancel(expr)) if ops <= _FACTOR_OPS else expr
    text = str(tidy)
    return text if len(text) <= _SHOW_CHARS else f"(an expression of {sp.count_ops(expr)} operations)"


def _fmt_point(pt: Mapping[sp.Symbol, sp.Expr], display: Mapping[sp.Symbol, sp.Symbol]) -> dict[str, str]:
    return {display.get(s, s).name: str(v) for s, v in pt.items()}


def _sample_points(claim: Claim, system: ClaimSystem, names: Mapping[str, sp.Expr], subs: Mapping,
                   free: set, rng: np.random.Generator, source: str) -> list[dict[sp.Symbol, sp.Expr]]:
    """Stated points (missing names: the system's values, variables 0), then two seeded ones."""
    params = [s for s in system.values if s in free]
    variables = [v for v in system.variables if v in free]
    points = []
    for j, given in enumerate(claim.points):
        pt: dict[sp.Symbol, sp.Expr] = {s: system.values[s] for s in params}
        pt.update({v: sp.Integer(0) for v in variables})
        for k, text in given.items():
            key = f"{claim.key}.points[{j}].{k}"
            sym = names.get(k)
            if not isinstance(sym, sp.Symbol) or (sym not in system.values and sym not in system.variables):
                raise ParameterError(f"{source}: {key}: {k!r} is not a parameter or variable of "
                                     f"{system.source}")
            val = parse_formula(text, {}, key, source)
            if not val.is_number:
                raise ParameterError(f"{source}: {key}: {text!r} is not a number")
            pt[sym] = sp.nsimplify(val, rational=True) if val.is_Float else val
        points.append(pt)
    for _ in range(2):
        # Parameters at their values times 0.6 ... 1.4, displacements within 30 % of the gap,
        # inputs within 30 % of the bias: exact decimals, so the evaluation stays exact. A
        # parameter with a lower bound (k_f >= 1) moves up only from it, never below.
        pt = {s: system.values[s] * sp.Rational(int(rng.integers(10 if s in system.lower else 6, 15)), 10)
              for s in params}
        pt.update({v: system.scales[v] * sp.Rational(int(rng.integers(-30, 31)), 100) for v in variables})
        points.append(pt)
    return points


def _first_order(diff: sp.Expr, variables: tuple[sp.Symbol, ...], points: list[dict[sp.Symbol, sp.Expr]],
                 display: Mapping[sp.Symbol, sp.Symbol]) -> tuple[bool, list[str]]:
    """Value and gradient of ``diff`` at the centre (all variables 0): all zero?

    Each part is a function of the parameters only: shown zero symbolically, or, when too
    large, exactly zero at the sample points' parameter values (the text says which).
    """
    centre = {v: 0 for v in variables}
    parts = [("value", diff.xreplace(centre))]
    for v in variables:
        on_axis = diff.xreplace({w: 0 for w in variables if w is not v})
        parts.append((f"d/d{v.name}", sp.diff(on_axis, v).xreplace({v: 0})))
    param_points = [{s: val for s, val in pt.items() if s not in variables} for pt in points]
    shown, ok = [], True
    for label, e in parts:
        z, _ = _zero(e)
        if z:
            shown.append(f"{label} 0")
            continue
        if sp.count_ops(e) > _SIMPLIFY_OPS:
            z, exact = _zero_at(e, param_points)
            if z:
                shown.append(f"{label} 0 at the sample points ({'exact' if exact else '50 digits'})")
                continue
        ok = False
        shown.append(f"{label} {_show(e.xreplace(display))}")
    return ok, shown


def _check_one(claim: Claim, system: ClaimSystem, names: dict[str, sp.Expr], assume: dict, source: str,
               rng: np.random.Generator, assume_text: str) -> ClaimResult:
    qname, idx = split_quantity(claim.quantity, f"{claim.key}.quantity", source)
    derived = sp.sympify(system.quantity(qname, idx, f"{claim.key}.quantity", source)).xreplace(assume)
    printed = parse_formula(claim.formula, names, f"{claim.key}.formula", source).xreplace(assume)
    diff = derived - printed
    free = derived.free_symbols | printed.free_symbols
    variables = tuple(v for v in system.variables if v in free)
    if claim.order is not None and not variables:
        raise ParameterError(f"{source}: {claim.key}.order: {claim.quantity} does not depend on x, y or "
                             "the inputs; a first-order claim is about a quantity that does (e.g. force[x])")
    points = _sample_points(claim, system, names, assume, free, rng, source)
    residuals, rel = [], []
    all_exact = True
    for pt in points:
        # Each side reduced to a small exact number first: evaluating the network's large
        # expression numerically (evalf) would cost far more than the exact arithmetic.
        d_val, d_exact = reduced_constant(derived.xreplace(pt))
        p_val, p_exact = reduced_constant(printed.xreplace(pt))
        r, r_exact = reduced_constant(d_val - p_val)
        zero = r == 0
        all_exact = all_exact and d_exact and p_exact and r_exact
        residuals.append(0.0 if zero else float(sp.N(r, 30)))
        dv = float(sp.N(d_val, 30))
        rel.append(0.0 if zero else (float(sp.N(r, 30)) / dv if dv != 0 else math.inf))
    # Shown to 6 digits; the exact values are in the result's ``points``.
    display = system.display
    pts_text = "; ".join(", ".join(f"{display.get(s, s).name} = {float(v):.6g}" for s, v in pt.items())
                         or "(no symbols)" for pt in points)
    res_text = ", ".join("0" if r == 0 else f"{r:.4g}" for r in residuals)
    zero, how = _zero(diff)
    at_points_zero = all(r == 0 for r in residuals)
    big = sp.count_ops(diff) > _SIMPLIFY_OPS
    # In the claim's names (gap, turns_per_pole, ...), not the model's internal symbols.
    derived_text = _show(derived.xreplace(display))
    if zero:
        status = HOLDS
        evidence = f"derived minus printed is identically zero, shown {how}{assume_text}"
    elif at_points_zero:
        # Not shown zero symbolically (too large, or simplify does not reduce it), yet zero at
        # every point with all parameters and variables moved: the thesis audit's rule for
        # its large network identities. The evidence says so.
        why = "too large to simplify" if big else "not reduced to 0 by sympy.simplify"
        status = HOLDS
        evidence = (f"derived minus printed ({sp.count_ops(diff)} operations, {why}) is "
                    + ("exactly zero (exact arithmetic in the rationals and the radicals of the pole "
                       "angles)" if all_exact else "zero to 45 digits (a 50-digit evaluation)")
                    + f" at the {len(points)} sample points ({pts_text}){assume_text}")
    else:
        ratio = (sp.cancel(sp.together(printed / derived))
                 if derived != 0 and printed != 0 and sp.count_ops(diff) <= _FACTOR_OPS else None)
        ratio_text = ""
        if ratio is not None and not ratio.free_symbols:
            ratio_text = f"; printed / derived = {sp.nsimplify(ratio)} = {float(ratio):.6g}"
        elif ratio is not None and sp.count_ops(ratio) <= 40:
            ratio_text = f"; printed / derived = {sp.factor(ratio).xreplace(display)}"
        first, shown = _first_order(diff, variables, points, display) if variables else (False, [])
        status = FIRST_ORDER if first else DIFFERS
        diff_text = "" if big else f"derived minus printed = {_show(diff.xreplace(display))}; "
        evidence = (f"{diff_text}residuals (derived minus printed) {res_text} at the sample points "
                    f"({pts_text}), relative {', '.join(f'{v:+.4g}' for v in rel)}{ratio_text}")
        if variables:
            evidence += (f"; at the centre ({', '.join(v.name for v in variables)} = 0) the difference's "
                         f"{', '.join(shown)}"
                         + (": the printed form agrees to first order only" if first else ""))
        evidence += assume_text
    as_claimed = status == HOLDS or (status == FIRST_ORDER and claim.order == 1)
    return ClaimResult(claim.name, claim.quantity, claim.formula, status, derived_text, evidence,
                       tuple(_fmt_point(pt, display) for pt in points), tuple(residuals), as_claimed, claim.note)


def check_claims(claims: Claims, system: Any,
                 progress: Callable[[int, int, ClaimResult], None] | None = None) -> list[ClaimResult]:
    """Check every claim against the system's derived model.

    Parameters
    ----------
    claims : Claims
        From :func:`load_claims` or :func:`parse_claims`.
    system : Topology or Machine
        A bearing topology (:func:`mancal.model.topology.load_topology`) or a machine
        (:func:`mancal.model.machine.load_machine`, for ``A[i, j]``, ``B[i, j]``).
    progress : callable, optional
        Called after each claim as ``progress(k, n, result)`` (``k`` from 1): a large network's
        claims take seconds each.

    Returns
    -------
    list of ClaimResult
        In the file's order; ``status`` computed as the module docstring says.

    Raises
    ------
    ParameterError
        A formula with unknown names or outside the formula grammar, an index that the
        quantity does not have, a sample point naming something that is not a parameter or
        variable; the message starts with the claims file and names the key.

    Examples
    --------
    Inside a pytest, a hand derivation of the 8-pole bearing's current gain (with ``N`` turns
    per pole, four poles per axis at 22.5 degrees from it) and a wrong stiffness:

    >>> from mancal.model.topology import load_topology
    >>> claims = parse_claims({"kind": "claims", "define": {"alpha": "pi/8"},
    ...     "assume": {"fringing_factor": 1},
    ...     "claims": [
    ...         {"name": "k_i", "quantity": "current_gain[x, u_x]",
    ...          "formula": "4*mu0*turns_per_pole^2*pole_area*bias_current*cos(alpha)/gap^2"},
    ...         {"name": "k_s", "quantity": "stiffness[x, x]",
    ...          "formula": "4*mu0*turns_per_pole^2*pole_area*bias_current^2*cos(alpha)^2/gap^3"}]},
    ...     "test_mine.py")
    >>> results = check_claims(claims, load_topology("eight_pole"))
    >>> [(r.name, r.status) for r in results]
    [('k_i', 'holds'), ('k_s', 'differs')]
    >>> results[1].derived
    '4*bias_current**2*mu0*pole_area*turns_per_pole**2/gap**3'
    >>> assert all(r.as_claimed for r in results[:1])
    """
    sysm = claim_system(system)
    source = claims.source
    names: dict[str, sp.Expr] = dict(sysm.names)
    for k, text in claims.define.items():
        if k in names or k in FUNCTIONS:
            raise ParameterError(f"{source}: define.{k}: {k!r} is already a name of {sysm.source} "
                                 "or a function; choose another")
        names[k] = parse_formula(text, names, f"define.{k}", source)
    assume: dict[sp.Symbol, sp.Expr] = {}
    for k, text in claims.assume.items():
        sym = sysm.names.get(k)
        if sym is None or sym not in sysm.values:
            params = sorted(n for n, s in sysm.names.items() if s in sysm.values)
            raise ParameterError(f"{source}: assume.{k}: {k!r} is not a parameter of {sysm.source}; "
                                 f"parameters: {', '.join(params)}")
        assume[sym] = parse_formula(text, names, f"assume.{k}", source)
    assume_text = ("" if not assume else
                   " (with " + ", ".join(f"{k} = {v}" for k, v in claims.assume.items()) + " on both sides)")
    # One random stream per claim, seeded by the file's seed and the claim's position: a
    # claim's points do not depend on how many points the claims before it drew.
    results = []
    for n, c in enumerate(claims.claims):
        results.append(_check_one(c, sysm, names, assume, source, np.random.default_rng([claims.seed, n]),
                                  assume_text))
        if progress is not None:
            progress(n + 1, len(claims.claims), results[-1])
    return results
