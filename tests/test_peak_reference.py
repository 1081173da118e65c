"""The full-order sensitivity reference: its interpolation lower bound against analytic best
peaks (SISO, Skogestad and Postlethwaite's one-pole-one-zero MIMO formula, Caratheodory-Fejer
for the delay's multiple zero at infinity), the H-infinity upper bound converging onto them as
eps -> 0, the synthesized controller's stability and peak on the real loop, fixed-order and
other full-order controllers above the bound, and the optional slycot dependency."""
from __future__ import annotations

import math
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.loop import filtered_pd, pd2p, realistic_plant
from mancal.loop.constrained import design_constrained
from mancal.loop.elements import DigitalSpec, LoopSpec
from mancal.loop.peak_reference import peak_price, peak_reference
from mancal.loop.reference import lqg_reference
from mancal.loop.sampled import SampledPlant, discrete_augment, discretize_parametrization, sampled_plant
from mancal.loop.sensitivity import sensor_sensitivity, sensor_sensitivity_peaks
from mancal.loop.sensitivity_bound import sensitivity_lower_bound
from mancal.loop.spec import load_spec, spec_parametrization, spec_start, tie_channels

Ts = 1e-4


def _siso(z: float, p: float) -> SimpleNamespace:
    """G = (z - s) / ((s - p)(s + 1)) in the controllable form of s^2 + (1 - p) s - p."""
    return SimpleNamespace(A=np.array([[0.0, 1.0], [p, p - 1.0]]), B=np.array([[0.0], [1.0]]),
                           C=np.array([[z, -1.0]]))


def _delayed_first_order(a: float, delay: int) -> SampledPlant:
    """x+ = a x + u(k - delay), y = x: one unstable pole at z = a, the delay line behind it."""
    Nd = 1 + delay
    A = np.zeros((Nd, Nd))
    A[0, 0] = a
    B = np.zeros((Nd, 1))
    if delay == 0:
        B[0, 0] = 1.0
    else:
        A[0, Nd - 1] = 1.0
        B[1, 0] = 1.0
        for k in range(1, delay):
            A[1 + k, k] = 1.0
    C = np.zeros((1, Nd))
    C[0, 0] = 1.0
    return SampledPlant(A=A, B=B, C=C, Wd=np.eye(2), Gx=np.zeros((2, Nd)), Gv=np.zeros((2, 1)), Ts=1.0,
                        delay=delay, N=1, m=1, q=1)


def _caratheodory_fejer(a: float, r: int) -> float:
    """min ||S|| for the delayed first-order plant by Schur's reduction, independently of the
    Pick matrix: in the bilinear image the pole is at p = (a - 1)/(a + 1) and the delay's zero
    at s = 1 has multiplicity r. S = B_p T with the Blaschke factor B_p = (s - p)/(s + p), so T
    is fixed to 1/B_p and its first r - 1 derivatives at s = 1; in the disc variable
    phi = (s - 1)/(s + 1) the minimum norm of T is the largest singular value of the lower
    triangular Toeplitz matrix of its Taylor coefficients (Caratheodory-Fejer). The
    coefficients by the FFT on a circle of radius 1e-3 (exact to ~1e-12 for these r)."""
    k = 64
    phi = 1e-3 * np.exp(2j * np.pi * np.arange(k) / k)
    s = (1 + phi) / (1 - phi)
    p = (a - 1) / (a + 1)
    c = np.fft.fft((s + p) / (s - p)) / k / 1e-3 ** np.arange(k)
    T = np.zeros((r, r), complex)
    for i in range(r):
        T[i, :i + 1] = c[i::-1]
    return float(np.linalg.norm(T, 2))


@pytest.mark.parametrize("z, p", [(4.0, 1.0), (2.0, 1.5), (10.0, 0.3)])
def test_lower_bound_is_the_analytic_siso_best_peak(z, p):
    b = sensitivity_lower_bound(_siso(z, p))
    # a 2 x 2 Pick matrix from Lyapunov and Sylvester solves: rounding ~1e-15 relative
    assert b.value == pytest.approx(abs((z + p) / (z - p)), rel=1e-10)
    assert b.unstable_poles.size == 1 and b.zeros.size == 1 and b.delay_multiplicity == 0


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_lower_bound_of_the_delay_is_caratheodory_fejer(delay):
    a = 1.3
    b = sensitivity_lower_bound(_delayed_first_order(a, delay))
    assert b.delay_multiplicity == delay + 1
    # two computations of one number: the Jordan-block Pick matrix and the Toeplitz norm of
    # FFT Taylor coefficients (the latter accurate to ~1e-10 with the 1e-3 circle)
    assert b.value == pytest.approx(_caratheodory_fejer(a, delay + 1), rel=1e-8)
    assert b.value == pytest.approx(a ** (delay + 1), rel=1e-8)     # the closed form of both


