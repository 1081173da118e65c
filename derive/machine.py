"""A machine's model from first principles: its bearings' networks on the generalized rigid rotor.

From a :class:`~mancal.model.machine.Machine` this module builds every function of a model
package (the contract of :mod:`mancal.model.package`, described in ``docs/reference/bearings.rst``,
"Model packages") as :class:`~mancal.derive.codegen.FunctionSpec` objects:

- per bearing, each phase's network from :func:`mancal.derive.topology.derive_topology` (pole
  fluxes, reluctances, the linearisation at the centre and bias, inductances, flux densities),
  its symbols renamed to the bearing's parameters;
- the force of a network at rotor displacement ``q`` and coil currents ``i``, by the virtual-work
  identity of a linear reluctance network, ``f = -1/2 sum_k Phi_k^2 dR_k/dq`` (equal to the
  gradient of the co-energy at constant currents, which ``derive_topology`` also gives; the tests
  compare them), staged so that the generated code stays small, and its exact Jacobian;
- the excitation: DC coils carry ``bias + C u``; through the magnetizing circuit (SPEC 2.1) each
  phase's magnetizing currents are ``alpha (bias + C u) wave(w t + beta)`` with ``wave`` = sin or
  cos. A linear network's force is a quadratic form in its currents, so a phase's linearisation
  scales by ``alpha^2 wave^2``, whose period mean is ``alpha^2 / 2``: the averaged model
  (``A``, ``B``) uses the means, ``B_t`` and ``rhs`` the instantaneous values;
- the rotor (:mod:`mancal.derive.rigid_rotor`) in sensor coordinates, state ``[z_S; z_S']``.

Several phases of one bearing are separately solved networks whose forces add (the thesis's
treatment of its two phases, SPEC 2.3).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from mancal.errors import ParameterError
from mancal.model.machine import BearingSpec, Machine, Phase

from . import codegen as cg
from . import topology as dtop
from .rigid_rotor import axis_map, point_mass, rigid_body, sensor_map

__all__ = ["Parameter", "BearingModel", "MachineModel", "derive_machine", "t_sym"]

t_sym = sp.Symbol("t", real=True)

#: Topology parameter names of :func:`mancal.derive.topology.parameter_values` -> package names.
_RENAME = {"h": "gap", "A": "pole_area", "N": "turns_per_pole", "I_bias": "bias_current",
           "k_fringe": "fringing_factor", "k_leak": "leakage_factor", "P_leak": "leakage_permeance",
           "R_yoke": "yoke_reluctance"}
_UNITS = {"h": "m", "mu0": "H/m", "A": "m^2", "N": "1", "I_bias": "A", "k_fringe": "1",
          "k_leak": "1", "R_fe": "1/H", "P_leak": "H", "R_yoke": "1/H"}


@dataclass(frozen=True)
class Parameter:
    """One entry of the packed parameter vector: package name, symbol, SI value, unit."""

    name: str
    symbol: sp.Symbol
    value: float
    unit: str


@dataclass
class _PhaseNet:
    """One phase's network with the bearing's symbols."""

    phase: Phase
    currents: tuple[sp.Symbol, ...]
    law: tuple[sp.Expr, ...]           # coil currents in the bearing's inputs
    fluxes: tuple[sp.Expr, ...]        # in q, currents, parameters
    mmfs: tuple[sp.Expr, ...]
    reluctances: tuple[sp.Expr, ...]
    areas: tuple[sp.Expr, ...]
    stiffness: sp.Matrix               # DC figures at bias
    gain: sp.Matrix                    # (2, m_b), columns in the bearing's inputs
    bias_force: sp.Matrix
    inductance: sp.Matrix
    flux_density: tuple[sp.Expr, ...]
    coil_params: tuple[str, ...]       # package name of each coil's bias parameter
    gap_param: str                     # package name of the gap parameter
    virtual_work: bool                 # star network: re-solved in stages here
    fig_stages: dict[str, list] = field(default_factory=dict)   # stages of staged figures


@dataclass
class BearingModel:
    """A bearing of the machine: its phases' networks, inputs and figures (symbolic).

    ``q`` are the displacement symbols at the bearing, ``inputs`` the bearing's input symbols,
    ``input_index`` their positions in the machine's input vector.
    """

    spec: BearingSpec
    ident: str
    prefix: str
    position: sp.Expr
    q: tuple[sp.Symbol, sp.Symbol]
    inputs: tuple[sp.Symbol, ...]
    input_index: tuple[int, ...]
    nets: list[_PhaseNet]

    @property
    def currents(self) -> tuple[sp.Symbol, ...]:
        return tuple(c for n in self.nets for c in n.currents)


@dataclass
class MachineModel:
    """Everything the package writer needs: parameters, names, function specs, bearing info."""

    machine: Machine
    parameters: list[Parameter]
    states: list[tuple[str, str]]
    inputs: list[tuple[str, str]]
    time_periodic: bool
    specs: list[cg.FunctionSpec]
    bearings: list[dict[str, Any]]
    extra: dict[str, Any] = field(default_factory=dict)


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() or c == "_" else "_" for c in name)


class _Params:
    """The packed parameter vector as it is built: names unique, symbols identifiers."""

    def __init__(self, source: str) -> None:
        self.items: list[Parameter] = []
        self.source = source
        self._idents: dict[str, str] = {}

    def add(self, name: str, value: float, unit: str, **assumptions: bool) -> sp.Symbol:
        ident = _ident(name)
        if ident in self._idents:
            raise ParameterError(f"{self.source}: parameters {self._idents[ident]!r} and {name!r} "
                                 "would share the identifier {ident!r}; rename a bearing, sensor or support")
        self._idents[ident] = name
        sym = sp.Symbol(ident, **(assumptions or {"real": True}))
        self.items.append(Parameter(name, sym, float(value), unit))
        return sym


def _topology_unit(name: str) -> str:
    base = name.rsplit("_", 1)[0] if name[-1].isdigit() and "_" in name else name
    return _UNITS.get(name, _UNITS.get(base, ""))


def _package_name(name: str) -> str:
    """``A_3`` -> ``pole_area_3``; ``h`` -> ``gap``; unknown names pass through."""
    if name in _RENAME:
        return _RENAME[name]
    if "_" in name and name.rsplit("_", 1)[1].isdigit():
        base, k = name.rsplit("_", 1)
        per = {"A": "pole_area", "N": "turns", "I_bias": "bias_current", "R_fe": "iron_reluctance"}
        if base in per:
            return f"{per[base]}_{k}"
    return name


def _derive(top: Any, cache: dict[int, Any]) -> Any:
    key = id(top)
    if key not in cache:
        try:
            cache[key] = dtop.derive_topology(top, uniform=True)
        except Exception as exc:  # noqa: BLE001 - uniform is refused for differing poles
            from mancal.errors import ArgumentError

            if not isinstance(exc, ArgumentError):
                raise
            cache[key] = dtop.derive_topology(top, uniform=False)
    return cache[key]


def _bearing(spec: BearingSpec, machine: Machine, params: _Params, cache: dict[int, Any],
             input_index: tuple[int, ...], position: sp.Expr) -> BearingModel:
    ident = spec.name
    single = machine.kind == "topology"
    prefix = "" if single else f"{spec.name}."
    q = (sp.Symbol(f"q_{ident}_x", real=True), sp.Symbol(f"q_{ident}_y", real=True))
    inputs = tuple(sp.Symbol(f"u_{ident}_{u}", real=True) for u in spec.inputs)
    by_name = dict(zip(spec.inputs, inputs))
    nets = []
    for ph in spec.phases:
        model = _derive(ph.topology, cache)
        top = ph.topology
        pre = prefix + (f"{ph.name}." if ph.name else "")
        values = dtop.parameter_values(top, model.uniform)
        units = (dtop.parameter_units(top, model.uniform) if hasattr(dtop, "parameter_units")
                 else {n: _topology_unit(n) for n in values})
        sub: dict[sp.Symbol, sp.Expr] = {dtop.x: q[0], dtop.y: q[1]}
        for s in model.parameters:
            sub[s] = params.add(pre + _package_name(s.name), values[s.name], units.get(s.name, ""),
                                **({"real": True} if s.name.startswith("I_bias") else {"positive": True}))
        tag = f"{ident}_{ph.name}_" if ph.name else f"{ident}_"
        currents = tuple(sp.Symbol(f"i_{tag}{c}", real=True) for c in range(len(model.currents)))
        sub.update(dict(zip(model.currents, currents)))
        sub.update({u: by_name[u.name] for u in model.inputs})
        memo: dict[sp.Expr, sp.Expr] = {}
        xr = lambda e: _xreplace_dag(sp.sympify(e), sub, memo)  # noqa: E731
        xm = lambda M: M.applyfunc(xr)  # noqa: E731
        m_b = len(inputs)
        gain = sp.zeros(2, m_b)
        for j, u in enumerate(model.inputs):
            col = spec.inputs.index(u.name)
            for r in range(2):
                gain[r, col] = xr(model.current_gain[r, j])
        n_poles = len(top.poles)
        areas = tuple(sub[next(s for s in model.parameters if s.name == ("A" if model.uniform else f"A_{k}"))]
                      for k in range(n_poles))
        coil_params = tuple(pre + _package_name("I_bias" if model.uniform else f"I_bias_{c}")
                            for c in range(len(top.coils)))
        # The star network (gaps, fringing, pole bodies) is re-solved in stages; with a yoke or
        # leakage paths the gap fluxes are derive_topology's nodal solution.
        plain = getattr(top, "yoke", None) is None and getattr(top, "leakage_permeance", None) is None
        nets.append(_PhaseNet(
            phase=ph, currents=currents, law=tuple(xr(e) for e in model.current_law),
            fluxes=tuple(xr(e) for e in model.fluxes), mmfs=tuple(xr(e) for e in model.mmfs),
            reluctances=tuple(xr(e) for e in model.reluctances),
            areas=areas, gap_param=pre + _package_name("h"), stiffness=xm(model.stiffness), gain=gain,
            bias_force=xm(model.bias_force), inductance=xm(model.inductance),
            flux_density=tuple(xr(e) for e in model.flux_density), coil_params=coil_params,
            virtual_work=plain))
        if not plain:
            # derive_topology's centre figures of a general network are nested DAGs too: stage
            # them (the star's are a few dozen operations and are printed as they are).
            net = nets[-1]
            for key in ("stiffness", "gain", "bias_force", "inductance"):
                M = getattr(net, key)
                st, outs = _stage_dag(list(M), f"_{key[:3]}_{tag}")
                setattr(net, key, sp.Matrix(M.rows, M.cols, outs))
                net.fig_stages[key] = st
            st, outs = _stage_dag(list(net.flux_density), f"_fd_{tag}")
            net.flux_density, net.fig_stages["flux_density"] = tuple(outs), st
    return BearingModel(spec=spec, ident=ident, prefix=prefix, position=position, q=q, inputs=inputs,
                        input_index=input_index, nets=nets)


def _xreplace_dag(expr: sp.Expr, sub: dict, memo: dict) -> sp.Expr:
    """``expr.xreplace(sub)`` visiting each distinct subexpression once (``memo`` is shared
    across calls), so that nested, shared expressions cost their DAG's size, not their tree's."""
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


def _merge(*stage_lists) -> tuple:
    """Stage lists run side by side: stage ``j`` of each joins stage ``j`` of the result."""
    out: list[list] = []
    for stages in stage_lists:
        for j, st in enumerate(stages):
            while len(out) <= j:
                out.append([])
            out[j] += list(st)
    return tuple(tuple(st) for st in out if st)


def _stage_dag(exprs: list[sp.Expr], prefix: str) -> tuple[list[list[tuple[sp.Symbol, sp.Expr]]], list[sp.Expr]]:
    """Stage the shared subexpressions of ``exprs`` (a DAG of nested, shared SymPy objects).

    ``derive_topology`` solves a network with a yoke by elimination without expanding, so its
    fluxes are small DAGs whose trees are huge (3e5 operations per pole for an 8-pole yoke, and
    :func:`sympy.cse` takes seconds to rediscover the sharing). Walking the DAG once, every node
    used more than once becomes a stage symbol; stages are the DAG's levels, so each stage only
    uses earlier ones. Returns the stages and the expressions rewritten in the stage symbols.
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


