"""Code generators: SymPy expressions to NumPy and CasADi source text.

Text generation is pure: every function here returns strings; writing files is the job of
:mod:`derive.generate`. What a function computes is planned once for both targets:

- structural zeros are dropped: a staged intermediate that is identically zero (after
  ``expand``, for the small ones) or a callee's entry that is structurally zero is replaced by 0
  in everything after it, and an output entry that is then zero is never computed (the NumPy
  kernel yields only the structurally non-zero entries and its wrapper places them);
- common subexpressions are shared over the whole function: one :func:`sympy.cse` over its
  staged intermediates, call arguments and outputs together, the staged symbols kept (so the
  stage structure of :mod:`derive.dag` stays), each assignment placed where its operands are
  ready; pure numbers are folded by the printers and copies are not named;
- the CasADi functions also run CasADi's own elimination (:data:`CASADI_OPTIONS`).

Functions are printed only through :data:`FUNCTION_TABLE`, one counterpart per target (NumPy,
``math`` for the scalar fast path, CasADi); anything else is refused with a
:class:`CodegenError` that names it.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x", real=True)
>>> spec = FunctionSpec("f", "demo", (Input("x", (x,), (), "x"),), (Output("f", sp.asin(x), "f"),))
>>> "casadi.asin(x)" in casadi_function(spec), "xp.asin(x)" in numpy_function(spec)
(True, True)
>>> spec = FunctionSpec("g", "demo", (Input("x", (x,), (), "x"),), (Output("g", sp.Max(x, 0), "g"),))
>>> try:
...     casadi_function(spec)
... except CodegenError as exc:
...     print(exc)  # doctest: +ELLIPSIS
the CasADi printer has no counterpart for the SymPy function Max (in Max(0, x)); add it to ...
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import sympy as sp
from sympy.core.function import Application
from sympy.printing.pycode import PythonCodePrinter

from mancal.errors import ArgumentError

__all__ = ["Input", "Output", "Call", "FunctionSpec", "CodegenError", "FUNCTION_TABLE", "NUMPY_RUNTIME",
           "CASADI_OPTIONS", "numpy_function", "casadi_function", "numpy_module", "casadi_module"]


@dataclass(frozen=True)
class Call:
    """A stage item that calls another generated function.

    ``args`` are, per argument, either the name of an input passed through (``"p"``) or a
    tuple of expressions stacked into a vector; ``targets`` bind symbols to entries of the
    callee's (first) output.
    """

    function: str
    args: tuple
    targets: tuple[tuple[sp.Symbol, tuple[int, ...]], ...]

    def free_symbols(self) -> set:
        out = set()
        for a in self.args:
            if not isinstance(a, str):
                for e in a:
                    out |= sp.sympify(e).free_symbols
        return out


@dataclass(frozen=True)
class Input:
    """A function argument: its trailing shape and the symbols of its entries (row-major).

    ``shape == ()`` is a scalar that broadcasts over the batch.
    """

    name: str
    symbols: tuple[sp.Symbol, ...]
    shape: tuple[int, ...]
    doc: str


@dataclass(frozen=True)
class Output:
    name: str
    expr: sp.Matrix
    doc: str


@dataclass(frozen=True)
class FunctionSpec:
    """One generated function: inputs, staged intermediates, outputs."""

    name: str
    summary: str
    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...]
    stages: tuple[tuple[tuple[sp.Symbol, sp.Expr], ...], ...] = field(default=())
    notes: str = ""
    #: ``(function, wrt)``: the outputs are the Jacobians of ``function``'s (first) output with
    #: respect to the inputs named in each ``wrt[k]`` (stacked). The NumPy function prints the
    #: derivation's expressions; the CasADi function differentiates ``function`` by CasADi's
    #: algorithmic differentiation instead, so the two are independent computations.
    derivative: tuple[str, tuple[tuple[str, ...], ...]] | None = None


class CodegenError(ArgumentError):
    """An expression holds something a target printer has no counterpart for.

    The message names the SymPy function (or construct) and the printer's table.
    """


#: SymPy function -> its counterpart in each target, (kernel, CasADi). A kernel is written once
#: for both array and scalar evaluation: it takes the module ``xp`` (``numpy`` for arrays,
#: ``math`` for one unbatched call, an order of magnitude faster than 0-d NumPy arithmetic),
#: so each name here is one that NumPy (2.0 and later) and ``math`` both define with the same
#: meaning on real arguments (``abs`` is the built-in, which dispatches to both). A function
#: absent here is refused by every printer, by name: ``Max``/``Min`` (NaN handling differs
#: between ``numpy.maximum``, ``max`` and ``casadi.fmax``), ``sign`` (``math`` has none),
#: ``Piecewise`` (``casadi.if_else`` evaluates both branches) and anything else are not
#: silently printed as Python calls.
FUNCTION_TABLE: dict[type, tuple[str, str]] = {
    sp.sin: ("xp.sin", "casadi.sin"),
    sp.cos: ("xp.cos", "casadi.cos"),
    sp.tan: ("xp.tan", "casadi.tan"),
    sp.asin: ("xp.asin", "casadi.asin"),
    sp.acos: ("xp.acos", "casadi.acos"),
    sp.atan: ("xp.atan", "casadi.atan"),
    sp.atan2: ("xp.atan2", "casadi.atan2"),
    sp.sinh: ("xp.sinh", "casadi.sinh"),
    sp.cosh: ("xp.cosh", "casadi.cosh"),
    sp.tanh: ("xp.tanh", "casadi.tanh"),
    sp.exp: ("xp.exp", "casadi.exp"),
    sp.log: ("xp.log", "casadi.log"),
    sp.Abs: ("abs", "casadi.fabs"),
}
_TARGETS = ("kernel", "CasADi")
#: Options of every generated ``casadi.Function``: CasADi's own common-subexpression
#: elimination merges the equal nodes that inlining the callees' SX graphs creates (the
#: excitation's figures that two bearings' forces both compute, AD's repeated partials).
CASADI_OPTIONS = {"cse": True}


class _TablePrinter:
    """Mixin: functions only through :data:`FUNCTION_TABLE`; everything that is not plain
    real arithmetic (symbols, real numbers, ``+``, ``*``, ``**``, ``pi``, ``E``) is refused.

    The check sits in ``_print`` itself, before SymPy's own dispatch, because the base
    printers know ``asin``, ``Max``, ``Piecewise``, ``sign`` ... and would print them as
    Python or ``math`` calls that are wrong (or fail late) in the target. A subexpression
    without symbols (``sqrt(2)``, ``cos(pi/8)``, ``pi``) is a number: it is evaluated here,
    once, to the nearest double, instead of at every call of the generated function.
    """

    _target: int  # index into the FUNCTION_TABLE tuples

    def _print(self, expr, **kwargs):
        if isinstance(expr, sp.Expr) and not isinstance(expr, sp.Rational) and not expr.free_symbols \
                and expr.is_real and expr.is_finite:
            value = float(expr.evalf(30))
            return repr(value) if value >= 0 else f"({value!r})"
        if isinstance(expr, Application):  # every function, Max/Min, Piecewise, booleans
            entry = FUNCTION_TABLE.get(type(expr))
            if entry is None:
                raise CodegenError(
                    f"the {_TARGETS[self._target]} printer has no counterpart for the SymPy "
                    f"function {type(expr).__name__} (in {expr}); add it to "
                    "mancal.derive.codegen.FUNCTION_TABLE or rewrite the expression")
            return f"{entry[self._target]}({', '.join(self._print(a) for a in expr.args)})"
        if not isinstance(expr, _PLAIN) or (expr.is_Number and not (expr.is_real and expr.is_finite)):
            raise CodegenError(
                f"the {_TARGETS[self._target]} printer has no counterpart for "
                f"{type(expr).__name__} (in {expr}): only real arithmetic and the functions of "
                "mancal.derive.codegen.FUNCTION_TABLE are generated")
        return super()._print(expr, **kwargs)

    def _print_Mul(self, expr, **kwargs):
        # The factors without symbols (a rational and sqrt(2), from a pole at 45 degrees) are one
        # number: their product, rounded once, instead of a product of roundings at every call.
        numbers = [a for a in expr.args if not a.free_symbols]
        if len(numbers) > 1:
            rest = [a for a in expr.args if a.free_symbols]
            coeff = sp.Float(float(sp.Mul(*numbers).evalf(30)))
            expr = sp.Mul(coeff, *rest, evaluate=False) if rest else coeff
            if not rest:
                return self._print(expr)
        return super()._print_Mul(expr, **kwargs)  # type: ignore[misc]


# What the printers' own methods may print: real arithmetic on symbols and constants.
_PLAIN = (sp.Symbol, sp.Number, sp.NumberSymbol, sp.Add, sp.Mul, sp.Pow)


class _KernelPrinter(_TablePrinter, PythonCodePrinter):
    """Arithmetic on ``xp``: the one kernel behind a function's array and scalar paths."""

    _target = 0

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})

    def _print_Pow(self, expr, rational=False):
        if expr.exp == sp.Rational(1, 2):
            return f"xp.sqrt({self._print(expr.base)})"
        if expr.exp == -sp.Rational(1, 2):
            return f"(1/xp.sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)


