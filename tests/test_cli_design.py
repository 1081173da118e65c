"""``mancal design`` and ``mancal region`` run in-process."""
import json

import numpy as np
import pytest

from mancal.cli.main import main

F1 = [[0.9501, 0.6068, 0.8913, 0.4565], [0.2311, 0.4860, 0.7621, 0.0185]]
KEYS = {"law", "F", "cost_trace", "cost_x0", "eigenvalues", "iterations", "converged", "stabilizing"}


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_pd2p_academic_json(capsys):
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert KEYS | {"p", "d"} <= set(d)
    assert d["p"] == pytest.approx(-3.6959, abs=5e-5)
    assert d["d"] == pytest.approx(-4.3791, abs=5e-5)
    assert d["cost_trace"] == pytest.approx(3.8324, abs=5e-5)
    assert d["stabilizing"] and d["converged"] and d["cost_x0"] is None
    assert len(d["eigenvalues"]) == 4 and all(len(z) == 2 for z in d["eigenvalues"])


def test_lqrd_academic_gives_FD(capsys):
    rc, out, err = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1e-4,1e-4,0,0", "--json")
    assert rc == 0, err
    d = json.loads(out)
    np.testing.assert_allclose(d["F"], [[-3.2271, 0, -4.4479, 0], [0, -4.7713, 0, -4.2231]], atol=5e-5)
    assert d["cost_x0"] > 0 and d["p"] is None and d["d"] is None  # every design has the keys; null here


def test_lqrd_thesis_tolerance_iterations(capsys):
    rc, out, _ = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1e-4,1e-4,0,0",
                     "--tol", "1.3457e-6", "--method", "fixed-point", "--json")
    assert rc == 0 and abs(json.loads(out)["iterations"] - 40) <= 3


def test_lqrd_failure_from_e1(capsys):
    rc, out, err = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1e-4,0,0,0",
                       "--method", "fixed-point", "--json")
    assert rc == 1
    d = json.loads(out)
    assert d["stabilizing"] is False and d["converged"] is False and d["cost_trace"] is None
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "lost stability" in lines[0]


def test_pd2p_non_stabilizing_fixed_point_fails(capsys, tmp_path):
    f = tmp_path / "F1.json"
    f.write_text(json.dumps(F1))
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--init", str(f), "--tol", "1e-11",
                       "--method", "fixed-point", "--json")
    assert rc == 1
    d = json.loads(out)
    assert d["converged"] is True and d["stabilizing"] is False
    assert d["p"] == pytest.approx(-3.8777, abs=5e-5)
    assert "NON-stabilizing" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("suffix", [".npy", ".csv", ".json"])
def test_init_file_formats(capsys, tmp_path, suffix):
    F = np.array([[-4.0, 0, -4.5, 0], [0, -4.0, 0, -4.5]])
    path = tmp_path / f"F{suffix}"
    if suffix == ".npy":
        np.save(path, F)
    elif suffix == ".csv":
        np.savetxt(path, F, delimiter=",")
    else:
        path.write_text(json.dumps(F.tolist()))
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--init", str(path), "--tol", "1e-11",
                       "--method", "fixed-point", "--json")
    assert rc == 0, err
    assert abs(json.loads(out)["iterations"] - 10) <= 3


def test_init_decentralized_for_pd2p(capsys):
    rc, out, err = run(capsys, "design", "pd2p", "--system", "academic", "--init", "decentralized",
                       "--x0", "1,1,0,0", "--method", "fixed-point", "--json")
    assert rc == 0, err
    assert json.loads(out)["p"] == pytest.approx(-3.6959, abs=5e-5)