def _forward(stages: list[list[tuple[sp.Symbol, sp.Expr]]], outs: list[sp.Expr], variables: tuple,
             prefix: str) -> tuple[list[list[tuple[sp.Symbol, sp.Expr]]], list[list[sp.Expr]]]:
    """Forward-mode derivatives of staged expressions: stages of ``d s / d v`` and ``d out / d v``."""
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


def _nodal_force(net: _PhaseNet, variables: tuple, dR: list, tag: str):
    """Force and Jacobian of a general network (yoke, leakage) from ``derive_topology``'s gap
    fluxes, staged along their DAG and differentiated in forward mode through the stages."""
    nk = len(net.fluxes)
    vstages, outs = _stage_dag(list(net.fluxes), f"_n_{tag}")
    dstages, douts = _forward(vstages, outs, variables, f"_d_{tag}")
    phis = [sp.Symbol(f"_phi_{tag}{k}", real=True) for k in range(nk)]
    dphis = [[sp.Symbol(f"_dphi{k}_{tag}{c}", real=True) for c in range(len(variables))] for k in range(nk)]
    f = sp.Matrix([-sum((phis[k] ** 2 * dR[k][r] for k in range(nk)), sp.Integer(0)) / 2 for r in range(2)])
    J = sp.zeros(2, len(variables))
    for k in range(nk):
        for c, v in enumerate(variables):
            for r in range(2):
                J[r, c] += -phis[k] * dphis[k][c] * dR[k][r]
                d2 = sp.diff(dR[k][r], v)
                if d2 != 0:
                    J[r, c] -= phis[k] ** 2 * d2 / 2
    fstages = tuple(tuple(st) for st in vstages) + (tuple(zip(phis, outs)),)
    jst = tuple(tuple(st) for st in dstages if st) + (
        tuple((dphis[k][c], douts[k][c]) for k in range(nk) for c in range(len(variables))),)
    return fstages, jst, f, J, phis


