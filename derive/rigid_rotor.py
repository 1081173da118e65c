"""The rigid rotor of SPEC 3 generalized: any number of radial bearings, supports and sensor planes.

Coordinates of the centre of gravity ``z = [x, beta, y, -alpha]`` (translations, tilts about y
and x), as in :mod:`mancal.derive.rotor` (the thesis's two-bearing rotor, derived there by
Lagrange's method; the matrices below are the same and the tests compare the two). A point on the
axis at height ``l`` moves by ``(x + l beta, y - l alpha) = T(l) z`` with
``T(l) = [[1, l, 0, 0], [0, 0, 1, l]]``; by virtual work a force ``f`` there acts on ``z`` as
``T(l)' f``. The equations of motion, linear in small tilts, are

    M z'' + (G + C) z' + S z = sum_j T(l_j)' f_j

with ``M = diag(m, I_yy, m, I_xx)`` (beta turns about y, -alpha about x), the gyroscopic ``G``
(``G[1, 3] = I_zz w_r = -G[3, 1]``), and each passive support ``(k, c)`` at ``l`` adding
``k T(l)' T(l)`` to ``S`` and ``c T(l)' T(l)`` to ``C``. A point mass (2 DOF, ``z = [x, y]``) has
``M = m I_2`` and ``T = I_2``.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

__all__ = ["RigidBody", "axis_map", "rigid_body", "point_mass", "sensor_map"]


@dataclass(frozen=True)
class RigidBody:
    """Mass, gyroscopic, support stiffness and damping matrices of the rotor, shape (dof, dof)."""

    M: sp.Matrix
    G: sp.Matrix
    S: sp.Matrix
    C: sp.Matrix

    @property
    def dof(self) -> int:
        return self.M.rows


def axis_map(height: sp.Expr | None, dof: int) -> sp.Matrix:
    """``T(l)``: displacements ``(x, y)`` of the axis point at ``height`` from ``z``, shape (2, dof).

    Examples
    --------
    >>> axis_map(sp.Symbol("l"), 4)
    Matrix([
    [1, l, 0, 0],
    [0, 0, 1, l]])
    """
    if dof == 2:
        return sp.eye(2)
    return sp.Matrix([[1, height, 0, 0], [0, 0, 1, height]])


def rigid_body(m: sp.Expr, I_xx: sp.Expr, I_yy: sp.Expr, I_zz: sp.Expr, spin: sp.Expr,
               supports: list[tuple[sp.Expr, sp.Expr, sp.Expr]]) -> RigidBody:
    """The 4-DOF rigid rotor; ``supports`` are ``(height, stiffness, damping)``.

    Examples
    --------
    >>> m, Ixx, Izz, w, g, k, c = sp.symbols("m I_xx I_zz w g k c")
    >>> body = rigid_body(m, Ixx, Ixx, Izz, w, [(g, k, c)])
    >>> body.G[1, 3], body.S[0, 1]
    (I_zz*w, g*k)
    """
    M = sp.diag(m, I_yy, m, I_xx)
    G = sp.zeros(4)
    G[1, 3], G[3, 1] = I_zz * spin, -I_zz * spin
    S, C = sp.zeros(4), sp.zeros(4)
    for height, k, c in supports:
        T = axis_map(height, 4)
        S += k * T.T * T
        C += c * T.T * T
    return RigidBody(M, G, S, C)


def point_mass(m: sp.Expr, supports: list[tuple[sp.Expr, sp.Expr, sp.Expr]]) -> RigidBody:
    """The 2-DOF point mass ``z = [x, y]``; supports act at it, whatever their height.

    Examples
    --------
    >>> point_mass(sp.Symbol("m"), []).M
    Matrix([
    [m, 0],
    [0, m]])
    """
    S = sum((k * sp.eye(2) for _, k, _ in supports), sp.zeros(2))
    C = sum((c * sp.eye(2) for _, _, c in supports), sp.zeros(2))
    return RigidBody(m * sp.eye(2), sp.zeros(2), S, C)


def sensor_map(heights: list[sp.Expr], dof: int) -> tuple[sp.Matrix, sp.Matrix]:
    """``T_D`` (``z_S = T_D z``, readings ordered all x by plane, then all y) and its inverse.

    Examples
    --------
    >>> c, d = sp.symbols("c d")
    >>> T, Ti = sensor_map([c, d], 4)
    >>> sp.simplify(T * Ti) == sp.eye(4)
    True
    """
    if dof == 2:
        return sp.eye(2), sp.eye(2)
    c, d = heights
    T = sp.Matrix([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]])
    # Per axis [[1, c], [1, d]]^-1 = [[d, -c], [-1, 1]] / (d - c): written out, not inverted
    # symbolically, so that the expressions stay in this short form.
    k = 1 / (d - c)
    Ti = sp.Matrix([[d * k, -c * k, 0, 0], [-k, k, 0, 0], [0, 0, d * k, -c * k], [0, 0, -k, k]])
    return T, Ti