class _CasadiPrinter(_TablePrinter, PythonCodePrinter):
    _target = 1

    def _print_Pow(self, expr, rational=False):
        if expr.exp == sp.Rational(1, 2):
            return f"casadi.sqrt({self._print(expr.base)})"
        if expr.exp == -sp.Rational(1, 2):
            return f"(1/casadi.sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)


def _symbol_name(sym: sp.Symbol) -> str:
    name = str(sym)
    return name if name.isidentifier() else "_" + "".join(c if c.isalnum() else "_" for c in name)


@dataclass(frozen=True)
class _Plan:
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
        M = _as_matrix(o.expr)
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
        cplan = _plan(callee, callees, plans)
        first = callee.outputs[0].name
        positions = {(i, j): n for n, (name, i, j) in enumerate(cplan.entries) if name == first}
        if all(isinstance(a, str) for a in item.args):
            outputs = self.inline(spec, callee, cplan, item.args, var)
            for sym, idx in item.targets:
                key = (idx[0], 0) if len(idx) == 1 else tuple(idx)
                self.rename[sym] = (self.bind(outputs[positions[key]], sp.Symbol(_symbol_name(sym)))
                                    if key in positions else sp.Integer(0))
            return
        args = tuple(a if isinstance(a, str) else tuple(sp.sympify(e).xreplace(self.rename) for e in a)
                     for a in item.args)
        targets = []
        for sym, idx in item.targets:
            key = (idx[0], 0) if len(idx) == 1 else tuple(idx)
            if key in positions:
                self.rename[sym] = sp.Symbol(_symbol_name(sym))
                targets.append((self.rename[sym], positions[key], tuple(idx)))
            else:
                self.rename[sym] = sp.Integer(0)
        self.steps.append(("call", var, item, args, tuple(targets)))

    def inline(self, spec: FunctionSpec, callee: FunctionSpec, cplan: _Plan, args: tuple, var: str) -> list:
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
                items.rename[sym] = items.bind(sp.sympify(e).xreplace(items.rename), sp.Symbol(_symbol_name(sym)))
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


