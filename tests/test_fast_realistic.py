"""The fast batched realistic-loop simulation against the reference (simulate_realistic_reference, DOP853)."""
from __future__ import annotations

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_gain, controller_from_parametrization
from mancal.loop.elements import AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec
from mancal.simulation.fast_realistic import FastRealisticLoop, simulate_realistic_batch
from mancal.simulation.realistic import RealisticResult
from mancal.simulation.realistic_reference import simulate_realistic_reference

THETA = [-11155.7, -21.733]          # the thesis's PD2p, realized from the positions


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def ctl():
    return controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA)


@pytest.fixture(scope="module")
def nonlinear_loop(proto, ctl, tmp_path_factory):
    # one compilation for the module (a few seconds); the cache directory is the test's own
    return FastRealisticLoop(proto, ctl, model="nonlinear", compiled=True, cache_dir=tmp_path_factory.mktemp("cc"))


def _states(res) -> np.ndarray:
    return np.hstack([res.x, res.i, res.y])


def _deviation(fast: np.ndarray, ref: np.ndarray) -> float:
    """Largest deviation relative to each state's own range over the trajectory."""
    span = np.maximum(np.max(np.abs(ref), axis=0), 1e-30)
    return float(np.max(np.abs(fast - ref) / span))


def _x0(n: int = 8) -> np.ndarray:
    return 1e-4 * np.eye(n)[0]


def _batch_states(res, b: int) -> np.ndarray:
    return np.hstack([res.x[:, b], res.i[:, b], res.y[:, b]])


def _same_events(got, want, atol: float) -> None:
    """The same kinds and channels in the same order, at times equal to ``atol`` (s)."""
    assert [(e.kind, e.channel) for e in got] == [(e.kind, e.channel) for e in want]
    np.testing.assert_allclose([e.time for e in got], [e.time for e in want], rtol=0, atol=atol)


@pytest.mark.parametrize("init", ["settled", "zero"])
def test_lti_is_the_reference(proto, ctl, init):
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.01, model="lti", controller_init=init)
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.01, model="lti", controller_init=init)
    np.testing.assert_array_equal(fast.t, ref.t)
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 1e-12
    np.testing.assert_allclose(fast.u[:, 0], ref.u, atol=1e-12)
    np.testing.assert_allclose(fast.v_samples[:, 0], ref.v_samples, atol=1e-12)
    np.testing.assert_allclose(fast.max_abs_input[0], ref.max_abs_input, rtol=1e-12)
    # the crossings of the same exponentials through states equal to 1e-12: times to 1e-15 s
    _same_events(fast.events[0], ref.events, 1e-15)


# The LTP run spans more than the 125-sample cycle after which the transitions are reused.
@pytest.mark.parametrize("init", ["settled", "zero"])
def test_ltp_matches_dop853(proto, ctl, init):
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.013, model="ltp", controller_init=init)
    tight = simulate_realistic_reference(proto, ctl, _x0(), 0.013, model="ltp", controller_init=init, rtol=1e-12,
                               atol_scale=1e-12)
    # measured 1.3e-9: the Magnus steps (8 per output interval) against DOP853 at rtol 1e-12
    assert _deviation(_batch_states(fast, 0), _states(tight)) < 2e-8
    np.testing.assert_allclose(fast.max_abs_input[0], tight.max_abs_input, rtol=1e-8)
    np.testing.assert_allclose(fast.max_abs_displacement[0], tight.max_abs_displacement, rtol=1e-8)
    np.testing.assert_allclose(fast.max_abs_bearing_displacement[0], tight.max_abs_bearing_displacement, rtol=1e-8)
    # states equal to 2e-8 of their range shift a crossing by that over the slope: 1e-9 s is 4e-5
    # of an output interval (25 us)
    _same_events(fast.events[0], tight.events, 1e-9)


@pytest.mark.parametrize("init", ["settled", "zero"])
def test_nonlinear_matches_dop853(proto, ctl, nonlinear_loop, init):
    fast = nonlinear_loop.simulate(_x0(), 0.005, controller_init=init)
    assert fast.method == "dop853-c"
    tight = simulate_realistic_reference(proto, ctl, _x0(), 0.005, model="nonlinear", controller_init=init, rtol=1e-12,
                               atol_scale=1e-12)
    # measured 8e-10 (settled) and 4e-9 (zero): more accurate than the reference's default rtol 1e-9
    assert _deviation(_batch_states(fast, 0), _states(tight)) < 5e-8
    np.testing.assert_allclose(fast.max_abs_input[0], tight.max_abs_input, rtol=1e-8)
    # states equal to 2e-8 of their range shift a crossing by that over the slope: 1e-9 s is 4e-5
    # of an output interval (25 us)
    _same_events(fast.events[0], tight.events, 1e-9)


