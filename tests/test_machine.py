"""Machine files (mancal.model.machine) and the derivation of their packages (mancal.derive.machine).

The generated functions are checked against computations that do not share their code path:
the bearing figures of ``derive_topology`` (lambdified from its co-energy expressions) assembled
with NumPy into the rigid rotor of SPEC 3, finite differences of the generated force and
right-hand side, the nonlinear force of ``derive_topology``, and the thesis rotor derived by
Lagrange's method in ``derive/rotor.py``.
"""
from __future__ import annotations

import importlib.util
import itertools
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mancal.errors import ParameterError
from mancal.model.machine import load_machine, parse_machine, shipped_machines

pytest.importorskip("sympy")

_counter = itertools.count()


def _load_package(folder: Path):
    """The package's NumPy and CasADi modules, imported by file path (no sys.path change)."""
    out = []
    for name in ("numpy_model", "casadi_model"):
        spec = importlib.util.spec_from_file_location(f"_machine_pkg_{next(_counter)}_{name}", folder / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        out.append(mod)
    return out


def _write_package(source, folder: Path):
    import json

    from mancal.derive.package import package_files

    folder.mkdir(parents=True, exist_ok=True)
    for name, text in package_files(source).items():
        (folder / name).write_text(text)
    nm, cm = _load_package(folder)
    return nm, cm, json.loads((folder / "manifest.json").read_text())


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    return _write_package("eight_pole_rotor", tmp_path_factory.mktemp("eight"))


# ---------------------------------------------------------------------------------------------
# independent NumPy assembly of SPEC 3 (written from the formulas, not from derive/)


def _axis(l):
    return np.array([[1.0, l, 0, 0], [0, 0, 1.0, l]])


def _assemble(machine, figures, inputs_order):
    """A, B of the averaged model from per-bearing (K, G) figures, with NumPy."""
    r = machine.rotor
    M = np.diag([r.mass, r.I_yy, r.mass, r.I_xx])
    G = np.zeros((4, 4))
    G[1, 3], G[3, 1] = r.I_zz * r.spin, -r.I_zz * r.spin
    S, C = np.zeros((4, 4)), np.zeros((4, 4))
    for s in machine.supports:
        T = _axis(s.position)
        S += s.stiffness * T.T @ T
        C += s.damping * T.T @ T
    K = np.zeros((4, 4))
    Bg = np.zeros((4, len(inputs_order)))
    for b, (Kb, Gb) in zip(machine.bearings, figures):
        T = _axis(b.position)
        K += T.T @ Kb @ T
        for j, u in enumerate(b.inputs):
            Bg[:, inputs_order.index(f"{b.name}.{u}")] += T.T @ Gb[:, j]
    c, d = (s.position for s in machine.sensors)
    TD = np.array([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]], dtype=float)
    TDi = np.linalg.inv(TD)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((4, 4)), np.eye(4)],
                  [TD @ Mi @ (K - S) @ TDi, -TD @ Mi @ (G + C) @ TDi]])
    B = np.vstack([np.zeros((4, len(inputs_order))), TD @ Mi @ Bg])
    return A, B


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _figures(machine):
    from mancal.derive.topology import derive_topology

    out = []
    for b in machine.bearings:
        fig = derive_topology(b.phases[0].topology).evaluate()
        out.append((fig.stiffness, fig.current_gain))
    return out


# ---------------------------------------------------------------------------------------------
# the 8-pole rotor


def test_shipped_machines_load():
    assert shipped_machines() == ["eight_pole_horizontal", "eight_pole_mass", "eight_pole_rotor", "thesis",
                                  "three_pole_mass"]
    m = load_machine("eight_pole_rotor")
    assert m.dof == 4 and [b.position for b in m.bearings] == [-0.15, 0.15]
    assert m.includes[0][0] == "eight_pole.toml" and len(m.includes[0][1]) == 64


def test_eight_pole_A_B_against_numpy_assembly(eight):
    nm, _, man = eight
    machine = load_machine("eight_pole_rotor")
    p = np.array(nm.DEFAULTS)
    A_ref, B_ref = _assemble(machine, _figures(machine), [u["name"] for u in man["inputs"]])
    assert _rel(nm.A(p), A_ref) < 1e-12
    assert _rel(nm.B(p), B_ref) < 1e-12
    assert np.array_equal(nm.B_t(p, 0.3), nm.B(p))     # DC coils: not time-periodic
    assert man["time_periodic"] is False
    # the averaged model is the rhs linearized at the centre
    Jx, Ju = nm.rhs_jacobian(np.zeros(8), np.zeros(4), 0.0, p)
    assert _rel(Jx, nm.A(p)) < 1e-12 and _rel(Ju, nm.B(p)) < 1e-12