def _plan(spec: FunctionSpec, callees: Mapping[str, FunctionSpec], plans: dict | None = None) -> _Plan:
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
    plan = _Plan(steps, tuple((n, i, j) for n, i, j, _ in entries), outputs, frozenset(used))
    plans[spec.name] = plan
    return plan


def _step_symbols(step) -> set:
    if step[0] == "assign":
        return step[2].free_symbols
    return set().union(set(), *(sp.sympify(e).free_symbols for a in step[3] if not isinstance(a, str) for e in a))


def _unpack_lines(spec: FunctionSpec, index: str, used: frozenset) -> list[str]:
    lines = []
    for inp in spec.inputs:
        if inp.shape == ():
            if str(inp.symbols[0]) != inp.name:
                lines.append(f"{_symbol_name(inp.symbols[0])} = {inp.name}")
            continue
        for k, sym in enumerate(inp.symbols):
            if str(sym) in used:
                idx = index.format(name=inp.name, k=k)
                lines.append(f"{_symbol_name(sym)} = {idx}")
    return lines


def _as_matrix(expr) -> sp.Matrix:
    return expr if isinstance(expr, sp.MatrixBase) else sp.Matrix([[expr]])


def _shape_text(expr) -> tuple[int, ...]:
    if not isinstance(expr, sp.MatrixBase):
        return ()
    return (expr.rows,) if expr.cols == 1 else (expr.rows, expr.cols)


