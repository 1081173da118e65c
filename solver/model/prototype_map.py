"""The prototype's packed parameters (thesis names) as the parameters of its model package.

The prototype's runtime model is the general pipeline's package of the shipped machine file
``thesis.toml`` (:data:`mancal.model.shipped.PROTOTYPE_PACKAGE`); its users keep the thesis's
parameter names and packed order (:data:`THESIS_PARAMETERS`, the parameter file
``prototype.toml``). This module is the one place that says which thesis value each package
parameter takes (:data:`PACKAGE_SOURCES`, read from ``thesis.toml``'s comments):

- the rotor: ``rotor.mass = m``, ``rotor.I_xx``, ``rotor.I_yy``, ``rotor.I_zz``;
- the heights from the centre of gravity: ``a.position = a``, ``b.position = b`` (the
  motor-bearings), ``c.position = c``, ``d.position = d`` (the sensors), ``axial.position = g``
  with ``axial.stiffness = K_h`` and ``axial.damping = C_h`` (the superconducting bearing);
- the magnetizing circuit: ``excitation.w = w``, ``excitation.slip = sigma``, ``tau_r``,
  ``tau_mag``, ``pole_pairs``;
- every phase ``<bearing>.<phase>`` of both motor-bearings: ``gap = h``, ``mu0``,
  ``pole_area = S_a``, ``bias_current = I_0`` (``I_A = I_B``), ``turns_per_pole = gamma n``
  (the effective turns ``n_eq``), and ``fringing_factor = leakage_factor = 1`` (the thesis's
  network has neither fringing nor leakage).

:func:`package_vector` applies it to stacked packed vectors with three NumPy operations,
:func:`package_entries` to one vector of any element type (CasADi symbols).

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.model.shipped import prototype_numpy_model as pkg
>>> q = package_vector(mancal.pack(mancal.load_parameters("prototype")))
>>> q.shape, bool(np.array_equal(q, pkg.DEFAULTS))   # thesis.toml holds the prototype's values
((44,), True)
>>> PACKAGE_SOURCES["a.B.turns_per_pole"], PACKAGE_SOURCES["axial.position"]
(('gamma', 'n'), ('g',))
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.shipped import numpy_model as thesis_model, prototype_numpy_model as package_model

__all__ = ["THESIS_PARAMETERS", "PACKAGE_PARAMETERS", "PACKAGE_SOURCES", "package_source", "package_vector",
           "package_entries"]

#: Packed order of the thesis names (``mancal.generated.numpy_model.PARAMETERS``, 22 names).
THESIS_PARAMETERS: tuple[str, ...] = tuple(thesis_model.PARAMETERS)
#: Packed order of the package's names (``mancal.generated.prototype.numpy_model.PARAMETERS``, 44 names).
PACKAGE_PARAMETERS: tuple[str, ...] = tuple(package_model.PARAMETERS)

# Parameters outside the phases, by package name.
_GLOBAL: dict[str, tuple[str, ...]] = {
    "rotor.mass": ("m",), "rotor.I_xx": ("I_xx",), "rotor.I_yy": ("I_yy",), "rotor.I_zz": ("I_zz",),
    "excitation.w": ("w",), "excitation.slip": ("sigma",), "excitation.tau_r": ("tau_r",),
    "excitation.tau_mag": ("tau_mag",), "excitation.pole_pairs": ("pole_pairs",),
    "a.position": ("a",), "b.position": ("b",), "c.position": ("c",), "d.position": ("d",),
    "axial.position": ("g",), "axial.stiffness": ("K_h",), "axial.damping": ("C_h",),
}
# The parameters of each phase ``<bearing>.<phase>.<field>`` of the two motor-bearings.
_PHASE: dict[str, tuple[str, ...] | float] = {
    "gap": ("h",), "mu0": ("mu0",), "pole_area": ("S_a",), "bias_current": ("I_0",),
    "turns_per_pole": ("gamma", "n"), "fringing_factor": 1.0, "leakage_factor": 1.0,
}
_BEARINGS, _PHASES = ("a", "b"), ("A", "B")


def package_source(name: str) -> tuple[str, ...] | float:
    """What the package parameter ``name`` is in thesis terms.

    Parameters
    ----------
    name : str
        A parameter of the prototype's package (e.g. ``"b.A.turns_per_pole"``).

    Returns
    -------
    tuple of str or float
        The thesis names whose product it is (one name for most), or a constant.

    Raises
    ------
    ArgumentError
        A name the map does not know (a package regenerated with a parameter the thesis lacks).

    Examples
    --------
    >>> package_source("b.A.turns_per_pole"), package_source("a.A.leakage_factor")
    (('gamma', 'n'), 1.0)
    """
    if name in _GLOBAL:
        return _GLOBAL[name]
    bearing, _, rest = name.partition(".")
    phase, _, field = rest.partition(".")
    if bearing in _BEARINGS and phase in _PHASES and field in _PHASE:
        return _PHASE[field]
    raise ArgumentError(f"the prototype's model package has a parameter {name!r} that no thesis parameter "
                        "gives (mancal.model.prototype_map)")


#: ``package name -> (thesis names multiplied) or constant``, in the package's packed order.
PACKAGE_SOURCES: Mapping[str, tuple[str, ...] | float] = MappingProxyType(
    {name: package_source(name) for name in PACKAGE_PARAMETERS})


def _plan() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    # Index arrays of the gather, built once from PACKAGE_SOURCES: the first factor of each
    # column, the columns with a second factor and that factor, the constant columns and values.
    first, prod_cols, second, const_cols, consts = [], [], [], [], []
    for k, src in enumerate(PACKAGE_SOURCES.values()):
        if isinstance(src, float):
            first.append(0)
            const_cols.append(k)
            consts.append(src)
            continue
        first.append(THESIS_PARAMETERS.index(src[0]))
        if len(src) == 2:
            prod_cols.append(k)
            second.append(THESIS_PARAMETERS.index(src[1]))
    return (np.array(first, dtype=np.intp), np.array(prod_cols, dtype=np.intp), np.array(second, dtype=np.intp),
            np.array(const_cols, dtype=np.intp), np.array(consts, dtype=float))


_FIRST, _PROD_COLS, _SECOND, _CONST_COLS, _CONSTS = _plan()


def package_vector(P, where: str = "prototype") -> np.ndarray:
    """The package's packed vectors at stacked thesis-packed vectors ``P``.

    Parameters
    ----------
    P : array_like, shape (..., 22)
        Packed parameters in the order of :data:`THESIS_PARAMETERS` (SI).
    where : str
        Names the model in error messages.

    Returns
    -------
    ndarray, shape (..., 44)
        The same parameter sets in the order of :data:`PACKAGE_PARAMETERS` (SI); a product
        ``gamma n`` is the one rounding, the one the thesis pipeline's code makes as well.

    Raises
    ------
    ArgumentError
        ``P``'s last axis is not 22 long.

    Examples
    --------
    >>> import mancal
    >>> p = mancal.pack(mancal.load_parameters("prototype"))
    >>> q = package_vector(p)
    >>> float(q[PACKAGE_PARAMETERS.index("a.A.turns_per_pole")]), float(q[PACKAGE_PARAMETERS.index("axial.damping")])
    (99.0, 2.89)
    """
    P = np.asarray(P, dtype=float)
    k = len(THESIS_PARAMETERS)
    if P.ndim < 1 or P.shape[-1] != k:
        raise ArgumentError(f"{where}: packed parameter vectors must have a last axis of {k}, got shape {P.shape}")
    Q = P[..., _FIRST]
    Q[..., _PROD_COLS] *= P[..., _SECOND]
    Q[..., _CONST_COLS] = _CONSTS
    return Q


def package_entries(p: Sequence[Any]) -> list[Any]:
    """The package's parameters as expressions of one thesis-packed vector of any element type.

    The same map as :func:`package_vector`, entry by entry, for a vector that is not a NumPy
    array (CasADi symbols: a CasADi function of the thesis-packed parameters).

    Parameters
    ----------
    p : sequence, length 22
        Packed parameters in the order of :data:`THESIS_PARAMETERS` (floats or symbols).

    Returns
    -------
    list, length 44
        ``p``'s entries or their products, and floats for the constants, in the order of
        :data:`PACKAGE_PARAMETERS`.

    Raises
    ------
    ArgumentError
        ``p`` does not have 22 entries.

    Examples
    --------
    >>> import mancal
    >>> p = list(mancal.pack(mancal.load_parameters("prototype")))
    >>> q = package_entries(p)
    >>> len(q), float(q[PACKAGE_PARAMETERS.index("b.A.turns_per_pole")])
    (44, 99.0)
    """
    if len(p) != len(THESIS_PARAMETERS):
        raise ArgumentError(f"the prototype's packed parameters have {len(THESIS_PARAMETERS)} entries, got {len(p)}")
    out = []
    for src in PACKAGE_SOURCES.values():
        if isinstance(src, float):
            out.append(src)
            continue
        value = p[THESIS_PARAMETERS.index(src[0])]
        for name in src[1:]:
            value = value * p[THESIS_PARAMETERS.index(name)]
        out.append(value)
    return out
