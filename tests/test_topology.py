"""Topology files (mancal.model.topology) and their first-principles models (mancal.derive.topology).

The derived linearisations are checked against an independent NumPy solve of the same reluctance
network written here (no SymPy): nodal analysis for the rotor potential, the co-energy, central
finite differences of the co-energy for the force and of the force for the stiffness and the
current gain.
"""
from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
import sympy as sp

import mancal
import mancal.derive.topology as mdt
from mancal.derive.dag import compile_numpy
from mancal.derive.topology import derive_topology, parameter_figure, parameter_values
from mancal.errors import ArgumentError, ParameterError
from mancal.model.topology import IronPath, Topology, load_topology, parse_topology, shipped_topologies

MU0 = 4e-7 * math.pi


@cache
def _model(name: str, uniform: bool = False, simplify: bool = False):
    # Derived once per test session: the 8-pole network takes a few seconds.
    return derive_topology(load_topology(name), uniform=uniform, simplify=simplify)


# --------------------------------------------------------------------------------------------
# The loader
# --------------------------------------------------------------------------------------------

GOOD = """\
kind = "topology"
inputs = ["u_x"]

[magnetic]
gap = 5.0e-4
B_sat = 1.2

[[coils]]
name = "a"
bias = 2.0
control = { u_x = 1.0 }

[[coils]]
name = "b"
bias = 2.0
control = { u_x = -1.0 }

[[poles]]
angle = 0.0
area = 8.0e-4
turns = 100
coil = "a"
polarity = 1

[[poles]]
angle = 180.0
area = 8.0e-4
turns = 100
coil = "b"
polarity = -1
"""

# (what to replace in GOOD, by what, a fragment the message must contain)
BAD = [
    ('kind = "topology"', 'kind = "motor-bearing"', "'kind'"),
    ("gap = 5.0e-4\n", "", "magnetic.gap"),
    ("gap = 5.0e-4", "gap = -5.0e-4", "magnetic.gap must be positive"),
    ("B_sat = 1.2", 'B_sat = "high"', "magnetic.B_sat must be a number"),
    ("B_sat = 1.2", "B_sat = 1.2\nleakage_factor = 0.5", "magnetic.leakage_factor"),
    ("B_sat = 1.2", "B_sat = 1.2\ncolour = 1", "magnetic.colour"),
    ('inputs = ["u_x"]', 'inputs = ["u x"]', "inputs[0]"),
    ('inputs = ["u_x"]', 'inputs = ["u_x", "u_x"]', "inputs has a repeated name"),
    ('name = "b"', 'name = "a"', "coils[1].name"),
    ("control = { u_x = 1.0 }", "control = { u_z = 1.0 }", "coils[0].control.u_z"),
    ("control = { u_x = -1.0 }", 'control = { u_x = "one" }', "coils[1].control.u_x"),
    ('coil = "b"', 'coil = "a"', "coils[1] ('b') drives no pole"),
    ('coil = "b"', 'coil = "c"', "poles[1].coil 'c' is not a coil"),
    ("angle = 180.0", "angle = 360.0", "poles[1].angle 360.0 coincides with poles[0].angle"),
    ("polarity = -1", "polarity = 2", "poles[1].polarity must be 1 or -1"),
    ("polarity = -1", "polarity = true", "poles[1].polarity must be 1 or -1"),
    ("turns = 100\ncoil = \"a\"", "turns = 0\ncoil = \"a\"", "poles[0].turns must be positive"),
    ("area = 8.0e-4\nturns = 100\ncoil = \"b\"", "turns = 100\ncoil = \"b\"", "missing key poles[1].area"),
    ("polarity = 1\n", "polarity = 1\niron = { length = 0.03, area = 8e-4 }\n", "poles[0].iron.mu_r"),
    ("polarity = 1\n", "polarity = 1\nshape = 'round'\n", "poles[0].shape"),
    ("[[poles]]\nangle = 180.0", "[[pols]]\nangle = 180.0", "unknown key(s) pols"),
    ("[magnetic]", "[magnetic\n", "not valid TOML"),
    ("B_sat = 1.2", "B_sat = 1.2\nleakage_permeance = -1e-8", "magnetic.leakage_permeance must be positive"),
    ("B_sat = 1.2", "B_sat = 1.2\nleakage_permeance = 'some'", "magnetic.leakage_permeance must be a number"),
    ('inputs = ["u_x"]', 'inputs = ["u_x"]\nyoke = { length = 0.3, area = 6e-4 }', "missing key yoke.mu_r"),
    ('inputs = ["u_x"]', 'inputs = ["u_x"]\nyoke = { length = 0.3, area = 6e-4, mu_r = 0.5 }',
     "yoke.mu_r must be at least 1"),
    ('inputs = ["u_x"]', 'inputs = ["u_x"]\nyoke = { length = 0.3, area = 6e-4, mu_r = 900, depth = 1 }',
     "yoke.depth"),
    ('inputs = ["u_x"]', 'inputs = ["u_x"]\nyoke = 3', "yoke must be a table"),
]


@pytest.mark.parametrize("old, new, fragment", BAD, ids=[b[2][:40] for b in BAD])
def test_loader_rejects_bad_files(tmp_path, old, new, fragment):
    assert old in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ParameterError) as info:
        load_topology(path)
    message = str(info.value)
    assert str(path) in message, message      # names the file
    assert fragment in message, message       # and the key


