"""A machine's bearings: each phase's network in the machine's symbols, its force and flux linkages staged.

:func:`bearing_model` derives every phase of a bearing (:func:`mancal.derive.topology.derive_topology`)
and renames its symbols into the packed parameter vector (:class:`ParameterVector`), the
bearing's displacement, inputs and coil currents. :func:`net_force` stages one phase network's
force ``f = -1/2 sum_k Phi_k^2 dR_k/dq`` (virtual work) and its exact Jacobian for the
generated code; :func:`net_linkage` the coils' flux linkages ``psi`` from the same nodal
solution and their Jacobian in ``(q, i)``, and :func:`coil_specs` makes the bearing's
``flux_linkage_<b>`` and ``flux_linkage_jacobian_<b>`` of them (at the coil currents: DC coils'
currents, or a magnetizing circuit's magnetizing currents).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import sympy as sp

from mancal.errors import ArgumentError, ParameterError
from mancal.model.machine import BearingSpec, Machine, Phase

from . import codegen as cg
from . import topology as dtop
from .dag import forward_stages, merge_stages, stage_dag, xreplace_dag
from .parameters import long_name

__all__ = ["Parameter", "ParameterVector", "PhaseNet", "BearingModel", "bearing_model", "net_force", "net_linkage",
           "coil_specs"]


@dataclass(frozen=True)
class Parameter:
    """One entry of the packed parameter vector: package name, symbol, SI value, unit."""

    name: str
    symbol: sp.Symbol
    value: float
    unit: str


@dataclass(frozen=True)
class PhaseNet:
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
    linkages: tuple[sp.Expr, ...] = ()  # the network's flux linkage of each coil, without k_l
    leakage_factor: sp.Expr = sp.Integer(1)
    resistance: tuple[sp.Expr, ...] = ()          # per coil (ohm); empty without the coil equation
    resistance_params: tuple[str, ...] = ()       # package name of each coil's resistance parameter


@dataclass(frozen=True)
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
    nets: list[PhaseNet]

    @property
    def currents(self) -> tuple[sp.Symbol, ...]:
        """Every phase's coil currents, phase by phase."""
        return tuple(c for n in self.nets for c in n.currents)


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() or c == "_" else "_" for c in name)


class ParameterVector:
    """The packed parameter vector as it is built: names unique, symbols identifiers.

    Examples
    --------
    >>> params = ParameterVector("m.toml")
    >>> params.add("rotor.mass", 4.0, "kg", positive=True), [p.name for p in params.items]
    (rotor_mass, ['rotor.mass'])
    """

    def __init__(self, source: str) -> None:
        self.items: list[Parameter] = []
        self.source = source
        self._idents: dict[str, str] = {}

    def add(self, name: str, value: float, unit: str, **assumptions: bool) -> sp.Symbol:
        """Append a parameter; its symbol (``name`` with ``.`` as ``_``) is returned.

        Raises
        ------
        ParameterError
            Another parameter already has that identifier.
        """
        ident = _ident(name)
        if ident in self._idents:
            raise ParameterError(f"{self.source}: parameters {self._idents[ident]!r} and {name!r} "
                                 f"would share the identifier {ident!r}; rename a bearing, sensor or support")
        self._idents[ident] = name
        sym = sp.Symbol(ident, **(assumptions or {"real": True}))
        self.items.append(Parameter(name, sym, float(value), unit))
        return sym


def derive_network(top: Any, cache: dict[int, Any]) -> dtop.TopologyModel:
    """A phase's topology derived once per machine (``cache`` by identity): with shared pole
    symbols when its poles and biases allow (short closed forms), else per pole.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> cache = {}
    >>> derive_network(load_topology("eight_pole"), cache).uniform, len(cache)
    (True, 1)
    """
    key = id(top)
    if key not in cache:
        try:
            cache[key] = dtop.derive_topology(top, uniform=True)
        except ArgumentError:           # uniform is refused for differing poles or biases
            cache[key] = dtop.derive_topology(top, uniform=False)
    return cache[key]


