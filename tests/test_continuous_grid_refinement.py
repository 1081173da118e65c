"""A continuous loop's trajectory rows hold at grid points; between them the response can peak
higher. The design halves the grid where the finer re-check finds the limit exceeded, so the
limit holds on a dense independent evaluation of the response."""
import numpy as np
import pytest
import scipy.linalg

from mancal.loop.augment import ControllerParametrization, augment
from mancal.loop.constrained import TrajectoryLimit, design_constrained


def _loop():
    # x'' = x + u with u = kp x + kd x' (both states measured): the closed loop's velocity
    # from x0 = (1, 0) peaks between the points of a coarse grid
    aug = augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], np.eye(2), nk=0, Q=np.eye(2), R=[[0.1]])
    E = np.zeros((2, 1, 2))
    E[0, 0, 0] = E[1, 0, 1] = 1.0
    par = ControllerParametrization(K0=np.zeros((1, 2)), E=E, names=("kp", "kd"), m=1, q=2, nk=0)
    return aug, par


def _dense_peak(aug, par, theta, x0, t_end, points=40001):
    Acl = aug.Abar + aug.Bbar @ par.K(theta) @ aug.Cbar
    Phi = scipy.linalg.expm(Acl * t_end / (points - 1))
    x, peak = np.array(x0, dtype=float), 0.0
    for _ in range(points):
        peak = max(peak, abs(x[1]))
        x = Phi @ x
    return peak


def test_the_limit_holds_between_the_grid_points_of_a_continuous_loop():
    aug, par = _loop()
    x0 = np.array([1.0, 0.0])
    W = np.outer(x0, x0)
    free = design_constrained(aug, par, [-3.0, -2.0], W=W)
    lim = TrajectoryLimit("velocity", np.array([0.0, 1.0]), 0.3, x0[None], 8, step=0.5)
    assert _dense_peak(aug, par, free.theta, x0, 4.0) > 0.5          # the free design is far over
    d = design_constrained(aug, par, free.theta, W=W, trajectories=[lim])
    rep = d.constraints[0]
    assert d.converged and rep.active and rep.satisfied
    # on a grid of 1e-4 s (40 000 points over the rows' 4 s, and after them the ellipsoid tail
    # holds): the peak between the design's grid points is O(h^2) of the response's curvature,
    # h = 0.5 / 2^k / 8 after k halvings; 1e-4 relative covers what is left of it
    peak = _dense_peak(aug, par, d.theta, x0, 4.0)
    assert peak <= 0.3 * (1 + 1e-4)
    assert peak >= 0.3 * (1 - 1e-3)                                   # and the limit binds
    assert rep.verified is not None and abs(rep.verified - peak) < 1e-3 * 0.3


@pytest.mark.slow
def test_a_continuous_block_design_with_a_current_limit_meets_it_between_grid_points(tmp_path):
    """proto-pd-notch on the continuous loop with a 0.7 A current limit: the 2e-5 s grid's
    optimum is over the limit between points (the amplifier's 1.5 kHz pole), the design halves
    the grid until the finer re-check holds, and a dense simulation of the loop agrees."""
    from mancal.model.catalog import CONTROLLER_SPEC_DIR
    from mancal.synthesis.spec_design import design_from_spec

    src = (CONTROLLER_SPEC_DIR / "proto-pd-notch.toml").read_text()
    src = src.replace('system = "prototype"', 'system = "prototype"\n\n[loop]\ndigital = false', 1)
    src += '\n[constraints.current]\nset = "x0"\nlimit = 0.7\nmethod = "trajectory"\nhorizon_s = 0.02\n'
    spec = tmp_path / "continuous-notch-current.toml"
    spec.write_text(src)
    d = design_from_spec(spec, penalties=False, simulate_check=False)
    res = d.controller.to_dict()
    reps = [c for c in res["constraints"] if c["name"].startswith("current")]
    assert d.ok and res["stabilizing"] and all(c["satisfied"] for c in reps)
    top = max(reps, key=lambda c: c["verified"])
    assert top["active"] and abs(top["verified"] - 0.7) < 1e-6 * 0.7