def _net_force(net: _PhaseNet, q: tuple[sp.Symbol, sp.Symbol], tag: str):
    """Stages, force ``(f_x, f_y)`` and Jacobian in ``(q, currents)`` of one network, and its
    pole fluxes (as stage symbols where staged).

    For the star network (every pole branch from the stator node to the rotor node) the
    network is re-solved here in stages from ``derive_topology``'s branch reluctances and MMFs --
    permeances ``P_k = 1/R_k``, rotor potential ``V = sum P_k F_k / sum P_k``, fluxes
    ``Phi_k = P_k (F_k - V)`` -- so that the generated code evaluates each once, and the
    Jacobian follows by the chain rule through the same stages. Other networks (a yoke, leakage
    paths) stage ``derive_topology``'s gap fluxes along their DAG (:func:`_stage_dag`) and
    differentiate them in forward mode (:func:`_forward`); the force is the same virtual-work sum
    over the gaps in both cases.
    """
    variables = (*q, *net.currents)
    nk = len(net.reluctances)
    dR = [[sp.diff(R, v) for v in variables] for R in net.reluctances]   # only the gaps move
    if not net.virtual_work:
        return _nodal_force(net, variables, dR, tag)
    sym = lambda name, k="": sp.Symbol(f"_{name}_{tag}{k}", real=True)  # noqa: E731
    Ps = [sym("P", k) for k in range(nk)]
    Fs = [sym("F", k) for k in range(nk)]
    S_, V_ = sym("Psum"), sym("V")
    phis = [sym("phi", k) for k in range(nk)]
    st1 = [(Ps[k], 1 / net.reluctances[k]) for k in range(nk)] + [(Fs[k], net.mmfs[k]) for k in range(nk)]
    st2 = [(S_, sum(Ps, sp.Integer(0)))]
    st3 = [(V_, sum((P * F for P, F in zip(Ps, Fs)), sp.Integer(0)) / S_)]
    st4 = [(phis[k], Ps[k] * (Fs[k] - V_)) for k in range(nk)]
    dF = [[sp.diff(F, v) for v in variables] for F in net.mmfs]
    f = sp.Matrix([-sum((phis[k] ** 2 * dR[k][r] for k in range(nk)), sp.Integer(0)) / 2 for r in range(2)])
    # Jacobian stages: dV/dv, then dPhi_k/dv (permeances are linear-fractional in q, MMFs
    # linear in the currents), then dF/dv = -sum_k Phi_k dPhi_k/dv dR_k/dq (+ the d2R term).
    dVs = [sym("dV", c) for c in range(len(variables))]
    dphis = [[sym(f"dphi{k}_", c) for c in range(len(variables))] for k in range(nk)]
    st5, st6 = [], []
    J = sp.zeros(2, len(variables))
    for c, v in enumerate(variables):
        dP = [-dR[k][c] * Ps[k] ** 2 for k in range(nk)]
        st5.append((dVs[c], (sum((dP[k] * Fs[k] + Ps[k] * dF[k][c] for k in range(nk)), sp.Integer(0))
                             - V_ * sum(dP, sp.Integer(0))) / S_))
        for k in range(nk):
            st6.append((dphis[k][c], dP[k] * (Fs[k] - V_) + Ps[k] * (dF[k][c] - dVs[c])))
            for r in range(2):
                J[r, c] += -phis[k] * dphis[k][c] * dR[k][r]
                d2 = sp.diff(dR[k][r], v)
                if d2 != 0:
                    J[r, c] -= phis[k] ** 2 * d2 / 2
    jstages = (tuple(st5), tuple(st6))
    stages = (tuple(st1), tuple(st2), tuple(st3), tuple(st4))
    return stages, jstages, f, J, phis


