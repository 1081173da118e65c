"""Nested SymPy expressions handled as shared graphs (DAGs) rather than trees.

A network's nodal solution with more than one unknown node (a yoke, pole tips) is built by
elimination without expanding: its expressions are small graphs of shared subexpressions whose
trees are exponentially larger. What walks them here visits each distinct node once:

- :func:`raw_node` and :class:`GraphOps`, arithmetic that builds nodes without evaluation (and
  without SymPy's cache), or evaluated for the short closed forms of a star network;
- :func:`staged` and :func:`substitute`, common subexpressions and atom replacement in time
  linear in the shared size; :func:`compile_numpy`, a NumPy function through :func:`staged`;
- :func:`xreplace_dag`, :func:`stage_dag`, :func:`merge_stages` and :func:`forward_stages`,
  the staging of a model package's generated code (stages are the graph's levels, so that
  stage ``j`` of several networks runs side by side) and forward-mode derivatives through it.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

__all__ = ["raw_node", "GraphOps", "staged", "substitute", "compile_numpy", "xreplace_dag", "merge_stages",
           "stage_dag", "forward_stages"]


def raw_node(func, args) -> sp.Expr:
    """An unevaluated node built without SymPy's cache.

    ``Add(..., evaluate=False)`` and ``Pow`` go through SymPy's global cache, whose lookup
    compares the new node with earlier ones of equal hash: a second derivation of the same
    network builds equal but distinct nested trees, and comparing those walks them unshared
    (exponential). Plain arithmetic nodes are made directly; other functions (``cos`` of an
    angle) have small arguments and take the normal route.

    Parameters
    ----------
    func : type
        ``sympy.Add``, ``sympy.Mul``, ``sympy.Pow`` or another SymPy function.
    args : sequence of sympy.Expr
        The node's arguments, kept in this order.

    Returns
    -------
    sympy.Expr

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> raw_node(sp.Add, (a, a, b)).args
    (a, a, b)
    """
    if func is sp.Add or func is sp.Mul:
        return func._from_args(tuple(args), is_commutative=True)
    if func is sp.Pow:
        obj = sp.Expr.__new__(sp.Pow, *args)
        obj.is_commutative = True
        return obj
    return func(*args, evaluate=False)


class GraphOps:
    """Arithmetic for the nodal solution, evaluated (``lazy=False``) or not (``lazy=True``).

    SymPy's evaluation of a product or sum queries the assumptions of its arguments, and for
    the nested expressions of a network with more than one unknown node (a yoke, pole tips)
    those queries cost most of the derivation (seconds for an 8-pole yoke). Unevaluated
    ``Add``/``Mul``/``Pow`` nodes are built in constant time; they are exact, share their
    subexpressions, and :func:`sympy.cse` (with ``order="none"``), :func:`sympy.lambdify` and
    :func:`sympy.simplify` take them as they are. The star (one unknown) stays evaluated: its
    expressions are short and read as closed forms.

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> GraphOps(lazy=False).dot([2, 0, 1], [a, b, a])
    3*a
    >>> GraphOps(lazy=True).dot([2, 0, 1], [a, b, a]).args
    (2*a, a)
    """

    def __init__(self, lazy: bool):
        self.lazy = lazy

    def add(self, terms) -> sp.Expr:
        terms = [t for t in terms if t != 0]
        if not terms:
            return sp.Integer(0)
        if len(terms) == 1:
            return terms[0]
        return raw_node(sp.Add, terms) if self.lazy else sp.Add(*terms)

    def mul(self, *factors) -> sp.Expr:
        kept = []
        for f in factors:
            if f == 0:
                return sp.Integer(0)
            if f != 1:
                kept.append(sp.sympify(f))
        if not kept:
            return sp.Integer(1)
        if len(kept) == 1:
            return kept[0]
        return raw_node(sp.Mul, kept) if self.lazy else sp.Mul(*kept)

    def neg(self, a) -> sp.Expr:
        a = sp.sympify(a)
        return -a if (a.is_Number or not self.lazy) else self.mul(sp.Integer(-1), a)

    def sub(self, a, b) -> sp.Expr:
        return self.add([a, self.neg(b)]) if b != 0 else a

    def inv(self, b) -> sp.Expr:
        b = sp.sympify(b)
        return 1 / b if (b.is_Number or not self.lazy) else raw_node(sp.Pow, (b, sp.Integer(-1)))

    def div(self, a, b) -> sp.Expr:
        return self.mul(a, self.inv(b))

    def sq(self, a) -> sp.Expr:
        return a ** 2 if not self.lazy else raw_node(sp.Pow, (a, sp.Integer(2)))

    def dot(self, coeffs, values) -> sp.Expr:
        return self.add([self.mul(c, v) for c, v in zip(coeffs, values) if c != 0 and v != 0])


def staged(exprs, prefix: str = "_t", rename: dict | None = None
           ) -> tuple[tuple[tuple[sp.Symbol, sp.Expr], ...], list[sp.Expr]]:
    """Common subexpressions of nested expressions, in time linear in their shared size.

    Every compound subexpression used more than once (counted over the distinct nodes of the
    expressions' graph) becomes an intermediate symbol, in dependency order. Unlike
    :func:`sympy.cse`, this never walks the unshared trees, which for a nodal solution with a
    yoke are exponentially larger than the graph (``sympy.cse`` orders and sign-normalizes
    sums by walking them). Deterministic: the order of first use.

    Parameters
    ----------
    exprs : sequence of sympy.Expr
    prefix : str
        Names of the intermediates: ``prefix0``, ``prefix1``, ... (choose one that no parameter
        or input uses).
    rename : dict, optional
        Atoms (symbols) to replace on the way (``xreplace`` would walk the unshared trees).

    Returns
    -------
    assignments : tuple of (Symbol, Expr)
        Each expression in the original free symbols and earlier intermediates.
    outputs : list of sympy.Expr
        ``exprs`` in the intermediates.

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> s = sp.cos(a + b)
    >>> staged([s**2 + 1, 2 * s])
    (((_t0, cos(a + b)),), [_t0**2 + 1, 2*_t0])
    """
    exprs = [sp.sympify(e) for e in exprs]
    parents: dict[sp.Basic, int] = {}
    order: list[sp.Basic] = []          # post-order of the distinct nodes
    seen: set[sp.Basic] = set()
    for root in exprs:
        parents[root] = parents.get(root, 0) + 1
        stack = [(root, False)]
        while stack:
            node, done = stack.pop()
            if done:
                order.append(node)
                continue
            if node in seen:
                continue
            seen.add(node)
            stack.append((node, True))
            for arg in reversed(node.args):
                parents[arg] = parents.get(arg, 0) + 1
                if arg not in seen:
                    stack.append((arg, False))
    new: dict[sp.Basic, sp.Basic] = {}
    assignments: list[tuple[sp.Symbol, sp.Expr]] = []
    for node in order:
        if not node.args:
            new[node] = rename.get(node, node) if rename else node
            continue
        args = [new[a] for a in node.args]
        rebuilt = node if all(n is o for n, o in zip(args, node.args)) else raw_node(node.func, args)
        if parents.get(node, 0) > 1 and not isinstance(node, (sp.Symbol, sp.Number)) and \
                not (isinstance(node, sp.Mul) and len(node.args) == 2 and node.args[0] == -1
                     and not node.args[1].args):
            sym = sp.Symbol(f"{prefix}{len(assignments)}", real=True)
            assignments.append((sym, rebuilt))
            new[node] = sym
        else:
            new[node] = rebuilt
    return tuple(assignments), [new[e] for e in exprs]


def substitute(exprs, mapping: dict) -> list[sp.Expr]:
    """``xreplace`` of atoms over the shared graph of the expressions (each node rebuilt once).

    ``expr.xreplace`` rebuilds every occurrence of a shared subexpression again: exponential
    for the nested nodal solution of a network with a yoke. The rebuilt nodes stay unevaluated.

    Examples
    --------
    >>> a, b, c = sp.symbols("a b c")
    >>> substitute([sp.cos(a + b) ** 2, a * b], {a: c})
    [cos(b + c)**2, b*c]
    """
    new: dict[sp.Basic, sp.Basic] = {}

    def rebuild(root: sp.Basic) -> sp.Basic:
        stack = [(root, False)]
        while stack:
            node, done = stack.pop()
            if node in new:
                continue
            if not node.args:
                new[node] = mapping.get(node, node)
            elif done:
                args = [new[a] for a in node.args]
                new[node] = node if all(n is o for n, o in zip(args, node.args)) else raw_node(node.func, args)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in new)
        return new[root]

    return [rebuild(sp.sympify(e)) for e in exprs]


def compile_numpy(args, exprs) -> Callable[..., Any]:
    """A NumPy function of ``args`` returning the list ``exprs`` (through :func:`staged`).

    Parameters
    ----------
    args : sequence of sympy.Symbol
        The function's positional arguments.
    exprs : sequence of sympy.Expr
        Its outputs, in ``args`` (walked over their shared graph, never as trees).

    Returns
    -------
    callable
        ``f(*values) -> list`` of the outputs (floats or arrays, as NumPy broadcasts).

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> f = compile_numpy((a, b), [sp.cos(a + b) ** 2, a * b])
    >>> [round(float(v), 6) for v in f(0.5, 2.0)]
    [0.641831, 1.0]
    """
    names = {a: sp.Symbol(f"_a{i}") for i, a in enumerate(args)}
    steps, outs = staged(exprs, rename=names)
    printer = NumPyPrinter({"fully_qualified_modules": True, "order": "none"})
    lines = [f"def _f({', '.join(str(v) for v in names.values())}):"]
    lines += [f"    {sym} = {printer.doprint(e)}" for sym, e in steps]
    lines.append(f"    return [{', '.join(printer.doprint(e) for e in outs)}]")
    scope: dict[str, Any] = {"numpy": np}
    exec(compile("\n".join(lines), "<mancal.derive.dag>", "exec"), scope)   # noqa: S102
    return scope["_f"]


def xreplace_dag(expr: sp.Expr, sub: dict, memo: dict) -> sp.Expr:
    """``expr.xreplace(sub)`` visiting each distinct subexpression once (``memo`` is shared
    across calls), so that nested, shared expressions cost their DAG's size, not their tree's.

    Unlike :func:`substitute`, the rebuilt nodes are evaluated (``node.func(*args)``).

    Examples
    --------
    >>> a, b, c = sp.symbols("a b c")
    >>> memo = {}
    >>> xreplace_dag(sp.cos(a + b) ** 2, {a: c}, memo), xreplace_dag(a * b, {a: c}, memo)
    (cos(b + c)**2, b*c)
    """
    if expr in memo:
        return memo[expr]
    stack = [(expr, False)]
    while stack:
        node, done = stack.pop()
        if node in memo:
            continue
        if node.is_Atom:
            memo[node] = sub.get(node, node)
            continue
        if not done:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in memo)
            continue
        args = [memo[a] for a in node.args]
        memo[node] = node if all(a is b for a, b in zip(args, node.args)) else node.func(*args)
    return memo[expr]


def merge_stages(*stage_lists) -> tuple:
    """Stage lists run side by side: stage ``j`` of each joins stage ``j`` of the result.

    Examples
    --------
    >>> merge_stages([[1], [2, 3]], [[4]], [])
    ((1, 4), (2, 3))
    """
    out: list[list] = []
    for stages in stage_lists:
        for j, st in enumerate(stages):
            while len(out) <= j:
                out.append([])
            out[j] += list(st)
    return tuple(tuple(st) for st in out if st)


def stage_dag(exprs: list[sp.Expr], prefix: str) -> tuple[list[list[tuple[sp.Symbol, sp.Expr]]], list[sp.Expr]]:
    """Stage the shared subexpressions of ``exprs`` (a DAG of nested, shared SymPy objects).

    ``derive_topology`` solves a network with a yoke by elimination without expanding, so its
    fluxes are small DAGs whose trees are huge (3e5 operations per pole for an 8-pole yoke, and
    :func:`sympy.cse` takes seconds to rediscover the sharing). Walking the DAG once, every node
    used more than once becomes a stage symbol; stages are the DAG's levels, so each stage only
    uses earlier ones. Returns the stages and the expressions rewritten in the stage symbols.

    Unlike :func:`staged` (one flat list in the order of first use), the stages are levels:
    stage ``j`` of several networks can run side by side (:func:`merge_stages`).

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> stage_dag([sp.cos(a * b), sp.sin(a * b) ** 2], "_s")
    ([[(_s0, a*b)]], [cos(_s0), sin(_s0)**2])
    """
    uses: dict[sp.Expr, int] = {}
    order: list[sp.Expr] = []

    def count(e: sp.Expr) -> None:
        # iterative post-order: the nesting can be deeper than Python's recursion limit
        stack = [(e, False)]
        while stack:
            node, done = stack.pop()
            if done:
                order.append(node)
                continue
            if node.is_Atom:
                continue
            uses[node] = uses.get(node, 0) + 1
            if uses[node] == 1:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args)

    for e in exprs:
        count(e)
    memo: dict[sp.Expr, sp.Expr] = {}
    level: dict[sp.Symbol, int] = {}
    stages: list[list[tuple[sp.Symbol, sp.Expr]]] = []
    for node in order:                    # children before parents
        new = node.func(*[a if a.is_Atom else memo[a] for a in node.args])
        if uses[node] > 1:
            lv = 1 + max((level[f] for f in new.free_symbols if f in level), default=0)
            s_ = sp.Symbol(f"{prefix}{len(level)}", real=True)
            level[s_] = lv
            while len(stages) < lv:
                stages.append([])
            stages[lv - 1].append((s_, new))
            memo[node] = s_
        else:
            memo[node] = new
    return stages, [e if e.is_Atom else memo[e] for e in exprs]


def forward_stages(stages: list[list[tuple[sp.Symbol, sp.Expr]]], outs: list[sp.Expr], variables: tuple,
                   prefix: str) -> tuple[list[list[tuple[sp.Symbol, sp.Expr]]], list[list[sp.Expr]]]:
    """Forward-mode derivatives of staged expressions: stages of ``d s / d v`` and ``d out / d v``.

    Each stage symbol ``s`` gets its derivatives in ``variables`` as new symbols
    ``prefix + s + "_" + c`` (``s`` without its leading ``_``; zero derivatives stay ``0``), each in the stage of ``s``.

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> stages, outs = stage_dag([sp.cos(a * b), sp.sin(a * b) ** 2], "_s")
    >>> forward_stages(stages, outs, (a,), "_d")
    ([[(_ds0_0, b)]], [[-_ds0_0*sin(_s0)], [2*_ds0_0*sin(_s0)*cos(_s0)]])
    """
    D: dict[sp.Symbol, list[sp.Expr]] = {}
    dstages: list[list[tuple[sp.Symbol, sp.Expr]]] = []

    def deriv(e: sp.Expr) -> list[sp.Expr]:
        inner = [f for f in e.free_symbols if f in D]
        out = []
        for v in variables:
            d = sp.diff(e, v) + sum((sp.diff(e, f) * D[f][variables.index(v)] for f in inner
                                     if D[f][variables.index(v)] != 0), sp.Integer(0))
            out.append(d)
        return out

    for k, stage in enumerate(stages):
        items = []
        for s_, e in stage:
            ds = deriv(e)
            D[s_] = []
            for c, d in enumerate(ds):
                if d == 0:
                    D[s_].append(sp.Integer(0))
                else:
                    ds_sym = sp.Symbol(f"{prefix}{s_.name.lstrip('_')}_{c}", real=True)
                    items.append((ds_sym, d))
                    D[s_].append(ds_sym)
        dstages.append(items)
    return dstages, [deriv(e) for e in outs]

