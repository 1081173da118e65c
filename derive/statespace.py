"""Bearing stiffnesses, the state-space models and the nonlinear right-hand side (SPEC 2-4).

``k_p`` and ``k_i`` are the time averages of phase A's linearised position and current
stiffnesses; the bearing's total linear force is then ``2 k_p q + k_i (1 - cos 2 theta) u``
[3.32-3.33], which this module derives rather than assumes.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from . import network as nw
from .magnetizing import magnetizing_circuit, rotor_speed
from .rotor import RotorModel, bearing_coordinates, rigid_rotor, sensor_coordinates
from .codegen import Call
from .symbols import P

__all__ = [
    "Magnetics", "magnetics", "StateSpace", "state_space", "nonlinear_model", "NonlinearModel",
    "t_sym", "x_syms", "u_syms",
]

t_sym = sp.Symbol("t", real=True)
x_syms = sp.symbols("x0:8", real=True)
u_syms = sp.symbols("u0:4", real=True)
kp_sym, ki_sym = sp.symbols("k_p k_i", positive=True)
alpha_sym = sp.Symbol("alpha", positive=True)


@dataclass(frozen=True)
class Magnetics:
    """Magnetizing gain and phase, bearing stiffnesses, linearised bearing force.

    Attributes
    ----------
    alpha, beta : ``|H(jw)|``, ``arg H(jw)``
    k_p, k_i : time-averaged stiffnesses of one phase (in the packed parameters)
    K_pos : (2, 2) position stiffness of the bearing (both phases) at angle ``theta``
    K_cur : (2, 2) current stiffness of the bearing at angle ``theta``
    ripple : ``K_cur / k_i`` on the diagonal, the time factor of the control gain
    w_r : rotor speed
    """

    alpha: sp.Expr
    beta: sp.Expr
    k_p: sp.Expr
    k_i: sp.Expr
    K_pos: sp.Matrix
    K_cur: sp.Matrix
    ripple: sp.Expr
    w_r: sp.Expr


@cache
def magnetics() -> Magnetics:
    """Derive the stiffnesses from the network forces (``alpha`` kept symbolic inside)."""
    circ = magnetizing_circuit()
    F = nw.bearing_forces("ch2", alpha=alpha_sym)
    A = nw.phase_a("ch2", alpha=alpha_sym)
    lin_Ax = nw.linearise(A.f_x)
    k_p = nw.time_average(lin_Ax[0])
    k_i = nw.time_average(lin_Ax[2])
    lin = [nw.linearise(f) for f in F.f]
    K_pos = sp.Matrix([[sp.trigsimp(lin[r][c]) for c in range(2)] for r in range(2)])
    K_cur = sp.Matrix([[lin[r][2 + c] for c in range(2)] for r in range(2)])
    ripple = sp.cancel(K_cur[0, 0] / k_i)
    # Written as 1 - cos 2 theta, the form of [3.20]; the identity is checked, not assumed.
    printed_form = 1 - sp.cos(2 * nw.theta)
    if sp.simplify(sp.expand_trig(ripple - printed_form)) == 0:
        ripple = printed_form
    sub = {alpha_sym: circ.alpha}
    return Magnetics(
        alpha=circ.alpha,
        beta=circ.beta,
        k_p=k_p.subs(sub),
        k_i=k_i.subs(sub),
        K_pos=K_pos.subs(sub),
        K_cur=K_cur.subs(sub),
        ripple=ripple,
        w_r=rotor_speed(),
    )


@dataclass(frozen=True)
class StateSpace:
    """``x' = A x + B u`` (averaged [5.6]) and ``x' = A x + B_t u`` (periodic [5.4]).

    ``A``, ``B`` and ``B_t`` are in the packed parameters (and ``t`` for ``B_t``); the
    ``*_k`` variants keep ``k_p``, ``k_i`` as symbols for the audit.
    """

    A: sp.Matrix
    B: sp.Matrix
    B_t: sp.Matrix
    A_k: sp.Matrix
    B_k: sp.Matrix
    T_S: sp.Matrix
    T_S_inv: sp.Matrix
    rotor: RotorModel


def _blocks(MS, GS, CS, SS, KS, US):
    MSi = MS.inv().applyfunc(sp.factor)
    A21 = (MSi * (KS - SS)).applyfunc(sp.factor)
    A22 = (-MSi * (GS + CS)).applyfunc(sp.factor)
    B2 = (MSi * US).applyfunc(sp.factor)
    return A21, A22, B2


@cache
def state_space() -> StateSpace:
    """Assemble the sensor-coordinate state-space model from the derived rotor and bearings."""
    mag = magnetics()
    rotor = rigid_rotor()
    K_Z = 2 * kp_sym * sp.eye(4)
    SC = sensor_coordinates(rotor, K_Z)
    K_u = ki_sym * sp.eye(4)
    A21, A22, B2 = _blocks(SC.M, SC.G, SC.C, SC.S, SC.K, SC.U * K_u)
    Z, I4 = sp.zeros(4), sp.eye(4)
    A_k = sp.Matrix(sp.BlockMatrix([[Z, I4], [A21, A22]]))
    B_k = sp.Matrix(sp.BlockMatrix([[Z], [B2]]))
    sub = {kp_sym: mag.k_p, ki_sym: mag.k_i}
    theta_t = P["w"] * t_sym + mag.beta
    ripple_t = mag.ripple.subs(nw.theta, theta_t)
    TS = (rotor.T_D * rotor.T_B).applyfunc(sp.factor)
    return StateSpace(
        A=A_k.subs(sub), B=B_k.subs(sub), B_t=(B_k * ripple_t).subs(sub), A_k=A_k, B_k=B_k,
        T_S=TS, T_S_inv=TS.inv().applyfunc(sp.factor), rotor=rotor,
    )


@dataclass(frozen=True)
class NonlinearModel:
    """Nonlinear dynamics, as staged expressions for the code generators.

    The bearing forces are computed once as intermediates (the ``*_stages``), and the right-hand
    side and its Jacobians are written in them, so that the chain rule is exact and the
    emitted code stays small.

    Attributes
    ----------
    force : (2,) bearing force ``(f_x, f_y)`` in ``(x, y, u_x, u_y)``, the parameters and the
        symbols ``alpha`` and ``theta`` (defined by ``force_stages``)
    force_jacobian : (2, 4) derivative of ``force`` in ``(x, y, u_x, u_y)``, likewise
    force_stages : ``((alpha, |H(jw)|), (theta, w t + beta))``
    rhs_stages, jacobian_stages : intermediates of ``rhs`` and of its Jacobians: the bearing
        displacements and velocities, then calls of the single-bearing functions
    rhs : (8,) ``x' = f(x, u, t)`` with the state and input of the linear model
    rhs_jac_x, rhs_jac_u : (8, 8), (8, 4) derivatives of ``rhs``
    """

    force: sp.Matrix
    force_jacobian: sp.Matrix
    force_stages: tuple
    rhs_stages: tuple
    jacobian_stages: tuple
    rhs: sp.Matrix
    rhs_jac_x: sp.Matrix
    rhs_jac_u: sp.Matrix


@cache
def nonlinear_model() -> NonlinearModel:
    """The rotor driven by the nonlinear forces of both bearings' four-pole networks.

    The rigid-body kinematics stay linear (small tilts); the magnetic forces are the full
    network forces, with the ``ch2`` current convention so that the model linearises to the
    design model's ``+k_i u`` on every channel.
    """
    mag = magnetics()
    ss = state_space()
    F = nw.bearing_forces("ch2", alpha=alpha_sym)
    theta_t = P["w"] * t_sym + mag.beta
    qv = sp.Matrix([nw.x, nw.y, nw.u_x, nw.u_y])
    force_th = sp.Matrix(F.f)

    rotor = ss.rotor
    zS = sp.Matrix(x_syms[:4])
    vS = sp.Matrix(x_syms[4:])
    zB_sym = sp.Matrix(sp.symbols("zB0:4", real=True))
    vB_sym = sp.Matrix(sp.symbols("vB0:4", real=True))
    fB_sym = sp.Matrix(sp.symbols("fB0:4", real=True))
    KB_sym = sp.Matrix(4, 4, lambda i, j: sp.Symbol(f"KB{i}{j}", real=True))
    UB_sym = sp.Matrix(4, 4, lambda i, j: sp.Symbol(f"UB{i}{j}", real=True))
    stage1 = [(zB_sym[i], (ss.T_S_inv * zS)[i]) for i in range(4)]
    stage1 += [(vB_sym[i], (ss.T_S_inv * vS)[i]) for i in range(4)]
    # Bearing a acts at (zB0, zB2) with inputs (u0, u2); bearing b at (zB1, zB3), (u1, u3).
    # The forces come from calls to the generated single-bearing functions.
    force_calls, jac_calls = [], []
    KB, UB = sp.zeros(4), sp.zeros(4)
    for ix, iy in ((0, 2), (1, 3)):
        args = ((zB_sym[ix], zB_sym[iy]), (u_syms[ix], u_syms[iy]), "t", "p")
        force_calls.append(Call("bearing_force", args, ((fB_sym[ix], (0,)), (fB_sym[iy], (1,)))))
        targets = []
        for row, i in enumerate((ix, iy)):
            for col, j in enumerate((ix, iy)):
                targets += [(KB_sym[i, j], (row, col)), (UB_sym[i, j], (row, 2 + col))]
                KB[i, j], UB[i, j] = KB_sym[i, j], UB_sym[i, j]
        jac_calls.append(Call("bearing_force_jacobian", args, tuple(targets)))
    theta_stage = ((alpha_sym, mag.alpha), (nw.theta, theta_t))
    BC = bearing_coordinates(rotor, sp.zeros(4))
    MBi = BC.M.inv()
    gain = ss.T_S * MBi
    accS = gain * (fB_sym - (BC.G + BC.C) * vB_sym - BC.S * zB_sym)
    rhs = sp.Matrix([*vS, *accS])
    Z, I4 = sp.zeros(4), sp.eye(4)
    jx = sp.Matrix(sp.BlockMatrix([
        [Z, I4],
        [gain * (KB - BC.S) * ss.T_S_inv, -gain * (BC.G + BC.C) * ss.T_S_inv],
    ]))
    ju = sp.Matrix(sp.BlockMatrix([[Z], [gain * UB]]))
    return NonlinearModel(
        force=force_th,
        force_jacobian=force_th.jacobian(qv),
        force_stages=(theta_stage,),
        rhs_stages=(tuple(stage1), tuple(force_calls)),
        jacobian_stages=(tuple(stage1), tuple(jac_calls)),
        rhs=rhs, rhs_jac_x=jx, rhs_jac_u=ju,
    )