def test_loader_rejects_a_single_pole_and_missing_files(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text("[[poles]]".join(GOOD.split("[[poles]]")[:2]))     # the first pole only
    with pytest.raises(ParameterError, match="at least two"):
        load_topology(path)
    with pytest.raises(ParameterError, match="does not exist"):
        load_topology(tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="unknown topology"):
        load_topology("no_such_topology")


def test_loader_reads_the_good_file_and_the_shipped_ones(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    t = load_topology(path)
    assert isinstance(t, Topology) and t.name == "good" and t.inputs == ("u_x",)
    assert [c.control for c in t.coils] == [(1.0,), (-1.0,)]
    assert t.mu0 == MU0 and t.leakage_factor == 1.0 and t.yoke is None
    assert shipped_topologies() == ["eight_pole", "eight_pole_iron", "thesis_phase_a", "three_pole"]
    eight = load_topology("eight_pole")
    assert sorted((p.angle % 360) for p in eight.poles) == [22.5 + 45 * k for k in range(8)]
    # N S S N N S S N counter-clockwise from the pole at -22.5 degrees.
    assert [p.polarity for p in eight.poles] == [1, -1, -1, 1, 1, -1, -1, 1]
    with pytest.raises(dataclasses.FrozenInstanceError):
        eight.gap = 1.0  # type: ignore[misc]


# --------------------------------------------------------------------------------------------
# An independent solve of the network (NumPy only)
# --------------------------------------------------------------------------------------------
# Modified nodal analysis (MNA), written from the physics and not from mancal.derive.topology:
# every pole has an explicit tip node and (with a pole body) a node between its coil and its
# body; its coil is an ideal MMF source whose flux is an unknown of the linear system (so a pole
# without a body, whose tip sits at its root's potential plus the MMF, needs no special case);
# the reference is the root of pole 0 with a yoke (the derivation uses the first pole in angle
# order) and the whole stator without one.

def _geometry(t: Topology):
    theta = np.radians([p.angle for p in t.poles])
    pol = np.array([p.polarity for p in t.poles], dtype=float)
    coil = np.array([t.coil_index(p.coil) for p in t.poles])
    C = np.array([c.control for c in t.coils], dtype=float).reshape(len(t.coils), len(t.inputs))
    return theta, pol, coil, C


def _neighbour_pairs(t: Topology):
    """(k, l, spacing in degrees) for each pair of angular neighbours, l following k."""
    ang = np.array([p.angle for p in t.poles]) % 360.0
    order = np.argsort(ang, kind="stable")
    out = []
    for j, k in enumerate(order):
        l = order[(j + 1) % len(order)]
        d = (ang[l] - ang[k]) % 360.0
        out.append((int(k), int(l), d if d > 0 else 360.0))
    return out


def _network(t: Topology, v: dict[str, float], xx: float, yy: float, currents: np.ndarray):
    """Gap fluxes (Wb), co-energy (J), coil-source fluxes (Wb) and iron fluxes {label: Wb}."""
    theta, pol, coil, _ = _geometry(t)
    n = len(t.poles)
    A = np.array([v[f"A_{k}"] for k in range(n)])
    N = np.array([v[f"N_{k}"] for k in range(n)])
    F = pol * N * currents[coil]
    names = ["rotor"] + [f"tip{k}" for k in range(n)]
    names += [f"mid{k}" for k in range(n) if t.poles[k].iron is not None]
    if t.yoke is not None:
        names += [f"root{k}" for k in range(1, n)]
    idx = {nm: i for i, nm in enumerate(names)}
    root = lambda k: idx.get(f"root{k}")                      # noqa: E731  (None: the reference)
    elements = []                                            # (a, b, permeance, label)
    gap = v["h"] - xx * np.cos(theta) - yy * np.sin(theta)
    for k in range(n):
        elements.append((idx[f"tip{k}"], idx["rotor"], v["mu0"] * v["k_fringe"] * A[k] / gap[k], f"gap{k}"))
        if t.poles[k].iron is not None:
            elements.append((idx[f"mid{k}"], idx[f"tip{k}"], 1.0 / v[f"R_fe_{k}"], f"poles[{k}].iron"))
    for k, l, d in _neighbour_pairs(t):
        if t.yoke is not None:
            elements.append((root(k), root(l), 360.0 / (v["R_yoke"] * d), f"yoke(poles[{k}]-poles[{l}])"))
        if t.leakage_permeance is not None:
            elements.append((idx[f"tip{k}"], idx[f"tip{l}"], v["P_leak"], "leak"))
    nv = len(names)
    # Unknowns: the node potentials (A) and the source fluxes over P0 = mu0 A/h (A), so that
    # every entry is of order one (raw permeances of 1e-6 H next to the unit entries of the
    # sources would cost digits that the second finite differences need).
    P0 = v["mu0"] * np.mean(A) / v["h"]
    M = np.zeros((nv + n, nv + n))
    rhs = np.zeros(nv + n)
    for a, b, P, _ in elements:
        for i, si in ((a, 1), (b, -1)):
            for j, sj in ((a, 1), (b, -1)):
                if i is not None and j is not None:
                    M[i, j] += si * sj * P / P0
    for k in range(n):
        # Source k drives flux s out of its high end (the mid or tip node) and into its root:
        # V_high - V_root = F_k.
        high = idx[f"mid{k}"] if t.poles[k].iron is not None else idx[f"tip{k}"]
        r = nv + k
        M[high, r] -= 1.0
        M[r, high] = 1.0
        if root(k) is not None:
            M[root(k), r] += 1.0
            M[r, root(k)] = -1.0
        rhs[r] = F[k]
    sol = np.linalg.solve(M, rhs)
    Vn, src = sol[:nv], sol[nv:] * P0
    pot = lambda i: 0.0 if i is None else Vn[i]             # noqa: E731
    flows = {lbl: P * (pot(a) - pot(b)) for a, b, P, lbl in elements}
    phi = np.array([flows[f"gap{k}"] for k in range(n)])
    iron = {lbl: f for lbl, f in flows.items() if lbl.startswith(("poles", "yoke"))}
    for k in range(n):
        if t.poles[k].iron is not None:
            iron[f"poles[{k}].iron"] = src[k]     # the body carries the source's whole flux
    return phi, 0.5 * np.sum(F * src), src, iron


def _derivative(fun, d):
    """Five-point central difference ``(-f(2d) + 8 f(d) - 8 f(-d) + f(-2d)) / (12 d)`` at 0:
    error O(d^4), so a step of 3e-3 of the gap keeps both truncation and the roundoff of the
    linear solves (amplified twice by the nested differences) near 1e-9."""
    return (-fun(2 * d) + 8 * fun(d) - 8 * fun(-d) + fun(-2 * d)) / (12 * d)


def _fd_force(t: Topology, v: dict[str, float], xx: float, yy: float, i: np.ndarray) -> np.ndarray:
    """The force as finite differences of the co-energy at constant currents."""
    d = 3e-3 * v["h"]
    W = lambda a, b: _network(t, v, a, b, i)[1]      # noqa: E731
    return np.array([_derivative(lambda e: W(xx + e, yy), d), _derivative(lambda e: W(xx, yy + e), d)])


def _numeric_figures(t: Topology, v: dict[str, float]):
    """Stiffness, current gain, bias force, inductance and flux density by finite differences."""
    _, pol, coil, C = _geometry(t)
    bias = np.array([v[f"I_bias_{c}"] for c in range(len(t.coils))])
    d = 3e-3 * v["h"]

    def force(xx, yy, u):
        return _fd_force(t, v, xx, yy, bias + C @ u)

    m = len(t.inputs)
    u0 = np.zeros(m)
    K = np.column_stack([_derivative(lambda e: force(e, 0.0, u0), d),
                         _derivative(lambda e: force(0.0, e, u0), d)])
    # The force is quadratic in the currents: a central difference is exact (any step).
    du = 0.1 * max(1.0, float(np.max(np.abs(bias))))
    G = np.column_stack([(force(0, 0, du * e) - force(0, 0, -du * e)) / (2 * du) for e in np.eye(m)]) \
        if m else np.zeros((2, 0))
    nc = len(t.coils)

    def linkage(i):
        src = _network(t, v, 0.0, 0.0, i)[2]
        N = np.array([v[f"N_{k}"] for k in range(len(t.poles))])
        return v["k_leak"] * np.array([np.sum((pol * N * src)[coil == c]) for c in range(nc)])

    L = np.column_stack([(linkage(bias + e) - linkage(bias - e)) / 2 for e in np.eye(nc)])
    phi = _network(t, v, 0.0, 0.0, bias)[0]
    B = phi / np.array([v[f"A_{k}"] for k in range(len(t.poles))])
    return K, G, force(0.0, 0.0, u0), L, B


def _random_values(t: Topology, rng: np.random.Generator) -> dict[str, float]:
    v = parameter_values(t)
    v["h"] = rng.uniform(3e-4, 1e-3)
    v["k_fringe"] = rng.uniform(1.0, 1.3)
    v["k_leak"] = rng.uniform(1.0, 1.2)
    for k in range(len(t.poles)):
        v[f"A_{k}"] = rng.uniform(3e-4, 1.2e-3)
        v[f"N_{k}"] = float(rng.integers(60, 200))
        if f"R_fe_{k}" in v:
            v[f"R_fe_{k}"] = rng.uniform(0.02, 0.3) * v["h"] / (MU0 * v[f"A_{k}"])
    gap_R = v["h"] / (MU0 * np.mean([v[f"A_{k}"] for k in range(len(t.poles))]))
    if "R_yoke" in v:
        v["R_yoke"] = rng.uniform(0.1, 3.0) * gap_R          # the whole ring: 0.1 to 3 gaps
    if "P_leak" in v:
        v["P_leak"] = rng.uniform(0.02, 0.3) / gap_R
    for c in range(len(t.coils)):
        v[f"I_bias_{c}"] = rng.uniform(0.5, 3.0)
    return v


def _assert_figures_match(model, v):
    fig = model.evaluate(v)
    # The centre force's quadratic form (virtual work) gives the co-energy's bias force.
    Hx, Hy = model._fn("force_hessian")(*[v[p.name] for p in model.parameters])
    b = np.array([v[f"I_bias_{c}"] for c in range(len(model.topology.coils))])
    np.testing.assert_allclose([0.5 * b @ Hr @ b for Hr in (Hx, Hy)], fig.bias_force, rtol=0,
                               atol=1e-9 * max(1.0, float(np.max(np.abs(fig.stiffness))) * v["h"]))
    K, G, f0, L, B = _numeric_figures(model.topology, v)
    scale_K = np.max(np.abs(K))
    np.testing.assert_allclose(fig.stiffness, K, rtol=0, atol=1e-6 * scale_K)
    np.testing.assert_allclose(fig.current_gain, G, rtol=0, atol=1e-6 * np.max(np.abs(G)))
    np.testing.assert_allclose(fig.bias_force, f0, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(f0))))
    np.testing.assert_allclose(fig.inductance, L, rtol=1e-10, atol=1e-12 * np.max(np.abs(L)))
    np.testing.assert_allclose(fig.flux_density, B, rtol=1e-10, atol=1e-14)
    t = model.topology
    # Iron flux densities at bias (pole bodies, yoke segments).
    if model.iron_labels:
        iron = _network(t, v, 0.0, 0.0, b)[3]
        area = {lbl: (t.yoke.area if lbl.startswith("yoke") else t.poles[int(lbl[6:lbl.index("]")])].iron.area)
                for lbl in iron}
        got = dict(zip(model.iron_labels, model._fn("iron_flux_density")(*[v[p.name] for p in model.parameters])))
        assert set(got) == set(iron)
        np.testing.assert_allclose([got[k] for k in iron], [iron[k] / area[k] for k in iron],
                                   rtol=1e-9, atol=1e-12)
    # The nonlinear force (exact derivative of the co-energy) off centre, with inputs.
    q = 0.1 * v["h"] * np.array([0.7, -0.4])
    u = 0.3 * np.ones(len(model.inputs))
    _, _, _, C = _geometry(t)
    f_num = _fd_force(t, v, q[0], q[1], b + C @ u)
    np.testing.assert_allclose(model.force_at(q[0], q[1], u, v), f_num, rtol=0,
                               atol=1e-7 * np.max(np.abs(f_num)))


