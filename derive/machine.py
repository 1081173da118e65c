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
- the coils' flux linkage ``flux_linkage_<b>(q, i, p)`` from the same nodal solution and its
  Jacobian; through the magnetizing circuit also the windings' time-periodic
  ``winding_flux_linkage_<b>(q, u, t, p)``, the same at ``alpha (bias + C u) wave(w t + beta)``
  (the control input is the amplitude of the winding's current, not a current of its own);
- the rotor (:mod:`mancal.derive.rigid_rotor`) in sensor coordinates, state ``[z_S; z_S']``;
- the static loads: gravity ``m g d`` at the centre of gravity and each bearing's constant
  ``load``, parameters of the package (``gravity.g``, ``gravity.direction_x``, ``<b>.load_y``,
  ...) that enter ``rhs`` as forces on the rotor (:func:`load_forces`); ``A`` and ``B`` stay the
  linearisation at the centre, the loaded one is :mod:`mancal.model.operating_point`'s;
- the disturbance input ``B_d(l)``: how a radial force ``(f_x, f_y)`` acting on the rotor at axial
  position ``l`` (an unbalance plane) enters the state, by the same virtual work ``T(l)' f`` as the
  bearing forces (:func:`disturbance_spec`).

Several phases of one bearing are separately solved networks whose forces add (the thesis's
treatment of its two phases, SPEC 2.3).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import sympy as sp

from mancal.errors import ParameterError
from mancal.model.machine import Machine

from . import codegen as cg
from .bearings import BearingModel, Parameter, ParameterVector, PhaseNet, bearing_model, coil_specs, net_force
from .dag import merge_stages
from .magnetizing import magnetizing_circuit
from .rigid_rotor import RigidBody, axis_map, point_mass, rigid_body, sensor_map
from .symbols import P

__all__ = ["Parameter", "BearingModel", "MachineModel", "derive_machine", "disturbance_spec", "load_forces", "t_sym"]

t_sym = sp.Symbol("t", real=True)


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


@dataclass(frozen=True)
class _RotorSymbols:
    """The parameter symbols of the rotor, the excitation, the bearings' and sensors' positions
    and the supports (``None`` / empty where the machine has none)."""

    mass: sp.Symbol
    inertia: tuple[sp.Symbol, sp.Symbol, sp.Symbol] | None     # I_xx, I_yy, I_zz (4 degrees of freedom)
    spin: sp.Expr | None
    excitation: tuple[sp.Symbol, sp.Symbol, sp.Symbol, sp.Symbol] | None   # w, slip, tau_r, tau_mag
    heights: dict[str, sp.Symbol]                              # bearing name -> axial position
    sensor_heights: tuple[sp.Symbol, ...]
    supports: tuple[tuple[sp.Expr, sp.Symbol, sp.Symbol], ...]  # (position, stiffness, damping)


@dataclass(frozen=True)
class _Frame:
    """The rotor's equations ``M z'' + (G + C) z' + S z = Q`` and the sensor coordinates ``z_S = T_D z``."""

    body: RigidBody
    TD: sp.Matrix
    TDi: sp.Matrix
    gainS: sp.Matrix                   # generalized force -> sensor acceleration, T_D M^-1
    states: list[tuple[str, str]]
    dof: int
    nu: int


@dataclass(frozen=True)
class _Excitation:
    """How the coils are fed: DC, or through the magnetizing circuit, whose currents are
    ``alpha (bias + C u) wave(theta)`` with ``theta = w t + beta``."""

    magnetizing: bool
    alpha: sp.Symbol
    theta: sp.Symbol
    pre_stage: tuple                   # ((alpha, alpha(p)),) through the magnetizing circuit, else ()
    t_stage: tuple                     # ((alpha, alpha(p)), (theta, w t + beta)), else ()
    omega: sp.Expr = sp.Integer(0)     # d theta / dt: the electrical frequency w (rad/s)

    def mean_sq(self) -> sp.Expr:
        """Period mean of ``alpha^2 wave^2`` (a linearisation's factor): ``alpha^2 / 2``, or 1 for DC."""
        return self.alpha**2 / 2 if self.magnetizing else sp.Integer(1)

    def inst(self, net: PhaseNet) -> sp.Expr:
        """The instantaneous factor ``alpha wave(theta)`` of a phase's currents (1 for DC)."""
        if not self.magnetizing:
            return sp.Integer(1)
        return self.alpha * (sp.sin(self.theta) if net.phase.waveform == "sin" else sp.cos(self.theta))

    def amplitude(self) -> sp.Expr:
        """The currents' amplitude factor: ``alpha``, or 1 for DC."""
        return self.alpha if self.magnetizing else sp.Integer(1)


def _rotor_symbols(mc: Machine, params: ParameterVector) -> _RotorSymbols:
    """Append the rotor's, the excitation's, the bearings' and sensors' positions' and the
    supports' parameters to ``params``, in this order (the order of the packed vector)."""
    rot, dof = mc.rotor, mc.dof
    pos = dict(positive=True)
    m = params.add("rotor.mass", rot.mass, "kg", **pos)
    inertia = None
    if dof == 4:
        inertia = (params.add("rotor.I_xx", rot.I_xx, "kg m^2", **pos),
                   params.add("rotor.I_yy", rot.I_yy, "kg m^2", **pos),
                   params.add("rotor.I_zz", rot.I_zz, "kg m^2", nonnegative=True))
    ex = mc.excitation
    excitation, spin = None, None
    if ex.kind == "magnetizing":
        w = params.add("excitation.w", ex.w, "rad/s", **pos)
        slip = params.add("excitation.slip", ex.slip, "1", **pos)
        tau_r = params.add("excitation.tau_r", ex.tau_r, "s", **pos)
        tau_mag = params.add("excitation.tau_mag", ex.tau_mag, "s", **pos)
        pp = params.add("excitation.pole_pairs", ex.pole_pairs, "1", **pos)
        spin = (1 - slip) * w / pp
        excitation = (w, slip, tau_r, tau_mag)
    elif dof == 4:
        spin = params.add("rotor.spin", rot.spin, "rad/s", real=True)
    heights: dict[str, sp.Symbol] = {}
    sensor_h: tuple[sp.Symbol, ...] = ()
    if dof == 4:
        for b in mc.bearings:
            heights[b.name] = params.add(f"{b.name}.position", b.position, "m", real=True)
        sensor_h = tuple(params.add(f"{s.name}.position", s.position, "m", real=True) for s in mc.sensors)
    supports = []
    for s in mc.supports:
        hs = params.add(f"{s.name}.position", s.position, "m", real=True) if dof == 4 else sp.Integer(0)
        ks = params.add(f"{s.name}.stiffness", s.stiffness, "N/m", nonnegative=True)
        cs = params.add(f"{s.name}.damping", s.damping, "N s/m", nonnegative=True)
        supports.append((hs, ks, cs))
    return _RotorSymbols(m, inertia, spin, excitation, heights, sensor_h, tuple(supports))


def _input_order(mc: Machine, src: str) -> list[tuple[int, str]]:
    """``(bearing index, input name)`` of every entry of the machine's input vector.

    Like the thesis's inputs ``[a.u_x, b.u_x, a.u_y, b.u_y]`` -- by input name, then by bearing -- when every
    bearing has the same inputs; otherwise bearing by bearing.

    Raises
    ------
    ParameterError
        A bearing without control inputs.
    """
    same = len({b.inputs for b in mc.bearings}) == 1
    order: list[tuple[int, str]] = ([(k, u) for u in mc.bearings[0].inputs for k in range(len(mc.bearings))]
                                    if same else [(k, u) for k, b in enumerate(mc.bearings) for u in b.inputs])
    for k, b in enumerate(mc.bearings):
        if not b.inputs:
            raise ParameterError(f"{src}: bearings[{k}] ({b.name!r}) has no control inputs")
    return order


def _rotor_frame(mc: Machine, rs: _RotorSymbols, nu: int) -> _Frame:
    """The rotor's matrices (:mod:`mancal.derive.rigid_rotor`), the sensor map and the state names."""
    dof = mc.dof
    if dof == 4:
        Ixx, Iyy, Izz = rs.inertia  # type: ignore[misc]  # set for 4 degrees of freedom
        body = rigid_body(rs.mass, Ixx, Iyy, Izz, rs.spin, list(rs.supports))
        TD, TDi = sensor_map(list(rs.sensor_heights), dof)
        planes = [s.name for s in mc.sensors]
        pos_names = [f"{a}_{p}" for a in ("x", "y") for p in planes]
    else:
        body = point_mass(rs.mass, list(rs.supports))
        TD, TDi = sp.eye(2), sp.eye(2)
        pos_names = ["x", "y"]
    states = [(n, "m") for n in pos_names] + [(f"{n}'", "m/s") for n in pos_names]   # rates primed
    Mi = sp.diag(*[1 / body.M[i, i] for i in range(dof)])
    return _Frame(body, TD, TDi, TD * Mi, states, dof, nu)


def _excitation(rs: _RotorSymbols) -> _Excitation:
    """DC, or the magnetizing circuit's amplitude ``alpha`` and phase ``beta`` (SPEC 2.1) in the
    excitation's parameters."""
    alpha = sp.Symbol("_alpha", positive=True)
    theta = sp.Symbol("_theta", real=True)
    if rs.excitation is None:
        return _Excitation(False, alpha, theta, (), ())
    w, slip, tau_r, tau_mag = rs.excitation
    circ = magnetizing_circuit()
    msub = {P["w"]: w, P["sigma"]: slip, P["tau_r"]: tau_r, P["tau_mag"]: tau_mag}
    alpha_expr, beta_expr = circ.alpha.xreplace(msub), circ.beta.xreplace(msub)
    return _Excitation(True, alpha, theta, ((alpha, alpha_expr),),
                       ((alpha, alpha_expr), (theta, w * t_sym + beta_expr)), omega=w)


def _input_selector(bm: BearingModel, nu: int) -> sp.Matrix:
    """``E`` with ``E[j, col] = 1``: the bearing's inputs picked from the machine's input vector."""
    E = sp.zeros(len(bm.inputs), nu)
    for j, col in enumerate(bm.input_index):
        E[j, col] = 1
    return E


def _figure_stages(bearings: list[BearingModel], key: str) -> tuple:
    """The stages of a staged figure (``"stiffness"``, ``"gain"``, ...) of every phase, side by side."""
    return merge_stages(*[nt.fig_stages.get(key, []) for bm in bearings for nt in bm.nets])


def _figure_symbols(bearings: list[BearingModel], exc: _Excitation) -> tuple[dict, dict]:
    """Per bearing its averaged figures ``K_b``, ``G_b`` (expressions) and the symbols ``A``, ``B``
    bind them to: ``{ident: (K, K_symbols)}``, ``{ident: (G, G_symbols)}``."""
    K_syms, G_syms = {}, {}
    for bm in bearings:
        K = sum((exc.mean_sq() * nt.stiffness for nt in bm.nets), sp.zeros(2))
        G = sum((exc.mean_sq() * nt.gain for nt in bm.nets), sp.zeros(2, len(bm.inputs)))
        Ks = sp.Matrix(2, 2, lambda r, c: sp.Symbol(f"_K_{bm.ident}_{r}{c}", real=True))
        Gs = sp.Matrix(2, len(bm.inputs), lambda r, c: sp.Symbol(f"_G_{bm.ident}_{r}{c}", real=True))
        K_syms[bm.ident], G_syms[bm.ident] = (K, Ks), (G, Gs)
    return K_syms, G_syms


def _averaged_specs(bearings: list[BearingModel], frame: _Frame, exc: _Excitation, K_syms: dict,
                    G_syms: dict, p_in: cg.Input, t_in: cg.Input) -> list[cg.FunctionSpec]:
    """``A``, ``B`` of the averaged model and ``B_t``, the input matrix at time ``t``."""
    dof, nu, body, TDi, gainS = frame.dof, frame.nu, frame.body, frame.TDi, frame.gainS
    Ktot = sp.zeros(dof)
    Bgen = sp.zeros(dof, nu)
    for bm in bearings:
        T = axis_map(bm.position, dof)
        Ktot += T.T * K_syms[bm.ident][1] * T
        Bgen += T.T * G_syms[bm.ident][1] * _input_selector(bm, nu)
    Z, I = sp.zeros(dof), sp.eye(dof)
    A = sp.Matrix(sp.BlockMatrix([[Z, I], [gainS * (Ktot - body.S) * TDi, -gainS * (body.G + body.C) * TDi]]))
    B = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [gainS * Bgen]]))
    # A and B call the bearings' figure functions (generated once) rather than repeating
    # their expressions: a general network's figures are hundreds of staged operations.
    stages_A = (tuple(cg.Call(f"stiffness_{bm.ident}", ("p",),
                              tuple((K_syms[bm.ident][1][r, c], (r, c)) for r in range(2) for c in range(2)))
                      for bm in bearings),)
    stages_B = (tuple(cg.Call(f"current_gain_{bm.ident}", ("p",),
                              tuple((G_syms[bm.ident][1][r, c], (r, c)) for r in range(2)
                                    for c in range(len(bm.inputs))))
                      for bm in bearings),)
    specs = [cg.FunctionSpec("A", "State matrix of the averaged model x' = A x + B u.", (p_in,),
                             (cg.Output("A", A, "state matrix (n, n)"),), stages=stages_A),
             cg.FunctionSpec("B", "Input matrix of the averaged model.", (p_in,),
                             (cg.Output("B", B, "input matrix (n, m)"),), stages=stages_B)]
    if exc.magnetizing:
        specs.append(_periodic_input_spec(bearings, frame, exc, p_in, t_in))
    else:
        specs.append(cg.FunctionSpec("B_t", "Input matrix at time t; DC coils: equal to ``B(p)``.",
                                     (p_in, t_in), (cg.Output("B_t", B, "input matrix (n, m)"),),
                                     stages=stages_B))
    return specs