def _staged_figures(net: PhaseNet, tag: str) -> PhaseNet:
    """The centre figures of a general network staged along their DAG (:func:`stage_dag`).

    ``derive_topology``'s figures of a network with a yoke or leakage are nested DAGs, like its
    fluxes; the star's are a few dozen operations and are printed as they are.
    """
    figures: dict[str, Any] = {}
    stages: dict[str, list] = {}
    for key in ("stiffness", "gain", "bias_force", "inductance"):
        M = getattr(net, key)
        st, outs = stage_dag(list(M), f"_{key[:3]}_{tag}")
        figures[key], stages[key] = sp.Matrix(M.rows, M.cols, outs), st
    st, outs = stage_dag(list(net.flux_density), f"_fd_{tag}")
    figures["flux_density"], stages["flux_density"] = tuple(outs), st
    return replace(net, **figures, fig_stages=stages)


@dataclass(frozen=True)
class _BearingSymbols:
    """What every phase of one bearing shares: names, displacement and input symbols."""

    spec: BearingSpec
    prefix: str                                  # package-name prefix ("" for a single topology)
    q: tuple[sp.Symbol, sp.Symbol]
    inputs: tuple[sp.Symbol, ...]
    coils: bool = True                           # DC coils: the coil equation's resistances too


def _resistances(ph: Phase, pre: str, params: ParameterVector) -> tuple[tuple[sp.Expr, ...], tuple[str, ...]]:
    """Each coil's resistance symbol and parameter name: one ``coil_resistance`` when the phase's
    coils share one value (a sweep varies them together), else ``coil_resistance_c`` per coil."""
    values = [c.resistance for c in ph.topology.coils]
    if len(set(values)) == 1:
        name = pre + long_name("R_coil")
        sym = params.add(name, values[0], "ohm", positive=True)
        return (sym,) * len(values), (name,) * len(values)
    names = tuple(pre + long_name(f"R_coil_{c}") for c in range(len(values)))
    return tuple(params.add(n, v, "ohm", positive=True) for n, v in zip(names, values)), names


def _phase_net(ph: Phase, model: dtop.TopologyModel, b: _BearingSymbols, params: ParameterVector) -> PhaseNet:
    """One phase's network with its parameters appended to ``params`` and every symbol renamed."""
    ident, spec, top = b.spec.name, b.spec, ph.topology
    pre = b.prefix + (f"{ph.name}." if ph.name else "")
    values = dtop.parameter_values(top, model.uniform)
    units = dtop.parameter_units(top, model.uniform)
    sub: dict[sp.Symbol, sp.Expr] = {dtop.x: b.q[0], dtop.y: b.q[1]}
    for s in model.parameters:
        sub[s] = params.add(pre + long_name(s.name), values[s.name], units.get(s.name, ""),
                            **({"real": True} if s.name.startswith("I_bias") else {"positive": True}))
    resistance, resistance_params = _resistances(ph, pre, params) if b.coils else ((), ())
    tag = f"{ident}_{ph.name}_" if ph.name else f"{ident}_"
    currents = tuple(sp.Symbol(f"i_{tag}{c}", real=True) for c in range(len(model.currents)))
    sub.update(dict(zip(model.currents, currents)))
    by_name = dict(zip(spec.inputs, b.inputs))
    sub.update({u: by_name[u.name] for u in model.inputs})
    memo: dict[sp.Expr, sp.Expr] = {}
    xr = lambda e: xreplace_dag(sp.sympify(e), sub, memo)  # noqa: E731
    xm = lambda M: M.applyfunc(xr)  # noqa: E731
    gain = sp.zeros(2, len(b.inputs))
    for j, u in enumerate(model.inputs):
        col = spec.inputs.index(u.name)
        for r in range(2):
            gain[r, col] = xr(model.current_gain[r, j])
    areas = tuple(sub[next(s for s in model.parameters if s.name == ("A" if model.uniform else f"A_{k}"))]
                  for k in range(len(top.poles)))
    coil_params = tuple(pre + long_name("I_bias" if model.uniform else f"I_bias_{c}")
                        for c in range(len(top.coils)))
    # The star network (gaps, fringing, pole bodies) is re-solved in stages; with a yoke or
    # leakage paths the gap fluxes are derive_topology's nodal solution.
    plain = top.yoke is None and top.leakage_permeance is None
    net = PhaseNet(
        phase=ph, currents=currents, law=tuple(xr(e) for e in model.current_law),
        fluxes=tuple(xr(e) for e in model.fluxes), mmfs=tuple(xr(e) for e in model.mmfs),
        reluctances=tuple(xr(e) for e in model.reluctances),
        areas=areas, gap_param=pre + long_name("h"), stiffness=xm(model.stiffness), gain=gain,
        bias_force=xm(model.bias_force), inductance=xm(model.inductance),
        flux_density=tuple(xr(e) for e in model.flux_density), coil_params=coil_params,
        virtual_work=plain, linkages=tuple(xr(e) for e in model.network_linkages),
        leakage_factor=sub[next(s for s in model.parameters if s.name == "k_leak")],
        resistance=resistance, resistance_params=resistance_params)
    return net if plain else _staged_figures(net, tag)


