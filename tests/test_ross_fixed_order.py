"""The observer controller per bearing plane on the ROSS example rotor, checked independently of
the design's own evaluations: python-control's damping of the closed loop built from the
exported controller, the untruncated plant, and the sensitivity on a dense frequency grid."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from mancal.errors import ArgumentError, NumericalError
from mancal.interop.ross_fixed_order import plane_symmetry
from mancal.linalg.bilinear import tustin_to_continuous
from mancal.loop.controller import controller_from_dict, discretize_controller

control = pytest.importorskip("control")


def _rotor(speed: float = 0.0):
    pytest.importorskip("ross")
    from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # ROSS's own deprecation chatter
        ex = example_rotor()
    brg = [BearingCoefficients(n, np.diag([1e6, 1e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    return rotor_plant(ex.rotor, speed, brg, ex.sensor_nodes, max_frequency=1500.0)


@pytest.fixture(scope="module")
def rotor():
    return _rotor()


@pytest.fixture(scope="module", params=[None, 20], ids=["full-order", "20-per-plane"])
def designed(rotor, request):
    """The full observer order per plane (24), and its modal truncation to 20 states."""
    from mancal.interop.ross_fixed_order import design_damping_controller

    return rotor, design_damping_controller(rotor, states_per_plane=request.param)


def _sampled(system, positions, ctl):
    """The sampled realistic plant of ``system`` as a python-control system (ZOH and delay)."""
    from mancal.loop.plant import realistic_plant
    from mancal.loop.sampled import sampled_plant

    sp = sampled_plant(realistic_plant(system, ctl.loop, positions=positions), ctl.loop.digital)
    return control.ss(sp.A, sp.B, sp.C, np.zeros((sp.q, sp.m)), sp.Ts)


def _closed(plant, ctl):
    """The loop closed with the exported controller's discrete realization (``u = K y``)."""
    d = ctl.discrete
    K = control.ss(d.A, d.B, d.C, d.D, d.Ts)
    return control.feedback(plant, K, sign=+1), K


@pytest.mark.slow
def test_every_mode_is_damped_on_the_truncated_and_the_full_plant(designed):
    """python-control's ``damp`` (zeta from log z / dt) on the loop closed with the exported
    discrete controller agrees with the design's least damping ratio, and the same controller on
    the untruncated 52-mode plant keeps zeta >= 0.05: the dropped modes (from 2.4 kHz) do not
    spill over. The agreement is held to 1e-6: two eigen-solves of a loop whose eigenvalues
    have condition numbers below 1e6 (the two loops' realizations differ only in state order)."""
    flex, d = designed
    assert d.meets and d.controller.nk == sum(d.states_per_plane) and d.states_per_plane[0] <= 24
    cl, _ = _closed(_sampled(flex.system, flex.positions, d.controller), d.controller)
    _, zeta, _ = control.damp(cl, doprint=False)
    assert abs(float(zeta.min()) - d.min_zeta) < 1e-6
    assert zeta.min() >= d.zeta
    full, Cpos = flex.full_order()
    clf, _ = _closed(_sampled(full, Cpos, d.controller), d.controller)
    _, zf, _ = control.damp(clf, doprint=False)
    assert np.max(np.abs(clf.poles())) < 1 and zf.min() >= d.zeta
    assert abs(float(zf.min()) - d.full_order_min_zeta) < 1e-6


@pytest.mark.slow
def test_sensitivity_peaks_on_a_dense_grid_agree_with_the_certified_ones(designed):
    """``S = (I - G K)^-1`` at the sensor point, from python-control's frequency response on
    20000 log-spaced points up to Nyquist: never above the certified peak (which is certified
    to 1e-10 relative; 1e-8 allows for the two evaluations' rounding), and within 1 % of it (a
    grid step of 0.05 % in frequency, peaks of damping 0.06 or more). Every peak is in zone A/B."""
    flex, d = designed
    G = _sampled(flex.system, flex.positions, d.controller)
    _, K = _closed(G, d.controller)
    S = control.feedback(control.ss([], [], [], np.eye(G.noutputs), G.dt), G * K, sign=+1)
    w = np.logspace(-1, np.log10(np.pi / G.dt) - 1e-9, 20000)
    resp = S.frequency_response(w)
    H = np.moveaxis(np.asarray(resp.magnitude * np.exp(1j * resp.phase)), -1, 0)
    sigma = np.linalg.svd(H, compute_uv=False)[:, 0]
    diag = np.abs(np.diagonal(H, axis1=1, axis2=2))
    sens = d.sensitivity
    for k, peak in enumerate(sens.peaks):
        assert diag[:, k].max() <= peak * (1 + 1e-8) and diag[:, k].max() >= 0.99 * peak
    assert sigma.max() <= sens.mimo_peak * (1 + 1e-8) and sigma.max() >= 0.99 * sens.mimo_peak
    assert max(sens.peaks + (sens.mimo_peak,)) < 4.0 and d.mimo_zone in "AB"


