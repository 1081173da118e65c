"""``mancal reproduce``: a full run into tmp_path, the comparison helpers, and the report's sentences."""
import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import scipy.integrate

import mancal
from mancal.cli.main import main
from mancal.errors import EXIT_STATUS
from mancal.report import conclusions as C
from mancal.report.compare import Published, compare_eigenvalues, compare_matrix, compare_scalar
from mancal.report.markdown import number_headings, report_header, source_revision
from mancal.report.published import MATLAB_RAND_STATE0, published, published_path
from mancal.report.thesis import build_report
from mancal.simulation.linear import linear_response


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


def test_linear_response_matches_ode_solver():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    F = np.array([[-1.0, -1.0]])
    t, x = linear_response(A, B, F, np.array([1e-4, 0.0]), 5.0, samples=501)
    sol = scipy.integrate.solve_ivp(lambda _, y: (A + B @ F) @ y, (0, 5), [1e-4, 0.0], t_eval=t,
                                    rtol=1e-11, atol=1e-16)
    np.testing.assert_allclose(x, sol.y.T, atol=1e-12)
    with pytest.raises(mancal.ArgumentError, match="samples"):
        linear_response(A, B, F, np.array([1e-4, 0.0]), 5.0, samples=1)


# ----------------------------------------------------------------------------- published data
def test_published_numbers_come_from_the_data_file():
    """The thesis's numbers live in data/published.toml (shipped), as the printed strings."""
    assert published_path().name == "published.toml" and published_path().is_file()
    pub = published()["academic"]
    # SPEC 7.2, as printed: an independent transcription checked against the file.
    assert pub["lqr"]["cost_trace"] == "3.1307" and pub["lqr"]["cost_x0_e1"] == "3.1015e-8"
    assert pub["lqrd"]["F_D"][1] == ["0", "-4.7713", "0", "-4.2231"] and pub["lqrd"]["iterations"] == 40
    assert (pub["pd2p"]["case2"]["p"], pub["pd2p"]["case2"]["d"]) == ("-3.6959", "-4.3791")
    assert pub["pd2p"]["starts"]["random_1"][0] == ["0.9501", "0.6068", "0.8913", "0.4565"]
    # published() hands out copies: a caller cannot change what the next one reads.
    pub["lqr"]["cost_trace"] = "0"
    assert published()["academic"]["lqr"]["cost_trace"] == "3.1307"
    # The printed random starts are MATLAB's stream rounded to 4 digits (the report checks it too).
    r = np.array(MATLAB_RAND_STATE0)
    assert np.array_equal(np.round(r[:8].reshape(4, 2).T, 4), np.array(pub["pd2p"]["starts"]["random_1"], float))


def test_report_modules_hold_no_published_number():
    """The published values are not written inline in the report code."""
    import ast
    import inspect

    import mancal.report.structured as structured
    import mancal.report.thesis as thesis

    def code_without_docstrings(module) -> str:
        tree = ast.parse(inspect.getsource(module))
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            first = body[0] if isinstance(body, list) and body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                body[0] = ast.Pass()
        return ast.unparse(tree)

    src = code_without_docstrings(thesis) + code_without_docstrings(structured)
    for printed in ("3.1015", "3.1307", "-3.2271", "4.2071", "-3.6959", "3.8324", "-3.8777", "2.3565",
                    "0.9501", "0.8214", "1.3457e-6", "-2.4571"):
        assert printed not in src, printed


# ----------------------------------------------------------------------------- sentences
def test_thesis_agreement_only_where_computed():
    """"as the thesis says" only when the computed outcome is the thesis's (issue 8 §5)."""
    same = C.second_start_sentence("stabilizing optimum", "stabilizing optimum", 22)
    other = C.second_start_sentence("stabilizing optimum", "non-stabilizing fixed point", 22)
    none = C.second_start_sentence("stabilizing optimum", "no convergence", 300)
    assert same.endswith("as the thesis says")
    assert "as the thesis says" not in other and "not the stabilizing optimum the thesis reports" in other
    assert "does not converge" in none and "as the thesis says" not in none
    # "instead" only when the printed start disagrees with the thesis
    assert "instead" in C.printed_start_sentence("stabilizing optimum", 21, "non-stabilizing fixed point", 34)
    assert "instead" not in C.printed_start_sentence("stabilizing optimum", 21, "stabilizing optimum", 21)


def test_rounding_and_matlab_sentences_follow_the_counts():
    mixed = C.rounding_sentence({"stabilizing optimum": 30, "non-stabilizing fixed point": 28,
                                 "no convergence": 2}, 5e-5)
    one = C.rounding_sentence({"stabilizing optimum": 60, "non-stabilizing fixed point": 0}, 5e-5)
    assert "depends on the digits" in mixed and "30 reached the stabilizing optimum" in mixed
    assert "2 did not converge" in mixed
    assert "do not change the outcome" in one and "depends" not in one
    assert "exactly" in C.matlab_stream_sentence(True) and "not" in C.matlab_stream_sentence(False)


