"""The coil figures in the commands: ``mancal model``'s per-channel L, R, L/R and slew rate at
``--v-bus``, and ``mancal design controller``'s voltage amplifier (bus, PI bandwidth, coil,
voltage peak against the headroom); and the examples of ``docs/reference/coils.rst``.

The figures are checked against quantities computed here without the coil code: the 8-pole
bearing's horseshoe inductance ``2 mu0 N^2 A / g`` from the package's parameters, its
resistance and bias current by name, the back-EMF against the generated current gain
(reciprocity), the PI loop's bandwidth by evaluating ``|T(j w)|`` of the written-out loop, and
the design's voltage peak against a simulation of the loop.
"""
from __future__ import annotations

import doctest
import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mancal.cli.main import main
from mancal.loop.controller import load_controller
from mancal.simulation.fast_realistic import simulate_realistic_batch

pytest.importorskip("sympy")

from mancal.derive.package import package_files  # noqa: E402  (needs the derive extra)

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "reference" / "coils.rst"


@pytest.fixture(scope="module")
def rotor_dir(tmp_path_factory) -> Path:
    """``mancal derive --topology eight_pole_rotor``'s package, in a temporary folder."""
    folder = tmp_path_factory.mktemp("cli_coils") / "rotor"
    folder.mkdir()
    for name, text in package_files("eight_pole_rotor").items():
        (folder / name).write_text(text)
    return folder


