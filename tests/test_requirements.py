"""Modal requirements (damping ratio, decay rate) as NLP rows: values against python-control's
``damp``, derivatives against finite differences, and the constrained design that meets them."""
from __future__ import annotations

import numpy as np
import pytest

import mancal
from mancal.errors import ArgumentError
from mancal.loop import pd2p, realistic_plant
from mancal.loop.augment import augment, filtered_pd
from mancal.loop.constrained import design_constrained
from mancal.loop.loop_derivatives import LoopDerivatives
from mancal.loop.requirements import ModalRequirement, damping_ratios, modal_rows, modal_spectrum, spectrum_of
from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant

control = pytest.importorskip("control")


def _mass_spring(nk_tau: float = 0.02):
    """Two lightly coupled unstable masses (x'' = x + u), filtered PD per channel: a 6-state
    loop with two oscillatory pairs whose damping the derivative gains set."""
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 0] = A[3, 1] = 1.0
    A[2, 1] = A[3, 0] = 0.3
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = 1.0
    C = np.eye(4)[:2]
    par = filtered_pd(2, 2, tau=nk_tau)
    return augment(A, B, C, nk=par.nk, Q=np.eye(4), R=np.eye(2)), par


THETA = np.array([-6.0, -0.4, -5.0, -0.3])


def _rows(loop, par, theta, req):
    return modal_rows(LoopDerivatives(loop, par, theta), req)


def _sampled():
    plant = realistic_plant(mancal.load_system("prototype"))
    par = discretize_parametrization(pd2p(4, 4, tau=1e-4), 1e-4)
    return discrete_augment(sampled_plant(plant), nk=par.nk), par


def test_damping_ratios_equal_python_control_damp():
    loop, par = _mass_spring()
    ev = LoopDerivatives(loop, par, THETA)
    sp = spectrum_of(ev)
    _, zeta_ct, poles = control.damp(control.ss(ev.Acl, np.zeros((6, 1)), np.zeros((1, 6)), 0), doprint=False)
    # the same eigenvalues from two LAPACK calls: equal to ~1e-12 relative (well-conditioned, cond < 1e3)
    np.testing.assert_allclose(np.sort(sp.zeta), np.sort(zeta_ct), atol=1e-9)
    assert sp.condition.max() < 1e3


def test_sampled_damping_equals_python_control_damp_of_the_discrete_loop():
    loop, par = _sampled()
    theta = np.array([-11155.7, -21.733])
    ev = LoopDerivatives(loop, par, theta)
    sp = spectrum_of(ev)
    sysd = control.ss(ev.Acl, np.zeros((ev.Acl.shape[0], 1)), np.zeros((1, ev.Acl.shape[0])), 0, loop.Ts)
    wn, zeta_ct, poles = control.damp(sysd, doprint=False)
    keep = np.abs(poles) > 1e-12                   # delay states at z = 0 have no continuous equivalent
    ours = sp.zeta[np.isfinite(sp.s.real)]
    # python-control maps z -> log(z)/Ts as well; the damping ratios agree to the eigenvalues' accuracy
    np.testing.assert_allclose(np.sort(ours), np.sort(zeta_ct[keep]), atol=1e-8)


@pytest.mark.parametrize("kind,limit", [("damping", 0.3), ("decay", 0.5)])
def test_rows_gradient_and_hessian_match_finite_differences_continuous(kind, limit):
    loop, par = _mass_spring()
    req = ModalRequirement(kind, limit)
    ev = LoopDerivatives(loop, par, THETA)
    g, J, _ = modal_rows(ev, req)
    w = np.linspace(0.5, 1.5, g.size)
    _, _, H = modal_rows(ev, req, hessian=True, weights=w)
    # central differences with a relative step 1e-6: truncation ~ h^2 |g'''| ~ 1e-12, rounding
    # ~ eps |g| / h ~ 1e-10 -- the tolerance 1e-6 relative to the largest entry sits well above both
    h = 1e-6 * np.abs(THETA)
    Jfd = np.empty_like(J)
    Hfd = np.empty_like(H)
    for i in range(THETA.size):
        e = np.zeros(THETA.size)
        e[i] = h[i]
        gp, Jp, _ = _rows(loop, par, THETA + e, req)
        gm, Jm, _ = _rows(loop, par, THETA - e, req)
        Jfd[:, i] = (gp - gm) / (2 * h[i])
        Hfd[:, i] = w @ (Jp - Jm) / (2 * h[i])
    assert np.max(np.abs(J)) > 0
    np.testing.assert_allclose(J, Jfd, atol=1e-6 * np.max(np.abs(J)))
    np.testing.assert_allclose(H, Hfd, atol=1e-5 * np.max(np.abs(H)))


