"""The one realistic-loop simulator: simulate_realistic is the batched path for one state; events
located between output points; prepared loops shared across controllers; stage progress."""
from __future__ import annotations

import io

import numpy as np
import pytest

import mancal
from mancal.cli.progress import StageProgress
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_gain, controller_from_parametrization
from mancal.simulation.fast_realistic import FastRealisticLoop, simulate_realistic_batch
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.realistic_reference import simulate_realistic_reference

THETA = [-11155.7, -21.733]
X0 = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def ctl():
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA)


@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_single_state_is_the_batch(proto, ctl, model):
    one = simulate_realistic(proto, ctl, X0, 0.003, model=model)
    batch = simulate_realistic_batch(proto, ctl, X0, 0.003, model=model).trajectory(0)
    for a, b in ((one.x, batch.x), (one.i, batch.i), (one.y, batch.y), (one.u, batch.u)):
        np.testing.assert_array_equal(a, b)
    assert [(e.kind, e.time) for e in one.events] == [(e.kind, e.time) for e in batch.events]


def _crossing(t: np.ndarray, v: np.ndarray, level: float) -> float:
    """First crossing of ``level`` by ``v`` on the grid ``t``, linearly interpolated."""
    j = int(np.argmax(v >= level))
    return float(t[j - 1] + (level - v[j - 1]) / (v[j] - v[j - 1]) * (t[j] - t[j - 1]))


def test_current_event_at_the_crossing(proto, ctl):
    """Located from 4 points a sample, the time |i_0| passes I_0 is the crossing on a grid of
    200 points a sample (h = 0.5 us; linear interpolation there is off by
    h^2 |i''| / (8 |i'|) ~ 3e-10 s at the amplifier's 9.4e3 1/s)."""
    res = simulate_realistic(proto, ctl, X0, 0.001, model="lti")
    ev = [e for e in res.events if e.kind == "current" and e.channel == 0][0]
    fine = simulate_realistic_reference(proto, ctl, X0, 0.001, model="lti", substeps=200)
    want = _crossing(fine.t, np.abs(fine.i[:, 0]), res.bias_current)
    assert res.t[0] < ev.time and abs(ev.time - want) < 2e-9
    assert not np.any(np.abs(res.i[res.t < ev.time - 1e-12, 0]) > res.bias_current)
    assert abs(ev.value) == res.bias_current


def test_contact_event_at_the_crossing(proto):
    """No control: the rotor falls; the contact time (Hermite root between 25 us points) is the
    radius crossing on a 200-points-a-sample grid (interpolation error there below 1e-9 s)."""
    free = controller_from_gain(np.zeros((4, 4)), 4, 4)
    res = simulate_realistic(proto, free, X0, 0.05, model="lti")
    ev = res.events[-1]
    assert res.terminated and ev.kind == "contact"
    fine = simulate_realistic_reference(proto, free, X0, 0.05, model="lti", substeps=200)
    Tsb = np.asarray(mancal.load_system("prototype").plant.sensor_to_bearing, dtype=float)
    zB = fine.x[:, :4] @ Tsb.T
    radius = np.hypot(zB[:, ev.channel], zB[:, ev.channel + 2])
    want = _crossing(fine.t, radius, float(proto.parameters.h))
    assert abs(ev.time - want) < 1e-8
    assert 0.0 < res.t[-1] - ev.time < 1e-4                   # the trajectory ends with that sample


def test_prepared_loop_serves_another_controller(proto, ctl):
    loop = FastRealisticLoop(proto, ctl, model="ltp")
    loop.simulate(X0, 0.002)
    other = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-10000.0, -20.0])
    shared = loop.with_controller(other)
    assert shared._transitions is loop._transitions            # the LTP cycle is not recomputed
    a = shared.simulate(X0, 0.002)
    b = FastRealisticLoop(proto, other, model="ltp").simulate(X0, 0.002)
    np.testing.assert_array_equal(a.x, b.x)
    c = simulate_realistic(proto, other, X0, 0.002, model="ltp", loop=shared)
    np.testing.assert_array_equal(c.x, b.x[:, 0])


def test_stage_progress_quiet_then_shown():
    out = io.StringIO()
    quiet = StageProgress("x", stream=out, after=60.0)
    quiet("first")
    quiet.done("nothing long")
    assert out.getvalue() == ""
    loud = StageProgress("x", stream=out, after=0.0)
    loud("first")
    loud("second")
    loud.done("two stages")
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and lines[0].endswith("first") and "done: two stages" in lines[2]


@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_extrema_against_the_tight_reference(proto, ctl, model):
    """The peaks the commands report (the CLI's default horizon, 0.02 s), against DOP853 at rtol
    1e-12: to 1e-5 of their range (measured 1e-9 and below; the LTI path is exact)."""
    fast = simulate_realistic(proto, ctl, X0, 0.02, model=model, controller_init="settled")
    tight = simulate_realistic_reference(proto, ctl, X0, 0.02, model=model, controller_init="settled", rtol=1e-12,
                                         atol_scale=1e-12)
    for a, b in ((fast.max_abs_input, tight.max_abs_input),
                 (fast.max_abs_bearing_displacement, tight.max_abs_bearing_displacement),
                 (fast.max_abs_displacement, tight.max_abs_displacement)):
        assert np.max(np.abs(a - b)) <= 1e-5 * np.max(b)
