"""The prototype's windings as voltage-driven coils, and the voltage-limited design from the thesis's x0.

The windings' flux linkage ``psi(q, u, t)`` is the shipped package's ``winding_flux_linkage_<b>``
(the network's linkage at the magnetizing currents ``alpha (I_0 + c u) sin(w t + beta)``); the
voltage amplifier's figures are its ripple-period fundamentals (:class:`mancal.model.coils.WindingCoils`).
The checks here are independent of that derivation: the pole's reluctance network and the
magnetizing circuit's current division written out, finite differences, CasADi's AD.
"""
from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import replace

import numpy as np
import pytest

import mancal
from mancal.errors import ParameterError, ParameterWarning
from mancal.loop.plant import realistic_plant
from mancal.loop.spec import DATA_DIR as SPEC_DIR, load_spec, spec_from_dict
from mancal.model.params import DATA_DIR, parse_parameters
from mancal.model.shipped import prototype_casadi_model as cm, prototype_numpy_model as pkg
from mancal.simulation.fast_realistic import simulate_realistic_batch
from mancal.synthesis.spec_design import design_from_spec

X0 = [1e-4, 0, 0, 0, 0, 0, 0, 0]
SPEC = SPEC_DIR / "proto-pd-voltage.toml"


@pytest.fixture(scope="module")
def proto():
    return mancal.load_system("prototype")


def _alpha_beta(p) -> complex:
    """``H(jw) = i_mag / i_e`` by current division between ``L_mag`` and the rotor branch
    ``R_r/sigma + jw L_r``, in the time constants the model uses (``tau_r``, ``tau_mag`` as printed)."""
    jw = 1j * p.w
    return (1 / p.sigma + jw * p.tau_r) / (1 / p.sigma + jw * (p.tau_r + p.tau_mag))


def _star_linkage(p, x: float, currents: np.ndarray) -> np.ndarray:
    """Phase A's four-pole star network solved here: gap ``h - x cos(theta_k)`` of pole k at
    0, 90, 180, 270 deg, permeance ``mu0 S_a / gap``, MMF ``n_eq pol_k i_k`` (polarity N S N S),
    rotor potential ``V = sum P F / sum P``; each coil's linkage ``n_eq pol_k Phi_k`` (Wb-turns)."""
    ang = np.deg2rad([0.0, 90.0, 180.0, 270.0])
    pol = np.array([1.0, -1.0, 1.0, -1.0])
    P = p.mu0 * p.S_a / (p.h - x * np.cos(ang))
    F = p.n_eq * pol * currents
    V = (P @ F) / P.sum()
    return p.n_eq * pol * P * (F - V)


def test_winding_figures_against_the_poles_reluctance_network(proto):
    """L, k_e and the carrier's voltage of a channel against the network and circuit written out.

    At the centre channel x drives the right and left poles with +-u (c = [1, 0, -1, 0]): the
    rotor potential stays 0, each pole's flux is ``u n_eq / R_gap`` with ``R_gap = h/(mu0 S_a)``, so
    ``c' L c / c' c = n_eq^2 / R_gap``; the magnetizing circuit scales the current by ``alpha``.
    Both sides are a handful of operations on the same parameters (rounding ~1e-15): 1e-12.
    """
    p = proto.parameters
    H = _alpha_beta(p)
    alpha = abs(H)
    R_gap = p.h / (p.mu0 * p.S_a)
    ch = proto.plant.coils.channel("a.u_x")
    assert ch.coils == ("A.r", "A.l") and ch.coupling < 1e-12
    assert ch.inductance == pytest.approx(alpha * p.n_eq ** 2 / R_gap, rel=1e-12)
    assert ch.resistance == p.R_coil == 1.694
    # the back-EMF: alpha times the motional derivative of c' psi / c' c at the bias, by central
    # differences of the network above (step 1e-8 m = 2.5e-5 h: truncation ~(2.5e-5)^2, rounding
    # ~1e-16 / 2.5e-5 -- both below 1e-9 of the value; 1e-8 leaves a factor 10)
    c = np.array([1.0, 0.0, -1.0, 0.0])
    bias = np.full(4, p.I_0)
    dx = 1e-8
    dpsi = (_star_linkage(p, dx, bias) - _star_linkage(p, -dx, bias)) / (2 * dx)
    assert ch.back_emf[0] == pytest.approx(alpha * (c @ dpsi) / (c @ c), rel=1e-8)
    assert abs(ch.back_emf[1]) <= 1e-9 * ch.back_emf[0]
    # the carrier at the bias: phasor R I_0 + jw H L_self I_0 with the coil's own linkage at the
    # bias pattern (all four at I_0: the rotor potential is 0 again, psi = n_eq^2 I_0 / R_gap)
    psi_bias = _star_linkage(p, 0.0, bias)[0]
    assert psi_bias == pytest.approx(p.n_eq ** 2 * p.I_0 / R_gap, rel=1e-12)
    assert ch.bias_voltage == pytest.approx(abs(p.R_coil * p.I_0 + 1j * p.w * H * psi_bias), rel=1e-12)