def test_rows_gradient_matches_finite_differences_sampled():
    loop, par = _sampled()
    theta = np.array([-11155.7, -21.733])
    req = ModalRequirement("damping", 0.05)
    ev = LoopDerivatives(loop, par, theta)
    g, J, _ = modal_rows(ev, req)
    w = np.abs(np.sin(np.arange(g.size)))
    _, _, H = modal_rows(ev, req, hessian=True, weights=w)
    h = 1e-6 * np.abs(theta)
    Jfd, Hfd = np.empty_like(J), np.empty_like(H)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h[i]
        gp, Jp, _ = _rows(loop, par, theta + e, req)
        gm, Jm, _ = _rows(loop, par, theta - e, req)
        Jfd[:, i] = (gp - gm) / (2 * h[i])
        Hfd[:, i] = w @ (Jp - Jm) / (2 * h[i])
    # the sampled loop's 20 eigenvalues include poorly conditioned ones (sensor and amplifier
    # poles near each other): 1e-5 relative to the largest entry, above the FD error of these
    np.testing.assert_allclose(J, Jfd, atol=1e-5 * np.max(np.abs(J)))
    np.testing.assert_allclose(H, Hfd, atol=1e-4 * np.max(np.abs(H)))


def test_bad_requirements_are_refused():
    with pytest.raises(ArgumentError, match="zeta_min"):
        ModalRequirement("damping", 1.5)
    with pytest.raises(ArgumentError, match="one of damping, decay"):
        ModalRequirement("overshoot", 0.1)


def test_damping_ratios_of_special_points():
    np.testing.assert_allclose(damping_ratios([-np.inf, -1.0, 1.0, -1 + 1j]), [1.0, 1.0, -1.0, 2 ** -0.5])


W6 = np.diag([1.0, 1.0, 1.0, 1.0, 0.0, 0.0])


def _design(z: float | None, kind: str = "damping", start=THETA):
    loop, par = _mass_spring()
    reqs = [] if z is None else [ModalRequirement(kind, z)]
    return design_constrained(loop, par, start, criterion="trace", W=W6, requirements=reqs)


def test_constrained_design_meets_the_damping_and_its_multiplier_is_the_price():
    free = _design(None)
    zeta_free = spectrum_of(LoopDerivatives(*_mass_spring(), free.theta)).zeta.min()
    assert zeta_free < 0.4                        # the LQ optimum is less damped than required
    d = _design(0.5, start=free.theta)
    rep = d.constraints[0]
    assert d.converged and d.certificate["second_order"]
    assert rep.active and rep.satisfied and abs(rep.value - 0.5) < 1e-7
    # the attained damping, recomputed from python-control's damp of the closed loop
    ev = LoopDerivatives(*_mass_spring(), d.theta)
    _, zeta_ct, _ = control.damp(control.ss(ev.Acl, np.zeros((6, 1)), np.zeros((1, 6)), 0), doprint=False)
    assert abs(zeta_ct.min() - rep.value) < 1e-9
    entry = d.certificate["requirements"][0]
    assert entry["active"] and entry["margin"] == rep.value - rep.limit
    # the multiplier is the price of the limit: dJ*/dzeta_min = mu / zeta_min (KKT sensitivity),
    # checked by re-solving at zeta_min +- 1e-4 (central difference: O(1e-8) relative truncation,
    # the solves' own accuracy ~1e-9 relative; 1e-4 relative tolerance)
    up, dn = _design(0.5 + 1e-4, start=d.theta), _design(0.5 - 1e-4, start=d.theta)
    slope = (up.J - dn.J) / 2e-4
    np.testing.assert_allclose(slope, rep.multiplier / 0.5, rtol=1e-4)


