"""The report section "From the thesis to the machine" (issue 10 item 8), on a reduced set for speed."""
from __future__ import annotations

import re

import numpy as np
import pytest

import mancal
from mancal.loop.augment import pd2p
from mancal.loop.controller import controller_from_parametrization, controller_loop
from mancal.loop.sampled import discretize_parametrization
from mancal.report.machine import (loop_costs, loop_initial_state, machine_section, sensor_pd_parametrization,
                                   state_feedback_controller)
from mancal.simulation.realistic import simulate_realistic

X0 = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def pd2p_gain(proto):
    return np.asarray(mancal.design(proto, "pd2p").F, dtype=float)


@pytest.fixture(scope="module")
def section(tmp_path_factory, proto, pd2p_gain):
    out = tmp_path_factory.mktemp("machine")
    lines: list[str] = []
    md, merit = machine_section(out, lines.append, specs=("proto-pd2p", "proto-pd2p-current"), t_end=0.006,
                                bound_intervals=30, thesis_gains={"pd2p": pd2p_gain})
    return out, md, merit, lines


def test_full_matrix_filtered_pd_is_pd2p_for_the_thesis_gain(proto, pd2p_gain):
    p, d = pd2p_gain[0, 0], pd2p_gain[0, 4]
    par = sensor_pd_parametrization(4, 4, 1e-4)
    theta = np.r_[pd2p_gain[:, :4].ravel(), pd2p_gain[:, 4:].ravel()]
    assert np.allclose(par.K(theta), pd2p(4, 4, tau=1e-4).K([p, d]), rtol=1e-14, atol=1e-9)
    # an off-diagonal velocity gain goes through the filter of ITS sensor: column j and filter j
    F = np.zeros((4, 8))
    F[0, 4 + 2] = 1.0
    K = par.K(np.r_[F[:, :4].ravel(), F[:, 4:].ravel()])
    assert K[0, 2] == pytest.approx(1e4) and K[0, 4 + 2] == pytest.approx(-1e4)
    assert np.count_nonzero(K[:4]) == 2
    ctl = state_feedback_controller(proto, pd2p_gain)
    ref = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [p, d],
                                          discrete_par=discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4))
    assert np.allclose(ctl.gain(discrete=True), ref.gain(discrete=True), rtol=1e-12, atol=1e-9)
    with pytest.raises(mancal.ArgumentError, match="F must have shape"):
        state_feedback_controller(proto, pd2p_gain[:, :4])


def test_loop_costs_match_the_spec_design_and_the_simulation(proto):
    from mancal.analysis.bound import compare_controller, optimal_bound
    from mancal.loop.spec import load_spec
    from mancal.synthesis.spec_design import design_from_spec
    from dataclasses import replace

    sd = design_from_spec(replace(load_spec("proto-pd2p"), continuous_reference=False), proto)
    ctl = sd.controller
    c = loop_costs(proto, ctl, X0, "settled")
    # the trace criterion with the settled initial weight is exactly the spec's design cost
    assert c["trace"] == pytest.approx(ctl.results["cost"], rel=1e-9)
    # the exact cost from x0 is the simulated integral (trapezoidal, converging with the output
    # points per sample) plus a small tail beyond the bound's 21 ms horizon
    b = optimal_bound(proto, X0, intervals=30)
    sim = compare_controller(proto, b, ctl, controller_init="settled", substeps=64)
    assert sim["cost"] <= c["x0"] and sim["cost"] == pytest.approx(c["x0"], rel=1e-5)
    assert c["x0"] > b.cost
    # the initial state is the simulation's: with a zero controller state the costs differ
    z = loop_costs(proto, ctl, X0, "zero")
    assert z["x0"] > 10 * c["x0"]
    T, cl = loop_initial_state(proto, ctl, "zero")
    assert np.all(T[-ctl.nk:] == 0.0) and cl.stabilizing


