"""``mancal model``: the model at a parameter set, through the generated code."""
from __future__ import annotations

import argparse

import numpy as np

from mancal.cli.commands._common import eigen_pairs, print_json, state_labels
from mancal.cli.commands.model_args import DEFAULT_V_BUS
from mancal.errors import ArgumentError
from mancal.model.evaluate import magnetics
from mancal.model.bearing_report import loaded_figures
from mancal.model.package import bearing_figures
from mancal.model.systems import load_system

#: What each motor-bearing state and input is (printed by ``mancal model``).
_PHYSICAL_LEGEND = (
    "x_c, y_c: displacement at the lower sensor c (geometry.c); x_d, y_d: at the upper sensor d "
    "(geometry.d); ' = time derivative; a.u_x, a.u_y: control currents of the lower bearing a "
    "(geometry.a); b.u_x, b.u_y: of the upper bearing b (geometry.b)")


def model_dict(system, v_bus: float = DEFAULT_V_BUS) -> dict:
    """The model as plain data: the keys of ``mancal model --json``.

    ``states``/``inputs`` name the entries of ``x`` and ``u``; ``state_units``/``input_units``
    give their units (empty strings for a matrix system without a ``[signals]`` table). A
    model package of DC coils adds ``coils``: per input channel the :func:`coil_channel_dict`
    figures at the bus voltage ``v_bus`` (V).

    Examples
    --------
    >>> import mancal
    >>> d = model_dict(mancal.load_system("academic"))
    >>> d["states"], d["inputs"], len(d["eigenvalues"])
    (['q1', 'q2', "q1'", "q2'"], ['u1', 'u2'], 4)
    """
    out: dict = {}
    if getattr(system, "is_package", False):
        pkg = system.parameters.package
        out.update(package=str(pkg.path), parameters=system.parameters.as_dict(),
                   parameter_units=dict(zip(pkg.parameter_names, pkg.parameter_units)),
                   bearings=[b.to_dict() for b in bearing_figures(system)])
        loaded = loaded_figures(system)
        if loaded:
            out.update(operating_point={"inputs": dict(zip(system.input_names,
                                                           system.plant.operating_input.tolist())),
                                        "bearings": [b.to_dict() for b in loaded]})
        coils = system.plant.coils
        if coils is not None:
            out["coils"] = [coil_channel_dict(ch, v_bus) for ch in coils.channels()]
    elif system.is_physical:
        mag = magnetics(system.parameters)
        out.update(alpha=mag.alpha, beta=mag.beta, k_p=mag.k_p, k_i=mag.k_i)
    out.update(states=list(system.state_names), state_units=list(system.state_units),
               inputs=list(system.input_names), input_units=list(system.input_units))
    out.update(A=system.A.tolist(), B=system.B.tolist(), eigenvalues=eigen_pairs(np.linalg.eigvals(system.A)))
    return out


def coil_channel_dict(channel, v_bus: float) -> dict:
    """One input channel's coil figures as plain data (SI units), with its slew rate at ``v_bus``.

    Parameters
    ----------
    channel : mancal.model.coils.CoilChannel
    v_bus : float
        Bus voltage (V).

    Returns
    -------
    dict
        ``input``, ``bearing``, ``coils``, ``inductance`` (H), ``resistance`` (ohm),
        ``time_constant`` (s), ``corner_hz`` (Hz), ``back_emf`` (V s/m, along x and y),
        ``bias_voltage`` (V), ``coupling``, ``v_bus`` (V) and ``slew_rate`` (A/s).

    Raises
    ------
    ArgumentError
        ``v_bus`` does not exceed the channel's bias drop (naming ``--v-bus``).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.model.coils import CoilChannel
    >>> ch = CoilChannel(input="a.u_x", bearing="a", coils=("x+", "x-"), control=np.array([1.0, -1.0]),
    ...                  inductance=0.05, resistance=0.5, back_emf=np.array([200.0, 0.0]),
    ...                  bias_voltage=1.0, coupling=0.0)
    >>> coil_channel_dict(ch, 101.0)["slew_rate"]
    2000.0
    """
    if not v_bus > channel.bias_voltage:
        raise ArgumentError(f"--v-bus {v_bus:g} V does not exceed the {channel.bias_voltage:.4g} V bias drop "
                            f"R I_0 of {channel.input}'s coils: the bus cannot hold the bias current")
    return {"input": channel.input, "bearing": channel.bearing, "coils": list(channel.coils),
            "inductance": channel.inductance, "resistance": channel.resistance,
            "time_constant": channel.time_constant, "corner_hz": channel.corner / (2.0 * np.pi),
            "back_emf": channel.back_emf.tolist(), "bias_voltage": channel.bias_voltage,
            "coupling": channel.coupling, "v_bus": float(v_bus), "slew_rate": channel.slew_rate(v_bus)}