def test_eight_pole_figures_are_derivatives_of_the_force(eight):
    """stiffness and current_gain against central differences of the generated force."""
    nm, _, man = eight
    p = np.array(nm.DEFAULTS)
    info = man["bearings"][0]
    bias = np.array([c["bias"] for c in info["coils"]])
    C = np.array([c["control"] for c in info["coils"]])
    h = 1e-8
    K_fd = np.column_stack([(nm.force_a(h * e, bias, p) - nm.force_a(-h * e, bias, p)) / (2 * h) for e in np.eye(2)])
    G_fd = np.column_stack([(nm.force_a(np.zeros(2), bias + 1e-4 * C @ e, p)
                             - nm.force_a(np.zeros(2), bias - 1e-4 * C @ e, p)) / 2e-4 for e in np.eye(2)])
    assert _rel(nm.stiffness_a(p), K_fd) < 1e-6
    assert _rel(nm.current_gain_a(p), G_fd) < 1e-8
    assert np.allclose(nm.bias_force_a(p), 0.0, atol=1e-9)
    # every pole of the symmetric star network carries |B| = mu0 N i0 / h = 0.60 T at bias
    # (the value the topology file's comment states)
    assert np.allclose(np.abs(nm.flux_density_a(p)), 0.6031857894892403, rtol=1e-12)
    assert np.allclose(nm.pole_flux_density_a(np.zeros(2), bias, p), nm.flux_density_a(p), rtol=1e-12)


def test_force_matches_derive_topology_coenergy_gradient(eight):
    """The staged virtual-work force equals derive_topology's co-energy gradient off centre."""
    from mancal.derive.topology import derive_topology
    from mancal.model.topology import load_topology

    nm, _, man = eight
    p = np.array(nm.DEFAULTS)
    model = derive_topology(load_topology("eight_pole"))
    C = np.array([c["control"] for c in man["bearings"][0]["coils"]])
    bias = np.array([c["bias"] for c in man["bearings"][0]["coils"]])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2e-4, 2e-4, 2)
        u = rng.uniform(-1.0, 1.0, 2)
        assert _rel(nm.force_b(q, bias + C @ u, p), model.force_at(q[0], q[1], u)) < 1e-11


def test_jacobians_against_finite_differences(eight):
    nm, cm, _ = eight
    p = np.array(nm.DEFAULTS)
    rng = np.random.default_rng(1)
    x = rng.normal(0, 3e-5, 8)
    u = rng.normal(0, 0.2, 4)
    Jx, Ju = nm.rhs_jacobian(x, u, 0.0, p)
    hx, hu = 1e-9, 1e-6
    Jx_fd = np.column_stack([(nm.rhs(x + hx * e, u, 0, p) - nm.rhs(x - hx * e, u, 0, p)) / (2 * hx) for e in np.eye(8)])
    Ju_fd = np.column_stack([(nm.rhs(x, u + hu * e, 0, p) - nm.rhs(x, u - hu * e, 0, p)) / (2 * hu) for e in np.eye(4)])
    assert _rel(Jx, Jx_fd) < 1e-6 and _rel(Ju, Ju_fd) < 1e-6
    q, i = rng.normal(0, 1e-4, 2), 2.0 + rng.normal(0, 0.5, 4)
    J = nm.force_jacobian_a(q, i, p)
    steps = np.r_[1e-9, 1e-9, 1e-6, 1e-6, 1e-6, 1e-6]
    cols = []
    for k, step in enumerate(steps):
        d = np.zeros(6)
        d[k] = step
        cols.append((nm.force_a(q + d[:2], i + d[2:], p) - nm.force_a(q - d[:2], i - d[2:], p)) / (2 * step))
    J_fd = np.column_stack(cols)
    assert _rel(J, J_fd) < 1e-6
    # CasADi agrees with NumPy
    assert _rel(np.array(cm.function("rhs")(x, u, 0.0, p)).ravel(), nm.rhs(x, u, 0.0, p)) < 1e-13
    assert _rel(np.array(cm.function("A")(p)), nm.A(p)) < 1e-14
    # batched evaluation
    batch = np.stack([p, p * 1.01])
    assert nm.A(batch).shape == (2, 8, 8)
    assert _rel(nm.A(batch)[1], nm.A(p * 1.01)) < 1e-14


