"""The prototype's runtime model: the shipped package of ``thesis.toml`` through the map of names.

``mancal.generated.prototype`` is the general pipeline's package of the shipped machine file;
:mod:`mancal.model.prototype_map` maps the thesis-packed parameters onto it. The map is checked
against the package's own defaults (written from ``thesis.toml``, not from the map) and by
perturbation (each thesis parameter moves exactly the package entries the map names).
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from mancal.errors import ArgumentError
from mancal.model.evaluate import pack
from mancal.model.params import load_parameters
from mancal.model.prototype_map import (PACKAGE_PARAMETERS, PACKAGE_SOURCES, THESIS_PARAMETERS, package_entries,
                                        package_source, package_vector)
from mancal.model.shipped import PROTOTYPE_PACKAGE, prototype_numpy_model as pkg


@pytest.fixture(scope="module")
def p0() -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        return pack(load_parameters("prototype"))


# ------------------------------------------------------------------------------------ the map


def test_every_package_parameter_is_mapped_and_every_thesis_parameter_used():
    manifest = json.loads((PROTOTYPE_PACKAGE / "manifest.json").read_text())
    assert tuple(q["name"] for q in manifest["parameters"]) == PACKAGE_PARAMETERS == tuple(PACKAGE_SOURCES)
    used = {name for src in PACKAGE_SOURCES.values() if not isinstance(src, float) for name in src}
    assert used == set(THESIS_PARAMETERS)
    assert manifest["source"]["file"] == "thesis.toml"


def test_map_gives_the_machine_files_values_exactly(p0):
    """thesis.toml's values (the package's DEFAULTS) are the prototype's, bit for bit: the map is
    a gather and one product gamma n = 0.6 * 165, which rounds to 99 exactly."""
    np.testing.assert_array_equal(package_vector(p0), np.array(pkg.DEFAULTS))
    assert package_vector(p0).shape == (len(PACKAGE_PARAMETERS),)


def test_each_thesis_parameter_moves_the_entries_the_map_names(p0):
    """Perturbation: scaling one thesis value by 1.5 changes exactly the package entries whose
    source names it, each by that factor (products of two names: one of them)."""
    q0 = package_vector(p0)
    for i, name in enumerate(THESIS_PARAMETERS):
        p = p0.copy()
        p[i] *= 1.5
        q = package_vector(p)
        expect = [k for k, src in enumerate(PACKAGE_SOURCES.values()) if not isinstance(src, float) and name in src]
        changed = np.flatnonzero(q != q0)
        assert list(changed) == expect, name
        np.testing.assert_allclose(q[changed], 1.5 * q0[changed], rtol=1e-15)
    consts = [k for k, src in enumerate(PACKAGE_SOURCES.values()) if isinstance(src, float)]
    assert {PACKAGE_PARAMETERS[k].rsplit(".", 1)[1] for k in consts} == {"fringing_factor", "leakage_factor"}
    assert all(q0[k] == 1.0 for k in consts)


def test_entrywise_map_is_the_vectorized_one(p0):
    """package_entries (any element type: the CasADi functions of the test package) gives the
    same floats as package_vector, bit for bit (the same products in the same order)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = p0 * rng.uniform(0.5, 2.0, p0.shape)
        np.testing.assert_array_equal(np.array(package_entries(list(p)), dtype=float), package_vector(p))
    with pytest.raises(ArgumentError, match="22 entries"):
        package_entries([1.0] * 3)


def test_map_broadcasts_and_refuses_a_wrong_length(p0):
    P = np.stack([p0, 2 * p0, 3 * p0]).reshape(3, 1, -1)
    Q = package_vector(P)
    assert Q.shape == (3, 1, len(PACKAGE_PARAMETERS))
    np.testing.assert_array_equal(Q[1, 0], package_vector(2 * p0))
    with pytest.raises(ArgumentError, match="last axis of 22"):
        package_vector(np.zeros(21))
    with pytest.raises(ArgumentError, match="'a.C.gap'"):
        package_source("a.C.gap")


# ------------------------------------------------------------------------------------ the shipped package


