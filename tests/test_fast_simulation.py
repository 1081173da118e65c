"""The batched exact simulation against the reference DOP853 simulation, model by model."""
from __future__ import annotations

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.simulation.fast import output_grid, simulate_batch
from mancal.simulation.simulate import simulate


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def gain(proto):
    return mancal.design(proto, "pd2p").F


def _x0s(n: int, scale: float) -> np.ndarray:
    rng = np.random.default_rng(7)
    X0 = np.zeros((3, n))
    X0[:, : n // 2] = scale * rng.uniform(-1, 1, (3, n // 2))
    return X0


def _max_error(fast, ref) -> float:
    """Largest deviation relative to the trajectory's own largest magnitude, per state."""
    span = np.maximum(np.max(np.abs(ref), axis=0), 1e-30)
    return float(np.max(np.abs(fast - ref) / span))


# DOP853 runs at rtol 1e-8 with atol a millionth of a micrometre: agreement to 1e-6 of each
# state's own range is the reference's accuracy, with a margin of 100.
@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_matches_dop853(proto, gain, model):
    X0 = _x0s(proto.n, 5e-5)
    t_end = 0.02
    t = output_grid(proto, t_end)
    fast = simulate_batch(proto, gain, X0, t_end, model=model, t_eval=t)
    assert fast.x.shape == (t.size, 3, proto.n)
    for b in range(3):
        ref = simulate(proto, gain, X0[b], t_end, model=model, t_eval=t, terminal=False, method="DOP853")
        assert ref.t.size == t.size
        assert _max_error(fast.x[:, b], ref.x) < 1e-6, model
        np.testing.assert_allclose(fast.max_abs_input[b], np.max(np.abs(ref.u), axis=0), rtol=1e-5)


def test_batch_equals_single(proto, gain):
    X0 = _x0s(proto.n, 5e-5)
    many = simulate_batch(proto, gain, X0, 0.01, model="ltp")
    one = simulate_batch(proto, gain, X0[1], 0.01, model="ltp")
    # The two differ in the order of BLAS summation only. Each output is Phi(tau) M^k x0 with
    # k <= 2 periods; every product adds n eps (|Phi| |M|^k |x0|), and that is at most 1.9
    # times each state's own range on this trajectory (measured), so the difference is below
    # (k + 1) n eps 1.9 ~ 1e-14 of the state's range: 1e-12 leaves a factor of 100. (An
    # entrywise rtol fails where a state crosses zero: 1.06e-12 at a value 3e-5 of its range.)
    span = np.max(np.abs(one.x[:, 0]), axis=0)
    assert np.all(np.abs(many.x[:, 1] - one.x[:, 0]) <= 1e-12 * span)


def test_floquet_horizon_independent_of_grid(proto, gain):
    """Phi(tau) M^k on two different grids agrees at common times (periods are stitched right)."""
    T = np.pi / proto.parameters.w
    x0 = _x0s(proto.n, 5e-5)[0]
    a = simulate_batch(proto, gain, x0, 10 * T, model="ltp", t_eval=np.linspace(0, 10 * T, 11))
    b = simulate_batch(proto, gain, x0, 10 * T, model="ltp", t_eval=np.linspace(0, 10 * T, 321))
    np.testing.assert_allclose(a.x[:, 0], b.x[::32, 0], rtol=1e-10, atol=1e-16)


def test_current_limit_reported(proto):
    """The thesis's LQR from x0 = 1e-4 e1 on the LTP model drives |u| past I_0 (see mancal.simulate)."""
    F = mancal.design(proto, "lqr").F
    x0 = 1e-4 * np.eye(proto.n)[0]
    fast = simulate_batch(proto, F, x0, 0.005, model="ltp")
    ref = simulate(proto, F, x0, 0.005, model="ltp", terminal=False, method="DOP853")
    first = [e.time for e in ref.events if e.kind == "current"][0]
    period = np.pi / proto.parameters.w
    assert abs(fast.current_exceeded_at[0] - first) <= period / 32 + 1e-12
    assert np.isnan(fast.contact_at[0])


def test_matrix_system_lti_only():
    acad = mancal.load_system("academic")
    F = mancal.design(acad, "lqr").F
    res = simulate_batch(acad, F, 1e-4 * np.eye(acad.n)[0], 1.0)
    ref = simulate(acad, F, 1e-4 * np.eye(acad.n)[0], 1.0, t_eval=res.t, rtol=1e-12, atol=1e-18,
                   method="DOP853")
    assert _max_error(res.x[:, 0], ref.x) < 1e-6
    with pytest.raises(ArgumentError, match="motor-bearing"):
        simulate_batch(acad, F, np.zeros(acad.n), 1.0, model="ltp")


@pytest.mark.parametrize("kwargs, match", [
    ({"X0": np.zeros((2, 3))}, "X0 must have shape"),
    ({"X0": np.full(8, np.nan)}, "non-finite"),
    ({"t_end": -1.0}, "t_end"),
    ({"model": "ode"}, "model"),
    ({"t_eval": [0.0, 0.5, 0.2]}, "t_eval"),
    ({"rtol": 1.0}, "rtol"),
])
def test_bad_input(proto, gain, kwargs, match):
    args = {"X0": np.zeros(8), "t_end": 0.01, **kwargs}
    X0, t_end = args.pop("X0"), args.pop("t_end")
    with pytest.raises(ArgumentError, match=match):
        simulate_batch(proto, gain, X0, t_end, **args)