def test_lqrd_sentences_follow_the_comparisons():
    s = {(o, p): C.lqrd_eigenvalue_sentence(o, p, 7e-5) for o in (True, False) for p in (True, False)}
    assert "are those of its rounded `F_D`" in s[(False, True)]
    assert len(set(s.values())) == 4  # every combination says something different
    assert "rounded `F_D`" not in s[(False, False)].split("Neither")[0]
    assert "reproduces `F_D`" in C.lqrd_x0_sentence(True) and "does not reproduce" in C.lqrd_x0_sentence(False)
    assert "cannot come from" in C.lqrd_e1_sentence("lost stability", False, False)
    assert "cannot come from" not in C.lqrd_e1_sentence("converged", True, True)
    assert "different gain" in C.lqrd_e1_sentence("converged", True, False)


def test_structured_and_beyond_sentences_follow_the_values():
    assert "no grid point beats it" in C.landscape_sentence((2, 2), 3.8325, 3.8324)
    assert "a grid point beats it" in C.landscape_sentence((2, 2), 3.8000, 3.8324)
    run = dict(fixed_point_converged=True, fixed_point_stabilizing=False, nlp_stabilizing=True, nlp_at_optimum=True)
    s = C.random_starts_sentence({"r1": run}, (-3.7, -4.4))
    assert "non-stabilizing gain" in s and "ends at the Case II optimum" in s
    s = C.random_starts_sentence({"r1": run | {"fixed_point_stabilizing": True, "nlp_stabilizing": False}}, (0, 0))
    assert "non-stabilizing gain" not in s and "does **not** end at a stabilizing gain" in s
    assert C.ripple_sentence(["lqr"], ["lqr"], []).startswith("For lqr the rotor first drifts outward")
    assert "No law's rotor drifts" in C.ripple_sentence([], [], [])
    assert "already at `t = 0`" in C.ripple_sentence([], ["lqrd"], ["lqrd"])
    assert "**not**" in C.floquet_sentence({"lqr": 1.01}) and "**not**" not in C.floquet_sentence({"lqr": 0.5})
    assert C.zone_sentence({"a": "A"}) == "Every channel of a is in zone A."
    assert "zone C" in C.zone_sentence({"a": "A", "b": "C"})
    assert C.margin_rays_sentence(0, [], []) == ""
    assert "ends that ray" in C.margin_rays_sentence(1, [-90.0], [4e6])


def test_headings_are_numbered_once_and_consistently():
    md = number_headings("# T\n## A\n### a\n```\n## not a heading\n```\n## 7. B\n### b")
    assert md.split("\n") == ["# T", "## 1. A", "### 1.1 a", "```", "## not a heading", "```", "## 2. B", "### 2.1 b"]


def test_header_names_version_commit_date_and_files(tmp_path):
    md, h = report_header("R", {"academic": tmp_path / "a.toml"})
    assert f"mancal {mancal.__version__}" in md and str(tmp_path / "a.toml") in md
    assert re.search(r"generated \d{4}-\d\d-\d\dT", md)
    assert h["source_revision"] == source_revision()
    assert source_revision(tmp_path) == "not a git checkout"


