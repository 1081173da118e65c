"""The exact simulation path (expm, Floquet, CVODES) against the DOP853 reference, events between samples."""
from __future__ import annotations

import io
import json
import math
import re
from contextlib import redirect_stdout

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.model.systems import System
from mancal.simulation.fast import output_grid, simulate_batch
from mancal.simulation.simulate import Limits, simulate

X0 = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def pd2p(prototype):
    return mancal.design(prototype, "pd2p").F


def _kinds(res):
    return [(e.kind, e.channel) for e in res.events]


def _extrema_error(fast, ref) -> float:
    """Largest difference of max_t |x_j| relative to each state's range."""
    peak_f, peak_r = np.max(np.abs(fast.x), axis=0), np.max(np.abs(ref.x), axis=0)
    return float(np.max(np.abs(peak_f - peak_r) / np.maximum(peak_r, 1e-30)))


# The reference runs at rtol 1e-8 (atol a millionth of a micrometre); the exact path is tighter.
# Extrema on the same grid then agree to ~1e-8 of each state's range: 1e-6 leaves a margin of 100.
# An event time moves by the margin's error over its slope: ~1e-8 I_0 / (1e4 A/s) ~ 1e-12 s for a
# current event (the command changes by ~I_0 in 0.1 ms), so 1e-9 s is a margin of 1000.
@pytest.mark.parametrize("law", ["lqr", "pd2p"])
@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
@pytest.mark.parametrize("terminal", [("contact",), True])
def test_exact_matches_dop853(prototype, law, model, terminal):
    F = mancal.design(prototype, law).F
    fast = simulate(prototype, F, X0, 0.02, model=model, terminal=terminal)
    ref = simulate(prototype, F, X0, 0.02, model=model, terminal=terminal, method="DOP853")
    assert fast.method == {"lti": "expm", "ltp": "floquet", "nonlinear": "cvodes"}[model]
    assert _kinds(fast) == _kinds(ref) and fast.terminated == ref.terminated
    for e, f in zip(fast.events, ref.events):
        assert abs(e.time - f.time) < 1e-9 and e.value == pytest.approx(f.value, rel=1e-6)
    assert fast.t.size == ref.t.size and abs(fast.t[-1] - ref.t[-1]) < 1e-9
    assert _extrema_error(fast, ref) < 1e-6
    span = np.max(np.abs(ref.x), axis=0)
    assert np.max(np.abs(fast.x[-1] - ref.x[-1]) / span) < 1e-6


def test_ltp_current_event_is_found_in_the_thesis_case(prototype, pd2p):
    """The README's case: PD2p from 1e-4 e1 on [5.4] asks more than I_0 (the first event, a current one)."""
    res = simulate(prototype, pd2p, X0, 0.01, model="ltp")
    assert res.events[0].kind == "current" and res.terminated
    assert abs(res.events[0].value) == pytest.approx(mancal.physical_limits(prototype).bias_current, rel=1e-9)


def test_nonlinear_open_loop_contact_matches_reference(prototype):
    # Near contact the network force grows without bound: the two paths still meet the gap at
    # the same time to ~1e-10 s (the fall takes 4 ms); 1e-8 s is a margin of 100.
    fast = simulate(prototype, np.zeros((4, 8)), X0, 0.05, model="nonlinear")
    ref = simulate(prototype, np.zeros((4, 8)), X0, 0.05, model="nonlinear", method="DOP853")
    assert _kinds(fast) == _kinds(ref) == [("contact", 0)]
    assert abs(fast.events[0].time - ref.events[0].time) < 1e-8
    assert fast.events[0].value == pytest.approx(prototype.parameters.h, rel=1e-9)
    with pytest.raises(ArgumentError, match="let contact stop the run"):
        simulate(prototype, np.zeros((4, 8)), X0, 0.05, model="nonlinear", terminal=False)


def _oscillator(omega: float) -> System:
    """Four undamped axes q'' = -omega^2 q: q(t) = (v0 / omega) sin(omega t) from the centre."""
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-omega ** 2 * np.eye(4), np.zeros((4, 4))]])
    return System(name="oscillator", A=A, B=np.zeros((8, 4)), Q=np.eye(8), R=np.eye(4), parameters=None)


def test_dip_between_samples_is_located():
    """A peak that exceeds the gap by 1e-7 between two samples (both inside it) is still contact."""
    omega, h, t_end = 20.0, 4e-4, 0.2  # one peak: the next is at 0.24 s
    t = output_grid(_oscillator(omega), t_end)  # 2001 samples: omega dt = 0.002 rad
    # Put the peak at pi/(2 omega) + shift half-way between two samples: they sit
    # (omega dt/2)^2/2 = 5e-7 of it below it, so on the grid the margin never reaches zero.
    shift = (t[1] - t[0]) / 2 - (math.pi / (2 * omega)) % (t[1] - t[0])
    amplitude = h * (1 + 1e-7)
    x0 = np.zeros(8)
    x0[0] = amplitude * math.sin(-omega * shift)
    x0[4] = amplitude * omega * math.cos(-omega * shift)
    lim = Limits(gap=h, bias_current=1.0, sensor_to_bearing=np.eye(4), contact="axis")
    sys = _oscillator(omega)
    grid_only = np.max(np.abs(simulate(sys, np.zeros((4, 8)), x0, t_end, limits=None).x[:, 0]))
    assert grid_only < h  # the samples alone never touch
    res = simulate(sys, np.zeros((4, 8)), x0, t_end, limits=lim)
    assert _kinds(res) == [("contact", 0)] and res.terminated
    # q(t) = amplitude sin(omega (t - shift)): the first time it reaches h, 2.2e-5 s before the
    # peak. Near the peak the time is ill-conditioned: a margin rounding of 1e-16 h moves it by
    # ~1e-16 / (2.2e-5 omega^2) ~ 1e-14 s; the bound 1e-10 s leaves room for the root's tolerance.
    exact = (math.asin(h / amplitude) / omega) + shift
    assert res.events[0].time == pytest.approx(exact, abs=1e-10)
    assert res.events[0].value == pytest.approx(h, rel=1e-12)