@pytest.mark.parametrize("argv, match", [
    (["design", "lqrd", "--system", "academic", "--method", "fixed-point"], "lqrd needs an initial state x0"),
    (["design", "lqrd", "--system", "academic", "--x0", "1,2"], "--x0 must have 4 entries"),
    (["design", "lqrd", "--system", "academic", "--x0", "1,a,0,0"], "--x0 must be comma-separated"),
    (["design", "pd2p", "--system", "academic", "--method", "magic"],
     "unknown method 'magic'.*available: fixed-point, nlp, nlp-reduced"),
    (["design", "structured", "--system", "academic"], "needs a structure"),
    (["design", "pd2p", "--system", "academic", "--method", "fixed-point", "--criterion", "x0", "--x0", "1,0,0,0"],
     "Case II"),
    (["design", "lqrd", "--system", "academic", "--structure", "full"], "use law structured"),
    (["design", "lqr", "--system", "academic", "--init", "lqr"], "lqr is solved in closed form"),
    (["design", "pd2p", "--system", "academic", "--tol", "-1"], "--tol: must be a positive"),
    (["design", "pd2p", "--system", "academic", "--init", "missing.npy"], "not found"),
    (["design", "pd2p", "--system", "academic", "--init", "decentralized"], "needs x0"),
])
def test_bad_arguments_exit_2(capsys, argv, match):
    import re

    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert re.search(match, err), err
    assert err.startswith("mancal design: error:")


def test_non_stabilizing_init_for_lqrd(capsys, tmp_path):
    f = tmp_path / "zero.json"
    f.write_text(json.dumps([[0, 0, 0, 0], [0, 0, 0, 0]]))
    rc, _, err = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1,1,0,0", "--init", str(f),
                     "--method", "fixed-point")
    assert rc == 3 and "init does not stabilize" in err
    # the NLP first finds a stabilizing gain inside the structure, then optimizes
    rc, out, err = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "1,1,0,0", "--init", str(f),
                       "--json")
    assert rc == 0, err
    assert json.loads(out)["stabilizing"] is True
    assert json.loads(out)["F"][0][0] == pytest.approx(-3.2271, abs=5e-5)


def test_wrong_shape_init(capsys, tmp_path):
    f = tmp_path / "bad.csv"
    np.savetxt(f, np.ones((3, 4)), delimiter=",")
    rc, _, err = run(capsys, "design", "pd2p", "--system", "academic", "--init", str(f))
    assert rc == 2 and "must have shape 2x4" in err


def test_non_finite_init(capsys, tmp_path):
    f = tmp_path / "nan.npy"
    np.save(f, np.full((2, 4), np.nan))
    rc, _, err = run(capsys, "design", "pd2p", "--system", "academic", "--init", str(f))
    assert rc == 2 and "non-finite" in err


def test_unstabilizable_system_file(capsys, tmp_path):
    f = tmp_path / "unstab.toml"
    f.write_text('kind = "state-space"\nname = "unstab"\n[state_space]\n'
                 'A = [[1.0, 0.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\n'
                 '[weights]\nQ_diag = [1, 1]\nR_diag = [1]\n')
    rc, _, err = run(capsys, "design", "lqr", "--system", str(f))
    assert rc == 3 and "not stabilizable" in err


def test_text_output(capsys):
    rc, out, _ = run(capsys, "design", "lqr", "--system", "academic", "--x0", "1e-4,0,0,0")
    assert rc == 0
    import re

    trace = float(re.search(r"tr\(P\)/n = (\S+)", out).group(1))
    cost = float(re.search(r"x0' P x0 = (\S+)", out).group(1))
    assert trace == pytest.approx(3.1307, abs=5e-5) and cost == pytest.approx(3.1015e-8, abs=5e-13)


def test_prototype_pd2p(capsys):
    try:
        from mancal.model.systems import load_system

        load_system("prototype")
    except Exception as exc:
        pytest.skip(f"prototype model unavailable: {exc}")
    rc, out, err = run(capsys, "design", "pd2p", "--system", "prototype", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["stabilizing"] and d["converged"] and d["cost_trace"] > 0
    assert all(re < 0 for re, _ in d["eigenvalues"])


def test_region_command(capsys, tmp_path):
    out_file = tmp_path / "reg.png"
    rc, out, err = run(capsys, "region", "--system", "academic", "--out", str(out_file), "--step-deg", "5",
                       "--center=-4,-4.5", "--json")
    assert rc == 0, err
    d = json.loads(out)
    # With a figure the rays cover the full circle: -180..180 deg in 5 deg steps
    assert d["center"] == [-4.0, -4.5] and len(d["angles_deg"]) == 73
    assert out_file.exists() and out_file.with_suffix(".svg").exists()
    rc, _, err = run(capsys, "region", "--system", "academic", "--out", str(out_file), "--center=0,0")
    assert rc == 3 and "does not stabilize" in err
