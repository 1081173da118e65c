"""A topology's numeric parameters: their values, units and long names (one home for the names).

The model's symbols have short names (``h``, ``A_k``, ``I_bias_c``, ...); a model package,
``mancal model --json`` and claims files use long ones (``gap``, ``pole_area_k``,
``bias_current_c``, ...). :data:`LONG_NAMES`, :data:`LONG_STEMS` and :func:`long_name` are the
one map between them.
"""
from __future__ import annotations

from mancal.errors import ArgumentError
from mancal.model.topology import Topology

__all__ = ["parameter_values", "parameter_units", "parameter_aliases", "parameter_figure", "long_name",
           "LONG_NAMES", "LONG_STEMS", "UNITS"]


def parameter_values(topology: Topology, uniform: bool = False) -> dict[str, float]:
    """The topology's numeric parameters by symbol name (SI), in :attr:`TopologyModel.parameters` order.

    Names: ``h`` (gap, m), ``mu0`` (H/m), ``k_fringe``, ``k_leak`` (factors), ``P_leak`` (the
    leakage permeance between neighbouring tips, H; only with ``magnetic.leakage_permeance``),
    ``R_yoke`` (the whole yoke ring's reluctance ``length / (mu0 mu_r area)``, 1/H; only with a
    ``[yoke]``), per pole ``A_k`` (m^2), ``N_k`` and (with a pole body) ``R_fe_k`` (1/H), per coil
    ``I_bias_c`` (A) (``k``, ``c`` 0-based positions in the file). With ``uniform=True``
    (identical poles, one bias current) the per-pole and per-coil names become the shared
    ``A``, ``N`` and ``I_bias`` (see :func:`parameter_aliases` for their long names ``gap``,
    ``pole_area``, ``turns_per_pole``, ``bias_current``).

    Raises
    ------
    ArgumentError
        ``uniform=True`` but the poles' areas or turns, or the coils' biases, differ.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> vals = parameter_values(load_topology("three_pole"))
    >>> vals["h"], vals["N_0"], vals["I_bias_2"]
    (0.0005, 120.0, 2.0)
    >>> list(parameter_values(load_topology("eight_pole"), uniform=True))
    ['h', 'mu0', 'k_fringe', 'k_leak', 'A', 'N', 'I_bias']
    """
    t = topology
    out: dict[str, float] = {"h": t.gap, "mu0": t.mu0, "k_fringe": t.fringing_factor,
                             "k_leak": t.leakage_factor}
    if t.leakage_permeance is not None:
        out["P_leak"] = t.leakage_permeance
    if t.yoke is not None:
        out["R_yoke"] = t.yoke.length / (t.mu0 * t.yoke.mu_r * t.yoke.area)
    if uniform:
        for key, vals in (("A", {p.area for p in t.poles}), ("N", {p.turns for p in t.poles}),
                          ("I_bias", {c.bias for c in t.coils})):
            if len(vals) != 1:
                raise ArgumentError(f"uniform: {t.source} has different values of {key} "
                                    f"({', '.join(map(repr, sorted(vals)))})")
            out[key] = vals.pop()
    for k, pole in enumerate(t.poles):
        if not uniform:
            out[f"A_{k}"] = pole.area
            out[f"N_{k}"] = pole.turns
        if pole.iron is not None:
            out[f"R_fe_{k}"] = pole.iron.length / (t.mu0 * pole.iron.mu_r * pole.iron.area)
    if not uniform:
        for c, coil in enumerate(t.coils):
            out[f"I_bias_{c}"] = coil.bias
    return out


#: SI unit of each parameter name (per-pole and per-coil names by their stem).
UNITS = {"h": "m", "mu0": "H/m", "k_fringe": "1", "k_leak": "1", "P_leak": "H", "R_yoke": "1/H",
          "A": "m^2", "N": "1", "I_bias": "A", "R_fe": "1/H", "R_coil": "ohm"}


def parameter_units(topology: Topology, uniform: bool = False) -> dict[str, str]:
    """SI unit of every parameter of :func:`parameter_values`, by symbol name, in the same order.

    Turns and factors are ``"1"``; reluctances ``"1/H"``; the leakage permeance ``"H"``.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> units = parameter_units(load_topology("three_pole"))
    >>> units["h"], units["A_0"], units["N_0"], units["I_bias_1"]
    ('m', 'm^2', '1', 'A')
    """
    out = {}
    for name in parameter_values(topology, uniform):
        base = name if name in UNITS else name.rsplit("_", 1)[0]
        out[name] = UNITS[base]
    return out


#: Long names of the shared parameter symbols (those of ``mancal model --json`` and of model
#: packages, without the bearing prefix), and of the per-pole and per-coil ones by their stem.
#: ``R_coil`` (the coils' resistance, ohm) is no parameter of the reluctance network: a model
#: package of DC coils adds it for the coil equation (one shared, or one per coil).
LONG_NAMES = {"h": "gap", "mu0": "mu0", "k_fringe": "fringing_factor", "k_leak": "leakage_factor",
              "P_leak": "leakage_permeance", "R_yoke": "yoke_reluctance", "A": "pole_area",
              "N": "turns_per_pole", "I_bias": "bias_current", "R_coil": "coil_resistance"}
LONG_STEMS = {"A": "pole_area", "N": "turns", "I_bias": "bias_current", "R_fe": "iron_reluctance",
              "R_coil": "coil_resistance"}


