"""A rotor unbalance on the fast realistic loop (mancal.simulation.fast_realistic) and its command.

Independent checks: the reference integration of the same loop and forcing
(:func:`~mancal.simulation.realistic_reference.simulate_realistic_reference`: the exact LTI steps
with the exosystem, ``DOP853`` at ``rtol = 1e-12`` on the LTP and nonlinear models) and, for the
settled orbit, the frequency response of the sampled loop at ``z = e^{j Omega Ts}``
(:func:`mancal.analysis.unbalance.synchronous_response`).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mancal
from mancal.analysis.unbalance import grade_unbalance, service_speed, synchronous_response
from mancal.cli.main import main
from mancal.errors import ArgumentError
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization
from mancal.model.unbalance import unbalance_forcing
from mancal.simulation.fast_realistic import FastRealisticLoop, simulate_realistic_batch
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.realistic_compiled import c_compiler
from mancal.simulation.realistic_reference import simulate_realistic_reference

THETA = [-11155.7, -21.733]     # the prototype's PD2p (the loop module's example)


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def ctl():
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, system="prototype")


@pytest.fixture(scope="module")
def imb(proto):
    return grade_unbalance(proto, 6.3)


# the fast path's own error against DOP853 at rtol 1e-12 without an unbalance, measured here over
# 5 ms (module docstring of fast_realistic): 3e-10 (LTP, fourth-order Magnus at 8 steps an output
# interval) and 1.7e-9 (nonlinear, the fixed DOP853 steps) of each state's range; the forcing turns
# by Omega h = 0.009 rad an output interval and adds no stiffness: 1e-8 leaves a factor of 6 or more.
# The LTI paths are both exact (the same zero-order-hold pair of the augmented system, chained over
# the substeps here, taken at each substep there): rounding, 1e-12.
@pytest.mark.parametrize("model, T, tol", [("lti", 0.01, 1e-12), ("ltp", 0.01, 1e-8), ("nonlinear", 0.005, 1e-8)])
def test_fast_path_against_the_reference(proto, ctl, imb, model, T, tol):
    x0 = 2e-5 * np.eye(8)[1]
    kw = dict(model=model, unbalance=imb, controller_init="settled")
    fast = simulate_realistic(proto, ctl, x0, T, **kw)
    ref = simulate_realistic_reference(proto, ctl, x0, T, rtol=1e-12, atol_scale=1e-12, **kw)
    rng = np.abs(ref.x).max(axis=0)
    assert fast.t.shape == ref.t.shape
    assert (np.abs(fast.x - ref.x) / rng).max() < tol
    assert np.abs(fast.i - ref.i).max() < tol * np.abs(ref.i).max()
    # the unbalance is what moves the rotor here: without it the run differs by its own size
    free = simulate_realistic(proto, ctl, x0, T, model=model, controller_init="settled")
    assert (np.abs(free.x - ref.x) / rng).max() > 0.1


def test_compiled_and_virtual_machine_agree(proto, ctl, imb):
    """The C driver and CasADi's virtual machine run the same sample function (rounding apart)."""
    if c_compiler() is None:
        pytest.skip("no C compiler")
    x0 = np.zeros(8)
    vm = simulate_realistic_batch(proto, ctl, x0, 0.003, model="nonlinear", unbalance=imb, compiled=False)
    cc = simulate_realistic_batch(proto, ctl, x0, 0.003, model="nonlinear", unbalance=imb, compiled=True)
    assert (vm.method, cc.method) == ("dop853-vm", "dop853-c")
    np.testing.assert_allclose(cc.x, vm.x, rtol=0, atol=1e-12 * np.abs(vm.x).max())


def _phasor(t, x, om):
    """Least-squares synchronous phasor of ``x`` (rows at ``t``): ``x ~ Re(X e^{j om t})``."""
    M = np.column_stack([np.cos(om * t), -np.sin(om * t)])
    c = np.linalg.lstsq(M, x, rcond=None)[0]
    return c[0] + 1j * c[1]


@pytest.mark.parametrize("speed", [None, 250.0])
def test_lti_settles_on_the_synchronous_response(proto, ctl, imb, speed):
    om = service_speed(proto) if speed is None else speed
    t_end = 0.4
    res = simulate_realistic(proto, ctl, np.zeros(8), t_end, model="lti", unbalance=imb, speed=speed,
                             substeps=1)
    late = res.t > t_end - 10 * 2 * math.pi / om
    x_ph, i_ph = _phasor(res.t[late], res.x[late, :4], om), _phasor(res.t[late], res.i[late], om)
    ref = synchronous_response(proto, imb, [om], controller=ctl)
    # the loop's slowest pole (|z| = 0.983) has decayed by e^-60 by the window; what is left is the
    # fit's leakage of the held command's ripple, ~1e-11 (measured on the reference path)
    assert np.max(np.abs(x_ph - ref.sensor[0])) < 1e-8 * np.max(np.abs(ref.sensor[0]))
    assert np.max(np.abs(i_ph - ref.current[0])) < 1e-8 * np.max(np.abs(ref.current[0]))


