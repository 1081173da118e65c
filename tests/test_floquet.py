"""Floquet analysis of the time-periodic loop: invariants, an independent integrator, long simulations."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from mancal.analysis.floquet import (PeriodicLoop, amplification_threshold, floquet_analysis, fundamental_matrix,
                                     package_ripple, periodic_loop)
from mancal.analysis.floquet_sweep import floquet_sweep
from mancal.plot.floquet import plot_multipliers
from mancal.laws.lqr import lqr_gain
from mancal.model.systems import load_system


@pytest.fixture(scope="module")
def academic():
    return load_system("academic")


def _periodic_rhs(A, B, F, omega, phase):
    def f(t, y):
        n = A.shape[0]
        Y = y.reshape(n, -1)
        return ((A + B * (1 - math.cos(2 * omega * t + phase)) @ F) @ Y).ravel()
    return f


def test_time_invariant_multipliers_are_exponentials():
    """With no ripple (A1 = 0) the monodromy is exp(A_F T): multipliers exp(eig(A_F) T)."""
    rng = np.random.default_rng(3)
    A0 = rng.normal(size=(3, 6, 6)) - 2.0 * np.eye(6)
    T = np.array([0.5, 1.0, 2.0])
    loop = PeriodicLoop(A0=A0, A1=np.zeros_like(A0), phase=np.zeros(3), period=T)
    M, amp, err, steps, _ = fundamental_matrix(loop, scale=np.ones(6))
    for k in range(3):
        np.testing.assert_allclose(M[k], expm(A0[k] * T[k]), rtol=1e-9, atol=1e-11)
        mu = np.sort_complex(np.linalg.eigvals(M[k]))
        expected = np.sort_complex(np.exp(np.linalg.eigvals(A0[k]) * T[k]))
        np.testing.assert_allclose(mu, expected, rtol=1e-8, atol=1e-10)
    assert np.all(err < 1e-9)


def test_monodromy_against_dop853(academic):
    F, _ = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    omega, phase = 1.3, -0.4
    res = floquet_analysis(academic, F, omega=omega, phase=phase)
    T = math.pi / omega
    sol = solve_ivp(_periodic_rhs(academic.A, academic.B, F, omega, phase), (0, T), np.eye(4).ravel(),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    M_ref = sol.y[:, -1].reshape(4, 4)
    np.testing.assert_allclose(res.monodromy, M_ref, rtol=1e-9, atol=1e-11)
    assert res.period_s == pytest.approx(T)
    assert res.max_abs_multiplier == pytest.approx(np.max(np.abs(np.linalg.eigvals(M_ref))), rel=1e-9)
    assert res.equivalent_exponent == pytest.approx(math.log(res.max_abs_multiplier) / T)
    AF = academic.A + academic.B @ F
    assert res.lti_spectral_abscissa == pytest.approx(np.max(np.linalg.eigvals(AF).real))
    # amplification from a dense evaluation of the same reference solution
    s = np.r_[1, 1, [1 / res.scale_frequency] * 2]
    ts = np.linspace(0, T, 801)
    sol = solve_ivp(_periodic_rhs(academic.A, academic.B, F, omega, phase), (0, T), np.eye(4).ravel(),
                    method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts)
    norms = [np.linalg.norm((Y.reshape(4, 4) * s[:, None]) / s[None, :], 2) for Y in sol.y.T]
    assert res.max_amplification == pytest.approx(max(norms), rel=2e-3)
    assert res.peak_amplification >= res.max_amplification
    assert res.worst_phase_amplification >= res.max_amplification


def test_generated_ripple_matches_closed_form(prototype):
    """The generated B_t is B (1 - cos(2wt + 2 beta)) [5.4], and the harmonics the floquet module
    reads from it (package_ripple) are B, B and 2 beta."""
    from mancal.generated import numpy_model
    from mancal.model.evaluate import magnetics, pack

    p = pack(prototype.parameters)
    beta = magnetics(prototype.parameters).beta
    w = prototype.parameters.w
    for t in np.linspace(0, 2 * math.pi / w, 9):
        np.testing.assert_allclose(numpy_model.B_t(p, t), prototype.B * (1 - math.cos(2 * w * t + 2 * beta)),
                                   rtol=1e-12, atol=1e-12 * np.abs(prototype.B).max())
    # 16 samples of a one-harmonic signal: the trapezoidal sums are exact up to rounding of
    # 16 terms (~1e-15 of the largest entry); the phase to the same relative precision.
    B0, B1, phi = package_ripple(prototype)
    scale = np.abs(prototype.B).max()
    np.testing.assert_allclose(B0, prototype.B, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(B1, prototype.B, rtol=0, atol=1e-12 * scale)
    assert phi == pytest.approx(2 * beta, rel=1e-12, abs=1e-12)


def test_floquet_against_long_simulation(prototype):
    """Decay rate of the time-periodic simulation over many periods = ln|mu_max| / T."""
    from mancal.simulation.simulate import simulate

    # A PD gain (near the prototype's PD2p optimum) whose slowest mode the ripple does slow
    # down, so that the test tells the Floquet exponent from the averaged model's abscissa.
    F = np.hstack([-11155.67 * np.eye(4), -21.733 * np.eye(4)])
    res = floquet_analysis(prototype, F)
    assert res.stable
    assert res.equivalent_exponent > 0.9 * res.lti_spectral_abscissa  # ripple costs > 10 % of decay
    T = res.period_s
    periods = 24
    x0 = np.r_[1e-4, -0.3e-4, 0.5e-4, 0.2e-4, 0, 0, 0, 0]
    sim = simulate(prototype, F, x0, periods * T, model="ltp", t_eval=np.arange(periods + 1) * T,
                   limits=None, rtol=1e-11, atol=1e-22)
    s = np.r_[np.ones(4), np.full(4, 1 / res.scale_frequency)]
    logs = np.log(np.linalg.norm(sim.x * s, axis=1))
    # After the transient the ratio per period is |mu_max| (up to the second multiplier's share).
    rate = np.polyfit(np.arange(periods // 2, periods + 1), logs[periods // 2:], 1)[0]
    mu = np.abs(res.multipliers)
    # the remaining error is of order (|mu_2|/|mu_1|)^(periods/2)
    tol = 2 * (mu[np.argmax(mu < mu[0] * (1 - 1e-6))] / mu[0]) ** (periods // 2) + 1e-6
    assert rate == pytest.approx(math.log(mu[0]), abs=max(tol, 1e-4) * abs(math.log(mu[0])) + 1e-6)
    # and the monodromy maps the simulated state over one period
    np.testing.assert_allclose(res.monodromy @ sim.x[0], sim.x[1], rtol=1e-7, atol=1e-9 * np.abs(sim.x[1]).max())


def test_sweep_matches_single_analyses(prototype, proto_lqr):
    w = np.array([0.5, 1.0, 2.0]) * prototype.parameters.w
    sw = floquet_sweep(prototype, proto_lqr, w, threshold=None, refine=2)
    for k, wk in enumerate(w):
        single = floquet_analysis(prototype.with_parameters(w=float(wk)), proto_lqr,
                                  omega_n=floquet_analysis(prototype, proto_lqr).scale_frequency)
        # the sweep integrates to a 1e-6 error estimate, the single analysis to 1e-9
        assert sw.max_abs_multiplier[k] == pytest.approx(single.max_abs_multiplier, rel=1e-5)
        assert sw.max_amplification[k] == pytest.approx(single.max_amplification, rel=1e-3)
        assert sw.lti_spectral_abscissa[k] == pytest.approx(single.lti_spectral_abscissa, rel=1e-9)


def test_critical_frequency_is_a_boundary(prototype, proto_lqr):
    """Single analyses just above and below the refined critical w straddle the threshold."""
    w0 = prototype.parameters.w
    sw = floquet_sweep(prototype, proto_lqr, w_range=(w0 / 20, 4 * w0), count=24, refine=10)
    assert sw.below_sweep_stability and np.all(sw.max_abs_multiplier < 1)  # LQR: stable on the sweep
    assert sw.critical_w_stability == sw.w[0]
    wc = sw.critical_w_amplification
    assert sw.w[0] < wc < w0  # the averaging argument fails well below the nominal w ...
    above = floquet_analysis(prototype.with_parameters(w=wc * 1.005), proto_lqr, omega_n=sw_scale(prototype))
    below = floquet_analysis(prototype.with_parameters(w=wc * 0.995), proto_lqr, omega_n=sw_scale(prototype))
    assert above.max_amplification < sw.threshold <= below.max_amplification
    # ... and every swept point above it is acceptable
    assert np.all(sw.max_amplification[sw.w > wc] < sw.threshold)
    assert sw.critical_w == wc


def sw_scale(system):
    from mancal.simulation.simulate import natural_frequency

    return natural_frequency(system.A)


def test_threshold(prototype):
    thr = amplification_threshold(prototype)
    # bearings lie between the sensors: the interpolation rows have norm < 1, threshold > h / 1e-4 = 4
    assert 4.0 < thr < 8.0
    assert amplification_threshold(prototype, 2e-4) == pytest.approx(thr / 2)


def test_bad_input(academic, prototype, proto_lqr):
    F, _ = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    with pytest.raises(ValueError, match="give omega"):
        floquet_analysis(academic, F)
    with pytest.raises(ValueError, match="omega"):
        floquet_analysis(academic, F, omega=-1.0)
    with pytest.raises(ValueError, match=r"gain F must have shape \(2, 4\)"):
        floquet_analysis(academic, F.T, omega=1.0)
    with pytest.raises(ValueError, match="motor-bearing"):
        floquet_sweep(academic, F)
    with pytest.raises(ValueError, match=r"electrical frequency w = 753\.98.*with_parameters\(w=omega\)"):
        floquet_analysis(prototype, proto_lqr, omega=100.0)
    with pytest.raises(ValueError, match="increasing"):
        floquet_sweep(prototype, proto_lqr, [2.0, 1.0])
    with pytest.raises(ValueError, match="steps"):
        fundamental_matrix(periodic_loop(academic.A, academic.B, F, 1.0, 0.0), steps=0)


def test_plot(tmp_path, prototype, proto_lqr):
    sw = floquet_sweep(prototype, proto_lqr, count=8, refine=1)
    files = plot_multipliers({"lqr": sw}, tmp_path / "mu.png")
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 1000 for f in files)


def test_cli_floquet_json(capsys):
    import json

    from mancal.cli.main import main

    assert main(["analyze", "floquet", "--law", "lqr", "--system", "prototype", "--json", "--count", "12"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("max_abs_multiplier", "equivalent_exponent", "lti_spectral_abscissa", "period_s",
                "max_amplification"):
        assert isinstance(out[key], float), key
    assert 0 < out["max_abs_multiplier"] < 1
    assert out["period_s"] == pytest.approx(math.pi / (240 * math.pi))
    assert out["sweep"]["points"] == 12 and out["sweep"]["critical_w_rad_s"] > 0


def test_cli_errors(capsys, tmp_path):
    from mancal.cli.main import main

    assert main(["analyze", "floquet", "--law", "lqr", "--system", "academic"]) == 2
    assert "give omega" in capsys.readouterr().err
    bad = tmp_path / "F.npy"
    np.save(bad, np.zeros((4, 7)))
    assert main(["analyze", "margins", "--gain", str(bad), "--system", "prototype"]) == 2
    assert "--gain must have shape 4x8" in capsys.readouterr().err
    np.save(bad, np.zeros((4, 8)))
    assert main(["analyze", "margins", "--gain", str(bad), "--system", "prototype"]) == 2
    assert "does not stabilize" in capsys.readouterr().err
