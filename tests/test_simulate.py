"""Closed-loop simulation on the three models; events; the generated model against the linear one."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from mancal.plot.simulation import plot_responses
from mancal.simulation.simulate import (Limits, closed_loop_rhs, contact_margin, mean_input_matrix, physical_limits,
                             simulate)
from mancal.model.systems import System, load_system


@pytest.fixture(scope="module")
def packed(prototype):
    from mancal.model.evaluate import pack

    return pack(prototype.parameters)


X0 = 1e-4 * np.eye(8)[0]


def _toy(lam: float, with_input: bool):
    """Four uncoupled unstable axes q'' = lam^2 q: q(t) = q0 cosh(lam t) from rest."""
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [lam ** 2 * np.eye(4), np.zeros((4, 4))]])
    B = np.vstack([np.zeros((4, 4)), np.eye(4) if with_input else np.zeros((4, 4))])
    return System(name="toy", A=A, B=B, Q=np.eye(8), R=np.eye(4), parameters=None)


# ------------------------------------------------------------------------------ models


def test_ltp_without_ripple_equals_lti_and_exact(prototype, proto_lqr):
    t = np.linspace(0, 0.02, 401)
    exact = np.array([expm((prototype.A + prototype.B @ proto_lqr) * ti) @ X0 for ti in t])
    lti = simulate(prototype, proto_lqr, X0, 0.02, model="lti", t_eval=t)
    ltp0 = simulate(prototype, proto_lqr, X0, 0.02, model="ltp", t_eval=t, ripple=0.0)
    scale = np.abs(exact).max(axis=0)
    np.testing.assert_allclose(lti.x / scale, exact / scale, atol=1e-7)
    np.testing.assert_allclose(ltp0.x / scale, exact / scale, atol=1e-7)
    # with the ripple the response is measurably different (the point of the LTP model)
    ltp = simulate(prototype, proto_lqr, X0, 0.02, model="ltp", t_eval=t, limits=None)
    assert np.max(np.abs(ltp.x[:, 0] - exact[:, 0])) > 1e-3 * 1e-4


def test_mean_of_generated_ripple_is_averaged_input_matrix(prototype):
    np.testing.assert_allclose(mean_input_matrix(prototype), prototype.B, rtol=1e-12,
                               atol=1e-12 * np.abs(prototype.B).max())


def test_nonlinear_jacobian_at_centre_is_linear_model(prototype, packed):
    from mancal.generated import numpy_model

    w = prototype.parameters.w
    for t in np.linspace(0.0, math.pi / w, 7):
        Jx, Ju = numpy_model.rhs_jacobian(np.zeros(8), np.zeros(4), t, packed)
        # the stiffness ripples of the two phases cancel: A is constant
        np.testing.assert_allclose(Jx, prototype.A, rtol=1e-9, atol=1e-9 * np.abs(prototype.A).max())
        np.testing.assert_allclose(Ju, numpy_model.B_t(packed, t), rtol=1e-9,
                                   atol=1e-9 * np.abs(prototype.B).max())
        # centred rotor, zero control: no net force
        np.testing.assert_allclose(numpy_model.rhs(np.zeros(8), np.zeros(4), t, packed), 0,
                                   atol=1e-9 * np.abs(prototype.A).max() * 1e-4)


def test_generated_jacobian_against_finite_differences(prototype, packed):
    from mancal.generated import numpy_model

    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)]
    u = rng.uniform(-0.3, 0.3, 4)
    t = 1.234e-3
    Jx, Ju = numpy_model.rhs_jacobian(x, u, t, packed)
    f = lambda xx, uu: np.asarray(numpy_model.rhs(xx, uu, t, packed))
    for i, hx in enumerate([1e-9] * 4 + [1e-7] * 4):
        e = np.eye(8)[i] * hx
        fd = (f(x + e, u) - f(x - e, u)) / (2 * hx)
        np.testing.assert_allclose(fd, Jx[:, i], rtol=1e-5, atol=1e-6 * np.abs(Jx).max())
    for k in range(4):
        e = np.eye(4)[k] * 1e-6
        fd = (f(x, u + e) - f(x, u - e)) / 2e-6
        np.testing.assert_allclose(fd, Ju[:, k], rtol=1e-5, atol=1e-6 * np.abs(Ju).max())


def test_nonlinear_small_amplitude_follows_ltp(prototype, proto_lqr):
    """At 1e-8 m (h/40000) the force nonlinearity is ~1e-4 relative: nonlinear ~= LTP."""
    x0 = 1e-8 * np.eye(8)[0]
    t = np.linspace(0, 0.01, 201)
    nl = simulate(prototype, proto_lqr, x0, 0.01, model="nonlinear", t_eval=t)
    lin = simulate(prototype, proto_lqr, x0, 0.01, model="ltp", t_eval=t)
    err = np.max(np.abs(nl.x[:, :4] - lin.x[:, :4])) / 1e-8
    assert err < 1e-3
    # and the nonlinear difference grows with the amplitude (it is a real nonlinearity)
    x0b = 5e-5 * np.eye(8)[0]
    nlb = simulate(prototype, proto_lqr, x0b, 0.01, model="nonlinear", t_eval=t, limits=None)
    linb = simulate(prototype, proto_lqr, x0b, 0.01, model="ltp", t_eval=t, limits=None)
    assert np.max(np.abs(nlb.x[:, :4] - linb.x[:, :4])) / 5e-5 > 10 * err


# ------------------------------------------------------------------------------ events


# Both paths: the exact one (default) and the DOP853 reference the other tests compare it with.
METHODS = ["exact", "DOP853"]


@pytest.mark.parametrize("method", METHODS)
def test_contact_event_time_is_analytic(method):
    lam, h, q0 = 50.0, 4e-4, 1e-4
    sys = _toy(lam, with_input=False)
    lim = Limits(gap=h, bias_current=1.0, sensor_to_bearing=np.eye(4))
    r = simulate(sys, np.zeros((4, 8)), q0 * np.eye(8)[0], 1.0, limits=lim, method=method)
    assert r.terminated and len(r.events) == 1
    e = r.events[0]
    assert (e.kind, e.channel) == ("contact", 0)
    assert e.time == pytest.approx(math.acosh(h / q0) / lam, rel=1e-7)
    assert e.value == pytest.approx(h, rel=1e-7)
    assert r.t[-1] == pytest.approx(e.time) and np.all(contact_margin(lim, r.x[:-1]) > 0)


@pytest.mark.parametrize("method", METHODS)
def test_radial_contact_fires_before_axis_contact(method):
    lam, h = 50.0, 4e-4
    sys = _toy(lam, with_input=False)
    x0 = np.r_[1e-4 / math.sqrt(2), 0, 1e-4 / math.sqrt(2), 0, 0, 0, 0, 0]  # 45 degrees at bearing 0
    rad = simulate(sys, np.zeros((4, 8)), x0, 1.0, limits=Limits(h, 1.0, np.eye(4), "radial"), method=method)
    axis = simulate(sys, np.zeros((4, 8)), x0, 1.0, limits=Limits(h, 1.0, np.eye(4), "axis"), method=method)
    assert rad.events[0].time == pytest.approx(math.acosh(h / 1e-4) / lam, rel=1e-7)
    assert axis.events[0].time == pytest.approx(math.acosh(h * math.sqrt(2) / 1e-4) / lam, rel=1e-7)


@pytest.mark.parametrize("method", METHODS)
def test_current_event_time_is_analytic(method):
    lam, q0, f, I0 = 50.0, 1e-4, -5000.0, 1.17  # current limit at cosh = 2.34, before contact (4)
    sys = _toy(lam, with_input=False)  # B = 0: the gain only defines the commanded current
    F = np.zeros((4, 8))
    F[2, 0] = f
    r = simulate(sys, F, q0 * np.eye(8)[0], 1.0, limits=Limits(4e-4, I0, np.eye(4)), method=method)
    e = r.events[0]
    assert (e.kind, e.channel) == ("current", 2)
    assert e.time == pytest.approx(math.acosh(I0 / (abs(f) * q0)) / lam, rel=1e-7)
    assert abs(e.value) == pytest.approx(I0, rel=1e-7)


def test_prototype_open_loop_contact(prototype):
    """Without control the rotor falls onto a bearing; the event state is at the gap."""
    lim = physical_limits(prototype)
    r = simulate(prototype, np.zeros((4, 8)), X0, 0.05, model="nonlinear")
    assert r.terminated and r.events[0].kind == "contact"
    assert r.events[0].value == pytest.approx(prototype.parameters.h, rel=1e-6)
    assert np.min(contact_margin(lim, r.x[-1])) == pytest.approx(0, abs=1e-9 * prototype.parameters.h)


def test_initial_violation_reported_at_zero(prototype, proto_lqr):
    # 6e-4 m at the lower sensor puts the lower bearing 4.5e-4 m out (beyond h) and asks 5 A
    r = simulate(prototype, proto_lqr, 6e-4 * np.eye(8)[0], 0.01, model="lti")
    assert r.terminated and r.t.tolist() == [0.0]
    assert {(e.kind, e.channel, e.time) for e in r.events} >= {("contact", 0, 0.0), ("current", 0, 0.0)}
    # non-terminal: the violation is reported and the integration continues
    r2 = simulate(prototype, proto_lqr, X0, 0.01, model="lti", limits=None)
    assert r2.events == () and not r2.terminated and r2.t[-1] == pytest.approx(0.01)


def test_bad_input(prototype, proto_lqr):
    academic = load_system("academic")
    with pytest.raises(ValueError, match="model must be one of"):
        simulate(prototype, proto_lqr, X0, 0.01, model="averaged")
    with pytest.raises(ValueError, match=r"gain F must have shape \(4, 8\)"):
        simulate(prototype, proto_lqr[:, :4], X0, 0.01)
    with pytest.raises(ValueError, match=r"x0 must have shape \(8,\)"):
        simulate(prototype, proto_lqr, X0[:4], 0.01)
    with pytest.raises(ValueError, match="t_end"):
        simulate(prototype, proto_lqr, X0, -1.0)
    with pytest.raises(ValueError, match="motor-bearing"):
        simulate(academic, np.zeros((2, 4)), np.eye(4)[0], 1.0, model="ltp")
    with pytest.raises(ValueError, match="gap"):
        Limits(gap=0.0, bias_current=1.0, sensor_to_bearing=np.eye(4))
    with pytest.raises(ValueError, match="contact"):
        Limits(gap=1.0, bias_current=1.0, sensor_to_bearing=np.eye(4), contact="diagonal")
    with pytest.raises(ValueError, match="t_eval"):
        simulate(prototype, proto_lqr, X0, 0.01, t_eval=[0.0, 0.02])


def test_closed_loop_rhs_broadcasts(prototype, proto_lqr):
    X = np.random.default_rng(1).normal(scale=1e-5, size=(5, 8))
    for model in ("lti", "ltp", "nonlinear"):
        g = closed_loop_rhs(prototype, proto_lqr, model)
        batch = g(1e-3, X)
        assert batch.shape == (5, 8)
        np.testing.assert_allclose(batch[3], g(1e-3, X[3]), rtol=1e-12, atol=1e-300)


def test_plot(tmp_path, prototype, proto_lqr):
    res = {m: simulate(prototype, proto_lqr, X0, 0.005, model=m) for m in ("lti", "ltp", "nonlinear")}
    files = plot_responses({"lqr": res}, tmp_path / "r.png", gap=4e-4)
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 1000 for f in files)


def test_cli_simulate(tmp_path, capsys, prototype, proto_lqr):
    import json

    from mancal.cli.main import main

    gain = tmp_path / "F.json"
    gain.write_text(json.dumps({"F": proto_lqr.tolist()}))
    out = tmp_path / "resp.png"
    assert main(["simulate", "--gain", str(gain), "--model", "nonlinear", "--t-end", "0.005",
                 "--out", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    r = d["results"]["nonlinear"]
    assert r["events"][0]["kind"] == "current"  # the thesis's 1e-4 m start asks more than I_0 on [5.4]
    assert not r["terminated"] and r["t_final"] == pytest.approx(0.005)
    assert out.is_file() and out.with_suffix(".svg").is_file()
    assert main(["simulate", "--gain", str(gain), "--x0", "1,2"]) == 2
    assert "--x0 must have 8 entries" in capsys.readouterr().err
    assert main(["simulate", "--gain", str(tmp_path / "missing.npy")]) == 2
    assert "no such file" in capsys.readouterr().err