def bearing_model(spec: BearingSpec, machine: Machine, params: ParameterVector, cache: dict[int, Any],
                  input_index: tuple[int, ...], position: sp.Expr) -> BearingModel:
    """A bearing of ``machine``: its phases derived (:func:`derive_network`) in the machine's symbols.

    Parameters
    ----------
    spec : BearingSpec
    machine : Machine
    params : ParameterVector
        Receives the bearing's parameters (``<bearing>.<phase>.<long name>``; no prefix for a
        machine made of one topology file).
    cache : dict
        Derived topologies by identity, shared over the machine's bearings.
    input_index : tuple of int
        The bearing's inputs' positions in the machine's input vector.
    position : sympy.Expr
        The bearing's axial position (its parameter symbol, or 0 for a point mass).

    Returns
    -------
    BearingModel

    Examples
    --------
    >>> from mancal.model.machine import load_machine
    >>> mc = load_machine("eight_pole_rotor")
    >>> params = ParameterVector("eight_pole_rotor")
    >>> bm = bearing_model(mc.bearings[0], mc, params, {}, (0, 2), sp.Integer(0))
    >>> bm.q, [p.name for p in params.items][:2]
    ((q_a_x, q_a_y), ['a.gap', 'a.mu0'])
    """
    ident = spec.name
    prefix = "" if machine.kind == "topology" else f"{spec.name}."
    q = (sp.Symbol(f"q_{ident}_x", real=True), sp.Symbol(f"q_{ident}_y", real=True))
    inputs = tuple(sp.Symbol(f"u_{ident}_{u}", real=True) for u in spec.inputs)
    b = _BearingSymbols(spec, prefix, q, inputs, coils=machine.excitation.kind != "magnetizing")
    nets = [_phase_net(ph, derive_network(ph.topology, cache), b, params) for ph in spec.phases]
    return BearingModel(spec=spec, ident=ident, prefix=prefix, position=position, q=q, inputs=inputs,
                        input_index=input_index, nets=nets)


def _nodal_force(net: PhaseNet, variables: tuple, dR: list, tag: str):
    """Force and Jacobian of a general network (yoke, leakage) from ``derive_topology``'s gap
    fluxes, staged along their DAG and differentiated in forward mode through the stages."""
    nk = len(net.fluxes)
    vstages, outs = stage_dag(list(net.fluxes), f"_n_{tag}")
    dstages, douts = forward_stages(vstages, outs, variables, f"_d_{tag}")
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


@dataclass(frozen=True)
class _StarSolution:
    """The star network solved in stages (see :func:`net_force`), with the stages of its derivatives."""

    stages: tuple
    jacobian_stages: tuple
    phis: list[sp.Symbol]                  # pole fluxes
    dphis: list[list[sp.Symbol]]           # d phi_k / d variables[c]
    dR: list[list[sp.Expr]]                # d R_k / d variables[c]


def _star_solution(net: PhaseNet, variables: tuple, tag: str) -> _StarSolution:
    """Permeances ``P_k = 1/R_k``, rotor potential ``V = sum P_k F_k / sum P_k``, fluxes
    ``Phi_k = P_k (F_k - V)`` and their derivatives in ``variables``, stage by stage."""
    nk = len(net.reluctances)
    dR = [[sp.diff(R, v) for v in variables] for R in net.reluctances]   # only the gaps move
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
    # dV/dv, then dPhi_k/dv (permeances are linear-fractional in q, MMFs linear in the currents).
    dVs = [sym("dV", c) for c in range(len(variables))]
    dphis = [[sym(f"dphi{k}_", c) for c in range(len(variables))] for k in range(nk)]
    st5, st6 = [], []
    for c in range(len(variables)):
        dP = [-dR[k][c] * Ps[k] ** 2 for k in range(nk)]
        st5.append((dVs[c], (sum((dP[k] * Fs[k] + Ps[k] * dF[k][c] for k in range(nk)), sp.Integer(0))
                             - V_ * sum(dP, sp.Integer(0))) / S_))
        st6 += [(dphis[k][c], dP[k] * (Fs[k] - V_) + Ps[k] * (dF[k][c] - dVs[c])) for k in range(nk)]
    return _StarSolution((tuple(st1), tuple(st2), tuple(st3), tuple(st4)), (tuple(st5), tuple(st6)),
                         phis, dphis, dR)


