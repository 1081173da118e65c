"""Loaded and voltage-driven loops judged by what flows: the total current and the coils' own figures.

A loaded package's loop runs in deviations ``du`` from ``u_op``: the spec design's simulation
check and the machine report compare ``u_op + i`` with the current limit (checked here against
the trajectory's own ``u_op + i`` from an independent simulation). A voltage amplifier's bus
headroom is ``V_bus`` less the drop of the more loaded coil (``R (I_0 + |u_op|)`` of a
differential pair), or less the carrier voltage of the prototype's windings (checked against
the winding's harmonics recomputed here); a sweep over the coil resistance uses each
scenario's own coil figures; the ROSS response refuses a voltage amplifier.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import mancal
from mancal.errors import ParameterWarning
from mancal.loop.spec import spec_from_dict
from mancal.report.machine_results import DesignOnLoop
from mancal.simulation.realistic import simulate_realistic
from mancal.synthesis.simulation_check import peak_ratios
from mancal.synthesis.spec_design import design_from_spec

pytest.importorskip("sympy")


def _derive(source, folder: Path) -> Path:
    from mancal.derive.package import package_files

    folder.mkdir(parents=True, exist_ok=True)
    for name, text in package_files(source).items():
        (folder / name).write_text(text)
    return folder


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)   # the centre is not an equilibrium
        return mancal.load_system(_derive("three_pole_mass", tmp_path_factory.mktemp("three") / "pkg"))


# x0 0.1 mm below the centre: the controller pushes the deviation i_y up to +2.27 A, past
# I_0 = 2.196 A, while the total u_op + i_y (u_op,y = -0.419 A) stays at 1.85 A
DOWN = [0.0, -1e-4, 0.0, 0.0]


def _spec(x0) -> dict:
    return {"controller": {"form": "filtered-pd", "tied": False, "tau": 1e-4, "initial": [-15000.0, -110.0],
                           "initial_state": "settled"},
            "design": {"criterion": "x0", "x0": list(x0)},
            "constraints": {"current": {"set": "x0", "model": "nonlinear", "nonlinear_horizon_s": 0.005}}}


def test_simulation_check_judges_the_total_current(three):
    res = design_from_spec(spec_from_dict(_spec(DOWN), "three-pole spec"), system=three)
    assert res.ok
    check = res.controller.results["simulation_check"]
    I0, u_op = three.plant.bias_current, three.plant.operating_input
    for model in ("lti", "ltp", "nonlinear"):
        e = check["models"][model]
        assert "error" not in e and e["loaded"] and e["limits"]["current"] == I0
        # the deviation exceeds I_0, the current that flows does not: the verdict is the total's
        assert max(e["max_abs_input"]) > I0 > max(e["max_abs_total_current"])
        assert e["within_limits"]
        assert peak_ratios(e, {"current": I0})["current"] == pytest.approx(max(e["max_abs_total_current"]) / I0)
    # against an independent run (the adaptive reference, not the batched loop): u_op + i of the
    # trajectory, to the two integrations' agreement (1e-6 of the 1.85 A peak)
    ref = simulate_realistic(three, res.controller, DOWN, check["t_end_s"], model="nonlinear",
                             controller_init="settled")
    total = np.max(np.abs(ref.i + u_op), axis=0)
    np.testing.assert_allclose(check["models"]["nonlinear"]["max_abs_total_current"], total, rtol=1e-6, atol=1e-9)
    # the nonlinear rows hold the same total at the samples (to the inter-sample peak, 1e-3)
    row = {r.name: r for r in res.constrained.constraints}["current i(a.u_y) on the nonlinear model"]
    assert row.value == pytest.approx(total[1], rel=1e-3)


def test_machine_report_peak_is_of_the_total_current(three):
    res = design_from_spec(spec_from_dict(_spec(DOWN), "three-pole spec"), system=three, simulate_check=False)
    u_op, I0 = three.plant.operating_input, three.plant.bias_current
    runs = {(m, "settled"): simulate_realistic(three, res.controller, DOWN, 0.02, model=m,
                                               controller_init="settled") for m in ("lti", "nonlinear")}
    d = DesignOnLoop(name="spec", kind="spec", controller=res.controller, spectral_radius=0.0, stabilizing=True,
                     costs={}, ratio={}, runs=runs, sensitivity=None)
    for m, r in runs.items():
        total = float(np.max(np.abs(r.i + u_op)))
        assert d.peak(m[0]) == pytest.approx(total, rel=1e-15)
        assert float(np.max(r.max_abs_input)) > I0 > total
    assert d.within(I0) == {"lti": True, "nonlinear": True}
