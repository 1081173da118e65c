"""The simple U-shaped electromagnet and the differential pair (SPEC section 1, thesis ch. 2).

Everything starts from reluctances and the magnetic co-energy at constant current,
``W'(i, g) = (n i)^2 / (2 R(g))``; the force on the armature along a coordinate ``q`` is
``dW'/dq``.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

__all__ = ["reluctance", "UMagnet", "u_magnet", "DifferentialPair", "differential_pair"]

mu0, S_a, h, n, i = sp.symbols("mu0 S_a h n i", positive=True)


def reluctance(length: sp.Expr, mu_r: sp.Expr, area: sp.Expr, mu0_: sp.Expr = mu0) -> sp.Expr:
    """Reluctance ``l / (mu0 mu_r S)`` of a uniform flux path [2.2]."""
    return length / (mu0_ * mu_r * area)


@dataclass(frozen=True)
class UMagnet:
    """One U-magnet facing an armature across two gaps.

    Attributes
    ----------
    R_eq_iron : total reluctance with the iron path [2.4]
    R_eq : total reluctance with the iron neglected (``mu_rf -> oo``)
    flux : ``n i / R_eq``
    force_per_face : force on one pole face from the co-energy with the gaps varied separately [2.5]
    force_per_gap : the same at equal gaps ``h`` [2.6]
    force_total : force on the armature closing both gaps [2.7]
    """

    R_eq_iron: sp.Expr
    R_eq: sp.Expr
    flux: sp.Expr
    force_per_face: sp.Expr
    force_per_gap: sp.Expr
    force_total: sp.Expr


def u_magnet() -> UMagnet:
    """Derive the U-magnet's reluctance, flux and forces from the magnetic circuit."""
    l_f, mu_rf, S_f = sp.symbols("l_f mu_rf S_f", positive=True)
    h1, h2 = sp.symbols("h_1 h_2", positive=True)
    R_f = reluctance(l_f, mu_rf, S_f)
    R_iron = R_f + 2 * reluctance(h, 1, S_a)  # [2.2]-[2.4], gaps in air (mu_ra = 1)
    R_eq = sp.limit(R_iron, mu_rf, sp.oo)
    flux = sp.simplify(n * i / R_eq)
    # Two gaps of independent length: the force on one face is -dW'/dh_1 (closing gap 1).
    R_sep = reluctance(h1, 1, S_a) + reluctance(h2, 1, S_a)
    W = (n * i) ** 2 / (2 * R_sep)
    face = sp.simplify(-sp.diff(W, h1))
    # Express per face through the flux, as the thesis prints it: Phi^2 / (2 mu0 S_a).
    Phi_sep = n * i / R_sep
    face_in_flux = sp.simplify(face / Phi_sep**2) * sp.Symbol("Phi") ** 2
    per_gap = sp.simplify(face.subs({h1: h, h2: h}))
    W_eq = (n * i) ** 2 / (2 * R_eq)
    total = sp.simplify(-sp.diff(W_eq, h))
    return UMagnet(R_iron, R_eq, flux, face_in_flux, per_gap, total)


@dataclass(frozen=True)
class DifferentialPair:
    """Two opposing U-magnets along one axis, bias ``i_b`` and control ``i_x`` [2.8-2.15].

    Attributes
    ----------
    f_left, f_right, f_x : forces on the rotor along +x (x towards the right magnet)
    f_y : the y pair (upper coil ``i_b + i_y``, lower ``i_b - i_y``, y upwards)
    k_p, k_i : position and current stiffness of the linearisation at the centre [2.13]
    k_p_y, k_i_y : the same for the y pair [2.15]
    """

    f_left: sp.Expr
    f_right: sp.Expr
    f_x: sp.Expr
    f_y: sp.Expr
    k_p: sp.Expr
    k_i: sp.Expr
    k_p_y: sp.Expr
    k_i_y: sp.Expr


def differential_pair() -> DifferentialPair:
    """Derive the forces and stiffnesses of the differential driving mode by co-energy."""
    x, y, i_b, i_x, i_y = sp.symbols("x y i_b i_x i_y", real=True)
    R = lambda gap: 2 * reluctance(gap, 1, S_a)  # noqa: E731 - two gaps in series, iron neglected

    def coenergy(current, gap):
        return (n * current) ** 2 / (2 * R(gap))

    # Rotor moving by +x closes the right magnet's gap and opens the left one.
    f_left = sp.factor(sp.diff(coenergy(i_b - i_x, h + x), x))
    f_right = sp.factor(sp.diff(coenergy(i_b + i_x, h - x), x))
    f_x = f_left + f_right
    f_y = sp.diff(coenergy(i_b + i_y, h - y) + coenergy(i_b - i_y, h + y), y)
    at0 = {x: 0, y: 0, i_x: 0, i_y: 0}
    k_p = sp.simplify(sp.diff(f_x, x).subs(at0))
    k_i = sp.simplify(sp.diff(f_x, i_x).subs(at0))
    k_p_y = sp.simplify(sp.diff(f_y, y).subs(at0))
    k_i_y = sp.simplify(sp.diff(f_y, i_y).subs(at0))
    return DifferentialPair(f_left, f_right, f_x, sp.factor(f_y), k_p, k_i, k_p_y, k_i_y)
