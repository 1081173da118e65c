"""The realistic loop (issue 10 groundwork): plant, augmented SOF form, sampled loop, costs.

Checked against independent constructions: python-control's ``c2d`` and ``feedback``, central
finite differences, CasADi's algorithmic differentiation, and numerical quadrature.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

import mancal
from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.linalg.lyapunov import UnstableError
from mancal.loop import (AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec, augment_plant, closed_loop,
                         decentralized_p, discrete_augment, discrete_cost, discrete_hessian,
                         discretize_parametrization, filtered_pd, parametrized_cost, parametrized_hessian, pd2p,
                         pid, position_selector, realistic_plant, sampled_plant, spectral_radius, van_loan, zoh)

control = pytest.importorskip("control")

# The thesis's LQR-based PD2p gains for the prototype (A/m, A s/m) on the sensor positions.
P_THESIS, D_THESIS = -11155.7, -21.733
TS = 1e-4


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def plant(proto):
    return realistic_plant(proto)


def _match_eigs(a, b):
    """Largest relative distance between two spectra matched one to one (Hungarian)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    D = np.abs(a[:, None] - b[None, :]) / np.maximum(1.0, np.abs(a)[:, None])
    r, c = scipy.optimize.linear_sum_assignment(D)
    return float(D[r, c].max())


# ---------------------------------------------------------------- elements and plant

def test_defaults_are_spec_9_2():
    spec = LoopSpec()
    assert spec.digital.Ts == 1e-4 and spec.digital.delay_samples == 1
    assert spec.amplifier.bandwidth_hz == 1.5e3 and spec.sensor.bandwidth_hz == 10e3


@pytest.mark.parametrize("make", [lambda: SensorSpec(bandwidth_hz=0.0), lambda: SensorSpec(gain=float("nan")),
                                  lambda: SensorSpec(noise_rms=-1.0), lambda: AmplifierSpec(bandwidth_hz=-1.0),
                                  lambda: DigitalSpec(Ts=0.0), lambda: DigitalSpec(delay_samples=-1),
                                  lambda: DigitalSpec(delay_samples=1.5), lambda: LoopSpec(sensor=3)])
def test_invalid_elements_are_refused(make):
    with pytest.raises(ParameterError):
        make()


def test_plant_structure(proto, plant):
    n, m = proto.B.shape
    assert (plant.n, plant.m, plant.q, plant.N) == (8, 4, 4, 16)
    # the force comes from the amplifier current, the command only reaches the amplifier
    assert np.array_equal(plant.A[:n, n:n + m], proto.B)
    assert np.all(plant.B[:n] == 0) and np.all(plant.B[n + m:] == 0)
    # DC gains: amplifier 1 A/A, sensor 1 m/m
    wa, ws = 2 * np.pi * 1.5e3, 2 * np.pi * 10e3
    assert np.allclose(np.diag(plant.A)[n:n + m], -wa) and np.allclose(np.diag(plant.A)[n + m:], -ws)
    assert np.allclose(plant.B[n:n + m], wa * np.eye(m))
    # only the sensors are measured; the currents carry the system's R
    assert np.array_equal(plant.C[:, n + m:], np.eye(4)) and np.all(plant.C[:, :n + m] == 0)
    assert np.array_equal(plant.Q[n:n + m, n:n + m], proto.R) and np.all(plant.R == 0)


def test_position_selector_needs_second_order_or_explicit():
    sysm = mancal.load_system("academic")
    fake = type("S", (), {"A": np.array([[1.0, 2.0], [3.0, 4.0]]), "name": "x"})()
    with pytest.raises(ArgumentError, match="positions="):
        position_selector(fake)
    assert position_selector(fake, [1]).tolist() == [[0.0, 1.0]]
    with pytest.raises(ArgumentError):
        position_selector(sysm, [7])


# ---------------------------------------------------------------- sampling

