import json

import numpy as np
import pytest

from mancal.cli.main import main


def run_json(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_model_json_prototype(capsys, prototype):
    code, data = run_json(capsys, "model", "--system", "prototype", "--json")
    assert code == 0
    assert set(data) == {"alpha", "beta", "k_p", "k_i", "A", "B", "eigenvalues"}
    np.testing.assert_array_equal(np.array(data["A"]), prototype.A)
    assert np.array(data["B"]).shape == (8, 4)
    ev = sorted(complex(*e).real for e in data["eigenvalues"])
    np.testing.assert_allclose(ev, sorted(np.linalg.eigvals(prototype.A).real), rtol=1e-9)
    assert data["k_p"] == pytest.approx(4.776e5, rel=1e-3)


def test_model_json_academic(capsys):
    code, data = run_json(capsys, "model", "--system", "academic", "--json")
    assert code == 0 and set(data) == {"A", "B", "eigenvalues"}
    re = sorted(e[0] for e in data["eigenvalues"])
    np.testing.assert_allclose(re, [-0.8019, 0.0, 0.5550, 2.2470], atol=5e-5)  # SPEC 7.2, 4 decimals


def test_model_text_and_bad_system(capsys):
    assert main(["model", "--system", "prototype"]) == 0
    assert "k_p" in capsys.readouterr().out
    assert main(["model", "--system", "nope"]) == 2
    assert "unknown system 'nope'" in capsys.readouterr().err