def test_lower_bound_of_two_poles_and_a_simple_zero_at_infinity_is_their_product():
    """G(z) = (z - 0.5) / ((z - a1)(z - a2)): relative degree one, its finite zero inside the
    circle; S = 1 at z = inf and S(a_i) = 0 give 1 / |B(0)| = a1 a2 (B the Blaschke product of
    the poles in 1/z)."""
    a1, a2 = 1.3, 1.1
    sp = SampledPlant(A=np.array([[a1 + a2, -a1 * a2], [1.0, 0.0]]), B=np.array([[1.0], [0.0]]),
                      C=np.array([[1.0, -0.5]]), Wd=np.eye(3), Gx=np.zeros((3, 2)), Gv=np.zeros((3, 1)), Ts=1.0,
                      delay=0, N=2, m=1, q=1)
    b = sensitivity_lower_bound(sp)
    assert b.delay_multiplicity == 1 and b.zeros.size == 0
    assert b.value == pytest.approx(a1 * a2, rel=1e-10)


@pytest.mark.parametrize("theta", [0.0, 0.6, 1.2])
def test_mimo_lower_bound_is_skogestads_angle_formula(theta):
    """G = A_z R B_p: B_p = diag(1/(s - p), 1/(s + 2)), R a rotation, A_z = diag((z - s)/(s + z), 1):
    the pole's output direction A_z(p) R e1 and the zero's e1 make the angle phi."""
    z, p = 3.0, 1.0
    c, s = math.cos(theta), math.sin(theta)
    A = np.array([[p, 0.0, 0.0], [0.0, -2.0, 0.0], [c, -s, -z]])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    C = np.array([[-c, s, 2 * z], [s, c, 0.0]])
    yp = np.array([(z - p) / (z + p) * c, s])
    cos_phi = abs(yp[0]) / np.linalg.norm(yp)
    expected = math.sqrt(1 - cos_phi ** 2 + cos_phi ** 2 * ((z + p) / (z - p)) ** 2)
    assert sensitivity_lower_bound(SimpleNamespace(A=A, B=B, C=C)).value == pytest.approx(expected, rel=1e-10)


def test_reference_converges_to_the_analytic_best_peak_as_eps_goes_to_zero():
    pytest.importorskip("slycot")
    best = 5.0 / 3.0
    peaks = [peak_reference(_siso(4.0, 1.0), eps=e).peak for e in (1e-1, 1e-2, 1e-3)]
    # the regularization costs about 5 eps here (measured 0.43, 0.052, 0.0054): a decreasing
    # sequence, never below the infimum, within 10 eps of it at eps = 1e-3
    assert peaks[0] > peaks[1] > peaks[2] >= best * (1 - 1e-9)
    assert peaks[2] - best < 1e-2
    # sampled, with one sample of delay: the best peak a^2 (Caratheodory-Fejer above); eps =
    # 1e-2 comes within 2e-4 (relative) of it, 1e-3 leaves room
    ref = peak_reference(_delayed_first_order(1.3, 1), eps=1e-2)
    assert ref.lower_bound == pytest.approx(1.69, rel=1e-10)
    assert ref.lower_bound * (1 - 1e-9) <= ref.peak < ref.lower_bound * (1 + 1e-3)


@pytest.fixture(scope="module")
def prototype():
    pytest.importorskip("slycot")
    plant = realistic_plant(mancal.load_system("prototype"))
    sp = sampled_plant(plant, DigitalSpec(Ts=Ts, delay_samples=1))
    return plant, sp, peak_reference(sp, eps=1e-5)


def test_prototype_reference_stabilizes_and_its_peak_agrees_with_a_dense_grid(prototype):
    _, sp, ref = prototype
    assert ref.order == sp.Nd and ref.K.shape == (sp.m + sp.Nd, sp.q + sp.Nd)
    # stability from the closed-loop eigenvalues, computed here
    assert np.abs(np.linalg.eigvals(ref.loop.closed_loop(ref.K))).max() < 1.0
    nyq = math.pi / Ts
    w = np.unique(np.concatenate([np.logspace(math.log10(nyq) - 7, math.log10(nyq), 12000),
                                  np.linspace(nyq / 200, nyq, 8000)]))
    grid = np.linalg.norm(sensor_sensitivity(ref.loop, ref.K, w, Ts=Ts), ord=2, axis=(1, 2)).max()
    # the certificate is a bound of the peak to 1e-10; the optimal S is nearly flat (within
    # 1 % over the band), so 20000 points come within 1e-4 of its maximum
    assert grid <= ref.peak * (1 + 1e-9) and grid >= ref.peak * (1 - 1e-4)
    # L <= U, and here the two are within 0.1 %: the interpolation bound of the four unstable
    # poles, the sampling zeros and the delay is the whole story
    assert ref.lower_bound <= ref.peak < 1.001 * ref.lower_bound
    assert ref.bound.delay_multiplicity == 2 and ref.bound.unstable_poles.size == 4
    assert f"{ref.peak:.4f}" in ref.sentence() and f"{ref.lower_bound:.4f}" in ref.sentence()


