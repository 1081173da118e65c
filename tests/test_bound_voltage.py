"""The constrained optimal bound with voltage-driven coils (``optimal_bound(..., bus_voltage=V)``).

Independent references: SciPy's ``solve_continuous_are`` for the unconstrained value of the
coil-augmented plant, SciPy's ``solve_ivp`` of the coil equation written out here from the
model's channel figures (``plant.coils``), today's current-driven bound for the limit of a large
bus, and the simulated cost of a voltage-limited design on its LTI realistic loop.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp, trapezoid

import mancal
from mancal.analysis.bound import compare_designs, optimal_bound
from mancal.analysis.bound_coils import coil_augmentation
from mancal.analysis.bound_transcription import gap_rows, radial
from mancal.cli.main import main
from mancal.errors import ArgumentError, NumericalError
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.spec import spec_from_dict
from mancal.simulation.realistic import simulate_realistic
from mancal.synthesis.spec_design import design_from_spec

X0 = 1e-4 * np.eye(8)[0]


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


@pytest.fixture(scope="module")
def today(proto):
    return optimal_bound(proto, X0, intervals=120)


def test_augmented_plant_follows_the_coil_equation(proto):
    """The bound's optimal voltages, fed to the coil equation written out from the channel figures
    (``L i' = v - R i - k_e . z_b'``, ``z_b = T_S^-1 z_S``) and the rotor, give its trajectory."""
    b = optimal_bound(proto, X0, intervals=40, bus_voltage=100.0)
    chans = proto.plant.coils.channels()
    tsb = np.asarray(proto.plant.sensor_to_bearing)
    n, m = proto.n, len(chans)
    L = np.array([c.inductance for c in chans])
    R = np.array([c.resistance for c in chans])
    bearings = list(dict.fromkeys(c.bearing for c in chans))
    half = tsb.shape[0] // 2

    def rhs(t, z, v):
        x, i = z[:n], z[n:]
        zb = tsb @ x[n // 2:]                     # bearing velocities [x_a, x_b, y_a, y_b]
        emf = np.array([c.back_emf @ [zb[bearings.index(c.bearing)], zb[half + bearings.index(c.bearing)]]
                        for c in chans])
        return np.concatenate([proto.A @ x + proto.B @ i, (v - R * i - emf) / L])

    tr = b.trajectory
    z = tr.x[0]
    for k in range(len(tr.u)):
        z = solve_ivp(rhs, (tr.t[k], tr.t[k + 1]), z, args=(tr.u[k],), method="DOP853", rtol=1e-11,
                      atol=1e-16).y[:, -1]
    scale = np.abs(tr.x).max(axis=0) + 1e-300
    # exact interval maps against an adaptive integration at rtol 1e-11, over an open-loop unstable
    # plant of 40 intervals: 1e-6 of each state's range leaves orders of margin above that
    assert m == 4 and tr.x.shape == (41, n + m)
    assert np.max(np.abs(z - tr.x[-1]) / scale) <= 1e-6
    np.testing.assert_allclose(b.voltage_limit, 100.0 - np.array([c.bias_voltage for c in chans]), rtol=1e-12)


def test_unconstrained_value_tends_to_lqr_as_the_coil_vanishes(proto):
    """With no bus limit the augmented plant's optimal value (its Riccati solution) tends to the
    current-driven LQR value as L and the voltage weight go to zero: the coil then follows the
    voltage at once and costs nothing."""
    P0 = sla.solve_continuous_are(proto.A, proto.B, proto.Q, proto.R)
    lqr = X0 @ P0 @ X0
    excess = []
    for L, rho in ((0.08, 1e-4), (0.02, 1e-6), (0.005, 1e-8), (0.001, 1e-10)):
        aug = coil_augmentation(proto, 1e4, VoltageAmplifierSpec(inductance=L), voltage_weight=rho)
        P = sla.solve_continuous_are(aug.A, aug.B, aug.Q, aug.R)
        z0 = np.concatenate([X0, np.zeros(4)])
        excess.append(z0 @ P @ z0 / lqr - 1)
    # every coil only slows the current (a subset of today's inputs) and adds cost: >= 0 up to the
    # Riccati solve's relative accuracy (~1e-12 here)
    assert all(e >= -1e-9 for e in excess)
    assert all(a > b for a, b in zip(excess, excess[1:])), excess
    assert excess[-1] < 1e-3


def test_large_bus_and_fast_coil_approach_todays_bound(proto, today):
    """A bus far above what the optimum asks and a fast coil (L/R = 12 ms, 250 times the step):
    the certified bound comes within the voltage weight's cost and its own dual gap of today's."""
    b = optimal_bound(proto, X0, intervals=480, bus_voltage=1000.0, voltage_weight=1e-6,
                      coils=VoltageAmplifierSpec(inductance=0.02))
    assert b.certified and b.active["voltage"] == 0 and np.all(b.max_abs_voltage < 0.5 * b.voltage_limit)
    # J_today* <= J_v*: the coil's currents are a subset of today's inputs, the v term is >= 0 and
    # the current limit is inactive in both (a margin of 1e-9 for the NLP's exact cost's rounding)
    assert today.active["current"] == 0 and b.active["current"] == 0
    assert today.cost <= b.discrete_cost * (1 + 1e-9)
    assert b.cost <= b.discrete_cost
    # the distance is the voltage weight's cost (the unconstrained excess, measured 1.3 %) plus the
    # dual gap on this grid (disc - LB, measured 1.1 %); 3 % bounds both with a third to spare
    excess = b.unconstrained_cost / today.unconstrained_cost - 1
    gap = (b.discrete_cost - b.cost) / b.cost
    assert excess + gap < 0.03
    assert abs(b.cost / today.cost - 1) <= excess + gap + 1e-3


def test_bound_grows_as_the_bus_falls(proto, today):
    """Less headroom, a smaller set of admissible voltages: each bound is above the next larger bus's
    discrete optimum (so above its exact optimum too), strictly, and the voltage limit is active."""
    buses = (400.0, 150.0, 100.0)
    bounds = [optimal_bound(proto, X0, intervals=60, bus_voltage=V) for V in buses]
    for b in bounds:
        assert b.certified and b.cost <= b.discrete_cost
    for hi, lo in zip(bounds, bounds[1:]):
        assert lo.cost > hi.discrete_cost, (lo.cost, hi.discrete_cost)
    # at 100 V (28 V of headroom over the 72 V bias drop) the voltage limit is what costs
    tight = bounds[-1]
    assert tight.active["voltage"] > 0
    np.testing.assert_allclose(tight.max_abs_voltage[:2], tight.voltage_limit[:2], rtol=1e-6)
    assert tight.cost > 2 * today.cost
    assert "bus 100 V" in tight.claim and "28.02 V" in tight.claim
    d = tight.to_dict()
    assert d["bus_voltage"] == 100.0 and d["active"]["voltage"] == tight.active["voltage"]


def test_too_little_headroom_is_infeasible_or_refused(proto):
    with pytest.raises(NumericalError, match="cannot be met from x0"):
        optimal_bound(proto, X0, intervals=60, bus_voltage=85.0)       # 13 V cannot hold the gap
    with pytest.raises(ArgumentError, match="bus_voltage = 50 V leaves no headroom over the bias drop of 71.98 V"):
        optimal_bound(proto, X0, intervals=20, bus_voltage=50.0)


def test_bad_arguments_name_bus_voltage():
    with pytest.raises(ArgumentError, match="bus_voltage needs the coil figures: system 'academic'"):
        optimal_bound("academic", np.ones(4), bus_voltage=100.0)
    with pytest.raises(ArgumentError, match="bus_voltage needs model 'lti'"):
        optimal_bound("prototype", X0, model="ltp", bus_voltage=100.0)
    with pytest.raises(ArgumentError, match="bus_voltage must be a positive"):
        optimal_bound("prototype", X0, bus_voltage=-1.0)
    with pytest.raises(ArgumentError, match="coils .* needs bus_voltage"):
        optimal_bound("prototype", X0, coils=VoltageAmplifierSpec(inductance=0.01))
    # a matrix system with the figures given: no back-EMF, the bound runs
    b = optimal_bound("academic", np.array([1.0, 0, 0, 0]), intervals=20, bus_voltage=50.0,
                      coils=VoltageAmplifierSpec(inductance=0.01, resistance=1.0))
    assert b.certified and b.cost <= b.discrete_cost


def test_cli_bus_voltage(capsys):
    assert main(["bound", "--bus-voltage", "100", "--intervals", "40", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["bus_voltage"] == 100.0 and d["active"]["voltage"] > 0 and len(d["voltage_limit"]) == 4
    assert main(["bound", "--bus-voltage", "50", "--intervals", "40"]) == 2
    err = capsys.readouterr().err
    assert "--bus-voltage = 50 V leaves no headroom" in err and "Traceback" not in err
    assert main(["bound", "--bus-voltage", "150", "--designs"]) == 2
    assert "--bus-voltage cannot be combined with --designs" in capsys.readouterr().err


# --------------------------------------------------------------------------- the 8-pole machine


@pytest.fixture(scope="module")
def rotor(tmp_path_factory):
    """``mancal derive --topology eight_pole_rotor``, loaded (coil inductance 57.9 mH at the centre)."""
    from mancal.derive.package import write_package

    folder = write_package("eight_pole_rotor", tmp_path_factory.mktemp("boundv") / "eight_pole_rotor")
    return mancal.load_system(str(folder))


X0_ROTOR = [5e-5, 0, 0, 0, 0, 0, 0, 0]


def test_voltage_limited_design_costs_at_least_the_bound(rotor):
    """A filtered PD designed with ``[constraints.voltage]`` rows (145 V on a 150 V bus), simulated on
    its LTI realistic loop: it keeps every limit, so its cost (with the bound's voltage term, over a
    finite run: a part of its infinite-horizon cost) is at least the bound."""
    doc = {"controller": {"form": "filtered-pd", "tied": "axes", "tau": 1e-4, "initial": [-10000.0, -6.0],
                          "initial_state": "settled"},
           "loop": {"amplifier": {"kind": "voltage", "bus_voltage": 150.0}},
           "design": {"criterion": "x0", "x0": X0_ROTOR},
           "constraints": {"voltage": {"limit": 145.0, "horizon_s": 0.02}}}
    d = design_from_spec(spec_from_dict(doc, "eight-pole voltage spec"), system=rotor)
    assert d.ok
    b = optimal_bound(rotor, X0_ROTOR, intervals=120, bus_voltage=150.0)
    res = simulate_realistic(rotor, d.controller, X0_ROTOR, 0.05, model="lti", controller_init="settled")
    aug = coil_augmentation(rotor, 150.0)
    # admissible: the bound's start (coils at their bias), voltage, current and gap limits
    assert np.all(res.i[0] == 0.0)
    assert res.max_abs_voltage.max() <= 145.0 * (1 + 1e-3) < aug.headroom.min()
    assert np.abs(res.i).max() <= b.I_max
    assert radial(gap_rows(rotor, "bearings"), res.x).max() <= b.gap_limit
    ell = (np.einsum("ti,ij,tj->t", res.x, rotor.Q, res.x) + np.einsum("ti,ij,tj->t", res.i, rotor.R, res.i)
           + np.einsum("ti,ij,tj->t", res.voltage, aug.R, res.voltage))
    cost = float(trapezoid(ell, res.t))
    # measured 1.41: the trapezoid's error over the sampled voltage steps (25 us output grid) is far
    # below the 41 % margin
    assert b.certified and cost >= b.cost
    assert b.cost > optimal_bound(rotor, X0_ROTOR, intervals=120).cost    # the bus costs the bound


def test_current_limit_is_a_state_row(proto):
    """``|i_j| <= I_max`` on the coil current state: at 0.7 A the rows are active, the currents at
    the nodes stay within them, and the bound rises above the 1.17 A discrete optimum."""
    wide = optimal_bound(proto, X0, intervals=60, bus_voltage=100.0, gap_fraction=None)
    tight = optimal_bound(proto, X0, intervals=60, bus_voltage=100.0, I_max=0.7, gap_fraction=None)
    assert wide.active["current"] == 0 and tight.active["current"] > 0
    i = tight.trajectory.x[:, proto.n:]
    assert np.abs(i).max() <= 0.7 * (1 + 1e-6)       # IPOPT's bound tolerance, relative
    assert tight.max_abs_input.max() == pytest.approx(0.7, rel=1e-6)
    assert tight.cost > wide.discrete_cost and tight.cost <= tight.discrete_cost
    assert "|i_i| <= 0.7 A" in tight.claim and tight.gap_limit is None


def test_comparisons_refuse_a_voltage_bound(proto):
    b = optimal_bound(proto, X0, intervals=20, bus_voltage=150.0)
    with pytest.raises(ArgumentError, match="compare_designs compares on the current-driven plant"):
        compare_designs(proto, b)