def _periodic_input_spec(bearings: list[BearingModel], frame: _Frame, exc: _Excitation, p_in: cg.Input,
                         t_in: cg.Input) -> cg.FunctionSpec:
    """``B_t``: each phase's gain with its instantaneous ``alpha^2 wave^2`` instead of the mean."""
    dof, nu = frame.dof, frame.nu
    Bt_stage = []
    Bgen_t = sp.zeros(dof, nu)
    for bm in bearings:
        G = sum((exc.inst(nt) ** 2 * nt.gain for nt in bm.nets), sp.zeros(2, len(bm.inputs)))
        Gs = sp.Matrix(2, len(bm.inputs), lambda r, c: sp.Symbol(f"_Gt_{bm.ident}_{r}{c}", real=True))
        Bt_stage += [(Gs[r, c], G[r, c]) for r in range(2) for c in range(len(bm.inputs))]
        Bgen_t += axis_map(bm.position, dof).T * Gs * _input_selector(bm, nu)
    B_t = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [frame.gainS * Bgen_t]]))
    return cg.FunctionSpec("B_t", "Input matrix of the time-periodic model x' = A x + B_t(t) u.",
                           (p_in, t_in), (cg.Output("B_t", B_t, "input matrix at time t (n, m)"),),
                           stages=(exc.t_stage, *_figure_stages(bearings, "gain"), tuple(Bt_stage)))


