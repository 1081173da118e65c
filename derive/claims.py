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
import re
import tokenize
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import (convert_xor, parse_expr, rationalize,
                                        standard_transformations)
from sympy.polys.fields import sfield

import mancal.model.topology as _model_topology
from mancal.errors import ArgumentError, ParameterError
from mancal.model.tomlfile import check_keys, number, read_toml, resolve_file

from . import topology as dtop

__all__ = ["Claim", "Claims", "ClaimResult", "load_claims", "parse_claims", "check_claims",
           "shipped_claims", "claims_path", "CLAIMS_DIR", "STATUSES"]

HOLDS, FIRST_ORDER, DIFFERS = "holds", "holds to first order", "differs"
STATUSES = (HOLDS, FIRST_ORDER, DIFFERS)

#: Folder of the shipped claims files (``mancal/model/data/claims/*.toml``).
CLAIMS_DIR = Path(_model_topology.__file__).parent / "data" / "claims"

_FUNCTIONS = {"sqrt": sp.sqrt, "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp,
              "log": sp.log, "Abs": sp.Abs, "pi": sp.pi, "E": sp.E}
_QUANTITIES = ("stiffness", "current_gain", "bias_force", "inductance", "flux_density", "force",
               "A", "B")
_MACHINE_QUANTITIES = ("A", "B")
_ALLOWED_OPS = {"+", "-", "*", "/", "**", "^", "(", ")", ","}
#: Above this many operations a difference is not handed to sympy.simplify (minutes); the
#: exact sample-point evaluation decides instead.
_SIMPLIFY_OPS = 200
#: Only shorter expressions are cancelled and factored for display, or divided for a ratio.
_FACTOR_OPS = 60
#: Above this many, not even the field test (its expansion grows too): sample points only.
_FIELD_OPS = 1500
_SHOW_CHARS = 300


@dataclass(frozen=True)
class Claim:
    """One printed formula for one derived quantity.

    Attributes
    ----------
    name : str
    quantity : str
        As written (``"stiffness[x, x]"``).
    formula : str
        As written.
    order : int or None
        1 for a claim made only to first order.
    points : tuple of dict
        Stated sample points, name -> value (str of an exact number or expression).
    note : str
    key : str
        Where it is in its file (``claims[2]``), for messages.
    """

    name: str
    quantity: str
    formula: str
    order: int | None = None
    points: tuple[dict[str, str], ...] = ()
    note: str = ""
    key: str = ""


@dataclass(frozen=True)
class Claims:
    """A parsed claims file.

    Attributes
    ----------
    source : str
        The file as given (messages start with it).
    claims : tuple of Claim
    system : str or None
        The default system (``system = ...``), resolved against the file's folder when it is a
        relative path.
    description : str
    define, assume : dict
        Name -> expression string, in file order.
    seed : int
    """

    source: str
    claims: tuple[Claim, ...]
    system: str | None = None
    description: str = ""
    define: dict[str, str] = field(default_factory=dict)
    assume: dict[str, str] = field(default_factory=dict)
    seed: int = 0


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


# --- files ----------------------------------------------------------------------------------

def shipped_claims() -> list[str]:
    """Names of the shipped claims files.

    Examples
    --------
    >>> "eight_pole" in shipped_claims()
    True
    """
    return sorted(p.stem for p in CLAIMS_DIR.glob("*.toml"))


def claims_path(name: str) -> Path:
    """Path of a shipped claims file by name.

    Raises
    ------
    ParameterError
        No shipped claims file has that name (the message lists them).

    Examples
    --------
    >>> claims_path("eight_pole").name
    'eight_pole.toml'
    """
    path = CLAIMS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ParameterError(f"no shipped claims file {name!r}; shipped: {', '.join(shipped_claims())} "
                             "(or give a path to a .toml file)")
    return path