def test_mixed_machine_nonuniform_poles_and_support(tmp_path):
    """Two different bearings (one with unequal pole areas), a passive support, spin."""
    (tmp_path / "m.toml").write_text(textwrap.dedent("""
        kind = "machine"
        [rotor]
        mass = 5.0
        I_xx = 0.06
        I_yy = 0.07
        I_zz = 0.01
        spin = 200.0
        [[bearings]]
        name = "top"
        position = 0.1
        topology = "three_pole"
        [[bearings]]
        name = "low"
        position = -0.12
        topology = "odd"
        [[sensors]]
        name = "s1"
        position = -0.14
        [[sensors]]
        name = "s2"
        position = 0.13
        [[supports]]
        name = "spring"
        position = -0.2
        stiffness = 2000.0
        damping = 4.0
        [topologies.odd]
        inputs = ["u_x", "u_y"]
        magnetic = { gap = 6.0e-4, B_sat = 1.3 }
        coils = [{ name = "x+", bias = 1.5, control = { u_x = 1.0 } },
                 { name = "x-", bias = 1.7, control = { u_x = -1.0 } },
                 { name = "y+", bias = 1.6, control = { u_y = 1.0 } },
                 { name = "y-", bias = 1.6, control = { u_y = -1.0 } }]
        poles = [{ angle = 0.0, area = 5.0e-4, turns = 100, coil = "x+", polarity = 1 },
                 { angle = 95.0, area = 6.0e-4, turns = 110, coil = "y+", polarity = -1 },
                 { angle = 180.0, area = 5.5e-4, turns = 100, coil = "x-", polarity = 1 },
                 { angle = 270.0, area = 6.0e-4, turns = 90, coil = "y-", polarity = -1 }]
        """))
    nm, _, man = _write_package(tmp_path / "m.toml", tmp_path / "pkg")
    machine = load_machine(tmp_path / "m.toml")
    p = np.array(nm.DEFAULTS)
    A_ref, B_ref = _assemble(machine, _figures(machine), [u["name"] for u in man["inputs"]])
    assert _rel(nm.A(p), A_ref) < 1e-12 and _rel(nm.B(p), B_ref) < 1e-12
    names = [q["name"] for q in man["parameters"]]
    assert "low.pole_area_1" in names and "top.gap" in names and "spring.stiffness" in names
    assert man["inputs"][0]["name"] == "top.u_x" and man["inputs"][1]["name"] == "low.u_x"
    # the three-pole bias pulls: a nonzero bias force, and the rhs at rest is not zero
    assert nm.bias_force_top(p)[1] > 100
    Jx, Ju = nm.rhs_jacobian(np.zeros(8), np.zeros(4), 0.0, p)
    assert _rel(Jx, nm.A(p)) < 1e-12 and _rel(Ju, nm.B(p)) < 1e-12


def test_point_mass_from_topology_file(tmp_path):
    from mancal.derive.topology import derive_topology
    from mancal.model.topology import TOPOLOGY_DIR, load_topology

    text = (TOPOLOGY_DIR / "three_pole.toml").read_text() + "\n[rotor]\nmass = 3.0\n"
    (tmp_path / "tp.toml").write_text(text)
    nm, _, man = _write_package(tmp_path / "tp.toml", tmp_path / "pkg")
    assert man["source"]["kind"] == "topology" and man["dof"] == 2
    names = [q["name"] for q in man["parameters"]]
    assert names[:2] == ["rotor.mass", "gap"] and "turns_per_pole" in names and "bias_current" in names
    fig = derive_topology(load_topology("three_pole")).evaluate()
    p = np.array(nm.DEFAULTS)
    A_ref = np.block([[np.zeros((2, 2)), np.eye(2)], [fig.stiffness / 3.0, np.zeros((2, 2))]])
    B_ref = np.vstack([np.zeros((2, 2)), fig.current_gain / 3.0])
    assert _rel(nm.A(p), A_ref) < 1e-12 and _rel(nm.B(p), B_ref) < 1e-12
    assert _rel(nm.inductance_three_pole(p), fig.inductance) < 1e-12


