"""ISO 14839-3 style margins: cross-checked against python-control on the same broken loops."""
from __future__ import annotations

import math

import numpy as np
import pytest

control = pytest.importorskip("control")

from mancal.laws.lqr import lqr_gain  # noqa: E402  (after the skip: python-control is optional)
from mancal.analysis.margins import (ZONE_LIMITS, input_sensitivity, iso_zone, loop_gain_interval,  # noqa: E402
                            loop_transfer, stability_margins)
from mancal.plot.margins import channel_label, plot_sensitivities  # noqa: E402
from mancal.model.systems import load_system  # noqa: E402


@pytest.fixture(scope="module")
def academic():
    return load_system("academic")


def _pd2p(p, d, n):
    k = n // 2
    return np.hstack([p * np.eye(k), d * np.eye(k)])


def _broken_loop(A, B, F, k):
    """python-control model of the loop broken at plant input k (others closed): L_k = -F_k (sI - A_k)^-1 b_k."""
    others = [j for j in range(B.shape[1]) if j != k]
    A_k = A + B[:, others] @ F[others]
    return control.ss(A_k, B[:, [k]], -F[[k]], 0)


def _resonant_gain(n=4):
    """A lightly damped loop (second-order plant, PD with weak damping) with a clear sensitivity peak."""
    A21 = np.array([[2.0, 0.5], [0.5, 1.0]])
    A22 = np.array([[-0.05, 0.0], [0.0, -0.05]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [A21, A22]])
    B = np.vstack([np.zeros((2, 2)), np.array([[1.0, 0.2], [0.0, 1.0]])])
    F = _pd2p(-6.0, -0.6, 4)
    return A, B, F


def test_zone_limits():
    assert ZONE_LIMITS == (3.0, 4.0, 5.0)
    assert [iso_zone(v) for v in (1.0, 2.999, 3.0, 3.5, 4.0, 4.99, 5.0, 12.0)] == list("AABBCCDD")
    with pytest.raises(ValueError, match="peak sensitivity"):
        iso_zone(float("nan"))


def test_push_through_identity_equals_direct_inverse(academic):
    F = _pd2p(-3.6959, -4.3791, 4)
    w = np.logspace(-2, 2, 37)
    S = input_sensitivity(academic.A, academic.B, F, w)
    n = academic.n
    for i, wi in enumerate(w):
        G = np.linalg.solve(1j * wi * np.eye(n) - academic.A, academic.B)
        direct = np.linalg.inv(np.eye(2) - F @ G)
        np.testing.assert_allclose(S[i], direct, rtol=1e-10, atol=1e-12)


def test_siso_sensitivity_is_diagonal_of_mimo():
    """1/(1 + L_k) from the broken loop equals the diagonal entry of the MIMO input sensitivity."""
    A, B, F = _resonant_gain()
    w = np.logspace(-1, 1.5, 200)
    S = input_sensitivity(A, B, F, w)
    for k in range(2):
        L = loop_transfer(A, B, F, k, w)
        np.testing.assert_allclose(1.0 / (1.0 + L), S[:, k, k], rtol=1e-10)


def test_peaks_against_python_control_frequency_response():
    A, B, F = _resonant_gain()
    res = stability_margins((A, B), F)
    assert res.loops[0].sensitivity_peak > 1.5  # the example has a genuine resonant peak
    for k in range(2):
        Lk = _broken_loop(A, B, F, k)
        S_k = control.feedback(control.ss([], [], [], 1.0), Lk)  # 1/(1 + L_k)
        w_pk = res.loops[k].peak_frequency
        # A dense python-control sweep around the reported peak must not find anything higher,
        # and its maximum must match the refined peak (bounded search: relative 1e-8).
        w = np.linspace(0.9 * w_pk, 1.1 * w_pk, 20001)
        mag = np.abs(control.frequency_response(S_k, w).complex.ravel())
        assert mag.max() <= res.loops[k].sensitivity_peak * (1 + 1e-9)
        assert mag.max() == pytest.approx(res.loops[k].sensitivity_peak, rel=1e-7)
        # and the whole curve agrees with python-control's response on the stored grid
        mag_grid = np.abs(control.frequency_response(S_k, res.frequencies).complex.ravel())
        np.testing.assert_allclose(res.siso_magnitude[:, k], mag_grid, rtol=1e-8)
    # MIMO peak against the python-control closed loop from input disturbance to input.
    Sys = control.ss(A + B @ F, B, F, np.eye(2))  # u_total = d + F x
    w = np.linspace(0.8 * res.mimo_peak_frequency, 1.2 * res.mimo_peak_frequency, 4001)
    H = control.frequency_response(Sys, w).complex  # (2, 2, K)
    smax = np.array([np.linalg.norm(H[:, :, i], 2) for i in range(w.size)])
    assert smax.max() == pytest.approx(res.mimo_sensitivity_peak, rel=1e-6)


