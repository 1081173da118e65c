"""A point-mass rotor on one bearing: the shipped ``three_pole_mass`` and ``eight_pole_mass``.

The derived packages are checked against computations that do not share their code path: an
iron-free star network of the topology's poles solved with NumPy here (the pole permeances
``P_k = mu0 A_k / g_k(q)``, the rotor node's potential by flux conservation, the pull
``Phi_k^2 / (2 mu0 A_k)`` towards each pole), central finite differences of the generated
force, python-control's LQR, and SciPy's ``fsolve`` for the inputs that balance a load.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import mancal
from mancal.cli.main import main
from mancal.errors import ParameterError, ParameterWarning
from mancal.model.machine import MACHINE_DIR, load_machine, parse_machine, shipped_machines
from mancal.model.topology import Topology

pytest.importorskip("sympy")

STANDARD_GRAVITY = 9.80665


def _derive(name: str, out: Path) -> Path:
    """``mancal derive --topology NAME --out OUT`` in a child (which fixes the hash seed itself)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONHASHSEED"}
    res = subprocess.run([sys.executable, "-m", "mancal.derive", "--topology", name, "--out", str(out)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)   # the centre is not an equilibrium
        return mancal.load_system(_derive("three_pole_mass", tmp_path_factory.mktemp("three") / "pkg"))


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    return mancal.load_system(_derive("eight_pole_mass", tmp_path_factory.mktemp("eight") / "pkg"))


def _nm_p(system):
    pkg = system.parameters.package
    return pkg.numpy_model, pkg.pack()


def _star_force(top: Topology, q: np.ndarray, currents: np.ndarray, gap: float) -> np.ndarray:
    """Force (N) of the iron-free star network at rotor displacement ``q`` (m) and coil currents (A)."""
    th = np.radians([p.angle for p in top.poles])
    e = np.stack([np.cos(th), np.sin(th)], axis=1)              # unit vectors towards the poles
    area = np.array([p.area for p in top.poles])
    P = top.mu0 * area / (gap - e @ q)                           # the gap closes towards a displaced pole
    coil = {c.name: k for k, c in enumerate(top.coils)}
    F = np.array([p.polarity * p.turns * currents[coil[p.coil]] for p in top.poles])
    phi = P * (F - P @ F / P.sum())                              # the rotor node's potential: sum Phi = 0
    return (phi ** 2 / (2 * top.mu0 * area)) @ e


def _coil_currents(top: Topology, u: np.ndarray) -> np.ndarray:
    """``bias + C u`` of the topology's coils (``u`` in the order of ``top.inputs``)."""
    return np.array([c.bias + np.dot(c.control, u) for c in top.coils])   # control: one factor per input


def _gravity(which: str) -> np.ndarray:
    """The acceleration (m/s^2) of gravity in the machine file: -g along y for the 3-pole, none for the 8-pole."""
    return np.array([0.0, -STANDARD_GRAVITY]) if which == "three" else np.zeros(2)


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --------------------------------------------------------------------------- the machine files

def test_shipped_point_mass_machines_parse():
    assert {"three_pole_mass", "eight_pole_mass"} <= set(shipped_machines())
    for name, topology, mass in (("three_pole_mass", "three_pole", 11.0), ("eight_pole_mass", "eight_pole", 4.0)):
        m = load_machine(name)
        assert m.dof == 2 and m.rotor.mass == mass and m.rotor.I_xx is None
        assert len(m.bearings) == 1 and m.bearings[0].phases[0].topology.name == topology
    sensor = load_machine("three_pole_mass").sensors[0]
    assert sensor.name == "s" and sensor.position == load_machine("three_pole_mass").bearings[0].position


_POINT = {"kind": "machine", "rotor": {"mass": 2.0}, "bearings": [{"name": "a", "topology": "three_pole"}]}


@pytest.mark.parametrize("edit, message", [
    (lambda d: {**d, "bearings": d["bearings"] + [{"name": "b", "topology": "eight_pole"}]},
     "rotor.I_xx and rotor.I_yy are missing: a rotor without transverse inertias is a point-mass rotor, "
     "which carries exactly one bearing, and bearings has 2"),
    (lambda d: {**d, "sensors": [{"name": "s"}, {"name": "t"}]}, "at most one sensor plane, got 2"),
    (lambda d: {**d, "rotor": {"mass": 2.0, "I_zz": 0.1}}, "rotor.I_zz needs a rigid rotor"),
    (lambda d: {**d, "rotor": {"mass": 2.0, "spin": 100.0}}, "rotor.spin needs a rigid rotor"),
    (lambda d: {**d, "rotor": {"mass": 2.0, "I_xx": 0.1}}, "give both I_xx and I_yy"),
    (lambda d: {**d, "rotor": {"mass": 0.0}}, "rotor.mass must be positive"),
    (lambda d: {**d, "rotor": {}}, "missing key rotor.mass"),
    (lambda d: {**d, "sensors": [{"name": "s", "position": "top"}]}, "sensors[0].position"),
    (lambda d: {**d, "rotor": {"mass": 2.0, "I_xx": 0.1, "I_yy": 0.1}}, "missing key bearings[0].position"),
])
def test_bad_point_mass_files_name_the_key(edit, message):
    with pytest.raises(ParameterError) as exc:
        parse_machine(edit(_POINT), source="pm.toml")
    assert str(exc.value).startswith("pm.toml: ") and message in str(exc.value)


def test_point_mass_sensor_defaults_to_the_bearing():
    m = parse_machine({**_POINT, "bearings": [{"name": "a", "position": 0.05, "topology": "three_pole"}],
                       "sensors": [{"name": "s"}]}, source="pm.toml")
    assert m.sensors[0].position == 0.05
    with pytest.raises(ParameterError, match=r"missing key sensors\[0\].position"):   # a rigid rotor's planes
        parse_machine({**_POINT, "rotor": {"mass": 2.0, "I_xx": 0.1, "I_yy": 0.1},
                       "bearings": [{"name": "a", "position": 0.0, "topology": "three_pole"}],
                       "sensors": [{"name": "s"}, {"name": "t", "position": 0.1}]}, source="pm.toml")


# --------------------------------------------------------------------------- the derived plant

@pytest.mark.parametrize("which", ["three", "eight"])
def test_point_mass_A_B_against_the_bearing_figures(which, request):
    """``A = [[0, I], [K/m, 0]]``, ``B = [0; K_i/m]``, with the generated ``stiffness_a`` (df/dq,
    positive = destabilizing) and ``current_gain_a``; those against central differences of the
    NumPy star force. The differences' step 1e-8 m against the 5e-4 m gap leaves a truncation of
    (1e-8/5e-4)^2 ~ 4e-10 and a rounding of 1e-16 x 116 N / 1e-8 m ~ 1e-6 N/m against 2e5 N/m:
    1e-7 relative is well above both."""
    system = request.getfixturevalue(which)
    nm, p = _nm_p(system)
    m = float(p[list(nm.PARAMETERS).index("rotor.mass")])
    K, G = nm.stiffness_a(p), nm.current_gain_a(p)
    A_ref = np.block([[np.zeros((2, 2)), np.eye(2)], [K / m, np.zeros((2, 2))]])
    B_ref = np.vstack([np.zeros((2, 2)), G / m])
    assert _rel(nm.A(p), A_ref) < 1e-13 and _rel(nm.B(p), B_ref) < 1e-13    # at the centre and bias
    if which == "eight":                        # unloaded: the system is the centre's linearisation
        assert _rel(system.A, A_ref) < 1e-13 and _rel(system.B, B_ref) < 1e-13
    assert system.state_names == ("x", "y", "x'", "y'") and system.input_names == ("a.u_x", "a.u_y")
    top = load_machine(f"{'three_pole' if which == 'three' else 'eight_pole'}_mass").bearings[0].phases[0].topology
    gap = float(p[list(nm.PARAMETERS).index("a.gap")])
    h, zero, u0 = 1e-8, np.zeros(2), np.zeros(2)
    K_fd = np.column_stack([(_star_force(top, h * e, _coil_currents(top, u0), gap)
                             - _star_force(top, -h * e, _coil_currents(top, u0), gap)) / (2 * h) for e in np.eye(2)])
    # the force is quadratic in the currents: a central difference is exact but for rounding
    di = 1e-4
    G_fd = np.column_stack([(_star_force(top, zero, _coil_currents(top, di * e), gap)
                             - _star_force(top, zero, _coil_currents(top, -di * e), gap)) / (2 * di)
                            for e in np.eye(2)])
    assert _rel(K, K_fd) < 1e-7 and _rel(G, G_fd) < 1e-7


@pytest.mark.parametrize("which", ["three", "eight"])
def test_point_mass_rhs_is_the_network_force_over_the_mass(which, request):
    """At displaced points and inputs the nonlinear ``rhs`` is ``[v; f(q, bias + C u) / m + g d]``,
    with ``f`` the NumPy star force and ``g d`` the file's gravity (none on the 8-pole): both sum a
    few positive pulls, so they agree to ~1e-15 relative; 1e-12 allows for the gap's cancellation
    ``h - q e`` at q up to 0.4 h."""
    system = request.getfixturevalue(which)
    nm, p = _nm_p(system)
    m = float(p[list(nm.PARAMETERS).index("rotor.mass")])
    gap = float(p[list(nm.PARAMETERS).index("a.gap")])
    top = load_machine(f"{'three_pole' if which == 'three' else 'eight_pole'}_mass").bearings[0].phases[0].topology
    rng = np.random.default_rng(7)
    for _ in range(8):
        q, v, u = rng.uniform(-0.4 * gap / np.sqrt(2), 0.4 * gap / np.sqrt(2), 2), rng.uniform(-0.1, 0.1, 2), \
            rng.uniform(-0.8, 0.8, 2)
        dx = nm.rhs(np.concatenate([q, v]), u, 0.0, p)
        f = _star_force(top, q, _coil_currents(top, u), gap)
        assert _rel(dx[:2], v) < 1e-15 and _rel(dx[2:], f / m + _gravity(which)) < 1e-12
        assert _rel(nm.force_a(q, _coil_currents(top, u), p), f) < 1e-12
    Jx, Ju = nm.rhs_jacobian(np.zeros(4), np.zeros(2), 0.0, p)
    assert _rel(Jx, nm.A(p)) < 1e-13 and _rel(Ju, nm.B(p)) < 1e-13


def test_point_mass_package_regenerates_byte_identically(three, tmp_path):
    first = Path(three.parameters.source)
    second = _derive("three_pole_mass", tmp_path / "again")
    names = sorted(f.name for f in first.iterdir() if f.is_file())
    assert names == ["__init__.py", "casadi_model.py", "manifest.json", "numpy_model.py"]
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


# --------------------------------------------------------------------------- designs and the centre

def test_lqr_on_the_eight_pole_point_mass_is_stabilizing(eight):
    """LQR through the package against python-control's ``lqr`` (``u = F x`` is ``-K x`` there).
    The Riccati solution's condition here is modest (eigenvalues +-681 rad/s, weights I): 1e-8 on
    the gain is far above either solver's rounding and far below any wrong gain."""
    control = pytest.importorskip("control")
    design = mancal.design(eight, "lqr")
    assert design.stabilizing and design.converged
    K, _, _ = control.lqr(eight.A, eight.B, eight.Q, eight.R)
    assert _rel(design.F, -np.asarray(K)) < 1e-8
    assert np.max(np.linalg.eigvals(eight.A + eight.B @ design.F).real) < 0
    nm, p = _nm_p(eight)
    # the symmetric reference: the centre is an equilibrium (the pulls, ~460 N each, cancel to rounding)
    assert np.max(np.abs(nm.bias_force_a(p))) < 1e-9


def test_three_pole_centre_is_not_an_equilibrium(three, tmp_path, capsys):
    """Deriving the machine warns that the bias pulls the centred rotor (the NumPy star network's
    115.8 N upward), and at rest with zero input the rotor accelerates by that force over m less g."""
    with warnings.catch_warnings():
        warnings.simplefilter("always")          # shown even where an earlier derivation warned
        assert main(["derive", "--topology", "three_pole_mass", "--out", str(tmp_path / "pkg")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("warning: ") and len(err.strip().splitlines()) == 1
    top = load_machine("three_pole_mass").bearings[0].phases[0].topology
    f0 = _star_force(top, np.zeros(2), _coil_currents(top, np.zeros(2)), top.gap)
    assert "not an equilibrium" in err and f"{np.hypot(*f0):.4g} N" in err and f"{np.hypot(*f0):.4g}" == "115.8"
    nm, p = _nm_p(three)
    assert _rel(nm.bias_force_a(p), f0) < 1e-12
    dx = nm.rhs(np.zeros(4), np.zeros(2), 0.0, p)
    assert _rel(dx[2:], f0 / 11.0 + _gravity("three")) < 1e-12


# --------------------------------------------------------------------------- the files' comments

def _header(name: str) -> str:
    return " ".join(line.lstrip("# ") for line in (MACHINE_DIR / f"{name}.toml").read_text().splitlines()
                    if line.startswith("#"))


def _balance(nm, p, top, load):
    """The inputs (A) that hold ``load`` (N) with the rotor at the centre, by SciPy's ``fsolve``."""
    from scipy.optimize import fsolve

    u, info, ier, msg = fsolve(lambda u: nm.force_a(np.zeros(2), _coil_currents(top, u), p) + load,
                               np.zeros(2), xtol=1e-13, full_output=True)
    assert ier == 1, msg
    return u


def test_three_pole_mass_header_states_the_computed_figures(three):
    """Every figure the file's comments quote is the computed value to the digits shown."""
    text = _header("three_pole_mass")
    nm, p = _nm_p(three)
    top = load_machine("three_pole_mass").bearings[0].phases[0].topology
    f0 = float(nm.bias_force_a(p)[1])
    m = float(re.search(r"mass = ([\d.]+)", (MACHINE_DIR / "three_pole_mass.toml").read_text()).group(1))
    weight = m * STANDARD_GRAVITY
    assert f"pulls the centred rotor up with {f0:.1f} N" in text
    assert f"m g = {m:g} kg x {STANDARD_GRAVITY} m/s^2 = {weight:.1f} N" in text
    assert f"net {f0 - weight:.1f} N upward ({100 * (f0 - weight) / f0:.1f} % of the bias pull)" in text
    u = _balance(nm, p, top, np.array([0.0, -weight]))   # the weight acts along -y
    i = _coil_currents(top, u)
    B = nm.pole_flux_density_a(np.zeros(2), i, p)
    G, K = nm.current_gain_a(p), nm.stiffness_a(p)
    assert abs(u[0]) < 1e-9
    assert f"u_y = {u[1]:.3f} A (first-order estimate {f0 - weight:.1f} N / {G[1, 1]:.1f} N/A = " \
           f"{(f0 - weight) / G[1, 1]:.3f} A)" in text
    assert f"coil currents {i[0]:.2f}, {i[1]:.2f}, {i[2]:.2f} A, top pole at {abs(B[0]):.2f} T" in text
    u8 = _balance(nm, p, top, np.array([0.0, -8 * STANDARD_GRAVITY]))
    assert f"at 8 kg the net {f0 - 8 * STANDARD_GRAVITY:.0f} N would need u_y = {u8[1]:.2f} A" in text
    assert 12 * STANDARD_GRAVITY > f0 > m * STANDARD_GRAVITY
    assert f"stiffness {K[0, 0] / 1e6:.4f} MN/m on both axes" in text and K[0, 0] == pytest.approx(K[1, 1])
    assert f"current gains {G[0, 0]:.1f} N/A (x) and {G[1, 1]:.1f} N/A (y)" in text
    assert f"+-sqrt(k/m) = +-{np.sqrt(K[0, 0] / m):.1f} rad/s" in text


def test_eight_pole_mass_header_states_the_computed_figures(eight):
    text = _header("eight_pole_mass")
    nm, p = _nm_p(eight)
    top = load_machine("eight_pole_mass").bearings[0].phases[0].topology
    K, G, m = nm.stiffness_a(p), nm.current_gain_a(p), 4.0
    weight = m * STANDARD_GRAVITY
    assert f"m g = {weight:.1f} N would take u_y = {weight / G[1, 1]:.4f} A at first order " \
           f"({weight:.1f} N / {G[1, 1]:.1f} N/A)" in text
    pole = top.poles[0]
    capacity = 2 * np.cos(np.radians(22.5)) * top.B_sat ** 2 * pole.area / (2 * top.mu0)
    assert f"{100 * weight / capacity:.1f} % of the {capacity:.0f} N load capacity along an axis" in text
    assert f"stiffness {K[0, 0] / 1e6:.3f} MN/m per axis, current gain {G[0, 0]:.1f} N/A" in text
    assert f"+-sqrt(k/m) = +-{np.sqrt(K[0, 0] / m):.1f} rad/s" in text
    assert np.max(np.abs(_coil_currents(top, np.zeros(2)) - 2.0)) == 0.0


def test_point_mass_body_is_lagrange_and_the_rigid_rotor_without_tilt():
    """``point_mass`` against Lagrange's equations of ``T = m (x'^2 + y'^2) / 2`` with the
    supports' potential ``k (x^2 + y^2) / 2`` and Rayleigh dissipation ``c (x'^2 + y'^2) / 2``,
    and against the translational rows of the 4-DOF ``rigid_body`` with its supports at the
    centre of gravity (where a force does no work on the tilts)."""
    import sympy as sp

    from mancal.derive.rigid_rotor import point_mass, rigid_body

    t, m, k1, c1, k2, c2, Ixx, Izz, w = sp.symbols("t m k_1 c_1 k_2 c_2 I_xx I_zz w", positive=True)
    q = [sp.Function("x")(t), sp.Function("y")(t)]
    qd = [sp.diff(v, t) for v in q]
    T = m * sum(v ** 2 for v in qd) / 2
    V = (k1 + k2) * sum(v ** 2 for v in q) / 2
    D = (c1 + c2) * sum(v ** 2 for v in qd) / 2
    eom = [sp.expand(sp.diff(sp.diff(T - V, qd[j]), t) - sp.diff(T - V, q[j]) + sp.diff(D, qd[j])) for j in range(2)]
    coef = lambda e, s: sp.Matrix(2, 2, lambda r, cc: e[r].coeff(s[cc]))  # noqa: E731
    acc = [sp.diff(v, t, 2) for v in q]
    body = point_mass(m, [(sp.Symbol("l_1"), k1, c1), (sp.Symbol("l_2"), k2, c2)])
    assert body.M == coef(eom, acc) and body.C == coef(eom, qd) and body.S == coef(eom, q)
    assert body.G == sp.zeros(2) and body.dof == 2
    rigid = rigid_body(m, Ixx, Ixx, Izz, w, [(0, k1, c1), (0, k2, c2)])
    tr = [0, 2]                                                     # x, y of z = [x, beta, y, -alpha]
    for mine, theirs in ((body.M, rigid.M), (body.S, rigid.S), (body.C, rigid.C), (body.G, rigid.G)):
        assert mine == theirs.extract(tr, tr)


# --------------------------------------------------------------------------- end to end, with gravity

def _star_balance(top: Topology, load: np.ndarray) -> np.ndarray:
    """The inputs (A) where the NumPy star force holds ``load`` (N) at the centre, by ``fsolve``."""
    from scipy.optimize import fsolve

    u, info, ier, msg = fsolve(lambda u: _star_force(top, np.zeros(2), _coil_currents(top, u), top.gap) + load,
                               np.zeros(2), xtol=1e-13, full_output=True)
    assert ier == 1, msg
    return u


def test_three_pole_mass_has_an_operating_point_where_its_force_holds_the_weight(three):
    """The loaded plant's operating input against ``fsolve`` on the generated force and on the NumPy
    star force. The balance's Jacobian is the current gain (19-58 N/A) and the residual floor
    ~1e-13 N, so both solves fix ``u`` to ~1e-14 A; 1e-10 A is far above that and far below
    the 0.419 A found. The loaded A, B are the star network's derivatives there over m (central
    differences, the steps and tolerance of the centre's check)."""
    plant = three.plant
    nm, p = _nm_p(three)
    top = load_machine("three_pole_mass").bearings[0].phases[0].topology
    weight = np.array([0.0, -11.0 * STANDARD_GRAVITY])
    u_gen, u_star = _balance(nm, p, top, weight), _star_balance(top, weight)
    assert np.allclose(plant.operating_state, 0.0) and plant.point.converged
    assert np.max(np.abs(plant.operating_input - u_gen)) < 1e-10
    assert np.max(np.abs(plant.operating_input - u_star)) < 1e-10
    assert -0.5 < plant.operating_input[1] < -0.35 and abs(plant.operating_input[0]) < 1e-10
    i_op, h, di = _coil_currents(top, u_star), 1e-8, 1e-4
    K_op = np.column_stack([(_star_force(top, h * e, i_op, top.gap) - _star_force(top, -h * e, i_op, top.gap))
                            / (2 * h) for e in np.eye(2)])
    G_op = np.column_stack([(_star_force(top, np.zeros(2), _coil_currents(top, u_star + di * e), top.gap)
                             - _star_force(top, np.zeros(2), _coil_currents(top, u_star - di * e), top.gap))
                            / (2 * di) for e in np.eye(2)])
    assert _rel(three.A[2:, :2], K_op / 11.0) < 1e-7 and _rel(three.B[2:], G_op / 11.0) < 1e-7
    assert np.max(np.abs(three.A[:2] - np.hstack([np.zeros((2, 2)), np.eye(2)]))) == 0.0
    # holding the weight lowers the stiffness from the centre's at bias (the top pole's flux drops)
    assert K_op[1, 1] < nm.stiffness_a(p)[1, 1]


def test_lqr_on_the_loaded_three_pole_mass_is_stabilizing_and_holds_the_rotor(three):
    """LQR on the loaded plant against python-control (the tolerance of the 8-pole check), and
    the nonlinear loop about the operating point: from 50 um off it settles (closed-loop poles
    near -140 rad/s: e^-14 after 0.1 s) without touching a limit."""
    control = pytest.importorskip("control")
    design = mancal.design(three, "lqr")
    assert design.stabilizing and design.converged
    K, _, _ = control.lqr(three.A, three.B, three.Q, three.R)
    assert _rel(design.F, -np.asarray(K)) < 1e-8
    assert np.max(np.linalg.eigvals(three.A + three.B @ design.F).real) < 0
    x0 = np.array([5e-5, -5e-5, 0.0, 0.0])
    sim = mancal.simulate(three, design.F, x0=x0, t_end=0.1, model="nonlinear")
    assert not sim.events and np.max(np.abs(sim.x[-1, :2])) < 1e-3 * np.max(np.abs(x0))


def test_three_pole_mass_region_of_attraction_is_positive_with_gravity(three, tmp_path):
    """About the loaded operating point the region of attraction has a positive radius in every
    direction, below the gap; the same machine without its [gravity] table (linearised at the
    centre, which is no equilibrium) recovers from no displacement at all."""
    V = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    names = ["+x", "-x", "+y", "-y"]
    design = mancal.design(three, "lqr")
    roa = mancal.region_of_attraction(three, design.F, V, names=names, iterations=6)
    assert np.all(roa.radius > 0) and np.all(roa.radius < three.plant.gap)
    text = (MACHINE_DIR / "three_pole_mass.toml").read_text()
    path = tmp_path / "no_gravity.toml"
    path.write_text(text[:text.index("[gravity]")])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        bare = mancal.load_system(_derive(str(path), tmp_path / "pkg"))
    assert type(bare.plant).__name__ == "PackagePlant"
    bare_roa = mancal.region_of_attraction(bare, mancal.design(bare, "lqr").F, V, names=names, iterations=6)
    assert np.all(bare_roa.radius == 0)


def test_three_pole_mass_runs_through_the_commands(three, capsys):
    """``mancal model`` and ``mancal analyze attraction`` on the derived folder: the loaded
    linearisation is what the command prints, and its region of attraction is positive."""
    import json

    folder = three.parameters.source
    assert main(["model", "--system", folder, "--json"]) == 0
    model = json.loads(capsys.readouterr().out)
    assert _rel(np.array(model["A"]), three.A) < 1e-12 and _rel(np.array(model["B"]), three.B) < 1e-12
    assert main(["analyze", "attraction", "--system", folder, "--law", "lqr", "--json"]) == 0
    roa = json.loads(capsys.readouterr().out)
    assert roa["system"] == "three_pole_mass" and 0 < roa["min_radius_m"] < three.plant.gap
    assert min(roa["radii_m"].values()) == roa["min_radius_m"]