#: Module-level helpers every generated NumPy module defines once.
NUMPY_RUNTIME = '''

def _as_array(value, name, shape):
    """Float array whose trailing axes are ``shape``; errors name the argument."""
    arr = numpy.asarray(value, dtype=float)
    if shape and arr.shape[arr.ndim - len(shape):] != shape or arr.ndim < len(shape):
        raise ValueError(f"{name} must have trailing shape {shape}, got {arr.shape}")
    return arr


def _evaluate(kernel, batch, inputs):
    """An iterator over the kernel's output entries at ``inputs`` (pairs of an array and the
    indices of its last axis the kernel takes, ``None`` for a scalar). Unbatched, the kernel
    runs once on Python floats with ``math`` (an order of magnitude faster than 0-d NumPy
    arithmetic); where Python raises and NumPy returns inf/nan -- a division by zero (a closed
    gap), an overflow (a parameter of 1e300), a domain error -- it runs on the arrays with
    ``numpy``, so the result is NumPy's and the caller's validation can report it. Batched, the
    entries come one at a time, each stored before the next is computed (a batch's temporaries
    are then reused instead of all held at once); unbatched, they come as a tuple."""
    if batch == ():
        try:
            args = []
            for arr, index in inputs:
                values = arr.tolist()
                args += [values] if index is None else [values[k] for k in index]
            return tuple(kernel(math, *args))
        except (ArithmeticError, ValueError):
            pass
    args = []
    for arr, index in inputs:
        args += [arr] if index is None else [arr[..., k] for k in index]
    return kernel(numpy, *args)
'''


def _kernel_arguments(spec: FunctionSpec, callees: Mapping[str, FunctionSpec],
                      plans: dict) -> tuple[tuple[int, int | None], ...]:
    """What a function's kernel takes, in order: ``(input index, entry)`` (``None``: a scalar
    input), the entries its planned expressions read (an entry that only a structural zero
    used is not taken) and those its callees take from an input passed through to them by name."""
    plan = _plan(spec, callees, plans)
    need: set[tuple[int, int | None]] = set()
    for i, inp in enumerate(spec.inputs):
        if inp.shape == ():
            need.add((i, None))
        elif len(inp.shape) != 1:
            raise CodegenError(f"{spec.name}: input {inp.name} has shape {inp.shape}; generated inputs are "
                               "scalars or vectors")
        else:
            need |= {(i, k) for k, sym in enumerate(inp.symbols) if str(sym) in plan.used}
    names = [inp.name for inp in spec.inputs]
    for step in plan.steps:
        if step[0] == "call":
            for ci, k in _kernel_arguments(callees[step[2].function], callees, plans):
                arg = step[3][ci]
                if isinstance(arg, str):
                    need.add((names.index(arg), k))
    return tuple(sorted(need, key=lambda ik: (ik[0], -1 if ik[1] is None else ik[1])))


def _kernel_text(spec: FunctionSpec, callees: Mapping[str, FunctionSpec], plans: dict) -> str:
    """``_k_<name>(xp, ...)``: the function's arithmetic once, on ``numpy`` or ``math``."""
    plan = _plan(spec, callees, plans)
    printer = _KernelPrinter()
    params = ["xp"]
    for i, k in _kernel_arguments(spec, callees, plans):
        params.append(_symbol_name(spec.inputs[i].symbols[0 if k is None else k]))
    lines = []
    for step in plan.steps:
        if step[0] == "assign":
            lines.append(f"{step[1]} = {printer.doprint(step[2])}")
            continue
        _, var, call, args, targets = step
        passed = []
        for ci, k in _kernel_arguments(callees[call.function], callees, plans):
            arg = args[ci]
            if isinstance(arg, str):  # the caller's own input, passed through by name
                own = spec.inputs[[inp.name for inp in spec.inputs].index(arg)]
                passed.append(_symbol_name(own.symbols[0 if k is None else k]))
            else:
                passed.append(printer.doprint(arg[0 if k is None else k]))
        lines.append(f"{var} = tuple(_k_{call.function}({', '.join(['xp', *passed])}))")
        lines += [f"{sym} = {var}[{position}]" for sym, position, _ in targets]
    lines += [f"yield {printer.doprint(e)}" for e in plan.outputs] or ["yield from ()"]
    doc = (f'    """The structurally non-zero output entries of ``{spec.name}``, row-major, one at a '
           'time, on ``xp``: numpy or math."""')
    return "\n".join([f"def _k_{spec.name}({', '.join(params)}):", doc, *["    " + ln for ln in lines]]) + "\n"


