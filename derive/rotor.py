"""The rigid rotor on two radial motor-bearings (SPEC section 3, thesis ch. 4).

Lagrange's equations of a rigid body with coordinates ``q = (x, y, alpha, beta)`` (centre of
gravity displacement, tilts about x and y) and a prescribed spin ``phi' = w_r``, linearised
about the centred, upright rotor. The transverse inertias are taken about non-spinning axes
(exact for an axisymmetric rotor, ``I_xx = I_yy``). Forces enter by virtual work at their
points of application on the rotor axis; the coordinate maps come from the same kinematics.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.physics.mechanics import Point, ReferenceFrame, dynamicsymbols

from .magnetizing import rotor_speed
from .symbols import P

__all__ = ["RotorModel", "rigid_rotor", "bearing_coordinates", "sensor_coordinates"]


@dataclass(frozen=True)
class RotorModel:
    """Linearised rotor in ``z = [x, beta, y, -alpha]``.

    ``M z'' + G z' = T_c f_B - S z - C z'`` with ``f_B = [f_xa, f_xb, f_ya, f_yb]`` the bearing
    forces, and the maps ``z_B = T_B^-1 z``, ``z_S = T_D z``.

    Attributes
    ----------
    M, G : mass and gyroscopic matrices (4, 4)
    S, C : stiffness and damping of the axial bearing (4, 4)
    T_c : bearing forces to generalized forces (4, 4)
    T_B : bearing displacements to ``z`` (4, 4)
    T_D : ``z`` to sensor displacements (4, 4)
    """

    M: sp.Matrix
    G: sp.Matrix
    S: sp.Matrix
    C: sp.Matrix
    T_c: sp.Matrix
    T_B: sp.Matrix
    T_D: sp.Matrix


def _axis_point(origin: Point, frame: ReferenceFrame, height: sp.Expr, name: str) -> Point:
    return origin.locatenew(name, height * frame.z)


def rigid_rotor() -> RotorModel:
    """Derive the linearised equations of motion by Lagrange's method."""
    t = dynamicsymbols._t
    X, Y, al, be, phi = dynamicsymbols("x y alpha beta phi")
    q = [X, Y, al, be]
    qd = [sp.diff(v, t) for v in q]
    qdd = [sp.diff(v, t, 2) for v in q]
    m, Ixx, Iyy, Izz = P["m"], P["I_xx"], P["I_yy"], P["I_zz"]
    a, b, c, d, g = (P[k] for k in "abcdg")
    K_h, C_h = P["K_h"], P["C_h"]
    w_r = sp.Symbol("w_r", real=True)

    N = ReferenceFrame("N")
    A = N.orientnew("A", "Body", (al, be, 0), "XYZ")  # tilted, not spinning
    O = Point("O")
    O.set_vel(N, 0)
    G_pt = O.locatenew("G", X * N.x + Y * N.y)
    omega_A = A.ang_vel_in(N)
    w1, w2, w3 = (omega_A.dot(A.x), omega_A.dot(A.y), omega_A.dot(A.z))
    v_G = G_pt.pos_from(O).dt(N)
    T = (m * v_G.dot(v_G) + Ixx * w1**2 + Iyy * w2**2 + Izz * (w3 + sp.diff(phi, t)) ** 2) / 2

    # Generalized forces: horizontal point forces on the axis at the bearings and the axial
    # bearing's spring-damper at height g. Virtual work F . dr/dq_j.
    fxa, fxb, fya, fyb = sp.symbols("f_xa f_xb f_ya f_yb", real=True)
    points = {ell: _axis_point(G_pt, A, ell, f"P_{ell}") for ell in (a, b, g)}
    r = {ell: pt.pos_from(O) for ell, pt in points.items()}
    xg, yg = r[g].dot(N.x), r[g].dot(N.y)
    forces = [
        (a, fxa * N.x + fya * N.y),
        (b, fxb * N.x + fyb * N.y),
        (g, -K_h * xg * N.x - K_h * yg * N.y
            - C_h * sp.diff(xg, t) * N.x - C_h * sp.diff(yg, t) * N.y),
    ]
    Qgen = [sum(F.dot(r[ell].diff(qj, N)) for ell, F in forces) for qj in q]

    eqs = [sp.diff(sp.diff(T, qdj), t) - sp.diff(T, qj) - Qj for qj, qdj, Qj in zip(q, qd, Qgen)]
    spin = {sp.diff(phi, t, 2): 0, sp.diff(phi, t): w_r}
    eqs = [e.subs(spin) for e in eqs]
    # Linearise about q = q' = q'' = 0 with the bearing forces as inputs.
    Zq, Zqd, Zqdd = sp.symbols("zq0:4"), sp.symbols("zqd0:4"), sp.symbols("zqdd0:4")
    rep = {**dict(zip(qdd, Zqdd)), **dict(zip(qd, Zqd)), **dict(zip(q, Zq))}
    # qdd first so that derivatives are replaced before their functions.
    eqs = [e.subs({k: rep[k] for k in qdd}).subs({k: rep[k] for k in qd}).subs({k: rep[k] for k in q})
           for e in eqs]
    at0 = {s: 0 for s in (*Zq, *Zqd, *Zqdd)}
    jac = lambda vars_: sp.Matrix([[sp.simplify(sp.diff(e, v).subs(at0)) for v in vars_] for e in eqs])  # noqa: E731
    Mq, Dq, Kq = jac(Zqdd), jac(Zqd), jac(Zq)
    fB = sp.Matrix([fxa, fxb, fya, fyb])
    Fq = -sp.Matrix([[sp.diff(e, f).subs(at0) for f in fB] for e in eqs])  # Q = Fq f_B

    # z = [x, beta, y, -alpha] = E^-1 q: q = E z.
    E = sp.Matrix([[1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1], [0, 1, 0, 0]])
    tr = lambda Mx: sp.simplify(E.T * Mx * E)  # noqa: E731 - congruence keeps virtual work
    M, D, K = tr(Mq), tr(Dq), tr(Kq)
    T_c = sp.simplify(E.T * Fq)
    # Split the velocity term into its gyroscopic (skew) and damping (symmetric) parts.
    G = sp.simplify((D - D.T) / 2)
    C = sp.simplify((D + D.T) / 2)
    S = K

    # Kinematic maps, linearised: bearing and sensor displacements on the rotor axis.
    z = sp.Matrix(sp.symbols("z0:4"))
    qz = E * z
    def lin_disp(ell):
        pt = _axis_point(G_pt, A, ell, "Q")
        rr = pt.pos_from(O)
        sub = dict(zip(q, qz))
        out = []
        for axis in (N.x, N.y):
            e = rr.dot(axis).subs(sub)
            out.append(sum(sp.diff(e, zi).subs({zj: 0 for zj in z}) * zi for zi in z))
        return out
    xa, ya = lin_disp(a)
    xb, yb = lin_disp(b)
    xc, yc = lin_disp(c)
    xd, yd = lin_disp(d)
    jz = lambda rows: sp.Matrix([[sp.diff(r_, zi) for zi in z] for r_ in rows])  # noqa: E731
    T_B_inv = jz([xa, xb, ya, yb])
    T_B = sp.simplify(T_B_inv.inv())
    T_D = jz([xc, xd, yc, yd])
    G = G.subs(w_r, rotor_speed())
    return RotorModel(M=M, G=G, S=S, C=C, T_c=T_c, T_B=T_B, T_D=T_D)