# ----------------------------------------------------------------------------- layering
def test_computation_does_not_import_matplotlib_and_plots_use_no_pyplot(tmp_path):
    script = f"""
import sys
import numpy as np
import mancal
import mancal.analysis.region, mancal.analysis.floquet, mancal.analysis.margins, mancal.analysis.attraction
import mancal.simulation.simulate, mancal.simulation.linear
import mancal.report.thesis, mancal.report.structured, mancal.report.beyond
assert "matplotlib" not in sys.modules, "a computation module imports matplotlib"
from mancal.plot.region import plot_region
reg = mancal.stabilizing_region(mancal.load_system("academic"), (-4.0, -4.5), step_deg=10.0)
plot_region(reg, {str(tmp_path / "r.png")!r})
import matplotlib
assert "matplotlib.pyplot" not in sys.modules, "a plot module uses pyplot"
print(matplotlib.get_backend() if "matplotlib.backends" in sys.modules else "no backend chosen")
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "r.png").stat().st_size > 1000


# ----------------------------------------------------------------------------- the command
def test_reproduce_out_naming_a_file_is_refused_before_the_work(tmp_path, capsys):
    f = tmp_path / "report.md"
    f.write_text("not a folder")
    t0 = time.perf_counter()
    rc = main(["reproduce", "--out", str(f)])
    err = capsys.readouterr().err
    assert rc == EXIT_STATUS["output error"] and time.perf_counter() - t0 < 5
    assert "--out" in err and "[1/" not in err and err.count("\n") == 1  # one line, no progress


def test_reproduce_failed_section_exits_1_and_writes_the_rest(tmp_path, capsys, monkeypatch):
    import mancal.report.thesis as thesis

    def broken(system, steps):
        steps("prototype model")
        raise mancal.NumericalError("simulated failure of the prototype model")

    monkeypatch.setattr(thesis, "_prototype", broken)
    rc = main(["reproduce", "--thesis-only", "--out", str(tmp_path / "r")])
    captured = capsys.readouterr()
    assert rc == EXIT_STATUS["failed result"] == 1
    assert "Prototype (SPEC 7.1): model, gains and costs" in captured.err and "failed" in captured.err
    md = (tmp_path / "r" / "report.md").read_text()
    assert "**This section failed**: `NumericalError: simulated failure" in md
    assert "## 1. Academic system (SPEC 7.2): centralized LQR" in md and "region_academic.png" in md
    merit = json.loads((tmp_path / "r" / "merit.json").read_text())
    assert list(merit["failed_sections"]) == ["Prototype (SPEC 7.1): model, gains and costs"]
    assert merit["academic"]["lqr"]["cost_trace"]["within_printed"] is True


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
    assert res.failed_sections == ()
    assert "## 7. Extra" in md and merit["extra"] == {"value": 1.5}
    # The header: version, commit, date and the parameter files with their paths.
    head = md.split("\n## 1.")[0]
    assert f"mancal {mancal.__version__}" in head and "source commit" in head and "generated 20" in head
    assert "academic.toml" in head and "prototype.toml" in head
    assert merit["header"]["parameter_files"]["prototype"].endswith("prototype.toml")
    # Consistent numbering: ## 1. .. ## 7. in order.
    tops = [int(m) for m in re.findall(r"^## (\d+)\. ", md, flags=re.M)]
    assert tops == list(range(1, 8))
    # The figures of merit are numbers, and the academic ones agree with SPEC 7.2.
    acad = merit["academic"]
    assert acad["pd2p"]["case2"]["p"]["ours"] == pytest.approx(-3.6959, abs=5e-5)
    assert acad["lqr"]["cost_trace"]["within_printed"] is True
    assert acad["lqrd"]["F_D"]["within_printed"] is True
    assert acad["lqrd"]["x0_e1"]["converged"] is False
    runs = acad["pd2p"]["case2"]["runs"]
    assert runs["random 1 (printed)"]["stabilizing"] is False
    assert runs["random 2 (full MATLAB rand)"]["stabilizing"] is True
    # The full circle of rays (issue 8 §7; the thesis's [-45, 180] leaves a stabilizing sector out).
    assert isinstance(acad["region"]["rays"], int) and acad["region"]["rays"] == 2881
    assert acad["region"]["angles_deg"] == [-180.0, 180.0]
    assert res.seconds < 60
    assert "error" not in merit["prototype"]
    assert merit["prototype"]["designs"]["PD2p"]["stabilizing"] is True
    assert merit["prototype"]["region"]["units"] == ["A/m", "A s/m"] and acad["region"]["units"] == ["", ""]
    assert (res.markdown.parent / "region_prototype.png").exists()
    # Sentences follow the computed values (issue 8 §5).
    full = runs["random 2 (full MATLAB rand)"]
    assert ("as the thesis says" in md) == (full["outcome"] == full["thesis_outcome"])
    printed = runs["random 2 (printed)"]
    assert ("the iteration instead" in md) == (printed["outcome"] != printed["thesis_outcome"])
    counts = acad["pd2p"]["case2"]["random2_rounding_sensitivity"]["outcomes"]
    assert ("depends on the digits" in md) == (sum(1 for v in counts.values() if v) > 1)
    ld = acad["lqrd"]
    expected = C.lqrd_eigenvalue_sentence(ld["eigenvalues"]["within_printed"],
                                          ld["eigenvalues_of_printed_F_D"]["within_printed"],
                                          ld["eigenvalue_difference_rounding"])
    assert expected in md
    # The academic system is dimensionless: no physical units in its part of the report.
    academic_part = md.split("## 5. Prototype")[0].split("## 1.")[1]
    for unit in (" ms", " m)", " A ", "µm", " um", " A/m", " s window", "t (s)"):
        assert unit not in academic_part, unit


@pytest.mark.slow
def test_reproduce_command(tmp_path, capsys):
    """The command as a user runs it, with the beyond-the-thesis section."""
    rc = main(["reproduce", "--out", str(tmp_path / "r")])
    out, err = capsys.readouterr()
    assert rc == 0 and "report.md" in out and "[1/13]" in err
    merit = json.loads((tmp_path / "r" / "merit.json").read_text())
    assert "beyond_section" in merit and "failed_sections" not in merit
    st = merit["structured_section"]
    assert all(v["nlp_stabilizing"] for v in st["random_starts"].values())
    assert not st["random_starts"]["random 1 (printed)"]["fixed_point_stabilizing"]
    case1 = st["academic PD2p, Case I, x0 = 1e-4 e1"]
    assert case1["second_order"] and case1["global"] and case1["stationarity"] < 1e-9
    assert st["landscape"]["grid_min"] >= st["landscape"]["optimum"] * (1 - 1e-12)
    assert (tmp_path / "r" / "structured_landscape.png").exists()
    for name in ("responses", "floquet", "sensitivity", "attraction"):
        assert (tmp_path / "r" / f"beyond_{name}.png").exists()
    md = (tmp_path / "r" / "report.md").read_text()
    assert "beyond" in md.lower()
    assert re.search(r"^### 8\.4 Region of attraction", md, flags=re.M)
    # The ISO zones are a column of their own, never a bare "(A)" after a number (amperes?).
    assert re.search(r"\d \([ABCD]\)", md) is None