def load_claims(given: str | Path) -> Claims:
    """Read and validate a claims file (a path, or a shipped name such as ``"eight_pole"``).

    Returns
    -------
    Claims

    Raises
    ------
    ParameterError
        The file is missing, unreadable or invalid; the message starts with the file and
        names the key (``claims[1].quantity``).

    Examples
    --------
    >>> c = load_claims("eight_pole")
    >>> c.system, len(c.claims) > 4
    ('eight_pole', True)
    """
    path, shown = resolve_file(given, "claims file", claims_path)
    data = read_toml(path, shown, "claims file")
    claims = parse_claims(data, shown)
    if claims.system is not None and _looks_like_path(claims.system):
        # A relative system path is relative to the claims file, not to the working directory.
        sys_path = Path(claims.system)
        if not sys_path.is_absolute():
            sys_path = path.parent / sys_path
        claims = Claims(claims.source, claims.claims, str(sys_path), claims.description,
                        claims.define, claims.assume, claims.seed)
    return claims


def _looks_like_path(text: str) -> bool:
    return text.endswith(".toml") or "/" in text or "\\" in text


def _text(value: Any, key: str, source: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f"{source}: {key} must be a non-empty string, got {value!r}")
    return value.strip()


def _exact_text(value: Any, key: str, source: str) -> str:
    """A number or an expression string, kept as text (parsed later against the names)."""
    if isinstance(value, str):
        return _text(value, key, source)
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return repr(number(value, key, source))


def parse_claims(data: Mapping[str, Any], source: str) -> Claims:
    """Validate a parsed claims document (see the module docstring for the format).

    Parameters
    ----------
    data : mapping
        The TOML document.
    source : str
        The file's name, for messages.

    Returns
    -------
    Claims

    Raises
    ------
    ParameterError
        An unknown or missing key, a wrong type, a malformed quantity or order; the message
        starts with ``source`` and names the key. Formulas are parsed by :func:`check_claims`,
        which knows the topology's names.

    Examples
    --------
    >>> c = parse_claims({"kind": "claims", "claims": [
    ...     {"name": "L", "quantity": "inductance[0, 0]", "formula": "2*mu0*N^2*A/h"}]}, "f.toml")
    >>> c.claims[0].key, c.claims[0].order
    ('claims[0]', None)
    >>> try:
    ...     parse_claims({"kind": "claims", "claims": [{"name": "L", "quantity": "speed[0]",
    ...                   "formula": "1"}]}, "f.toml")
    ... except ParameterError as exc:
    ...     print(str(exc).split("; ")[0])
    f.toml: claims[0].quantity: unknown quantity 'speed'
    """
    check_keys(data, {"kind", "system", "description", "seed", "define", "assume", "claims"}, "", source)
    if data.get("kind") != "claims":
        raise ParameterError(f"{source}: kind must be \"claims\", got {data.get('kind')!r}")
    system = None if "system" not in data else _text(data["system"], "system", source)
    description = "" if "description" not in data else _text(data["description"], "description", source)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"{source}: seed must be a non-negative integer, got {seed!r}")
    tables: dict[str, dict[str, str]] = {}
    for tname in ("define", "assume"):
        raw = data.get(tname, {})
        if not isinstance(raw, Mapping):
            raise ParameterError(f"{source}: {tname} must be a table")
        tables[tname] = {}
        for k, v in raw.items():
            if not k.isidentifier():
                raise ParameterError(f"{source}: {tname}.{k}: not a valid name (letters, digits, _)")
            tables[tname][k] = _exact_text(v, f"{tname}.{k}", source)
    raw_claims = data.get("claims")
    if not isinstance(raw_claims, list) or not raw_claims:
        raise ParameterError(f"{source}: claims must be a non-empty array of tables ([[claims]])")
    claims = []
    names: set[str] = set()
    for n, c in enumerate(raw_claims):
        key = f"claims[{n}]"
        if not isinstance(c, Mapping):
            raise ParameterError(f"{source}: {key} must be a table")
        check_keys(c, {"name", "quantity", "formula", "order", "points", "note"}, f"{key}.", source)
        for req in ("name", "quantity", "formula"):
            if req not in c:
                raise ParameterError(f"{source}: {key}: missing key {key}.{req}")
        name = _text(c["name"], f"{key}.name", source)
        if name in names:
            raise ParameterError(f"{source}: {key}.name: {name!r} is used by an earlier claim")
        names.add(name)
        quantity = _text(c["quantity"], f"{key}.quantity", source)
        _split_quantity(quantity, f"{key}.quantity", source)
        formula = _text(c["formula"], f"{key}.formula", source)
        order = c.get("order")
        if order is not None and (isinstance(order, bool) or order != 1):
            raise ParameterError(f"{source}: {key}.order must be 1 (a first-order claim), got {order!r}")
        points_raw = c.get("points", [])
        if not isinstance(points_raw, list):
            raise ParameterError(f"{source}: {key}.points must be an array of tables")
        points = []
        for j, pt in enumerate(points_raw):
            if not isinstance(pt, Mapping) or not pt:
                raise ParameterError(f"{source}: {key}.points[{j}] must be a non-empty table name = value")
            points.append({k: _exact_text(v, f"{key}.points[{j}].{k}", source) for k, v in pt.items()})
        note = "" if "note" not in c else _text(c["note"], f"{key}.note", source)
        claims.append(Claim(name, quantity, formula, 1 if order == 1 else None, tuple(points), note, key))
    return Claims(source, tuple(claims), system, description, tables["define"], tables["assume"], seed)


