"""Flexible rotors from ROSS: the modal plant, a non-collocated design, and ROSS's own response."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

pytest.importorskip("ross")

from mancal.errors import ArgumentError, ParameterError  # noqa: E402
from mancal.interop.ross import (BearingCoefficients, channel_controller, comparison_figure,  # noqa: E402
                                 design_filtered_pd, example_rotor, ross_synchronous_response, rotor_plant,
                                 synchronous_response, to_ross_bearing)

# Round numbers for the plant tests; the shipped 8-pole bearing (k_s = 1.853e6 N/m, k_i = 428 N/A
# per axis, derived) is used through its model package in test_shipped_bearing_on_the_example_rotor.
K_S, K_I = 1.0e6, 200.0


def _bearings(nodes):
    return [BearingCoefficients(n, np.diag([K_S, K_S]), np.diag([K_I, K_I])) for n in nodes]


@pytest.fixture(scope="module")
def noncollocated():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    return ex, rotor_plant(ex.rotor, 0.0, _bearings(ex.bearing_nodes), ex.sensor_nodes, max_frequency=1500.0)


@pytest.fixture(scope="module")
def design(noncollocated):
    return design_filtered_pd(noncollocated[1])


def test_modal_truncation_keeps_the_low_modes(noncollocated):
    ex, plant = noncollocated
    assert plant.unstable == 4                     # x, y translation and tilt, each unstable
    full, _ = plant.full_order()
    # The unstable rigid-body eigenvalues of the truncated and the full plant agree: the dropped
    # modes are above 2 kHz, the rigid-body ones below 30 Hz.
    lam_r = np.sort(np.linalg.eigvals(plant.system.A).real)[-4:]
    lam_f = np.sort(np.linalg.eigvals(full.A).real)[-4:]
    np.testing.assert_allclose(lam_r, lam_f, rtol=1e-3)
    assert "dropped" in plant.truncation and plant.dropped > 1500.0


def _x_modes(plant, pairs: int):
    """``(frequency in Hz, x of every node)`` of the first ``pairs`` mode pairs of ``K_t``.

    The rotor is axially symmetric: every frequency is a double eigenvalue (an x and a y mode)
    and the solver may return any basis of that plane; the x mode is the combination with no y
    motion, the null vector of the pair's y rows (lateral DOFs are x, y, alpha, beta per node).
    """
    import scipy.linalg as sla

    lam, Phi = sla.eigh(plant.matrices["K_t"], plant.matrices["M"])
    out = []
    for k in range(0, 2 * pairs, 2):
        assert lam[k + 1] - lam[k] <= 1e-6 * abs(lam[k])
        pair = Phi[:, k:k + 2]
        c = np.linalg.svd(pair[1::4])[2][-1]
        out.append((math.copysign(math.sqrt(abs(lam[k])), lam[k]) / (2 * math.pi), (pair @ c)[0::4]))
    return out


def test_which_bending_modes_have_a_node_between_bearing_and_sensor(noncollocated):
    """The sensors are outboard of the bearings: the first two bending modes (72 and 146 Hz here)
    move bearing and sensor the same way; the third and fourth (318 and 411 Hz) have a node
    between them, so the sensor sees them with the opposite sign (the non-collocated case).
    Both ends alike (the rotor is symmetric)."""
    ex, plant = noncollocated
    modes = _x_modes(plant, 6)
    assert [f < 0 for f, _ in modes] == [True, True, False, False, False, False]  # 2 unstable pairs
    for (b, s) in zip(ex.bearing_nodes, ex.sensor_nodes):
        split = [bool(np.sign(v[b]) != np.sign(v[s])) for _, v in modes[2:]]
        assert split == [False, False, True, True], [(round(f), sp) for (f, _), sp in zip(modes[2:], split)]
        for _, v in modes[2:]:
            assert abs(v[b]) > 1e-2 * np.abs(v).max() and abs(v[s]) > 1e-2 * np.abs(v).max()


def test_noncollocated_design_stabilizes_full_order(design):
    assert design.converged
    assert design.cost < design.start_cost
    assert design.abscissa < 0
    assert design.full_order_abscissa < 0          # no spillover from the dropped modes
    kp, kd = design.theta[0], design.theta[1]
    assert kp < -K_S / K_I                          # net restoring stiffness
    assert kd < 0


def test_ross_coefficients_equal_mancal_at_the_table():
    import control

    w = np.linspace(10.0, 3000.0, 12)
    K = control.tf([-2.0, -5000.0], [1e-4, 1.0])
    b = _bearings([2])[0]
    amb = to_ross_bearing(b, K, w)
    assert float(amb.ks) == pytest.approx(-K_S, rel=1e-12)
    assert float(amb.ki) == pytest.approx(K_I, rel=1e-12)
    Kjw = np.array([complex(K(1j * x)) for x in w])
    # ROSS's restoring k_eq = k_s(ROSS) + k_i Re C, C = -K: exactly mancal's -(k_s + k_i K)
    np.testing.assert_allclose(amb.kxx, -K_S - K_I * Kjw.real, rtol=1e-9)
    np.testing.assert_allclose(amb.cxx, -K_I * Kjw.imag / w, rtol=1e-9)  # ROSS goes through |C| and arg C


def test_anisotropic_bearing_cannot_be_exported():
    import control

    b = BearingCoefficients(2, np.diag([K_S, 2 * K_S]), np.diag([K_I, K_I]))
    with pytest.raises(ArgumentError, match="isotropic"):
        to_ross_bearing(b, control.tf([1.0], [1.0]), [1.0, 2.0])


def test_synchronous_response_matches_ross(tmp_path):
    """The collocated design exported to ROSS: ROSS's run_freq_response against mancal's loop.

    ROSS tabulates the AMB coefficients and reads them back through a smoothing spline (scipy
    UnivariateSpline, default s = number of points), which misses its own table points by up to
    1e-3 relative; near the lightly damped bending resonances that changes the response by
    factors. So the comparison uses ROSS's AMB coefficients exactly at each frequency (ROSS's
    transfer matrix of the rotor with them), and the tabulated path is checked to be the worse.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor(collocated=True)
    bearings = _bearings(ex.bearing_nodes)
    plant = rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)
    d = design_filtered_pd(plant)
    assert d.full_order_abscissa < 0
    import control

    K = channel_controller(d.controller, 0)
    table = np.linspace(2 * math.pi * 2, 2 * math.pi * 400, 1201)
    w = table[::50]
    H_m = synchronous_response(plant.matrices, [K, K], ex.rotor, w, ex.bearing_nodes[0], ex.bearing_nodes[0])
    ambs = [to_ross_bearing(b, control.ss2tf(K), table) for b in bearings]
    H_r = ross_synchronous_response(ex.rotor, ambs, w, ex.bearing_nodes[0], ex.bearing_nodes[0])
    rel = np.abs(H_m - H_r) / np.abs(H_r)
    # Two formulations of one loop (state space vs ROSS's dynamic stiffness) with the same
    # coefficients: agreement to the conditioning of the lightly damped resonances.
    assert rel.max() < 1e-7
    # ROSS's own tabulated path (smoothing spline) is far off near the resonances: a finding.
    H_t = ross_synchronous_response(ex.rotor, ambs, w, ex.bearing_nodes[0], ex.bearing_nodes[0], tabulated=True)
    assert np.max(np.abs(H_t - H_r) / np.abs(H_r)) > 100 * rel.max()
    fig = comparison_figure(w, H_m, H_r, title="example rotor, collocated filtered PD")
    out = tmp_path / "ross_comparison.png"
    fig.savefig(out)
    assert out.stat().st_size > 10_000