def numpy_function(spec: FunctionSpec, callees: Mapping[str, FunctionSpec] | None = None,
                   plans: dict | None = None) -> str:
    """Source of a NumPy function broadcasting over leading batch axes of every input.

    The function's arithmetic is one kernel, ``_k_<name>(xp, ...)``, run on ``math`` for one
    unbatched call and on ``numpy`` otherwise (see :data:`NUMPY_RUNTIME`). ``callees`` maps the
    names of the functions that ``spec``'s stages call to their specs (their kernels are called
    directly, with no intermediate arrays); ``plans`` caches what each function computes
    (:func:`numpy_module` shares one cache among a module's functions). The kernel computes
    only the structurally non-zero entries; the function places them.
    """
    callees = dict(callees or {})
    plans = {} if plans is None else plans
    callees.setdefault(spec.name, spec)
    args = ", ".join(i.name for i in spec.inputs)
    doc = [f'    """{spec.summary}', "", "    Parameters", "    ----------"]
    for i in spec.inputs:
        shape = "(...)" if i.shape == () else f"(..., {', '.join(map(str, i.shape))})"
        doc += [f"    {i.name} : array_like, shape {shape}", f"        {i.doc}"]
    doc += ["", "    Returns", "    -------"]
    for o in spec.outputs:
        dims = "".join(f", {d}" for d in _shape_text(o.expr))
        doc += [f"    {o.name} : ndarray, shape (...{dims})", f"        {o.doc}"]
    if spec.notes:
        doc += ["", "    Notes", "    -----", *[f"    {ln}" if ln else "" for ln in spec.notes.splitlines()]]
    doc.append('    """')
    plan = _plan(spec, callees, plans)
    body = []
    for i in spec.inputs:
        body.append(f"{i.name} = _as_array({i.name}, {i.name!r}, {i.shape!r})")
    batch = ", ".join(f"{i.name}.shape[:{len(i.shape) and -len(i.shape) or None}]" if i.shape else f"{i.name}.shape"
                      for i in spec.inputs)
    comma = "," if len(spec.inputs) == 1 else ""  # a one-argument call still passes a tuple
    body.append(f"_batch = numpy.broadcast_shapes({batch}{comma})")
    groups: dict[int, list] = {}
    for i, k in _kernel_arguments(spec, callees, plans):
        groups.setdefault(i, []).append(k)
    pairs = []
    for i, ks in groups.items():
        index = "None" if ks == [None] else "(" + ", ".join(map(str, ks)) + ("," if len(ks) == 1 else "") + ")"
        pairs.append(f"({spec.inputs[i].name}, {index})")
    body.append(f"_e = _evaluate(_k_{spec.name}, _batch, ({', '.join(pairs)}{',' if len(pairs) == 1 else ''}))")
    # Unbatched: each output filled by one fancy assignment from the tuple of entries (an
    # element-wise store costs more than the arithmetic). Batched: entry by entry, as computed.
    body.append("if type(_e) is tuple:")
    start = 0
    for o in spec.outputs:
        dims = _shape_text(o.expr)
        size = 1
        for d in dims:
            size *= d
        flat = [i * (dims[1] if len(dims) == 2 else 1) + j for name, i, j in plan.entries if name == o.name]
        stop = start + len(flat)
        if flat:
            body += [f"    _out_{o.name} = numpy.zeros({size})",
                     f"    _out_{o.name}[[{', '.join(map(str, flat))}]] = _e[{start}:{stop}]",
                     f"    _out_{o.name} = _out_{o.name}.reshape({dims!r})"]
        else:
            body.append(f"    _out_{o.name} = numpy.zeros({dims!r})")
        start = stop
    body.append("else:")
    for o in spec.outputs:
        dims = _shape_text(o.expr)
        body.append(f"    _out_{o.name} = numpy.zeros(_batch + {dims!r})")
    for name, i, j in plan.entries:
        dims = _shape_text(next(o.expr for o in spec.outputs if o.name == name))
        idx = {0: "...", 1: f"..., {i}", 2: f"..., {i}, {j}"}[len(dims)]
        body.append(f"    _out_{name}[{idx}] = next(_e)")
    rets = ", ".join(f"_out_{o.name}" for o in spec.outputs)
    body.append(f"return {rets}")
    wrapper = "\n".join([f"def {spec.name}({args}):", *doc, *["    " + ln for ln in body]]) + "\n"
    return _kernel_text(spec, callees, plans) + "\n\n" + wrapper