def test_zoh_matches_python_control_c2d(plant):
    Ad, Bd = zoh(plant.A, plant.B, TS)
    ref = control.c2d(control.ss(plant.A, plant.B, plant.C, 0), TS, "zoh")
    assert np.allclose(Ad, ref.A, rtol=1e-10, atol=1e-13)
    assert np.allclose(Bd, ref.B, rtol=1e-10, atol=1e-13 * np.abs(ref.B).max())
    sp = sampled_plant(plant, DigitalSpec(Ts=TS, delay_samples=0))
    assert np.allclose(sp.A, ref.A, rtol=1e-10, atol=1e-13) and np.array_equal(sp.C, plant.C)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_delay_states_shift_the_markov_parameters(plant, delay):
    sp = sampled_plant(plant, DigitalSpec(Ts=TS, delay_samples=delay))
    assert sp.Nd == plant.N + delay * plant.m
    Ad, Bd = zoh(plant.A, plant.B, TS)
    markov = lambda A, B, C, k: C @ np.linalg.matrix_power(A, k) @ B  # noqa: E731
    scale = np.abs(markov(Ad, Bd, plant.C, 3)).max()
    for k in range(delay + 6):
        got = markov(sp.A, sp.B, sp.C, k)
        want = np.zeros_like(got) if k < delay else markov(Ad, Bd, plant.C, k - delay)
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * scale), k
    # the input held at sample k is the command of sample k - delay
    v = np.arange(1.0, plant.m + 1.0)
    xi = sp.B @ v
    for _ in range(delay - 1):
        xi = sp.A @ xi
    assert np.allclose((sp.Gx @ xi)[plant.N:], v)


def test_discrete_controller_zoh_and_tustin_match_c2d():
    tau = 2e-4
    par = filtered_pd(2, 2, tau=tau)
    theta = np.array([-3.0, -0.02, -5.0, -0.01])
    AK, BK, CK, DK = par.blocks(theta)
    ctrl = control.ss(AK, BK, CK, DK)
    for method in ("zoh", "tustin"):
        d = discretize_parametrization(par, TS, method=method)
        ref = control.c2d(ctrl, TS, method)
        AKd, BKd, CKd, DKd = d.blocks(theta)
        mine = control.ss(AKd, BKd, CKd, DKd, TS)
        z = np.exp(1j * np.array([10.0, 1e3, 1e4, 2e4]) * TS)
        f_mine = np.array([mine(zk) for zk in z])
        f_ref = np.array([ref(zk) for zk in z])
        assert np.allclose(f_mine, f_ref, rtol=1e-10, atol=1e-12), method
    with pytest.raises(ArgumentError, match="method"):
        discretize_parametrization(par, TS, method="euler")


