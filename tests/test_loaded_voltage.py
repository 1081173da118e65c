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

import json
import warnings

import numpy as np
import pytest

import mancal
from mancal.cli.commands.design import amplifier_figures, amplifier_text
from mancal.errors import ArgumentError, ParameterError, ParameterWarning
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.plant import coil_figures
from mancal.loop.spec import spec_from_dict
from mancal.model.machine import MACHINE_DIR
from mancal.report.machine_results import DesignOnLoop
from mancal.simulation.fast_realistic import simulate_realistic_batch
from mancal.simulation.realistic import simulate_realistic
from mancal.synthesis.simulation_check import peak_ratios
from mancal.synthesis.spec_design import design_from_spec

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)   # the centre is not an equilibrium
        return mancal.load_system(write_package("three_pole_mass", tmp_path_factory.mktemp("three") / "pkg"))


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


# ----------------------------------------------------------------------------- the bus headroom

@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    """eight_pole_horizontal with 400 N downwards on bearing a: a.u_op = 1.026 A of the 2 A bias."""
    tmp = tmp_path_factory.mktemp("heavy")
    head = 'name = "a"\nposition = -0.15    # m\n'
    text = (MACHINE_DIR / "eight_pole_horizontal.toml").read_text().replace(
        'name = "eight_pole_horizontal"', 'name = "heavy"')
    assert head in text
    (tmp / "heavy.toml").write_text(text.replace(head, f"{head}load = [0.0, -400.0]\n"))
    return mancal.load_system(write_package(tmp / "heavy.toml", tmp / "heavy"))


HEAVY_X0 = [0, 0, -1e-4, 0, 0, 0, 0, 0]


def _heavy_spec(bus: float, limit: float | None = None):
    volt = {"set": "x0", "horizon_s": 0.02} | ({} if limit is None else {"limit": limit})
    return spec_from_dict({"controller": {"form": "pd2p", "tau": 1e-4, "initial_state": "settled",
                                          "initial": [-8282.0, -11.08]},
                           "loop": {"amplifier": {"kind": "voltage", "bus_voltage": bus}},
                           "design": {"criterion": "trace", "x0": HEAVY_X0},
                           "constraints": {"voltage": volt}}, "heavy voltage spec")


@pytest.mark.parametrize("resistance", [None, 1.5])
def test_headroom_of_a_loaded_pair_is_left_by_the_more_loaded_coil(heavy, resistance):
    """A differential pair carrying ``I_0 +- (u_op + i)``: the coil with ``I_0 + |u_op|`` takes
    ``R (I_0 + |u_op|)`` of the bus (the model's resistance, or the spec's)."""
    u_op, I0 = heavy.plant.operating_input, heavy.plant.bias_current
    c = coil_figures(heavy, VoltageAmplifierSpec(bus_voltage=150.0, resistance=resistance))
    R = np.full(4, 0.6 if resistance is None else resistance)     # the 8-pole coil's 0.6 ohm
    np.testing.assert_allclose(c.resistance, R, rtol=1e-12)
    # rounding of a few operations on the coil currents: 1e-12
    np.testing.assert_allclose(c.bias_drop, R * (I0 + np.abs(u_op)), rtol=1e-12)
    np.testing.assert_allclose(c.headroom, 150.0 - R * (I0 + np.abs(u_op)), rtol=1e-12)
    assert c.drop_name == "bias voltage" and abs(u_op[2]) > 1.0
    _, lines = amplifier_text(amplifier_figures(heavy, VoltageAmplifierSpec(bus_voltage=150.0,
                                                                            resistance=resistance)))
    assert f"headroom V_bus - bias voltage = {150.0 - R[0] * (I0 + u_op[2]):.5g}..{150.0 - R[0] * I0:.5g} V" in lines[1]