def _casadi_derivative(spec: FunctionSpec) -> str:
    """A builder whose outputs are CasADi's Jacobians of another generated function."""
    function, wrt = spec.derivative  # type: ignore[misc]
    if len(wrt) != len(spec.outputs):
        raise CodegenError(f"{spec.name}: {len(spec.outputs)} outputs but {len(wrt)} derivative targets")
    body = []
    for i in spec.inputs:
        n = 1 if i.shape == () else i.shape[0]
        body.append(f"_in_{i.name} = casadi.SX.sym({i.name!r}, {n})")
    ins = ", ".join(f"_in_{i.name}" for i in spec.inputs)
    body.append(f"_f = _build_{function}()({ins})")
    body.append("_f = _f[0] if isinstance(_f, (list, tuple)) else _f")
    for o, names in zip(spec.outputs, wrt):
        body.append(f"_out_{o.name} = casadi.jacobian(_f, casadi.vertcat({', '.join(f'_in_{n}' for n in names)}))")
    outs = ", ".join(f"_out_{o.name}" for o in spec.outputs)
    in_names = ", ".join(repr(i.name) for i in spec.inputs)
    out_names = ", ".join(repr(o.name) for o in spec.outputs)
    body.append(f"return casadi.Function({spec.name!r}, [{ins}], [{outs}], [{in_names}], [{out_names}], "
                f"{CASADI_OPTIONS!r})")
    sig = ", ".join(i.name for i in spec.inputs)
    doc = (f'    """``{spec.name}({sig}) -> ({", ".join(o.name for o in spec.outputs)})``: {spec.summary} '
           f'By CasADi\'s algorithmic differentiation of ``{function}``."""')
    return "\n".join(["@functools.cache", f"def _build_{spec.name}():", doc, *["    " + ln for ln in body]]) + "\n"


def _casadi_steps(plan: _Plan, printer) -> list[str]:
    """The plan's steps on CasADi symbols; a call inlines the callee's SX graph."""
    lines = []
    for step in plan.steps:
        if step[0] == "assign":
            lines.append(f"{step[1]} = {printer.doprint(step[2])}")
            continue
        _, var, call, args, targets = step
        parts = [f"_in_{a}" if isinstance(a, str) else f"casadi.vertcat({', '.join(map(printer.doprint, a))})"
                 for a in args]
        lines.append(f"{var} = _build_{call.function}()({', '.join(parts)})")
        lines += [f"{sym} = {var}[{', '.join(map(str, idx))}]" for sym, _, idx in targets]
    return lines


