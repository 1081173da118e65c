"""Stabilizing region of F = [pI, dI] (SPEC 5.3, thesis ch. 6.2)."""
import math

import numpy as np
import pytest

from solver.lyapunov import UnstableError, is_hurwitz
from solver.pd2p import pd2p_gain
from solver.region import plot_region, ray_angles, stabilizing_region, stabilizing_region_loop
from solver.systems import load_system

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
    kw = dict(angles=(-45, 180), step_deg=2.5)
    loop = stabilizing_region_loop(acad, (-4.0, -4.5), **kw)
    bis = stabilizing_region(acad, (-4.0, -4.5), method="bisection", **kw)
    assert (loop.bounded == bis.bounded).all()
    np.testing.assert_array_equal(loop.radii, bis.radii)  # same arithmetic, same midpoints
    assert loop.evaluations == bis.evaluations


def test_crossing_agrees_with_loop_and_brackets_boundary(acad):
    kw = dict(angles=(-45, 180), step_deg=2.5)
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


def test_prototype_region_crossing_vs_bisection():
    try:
        proto = load_system("prototype")
    except Exception as exc:  # the generated model is not there yet in a partial checkout
        pytest.skip(f"prototype model unavailable: {exc}")
    from solver.pd2p import pd2p

    d = pd2p(proto)
    assert d.ok, d.message
    kw = dict(angles=(-45, 180), step_deg=15.0)
    cr = stabilizing_region(proto, (d.p, d.d), **kw)
    bis = stabilizing_region(proto, (d.p, d.d), method="bisection", **kw)
    assert (cr.bounded == bis.bounded).all()
    b = cr.bounded
    np.testing.assert_allclose(cr.radii[b], bis.radii[b], atol=2 * cr.tol, rtol=1e-9)
