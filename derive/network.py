"""The four-pole magnetic network of one motor-bearing (SPEC 2.2-2.3, thesis [3.8]-[3.33]).

Each pole ``k`` at mechanical angle ``theta_k`` is an MMF source ``F_k`` in series with its
air-gap reluctance ``R_k = (h - x cos theta_k - y sin theta_k)/(mu0 S_a)``; all poles join the
stator yoke (potential 0) to the rotor (potential ``V``), the iron being neglected. Nodal
analysis at the rotor gives ``V = sum P_k F_k / sum P_k`` (``P_k = 1/R_k``), the pole fluxes
``Phi_k = P_k (F_k - V)`` (positive from stator to rotor) and the co-energy
``W' = 1/2 sum P_k (F_k - V)^2``, whose gradient in ``(x, y)`` is the force on the rotor.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Sequence

import sympy as sp

from .magnetizing import magnetizing_circuit
from .symbols import P

__all__ = [
    "x", "y", "u_x", "u_y", "theta",
    "PoleNetwork", "pole_network", "phase_a", "phase_b_direct", "phase_b_rotated", "combined_network",
    "BearingForces", "bearing_forces", "linearise", "time_average",
    "PHASE_A_ANGLES", "PHASE_A_POLARITY", "CONVENTIONS",
]

x, y, u_x, u_y = sp.symbols("x y u_x u_y", real=True)
#: Electrical angle ``w t + beta`` of the magnetizing currents.
theta = sp.Symbol("theta", real=True)

#: Phase A's poles right, up, left, down.
PHASE_A_ANGLES = (0, sp.pi / 2, sp.pi, 3 * sp.pi / 2)
#: Alternating polarity N, S, N, S of a four-pole winding.
PHASE_A_POLARITY = (1, -1, 1, -1)

#: Coil current amplitudes (r, u, l, d) per sign convention, as multiples of (I_0, u_x, u_y):
#: ``thesis`` is [3.1]-[3.4] (i_u = I_A - u_y); ``ch2`` follows [2.14] (upper coil i_b + i_y).
CONVENTIONS = {
    "thesis": lambda I0: (I0 + u_x, I0 - u_y, I0 - u_x, I0 + u_y),
    "ch2": lambda I0: (I0 + u_x, I0 + u_y, I0 - u_x, I0 - u_y),
}


@dataclass(frozen=True)
class PoleNetwork:
    """Solution of a ring of poles.

    Attributes
    ----------
    reluctances : gap reluctances ``R_k``
    mmfs : MMF sources ``F_k`` (with polarity)
    V : rotor magnetic potential
    fluxes : pole fluxes ``Phi_k`` from stator to rotor
    coenergy : ``W'``
    f_x, f_y : force on the rotor, ``dW'/dx``, ``dW'/dy``
    """

    reluctances: tuple[sp.Expr, ...]
    mmfs: tuple[sp.Expr, ...]
    V: sp.Expr
    fluxes: tuple[sp.Expr, ...]
    coenergy: sp.Expr
    f_x: sp.Expr
    f_y: sp.Expr


def pole_network(angles: Sequence[sp.Expr], mmfs: Sequence[sp.Expr], xx: sp.Expr = x,
                 yy: sp.Expr = y, factor_fluxes: bool = True) -> PoleNetwork:
    """Solve a ring of poles by nodal analysis and take the force from the co-energy.

    ``factor_fluxes=False`` leaves the fluxes unfactored (faster for large rings).
    """
    h, S_a, mu0 = P["h"], P["S_a"], P["mu0"]
    R = tuple((h - xx * sp.cos(a) - yy * sp.sin(a)) / (mu0 * S_a) for a in angles)
    Pk = [1 / r for r in R]
    V = sp.together(sum(p * f for p, f in zip(Pk, mmfs)) / sum(Pk))
    fluxes = tuple(sp.factor(p * (f - V)) if factor_fluxes else p * (f - V) for p, f in zip(Pk, mmfs))
    W = sum(p * (f - V) ** 2 for p, f in zip(Pk, mmfs)) / 2
    f_x = sp.diff(W, xx)
    f_y = sp.diff(W, yy)
    return PoleNetwork(R, tuple(mmfs), V, fluxes, W, f_x, f_y)


# The networks below are cached: pure functions of immutable arguments (strings and SymPy
# expressions), asked for repeatedly by the stiffnesses, the nonlinear model and the audit.


def _mmf_amplitude() -> sp.Expr:
    """MMF per ampere of excitation: ``n_eq alpha`` (magnetizing current ``alpha i_e``)."""
    return P["gamma"] * P["n"] * magnetizing_circuit().alpha


@cache
def phase_a(convention: str = "ch2", alpha: sp.Expr | None = None) -> PoleNetwork:
    """Phase A's network at rotor position ``(x, y)`` with its four independently driven poles.

    The magnetizing currents are ``alpha (I_0 +- u) sin(theta)``; ``alpha`` defaults to the
    derived ``|H(jw)|``.
    """
    amp = P["gamma"] * P["n"] * (magnetizing_circuit().alpha if alpha is None else alpha)
    currents = CONVENTIONS[convention](P["I_0"])
    mmfs = [pol * amp * i * sp.sin(theta) for pol, i in zip(PHASE_A_POLARITY, currents)]
    return pole_network(PHASE_A_ANGLES, mmfs)


@cache
def phase_b_direct(alpha: sp.Expr | None = None) -> PoleNetwork:
    """Phase B's network solved directly at its pole angles 45, 135, 225, 315 degrees.

    Phase B's four coils are in series and carry the bias ``I_0 cos(w t)`` only.
    """
    amp = P["gamma"] * P["n"] * (magnetizing_circuit().alpha if alpha is None else alpha)
    angles = [sp.pi / 4 + k * sp.pi / 2 for k in range(4)]
    mmfs = [pol * amp * P["I_0"] * sp.cos(theta) for pol in PHASE_A_POLARITY]
    return pole_network(angles, mmfs)


@cache
def phase_b_rotated(alpha: sp.Expr | None = None) -> tuple[sp.Expr, sp.Expr]:
    """Phase B's force through the thesis's route [3.22]-[3.31]: phase A's network with bias
    only, in axes rotated by 45 degrees, forces rotated back. Returns ``(f_Bx, f_By)``."""
    amp = P["gamma"] * P["n"] * (magnetizing_circuit().alpha if alpha is None else alpha)
    xB, yB = sp.symbols("x_B y_B", real=True)
    mmfs = [pol * amp * P["I_0"] * sp.cos(theta) for pol in PHASE_A_POLARITY]
    net = pole_network(PHASE_A_ANGLES, mmfs, xB, yB)
    c = sp.cos(sp.pi / 4)
    # [3.24]-[3.25]: x = x_B cos45 + y_B cos135, y = x_B sin45 + y_B sin135, inverted.
    to_B = {xB: c * (x + y), yB: c * (y - x)}
    fxB, fyB = net.f_x.subs(to_B), net.f_y.subs(to_B)
    return (c * fxB - c * fyB, c * fxB + c * fyB)


@cache
def combined_network(convention: str = "ch2", alpha: sp.Expr | None = None) -> PoleNetwork:
    """Both phases' eight poles in one network sharing the rotor node.

    The thesis (and :func:`bearing_forces`) solves each phase's four-pole network alone and adds
    the forces; physically all eight poles close through the same rotor, so each phase's flux
    also returns through the other phase's poles. The audit compares the two.
    """
    amp = P["gamma"] * P["n"] * (magnetizing_circuit().alpha if alpha is None else alpha)
    currents = CONVENTIONS[convention](P["I_0"])
    mmf_a = [pol * amp * i * sp.sin(theta) for pol, i in zip(PHASE_A_POLARITY, currents)]
    mmf_b = [pol * amp * P["I_0"] * sp.cos(theta) for pol in PHASE_A_POLARITY]
    angles = list(PHASE_A_ANGLES) + [sp.pi / 4 + k * sp.pi / 2 for k in range(4)]
    return pole_network(angles, mmf_a + mmf_b, factor_fluxes=False)


@dataclass(frozen=True)
class BearingForces:
    """Nonlinear force of one motor-bearing on the rotor, both phases.

    Attributes
    ----------
    f_A : (f_Ax, f_Ay) of phase A
    f_B : (f_Bx, f_By) of phase B
    f : total (f_x, f_y) as functions of ``x, y, u_x, u_y, theta`` and the parameters
    """

    f_A: tuple[sp.Expr, sp.Expr]
    f_B: tuple[sp.Expr, sp.Expr]
    f: tuple[sp.Expr, sp.Expr]


@cache
def bearing_forces(convention: str = "ch2", alpha: sp.Expr | None = None) -> BearingForces:
    """Total nonlinear bearing force; phase B by the direct network (checked against the
    thesis's rotation in the audit)."""
    A = phase_a(convention, alpha)
    B = phase_b_direct(alpha)
    return BearingForces((A.f_x, A.f_y), (B.f_x, B.f_y), (A.f_x + B.f_x, A.f_y + B.f_y))


@cache
def linearise(expr: sp.Expr, variables: Sequence[sp.Symbol] = (x, y, u_x, u_y)) -> tuple[sp.Expr, ...]:
    """Coefficients of the first-order Taylor expansion at the centred rotor, zero control.

    Cached, like the networks above: they are pure functions of immutable SymPy arguments,
    and the model, the stiffnesses and the audit ask for the same ones (``variables`` must
    then be a tuple).
    """
    out = []
    for v in variables:
        # A partial derivative at the origin only needs the restriction to the v axis,
        # which is far smaller than the full expression.
        on_axis = expr.subs({w: 0 for w in variables if w is not v})
        out.append(sp.factor(sp.cancel(sp.diff(on_axis, v).subs(v, 0))))
    return tuple(out)


def time_average(expr: sp.Expr) -> sp.Expr:
    """Average over one electrical period of an expression in ``sin(theta)``, ``cos(theta)``."""
    return sp.simplify(sp.integrate(sp.expand(expr), (theta, 0, 2 * sp.pi)) / (2 * sp.pi))