def _bearing_force(bm: BearingModel) -> tuple[tuple, tuple, sp.Matrix, sp.Matrix, sp.Matrix]:
    """The bearing's force, its Jacobian in ``(q, i)`` and its pole flux densities at ``q``, ``i``:
    every phase's (:func:`~mancal.derive.bearings.net_force`) added, stage ``j`` of every phase
    running together. Returns the force's stages, the Jacobian's further stages, ``f``, ``J``
    and the flux densities."""
    fstages: list = []
    jst: list = []
    f, J = sp.zeros(2, 1), sp.zeros(2, 2 + len(bm.currents))
    col = 2
    pfd_entries = []
    for k, nt in enumerate(bm.nets):
        st, js, fk, Jk, phis = net_force(nt, bm.q, f"{bm.ident}_{k}_")
        pfd_entries += [phi / area for phi, area in zip(phis, nt.areas)]
        for acc, new in ((fstages, st), (jst, js)):
            for j, stg in enumerate(new):
                if j < len(acc):
                    acc[j] = acc[j] + stg
                else:
                    acc.append(stg)
        f += fk
        J[:, :2] += Jk[:, :2]
        J[:, col:col + len(nt.currents)] = Jk[:, 2:]
        col += len(nt.currents)
    return tuple(fstages), tuple(jst), f, J, sp.Matrix(pfd_entries)