_QUANTITY_RE = re.compile(r"^\s*([A-Za-z_]+)\s*\[\s*([^\]]*)\]\s*$")


def _split_quantity(text: str, key: str, source: str) -> tuple[str, tuple[str, ...]]:
    m = _QUANTITY_RE.match(text)
    if not m:
        raise ParameterError(f"{source}: {key}: {text!r} is not of the form name[index, ...] "
                             "(e.g. stiffness[x, x], current_gain[y, u_y], flux_density[3], A[4, 0])")
    name = m.group(1)
    if name not in _QUANTITIES:
        raise ParameterError(f"{source}: {key}: unknown quantity {name!r}; known: {', '.join(_QUANTITIES)}")
    idx = tuple(s.strip() for s in m.group(2).split(","))
    want = 1 if name in ("bias_force", "flux_density", "force") else 2
    if len(idx) != want or not all(idx):
        raise ParameterError(f"{source}: {key}: {name} takes {want} index{'es' if want == 2 else ''}, "
                             f"got {text!r}")
    return name, idx


# --- the system's symbols and quantities ----------------------------------------------------

@dataclass
class _System:
    """What a claim can be checked against: quantities and the names of their symbols."""

    source: str
    names: dict[str, sp.Symbol]                  # every name a formula may use -> symbol
    values: dict[sp.Symbol, sp.Expr]             # the system's exact parameter values
    variables: tuple[sp.Symbol, ...]             # x, y, inputs (first-order claims)
    scales: dict[sp.Symbol, sp.Expr]             # sample-point scale of each variable
    quantity: Any                                # callable(name, idx, key, source) -> Expr
    display: dict[sp.Symbol, sp.Symbol] = field(default_factory=dict)   # symbol -> one named as in formulas
    lower: set[sp.Symbol] = field(default_factory=set)    # parameters >= 1 (and their values >= 1)


def _exact(value: float) -> sp.Expr:
    return sp.Rational(repr(float(value)))


