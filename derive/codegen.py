"""Code generators: SymPy expressions to NumPy and CasADi source text.

Text generation is pure: every function here returns strings; writing files is the job of
:mod:`derive.generate`. Common subexpressions are eliminated per function (and per stage of
intermediates) with :func:`sympy.cse`, and zero outputs are not emitted.

Functions are printed only through :data:`FUNCTION_TABLE`, one counterpart per target (NumPy,
``math`` for the scalar fast path, CasADi); anything else is refused with a
:class:`CodegenError` that names it.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x", real=True)
>>> spec = FunctionSpec("f", "demo", (Input("x", (x,), (), "x"),), (Output("f", sp.asin(x), "f"),))
>>> "casadi.asin(x)" in casadi_function(spec), "numpy.arcsin(x)" in numpy_function(spec)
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

import sympy as sp
from sympy.printing.numpy import NumPyPrinter
from sympy.core.function import Application
from sympy.printing.pycode import PythonCodePrinter

from mancal.errors import ArgumentError

__all__ = ["Input", "Output", "Call", "FunctionSpec", "CodegenError", "FUNCTION_TABLE", "numpy_function",
           "casadi_function"]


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


class CodegenError(ArgumentError):
    """An expression holds something a target printer has no counterpart for.

    The message names the SymPy function (or construct) and the printer's table.
    """


#: SymPy function -> its counterpart in each target, (NumPy, math, CasADi). The three agree
#: on real arguments, so the NumPy array path, the scalar fast path and the CasADi functions
#: compute the same thing. A function absent here is refused by every printer, by name:
#: ``Max``/``Min`` (NaN handling differs between ``numpy.maximum``, ``max`` and
#: ``casadi.fmax``), ``sign`` (``math`` has none), ``Piecewise`` (``casadi.if_else``
#: evaluates both branches) and anything else are not silently printed as Python calls.
FUNCTION_TABLE: dict[type, tuple[str, str, str]] = {
    sp.sin: ("numpy.sin", "math.sin", "casadi.sin"),
    sp.cos: ("numpy.cos", "math.cos", "casadi.cos"),
    sp.tan: ("numpy.tan", "math.tan", "casadi.tan"),
    sp.asin: ("numpy.arcsin", "math.asin", "casadi.asin"),
    sp.acos: ("numpy.arccos", "math.acos", "casadi.acos"),
    sp.atan: ("numpy.arctan", "math.atan", "casadi.atan"),
    sp.atan2: ("numpy.arctan2", "math.atan2", "casadi.atan2"),
    sp.sinh: ("numpy.sinh", "math.sinh", "casadi.sinh"),
    sp.cosh: ("numpy.cosh", "math.cosh", "casadi.cosh"),
    sp.tanh: ("numpy.tanh", "math.tanh", "casadi.tanh"),
    sp.exp: ("numpy.exp", "math.exp", "casadi.exp"),
    sp.log: ("numpy.log", "math.log", "casadi.log"),
    sp.Abs: ("numpy.abs", "abs", "casadi.fabs"),
}
_TARGETS = ("NumPy", "math", "CasADi")


class _TablePrinter:
    """Mixin: functions only through :data:`FUNCTION_TABLE`; everything that is not plain
    real arithmetic (symbols, real numbers, ``+``, ``*``, ``**``, ``pi``, ``E``) is refused.

    The check sits in ``_print`` itself, before SymPy's own dispatch, because the base
    printers know ``asin``, ``Max``, ``Piecewise``, ``sign`` ... and would print them as
    Python or ``math`` calls that are wrong (or fail late) in the target.
    """

    _target: int  # index into the FUNCTION_TABLE tuples

    def _print(self, expr, **kwargs):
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


# What the printers' own methods may print: real arithmetic on symbols and constants.
_PLAIN = (sp.Symbol, sp.Number, sp.NumberSymbol, sp.Add, sp.Mul, sp.Pow)


class _NumPyPrinter(_TablePrinter, NumPyPrinter):
    _target = 0

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})


class _MathPrinter(_TablePrinter, PythonCodePrinter):
    """Plain Python floats and the math module: the fast path for one unbatched call."""

    _target = 1

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})


class _CasadiPrinter(_TablePrinter, PythonCodePrinter):
    _target = 2

    def _print_Pow(self, expr, rational=False):
        if expr.exp == sp.Rational(1, 2):
            return f"casadi.sqrt({self._print(expr.base)})"
        if expr.exp == -sp.Rational(1, 2):
            return f"(1/casadi.sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)

    def _print_Pi(self, expr):
        return "math.pi"


def _symbol_name(sym: sp.Symbol) -> str:
    name = str(sym)
    return name if name.isidentifier() else "_" + "".join(c if c.isalnum() else "_" for c in name)


@dataclass(frozen=True)
class _Plan:
    """The result of CSE for one function, ready to be printed by any printer.

    ``steps`` are ``("assign", name, expr)`` or ``("call", var, Call, args)`` with ``args``
    already renamed; ``outputs`` are the non-zero output entries after CSE.
    """

    steps: tuple
    entries: tuple
    outputs: tuple


def _plan(spec: FunctionSpec) -> _Plan:
    """Common subexpressions of the stages (stage by stage) and of the outputs."""
    steps: list = []
    rename: dict = {}
    for k, stage in enumerate(spec.stages):
        plain = [item for item in stage if not isinstance(item, Call)]
        calls = [item for item in stage if isinstance(item, Call)]
        if plain:
            exprs = [e.xreplace(rename) for _, e in plain]
            reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(f"_s{k}_"))
            steps += [("assign", str(sym), e) for sym, e in reps]
            steps += [("assign", _symbol_name(sym), e) for (sym, _), e in zip(plain, reduced)]
        for c, call in enumerate(calls):
            args = tuple(a if isinstance(a, str) else tuple(sp.sympify(e).xreplace(rename) for e in a)
                         for a in call.args)
            steps.append(("call", f"_c{k}_{c}", call, args))
        rename.update({sym: sp.Symbol(_symbol_name(sym)) for item in stage
                       for sym in ([item[0]] if not isinstance(item, Call) else [t for t, _ in item.targets])})
    entries = _entries(spec)
    exprs = [e.xreplace(rename) for *_, e in entries]
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_o"))
    steps += [("assign", str(sym), e) for sym, e in reps]
    return _Plan(tuple(steps), tuple(entries), tuple(reduced))


def _plan_lines(plan: _Plan, printer, call_text) -> list[str]:
    lines = []
    for step in plan.steps:
        if step[0] == "assign":
            lines.append(f"{step[1]} = {printer.doprint(step[2])}")
        else:
            _, var, call, args = step
            printed = [a if isinstance(a, str) else tuple(printer.doprint(e) for e in a) for a in args]
            lines.append(f"{var} = {call_text(call.function, printed)}")
            for sym, idx in call.targets:
                lines.append(f"{_symbol_name(sym)} = {call_text.index(var, idx)}")
    return lines


class _NumpyCalls:
    def __call__(self, function, args):
        parts = [a if isinstance(a, str) else
                 f"numpy.stack(numpy.broadcast_arrays({', '.join(a)}), axis=-1)" for a in args]
        return f"{function}({', '.join(parts)})"

    @staticmethod
    def index(var, idx):
        return f"{var}[..., {', '.join(map(str, idx))}]"


class _ScalarCalls:
    def __call__(self, function, args):
        parts = [a if isinstance(a, str) else f"[{', '.join(a)}]" for a in args]
        return f"{function}({', '.join(parts)})"

    @staticmethod
    def index(var, idx):
        return f"float({var}[{', '.join(map(str, idx))}])"


class _CasadiCalls:
    def __call__(self, function, args):
        parts = [f"_in_{a}" if isinstance(a, str) else f"casadi.vertcat({', '.join(a)})" for a in args]
        return f"_build_{function}()({', '.join(parts)})"

    @staticmethod
    def index(var, idx):
        return f"{var}[{', '.join(map(str, idx))}]"


def _unpack_lines(spec: FunctionSpec, index: str) -> list[str]:
    lines = []
    used = set()
    for st in spec.stages:
        for item in st:
            used |= {str(s) for s in (item.free_symbols() if isinstance(item, Call)
                                      else sp.sympify(item[1]).free_symbols)}
    for o in spec.outputs:
        used |= {str(s) for s in sp.sympify(o.expr).free_symbols}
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


def _entries(spec: FunctionSpec) -> list[tuple[str, int, int, sp.Expr]]:
    out = []
    for o in spec.outputs:
        M = _as_matrix(o.expr)
        for i in range(M.rows):
            for j in range(M.cols):
                if M[i, j] != 0:
                    out.append((o.name, i, j, M[i, j]))
    return out


def _shape_text(expr) -> tuple[int, ...]:
    if not isinstance(expr, sp.MatrixBase):
        return ()
    return (expr.rows,) if expr.cols == 1 else (expr.rows, expr.cols)


def numpy_function(spec: FunctionSpec) -> str:
    """Source of a NumPy function broadcasting over leading batch axes of every input."""
    printer = _NumPyPrinter()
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
    plan = _plan(spec)
    body = []
    for i in spec.inputs:
        body.append(f"{i.name} = _as_array({i.name}, {i.name!r}, {i.shape!r})")
    batch = ", ".join(f"{i.name}.shape[:{len(i.shape) and -len(i.shape) or None}]" if i.shape else f"{i.name}.shape"
                      for i in spec.inputs)
    comma = "," if len(spec.inputs) == 1 else ""  # a one-argument call still passes a tuple
    body.append(f"_batch = numpy.broadcast_shapes({batch}{comma})")
    # One unbatched call: Python floats and the math module are an order of magnitude faster
    # than 0-d NumPy arithmetic. Where Python raises and NumPy returns inf/nan -- a division
    # by zero (a closed gap), an overflow (a parameter of 1e300: OverflowError, an
    # ArithmeticError), a math domain error (ValueError) -- the call falls through to the
    # array path, so the result is NumPy's and the caller's validation can report it.
    scalar = ["if _batch == ():", "    try:"]
    for i in spec.inputs:
        if i.shape == ():
            scalar.append(f"        {_symbol_name(i.symbols[0])} = float({i.name})")
        else:
            scalar.append(f"        _{i.name} = {i.name}.tolist()")
    scalar += ["        " + ln for ln in _unpack_lines(spec, "_{name}[{k}]")]
    scalar += ["        " + ln for ln in _plan_lines(plan, _MathPrinter(), _ScalarCalls())]
    for o in spec.outputs:
        dims = _shape_text(o.expr)
        scalar.append(f"        _out_{o.name} = numpy.zeros({dims!r})")
    for (name, i, j, _), e in zip(plan.entries, plan.outputs):
        dims = _shape_text(next(o.expr for o in spec.outputs if o.name == name))
        idx = {0: "()", 1: f"{i}", 2: f"{i}, {j}"}[len(dims)]
        scalar.append(f"        _out_{name}[{idx}] = {_MathPrinter().doprint(e)}")
    scalar.append(f"        return {', '.join(f'_out_{o.name}' for o in spec.outputs)}")
    scalar += ["    except (ArithmeticError, ValueError):", "        pass"]
    body += scalar
    body += _unpack_lines(spec, "{name}[..., {k}]")
    body += _plan_lines(plan, printer, _NumpyCalls())
    for o in spec.outputs:
        dims = _shape_text(o.expr)
        body.append(f"_out_{o.name} = numpy.zeros(_batch + {dims!r})")
    for (name, i, j, _), e in zip(plan.entries, plan.outputs):
        dims = _shape_text(next(o.expr for o in spec.outputs if o.name == name))
        idx = {0: "...", 1: f"..., {i}", 2: f"..., {i}, {j}"}[len(dims)]
        body.append(f"_out_{name}[{idx}] = {printer.doprint(e)}")
    rets = ", ".join(f"_out_{o.name}" for o in spec.outputs)
    body.append(f"return {rets}")
    return "\n".join([f"def {spec.name}({args}):", *doc, *["    " + ln for ln in body]]) + "\n"


def casadi_function(spec: FunctionSpec) -> str:
    """Source of a builder returning a ``casadi.Function`` with named inputs and outputs."""
    printer = _CasadiPrinter()
    body = []
    for i in spec.inputs:
        n = 1 if i.shape == () else i.shape[0]
        body.append(f"_in_{i.name} = casadi.SX.sym({i.name!r}, {n})")
    body += _unpack_lines(spec, "_in_{name}[{k}]")
    for i in spec.inputs:
        if i.shape == ():
            body.append(f"{_symbol_name(i.symbols[0])} = _in_{i.name}[0]")
    plan = _plan(spec)
    body += _plan_lines(plan, printer, _CasadiCalls())
    for o in spec.outputs:
        M = _as_matrix(o.expr)
        body.append(f"_out_{o.name} = casadi.SX.zeros({M.rows}, {M.cols})")
    for (name, i, j, _), e in zip(plan.entries, plan.outputs):
        body.append(f"_out_{name}[{i}, {j}] = {printer.doprint(e)}")
    ins = ", ".join(f"_in_{i.name}" for i in spec.inputs)
    outs = ", ".join(f"_out_{o.name}" for o in spec.outputs)
    in_names = ", ".join(repr(i.name) for i in spec.inputs)
    out_names = ", ".join(repr(o.name) for o in spec.outputs)
    body.append(f"return casadi.Function({spec.name!r}, [{ins}], [{outs}], [{in_names}], [{out_names}])")
    sig = ", ".join(i.name for i in spec.inputs)
    doc = f'    """``{spec.name}({sig}) -> ({", ".join(o.name for o in spec.outputs)})``: {spec.summary}"""'
    return "\n".join(["@functools.cache", f"def _build_{spec.name}():", doc, *["    " + ln for ln in body]]) + "\n"