def run(args: argparse.Namespace) -> int:
    system = load_system(args.system)
    if args.v_bus is not None and getattr(getattr(system, "plant", None), "coils", None) is None:
        raise ArgumentError(f"--v-bus applies to a model package of DC coils; system {system.name!r} has no coil "
                            "data (mancal derive --topology FILE --out DIR writes one)")
    data = model_dict(system, DEFAULT_V_BUS if args.v_bus is None else args.v_bus)
    if args.json:
        print_json(data)
        return 0
    states, inputs = state_labels(system)
    print(f"system: {system.name} ({system.n} states, {system.m} inputs)")
    print(f"  states x = [{', '.join(states)}]")
    print(f"  inputs u = [{', '.join(inputs)}]")
    if getattr(system, "is_package", False):
        _print_package(system, data)
    elif system.is_physical:
        print(f"  ({_PHYSICAL_LEGEND})")
        p = system.parameters
        print(f"  alpha = {data['alpha']:.6g}   (dimensionless: |H(jw)| at w = {p.w:.6g} rad/s, sigma = {p.sigma:g})")
        print(f"  beta  = {data['beta']:.6g} rad ({np.degrees(data['beta']):.4g} deg)")
        print(f"  k_p   = {data['k_p']:.6g} N/m   (bearing stiffness 2 k_p = {2 * data['k_p']:.6g} N/m)")
        print(f"  k_i   = {data['k_i']:.6g} N/A")
        for key, value in getattr(p, "acknowledged", ()):
            print(f"  note: {key} = {value:g} is outside its plausible range, acknowledged by the parameter "
                  f"file ([acknowledged]; see mancal audit)")
    with np.printoptions(precision=5, linewidth=130, suppress=False):
        # Entry (i, j) is in units of x_i' per unit of x_j (per unit of u_j for B): 1/s and 1/s^2
        # on a motor-bearing's positions and velocities, m/(s^2 A) for its inputs.
        units = system.is_physical or any(system.state_units)
        print("A (units of x_i' per unit of x_j) =" if units else "A =")
        print(system.A)
        print("B (units of x_i' per unit of u_j) =" if units else "B =")
        print(system.B)
    print("open-loop eigenvalues (1/s):" if system.is_physical else "open-loop eigenvalues:")
    for re, im in data["eigenvalues"]:
        print(f"  {re: .6g} {'+' if im >= 0 else '-'} {abs(im):.6g}j")
    return 0


def _print_package(system, data: dict) -> None:
    print(f"  model package {data['package']}")
    units = data["parameter_units"]
    print("  parameters: " + ", ".join(f"{k} = {v:.6g}{' ' + units[k] if units.get(k) not in (None, '', '1') else ''}"
                                       for k, v in data["parameters"].items()))
    with np.printoptions(precision=5, linewidth=130, suppress=False):
        for b in data["bearings"]:
            print(f"  bearing {b['name']}:")
            print(f"    stiffness df/dq (N/m) = {np.array2string(np.asarray(b['stiffness']), prefix=' ' * 28)}")
            print(f"    current gain df/du (N/A) = {np.array2string(np.asarray(b['current_gain']), prefix=' ' * 31)}")
            print(f"    inductance (H) = {np.array2string(np.asarray(b['inductance']), prefix=' ' * 21)}")
            print(f"    flux density at bias (T) = {np.array2string(np.asarray(b['flux_density']))}"
                  f"  (B_sat = {b['B_sat']:g} T)")
            print(f"    bias force (N) = {np.array2string(np.asarray(b['bias_force']))}")
            print(f"    load capacity = {b['load_capacity']:.6g} N (weakest direction, |B| <= B_sat, over "
                  f"{b['load_capacity_over']})")
    if "operating_point" in data:
        _print_loaded(data)
    if "coils" in data:
        _print_coils(data["coils"])


def _print_coils(channels: list[dict]) -> None:
    """The coil figures' section of ``mancal model``: one line per input channel."""
    print(f"  coils per input channel (centre and bias; slew rate (V_bus - R I_0)/L at V_bus = "
          f"{channels[0]['v_bus']:g} V):")
    for c in channels:
        coupling = f", coupling {c['coupling']:.3g}" if c["coupling"] > 1e-12 else ""
        print(f"    {c['input']} (coils {', '.join(c['coils'])}): L = {1e3 * c['inductance']:.4g} mH, "
              f"R = {c['resistance']:.4g} ohm, L/R = {1e3 * c['time_constant']:.4g} ms "
              f"(corner {c['corner_hz']:.4g} Hz), R I_0 = {c['bias_voltage']:.4g} V, "
              f"k_e = ({c['back_emf'][0]:.4g}, {c['back_emf'][1]:.4g}) V s/m, "
              f"slew rate {c['slew_rate']:.4g} A/s{coupling}")


def _print_loaded(data: dict) -> None:
    """The loaded operating point's section of ``mancal model``."""
    op = data["operating_point"]
    print("  loaded operating point (rotor at the centre; A, B above are linearised here):")
    print("    operating inputs: " + ", ".join(f"{k} = {v:.6g} A" for k, v in op["inputs"].items()))
    with np.printoptions(precision=5, linewidth=130, suppress=False):
        for b in op["bearings"]:
            flux = np.asarray(b["flux_density"])
            print(f"    bearing {b['name']}: coil currents (A) = {np.array2string(np.asarray(b['currents']))}, "
                  f"force (N) = {np.array2string(np.asarray(b['force']))}")
            print(f"      pole flux density (T) = {np.array2string(flux)}  (max |B| = {np.max(np.abs(flux)):.4g} T "
                  f"= {100 * np.max(np.abs(flux)) / b['B_sat']:.1f} % of B_sat = {b['B_sat']:g} T)")
            print("      remaining load capacity (N): " + ", ".join(f"{d} {v:.6g}" for d, v in b["capacity"].items()))
            for d, why in b["capacity_limit"].items():
                print(f"        {d}: {why}")
            for key, label in (("stiffness", "stiffness df/dq (N/m)"), ("current_gain", "current gain df/du (N/A)")):
                here, centre = np.asarray(b[key]), np.asarray(b[key + "_centre"])
                print(f"      {label}: loaded {np.array2string(here, prefix=' ' * 8)}")
                print(f"        centre {np.array2string(centre, prefix=' ' * 8)}")
