"""The embedded C code of a designed controller (mancal.embedded, mancal export c).

The generated code is compiled as strict C99 and called through ctypes; its commands are
compared with the Python controller's discrete recursion (the one the realistic loop runs) under
a rounding-error bound derived from the recursion itself (``_rounding_bound``), its saturation
and anti-windup with a Python transcription of the same rule, and its closed loop with the
Python realistic loop; the same for every controller kind (block-structured, notched, PID, a
ROSS flexible rotor's filtered PD), on the nonlinear loop through mancal.embedded.in_the_loop.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import mancal
from mancal.cli.main import main
from mancal.embedded import (compile_controller, embedded_plan, export_c, find_c_compiler, generate_c,
                             integrating_states, read_plan, settled_map)
from mancal.errors import ArgumentError, OutputPathError, ParameterError
from mancal.loop.augment import pid
from mancal.loop.controller import Controller, DiscreteController, controller_from_parametrization, settled_state
from mancal.loop.elements import AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import zoh
from mancal.synthesis.spec_design import design_from_spec
from mancal.simulation.realistic import simulate_realistic

needs_cc = pytest.mark.skipif(find_c_compiler() is None, reason="no C compiler (gcc, cc, clang) on PATH")

UNIT_ROUNDOFF = {"double": 2.0 ** -53, "float": 2.0 ** -24}


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def pd():
    """The shipped proto-pd design (the controller file's object)."""
    return design_from_spec("proto-pd").controller


@pytest.fixture(scope="module")
def pd_file(pd, tmp_path_factory):
    return pd.write(tmp_path_factory.mktemp("pd") / "proto-pd.json")


@pytest.fixture(scope="module")
def response(pd):
    """A recorded response of the realistic loop (LTI model): the sensor samples and the commands."""
    return simulate_realistic("prototype", pd, 1e-4 * np.eye(8)[0], 0.05, substeps=1)


@pytest.fixture(scope="module")
def compiled(pd, tmp_path_factory):
    """proto-pd compiled in double and float."""
    if find_c_compiler() is None:
        pytest.skip("no C compiler")
    plan = embedded_plan(pd)
    return {p: compile_controller(plan, tmp_path_factory.mktemp(p), precision=p, name=f"pd_{p}")
            for p in ("double", "float")}


def _with_limit(ctl: Controller, limit: float) -> Controller:
    loop = dataclasses.replace(ctl.loop, amplifier=AmplifierSpec(current_limit=limit))
    return dataclasses.replace(ctl, loop=loop)


@pytest.fixture(scope="module")
def pid_limited():
    """A decentralized PID (derivative filters, then integrators) with a 3 A limit."""
    par = pid(4, 4, tau=1e-4)
    theta = np.tile([-11155.7, -21.733, -2.0e5], 4)
    ctl = controller_from_parametrization(par, theta, system="prototype")
    return _with_limit(ctl, 3.0)


# ----------------------------------------------------------------------------- references


def _reference(ctl: Controller, Y: np.ndarray, init: str = "settled", clamp: bool = True):
    """The rule of mancal.embedded.plan in plain NumPy: (applied commands U, computed V, states Z).

    Written from the rule's statement, not from the generator: settled init by
    ``settled_state``, the limit from the amplifier, integrators by their row of ``I - A``.
    ``clamp=False``: saturation without anti-windup (the linear recursion, then the clip).
    """
    dc = ctl.discrete
    amp = ctl.loop.amplifier
    L = None if amp.current_limit is None else amp.current_limit / amp.gain
    integ = [i for i in range(dc.nk) if np.all(np.eye(dc.nk)[i] - dc.A[i] == 0.0)]
    z = settled_state(dc.A, dc.B, Y[0]) if init == "settled" else np.zeros(dc.nk)
    line = [np.zeros(ctl.m) for _ in range(dc.delay_samples)]
    U, V, Z = [], [], [z]
    for y in Y:
        v = dc.C @ z + dc.D @ y
        s = v if L is None else np.clip(v, -L, L)
        zn = dc.A @ z + dc.B @ y
        if clamp:
            e = v - s
            for i in integ:
                if (dc.B[i] @ y) * (dc.C[:, i] @ e) > 0:
                    zn[i] = z[i]
        z = zn
        line.append(s)
        U.append(line.pop(0))
        V.append(s)
        Z.append(z)
    return np.array(U), np.array(V), np.array(Z)


def _gamma(n: int, u: float) -> float:
    return n * u / (1.0 - n * u)


def _rounding_bound(ctl: Controller, Z: np.ndarray, Y: np.ndarray, u: float) -> float:
    """A bound on ``max_k |v_C - v_exact|_inf`` of the code in an arithmetic of unit roundoff ``u``.

    One sample adds a local error ``|delta_k| <= gamma_{n+2} (|A| |z_k| + |B| |y_k|)`` to the
    state (``n`` products per row; the +2 covers the coefficient and the reading rounded to the
    arithmetic once), and the recursion carries the earlier ones forward through the powers of
    ``A``: the command's error is ``C e_k`` with ``e_k = A^k e_0 + sum_j A^j delta_(k-1-j)``, so at
    most ``max_j ||C A^j|| |e_0| + sum_j ||C A^j|| max |delta|`` (``||C A^j||`` rather than
    ``||C|| ||A^j||``: a notch's non-normal realization has large powers in directions ``C``
    hardly sees), plus the command's own ``gamma (|C| |z_k| + |D| |y_k|)``. The initial error
    ``e_0`` is ``S y0`` against the reference's own least-squares solve: each solve is backward
    stable, so each is off the exact fixed point by ``gamma_nk cond(I - A) |z_0|`` at most (first
    order; ``cond`` over the states with a fixed point, zero for a zero start).
    """
    dc = ctl.discrete
    A, B, C, D = (np.abs(M) for M in (dc.A, dc.B, dc.C, dc.D))
    nz = int(max(np.count_nonzero(dc.A[i]) + np.count_nonzero(dc.B[i]) for i in range(dc.nk)))
    nv = int(max(np.count_nonzero(dc.C[i]) + np.count_nonzero(dc.D[i]) for i in range(ctl.m)))
    Zk, Yk = np.abs(Z[:-1]), np.abs(Y)
    delta = _gamma(nz + 2, u) * float(np.max(Zk @ A.T + Yk @ B.T))
    gains, P = [], dc.C.copy()
    for _ in range(len(Y) + 1):
        gains.append(np.linalg.norm(P, np.inf))
        P = P @ dc.A
    S = settled_state(dc.A, dc.B, np.eye(ctl.q))
    e0 = 0.0
    if np.any(Z[0] != 0.0):
        rows = [i for i in range(dc.nk) if i not in integrating_states(dc.A)]
        kappa = np.linalg.cond((np.eye(dc.nk) - dc.A)[np.ix_(rows, rows)])
        e0 = (_gamma(ctl.q + 2, u) * float(np.max(np.abs(S) @ np.abs(Y[0])))
              + 2 * _gamma(dc.nk, 2.0 ** -53) * kappa * float(np.max(np.abs(Z[0]))))
    return float(max(gains) * e0 + sum(gains[:-1]) * delta
                 + _gamma(nv + 2, u) * float(np.max(Zk @ C.T + Yk @ D.T)))


def _sequences(response, q: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20261224)
    return {"simulated": response.y_samples,
            "random": 1e-4 * rng.uniform(-1.0, 1.0, size=(3000, q)),
            "random walk": 2e-6 * np.cumsum(rng.standard_normal((3000, q)), axis=0)}


# ----------------------------------------------------------------------------- the C against the recursion


def test_plan_of_proto_pd(pd):
    """The plan is the file's discrete realization; its settled map reproduces settled_state."""
    plan = embedded_plan(pd)
    dc = pd.discrete
    assert (plan.nk, plan.q, plan.m, plan.delay_samples, plan.Ts) == (dc.nk, pd.q, pd.m, dc.delay_samples, dc.Ts)
    y0 = np.array([1e-4, -2e-5, 3e-5, 0.5e-4])
    np.testing.assert_allclose(plan.S @ y0, settled_state(dc.A, dc.B, y0), rtol=1e-14, atol=0)
    # a filtered PD's states are filters (pole exp(-Ts/tau)), not integrators; no limit on the default loop
    assert plan.integrators == () and plan.command_limit is None and plan.initial_state == "settled"
    # one product per nonzero entry of the (diagonal) C, D, A, B; one addition per pair
    nnz = sum(np.count_nonzero(M) for M in (dc.A, dc.B, dc.C, dc.D))
    assert plan.operations == {"mul": nnz, "add": nnz // 2, "cmp": 0}


def test_settled_map_is_settled_state(pid_limited):
    """The exactly solved map against settled_state's least squares: the same fixed point to the
    solve's conditioning (a backward-stable solve is off by cond(I - A) times a few roundoffs),
    integrators at zero; a singular fixed-point system falls back to settled_state itself."""
    rng = np.random.default_rng(3)
    A = 0.3 * rng.standard_normal((12, 12))
    A[5] = np.eye(12)[5]                                     # one integrator
    B = rng.standard_normal((12, 3))
    for Ad, Bd in ((A, B), (pid_limited.discrete.A, pid_limited.discrete.B)):
        S = settled_map(Ad, Bd)
        ref = settled_state(Ad, Bd, np.eye(Bd.shape[1]))
        rows = [i for i in range(Ad.shape[0]) if i not in integrating_states(Ad)]
        kappa = np.linalg.cond((np.eye(Ad.shape[0]) - Ad)[np.ix_(rows, rows)])
        np.testing.assert_allclose(S, ref, rtol=0, atol=100 * kappa * 2.0 ** -53 * float(np.max(np.abs(ref))))
        assert np.all(S[list(integrating_states(Ad))] == 0.0)
    singular = np.array([[0.5, 0.5], [0.5, 0.5]])             # I - A singular, no row zero
    np.testing.assert_array_equal(settled_map(singular, np.eye(2)), settled_state(singular, np.eye(2), np.eye(2)))


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_c_reproduces_the_recursion(pd, compiled, response, precision):
    """The compiled step against the Python discrete recursion, within the rounding bound.

    The recursion is contracting (||A^j|| = exp(-j Ts/tau), their sum 1.6), so the bound is a few
    roundoffs times the magnitudes |C||z| + |D||y|, which exceed the command by the cancellation
    of the derivative (C ~ -D ~ 1.1e5 A/m: up to 24x on the settled response, whose command peaks
    at 1 A). Double: the bound is at most 4e-14 of the command's peak on these sequences, so the
    stated tolerance 1e-12 relative holds with 25x room beyond the bound. Float: the same bound
    with float's roundoff, at most 1.5e-5 of the peak (asserted below 1e-4).
    """
    c = compiled[precision]
    u = UNIT_ROUNDOFF[precision]
    for label, Y in _sequences(response, pd.q).items():
        U_ref, V_ref, Z_ref = _reference(pd, Y)
        c.init(Y[0])
        U = c.run(Y)
        scale = float(np.max(np.abs(V_ref)))
        bound = _rounding_bound(pd, Z_ref, Y, u)
        err = float(np.max(np.abs(U - U_ref)))
        assert err <= bound, (label, err, bound)
        if precision == "double":
            assert bound <= 1e-12 * scale, (label, bound / scale)
            assert err <= 1e-12 * scale
        else:
            assert bound <= 1e-4 * scale, (label, bound / scale)
        assert np.all(U[:pd.discrete.delay_samples] == 0.0)   # the delay line starts empty


@needs_cc
def test_c_reproduces_the_loops_own_commands(pd, compiled, response):
    """Fed the loop's sensor samples, the C returns the loop's commands one sample later."""
    c = compiled["double"]
    c.init(response.y_samples[0])
    U = c.run(response.y_samples)
    d = pd.discrete.delay_samples
    scale = float(np.max(np.abs(response.v_samples)))
    np.testing.assert_allclose(U[d:], response.v_samples[:-d], rtol=0, atol=1e-12 * scale)


@needs_cc
def test_reset_is_the_zero_state(pd, compiled, response):
    c = compiled["double"]
    Y = response.y_samples[:200]
    c.reset()
    U = c.run(Y)
    U_ref = _reference(pd, Y, init="zero")[0]
    np.testing.assert_allclose(U, U_ref, rtol=0, atol=1e-12 * float(np.max(np.abs(U_ref))))


# ----------------------------------------------------------------------------- saturation and anti-windup


@needs_cc
def test_saturation_of_proto_pd(pd, response, tmp_path):
    """A limit below the response's peak command: the C clips exactly as the rule does."""
    peak = float(np.max(np.abs(response.v_samples)))
    ctl = _with_limit(pd, 0.5 * peak)
    c = compile_controller(embedded_plan(ctl), tmp_path, name="pd_sat")
    Y = response.y_samples
    U_ref = _reference(ctl, Y)[0]
    assert np.any(np.abs(U_ref) == 0.5 * peak)             # the limit is reached
    c.init(Y[0])
    U = c.run(Y)
    assert float(np.max(np.abs(U))) <= 0.5 * peak          # never beyond it
    np.testing.assert_allclose(U, U_ref, rtol=0, atol=1e-12 * peak)


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_anti_windup_matches_the_rule(pid_limited, tmp_path, precision):
    """PID with a limit on random readings: the C's clamping against the Python rule.

    The clamp decision is discontinuous only where a command sits on the limit to rounding
    (|v - L| ~ u |v|); on these seeded sequences no sample does, so both arithmetics follow the
    same branches and the difference is rounding: the float tolerance is float's roundoff times
    the magnitudes (1e-5 of the limit) and the double one 1e-12 of it.
    """
    plan = embedded_plan(pid_limited)
    assert plan.integrators == (4, 5, 6, 7) and plan.command_limit == 3.0
    c = compile_controller(plan, tmp_path, precision=precision, name=f"pid_{precision}")
    rng = np.random.default_rng(7)
    Y = 2e-4 * np.cumsum(rng.standard_normal((4000, 4)), axis=0) / 20
    U_ref, V_ref, Z_ref = _reference(pid_limited, Y)
    assert np.mean(np.abs(V_ref) == 3.0) > 0.2              # saturated a good part of the time
    c.init(Y[0])
    U = c.run(Y)
    tol = (1e-12 if precision == "double" else 1e-5) * 3.0
    np.testing.assert_allclose(U, U_ref, rtol=0, atol=tol)
    np.testing.assert_allclose(c.z, Z_ref[-1], rtol=0, atol=tol / 3.0 * float(np.max(np.abs(Z_ref))) + tol)


@needs_cc
def test_anti_windup_recovers_sooner(pid_limited, tmp_path):
    """A long push into the limit, then the reading returns to zero: the clamped integrators hold
    still during the push, so after the derivative's kick the command settles to zero; the linear
    recursion's integrators wind up past the limit (|C z| = 4 A > 3 A) and, with nothing left to
    integrate, hold the command on the limit for good."""
    c = compile_controller(embedded_plan(pid_limited), tmp_path, name="pid_aw")
    Y = np.vstack([np.full((400, 4), -5e-4), np.zeros((400, 4))])
    c.reset()
    U = c.run(Y)
    U_lin = _reference(pid_limited, Y, init="zero", clamp=False)[0]
    np.testing.assert_allclose(U, _reference(pid_limited, Y, init="zero")[0], rtol=0, atol=1e-12 * 3.0)
    assert np.all(U[1:400] == 3.0)                           # saturated throughout the push
    assert np.all(np.abs(U[420:]) < 0.01)                    # settled after it
    assert np.all(U_lin[420:] == 3.0)                        # wound up: stuck on the limit
    # the frozen integrators: what the linear recursion integrated over the push, minus what it kept
    z_clamped = _reference(pid_limited, Y[:400], init="zero")[2][-1][4:]
    z_linear = _reference(pid_limited, Y[:400], init="zero", clamp=False)[2][-1][4:]
    assert np.all(np.abs(z_clamped) < 0.05 * np.abs(z_linear))


# ----------------------------------------------------------------------------- software in the loop


def _sil(ctl: Controller, c, x0: np.ndarray, K: int):
    """The realistic LTI loop at the sample instants with the compiled controller in it.

    The plant part as simulate_realistic advances it with substeps=1: the exact zero-order hold
    of the continuous plant (mechanics, amplifiers, sensors) driven by the clipped reference.
    """
    plant = realistic_plant(mancal.load_system("prototype"), ctl.loop)
    n, m = plant.n, plant.m
    amp = ctl.loop.amplifier
    Br = np.zeros((plant.N, m))
    Br[n:n + m] = -amp.pole * np.eye(m)
    Ad, Bd = zoh(plant.A, Br, ctl.discrete.Ts)
    xc = plant.embed(x0, sensors_settled=True)
    c.init(xc[n + m:])
    X, U = [xc[:n]], []
    for _ in range(K):
        u = c.step(xc[n + m:])
        r = amp.gain * u
        if amp.current_limit is not None:
            r = np.clip(r, -amp.current_limit, amp.current_limit)
        xc = Ad @ xc + Bd @ r
        X.append(xc[:n])
        U.append(u)
    return np.array(X), np.array(U)


@needs_cc
@pytest.mark.parametrize("limited", [False, True], ids=["linear", "saturated"])
def test_software_in_the_loop(pd, response, tmp_path, limited):
    """The prototype's realistic loop closed by the compiled controller reproduces the Python loop
    (simulate_realistic) to 1e-9: the states at every sample and the applied commands. Saturated:
    a limit at half the peak command, reached on about a fifth of the samples (proto-pd has no
    integrator, so the code's clip is the amplifier's; at 40 % this loop no longer settles)."""
    ctl = _with_limit(pd, 0.5 * float(np.max(np.abs(response.v_samples)))) if limited else pd
    x0 = 1e-4 * np.eye(8)[0]
    ref = simulate_realistic("prototype", ctl, x0, 0.05, substeps=1) if limited else response
    c = compile_controller(embedded_plan(ctl), tmp_path, name="pd_sil")
    K = len(ref.t_samples)
    X, U = _sil(ctl, c, x0, K)
    np.testing.assert_allclose(X, ref.x[:K + 1], rtol=0, atol=1e-9 * float(np.max(np.abs(ref.x))))
    # simulate_realistic records the command before the amplifier's clip; the code returns it clipped
    L = ctl.loop.amplifier.current_limit or np.inf
    np.testing.assert_allclose(U, np.clip(ref.u[1:K + 1], -L, L), rtol=0, atol=1e-9 * float(np.max(np.abs(ref.u))))
    assert abs(X[-1, 0]) < 1e-2 * x0[0]                      # and it is the settling response
    if limited:
        assert np.any(np.abs(U) == ctl.loop.amplifier.current_limit)


# ----------------------------------------------------------------------------- the files


def test_regeneration_is_byte_identical(pd_file, tmp_path):
    """Twice in this process, and once in a fresh one with another hash seed: the same bytes."""
    a = export_c(pd_file, tmp_path / "a", name="pd")
    b = export_c(pd_file, tmp_path / "b", name="pd")
    env = dict(os.environ, PYTHONHASHSEED="12345")
    proc = subprocess.run([sys.executable, "-c", "import sys; from mancal.cli.main import main; "
                           f"sys.exit(main(['export', 'c', {str(pd_file)!r}, '--out', {str(tmp_path / 'c')!r}, "
                           "'--name', 'pd']))"], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for fa, fb in zip(a.files, b.files):
        assert fa.read_bytes() == fb.read_bytes() == (tmp_path / "c" / fa.name).read_bytes()
    text = a.files[0].read_text()
    plan = read_plan(pd_file)
    assert hashlib.sha256(pd_file.read_bytes()).hexdigest() in text
    assert f"mancal {mancal.__version__}" in text
    assert f"Ts = {plan.Ts!r} s" in text
    for j, name in enumerate(plan.input_names):
        assert f"y[{j}]  {name}  [m]" in text
    for j, name in enumerate(plan.output_names):
        assert f"u[{j}]  {name}  [A]" in text
    ops = plan.operations
    assert f"{ops['mul']} multiplications, {ops['add']} additions" in text


def test_numbers_read_back(pd):
    """Every coefficient in the source reads back to the realization's double (or its float)."""
    dc = pd.discrete
    for precision, cast in (("double", float), ("float", lambda x: float(np.float32(x)))):
        src = generate_c(embedded_plan(pd), precision=precision, name="pd")["pd.c"]
        literals = {cast(float(t.rstrip("f"))) for t in re.findall(r"\d+\.\d+(?:e[+-]\d+)?f?(?= \*)", src)}
        expected = {abs(cast(x)) for M in (dc.A, dc.B, dc.C, dc.D) for x in M.ravel() if x != 0 and abs(x) != 1}
        assert literals == expected


def test_check_mode(pd_file, tmp_path, capsys):
    out = tmp_path / "c"
    args = ["export", "c", str(pd_file), "--out", str(out), "--name", "pd"]
    assert main(args + ["--check"]) == 1                      # missing
    assert "pd.h (missing)" in capsys.readouterr().err
    assert not out.exists()                                   # --check writes nothing
    assert main(args) == 0
    capsys.readouterr()
    assert main(args + ["--check"]) == 0
    assert main(args + ["--check", "--precision", "float"]) == 1       # other options: stale
    err = capsys.readouterr().err
    assert "pd.c (differs)" in err and len(err.strip().splitlines()) == 1
    src = out / "pd.c"
    src.write_bytes(src.read_bytes().replace(b"0.36787944117144233", b"0.36787944117144234"))
    assert main(args + ["--check"]) == 1
    err = capsys.readouterr().err
    assert "pd.c (differs)" in err and "pd.h" not in err.split("(regenerate")[0]
    # a changed controller file makes both stale (its sha256 is in both)
    data = json.loads(pd_file.read_text())
    data["parameters"] = {**data["parameters"], "note": 1.0}
    other = tmp_path / "other.json"
    other.write_text(json.dumps(data))
    assert main(["export", "c", str(other), "--out", str(out), "--name", "pd", "--check"]) == 1
    assert "pd.h (differs)" in capsys.readouterr().err


def test_cli_errors(pd_file, tmp_path, capsys):
    """Each bad input is one line on stderr naming the file or flag, with its exit status."""
    def run(argv):
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err
        return code, err

    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "mancal-controller",')
    code, err = run(["export", "c", str(bad), "--out", str(tmp_path / "o")])
    assert code == 2 and str(bad) in err and "not valid JSON" in err
    code, err = run(["export", "c", str(tmp_path / "none.json"), "--out", str(tmp_path / "o")])
    assert code == 2 and "none.json: not found" in err
    continuous = Controller(A=[[-1e4]], B=[[1e4]], C=[[2.0]], D=[[3.0]], loop=LoopSpec(digital=None))
    cfile = continuous.write(tmp_path / "continuous.json")
    code, err = run(["export", "c", str(cfile), "--out", str(tmp_path / "o")])
    assert code == 2 and "continuous.json: no discrete realization" in err
    code, err = run(["export", "c", str(pd_file), "--out", str(pd_file)])
    assert code == 4 and "--out" in err and "is a file" in err
    code, err = run(["export", "c", str(pd_file), "--out", str(pd_file / "sub")])
    assert code == 4 and "--out" in err
    code, err = run(["export", "c", str(pd_file), "--out", str(tmp_path / "o"), "--name", "my-ctl"])
    assert code == 2 and "--name 'my-ctl'" in err
    code, err = run(["export", "c", str(pd_file), "--out", str(tmp_path / "o"), "--precision", "half"])
    assert code == 2 and "--precision" in err
    assert not (tmp_path / "o").exists()                       # refused before writing anything


def test_library_errors(pd):
    with pytest.raises(ArgumentError, match="--precision 'long double'"):
        generate_c(embedded_plan(pd), precision="long double")
    with pytest.raises(ArgumentError, match="must be a mancal.loop.controller.Controller"):
        embedded_plan({"kind": "mancal-controller"})
    huge = dataclasses.replace(pd.discrete, D=pd.discrete.D * 1e40)
    big = dataclasses.replace(pd, discrete=huge, D=pd.D * 1e40)
    with pytest.raises(ParameterError, match="beyond float's range"):
        generate_c(embedded_plan(big), precision="float")
    assert OutputPathError  # the writing errors are the CLI test's


@needs_cc
def test_compiles_for_every_shape(tmp_path):
    """Edge shapes compile warning-free and run: no state (a static gain), two samples of delay,
    no delay, a non-unit amplifier and sensor gain (the limit in command units)."""
    static = Controller(A=np.zeros((0, 0)), B=np.zeros((0, 2)), C=np.zeros((1, 0)), D=[[-2.0, 1.0]])
    c = compile_controller(embedded_plan(static), tmp_path, name="static")
    c.init([1.0, 1.0])
    assert c.run(np.array([[1.0, 3.0], [2.0, 0.0]])).tolist() == [[0.0], [1.0]]

    loop2 = LoopSpec(sensor=SensorSpec(gain=2.0), amplifier=AmplifierSpec(gain=4.0, current_limit=2.0),
                     digital=DigitalSpec(delay_samples=2))
    A, B, C, D = [[-1e4]], [[1e4]], [[2.0]], [[3.0]]
    lag = Controller(A=A, B=B, C=C, D=D, loop=loop2)
    plan = embedded_plan(lag)
    assert plan.command_limit == 0.5 and plan.input_units == ("sensor units (2.0 per m)",)
    c = compile_controller(plan, tmp_path, name="lag2")
    Y = np.linspace(-0.3, 0.3, 12)[:, None]
    c.init(Y[0])
    np.testing.assert_allclose(c.run(Y), _reference(lag, Y)[0], rtol=0, atol=1e-15)

    nodelay = dataclasses.replace(lag, loop=dataclasses.replace(loop2, digital=DigitalSpec(delay_samples=0)),
                                  discrete=DiscreteController(1e-4, lag.discrete.A, lag.discrete.B, lag.discrete.C,
                                                              lag.discrete.D, 0))
    c = compile_controller(embedded_plan(nodelay), tmp_path, name="nodelay")
    c.init(Y[0])
    np.testing.assert_allclose(c.run(Y), _reference(nodelay, Y)[0], rtol=0, atol=1e-15)


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_no_hidden_conversions(pid_limited, tmp_path, precision):
    """Beyond the required flags: no implicit double arithmetic in the float code (a float-only
    FPU would emulate it), no narrowing conversion, no shadowing, every function prototyped."""
    files = generate_c(embedded_plan(pid_limited), precision=precision, name="pidx")
    for fname, text in files.items():
        (tmp_path / fname).write_text(text)
    extra = ["-Wdouble-promotion", "-Wconversion", "-Wfloat-conversion", "-Wshadow", "-Wcast-qual",
             "-Wstrict-prototypes", "-Wmissing-prototypes"]
    proc = subprocess.run([find_c_compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", *extra, "-c",
                           str(tmp_path / "pidx.c"), "-o", str(tmp_path / "pidx.o")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    if precision == "float":
        body = files["pidx.c"].split("{", 1)[1]
        assert all(t.endswith("f") for t in re.findall(r"\b\d+\.\d+(?:e[+-]\d+)?f?", body))


# ----------------------------------------------------------------------------- every controller kind


def _ross_filtered_pd() -> Controller:
    """The ROSS example rotor's filtered PD (mancal.interop.ross), sampled on the default loop."""
    import warnings

    from mancal.interop.ross import BearingCoefficients, design_filtered_pd, example_rotor, rotor_plant

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # ROSS's own deprecation chatter
        ex = example_rotor()
    bearings = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    return design_filtered_pd(rotor_plant(ex.rotor, 0.0, bearings, ex.sensor_nodes, max_frequency=1500.0)).controller


def _has_ross() -> bool:
    try:
        import ross  # noqa: F401
    except Exception:                               # ROSS absent, or failing to import (its optional extras)
        return False
    return True


KINDS = ["blocks", "notch", "pid", pytest.param("ross", marks=pytest.mark.skipif(not _has_ross(),
                                                                                   reason="ROSS not installed"))]


@pytest.fixture(scope="module")
def kinds(pd):
    """One controller of each kind the design commands write, built on first use."""
    from mancal.loop.notch import notch_controller

    made: dict[str, Controller] = {}

    def get(kind: str) -> Controller:
        if kind not in made:
            if kind == "blocks":                     # proto-pd's filter free, after a 240 Hz notch block
                made[kind] = design_from_spec("proto-pd-notch").controller
            elif kind == "notch":                    # proto-pd with a force notch composed at 300 rad/s
                made[kind] = notch_controller(mancal.load_system("prototype"), pd, 300.0, mode="force",
                                              gain=60.0).controller
            elif kind == "pid":                      # derivative filters and integrators, no limit
                made[kind] = controller_from_parametrization(pid(4, 4, tau=1e-4),
                                                             np.tile([-11155.7, -21.733, -2.0e5], 4),
                                                             system="prototype")
            else:
                made[kind] = _ross_filtered_pd()
        return made[kind]

    return get


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_compiles_and_matches_the_recursion(kinds, tmp_path, kind, precision):
    """Block-structured, notched, PID and flexible-rotor controllers: strict C99 (compile_controller
    compiles with -std=c99 -Wall -Wextra -Werror -pedantic), and the commands of the Python
    recursion on a random walk of readings within the rounding bound of ``_rounding_bound``.

    The readings: the controller's own closed loop on the prototype (the notched controller is
    open-loop unstable, |z| = 1.004: on arbitrary readings its recursion grows), a random walk for
    the ROSS rotor. Measured against the command's peak (double / float): blocks 1.3e-14 /
    6.7e-6, notch 4.4e-14 / 2.4e-6, PID 3e-19 / 4.7e-8, ROSS 0 / 5.9e-7, so double is held to
    1e-12 and float to 1e-4. The derived bound (double / float): blocks 3.8e-11 / 1.6e-4, PID
    1.9e-13 / 1e-4, ROSS 6e-15 / 3.3e-6; the notch's is 1.1e-6 / 0.27: its composed realization
    has ``|C| |z|`` 1e5 times its command (C entries of 6.8e6 A/m on states that cancel), and the
    bound takes every rounding at that magnitude with the worst sign.
    """
    ctl = kinds(kind)
    plan = embedded_plan(ctl)
    c = compile_controller(plan, tmp_path, precision=precision, name=f"k_{kind}_{precision}")
    if kind == "ross":                               # no mancal model of that rotor: a random walk
        rng = np.random.default_rng(11)
        Y = 2e-6 * np.cumsum(rng.standard_normal((3000, ctl.q)), axis=0)
    else:                                            # the readings of the controller's own loop
        Y = simulate_realistic("prototype", ctl, 1e-4 * np.eye(8)[0], 0.05, substeps=1).y_samples
    init = plan.initial_state
    U_ref, V_ref, Z_ref = _reference(ctl, Y, init=init)
    if init == "settled":
        c.init(Y[0])
    else:
        c.reset()
    U = c.run(Y)
    scale = float(np.max(np.abs(V_ref)))
    bound = _rounding_bound(ctl, Z_ref, Y, UNIT_ROUNDOFF[precision])
    err = float(np.max(np.abs(U - U_ref)))
    assert err <= bound, (kind, err, bound)
    assert err <= (1e-12 if precision == "double" else 1e-4) * scale, (kind, err / scale)


@needs_cc
@pytest.mark.parametrize("kind", ["blocks", "notch", "pid"])
def test_every_kind_in_the_nonlinear_loop(kinds, tmp_path, kind):
    """On the prototype (a mancal system), the compiled controller closes the nonlinear realistic
    loop and reproduces simulate_realistic to 1e-9 of each range, states at every output point and
    commands (measured: 1e-14). The PID runs without a current limit: with one, the code's
    anti-windup is a different loop from the Python one, which has none."""
    from mancal.embedded import simulate_in_the_loop

    ctl = kinds(kind)
    c = compile_controller(embedded_plan(ctl), tmp_path, name=f"loop_{kind}")
    x0 = 1e-4 * np.eye(8)[0]
    res = simulate_in_the_loop("prototype", ctl, c, x0, 0.03, model="nonlinear")
    ref = simulate_realistic("prototype", ctl, x0, 0.03, model="nonlinear")
    for a, b in ((res.x, ref.x), (res.i, ref.i), (res.u, ref.u)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * float(np.max(np.abs(b))))
