"""The generated model against an independent plain-NumPy assembly of SPEC 3-4, against
the CasADi functions, and its nonlinear parts against finite differences."""
import math

import numpy as np
import pytest

import mancal.generated.casadi_model as gc
import mancal.generated.numpy_model as gn
from mancal.model.evaluate import PARAMETERS, magnetics, pack


def independent_model(p: dict) -> tuple[np.ndarray, np.ndarray]:
    """SPEC 2.1, 2.2 and 3-4 assembled by hand (no SymPy, no generated code).

    M uses I_yy for the tilt beta about y and I_xx for -alpha: the derivation audit finds
    the printed diag(m, I_xx, m, I_yy) swapped (see ``mancal audit``, "[4] M").
    """
    sw = p["sigma"] * p["w"]
    alpha2 = (1 + (p["tau_r"] * sw) ** 2) / (1 + ((p["tau_r"] + p["tau_mag"]) * sw) ** 2)
    neq = p["gamma"] * p["n"]
    kp = p["mu0"] * p["S_a"] * neq**2 * p["I_0"] ** 2 * alpha2 / p["h"] ** 3
    ki = p["mu0"] * p["S_a"] * neq**2 * p["I_0"] * alpha2 / p["h"] ** 2
    a, b, c, d, g = (p[k] for k in "abcdg")
    w_r = (1 - p["sigma"]) * p["w"] / p["pole_pairs"]
    M = np.diag([p["m"], p["I_yy"], p["m"], p["I_xx"]])
    G = np.zeros((4, 4))
    G[1, 3], G[3, 1] = p["I_zz"] * w_r, -p["I_zz"] * w_r
    Sg = np.array([[1, g, 0, 0], [g, g * g, 0, 0], [0, 0, 1, g], [0, 0, g, g * g]])
    S, C = p["K_h"] * Sg, p["C_h"] * Sg
    T_B = np.array([[b, -a, 0, 0], [-1, 1, 0, 0], [0, 0, b, -a], [0, 0, -1, 1]]) / (b - a)
    T_D = np.array([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]])
    K_Z, K_u = 2 * kp * np.eye(4), ki * np.eye(4)
    T_S = T_D @ T_B
    T_Si = np.linalg.inv(T_S)
    cong = lambda X: T_B.T @ X @ T_B  # noqa: E731
    sim = lambda X: T_S @ X @ T_Si  # noqa: E731
    M_S, G_S, C_S, S_S = (sim(cong(X)) for X in (M, G, C, S))
    K_S = sim(K_Z)
    MSi = np.linalg.inv(M_S)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [MSi @ (K_S - S_S), -MSi @ (G_S + C_S)]])
    B = np.vstack([np.zeros((4, 4)), MSi @ T_S @ K_u])
    return A, B


def perturbed(base: np.ndarray, rng) -> np.ndarray:
    """Valid random parameters: each within +-30 % of the prototype, I_xx != I_yy."""
    p = base * rng.uniform(0.7, 1.3, base.shape)
    p[PARAMETERS.index("pole_pairs")] = rng.integers(1, 4)
    p[PARAMETERS.index("sigma")] = rng.uniform(0.01, 0.2)
    p[PARAMETERS.index("I_zz")] = rng.uniform(1e-3, 2e-2)  # plausible, so gyroscopics count
    return p


def rel(x, y):
    return np.max(np.abs(x - y)) / np.max(np.abs(y))


@pytest.fixture(scope="module")
def base(prototype_params):
    return pack(prototype_params)


def test_parameter_order_is_the_dataclass_fields(prototype_params):
    assert set(PARAMETERS) <= set(type(prototype_params).__dataclass_fields__)
    assert gn.PARAMETERS == gc.PARAMETERS == PARAMETERS


def test_prototype_against_independent_assembly(base):
    A, B = independent_model(dict(zip(PARAMETERS, base)))
    assert rel(gn.A(base), A) < 1e-12
    assert rel(gn.B(base), B) < 1e-12