def test_van_loan_weight_against_quadrature(plant):
    rng = np.random.default_rng(3)
    cases = [(plant.A, plant.B, plant.Q + np.diag(rng.uniform(0, 1, plant.N)), np.eye(plant.m) * 0.3, TS)]
    A = rng.normal(size=(3, 3))
    cases.append((A, rng.normal(size=(3, 2)), np.eye(3), np.diag([1.0, 2.0]), 0.7))
    for A, B, Q, R, T in cases:
        n, m = B.shape
        _, _, Wd = van_loan(A, B, Q, R, T)
        F = np.zeros((n + m, n + m))
        F[:n, :n], F[:n, n:] = A, B
        W = np.zeros_like(F)
        W[:n, :n], W[n:, n:] = Q, R

        def integrand(t):
            E = scipy.linalg.expm(F * t)
            return E.T @ W @ E

        ref, _ = scipy.integrate.quad_vec(integrand, 0.0, T, epsabs=0.0, epsrel=1e-12, limit=400)
        assert np.allclose(Wd, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


# ---------------------------------------------------------------- augmented loop

def test_augmented_filtered_pd_equals_python_control_feedback(proto, plant):
    tau = 1e-4
    par = filtered_pd(plant.m, plant.q, tau=tau)
    kp = P_THESIS * np.array([1.0, 1.1, 0.9, 1.05])
    kd = D_THESIS * np.array([1.0, 0.95, 1.1, 0.9])
    theta = np.ravel(np.column_stack([kp, kd]))
    Acl = closed_loop(augment_plant(plant, par.nk), par.K(theta))
    # the same loop from independent blocks: amplifier, plant, sensor and one SISO
    # filtered PD per channel, closed with u = +C(s) y (the thesis's sign)
    amp = control.ss(-2 * np.pi * 1.5e3 * np.eye(4), 2 * np.pi * 1.5e3 * np.eye(4), np.eye(4), 0)
    mech = control.ss(proto.A, proto.B, np.eye(8)[:4], 0)
    sen = control.ss(-2 * np.pi * 1e4 * np.eye(4), 2 * np.pi * 1e4 * np.eye(4), np.eye(4), 0)
    G = control.series(amp, mech, sen)
    s = control.tf("s")
    chans = [control.ss(kp[i] + kd[i] * s / (tau * s + 1)) for i in range(4)]
    Kc = control.append(*chans)
    cl = control.feedback(G, Kc, sign=+1)
    assert cl.A.shape == Acl.shape
    assert _match_eigs(np.linalg.eigvals(Acl), np.linalg.eigvals(cl.A)) < 1e-8


def test_parametrizations_shapes_and_tying():
    assert decentralized_p(4, 4, tied=True).names == ("kp",)
    p = pid(4, 4, tau=1e-4)
    assert p.nk == 8 and p.size == 12
    t = pd2p(4, 4, tau=1e-4)
    f = filtered_pd(4, 4, tau=1e-4)
    # the tied structure is the per-channel one at equal gains
    assert np.array_equal(t.K([2.0, 3.0]), f.K([2.0, 3.0] * 4))
    with pytest.raises(ParameterError):
        filtered_pd(2, 2, tau=0.0)
    with pytest.raises(ArgumentError, match="pairing"):
        filtered_pd(2, 3, tau=1e-4)
    q = filtered_pd(2, 3, tau=1e-4, pairing=[(0, 2), (1, 0)])
    D = q.blocks([1.0, 0.0, 2.0, 0.0])[3]
    assert D.tolist() == [[0.0, 0.0, 1.0], [2.0, 0.0, 0.0]]


def test_pid_closed_loop_against_python_control():
    sysm = mancal.load_system("academic")
    pl = realistic_plant(sysm)
    tau = 1e-3
    par = pid(pl.m, pl.q, tau=tau)
    theta = [-8.0, -5.0, -1.0, -9.0, -6.0, -0.5]
    Acl = closed_loop(augment_plant(pl, par.nk), par.K(theta))
    G = control.ss(pl.A, pl.B, pl.C, 0)
    s = control.tf("s")
    Kc = control.append(*[control.ss(theta[3 * c] + theta[3 * c + 1] * s / (tau * s + 1) + theta[3 * c + 2] / s)
                          for c in range(2)])
    cl = control.feedback(G, Kc, sign=+1)
    assert _match_eigs(np.linalg.eigvals(Acl), np.linalg.eigvals(cl.A)) < 1e-8


# ---------------------------------------------------------------- gradients

def _central_fd(f, theta, rel=1e-6):
    g = np.zeros_like(theta)
    for j in range(theta.size):
        h = rel * max(abs(theta[j]), 1e-8)
        e = np.zeros_like(theta)
        e[j] = h
        g[j] = (f(theta + e) - f(theta - e)) / (2 * h)
    return g


@pytest.mark.parametrize("criterion", ["x0", "trace"])
def test_continuous_gradient_against_finite_differences(plant, criterion):
    par = filtered_pd(plant.m, plant.q, tau=1e-4)
    aug = augment_plant(plant, par.nk)
    if criterion == "x0":
        xp0 = plant.embed(1e-4 * np.eye(8)[0])
        W = aug.initial_weight(np.outer(xp0, xp0))
    else:
        T = plant.embedding()
        W = aug.initial_weight(T @ T.T / plant.n)
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.2, 0.8, 1.1]),
                                      D_THESIS * np.array([1.0, 0.9, 1.3, 0.7])]))
    res = parametrized_cost(aug, par, theta, W)
    fd = _central_fd(lambda t: parametrized_cost(aug, par, t, W).J, theta)
    assert np.allclose(res.grad_theta, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_discrete_gradient_against_finite_differences(plant):
    par = discretize_parametrization(filtered_pd(plant.m, plant.q, tau=1e-4), TS)
    sp = sampled_plant(plant)
    da = discrete_augment(sp, par.nk)
    xp0 = plant.embed(1e-4 * np.eye(8)[0])
    W = da.initial_weight(np.outer(xp0, xp0))
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.2, 0.8, 1.1]),
                                      D_THESIS * np.array([1.0, 0.9, 1.3, 0.7])]))
    res = discrete_cost(da, par.K(theta), W)
    g = par.gradient(res.grad_K)
    fd = _central_fd(lambda t: discrete_cost(da, par.K(t), W).J, theta)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_discrete_gradient_with_command_weight_and_no_delay():
    # a weight on the command and delay 0 exercise the cross and input terms Sbar, Rbar
    sysm = mancal.load_system("academic")
    pl = realistic_plant(sysm, command_weight=np.eye(2) * 0.5)
    par = discretize_parametrization(filtered_pd(2, 2, tau=1e-3), TS)
    da = discrete_augment(sampled_plant(pl, DigitalSpec(Ts=TS, delay_samples=0)), par.nk)
    assert np.abs(da.Rbar).max() > 0 and np.abs(da.Sbar).max() > 0
    T = pl.embedding()
    W = da.initial_weight(T @ T.T)
    theta = np.array([-8.0, -5.0, -9.0, -6.0])
    g = par.gradient(discrete_cost(da, par.K(theta), W).grad_K)
    # the academic loop's slow poles (spectral radius 0.9998) amplify rounding in J about
    # 5000-fold: a larger step keeps the finite differences above that noise
    fd = _central_fd(lambda t: discrete_cost(da, par.K(t), W).J, theta, rel=1e-4)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-8 * np.abs(fd).max())