@dataclass(frozen=True)
class CoordinateForms:
    """Equations of motion ``M_X z_X'' + (G_X + C_X) z_X' + (S_X - K_X) z_X = U_X K_u^t u``."""

    M: sp.Matrix
    G: sp.Matrix
    C: sp.Matrix
    S: sp.Matrix
    K: sp.Matrix
    U: sp.Matrix


def bearing_coordinates(rotor: RotorModel, K_Z: sp.Matrix) -> CoordinateForms:
    """Substitute ``z = T_B z_B`` and premultiply by ``T_B'`` (which equals ``T_c^-1``) [4.13]."""
    TB = rotor.T_B
    f = lambda X: (TB.T * X * TB).applyfunc(sp.factor)  # noqa: E731
    U = (TB.T * rotor.T_c).applyfunc(sp.factor)
    return CoordinateForms(f(rotor.M), f(rotor.G), f(rotor.C), f(rotor.S), K_Z, U)


def sensor_coordinates(rotor: RotorModel, K_Z: sp.Matrix) -> CoordinateForms:
    """Substitute ``z_B = T_S^-1 z_S`` and premultiply by ``T_S = T_D T_B`` [4.14-4.15]."""
    Bc = bearing_coordinates(rotor, K_Z)
    TS = (rotor.T_D * rotor.T_B).applyfunc(sp.factor)
    TSi = TS.inv().applyfunc(sp.factor)
    f = lambda X: (TS * X * TSi).applyfunc(sp.factor)  # noqa: E731
    return CoordinateForms(f(Bc.M), f(Bc.G), f(Bc.C), f(Bc.S), f(Bc.K), (TS * Bc.U).applyfunc(sp.factor))
