"""Controller objects and files (mancal.loop.controller): round trips and python-control export."""
from __future__ import annotations

import json

import numpy as np
import pytest

from mancal.errors import ArgumentError, ParameterError
from mancal.loop.augment import filtered_pd, pd2p, pid
from mancal.loop.controller import (Controller, controller_from_dict, controller_from_gain,
                                    controller_from_parametrization, load_controller)
from mancal.loop.elements import AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec
from mancal.loop.sampled import discretize_parametrization

control = pytest.importorskip("control")

P_THESIS, D_THESIS = -11155.7, -21.733
TS = 1e-4


def _pd(**kw):
    par = filtered_pd(4, 4, tau=TS)
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.1, 0.9, 1.05]),
                                      D_THESIS * np.array([1.0, 0.95, 1.1, 0.9])]))
    return par, theta, controller_from_parametrization(par, theta, system="prototype",
                                                       output_names=("a.u_x", "b.u_x", "a.u_y", "b.u_y"), **kw)


def test_blocks_come_from_the_augmented_gain():
    par, theta, ctl = _pd()
    AK, BK, CK, DK = par.blocks(theta)
    assert np.array_equal(ctl.A, AK) and np.array_equal(ctl.B, BK)
    assert np.array_equal(ctl.C, CK) and np.array_equal(ctl.D, DK)
    assert np.array_equal(ctl.gain(), par.K(theta))
    assert ctl.parameters == dict(zip(par.names, theta.tolist()))
    assert ctl.input_names == ("y1", "y2", "y3", "y4")


def test_zoh_realization_is_python_control_c2d():
    _, _, ctl = _pd()
    ref = control.c2d(ctl.to_statespace(), TS, method="zoh")
    ss = ctl.to_statespace(discrete=True)
    assert ss.dt == TS
    for a, b in ((ss.A, ref.A), (ss.B, ref.B), (ss.C, ref.C), (ss.D, ref.D)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))
    # frequency responses agree too (realization-independent)
    z = np.exp(1j * 2 * np.pi * np.array([10.0, 500.0, 3e3]) * TS)
    assert np.allclose([ss(zk) for zk in z], [ref(zk) for zk in z], rtol=1e-10)


def test_tustin_realization_has_c2d_tustin_response():
    _, _, ctl = _pd(method="tustin")
    ref = control.c2d(ctl.to_statespace(), TS, method="tustin")
    ss = ctl.to_statespace(discrete=True)
    z = np.exp(1j * 2 * np.pi * np.array([10.0, 500.0, 3e3]) * TS)
    assert np.allclose([ss(zk) for zk in z], [ref(zk) for zk in z], rtol=1e-10)


def test_sampled_design_parametrization_is_kept():
    par = pd2p(4, 4, tau=TS)
    dpar = discretize_parametrization(par, TS, method="tustin")
    ctl = controller_from_parametrization(par, [P_THESIS, D_THESIS], discrete_par=dpar)
    assert np.array_equal(ctl.gain(discrete=True), dpar.K([P_THESIS, D_THESIS]))


def test_delay_in_the_exported_statespace():
    _, _, ctl = _pd(loop=LoopSpec(digital=DigitalSpec(Ts=TS, delay_samples=2)))
    ss = ctl.to_statespace(discrete=True, with_delay=True)
    plain = ctl.to_statespace(discrete=True)
    z = np.exp(1j * 2 * np.pi * np.array([30.0, 800.0]) * TS)
    for zk in z:
        assert np.allclose(ss(zk), plain(zk) * zk ** -2, rtol=1e-10)
    with pytest.raises(ArgumentError):
        ctl.to_statespace(with_delay=True)


@pytest.mark.parametrize("loop", [LoopSpec(), LoopSpec(digital=None),
                                  LoopSpec(sensor=SensorSpec(bandwidth_hz=5e3, noise_rms=1e-7),
                                           amplifier=AmplifierSpec(bandwidth_hz=2e3, current_limit=1.17),
                                           digital=DigitalSpec(Ts=5e-5, delay_samples=0))])