def test_continuous_gradient_against_casadi_ad():
    ca = pytest.importorskip("casadi")
    sysm = mancal.load_system("academic")
    pl = realistic_plant(sysm, command_weight=np.eye(2) * 0.1)
    par = filtered_pd(pl.m, pl.q, tau=1e-3)
    aug = augment_plant(pl, par.nk)
    T = pl.embedding()
    W = aug.initial_weight(T @ T.T)
    nbar = aug.Abar.shape[0]
    th = ca.MX.sym("theta", par.size)
    K = ca.DM(par.K0)
    for j in range(par.size):
        K = K + th[j] * ca.DM(par.E[j])
    Abar, Bbar, Cbar = ca.DM(aug.Abar), ca.DM(aug.Bbar), ca.DM(aug.Cbar)
    Acl = Abar + Bbar @ K @ Cbar
    KC = K @ Cbar
    Qcl = ca.DM(aug.Qbar) + KC.T @ ca.DM(aug.Rbar) @ KC
    # Acl' P + P Acl + Qcl = 0 as one linear system in vec(P) (column-major vec)
    I = ca.DM.eye(nbar)
    M = ca.kron(I, Acl.T) + ca.kron(Acl.T, I)
    vecP = ca.solve(M, -ca.vec(Qcl))
    J = ca.dot(vecP, ca.vec(ca.DM(W)))
    f = ca.Function("f", [th], [J, ca.gradient(J, th), ca.hessian(J, th)[0]])
    theta = np.array([-8.0, -5.0, -9.0, -6.0])
    J_ad, g_ad, H_ad = (np.array(v) for v in f(theta))
    J_ad, g_ad = J_ad.ravel(), g_ad.ravel()
    res = parametrized_cost(aug, par, theta, W)
    # the dense Kronecker solve is less accurate than the refined Bartels-Stewart one
    assert np.isclose(res.J, J_ad[0], rtol=1e-7)
    assert np.allclose(res.grad_theta, g_ad, rtol=1e-7, atol=1e-10 * np.abs(g_ad).max())
    H = parametrized_hessian(aug, par, theta, W)
    assert np.allclose(H, H_ad, rtol=1e-6, atol=1e-9 * np.abs(H_ad).max())