def test_rigid_body_equals_lagrange_derivation():
    """derive/rigid_rotor.py's matrices are those derive/rotor.py derives for the thesis rotor."""
    import sympy as sp

    from mancal.derive.rigid_rotor import axis_map, rigid_body, sensor_map
    from mancal.derive.rotor import rigid_rotor
    from mancal.derive.symbols import P

    ref = rigid_rotor()
    w_r = (1 - P["sigma"]) * P["w"] / P["pole_pairs"]
    body = rigid_body(P["m"], P["I_xx"], P["I_yy"], P["I_zz"], w_r, [(P["g"], P["K_h"], P["C_h"])])
    for mine, theirs in ((body.M, ref.M), (body.G, ref.G), (body.S, ref.S), (body.C, ref.C)):
        assert sp.simplify(mine - theirs) == sp.zeros(4)
    T_c = sp.Matrix.hstack(axis_map(P["a"], 4).T, axis_map(P["b"], 4).T)[:, [0, 2, 1, 3]]
    assert sp.simplify(T_c - ref.T_c) == sp.zeros(4)
    TD, TDi = sensor_map([P["c"], P["d"]], 4)
    assert TD == ref.T_D and sp.simplify(TD * TDi) == sp.eye(4)


# ---------------------------------------------------------------------------------------------
# bad machine files


