"""A design that failed never looks like a result: exit status, verdict, gain, flags, iteration limits."""
import json

import numpy as np
import pytest

import mancal
from mancal.cli.main import main
from mancal.laws.dispatch import sign_convention_hint
from mancal.laws.results import design_from_gain

E1_PROTO = "1e-4,0,0,0,0,0,0,0"


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_lqrd_breakdown_on_first_update_prints_no_gain(capsys, proto_lqr):
    # From x0 = e1 the prototype's x and y axes decouple: the LQRd gain equations are singular
    # on the first update, and the only gain at hand is the LQR start.
    rc, out, err = run(capsys, "design", "lqrd", "--method", "fixed-point", "--x0", E1_PROTO)
    assert rc == 1
    assert "FAILED" in out.splitlines()[0] and "stabilizing, NOT" not in out.splitlines()[0]
    assert "F: none" in out
    with np.printoptions(precision=6):  # the LQR gain's entries, as the text would print them
        assert f"{proto_lqr[0, 0]:.6e}" not in out
    assert "failed" in _one_line(err)


def test_lqrd_breakdown_json_flags(capsys):
    rc, out, _ = run(capsys, "design", "lqrd", "--method", "fixed-point", "--x0", E1_PROTO, "--json")
    d = json.loads(out)
    assert rc == 1
    assert d["start_gain_only"] is True and d["converged"] is False and d["optimal"] is False
    assert d["iterations"] == 0 and d["theta"] is None and d["channel_gains"] is None
    # No gain of the design: neither the start gain nor its cost is reported as the design's.
    assert d["F"] is None and d["cost_trace"] is None and d["cost_x0"] is None and d["eigenvalues"] == []
    assert d["stabilizing"] is False


def test_pd2p_breakdown_from_zero_gain_is_a_result_not_a_crash(capsys, tmp_path):
    # F = 0 leaves the academic plant's eigenvalues, two of which sum to zero: the Lyapunov
    # operator is singular on the first iteration.
    init = tmp_path / "zero.npy"
    np.save(init, np.zeros((2, 4)))
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--method", "fixed-point",
                       "--init", str(init))
    assert rc == 1
    assert "FAILED" in out and "F: none" in out and "TypeError" not in err
    assert "no PD2p gain was reached" in _one_line(err)


def test_design_from_gain_accepts_a_system_name_field(academic):
    d = design_from_gain(academic, np.zeros((2, 4)), law="pd2p", system="renamed")
    assert d.system == "renamed"


@pytest.mark.parametrize("max_iter", [1, 2, 5])
def test_pd2p_fixed_point_max_iter_is_the_iteration_count(max_iter, academic):
    d = mancal.design(academic, "pd2p", method="fixed-point", max_iter=max_iter)
    assert d.iterations == max_iter and not d.converged
    assert "nan" not in d.message


@pytest.mark.parametrize("max_iter", [1, 3])
def test_lqrd_fixed_point_max_iter_is_the_update_count(max_iter, academic):
    d = mancal.design(academic, "lqrd", method="fixed-point", x0=[1e-4, 1e-4, 0, 0], max_iter=max_iter)
    assert d.iterations <= max_iter and len(d.history) <= max_iter and not d.converged


@pytest.mark.parametrize("law, x0", [("pd2p", None), ("lqrd", [1e-4, 1e-4, 0, 0])])
def test_nlp_max_iter_bounds_every_phase_together(law, x0, academic):
    d = mancal.design(academic, law, x0=x0, max_iter=1)
    assert d.iterations <= 1
    if not d.converged:
        assert d.optimal is False


def test_not_converged_is_never_optimal():
    # The constructor enforces it, whatever a certificate at the last iterate said.
    sys_ = mancal.load_system("academic")
    good = mancal.design(sys_, "pd2p")
    assert good.optimal is True
    from dataclasses import replace

    assert replace(good, converged=False).optimal is False
    assert replace(good, start_gain_only=True).optimal is False and not replace(good, start_gain_only=True).ok


def test_certified_optimal_names_its_certificate(capsys):
    rc, out, _ = run(capsys, "design", "pd2p", "--system", "academic")
    first = out.splitlines()[0]
    assert rc == 0 and "certified optimal (local: stationary, reduced Hessian positive definite; global: " \
                        "best minimum on a 121x121 grid)" in first
    rc, out, _ = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1e-4,1e-4,0,0")
    assert rc == 0 and "no global check" in out.splitlines()[0]
    rc, out, _ = run(capsys, "design", "lqr", "--system", "academic")
    assert rc == 0 and "Riccati" in out.splitlines()[0]


def test_control_lqr_sign_is_named(capsys, tmp_path):
    lqr = mancal.design(mancal.load_system("academic"), "lqr")
    K = tmp_path / "K.npy"
    np.save(K, -lqr.F)  # control.lqr's K of u = -K x
    rc, _, err = run(capsys, "simulate", "--system", "academic", "--gain", str(K), "--model", "lti",
                     "--t-end", "0.5", "--json")
    assert rc == 0 and "u = F x" in err and "F = -K" in err
    # A gain that stabilizes gets no hint, and neither does one whose negative does not stabilize.
    assert sign_convention_hint(mancal.load_system("academic"), lqr.F) == ""
    assert sign_convention_hint(mancal.load_system("academic"), np.zeros((2, 4))) == ""


@pytest.mark.parametrize("method", ["nlp-reduced", "fixed-point"])
def test_cli_max_iter_one_is_one_iteration(capsys, method):
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--method", method, "--max-iter", "1",
                       "--json")
    d = json.loads(out)
    assert d["iterations"] <= 1
    # Either it converged in that iteration (exit 0) or it says it failed (exit 1), never both.
    assert (rc == 0) == (d["converged"] and d["stabilizing"])
    assert not (d["optimal"] and not d["converged"])


def test_init_file_with_the_other_sign_is_named(capsys, tmp_path):
    lqr = mancal.design(mancal.load_system("academic"), "lqr")
    K = tmp_path / "K.npy"
    np.save(K, -lqr.F)
    rc, _, err = run(capsys, "design", "pd2p", "--system", "academic", "--method", "fixed-point", "--init", str(K))
    assert "K.npy does not stabilize" in err and "u = F x" in err