def test_nonlinear_default_reference_within_its_accuracy(proto, ctl, nonlinear_loop):
    """Against the reference at its defaults (rtol 1e-9) the difference is the reference's own error."""
    fast = nonlinear_loop.simulate(_x0(), 0.003, controller_init="settled")
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.003, model="nonlinear", controller_init="settled")
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 1e-5


def test_nonlinear_virtual_machine_equals_compiled(proto, ctl, nonlinear_loop):
    vm = FastRealisticLoop(proto, ctl, model="nonlinear", compiled=False)
    assert vm.method == "dop853-vm"
    a = vm.simulate(_x0(), 0.001)
    b = nonlinear_loop.simulate(_x0(), 0.001)
    np.testing.assert_allclose(_batch_states(a, 0), _batch_states(b, 0), rtol=1e-11, atol=1e-18)


def _three(n: int = 8) -> np.ndarray:
    rng = np.random.default_rng(5)
    X0 = np.zeros((3, n))
    X0[:, : n // 2] = 1e-4 * rng.uniform(-1, 1, (3, n // 2))
    return X0


@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_batch_equals_single(proto, ctl, nonlinear_loop, model):
    loop = nonlinear_loop if model == "nonlinear" else FastRealisticLoop(proto, ctl, model=model)
    X0 = _three()
    many = loop.simulate(X0, 0.004, controller_init="settled")
    for b in range(3):
        one = loop.simulate(X0[b], 0.004, controller_init="settled")
        # the same arithmetic up to the order of the BLAS sums
        assert _deviation(_batch_states(many, b), _batch_states(one, 0)) < 1e-12
        np.testing.assert_allclose(many.max_abs_input[b], one.max_abs_input[0], rtol=1e-12)
        _same_events(many.events[b], one.events[0], 1e-15)


def test_summary_store_same_figures(proto, ctl):
    loop = FastRealisticLoop(proto, ctl, model="ltp")
    grid = loop.simulate(_three(), 0.005)
    summary = loop.simulate(_three(), 0.005, store="summary")
    assert summary.x is None and summary.y_samples is None
    np.testing.assert_array_equal(summary.max_abs_input, grid.max_abs_input)
    np.testing.assert_array_equal(summary.final_state, grid.final_state)
    assert summary.events == grid.events
    np.testing.assert_allclose(grid.final_state[1], _batch_states(grid, 1)[-1])


def test_trajectory_is_a_realistic_result(proto, ctl):
    res = simulate_realistic_batch(proto, ctl, _three(), 0.003, model="lti")
    one = res.trajectory(2)
    assert isinstance(one, RealisticResult)
    ref = simulate_realistic_reference(proto, ctl, _three()[2], 0.003, model="lti")
    np.testing.assert_allclose(one.max_abs_input, ref.max_abs_input, rtol=1e-12)
    assert one.t_samples.shape == ref.t_samples.shape
    assert sorted(one.to_dict()) == sorted(ref.to_dict())


def test_current_limit_clips_like_the_reference(proto):
    loop_spec = LoopSpec(amplifier=AmplifierSpec(current_limit=1.0))
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, loop=loop_spec)
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.01, model="ltp", controller_init="zero")
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.01, model="ltp", controller_init="zero", rtol=1e-12,
                             atol_scale=1e-12)
    assert np.all(fast.max_abs_input[0] <= 1.0 + 1e-12)
    assert fast.max_abs_command[0, 0] > 1.0          # the command exceeds the limit; the current does not
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 2e-8


def test_contact_ends_the_trajectory_as_the_reference(proto):
    ctl = controller_from_gain(np.zeros((4, 4)), 4, 4)    # no control: the rotor falls onto the bearing
    X0 = np.vstack([_x0(), 2 * _x0()])
    fast = simulate_realistic_batch(proto, ctl, X0, 0.05, model="lti")
    for b in range(2):
        ref = simulate_realistic_reference(proto, ctl, X0[b], 0.05, model="lti")
        assert ref.terminated and fast.terminated[b]
        _same_events(fast.events[b], ref.events, 1e-15)
        one = fast.trajectory(b)
        assert one.t.size == ref.t.size
        np.testing.assert_allclose(one.x, ref.x, rtol=1e-10, atol=1e-16)
        np.testing.assert_allclose(fast.max_abs_bearing_displacement[b], ref.max_abs_bearing_displacement,
                                   rtol=1e-12)
    assert np.isnan(fast.x[-1, 0, 0])              # after its end a trajectory is NaN on the grid


def test_noise_is_the_reference_realization(proto):
    loop_spec = LoopSpec(sensor=SensorSpec(noise_rms=2e-6))
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, loop=loop_spec)
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.003, model="lti", noise=True, seed=3)
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.003, model="lti", noise=True, seed=3)
    np.testing.assert_allclose(fast.y_samples[:, 0], ref.y_samples, rtol=1e-12, atol=1e-18)
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 1e-12