def long_name(name: str) -> str:
    """The long name of a parameter symbol's name: ``h`` -> ``gap``, ``A_3`` -> ``pole_area_3``.

    Parameters
    ----------
    name : str
        A key of :func:`parameter_values`.

    Returns
    -------
    str
        As a model package and ``mancal model --json`` name it (without a bearing prefix).

    Raises
    ------
    ArgumentError
        ``name`` is not a parameter name of a topology's model.

    Examples
    --------
    >>> long_name("h"), long_name("A_3"), long_name("N"), long_name("I_bias_1")
    ('gap', 'pole_area_3', 'turns_per_pole', 'bias_current_1')
    """
    if name in LONG_NAMES:
        return LONG_NAMES[name]
    stem, _, k = name.rpartition("_")
    if stem in LONG_STEMS and k.isdigit():
        return f"{LONG_STEMS[stem]}_{k}"
    raise ArgumentError(f"{name!r} is not a parameter name of a topology's model; known: "
                        f"{', '.join(LONG_NAMES)} and per pole or coil {', '.join(s + '_k' for s in LONG_STEMS)}")


def parameter_aliases(topology: Topology, uniform: bool = False) -> dict[str, str]:
    """Long names of the model's parameter symbols: ``{long name: symbol name}``, every parameter.

    The long names are the topology's parameter names as a model package and ``mancal model
    --json`` write them (:data:`LONG_NAMES`; per pole ``pole_area_k``, ``turns_k``,
    ``iron_reluctance_k``, per coil ``bias_current_c``), so an expression in them (a claim) can be
    turned into one in the model's symbols and back.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> parameter_aliases(load_topology("eight_pole"), uniform=True)
    {'gap': 'h', 'mu0': 'mu0', 'fringing_factor': 'k_fringe', 'leakage_factor': 'k_leak',
     'pole_area': 'A', 'turns_per_pole': 'N', 'bias_current': 'I_bias'}
    >>> list(parameter_aliases(load_topology("three_pole")))[4:7]
    ['pole_area_0', 'turns_0', 'pole_area_1']
    """
    # parameter_values refuses differing poles with uniform
    return {long_name(name): name for name in parameter_values(topology, uniform)}


def parameter_figure(topology: Topology) -> dict[str, float]:
    """The ``parameters`` figure of a bearing: every numeric parameter of the topology by name (SI).

    Keys, in this order:

    - ``gap`` (m), ``B_sat`` (T), ``mu0`` (H/m), ``fringing_factor``, ``leakage_factor`` and,
      when the file has them, ``leakage_permeance`` (H), ``yoke_length`` (m), ``yoke_area``
      (m^2), ``yoke_mu_r``;
    - when all poles have one face area: ``pole_area`` (m^2); one number of turns:
      ``turns_per_pole``; when all coils have one bias: ``bias_current`` (A); when all poles
      have identical bodies:
      ``pole_iron_length``, ``pole_iron_area``, ``pole_iron_mu_r``;
    - always, each pole's and coil's own: ``poles[k].area``, ``poles[k].turns``,
      ``poles[k].iron.length`` / ``.area`` / ``.mu_r`` and ``coils[c].bias``, named like the
      file's keys.

    Pole angles, polarities and control coefficients are the topology's structure (exact
    numbers in the derivation, not parameters); they are not listed.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> fig = parameter_figure(load_topology("eight_pole"))
    >>> fig["gap"], fig["pole_area"], fig["turns_per_pole"], fig["bias_current"], fig["B_sat"]
    (0.0005, 0.0008, 120.0, 2.0, 1.2)
    >>> fig["poles[3].turns"], fig["coils[1].bias"]
    (120.0, 2.0)
    """
    t = topology
    out: dict[str, float] = {"gap": t.gap, "B_sat": t.B_sat, "mu0": t.mu0,
                             "fringing_factor": t.fringing_factor, "leakage_factor": t.leakage_factor}
    if t.leakage_permeance is not None:
        out["leakage_permeance"] = t.leakage_permeance
    if t.yoke is not None:
        out.update(yoke_length=t.yoke.length, yoke_area=t.yoke.area, yoke_mu_r=t.yoke.mu_r)
    if len({p.area for p in t.poles}) == 1:
        out["pole_area"] = t.poles[0].area
    if len({p.turns for p in t.poles}) == 1:
        out["turns_per_pole"] = t.poles[0].turns
    if len({c.bias for c in t.coils}) == 1:
        out["bias_current"] = t.coils[0].bias
    irons = {p.iron for p in t.poles}
    if len(irons) == 1 and t.poles[0].iron is not None:
        iron = t.poles[0].iron
        out.update(pole_iron_length=iron.length, pole_iron_area=iron.area, pole_iron_mu_r=iron.mu_r)
    for k, pole in enumerate(t.poles):
        out[f"poles[{k}].area"] = pole.area
        out[f"poles[{k}].turns"] = pole.turns
        if pole.iron is not None:
            out[f"poles[{k}].iron.length"] = pole.iron.length
            out[f"poles[{k}].iron.area"] = pole.iron.area
            out[f"poles[{k}].iron.mu_r"] = pole.iron.mu_r
    for c, coil in enumerate(t.coils):
        out[f"coils[{c}].bias"] = coil.bias
    return out

