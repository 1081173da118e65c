"""A loaded plant in the controller-spec design, the Floquet analysis and the stability margins.

Each runs about the operating point ``(x_op, u_op)`` of :class:`mancal.model.loaded_plant.LoadedPlant`:
the checks rebuild the linearisation in the test by central differences of the generated
nonlinear ``rhs`` at that point, and compare the consumer's figures with SciPy's integration
of the periodic loop, python-control's margins and a plain matrix-power simulation of the
designed sampled loop, whose currents are the deviations ``du`` added to ``u_op``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mancal
from mancal.errors import ArgumentError
from mancal.loop.augment import augment, decentralized_p
from mancal.loop.constrained_problem import physical_value
from mancal.loop.loop_derivatives import LoopDerivatives
from mancal.loop.output_limits import InitialSet, OutputLimit, output_constraint
from mancal.loop.spec import spec_from_dict
from mancal.loop.trajectory_limits import TrajectoryLimit, trajectory_constraint
from mancal.model.machine import MACHINE_DIR
from mancal.synthesis.spec_design import DesignSetup, design_from_spec

pytest.importorskip("sympy")
from mancal.derive.package import write_package  # noqa: E402  (needs SymPy, skipped above without it)


def _with_load(tmp: Path, machine: str, name: str, head: str, load: str) -> mancal.System:
    text = (MACHINE_DIR / f"{machine}.toml").read_text().replace(f'name = "{machine}"', f'name = "{name}"')
    assert head in text
    (tmp / f"{name}.toml").write_text(text.replace(head, f"{head}load = {load}\n"))
    return mancal.load_system(write_package(tmp / f"{name}.toml", tmp / name))


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    """eight_pole_horizontal with 400 N downwards on bearing a: a.u_op = 1.026 A of the 2 A bias."""
    return _with_load(tmp_path_factory.mktemp("heavy"), "eight_pole_horizontal", "heavy",
                      'name = "a"\nposition = -0.15    # m\n', "[0.0, -400.0]")


@pytest.fixture(scope="module")
def thesis_loaded(tmp_path_factory):
    """The thesis prototype (a magnetizing, time-periodic model) with 30 N on its lower bearing."""
    return _with_load(tmp_path_factory.mktemp("thesis"), "thesis", "thesis_loaded",
                      'name = "a"\nposition = -6.8900e-2   # m, lower motor-bearing\n', "[0.0, -30.0]")


def _jacobians(base, x_op, u_op, t):
    """Central differences of the generated ``rhs`` at ``(x_op, u_op, t)``: A (n, n), B (n, m).

    Steps: 1e-8 m of a 4e-4 .. 5e-4 m gap (truncation (h/g)^2 ~ 1e-9), 1e-3 m/s (rhs is affine
    in the velocities), 1e-6 A of a 1.17 .. 2 A bias: both well above the rounding floor.
    """
    n, m = x_op.size, u_op.size
    hx = np.r_[np.full(n // 2, 1e-8), np.full(n // 2, 1e-3)]
    X = np.concatenate([x_op + np.diag(hx), x_op - np.diag(hx)])
    fx = np.asarray(base.rhs(X, np.broadcast_to(u_op, (2 * n, m)), np.full(2 * n, t)), dtype=float)
    U = np.concatenate([u_op + 1e-6 * np.eye(m), u_op - 1e-6 * np.eye(m)])
    fu = np.asarray(base.rhs(np.broadcast_to(x_op, (2 * m, n)), U, np.full(2 * m, t)), dtype=float)
    return (fx[:n] - fx[n:]).T / (2 * hx), (fu[:m] - fu[m:]).T / 2e-6


# ----------------------------------------------------------------------------- current rows' offsets

def test_offset_rows_of_a_scalar_loop_are_the_analytic_total():
    """x' = -x + u, u = -x from x0 = 2: x(t) = 2 e^{-2t}. With an operating value 1.5 the rows are
    (1.5 + 2 e^{-2t}) / 4 and the tail rho s / (4 - 1.5)^2; the reported value is the total."""
    aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    lim = TrajectoryLimit("x", np.ones(1), 4.0, np.array([[2.0]]), 2, step=0.5, offset=1.5)
    v, _, _, nt = trajectory_constraint(ev, lim, hessian=False)
    t = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(v[:3], (1.5 + 2 * np.exp(-2 * t)) / 4.0, rtol=1e-12)
    # P of the closed loop -2 with Q + F'RF = 2: P = 1/2; rho = x_N^2 P, s = c' P^-1 c = 2
    x_N = 2 * math.exp(-2.0)
    assert v[3] == pytest.approx(x_N ** 2 * 0.5 * 2.0 / 2.5 ** 2, rel=1e-10)
    assert physical_value("current", "trajectory", lim, v) == pytest.approx(3.5, rel=1e-12)
    # the ellipsoid: |x(t)| <= |x0| = 2 for all time, so the total stays within 1.5 + 2
    out = OutputLimit("x", np.ones(1), 4.0, InitialSet.point([2.0]), offset=-1.5)
    g = output_constraint(ev, out)[0][0]
    assert g == pytest.approx(4.0, rel=1e-12)
    assert physical_value("current", "ellipsoid", out, np.array([g / out.room ** 2])) == pytest.approx(3.5)
    with pytest.raises(ArgumentError, match="x: the operating value 4 already reaches the limit 4"):
        TrajectoryLimit("x", np.ones(1), 4.0, np.array([[2.0]]), 2, step=0.5, offset=4.0)


def _spec(folder: str, limit: float | None) -> dict:
    current = {"set": "x0"} | ({} if limit is None else {"limit": limit})
    # x0: y at sensor c 0.1 mm down, so that the command raises a.u_y above its u_op
    return {"system": folder, "controller": {"form": "pd2p", "tau": 1e-4, "initial_state": "settled",
                                             "initial": [-8282.0, -11.08]},
            "design": {"criterion": "trace", "x0": [0, 0, -1e-4, 0, 0, 0, 0, 0]},
            "constraints": {"current": current}}


def _simulated_totals(spec, system, theta, steps: int = 3000) -> np.ndarray:
    """max_k |u_op + i(k)| of each coil on the designed sampled loop, x_{k+1} = Phi_cl x_k."""
    setup = DesignSetup(spec, system, sampled=True)
    Phi = LoopDerivatives(setup.loop, setup.par, theta).Acl
    x, peak = setup.x0.copy(), np.zeros(system.m)
    u_op = system.plant.operating_input
    for _ in range(steps):     # 0.3 s at 1e-4 s: the loop has decayed by many orders
        peak = np.maximum(peak, np.abs(u_op + x[setup.plant.currents]))
        x = Phi @ x
    return peak


def test_spec_design_on_a_loaded_plant_bounds_the_total_current(heavy):
    folder = str(heavy.parameters.package.path)
    u_op, I0 = heavy.plant.operating_input, heavy.plant.bias_current
    assert u_op[2] == pytest.approx(1.026, abs=1e-3) and I0 == 2.0
    free = design_from_spec(spec_from_dict(_spec(folder, None), "loaded.toml"), penalties=False,
                            simulate_check=False)
    assert free.ok
    rows = {r.name: r for r in free.constrained.constraints}
    # the default limit is the package's bias current; the rows report u_op + du
    assert rows["current i(a.u_y)"].limit == I0
    free_peak = _simulated_totals(spec_from_dict(_spec(folder, None)), heavy, free.constrained.theta)
    names = heavy.input_names
    for j, name in enumerate(names):
        # samples dominate here (the tail bound is below them): the row is the simulated peak,
        # to the rounding of 3000 matrix products
        assert rows[f"current i({name})"].value == pytest.approx(free_peak[j], rel=1e-9, abs=1e-12)
    assert free_peak[2] > 1.85             # u_op + du reaches 1.88 A; du alone 0.85 A

    spec = spec_from_dict(_spec(folder, 1.8), "loaded.toml")
    tight = design_from_spec(spec, penalties=False, simulate_check=False)
    assert tight.ok
    rows = {r.name: r for r in tight.constrained.constraints}
    peak = _simulated_totals(spec, heavy, tight.constrained.theta)
    # IPOPT's feasibility tolerance (1e-6 relative) on the rows
    assert np.all(peak <= 1.8 * (1 + 1e-6))
    assert rows["current i(a.u_y)"].value == pytest.approx(peak[2], rel=1e-9)
    assert any(r.active for r in tight.constrained.constraints if r.kind == "current")
    # a bound on du alone (1.8 A against 0.85 A) would not have changed the design
    assert tight.constrained.J > free.constrained.J * (1 + 1e-3)


# ----------------------------------------------------------------------------- Floquet and margins

def test_floquet_of_a_loaded_time_periodic_plant_is_about_its_operating_point(thesis_loaded):
    s = thesis_loaded
    plant = s.plant
    assert type(plant).__name__ == "LoadedPlant" and plant.time_periodic
    u_op, x_op = plant.operating_input, plant.operating_state
    assert abs(u_op[2]) > 0.1                      # the 30 N load takes a control current
    base, T = plant.base, math.pi / plant.omega
    # the operating point balances the accelerations on average over the period
    ts = T * np.arange(8) / 8
    acc = np.asarray(base.rhs(np.broadcast_to(x_op, (8, 8)), np.broadcast_to(u_op, (8, 4)), ts))[:, 4:]
    assert np.max(np.abs(acc.mean(axis=0))) < 1e-6 * 30.0 / s.parameters["rotor.mass"]
    F = mancal.design(s, "lqr").F
    res = mancal.floquet_analysis(s, F)

    def monodromy(x0, u0):
        A = np.mean([_jacobians(base, x0, u0, t)[0] for t in ts], axis=0)   # [5.4]: A averaged

        def rhs(t, y):
            B_t = _jacobians(base, x0, u0, t)[1]
            return ((A + B_t @ F) @ y.reshape(8, 8)).ravel()

        sol = solve_ivp(rhs, (0.0, T), np.eye(8).ravel(), method="DOP853", rtol=1e-11, atol=1e-13)
        return sol.y[:, -1].reshape(8, 8)

    mu = np.sort(np.abs(np.linalg.eigvals(monodromy(x_op, u_op))))[::-1]
    # DOP853 at 1e-11 and differences at ~1e-8 of the matrices; the analysis' own tol 1e-9
    np.testing.assert_allclose(np.sort(np.abs(res.multipliers))[::-1], mu, rtol=1e-5, atol=1e-9)
    # the centre (zero inputs) is another linearisation: its multipliers are not these
    mu_c = np.sort(np.abs(np.linalg.eigvals(monodromy(np.zeros(8), np.zeros(4)))))[::-1]
    assert np.max(np.abs(mu_c - mu) / mu) > 1e-3


def test_margins_of_a_loaded_plant_are_those_of_its_own_linearisation(heavy):
    control = pytest.importorskip("control")
    s = heavy
    A, B = _jacobians(s.plant.base, s.plant.operating_state, s.plant.operating_input, 0.0)
    F = mancal.design(s, "pd2p").F
    res = mancal.stability_margins(s, F)
    A_c, B_c = _jacobians(s.plant.base, np.zeros(8), np.zeros(4), 0.0)
    centre = mancal.stability_margins((A_c, B_c), F)
    for k, lp in enumerate(res.loops):
        others = [j for j in range(4) if j != k]
        L = control.ss(A + B[:, others] @ F[others], B[:, [k]], -F[[k]], 0.0)
        _, pm, _, _, wgc, _ = control.stability_margins(L)
        # python-control's crossover by root finding on the frequency response: 1e-6 holds it
        assert lp.phase_margin_deg == pytest.approx(pm, rel=1e-6)
        assert lp.gain_crossover == pytest.approx(wgc, rel=1e-6)
        w = np.geomspace(1.0, 1e5, 4001)
        S = 1.0 / (1.0 + control.frequency_response(L, w).complex.ravel())
        # the refined peak is at least the dense grid's, and the grid spacing (0.23 %) bounds it
        assert lp.sensitivity_peak >= float(np.max(np.abs(S))) * (1 - 1e-9)
        assert lp.sensitivity_peak == pytest.approx(float(np.max(np.abs(S))), rel=1e-4)
    # the 22 % stiffer loaded y axis of bearing a: its margins differ from the centre's
    assert abs(res.loops[2].phase_margin_deg - centre.loops[2].phase_margin_deg) > 0.5


def test_floquet_models_of_a_loaded_plant_across_frequencies(thesis_loaded):
    """models_at (the Floquet sweep's models) at the system's own frequency is the loaded plant's
    A and the harmonics of its B_t at u_op; at another frequency it is the re-derived system's."""
    from mancal.analysis.floquet import models_at, package_ripple

    s = thesis_loaded
    w0 = s.plant.omega
    A, B0, B1, phi = models_at(s, np.array([w0, 0.5 * w0]))
    # the same Newton solve and Jacobians, batched: rounding only
    np.testing.assert_allclose(A[0], s.A, rtol=1e-9, atol=1e-9 * np.max(np.abs(s.A)))
    R0, R1, rphi = package_ripple(s)
    np.testing.assert_allclose(B0[0], R0, rtol=1e-9, atol=1e-12 * np.max(np.abs(R0)))
    np.testing.assert_allclose(B1[0], R1, rtol=1e-9, atol=1e-12 * np.max(np.abs(R1)))
    assert phi[0] == pytest.approx(rphi, abs=1e-9)
    half = s.with_parameters(**{s.plant.omega_parameter: 0.5 * w0})
    # the operating input at w0 / 2 is that system's own (Newton to 1e-10 of the forces)
    np.testing.assert_allclose(A[1], half.A, rtol=1e-7, atol=1e-7 * np.max(np.abs(half.A)))
    H0, _, _ = package_ripple(half)
    np.testing.assert_allclose(B0[1], H0, rtol=1e-7, atol=1e-9 * np.max(np.abs(H0)))
    # and not the centre's: the loaded A differs from the generated one at zero inputs
    A_c = s.plant.base.A
    assert np.max(np.abs(A[0] - A_c)) > 1e-3 * np.max(np.abs(A_c))