def _variant(name: str, yoke=None, leakage=None, iron=None, angles=None) -> Topology:
    """A shipped topology with a yoke, leakage permeance, pole bodies or pole angles changed."""
    t = load_topology(name)
    poles = t.poles
    if iron is not None:
        poles = tuple(dataclasses.replace(p, iron=iron) for p in poles)
    if angles is not None:
        poles = tuple(dataclasses.replace(p, angle=a) for p, a in zip(poles, angles))
    return dataclasses.replace(t, poles=poles, yoke=yoke, leakage_permeance=leakage,
                               source=f"{name}-variant")


YOKE = IronPath(length=0.5, area=8e-4, mu_r=4000.0)
BODY = IronPath(length=0.03, area=8e-4, mu_r=4000.0)
VARIANTS = {
    "eight_pole+yoke": lambda: _variant("eight_pole", yoke=YOKE),
    "eight_pole+leakage": lambda: _variant("eight_pole", leakage=4e-8),
    "eight_pole+bodies+leakage": lambda: _variant("eight_pole", leakage=4e-8, iron=BODY),
    "three_pole+yoke+bodies+leakage, uneven": lambda: _variant(
        "three_pole", yoke=YOKE, leakage=4e-8, iron=BODY, angles=(80.0, 215.0, 330.0)),
}