@pytest.mark.parametrize("kwargs, name", [
    ({"model": "exact"}, "model"),
    ({"store": "all"}, "store"),
    ({"controller_init": "warm"}, "controller_init"),
    ({"substeps": 0}, "substeps"),
    ({"compiled": "yes"}, "compiled"),
    ({"t_end": 0.0}, "t_end"),
    ({"t_end": 5e-5}, "t_end"),
    ({"t_end": "soon"}, "t_end"),
    ({"X0": np.zeros((2, 7))}, "X0"),
    ({"X0": np.full(8, np.nan)}, "X0"),
    ({"X0": np.zeros((0, 8))}, "X0"),
    ({"magnus_steps": 0}, "magnus_steps"),
    ({"steps": 3}, "steps"),
])
def test_bad_inputs_named(proto, ctl, kwargs, name):
    args = {"X0": _x0(), "t_end": 0.001}
    args.update(kwargs)
    X0, t_end = args.pop("X0"), args.pop("t_end")
    with pytest.raises(ArgumentError, match=name):
        simulate_realistic_batch(proto, ctl, X0, t_end, **args)


def test_bad_controllers_and_models(proto, ctl):
    continuous = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2, loop=LoopSpec(digital=None))
    with pytest.raises(ArgumentError, match="sampled"):
        simulate_realistic_batch("academic", continuous, [1e-4, 0, 0, 0], 0.001)
    with pytest.raises(ArgumentError, match="controller"):
        simulate_realistic_batch(proto, np.eye(4), _x0(), 0.001)
    small = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
    with pytest.raises(ArgumentError, match="sensor"):
        simulate_realistic_batch(proto, small, _x0(), 0.001)
    with pytest.raises(ArgumentError, match="time-periodic"):
        simulate_realistic_batch("academic", small, [1e-4, 0, 0, 0], 0.001, model="ltp")
    with pytest.raises(ArgumentError, match="nonlinear"):
        simulate_realistic_batch("academic", small, [1e-4, 0, 0, 0], 0.001, model="nonlinear")
    summary = simulate_realistic_batch(proto, ctl, _x0(), 0.001, store="summary")
    with pytest.raises(ArgumentError, match="store"):
        summary.trajectory(0)
    with pytest.raises(ArgumentError, match="b must"):
        simulate_realistic_batch(proto, ctl, _x0(), 0.001).trajectory(1)


def test_other_sampling_and_delay(proto):
    """No common cycle of sampling and ripple within the horizon, no delay: still the reference."""
    loop_spec = LoopSpec(digital=DigitalSpec(Ts=1.3e-4, delay_samples=0))
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1.3e-4), THETA, loop=loop_spec)
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.004, model="ltp", controller_init="settled", substeps=3)
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.004, model="ltp", controller_init="settled", substeps=3,
                             rtol=1e-12, atol_scale=1e-12)
    np.testing.assert_array_equal(fast.t, ref.t)
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 2e-8


def test_nonlinear_current_limit_in_the_sample_function(proto):
    """The clipping inside the CasADi sample function (virtual machine: no second compilation)."""
    loop_spec = LoopSpec(amplifier=AmplifierSpec(current_limit=2.0))
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), THETA, loop=loop_spec)
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.002, model="nonlinear", controller_init="zero",
                                    compiled=False)
    ref = simulate_realistic_reference(proto, ctl, _x0(), 0.002, model="nonlinear", controller_init="zero", rtol=1e-12,
                             atol_scale=1e-12)
    assert fast.max_abs_command[0, 0] > 2.0 >= fast.max_abs_input[0, 0] - 1e-12
    assert _deviation(_batch_states(fast, 0), _states(ref)) < 5e-8


def test_nonlinear_summary_in_groups(nonlinear_loop, monkeypatch):
    """A large nonlinear summary batch runs in groups (bounded memory): the same figures."""
    import mancal.simulation.fast_realistic as fr

    X0 = _three()
    whole = nonlinear_loop.simulate(X0, 0.002, store="summary")
    monkeypatch.setattr(fr, "_NONLINEAR_POINTS", 2 * 20 * 4 * 28)       # two trajectories per group
    grouped = nonlinear_loop.simulate(X0, 0.002, store="summary")
    np.testing.assert_array_equal(grouped.max_abs_input, whole.max_abs_input)
    np.testing.assert_array_equal(grouped.final_state, whole.final_state)
    assert grouped.events == whole.events and grouped.batch == 3


def test_nonlinear_fewer_steps_than_output_points(proto, ctl):
    """Two integration steps per sample, the middle output points from the Hermite interpolant."""
    fast = simulate_realistic_batch(proto, ctl, _x0(), 0.003, model="nonlinear", controller_init="settled",
                                    compiled=False, steps=2)
    tight = simulate_realistic_reference(proto, ctl, _x0(), 0.003, model="nonlinear", controller_init="settled",
                                         rtol=1e-12, atol_scale=1e-12)
    assert _deviation(_batch_states(fast, 0), _states(tight)) < 1e-6          # measured 1.1e-7
