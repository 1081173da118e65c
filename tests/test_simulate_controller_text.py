"""``mancal simulate --controller``'s text: a voltage amplifier named as such, its voltage peak
against the bus headroom, and the peak current of the currents that flow.

The printed figures are rebuilt here from :func:`mancal.simulation.realistic.simulate_realistic`
of the same file (the same path the command takes), the headroom from its definition
``V_bus`` less the bias voltage, here the carrier the prototype's windings take at rest
(sampled from the winding's voltage over one period).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.cli.main import main
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization
from mancal.loop.elements import LoopSpec, VoltageAmplifierSpec
from mancal.simulation.realistic import simulate_realistic

THETA = [-11155.7, -21.733]     # the prototype's PD2p (the loop module's example)
X0 = 1e-4 * np.eye(8)[0]


def _file(tmp_path, bus):
    amp = VoltageAmplifierSpec(inductance=0.05, resistance=2.0, bus_voltage=bus)
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, system="prototype", loop=LoopSpec(amplifier=amp))
    return ctl, str(ctl.write(tmp_path / f"pd2p_{bus}.json"))


def _carrier(channel: str, resistance: float) -> float:
    """The amplitude of the channel's winding voltages at rest, ``R i_e + dpsi/dt``, with the coil
    resistance ``resistance``: sampled at 20000 points of the period (a sinusoid: the sampled
    peak is within 1.2e-8 of its amplitude)."""
    b = mancal.load_system("prototype").plant.coils.bearing(channel.split(".")[0])
    b = replace(b, resistance=np.full(len(b.coils), resistance))
    t = np.linspace(0.0, 2 * np.pi / b.omega, 20000, endpoint=False)
    zq, zu = np.zeros((t.size, 2)), np.zeros((t.size, len(b.inputs)))
    used = b.control[:, b.inputs.index(channel)] != 0
    return float(np.abs(b.voltage(zq, zq, zu, zu, t)[:, used]).max())


@pytest.mark.parametrize("model, bus", [("lti", 108.0), ("nonlinear", None)])
def test_voltage_amplifier_text(tmp_path, capsys, model, bus):
    ctl, path = _file(tmp_path, bus)
    assert main(["simulate", "--controller", path, "--model", model, "--t-end", "0.005"]) == 0
    out = capsys.readouterr().out
    res = simulate_realistic("prototype", ctl, X0, 0.005, model=model)
    named = "V_bus = 108 V" if bus else "unlimited bus"
    assert f"voltage amplifier (PI current loop 1500 Hz, {named})" in out
    k = int(np.argmax(res.max_abs_voltage))
    v = float(res.max_abs_voltage[k])
    names = ("a.u_x", "b.u_x", "a.u_y", "b.u_y")
    if bus is None:
        assert f"max|v({names[k]})| = {v:.4g} V (no bus limit)" in out
    else:
        headroom = bus - _carrier(names[k], 2.0)
        # the derivative kick asks for more than the bus gives: the clip holds |v| at the headroom
        assert v == pytest.approx(headroom, rel=1e-6)
        assert f"max|v({names[k]})| = {v:.4g} V (at the bus headroom {headroom:.4g} V = V_bus - bias voltage)" in out
    # the peak current is of the currents that flow (the saturated bus keeps them within I_0 here)
    j = int(np.argmax(res.max_abs_input))
    peak = float(res.max_abs_input[j])
    verdict = "within" if peak < res.bias_current else "EXCEEDS"
    assert f"max|{names[j]}| = {peak:.4g} A ({verdict} I_0 = {res.bias_current:.4g} A)" in out
    assert (verdict == "within") is (bus is not None)