def _winding_specs(bm: BearingModel, exc: _Excitation, p_in: cg.Input, t_in: cg.Input) -> list[cg.FunctionSpec]:
    """``winding_flux_linkage_<b>(q, u, t, p)`` and its Jacobian: the flux linkage of every coil of a
    bearing fed through the magnetizing circuit, at its control inputs ``u`` and time ``t``.

    The network's linkage (``flux_linkage_<b>``) at the magnetizing currents
    ``alpha (bias + C u) wave(w t + beta)`` -- the control current does not flow apart from the
    magnetizing current: it is the amplitude of the same winding's current, so the linkage is
    time-periodic in ``t``. The NumPy Jacobian is the chain rule through the currents
    (``flux_linkage_jacobian_<b>`` times ``d i/d(u, t)``); the CasADi one differentiates
    ``winding_flux_linkage_<b>`` by algorithmic differentiation.
    """
    b, nc, m = bm.ident, len(bm.currents), len(bm.inputs)
    q_in = cg.Input("q", bm.q, (2,), "rotor displacement at the bearing (x, y) (m)")
    u_in = cg.Input("u", bm.inputs, (m,), "the bearing's control inputs (A), in the order of its manifest inputs")
    cur = [exc.inst(nt) * e for nt in bm.nets for e in nt.law]
    psi = sp.Matrix([sp.Symbol(f"_psi_{b}_{k}", real=True) for k in range(nc)])
    Js = sp.Matrix(nc, 2 + nc, lambda r, c: sp.Symbol(f"_Jw_{b}_{r}_{c}", real=True))
    call = cg.Call(f"flux_linkage_{b}", ("q", tuple(cur), "p"), tuple((psi[k], (k,)) for k in range(nc)))
    jcall = cg.Call(f"flux_linkage_jacobian_{b}", ("q", tuple(cur), "p"),
                    tuple((Js[r, c], (r, c)) for r in range(nc) for c in range(2 + nc)))
    di_du = sp.Matrix([[sp.diff(e, u) for u in bm.inputs] for e in cur])
    di_dt = sp.Matrix([sp.diff(e, exc.theta) * exc.omega for e in cur])
    J = Js[:, :2].row_join(Js[:, 2:] * di_du)
    ins = (q_in, u_in, t_in, p_in)
    return [
        cg.FunctionSpec(f"winding_flux_linkage_{b}",
                        f"Bearing {b}: flux linkage of every coil at q, the control inputs u and time t.", ins,
                        (cg.Output("psi", psi, "coil flux linkages (Wb-turns = V s)"),),
                        stages=(exc.t_stage, (call,)),  # type: ignore[arg-type]  # Call items
                        notes="flux_linkage at the magnetizing currents alpha (bias + C u) wave(w t + beta)."),
        cg.FunctionSpec(f"winding_flux_linkage_jacobian_{b}",
                        f"Bearing {b}: Jacobians of ``winding_flux_linkage_{b}`` in (q, u) and in t.", ins,
                        (cg.Output("J", J, "d psi / d(q_x, q_y, u...): [motional | control]"),
                         cg.Output("dpsi_dt", Js[:, 2:] * di_dt, "d psi / dt at fixed q and u (V)")),
                        stages=(exc.t_stage, (jcall,)),  # type: ignore[arg-type]
                        derivative=(f"winding_flux_linkage_{b}", (("q", "u"), ("t",)))),
    ]


