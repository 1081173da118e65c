"""``mancal reproduce``: a full run into tmp_path, and the comparison helpers."""
import json

import numpy as np
import pytest
import scipy.integrate

from mancal.cli.main import main
from mancal.report.thesis import (Published, build_report, closed_loop_response, compare_eigenvalues, compare_matrix,
                           compare_scalar)


def test_published_half_unit():
    assert Published("3.1015e-8").half_unit == pytest.approx(5e-13)
    assert Published("-4.3791").half_unit == pytest.approx(5e-5)
    assert Published("0.88941").half_unit == pytest.approx(5e-6)
    assert Published("40").half_unit == pytest.approx(0.5)


def test_comparisons_can_fail():
    assert compare_scalar(3.13076, "3.1307")["within_printed"] is False
    assert compare_scalar(3.13074, "3.1307")["within_printed"] is True
    m = compare_matrix(np.array([[1.0, 2.0001]]), [["1.0000", "2.0000"]])
    assert m["within_printed"] is False and m["rel_diff"] == pytest.approx(5e-5)
    e = compare_eigenvalues(np.array([-1 + 2j, -1 - 2j, -3]), ["-3.0000", "-1.0000+2.0000j", "-1.0000-2.0000j"])
    assert e["within_printed"] and e["rel_diff"] < 1e-12
    e = compare_eigenvalues(np.array([-1 + 2.001j, -1 - 2.001j]), ["-1.0000+2.0000j", "-1.0000-2.0000j"])
    assert not e["within_printed"]


def test_closed_loop_response_matches_ode_solver():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    F = np.array([[-1.0, -1.0]])
    t, x = closed_loop_response(A, B, F, np.array([1e-4, 0.0]), 5.0, samples=501)
    sol = scipy.integrate.solve_ivp(lambda _, y: (A + B @ F) @ y, (0, 5), [1e-4, 0.0], t_eval=t,
                                    rtol=1e-11, atol=1e-16)
    np.testing.assert_allclose(x, sol.y.T, atol=1e-12)


def test_reproduce_writes_report(tmp_path):
    lines = []

    def extra(out_dir, progress):
        (out_dir / "extra.txt").write_text("x")
        return "## Extra\n\nappended\n", {"value": 1.5}

    res = build_report(tmp_path / "rep", progress=lines.append, extra_sections=(extra,))
    md = res.markdown.read_text()
    merit = json.loads(res.merit.read_text())
    # Progress: one numbered line per step, the extra section included.
    assert lines[0].startswith("[1/11]") and lines[-1].startswith("[11/11]") and len(lines) == 11
    # Every figure referenced in the Markdown exists, as PNG and SVG.
    for f in res.figures:
        assert f.exists() and f.stat().st_size > 1000
    for name in ("region_academic.png", "response_academic_state1.png", "response_academic_lqr.svg"):
        assert (res.markdown.parent / name).exists()
    assert "## Extra" in md and merit["extra"] == {"value": 1.5}
    # The figures of merit are numbers, and the academic ones agree with SPEC 7.2.
    acad = merit["academic"]
    assert acad["pd2p"]["case2"]["p"]["ours"] == pytest.approx(-3.6959, abs=5e-5)
    assert acad["lqr"]["cost_trace"]["within_printed"] is True
    assert acad["lqrd"]["F_D"]["within_printed"] is True
    assert acad["lqrd"]["x0_e1"]["converged"] is False
    runs = acad["pd2p"]["case2"]["runs"]
    assert runs["random 1 (printed)"]["stabilizing"] is False
    assert runs["random 2 (full MATLAB rand)"]["stabilizing"] is True
    assert isinstance(acad["region"]["rays"], int) and acad["region"]["rays"] == 1801
    assert res.seconds < 60
    assert "error" not in merit["prototype"]
    assert merit["prototype"]["designs"]["PD2p"]["stabilizing"] is True
    assert (res.markdown.parent / "region_prototype.png").exists()


def test_reproduce_command(tmp_path, capsys):
    """The command as a user runs it, with the beyond-the-thesis section."""
    rc = main(["reproduce", "--out", str(tmp_path / "r")])
    out, err = capsys.readouterr()
    assert rc == 0 and "report.md" in out and "[1/12]" in err
    merit = json.loads((tmp_path / "r" / "merit.json").read_text())
    assert "beyond_section" in merit
    st = merit["structured_section"]
    assert all(v["nlp_stabilizing"] for v in st["random_starts"].values())
    assert not st["random_starts"]["random 1 (printed)"]["fixed_point_stabilizing"]
    case1 = st["academic PD2p, Case I, x0 = 1e-4 e1"]
    assert case1["second_order"] and case1["global"] and case1["stationarity"] < 1e-9
    assert st["landscape"]["grid_min"] >= st["landscape"]["optimum"] * (1 - 1e-12)
    assert (tmp_path / "r" / "structured_landscape.png").exists()
    for name in ("responses", "floquet", "sensitivity", "attraction"):
        assert (tmp_path / "r" / f"beyond_{name}.png").exists()
    assert "beyond" in (tmp_path / "r" / "report.md").read_text().lower()