def test_voltage_rows_of_a_loaded_plant_keep_the_loaded_coil_within_the_bus(heavy):
    u_op, I0 = heavy.plant.operating_input, heavy.plant.bias_current
    room = 400.0 - 0.6 * (I0 + abs(u_op[2]))               # a.u_y's loaded coil: 398.18 V
    # the free design asks 414.8 V of a.u_y: the default rows (the smallest headroom) are active
    res = design_from_spec(_heavy_spec(400.0), system=heavy, simulate_check=False)
    assert res.ok
    rows = {r.name: r for r in res.constrained.constraints}
    assert rows["coil voltage v(a.u_y)"].limit == pytest.approx(room, rel=1e-12)
    assert rows["coil voltage v(a.u_y)"].active
    run = simulate_realistic_batch(heavy, res.controller, [HEAVY_X0], 0.02, model="nonlinear",
                                   substeps=16).trajectory(0)
    assert run.voltage_headroom[2] == pytest.approx(room, rel=1e-12)
    # the nonlinear loop asks a little more than the linearisation's row and the clip holds it at
    # the loaded coil's headroom (the rows' limit, to IPOPT's 1e-6 feasibility tolerance)
    assert run.max_abs_voltage[2] == pytest.approx(room, rel=1e-6)
    # 2 V under the loaded headroom: no clip at all (a limit of R I_0's 398.8 V would have been over it)
    res = design_from_spec(_heavy_spec(400.0, room - 2.0), system=heavy, simulate_check=False)
    run = simulate_realistic_batch(heavy, res.controller, [HEAVY_X0], 0.02, model="nonlinear",
                                   substeps=16).trajectory(0)
    # the rows hold on the linearisation; 0.1 mm off the loaded point the nonlinear loop's peak
    # differs from it by 2e-4 here: 1e-3, and below the headroom with room to spare
    assert run.max_abs_voltage[2] == pytest.approx(room - 2.0, rel=1e-3) and run.max_abs_voltage[2] < room - 1.0
    assert not [e for e in run.events if e.kind == "voltage"] and run.to_dict()["within_bus_voltage"]


def _alpha_beta(p) -> complex:
    """``H(jw) = i_mag / i_e``: current division between ``L_mag`` and the rotor branch
    ``R_r/sigma + jw L_r`` (tests/test_prototype_voltage.py)."""
    jw = 1j * p.w
    return (1 / p.sigma + jw * p.tau_r) / (1 / p.sigma + jw * (p.tau_r + p.tau_mag))


@pytest.mark.parametrize("resistance", [None, 2.0])
def test_prototype_headroom_is_the_bus_less_the_carrier(resistance):
    """At the centre each pole's winding links ``n_eq^2 I_0 / R_gap`` of the magnetizing current
    ``alpha e^(j beta) I_0``: the carrier at rest is ``|R I_0 + j w H psi_bias|`` (72 V at 1.694 ohm),
    not ``R I_0`` (2 V), with the spec's resistance as with the model's."""
    proto = mancal.load_system("prototype")
    p = proto.parameters
    R = p.R_coil if resistance is None else resistance
    psi = p.n_eq ** 2 * p.I_0 * p.mu0 * p.S_a / p.h
    carrier = abs(R * p.I_0 + 1j * p.w * _alpha_beta(p) * psi)
    c = coil_figures(proto, VoltageAmplifierSpec(inductance=0.05, resistance=resistance, bus_voltage=460.0))
    # a handful of operations on both sides: 1e-12
    np.testing.assert_allclose(c.bias_drop, carrier, rtol=1e-12)
    np.testing.assert_allclose(c.headroom, 460.0 - carrier, rtol=1e-12)
    assert carrier > 30 * R * p.I_0 and c.drop_name == "bias voltage"
    _, lines = amplifier_text(amplifier_figures(proto, VoltageAmplifierSpec(resistance=resistance, bus_voltage=460.0)))
    assert f"headroom V_bus - bias voltage = {460.0 - carrier:.5g} V per coil" in lines[1]
    with pytest.raises(ParameterError, match=r"bus_voltage = 60 V leaves no headroom over the bias drop "
                                             r"\(the bias voltage\)"):
        coil_figures(proto, VoltageAmplifierSpec(resistance=resistance, bus_voltage=60.0))


# ----------------------------------------------------------------------------- ROSS

def test_ross_channel_controller_refuses_a_voltage_amplifier():
    pytest.importorskip("control")
    from dataclasses import replace

    from mancal.interop.ross_response import channel_controller
    from mancal.loop.augment import filtered_pd
    from mancal.loop.controller import controller_from_parametrization

    c = controller_from_parametrization(filtered_pd(2, 2, tau=1e-4), [-1e4, -20.0, -1e4, -20.0])
    volt = replace(c, loop=replace(c.loop, amplifier=VoltageAmplifierSpec(inductance=0.05, resistance=1.0)))
    with pytest.raises(ArgumentError, match="voltage amplifier"):
        channel_controller(volt, 0)
    # the controller alone has no amplifier in it: the same as the current-amplifier loop's
    alone = channel_controller(volt, 0, include_loop=False)
    assert alone.nstates == channel_controller(c, 0, include_loop=False).nstates


