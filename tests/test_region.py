"""Stabilizing region of F = [pI, dI] (SPEC 5.3, thesis ch. 6.2)."""
import math

import numpy as np
import pytest

import mancal.analysis.region as region_module
from mancal.linalg.lyapunov import UnstableError, is_hurwitz
from mancal.laws.pd2p import pd2p_gain
from mancal.analysis.region import ray_angles, stabilizing_region, stabilizing_region_loop
from mancal.analysis.region_crossing import (
    _complex_form,
    _hurwitz_from_coefficients,
    _pencil_charpoly,
    _second_order_blocks,
)
from mancal.model.systems import load_system
from mancal.plot.region import plot_region

# q'' = -k q + u with F = [p, d]: s^2 - d s + (k - p), stable iff d < 0 and p < k.
K = 2.0
OSC = (np.array([[0.0, 1.0], [-K, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


@pytest.fixture(scope="module")
def acad():
    return load_system("academic")


def test_ray_angles_thesis_grid():
    a = ray_angles()
    assert a.size == 1801 and a[0] == -45.0 and a[-1] == 180.0
    with pytest.raises(ValueError, match="angles"):
        ray_angles((10, 0))
    with pytest.raises(ValueError, match="step_deg"):
        ray_angles((0, 10), 0)


@pytest.mark.parametrize("method", ["crossing", "bisection"])
def test_analytic_region(method):
    # From (p, d) = (0, -1): the boundary is p = k (real root through 0) and d = 0 (pair through
    # the imaginary axis), so along angle theta the distance is min(k / cos, 1 / sin) where positive.
    reg = stabilizing_region(OSC, (0.0, -1.0), angles=(-80, 260), step_deg=10.0, method=method)
    th = np.deg2rad(reg.angles_deg)
    with np.errstate(divide="ignore"):
        cands = np.stack([np.where(np.cos(th) > 1e-12, K / np.cos(th), np.inf),
                          np.where(np.sin(th) > 1e-12, 1.0 / np.sin(th), np.inf)])
    expect = cands.min(axis=0)
    expect[expect > reg.max_radius] = np.inf
    assert (reg.bounded == np.isfinite(expect)).all()
    b = reg.bounded
    np.testing.assert_allclose(reg.radii[b], expect[b], atol=reg.tol)
    assert np.isnan(reg.points[~b]).all() and reg.n_unbounded == (~b).sum() > 0


def test_batched_bisection_equals_loop_port(acad):
    kw = {"angles": (-45, 180), "step_deg": 2.5}
    loop = stabilizing_region_loop(acad, (-4.0, -4.5), **kw)
    bis = stabilizing_region(acad, (-4.0, -4.5), method="bisection", **kw)
    assert (loop.bounded == bis.bounded).all()
    np.testing.assert_array_equal(loop.radii, bis.radii)  # same arithmetic, same midpoints
    assert loop.evaluations == bis.evaluations


def test_crossing_agrees_with_loop_and_brackets_boundary(acad):
    kw = {"angles": (-45, 180), "step_deg": 2.5}
    loop = stabilizing_region_loop(acad, (-4.0, -4.5), **kw)
    cr = stabilizing_region(acad, (-4.0, -4.5), **kw)
    assert (loop.bounded == cr.bounded).all()
    b = cr.bounded
    np.testing.assert_allclose(cr.radii[b], loop.radii[b], atol=cr.tol)
    assert cr.evaluations < loop.evaluations / 5
    # Independent check: just inside each point is stable, just outside is not.
    u = np.stack([np.cos(np.deg2rad(cr.angles_deg)), np.sin(np.deg2rad(cr.angles_deg))], 1)
    for r, uu in zip(cr.radii[b], u[b]):
        inside = cr.center + r * uu
        outside = cr.center + (r + cr.tol) * uu
        assert is_hurwitz(acad.A + acad.B @ pd2p_gain(*inside, 4))
        assert not is_hurwitz(acad.A + acad.B @ pd2p_gain(*outside, 4))


def test_region_contains_optimum_and_excludes_open_loop(acad):
    reg = stabilizing_region(acad, (-4.0, -4.5), step_deg=1.0)
    # The ray towards the PD2p optimum (-3.6959, -4.3791) reaches past it.
    v = np.array([-3.6959, -4.3791]) - reg.center
    ang = math.degrees(math.atan2(v[1], v[0]))
    k = np.argmin(np.abs(reg.angles_deg - ang))
    assert reg.radii[k] > np.hypot(*v)
    # The ray towards (0, 0) (open loop, unstable) stops before it.
    ang0 = math.degrees(math.atan2(4.5, 4.0))
    k0 = np.argmin(np.abs(reg.angles_deg - ang0))
    assert reg.radii[k0] < np.hypot(4.0, 4.5)


def test_default_center_is_pd2p_optimum(acad):
    reg = stabilizing_region(acad, angles=(0, 90), step_deg=45.0)
    np.testing.assert_allclose(reg.center, [-3.6959, -4.3791], atol=5e-5)


def test_bad_inputs(acad):
    with pytest.raises(UnstableError, match="does not stabilize"):
        stabilizing_region(acad, (0.0, 0.0))
    with pytest.raises(ValueError, match="center must be two finite numbers"):
        stabilizing_region(acad, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="method must be"):
        stabilizing_region(acad, (-4, -4.5), method="newton")
    with pytest.raises(ValueError, match="tol must be a positive"):
        stabilizing_region(acad, (-4, -4.5), tol=0)
    with pytest.raises(ValueError, match="scale must be a number > 1"):
        stabilizing_region(acad, (-4, -4.5), scale=1.0)


def test_plot_writes_png_and_svg(acad, tmp_path):
    reg = stabilizing_region(acad, (-4.0, -4.5), step_deg=5.0)
    files = plot_region(reg, tmp_path / "fig.png", marks={"optimum": (-3.6959, -4.3791)})
    assert [f.suffix for f in files] == [".png", ".svg"]
    assert all(f.stat().st_size > 1000 for f in files)
    d = reg.to_dict()
    assert d["unbounded_rays"] == reg.n_unbounded and len(d["points"]) == reg.angles_deg.size


def test_prototype_region_crossing_vs_loop():
    try:
        proto = load_system("prototype")
    except (ImportError, OSError, ValueError) as exc:  # no generated model in a partial checkout
        pytest.skip(f"prototype model unavailable: {exc}")
    from mancal.laws.pd2p import pd2p

    d = pd2p(proto)
    assert d.ok, d.message
    # Rays through both kinds of boundary: -45..0 deg end on p = const (a real eigenvalue
    # through -margin), 0.25..175 deg on d = const (the x/y pairs of complex eigenvalues).
    kw = {"angles": (-45, 180), "step_deg": 11.25}
    loop = stabilizing_region_loop(proto, (d.p, d.d), **kw)
    cr = stabilizing_region(proto, (d.p, d.d), **kw)
    assert cr.fallback_rays == 0 and cr.evaluations <= 2 * cr.angles_deg.size + 3
    assert (loop.bounded == cr.bounded).all() and loop.n_unbounded == 1  # along d = const, p -> -inf
    b = cr.bounded
    np.testing.assert_allclose(cr.radii[b], loop.radii[b], atol=cr.tol)
    u = np.stack([np.cos(np.deg2rad(cr.angles_deg)), np.sin(np.deg2rad(cr.angles_deg))], 1)
    for r, uu in zip(cr.radii[b], u[b]):
        assert is_hurwitz(proto.A + proto.B @ pd2p_gain(*(cr.center + r * uu), 8))
        assert not is_hurwitz(proto.A + proto.B @ pd2p_gain(*(cr.center + (r + cr.tol) * uu), 8))


# --- the polynomial locator of method="crossing" ---------------------------------------------

@pytest.mark.parametrize("complex_coefficients", [False, True])
def test_hurwitz_from_coefficients_matches_roots(complex_coefficients):
    # Independent check: polynomials built from known roots (numpy.poly), some stable, some not.
    rng = np.random.default_rng(7)
    for N in range(1, 9):
        roots = rng.standard_normal((300, N)) - 0.6 + 2j * rng.standard_normal((300, N))
        if not complex_coefficients:
            # Real polynomials: conjugate pairs, and one real root when N is odd.
            h = N // 2
            roots = np.concatenate([roots[:, :h], roots[:, :h].conj(), roots[:, h:N - h].real], axis=1)
        a = np.array([np.poly(r) for r in roots]).T
        a = a.real if not complex_coefficients else a
        stable, r = _hurwitz_from_coefficients(a)
        truth = (roots.real < 0).all(axis=1)
        clear = np.abs(roots.real).min(axis=1) > 1e-6  # not decided by rounding
        assert r.shape == (N, roots.shape[0])
        assert (stable == truth)[clear].all()
        assert 0 < truth.mean() < 1  # both cases are exercised
        np.testing.assert_array_equal(stable, (r > 0).all(axis=0))
        if not complex_coefficients:
            # For real polynomials r is the Routh column Delta_i / Delta_{i-1} (Hurwitz
            # determinants from the Hurwitz matrix H[i, j] = a[2j - i + 1]).
            for col in range(5):
                H = np.zeros((N, N))
                for i in range(N):
                    for j in range(N):
                        if 0 <= 2 * j - i + 1 <= N:
                            H[i, j] = a[2 * j - i + 1, col]
                dets = np.array([np.linalg.det(H[:i, :i]) for i in range(1, N + 1)])
                np.testing.assert_allclose(r[:, col], dets / np.concatenate([[1.0], dets[:-1]]), rtol=1e-8)


@pytest.mark.parametrize("q,cplx", [(1, False), (2, False), (4, False), (1, True), (2, True), (3, True)])
def test_pencil_charpoly_matches_eigenvalues(q, cplx):
    rng = np.random.default_rng(q + 10 * cplx)
    K0, D0, B2 = (rng.standard_normal((q, q)) + (1j * rng.standard_normal((q, q)) if cplx else 0) for _ in range(3))
    C = _pencil_charpoly(K0, D0, B2)
    assert C.shape == (2 * q + 1, q + 1, q + 1) and C[2 * q, 0, 0] == 1
    for p, d in ((0.7, -1.3), (-2.0, 0.4)):
        coef = np.einsum("kij,i,j->k", C, p ** np.arange(q + 1), d ** np.arange(q + 1))[::-1]
        A = np.block([[np.zeros((q, q)), np.eye(q)], [K0 + p * B2, D0 + d * B2]])
        np.testing.assert_allclose(coef, np.poly(np.linalg.eigvals(A)), rtol=1e-10, atol=1e-10)


def _isotropic_plant(h: int, seed: int):
    """Second-order plant whose blocks are [[X, -Y], [Y, X]] (an isotropic rotor in x, y)."""
    rng = np.random.default_rng(seed)

    def xy(scale, split):
        X, Y = scale * rng.standard_normal((h, h)), split * rng.standard_normal((h, h))
        return np.block([[X, -Y], [Y, X]])

    m = 2 * h
    A = np.block([[np.zeros((m, m)), np.eye(m)], [xy(100.0, 1.0), xy(1.0, 0.01)]])
    B = np.vstack([np.zeros((m, m)), xy(1.0, 0.05) + 3.0 * np.eye(m)])
    return A, B, np.eye(2 * m), np.eye(m)


def test_complex_form_of_isotropic_plant(acad):
    A, B, _, _ = _isotropic_plant(2, 1)
    blocks = _second_order_blocks(A, B)
    Kc, Dc, _ = _complex_form(blocks)
    assert Kc.shape == (2, 2) and np.iscomplexobj(Kc)
    Ac = np.block([[np.zeros((2, 2)), np.eye(2)], [Kc, Dc]])
    ev_c = np.linalg.eigvals(Ac)
    expect = np.sort_complex(np.concatenate([ev_c, ev_c.conj()]))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), expect, rtol=1e-10)
    # The academic plant is second-order but not isotropic; a plant not in [[0, I], [., .]]
    # form has no pencil at all.
    assert _complex_form(_second_order_blocks(acad.A, acad.B)) is None
    A2 = A.copy()
    A2[0, 0] = 1e-3
    assert _second_order_blocks(A2, B) is None


def test_isotropic_plant_region_agrees_with_loop():
    plant = _isotropic_plant(1, 4)
    center = (-200.0, -5.0)
    kw = {"angles": (-45, 180), "step_deg": 7.5}
    loop = stabilizing_region_loop(plant, center, **kw)
    cr = stabilizing_region(plant, center, **kw)
    assert cr.polynomial_tests > 0 and cr.fallback_rays == 0  # the complex locator found them all
    assert (loop.bounded == cr.bounded).all() and cr.bounded.any()
    b = cr.bounded
    np.testing.assert_allclose(cr.radii[b], loop.radii[b], atol=cr.tol)


def test_plant_without_pencil_uses_eigenvalue_bisection(acad):
    # A11 != 0: no second-order pencil; "crossing" must still give the thesis's answer.
    A = acad.A.copy()
    A[0, 1] = 0.1
    plant = (A, acad.B, acad.Q, acad.R)
    kw = {"angles": (-45, 180), "step_deg": 15.0}
    cr = stabilizing_region(plant, (-4.0, -4.5), **kw)
    bis = stabilizing_region(plant, (-4.0, -4.5), method="bisection", **kw)
    assert cr.polynomial_tests == 0 and cr.fallback_rays == cr.angles_deg.size
    np.testing.assert_array_equal(cr.radii, bis.radii)


def test_wrong_locator_is_caught_and_bisected(acad, monkeypatch):
    # Sabotage the polynomial locator on every other ray: the eigenvalue check must reject
    # those brackets and the fallback bisection must still give the loop's boundary.
    real_locate = region_module.locate_crossings

    def bad_locate(*args, **kwargs):
        t, bounded, levels = real_locate(*args, **kwargs)
        t = t.copy()
        t[::2] *= 1.01
        return t, bounded, levels

    monkeypatch.setattr(region_module, "locate_crossings", bad_locate)
    kw = {"angles": (-45, 180), "step_deg": 5.0}
    cr = stabilizing_region(acad, (-4.0, -4.5), **kw)
    loop = stabilizing_region_loop(acad, (-4.0, -4.5), **kw)
    assert cr.fallback_rays >= (cr.bounded[::2]).sum() > 0
    assert (loop.bounded == cr.bounded).all()
    b = cr.bounded
    np.testing.assert_allclose(cr.radii[b], loop.radii[b], atol=cr.tol)
