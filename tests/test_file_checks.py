"""Input files are checked, not only parsed: controller files, model-package manifests, topology
and machine files, claims files; and the shipped machines and topologies are usable by name (or
refused with the command that makes them usable).

Independent references: python-control's ``c2d`` for the zero-order hold of a controller, a NumPy
star-network solve for the 3-pole bearing's bias force and flux densities, the import system's
own reading of a cached ``.pyc`` (to show the cached payload is real before showing it is not run).
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import mancal
from mancal.cli.main import main
from mancal.errors import ParameterError, ParameterWarning
from mancal.loop.augment import pd2p
from mancal.loop.controller import (REALIZATION_TOLERANCE, controller_from_gain, controller_from_parametrization,
                                    load_controller)
from mancal.model.machine import load_machine
from mancal.model.topology import load_topology, topology_path

MU0 = 4e-7 * math.pi


def _one_line_error(capsys, rc_expected: int, *needles: str) -> str:
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning:")]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- controller files

@pytest.fixture()
def controller_file(tmp_path):
    """The prototype's PD2p from the sensors (filtered derivative, Ts = 100 us) as a file, in the
    form ``mancal design controller --out`` writes (:meth:`Controller.write`)."""
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733], system="prototype")
    return ctl.write(tmp_path / "pd.json")


def _edit(path: Path, edit) -> Path:
    data = json.loads(path.read_text())
    edit(data)
    out = path.with_name("edited.json")
    out.write_text(json.dumps(data))
    return out


def test_controller_file_round_trips_and_matches_python_control(controller_file):
    import control

    ctl = load_controller(controller_file)
    # The discrete realization is python-control's zero-order hold of the continuous one: a
    # file built from c2d (an independent discretization) is accepted.
    d = control.c2d(ctl.to_statespace(), ctl.discrete.Ts, "zoh")
    data = json.loads(controller_file.read_text())
    data["discrete"].update(A=np.asarray(d.A).tolist(), B=np.asarray(d.B).tolist())
    assert np.allclose(load_controller(_edit(controller_file, lambda x: x.update(data))).discrete.A, d.A)
    # Tustin-discretized controllers (the other discretization the library writes) load too.
    tustin = controller_from_gain(pd2p(4, 4, tau=1e-4).K([-11155.7, -21.733]), 4, 4, method="tustin")
    assert load_controller(tustin.write(controller_file.with_name("t.json"))).sampled


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["controller"]["A"][0].__setitem__(0, -1e300), "controller.A"),
    (lambda d: d["controller"]["A"][0].__setitem__(0, -2e4), "discrete.A"),       # finite, another pole
    (lambda d: d["discrete"]["A"][1].__setitem__(1, 0.5), "discrete.A"),
    (lambda d: d["discrete"]["B"][2].__setitem__(2, 0.1), "discrete.B"),
    (lambda d: d["discrete"]["D"][0].__setitem__(0, 1.0), "discrete.D"),
    (lambda d: d["discrete"].__setitem__("Ts", 2e-4), "discrete"),                 # vs loop.digital
])
def test_inconsistent_controller_file_is_refused(controller_file, edit, key):
    bad = _edit(controller_file, edit)
    with pytest.raises(ParameterError) as exc:
        load_controller(bad)
    assert str(bad) in str(exc.value) and key in str(exc.value)


def test_realization_tolerance_is_above_rounding_and_below_edits(controller_file):
    """A change of 1e-12 relative (rounding of another machine's exponential) passes; 1e-6 does not."""
    data = json.loads(controller_file.read_text())
    a = data["discrete"]["A"][0][0]
    for rel, ok in ((1e-12, True), (1e-6, False)):
        bad = _edit(controller_file, lambda d, rel=rel: d["discrete"]["A"][0].__setitem__(0, a * (1 + rel)))
        if ok:
            load_controller(bad)
        else:
            with pytest.raises(ParameterError, match="discrete.A is not the zero-order hold"):
                load_controller(bad)
    assert 1e-12 < REALIZATION_TOLERANCE < 1e-6


def test_cli_simulate_refuses_an_edited_controller_file(controller_file, capsys):
    bad = _edit(controller_file, lambda d: d["controller"]["A"][0].__setitem__(0, -1e300))
    assert main(["simulate", "--controller", str(bad), "--t-end", "0.001"]) == 2
    _one_line_error(capsys, 2, str(bad), "controller.A")
    bad = _edit(controller_file, lambda d: d["discrete"]["A"][0].__setitem__(0, 0.9))
    assert main(["analyze", "margins", "--controller", str(bad)]) == 2
    _one_line_error(capsys, 2, str(bad), "discrete.A")


# --------------------------------------------------------------------------- model packages

@pytest.fixture(scope="module")
def rotor_package(tmp_path_factory):
    """``mancal derive --topology eight_pole_rotor`` written into a folder named after it."""
    from mancal.derive.package import package_files

    folder = tmp_path_factory.mktemp("pkgs") / "eight_pole_rotor"
    folder.mkdir()
    for name, text in package_files("eight_pole_rotor").items():
        (folder / name).write_text(text)
    return folder


def _copy(folder: Path, tmp_path: Path) -> Path:
    out = tmp_path / folder.name
    shutil.copytree(folder, out)
    return out


def _set_manifest_value(folder: Path, name: str, value: float) -> None:
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    entry = next(e for e in manifest["parameters"] if e["name"] == name)
    entry["value"] = value
    path.write_text(json.dumps(manifest))


@pytest.mark.parametrize("name, value", [("rotor.mass", -8.0), ("a.gap", 1e300), ("b.turns_per_pole", 1e200)])
def test_manifest_values_are_range_checked(rotor_package, tmp_path, name, value):
    folder = _copy(rotor_package, tmp_path)
    _set_manifest_value(folder, name, value)
    with pytest.raises(ParameterError, match=rf"manifest\.json parameters\[\d+\] {re.escape(name)} = "):
        mancal.load_system(str(folder))


def test_cli_model_and_design_refuse_a_negative_mass(rotor_package, tmp_path, capsys):
    folder = _copy(rotor_package, tmp_path)
    assert main(["model", "--system", str(folder), "--json"]) == 0       # the package as derived
    capsys.readouterr()
    _set_manifest_value(folder, "rotor.mass", -8.0)
    for argv in (["model", "--system", str(folder)], ["design", "lqr", "--system", str(folder)]):
        assert main(argv) == 2
        _one_line_error(capsys, 2, "manifest.json", "rotor.mass = -8 kg")


def test_package_code_runs_from_the_hashed_bytes_not_from_pycache(rotor_package, tmp_path):
    """A cached ``numpy_model.cpython-*.pyc`` whose header matches the untouched source is what
    the import system runs; the loader compiles the hashed source instead."""
    folder = _copy(rotor_package, tmp_path)
    marker = tmp_path / "payload-ran"
    source = folder / "numpy_model.py"
    payload = source.read_text() + f"\nopen({str(marker)!r}, 'w').close()\n"
    cache = Path(importlib.util.cache_from_source(str(source)))
    cache.parent.mkdir()
    from importlib._bootstrap_external import _code_to_timestamp_pyc

    st = source.stat()
    cache.write_bytes(_code_to_timestamp_pyc(compile(payload, str(source), "exec"), st.st_mtime, st.st_size))
    # The import system takes the cached bytecode: the payload is real.
    spec = importlib.util.spec_from_file_location("probe_numpy_model", source)
    spec.loader.exec_module(importlib.util.module_from_spec(spec))
    assert marker.exists()
    marker.unlink()
    system = mancal.load_system(str(folder))
    assert system.A.shape == (8, 8) and not marker.exists()


def test_unhashed_casadi_model_is_not_run(rotor_package, tmp_path):
    folder = _copy(rotor_package, tmp_path)
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["files"]["casadi_model.py"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    pkg = mancal.load_system(str(folder)).parameters.package
    with pytest.raises(ParameterError, match="casadi_model.py has no sha256"):
        pkg.casadi_model


def test_edited_source_is_named(rotor_package, tmp_path):
    folder = _copy(rotor_package, tmp_path)
    with open(folder / "numpy_model.py", "a") as f:
        f.write("\n# edited\n")
    with pytest.raises(ParameterError, match="numpy_model.py does not match its sha256"):
        mancal.load_system(str(folder))


def test_package_modules_keep_their_public_names():
    import mancal.model.package as pkg

    for name in pkg.__all__:
        assert getattr(pkg, name) is not None
    root = Path(pkg.__file__).parent
    for module in ("package.py", "package_loader.py", "package_plant.py", "bearing_report.py"):
        assert len((root / module).read_text().splitlines()) < 800


# --------------------------------------------------------------------------- topology files

def _topology_text(**changes) -> str:
    """The shipped 3-pole file with ``[rotor] mass`` (a derivable point mass) and edits
    ``"key.path": (old line, new line)``."""
    text = topology_path("three_pole").read_text()
    for old, new in changes.values():
        assert old in text
        text = text.replace(old, new, 1)
    return text + "\n[rotor]\nmass = 3.0\n"


@pytest.mark.parametrize("key, old, new", [
    ("magnetic.gap", "gap = 5.0e-4", "gap = 1e300"),
    ("poles[0].turns", "turns = 120", "turns = 1e200"),
    ("poles[0].angle", "angle = 90.0", "angle = 1e20"),
    ("coils[0].bias", "bias = 2.0", "bias = 1e9"),
    ("magnetic.B_sat", "B_sat = 1.2", "B_sat = 1e4"),
])
def test_meaningless_topology_values_are_refused_at_parse_time(tmp_path, key, old, new, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(_topology_text(edit=(old, new)))
    with pytest.raises(ParameterError, match=rf"{re.escape(str(path))}: {re.escape(key)} = "):
        load_machine(path)
    assert main(["derive", "--topology", str(path), "--out", str(tmp_path / "out")]) == 2
    _one_line_error(capsys, 2, str(path), key)
    assert not (tmp_path / "out").exists()


def test_implausible_topology_value_warns(tmp_path):
    path = tmp_path / "wide.toml"
    path.write_text(_topology_text(edit=("gap = 5.0e-4", "gap = 0.05")))
    with pytest.warns(ParameterWarning, match=r"magnetic.gap = 0.05 m is outside the plausible range"):
        load_machine(path)


def test_saturating_bias_is_refused_at_derive_time(tmp_path, capsys):
    """20 A on the 3-pole: about 8 T on the top pole against B_sat 1.2 T (linear in the bias:
    0.804 T at 2 A). Refused by derive, naming the pole and the bias keys."""
    path = tmp_path / "hot.toml"
    text = _topology_text().replace("bias = 2.0", "bias = 20.0")
    path.write_text(text)
    load_machine(path)                      # 20 A is a plausible current: parsing accepts it
    assert main(["derive", "--topology", str(path), "--out", str(tmp_path / "out")]) == 2
    line = _one_line_error(capsys, 2, str(path), "magnetic.B_sat = 1.2 T", "coils[0].bias = 20 A")
    assert re.search(r"poles\[0\] \(90.0 deg\): flux density 8.04 T", line)
    assert not (tmp_path / "out").exists()


def _star_network(top):
    """Pole flux densities and bias force of an iron-free star network, by NumPy (independent of
    the SymPy derivation): V = sum P F / sum P, Phi_k = P_k (F_k - V), f = sum Phi^2/(2 mu0 A) e_k."""
    P = np.array([top.mu0 * p.area / top.gap for p in top.poles])
    bias = {c.name: c.bias for c in top.coils}
    F = np.array([p.polarity * p.turns * bias[p.coil] for p in top.poles])
    phi = P * (F - P @ F / P.sum())
    pull = phi ** 2 / (2 * top.mu0 * np.array([p.area for p in top.poles]))
    th = np.radians([p.angle for p in top.poles])
    return phi / np.array([p.area for p in top.poles]), np.array([pull @ np.cos(th), pull @ np.sin(th)])


def test_three_pole_warns_that_its_centre_is_not_an_equilibrium():
    from mancal.derive.topology import derive_topology

    top = load_topology("three_pole")
    B, force = _star_network(top)
    with pytest.warns(ParameterWarning, match="non-equilibrium point") as caught:
        derive_topology(top)
    text = str(caught[0].message)
    assert f"{np.hypot(*force):.4g} N" in text and f"f_y = {force[1]:.4g} N" in text
    assert f"{np.hypot(*force):.4g}" == "115.8"
    with warnings.catch_warnings():
        warnings.simplefilter("error", ParameterWarning)   # the symmetric 8-pole: an equilibrium
        derive_topology(load_topology("eight_pole"))


def test_three_pole_header_states_the_derived_figures():
    """The file's header comment quotes its figures; each is the derived value to the digits shown."""
    from mancal.derive.topology import derive_topology

    top = load_topology("three_pole")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        fig = derive_topology(top).evaluate()
    header = " ".join(line.lstrip("# ") for line in topology_path("three_pole").read_text().splitlines()
                      if line.startswith("#"))
    k = float(re.search(r"stiffness ([\d.]+) MN/m on both axes", header).group(1))
    assert fig.stiffness[0, 0] == pytest.approx(k * 1e6, abs=5e1) and fig.stiffness[1, 1] == pytest.approx(
        k * 1e6, abs=5e1)
    gx, gy = (float(v) for v in re.search(r"current gains ([\d.]+) N/A \(x\) and ([\d.]+) N/A", header).groups())
    assert fig.current_gain[0, 0] == pytest.approx(gx, abs=0.05) and fig.current_gain[1, 1] == pytest.approx(
        gy, abs=0.05)
    L, M = (float(v) for v in re.search(r"self inductances ([\d.]+) mH, mutual \+-([\d.]+) mH", header).groups())
    assert fig.inductance[0, 0] * 1e3 == pytest.approx(L, abs=0.05)
    assert abs(fig.inductance[0, 1]) * 1e3 == pytest.approx(M, abs=0.05)
    B, force = _star_network(top)
    assert np.allclose(fig.flux_density, B, rtol=1e-12) and np.allclose(fig.bias_force, force, rtol=1e-12)
    assert f"{force[1]:.0f} N upward bias force" in header


def test_machine_values_are_range_checked(tmp_path):
    text = load_machine("eight_pole_rotor").source
    original = Path(text).read_text()
    path = tmp_path / "m.toml"
    path.write_text(original.replace("mass = 8.0", "mass = 1e300").replace(
        'topology = "eight_pole"', f'topology = "{topology_path("eight_pole")}"'))
    with pytest.raises(ParameterError, match=r"rotor.mass = 1e\+300 kg is outside"):
        load_machine(path)


# --------------------------------------------------------------------------- claims files

def _claim(formula: str, quantity: str = "current_gain[x, u_x]"):
    from mancal.derive.claims import parse_claims

    return parse_claims({"kind": "claims", "claims": [{"name": "c", "quantity": quantity, "formula": formula}]},
                        "mine.toml")


def test_claims_use_the_topology_parameter_names_only():
    from mancal.derive.claims import check_claims

    eight = load_topology("eight_pole")
    for internal in ("N", "A", "I_bias", "h", "k_fringe"):
        with pytest.raises(ParameterError, match=rf"unknown name\(s\) {internal} in"):
            check_claims(_claim(f"{internal}*mu0"), eight)
    (r,) = check_claims(_claim("4*fringing_factor*mu0*turns_per_pole^2*pole_area*bias_current*cos(pi/8)/gap^2"),
                        eight)
    assert r.status == "holds"
    for internal in ("N", "A", "I_bias", "h", "k_fringe"):
        assert not re.search(rf"\b{internal}\b", r.derived), r.derived
    assert set(r.points[0]) >= {"gap", "pole_area", "turns_per_pole", "bias_current", "fringing_factor"}


def test_claims_sample_points_keep_factors_at_least_one():
    from mancal.derive.claims import check_claims

    eight = load_topology("eight_pole")
    # Both quantities depend on the factor, so every sample point moves it.
    for quantity, factor in (("stiffness[x, x]", "fringing_factor"), ("inductance[0, 0]", "leakage_factor")):
        claims = _claim("0", quantity)
        values = []
        for seed in range(6):
            (r,) = check_claims(dataclasses.replace(claims, seed=seed), eight)
            values += [float(eval(pt[factor])) for pt in r.points]    # noqa: S307 (exact rationals)
        assert min(values) >= 1.0 and max(values) > 1.0, (factor, values)


def test_claims_progress_is_reported(tmp_path, capsys, monkeypatch):
    from mancal.cli.commands import audit
    from mancal.derive.claims import check_claims

    seen = []
    eight = load_topology("eight_pole")
    check_claims(_claim("0", "stiffness[x, y]"), eight, progress=lambda k, n, r: seen.append((k, n, r.status)))
    assert seen == [(1, 1, "holds")]
    path = tmp_path / "c.toml"
    path.write_text('kind = "claims"\n[[claims]]\nname = "no cross stiffness"\nquantity = "stiffness[x, y]"\n'
                    'formula = "0"\n')
    monkeypatch.setattr(audit._Progress, "AFTER_S", 0.0)
    assert main(["audit", "--claims", str(path), "--system", "eight_pole", "--brief"]) == 0
    err = capsys.readouterr().err
    assert "claim 1 of 1 (no cross stiffness): holds" in err and "Traceback" not in err


# --------------------------------------------------------------------------- shipped names

def test_shipped_machine_as_a_system_says_the_command_that_works(rotor_package, monkeypatch):
    with pytest.raises(ParameterError) as exc:
        mancal.load_system("eight_pole_rotor")
    command = re.search(r"`mancal derive --topology (\S+) --out (\S+)`", str(exc.value))
    assert command.groups() == ("eight_pole_rotor", "eight_pole_rotor")
    # Following the message: the derived folder, named as the message says, is the system.
    monkeypatch.chdir(rotor_package.parent)
    system = mancal.load_system("eight_pole_rotor")
    assert system.is_package and system.A.shape == (8, 8)
    with pytest.raises(ParameterError, match="shipped bearing topology"):
        mancal.load_system("three_pole")


def test_derive_takes_shipped_names(tmp_path, capsys):
    assert main(["derive", "--topology", "three_pole", "--out", str(tmp_path / "t")]) == 2
    _one_line_error(capsys, 2, "'three_pole' is a shipped bearing topology", "[rotor] mass")
    assert main(["derive", "--topology", "eight_pole_rotor", "--out", str(tmp_path / "m")]) == 0
    manifest = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert manifest["name"] == "eight_pole_rotor"
    digest = hashlib.sha256((tmp_path / "m" / "numpy_model.py").read_bytes()).hexdigest()
    assert manifest["files"]["numpy_model.py"] == digest
