"""Controllers assembled from blocks (:mod:`mancal.loop.blocks`): each block's realization
against its transfer function (python-control), the exact hold against SciPy, the map's
derivatives and the LQ engine's Hessian against finite differences, the bounds, the spec
files and the prototype's filtered PD with free filter and a ripple notch against proto-pd.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

import mancal
from mancal.cli.main import main
from mancal.errors import ArgumentError, ParameterError
from mancal.loop.augment import augment_plant, filtered_pd
from mancal.loop.constrained import (LoopDerivatives, SensitivityLimit, TrajectoryLimit,
                                     sensitivity_constraint, trajectory_constraint)
from mancal.loop.cost import parametrized_cost, parametrized_hessian
from mancal.loop.design import design_continuous
from mancal.loop.plant import realistic_plant
from mancal.loop.block_spec import block_transfer, structure_from_dict
from mancal.loop.blocks import Block, BlockStructure, block_structure
from mancal.loop.controller import controller_from_dict, discretize_controller
from mancal.loop.controller_loop import settled_state
from mancal.loop.nonlinear_loop import NonlinearSampledLoop
from mancal.loop.spec import load_spec, spec_from_dict, tie_channels
from mancal.loop.sampled import discretize_parametrization, sampled_engine
from mancal.synthesis.spec_design import DesignSetup, design_from_spec

control = pytest.importorskip("control")

TP = 2.0 * math.pi
W_TEST = TP * np.array([3.0, 70.0, 240.0, 900.0, 5e3])      # rad/s: below, around and above the corners


def _tf_of(par: BlockStructure, theta, s):
    AK, BK, CK, DK = par.blocks(theta)
    n = AK.shape[0]
    return np.array([(DK + CK @ np.linalg.solve(z * np.eye(n) - AK, BK))[0, 0] if n else DK[0, 0] for z in s])


CASES = [
    (Block("gain", {"k": -3.5}), control.tf([-3.5], [1.0])),
    (Block("integrator", {"k": 40.0}), control.tf([40.0], [1.0, 0.0])),
    (Block("integrator", {"k": 40.0, "leak_hz": 2.0}), control.tf([40.0], [1.0, TP * 2.0])),
    (Block("derivative", {"k": -20.0, "tau_s": 1e-4}), control.tf([-20.0, 0.0], [1e-4, 1.0])),
    (Block("leadlag", {"f_zero_hz": 100.0, "f_pole_hz": 800.0}),
     control.tf([1.0 / (TP * 100.0), 1.0], [1.0 / (TP * 800.0), 1.0])),
    (Block("lowpass", {"f_hz": 300.0}), control.tf([TP * 300.0], [1.0, TP * 300.0])),
    (Block("lowpass2", {"f_hz": 300.0, "zeta": 0.4}),
     control.tf([(TP * 300.0) ** 2], [1.0, 2 * 0.4 * TP * 300.0, (TP * 300.0) ** 2])),
    (Block("notch", {"f_hz": 240.0, "zeta_z": 0.02, "zeta_p": 0.6}),
     control.tf([1.0, 2 * 0.02 * TP * 240.0, (TP * 240.0) ** 2], [1.0, 2 * 0.6 * TP * 240.0, (TP * 240.0) ** 2])),
    (Block("notch", {"f_hz": 240.0, "zeta_z": 0.6, "zeta_p": 0.05}),           # a peak filter
     control.tf([1.0, 2 * 0.6 * TP * 240.0, (TP * 240.0) ** 2], [1.0, 2 * 0.05 * TP * 240.0, (TP * 240.0) ** 2])),
    (Block("statespace", {"A": [[-100.0, 50.0], [-50.0, -300.0]], "B": [[1.0], [2.0]], "C": [[3.0, -1.0]],
                          "D": [[0.5]]}),
     control.ss([[-100.0, 50.0], [-50.0, -300.0]], [[1.0], [2.0]], [[3.0, -1.0]], [[0.5]])),
]


@pytest.mark.parametrize("block, ref", CASES, ids=lambda v: v.label if isinstance(v, Block) else "")
def test_block_realization_is_its_transfer_function(block, ref):
    par = block_structure([block], 1, 1)
    s = 1j * W_TEST
    got = _tf_of(par, par.start(), s)
    want = np.array([complex(ref(z)) for z in s])
    # small well-scaled realizations against the polynomial form: agreement to ~1e-13
    # relative; 1e-10 leaves three decades for the polynomial evaluation near the notch zero
    assert np.allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    assert np.allclose(block_transfer(block, s), want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def test_series_and_parallel_stages():
    notch = Block("notch", {"f_hz": 240.0, "zeta_z": 0.1, "zeta_p": 0.5})
    kp = Block("gain", {"k": -9000.0}, parallel="pd")
    kd = Block("derivative", {"k": -20.0, "tau_s": 1e-4}, parallel="pd")
    lead = Block("leadlag", {"f_zero_hz": 150.0, "f_pole_hz": 900.0})
    par = block_structure([notch, kp, kd, lead], 1, 1)
    s = 1j * W_TEST
    ref = (control.tf([1.0, 2 * 0.1 * TP * 240, (TP * 240) ** 2], [1.0, 2 * 0.5 * TP * 240, (TP * 240) ** 2])
           * (control.tf([-9000.0], [1.0]) + control.tf([-20.0, 0.0], [1e-4, 1.0]))
           * control.tf([1 / (TP * 150), 1.0], [1 / (TP * 900), 1.0]))
    want = np.array([complex(ref(z)) for z in s])
    assert par.nk == 4
    assert np.allclose(_tf_of(par, par.start(), s), want, rtol=1e-9)


def test_mimo_statespace_beside_the_channels():
    A, B, C, D = [[-50.0]], [[1.0, 2.0]], [[3.0], [4.0]], [[0.0, 1.0], [0.5, 0.0]]
    par = block_structure([Block("gain", {"k": -2.0}),
                           Block("statespace", {"A": A, "B": B, "C": C, "D": D}, free=("D",), mimo=True)], 2, 2)
    z = 1j * 30.0
    AK, BK, CK, DK = par.blocks(par.start())
    got = DK + CK @ np.linalg.solve(z * np.eye(AK.shape[0]) - AK, BK)
    want = -2.0 * np.eye(2) + np.array(D) + np.array(C) @ np.array(B) / (z + 50.0)
    assert par.names == ("mimo.statespace.D11", "mimo.statespace.D12", "mimo.statespace.D21", "mimo.statespace.D22")
    assert np.allclose(got, want, rtol=1e-12)


def test_the_filtered_pd_of_blocks_is_the_filtered_pd():
    # a second formulation: kp + kd s / (tau s + 1) from blocks, tau fixed, tied as proto-pd
    blocks = [Block("gain", {"k": -1.0}, free=("k",), parallel="pd"),
              Block("derivative", {"k": -1.0, "tau_s": 1e-4}, free=("k",), parallel="pd")]
    par = block_structure(blocks, 4, 4, groups=[[0, 2], [1, 3]], group_names=["a", "b"])
    ref = tie_channels(filtered_pd(4, 4, tau=1e-4), [[1, 3], [2, 4]])
    theta = np.array([-9438.1, -11.43, -9411.5, -10.97])
    for Ts in (None, 1e-4):
        p, r = (par, ref) if Ts is None else (par.discretized(Ts), discretize_parametrization(ref, Ts))
        K, Kr = p.K(theta), r.K(theta)
        # the hold: SciPy's expm against the scaled Taylor series, both at the rounding level
        assert np.allclose(K, Kr, rtol=1e-13, atol=1e-13 * np.abs(Kr).max())
        assert np.allclose(p.jacobian(theta), r.E, rtol=1e-12, atol=1e-12 * np.abs(r.E).max())


def test_exact_hold_of_a_unit_against_scipy():
    blk = Block("notch", {"f_hz": 2000.0, "zeta_z": 0.05, "zeta_p": 0.7})
    Ts = 1e-3                                   # ||[A B]|| Ts ~ 30: 5 squarings' worth of scaling
    d = block_structure([blk], 1, 1).discretized(Ts)
    AK, BK, _, _ = block_structure([blk], 1, 1).blocks([])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2:] = AK, BK
    E = scipy.linalg.expm(M * Ts)
    AKd, BKd, _, _ = d.blocks([])
    assert np.allclose(AKd, E[:2, :2], rtol=1e-12, atol=1e-13) and np.allclose(BKd, E[:2, 2:], rtol=1e-12, atol=1e-13)


def test_exact_hold_of_coupled_stages_against_scipy():
    # the lead-lag after the PD: series couplings ~1e5 times the blocks' own A (A_K block triangular)
    par, Ts = _pd_notch(), 1e-4
    th = par.start()
    AK, BK, CK, DK = par.blocks(th)
    ref = discretize_controller(AK, BK, CK, DK, Ts, "zoh", 1)
    AKd, BKd, CKd, DKd = par.discretized(Ts).blocks(th)
    # SciPy's Pade expm and the Taylor series agree to a few 1e-13 of each matrix's scale
    for got, want in ((AKd, ref.A), (BKd, ref.B), (CKd, ref.C), (DKd, ref.D)):
        assert np.allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


def _pd_notch(Ts=None):
    blocks = [Block("notch", {"f_hz": 240.0, "zeta_z": 0.2, "zeta_p": 0.5}, free=("f_hz", "zeta_z", "zeta_p")),
              Block("gain", {"k": -9500.0}, free=("k",), parallel="pd"),
              Block("derivative", {"k": -15.0, "tau_s": 8e-5}, free=("k", "tau_s"), parallel="pd"),
              Block("leadlag", {"f_zero_hz": 300.0, "f_pole_hz": 2000.0}, free=("f_zero_hz", "f_pole_hz"))]
    par = block_structure(blocks, 4, 4, groups=[[0, 2], [1, 3]], group_names=["a", "b"])
    return par if Ts is None else par.discretized(Ts)


@pytest.mark.parametrize("Ts", [None, 1e-4])
def test_jacobian_and_curvature_against_finite_differences(Ts):
    par = _pd_notch(Ts)
    rng = np.random.default_rng(4)
    th = par.start() + 0.05 * rng.standard_normal(par.size)
    G = rng.standard_normal(par.shape)
    J, H = par.jacobian(th), par.curvature(th, G)
    h = 1e-5       # theta is O(1..10): central differences err ~h^2 K''' ~ 1e-10 relative, rounding ~1e-11
    for j in range(par.size):
        e = np.zeros(par.size)
        e[j] = h
        dK = (par.K(th + e) - par.K(th - e)) / (2 * h)
        assert np.allclose(J[j], dK, rtol=1e-6, atol=1e-6 * np.abs(J[j]).max())
        dJ = np.tensordot(par.jacobian(th + e) - par.jacobian(th - e), G, axes=([1, 2], [0, 1])) / (2 * h)
        assert np.allclose(H[j], dJ, rtol=1e-6, atol=1e-6 * np.abs(H).max())
    assert np.allclose(H, H.T, rtol=1e-12, atol=1e-12 * np.abs(H).max())


@pytest.fixture(scope="module")
def prototype_setup():
    return DesignSetup(load_spec("proto-pd-notch"), mancal.load_system("prototype"), True)


def test_engine_gradient_and_hessian_with_curvature(prototype_setup):
    st = prototype_setup
    eng = sampled_engine(st.loop, st.par.gain_map())
    th = st.theta0 + np.linspace(-0.05, 0.05, st.par.size)

    def grad(t):
        pt = eng.point(t)
        return eng.gradient(pt, eng.adjoint(pt, st.W))

    pt = eng.point(th)
    L = eng.adjoint(pt, st.W)
    g, H = eng.gradient(pt, L), eng.hessian(pt, L)
    J0 = eng.cost(pt, st.W)
    h = 1e-5        # J ~ 5e4 with Stein solves accurate to ~1e-13: FD error ~1e-8 of |g|, far below 1e-5
    Hfd = np.empty_like(H)
    for j in range(th.size):
        e = np.zeros(th.size)
        e[j] = h
        Jp, Jm = eng.cost(eng.point(th + e), st.W), eng.cost(eng.point(th - e), st.W)
        assert abs(g[j] - (Jp - Jm) / (2 * h)) <= 1e-5 * max(np.abs(g).max(), 1e-3 * J0)
        Hfd[:, j] = (grad(th + e) - grad(th - e)) / (2 * h)
    scale = np.abs(H).max()
    assert np.allclose(H, Hfd, atol=1e-5 * scale)
    # the curvature of the nonaffine map is a visible part of the exact Hessian
    curv = eng.curvature(pt, L)
    assert np.abs(curv).max() > 1e-2 * scale
    assert not np.allclose(H - curv, Hfd, atol=1e-5 * scale)
    v = np.cos(np.arange(th.size))
    assert np.allclose(eng.hessian_vector(pt, L, v), H @ v, atol=1e-8 * scale * np.abs(v).sum())


def test_continuous_design_of_blocks_is_the_filtered_pd_design():
    system = mancal.load_system("prototype")
    plant = realistic_plant(system)
    ref = tie_channels(filtered_pd(4, 4, tau=1e-4), [[1, 3], [2, 4]])
    blocks = [Block("gain", {"k": -11155.7}, free=("k",), parallel="pd"),
              Block("derivative", {"k": -21.733, "tau_s": 1e-4}, free=("k",), parallel="pd")]
    par = block_structure(blocks, 4, 4, groups=[[0, 2], [1, 3]], group_names=["a", "b"])
    aug = augment_plant(plant, par.nk)
    T = plant.embedding()
    W = aug.initial_weight(T @ T.T / 8)
    theta0 = np.array([-11155.7, -21.733, -11155.7, -21.733])
    a, b = design_continuous(aug, ref, theta0, W), design_continuous(aug, par, theta0, W)
    assert a.converged and b.converged
    # one problem, two formulations: the optimum agrees to the Newton decrement's 1e-12 of J
    assert b.J == pytest.approx(a.J, rel=1e-10) and np.allclose(b.theta, a.theta, rtol=1e-6)


def test_continuous_hessian_of_a_block_map_against_finite_differences():
    plant = realistic_plant(mancal.load_system("prototype"))
    par = _pd_notch()
    aug = augment_plant(plant, par.nk)
    T = np.zeros((aug.Abar.shape[0], plant.n))
    T[:plant.N] = plant.embedding()
    AK, BK, _, _ = par.blocks(par.start())           # a fixed weight: the controller settled at the start
    T[plant.N:] = settled_state(AK, BK, plant.C @ plant.embedding(), discrete=False)
    W = T @ T.T / plant.n
    th = par.start()
    H = parametrized_hessian(aug, par, th, W)
    h = 1e-5        # refined Lyapunov solves of the stiff loop: gradients to ~1e-11 relative
    for j in range(par.size):
        e = np.zeros(par.size)
        e[j] = h
        fd = (parametrized_cost(aug, par, th + e, W).grad_theta - parametrized_cost(aug, par, th - e, W).grad_theta)
        assert np.allclose(H[:, j], fd / (2 * h), atol=1e-5 * np.abs(H).max())


def test_nonlinear_loop_response_derivatives_with_blocks(prototype_setup):
    st = prototype_setup
    nl = NonlinearSampledLoop(st.system, st.plant, st.loop, st.par, st.spec.loop.digital, steps=12)
    th = st.theta0 + np.linspace(-0.03, 0.03, st.par.size)
    r = nl.response(st.par, th, st.x0)
    # the map enters the CasADi step itself: the LTI-loop's K at every sample is the block map's
    K = st.par.K(th)
    assert np.allclose(np.asarray(ca_eval(st.par, th)), K, rtol=1e-14, atol=1e-14 * np.abs(K).max())
    h = 1e-5       # the states are ~1e-4 m: FD error ~h^2 relative, rounding ~1e-16 / h ~ 1e-11
    for j in (0, 1, 4):
        e = np.zeros(th.size)
        e[j] = h
        rp, rm = nl.response(st.par, th + e, st.x0), nl.response(st.par, th - e, st.x0)
        scale = np.abs(r.dX[:, j]).max()
        assert np.allclose(r.dX[:, j], (rp.X - rm.X) / (2 * h), atol=1e-6 * scale)
        scale2 = np.abs(r.d2X[:, j]).max()
        assert np.allclose(r.d2X[:, j], (rp.dX - rm.dX) / (2 * h), atol=1e-5 * scale2)


def ca_eval(par, th):
    t = ca.SX.sym("t", par.size)
    return ca.Function("K", [t], [par.casadi_gain(t)])(th)


def test_positive_parameters_keep_the_blocks_stable():
    par = _pd_notch()
    rng = np.random.default_rng(7)
    for _ in range(5):
        th = par.start() + 8.0 * rng.standard_normal(par.size)
        th[[1, 7]] = np.clip(th[[1, 7]], -30, 0)          # damping ratios from 1e-13 to 1
        AK = par.blocks(th)[0]
        assert np.all(np.linalg.eigvals(AK).real < 0)      # every filter pole in the left half plane
    assert all(v > 0 for k, v in par.values(par.start() - 40.0).items() if not k.endswith(".k"))


def test_block_bounds_are_box_bounds_of_the_design_variables():
    par = block_structure([Block("derivative", {"k": -1.0, "tau_s": 1e-4}, free=("k", "tau_s"),
                                 bounds={"tau_s": (5e-5, 1e-2), "k": (-50.0, 0.0)})], 1, 1)
    assert par.theta_bounds() == {"c1.derivative.k": (-50.0, 0.0),
                                  "c1.derivative.tau_s": (math.log(5e-5), math.log(1e-2))}
    with pytest.raises(ParameterError, match="bounds.tau_s"):
        block_structure([Block("derivative", {"k": -1.0, "tau_s": 1e-4}, free=("tau_s",),
                               bounds={"tau_s": (2e-4, 1e-2)})], 1, 1)


def test_prototype_notch_design_improves_on_proto_pd(tmp_path, capsys):
    pd_spec, notch_spec = load_spec("proto-pd"), load_spec("proto-pd-notch")
    # side by side: the same system, loop, criterion, x0 and initial controller state
    for key in ("system", "loop", "criterion", "x0", "initial_state", "tied"):
        assert getattr(pd_spec, key) == getattr(notch_spec, key)
    assert notch_spec.blocks[0].values["f_hz"] == pytest.approx(1.0 / mancal.load_system("prototype").plant.period)
    pd = design_from_spec(pd_spec)
    notch = design_from_spec(notch_spec)
    assert pd.ok and notch.ok
    Jpd, Jn = pd.to_dict()["cost"], notch.to_dict()["cost"]
    # the block structure holds proto-pd's (zeta_z = zeta_p, tau = 1e-4): it cannot do worse;
    # the free filter and notch gain a few percent, far above IPOPT's tolerance of 1e-9
    assert Jn < 0.99 * Jpd
    ctl = notch.controller
    d = ctl.to_dict()
    assert d["structure"]["form"] == "blocks" and set(d["parameters"]) == set(notch.unconstrained.names)
    assert all(v > 0 for k, v in d["parameters"].items() if not k.endswith(".k"))
    back = controller_from_dict(d, "notch.json")         # reloads: both realizations, one controller
    assert np.array_equal(back.A, ctl.A) and np.array_equal(back.discrete.A, ctl.discrete.A)
    again, theta = structure_from_dict(back.results["structure"], "notch.json")   # the recorded blocks
    assert np.allclose(again.K(theta), np.block([[ctl.D, ctl.C], [ctl.B, ctl.A]]), rtol=1e-12, atol=1e-9)
    path = ctl.write(tmp_path / "notch.json")            # simulates and exports like any controller file
    assert main(["export", "c", str(path), "--out", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "mancal_controller.c").is_file()
    capsys.readouterr()
    assert main(["simulate", "--controller", str(path), "--model", "lti", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stabilizing"] is True


BASE = {"form": "blocks", "tied": "axes",
        "blocks": [{"kind": "gain", "k": -11155.7, "free": ["k"], "parallel": "pd"},
                   {"kind": "derivative", "k": -21.733, "tau_s": 1e-4, "free": ["k"], "parallel": "pd"}]}


def _spec(**changes):
    ctl = {**BASE, **changes}
    return spec_from_dict({"controller": ctl}, "bad.toml")


@pytest.mark.parametrize("blocks, message", [
    ([{"kind": "pid", "k": 1.0}], "controller.blocks[0].kind must be one of"),
    ([{"kind": "gain", "k": 1.0, "gain": 2.0}], "unknown key(s) controller.blocks[0].gain"),
    ([{"kind": "notch", "f_hz": 240.0, "zeta_z": 0.1, "zeta_p": 0.0}], "controller.blocks[0]: block notch: zeta_p"),
    ([{"kind": "lowpass", "f_hz": 100.0, "free": ["tau_s"]}], "controller.blocks[0]: block lowpass: unknown or fixed"),
    ([{"kind": "derivative", "k": -1.0}], "controller.blocks[0]: block derivative: missing tau_s"),
    ([{"kind": "lowpass", "f_hz": "fast"}], "f_hz must be a number"),
    ([], "controller.blocks must be a non-empty array"),
])
def test_bad_block_specs_name_file_and_key(blocks, message):
    with pytest.raises(ParameterError) as exc:
        _spec(blocks=blocks)
    assert str(exc.value).startswith("bad.toml: ") and message in str(exc.value)


def test_bad_block_use_gives_clear_errors():
    with pytest.raises(ParameterError, match="unknown key.*controller.tau"):
        _spec(tau=1e-4)
    with pytest.raises(ParameterError, match="bad.toml: constraints.bounds do not apply"):
        spec_from_dict({"controller": BASE, "constraints": {"bounds": {"a.gain.k": [-1e5, 0.0]}}}, "bad.toml")
    system = mancal.load_system("prototype")
    moving = _spec(blocks=[{"kind": "gain", "k": -9000.0, "free": ["k"]},
                           {"kind": "lowpass", "f_hz": 2000.0}])
    with pytest.raises(ParameterError, match="settled.*a.gain.k moves it"):
        DesignSetup(moving, system, True)
    par = DesignSetup(_spec(), system, True).par
    with pytest.raises(ArgumentError, match="not affine"):
        par.E
    with pytest.raises(ArgumentError, match="theta must have 4 entries"):
        par.K([1.0])


def test_sensitivity_rows_of_a_block_map_against_finite_differences(prototype_setup):
    st = prototype_setup
    w = 2 * np.pi * np.array([200.0, 766.0, 1500.0])
    lim = SensitivityLimit(3.0, w, st.spec.loop.digital.Ts)
    th = st.theta0 + np.linspace(-0.05, 0.05, st.par.size)
    wts = np.cos(np.arange(w.size * st.plant.q))
    h, jac, H = sensitivity_constraint(LoopDerivatives(st.loop, st.par, th), lim, weights=wts)
    step = 1e-5    # |S|^2 ~ 1 with solves to ~1e-13: FD error ~1e-8 of the Jacobian's scale
    for j in range(th.size):
        e = np.zeros(th.size)
        e[j] = step
        hp, jp, _ = sensitivity_constraint(LoopDerivatives(st.loop, st.par, th + e), lim, hessian=False)
        hm, jm, _ = sensitivity_constraint(LoopDerivatives(st.loop, st.par, th - e), lim, hessian=False)
        assert np.allclose(jac[:, j], (hp - hm) / (2 * step), atol=1e-6 * np.abs(jac).max())
        assert np.allclose(H[:, j], wts @ (jp - jm) / (2 * step), atol=1e-6 * np.abs(H).max())
    # the tangent affine structure has the same rows and Jacobian but misses the map's curvature
    _, jac_t, H_t = sensitivity_constraint(LoopDerivatives(st.loop, st.par.local(th), th), lim, weights=wts)
    assert np.allclose(jac_t, jac, atol=1e-9 * np.abs(jac).max()) and np.abs(H_t - H).max() > 0.1 * np.abs(H).max()


def test_sampled_trajectory_rows_of_a_block_map_against_finite_differences(prototype_setup):
    st = prototype_setup
    c = np.eye(st.nbar)[st.plant.currents.start]                   # the coil current of a.u_x
    lim = TrajectoryLimit("current", c, 1.0, np.vstack([st.x0, 0.5 * st.x0]), 30)
    th = st.theta0 + np.linspace(-0.05, 0.05, st.par.size)
    v, jac, _, _ = trajectory_constraint(LoopDerivatives(st.loop, st.par, th), lim)
    wts = np.sin(1.0 + np.arange(v.size))
    H = trajectory_constraint(LoopDerivatives(st.loop, st.par, th), lim, weights=wts)[2]
    step = 1e-5     # rows ~1, sampled recursions and Stein solves to ~1e-13: FD error ~1e-8 of the scale
    for j in range(th.size):
        e = np.zeros(th.size)
        e[j] = step
        vp, jp, _, _ = trajectory_constraint(LoopDerivatives(st.loop, st.par, th + e), lim, hessian=False)
        vm, jm, _, _ = trajectory_constraint(LoopDerivatives(st.loop, st.par, th - e), lim, hessian=False)
        assert np.allclose(jac[:, j], (vp - vm) / (2 * step), atol=1e-6 * np.abs(jac).max())
        assert np.allclose(H[:, j], wts @ (jp - jm) / (2 * step), atol=1e-6 * np.abs(H).max())
    # without d^2K (the tangent affine structure) the Hessian misses a visible part
    H_t = trajectory_constraint(LoopDerivatives(st.loop, st.par.local(th), th), lim, weights=wts)[2]
    assert np.abs(H_t - H).max() > 0.1 * np.abs(H).max()


def test_second_derivative_of_the_map_against_finite_differences():
    par = _pd_notch(1e-4)
    th = par.start() + 0.03
    S = par.second(th)
    h = 1e-5
    for j in (0, 2, 4, 7):
        e = np.zeros(par.size)
        e[j] = h
        fd = (par.jacobian(th + e) - par.jacobian(th - e)) / (2 * h)
        assert np.allclose(S[:, j], fd, atol=1e-6 * np.abs(S).max())
    G = np.cos(np.arange(np.prod(par.shape))).reshape(par.shape)
    assert np.allclose(np.tensordot(S, G, axes=([2, 3], [0, 1])), par.curvature(th, G), rtol=1e-10,
                       atol=1e-12 * np.abs(S).max())


def test_at_one_current_limit_the_notch_design_costs_less():
    # side by side under the same sampled-LTI current limit from the same x0 (trajectory rows
    # with the ellipsoid tail, held commands included): the block design's extra freedom keeps
    # its lower cost where the limit binds both designs
    pd = load_spec("proto-pd-current")
    current = replace(pd.current, limit=0.9)
    res = {}
    for spec in (replace(pd, current=current), replace(load_spec("proto-pd-notch"), current=current)):
        d = design_from_spec(spec, penalties=False, simulate_check=False)
        assert d.ok
        worst = max(c.value for c in d.constrained.constraints if c.kind == "current")
        assert worst <= 0.9 * (1 + 1e-6) and any(c.active for c in d.constrained.constraints if c.kind == "current")
        res[spec.form] = d.constrained.J
    assert res["blocks"] < 0.99 * res["filtered-pd"]


def test_block_transfer_of_a_bounded_free_block_is_its_transfer_at_its_values():
    """A block with free parameters and bounds: its transfer function at its values is that of the
    same block fixed there (the bounds belong to the free parameters, not to the evaluation)."""
    import numpy as np
    from mancal.loop.block_spec import block_transfer
    from mancal.loop.blocks import Block

    values = {"f_hz": 240.0, "zeta_z": 0.05, "zeta_p": 0.5}
    bounded = Block("notch", values, free=("zeta_z", "zeta_p"), bounds={"zeta_z": (1e-3, 1.0)})
    s = 2j * np.pi * np.array([10.0, 240.0, 2400.0])
    w0, zz, zp = 2 * np.pi * 240.0, 0.05, 0.5
    expected = (s**2 + 2 * zz * w0 * s + w0**2) / (s**2 + 2 * zp * w0 * s + w0**2)
    np.testing.assert_allclose(block_transfer(bounded, s), expected, rtol=1e-12)