def _bearing_specs(bm: BearingModel, K_syms: dict, G_syms: dict, exc: _Excitation,
                   p_in: cg.Input, t_in: cg.Input) -> list[cg.FunctionSpec]:
    """The functions of one bearing: its figures, force, force Jacobian, pole flux densities and
    coil flux linkages (with the windings' time-periodic ones through the magnetizing circuit)."""
    b = bm.ident
    q_in = cg.Input("q", bm.q, (2,), "rotor displacement at the bearing (x, y) (m)")
    i_in = cg.Input("i", bm.currents, (len(bm.currents),),
                    "coil currents (A); through the magnetizing circuit: the magnetizing currents")
    fst, jst, f, J, pfd = _bearing_force(bm)
    K, _ = K_syms[b]
    G, _ = G_syms[b]
    f0 = sum((exc.mean_sq() * nt.bias_force for nt in bm.nets), sp.zeros(2, 1))
    L = sp.diag(*[nt.inductance for nt in bm.nets])
    Bd = sp.Matrix([exc.amplitude() * e for nt in bm.nets for e in nt.flux_density])
    ps = ((*exc.pre_stage,),) if exc.magnetizing else ()
    fig = lambda key: (*ps, *_figure_stages([bm], key))  # noqa: E731
    what = "period mean" if exc.magnetizing else "at the centre and bias"
    # The network's flux linkages at the coil currents (the magnetizing currents through the
    # magnetizing circuit, whose windings' linkages at u and t follow from them).
    coils = coil_specs(bm, q_in, i_in, p_in) + (_winding_specs(bm, exc, p_in, t_in) if exc.magnetizing else [])
    return [
        cg.FunctionSpec(f"stiffness_{b}", f"Bearing {b}: position stiffness df/dq ({what}).", (p_in,),
                        (cg.Output("K", K, "stiffness (N/m), positive = destabilizing"),),
                        stages=fig("stiffness")),
        cg.FunctionSpec(f"current_gain_{b}", f"Bearing {b}: current gain df/du ({what}).", (p_in,),
                        (cg.Output("K_i", G, "current gain (N/A)"),), stages=fig("gain")),
        cg.FunctionSpec(f"inductance_{b}", f"Bearing {b}: coil inductance matrix at the centre.", (p_in,),
                        (cg.Output("L", L, "inductance matrix (H)"),), stages=_figure_stages([bm], "inductance")),
        cg.FunctionSpec(f"flux_density_{b}",
                        f"Bearing {b}: flux density of every pole at bias"
                        + (" (amplitude over the period)." if exc.magnetizing else "."),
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
                        stages=fst),
        *coils,
    ]