def net_force(net: PhaseNet, q: tuple[sp.Symbol, sp.Symbol], tag: str):
    """Stages, force ``(f_x, f_y)`` and Jacobian in ``(q, currents)`` of one network, and its
    pole fluxes (as stage symbols where staged).

    For the star network (every pole branch from the stator node to the rotor node) the
    network is re-solved here in stages from ``derive_topology``'s branch reluctances and MMFs --
    permeances ``P_k = 1/R_k``, rotor potential ``V = sum P_k F_k / sum P_k``, fluxes
    ``Phi_k = P_k (F_k - V)`` -- so that the generated code evaluates each once, and the
    Jacobian follows by the chain rule through the same stages. Other networks (a yoke, leakage
    paths) stage ``derive_topology``'s gap fluxes along their DAG (:func:`~mancal.derive.dag.stage_dag`)
    and differentiate them in forward mode (:func:`~mancal.derive.dag.forward_stages`); the force is
    the same virtual-work sum over the gaps in both cases.

    Returns
    -------
    stages, jacobian_stages : tuple of tuple of (Symbol, Expr)
        The force's stages, and the Jacobian's further stages.
    force : sympy.Matrix, shape (2, 1)
    jacobian : sympy.Matrix, shape (2, 2 + n_currents)
        In ``(q_x, q_y, currents...)``.
    fluxes : list of sympy.Symbol
        The pole fluxes' stage symbols.
    """
    variables = (*q, *net.currents)
    nk = len(net.reluctances)
    if not net.virtual_work:
        dR = [[sp.diff(R, v) for v in variables] for R in net.reluctances]   # only the gaps move
        return _nodal_force(net, variables, dR, tag)
    sol = _star_solution(net, variables, tag)
    phis, dphis, dR = sol.phis, sol.dphis, sol.dR
    f = sp.Matrix([-sum((phis[k] ** 2 * dR[k][r] for k in range(nk)), sp.Integer(0)) / 2 for r in range(2)])
    # dF/dv = -sum_k Phi_k dPhi_k/dv dR_k/dq (+ the d2R term).
    J = sp.zeros(2, len(variables))
    for c, v in enumerate(variables):
        for k in range(nk):
            for r in range(2):
                J[r, c] += -phis[k] * dphis[k][c] * dR[k][r]
                d2 = sp.diff(dR[k][r], v)
                if d2 != 0:
                    J[r, c] -= phis[k] ** 2 * d2 / 2
    return sol.stages, sol.jacobian_stages, f, J, phis


def net_linkage(net: PhaseNet, q: tuple[sp.Symbol, sp.Symbol], tag: str):
    """Stages, coil flux linkages ``psi`` (Wb-turns) and their Jacobian in ``(q, currents)`` of one network.

    ``psi_c = sum_j (dE_j/di_c) Phi_j + (1 - 1/k_l) (L i)_c``: the flux of every branch that
    carries coil ``c``'s MMF times the turns it links (for the star network, the coil's poles'
    turns times their gap fluxes), from the same nodal solution as :func:`net_force` -- the
    co-energy's current gradient, so ``d psi/dq = (d f/d i)'`` -- plus the leakage factor's
    extra linkage as a fixed leakage inductance: ``L`` is ``inductance_<b>``, ``k_l`` times the
    network's at the centre, so ``d psi/d i = L`` there. The leakage path of ``k_l`` does not
    cross the gap, so it does not move with the rotor and adds nothing to ``d psi/dq``.

    Returns
    -------
    stages, jacobian_stages : tuple of tuple of (Symbol, Expr)
        The linkages' stages, and the Jacobian's further stages.
    psi : sympy.Matrix, shape (n_currents, 1)
    jacobian : sympy.Matrix, shape (n_currents, 2 + n_currents)
        ``[d psi/dq | d psi/d i]``.
    """
    variables = (*q, *net.currents)
    nc = len(net.currents)
    lk = 1 - 1 / net.leakage_factor
    leak = net.inductance * sp.Matrix(net.currents)
    if net.virtual_work:
        sol = _star_solution(net, variables, tag)
        dF = [[sp.diff(F, i) for i in net.currents] for F in net.mmfs]     # turns (with sense) per coil
        nk = len(net.mmfs)
        psi = sp.Matrix([sum((dF[k][c] * sol.phis[k] for k in range(nk) if dF[k][c] != 0), sp.Integer(0))
                         for c in range(nc)])
        J = sp.Matrix(nc, len(variables), lambda c, v: sum((dF[k][c] * sol.dphis[k][v] for k in range(nk)
                                                            if dF[k][c] != 0), sp.Integer(0)))
        stages, jstages = sol.stages, sol.jacobian_stages
    else:
        lstages, louts = stage_dag(list(net.linkages), f"_l_{tag}")
        dstages, douts = forward_stages(lstages, louts, variables, f"_dl_{tag}")
        psi = sp.Matrix(louts)
        J = sp.Matrix(douts)
        fig = net.fig_stages.get("inductance", [])
        stages = merge_stages(lstages, fig)
        jstages = tuple(tuple(st) for st in dstages if st)
    J[:, 2:] += lk * net.inductance
    return stages, jstages, psi + lk * leak, J


