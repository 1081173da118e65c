"""The realistic loop about a loaded operating point: limits on the total current and state.

A loaded package's plant works in deviations ``du = u - u_op``, ``dx = x - x_op``: the realistic
loop's coil currents ``i`` are deviations, and the bias current bounds ``u_op + i``. The
spec-designed controller on the shipped ``three_pole_mass`` (gravity carried by
``u_op,y = -0.419 A`` of ``I_0 = 2.196 A``) is simulated on the LTI and nonlinear realistic
loops; its events and verdicts are checked against the trajectory's own ``u_op + i``, and the
crossing time against the amplifier's exact exponential, computed here from the held command.
The contact test on ``x_op + x`` is checked on a watch fed a uniform motion, whose crossing is
known in closed form.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.analysis.bound import compare_controller, optimal_bound
from mancal.analysis.unbalance import grade_unbalance
from mancal.cli.main import main
from mancal.errors import ParameterWarning
from mancal.loop.spec import spec_from_dict
from mancal.simulation.mechanics import plant_mechanics
from mancal.simulation.realistic import simulate_realistic
from mancal.simulation.realistic_events import TrajectoryWatch
from mancal.simulation.realistic_reference import simulate_realistic_reference
from mancal.synthesis.spec_design import design_from_spec

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)   # the centre is not an equilibrium
        return mancal.load_system(write_package("three_pole_mass", tmp_path_factory.mktemp("three") / "pkg"))


@pytest.fixture(scope="module")
def design(three):
    doc = {"controller": {"form": "filtered-pd", "tied": False, "tau": 1e-4, "initial": [-15000.0, -110.0],
                          "initial_state": "settled"},
           "design": {"criterion": "x0", "x0": [0.0, 1e-4, 0.0, 0.0]}}
    res = design_from_spec(spec_from_dict(doc, "three-pole spec"), system=three)
    assert res.ok
    return res.controller


def _crossing_checked(res, ctl, u_op, I0, k):
    """The first current event of input ``k`` against the exact amplifier exponential from the
    output point before it, under the held (unclipped) command, recomputed here."""
    ev = [e for e in res.events if e.kind == "current" and e.channel == k]
    total = res.i[:, k] + u_op[k]
    over = np.flatnonzero(np.abs(total) > I0)
    assert ev and over.size and over[0] > 0
    j = over[0]
    e = ev[0]
    assert res.t[j - 1] <= e.time <= res.t[j]
    # the event's level is the deviation at which the total reaches -+I_0
    assert e.value + u_op[k] == pytest.approx(math.copysign(I0, total[j]), rel=1e-12)
    wa, ga = -ctl.loop.amplifier.pole, ctl.loop.amplifier.gain
    r = ga * res.u[j, k]                                  # the command held over (t_{j-1}, t_j]
    i_at = r + (res.i[j - 1, k] - r) * math.exp(-wa * (e.time - res.t[j - 1]))
    # closed-form root of the same exponential: equal to rounding of the log (1e-12 of I_0)
    assert i_at + u_op[k] == pytest.approx(math.copysign(I0, total[j]), abs=1e-12 * I0)


@pytest.mark.parametrize("model", ["lti", "nonlinear"])
def test_current_limit_is_on_the_total_current(three, design, model):
    u_op, I0 = three.plant.operating_input, three.plant.bias_current
    assert u_op[1] == pytest.approx(-0.419, abs=5e-4)
    # From -0.1 mm the controller pushes the deviation i_y up past I_0 (+2.27 A) while the total
    # stays within (u_op < 0): within, no event. From +0.1 mm the deviation goes down to -2.27 A and
    # the total past -I_0: an event at i_y = -I_0 - u_op.
    down = simulate_realistic(three, design, [0.0, -1e-4, 0.0, 0.0], 0.02, model=model)
    up = simulate_realistic(three, design, [0.0, 1e-4, 0.0, 0.0], 0.02, model=model)
    for res in (down, up):
        np.testing.assert_array_equal(res.operating_input, u_op)
        np.testing.assert_allclose(res.max_abs_total_current, np.max(np.abs(res.i + u_op), axis=0), rtol=1e-15)
        within = bool(np.all(np.max(np.abs(res.i + u_op), axis=0) <= I0))
        assert res.to_dict()["within_bias_current"] is within
    assert down.max_abs_input[1] > I0 > down.max_abs_total_current[1]
    assert not any(e.kind == "current" for e in down.events) and down.to_dict()["within_bias_current"]
    assert up.max_abs_total_current[1] > I0 and not up.to_dict()["within_bias_current"]
    _crossing_checked(up, design, u_op, I0, 1)
    assert up.events[0].value == pytest.approx(-I0 - u_op[1], rel=1e-12)
    # the batch figures are the trajectory's
    batch = mancal.simulation.fast_realistic.simulate_realistic_batch(
        three, design, [[0.0, -1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0, 0.0]], 0.02, model=model, store="summary")
    np.testing.assert_allclose(batch.max_abs_total_current, [down.max_abs_total_current, up.max_abs_total_current],
                               rtol=1e-12, atol=1e-15)


def test_contact_is_tested_on_the_offset_state():
    """A watch of a uniform motion ``x = v t`` about ``x_op = (x_a, 0)``: the contact is where
    ``x_a + v t`` reaches the gap, and the bearing figure is of ``x_op + x``."""
    gap, xa, v = 4e-4, 1.5e-4, 1.0
    base = plant_mechanics("prototype")
    n = base.A.shape[0]
    x_op = np.zeros(n)
    x_op[0] = xa
    mech = replace(base, sensor_to_bearing=np.eye(4), gap=gap, operating_state=x_op)
    N, m = n + 4, 4
    t = np.linspace(0.0, 4e-4, 5)
    X = np.zeros((t.size, 1, N))
    X[:, 0, 0], X[:, 0, n // 2] = v * t, v
    watch = TrajectoryWatch(X[0], np.zeros((1, m)), n, m, mech, True, check_finite=False)
    watch.update(t[1:], X[1:], np.zeros((4, 1, m)), 4)
    contact = [e for e in watch.events[0] if e.kind == "contact"]
    assert len(contact) == 1 and contact[0].time == pytest.approx((gap - xa) / v, rel=1e-12)
    # the run ends at the point after the contact (t = 3e-4 s: each point is a sample here)
    assert watch.max_zb[0, 0] == pytest.approx(xa + 3e-4 * v, rel=1e-12) and watch.terminated[0]
    # without the offset the points up to 3e-4 s stay inside the gap
    plain = TrajectoryWatch(X[0], np.zeros((1, m)), n, m, replace(mech, operating_state=None), True,
                            check_finite=False)
    plain.update(t[1:4], X[1:4], np.zeros((3, 1, m)), 3)
    assert not plain.events[0]


def test_compare_controller_judges_the_total_current(three, design):
    u_op = three.plant.operating_input
    for sign in (-1.0, 1.0):
        x0 = np.array([0.0, sign * 1e-4, 0.0, 0.0])
        b = optimal_bound(three, x0, intervals=40, gap_fraction=None, horizon=0.02)
        row = compare_controller(three, b, design)
        res = simulate_realistic(three, design, x0, 0.02, model=b.model)
        total = np.max(np.abs(res.i + u_op), axis=0)
        np.testing.assert_allclose(row["max_abs_input"], total, rtol=1e-12)
        # both senses command a deviation |i_y| of 2.27 A > I_0; only from +0.1 mm does the total exceed it
        assert np.max(np.abs(res.i[:, 1])) > b.I_max
        assert row["admissible"] is bool(total.max() <= b.I_max) is (sign < 0)


def test_simulate_text_speaks_of_the_total_current(three, design, tmp_path, capsys):
    path = design.write(tmp_path / "ctl.json")
    folder = three.parameters.source
    u_op, I0 = three.plant.operating_input, three.plant.bias_current
    assert main(["simulate", "--system", str(folder), "--controller", str(path), "--model", "lti",
                 "--x0", "0,1e-4,0,0"]) == 0
    out = capsys.readouterr().out
    res = simulate_realistic(three, design, [0.0, 1e-4, 0.0, 0.0], 0.02, model="lti")
    peak = float(np.max(np.abs(res.i[:, 1] + u_op[1])))      # the coil current that flows
    assert (f"max|a.u_y| = {peak:.4g} A (the total u_op + du, u_op = {u_op[1]:.4g} A; EXCEEDS I_0 = "
            f"{I0:.4g} A)") in out
    assert f"current: |a.u_y| reached I_0 (a.u_y = u_op + du = {-I0:.4g} A, u_op = {u_op[1]:.4g} A)" in out


@pytest.mark.parametrize("model, tol", [("lti", 1e-12), ("nonlinear", 1e-8)])
def test_unbalance_about_the_operating_point(three, design, model, tol):
    """An unbalance on the loaded package (its disturbance input is the base package's: B_d holds
    no state): the fast path against the reference with the same forcing. Tolerances as in
    tests/test_realistic_unbalance.py: the exact LTI steps agree to rounding; the nonlinear fixed
    DOP853 steps to their measured 1.7e-9 of each state's range (2e-12 measured here)."""
    om = 300.0                       # the point mass states no spin: the grade's e = G / Omega here
    imb = grade_unbalance(three, 6.3, speed=om)
    fast = simulate_realistic(three, design, np.zeros(4), 0.01, model=model, unbalance=imb, speed=om)
    ref = simulate_realistic_reference(three, design, np.zeros(4), 0.01, model=model, unbalance=imb, speed=om,
                                       rtol=1e-12, atol_scale=1e-12)
    rng = np.abs(ref.x).max(axis=0)
    assert (np.abs(fast.x - ref.x) / rng).max() < tol
    u_op = three.plant.operating_input
    # the same grid, currents within tol of their range: the peaks within 10 tol of theirs (1.7 A)
    np.testing.assert_allclose(fast.max_abs_total_current, np.max(np.abs(ref.i + u_op), axis=0), rtol=10 * tol,
                               atol=10 * tol * np.abs(ref.i).max())
    # from rest, the unbalance alone moves the rotor (U Omega^2 = 20.8 N at 300 rad/s)
    assert rng[1] > 1e-5