def _bearing_info(bm: BearingModel, exc: _Excitation, input_names: list[tuple[str, str]]) -> dict[str, Any]:
    """The manifest's entry of a bearing: inputs, coils, poles, ``B_sat``, gap and functions."""
    coils, poles = [], []
    for nt in bm.nets:
        top = nt.phase.topology
        ph = f"{nt.phase.name}." if nt.phase.name else ""
        for c, coil in enumerate(top.coils):
            coils.append({"name": ph + coil.name, "phase": nt.phase.name,
                          "waveform": nt.phase.waveform if exc.magnetizing else "dc",
                          "bias": coil.bias, "bias_parameter": nt.coil_params[c],
                          "control": [coil.control[top.inputs.index(u)] if u in top.inputs else 0.0
                                      for u in bm.spec.inputs],
                          **({"resistance_parameter": nt.resistance_params[c]} if nt.resistance_params else {})})
        for pole in top.poles:
            poles.append({"angle": pole.angle, "coil": ph + pole.coil, "polarity": pole.polarity,
                          "area": pole.area, "turns": pole.turns})
    return {
        "name": bm.spec.name, "position": bm.spec.position,
        "inputs": [input_names[j][0] for j in bm.input_index], "input_index": list(bm.input_index),
        "coils": coils, "poles": poles,
        "B_sat": min(nt.phase.topology.B_sat for nt in bm.nets),
        "gap": bm.nets[0].gap_param,
        "topologies": [nt.phase.topology.name for nt in bm.nets],
        "functions": {key: f"{key}_{bm.ident}" for key in ("stiffness", "current_gain", "inductance", "flux_density",
                                                           "bias_force", "force", "force_jacobian",
                                                           "pole_flux_density", "flux_linkage",
                                                           "flux_linkage_jacobian")
                      + (("winding_flux_linkage", "winding_flux_linkage_jacobian") if exc.magnetizing else ())},
    }