def derive_machine(machine: Machine) -> MachineModel:
    """Derive a machine's package functions (see the module docstring).

    Parameters
    ----------
    machine : Machine

    Returns
    -------
    MachineModel

    Raises
    ------
    ParameterError
        A bearing without control inputs, or names that collide as identifiers.

    Examples
    --------
    >>> from mancal.model.machine import load_machine
    >>> model = derive_machine(load_machine("eight_pole_rotor"))
    >>> [s.name for s in model.specs][:3], len(model.states), len(model.inputs)
    (['A', 'B', 'B_t'], 8, 4)
    """
    mc = machine
    src = mc.source.rsplit("/", 1)[-1]
    params = _Params(src)
    rot, dof = mc.rotor, mc.dof
    pos = dict(positive=True)
    m = params.add("rotor.mass", rot.mass, "kg", **pos)
    magnetizing = mc.excitation.kind == "magnetizing"
    if dof == 4:
        Ixx = params.add("rotor.I_xx", rot.I_xx, "kg m^2", **pos)
        Iyy = params.add("rotor.I_yy", rot.I_yy, "kg m^2", **pos)
        Izz = params.add("rotor.I_zz", rot.I_zz, "kg m^2", nonnegative=True)
    ex = mc.excitation
    if magnetizing:
        w = params.add("excitation.w", ex.w, "rad/s", **pos)
        slip = params.add("excitation.slip", ex.slip, "1", **pos)
        tau_r = params.add("excitation.tau_r", ex.tau_r, "s", **pos)
        tau_mag = params.add("excitation.tau_mag", ex.tau_mag, "s", **pos)
        pp = params.add("excitation.pole_pairs", ex.pole_pairs, "1", **pos)
        spin: sp.Expr = (1 - slip) * w / pp
    elif dof == 4:
        spin = params.add("rotor.spin", rot.spin, "rad/s", real=True)
    heights = {}
    if dof == 4:
        for b in mc.bearings:
            heights[b.name] = params.add(f"{b.name}.position", b.position, "m", real=True)
        sensor_h = [params.add(f"{s.name}.position", s.position, "m", real=True) for s in mc.sensors]
    supports = []
    for s in mc.supports:
        hs = params.add(f"{s.name}.position", s.position, "m", real=True) if dof == 4 else sp.Integer(0)
        ks = params.add(f"{s.name}.stiffness", s.stiffness, "N/m", nonnegative=True)
        cs = params.add(f"{s.name}.damping", s.damping, "N s/m", nonnegative=True)
        supports.append((hs, ks, cs))

    # Inputs: like the thesis [u_ax, u_bx, u_ay, u_by] -- by input name, then by bearing -- when
    # every bearing has the same inputs; otherwise bearing by bearing.
    same = len({b.inputs for b in mc.bearings}) == 1
    order: list[tuple[int, str]] = ([(k, u) for u in mc.bearings[0].inputs for k in range(len(mc.bearings))]
                                    if same else [(k, u) for k, b in enumerate(mc.bearings) for u in b.inputs])
    for k, b in enumerate(mc.bearings):
        if not b.inputs:
            raise ParameterError(f"{src}: bearings[{k}] ({b.name!r}) has no control inputs")
    cache: dict[int, Any] = {}
    bearings = []
    for k, b in enumerate(mc.bearings):
        idx = tuple(order.index((k, u)) for u in b.inputs)
        bearings.append(_bearing(b, mc, params, cache, idx, heights.get(b.name, sp.Integer(0))))
    single = mc.kind == "topology"
    input_names = [((f"{mc.bearings[k].name}." if not single else "") + u, "A") for k, u in order]

    body = (rigid_body(m, Ixx, Iyy, Izz, spin, supports) if dof == 4 else point_mass(m, supports))
    TD, TDi = sensor_map(sensor_h, dof) if dof == 4 else (sp.eye(2), sp.eye(2))
    axis = ("x", "y")
    if dof == 4:
        planes = [s.name for s in mc.sensors]
        pos_names = [f"{a}_{p}" for a in axis for p in planes]
    else:
        pos_names = list(axis)
    states = [(n, "m") for n in pos_names] + [(f"d{n}", "m/s") for n in pos_names]
    n, nu = 2 * dof, len(order)
    Mi = sp.diag(*[1 / body.M[i, i] for i in range(dof)])
    gainS = TD * Mi                                  # generalized force -> sensor acceleration

    p_sym = tuple(pp_.symbol for pp_ in params.items)
    p_in = cg.Input("p", p_sym, (len(p_sym),), "packed parameters in the order of ``PARAMETERS``")
    t_in = cg.Input("t", (t_sym,), (), "time (s)")
    alpha = sp.Symbol("_alpha", positive=True)
    theta = sp.Symbol("_theta", real=True)
    pre_stage: tuple = ()
    if magnetizing:
        from .magnetizing import magnetizing_circuit
        from .symbols import P

        circ = magnetizing_circuit()
        msub = {P["w"]: w, P["sigma"]: slip, P["tau_r"]: tau_r, P["tau_mag"]: tau_mag}
        alpha_expr, beta_expr = circ.alpha.xreplace(msub), circ.beta.xreplace(msub)
        pre_stage = ((alpha, alpha_expr),)
        t_stage = ((alpha, alpha_expr), (theta, w * t_sym + beta_expr))

    def mean_sq(net: _PhaseNet) -> sp.Expr:
        return alpha**2 / 2 if magnetizing else sp.Integer(1)

    def inst(net: _PhaseNet) -> sp.Expr:
        if not magnetizing:
            return sp.Integer(1)
        return alpha * (sp.sin(theta) if net.phase.waveform == "sin" else sp.cos(theta))

    specs: list[cg.FunctionSpec] = []
    bearing_info = []
    # Per-bearing figures K_b, G_b (expressions) and the symbols A, B bind them to.
    K_syms, G_syms = {}, {}
    for bm in bearings:
        K = sum((mean_sq(nt) * nt.stiffness for nt in bm.nets), sp.zeros(2))
        G = sum((mean_sq(nt) * nt.gain for nt in bm.nets), sp.zeros(2, len(bm.inputs)))
        Ks = sp.Matrix(2, 2, lambda r, c: sp.Symbol(f"_K_{bm.ident}_{r}{c}", real=True))
        Gs = sp.Matrix(2, len(bm.inputs), lambda r, c: sp.Symbol(f"_G_{bm.ident}_{r}{c}", real=True))
        K_syms[bm.ident], G_syms[bm.ident] = (K, Ks), (G, Gs)

    Ktot = sp.zeros(dof)
    Bgen = sp.zeros(dof, nu)
    for bm in bearings:
        T = axis_map(bm.position, dof)
        Ktot += T.T * K_syms[bm.ident][1] * T
        E = sp.zeros(len(bm.inputs), nu)
        for j, col in enumerate(bm.input_index):
            E[j, col] = 1
        Bgen += T.T * G_syms[bm.ident][1] * E
    Z, I = sp.zeros(dof), sp.eye(dof)
    A = sp.Matrix(sp.BlockMatrix([[Z, I], [gainS * (Ktot - body.S) * TDi, -gainS * (body.G + body.C) * TDi]]))
    B = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [gainS * Bgen]]))

    def figs(key: str, bms=None) -> tuple:
        return _merge(*[nt.fig_stages.get(key, []) for bm in (bms or bearings) for nt in bm.nets])

    # A and B call the bearings' figure functions (generated once, below) rather than repeating
    # their expressions: a general network's figures are hundreds of staged operations.
    stages_A = (tuple(cg.Call(f"stiffness_{bm.ident}", ("p",),
                              tuple((K_syms[bm.ident][1][r, c], (r, c)) for r in range(2) for c in range(2)))
                      for bm in bearings),)
    stages_B = (tuple(cg.Call(f"current_gain_{bm.ident}", ("p",),
                              tuple((G_syms[bm.ident][1][r, c], (r, c)) for r in range(2)
                                    for c in range(len(bm.inputs))))
                      for bm in bearings),)
    specs.append(cg.FunctionSpec("A", "State matrix of the averaged model x' = A x + B u.", (p_in,),
                                 (cg.Output("A", A, "state matrix (n, n)"),), stages=stages_A))
    specs.append(cg.FunctionSpec("B", "Input matrix of the averaged model.", (p_in,),
                                 (cg.Output("B", B, "input matrix (n, m)"),), stages=stages_B))
    # B_t: each phase's gain with its instantaneous alpha^2 wave^2 instead of the mean.
    if magnetizing:
        Bt_stage = []
        Bgen_t = sp.zeros(dof, nu)
        for bm in bearings:
            G = sum((inst(nt) ** 2 * nt.gain for nt in bm.nets), sp.zeros(2, len(bm.inputs)))
            Gs = sp.Matrix(2, len(bm.inputs), lambda r, c: sp.Symbol(f"_Gt_{bm.ident}_{r}{c}", real=True))
            Bt_stage += [(Gs[r, c], G[r, c]) for r in range(2) for c in range(len(bm.inputs))]
            E = sp.zeros(len(bm.inputs), nu)
            for j, col in enumerate(bm.input_index):
                E[j, col] = 1
            Bgen_t += axis_map(bm.position, dof).T * Gs * E
        B_t = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [gainS * Bgen_t]]))
        specs.append(cg.FunctionSpec("B_t", "Input matrix of the time-periodic model x' = A x + B_t(t) u.",
                                     (p_in, t_in), (cg.Output("B_t", B_t, "input matrix at time t (n, m)"),),
                                     stages=(t_stage, *figs("gain"), tuple(Bt_stage))))
    else:
        specs.append(cg.FunctionSpec("B_t", "Input matrix at time t; DC coils: equal to ``B(p)``.",
                                     (p_in, t_in), (cg.Output("B_t", B, "input matrix (n, m)"),),
                                     stages=stages_B))

    # Per-bearing functions.
    for bm in bearings:
        b = bm.ident
        q_in = cg.Input("q", bm.q, (2,), "rotor displacement at the bearing (x, y) (m)")
        i_in = cg.Input("i", bm.currents, (len(bm.currents),),
                        "coil currents (A); through the magnetizing circuit: the magnetizing currents")
        fstages: list = []
        f, J = sp.zeros(2, 1), sp.zeros(2, 2 + len(bm.currents))
        col = 2
        jst: list = []
        pfd_entries = []
        for k, nt in enumerate(bm.nets):
            st, js, fk, Jk, phis = _net_force(nt, bm.q, f"{b}_{k}_")
            pfd_entries += [phi / area for phi, area in zip(phis, nt.areas)]
            for acc, new in ((fstages, st), (jst, js)):
                for j, stg in enumerate(new):   # stage j of every phase runs together
                    if j < len(acc):
                        acc[j] = acc[j] + stg
                    else:
                        acc.append(stg)
            f += fk
            J[:, :2] += Jk[:, :2]
            J[:, col:col + len(nt.currents)] = Jk[:, 2:]
            col += len(nt.currents)
        fst = tuple(fstages)
        K, _ = K_syms[b]
        G, _ = G_syms[b]
        f0 = sum((mean_sq(nt) * nt.bias_force for nt in bm.nets), sp.zeros(2, 1))
        L = sp.diag(*[nt.inductance for nt in bm.nets])
        amp = [alpha if magnetizing else sp.Integer(1) for _ in bm.nets]
        Bd = sp.Matrix([a * e for a, nt in zip(amp, bm.nets) for e in nt.flux_density])
        pfd = sp.Matrix(pfd_entries)
        ps = ((*pre_stage,),) if magnetizing else ()
        fig = lambda key: (*ps, *figs(key, [bm]))  # noqa: E731
        what = "period mean" if magnetizing else "at the centre and bias"
        specs += [
            cg.FunctionSpec(f"stiffness_{b}", f"Bearing {b}: position stiffness df/dq ({what}).", (p_in,),
                            (cg.Output("K", K, "stiffness (N/m), positive = destabilizing"),),
                            stages=fig("stiffness")),
            cg.FunctionSpec(f"current_gain_{b}", f"Bearing {b}: current gain df/du ({what}).", (p_in,),
                            (cg.Output("K_i", G, "current gain (N/A)"),), stages=fig("gain")),
            cg.FunctionSpec(f"inductance_{b}", f"Bearing {b}: coil inductance matrix at the centre.", (p_in,),
                            (cg.Output("L", L, "inductance matrix (H)"),), stages=figs("inductance", [bm])),
            cg.FunctionSpec(f"flux_density_{b}",
                            f"Bearing {b}: flux density of every pole at bias"
                            + (" (amplitude over the period)." if magnetizing else "."),
                            (p_in,), (cg.Output("B", Bd, "pole flux densities (T), positive into the rotor"),),
                            stages=fig("flux_density")),
            cg.FunctionSpec(f"bias_force_{b}", f"Bearing {b}: force at the centre with bias currents ({what}).",
                            (p_in,), (cg.Output("f0", f0, "bias force (N)"),), stages=fig("bias_force")),
            cg.FunctionSpec(f"force_{b}", f"Bearing {b}: nonlinear force at displacement q and coil currents i.",
                            (q_in, i_in, p_in), (cg.Output("f", f, "force (f_x, f_y) (N)"),), stages=fst,
                            notes="Each phase's reluctance network by nodal analysis; the force by virtual\n"
                                  "work, -1/2 sum_k Phi_k^2 dR_k/dq (the co-energy gradient at constant currents)."),
            cg.FunctionSpec(f"force_jacobian_{b}", f"Bearing {b}: Jacobian of ``force_{b}`` in (q, i).",
                            (q_in, i_in, p_in), (cg.Output("J", J, "d f / d(q_x, q_y, i...)"),),
                            stages=fst + tuple(jst), derivative=(f"force_{b}", (("q", "i"),))),
            cg.FunctionSpec(f"pole_flux_density_{b}", f"Bearing {b}: flux density of every pole at q and i.",
                            (q_in, i_in, p_in), (cg.Output("B", pfd, "pole flux densities (T)"),),
                            stages=fst if all(nt.virtual_work for nt in bm.nets) else ()),
        ]
        coils, poles = [], []
        for nt in bm.nets:
            top = nt.phase.topology
            ph = f"{nt.phase.name}." if nt.phase.name else ""
            for c, coil in enumerate(top.coils):
                coils.append({"name": ph + coil.name, "phase": nt.phase.name,
                              "waveform": nt.phase.waveform if magnetizing else "dc",
                              "bias": coil.bias, "bias_parameter": nt.coil_params[c],
                              "control": [coil.control[top.inputs.index(u)] if u in top.inputs else 0.0
                                          for u in bm.spec.inputs]})
            for pole in top.poles:
                poles.append({"angle": pole.angle, "coil": ph + pole.coil, "polarity": pole.polarity,
                              "area": pole.area, "turns": pole.turns})
        bearing_info.append({
            "name": bm.spec.name, "position": bm.spec.position,
            "inputs": [input_names[j][0] for j in bm.input_index], "input_index": list(bm.input_index),
            "coils": coils, "poles": poles,
            "B_sat": min(nt.phase.topology.B_sat for nt in bm.nets),
            "gap": bm.nets[0].gap_param,
            "topologies": [nt.phase.topology.name for nt in bm.nets],
            "functions": {key: f"{key}_{b}" for key in ("stiffness", "current_gain", "inductance", "flux_density",
                                                         "bias_force", "force", "force_jacobian",
                                                         "pole_flux_density")},
        })

    # Nonlinear right-hand side: bearing displacements and velocities from the sensor state,
    # then each bearing's force (a call of its generated function) at its coil currents.
    x_syms = tuple(sp.Symbol(f"x{k}", real=True) for k in range(n))
    u_syms = tuple(sp.Symbol(f"u{k}", real=True) for k in range(nu))
    x_in = cg.Input("x", x_syms, (n,), "state [z_S; z_S'] (m, m/s)")
    u_in = cg.Input("u", u_syms, (nu,), "inputs (A), in the order of the manifest's inputs")
    zs = sp.Matrix([sp.Symbol(f"_z{k}", real=True) for k in range(dof)])
    vs = sp.Matrix([sp.Symbol(f"_v{k}", real=True) for k in range(dof)])
    zS, vS = sp.Matrix(x_syms[:dof]), sp.Matrix(x_syms[dof:])
    stage0: list[Any] = [*(t_stage if magnetizing else ())]
    stage0 += [(zs[k], (TDi * zS)[k]) for k in range(dof)] + [(vs[k], (TDi * vS)[k]) for k in range(dof)]
    calls: list[cg.Call] = []
    jcalls: list[cg.Call] = []
    Q = -body.S * zs - (body.G + body.C) * vs
    Jq = -body.S
    Ju = sp.zeros(dof, nu)
    for bm in bearings:
        b = bm.ident
        T = axis_map(bm.position, dof)
        qv = T * zs
        u_b = [u_syms[j] for j in bm.input_index]
        usub = dict(zip(bm.inputs, u_b))
        cur = tuple(inst(nt) * e.xreplace(usub) for nt in bm.nets for e in nt.law)
        args = ((qv[0], qv[1]), cur, "p")
        fs = sp.Matrix([sp.Symbol(f"_f_{b}_{r}", real=True) for r in range(2)])
        calls.append(cg.Call(f"force_{b}", args, ((fs[0], (0,)), (fs[1], (1,)))))
        nc = len(bm.currents)
        Js = sp.Matrix(2, 2 + nc, lambda r, c: sp.Symbol(f"_J_{b}_{r}_{c}", real=True))
        jcalls.append(cg.Call(f"force_jacobian_{b}", args,
                              tuple((Js[r, c], (r, c)) for r in range(2) for c in range(2 + nc))))
        Q += T.T * fs
        Jq += T.T * Js[:, :2] * T
        # d currents / d u_b: each coil's law scaled by its phase's instantaneous factor
        dcur = sp.Matrix([[sp.diff(e, u) for u in u_b] for e in cur])
        E = sp.zeros(len(u_b), nu)
        for j, col in enumerate(bm.input_index):
            E[j, col] = 1
        Ju += T.T * Js[:, 2:] * dcur * E
    rhs = sp.Matrix([*vS, *(gainS * Q)])
    Jx = sp.Matrix(sp.BlockMatrix([[Z, I], [gainS * Jq * TDi, -gainS * (body.G + body.C) * TDi]]))
    JU = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [gainS * Ju]]))
    specs.append(cg.FunctionSpec("rhs", "Nonlinear right-hand side x' = f(x, u, t) with every bearing's network force.",
                                 (x_in, u_in, t_in, p_in), (cg.Output("dx", rhs, "state derivative"),),
                                 stages=(tuple(stage0), tuple(calls))))  # type: ignore[arg-type]  # Call items
    specs.append(cg.FunctionSpec("rhs_jacobian", "Jacobians of ``rhs`` in the state and the input.",
                                 (x_in, u_in, t_in, p_in),
                                 (cg.Output("J_x", Jx, "d rhs / d x"), cg.Output("J_u", JU, "d rhs / d u")),
                                 stages=(tuple(stage0), tuple(jcalls)),  # type: ignore[arg-type]
                                 derivative=("rhs", (("x",), ("u",)))))
    names = [sp_.name for sp_ in specs]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:
        raise ParameterError(f"{src}: bearing names give the generated function name(s) {', '.join(clash)} "
                             "twice; rename a bearing")
    return MachineModel(machine=mc, parameters=params.items, states=states, inputs=input_names,
                        time_periodic=magnetizing, specs=specs, bearings=bearing_info)