def test_winding_linkage_is_the_network_at_the_magnetizing_currents(proto):
    """``psi(q, u, t)`` against the network written out at ``Re``/``Im`` of ``H(jw)``'s phase, off
    centre and at a control input (the network is linear in the currents: rounding, 1e-12)."""
    p = proto.parameters
    H = _alpha_beta(p)
    q, u, t = np.array([6e-5, 0.0]), np.array([0.3, -0.2]), 1.3e-3
    c = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    i_mag = abs(H) * (p.I_0 + c @ u) * math.sin(p.w * t + np.angle(H))
    psi = proto.plant.coils.bearing("a").flux_linkage(q, u, t)
    np.testing.assert_allclose(psi[:4], _star_linkage(p, q[0], i_mag), rtol=1e-12)


def test_winding_voltage_is_the_rate_of_the_linkage(proto):
    """``v = R i_e + d psi/dt`` along a path ``q(t)``, ``u(t)``: the Jacobians (NumPy's chain rule
    through the currents) against a central difference of ``psi`` along the path, and against
    CasADi's AD of ``winding_flux_linkage_a``."""
    b = proto.plant.coils.bearing("a")
    qf = lambda t: np.array([4e-5 * math.sin(300 * t), -2e-5 * math.cos(200 * t)])  # noqa: E731
    uf = lambda t: np.array([0.4 * math.sin(150 * t), 0.2 * math.cos(90 * t)])  # noqa: E731
    t, h = 2.1e-3, 1e-7
    dq = (qf(t + h) - qf(t - h)) / (2 * h)
    du = (uf(t + h) - uf(t - h)) / (2 * h)
    dpsi = (b.flux_linkage(qf(t + h), uf(t + h), t + h) - b.flux_linkage(qf(t - h), uf(t - h), t - h)) / (2 * h)
    v = b.voltage(qf(t), dq, uf(t), du, t)
    # step 1e-7 s against the 120 Hz carrier (w h = 7.5e-5): truncation ~1e-9 of the rate, rounding
    # ~1e-16 / 1e-7 of psi / its rate -- 1e-6 of the largest voltage leaves a wide margin
    np.testing.assert_allclose(v, b.resistance * b.currents(uf(t), t) + dpsi, atol=1e-6 * np.abs(v).max())
    J, dt = pkg.winding_flux_linkage_jacobian_a(qf(t), uf(t), t, proto.plant.package_packed)
    Jc, dtc = cm.function("winding_flux_linkage_jacobian_a")(qf(t), uf(t), t, proto.plant.package_packed)
    np.testing.assert_allclose(np.array(Jc), J, rtol=1e-12, atol=1e-12 * np.abs(J).max())
    np.testing.assert_allclose(np.array(dtc).ravel(), dt, rtol=1e-12, atol=1e-12 * np.abs(dt).max())