@pytest.mark.parametrize("name", ["proto-pd", "proto-pd2p"])
def test_shipped_fixed_order_designs_peak_above_the_lower_bound(prototype, name):
    """The shipped specs' filtered PD and PD2p, at their start and at their trace-optimal gains."""
    plant, sp, ref = prototype
    spec = load_spec(name)
    par = discretize_parametrization(spec_parametrization(spec, 4, 4, mancal.load_system("prototype")), Ts)
    da = discrete_augment(sp, par.nk)
    start = spec_start(spec, par)
    T = plant.embedding()
    design = design_constrained(da, par, start, criterion="trace", W=da.initial_weight(T @ T.T / T.shape[1]))
    for theta in (start, design.theta):
        price = peak_price(ref, da, par, theta)
        assert price.ratio_lower >= 1.0 and price.ratio == price.peak_fixed / ref.peak
        assert price.fixed_order == par.nk and f"{price.ratio:.4g} times" in price.sentence()


def test_other_controllers_peak_above_the_lower_bound(prototype):
    plant, sp, ref = prototype
    par = discretize_parametrization(pd2p(4, 4, tau=1e-4), Ts)
    da = discrete_augment(sp, par.nk)
    for theta in ([-14000.0, -25.0], [-9000.0, -30.0]):
        assert peak_price(ref, da, par, theta).ratio_lower >= 1.0
    # full-order controllers that optimize something else (LQG at three sensor noise levels)
    T = plant.embedding()
    for noise in (1e-7, 1e-6, 1e-5):
        lqg = lqg_reference(sp, T @ T.T / T.shape[1], noise)
        peak = sensor_sensitivity_peaks(lqg.loop, lqg.K, Ts=Ts, method="hamiltonian").mimo_peak
        assert peak >= ref.lower_bound


def test_peak_price_refuses_another_plant_and_an_unstable_controller(prototype):
    _, sp, ref = prototype
    par = discretize_parametrization(pd2p(4, 4, tau=1e-4), Ts)
    other = sampled_plant(realistic_plant(mancal.load_system("prototype")), DigitalSpec(Ts=2 * Ts, delay_samples=1))
    with pytest.raises(ArgumentError, match="not the reference's"):
        peak_price(ref, discrete_augment(other, par.nk), par, [-11155.7, -21.733])
    with pytest.raises(NumericalError, match="does not stabilize"):
        peak_price(ref, discrete_augment(sp, par.nk), par, [-10.0, -0.01])


def test_continuous_plant_reference_is_between_one_and_its_synthesized_peak():
    pytest.importorskip("slycot")
    plant = realistic_plant(mancal.load_system("prototype"))
    ref = peak_reference(plant)
    # no zero in the right half plane and the zero at infinity on the boundary: L = 1 (the
    # infimum needs an unbounded bandwidth, so the synthesis settles at a larger eps)
    assert ref.lower_bound == 1.0 and ref.Ts is None and ref.stability < 0
    assert np.linalg.eigvals(ref.loop.closed_loop(ref.K)).real.max() < 0
    assert 1.0 <= ref.peak < 1.5


@pytest.mark.slow
def test_ross_rotor_reference():
    """The ROSS example rotor (18 kept modes) on bearings of k_s = 1e6 N/m, k_i = 200 N/A,
    sampled at 10 kHz with one sample of delay (the loop of ``test_requirements.py``), against
    the filtered PD with x and y tied per bearing."""
    pytest.importorskip("slycot")
    pytest.importorskip("ross")
    import warnings

    from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    brg = [BearingCoefficients(n, np.diag([1e6, 1e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    flex = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=1500.0)
    rp = realistic_plant(flex.system, LoopSpec(), positions=flex.positions)
    sp = sampled_plant(rp, DigitalSpec(Ts=Ts, delay_samples=1))
    par = discretize_parametrization(tie_channels(filtered_pd(rp.m, rp.q, 1e-4), [[1, 3], [2, 4]]), Ts)
    ref = peak_reference(sp)
    # four unstable poles, the delay, and the noncollocated sensors' zeros outside the circle
    assert ref.bound.unstable_poles.size == 4 and np.any(ref.bound.zeros.real > 1.0)
    assert np.abs(np.linalg.eigvals(ref.loop.closed_loop(ref.K))).max() < 1.0
    assert 1.0 < ref.lower_bound <= ref.peak < 1.5 * ref.lower_bound
    da = discrete_augment(sp, par.nk)
    T = rp.embedding()
    free = design_constrained(da, par, [-6000.0, -1.5, -6000.0, -1.5], criterion="trace",
                              W=da.initial_weight(T @ T.T / T.shape[1]))
    price = peak_price(ref, da, par, free.theta)
    assert price.peak_fixed >= ref.lower_bound and price.ratio_lower >= price.ratio


def test_bad_arguments_and_missing_slycot(monkeypatch):
    sp = _delayed_first_order(1.3, 1)
    with pytest.raises(ArgumentError, match="eps must be in"):
        peak_reference(sp, eps=0.0)
    with pytest.raises(ArgumentError, match="not an augmented loop"):
        sensitivity_lower_bound(discrete_augment(sp, 1))
    with pytest.raises(ArgumentError, match="must be a SampledPlant or have A, B, C"):
        sensitivity_lower_bound(object())
    monkeypatch.setitem(sys.modules, "slycot", None)        # import slycot raises ImportError
    with pytest.raises(ResourceError, match=r"mancal\[hinf\]"):
        peak_reference(sp)
