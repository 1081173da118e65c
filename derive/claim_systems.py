"""What a claim is checked against: a topology's or a machine's derived quantities and names.

:func:`claim_system` derives the system once (a bearing topology through
:func:`mancal.derive.topology.derive_topology`, a machine through
:func:`mancal.derive.machine.derive_machine`) and gives the names a formula may use, the exact
parameter values, the variables of first-order claims and each quantity by name and index.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import sympy as sp

from mancal.errors import ArgumentError, ParameterError
from mancal.model.machine import Machine
from mancal.model.topology import Topology

from . import machine as dmach
from . import topology as dtop
from .claims_file import MACHINE_QUANTITIES
from .codegen import Call
from .exact import exact_rational

__all__ = ["ClaimSystem", "claim_system", "inlined"]


@dataclass(frozen=True)
class ClaimSystem:
    """What a claim can be checked against: quantities and the names of their symbols.

    ``quantity(name, idx, key, source)`` gives a quantity's entry (``idx`` the claim's index
    tokens; ``key`` and ``source`` for messages) or raises :class:`~mancal.errors.ParameterError`.
    """

    source: str
    names: dict[str, sp.Symbol]                  # every name a formula may use -> symbol
    values: dict[sp.Symbol, sp.Expr]             # the system's exact parameter values
    variables: tuple[sp.Symbol, ...]             # x, y, inputs (first-order claims)
    scales: dict[sp.Symbol, sp.Expr]             # sample-point scale of each variable
    quantity: Callable[[str, tuple[str, ...], str, str], sp.Expr]
    display: dict[sp.Symbol, sp.Symbol] = field(default_factory=dict)   # symbol -> one named as in formulas
    lower: set[sp.Symbol] = field(default_factory=set)    # parameters >= 1 (and their values >= 1)


def _topology_system(topology: Topology) -> ClaimSystem:
    """A bearing topology's model: its long parameter names, ``x``, ``y``, its inputs and quantities."""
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
    values = {by_name[k]: exact_rational(v) for k, v in raw.items()}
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
        if name in MACHINE_QUANTITIES:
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
    return ClaimSystem(topology.source, names, values, (dtop.x, dtop.y, *model.inputs), scales, quantity, display,
                   lower)


def inlined(specs: Mapping[str, Any], name: str) -> sp.Matrix:
    """A generated function's first output with its stages put back, in its inputs' symbols only.

    The generated code stages intermediates: symbols defined by earlier expressions, or bound
    to entries of another generated function's output (a :class:`~mancal.derive.codegen.Call`,
    e.g. ``A`` calling each bearing's ``stiffness_<b>``). Latest stage first, each symbol is
    replaced by its definition; a call is replaced by the callee's own inlined output with the
    callee's inputs set to the call's arguments.
    """
    spec = specs[name]
    expr = sp.Matrix(spec.outputs[0].expr)
    for stage in reversed(spec.stages):
        subs: dict[sp.Symbol, sp.Expr] = {}
        for item in stage:
            if isinstance(item, Call):
                callee = specs[item.function]
                value = inlined(specs, item.function)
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


def _machine_system(machine: Machine) -> ClaimSystem:
    """A machine's averaged model: entries of ``A`` and ``B`` in its package parameters."""
    model = dmach.derive_machine(machine)
    specs = {s.name: s for s in model.specs}
    mats = {k: inlined(specs, k) for k in MACHINE_QUANTITIES}
    names = {p.symbol.name: p.symbol for p in model.parameters}
    values = {p.symbol: exact_rational(p.value) for p in model.parameters}
    n, m = mats["B"].shape

    def quantity(name: str, idx: tuple[str, ...], key: str, source: str) -> sp.Expr:
        if name not in MACHINE_QUANTITIES:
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
    return ClaimSystem(machine.source, names, values, (), {}, quantity, {}, lower)


def claim_system(system: Any) -> ClaimSystem:
    """The system a claims file is checked against, derived from a topology or a machine.

    Raises
    ------
    ArgumentError
        ``system`` is neither a :class:`~mancal.model.topology.Topology` nor a
        :class:`~mancal.model.machine.Machine`.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> sysm = claim_system(load_topology("eight_pole"))
    >>> sorted(sysm.names)[:4], sysm.quantity("stiffness", ("x", "y"), "claims[0].quantity", "f.toml")
    (['bias_current', 'fringing_factor', 'gap', 'leakage_factor'], 0)
    """
    if isinstance(system, Topology):
        return _topology_system(system)
    if isinstance(system, Machine):
        return _machine_system(system)
    raise ArgumentError(f"system must be a Topology or a Machine (mancal.model.topology.load_topology, "
                        f"mancal.model.machine.load_machine), got {type(system).__name__}")