@pytest.mark.parametrize("name", ["eight_pole", "three_pole", "thesis_phase_a", "eight_pole_iron"])
def test_linearisation_matches_an_independent_network_solve(name):
    model = _model(name)
    rng = np.random.default_rng(20261215)
    _assert_figures_match(model, parameter_values(model.topology))   # the shipped values
    for _ in range(3):
        # Random valid parameters: no symmetry left, the rotor potential is no longer zero.
        _assert_figures_match(model, _random_values(model.topology, rng))


@pytest.mark.parametrize("name", list(VARIANTS))
def test_yoke_and_leakage_networks_match_an_independent_network_solve(name):
    model = derive_topology(VARIANTS[name]())
    rng = np.random.default_rng(len(name))
    _assert_figures_match(model, parameter_values(model.topology))
    for _ in range(2):
        _assert_figures_match(model, _random_values(model.topology, rng))


def test_pole_iron_in_series_with_the_gap():
    doc = {
        "kind": "topology", "inputs": ["u"],
        "magnetic": {"gap": 6e-4, "B_sat": 1.5},
        "coils": [{"name": f"c{k}", "bias": 1.0 + 0.5 * k, "control": {"u": [1.0, -0.5, -0.5][k]}}
                  for k in range(3)],
        "poles": [{"angle": a, "area": 5e-4, "turns": 90, "coil": f"c{k}", "polarity": 1,
                   "iron": {"length": 0.04, "area": 5e-4, "mu_r": 800}}
                  for k, a in enumerate([90.0, 200.0, 345.0])],   # uneven angles
    }
    model = derive_topology(parse_topology(doc, source="inline"))
    v = parameter_values(model.topology)
    assert v["R_fe_0"] == pytest.approx(0.04 / (MU0 * 800 * 5e-4))
    _assert_figures_match(model, v)
    _assert_figures_match(model, _random_values(model.topology, np.random.default_rng(7)))


