"""What a generated function computes: structural zeros dropped, common subexpressions shared.

:func:`plan_function` turns a :class:`~derive.specs.FunctionSpec` into a :class:`Plan` that
every printer of :mod:`derive.codegen` prints as it is:

- structural zeros are dropped: a staged intermediate that is identically zero (after
  ``expand``, for the small ones) or a callee's entry that is structurally zero is replaced by 0
  in everything after it, and an output entry that is then zero is never computed;
- a call that passes the caller's own inputs through by name is inlined, so that the callees of
  one function share what they compute from them (the excitation's figures of every bearing);
- common subexpressions are shared over the whole function: one :func:`sympy.cse` over its
  staged intermediates, call arguments and outputs together, the staged symbols kept (so the
  stage structure of :mod:`derive.dag` stays), each assignment placed where its operands are
  ready; pure numbers and copies are substituted into their uses, not named.

Examples
--------
>>> import sympy as sp
>>> from mancal.derive.specs import FunctionSpec, Input, Output
>>> a, b, s, c = sp.symbols("a b s c")
>>> spec = FunctionSpec("f", "demo", (Input("p", (a, b), (2,), "p"),),
...                     (Output("f", sp.Matrix([s * a + c, s, c * b + c * a]), "f"),),
...                     stages=(((s, (a + b)**2 - a**2 - 2*a*b - b**2), (c, sp.cos(a + b))),))
>>> plan = plan_function(spec, {"f": spec})
>>> plan.steps            # s is zero after expand: never computed
(('assign', c, cos(a + b)),)
>>> plan.entries, plan.outputs
((('f', 0, 0), ('f', 2, 0)), (c, a*c + b*c))
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping

import sympy as sp

from .specs import Call, CodegenError, FunctionSpec

__all__ = ["Plan", "plan_function", "symbol_name", "as_matrix"]


def symbol_name(sym: sp.Symbol) -> str:
    """The Python identifier a symbol is printed as (its name, or its name made one).

    Examples
    --------
    >>> symbol_name(sp.Symbol("a.u_x")), symbol_name(sp.Symbol("x0"))
    ('_a_u_x', 'x0')
    """
    name = str(sym)
    return name if name.isidentifier() else "_" + "".join(c if c.isalnum() else "_" for c in name)



def as_matrix(expr) -> sp.Matrix:
    """An output's expression as a matrix (a scalar as 1 x 1).

    Examples
    --------
    >>> as_matrix(sp.Symbol("x")).shape
    (1, 1)
    """
    return expr if isinstance(expr, sp.MatrixBase) else sp.Matrix([[expr]])




@dataclass(frozen=True)
class Plan:
    """What one function computes after its structural zeros are dropped and its common
    subexpressions shared, ready to be printed by any printer.

    ``steps`` are ``("assign", name, expr)`` or ``("call", var, Call, args, targets)`` in an
    order in which every name is assigned before its use; ``args`` are the call's arguments in
    the planned names and ``targets`` are ``(name, position, index)``: ``name`` is entry
    ``position`` of the callee's non-zero entries, at ``index`` of its first output.
    ``entries`` are the structurally non-zero output entries ``(output, row, column)`` and
    ``outputs`` their expressions; ``used`` the names of the symbols the steps and outputs read.
    """

    steps: tuple
    entries: tuple
    outputs: tuple
    used: frozenset


#: Largest expression (in nodes) that :func:`_is_zero` expands; larger ones (nested network
#: solutions, whose trees are exponentially larger than their graphs) are only compared with 0.
_EXPAND_NODES = 400


def _is_zero(expr: sp.Expr) -> bool:
    """Whether ``expr`` is identically zero: equal to 0 or, when small, after ``expand``."""
    if expr == 0:
        return True
    if expr.is_Atom:
        return False
    for n, _ in enumerate(sp.preorder_traversal(expr)):
        if n >= _EXPAND_NODES:
            return False
    return sp.expand(expr) == 0


def _output_entries(spec: FunctionSpec, rename: dict) -> list[tuple[str, int, int, sp.Expr]]:
    """The output entries in the planned names that are not structurally zero, row-major."""
    out = []
    for o in spec.outputs:
        M = as_matrix(o.expr)
        for i in range(M.rows):
            for j in range(M.cols):
                e = sp.sympify(M[i, j]).xreplace(rename)
                if not _is_zero(e):
                    out.append((o.name, i, j, e))
    return out


class _Items:
    """The steps of a plan under construction, in the planned names, with the structural zeros
    propagated.

    A staged symbol whose expression is identically zero, or a call target that is not among
    the callee's non-zero entries, is replaced by 0 in everything after it (so a product with
    it vanishes and the sum it enters loses a term); one that is a symbol or a number, or an
    expression an earlier staged symbol computes, is replaced by it. ``rename`` maps the staged
    symbols to what replaces them.
    """

    def __init__(self) -> None:
        self.rename: dict = {}
        self.steps: list = []
        self.seen: dict = {}  # expression -> the planned symbol that computes it first

    def bind(self, expr: sp.Expr, name: sp.Symbol) -> sp.Expr:
        """What replaces a staged symbol ``name`` of the (planned) expression ``expr``."""
        if _is_zero(expr):
            return sp.Integer(0)
        if expr.is_Atom or expr in self.seen:
            return self.seen.get(expr, expr)
        self.seen[expr] = name
        self.steps.append(("assign", name, expr))
        return name

    def call(self, spec: FunctionSpec, item: Call, var: str, callees: Mapping[str, FunctionSpec],
             plans: dict) -> None:
        """A call: inlined when it passes the caller's own inputs through by name (the callees
        of one function then share what they compute from them: the excitation's figures of
        every bearing), else a call step."""
        if item.function not in callees:
            raise CodegenError(f"{spec.name} calls {item.function}, which is not among the generated functions")
        callee = callees[item.function]
        cplan = plan_function(callee, callees, plans)
        first = callee.outputs[0].name
        positions = {(i, j): n for n, (name, i, j) in enumerate(cplan.entries) if name == first}
        if all(isinstance(a, str) for a in item.args):
            outputs = self.inline(spec, callee, cplan, item.args, var)
            for sym, idx in item.targets:
                key = (idx[0], 0) if len(idx) == 1 else tuple(idx)
                self.rename[sym] = (self.bind(outputs[positions[key]], sp.Symbol(symbol_name(sym)))
                                    if key in positions else sp.Integer(0))
            return
        args = tuple(a if isinstance(a, str) else tuple(sp.sympify(e).xreplace(self.rename) for e in a)
                     for a in item.args)
        targets = []
        for sym, idx in item.targets:
            key = (idx[0], 0) if len(idx) == 1 else tuple(idx)
            if key in positions:
                self.rename[sym] = sp.Symbol(symbol_name(sym))
                targets.append((self.rename[sym], positions[key], tuple(idx)))
            else:
                self.rename[sym] = sp.Integer(0)
        self.steps.append(("call", var, item, args, tuple(targets)))

    def inline(self, spec: FunctionSpec, callee: FunctionSpec, cplan: Plan, args: tuple, var: str) -> list:
        """The callee's planned steps in the caller's names (its own prefixed by ``var``);
        returns its output entries' expressions."""
        own = {inp.name: inp for inp in spec.inputs}
        local: dict = {}
        for inp, a in zip(callee.inputs, args):
            local.update(zip(inp.symbols, own[a].symbols))
        by_name = {inp.name: a for inp, a in zip(callee.inputs, args)}
        for step in cplan.steps:
            if step[0] == "assign":
                local[step[1]] = self.bind(step[2].xreplace(local), sp.Symbol(f"{var}{step[1]}"))
                continue
            _, cvar, item, cargs, targets = step
            cargs = tuple(by_name[a] if isinstance(a, str) else tuple(e.xreplace(local) for e in a) for a in cargs)
            renamed = []
            for sym, position, idx in targets:
                local[sym] = sp.Symbol(f"{var}{sym}")
                renamed.append((local[sym], position, idx))
            self.steps.append(("call", f"{var}{cvar}", item, cargs, tuple(renamed)))
        return [e.xreplace(local) for e in cplan.outputs]