def test_the_resistance_is_the_parameter_files_assumption():
    """``winding.R_coil`` from the stated winding; refused when not positive, warned when outside
    its plausible range, the default where a file gives none."""
    base = tomllib.loads((DATA_DIR / "prototype.toml").read_text())
    # rho n l / (pi d^2 / 4) of the comment: 165 turns, 0.8 mm copper, 0.30 m mean turn (4 digits printed)
    assert base["winding"]["R_coil"] == pytest.approx(1.72e-8 * 165 * 0.30 / (math.pi * 0.8e-3 ** 2 / 4), rel=1e-3)
    for bad in (-1.0, 0.0):
        doc = {**base, "winding": {**base["winding"], "R_coil": bad}}
        with pytest.raises(ParameterError, match="winding.R_coil"):
            parse_parameters(doc, "user.toml")
    doc = {**base, "winding": {**base["winding"], "R_coil": 200.0}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert parse_parameters(doc, "user.toml").R_coil == 200.0
    assert any(issubclass(w.category, ParameterWarning) and "winding.R_coil" in str(w.message) for w in caught)
    doc = {**base, "winding": {k: v for k, v in base["winding"].items() if k != "R_coil"}}
    assert parse_parameters(doc, "user.toml").R_coil == pytest.approx(1.694, rel=1e-3)


@pytest.fixture(scope="module")
def designs():
    spec = load_spec("proto-pd-voltage")
    doc = tomllib.loads(SPEC.read_text())
    free = {k: v for k, v in doc.items() if k != "constraints"}
    return design_from_spec(spec_from_dict(free, "proto-pd-voltage without rows")), design_from_spec(spec)


def test_voltage_limited_design_on_the_prototype(proto, designs):
    """From the thesis's x0 the unconstrained design's control voltage exceeds the bus (the
    nonlinear loop saturates); with the rows it stays within ``V_bus - bias_voltage`` there."""
    free, cons = designs
    amp = free.controller.loop.amplifier
    coils = realistic_plant(proto, free.controller.loop).coils
    assert coils.source == "inductance: model, resistance: model, back_emf: model"
    H = float(coils.headroom.min())                 # V_bus less the carrier at the bias
    assert H == pytest.approx(amp.bus_voltage - proto.plant.coils.channel("a.u_x").bias_voltage, rel=1e-12)
    unlimited = replace(free.controller, loop=replace(free.controller.loop, amplifier=replace(amp, bus_voltage=None)))
    run = simulate_realistic_batch(proto, unlimited, X0, 0.02, model="nonlinear").trajectory(0)
    assert run.max_abs_voltage.max() > amp.bus_voltage
    sat = simulate_realistic_batch(proto, free.controller, X0, 0.02, model="nonlinear").trajectory(0)
    assert any(e.kind == "voltage" for e in sat.events)
    assert cons.ok
    rows = [c for c in cons.to_dict()["constraints"] if c["kind"] == "voltage"]
    assert len(rows) == 4 and any(r["active"] for r in rows) and all(r["satisfied"] for r in rows)
    run = simulate_realistic_batch(proto, cons.controller, X0, 0.02, model="nonlinear").trajectory(0)
    assert not any(e.kind == "voltage" for e in run.events)
    # the rows hold on the averaged model at the samples; the nonlinear loop's peak is the first
    # sample's step, the same on both (measured within 1e-4 of the limit): 1e-3
    limit = load_spec("proto-pd-voltage").voltage.limit
    assert max(r["value"] for r in rows) == pytest.approx(limit, rel=1e-6)
    assert run.max_abs_voltage.max() <= limit * (1 + 1e-3) < H
    assert run.to_dict()["within_bus_voltage"] is True


def _winding_voltage_peak(proto, controller) -> float:
    """The largest instantaneous winding voltage ``R i_e + d psi(q, u, t)/dt`` (V) of phase A's
    windings along the nonlinear loop from x0, at every output point (16 a sample): the loop's
    envelope currents ``i`` and their rates from its coil law, the windings' time-periodic
    linkage of the package at the bearing displacements."""
    coils = realistic_plant(proto, controller.loop).coils
    res = simulate_realistic_batch(proto, controller, X0, 0.02, model="nonlinear", substeps=16).trajectory(0)
    x, i, t, v = res.x, res.i, res.t, res.voltage
    di = (v - coils.resistance * i - x @ coils.emf.T) / coils.inductance
    tsb = np.asarray(proto.plant.sensor_to_bearing)
    zb, vb = x[:, :4] @ tsb.T, x[:, 4:] @ tsb.T          # [x_a, x_b, y_a, y_b] and their rates
    peak = 0.0
    for k, b in enumerate(("a", "b")):
        cols = [proto.input_names.index(f"{b}.u_x"), proto.input_names.index(f"{b}.u_y")]
        q, dq = np.stack([zb[:, k], zb[:, 2 + k]], -1), np.stack([vb[:, k], vb[:, 2 + k]], -1)
        full = proto.plant.coils.bearing(b).voltage(q, dq, i[:, cols], di[:, cols], t)[:, :4]
        peak = max(peak, float(np.abs(full).max()))
    return peak


def test_the_windings_instantaneous_voltage_against_the_bus(proto, designs):
    """The same comparison on the windings' instantaneous voltage, which the envelope figures do
    not bound (they leave out the control current's carrier): the unconstrained design's
    (unlimited bus) exceeds V_bus, the constrained one's stays below it (measured 508 V and 303 V
    against 460 V: here the envelope's rows are the stricter, the carrier and the control's
    voltage peaking at different instants of the 120 Hz period)."""
    free, cons = designs
    amp = free.controller.loop.amplifier
    unlimited = replace(free.controller, loop=replace(free.controller.loop, amplifier=replace(amp, bus_voltage=None)))
    assert _winding_voltage_peak(proto, unlimited) > amp.bus_voltage
    assert _winding_voltage_peak(proto, cons.controller) < amp.bus_voltage
