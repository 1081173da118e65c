"""Code generators: SymPy expressions to NumPy and CasADi source text.

Text generation is pure: every function here returns strings; writing files is the job of
:mod:`derive.generate`. What a function computes is planned once for both targets by
:func:`derive.plan.plan_function` (structural zeros dropped, pass-through callees inlined,
common subexpressions shared over the whole function): the NumPy kernel yields only the
structurally non-zero entries and its wrapper places them, the CasADi function leaves them
constant zeros, and the CasADi functions also run CasADi's own elimination
(:data:`CASADI_OPTIONS`). The specs themselves (:class:`Input`, :class:`Output`,
:class:`Call`, :class:`FunctionSpec`) live in :mod:`derive.specs`.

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

from typing import Mapping

import sympy as sp
from sympy.core.function import Application
from sympy.printing.pycode import PythonCodePrinter

from .plan import Plan, as_matrix, plan_function, symbol_name
from .specs import Call, CodegenError, FunctionSpec, Input, Output

__all__ = ["Input", "Output", "Call", "FunctionSpec", "CodegenError", "FUNCTION_TABLE", "NUMPY_RUNTIME",
           "CASADI_OPTIONS", "numpy_function", "casadi_function", "numpy_module", "casadi_module"]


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


def _unpack_lines(spec: FunctionSpec, index: str, used: frozenset) -> list[str]:
    lines = []
    for inp in spec.inputs:
        if inp.shape == ():
            if str(inp.symbols[0]) != inp.name:
                lines.append(f"{symbol_name(inp.symbols[0])} = {inp.name}")
            continue
        for k, sym in enumerate(inp.symbols):
            if str(sym) in used:
                idx = index.format(name=inp.name, k=k)
                lines.append(f"{symbol_name(sym)} = {idx}")
    return lines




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
    plan = plan_function(spec, callees, plans)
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
    plan = plan_function(spec, callees, plans)
    printer = _KernelPrinter()
    params = ["xp"]
    for i, k in _kernel_arguments(spec, callees, plans):
        params.append(symbol_name(spec.inputs[i].symbols[0 if k is None else k]))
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
                passed.append(symbol_name(own.symbols[0 if k is None else k]))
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
    plan = plan_function(spec, callees, plans)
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


def _casadi_steps(plan: Plan, printer) -> list[str]:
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
    plan = plan_function(spec, callees, plans)
    printer = _CasadiPrinter()
    body = []
    for i in spec.inputs:
        n = 1 if i.shape == () else i.shape[0]
        body.append(f"_in_{i.name} = casadi.SX.sym({i.name!r}, {n})")
    body += _unpack_lines(spec, "_in_{name}[{k}]", plan.used)
    for i in spec.inputs:
        if i.shape == ():
            body.append(f"{symbol_name(i.symbols[0])} = _in_{i.name}[0]")
    body += _casadi_steps(plan, printer)
    for o in spec.outputs:
        M = as_matrix(o.expr)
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