def test_flux_gradients_are_the_derivatives_of_the_fluxes():
    """The position and current gradients (from the linearised nodal equations) against finite
    differences of the independent solve, off centre, with a yoke, bodies and leakage."""
    model = derive_topology(VARIANTS["three_pole+yoke+bodies+leakage, uneven"]())
    t = model.topology
    v = _random_values(t, np.random.default_rng(3))
    vec = [v[p.name] for p in model.parameters]
    q, i = 0.08 * v["h"] * np.array([-0.5, 0.9]), np.array([1.7, 0.4, 2.2])
    args = (mdt.x, mdt.y, *model.currents, *model.parameters)
    dq_fn = compile_numpy(args, list(model.flux_position_gradient))
    di_fn = compile_numpy(args, list(model.flux_current_gradient))
    flux_fn = compile_numpy(args, list(model.fluxes))
    e = 1e-6 * v["h"]
    num_dq = np.column_stack([(_network(t, v, *(q + e * d), i)[0] - _network(t, v, *(q - e * d), i)[0]) / (2 * e)
                              for d in np.eye(2)])
    np.testing.assert_allclose(np.array(dq_fn(*q, *i, *vec)).reshape(3, 2), num_dq, rtol=1e-6,
                               atol=1e-8 * np.max(np.abs(num_dq)))
    Jn = np.column_stack([_network(t, v, *q, ei)[0] for ei in np.eye(3)])   # linear in i
    np.testing.assert_allclose(np.array(di_fn(*q, *i, *vec), dtype=float).reshape(3, 3), Jn, rtol=1e-10)
    np.testing.assert_allclose(flux_fn(*q, *i, *vec), _network(t, v, *q, i)[0], rtol=1e-10)


def test_evaluate_rejects_unknown_parameters_and_uniform_needs_identical_poles():
    with pytest.raises(ArgumentError, match="A_99"):
        _model("three_pole").evaluate({"A_99": 1.0})
    t = load_topology("three_pole")
    t2 = parse_topology({"kind": "topology", "magnetic": {"gap": 1e-3, "B_sat": 1.2},
                         "coils": [{"name": "c", "bias": 1.0}],
                         "poles": [{"angle": 0, "area": 1e-3, "turns": 50, "coil": "c", "polarity": 1},
                                   {"angle": 180, "area": 2e-3, "turns": 50, "coil": "c", "polarity": -1}]},
                        source="inline")
    with pytest.raises(ArgumentError, match="A"):
        derive_topology(t2, uniform=True)
    assert parameter_values(t, uniform=True)["A"] == 6e-4


# --------------------------------------------------------------------------------------------
# Closed forms of the 8-pole bearing and ROSS's coefficients
# --------------------------------------------------------------------------------------------

