"""SymPy symbols of every model parameter, and the packed parameter order.

The packed order :data:`PARAMETERS` is the contract between ``derive`` and the runtime: the
generated functions take a parameter vector ``p`` with ``p[..., k]`` the value of
``PARAMETERS[k]``. Names match the fields of :class:`mancal.model.params.MotorBearingParameters`.
"""
from __future__ import annotations

import sympy as sp

__all__ = ["PARAMETERS", "PARAMETER_DOCS", "P", "parameter_symbols"]

#: Packed parameter order, with units and meaning (documented in the generated modules).
PARAMETER_DOCS: tuple[tuple[str, str], ...] = (
    ("a", "m, height of the lower motor-bearing above the centre of gravity"),
    ("b", "m, height of the upper motor-bearing"),
    ("c", "m, height of the lower sensor"),
    ("d", "m, height of the upper sensor"),
    ("g", "m, height of the axial (superconducting) bearing"),
    ("m", "kg, rotor mass"),
    ("I_xx", "kg m^2, transverse inertia about x"),
    ("I_yy", "kg m^2, transverse inertia about y"),
    ("I_zz", "kg m^2, polar inertia"),
    ("K_h", "N/m, horizontal stiffness of the axial bearing"),
    ("C_h", "N s/m, horizontal damping of the axial bearing"),
    ("gamma", "winding factor (n_eq = gamma n)"),
    ("n", "turns per pole"),
    ("h", "m, nominal air gap"),
    ("S_a", "m^2, pole face area"),
    ("I_0", "A, bias current amplitude I_A = I_B"),
    ("mu0", "H/m, vacuum permeability"),
    ("tau_r", "s, rotor time constant L_r/R_r"),
    ("tau_mag", "s, magnetizing time constant L_mag/R_r"),
    ("w", "rad/s, electrical frequency"),
    ("sigma", "slip"),
    ("pole_pairs", "pole pairs of the motor winding"),
)
PARAMETERS: tuple[str, ...] = tuple(name for name, _ in PARAMETER_DOCS)

_POSITIVE = {"m", "I_xx", "I_yy", "I_zz", "gamma", "n", "h", "S_a", "I_0", "mu0", "tau_r",
             "tau_mag", "w", "sigma", "pole_pairs"}
_NONNEG = {"K_h", "C_h"}


def parameter_symbols() -> dict[str, sp.Symbol]:
    """Fresh symbols for every packed parameter, with the sign assumptions they satisfy."""
    out = {}
    for name in PARAMETERS:
        if name in _POSITIVE:
            out[name] = sp.Symbol(name, positive=True)
        elif name in _NONNEG:
            out[name] = sp.Symbol(name, nonnegative=True)
        else:
            out[name] = sp.Symbol(name, real=True)
    return out


#: The shared parameter symbols, by name. Symbols are immutable, so sharing them is safe.
P: dict[str, sp.Symbol] = parameter_symbols()


def sympy_series() -> str:
    """The SymPy release series the generated code is tied to, as the ``derive`` extra pins it.

    Generated text is byte-identical within one minor series (``1.14.x``), not across them, so
    the header records ``1.14.x``: a patch release must not make ``--check`` fail.
    """
    major, minor = sp.__version__.split(".")[:2]
    return f"{major}.{minor}.x"
