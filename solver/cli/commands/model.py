"""``mancal model``: the model at a parameter set, through the generated code."""
from __future__ import annotations

import argparse

import numpy as np

from mancal.cli.commands._common import add_system_argument, eigen_pairs, print_json, state_labels
from mancal.model.evaluate import magnetics
from mancal.model.bearing_report import loaded_figures
from mancal.model.package import bearing_figures
from mancal.model.systems import load_system

NAME = "model"
HELP = ("print the model (states and inputs, alpha, beta, k_p, k_i or a model package's bearing figures, A, B, "
        "open-loop eigenvalues)")
DESCRIPTION = """Print the design model x' = A x + B u of a system, naming its states and inputs.
A motor-bearing's states are x = [x_c, x_d, y_c, y_d, x_c', x_d', y_c', y_d']: horizontal
displacements (m) along x and y at the lower sensor c (height geometry.c) and the upper sensor
d (geometry.d), then their velocities (m/s); its inputs u = [a.u_x, b.u_x, a.u_y, b.u_y]: control
currents (A) along x and y of the lower bearing a and the upper bearing b. A matrix system's
states are named by its file ([signals] table), else q1..qp, q1'..qp' (second-order) or
x1..xn (state-space). A generated model package (--system DIR, from mancal derive --topology
FILE --out DIR) names its states and inputs in its manifest, and prints per bearing, at the
centre and bias: stiffness df/dq (2x2, N/m), current_gain df/du (N/A), inductance (H),
flux_density per pole (T), bias_force (N), load_capacity (N: the largest force in the weakest
direction with every pole at |B| <= B_sat), and the package's parameters by name (SI). A bias
whose flux density exceeds B_sat is refused, naming the bearing and the pole (exit 2). A package
whose machine states gravity or bearing loads is linearised at its loaded operating point (A, B
there): per bearing the operating control currents, each pole's flux density against B_sat, the
remaining load capacity in +x, -x, +y, -y (the largest extra force before a pole saturates or a
coil current reaches zero) and the stiffness and current gain there beside the centre's. Loads
beyond a bearing's capacity are refused, naming the bearing and the direction (exit 2)."""
ORDER = 20

#: What each motor-bearing state and input is (printed by ``mancal model``).
_PHYSICAL_LEGEND = (
    "x_c, y_c: displacement at the lower sensor c (geometry.c); x_d, y_d: at the upper sensor d "
    "(geometry.d); ' = time derivative; a.u_x, a.u_y: control currents of the lower bearing a "
    "(geometry.a); b.u_x, b.u_y: of the upper bearing b (geometry.b)")


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")


def model_dict(system) -> dict:
    """The model as plain data: the keys of ``mancal model --json``.

    ``states``/``inputs`` name the entries of ``x`` and ``u``; ``state_units``/``input_units``
    give their units (empty strings for a matrix system without a ``[signals]`` table).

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
    elif system.is_physical:
        mag = magnetics(system.parameters)
        out.update(alpha=mag.alpha, beta=mag.beta, k_p=mag.k_p, k_i=mag.k_i)
    out.update(states=list(system.state_names), state_units=list(system.state_units),
               inputs=list(system.input_names), input_units=list(system.input_units))
    out.update(A=system.A.tolist(), B=system.B.tolist(), eigenvalues=eigen_pairs(np.linalg.eigvals(system.A)))
    return out


def run(args: argparse.Namespace) -> int:
    system = load_system(args.system)
    data = model_dict(system)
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