def _fd_hessian(grad, theta, rel=1e-5):
    H = np.zeros((theta.size, theta.size))
    for j in range(theta.size):
        h = rel * max(abs(theta[j]), 1e-8)
        e = np.zeros_like(theta)
        e[j] = h
        H[:, j] = (grad(theta + e) - grad(theta - e)) / (2 * h)
    return 0.5 * (H + H.T)


def test_hessians_against_finite_differences_of_the_gradient(plant):
    xp0 = plant.embed(1e-4 * np.array([1.0, 0.5, -0.3, 0.2, 0, 0, 0, 0]))
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.2, 0.8, 1.1]),
                                      D_THESIS * np.array([1.0, 0.9, 1.3, 0.7])]))
    par = filtered_pd(plant.m, plant.q, tau=1e-4)
    aug = augment_plant(plant, par.nk)
    W = aug.initial_weight(np.outer(xp0, xp0))
    H = parametrized_hessian(aug, par, theta, W)
    fd = _fd_hessian(lambda t: parametrized_cost(aug, par, t, W).grad_theta, theta)
    assert np.allclose(H, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
    dpar = discretize_parametrization(par, TS)
    da = discrete_augment(sampled_plant(plant), dpar.nk)
    Wd = da.initial_weight(np.outer(xp0, xp0))
    Hd = discrete_hessian(da, dpar, theta, Wd)
    fdd = _fd_hessian(lambda t: dpar.gradient(discrete_cost(da, dpar.K(t), Wd).grad_K), theta)
    assert np.allclose(Hd, fdd, rtol=1e-4, atol=1e-6 * np.abs(fdd).max())


def test_unstable_loops_have_no_cost(plant):
    par = filtered_pd(plant.m, plant.q, tau=1e-4)
    aug = augment_plant(plant, par.nk)
    W = aug.initial_weight(np.eye(plant.N))
    with pytest.raises(UnstableError):
        parametrized_cost(aug, par, np.zeros(par.size), W)      # the open bearing is unstable
    dpar = discretize_parametrization(par, TS)
    da = discrete_augment(sampled_plant(plant), dpar.nk)
    with pytest.raises(NumericalError, match="spectral radius"):
        discrete_cost(da, dpar.K(np.zeros(dpar.size)), da.initial_weight(np.eye(plant.N)))


# ---------------------------------------------------------------- the prototype's loop

def test_thesis_pd2p_from_the_sensors_stabilizes_the_sampled_prototype(plant):
    # PD2p realized from the sensors with a derivative filter of tau = Ts, sampled at 10 kHz
    # with a one-sample delay, amplifier 1.5 kHz, sensor 10 kHz (SPEC 9.2 defaults).
    par = discretize_parametrization(pd2p(plant.m, plant.q, tau=TS), TS)
    da = discrete_augment(sampled_plant(plant), par.nk)
    rho = spectral_radius(da.closed_loop(par.K([P_THESIS, D_THESIS])))
    assert rho < 1.0
    assert rho == pytest.approx(0.983, abs=2e-3)        # measured: 0.98303
    # the continuous realistic loop (no sampling) is stable too
    cpar = pd2p(plant.m, plant.q, tau=TS)
    assert np.linalg.eigvals(closed_loop(augment_plant(plant, cpar.nk), cpar.K([P_THESIS, D_THESIS]))).real.max() < 0


def test_sampled_cost_tends_to_the_continuous_one(plant):
    # Van Loan weights make the discrete cost the continuous integral of the sampled loop;
    # as Ts -> 0 (no delay) it tends to the continuous loop's cost.
    tau = 1e-4
    cpar = pd2p(plant.m, plant.q, tau=tau)
    aug = augment_plant(plant, cpar.nk)
    xp0 = plant.embed(1e-4 * np.eye(8)[0])
    Jc = parametrized_cost(aug, cpar, [P_THESIS, D_THESIS], aug.initial_weight(np.outer(xp0, xp0))).J
    rel = []
    for Ts in (2e-6, 5e-7):
        par = discretize_parametrization(cpar, Ts)
        da = discrete_augment(sampled_plant(plant, DigitalSpec(Ts=Ts, delay_samples=0)), par.nk)
        Jd = discrete_cost(da, par.K([P_THESIS, D_THESIS]), da.initial_weight(np.outer(xp0, xp0))).J
        rel.append(abs(Jd - Jc) / Jc)
    assert rel[1] < rel[0] < 5e-2
    assert rel[1] < 1e-2


# ---------------------------------------------------------------- sensitivity at the sensor point

def test_sensor_sensitivity_against_python_control(proto, plant, ss_response):
    from mancal.loop.sensitivity import sensor_sensitivity, sensor_sensitivity_peaks

    tau = 1e-4
    par = filtered_pd(plant.m, plant.q, tau=tau)
    kp = P_THESIS * np.array([1.0, 1.1, 0.9, 1.05])
    kd = D_THESIS * np.array([1.0, 0.95, 1.1, 0.9])
    theta = np.ravel(np.column_stack([kp, kd]))
    w = 2 * np.pi * np.array([10.0, 300.0, 520.0, 2e3, 8e3])
    # continuous: S = (I - G K)^-1 with the loop's blocks built by python-control
    G = control.ss(plant.A, plant.B, plant.C, 0)
    AK, BK, CK, DK = par.blocks(theta)
    Kc = control.ss(AK, BK, CK, DK)
    S_ref = control.feedback(control.ss([], [], [], np.eye(4)), G * Kc, sign=+1)
    S = sensor_sensitivity(augment_plant(plant, par.nk), par.K(theta), w)
    assert np.allclose(S, np.array([ss_response(S_ref, 1j * wk) for wk in w]), rtol=1e-8, atol=1e-10)
    # sampled: the discrete plant (with its delay) and the discrete controller
    dpar = discretize_parametrization(par, TS)
    sp = sampled_plant(plant)
    da = discrete_augment(sp, dpar.nk)
    Gd = control.ss(sp.A, sp.B, sp.C, 0, TS)
    Kd = control.ss(*dpar.blocks(theta), TS)
    Sd_ref = control.feedback(control.ss([], [], [], np.eye(4), TS), Gd * Kd, sign=+1)
    Sd = sensor_sensitivity(da, dpar.K(theta), w, Ts=TS)
    assert np.allclose(Sd, np.array([ss_response(Sd_ref, np.exp(1j * wk * TS)) for wk in w]), rtol=1e-8, atol=1e-10)
    # peaks: refined maxima are at least the grid values and match a dense scan
    res = sensor_sensitivity_peaks(da, dpar.K(theta), Ts=TS)
    dense = np.logspace(np.log10(2 * np.pi * 50), np.log10(np.pi / TS), 20000)
    Sdense = sensor_sensitivity(da, dpar.K(theta), dense, Ts=TS)
    for i in range(4):
        assert res.peaks[i] >= np.abs(Sdense[:, i, i]).max() * (1 - 1e-9)
        assert res.peaks[i] <= np.abs(Sdense[:, i, i]).max() * (1 + 1e-4)
    assert res.mimo_peak >= max(res.peaks) * (1 - 1e-12)


def test_thesis_pd2p_zones_on_the_realistic_loop(plant):
    """The thesis's PD2p from the sensors: zone A everywhere on the continuous realistic loop,
    but sampling and the delay raise the peaks (measured at tau = Ts: 2.39 and 2.88 per
    channel, MIMO 3.01)."""
    from mancal.loop.sensitivity import sensor_sensitivity_peaks

    par = pd2p(plant.m, plant.q, tau=TS)
    cont = sensor_sensitivity_peaks(augment_plant(plant, par.nk), par.K([P_THESIS, D_THESIS]))
    dpar = discretize_parametrization(par, TS)
    samp = sensor_sensitivity_peaks(discrete_augment(sampled_plant(plant), dpar.nk), dpar.K([P_THESIS, D_THESIS]),
                                    Ts=TS)
    assert max(cont.peaks) < 1.5 and set(cont.zones) == {"A"}
    assert all(s > 1.5 * c for s, c in zip(samp.peaks, cont.peaks))
    assert np.allclose(samp.peaks, [2.3896, 2.8832, 2.3896, 2.8832], atol=1e-3)


# ---------------------------------------------------------------- invariant-ellipsoid bounds

def _pd_loop(plant):
    par = filtered_pd(plant.m, plant.q, tau=1e-4)
    aug = augment_plant(plant, par.nk)
    theta = np.ravel(np.column_stack([P_THESIS * np.array([1.0, 1.2, 0.8, 1.1]),
                                      D_THESIS * np.array([1.0, 0.9, 1.3, 0.7])]))
    return par, aug, theta


@pytest.mark.parametrize("initial", ["point", "ellipsoid"])
def test_output_bound_gradient_against_finite_differences(plant, initial):
    from mancal.loop.ellipsoid import output_bound

    par, aug, theta = _pd_loop(plant)
    nbar = aug.Abar.shape[0]
    c = np.eye(nbar)[plant.currents.start + 1]                 # coil current i_bx
    if initial == "point":
        kw = {"point": np.r_[plant.embed(1e-4 * np.array([1.0, 0.3, 0, 0, 0, 0, 0, 0])), np.zeros(par.nk)]}
    else:
        T = np.zeros((nbar, 2))
        T[:plant.N] = plant.embedding()[:, :2]
        kw = {"ellipsoid": T, "shape": np.diag([1e8, 4e8])}    # |x_c| <= 1e-4, |x_d| <= 5e-5
    g = par.gradient(output_bound(aug, par.K(theta), c, **kw).grad_K)
    fd = _central_fd(lambda t: output_bound(aug, par.K(t), c, **kw).g, theta)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_output_bound_holds_along_trajectories_from_the_ellipsoid(plant):
    from mancal.loop.ellipsoid import output_bound

    par, aug, theta = _pd_loop(plant)
    K = par.K(theta)
    Acl = closed_loop(aug, K)
    nbar = Acl.shape[0]
    x0 = np.r_[plant.embed(1e-4 * np.eye(8)[0]), np.zeros(par.nk)]
    t = np.linspace(0.0, 0.03, 3001)
    Phi = scipy.linalg.expm(Acl * (t[1] - t[0]))
    rng = np.random.default_rng(7)
    for k in range(plant.m):
        c = np.eye(nbar)[plant.currents.start + k]
        res = output_bound(aug, K, c, point=x0)
        P = parametrized_cost(aug, par, theta, np.zeros((nbar, nbar))).P
        # starts: the point itself, the bound's worst state, random points on {x' P x = rho}
        starts = [x0, res.worst_state]
        for _ in range(5):
            v = rng.normal(size=nbar)
            starts.append(v * np.sqrt(res.rho / (v @ P @ v)))
        for xs in starts:
            x, zmax = xs.copy(), abs(c @ xs)
            for _ in range(t.size - 1):
                x = Phi @ x
                zmax = max(zmax, abs(c @ x))
            assert zmax <= res.bound * (1 + 1e-9)
        # tight for the ellipsoid: attained at t = 0 by its worst state
        assert abs(c @ res.worst_state) == pytest.approx(res.bound, rel=1e-9)


# ---------------------------------------------------------------- unconstrained stabilizing descent

def test_sampled_design_is_a_certified_local_minimum_and_beats_the_continuous_one(plant):
    from mancal.loop.design import design_continuous, design_sampled

    T = plant.embedding()
    par = pd2p(plant.m, plant.q, tau=TS)
    aug = augment_plant(plant, par.nk)
    cont = design_continuous(aug, par, [P_THESIS, D_THESIS], aug.initial_weight(T @ T.T / plant.n))
    dpar = discretize_parametrization(par, TS)
    da = discrete_augment(sampled_plant(plant), dpar.nk)
    Wd = da.initial_weight(T @ T.T / plant.n)
    samp = design_sampled(da, dpar, [P_THESIS, D_THESIS], Wd)
    for res in (cont, samp):
        assert res.converged and res.hessian_pd and res.J < res.J0
        # first-order condition in the Hessian's metric (Newton decrement)
        assert res.gradient @ np.linalg.solve(res.hessian, res.gradient) <= 1e-10 * res.J
    assert spectral_radius(da.closed_loop(dpar.K(samp.theta))) < 1.0
    # designing on the sampled loop pays: the continuous optimum costs more once sampled
    J_cont_on_sampled = discrete_cost(da, dpar.K(cont.theta), Wd).J
    assert samp.J < J_cont_on_sampled
    # and the sampled loop is dearer than the continuous one at its own optimum
    assert samp.J > cont.J


def test_design_refuses_a_non_stabilizing_start(plant):
    from mancal.loop.design import design_continuous

    par = pd2p(plant.m, plant.q, tau=TS)
    aug = augment_plant(plant, par.nk)
    with pytest.raises(ArgumentError, match="do not stabilize"):
        design_continuous(aug, par, [0.0, 0.0], aug.initial_weight(np.eye(plant.N)))


def test_sampled_cost_is_the_continuous_integral_of_the_hybrid_loop(plant):
    """Van Loan's weights make the discrete cost the continuous integral of the sampled-data
    loop: simulate the hybrid loop (continuous plant, held input, delayed discrete
    controller) and integrate ``xp'Q xp + u'R u`` by Simpson's rule inside every sample."""
    pl = realistic_plant(mancal.load_system("prototype"), command_weight=np.eye(4) * 0.2)
    par = discretize_parametrization(pd2p(pl.m, pl.q, tau=TS), TS)
    sp = sampled_plant(pl)
    da = discrete_augment(sp, par.nk)
    K = par.K([P_THESIS, D_THESIS])
    xp = pl.embed(1e-4 * np.array([1.0, -0.4, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]))
    xi0 = np.zeros(da.Abar.shape[0])
    xi0[:pl.N] = xp
    Jd = discrete_cost(da, K, np.outer(xi0, xi0)).J
    AK, BK, CK, DK = par.blocks([P_THESIS, D_THESIS])
    sub = 32
    h = TS / sub
    Ah, Bh = zoh(pl.A, pl.B, h)
    wts = np.ones(sub + 1)
    wts[1:-1:2], wts[2:-1:2] = 4.0, 2.0
    z = np.zeros(par.nk)
    w = np.zeros(pl.m)                      # the delay line: the input held in this sample
    J = 0.0
    for _ in range(2500):
        y = pl.C @ xp
        v = CK @ z + DK @ y
        z = AK @ z + BK @ y
        u = w
        stage = []
        x = xp
        for j in range(sub + 1):
            stage.append(x @ pl.Q @ x + u @ pl.R @ u)
            if j < sub:
                x = Ah @ x + Bh @ u
        J += h / 3.0 * float(wts @ np.array(stage))
        xp, w = x, v
    assert J == pytest.approx(Jd, rel=1e-6)