def _stage_items(spec: FunctionSpec, callees: Mapping[str, FunctionSpec], plans: dict) -> tuple[list, dict]:
    """The stages in order as :class:`_Items` plans them; the steps and the replacement of the
    staged symbols."""
    items = _Items()
    for k, stage in enumerate(spec.stages):
        c = 0
        for item in stage:
            if isinstance(item, Call):
                items.call(spec, item, f"_c{k}_{c}", callees, plans)
                c += 1
            else:
                sym, e = item
                items.rename[sym] = items.bind(sp.sympify(e).xreplace(items.rename), sp.Symbol(symbol_name(sym)))
    return items.steps, items.rename


def _schedule(assigns: list, calls: list) -> list:
    """``assigns`` and ``calls`` in an order in which every name is assigned before its use.

    Each assignment comes as early as its operands allow (the order among the ready ones is
    that of ``assigns``), each call after everything its arguments read and in the order of
    ``calls``; deterministic.
    """
    produced = {s[1] for s in assigns} | {t[0] for c in calls for t in c[4]}
    defined: set = set()
    out: list = []

    def reads(step) -> set:
        exprs = [step[2]] if step[0] == "assign" else [e for a in step[3] if not isinstance(a, str) for e in a]
        return set().union(*(sp.sympify(e).free_symbols for e in exprs)) & produced

    pending = [(s, reads(s)) for s in assigns]

    def flush() -> None:
        nonlocal pending
        progress = True
        while progress:
            progress, rest = False, []
            for step, need in pending:
                if need <= defined:
                    out.append(step)
                    defined.add(step[1])
                    progress = True
                else:
                    rest.append((step, need))
            pending = rest

    for call in calls:
        flush()
        if not reads(call) <= defined:
            raise CodegenError(f"the arguments of the call {call[1]} read names assigned only after it")
        out.append(call)
        defined.update(t[0] for t in call[4])
    flush()
    if pending:
        raise CodegenError(f"cyclic or missing names in {[s[1] for s, _ in pending]}")
    return out