def _model_json(capsys, *argv) -> dict:
    assert main(["model", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _horseshoe(par: dict, b: str) -> float:
    """The inductance (H) of one coil of the 8-pole bearing at the centre, by hand: two poles of
    ``N`` turns in series around one flux path through two gaps, ``2 mu0 N^2 A k_f / g``
    (no iron, no leakage: the rotor's potential is zero by symmetry)."""
    return (2 * par[f"{b}.mu0"] * par[f"{b}.turns_per_pole"] ** 2 * par[f"{b}.pole_area"]
            * par[f"{b}.fringing_factor"] / par[f"{b}.gap"])


def test_model_prints_the_coil_figures_per_channel(capsys, rotor_dir):
    data = _model_json(capsys, "--system", str(rotor_dir), "--v-bus", "100")
    par = data["parameters"]
    assert [c["input"] for c in data["coils"]] == data["inputs"]
    gains = {b["name"]: np.asarray(b["current_gain"]) for b in data["bearings"]}
    for c in data["coils"]:
        b = c["bearing"]
        assert par[f"{b}.leakage_factor"] == 1.0          # the closed form below has no leakage
        L, R, I0 = _horseshoe(par, b), par[f"{b}.coil_resistance"], par[f"{b}.bias_current"]
        # the derivation and the closed form are the same algebra: rounding only
        assert c["inductance"] == pytest.approx(L, rel=1e-12)
        assert c["resistance"] == pytest.approx(R, rel=1e-15)
        assert c["time_constant"] == pytest.approx(L / R, rel=1e-12)
        assert c["corner_hz"] == pytest.approx(R / (2 * math.pi * L), rel=1e-12)
        assert c["bias_voltage"] == pytest.approx(R * I0, rel=1e-15)
        assert c["v_bus"] == 100.0
        assert c["slew_rate"] == pytest.approx((100.0 - R * I0) / L, rel=1e-12)
        # reciprocity: d psi/dq = (df/di)'; per unit control coefficient of the differential
        # pair (c' c = 2), the channel's column of the generated current gain over 2
        j = ("u_x", "u_y").index(c["input"].split(".")[1])
        np.testing.assert_allclose(c["back_emf"], gains[b][:, j] / 2.0, rtol=1e-12,
                                   atol=1e-12 * np.abs(gains[b]).max())
        assert c["coupling"] == pytest.approx(0.0, abs=1e-12)


def test_model_text_states_the_default_bus(capsys, rotor_dir):
    assert main(["model", "--system", str(rotor_dir)]) == 0
    out = capsys.readouterr().out
    assert "slew rate (V_bus - R I_0)/L at V_bus = 150 V" in out
    data = _model_json(capsys, "--system", str(rotor_dir))
    for c in data["coils"]:
        assert c["v_bus"] == 150.0
        line = next(x for x in out.splitlines() if x.strip().startswith(f"{c['input']} (coils"))
        assert f"L = {1e3 * c['inductance']:.4g} mH" in line and f"slew rate {c['slew_rate']:.4g} A/s" in line
    # the 8-pole bearing's 57.9 mH and 0.6 ohm: 2570 A/s at 150 V, 1.2 V of it taken by R I_0
    assert "L = 57.91 mH, R = 0.6 ohm" in out and "slew rate 2570 A/s" in out


def test_model_refuses_a_bus_that_cannot_hold_the_bias(capsys, rotor_dir):
    assert main(["model", "--system", str(rotor_dir), "--v-bus", "1.0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--v-bus 1 V does not exceed the 1.2 V bias drop" in err
    assert main(["model", "--system", "academic", "--v-bus", "100"]) == 2
    assert "--v-bus applies to a model package of DC coils" in capsys.readouterr().err
    assert main(["model", "--system", str(rotor_dir), "--v-bus", "-5"]) == 2
    assert "argument --v-bus: must be a positive number" in capsys.readouterr().err


SPEC = """
system = "{system}"

[controller]
form = "filtered-pd"
tied = "axes"
tau = 1e-4
initial = [-10000.0, -6.0]
initial_state = "settled"

[loop.amplifier]
kind = "voltage"
bus_voltage = 150.0
kp = 200.0                 # V/A: not the pole-cancelling gains, so the bandwidth is not f_c
ki = 20000.0               # V/(A s)

[design]
criterion = "x0"
x0 = [5e-5, 0, 0, 0, 0, 0, 0, 0]

[constraints.voltage]
limit = 140.0
horizon_s = 0.02
"""


def test_design_prints_the_voltage_amplifier(capsys, tmp_path, rotor_dir):
    spec = tmp_path / "volt.toml"
    spec.write_text(SPEC.format(system=rotor_dir.as_posix()))       # the spec names the package folder
    out_file = tmp_path / "ctl.json"
    assert main(["design", "controller", "--spec", str(spec), "--out", str(out_file)]) == 0
    text = capsys.readouterr().out
    first = text.splitlines()[0]
    assert "voltage amplifier" in first and "amplifier 1500 Hz" not in first
    m = re.search(r"V_bus 150 V; PI current loop bandwidth (\S+) Hz \(Kp 200 V/A, Ki 20000 V/\(A s\)\) on coils "
                  r"of L (\S+) mH, R (\S+) ohm", text)
    assert m, text
    f_bw, L, R = float(m.group(1)), float(m.group(2)) * 1e-3, float(m.group(3))
    par = _model_json(capsys, "--system", str(rotor_dir))["parameters"]
    L0, R0, I0 = _horseshoe(par, "a"), par["a.coil_resistance"], par["a.bias_current"]
    assert L == pytest.approx(L0, rel=1e-4) and R == pytest.approx(R0, rel=1e-4)     # 5 printed digits
    # the printed bandwidth is where |T|^2 = 1/2, T = (kp s + ki) / (L s^2 + (R + kp) s + ki)
    s = 2j * math.pi * f_bw
    T = (200.0 * s + 2e4) / (L0 * s * s + (R0 + 200.0) * s + 2e4)
    # 5 printed digits move w by 5e-5 relative; |T|^2 falls by about 1 per unit of ln w there
    assert abs(T) ** 2 == pytest.approx(0.5, abs=2e-4)
    assert f"headroom V_bus - R I_0 = {150.0 - R0 * I0:.5g} V per coil" in text

    # the voltage peak line is the design's rows' maximum, and the loop reaches it when simulated
    ctl = json.loads(out_file.read_text())
    rows = [c for c in ctl["constraints"] if c["kind"] == "voltage"]
    peak = max(r["value"] for r in rows)
    assert f"coil voltage |v| at most {peak:.6g} V on the lti model" in text
    assert f"against the headroom {150.0 - R0 * I0:.5g} V" in text
    assert peak < 150.0 - R0 * I0
    # below the headroom the bus never clips: the exact LTI simulation of the unlimited loop is
    # the loop's (the fast path refuses a bus limit on the LTI model)
    ctl = load_controller(out_file)
    ctl = replace(ctl, loop=replace(ctl.loop, amplifier=replace(ctl.loop.amplifier, bus_voltage=None)))
    sim = simulate_realistic_batch(str(rotor_dir), ctl, [5e-5, 0, 0, 0, 0, 0, 0, 0], 0.02,
                                   model="lti").trajectory(0)
    # the rows bound v just after each sample (where it jumps) over the horizon and by the
    # invariant ellipsoid after it, so each channel's simulated peak stays under its row; the
    # largest row is a.u_x's first-sample step, which the simulation reaches (2e-16 relative
    # seen: both compute the same jump from the same state; 1e-9 allowed)
    by_input = {r["name"]: r["value"] for r in rows}
    for name, v in zip(ctl.output_names, sim.max_abs_voltage):
        assert v <= by_input[f"coil voltage v({name})"] * (1 + 1e-9)
    assert sim.max_abs_voltage.max() == pytest.approx(peak, rel=1e-9)


def test_design_of_a_current_amplifier_prints_its_bandwidth(capsys):
    """The first-order current amplifier keeps its one figure, and no voltage lines."""
    assert main(["design", "controller", "--spec", "proto-pd"]) == 0
    text = capsys.readouterr().out
    assert "; sensor 10000 Hz, amplifier 1500 Hz)" in text.splitlines()[0]
    assert "voltage" not in text and "headroom" not in text


def test_the_pages_examples_run(tmp_path, monkeypatch):
    """Every ``>>>`` example of ``docs/reference/coils.rst``, in an empty folder."""
    monkeypatch.chdir(tmp_path)
    failed, attempted = doctest.testfile(str(PAGE), module_relative=False, verbose=False,
                                         optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert attempted >= 6 and failed == 0