def test_batch_and_prepared_loop(proto, ctl, imb):
    f = unbalance_forcing(proto, imb, 300.0)
    X0 = np.vstack([np.zeros(8), 1e-5 * np.eye(8)[0]])
    batch = simulate_realistic_batch(proto, ctl, X0, 0.005, model="ltp", unbalance=imb, speed=300.0)
    one = simulate_realistic(proto, ctl, X0[1], 0.005, model="ltp", unbalance=f)     # the forcing as given
    np.testing.assert_allclose(batch.trajectory(1).x, one.x, rtol=0, atol=1e-15)
    loop = FastRealisticLoop(proto, ctl, model="lti", unbalance=f)
    a = simulate_realistic(proto, ctl, X0[1], 0.005, loop=loop, unbalance=f)
    np.testing.assert_array_equal(a.x, simulate_realistic(proto, ctl, X0[1], 0.005, unbalance=f).x)
    with pytest.raises(ArgumentError, match="another unbalance"):
        simulate_realistic(proto, ctl, X0[1], 0.005, loop=loop)
    with pytest.raises(ArgumentError, match="speed was given without an unbalance"):
        FastRealisticLoop(proto, ctl, speed=300.0)


@pytest.fixture(scope="module")
def ctl_file(ctl, tmp_path_factory):
    return str(ctl.write(tmp_path_factory.mktemp("ctl") / "pd2p.json"))


def test_command_simulates_the_unbalance(proto, ctl, imb, ctl_file, capsys):
    rpm = 3000.0
    om = rpm * math.pi / 30
    assert main(["simulate", "--controller", ctl_file, "--model", "lti", "--x0", "0,0,0,0,0,0,0,0",
                 "--unbalance-grade", "6.3", "--speed", f"{rpm:g}", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    res = simulate_realistic(proto, ctl, np.zeros(8), 0.02, model="lti", unbalance=imb, speed=om)
    np.testing.assert_allclose(doc["results"]["lti"]["max_abs_displacement"], res.max_abs_displacement, rtol=1e-12)
    assert doc["unbalance"]["speed_rad_s"] == pytest.approx(om, rel=1e-15)
    np.testing.assert_allclose(doc["unbalance"]["amounts_kg_m"], imb.amounts, rtol=1e-15)
    assert main(["simulate", "--controller", ctl_file, "--model", "lti", "--x0", "0,0,0,0,0,0,0,0",
                 "--unbalance-grade", "6.3"]) == 0
    out = capsys.readouterr().out
    amounts = ", ".join(f"{1e6 * a:.4g}" for a in imb.amounts)
    assert (f"unbalance: ISO 1940 G 6.3 mm/s, {amounts} g mm at -0.0689, 0.0828 m, spinning at "
            f"{service_speed(proto) * 30 / math.pi:.5g} rpm") in out


def test_command_state_feedback_unbalance(proto, imb, capsys):
    assert main(["simulate", "--law", "pd2p", "--model", "lti", "--x0", "0,0,0,0,0,0,0,0",
                 "--unbalance-grade", "6.3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    F = np.asarray(doc["F"])
    res = mancal.simulate(proto, F, np.zeros(8), 0.02, model="lti", limits=mancal.physical_limits(proto),
                          unbalance=imb)
    np.testing.assert_allclose(doc["results"]["lti"]["max_abs_input"], np.max(np.abs(res.u), axis=0), rtol=1e-12)
    assert max(doc["results"]["lti"]["max_abs_input"]) > 0.01        # the unbalance drives the loop from rest


@pytest.mark.parametrize("argv, pattern", [
    (["--law", "pd2p", "--speed", "3000"], "--speed applies with --unbalance-grade"),
    (["--law", "pd2p", "--unbalance-grade", "-1"], "--unbalance-grade"),
    (["--system", "academic", "--law", "lqr", "--unbalance-grade", "6.3"], "is given by its matrices"),
])
def test_command_bad_unbalance_flags(argv, pattern, capsys):
    rc = main(["simulate", *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and pattern in err and len(err.splitlines()) == 1