_GOOD = """
kind = "machine"
[rotor]
mass = 8.0
I_xx = 0.1
I_yy = 0.1
[[bearings]]
name = "a"
position = -0.1
topology = "eight_pole"
[[bearings]]
name = "b"
position = 0.1
topology = "eight_pole"
[[sensors]]
name = "c"
position = -0.12
[[sensors]]
name = "d"
position = 0.12
"""


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("mass = 8.0", "mass = -8.0"), "rotor.mass must be positive"),
    (lambda s: s.replace("mass = 8.0", ""), "missing key rotor.mass"),
    (lambda s: s.replace("I_yy = 0.1", ""), "give both I_xx and I_yy"),
    (lambda s: s.replace("position = 0.1\n", "", 1), "missing key bearings[1].position"),
    (lambda s: s.replace('name = "b"', 'name = "a"'), "bearings[1].name 'a' is used"),
    (lambda s: s.replace('name = "b"', 'name = "b-1"'), "bearings[1].name must be a name"),
    (lambda s: s.replace('topology = "eight_pole"', 'topology = "nine_pole"', 1),
     "bearings[0].topology: unknown topology 'nine_pole'"),
    (lambda s: s.replace('topology = "eight_pole"', 'topology = "sub/missing.toml"', 1),
     "bearings[0].topology: topology file"),
    (lambda s: s.replace('topology = "eight_pole"', 'topology = { inputs = ["u"], magnetic = { gap = 1e-3, '
                         'B_sat = 1.2 }, coils = [{ name = "c", bias = 1.0 }], poles = [{ angle = 0, area = -1.0, '
                         'turns = 10, coil = "c", polarity = 1 }, { angle = 180, area = 1e-3, turns = 10, '
                         'coil = "c", polarity = -1 }] }', 1),
     "bearings[0].topology: poles[0].area must be positive"),
    (lambda s: s + '[[sensors]]\nname = "e"\nposition = 0.2\n', "needs exactly two sensor planes"),
    (lambda s: s.replace("position = 0.12", "position = -0.12"), "sensors[1].position equals"),
    (lambda s: s + "[excitation]\nkind = \"ac\"\n", "excitation.kind must be"),
    (lambda s: s + "[excitation]\nkind = \"magnetizing\"\nw = 100.0\n", "missing key excitation.slip"),
    (lambda s: s + "[[supports]]\nposition = 0.0\nstiffness = -1.0\n", "supports[0].stiffness must not be negative"),
    (lambda s: s.replace("[rotor]", "colour = 1\n[rotor]"), "unknown key(s) colour"),
    (lambda s: s.replace('topology = "eight_pole"\n[[bearings]]',
                         'phases = [{ topology = "eight_pole", waveform = "cos" }]\n[[bearings]]', 1),
     "a waveform needs excitation.kind"),
    (lambda s: s.replace('kind = "machine"', 'kind = "rotor"'), "key 'kind' must be \"machine\""),
])
def test_bad_machine_files_name_the_key(tmp_path, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(edit(_GOOD))
    with pytest.raises(ParameterError) as exc:
        load_machine(path)
    assert message in str(exc.value)
    assert str(exc.value).startswith(str(path))


def test_good_file_loads(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(_GOOD)
    assert load_machine(path).dof == 4


def test_topology_alone_needs_rotor_mass(tmp_path):
    from mancal.model.topology import TOPOLOGY_DIR

    path = tmp_path / "t.toml"
    path.write_text((TOPOLOGY_DIR / "eight_pole.toml").read_text())
    with pytest.raises(ParameterError, match=r"missing table \[rotor\]"):
        load_machine(path)
    with pytest.raises(ParameterError, match="unknown machine 'nonesuch'"):
        load_machine("nonesuch")
    doc = {"kind": "machine", "rotor": {"mass": 1.0},
           "bearings": [{"name": "a", "topology": "three_pole"}, {"name": "b", "topology": "three_pole"}]}
    with pytest.raises(ParameterError, match="point-mass rotor"):
        parse_machine(doc, source="inline")


@pytest.mark.parametrize("extra", ["", "[yoke]\nlength = 0.25\narea = 5.0e-4\nmu_r = 3000\n"])  # 0.97 T yoke
def test_general_networks(tmp_path, extra):
    """Networks that are not a star (leakage between tips, pole bodies, a yoke) use derive_topology's
    nodal fluxes, staged and differentiated in forward mode: force, figures and Jacobians agree."""
    from mancal.derive.topology import derive_topology
    from mancal.model.topology import TOPOLOGY_DIR, load_topology

    text = (TOPOLOGY_DIR / "eight_pole.toml").read_text()
    text = text.replace("B_sat = 1.2       # T", "B_sat = 1.2\nleakage_permeance = 2.0e-8")
    text = text.replace("polarity = 1\n", "polarity = 1\niron = { length = 0.03, area = 8.0e-4, mu_r = 2500 }\n", 1)
    text += extra
    (tmp_path / "t.toml").write_text(text + "\n[rotor]\nmass = 4.0\n")
    (tmp_path / "top.toml").write_text(text)
    nm, _, man = _write_package(tmp_path / "t.toml", tmp_path / "pkg")
    model = derive_topology(load_topology(tmp_path / "top.toml"))
    fig = model.evaluate()
    p = np.array(nm.DEFAULTS)
    assert _rel(nm.stiffness_eight_pole(p), fig.stiffness) < 1e-12
    assert _rel(nm.current_gain_eight_pole(p), fig.current_gain) < 1e-12
    assert _rel(nm.inductance_eight_pole(p), fig.inductance) < 1e-12
    names = [q["name"] for q in man["parameters"]]
    assert "leakage_permeance" in names and "iron_reluctance_0" in names
    assert ("yoke_reluctance" in names) == bool(extra)
    assert _rel(nm.flux_density_eight_pole(p), fig.flux_density) < 1e-12
    assert np.allclose(nm.bias_force_eight_pole(p), fig.bias_force, rtol=1e-12, atol=1e-9)   # N
    info = man["bearings"][0]
    C = np.array([c["control"] for c in info["coils"]])
    bias = np.array([c["bias"] for c in info["coils"]])
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, u = rng.uniform(-2e-4, 2e-4, 2), rng.uniform(-1, 1, 2)
        assert _rel(nm.force_eight_pole(q, bias + C @ u, p), model.force_at(q[0], q[1], u)) < 1e-10
    Jx, Ju = nm.rhs_jacobian(np.zeros(4), np.zeros(2), 0.0, p)
    assert _rel(Jx, nm.A(p)) < 1e-12 and _rel(Ju, nm.B(p)) < 1e-12
    x, u = rng.normal(0, 2e-5, 4), rng.normal(0, 0.3, 2)
    Jx, _ = nm.rhs_jacobian(x, u, 0.0, p)
    Jfd = np.column_stack([(nm.rhs(x + 1e-9 * e, u, 0, p) - nm.rhs(x - 1e-9 * e, u, 0, p)) / 2e-9 for e in np.eye(4)])
    assert _rel(Jx, Jfd) < 1e-6
