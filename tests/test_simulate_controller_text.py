"""``mancal simulate --controller``'s text: a voltage amplifier named as such, its voltage peak
against the bus headroom, and the peak current of the currents that flow.

The printed figures are rebuilt here from :func:`mancal.simulation.realistic.simulate_realistic`
of the same file (the same path the command takes), the headroom from its definition
``V_bus - R I_0``.
"""
from __future__ import annotations

import numpy as np
import pytest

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


@pytest.mark.parametrize("model, bus", [("lti", 40.0), ("nonlinear", None)])
def test_voltage_amplifier_text(tmp_path, capsys, model, bus):
    ctl, path = _file(tmp_path, bus)
    assert main(["simulate", "--controller", path, "--model", model, "--t-end", "0.005"]) == 0
    out = capsys.readouterr().out
    res = simulate_realistic("prototype", ctl, X0, 0.005, model=model)
    named = "V_bus = 40 V" if bus else "unlimited bus"
    assert f"voltage amplifier (PI current loop 1500 Hz, {named})" in out
    k = int(np.argmax(res.max_abs_voltage))
    v = float(res.max_abs_voltage[k])
    names = ("a.u_x", "b.u_x", "a.u_y", "b.u_y")
    if bus is None:
        assert f"max|v({names[k]})| = {v:.4g} V (no bus limit)" in out
    else:
        headroom = bus - 2.0 * res.bias_current
        # the derivative kick asks for more than the bus gives: the clip holds |v| at the headroom
        assert v == pytest.approx(headroom, rel=1e-9)
        assert f"max|v({names[k]})| = {v:.4g} V (at the bus headroom {headroom:.4g} V = V_bus - R I_0)" in out
    # the peak current is of the currents that flow (the saturated bus keeps them within I_0 here)
    j = int(np.argmax(res.max_abs_input))
    peak = float(res.max_abs_input[j])
    verdict = "within" if peak < res.bias_current else "EXCEEDS"
    assert f"max|{names[j]}| = {peak:.4g} A ({verdict} I_0 = {res.bias_current:.4g} A)" in out
    assert (verdict == "within") is (bus is not None)