def test_constrained_design_meets_a_decay_rate():
    free = _design(None)
    a_free = spectrum_of(LoopDerivatives(*_mass_spring(), free.theta)).s.real.max()
    sigma = 1.5 * -a_free
    d = _design(sigma, "decay", start=free.theta)
    rep = d.constraints[0]
    assert d.converged and rep.active and rep.satisfied
    a = np.linalg.eigvals(LoopDerivatives(*_mass_spring(), d.theta).Acl).real.max()
    assert abs(-a - sigma) < 1e-7 * sigma and d.J > free.J


def test_spec_tables_parse_into_requirements():
    from mancal.errors import ParameterError
    from mancal.loop.constraint_specs import parse_constraints

    c = parse_constraints({"damping": {"zeta": 0.05}, "decay": {"sigma": 3.0}}, "f.toml", x0_given=False,
                          sampled=True)
    assert [(r.kind, r.limit) for r in c.requirements] == [("damping", 0.05), ("decay", 3.0)]
    for bad, msg in (({"damping": {"zeta": 1.0}}, "constraints.damping.zeta must be < 1"),
                     ({"damping": {}}, "constraints.damping needs zeta"),
                     ({"decay": {"sigma": 1.0, "rate": 2}}, "constraints.decay.rate")):
        with pytest.raises(ParameterError, match=msg):
            parse_constraints(bad, "f.toml", x0_given=False, sampled=True)


def test_mimo_sensitivity_rows_match_finite_differences_and_the_singular_values():
    from mancal.loop.sensitivity import mimo_sensitivity_rows, sensor_sensitivity

    loop, par = _mass_spring()
    ev = LoopDerivatives(loop, par, THETA)
    w = np.array([0.3, 1.0, 2.5])
    h, J, _ = mimo_sensitivity_rows(ev, w)
    S = sensor_sensitivity(loop, par.K(THETA), w)
    np.testing.assert_allclose(h, np.linalg.norm(S, 2, axis=(1, 2)) ** 2, rtol=1e-12)
    wt = np.array([0.7, 1.0, 1.3])
    _, _, H = mimo_sensitivity_rows(ev, w, hessian=True, weights=wt)
    hstep = 1e-6 * np.abs(THETA)
    Jfd, Hfd = np.empty_like(J), np.empty_like(H)
    for i in range(THETA.size):
        e = np.zeros(THETA.size)
        e[i] = hstep[i]
        hp, Jp, _ = mimo_sensitivity_rows(LoopDerivatives(loop, par, THETA + e), w)
        hm, Jm, _ = mimo_sensitivity_rows(LoopDerivatives(loop, par, THETA - e), w)
        Jfd[:, i] = (hp - hm) / (2 * hstep[i])
        Hfd[:, i] = wt @ (Jp - Jm) / (2 * hstep[i])
    # central differences at a relative step 1e-6 on well-separated singular values: ~1e-10 error
    np.testing.assert_allclose(J, Jfd, atol=1e-6 * np.abs(J).max())
    np.testing.assert_allclose(H, Hfd, atol=1e-5 * np.abs(H).max())


def test_mimo_sensitivity_bound_is_met_at_the_certified_peak():
    from mancal.loop.constrained import SensitivityLimit
    from mancal.loop.sensitivity import sensor_sensitivity_peaks

    loop, par = _mass_spring()
    free = _design(None)
    pk0 = sensor_sensitivity_peaks(loop, par.K(free.theta), method="hamiltonian")
    bound = 0.9 * pk0.mimo_peak
    lim = SensitivityLimit(10.0 * pk0.mimo_peak, np.logspace(-1.5, 1.5, 60), mimo=bound)
    d = design_constrained(loop, par, free.theta, criterion="trace", W=W6, sensitivity=lim)
    rep = [c for c in d.constraints if c.name == "sensitivity peak, MIMO"][0]
    pk = sensor_sensitivity_peaks(loop, par.K(d.theta), method="hamiltonian")
    # the Hamiltonian iteration certifies the peak to 1e-10; the bound is met to IPOPT's 1e-9
    assert d.converged and rep.active and abs(pk.mimo_peak / bound - 1) < 1e-6
    assert rep.verified is not None and abs(rep.verified - pk.mimo_peak) < 1e-8 * bound