def test_random_parameters_numpy_casadi_independent(base):
    rng = np.random.default_rng(1)
    batch = np.stack([perturbed(base, rng) for _ in range(20)])
    A_b, B_b = gn.A(batch), gn.B(batch)
    assert A_b.shape == (20, 8, 8) and B_b.shape == (20, 8, 4)
    fA, fB = gc.function("A"), gc.function("B")
    for p, A, B in zip(batch, A_b, B_b):
        Ai, Bi = independent_model(dict(zip(PARAMETERS, p)))
        assert rel(A, Ai) < 1e-12 and rel(B, Bi) < 1e-12
        assert rel(np.array(fA(p)), A) < 1e-12 and rel(np.array(fB(p)), B) < 1e-12
        # gyroscopic coupling present with a plausible I_zz
        assert abs(A[4, 6]) > 0


def test_magnetics_at_prototype(prototype_params):
    mg = magnetics(prototype_params)
    sw = 0.05 * 240 * math.pi
    alpha = math.sqrt((1 + (2.45e-3 * sw) ** 2) / (1 + ((2.45e-3 + 2.508e-2) * sw) ** 2))
    beta = math.atan(-sw * 2.508e-2 / (1 + sw**2 * 2.45e-3 * (2.45e-3 + 2.508e-2)))
    kp = 4e-7 * math.pi * 3.734e-3 * 99**2 * 1.17**2 * alpha**2 / 4e-4**3
    assert mg.alpha == pytest.approx(alpha, rel=1e-14)
    assert mg.beta == pytest.approx(beta, rel=1e-14)
    assert mg.k_p == pytest.approx(kp, rel=1e-12)
    assert mg.k_i == pytest.approx(kp * 4e-4 / 1.17, rel=1e-12)
    assert mg.w_r == pytest.approx(0.95 * 240 * math.pi / 2)


def test_periodic_input_matrix(base):
    w = base[PARAMETERS.index("w")]
    beta = gn.beta(base)
    t = np.linspace(0, 2 * math.pi / w, 7)
    Bt = gn.B_t(base, t)
    assert Bt.shape == (7, 8, 4)
    expect = gn.B(base)[None] * (1 - np.cos(2 * w * t + 2 * beta))[:, None, None]
    np.testing.assert_allclose(Bt, expect, rtol=1e-12, atol=0)
    # its period average is the averaged model's B
    tt = np.linspace(0, math.pi / w, 401)[:-1]
    np.testing.assert_allclose(gn.B_t(base, tt).mean(axis=0), gn.B(base), rtol=1e-12)


def test_sensor_maps(base):
    TS, TSi = gn.sensor_map(base), gn.sensor_to_bearing(base)
    np.testing.assert_allclose(TS @ TSi, np.eye(4), atol=1e-12)


def test_rhs_linearises_to_design_model(base):
    """At the centre the nonlinear Jacobian is (A, B(t)); with the 2w ripple averaged, B."""
    Jx, Ju = gn.rhs_jacobian(np.zeros(8), np.zeros(4), 0.0123, base)
    assert rel(Jx, gn.A(base)) < 1e-12
    assert rel(Ju, gn.B_t(base, 0.0123)) < 1e-12
    np.testing.assert_array_equal(gn.rhs(np.zeros(8), np.zeros(4), 0.3, base), np.zeros(8))


