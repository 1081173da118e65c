"""``mancal derive --topology FILE --out DIR``: the written package, its reproducibility and --check.

The thesis's machine (shipped ``machines/thesis.toml``) regenerated into a temporary folder
reproduces the shipped model ``mancal.generated`` -- A, B, B_t(t), the nonlinear rhs and its
Jacobians -- to 1e-12 relative, at the prototype's parameters.
"""
from __future__ import annotations

import hashlib
import importlib.util
import itertools
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sympy")

_counter = itertools.count()


def _derive(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONHASHSEED"}  # derive fixes it itself
    return subprocess.run([sys.executable, "-m", "mancal.derive", *args], capture_output=True, text=True,
                          env=env, timeout=300)


def _load(folder: Path, name: str):
    spec = importlib.util.spec_from_file_location(f"_pkg_gen_{next(_counter)}_{name}", folder / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def thesis_pkg(tmp_path_factory):
    out = tmp_path_factory.mktemp("thesis_pkg")
    res = _derive("--topology", "thesis", "--out", str(out))
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module")
def prototype_p():
    from mancal.model.evaluate import pack
    from mancal.model.params import load_parameters

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        return pack(load_parameters("prototype"))


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_thesis_machine_reproduces_generated_model(thesis_pkg, prototype_p):
    import mancal.generated.numpy_model as gn

    nm = _load(thesis_pkg, "numpy_model")
    p, p0 = np.array(nm.DEFAULTS), prototype_p
    assert _rel(nm.A(p), gn.A(p0)) < 1e-12
    assert _rel(nm.B(p), gn.B(p0)) < 1e-12
    for t in (0.0, 1.0e-4, 3.7e-4, 1.3e-3, 2.0e-3, 0.0417):
        assert _rel(nm.B_t(p, t), gn.B_t(p0, t)) < 1e-12, t
    rng = np.random.default_rng(2026)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)])
        u = rng.uniform(-0.5, 0.5, 4)
        t = rng.uniform(0.0, 0.02)
        assert _rel(nm.rhs(x, u, t, p), gn.rhs(x, u, t, p0)) < 1e-12
        for mine, ref in zip(nm.rhs_jacobian(x, u, t, p), gn.rhs_jacobian(x, u, t, p0)):
            assert _rel(mine, ref) < 1e-12
    # batched: a batch of states at once, as generated/ does
    xs = rng.uniform(-1e-4, 1e-4, (7, 8))
    assert _rel(nm.rhs(xs, np.zeros(4), 0.001, p), gn.rhs(xs, np.zeros(4), 0.001, p0)) < 1e-12


def test_thesis_manifest(thesis_pkg, prototype_p):
    import mancal.generated.numpy_model as gn

    man = json.loads((thesis_pkg / "manifest.json").read_text())
    assert man["format"] == "mancal-model-package/1" and man["time_periodic"] is True
    assert man["source"]["file"] == "thesis.toml" and man["source"]["kind"] == "machine"
    assert [i["file"] for i in man["includes"]] == ["thesis_phase_a.toml"]
    assert [s["name"] for s in man["states"]][:4] == ["x_c", "x_d", "y_c", "y_d"]
    assert [u["name"] for u in man["inputs"]] == ["a.u_x", "b.u_x", "a.u_y", "b.u_y"]
    assert man["weights"]["Q"][0][0] == 1.0 and man["weights"]["Q"][4][4] == 0.0
    for name, digest in man["files"].items():
        assert hashlib.sha256((thesis_pkg / name).read_bytes()).hexdigest() == digest
    nm = _load(thesis_pkg, "numpy_model")
    assert list(nm.PARAMETERS) == [q["name"] for q in man["parameters"]]
    assert set(man["functions"]) == set(nm.__all__) - {"PARAMETERS", "N_PARAMETERS", "DEFAULTS"}
    p = np.array(nm.DEFAULTS)
    # the bearing's averaged figures are the shipped model's 2 k_p and k_i
    k_p, k_i = float(gn.k_p(prototype_p)), float(gn.k_i(prototype_p))
    assert _rel(nm.stiffness_a(p), 2 * k_p * np.eye(2)) < 1e-12
    assert _rel(nm.current_gain_b(p), k_i * np.eye(2)) < 1e-12
    assert len(man["bearings"][0]["poles"]) == 8 and len(man["bearings"][0]["coils"]) == 5
    assert "sympy" not in (thesis_pkg / "numpy_model.py").read_text()
    assert "sympy" not in (thesis_pkg / "casadi_model.py").read_text()


@pytest.mark.slow
def test_rerun_is_byte_identical_and_check_detects_edits(tmp_path):
    out = tmp_path / "pkg"
    first = _derive("--topology", "eight_pole_rotor", "--out", str(out))
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["__init__.py", "casadi_model.py", "manifest.json", "numpy_model.py"]
    second = _derive("--topology", "eight_pole_rotor", "--out", str(out))
    assert second.returncode == 0 and "all unchanged" in second.stdout
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    ok = _derive("--check", "--topology", "eight_pole_rotor", "--out", str(out))
    assert ok.returncode == 0 and "up to date" in ok.stdout
    (out / "casadi_model.py").write_text(before["casadi_model.py"].decode() + "\n# edited\n")
    (out / "manifest.json").unlink()
    stale = _derive("--check", "--topology", "eight_pole_rotor", "--out", str(out))
    assert stale.returncode == 1
    assert "casadi_model.py" in stale.stderr and "manifest.json" in stale.stderr
    assert "numpy_model.py" not in stale.stderr
    # --check wrote nothing
    assert not (out / "manifest.json").exists()


def test_cli_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "machine"\n[rotor]\nmass = "heavy"\n')
    res = _derive("--topology", str(bad), "--out", str(tmp_path / "o"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "rotor.mass must be a number" in lines[0]
    assert not (tmp_path / "o").exists()
    res = _derive("--topology", "eight_pole_rotor")
    assert res.returncode == 2 and "--topology needs --out DIR" in res.stderr
    res = _derive("--topology", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "missing.toml" in res.stderr and "does not exist" in res.stderr


def test_mancal_cli_passes_topology_through(tmp_path, capsys):
    from mancal.cli.main import main

    assert main(["derive", "--topology", "eight_pole_rotor"]) == 2
    assert "--topology needs --out DIR" in capsys.readouterr().err


def test_mancal_cli_refuses_bad_file_before_making_the_folder(tmp_path, capsys):
    from mancal.cli.main import main

    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "machine"\n[rotor]\nmass = 1.0\nI_xx = 1.0\n')
    assert main(["derive", "--topology", str(bad), "--out", str(tmp_path / "pkg")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "I_xx and I_yy" in err[0]
    assert not (tmp_path / "pkg").exists()