def test_shipped_package_is_a_valid_model_package():
    """generated/prototype loads as any user's package (its manifest's hashes hold)."""
    from mancal.model.package_loader import load_model_package

    loaded = load_model_package(PROTOTYPE_PACKAGE)
    assert loaded.parameter_names == PACKAGE_PARAMETERS and loaded.time_periodic
    assert loaded.state_names[:4] == ("x_c", "x_d", "y_c", "y_d")
    assert loaded.input_names == ("a.u_x", "b.u_x", "a.u_y", "b.u_y")


@pytest.mark.slow
def test_shipped_package_is_what_the_machine_file_derives(tmp_path):
    """The committed generated/prototype is, byte for byte, the package `mancal derive --topology
    thesis` writes (what `mancal derive` writes there and `mancal derive --check` compares)."""
    import os
    import subprocess
    import sys

    pytest.importorskip("sympy")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONHASHSEED"}   # derive fixes it itself
    out = tmp_path / "thesis"
    res = subprocess.run([sys.executable, "-m", "mancal.derive", "--topology", "thesis", "--out", str(out)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    written = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(written) == ["__init__.py", "casadi_model.py", "manifest.json", "numpy_model.py"]
    assert {name: (PROTOTYPE_PACKAGE / name).read_bytes() for name in written} == written


# ------------------------------------------------------------------------------------ the runtime
#
# The runtime (the package through the map) against the thesis pipeline (mancal.generated), at
# the shipped parameters and at random parameter sets. The two evaluate algebraically equal
# closed forms (the thesis's nodal network of each phase and the general pipeline's staged
# virtual work with its rigid-rotor assembly) in IEEE double with different operation orders:
# each output carries a few ulp per operation along paths some hundred operations deep,
# relative to the largest term of its sums; observed at most 3e-14 (relative to each output's
# largest entry) over these draws. 1e-12 leaves a factor of 30 for other platforms' libm and
# still fails on any wrong map entry or term (a changed parameter moves the outputs at the 1e-6
# level and beyond; a dropped phase at order one).
RTOL = 1e-12


def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _draw(rng) -> dict:
    """A physically consistent random parameter set within the plausible ranges of
    mancal.model.plausibility: a rotor of 1 g to 100 t with a radius of gyration of 1 cm to 3 m,
    heights a fifth to three times that, I_zz below I_xx + I_yy (the inertia tensor's triangle
    inequality), gaps of 10 um to 1 cm, log-uniform where the range spans decades."""
    lu = lambda lo, hi: float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    m, r = lu(1e-3, 1e5), lu(0.01, 3.0)
    pos = lambda: r * lu(0.2, 3.0)
    I_xx = m * r**2
    return dict(a=-pos(), b=pos(), c=-pos(), d=pos(), g=float(rng.choice([-1.0, 1.0])) * pos(), m=m, I_xx=I_xx,
                I_yy=I_xx * rng.uniform(0.8, 1.25), I_zz=I_xx * rng.uniform(0.01, 1.6), K_h=lu(1.0, 1e9),
                C_h=lu(1e-3, 1e6), gamma=rng.uniform(0.1, 1.0), n=float(rng.integers(1, 100_000)), h=lu(1e-5, 1e-2),
                S_a=lu(1e-6, 1.0), I_0=lu(1e-3, 1e3), mu0=lu(1e-7, 1e-5), tau_r=lu(1e-6, 10.0),
                tau_mag=lu(1e-6, 10.0), w=lu(1.0, 1e5), sigma=rng.uniform(0.001, 0.5),
                pole_pairs=int(rng.integers(1, 65)))


def _points(plant, rng, count: int = 5):
    """Displacements within half the gap, velocities at the fastest mode's rate, currents within
    0.8 of the bias, times over a period."""
    h, rate = plant.gap, float(np.max(np.abs(np.linalg.eigvals(plant.A))))
    x = np.concatenate([rng.uniform(-0.5, 0.5, (count, 4)) * h, rng.uniform(-0.5, 0.5, (count, 4)) * h * rate], axis=1)
    return x, rng.uniform(-0.8, 0.8, (count, 4)) * plant.bias_current, rng.uniform(0.0, plant.period, count)


def _check_against_thesis_pipeline(plant) -> None:
    from mancal.generated import casadi_model as gc, numpy_model as gn

    p = plant.packed
    rng = np.random.default_rng(abs(hash(tuple(p))) % 2**32)
    x, u, t = _points(plant, rng)
    # The rates x' = v are copied in both: the comparison is of the accelerations (rows 4:).
    assert _rel(plant.A[4:], gn.A(p)[4:]) < RTOL and np.array_equal(plant.A[:4], gn.A(p)[:4])
    assert _rel(plant.B, gn.B(p)) < RTOL
    assert _rel(plant.B_t(t), gn.B_t(p, t)) < RTOL
    assert _rel(plant.rhs(x, u, t)[:, 4:], gn.rhs(x, u, t, p)[:, 4:]) < RTOL
    (J_x, J_u), (K_x, K_u) = plant.rhs_jacobian(x, u, t), gn.rhs_jacobian(x, u, t, p)
    assert _rel(J_x[:, 4:], K_x[:, 4:]) < RTOL and _rel(J_u, K_u) < RTOL
    # The CasADi functions (the compiled simulations' right-hand side) against the thesis's CasADi.
    dx = np.asarray(plant.casadi("rhs")(x[0], u[0], t[0])).ravel()
    assert _rel(dx[4:], np.asarray(gc.function("rhs")(x[0], u[0], t[0], p)).ravel()[4:]) < RTOL
    mine, ref = plant.casadi("rhs_jacobian")(x[1], u[1], t[1]), gc.function("rhs_jacobian")(x[1], u[1], t[1], p)
    assert _rel(np.asarray(mine[0])[4:], np.asarray(ref[0])[4:]) < RTOL
    assert _rel(np.asarray(mine[1]), np.asarray(ref[1])) < RTOL
    assert _rel(np.asarray(plant.casadi("B_t")(t[2])), gn.B_t(p, t[2])) < RTOL
    assert _rel(np.asarray(plant.casadi("A").call([])[0])[4:], gn.A(p)[4:]) < RTOL


def test_runtime_is_the_thesis_pipeline_at_the_shipped_parameters(prototype):
    from mancal.model.evaluate import RUNTIME_FUNCTIONS

    plant = prototype.plant
    assert {"A", "B", "B_t", "rhs", "rhs_jacobian"} <= RUNTIME_FUNCTIONS
    np.testing.assert_array_equal(plant.package_packed, np.array(pkg.DEFAULTS))
    _check_against_thesis_pipeline(plant)
    # The whole time-periodic input matrix over a period, finely.
    from mancal.generated import numpy_model as gn

    t = np.linspace(0.0, plant.period, 401)
    assert _rel(plant.B_t(t), gn.B_t(plant.packed, t)) < RTOL


def test_runtime_is_the_thesis_pipeline_at_random_parameter_sets(prototype):
    from mancal.model.evaluate import ThesisPlant

    rng = np.random.default_rng(20261224)
    for _ in range(20):
        params = prototype.parameters.replace(**_draw(rng))
        _check_against_thesis_pipeline(ThesisPlant(params))


def test_batched_runtime_is_the_thesis_pipeline(prototype):
    """state_space_batch and evaluate_batch at stacked random sets, against the thesis pipeline's
    broadcasting functions; the thesis-only figures come from the thesis pipeline itself."""
    from mancal.generated import numpy_model as gn

    rng = np.random.default_rng(5)
    P = np.stack([pack(prototype.parameters.replace(**_draw(rng))) for _ in range(30)])
    plant = prototype.plant
    A, B = plant.state_space_batch(P)
    A0, B0 = gn.A(P), gn.B(P)
    for k in range(len(P)):
        assert _rel(A[k, 4:], A0[k, 4:]) < RTOL and _rel(B[k], B0[k]) < RTOL
    t = np.linspace(0.0, 0.01, 7)
    Bt, Bt0 = plant.evaluate_batch("B_t", P[:, None, :], t), gn.B_t(P[:, None, :], t)
    assert Bt.shape == (30, 7, 8, 4)
    for k in range(len(P)):
        assert _rel(Bt[k], Bt0[k]) < RTOL
    np.testing.assert_array_equal(plant.evaluate_batch("beta", P), gn.beta(P))
    np.testing.assert_array_equal(plant.evaluate_batch("force_a", P[:2], np.zeros(2), np.ones(5)),
                                  pkg.force_a(np.zeros(2), np.ones(5), package_vector(P[:2])))
    with pytest.raises(ArgumentError, match="no generated function '_evaluate'"):
        plant.evaluate_batch("_evaluate", P)
    with pytest.raises(ArgumentError, match="no generated CasADi function 'nope'.*beta"):
        plant.casadi("nope")