def _topology_system(topology: Any) -> _System:
    try:
        model = dtop.derive_topology(topology, uniform=True)
    except ArgumentError:
        # Poles or biases differ: per-pole names (A_0, N_0, I_bias_0, ...).
        model = dtop.derive_topology(topology, uniform=False)
    raw = dtop.parameter_values(topology, model.uniform)
    by_name = {s.name: s for s in model.parameters}
    # Only the topology's parameter names (the long names of a package): the model's own
    # symbols (h, A, N, I_bias) are internal, and a formula that uses them by chance must not
    # be read as meaning them.
    names: dict[str, sp.Symbol] = {long: by_name[short]
                                   for long, short in dtop.parameter_aliases(topology, model.uniform).items()}
    display = {sym: sp.Symbol(long, **sym.assumptions0) for long, sym in names.items()}
    names.update({"x": dtop.x, "y": dtop.y})
    names.update({u.name: u for u in model.inputs})
    values = {by_name[k]: _exact(v) for k, v in raw.items()}
    gap = values[by_name["h"]]
    biases = [abs(v) for k, v in values.items() if k.name.startswith("I_bias")]
    i_scale = max(biases) if biases and max(biases) != 0 else sp.Integer(1)
    scales = {dtop.x: gap, dtop.y: gap, **{u: i_scale for u in model.inputs}}
    coil_names = [c.name for c in topology.coils]
    inputs = [u.name for u in model.inputs]
    axes = ["x", "y"]

    def index(tok: str, labels: list[str], n: int, key: str, source: str) -> int:
        if tok in labels:
            return labels.index(tok)
        if re.fullmatch(r"\d+", tok) and int(tok) < n:
            return int(tok)
        raise ParameterError(f"{source}: {key}: index {tok!r} is not one of {', '.join(labels)} "
                             f"or 0..{n - 1}")

    def quantity(name: str, idx: tuple[str, ...], key: str, source: str) -> sp.Expr:
        if name in _MACHINE_QUANTITIES:
            raise ParameterError(f"{source}: {key}: {name}[...] is an entry of a machine's state-space "
                                 f"model; {topology.source} is a bearing topology (check it against a "
                                 "machine file)")
        if name == "stiffness":
            return model.stiffness[index(idx[0], axes, 2, key, source), index(idx[1], axes, 2, key, source)]
        if name == "current_gain":
            return model.current_gain[index(idx[0], axes, 2, key, source),
                                      index(idx[1], inputs, len(inputs), key, source)]
        if name == "bias_force":
            return model.bias_force[index(idx[0], axes, 2, key, source), 0]
        if name == "inductance":
            n = len(coil_names)
            return model.inductance[index(idx[0], coil_names, n, key, source),
                                    index(idx[1], coil_names, n, key, source)]
        if name == "flux_density":
            n = len(model.flux_density)
            return model.flux_density[index(idx[0], [], n, key, source)]
        return model.force[index(idx[0], axes, 2, key, source)]

    lower = {by_name[k] for k in ("k_fringe", "k_leak") if k in by_name}
    return _System(topology.source, names, values, (dtop.x, dtop.y, *model.inputs), scales, quantity, display,
                   lower)


def _inlined(specs: Mapping[str, Any], name: str) -> sp.Matrix:
    """A generated function's first output with its stages put back, in its inputs' symbols only.

    The generated code stages intermediates: symbols defined by earlier expressions, or bound
    to entries of another generated function's output (a :class:`~mancal.derive.codegen.Call`,
    e.g. ``A`` calling each bearing's ``stiffness_<b>``). Latest stage first, each symbol is
    replaced by its definition; a call is replaced by the callee's own inlined output with the
    callee's inputs set to the call's arguments.
    """
    from .codegen import Call

    spec = specs[name]
    expr = sp.Matrix(spec.outputs[0].expr)
    for stage in reversed(spec.stages):
        subs: dict[sp.Symbol, sp.Expr] = {}
        for item in stage:
            if isinstance(item, Call):
                callee = specs[item.function]
                value = _inlined(specs, item.function)
                args: dict[sp.Symbol, sp.Expr] = {}
                for inp, arg in zip(callee.inputs, item.args):
                    if isinstance(arg, str):      # an input of the caller passed through by name
                        mine = next(i for i in spec.inputs if i.name == arg)
                        args.update(zip(inp.symbols, mine.symbols))
                    else:
                        args.update(zip(inp.symbols, (sp.sympify(e) for e in arg)))
                value = value.xreplace(args)
                for sym, index in item.targets:
                    subs[sym] = value[index] if len(index) > 1 else value[index[0]]
            else:
                sym, e = item
                subs[sym] = e
        expr = expr.xreplace(subs)
    return expr