def load_forces(mc: Machine, params: ParameterVector, rs: _RotorSymbols) -> list[tuple[sp.Expr, sp.Matrix]]:
    """The machine's static loads as ``(axial position, force (f_x, f_y))`` pairs, their
    parameters appended to ``params`` (after every other, so that an unloaded machine's packed
    vector is unchanged): gravity ``m g (d_x, d_y)`` at the centre of gravity
    (``gravity.g`` m/s^2, ``gravity.direction_x``, ``gravity.direction_y``) and each bearing's
    ``load`` (``<b>.load_x``, ``<b>.load_y``, N) at the bearing's plane.

    Examples
    --------
    >>> from mancal.model.machine import load_machine
    >>> model = derive_machine(load_machine("eight_pole_horizontal"))
    >>> [p.name for p in model.parameters if p.name.startswith("gravity.")]
    ['gravity.g', 'gravity.direction_x', 'gravity.direction_y']
    """
    out: list[tuple[sp.Expr, sp.Matrix]] = []
    if mc.gravity is not None:
        g = params.add("gravity.g", mc.gravity.g, "m/s^2", nonnegative=True)
        d = [params.add(f"gravity.direction_{a}", v, "1", real=True) for a, v in zip("xy", mc.gravity.direction)]
        out.append((sp.Integer(0), sp.Matrix([rs.mass * g * d[0], rs.mass * g * d[1]])))
    for b in mc.bearings:
        if b.load is not None:
            f = [params.add(f"{b.name}.load_{a}", v, "N", real=True) for a, v in zip("xy", b.load)]
            out.append((rs.heights.get(b.name, sp.Integer(0)), sp.Matrix(f)))
    return out


def _rhs_specs(bearings: list[BearingModel], frame: _Frame, exc: _Excitation, p_in: cg.Input,
               t_in: cg.Input, loads: Sequence[tuple[sp.Expr, sp.Matrix]] = ()) -> list[cg.FunctionSpec]:
    """``rhs`` and ``rhs_jacobian``: bearing displacements and velocities from the sensor state,
    then each bearing's force (a call of its generated function) at its coil currents, and the
    static ``loads`` (:func:`load_forces`), which leave the Jacobians as they are."""
    dof, nu, body, TDi, gainS = frame.dof, frame.nu, frame.body, frame.TDi, frame.gainS
    n = 2 * dof
    x_syms = tuple(sp.Symbol(f"x{k}", real=True) for k in range(n))
    u_syms = tuple(sp.Symbol(f"u{k}", real=True) for k in range(nu))
    x_in = cg.Input("x", x_syms, (n,), "state [z_S; z_S'] (m, m/s)")
    u_in = cg.Input("u", u_syms, (nu,), "inputs (A), in the order of the manifest's inputs")
    zs = sp.Matrix([sp.Symbol(f"_z{k}", real=True) for k in range(dof)])
    vs = sp.Matrix([sp.Symbol(f"_v{k}", real=True) for k in range(dof)])
    zS, vS = sp.Matrix(x_syms[:dof]), sp.Matrix(x_syms[dof:])
    stage0: list[Any] = [*exc.t_stage]
    stage0 += [(zs[k], (TDi * zS)[k]) for k in range(dof)] + [(vs[k], (TDi * vS)[k]) for k in range(dof)]
    calls: list[cg.Call] = []
    jcalls: list[cg.Call] = []
    Q = -body.S * zs - (body.G + body.C) * vs
    for height, force in loads:
        Q += axis_map(height, dof).T * force
    Jq = -body.S
    Ju = sp.zeros(dof, nu)
    for bm in bearings:
        b = bm.ident
        T = axis_map(bm.position, dof)
        qv = T * zs
        u_b = [u_syms[j] for j in bm.input_index]
        usub = dict(zip(bm.inputs, u_b))
        cur = tuple(exc.inst(nt) * e.xreplace(usub) for nt in bm.nets for e in nt.law)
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
        Ju += T.T * Js[:, 2:] * dcur * _input_selector(bm, nu)
    Z, I = sp.zeros(dof), sp.eye(dof)
    rhs = sp.Matrix([*vS, *(gainS * Q)])
    Jx = sp.Matrix(sp.BlockMatrix([[Z, I], [gainS * Jq * TDi, -gainS * (body.G + body.C) * TDi]]))
    JU = sp.Matrix(sp.BlockMatrix([[sp.zeros(dof, nu)], [gainS * Ju]]))
    return [
        cg.FunctionSpec("rhs", "Nonlinear right-hand side x' = f(x, u, t) with every bearing's network force.",
                        (x_in, u_in, t_in, p_in), (cg.Output("dx", rhs, "state derivative"),),
                        stages=(tuple(stage0), tuple(calls))),  # type: ignore[arg-type]  # Call items
        cg.FunctionSpec("rhs_jacobian", "Jacobians of ``rhs`` in the state and the input.",
                        (x_in, u_in, t_in, p_in),
                        (cg.Output("J_x", Jx, "d rhs / d x"), cg.Output("J_u", JU, "d rhs / d u")),
                        stages=(tuple(stage0), tuple(jcalls)),  # type: ignore[arg-type]
                        derivative=("rhs", (("x",), ("u",)))),
    ]


