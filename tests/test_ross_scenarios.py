"""Frequency-shifted flexible plants and the margins against modal frequency uncertainty: the
shifted plants against ROSS rotors of a scaled modulus and against their own full-order models,
the margins' boundaries against the loop's eigenvalues, the gain margin against python-control."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from mancal.errors import ArgumentError, NumericalError
from mancal.interop.ross_plant import (STRUCTURAL_DAMPING, BearingCoefficients, import_ross, rotor_plant,
                                       second_order_system)
from mancal.interop.ross_scenarios import (flexible_groups, frequency_margin, frequency_scenarios, gain_margin,
                                           scenario_factors, scenario_loop, shifted_plant)
from mancal.loop import realistic_plant
from mancal.loop.augment import filtered_pd
from mancal.loop.constrained import design_constrained
from mancal.loop.elements import LoopSpec
from mancal.loop.requirements import ModalRequirement, attained, modal_spectrum
from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant
from mancal.loop.spec import tie_channels
from mancal.model.params import MatrixSystemParameters
from mancal.model.systems import load_system

control = pytest.importorskip("control")


def _rotor(modulus_scale: float = 1.0):
    """The example rotor's shaft and disks (mancal.interop.ross_plant.example_rotor) with the
    steel's Young's and shear moduli scaled: every shaft stiffness, and its stiffness-
    proportional damping, scale with them; the masses do not."""
    pytest.importorskip("ross")
    rs = import_ross()
    steel = rs.Material(name="Steel", rho=7810, E=211e9 * modulus_scale, G_s=81.2e9 * modulus_scale)
    shaft = [rs.ShaftElement(0.125, idl=0.0, odl=0.05, material=steel, shear_effects=True, rotary_inertia=True,
                             gyroscopic=True, beta=STRUCTURAL_DAMPING) for _ in range(12)]
    disks = [rs.DiskElement.from_geometry(n=n, material=steel, width=0.07, i_d=0.05, o_d=0.28) for n in (4, 8)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rs.Rotor(shaft, disks, [])


def _bearings(k_s: float):
    return [BearingCoefficients(n, np.diag([k_s, k_s]), np.diag([200.0, 200.0])) for n in (2, 10)]


@pytest.fixture(scope="module")
def ross_loop():
    """The ROSS example rotor's sampled loop of tests/test_requirements.py (18 kept modes,
    k_s = 1e6 N/m, k_i = 200 N/A, 10 kHz, one sample of delay, x and y tied per bearing) and its
    unconstrained filtered PD."""
    flex = rotor_plant(_rotor(), 0.0, _bearings(1e6), (0, 12), max_frequency=1500.0)
    spec = LoopSpec()
    par = discretize_parametrization(tie_channels(filtered_pd(4, 4, 1e-4), [[1, 3], [2, 4]]), 1e-4)
    da = scenario_loop(flex, spec, par.nk)
    rp = realistic_plant(flex.system, spec, positions=flex.positions)
    T = rp.embedding()
    W = da.initial_weight(T @ T.T / T.shape[1])
    free = design_constrained(da, par, [-6000.0, -1.5, -6000.0, -1.5], criterion="trace", W=W)
    assert free.converged
    return flex, spec, par, da, W, free


def _rho(flex, spec, par, theta, factors) -> float:
    """Spectral radius of the sampled loop on the shifted plant, built by the loop builders."""
    plant = shifted_plant(flex, factors)
    sp = sampled_plant(realistic_plant(plant.system, spec, positions=plant.positions), spec.digital)
    loop = discrete_augment(sp, par.nk)
    return float(np.max(np.abs(np.linalg.eigvals(loop.Abar + loop.Bbar @ par.K(theta) @ loop.Cbar))))


def test_a_factor_of_one_is_the_nominal_plant():
    flex = rotor_plant(_rotor(), 0.0, _bearings(1e6), (0, 12), max_frequency=1500.0)
    same = shifted_plant(flex, 1.0)
    # the same matrices up to the round trip through the full eigenbasis (M Phi Lambda Phi' M):
    # a few eps times the spread of the stiffness spectrum
    assert np.max(np.abs(same.system.A - flex.system.A)) <= 1e-12 * np.max(np.abs(flex.system.A))
    np.testing.assert_array_equal(same.frequencies, flex.frequencies)
    for key in ("K_t", "D", "K_free"):
        assert np.max(np.abs(same.matrices[key] - flex.matrices[key])) <= 1e-12 * np.max(np.abs(flex.matrices[key]))


def test_a_scaled_modulus_in_ross_is_the_common_frequency_scaling():
    """Young's and shear moduli times 1.05^2 in ROSS scale every bending frequency by 1.05 with
    the mode shapes kept, and the shaft's damping C = beta K by 1.05^2: the common factor 1.05 with
    the stiffness damping law. The bearings' negative stiffness does not scale, so the two differ
    by a term of first order in k_s over the modal stiffness: 1e-5 at k_s = 1e3 N/m, ten times
    that at 1e4 N/m (what shows that the rest agrees)."""
    gaps = []
    for k_s in (1e3, 1e4):
        nominal = rotor_plant(_rotor(), 300.0, _bearings(k_s), (0, 12), modes=18)
        stiffer = rotor_plant(_rotor(1.05 ** 2), 300.0, _bearings(k_s), (0, 12), modes=18)
        shifted = shifted_plant(nominal, 1.05)
        e1 = np.sort_complex(np.linalg.eigvals(shifted.system.A))
        e2 = np.sort_complex(np.linalg.eigvals(stiffer.system.A))
        gaps.append(max(float(np.max(np.abs(e1 - e2) / np.abs(e2))),
                        float(np.max(np.abs(shifted.frequencies - stiffer.frequencies) / stiffer.frequencies))))
    assert gaps[0] < 3e-5 and 5 < gaps[1] / gaps[0] < 20


def test_per_group_factors_shift_the_full_order_model_and_its_truncation():
    """Random factors per frequency group: the shifted plant's full-order stiffness has the kept
    modes' frequencies scaled and the dropped ones as they were (a generalized eigenproblem in
    physical coordinates), and truncating that full-order model again gives the shifted modal
    plant's poles (with its damping and gyroscopics, at 300 rad/s)."""
    flex = rotor_plant(_rotor(), 300.0, _bearings(1e6), (0, 12), max_frequency=1500.0)
    groups = flexible_groups(flex)
    assert len(groups) == 7 and all(len(g) == 2 for g in groups)     # x and y of each bending mode
    f = np.random.default_rng(3).uniform(0.9, 1.1, len(groups))
    sh = shifted_plant(flex, f)
    lam0 = np.sort(sla.eigh(flex.matrices["K_t"], flex.matrices["M"], eigvals_only=True))
    lam1, Phi = sla.eigh(sh.matrices["K_t"], sh.matrices["M"])
    expected = lam0.copy()
    for g, fg in zip(groups, f):
        lam_g = -flex.system.A[flex.frequencies.size + g[0], g[0]]
        expected[np.abs(lam0 - lam_g) < 1e-7 * lam_g] *= fg ** 2
    # eigh's eigenvalues to eps times the stiffness spectrum's spread (1e8 here) relative
    np.testing.assert_allclose(lam1, np.sort(expected), rtol=1e-8)
    np.testing.assert_allclose(np.sort(sh.frequencies), np.sort(np.sqrt(np.abs(lam1[:18])) / (2 * np.pi)),
                               rtol=1e-8)
    P = Phi[:, :18]                                  # unstable first and by frequency: the kept 18
    A, _ = second_order_system(np.eye(18), P.T @ sh.matrices["D"] @ P, np.diag(lam1[:18]), np.zeros((18, 1)))
    e_mod = np.sort_complex(np.linalg.eigvals(sh.system.A))
    e_re = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(e_re, e_mod, rtol=1e-7)