def test_coarse_t_eval_finds_the_same_events(prototype, pd2p):
    """Events are located on the default grid whatever the output times."""
    fine = simulate(prototype, pd2p, X0, 0.005, model="ltp", terminal=False)
    coarse = simulate(prototype, pd2p, X0, 0.005, model="ltp", terminal=False, t_eval=[0.0, 0.005])
    assert coarse.t.tolist() == [0.0, 0.005] and _kinds(coarse) == _kinds(fine)
    assert [e.time for e in coarse.events] == pytest.approx([e.time for e in fine.events], abs=1e-12)
    np.testing.assert_allclose(coarse.x[-1], fine.x[-1], rtol=0, atol=1e-12 * np.abs(fine.x).max())


@pytest.mark.parametrize("model", ["lti", "ltp", "nonlinear"])
def test_batch_and_single_share_the_propagation(prototype, pd2p, model):
    # Rows of equal size (the nonlinear tolerance follows the batch's largest state).
    X0 = np.vstack([X0_ := 5e-5 * np.eye(8)[0], -X0_, 5e-5 * np.eye(8)[1]])
    t = output_grid(prototype, 0.005)
    batch = simulate_batch(prototype, pd2p, X0, 0.005, model=model, t_eval=t)
    for b in range(3):
        one = simulate(prototype, pd2p, X0[b], 0.005, model=model, t_eval=t, limits=None)
        # Same propagation; only the order of BLAS sums differs: ~1e-15 of the size.
        np.testing.assert_allclose(batch.x[:, b], one.x, rtol=0, atol=1e-12 * np.abs(one.x).max())


def test_bad_method_and_tolerance(prototype, pd2p):
    with pytest.raises(ArgumentError, match="method must be one of"):
        simulate(prototype, pd2p, X0, 0.01, method="RK99")
    with pytest.raises(ArgumentError, match="rtol"):
        simulate(prototype, pd2p, X0, 0.01, model="nonlinear", rtol=1.0)
    with pytest.raises(ArgumentError, match="atol"):
        simulate(prototype, pd2p, X0, 0.01, model="nonlinear", atol=-1.0)


def test_cli_text_has_units_and_names(prototype):
    from mancal.cli.main import main

    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["simulate", "--law", "pd2p", "--t-end", "0.005"]) == 0
    lines = out.getvalue().splitlines()
    models = [ln for ln in lines if ln.lstrip().startswith(("lti", "ltp", "nonlinear"))]
    assert len(models) == 3 and "channel" not in out.getvalue()
    # Every "name = number" carries a unit of the system (s, m, m/s, A).
    for ln in lines:
        for value, unit in re.findall(r"= (-?\d[\d.e+-]*)( m/s| m| A| s)?\b", ln):
            assert unit, f"no unit after {value} in {ln!r}"
    assert "current: |a.u_x| reached I_0 (a.u_x = -1.17 A) at t = " in models[1]
    with redirect_stdout(io.StringIO()) as js:
        assert main(["simulate", "--law", "pd2p", "--t-end", "0.005", "--model", "ltp", "--json"]) == 0
    r = json.loads(js.getvalue())["results"]["ltp"]
    assert r["method"] == "floquet" and r["events"][0]["kind"] == "current"


def test_plot_with_currents(tmp_path, prototype, pd2p):
    from mancal.plot.simulation import plot_responses

    res = {m: simulate(prototype, pd2p, X0, 0.005, model=m) for m in ("lti", "ltp")}
    files = plot_responses({"pd2p": res}, tmp_path / "r.png", gap=4e-4, bias_current=1.17,
                           state_names=prototype.state_names, input_names=prototype.input_names)
    assert [f.suffix for f in files] == [".png", ".svg"]
    svg = files[1].read_text()
    assert "a.u_x" in svg and "I_0" in svg


def test_a_model_that_fails_at_contact_ends_at_contact():
    """Where the nonlinear model gives out (the network is singular at the gap), the event is the
    last time it still holds: shown on an exact cosh fall whose dense solution fails past contact."""
    from mancal.simulation.exact import Propagation, lti_propagation, locate_events

    lam, h, q0 = 50.0, 4e-4, 1e-4
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [lam ** 2 * np.eye(4), np.zeros((4, 4))]])
    t = np.linspace(0.0, 0.1, 201)
    exact = lti_propagation(A, q0 * np.eye(8)[:1], t)
    t_contact = math.acosh(h / q0) / lam
    after = int(np.searchsorted(t, t_contact))  # the first sample the failing model does not reach
    x = exact.x.copy()
    x[after:] = np.nan

    def state(b, k, time):
        return exact.state(b, k, time) if time <= t_contact else np.full(8, np.nan)

    run = Propagation(t=t, x=x, method="test", failed=np.array([after]), state=state)
    lim = Limits(gap=h, bias_current=1.0, sensor_to_bearing=np.eye(4))
    events, k, xe = locate_events(run, 0, lim, np.zeros((4, 8)), frozenset({"contact"}))
    assert [(e.kind, e.channel) for e in events] == [("contact", 0)] and k == after - 1
    # Bisection to 1e-12 of the sample interval (5e-4 s): 5e-16 s, far below the bound.
    assert events[0].time == pytest.approx(t_contact, abs=1e-12)
    assert events[0].value == pytest.approx(h, rel=1e-9) and xe[0] == pytest.approx(h, rel=1e-9)
