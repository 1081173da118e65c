import json
import re
import warnings

import numpy as np
import pytest

from mancal.cli.main import main
from mancal.errors import ParameterWarning


def run_json(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_model_json_prototype(capsys, prototype):
    code, data = run_json(capsys, "model", "--system", "prototype", "--json")
    assert code == 0
    assert set(data) == {"alpha", "beta", "k_p", "k_i", "A", "B", "eigenvalues", "states", "state_units",
                         "inputs", "input_units"}
    assert data["states"] == ["x_c", "x_d", "y_c", "y_d", "x_c'", "x_d'", "y_c'", "y_d'"]
    assert data["state_units"] == ["m"] * 4 + ["m/s"] * 4
    assert data["inputs"] == ["a.u_x", "b.u_x", "a.u_y", "b.u_y"] and data["input_units"] == ["A"] * 4
    np.testing.assert_array_equal(np.array(data["A"]), prototype.A)
    assert np.array(data["B"]).shape == (8, 4)
    ev = sorted(complex(*e).real for e in data["eigenvalues"])
    np.testing.assert_allclose(ev, sorted(np.linalg.eigvals(prototype.A).real), rtol=1e-9)
    assert data["k_p"] == pytest.approx(4.776e5, rel=1e-3)


def test_model_json_academic(capsys):
    code, data = run_json(capsys, "model", "--system", "academic", "--json")
    assert code == 0 and set(data) == {"A", "B", "eigenvalues", "states", "state_units", "inputs", "input_units"}
    assert data["states"] == ["q1", "q2", "q1'", "q2'"] and data["state_units"] == [""] * 4
    re = sorted(e[0] for e in data["eigenvalues"])
    np.testing.assert_allclose(re, [-0.8019, 0.0, 0.5550, 2.2470], atol=5e-5)  # SPEC 7.2, 4 decimals


def test_model_text_and_bad_system(capsys):
    assert main(["model", "--system", "prototype"]) == 0
    out, err = capsys.readouterr()
    assert "k_p" in out and err == ""  # the shipped prototype's acknowledged I_zz does not warn
    assert "x = [x_c (m), x_d (m), y_c (m), y_d (m), x_c' (m/s)" in out
    assert "u = [a.u_x (A), b.u_x (A), a.u_y (A), b.u_y (A)]" in out
    assert "lower sensor c" in out and "note: rotor.I_zz" in out
    assert main(["model", "--system", "nope"]) == 2
    assert "unknown system 'nope'" in capsys.readouterr().err


def test_shipped_state_space_example(capsys):
    code, data = run_json(capsys, "model", "--system", "amb-axis", "--json")
    assert code == 0
    assert data["states"] == ["z", "z'", "i"] and data["state_units"] == ["m", "m/s", "A"]
    assert data["inputs"] == ["v"] and data["input_units"] == ["V"]
    A = np.array(data["A"])
    # the file's physics: z'' = (k_s z + k_i i)/m with k_s/m = 1e5 1/s^2; one unstable pole
    assert A[1, 0] == 1e5 and sum(e[0] > 0 for e in data["eigenvalues"]) == 1
    assert main(["model", "--system", "amb-axis"]) == 0
    assert "x = [z (m), z' (m/s), i (A)]" in capsys.readouterr().out


def test_user_file_warns_on_implausible_izz(capsys, tmp_path):
    from mancal.model.params import shipped_path

    text = shipped_path("prototype").read_text()
    user = tmp_path / "mine.toml"
    user.write_text(text[: text.index("[acknowledged]")])
    with warnings.catch_warnings():
        warnings.simplefilter("default", ParameterWarning)  # pytest's configuration ignores them
        assert main(["model", "--system", str(user)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning:") and "rotor.I_zz" in err[0] and "mine.toml" in err[0]


def test_shipped_state_space_example_simulates(capsys):
    # a first-order system (n odd) simulates and analyses with its own units
    assert main(["simulate", "--law", "lqr", "--system", "amb-axis", "--t-end", "0.05"]) == 0
    out = capsys.readouterr().out
    # the peak displacement in the state's own unit (m), printed to 4 significant digits
    peak = re.search(r"max\|z\| = ([0-9.e+-]+) m", out)
    assert peak and float(peak.group(1)) == pytest.approx(1.0018e-4, rel=1e-3) and " V, " in out
    assert main(["analyze", "margins", "--law", "lqr", "--system", "amb-axis", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["channels"][0]["name"] == "v"