def test_dict_and_json_round_trip(tmp_path, loop):
    par = pid(4, 4, tau=TS)
    theta = np.arange(1.0, par.size + 1.0)
    ctl = controller_from_parametrization(par, theta, loop=loop, system="prototype",
                                          results={"cost": 3.5, "stabilizing": True, "extra": {"a": 1}})
    again = load_controller(ctl.write(tmp_path / "c.json"))
    for k in "ABCD":
        assert np.array_equal(getattr(again, k), getattr(ctl, k))
        if ctl.discrete is not None:
            assert np.array_equal(getattr(again.discrete, k), getattr(ctl.discrete, k))
    assert (again.discrete is None) == (loop.digital is None)
    assert again.loop == loop and again.system == "prototype"
    assert again.parameters == ctl.parameters
    assert again.results["cost"] == 3.5 and again.results["extra"] == {"a": 1}
    d = json.loads((tmp_path / "c.json").read_text())
    assert {"kind", "format", "system", "inputs", "outputs", "controller", "discrete", "loop", "parameters",
            "cost", "stabilizing", "criterion", "constraints", "sensitivity", "closed_loop_eigenvalues",
            "certificate"} <= set(d)
    assert d["criterion"] is None


def test_static_gain_controller():
    ctl = controller_from_gain(np.diag([-1.0, -2.0]), 2, 2)
    assert ctl.nk == 0
    assert np.allclose(ctl.to_statespace(discrete=True).D, np.diag([-1.0, -2.0]))
    again = controller_from_dict(json.loads(json.dumps(ctl.to_dict())))
    assert again.nk == 0 and np.array_equal(again.D, ctl.D)


def _good():
    return _pd()[2].to_dict()


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.pop("controller"), "'controller'"),
    (lambda d: d.pop("loop"), "'loop'"),
    (lambda d: d.update(kind="gain"), "kind"),
    (lambda d: d.update(format=2), "format"),
    (lambda d: d["controller"].pop("B"), "controller.B"),
    (lambda d: d["controller"].update(D=[[1.0, 2.0]]), "controller.D"),
    (lambda d: d["controller"]["A"][0].__setitem__(0, "x"), "controller.A"),
    (lambda d: d["discrete"].pop("Ts"), "discrete.Ts"),
    (lambda d: d["discrete"].update(Ts=2e-4), "Ts"),
    (lambda d: d.update(discrete=None), "discrete is null"),
    (lambda d: d["loop"]["amplifier"].update(bandwidth_hz=-1.0), "loop.amplifier"),
    (lambda d: d["loop"].update(plant={}), "loop.plant"),
    (lambda d: d["loop"]["sensor"].update(colour=1), "loop.sensor.colour"),
    (lambda d: d.update(inputs=["a", "b"]), "controller.B"),
    (lambda d: d.update(parameters={"kp": "big"}), "parameters.kp"),
])
def test_bad_controller_dicts_name_the_key(edit, key):
    d = _good()
    edit(d)
    with pytest.raises(ParameterError, match="f.json") as info:
        controller_from_dict(d, source="f.json")
    assert key in str(info.value)


def test_bad_files(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_controller(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match="bad.json.*not valid JSON"):
        load_controller(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(ParameterError, match="JSON object"):
        load_controller(bad)


def test_direct_construction_discretizes_for_a_sampled_loop():
    ctl = Controller(A=[[-1e4]], B=[[1e4]], C=[[2e5]], D=[[-2e5]])
    assert ctl.discrete is not None and np.isclose(ctl.discrete.A[0, 0], np.exp(-1.0))
    with pytest.raises(ParameterError, match="loop.digital is None"):
        Controller(A=[[-1e4]], B=[[1e4]], C=[[2e5]], D=[[-2e5]], discrete=ctl.discrete,
                   loop=LoopSpec(digital=None))
