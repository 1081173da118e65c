"""Limits on the controller's command of a loop without computation delay: the row
``g (K(theta) Cbar x_k)_j`` is as nonlinear as the block structure's ``K(theta)``. Its rows'
gradients and Hessians (samples, ellipsoid tail, invariant ellipsoid) against central
differences, and a spec design with a held-command limit against a simulation of its loop."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.loop.command_output import CommandRow, output_at
from mancal.loop.constrained import (InitialSet, LoopDerivatives, OutputLimit, TrajectoryLimit, output_constraint,
                                     trajectory_constraint)
from mancal.loop.spec import load_spec
from mancal.synthesis.spec_design import DesignSetup, design_from_spec


def _no_delay_setup():
    spec = load_spec("proto-pd-notch")
    dig = replace(spec.loop.digital, delay_samples=0)
    spec = replace(spec, loop=replace(spec.loop, digital=dig))
    return DesignSetup(spec, mancal.load_system("prototype"), True)


@pytest.fixture(scope="module")
def setup():
    return _no_delay_setup()


def _theta(st):
    return st.theta0 + np.linspace(-0.05, 0.05, st.par.size)


def test_command_row_is_the_controller_output_and_its_jacobian(setup):
    st = setup
    th = _theta(st)
    ev = LoopDerivatives(st.loop, st.par, th)
    row = CommandRow(1, 0.7, st.loop.Cbar)
    c, dc = row.at(ev)
    x = np.cos(np.arange(st.nbar))
    assert c @ x == pytest.approx(0.7 * (st.par.K(th) @ st.loop.Cbar @ x)[1], rel=1e-12)
    h = 1e-6        # theta O(1..10): central differences of K err ~h^2 K''' << 1e-6 relative
    for j in range(th.size):
        e = np.zeros(th.size)
        e[j] = h
        fd = (CommandRow(1, 0.7, st.loop.Cbar).at(LoopDerivatives(st.loop, st.par, th + e))[0]
              - CommandRow(1, 0.7, st.loop.Cbar).at(LoopDerivatives(st.loop, st.par, th - e))[0]) / (2 * h)
        assert np.allclose(dc[j], fd, atol=1e-6 * np.abs(dc).max())


def _fd_check(f, th, h, tol):
    """The gradient and the Hessian of a scalar function of theta (value, grad, hess) against
    central differences of the value and of the gradient."""
    v0, g0, H0 = f(th)
    Hfd = np.empty_like(H0)
    for j in range(th.size):
        e = np.zeros(th.size)
        e[j] = h
        (vp, gp, _), (vm, gm, _) = f(th + e), f(th - e)
        assert abs((vp - vm) / (2 * h) - g0[j]) <= tol * max(np.abs(g0).max(), abs(v0))
        Hfd[:, j] = (gp - gm) / (2 * h)
    assert np.allclose(H0, Hfd, atol=tol * np.abs(H0).max())
    return H0


def test_sampled_rows_and_tail_of_a_command_match_finite_differences(setup):
    st = setup
    th = _theta(st)
    row = CommandRow(0, st.spec.loop.amplifier.gain, st.loop.Cbar)
    lim = TrajectoryLimit("held command", np.zeros(st.nbar), 1.0, st.x0[None], 40, command=row)
    w = np.sin(np.arange(41 + 1)) + 1.5                 # a weight per sample row and on the tail

    def f(t):
        ev = LoopDerivatives(st.loop, st.par, t)
        v, J, H, _ = trajectory_constraint(ev, lim, hessian=True, weights=w)
        return float(w @ v), w @ J, H

    # rows ~1, theta ~1..10, Stein solves to ~1e-13: h = 1e-5 leaves FD errors ~1e-9 of the scale
    _fd_check(f, th, 1e-5, 1e-5)
    # the command's curvature is part of it: without the term the Hessian differs
    ev = LoopDerivatives(st.loop, st.par, th)
    assert np.abs(row.curvature(ev, st.x0)).max() > 0


def test_ellipsoid_row_of_a_command_matches_finite_differences(setup):
    st = setup
    th = _theta(st)
    lim = OutputLimit("held command", np.zeros(st.nbar), 1.0, InitialSet.point(st.x0),
                      command=CommandRow(2, 1.0, st.loop.Cbar))

    def f(t):
        (g, grad, H), = output_constraint(LoopDerivatives(st.loop, st.par, t), lim, hessian=True)
        return g, grad, H

    _fd_check(f, th, 1e-5, 1e-5)


def test_output_at_adds_the_command_to_a_fixed_output(setup):
    st = setup
    ev = LoopDerivatives(st.loop, st.par, st.theta0)
    c = np.arange(st.nbar, dtype=float)
    row = CommandRow(0, 2.0, st.loop.Cbar)
    lim = TrajectoryLimit("x", c, 1e6, st.x0[None], 2, command=row)
    c0, dc = output_at(lim, ev)
    assert np.allclose(c0, c + row.at(ev)[0]) and np.allclose(dc, row.at(ev)[1])


@pytest.mark.slow
def test_a_block_design_without_delay_keeps_its_held_command_limit(tmp_path):
    """proto-pd-notch sampled without computation delay with a 0.8 A current limit: the held
    command is the binding row (the notch and the free derivative filter make it nonlinear in
    the design's parameters), and the simulated LTI loop's amplifier input keeps it."""
    from mancal.model.catalog import CONTROLLER_SPEC_DIR
    from mancal.simulation.realistic import simulate_realistic

    src = (CONTROLLER_SPEC_DIR / "proto-pd-notch.toml").read_text()
    src = src.replace('system = "prototype"', 'system = "prototype"\n\n[loop.digital]\nTs = 1e-4\ndelay_samples = 0', 1)
    src += '\n[constraints.current]\nset = "x0"\nlimit = 0.8\nmethod = "trajectory"\nhorizon_s = 0.02\n'
    spec = tmp_path / "notch-no-delay.toml"
    spec.write_text(src)
    d = design_from_spec(spec, penalties=False, simulate_check=False)
    res = d.controller.to_dict()
    held = [c for c in res["constraints"] if c["name"].startswith("held command")]
    assert d.ok and len(held) == 4 and any(c["active"] for c in held)
    top = max(c["value"] for c in held)
    assert top == pytest.approx(0.8, rel=1e-6)
    # the LTI realistic loop from the design's x0: the amplifier's input (the held command)
    # keeps the limit; at the samples the simulation and the rows are the same recursion, so
    # the peak agrees to the simulation's own accuracy (1e-9 of the amplitude)
    sim = simulate_realistic("prototype", d.controller, [1e-4, 0, 0, 0, 0, 0, 0, 0], 0.04, model="lti")
    peak = float(np.max(np.abs(sim.u)))
    assert peak <= 0.8 * (1 + 1e-6) and peak >= 0.8 * (1 - 1e-3)
