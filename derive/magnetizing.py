"""The magnetizing current of the induction-motor equivalent circuit (SPEC 2.1, thesis [3.5-3.7]).

The excitation current ``i_e`` divides between the magnetizing inductance ``L_mag`` and the
rotor branch ``R_r/sigma + s L_r``; the magnetizing current is the share through ``L_mag``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from .symbols import P

__all__ = ["MagnetizingCircuit", "magnetizing_circuit", "rotor_speed"]

s = sp.Symbol("s")
R_r, L_r, L_mag = sp.symbols("R_r L_r L_mag", positive=True)


@dataclass(frozen=True)
class MagnetizingCircuit:
    """Transfer function ``H(s) = i_mag/i_e`` and its steady-state gain and phase.

    Attributes
    ----------
    H_circuit : current division in terms of ``R_r, L_r, L_mag, sigma``
    H_zero_pole : the same in zero-pole-gain form (what [3.5] should read)
    H : in time constants ``tau_r = L_r/R_r``, ``tau_mag = L_mag/R_r`` [3.6]
    alpha : ``|H(j w)|`` in the packed parameters
    beta : ``arg H(j w)`` in the packed parameters (``Re H(jw) > 0``, so an arctan)
    re_H, im_H : real and imaginary parts of ``H(j w)``
    """

    H_circuit: sp.Expr
    H_zero_pole: sp.Expr
    H: sp.Expr
    alpha: sp.Expr
    beta: sp.Expr
    re_H: sp.Expr
    im_H: sp.Expr


@cache
def magnetizing_circuit() -> MagnetizingCircuit:
    """Derive ``H(s)``, ``alpha`` and ``beta`` by current division in the equivalent circuit.

    Cached: a pure function, asked for by every network and by the audit.
    """
    sigma, tau_r, tau_mag, w = P["sigma"], P["tau_r"], P["tau_mag"], P["w"]
    Z_mag = s * L_mag
    Z_rotor = R_r / sigma + s * L_r
    H_circuit = Z_rotor / (Z_mag + Z_rotor)  # share of i_e through L_mag
    # Monic zero-pole form: divide numerator and denominator by their s coefficients.
    num, den = sp.fraction(sp.together(H_circuit))
    num, den = sp.Poly(sp.expand(num), s), sp.Poly(sp.expand(den), s)
    gain = sp.simplify(num.LC() / den.LC())
    zero = sp.simplify(num.TC() / num.LC())
    pole = sp.simplify(den.TC() / den.LC())
    H_zero_pole = gain * (s + zero) / (s + pole)
    H = sp.simplify(H_circuit.subs({L_r: tau_r * R_r, L_mag: tau_mag * R_r}))
    # Normalise to constant term 1 in numerator and denominator: (1 + a s)/(1 + b s).
    n_, d_ = sp.fraction(sp.together(H))
    n_, d_ = sp.Poly(sp.expand(n_), s), sp.Poly(sp.expand(d_), s)
    H = sp.expand(n_.as_expr() / n_.TC()) / sp.expand(d_.as_expr() / d_.TC())
    num, den = sp.fraction(H)
    Nj = sp.expand(num.subs(s, sp.I * w))
    Dj = sp.expand(den.subs(s, sp.I * w))
    prod = sp.expand(Nj * sp.conjugate(Dj))
    den2 = sp.expand(Dj * sp.conjugate(Dj))
    re_H = sp.factor(sp.re(prod)) / sp.factor(den2)
    im_H = sp.factor(sp.im(prod)) / sp.factor(den2)
    alpha = sp.sqrt(sp.factor(sp.expand(Nj * sp.conjugate(Nj))) / sp.factor(den2))
    beta = sp.atan(sp.simplify(sp.im(prod) / sp.re(prod)))
    return MagnetizingCircuit(H_circuit, H_zero_pole, H, alpha, beta, re_H, im_H)


def rotor_speed() -> sp.Expr:
    """Rotor mechanical speed from the slip ``sigma = (n_1 - n)/n_1`` with ``n_1 = w/pole_pairs``."""
    n1 = P["w"] / P["pole_pairs"]
    w_r = sp.Symbol("w_r")
    return sp.solve(sp.Eq(P["sigma"], (n1 - w_r) / n1), w_r)[0]