def test_eight_pole_closed_forms_and_ross_pole_angle_factor():
    r"""The 8-pole linearisation against its closed forms (iron neglected, no leakage, no fringing).

    Derivation by hand. Each horseshoe has two poles at ``+-alpha`` (22.5 deg) from its axis,
    ``N`` turns per pole (a horseshoe coil of ``N_c = 2N`` turns), face area ``A``, current
    ``i``. At the centre the rotor potential ``V`` is zero and its first variation in ``x, y, u``
    vanishes too (the ``s_k cos(theta_k)`` and ``s_k sin(theta_k)`` sums cancel over the
    bearing), so to first order every pole flux is ``mu0 A N i / g_k`` and every pole pulls
    ``mu0 A N^2 i^2 / (2 g_k^2)`` along its axis. The x pair (currents ``i0 +- u``):

    - current gain ``k_i = 4 mu0 A N^2 i0 cos(alpha) / h^2 = mu0 A N_c^2 i0 cos(alpha) / h^2``;
    - its own x stiffness ``4 mu0 A N^2 i0^2 cos^2(alpha) / h^3`` (the gap of a pole at angle
      ``alpha`` shortens by ``x cos(alpha)`` and its pull has the component ``cos(alpha)``);
    - the y pair adds ``4 mu0 A N^2 i0^2 sin^2(alpha) / h^3`` to the x stiffness, so the
      bearing's (all four horseshoes biased) is ``4 mu0 A N^2 i0^2 / h^3 = mu0 A N_c^2 i0^2 / h^3``,
      with no pole-angle factor at all.

    ROSS's ``MagneticBearingElement`` (after Schweitzer & Maslen p. 343) has
    ``k_i = mu0 nw^2 ag i0 cos(alpha)/g0^2`` and ``k_s = -mu0 nw^2 ag i0^2 cos(alpha)/g0^3`` per
    axis (``nw`` turns per coil, ``ag`` pole area). With ``nw = N_c`` (the horseshoe's coil)
    ROSS's ``k_i`` is exact; its ``k_s`` carries ``cos(alpha)`` where the bearing's stiffness has
    1 (ROSS low by 7.6 %), and the x pair alone has ``cos^2(alpha)`` (ROSS high by 8.2 %). With
    ``nw`` read as turns per pole both of ROSS's coefficients would be 4 times too small.
    """
    model = _model("eight_pole", uniform=True, simplify=True)
    A, N, I, h, mu0, kf = sp.symbols("A N I_bias h mu0 k_fringe", positive=True)
    subs = {s: sp.Symbol(s.name, positive=True) for s in model.parameters}
    K = model.stiffness.subs(subs)
    G = model.current_gain.subs(subs)
    alpha = sp.pi / 8
    Aeff = kf * A
    assert sp.simplify(K - sp.eye(2) * 4 * mu0 * Aeff * N**2 * I**2 / h**3) == sp.zeros(2, 2)
    assert sp.simplify(G - sp.eye(2) * 4 * mu0 * Aeff * N**2 * I * sp.cos(alpha) / h**2) == sp.zeros(2, 2)

    # The x pair alone (the y horseshoes removed): cos^2(alpha) in its own axis.
    t = load_topology("eight_pole")
    pair = parse_topology({
        "kind": "topology", "inputs": ["u_x"], "magnetic": {"gap": t.gap, "B_sat": t.B_sat},
        "coils": [{"name": "x+", "bias": 2.0, "control": {"u_x": 1.0}},
                  {"name": "x-", "bias": 2.0, "control": {"u_x": -1.0}}],
        "poles": [{"angle": p.angle, "area": p.area, "turns": p.turns, "coil": p.coil,
                   "polarity": p.polarity} for p in t.poles if p.coil in ("x+", "x-")]},
        source="x-pair")
    pm = derive_topology(pair, uniform=True, simplify=True)
    Kp = pm.stiffness.subs({s: sp.Symbol(s.name, positive=True) for s in pm.parameters})
    assert sp.simplify(Kp[0, 0] - 4 * mu0 * Aeff * N**2 * I**2 * sp.cos(alpha)**2 / h**3) == 0
    assert sp.simplify(Kp[1, 1] - 4 * mu0 * Aeff * N**2 * I**2 * sp.sin(alpha)**2 / h**3) == 0

    # Numbers at the shipped 8-pole values, against ROSS's formulas with nw = 2 N.
    fig = _model("eight_pole").evaluate()
    pole = t.poles[0]
    nw, ag, i0, g0, a = 2 * pole.turns, pole.area, t.coils[0].bias, t.gap, math.pi / 8
    ross_ks = -MU0 * nw**2 * ag * i0**2 * math.cos(a) / g0**3
    ross_ki = MU0 * nw**2 * ag * i0 * math.cos(a) / g0**2
    assert fig.current_gain[0, 0] == pytest.approx(ross_ki, rel=1e-12)       # k_i agrees
    assert fig.stiffness[0, 0] == pytest.approx(-ross_ks / math.cos(a), rel=1e-12)   # k_s: 1, not cos
    assert -ross_ks / fig.stiffness[0, 0] == pytest.approx(0.9238795325, rel=1e-9)
    pair_K = derive_topology(pair).evaluate().stiffness[0, 0]
    assert -ross_ks / pair_K == pytest.approx(1 / math.cos(a), rel=1e-9)     # pair alone: cos^2
    # Bias flux density: mu0 N i0 / h on every pole.
    np.testing.assert_allclose(np.abs(fig.flux_density), MU0 * pole.turns * i0 / g0, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# The thesis's phase A against the shipped prototype model
# --------------------------------------------------------------------------------------------

def test_thesis_phase_a_reproduces_the_prototype_coefficients():
    """Phase A as a topology (DC bias: the currents are the magnetizing currents at the peak of
    ``sin(wt + beta)``, ``alpha = 1``) linearises to ``f = 2 k_p(1) x + 2 k_i(1) u`` per axis,
    [3.16] at ``sin^2 = 1``. The shipped model's ``k_p``, ``k_i`` carry the magnetizing factor
    ``alpha^2`` (bias and control currents are both scaled by ``alpha``) and the mean 1/2 of
    ``sin^2``; so ``k_p = alpha^2 K / 2`` and ``k_i = alpha^2 G / 2`` with ``alpha`` from
    :func:`mancal.magnetics`. The y gain is ``+`` with the chapter-2 current directions; the
    thesis's [3.3]-[3.4] directions flip it (SPEC 8.1 item 2)."""
    mag = mancal.magnetics(mancal.load_parameters("prototype"))
    model = _model("thesis_phase_a")
    fig = model.evaluate()
    np.testing.assert_allclose(np.diag(fig.stiffness) * mag.alpha**2 / 2, [mag.k_p, mag.k_p], rtol=1e-12)
    np.testing.assert_allclose(np.diag(fig.current_gain) * mag.alpha**2 / 2, [mag.k_i, mag.k_i], rtol=1e-12)
    assert abs(fig.stiffness[0, 1]) < 1e-9 * fig.stiffness[0, 0]
    assert np.max(np.abs(fig.bias_force)) < 1e-9
    # The thesis's [3.3]-[3.4]: i_u = I_A - u_y, i_d = I_A + u_y -> the y gain changes sign.
    t = model.topology
    flipped = tuple(c if c.name not in ("u", "d") else
                    dataclasses.replace(c, control=tuple(-v for v in c.control)) for c in t.coils)
    thesis = derive_topology(dataclasses.replace(t, coils=flipped)).evaluate()
    assert thesis.current_gain[1, 1] == pytest.approx(-fig.current_gain[1, 1], rel=1e-12)
    assert thesis.current_gain[0, 0] == pytest.approx(fig.current_gain[0, 0], rel=1e-12)


def test_a_bias_above_saturation_is_an_error_naming_the_pole():
    model = _model("three_pole")
    fig = model.check_saturation()                      # shipped bias: 0.80 T and 0.40 T
    assert np.max(np.abs(fig.flux_density)) < model.topology.B_sat
    # Raising the bottom-right coil's bias puts the top pole and that pole above 1.2 T.
    with pytest.raises(ParameterError) as info:
        model.check_saturation({"I_bias_2": 6.0})
    message = str(info.value)
    assert "three_pole.toml" in message and "magnetic.B_sat" in message
    assert "poles[0]" in message and "poles[2]" in message and "poles[1]" not in message


def test_eight_pole_load_capacity_against_its_closed_form():
    """Along an axis the x pair's force is ``(A cos(alpha)/mu0)(B+^2 - B-^2)`` with
    the flux densities of the two horseshoes ``B+- = mu0 N (i0 +- u)/h`` (the rotor potential
    stays zero for a differential pair). ``B+`` reaches ``B_sat`` first, at ``B- = 2 B0 - B_sat``,
    so the axis capacity is ``4 A cos(alpha) B0 (B_sat - B0)/mu0``; diagonal directions use both
    pairs and reach more, so that is the bearing's load capacity."""
    model = _model("eight_pole")
    t = model.topology
    pole = t.poles[0]
    B0 = MU0 * pole.turns * t.coils[0].bias / t.gap
    expected = 4 * pole.area * math.cos(math.pi / 8) * B0 * (t.B_sat - B0) / MU0
    capacity, per = model.load_capacity(directions=8, starts=1)
    assert capacity == pytest.approx(expected, rel=1e-6)
    assert per[0] == pytest.approx(expected, rel=1e-6) and per[1] > 1.3 * expected
    np.testing.assert_allclose(per[::2], expected, rtol=1e-6)      # the four axis directions


# --------------------------------------------------------------------------------------------
# Iron and leakage: closed forms where they are exact, limits, saturation of the iron
# --------------------------------------------------------------------------------------------

def test_eight_pole_with_pole_bodies_is_the_star_with_an_equivalent_gap():
    """Identical pole bodies in series with the gaps: ``R_k = (h_e - x cos theta_k)/(mu0 A)``
    with ``h_e = h + mu0 A R_fe``, so the 8-pole closed forms hold with ``h_e`` for ``h``:
    ``k = 4 mu0 A N^2 i0^2 / h_e^3``, ``k_i = 4 mu0 A N^2 i0 cos(alpha) / h_e^2`` and
    ``|B| = mu0 N i0 / h_e``."""
    t = _variant("eight_pole", iron=BODY)
    fig = derive_topology(t).evaluate()
    pole, i0 = t.poles[0], t.coils[0].bias
    R_fe = BODY.length / (MU0 * BODY.mu_r * BODY.area)
    h_e = t.gap + MU0 * pole.area * R_fe
    np.testing.assert_allclose(fig.stiffness, np.eye(2) * 4 * MU0 * pole.area * pole.turns**2 * i0**2 / h_e**3,
                               rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(fig.current_gain, np.eye(2) * 4 * MU0 * pole.area * pole.turns**2 * i0
                               * math.cos(math.pi / 8) / h_e**2, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.abs(fig.flux_density), MU0 * pole.turns * i0 / h_e, rtol=1e-12)


def test_eight_pole_yoke_bias_flux_and_its_limit():
    """With a yoke the bias flux of each horseshoe closes through the 45 degree segment between
    its two poles (between horseshoes, S S and N N neighbours, the segment is at equal
    potentials and carries nothing): ``|B| = 2 N i0 / (2 h/(mu0 A) + R_yoke/8) / A``. With
    ``mu_r`` of the yoke taken to 1e12 the model is the star's."""
    t = _variant("eight_pole", yoke=YOKE)
    model = derive_topology(t)
    fig = model.check_saturation()
    pole, i0 = t.poles[0], t.coils[0].bias
    R_y = YOKE.length / (MU0 * YOKE.mu_r * YOKE.area)
    phi = 2 * pole.turns * i0 / (2 * t.gap / (MU0 * pole.area) + R_y / 8)
    np.testing.assert_allclose(np.abs(fig.flux_density), phi / pole.area, rtol=1e-12)
    iron = dict(zip(model.iron_labels, model._fn("iron_flux_density")(*model._vector(None))))
    for k, l, _ in t.neighbours():
        inside = t.poles[k].coil == t.poles[l].coil          # a horseshoe's own segment
        assert abs(iron[f"yoke(poles[{k}]-poles[{l}])"]) == pytest.approx(phi / YOKE.area if inside else 0.0,
                                                                            rel=1e-12, abs=1e-12)
    star = _model("eight_pole").evaluate()
    stiff = model.evaluate({"R_yoke": R_y * 4000 / 1e12})
    np.testing.assert_allclose(stiff.stiffness, star.stiffness, rtol=1e-7, atol=1e-3)
    np.testing.assert_allclose(stiff.current_gain, star.current_gain, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(stiff.inductance, star.inductance, rtol=1e-7, atol=1e-12)
    assert fig.stiffness[0, 0] < star.stiffness[0, 0]      # the yoke's reluctance costs stiffness


def test_leakage_between_tips_changes_inductances_not_forces():
    """With ideal iron the tip-to-tip leakage carries ``P_leak`` times the MMF difference of
    neighbouring tips and never crosses the gap: forces and flux densities are the star's, and
    the coil inductances grow by ``P_leak N^2`` times 6 on the diagonal (4 from the slot inside
    the horseshoe, N next to S; 1 from each boundary slot, S next to S or N next to N) and -1
    between neighbouring horseshoes (0 between opposite ones)."""
    P = 4e-8
    leak = derive_topology(_variant("eight_pole", leakage=P)).evaluate()
    star = _model("eight_pole").evaluate()
    np.testing.assert_allclose(leak.stiffness, star.stiffness, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(leak.current_gain, star.current_gain, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(leak.flux_density, star.flux_density, rtol=1e-12)
    N = load_topology("eight_pole").poles[0].turns
    # Coils in file order x+, y+, x-, y-: neighbours of x+ are y+ and y-.
    expected = P * N**2 * np.array([[6, -1, 0, -1], [-1, 6, -1, 0], [0, -1, 6, -1], [-1, 0, -1, 6]])
    np.testing.assert_allclose(leak.inductance - star.inductance, expected, rtol=1e-9, atol=1e-15)


def test_saturation_of_the_iron_is_an_error_naming_the_part():
    model = _model("eight_pole_iron")
    fig = model.check_saturation()                     # shipped: 0.58 T faces, 0.61 T iron
    assert np.max(np.abs(fig.flux_density)) < 0.6
    with pytest.raises(ParameterError) as info:
        model.check_saturation({"I_bias_0": 4.2})      # the x+ horseshoe only
    message = str(info.value)
    assert "eight_pole_iron.toml" in message
    assert "poles[0] (-22.5 deg): flux density" in message and "exceeds magnetic.B_sat = 1.2 T" in message
    assert "poles[0].iron" in message and "poles[1].iron" in message and "poles[2]" not in message
    assert "yoke(poles[2]" not in message
    # A thin yoke saturates first, at the shipped bias; B_sat can also be given.
    thin_top = dataclasses.replace(model.topology, yoke=dataclasses.replace(model.topology.yoke, area=3e-4))
    with pytest.raises(ParameterError, match=r"yoke\(poles\[0\]-poles\[1\]\): flux density 1\.58 T"):
        derive_topology(thin_top)                        # derivation checks the file's bias point
    thin = derive_topology(thin_top, check=False)
    with pytest.raises(ParameterError, match=r"yoke\(poles\[0\]-poles\[1\]\): flux density 1\.58 T"):
        thin.check_saturation()
    with pytest.raises(ParameterError, match="exceeds B_sat = 0.5 T"):
        model.check_saturation(B_sat=0.5)


def test_parameter_figure_units_and_aliases():
    eight = load_topology("eight_pole")
    fig = parameter_figure(eight)
    assert fig["gap"] == 5e-4 and fig["pole_area"] == 8e-4 and fig["turns_per_pole"] == 120
    assert fig["bias_current"] == 2.0 and fig["B_sat"] == 1.2 and fig["mu0"] == MU0
    assert [k for k in fig if k.startswith("poles[")][:2] == ["poles[0].area", "poles[0].turns"]
    assert fig["coils[3].bias"] == 2.0 and "yoke_length" not in fig
    iron = parameter_figure(load_topology("eight_pole_iron"))
    assert iron["yoke_length"] == 0.5 and iron["pole_iron_mu_r"] == 4000 and iron["leakage_permeance"] == 4e-8
    # Differing poles: no shared names, each pole's own.
    t2 = _variant("three_pole")
    t2 = dataclasses.replace(t2, poles=(dataclasses.replace(t2.poles[0], area=7e-4),) + t2.poles[1:])
    fig2 = parameter_figure(t2)
    assert "pole_area" not in fig2 and fig2["poles[0].area"] == 7e-4 and fig2["turns_per_pole"] == 120
    units = mdt.parameter_units(load_topology("eight_pole_iron"))
    assert list(units) == list(parameter_values(load_topology("eight_pole_iron")))
    assert units["R_yoke"] == "1/H" and units["P_leak"] == "H" and units["R_fe_3"] == "1/H"
    assert mdt.parameter_units(eight, uniform=True) == {"h": "m", "mu0": "H/m", "k_fringe": "1", "k_leak": "1",
                                                        "A": "m^2", "N": "1", "I_bias": "A"}
    aliases = mdt.parameter_aliases(eight, uniform=True)
    uniform = parameter_values(eight, uniform=True)
    assert {k: uniform[v] for k, v in aliases.items()} == {k: fig[k] for k in aliases}
    v = parameter_values(load_topology("eight_pole_iron"))
    assert v["R_yoke"] == pytest.approx(0.5 / (MU0 * 4000 * 8e-4)) and v["P_leak"] == 4e-8


def test_derivation_is_fast_and_deterministic():
    """The 8-pole bearing with and without its iron derives in well under the 3 s the package
    generation budgets for it (measured about 0.3-0.8 s on the 2-core machine under load; the
    bound here is loose so that a busy machine does not fail it), and twice gives the same
    expressions."""
    import time

    for name in ("eight_pole", "eight_pole_iron"):
        start = time.perf_counter()
        a = derive_topology(load_topology(name))
        elapsed = time.perf_counter() - start
        assert elapsed < 6.0, (name, elapsed)
        b = derive_topology(load_topology(name))
        assert mdt.staged(list(a.stiffness))[1] == mdt.staged(list(b.stiffness))[1]
        assert repr(a).startswith(f"TopologyModel(topology='{name}'")