def disturbance_spec(frame: _Frame, p_in: cg.Input) -> cg.FunctionSpec:
    """``disturbance_input(p, l)``: the input matrix ``B_d`` (n, 2) of a radial force at axial position ``l``.

    A force ``f = (f_x, f_y)`` on the rotor axis at height ``l`` does the virtual work of ``T(l)' f``
    on the centre-of-gravity coordinates (:func:`~mancal.derive.rigid_rotor.axis_map`, the map
    the bearing forces use), so ``x' = A x + B u + B_d(l) f`` with
    ``B_d(l) = [0; T_D M^-1 T(l)']``. A point mass takes the force at its centre whatever ``l``.

    Examples
    --------
    >>> from mancal.model.machine import load_machine
    >>> model = derive_machine(load_machine("eight_pole_rotor"))
    >>> [s.inputs[1].name for s in model.specs if s.name == "disturbance_input"]
    ['l']
    """
    l_sym = sp.Symbol("l", real=True)
    l_in = cg.Input("l", (l_sym,), (), "axial position of the force plane from the centre of gravity (m)")
    Bd = sp.Matrix(sp.BlockMatrix([[sp.zeros(frame.dof, 2)],
                                   [frame.gainS * axis_map(l_sym, frame.dof).T]]))
    return cg.FunctionSpec("disturbance_input",
                           "Input matrix of a radial force (f_x, f_y) at axial position l: x' = A x + B u + B_d f.",
                           (p_in, l_in), (cg.Output("B_d", Bd, "disturbance input matrix (n, 2), 1/kg and 1/(kg m)"),))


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
    params = ParameterVector(src)
    rs = _rotor_symbols(mc, params)
    order = _input_order(mc, src)
    cache: dict[int, Any] = {}
    bearings = [bearing_model(b, mc, params, cache, tuple(order.index((k, u)) for u in b.inputs),
                              rs.heights.get(b.name, sp.Integer(0)))
                for k, b in enumerate(mc.bearings)]
    single = mc.kind == "topology"
    input_names = [((f"{mc.bearings[k].name}." if not single else "") + u, "A") for k, u in order]
    frame = _rotor_frame(mc, rs, len(order))
    loads = load_forces(mc, params, rs)
    p_sym = tuple(pp_.symbol for pp_ in params.items)
    p_in = cg.Input("p", p_sym, (len(p_sym),), "packed parameters in the order of ``PARAMETERS``")
    t_in = cg.Input("t", (t_sym,), (), "time (s)")
    exc = _excitation(rs)
    K_syms, G_syms = _figure_symbols(bearings, exc)
    specs = _averaged_specs(bearings, frame, exc, K_syms, G_syms, p_in, t_in)
    bearing_info = []
    for bm in bearings:
        specs += _bearing_specs(bm, K_syms, G_syms, exc, p_in, t_in)
        bearing_info.append(_bearing_info(bm, exc, input_names))
    specs += _rhs_specs(bearings, frame, exc, p_in, t_in, loads)
    specs.append(disturbance_spec(frame, p_in))
    names = [sp_.name for sp_ in specs]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:
        raise ParameterError(f"{src}: bearing names give the generated function name(s) {', '.join(clash)} "
                             "twice; rename a bearing")
    return MachineModel(machine=mc, parameters=params.items, states=frame.states, inputs=input_names,
                        time_periodic=exc.magnetizing, specs=specs, bearings=bearing_info)