def test_scenarios_and_bad_inputs():
    flex = rotor_plant(_rotor(), 0.0, _bearings(1e6), (0, 12), modes=8)
    names = [nm for nm, _ in scenario_factors(flex, 0.05, random=2)]
    assert names == ["all -5%", "all +5%", "72.0 Hz -5%", "72.0 Hz +5%", "146.0 Hz -5%", "146.0 Hz +5%",
                     "random 1", "random 2"]
    loops = frequency_scenarios(flex, LoopSpec(digital=None), 4, 0.05)
    assert len(loops) == 6 and all(lp.K_shape == (8, 8) for lp in loops) and not hasattr(loops[0], "Ts")
    with pytest.raises(ArgumentError, match=r"one per flexible frequency group \(2: 72.0, 146.0 Hz\), got 3"):
        shifted_plant(flex, [1.0, 1.0, 1.0])
    with pytest.raises(ArgumentError, match="factors must be finite and > 0"):
        shifted_plant(flex, [1.0, -0.1])
    with pytest.raises(ArgumentError, match="damping must be one of stiffness, ratio, got 'mass'"):
        shifted_plant(flex, 1.1, damping="mass")
    with pytest.raises(ArgumentError, match="fraction must be in"):
        scenario_factors(flex, 1.5)


def test_the_ratio_law_keeps_an_isolated_modes_damping_ratio():
    """With the bearings almost gone (k_s = 1 N/m) the bending modes are those of the free shaft,
    nearly uncoupled by the damping (C = beta K is diagonal in the free modes): the ratio law keeps
    each one's damping ratio, the stiffness law scales it with the frequency (beta w / 2)."""
    flex = rotor_plant(_rotor(), 0.0, _bearings(1.0), (0, 12), max_frequency=1500.0)

    def zetas(plant):
        s = np.linalg.eigvals(plant.system.A)
        s = s[s.imag > 1.0]
        return np.sort(-s.real / np.abs(s))

    z0 = zetas(flex)
    z_ratio, z_stiff = zetas(shifted_plant(flex, 1.1, damping="ratio")), zetas(shifted_plant(flex, 1.1))
    # the residual coupling is k_s / (modal stiffness) < 1e-5 relative
    np.testing.assert_allclose(z_ratio, z0, rtol=1e-5)
    np.testing.assert_allclose(z_stiff, 1.1 * z0, rtol=1e-5)