def casadi_function(spec: FunctionSpec, callees: Mapping[str, FunctionSpec] | None = None,
                    plans: dict | None = None) -> str:
    """Source of a builder returning a ``casadi.Function`` with named inputs and outputs.

    ``callees`` and ``plans`` as for :func:`numpy_function`: the structurally zero entries are
    constant zeros of the dense output, never computed.
    """
    if spec.derivative is not None:
        return _casadi_derivative(spec)
    callees = dict(callees or {})
    callees.setdefault(spec.name, spec)
    plan = _plan(spec, callees, plans)
    printer = _CasadiPrinter()
    body = []
    for i in spec.inputs:
        n = 1 if i.shape == () else i.shape[0]
        body.append(f"_in_{i.name} = casadi.SX.sym({i.name!r}, {n})")
    body += _unpack_lines(spec, "_in_{name}[{k}]", plan.used)
    for i in spec.inputs:
        if i.shape == ():
            body.append(f"{_symbol_name(i.symbols[0])} = _in_{i.name}[0]")
    body += _casadi_steps(plan, printer)
    for o in spec.outputs:
        M = _as_matrix(o.expr)
        body.append(f"_out_{o.name} = casadi.SX.zeros({M.rows}, {M.cols})")
    for (name, i, j), e in zip(plan.entries, plan.outputs):
        body.append(f"_out_{name}[{i}, {j}] = {printer.doprint(e)}")
    ins = ", ".join(f"_in_{i.name}" for i in spec.inputs)
    outs = ", ".join(f"_out_{o.name}" for o in spec.outputs)
    in_names = ", ".join(repr(i.name) for i in spec.inputs)
    out_names = ", ".join(repr(o.name) for o in spec.outputs)
    body.append(f"return casadi.Function({spec.name!r}, [{ins}], [{outs}], [{in_names}], [{out_names}], "
                f"{CASADI_OPTIONS!r})")
    sig = ", ".join(i.name for i in spec.inputs)
    doc = f'    """``{spec.name}({sig}) -> ({", ".join(o.name for o in spec.outputs)})``: {spec.summary}"""'
    return "\n".join(["@functools.cache", f"def _build_{spec.name}():", doc, *["    " + ln for ln in body]]) + "\n"


def numpy_module(header: str, parameters: str, specs: list[FunctionSpec], exports: tuple[str, ...],
                 plans: dict | None = None) -> str:
    """Text of a generated NumPy module: ``header`` (its docstring), the ``parameters`` block,
    the runtime helpers and one function per spec; ``__all__`` is ``exports`` and the functions.
    ``plans`` (filled here when given) lets :func:`casadi_module` reuse what is planned here."""
    by_name = {spec.name: spec for spec in specs}
    plans = {} if plans is None else plans
    parts = [header, "import math\n\nimport numpy\n\n", parameters, NUMPY_RUNTIME]
    parts += ["\n\n" + numpy_function(spec, by_name, plans) for spec in specs]
    names = [*exports, *(spec.name for spec in specs)]
    parts.append("\n\n__all__ = [" + ", ".join(f'"{n}"' if n in exports else repr(n) for n in names) + "]\n")
    return "".join(parts)


def casadi_module(header: str, parameters: str, specs: list[FunctionSpec], exports: tuple[str, ...],
                  plans: dict | None = None) -> str:
    """Text of a generated CasADi module: a cached builder per spec, ``functions()`` (all of
    them by name) and ``function(name)``; ``__all__`` is ``exports`` and those two. ``plans``
    as for :func:`numpy_module` (the same cache for the same specs)."""
    by_name = {spec.name: spec for spec in specs}
    plans = {} if plans is None else plans
    parts = [header, "import functools\nimport math\n\nimport casadi\n\n", parameters]
    parts += ["\n\n" + casadi_function(spec, by_name, plans) for spec in specs]
    parts.append(
        "\n\n@functools.cache\ndef functions():\n"
        '    """All CasADi functions by name (built once per process: they are immutable)."""\n'
        "    return {\n" + "".join(f"        {spec.name!r}: _build_{spec.name}(),\n" for spec in specs) + "    }\n")
    parts.append(
        "\n\ndef function(name):\n"
        '    """One CasADi function by name; see ``functions()`` for the list."""\n'
        "    table = functions()\n"
        "    if name not in table:\n"
        "        raise KeyError(f\"no generated CasADi function {name!r}; available: {', '.join(table)}\")\n"
        "    return table[name]\n")
    parts.append("\n\n__all__ = [" + ", ".join(f'"{n}"' for n in (*exports, "functions", "function")) + "]\n")
    return "".join(parts)