def _ross_sampled_loop():
    """The ROSS example rotor (18 kept modes) on bearings of k_s = 1e6 N/m, k_i = 200 N/A, sampled
    at 10 kHz with one sample of delay, and the filtered PD with x and y tied per bearing."""
    import warnings

    from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
    from mancal.loop.elements import DigitalSpec, LoopSpec
    from mancal.loop.spec import tie_channels

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = example_rotor()
    brg = [BearingCoefficients(n, np.diag([1e6, 1e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    flex = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=1500.0)
    digital = DigitalSpec(Ts=1e-4, delay_samples=1)
    rp = realistic_plant(flex.system, LoopSpec(), positions=flex.positions)
    sp = sampled_plant(rp, digital)
    par = discretize_parametrization(tie_channels(filtered_pd(rp.m, rp.q, 1e-4), [[1, 3], [2, 4]]), 1e-4)
    T = rp.embedding()
    return flex, sp, par, T @ T.T / T.shape[1], digital


@pytest.mark.slow
def test_ross_rotor_filtered_pd_cannot_damp_the_noncollocated_modes():
    """On the ROSS rotor the sensors sit outboard of the bearings: the 318 and 411 Hz bending
    modes have a node between them, their residues have the opposite sign to the rigid-body
    and first bending modes', and a PD's derivative action takes damping away from them. The
    best filtered PD stays below the 318 Hz mode's structural damping (beta w / 2 = 0.0100), so
    zeta >= 0.05 is refused naming the requirement; the design is stable on the full-order plant."""
    pytest.importorskip("ross")
    from mancal.errors import NumericalError
    from mancal.loop.plant import realistic_plant as rplant
    from mancal.loop.requirements import attained

    flex, sp, par, Wp, digital = _ross_sampled_loop()
    da = discrete_augment(sp, par.nk)
    W = da.initial_weight(Wp)
    free = design_constrained(da, par, [-6000.0, -1.5, -6000.0, -1.5], criterion="trace", W=W)
    zeta, s = attained(ModalRequirement("damping", 0.05), spectrum_of(LoopDerivatives(da, par, free.theta)))
    f = abs(s.imag) / (2 * np.pi)
    structural = 1e-5 * 2 * np.pi * f / 2           # STRUCTURAL_DAMPING beta = 1e-5 s
    assert free.converged and 300 < f < 330 and zeta < structural
    with pytest.raises(NumericalError, match="damping ratio >= 0.05"):
        design_constrained(da, par, free.theta, criterion="trace", W=W,
                           requirements=[ModalRequirement("damping", 0.05)], max_iter=40)
    # spillover: the same controller on the untruncated plant (52 modes) is stable, with the
    # least damped mode the same 318 Hz one (the dropped modes start at 2.4 kHz)
    full, Cpos = flex.full_order()
    daf = discrete_augment(sampled_plant(rplant(full, positions=Cpos), digital), par.nk)
    evf = LoopDerivatives(daf, par, free.theta)
    zf, sf = attained(ModalRequirement("damping", 0.05), spectrum_of(evf))
    assert evf.stability < 1 and abs(zf - zeta) < 1e-3 and abs(abs(sf.imag) - abs(s.imag)) < 0.01 * abs(s.imag)


def _scenario(stiffness: float):
    """The two-mass loop with its unstable stiffness scaled (a modal frequency off its nominal)."""
    loop, par = _mass_spring()
    A = loop.Abar.copy()
    A[2, 0] *= stiffness
    A[3, 1] *= stiffness
    from dataclasses import replace
    return replace(loop, Abar=A)


def test_requirement_on_scenario_models_holds_on_each_and_its_rows_are_exact():
    from mancal.loop.requirements import requirement_rows

    loop, par = _mass_spring()
    models = (_scenario(0.8), _scenario(1.2))
    req = ModalRequirement("damping", 0.45, scenarios=models)
    ev = LoopDerivatives(loop, par, THETA)
    g, J, _ = requirement_rows(ev, [req])
    assert g.size == req.row_count(6) == 18
    h = 1e-6 * np.abs(THETA)
    Jfd = np.column_stack([(requirement_rows(LoopDerivatives(loop, par, THETA + h[i] * np.eye(4)[i]), [req])[0]
                            - requirement_rows(LoopDerivatives(loop, par, THETA - h[i] * np.eye(4)[i]), [req])[0])
                           / (2 * h[i]) for i in range(4)])
    np.testing.assert_allclose(J, Jfd, atol=1e-6 * np.abs(J).max())     # as in the nominal test above
    free = _design(None)
    nominal = design_constrained(loop, par, free.theta, criterion="trace", W=W6,
                                 requirements=[ModalRequirement("damping", 0.45)])
    # the damping rows do not see a real eigenvalue of a scenario model creep towards 0 (its
    # damping ratio is 1 until it crosses, and the scenario has no cost to blow up): a decay
    # requirement on the same models keeps them stable with a margin
    decay = ModalRequirement("decay", 0.1, scenarios=models)
    robust = design_constrained(loop, par, free.theta, criterion="trace", W=W6, requirements=[req, decay])
    zetas = []
    for lp in (loop,) + models:
        Acl = lp.Abar + lp.Bbar @ par.K(robust.theta) @ lp.Cbar
        zetas.append(control.damp(control.ss(Acl, np.zeros((6, 1)), np.zeros((1, 6)), 0), doprint=False)[1].min())
        Anom = lp.Abar + lp.Bbar @ par.K(nominal.theta) @ lp.Cbar
        zetas.append(control.damp(control.ss(Anom, np.zeros((6, 1)), np.zeros((1, 6)), 0), doprint=False)[1].min())
    robust_z, nominal_z = np.array(zetas[0::2]), np.array(zetas[1::2])
    assert robust.converged and robust.constraints[0].active
    assert np.all(robust_z >= 0.45 * (1 - 1e-7)) and nominal_z.min() < 0.45 * (1 - 1e-3)
    assert robust.J > nominal.J and abs(robust.constraints[0].value - robust_z.min()) < 1e-9


def _with_filter_bank(base, freqs, zeta=0.3, groups=((0, 2), (1, 3))):
    """``base`` (tied filtered PD) plus, per channel, second-order sections
    ``w^2 / (s^2 + 2 zeta w s + w^2)`` of the channel's sensor at fixed frequencies, whose two
    states enter the channel's command with free weights (x and y of a bearing alike): an
    affine structure (fixed poles, free zeros) of ``2 len(freqs)`` more states per axis."""
    from mancal.loop.augment import ControllerParametrization

    m, q, nk0 = base.m, base.q, base.nk
    ns = 2 * len(freqs)
    K0 = np.zeros((m + nk0 + q * ns, q + nk0 + q * ns))
    K0[:m + nk0, :q + nk0] = base.K0
    E = [np.pad(Ei, ((0, q * ns), (0, q * ns))) for Ei in base.E]
    names = list(base.names)
    for c in range(q):
        for j, f in enumerate(freqs):
            w, r, col = 2 * np.pi * f, m + nk0 + c * ns + 2 * j, q + nk0 + c * ns + 2 * j
            K0[r, col + 1] = 1.0
            K0[r + 1, col], K0[r + 1, col + 1], K0[r + 1, c] = -w * w, -2 * zeta * w, w * w
    for g, chans in enumerate(groups):
        for j in range(len(freqs)):
            for st in range(2):
                Ei = np.zeros_like(K0)
                for c in chans:
                    Ei[c, q + nk0 + c * ns + 2 * j + st] = 1.0
                E.append(Ei)
                names.append(f"c{st}_{j + 1}_{g + 1}")
    return ControllerParametrization(K0=K0, E=np.array(E), names=tuple(names), m=m, q=q, nk=nk0 + q * ns)


@pytest.mark.slow
def test_ross_rotor_a_filter_bank_damps_beyond_the_filtered_pd():
    """A second-order section at 360 Hz per axis (3 controller states per axis with the PD's
    filter) lets the damping rows lift every mode above the best filtered PD's minimum (0.0094
    on a grid of gains): zeta >= 0.012 is met, active, on the continuous loop and on the
    full-order plant."""
    pytest.importorskip("ross")
    from mancal.loop.augment import augment_plant
    from mancal.loop.elements import LoopSpec
    from mancal.loop.requirements import attained
    from mancal.loop.spec import tie_channels

    flex, _, _, Wp, _ = _ross_sampled_loop()
    rp = realistic_plant(flex.system, LoopSpec(), positions=flex.positions)
    par = _with_filter_bank(tie_channels(filtered_pd(rp.m, rp.q, 1e-4), [[1, 3], [2, 4]]), [360.0])
    aug = augment_plant(rp, par.nk)
    W = aug.initial_weight(Wp)
    th0 = np.r_[-5025.56, -1.944, -5025.56, -1.944, np.zeros(par.size - 4)]
    free = design_constrained(aug, par, th0, criterion="trace", W=W)
    d = design_constrained(aug, par, free.theta, criterion="trace", W=W,
                           requirements=[ModalRequirement("damping", 0.012)])
    rep = d.constraints[0]
    assert d.converged and rep.active and rep.satisfied and d.J > free.J
    full, Cpos = flex.full_order()
    evf = LoopDerivatives(augment_plant(realistic_plant(full, LoopSpec(), positions=Cpos), par.nk), par, d.theta)
    zf, _ = attained(ModalRequirement("damping", 0.012), spectrum_of(evf))
    # the dropped modes (from 2.4 kHz) barely move the kept ones: within 1e-4 of the limit
    assert evf.stability < 0 and zf > 0.012 - 1e-4


def test_rows_of_a_block_structure_match_finite_differences():
    """A nonaffine K(theta) (a filtered derivative whose time constant is free, on the log map):
    the rows' Hessian carries the gain map's curvature."""
    from mancal.loop.blocks import Block, block_structure

    loop, _ = _mass_spring()
    par = block_structure([Block("gain", {"k": -6.0}, free=("k",), parallel="pd"),
                           Block("derivative", {"k": -0.4, "tau_s": 0.02}, free=("k", "tau_s"), parallel="pd")],
                          2, 2)
    theta = np.asarray(par.start(), dtype=float)
    req = ModalRequirement("damping", 0.3)
    ev = LoopDerivatives(loop, par, theta)
    g, J, _ = modal_rows(ev, req)
    w = np.linspace(0.5, 1.5, g.size)
    _, _, H = modal_rows(ev, req, hessian=True, weights=w)
    _, _, H_affine = modal_rows(ev, req, hessian=True, weights=w, spectrum=modal_spectrum(ev.Acl, ev.dA))
    h = 1e-6 * np.maximum(np.abs(theta), 1.0)
    Jfd, Hfd = np.empty_like(J), np.empty_like(H)
    for i in range(theta.size):
        e = np.zeros(theta.size)
        e[i] = h[i]
        gp, Jp, _ = _rows(loop, par, theta + e, req)
        gm, Jm, _ = _rows(loop, par, theta - e, req)
        Jfd[:, i] = (gp - gm) / (2 * h[i])
        Hfd[:, i] = w @ (Jp - Jm) / (2 * h[i])
    # as for the affine structure above; the curvature term is what makes the Hessian match
    np.testing.assert_allclose(J, Jfd, atol=1e-6 * np.max(np.abs(J)))
    np.testing.assert_allclose(H, Hfd, atol=1e-5 * np.max(np.abs(H)))
    assert np.max(np.abs(H_affine - Hfd)) > 1e-3 * np.max(np.abs(H))


def test_mimo_rows_of_a_block_structure_match_finite_differences():
    from mancal.loop.blocks import Block, block_structure
    from mancal.loop.sensitivity import mimo_sensitivity_rows

    loop, _ = _mass_spring()
    par = block_structure([Block("gain", {"k": -6.0}, free=("k",), parallel="pd"),
                           Block("derivative", {"k": -0.4, "tau_s": 0.02}, free=("k", "tau_s"), parallel="pd")],
                          2, 2)
    theta = np.asarray(par.start(), dtype=float)
    w, wt = np.array([0.3, 1.0, 2.5]), np.array([0.7, 1.0, 1.3])
    _, J, H = mimo_sensitivity_rows(LoopDerivatives(loop, par, theta), w, hessian=True, weights=wt)
    h = 1e-6 * np.maximum(np.abs(theta), 1.0)
    def jac(th):
        return mimo_sensitivity_rows(LoopDerivatives(loop, par, th), w)[1]

    steps = h[:, None] * np.eye(theta.size)
    Hfd = np.column_stack([wt @ (jac(theta + steps[i]) - jac(theta - steps[i])) / (2 * h[i])
                           for i in range(theta.size)])
    # as for the affine rows above
    np.testing.assert_allclose(H, Hfd, atol=1e-5 * np.abs(H).max())