def test_section_markdown_numbers_match_direct_computations(section, proto, pd2p_gain):
    out, md, merit, lines = section
    assert md.startswith("## From the thesis to the machine\n")
    assert lines and all(line.startswith("machine:") for line in lines)
    ctl = state_feedback_controller(proto, pd2p_gain)
    rho = controller_loop(proto, ctl).spectral_radius
    row = re.search(r"^\| PD2p \| ([0-9.]+) \| (yes|\*\*no\*\*) \| ([0-9.]+) / ([0-9.]+) / ([0-9.]+) \| "
                    r"([0-9.]+) / ([0-9.]+) / ([0-9.]+) \|", md, flags=re.M)
    assert row is not None, md
    assert float(row.group(1)) == pytest.approx(rho, abs=6e-6) and row.group(2) == "yes"
    # current peaks, settled and zero, on the LTI model against the simulation itself
    for init, col in (("settled", 3), ("zero", 6)):
        r = simulate_realistic(proto, ctl, X0, 0.006, model="lti", controller_init=init)
        assert float(row.group(col)) == pytest.approx(float(np.max(r.max_abs_input)), abs=6e-4)
    assert merit["designs"]["PD2p"]["current_peak"]["zero"]["lti"] > 10.0     # the derivative kick
    # the sensor-point peaks, certified, against sensor_sensitivity_peaks on the same loop
    from mancal.loop.sensitivity import sensor_sensitivity_peaks

    cl = controller_loop(proto, ctl)
    pk = sensor_sensitivity_peaks(cl.loop, cl.K, Ts=cl.Ts, method="hamiltonian")
    srow = re.search(r"^\| PD2p \| sensor \(realistic loop\) \| (.*)$", md, flags=re.M)
    cells = srow.group(1).split(" | ")
    for k in range(4):
        assert cells[k] == f"{pk.peaks[k]:.3f} zone {pk.zones[k]}"
    assert merit["designs"]["PD2p"]["mimo_peak"] == pytest.approx(pk.mimo_peak, rel=1e-9)
    # the state-feedback analysis is there, labelled as the plant input of the ideal loop
    assert "| PD2p | plant input (state feedback, ideal loop" in md
    # no bare zone letter in parentheses after a number (would read as amperes)
    assert re.search(r"\d \([ABCD]\)", md) is None


def test_section_sentences_follow_the_values(section, proto):
    out, md, merit, lines = section
    I0 = float(proto.parameters.I_0)
    pd = merit["designs"]["PD2p"]["current_peak"]
    for init in ("settled", "zero"):
        over = [m for m, v in pd[init].items() if v > I0]
        txt = f"With the controller state {init}, "
        part = md.split(txt)[1].split(".")[0]
        assert ("PD2p exceeds `I_0`" in part) == bool(over)
        for m in over:
            assert m in part
    # spec designs: the constrained one whose constraint is inactive is the same controller
    d = merit["designs"]["proto-pd2p-current"]
    if d["same_as"] == "proto-pd2p":
        assert "proto-pd2p-current is proto-pd2p" in md
    if not any(c["active"] for c in d["constraints"]):
        assert "No constraint is active at the optimum of proto-pd2p-current" in md
    # the bound: every ratio is a cost over the same bound, and the claim is quoted
    b = merit["bound"]
    assert b["claim"] in md and b["certified"] is True
    for name, e in merit["designs"].items():
        for init, ratio in e["ratio"].items():
            assert ratio == pytest.approx(e["cost_x0"][init] / b["cost"], rel=1e-12)
            assert ratio > 1.0
    assert ("all are at least 1." in md) == all(r >= 1 - 1e-9 for e in merit["designs"].values()
                                                   for r in e["ratio"].values())
    # constraint rows: value, limit, active from the design
    for c in d["constraints"]:
        assert f"| proto-pd2p-current | {c['name']} |" in md


def test_section_figures_are_written(section):
    out, md, merit, lines = section
    for stem in ("machine_responses", "machine_sensitivity"):
        for suffix in (".png", ".svg"):
            f = out / f"{stem}{suffix}"
            assert f.exists() and f.stat().st_size > 1000, f
        assert f"({stem}.png)" in md
