"""The Plant protocol: every System's plant answers the same calls, each against an independent evaluation.

The thesis plant is checked against its runtime model, the prototype's package
(``mancal.generated.prototype``) called directly at the mapped parameters, the package plant
against its package's own modules, the matrix plant against ``A``, ``B``; the CasADi functions
against the NumPy ones at random points; the batched state space against the per-point
``System.with_parameters``.
"""
from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.generated import numpy_model as gen
from mancal.generated.prototype import casadi_model as proto_casadi, numpy_model as proto_gen
from mancal.model.evaluate import magnetics, pack
from mancal.model.package import write_test_package
from mancal.model.plant import MatrixPlant, Plant
from mancal.model.prototype_map import package_vector
from mancal.model.systems import System

# CasADi and NumPy evaluate the same generated expressions in IEEE double with a different
# operation order (CasADi's SX graph with the parameters folded in as constants, NumPy's
# kernels): each output differs by a few ulp per operation on the path, a few hundred
# operations deep, relative to the largest entry (observed ~1e-15). 1e-12 leaves three orders
# of magnitude for other platforms' libm and still fails on any wrong term (a wrong parameter
# or a dropped harmonic changes entries at the 1e-3 level or more).
CASADI_RTOL = 1e-12
# The batched evaluation runs the same kernels on arrays (NumPy) that the per-point one runs
# on floats (math); the two libm's may differ by an ulp in exp/sqrt/atan, amplified by the
# expression's depth; entries are compared relative to themselves (A's entries span 1 to 1e6).
BATCH_RTOL = 1e-12


@pytest.fixture(scope="module")
def package_system(tmp_path_factory):
    return mancal.load_system(write_test_package(tmp_path_factory.mktemp("pkg")))


@pytest.fixture(scope="module")
def systems(prototype, package_system):
    return {"prototype": prototype, "package": package_system, "academic": mancal.load_system("academic"),
            "amb-axis": mancal.load_system("amb-axis")}


def _points(plant, n: int, m: int, count: int, seed: int):
    """Random ``(x, u, t)``: displacements within half the gap, velocities at the plant's natural
    scale (about 600 rad/s times the displacement), currents within 0.8 of the bias, t over a period."""
    rng = np.random.default_rng(seed)
    h = plant.gap or 1.0
    p = n // 2
    x = np.concatenate([rng.uniform(-0.5, 0.5, (count, p)) * h, rng.uniform(-0.5, 0.5, (count, n - p)) * 600 * h],
                       axis=1)
    u = rng.uniform(-0.8, 0.8, (count, m)) * (plant.bias_current or 1.0)
    t = rng.uniform(0.0, plant.period or 1.0, count)
    return x, u, t