def coil_specs(bm: BearingModel, q_in: cg.Input, i_in: cg.Input, p_in: cg.Input) -> list[cg.FunctionSpec]:
    """``flux_linkage_<b>(q, i, p)`` and ``flux_linkage_jacobian_<b>(q, i, p)`` of a bearing at its coil currents.

    Every phase's :func:`net_linkage`, phase by phase in the order of ``bm.currents``; the
    phases are separate networks, so the Jacobian's current block is block diagonal. The NumPy
    Jacobian prints the derivation's derivatives; the CasADi one differentiates
    ``flux_linkage_<b>`` by algorithmic differentiation (``FunctionSpec.derivative``).

    Examples
    --------
    >>> import sympy as sp
    >>> from mancal.model.machine import load_machine
    >>> mc = load_machine("eight_pole_rotor")
    >>> params = ParameterVector("eight_pole_rotor")
    >>> bm = bearing_model(mc.bearings[0], mc, params, {}, (0, 2), sp.Integer(0))
    >>> p_in = cg.Input("p", tuple(p.symbol for p in params.items), (len(params.items),), "p")
    >>> q_in = cg.Input("q", bm.q, (2,), "q")
    >>> i_in = cg.Input("i", bm.currents, (4,), "i")
    >>> [s.name for s in coil_specs(bm, q_in, i_in, p_in)]
    ['flux_linkage_a', 'flux_linkage_jacobian_a']
    """
    b, nc = bm.ident, len(bm.currents)
    stages: list = []
    jst: list = []
    psi, J = sp.zeros(nc, 1), sp.zeros(nc, 2 + nc)
    row = 0
    for k, nt in enumerate(bm.nets):
        st, js, psi_k, J_k = net_linkage(nt, bm.q, f"{b}_{k}_")
        stages, jst = list(merge_stages(stages, st)), list(merge_stages(jst, js))
        n = len(nt.currents)
        psi[row:row + n, 0] = psi_k
        J[row:row + n, :2] = J_k[:, :2]
        J[row:row + n, 2 + row:2 + row + n] = J_k[:, 2:]
        row += n
    return [
        cg.FunctionSpec(f"flux_linkage_{b}", f"Bearing {b}: flux linkage of every coil at q and i.",
                        (q_in, i_in, p_in), (cg.Output("psi", psi, "coil flux linkages (Wb-turns = V s)"),),
                        stages=tuple(stages),
                        notes="psi_c = turns x flux of every branch carrying coil c's MMF, from the nodal\n"
                              "solution of the force, plus the leakage factor's fixed leakage inductance."),
        cg.FunctionSpec(f"flux_linkage_jacobian_{b}", f"Bearing {b}: Jacobian of ``flux_linkage_{b}`` in (q, i).",
                        (q_in, i_in, p_in), (cg.Output("J", J, "d psi / d(q_x, q_y, i...): [motional | inductance]"),),
                        stages=tuple(stages) + tuple(jst), derivative=(f"flux_linkage_{b}", (("q", "i"),))),
    ]
