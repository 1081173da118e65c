"""The description of one generated function: its inputs, staged intermediates and outputs.

:mod:`derive.plan` plans what such a function computes and :mod:`derive.codegen` prints it;
:mod:`derive.generate` and :mod:`derive.machine` build the descriptions from the derivations.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x", real=True)
>>> spec = FunctionSpec("f", "demo", (Input("x", (x,), (), "x"),), (Output("f", x**2, "f"),))
>>> [i.name for i in spec.inputs], spec.outputs[0].expr
(['x'], x**2)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from mancal.errors import ArgumentError

__all__ = ["Input", "Output", "Call", "FunctionSpec", "CodegenError"]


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