def _machine_system(machine: Any) -> _System:
    from . import machine as dmach

    model = dmach.derive_machine(machine)
    specs = {s.name: s for s in model.specs}
    mats = {k: _inlined(specs, k) for k in _MACHINE_QUANTITIES}
    names = {p.symbol.name: p.symbol for p in model.parameters}
    values = {p.symbol: _exact(p.value) for p in model.parameters}
    n, m = mats["B"].shape

    def quantity(name: str, idx: tuple[str, ...], key: str, source: str) -> sp.Expr:
        if name not in _MACHINE_QUANTITIES:
            raise ParameterError(f"{source}: {key}: {name}[...] is a bearing quantity; check it against "
                                 "the bearing's topology file (a machine's claims are entries of A and B)")
        M = mats[name]
        out = []
        for tok, size in zip(idx, M.shape):
            if not re.fullmatch(r"\d+", tok) or int(tok) >= size:
                raise ParameterError(f"{source}: {key}: index {tok!r} must be 0..{size - 1} ({name} is "
                                     f"{M.shape[0]} x {M.shape[1]})")
            out.append(int(tok))
        return M[out[0], out[1]]

    # Factors documented as >= 1 (fringing, leakage) stay >= 1 at the sample points.
    lower = {p.symbol for p in model.parameters if p.name.endswith(("fringing_factor", "leakage_factor"))}
    return _System(machine.source, names, values, (), {}, quantity, {}, lower)


def _system(system: Any) -> _System:
    from mancal.model.topology import Topology

    if isinstance(system, Topology):
        return _topology_system(system)
    from mancal.model.machine import Machine

    if isinstance(system, Machine):
        return _machine_system(system)
    raise ArgumentError(f"system must be a Topology or a Machine (mancal.model.topology.load_topology, "
                        f"mancal.model.machine.load_machine), got {type(system).__name__}")


# --- formulas --------------------------------------------------------------------------------

def _parse(text: str, names: Mapping[str, sp.Expr], key: str, source: str) -> sp.Expr:
    """``text`` as a SymPy expression over ``names`` (and the allowed functions), safely.

    The text is tokenized first: only numbers, the operators of arithmetic, parentheses,
    commas and known names pass, so no Python (attributes, calls of other functions, strings)
    reaches the parser.
    """
    allowed = {**_FUNCTIONS, **names}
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


# The names SymPy's parser itself emits (auto_number, rationalize, auto_symbol).
_PARSER_GLOBALS = {"Integer": sp.Integer, "Float": sp.Float, "Rational": sp.Rational,
                   "Symbol": sp.Symbol}


# --- the checks -----------------------------------------------------------------------------

def _exactly_zero(expr: sp.Expr) -> bool:
    """Identically zero in the field of rational functions of its generators (radicals and
    functions taken as independent indeterminates): ``True`` is exact, ``False`` means only
    "not shown zero this way"."""
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    try:
        _, element = sfield(sp.together(expr))
    except (sp.PolynomialError, sp.polys.polyerrors.CoercionFailed):
        return False
    return element == 0


class _NotAlgebraic(Exception):
    """A constant outside the rationals and their radicals (pi, cos(1), ...)."""


