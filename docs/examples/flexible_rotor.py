"""The ROSS example rotor: plant, non-collocated design, and ROSS's response of the collocated one.

Run: python docs/examples/flexible_rotor.py [OUT.png]   (needs: pip install 'mancal[ross]')

Prints the truncation, the designs (cost, spectral abscissa on the truncated and the full-order
plant) and the largest relative difference between mancal's and ROSS's synchronous responses,
and writes the comparison figure (default docs/_static/ross_comparison.png).
"""
from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import control
import numpy as np

import mancal
from mancal.cli.main import main as mancal_main
from mancal.interop.ross import (bearing_coefficients, channel_controller, comparison_figure, design_filtered_pd,
                                 example_rotor, ross_synchronous_response, rotor_plant, synchronous_response,
                                 to_ross_bearing)


def main(out: Path) -> None:
    import tempfile

    # The bearings: the shipped 8-pole machine's, derived and generated into a model package.
    package = Path(tempfile.mkdtemp()) / "eight_pole_rotor"
    if mancal_main(["derive", "--topology", "eight_pole_rotor", "--out", str(package)]) != 0:
        raise SystemExit("derive failed")
    system = mancal.load_system(package)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # ROSS's own numpy.matrix deprecation warnings
        for collocated in (False, True):
            ex = example_rotor(collocated=collocated)
            bearings = bearing_coefficients(system, ex.bearing_nodes)
            print(f"bearing coefficients per axis: k_s = {bearings[0].stiffness[0, 0]:.6g} N/m, "
                  f"k_i = {bearings[0].current_gain[0, 0]:.6g} N/A")
            plant = rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)
            d = design_filtered_pd(plant)
            print(f"{ex.description}\n  {plant.truncation}\n  filtered PD: kp = {d.theta[0]:.6g} A/m, "
                  f"kd = {d.theta[1]:.6g} A s/m, cost {d.start_cost:.6g} -> {d.cost:.6g}, abscissa "
                  f"{d.abscissa:.4g} 1/s (truncated), {d.full_order_abscissa:.4g} 1/s (full order)")
        K = channel_controller(d.controller, 0)
        table = np.linspace(2 * math.pi * 2, 2 * math.pi * 400, 1201)
        w = table[::10]
        node = ex.bearing_nodes[0]
        H_m = synchronous_response(plant.matrices, [K, K], ex.rotor, w, node, node)
        ambs = [to_ross_bearing(b, control.ss2tf(K), table) for b in bearings]
        H_r = ross_synchronous_response(ex.rotor, ambs, w, node, node)
        H_t = ross_synchronous_response(ex.rotor, ambs, w, node, node, tabulated=True)
    rel = np.abs(H_m - H_r) / np.abs(H_r)
    rel_t = np.abs(H_t - H_r) / np.abs(H_r)
    print(f"synchronous response at node {node}, {w.size} speeds: mancal vs ROSS (coefficients at each speed) "
          f"{rel.max():.2e}; ROSS's run_freq_response (spline-read table) vs the same {rel_t.max():.2e}")
    fig = comparison_figure(w, H_m, H_r, title="example rotor, collocated filtered PD: x-response at bearing A")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    default = Path(__file__).resolve().parents[1] / "_static" / "ross_comparison.png"
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else default)