def test_margins_against_python_control_stability_margins(academic):
    F = _pd2p(-3.6959, -4.3791, 4)
    res = stability_margins(academic, F)
    for k in range(2):
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(_broken_loop(academic.A, academic.B, F, k),
                                                              returnall=True)
        # python-control lists gain margins (-1/L at phase crossovers); ours are the nearest on each side.
        gms_db = 20 * np.log10(np.asarray(gm, dtype=float))
        lp = res.loops[k]
        assert np.min(np.abs(gms_db - lp.gain_reduction_margin_db)) < 1e-6
        assert np.min(np.abs(np.asarray(pm) - lp.phase_margin_deg)) < 1e-6


def test_gain_interval_confirmed_by_eigenvalues():
    A, B, F = _resonant_gain()
    for k in range(2):
        low, high = loop_gain_interval(A, B, F, k)
        b, f = B[:, k], F[k]

        def abscissa(kappa):
            return np.max(np.linalg.eigvals(A + B @ F + (kappa - 1) * np.outer(b, f)).real)

        assert abscissa(1.0) < 0
        if math.isfinite(low):
            assert abscissa(low * (1 + 1e-4) if low > 0 else low + 1e-4) < 0
            assert abscissa(low * (1 - 1e-4) if low > 0 else low - 1e-4) > 0
        if math.isfinite(high):
            assert abscissa(high * (1 - 1e-4)) < 0
            assert abscissa(high * (1 + 1e-4)) > 0


def test_lqr_kalman_inequality(academic):
    """With R = I, LQR's input sensitivity never exceeds 1 (Kalman): zone A with peak 1."""
    F, _ = lqr_gain(academic.A, academic.B, academic.Q, academic.R)
    res = stability_margins(academic, F)
    assert res.mimo_sensitivity_peak <= 1 + 1e-9
    assert res.mimo_magnitude.max() <= 1 + 1e-9
    for lp in res.loops:
        assert lp.zone == "A"
        assert lp.sensitivity_peak == pytest.approx(1.0, abs=1e-9)
        assert lp.phase_margin_deg >= 60 - 1e-6  # LQR guarantee
        assert lp.gain_margin_db == math.inf
        assert lp.gain_reduction_margin_db <= 20 * math.log10(0.5) + 1e-6  # at least -6 dB


def test_prototype_lqr_four_channels():
    system = load_system("prototype")
    F, _ = lqr_gain(system.A, system.B, system.Q, system.R)
    res = stability_margins(system, F)
    assert len(res.loops) == 4
    for k, lp in enumerate(res.loops):
        Lk = _broken_loop(system.A, system.B, F, k)
        S_k = control.feedback(control.ss([], [], [], 1.0), Lk)
        mag = np.abs(control.frequency_response(S_k, res.frequencies).complex.ravel())
        np.testing.assert_allclose(res.siso_magnitude[:, k], mag, rtol=1e-6)
        assert lp.sensitivity_peak >= mag.max() * (1 - 1e-9)
        assert lp.zone == iso_zone(lp.sensitivity_peak)


def test_bad_input(academic):
    F = _pd2p(-3.6959, -4.3791, 4)
    with pytest.raises(ValueError, match=r"gain F must have shape \(2, 4\)"):
        stability_margins(academic, F[:, :3])
    with pytest.raises(ValueError, match="does not stabilize"):
        stability_margins(academic, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="omega"):
        stability_margins(academic, F, omega=[1.0, 0.5, 2.0])
    with pytest.raises(ValueError, match="channel"):
        loop_transfer(academic.A, academic.B, F, 2, [1.0])
    with pytest.raises(ValueError, match="non-finite"):
        stability_margins(academic, F * np.nan)


def test_plot(tmp_path, academic):
    F = _pd2p(-3.6959, -4.3791, 4)
    files = plot_sensitivities({"pd2p": stability_margins(academic, F)}, tmp_path / "s.png")
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 1000 for f in files)
    with pytest.raises(ValueError, match="empty"):
        plot_sensitivities({}, tmp_path / "e.png")
    # The legend names the zone; "(A)" beside a current channel would read as amperes.
    assert channel_label("a.u_x", 1.0, "A") == "a.u_x: peak 1.00, zone A"
    assert "(A)" not in channel_label("a.u_x", 1.0, "A")


def test_cli_margins_json(capsys):
    import json

    from mancal.cli.main import main

    assert main(["analyze", "margins", "--law", "lqr", "--system", "prototype", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in out["channels"]] == ["a.u_x", "b.u_x", "a.u_y", "b.u_y"]
    for c in out["channels"]:
        assert c["zone"] in "ABCD" and c["sensitivity_peak"] >= 1 - 1e-9
        assert c["gain_margin_db"] == "inf" and c["gain_reduction_margin_db"] < 0
        assert 0 < c["phase_margin_deg"] <= 180
    assert out["mimo_sensitivity_peak"] >= max(c["sensitivity_peak"] for c in out["channels"]) - 1e-9