@pytest.mark.slow
def test_price_against_the_lqg_reference_and_the_export(designed):
    """The cost is bounded below by the full-state optimum, the price is the computed ratio,
    and the controller's JSON form gives back the same discrete realization (to the 17
    significant digits JSON keeps)."""
    _, d = designed
    p = d.price
    assert p.J_fixed >= p.J_state_feedback and p.ratio == pytest.approx(p.J_fixed / p.J_lqg, rel=1e-14)
    assert p.fixed_order == d.controller.nk and p.full_order == 48
    back = controller_from_dict(d.controller.to_dict())
    for a, b in zip((back.discrete.A, back.discrete.B, back.discrete.C), (d.controller.discrete.A,
                                                                        d.controller.discrete.B,
                                                                        d.controller.discrete.C)):
        np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15 * np.abs(b).max())
    assert str(round(d.min_zeta, 4)) in d.sentence()


@pytest.mark.slow
def test_a_spinning_rotor_is_refused_naming_the_coupling():
    """Gyroscopics couple the planes: the per-plane structure does not apply and says so."""
    from mancal.interop.ross_fixed_order import design_damping_controller

    with pytest.raises(NumericalError, match="planes couple"):
        design_damping_controller(_rotor(speed=500.0))


def test_bad_targets_are_refused():
    from mancal.interop.ross_fixed_order import design_damping_controller

    with pytest.raises(ArgumentError, match="zeta"):
        design_damping_controller(None, zeta=1.5)            # checked before the plant is used
    with pytest.raises(ArgumentError, match="observer_damping"):
        design_damping_controller(None, zeta=0.1, observer_damping=0.05)