def test_rhs_jacobian_against_finite_differences(base):
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)])
    u = rng.uniform(-0.3, 0.3, 4)
    t = 0.0071
    Jx, Ju = gn.rhs_jacobian(x, u, t, base)
    # Central differences; the steps are ~1e-6 of the scale of each variable, so the
    # truncation error ~ step^2 |f'''| is far below the 1e-6 relative tolerance.
    for J, var, step, n in ((Jx, x, np.r_[[1e-9] * 4, [1e-7] * 4], 8), (Ju, u, np.full(4, 1e-6), 4)):
        fd = np.empty((8, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = step[k]
            if n == 8:
                fd[:, k] = (gn.rhs(x + e, u, t, base) - gn.rhs(x - e, u, t, base)) / (2 * step[k])
            else:
                fd[:, k] = (gn.rhs(x, u + e, t, base) - gn.rhs(x, u - e, t, base)) / (2 * step[k])
        assert rel(J, fd) < 1e-6


def test_bearing_force_physics(base):
    """Centred rotor, no control: no force; pushing u_x pulls towards +x; the force grows
    without bound as the gap closes (negative stiffness)."""
    for t in (0.0, 0.001, 0.0042):
        np.testing.assert_allclose(gn.bearing_force([0, 0], [0, 0], t, base), 0, atol=1e-9)
    assert gn.bearing_force([0, 0], [0.1, 0], 0.002, base)[0] > 0
    assert gn.bearing_force([0, 0], [0, 0.1], 0.002, base)[1] > 0
    h = base[PARAMETERS.index("h")]
    f = [gn.bearing_force([s * h, 0], [0, 0], 0.002, base)[0] for s in (0.5, 0.9, 0.99)]
    assert 0 < f[0] < f[1] < f[2]


def test_force_jacobian_numpy_vs_casadi(base):
    fJ = gc.function("bearing_force_jacobian")
    frhs = gc.function("rhs")
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, u, t = rng.uniform(-2e-4, 2e-4, 2), rng.uniform(-0.5, 0.5, 2), rng.uniform(0, 0.01)
        J = gn.bearing_force_jacobian(q, u, t, base)
        assert rel(np.array(fJ(q, u, t, base)), J) < 1e-12
        x = np.r_[rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)]
        uu = rng.uniform(-0.5, 0.5, 4)
        assert rel(np.array(frhs(x, uu, t, base)).ravel(), gn.rhs(x, uu, t, base)) < 1e-12


def test_casadi_names():
    f = gc.function("rhs")
    assert f.name_in() == ["x", "u", "t", "p"] and f.name_out() == ["dx"]
    with pytest.raises(KeyError, match="available"):
        gc.function("nope")


def test_broadcasting_and_shape_errors(base):
    X = np.zeros((3, 5, 8))
    assert gn.rhs(X, np.zeros(4), np.zeros(5), base).shape == (3, 5, 8)
    with pytest.raises(ValueError, match="p must have trailing shape"):
        gn.A(base[:-1])
    with pytest.raises(ValueError, match="x must have trailing shape"):
        gn.rhs(np.zeros(7), np.zeros(4), 0.0, base)


def test_scalar_fast_path_equals_batched_path(base):
    """One unbatched call takes a pure-Python path; it must agree with the array path."""
    rng = np.random.default_rng(7)
    x = np.r_[rng.uniform(-1e-4, 1e-4, 4), rng.uniform(-1e-2, 1e-2, 4)]
    u, t = rng.uniform(-0.5, 0.5, 4), 0.0037
    for name in ("A", "B", "alpha", "beta", "k_p", "k_i", "sensor_to_bearing"):
        f = getattr(gn, name)
        np.testing.assert_allclose(f(base), f(base[None])[0], rtol=1e-14, atol=0)
    np.testing.assert_allclose(gn.B_t(base, t), gn.B_t(base[None], np.array([t]))[0], rtol=1e-14)
    np.testing.assert_allclose(gn.rhs(x, u, t, base), gn.rhs(x[None], u, t, base)[0], rtol=1e-13, atol=1e-300)
    for a, b in zip(gn.rhs_jacobian(x, u, t, base), gn.rhs_jacobian(x[None], u, t, base)):
        np.testing.assert_allclose(a, b[0], rtol=1e-13, atol=1e-300)


def test_closed_gap_gives_inf_not_an_exception(base):
    h = base[PARAMETERS.index("h")]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = gn.bearing_force([h, 0.0], [0.0, 0.0], 0.002, base)
    assert not np.all(np.isfinite(f))


def _alpha_spec_2_1(L_r: float, L_mag: float, R_r: float, sigma: float, w: float) -> float:
    """SPEC 2.1 from the circuit values: tau_r = L_r/R_r, tau_mag = L_mag/R_r."""
    tau_r, tau_mag = L_r / R_r, L_mag / R_r
    sw = sigma * w
    return math.sqrt((1 + (tau_r * sw) ** 2) / (1 + ((tau_r + tau_mag) * sw) ** 2))


@pytest.mark.parametrize("key, factor", [("L_r", 3.0), ("L_mag", 0.4), ("R_r", 2.5), ("R_r", 0.3)])
def test_replace_circuit_value_moves_tau_and_alpha(prototype_params, key, factor):
    """Regression (issue 8, section 5): replace(L_r=...) kept the printed tau_r, so alpha
    did not move in a sweep over the circuit values."""
    p0 = prototype_params
    q = p0.replace(**{key: factor * getattr(p0, key)})
    tau_r = q.L_r / q.R_r if key in ("L_r", "R_r") else p0.tau_r
    tau_mag = q.L_mag / q.R_r if key in ("L_mag", "R_r") else p0.tau_mag
    assert q.tau_r == pytest.approx(tau_r, rel=1e-15) and q.tau_mag == pytest.approx(tau_mag, rel=1e-15)
    a0, a1 = magnetics(p0).alpha, magnetics(q).alpha
    assert abs(a1 - a0) > 1e-3 * a0
    if key == "R_r":  # both time constants recomputed: alpha is SPEC 2.1's of the circuit values
        assert a1 == pytest.approx(_alpha_spec_2_1(q.L_r, q.L_mag, q.R_r, q.sigma, q.w), rel=1e-13)
    else:  # the untouched time constant keeps its printed value
        sw = q.sigma * q.w
        expect = math.sqrt((1 + (tau_r * sw) ** 2) / (1 + ((tau_r + tau_mag) * sw) ** 2))
        assert a1 == pytest.approx(expect, rel=1e-13)


def test_replace_with_tau_given_keeps_it(prototype_params):
    q = prototype_params.replace(L_r=2 * prototype_params.L_r, tau_r=1e-3)
    assert q.tau_r == 1e-3 and q.tau_mag == prototype_params.tau_mag
    q = prototype_params.replace(w=100.0)  # no circuit value changed: printed taus stay
    assert (q.tau_r, q.tau_mag) == (prototype_params.tau_r, prototype_params.tau_mag)


@pytest.mark.parametrize("name", ["tau_r", "w", "h", "a", "gamma"])
def test_huge_parameter_falls_back_to_numpy_not_overflowerror(base, name):
    """Regression (issue 8, section 5): a parameter of 1e300 raised OverflowError from the
    scalar fast path (which caught only ZeroDivisionError). Now it falls back to the array
    path: the result is NumPy's (inf/nan), equal to the batched call, and no exception."""
    p = base.copy()
    p[PARAMETERS.index(name)] = 1e300
    with np.errstate(all="ignore"):
        for fname in ("alpha", "k_p", "A", "B"):
            f = getattr(gn, fname)
            scalar, batched = f(p), f(p[None])[0]
            np.testing.assert_array_equal(scalar, batched)  # NaN == NaN for assert_array_equal
    # An intermediate does overflow (NumPy says so when asked to raise), so the old fast
    # path's OverflowError was reached and the fallback is what this test exercised.
    with np.errstate(over="raise", divide="ignore", invalid="ignore"), pytest.raises(FloatingPointError):
        gn.A(p[None])


def test_generated_header_records_the_series_not_the_patch():
    """Regression (issue 8, section 5): the header recorded SymPy's patch version, so a
    1.14.x patch release made ``mancal derive --check`` fail."""
    import importlib.resources as ir
    import re

    sympy = pytest.importorskip("sympy")
    major, minor = sympy.__version__.split(".")[:2]
    for name in ("numpy_model.py", "casadi_model.py", "audit.py"):
        header = (ir.files("mancal.generated") / name).read_text().split('"""', 2)[1]
        assert f"(SymPy {major}.{minor}.x)" in header, name
        assert not re.search(r"SymPy \d+\.\d+\.\d", header), name  # no patch number