def _fresh_symbols(prefix: str, taken: set[str]):
    """``prefix0``, ``prefix1``, ... skipping the names in ``taken``."""
    n = 0
    while True:
        name = f"{prefix}{n}"
        n += 1
        if name not in taken:
            yield sp.Symbol(name)


def _shared(exprs: list, taken: set[str]) -> tuple[list, list]:
    """:func:`sympy.cse` of ``exprs`` with pure numbers and copies substituted, not named."""
    reps, reduced = sp.cse(exprs, symbols=_fresh_symbols("_e", taken))
    inline: dict = {}
    kept = []
    for sym, e in reps:
        e = e.xreplace(inline)
        if e.is_Atom or not e.free_symbols:
            inline[sym] = e
        else:
            kept.append((sym, e))
    return kept, [e.xreplace(inline) for e in reduced]


def plan_function(spec: FunctionSpec, callees: Mapping[str, FunctionSpec], plans: dict | None = None) -> Plan:
    """Structural zeros dropped and common subexpressions shared, over the whole function.

    One :func:`sympy.cse` runs over every staged expression, every call argument and every
    output at once (the staged symbols stay symbols, so the stage structure is kept: a shared
    subexpression of two stages is computed once, where its operands are ready). Pure numbers
    and copies are not named: they are substituted into their uses (the printers fold numbers).
    ``plans`` caches the plans by function name (a caller's plan needs its callees').
    """
    plans = {} if plans is None else plans
    if spec.name in plans:
        return plans[spec.name]
    items, rename = _stage_items(spec, callees, plans)
    entries = _output_entries(spec, rename)
    exprs = [s[2] for s in items if s[0] == "assign"]
    exprs += [e for s in items if s[0] == "call" for a in s[3] if not isinstance(a, str) for e in a]
    exprs += [e for *_, e in entries]
    taken = {str(f) for e in exprs for f in sp.sympify(e).free_symbols}
    taken |= {str(s[1]) for s in items if s[0] == "assign"}
    reps, reduced = _shared(exprs, taken)
    copies: dict = {}
    assigns = [("assign", sym, e) for sym, e in reps]
    pos = 0
    for s in items:
        if s[0] == "assign":
            e = reduced[pos].xreplace(copies)
            pos += 1
            if e.is_Atom:  # a copy of a shared subexpression: its uses read that directly
                copies[s[1]] = e
            else:
                assigns.append(("assign", s[1], e))
    assigns = [("assign", s[1], s[2].xreplace(copies)) for s in assigns]
    calls = []
    for s in items:
        if s[0] == "call":
            args = []
            for a in s[3]:
                if not isinstance(a, str):
                    a = tuple(reduced[pos + n].xreplace(copies) for n in range(len(a)))
                    pos += len(a)
                args.append(a)
            calls.append(("call", s[1], s[2], tuple(args), s[4]))
    outputs = tuple(e.xreplace(copies) for e in reduced[pos:])
    steps = tuple(_schedule(assigns, calls))
    used = {str(f) for s in steps for f in _step_symbols(s)} | {str(f) for e in outputs for f in e.free_symbols}
    # a callee's entry that nothing reads is not bound to a name
    steps = tuple(s if s[0] == "assign" else (*s[:4], tuple(t for t in s[4] if str(t[0]) in used)) for s in steps)
    steps, outputs, used = _renumbered(steps, outputs, used)
    plan = Plan(steps, tuple((n, i, j) for n, i, j, _ in entries), outputs, frozenset(used))
    plans[spec.name] = plan
    return plan


#: The names of shared subexpressions (``_e3``; ``_c0_1_e3`` inlined from a call).
_SHARED_NAME = re.compile(r"(_c\d+_\d+)*_e\d+")


def _renumbered(steps: tuple, outputs: tuple, used: set) -> tuple[tuple, tuple, set]:
    """The shared subexpressions named ``_e0``, ``_e1``, ... in the order they are computed
    (dropped copies and inlined callees leave gaps and prefixes in the names ``sympy.cse`` gave)."""
    order = [s[1] for s in steps if s[0] == "assign" and _SHARED_NAME.fullmatch(str(s[1]))]
    names = {str(sym) for sym in order}
    if any(_SHARED_NAME.fullmatch(n) for n in used - names):   # a name of that form not assigned here
        return steps, outputs, used
    new = {sym: sp.Symbol(f"_e{k}") for k, sym in enumerate(order)}
    steps = tuple((s[0], new.get(s[1], s[1]), s[2].xreplace(new)) if s[0] == "assign" else
                  (*s[:3], tuple(a if isinstance(a, str) else tuple(e.xreplace(new) for e in a) for a in s[3]), s[4])
                  for s in steps)
    rename = {str(k): str(v) for k, v in new.items()}
    return steps, tuple(e.xreplace(new) for e in outputs), {rename.get(n, n) for n in used}


def _step_symbols(step) -> set:
    if step[0] == "assign":
        return step[2].free_symbols
    return set().union(set(), *(sp.sympify(e).free_symbols for a in step[3] if not isinstance(a, str) for e in a))