def test_the_common_margin_is_where_the_spectral_radius_crosses_one(ross_loop):
    flex, spec, par, da, _, free = ross_loop
    fm = frequency_margin(flex, par, free.theta, spec, per_mode=False)
    d = fm.delta
    assert fm.scenario == "all" and fm.direction == "down" and 0 < d < 0.05
    # Brent's method to 1e-13 in delta; the radius moves by O(1) per unit delta there
    assert abs(_rho(flex, spec, par, free.theta, 1 - d) - 1) < 1e-9
    assert _rho(flex, spec, par, free.theta, 1 - d + 1e-6) < 1 < _rho(flex, spec, par, free.theta, 1 - d - 1e-6)
    assert fm.text.startswith(f"spectral radius 1 kept for frequency shifts within +/-{100 * d:.2f} %")
    # and a decay requirement has its boundary inside the stability one
    dec = frequency_margin(flex, par, free.theta, spec, per_mode=False, requirement=ModalRequirement("decay", 1.0))
    assert dec.delta < d
    plant = shifted_plant(flex, 1 - dec.delta)
    lp = scenario_loop(plant, spec, par.nk)
    sigma, _ = attained(ModalRequirement("decay", 1.0), modal_spectrum(lp.closed_loop(par.K(free.theta)), [], 1e-4))
    assert abs(sigma - 1.0) < 1e-8


def test_a_nominal_loop_outside_the_boundary_has_no_margin(ross_loop):
    flex, spec, par, _, _, free = ross_loop
    with pytest.raises(NumericalError, match="the nominal loop is not inside the boundary"):
        frequency_margin(flex, par, free.theta, spec, per_mode=False, requirement=ModalRequirement("decay", 50.0))
    with pytest.raises(ArgumentError, match="limit must be in"):
        frequency_margin(flex, par, free.theta, spec, limit=1.5)


def _siso_loop():
    """An unstable mass (x'' = 400 x + u, 3.2 Hz) with a 300 Hz bending mode seen by the sensor
    with the opposite sign, on the realistic sampled loop (10 kHz, one sample of delay)."""
    w2 = 2 * np.pi * 300.0
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [400.0, 0, -0.5, 0], [0, -w2 ** 2, 0, -2 * 0.01 * w2]])
    B = np.array([[0.0], [0.0], [1.0], [0.8]])
    system = load_system(MatrixSystemParameters(name="siso", A=A, B=B, Q=np.eye(4), R=np.eye(1),
                                                kind="second-order"))
    spec = LoopSpec()
    sp = sampled_plant(realistic_plant(system, spec, positions=np.array([[1.0, -0.6, 0, 0]])), spec.digital)
    par = discretize_parametrization(filtered_pd(1, 1, 1e-4), 1e-4)
    return sp, par, discrete_augment(sp, par.nk)