def _close(a, b, rtol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= rtol * scale, float(np.max(np.abs(a - b))) / scale


# ------------------------------------------------------------------------- the protocol


@pytest.mark.parametrize("name", ["prototype", "package", "academic", "amb-axis"])
def test_every_system_has_a_plant_with_every_call(systems, name):
    s = systems[name]
    plant = s.plant
    assert isinstance(plant, Plant) and plant is s.plant            # built once, never None
    assert plant.A.shape == (s.n, s.n) and plant.B.shape == (s.n, s.m)
    np.testing.assert_array_equal(plant.A, s.A)
    np.testing.assert_array_equal(plant.B, s.B)
    assert plant.B_t(np.zeros(3)).shape == (3, s.n, s.m)
    assert len(plant.state_names) == len(plant.state_units) == s.n
    assert len(plant.input_names) == len(plant.input_units) == s.m
    assert plant.packed.shape == (len(plant.parameter_names),)
    for fn in ("rhs", "rhs_jacobian", "B_t"):
        f = plant.casadi(fn)
        assert f.name_in() == (["t"] if fn == "B_t" else ["x", "u", "t"])
    assert isinstance(plant.time_periodic, bool)
    assert (plant.period is None) == (plant.omega is None)


def test_kinds_keep_their_meaning(systems):
    flags = {k: (s.is_physical, s.is_package) for k, s in systems.items()}
    assert flags == {"prototype": (True, False), "package": (True, True), "academic": (False, False),
                     "amb-axis": (False, False)}
    assert type(systems["academic"].plant) is MatrixPlant


def test_package_plant_pickles_as_its_folder(package_system):
    # A sweep ships plants to workers: the package travels as its folder and is verified again there.
    plant = package_system.plant
    plant.casadi("B_t")
    back = pickle.loads(pickle.dumps(plant))
    assert back.package is not plant.package and back.package.path == plant.package.path
    np.testing.assert_array_equal(back.packed, plant.packed)
    np.testing.assert_array_equal(back.state_space_batch(plant.packed[None])[0][0], plant.A)


def test_plant_is_not_compared_and_pickles(prototype):
    other = dataclasses.replace(prototype)
    assert other.plant is not prototype.plant and other == prototype   # equal as before: the same fields
    prototype.plant.casadi("rhs")                                       # a cached CasADi function is not pickled
    back = pickle.loads(pickle.dumps(prototype))
    np.testing.assert_array_equal(back.plant.packed, prototype.plant.packed)
    x, u, t = _points(back.plant, 8, 4, 1, seed=3)
    np.testing.assert_array_equal(np.asarray(back.plant.casadi("rhs")(x[0], u[0], t[0])),
                                  np.asarray(prototype.plant.casadi("rhs")(x[0], u[0], t[0])))


def test_a_system_without_parameters_is_a_matrix_system():
    A = np.array([[0.0, 1.0], [4.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    s = System(name="toy", A=A, B=B, Q=np.eye(2), R=np.eye(1), parameters=None)
    assert type(s.plant) is MatrixPlant and s.state_names == ("x1", "x2") and s.input_names == ("u1",)
    assert s.plant.gap is None and s.plant.bias_current is None and s.plant.sensor_to_bearing is None


# ------------------------------------------------------------------------- each plant against its source


def test_thesis_plant_is_the_generated_model(prototype):
    plant, p = prototype.plant, pack(prototype.parameters)
    q = package_vector(p)
    x, u, t = _points(plant, 8, 4, 6, seed=1)
    # The same generated functions (the prototype's package) on the same mapped vector: equal to
    # the last bit (the thesis pipeline is its reference to 1e-12, tests/test_prototype_package.py).
    np.testing.assert_array_equal(plant.A, proto_gen.A(q))
    np.testing.assert_array_equal(plant.B, proto_gen.B(q))
    np.testing.assert_array_equal(plant.B_t(t), proto_gen.B_t(q, t))
    np.testing.assert_array_equal(plant.rhs(x, u, t), proto_gen.rhs(x, u, t, q))
    for a, b in zip(plant.rhs_jacobian(x, u, t), proto_gen.rhs_jacobian(x, u, t, q)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(plant.sensor_to_bearing, gen.sensor_to_bearing(p))
    pr = prototype.parameters
    assert (plant.gap, plant.bias_current, plant.omega) == (pr.h, pr.I_0, pr.w)
    assert plant.period == math.pi / pr.w and plant.parameter_names == gen.PARAMETERS
    # The bound CasADi function is the generated one with p given.
    f = proto_casadi.function("rhs")
    np.testing.assert_array_equal(np.asarray(plant.casadi("rhs")(x[0], u[0], t[0])),
                                  np.asarray(f(x[0], u[0], t[0], q)))


def test_package_plant_is_the_package(package_system):
    plant = package_system.plant
    pkg, p = package_system.parameters.package, np.asarray(package_system.parameters.values)
    x, u, t = _points(plant, 8, 4, 6, seed=2)
    np.testing.assert_array_equal(plant.A, pkg.numpy_model.A(p))
    np.testing.assert_array_equal(plant.B_t(t), pkg.numpy_model.B_t(p, t))
    np.testing.assert_array_equal(plant.rhs(x, u, t), pkg.numpy_model.rhs(x, u, t, p))
    for a, b in zip(plant.rhs_jacobian(x, u, t), pkg.numpy_model.rhs_jacobian(x, u, t, p)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.asarray(plant.casadi("B_t")(t[0])),
                                  np.asarray(pkg.casadi_model.function("B_t")(p, t[0])))
    assert plant.parameter_names == pkg.parameter_names and plant.omega_parameter == pkg.omega_parameter
    assert plant.state_names == pkg.state_names and plant.input_units == pkg.input_units


@pytest.mark.parametrize("name", ["academic", "amb-axis"])
def test_matrix_plant_is_its_matrices(systems, name):
    s = systems[name]
    plant = s.plant
    x, u, t = _points(plant, s.n, s.m, 5, seed=4)
    # A x + B u summed in another order (x @ A.T): a few ulp of the largest product.
    expect = np.einsum("ij,kj->ki", s.A, x) + np.einsum("ij,kj->ki", s.B, u)
    _close(plant.rhs(x, u, t), expect, 1e-14)
    J_x, J_u = plant.rhs_jacobian(x, u, t)
    np.testing.assert_array_equal(J_x, np.broadcast_to(s.A, (5, s.n, s.n)))
    np.testing.assert_array_equal(J_u, np.broadcast_to(s.B, (5, s.n, s.m)))
    np.testing.assert_array_equal(plant.B_t(t), np.broadcast_to(s.B, (5, s.n, s.m)))
    assert (plant.gap, plant.bias_current, plant.omega, plant.period, plant.time_periodic) == (
        None, None, None, None, False)


# ------------------------------------------------------------------------- CasADi against NumPy


@pytest.mark.parametrize("name", ["prototype", "package", "academic", "amb-axis"])
def test_casadi_functions_equal_numpy(systems, name):
    s = systems[name]
    plant = s.plant
    rhs, jac, Bt = plant.casadi("rhs"), plant.casadi("rhs_jacobian"), plant.casadi("B_t")
    x, u, t = _points(plant, s.n, s.m, 20, seed=5)
    for k in range(t.size):
        _close(np.asarray(rhs(x[k], u[k], t[k])).ravel(), plant.rhs(x[k], u[k], t[k]), CASADI_RTOL)
        J_x, J_u = plant.rhs_jacobian(x[k], u[k], t[k])
        cJ_x, cJ_u = jac(x[k], u[k], t[k])
        _close(np.asarray(cJ_x), J_x, CASADI_RTOL)
        _close(np.asarray(cJ_u), J_u, CASADI_RTOL)
        _close(np.asarray(Bt(t[k])), plant.B_t(t[k]), CASADI_RTOL)


def test_casadi_rhs_jacobian_is_the_derivative_of_rhs(prototype):
    # Central differences of the NumPy rhs: truncation ~ f''' eps^2 and rounding ~ ulp(f)/eps
    # balance at eps ~ 1e-5 of each state's scale; 1e-6 relative is well above both.
    plant = prototype.plant
    x, u, t = _points(plant, 8, 4, 1, seed=6)
    x, u, t = x[0], u[0], t[0]
    J_x = np.asarray(plant.casadi("rhs_jacobian")(x, u, t)[0])
    scale = np.r_[np.full(4, plant.gap), np.full(4, 600 * plant.gap)]
    fd = np.empty((8, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = 1e-5 * scale[j]
        fd[:, j] = (plant.rhs(x + e, u, t) - plant.rhs(x - e, u, t)) / (2 * e[j])
    for j in range(8):
        _close(J_x[:, j] * scale[j], fd[:, j] * scale[j], 1e-6)


# ------------------------------------------------------------------------- batches against per-point systems


@pytest.mark.parametrize("changes", [{"w": 300.0}, {"h": 3.5e-4, "I_0": 1.4}, {"w": 900.0, "m": 5.5}])
def test_state_space_batch_equals_with_parameters(prototype, package_system, changes):
    for s in (prototype, package_system):
        plant = s.plant
        P = np.tile(plant.packed, (2, 1))
        for k, v in changes.items():
            P[1, plant.parameter_names.index(k)] = v
        A, B = plant.state_space_batch(P)
        assert A.shape == (2, s.n, s.n) and B.shape == (2, s.n, s.m)
        for row, ref in ((0, s), (1, s.with_parameters(**changes))):
            np.testing.assert_allclose(A[row], ref.A, rtol=BATCH_RTOL, atol=0)
            np.testing.assert_allclose(B[row], ref.B, rtol=BATCH_RTOL, atol=0)


def test_evaluate_batch_beta_and_B_t(prototype, package_system):
    w = np.array([200.0, 754.0, 1500.0])
    plant = prototype.plant
    P = np.tile(plant.packed, (w.size, 1))
    P[:, plant.parameter_names.index(plant.omega_parameter)] = w
    beta = plant.evaluate_batch("beta", P)
    expect = [magnetics(prototype.with_parameters(w=wk).parameters).beta for wk in w]
    np.testing.assert_allclose(beta, expect, rtol=BATCH_RTOL, atol=0)
    t = np.linspace(0, 0.01, 5)
    for s in (prototype, package_system):
        Bs = s.plant.evaluate_batch("B_t", np.tile(s.plant.packed, (2, 1))[:, None, :], t)
        assert Bs.shape == (2, 5, s.n, s.m)
        np.testing.assert_allclose(Bs[1], s.plant.B_t(t), rtol=BATCH_RTOL, atol=0)


def test_matrix_state_space_batch_repeats_the_matrices(systems):
    s = systems["academic"]
    A, B = s.plant.state_space_batch(np.zeros((3, 0)))
    np.testing.assert_array_equal(A, np.broadcast_to(s.A, (3, s.n, s.n)))
    np.testing.assert_array_equal(B, np.broadcast_to(s.B, (3, s.n, s.m)))


# ------------------------------------------------------------------------- bad input


def test_bad_calls_are_refused_by_name(systems):
    proto, pkg, acad = systems["prototype"].plant, systems["package"].plant, systems["academic"].plant
    with pytest.raises(ArgumentError, match="last axis of 22"):
        proto.state_space_batch(np.zeros((2, 3)))
    with pytest.raises(ArgumentError, match="no generated function 'nope'"):
        proto.evaluate_batch("nope", proto.packed)
    with pytest.raises(ArgumentError, match="nope"):
        proto.casadi("nope")
    with pytest.raises(ArgumentError, match="no function 'nope'"):
        pkg.casadi("nope")
    with pytest.raises(ArgumentError, match="no batched function 'beta'"):
        acad.evaluate_batch("beta", np.zeros(0))
    with pytest.raises(ArgumentError, match="no CasADi function 'A'"):
        acad.casadi("A")
    with pytest.raises(ArgumentError, match="last axis of 0"):
        acad.state_space_batch(np.zeros((2, 1)))