def _algebraic_value(value: sp.Expr) -> Any:
    """``value`` (a constant built from rationals and radicals by + - * / and integer powers)
    as an element of the number field its radicals generate, evaluated node by node.

    Exact, and linear in the size of the expression tree: the pole angles of a topology put
    radicals such as ``sqrt(sqrt(2)/4 + 1/2)`` (``cos(pi/8)``) into the network's expressions,
    and a sample point makes everything else rational. Raises :class:`_NotAlgebraic` for
    anything else.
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
                raise _NotAlgebraic("division by zero")
            r = b**n if n >= 0 else field.one / b**(-n)
        else:
            raise _NotAlgebraic(str(e))
        memo[e] = r
        return r

    return field, ev(value)


def _reduced(value: sp.Expr) -> tuple[sp.Expr, bool]:
    """A constant expression in a small form, and whether that form is exact.

    Rationals and radicals: exact, reduced in their number field (:func:`_algebraic_value`),
    so zero is ``0``. Anything else: a 50-digit evaluation (the caller says so).
    """
    if value.is_Rational:
        return value, True
    try:
        field, v = _algebraic_value(value)
        return field.to_sympy(v), True
    except _NotAlgebraic:
        approx = sp.N(value, 50)
        return (sp.Integer(0) if abs(approx) < sp.Float(10) ** -45 else approx), False


def _number_is_zero(value: sp.Expr) -> tuple[bool, bool]:
    """Whether a constant expression is zero, and whether that answer is exact."""
    small, exact = _reduced(value)
    return small == 0, exact


def _zero(expr: sp.Expr) -> tuple[bool, str]:
    """Whether ``expr`` is shown identically zero symbolically, and how (``False`` for an
    expression too large to try: the caller evaluates it at the sample points instead)."""
    ops = sp.count_ops(expr)
    if ops <= _FIELD_OPS and _exactly_zero(expr):
        return True, "exactly (rational-function arithmetic)"
    if ops <= _SIMPLIFY_OPS and sp.simplify(expr) == 0:
        return True, "by sympy.simplify"
    return False, ""


def _zero_at(expr: sp.Expr, points: list[dict[sp.Symbol, sp.Expr]]) -> tuple[bool, bool]:
    """Whether ``expr`` vanishes at every point, and whether all the evaluations were exact."""
    exact_all = True
    for pt in points:
        zero, exact = _number_is_zero(expr.xreplace(pt))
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


def _sample_points(claim: Claim, system: _System, names: Mapping[str, sp.Expr], subs: Mapping,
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
            val = _parse(text, {}, key, source)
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


def _check_one(claim: Claim, system: _System, names: dict[str, sp.Expr], assume: dict, source: str,
               rng: np.random.Generator, assume_text: str) -> ClaimResult:
    qname, idx = _split_quantity(claim.quantity, f"{claim.key}.quantity", source)
    derived = sp.sympify(system.quantity(qname, idx, f"{claim.key}.quantity", source)).xreplace(assume)
    printed = _parse(claim.formula, names, f"{claim.key}.formula", source).xreplace(assume)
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
        d_val, d_exact = _reduced(derived.xreplace(pt))
        p_val, p_exact = _reduced(printed.xreplace(pt))
        r, r_exact = _reduced(d_val - p_val)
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
    sysm = _system(system)
    source = claims.source
    names: dict[str, sp.Expr] = dict(sysm.names)
    for k, text in claims.define.items():
        if k in names or k in _FUNCTIONS:
            raise ParameterError(f"{source}: define.{k}: {k!r} is already a name of {sysm.source} "
                                 "or a function; choose another")
        names[k] = _parse(text, names, f"define.{k}", source)
    assume: dict[sp.Symbol, sp.Expr] = {}
    for k, text in claims.assume.items():
        sym = sysm.names.get(k)
        if sym is None or sym not in sysm.values:
            params = sorted(n for n, s in sysm.names.items() if s in sysm.values)
            raise ParameterError(f"{source}: assume.{k}: {k!r} is not a parameter of {sysm.source}; "
                                 f"parameters: {', '.join(params)}")
        assume[sym] = _parse(text, names, f"assume.{k}", source)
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