@pytest.mark.parametrize("theta", [[-1000.0, -30.0], [-800.0, -10.0]])
def test_gain_margin_equals_python_control_on_a_siso_loop(theta):
    """python-control's margins of L(z) = -K(z) G(z) (mancal's u = K y is positive feedback): the
    upper gain margin at the phase crossover, located on python-control's own grid and found on a
    dense frequency response around it (its interpolation between points 0.02 % apart is good to
    1e-8 here), and the lower one at DC, where the
    unstable plant's L(1) is real and below -1 (1 / |L(1)|; python-control's phase-crossover
    search does not list w = 0)."""
    sp, par, loop = _siso_loop()
    K = par.K(np.array(theta))
    gm = gain_margin(loop, K)
    Kz = control.ss(K[1:, 1:], K[1:, :1], K[:1, 1:], K[:1, :1], 1e-4)
    G = control.ss(sp.A, sp.B, sp.C, np.zeros((1, 1)), 1e-4)
    L = -(Kz * G)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")        # its polynomial method falls back to a coarse grid
        coarse = control.stability_margins(L, returnall=True)
    w_pc = float(np.atleast_1d(coarse[3])[np.argmin(np.abs(np.atleast_1d(coarse[0]) - gm.high))])
    w = np.linspace(0.95 * w_pc, 1.05 * w_pc, 20_001)
    gms = np.atleast_1d(control.stability_margins(control.frd(L, w), returnall=True)[0])
    assert np.min(np.abs(gms / gm.high - 1)) < 1e-6
    dc = float(np.real(L.dcgain()))
    assert dc < -1 and abs(gm.low * -dc - 1) < 1e-9
    assert gm.low_db < 0 < gm.high_db


def test_gain_margin_of_the_ross_loop_is_on_the_unit_circle(ross_loop):
    _, _, par, da, _, free = ross_loop
    gm = gain_margin(da, par.K(free.theta))
    assert 0 < gm.low < 1 < gm.high < np.inf
    for k in (gm.low, gm.high):
        Kk = par.K(free.theta).copy()
        Kk[:da.m] *= k
        assert abs(float(np.max(np.abs(np.linalg.eigvals(da.closed_loop(Kk))))) - 1) < 1e-9
    with pytest.raises(NumericalError, match="needs a stabilizing gain"):
        gain_margin(da, 0.5 * par.K(free.theta))
    with pytest.raises(ArgumentError, match=r"K must have the loop's shape \(8, 8\), got \(4, 4\)"):
        gain_margin(da, np.eye(4))


@pytest.mark.slow
def test_a_decay_requirement_on_shifted_models_raises_the_margin(ross_loop):
    """The unconstrained filtered PD loses stability when the first bending mode alone moves
    down by about 1 %; requiring a decay rate of 1 1/s on the nominal and the 16 models of +/-5 %
    (all together and each group alone) keeps every one of them stable, so the margin exceeds
    5 %, at a higher cost."""
    flex, spec, par, da, W, free = ross_loop
    nominal = frequency_margin(flex, par, free.theta, spec)
    assert nominal.delta < 0.05 and nominal.direction == "down"
    scen = frequency_scenarios(flex, spec, par.nk, 0.05)
    req = ModalRequirement("decay", 1.0, scenarios=scen)
    start = free.theta * np.array([1.08, 1.0, 1.08, 1.0])     # stabilizes every scenario
    robust = design_constrained(da, par, start, criterion="trace", W=W, requirements=[req])
    assert robust.converged and robust.constraints[0].satisfied and robust.J > free.J
    for lp in scen:
        sigma, _ = attained(ModalRequirement("decay", 1.0), modal_spectrum(lp.closed_loop(par.K(robust.theta)), [],
                                                                           1e-4))
        assert sigma >= 1.0 - 1e-6
    margin = frequency_margin(flex, par, robust.theta, spec)
    assert margin.delta > 0.05 > nominal.delta