def test_bad_inputs():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    with pytest.raises(ParameterError, match="sensor node 99"):
        rotor_plant(ex.rotor, 0.0, _bearings(ex.bearing_nodes), (0, 99), modes=6)
    with pytest.raises(ArgumentError, match="exactly one"):
        rotor_plant(ex.rotor, 0.0, _bearings(ex.bearing_nodes), ex.sensor_nodes)
    with pytest.raises(ParameterError, match="stiffness"):
        BearingCoefficients(2, np.eye(3), np.eye(2))


def test_shipped_bearing_on_the_example_rotor(tmp_path):
    """The 8-pole bearings of a generated model package on the ROSS rotor: coefficients and design."""
    import mancal
    from mancal.cli.main import main
    from mancal.derive.topology import derive_topology
    from mancal.interop.ross import bearing_coefficients
    from mancal.model.topology import load_topology

    out = tmp_path / "eight"
    assert main(["derive", "--topology", "eight_pole_rotor", "--out", str(out)]) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    bearings = bearing_coefficients(mancal.load_system(out), ex.bearing_nodes)
    figs = derive_topology(load_topology("eight_pole")).evaluate()
    for b in bearings:                               # the package's figures are the derivation's
        np.testing.assert_allclose(b.stiffness, figs.stiffness, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(b.current_gain, figs.current_gain, rtol=1e-12, atol=1e-9)
    plant = rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)
    d = design_filtered_pd(plant)
    assert d.converged and d.abscissa < 0 and d.full_order_abscissa < 0
    with pytest.raises(ArgumentError, match="one ROSS node per bearing"):
        bearing_coefficients(mancal.load_system(out), [2])


def test_importing_ross_prints_nothing():
    """ROSS's dependencies print a REFPROP banner from C on their first import; a command's
    output must not carry it (checked in a fresh process, where the import is the first)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", "from mancal.interop.ross_plant import import_ross; import_ross()"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and "REFPROP" not in out.stderr