# ----------------------------------------------------------------------------- sweeps

@pytest.fixture(scope="module")
def rotor(tmp_path_factory):
    folder = tmp_path_factory.mktemp("vsweep") / "eight_pole_rotor"
    return mancal.load_system(str(write_package("eight_pole_rotor", folder)))


def _toml(d: dict) -> str:
    """The sweep spec as TOML (tables of scalars, lists and inline tables of these tests)."""
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(v)

    top = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    tables = [f"\n[{k}]\n" + "\n".join(f"{json.dumps(kk)} = {val(vv)}" for kk, vv in v.items())
              for k, v in d.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables) + "\n"


@pytest.mark.parametrize("sampled", [True, False])
def test_controller_sweep_takes_each_scenarios_coil(rotor, tmp_path, sampled):
    """A sweep over ``a.coil_resistance`` of a controller file with a voltage amplifier: each
    scenario's loop against controller_loop on the system at that resistance (its own coil
    rows: R, and the PI gains Ki = w_c R that follow from it)."""
    from mancal.loop.controller import controller_from_parametrization, controller_loop
    from mancal.loop.augment import filtered_pd
    from mancal.loop.elements import LoopSpec
    from mancal.sweep import load_spec, prepare_sweep, run_sweep
    from mancal.sweep.loops import loop_figures

    loop = LoopSpec(amplifier=VoltageAmplifierSpec(bus_voltage=150.0), **({} if sampled else {"digital": None}))
    ctl = controller_from_parametrization(filtered_pd(4, 4, tau=1e-4, tied="axes"), [-10000.0, -6.0], loop=loop,
                                          system=rotor)
    ctl.write(tmp_path / "ctl.json")
    d = {"kind": "sweep", "name": "coil", "system": str(rotor.parameters.package.path),
         "gain": {"controller": str(tmp_path / "ctl.json")},
         "parameters": {"a.coil_resistance": {"uniform": [0.1, 0.9], "scale": "nominal"}},
         "scenarios": {"count": 12, "seed": 5, "chunk_size": 12}}
    (tmp_path / "spec.toml").write_text(_toml(d))
    prep = prepare_sweep(load_spec(tmp_path / "spec.toml"))
    t = run_sweep(prep, scheduler="synchronous").table
    key = "spectral_radius" if sampled else "spectral_abscissa"
    A, B = rotor.A[None], rotor.B[None]
    moved = 0
    for i in range(len(t)):
        R = float(t["a.coil_resistance"][i])
        cl = controller_loop(rotor.with_parameters(**{"a.coil_resistance": R}), ctl)
        got = cl.spectral_radius if sampled else cl.spectral_abscissa
        # the same matrices (the batched ZOH against the loop's own): rounding of expm, 1e-9
        assert t[key][i] == pytest.approx(got, rel=1e-9)
        assert bool(t["stable"][i]) == cl.stabilizing
        nominal_rows = float(loop_figures(A, B, prep.loop)[key][0])
        moved += abs(nominal_rows - got) > 1e-6 * abs(got)
    # below b's 0.6 ohm, bearing a's coil pole -R/L is the slowest: the nominal rows would miss it
    assert moved >= len(t) - 1


def test_design_text_names_the_total_current_of_the_check(three, tmp_path, capsys):
    from mancal.cli.main import main

    folder = str(three.parameters.package.path)
    (tmp_path / "spec.toml").write_text(f'''system = {json.dumps(folder)}
[controller]
form = "filtered-pd"
tied = false
tau = 1e-4
initial = [-15000.0, -110.0]
initial_state = "settled"
[design]
criterion = "x0"
x0 = {DOWN}
[constraints.current]
set = "x0"
model = "nonlinear"
nonlinear_horizon_s = 0.005
''')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        assert main(["design", "controller", "--spec", str(tmp_path / "spec.toml")]) == 0
    out = capsys.readouterr().out
    res = design_from_spec(spec_from_dict(_spec(DOWN), "three-pole spec"), system=three)
    e = res.controller.results["simulation_check"]["models"]["nonlinear"]
    line = [ln for ln in out.splitlines() if ln.strip().startswith("nonlinear: checked by simulation")]
    assert len(line) == 1
    assert f"max |u_op + i| {max(e['max_abs_total_current']):.6g} A" in line[0] and "OVER" not in line[0]