def test_tustin_inverse_undoes_the_bilinear_discretization():
    """A random stable 5-state, 2 x 3 controller: the round trip through discretize_controller's
    Tustin form is exact to rounding (relative 1e-10: the inverse solves with A + I, whose
    condition number is below 1e3 here)."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((5, 5)) - 4 * np.eye(5)
    B, C, D = rng.standard_normal((5, 3)), rng.standard_normal((2, 5)), rng.standard_normal((2, 3))
    dc = discretize_controller(A, B, C, D, 0.05, "tustin")
    for x, y in zip(tustin_to_continuous(dc.A, dc.B, dc.C, dc.D, 0.05), (A, B, C, D)):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10 * np.abs(y).max())


def test_plane_symmetry_finds_the_sign_flips_and_refuses_another_plant():
    rng = np.random.default_rng(5)
    nm = 3
    A0 = rng.standard_normal((2 * nm + 2, 2 * nm + 2))
    B0, C0 = rng.standard_normal((2 * nm + 2, 2)), rng.standard_normal((2, 2 * nm + 2))
    t = np.r_[1.0, -1.0, -1.0, 1.0, -1.0, -1.0, 1.0, 1.0]
    T = np.diag(t)
    np.testing.assert_array_equal(plane_symmetry(A0, B0, C0, T @ A0 @ T, T @ B0, C0 @ T, nm), t)
    assert plane_symmetry(A0, B0, C0, T @ A0 @ T + 1e-3, T @ B0, C0 @ T, nm) is None


@pytest.mark.slow
@pytest.mark.parametrize("precision, tol", [("double", 1e-12), ("float", 1e-4)])
def test_the_exported_c_follows_the_recursion_in_its_own_loop(designed, tmp_path, precision, tol):
    """The controller through the embedded C path (strict C99): on the readings of its own
    closed loop (the first modal coordinate released from 10 um; the controller alone is not
    stable, spectral radius just above 1, so a random walk of readings would grow), the
    compiled commands follow the Python recursion (delay line included) to 1e-12 of the peak
    command in double and 1e-4 in float, the bounds the other kinds are held to (measured here:
    1e-15 and 1.8e-6; the modal realization has two products per state)."""
    from mancal.embedded import compile_controller, embedded_plan, find_c_compiler

    if find_c_compiler() is None:
        pytest.skip("no C compiler (gcc, cc, clang) on PATH")
    _, d = designed
    loop, dc = d.loop, d.controller.discrete
    Phi = loop.Abar + loop.Bbar @ d.K @ loop.Cbar
    x = np.zeros(Phi.shape[0])
    x[0] = 1e-5
    Y = []
    for _ in range(3000):
        Y.append(loop.Cbar[:loop.q] @ x)
        x = Phi @ x
    Y = np.array(Y)
    c = compile_controller(embedded_plan(d.controller), tmp_path, precision=precision, name=f"ross_{precision}")
    c.reset()
    U = c.run(Y)
    z, line, ref = np.zeros(dc.nk), [np.zeros(dc.D.shape[0])] * dc.delay_samples, []
    for y in Y:
        line.append(dc.C @ z + dc.D @ y)
        z = dc.A @ z + dc.B @ y
        ref.append(line.pop(0))
    ref = np.array(ref)
    assert np.max(np.abs(U - ref)) <= tol * np.max(np.abs(ref))


def test_modal_realization_keeps_the_transfer_matrix():
    """A random 7-state, 3 x 2 system (three complex pairs, one real eigenvalue): the block-
    diagonal realization's frequency response equals the original's at five points on the unit
    circle to 1e-9 relative (the eigenvector basis has condition number 33 here and the
    resolvent norms below 50: rounding stays near 1e-13), and A_m has at most two nonzeros per row."""
    from mancal.interop.ross_fixed_order import modal_realization

    rng = np.random.default_rng(7)
    A = 0.5 * rng.standard_normal((7, 7))
    B, C = rng.standard_normal((7, 2)), rng.standard_normal((3, 7))
    Am, Bm, Cm, T = modal_realization(A, B, C)
    assert np.all(np.count_nonzero(Am, axis=1) <= 2)
    for z in np.exp(1j * np.linspace(0.1, 3.0, 5)):
        G = C @ np.linalg.solve(z * np.eye(7) - A, B)
        Gm = Cm @ np.linalg.solve(z * np.eye(7) - Am, Bm)
        np.testing.assert_allclose(Gm, G, rtol=1e-9, atol=1e-9 * np.abs(G).max())


@pytest.mark.slow
def test_an_unreachable_regulator_target_is_refused_naming_what_it_reached(rotor):
    from mancal.interop.ross_fixed_order import design_damping_controller

    flex = rotor
    with pytest.raises(NumericalError, match=r"regulator reached damping ratio [0-9.]+ < 0\.3 after 3"):
        design_damping_controller(flex, zeta=0.05, regulator_damping=0.3, observer_damping=0.35, max_iter=3)


@pytest.mark.slow
def test_a_truncation_that_loses_stability_is_refused(rotor):
    """Truncated to 19 states a plane's controller no longer stabilizes (measured spectral radius
    1.014): the design refuses it rather than return it; an order beyond the plane's is refused."""
    from mancal.interop.ross_fixed_order import design_damping_controller

    with pytest.raises(NumericalError, match="does not stabilize"):
        design_damping_controller(rotor, states_per_plane=19)
    with pytest.raises(ArgumentError, match="states_per_plane"):
        design_damping_controller(rotor, states_per_plane=25)


def test_modal_truncation_keeps_the_heaviest_modes():
    """Two pairs of equal poles, one with a tenth of the other's input gain, and a fast real
    mode of gain about 1: order 3 keeps the heavier pair and the real mode and drops the
    lighter pair; a realization that is not modal is refused."""
    from mancal.interop.ross_fixed_order import modal_truncation

    pair = np.array([[0.9, 0.1], [-0.1, 0.9]])
    A = np.zeros((5, 5))
    A[:2, :2], A[2:4, 2:4], A[4, 4] = pair, pair, 0.01
    B = np.array([[1.0], [0.0], [0.1], [0.0], [1.0]])
    C = np.ones((1, 5))
    Ar, Br, Cr = modal_truncation(A, B, C, 3, 1e-3)
    np.testing.assert_array_equal(Ar, A[np.ix_([0, 1, 4], [0, 1, 4])])
    np.testing.assert_array_equal(Br[:, 0], [1.0, 0.0, 1.0])
    with pytest.raises(ArgumentError, match="block-diagonal"):
        modal_truncation(np.ones((3, 3)), np.ones((3, 1)), np.ones((1, 3)), 2, 1e-3)


@pytest.mark.slow
def test_mancal_export_c_writes_the_controller_file(designed, tmp_path, capsys):
    """The controller's JSON file goes through ``mancal export c`` like the other designs; the
    header states the operations per step that the embedded plan counts."""
    from mancal.cli.main import main
    from mancal.embedded import embedded_plan

    _, d = designed
    path = d.controller.write(tmp_path / "damping.json")
    assert main(["export", "c", str(path), "--out", str(tmp_path / "c"), "--name", "damping"]) == 0
    ops = embedded_plan(d.controller).operations
    header = (tmp_path / "c" / "damping.h").read_text()
    assert f"{ops['mul']} multiplications, {ops['add']} additions" in header
    assert f"States: {d.controller.nk};" in header
