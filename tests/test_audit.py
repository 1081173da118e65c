"""Every verdict of the derivation audit, pinned with its reason against independent numbers.

The audit (``mancal.derive.audit``, shipped as ``mancal.generated.audit``) decides each status
symbolically with SymPy. The tests here do not reuse any of it: each finding gets its own
numeric re-derivation from SPEC.md's physics (reluctances, co-energy, current division,
kinetic energy, virtual work) in mpmath at 40 digits, plus SPEC.md's printed formulas
transcribed again here, and classify the printed form by numbers alone:

* ``holds``: printed and derived agree at random points to 1e-25 relative;
* ``holds to first order``: equal value and gradient at the centre, a second-order
  difference (d(eps)/eps^2 converges to a nonzero limit) and a difference away from it;
* ``differs``: a numeric counterexample;
* ``implausible``: a physical bound computed here from the datum.

Each verdict is then compared with the pinned :data:`EXPECTED` and with the shipped table, and
where the evidence quotes numbers (residuals, percentages, the cylinder radius) they are
compared with the independently computed ones.
"""
from __future__ import annotations

import cmath
import json
import math
import re

import numpy as np
import pytest

from mancal.cli.main import main
from mancal.generated.audit import AUDIT, BASES, STATUSES

mp = pytest.importorskip("mpmath")

HOLDS, FIRST, DIFFERS, IMPLAUSIBLE, UNSETTLED = (
    "holds", "holds to first order", "differs", "implausible", "unsettled")

#: The pinned verdict of every finding: (status, basis).
EXPECTED: dict[str, tuple[str, str]] = {
    "[2.2-2.4]": (HOLDS, "computed"),
    "[2.5]": (HOLDS, "computed"),
    "[2.6]": (HOLDS, "computed"),
    "[2.7]": (HOLDS, "computed"),
    "[2.8-2.12]": (HOLDS, "computed"),
    "[2.13]": (HOLDS, "computed"),
    "[2.15]": (HOLDS, "computed"),
    "[3.5] / SPEC 8.1.4": (DIFFERS, "spec"),
    "[3.6]": (HOLDS, "computed"),
    "alpha": (HOLDS, "computed"),
    "beta": (HOLDS, "computed"),
    "w_r": (HOLDS, "computed"),
    "[3.8-3.11]": (HOLDS, "computed"),
    "f_A = (Phi_r^2 - Phi_l^2)/(2 mu0 S_a)": (HOLDS, "computed"),
    "SPEC 8.2 superposition signs": (HOLDS, "computed"),
    "[3.12]": (FIRST, "computed"),
    "[3.13]": (DIFFERS, "computed"),
    "[3.16]": (HOLDS, "computed"),
    "[3.17] / SPEC 8.1.2": (DIFFERS, "computed"),
    "[3.20]": (HOLDS, "computed"),
    "[3.22-3.23]": (HOLDS, "computed"),
    "[3.24-3.29]": (HOLDS, "computed"),
    "[3.30-3.31]": (HOLDS, "computed"),
    "[3.32-3.33] phases apart": (FIRST, "computed"),
    "[3.32-3.33]": (HOLDS, "computed"),
    "[4] M": (DIFFERS, "computed"),
    "[4] G": (HOLDS, "computed"),
    "[4] S": (HOLDS, "computed"),
    "[4] C": (HOLDS, "computed"),
    "[4] T_c": (HOLDS, "computed"),
    "[4] T_B": (HOLDS, "computed"),
    "[4] T_D": (HOLDS, "computed"),
    "T_B' T_c = I": (HOLDS, "computed"),
    "[4.1-4.6]": (HOLDS, "computed"),
    "[4.13]": (HOLDS, "computed"),
    "[4.14-4.15]": (HOLDS, "computed"),
    "[5.3 text] / SPEC 8.1.5": (DIFFERS, "computed"),
    "SPEC 8.1.6": (IMPLAUSIBLE, "computed"),
}

BY_ID = {f["id"]: f for f in AUDIT}
DPS = 40
TIGHT = mp.mpf(10) ** -25  # "equal" at 40 digits, far above rounding, far below any real difference


def rel(a, b):
    """|a - b| / max(|a|, |b|) (0 when both vanish)."""
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale else mp.mpf(0)


def agree(pairs) -> bool:
    return all(rel(a, b) < TIGHT for a, b in pairs)


def numbers(text: str, before: str, after: str) -> list[float]:
    """The comma-separated numbers between two markers of an evidence string."""
    m = re.search(re.escape(before) + r"\s*([-+\d.e, %]+?)\s*" + re.escape(after), text)
    assert m, (before, after, text)
    return [float(v.strip().rstrip("%")) for v in m.group(1).split(",") if v.strip()]


# --------------------------------------------------------------------------------------------
# Independent physics, numerically (SPEC 1-3), in mpmath.

class Prm:
    """A generic parameter point (not the audit's): prototype magnitudes, theta generic."""

    h = mp.mpf("4e-4")
    S = mp.mpf("3.734e-3")
    mu0 = 4 * mp.pi * mp.mpf("1e-7")
    neq = mp.mpf(99)
    alpha = mp.mpf("0.7")
    I0 = mp.mpf("1.17")
    theta = mp.mpf("0.7")


def kp_ki(p=Prm):
    kp = p.mu0 * p.S * p.neq**2 * p.I0**2 * p.alpha**2 / p.h**3
    ki = p.mu0 * p.S * p.neq**2 * p.I0 * p.alpha**2 / p.h**2
    return kp, ki


def phase_a_angles():  # r, u, l, d; at the working precision of the call (cos(pi/2) ~ 10^-dps)
    return [mp.mpf(0), mp.pi / 2, mp.pi, 3 * mp.pi / 2]


def phase_b_angles():
    return [mp.pi / 4 + k * mp.pi / 2 for k in range(4)]


POLES = [1, -1, 1, -1]  # N, S, N, S (SPEC 2.2)


def currents(conv, ux, uy, I0):
    """Coil amplitudes (r, u, l, d): [3.1-3.4] ('thesis') or chapter 2's y pair ('ch2')."""
    if conv == "thesis":
        return [I0 + ux, I0 - uy, I0 - ux, I0 + uy]
    return [I0 + ux, I0 + uy, I0 - ux, I0 - uy]


def network(angles, mmfs, x, y, p=Prm):
    """Poles as MMF sources in series with their gaps, yoke to rotor; returns (fluxes, W')."""
    R = [(p.h - x * mp.cos(a) - y * mp.sin(a)) / (p.mu0 * p.S) for a in angles]
    G = [1 / r for r in R]
    V = mp.fsum(g * f for g, f in zip(G, mmfs)) / mp.fsum(G)  # rotor potential, Kirchhoff
    flux = [g * (f - V) for g, f in zip(G, mmfs)]
    W = mp.fsum(g * (f - V) ** 2 for g, f in zip(G, mmfs)) / 2  # co-energy of a linear circuit
    return flux, W


def mmf_a(conv, ux, uy, p=Prm, theta=None):
    th = p.theta if theta is None else theta
    return [s * p.neq * p.alpha * i * mp.sin(th) for s, i in zip(POLES, currents(conv, ux, uy, p.I0))]


def mmf_b(p=Prm, theta=None):
    th = p.theta if theta is None else theta
    return [s * p.neq * p.alpha * p.I0 * mp.cos(th) for s in POLES]


def W_phase_a(conv, p=Prm, theta=None):
    return lambda x, y, ux, uy: network(phase_a_angles(), mmf_a(conv, ux, uy, p, theta), x, y, p)[1]


def W_phase_b(p=Prm, theta=None):
    return lambda x, y, ux, uy: network(phase_b_angles(), mmf_b(p, theta), x, y, p)[1]


def W_combined(conv, p=Prm, theta=None):
    return lambda x, y, ux, uy: network(phase_a_angles() + phase_b_angles(),
                                        mmf_a(conv, ux, uy, p, theta) + mmf_b(p, theta), x, y, p)[1]


def force(W, axis):
    """f = dW'/d(axis) at constant currents, as a function of (x, y, u_x, u_y)."""
    order = [0, 0, 0, 0]
    order[axis] = 1
    return lambda *v: mp.diff(W, tuple(v), tuple(order))


def gradient(f, point=(0, 0, 0, 0)):
    out = []
    for k in range(4):
        order = [0, 0, 0, 0]
        order[k] = 1
        out.append(mp.diff(f, tuple(mp.mpf(v) for v in point), tuple(order)))
    return out


def grad2(W, axis, point=(0, 0, 0, 0)):
    """Gradient of the force dW'/d(axis) straight from second partials of W'."""
    out = []
    for k in range(4):
        order = [0, 0, 0, 0]
        order[axis] += 1
        order[k] += 1
        out.append(mp.diff(W, tuple(mp.mpf(v) for v in point), tuple(order)))
    return out


def random_points(n, seed, p=Prm):
    rng = np.random.default_rng(seed)
    return [tuple(mp.mpf(float(v)) * s for v, s in zip(rng.uniform(-0.3, 0.3, 4), (p.h, p.h, p.I0, p.I0)))
            for _ in range(n)]


def classify(printed, derived, p=Prm, seed=0) -> tuple[str, str]:
    """Verdict of a printed force against the derived one, by numbers alone."""
    kp, ki = kp_ki(p)
    scale = kp * p.h  # a force (N) of the size these take a third of a gap off-centre
    pts = random_points(4, seed, p)
    if all(abs(printed(*v) - derived(*v)) < TIGHT * scale for v in pts):
        return HOLDS, "equal at random points"
    centre = abs(printed(0, 0, 0, 0) - derived(0, 0, 0, 0))
    # dimensionless gradient: d/dx and d/dy times h, d/du times I0 -> forces
    gp, gd = gradient(printed), gradient(derived)
    weights = (p.h, p.h, p.I0, p.I0)
    gdiff = max(abs((a - b) * w) for a, b, w in zip(gp, gd, weights))
    if centre < TIGHT * scale and gdiff < TIGHT * scale:
        # higher order: along a direction v the difference d(eps v) ~ c eps^k with k >= 2 and
        # c != 0 (k = 3 where both forces are odd under inversion of the rotor and currents)
        v = pts[0]
        eps = (mp.mpf("1e-3"), mp.mpf("1e-4"))
        d = [printed(*(e * c for c in v)) - derived(*(e * c for c in v)) for e in eps]
        k = mp.log(abs(d[0] / d[1])) / mp.log(eps[0] / eps[1])
        assert abs(k - mp.nint(k)) < 0.01 and mp.nint(k) >= 2, (k, d)
        assert abs(printed(*v) - derived(*v)) > 1e-6 * scale  # a real difference away from the centre
        return FIRST, f"same value and gradient at the centre, difference of order eps^{int(mp.nint(k))}"
    return DIFFERS, f"centre difference {float(centre):.4g} N, gradient difference {float(gdiff):.4g} N"


# --------------------------------------------------------------------------------------------
# SPEC.md's printed formulas, transcribed again for these tests.

def printed_f_Ax_closed(x, y, ux, uy, p=Prm):  # [3.12], SPEC 8.2
    return _closed(x, y, ux, uy, p, "x")


def printed_f_Ay_closed(x, y, ux, uy, p=Prm):  # [3.13], SPEC 8.2
    return _closed(x, y, ux, uy, p, "y")


def _closed(x, y, ux, uy, p, which):
    h, I0 = p.h, p.I0
    H1 = ((h - x) * (h - y) * (h + x) + (h - x) * (h - y) * (h + y) + (h - x) * (h + x) * (h + y)
          + (h - y) * (h + x) * (h + y))
    H2 = (h + x) * (h - y) + (h + x) * (h + y) + (h - y) * (h + y)
    H3, H4, H5 = (h + x) * (h + y), (h - y) * (h + y), (h + x) * (h - y)
    H6 = (h - x) * (h - y) + (h - x) * (h + y) + (h - y) * (h + y)
    H7, H8, H9 = (h - x) * (h + y), (h - x) * (h - y), (h + x) * (h - x)
    pref = (p.mu0 * p.S / 2) * p.neq**2 * p.alpha**2 * mp.sin(p.theta) ** 2
    if which == "x":
        d0 = (I0 + ux) * H2 + (I0 + uy) * H3 - (I0 - ux) * H4 + (I0 - uy) * H5
        d1 = (I0 - ux) * H6 - (I0 + ux) * H4 + (I0 + uy) * H7 + (I0 - uy) * H8
        return pref * (d0**2 - d1**2) / H1**2
    d2 = -(I0 + uy) * H2 - (I0 + ux) * H4 - (I0 - ux) * H3 + (I0 - uy) * H9
    d3 = -(I0 - uy) * H6 + (I0 + ux) * H4 + (I0 + uy) * H9 + (I0 - ux) * H8
    return pref * (d2**2 - d3**2) / H1**2


def printed_lin(axis, p=Prm):  # [3.16]/[3.17]: gradient in (x, y, u_x, u_y)
    c = 2 * p.mu0 * p.S * p.neq**2 * p.alpha**2 * mp.sin(p.theta) ** 2
    g = [0, 0, 0, 0]
    g[axis] = c * p.I0**2 / p.h**3
    g[2 + axis] = c * p.I0 / p.h**2
    return g


# --------------------------------------------------------------------------------------------
# One independent check per finding: returns (verdict, reason).

CHECKS = {}


def check(fid):
    def register(fn):
        CHECKS[fid] = fn
        return fn
    return register


# Chapter 2: the U-magnet and the differential pair. Co-energy W' = (n i)^2 / (2 R).
_n, _i, _h, _S, _mu0 = mp.mpf(165), mp.mpf("1.3"), mp.mpf("4e-4"), mp.mpf("3.7e-3"), 4 * mp.pi * mp.mpf("1e-7")


@check("[2.2-2.4]")
def _():
    l_f, S_f = mp.mpf("0.3"), mp.mpf("4e-3")
    R = lambda mu_rf: l_f / (_mu0 * mu_rf * S_f) + 2 * _h / (_mu0 * _S)  # noqa: E731
    printed = 2 * _h / (_mu0 * _S)
    # the iron term vanishes like 1/mu_rf: at 1e40 it is below 40-digit resolution
    return (HOLDS if rel(R(mp.mpf("1e40")), printed) < TIGHT and rel(R(mp.mpf(1000)), printed) > 1e-6
            else DIFFERS), "R_f + 2 R_a -> 2 h/(mu0 S_a) as mu_rf -> oo"


def _W_two_gaps(h1, h2, i=_i):
    return (_n * i) ** 2 / (2 * (h1 + h2) / (_mu0 * _S))


@check("[2.5]")
def _():
    h1, h2 = mp.mpf("3e-4"), mp.mpf("5e-4")
    face = -mp.diff(lambda a: _W_two_gaps(a, h2), h1)  # closing gap 1
    Phi = _n * _i / ((h1 + h2) / (_mu0 * _S))
    return (HOLDS if agree([(face, Phi**2 / (2 * _mu0 * _S))]) else DIFFERS), "-dW'/dh_1 = Phi^2/(2 mu0 S_a)"


@check("[2.6]")
def _():
    per_gap = -mp.diff(lambda a: _W_two_gaps(a, _h), _h)
    return (HOLDS if agree([(per_gap, _mu0 * _S * _n**2 * _i**2 / (8 * _h**2))]) else DIFFERS), "equal gaps"


@check("[2.7]")
def _():
    both = -mp.diff(lambda a: _W_two_gaps(a, a), _h)
    return (HOLDS if agree([(both, _mu0 * _S * _n**2 * _i**2 / (4 * _h**2))]) else DIFFERS), "both gaps close"


def _W_magnet(i, gap):  # one U-magnet, two gaps of `gap` in series
    return (_n * i) ** 2 / (2 * 2 * gap / (_mu0 * _S))


def _pair_force(x, ix, ib=_i):
    return mp.diff(lambda xx: _W_magnet(ib - ix, _h + xx) + _W_magnet(ib + ix, _h - xx), x)


@check("[2.8-2.12]")
def _():
    pairs = []
    for x, ix in ((mp.mpf("1e-4"), mp.mpf("0.2")), (mp.mpf("-7e-5"), mp.mpf("-0.4"))):
        f_l = mp.diff(lambda xx: _W_magnet(_i - ix, _h + xx), x)
        f_r = mp.diff(lambda xx: _W_magnet(_i + ix, _h - xx), x)
        pairs += [(f_l, -(_mu0 * _S * _n**2 / 4) * ((_i - ix) / (_h + x)) ** 2),
                  (f_r, (_mu0 * _S * _n**2 / 4) * ((_i + ix) / (_h - x)) ** 2)]
    return (HOLDS if agree(pairs) else DIFFERS), "co-energy gradients of the two magnets"


def _pair_stiffness(force_fn):
    kp = mp.diff(lambda x: force_fn(x, 0), 0)
    ki = mp.diff(lambda c: force_fn(0, c), 0)
    return kp, ki


@check("[2.13]")
def _():
    kp, ki = _pair_stiffness(_pair_force)
    return (HOLDS if agree([(kp, _mu0 * _S * _n**2 * _i**2 / _h**3), (ki, _mu0 * _S * _n**2 * _i / _h**2)])
            else DIFFERS), "derivatives of f_x at the centre"


@check("[2.15]")
def _():
    f_y = lambda y, iy: mp.diff(  # noqa: E731 - upper coil i_b + i_y across h - y
        lambda yy: _W_magnet(_i + iy, _h - yy) + _W_magnet(_i - iy, _h + yy), y)
    kp, ki = _pair_stiffness(f_y)
    return (HOLDS if agree([(kp, _mu0 * _S * _n**2 * _i**2 / _h**3), (ki, _mu0 * _S * _n**2 * _i / _h**2)])
            else DIFFERS), "same stiffnesses for the y pair"


# Chapter 3: the magnetizing circuit, solved as a circuit (node voltage), complex numbers.
_Lr, _Lm, _Rr, _sig, _w = 3.424e-2, 3.5043e-1, 1.397e1, 0.05, 240 * math.pi


def _i_mag(s, Lr=_Lr, Lm=_Lm, Rr=_Rr, sig=_sig):
    """L_mag in parallel with R_r/sigma + s L_r, driven by i_e = 1: current through L_mag."""
    Z_mag, Z_rot = s * Lm, Rr / sig + s * Lr
    V = 1 / (1 / Z_mag + 1 / Z_rot)
    return V / Z_mag


_S_POINTS = (0.3 + 2j, -5 + 40j, 120 + 7j, 1j * _w)


@check("[3.5] / SPEC 8.1.4")
def _():
    spec = lambda s: (_Lr / (_Lr + _Lm)) * (s + _Rr / (_sig * _Lr)) / (s + (_Rr / _sig) / (_Lr + _Lm))  # noqa: E731
    consistent = all(abs(_i_mag(s) - spec(s)) < 1e-13 * abs(spec(s)) for s in _S_POINTS)
    # Not transcribed in SPEC, [3.5] itself is not compared: its verdict is SPEC's word, and
    # only SPEC's corrected form can be confirmed.
    return (DIFFERS if consistent else UNSETTLED), "SPEC 8.1.4's corrected form is the circuit's"


@check("[3.6]")
def _():
    tr, tm = _Lr / _Rr, _Lm / _Rr
    printed = lambda s: (1 + _sig * tr * s) / (1 + _sig * (tr + tm) * s)  # noqa: E731
    ok = all(abs(_i_mag(s) - printed(s)) < 1e-13 * abs(printed(s)) for s in _S_POINTS)
    return (HOLDS if ok else DIFFERS), "circuit at complex s"


@check("alpha")
def _():
    tr, tm = _Lr / _Rr, _Lm / _Rr
    sw = _sig * _w
    printed = math.sqrt((1 + tr**2 * sw**2) / (1 + (tr + tm) ** 2 * sw**2))
    return (HOLDS if abs(abs(_i_mag(1j * _w)) - printed) < 1e-14 * printed else DIFFERS), "|i_mag/i_e| at jw"


@check("beta")
def _():
    ok = True
    for sig in (0.05, 0.3, 0.9):
        tr, tm = _Lr / _Rr, _Lm / _Rr
        sw = sig * _w
        printed = math.atan(-sw * tm / (1 + sw**2 * tr * (tr + tm)))
        ok &= abs(cmath.phase(_i_mag(1j * _w, sig=sig)) - printed) < 1e-14
    return (HOLDS if ok else DIFFERS), "phase of i_mag/i_e at jw for three slips"


@check("w_r")
def _():
    w, pp, sig = mp.mpf(700), 2, mp.mpf("0.05")
    n1 = w / pp
    n = mp.findroot(lambda n: (n1 - n) / n1 - sig, n1 / 2)
    return (HOLDS if agree([(n, (1 - sig) * w / pp)]) else DIFFERS), "root of sigma = (n_1 - n)/n_1"


# The four-pole network.

@check("[3.8-3.11]")
def _():
    p = Prm
    x, y = mp.mpf("1.1e-4"), mp.mpf("-0.7e-4")
    gaps = []
    for a in phase_a_angles():  # gap along the pole axis: h minus the rotor displacement projected on it
        rot = mp.matrix([[mp.cos(a), mp.sin(a)], [-mp.sin(a), mp.cos(a)]]) * mp.matrix([x, y])
        gaps.append((p.h - rot[0]) / (p.mu0 * p.S))
    printed = [(p.h - x) / (p.mu0 * p.S), (p.h - y) / (p.mu0 * p.S), (p.h + x) / (p.mu0 * p.S),
               (p.h + y) / (p.mu0 * p.S)]
    return (HOLDS if agree(zip(gaps, printed)) else DIFFERS), "projected displacement on each pole axis"


@check("f_A = (Phi_r^2 - Phi_l^2)/(2 mu0 S_a)")
def _():
    p = Prm
    W = W_phase_a("ch2")
    pairs = []
    for v in random_points(3, 1):
        flux, _ = network(phase_a_angles(), mmf_a("ch2", v[2], v[3]), v[0], v[1])
        pairs += [(force(W, 0)(*v), (flux[0] ** 2 - flux[2] ** 2) / (2 * p.mu0 * p.S)),
                  (force(W, 1)(*v), (flux[1] ** 2 - flux[3] ** 2) / (2 * p.mu0 * p.S))]
    return (HOLDS if agree(pairs) else DIFFERS), "co-energy gradient against the flux form"


@check("SPEC 8.2 superposition signs")
def _():
    p = Prm
    signs = {"r": {"r": 1, "u": 1, "l": -1, "d": 1}, "l": {"r": -1, "u": 1, "l": 1, "d": 1},
             "u": {"r": -1, "u": -1, "l": -1, "d": 1}, "d": {"r": -1, "u": 1, "l": -1, "d": -1}}
    names = "ruld"
    pairs = []
    for v in random_points(3, 2):
        x, y, ux, uy = v
        R = dict(zip(names, [(p.h - x) / (p.mu0 * p.S), (p.h - y) / (p.mu0 * p.S),
                             (p.h + x) / (p.mu0 * p.S), (p.h + y) / (p.mu0 * p.S)]))
        amp = dict(zip(names, [p.neq * p.alpha * i * mp.sin(p.theta) for i in currents("thesis", ux, uy, p.I0)]))
        N = R["u"] * R["l"] * R["d"] + R["r"] * R["l"] * R["d"] + R["r"] * R["u"] * R["d"] + R["r"] * R["u"] * R["l"]
        total = {}
        for j in names:
            acc = 0
            for k in names:
                others = [q for q in names if q != k]
                if j == k:  # Phi_kk = (D_k / N) F_k, D_k the pair products of the others
                    D = R[others[0]] * R[others[1]] + R[others[0]] * R[others[2]] + R[others[1]] * R[others[2]]
                    mag = D / N * amp[k]
                else:  # Phi_jk = (product of the two reluctances other than j, k) / N * F_k
                    rest = [q for q in others if q != j]
                    mag = R[rest[0]] * R[rest[1]] / N * amp[k]
                acc += signs[j][k] * mag
            total[j] = acc
        flux, _ = network(phase_a_angles(), mmf_a("thesis", ux, uy), x, y)
        pairs += list(zip([total[j] for j in names], flux))
    return (HOLDS if agree(pairs) else DIFFERS), "SPEC 2.2's superposition against nodal analysis"


@check("[3.12]")
def _():
    verdict, why = classify(printed_f_Ax_closed, force(W_phase_a("thesis"), 0), seed=3)
    # the reason the audit gives: exact with the chapter-2 currents
    exact_c2, _ = classify(printed_f_Ax_closed, force(W_phase_a("ch2"), 0), seed=4)
    assert exact_c2 == HOLDS
    return verdict, why + "; exact with the chapter-2 currents"


@check("[3.13]")
def _():
    verdict, why = classify(printed_f_Ay_closed, force(W_phase_a("thesis"), 1), seed=5)
    p = Prm
    centre = printed_f_Ay_closed(0, 0, 0, 0)  # the counterexample: a force on the centred rotor
    assert rel(centre, p.I0**2 * p.S * p.alpha**2 * p.neq**2 * p.mu0 * mp.sin(p.theta) ** 2 / (2 * p.h**2)) < TIGHT
    assert classify(printed_f_Ay_closed, force(W_phase_a("ch2"), 1), seed=6)[0] == DIFFERS
    return verdict, why + f"; f_Ay(0) = {float(centre):.4g} N"


@check("[3.16]")
def _():
    ok = all(agree(zip(grad2(W_phase_a(c), 0), printed_lin(0))) for c in ("thesis", "ch2"))
    return (HOLDS if ok else DIFFERS), "network gradient at the centre, both current conventions"


@check("[3.17] / SPEC 8.1.2")
def _():
    g_th, g_c2, pr = grad2(W_phase_a("thesis"), 1), grad2(W_phase_a("ch2"), 1), printed_lin(1)
    assert agree(zip(g_c2, pr))  # the chapter-2 convention makes [3.17] true
    assert rel(g_th[3], -pr[3]) < TIGHT  # [3.3-3.4]: the opposite sign on u_y
    return (HOLDS if agree(zip(g_th, pr)) else DIFFERS), "d f_Ay/d u_y has the opposite sign with [3.3-3.4]"


@check("[3.20]")
def _():
    p = Prm
    kp, ki = kp_ki(p)

    def avg(var, n):
        # time average over one electrical period by the trapezoid rule, which converges
        # geometrically for a smooth periodic integrand: n and 2 n points must agree
        order = [1, 0, 0, 0]
        order[var] += 1
        vals = [mp.diff(W_phase_a("ch2", theta=2 * mp.pi * k / n), (0, 0, 0, 0), tuple(order)) for k in range(n)]
        return mp.fsum(vals) / n

    pairs = []
    for var, want in ((0, kp), (2, ki)):
        a8, a16 = avg(var, 8), avg(var, 16)
        assert rel(a8, a16) < TIGHT
        pairs.append((a16, want))
    for th in (mp.mpf("0.3"), mp.mpf("2.1")):
        g = grad2(W_phase_a("ch2", theta=th), 0)
        pairs += [(g[0], kp * (1 - mp.cos(2 * th))), (g[2], ki * (1 - mp.cos(2 * th)))]
    return (HOLDS if agree(pairs) else DIFFERS), "time averages and the (1 - cos 2 theta) form"


@check("[3.22-3.23]")
def _():
    p = Prm
    kp, _ = kp_ki(p)
    # phase B in its own axes: phase A's poles, bias I_0 cos(theta) on all four
    W = lambda x, y, ux, uy: network(phase_a_angles(), mmf_b(p), x, y)[1]  # noqa: E731
    g = grad2(W, 0)
    ok = rel(g[0], kp * (1 - mp.cos(2 * (p.theta + mp.pi / 2)))) < TIGHT and abs(g[1]) < TIGHT * kp
    return (HOLDS if ok else DIFFERS), "stiffness in x_B, no coupling to y_B"


def _rot45(fx, fy):
    c = mp.cos(mp.pi / 4)
    return c * fx - c * fy, c * fx + c * fy


@check("[3.24-3.29]")
def _():
    p = Prm
    W_own = lambda x, y, ux, uy: network(phase_a_angles(), mmf_b(p), x, y)[1]  # noqa: E731
    pairs = []
    for v in random_points(3, 7):
        x, y = v[0], v[1]
        c = mp.cos(mp.pi / 4)
        xB, yB = c * (x + y), c * (y - x)  # [3.24]-[3.25] inverted
        route = _rot45(force(W_own, 0)(xB, yB, 0, 0), force(W_own, 1)(xB, yB, 0, 0))
        direct = (force(W_phase_b(), 0)(x, y, 0, 0), force(W_phase_b(), 1)(x, y, 0, 0))
        pairs += list(zip(route, direct))
    return (HOLDS if agree(pairs) else DIFFERS), "rotated route equals the 45-degree network, nonlinear"


@check("[3.30-3.31]")
def _():
    p = Prm
    kp, _ = kp_ki(p)
    gx, gy = grad2(W_phase_b(), 0), grad2(W_phase_b(), 1)
    k = kp * (1 - mp.cos(2 * p.theta + mp.pi))
    ok = agree([(gx[0], k), (gy[1], k)]) and abs(gx[1]) < TIGHT * kp and abs(gy[0]) < TIGHT * kp
    return (HOLDS if ok else DIFFERS), "gradient of the 45-degree network"


@check("[3.32-3.33] phases apart")
def _():
    sep = lambda *v: force(W_phase_a("ch2"), 0)(*v) + force(W_phase_b(), 0)(*v)  # noqa: E731
    return classify(sep, force(W_combined("ch2"), 0), seed=8)


@check("[3.32-3.33]")
def _():
    p = Prm
    kp, ki = kp_ki(p)
    ok = True
    for axis in (0, 1):
        g = [a + b for a, b in zip(grad2(W_phase_a("ch2"), axis), grad2(W_phase_b(), axis))]
        want = [0, 0, 0, 0]
        want[axis], want[2 + axis] = 2 * kp, ki * (1 - mp.cos(2 * p.theta))
        weights = (p.h, p.h, p.I0, p.I0)  # gradients times these are forces
        ok &= all(abs((a - b) * w) < TIGHT * kp * p.h for a, b, w in zip(g, want, weights))
    return (HOLDS if ok else DIFFERS), "phase A + phase B gradient"


@check("[4.1-4.6]")
def _():
    verdict, _ = CHECKS["[3.32-3.33]"]()  # the bearing's linear force: same gradient, as matrices
    return verdict, "K_Z = 2 k_p I, K_u^t = k_i (1 - cos 2 theta) I from the network"


# Chapter 4: the rigid rotor, from kinetic energy and virtual work in z = [x, beta, y, -alpha].
ROT = dict(m=mp.mpf("4.9"), Ixx=mp.mpf("0.05"), Iyy=mp.mpf("0.08"), Izz=mp.mpf("0.01"), Kh=mp.mpf(1300),
           Ch=mp.mpf("2.9"), a=mp.mpf("-0.07"), b=mp.mpf("0.08"), c=mp.mpf("-0.15"), d=mp.mpf("0.16"),
           g=mp.mpf("-0.22"), Om=mp.mpf(350))


def _Rx(t):
    return mp.matrix([[1, 0, 0], [0, mp.cos(t), -mp.sin(t)], [0, mp.sin(t), mp.cos(t)]])


def _Ry(t):
    return mp.matrix([[mp.cos(t), 0, mp.sin(t)], [0, 1, 0], [-mp.sin(t), 0, mp.cos(t)]])


def axis_point(z, ell):
    """Horizontal position of the point at height ell on the tilted axis (exact, not linear)."""
    x, beta, y, alpha = z[0], z[1], z[2], -z[3]
    r = _Rx(alpha) * _Ry(beta) * mp.matrix([0, 0, ell])
    return x + r[0], y + r[1]


def kinetic(z, zd, I=None):
    """T of the rotor: translation plus rotation of the tilted frame, spin Om added on its axis."""
    I = I or ROT
    beta = z[1]
    ad, bd = -zd[3], zd[1]
    # body rates of R = Rx(alpha) Ry(beta): Ry(beta)' (alpha', 0, 0) + (0, beta', 0)
    w = _Ry(beta).T * mp.matrix([ad, 0, 0]) + mp.matrix([0, bd, 0])
    return (I["m"] * (zd[0] ** 2 + zd[2] ** 2) + I["Ixx"] * w[0] ** 2 + I["Iyy"] * w[1] ** 2
            + I["Izz"] * (w[2] + I["Om"]) ** 2) / 2


def _hessian(f, n):
    H = mp.matrix(n, n)
    for i in range(n):
        for j in range(n):
            order = [0] * n
            order[i] += 1
            order[j] += 1
            H[i, j] = mp.diff(f, tuple([mp.mpf(0)] * n), tuple(order))
    return H


def _jac_points(heights):
    """d(x_l1, x_l2, y_l1, y_l2)/dz at the centre, exact derivatives of the exact kinematics."""
    J = mp.matrix(4, 4)
    for k in range(4):
        order = [0, 0, 0, 0]
        order[k] = 1
        for row, (ell, comp) in enumerate(((heights[0], 0), (heights[1], 0), (heights[0], 1), (heights[1], 1))):
            J[row, k] = mp.diff(lambda *z: axis_point(z, ell)[comp], (0, 0, 0, 0), tuple(order))
    return J


def _mat(rows):
    return mp.matrix(rows)


def _entries(A) -> list:
    return [A[i, j] for i in range(A.rows) for j in range(A.cols)]


def _close(A, B) -> bool:
    a, b = _entries(A), _entries(B)
    scale = max(max(abs(v) for v in a), max(abs(v) for v in b), mp.mpf(1))
    return all(abs(x - y) < TIGHT * scale for x, y in zip(a, b))


def printed_rotor(I=None):
    I = I or ROT
    a, b, c, d, g = (I[k] for k in "abcdg")
    Sg = _mat([[1, g, 0, 0], [g, g**2, 0, 0], [0, 0, 1, g], [0, 0, g, g**2]])
    G = mp.zeros(4, 4)
    G[1, 3], G[3, 1] = I["Izz"] * I["Om"], -I["Izz"] * I["Om"]
    return {
        "M": mp.diag([I["m"], I["Ixx"], I["m"], I["Iyy"]]), "G": G, "S": I["Kh"] * Sg, "C": I["Ch"] * Sg,
        "T_c": _mat([[1, 1, 0, 0], [a, b, 0, 0], [0, 0, 1, 1], [0, 0, a, b]]),
        "T_B": _mat([[b, -a, 0, 0], [-1, 1, 0, 0], [0, 0, b, -a], [0, 0, -1, 1]]) / (b - a),
        "T_D": _mat([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]]),
    }


def derived_rotor(I=None):
    I = I or ROT
    M = _hessian(lambda *v: kinetic([0, 0, 0, 0], v, I), 4)
    # Lagrange's velocity terms: D_ij = d2T/dzd_i dz_j - d2T/dz_i dzd_j at rest (spin Om)
    D = mp.matrix(4, 4)
    T8 = lambda *v: kinetic(v[:4], v[4:], I)  # noqa: E731
    for i in range(4):
        for j in range(4):
            o1, o2 = [0] * 8, [0] * 8
            o1[4 + i] += 1
            o1[j] += 1
            o2[i] += 1
            o2[4 + j] += 1
            D[i, j] = (mp.diff(T8, tuple([mp.mpf(0)] * 8), tuple(o1)) - mp.diff(T8, tuple([mp.mpf(0)] * 8), tuple(o2)))
    S = _hessian(lambda *z: I["Kh"] * (axis_point(z, I["g"])[0] ** 2 + axis_point(z, I["g"])[1] ** 2) / 2, 4)
    Jgg = _jac_points((I["g"], I["g"]))
    Jg = mp.matrix([[Jgg[r, k] for k in range(4)] for r in (0, 2)])  # (x_g, y_g) rows
    C = I["Ch"] * Jg.T * Jg  # Rayleigh function C_h |x_g'|^2 / 2 with x_g' = J_g z'
    J_B = _jac_points((I["a"], I["b"]))
    T_c = J_B.T  # virtual work: Q = J_B' f_B
    return {"M": M, "G": (D - D.T) / 2, "S": S, "C": C, "T_c": T_c, "T_B": mp.inverse(J_B),
            "T_D": _jac_points((I["c"], I["d"]))}


@pytest.fixture(scope="module")
def rotor():
    with mp.workdps(DPS):
        return derived_rotor(), printed_rotor()


for _name in ("M", "G", "S", "C", "T_c", "T_B", "T_D"):
    def _make(name):
        def fn(rotor=None):
            der, prn = rotor if rotor is not None else (derived_rotor(), printed_rotor())
            return (HOLDS if _close(der[name], prn[name]) else DIFFERS), f"{name} from energy and kinematics"
        return fn
    CHECKS[f"[4] {_name}"] = _make(_name)


@check("T_B' T_c = I")
def _(rotor=None):
    prn = printed_rotor()
    return (HOLDS if _close(prn["T_B"].T * prn["T_c"], mp.eye(4)) else DIFFERS), "printed maps, numbers"


def _coordinate_blocks():
    der = derived_rotor()
    kp, ki = mp.mpf(4.7e5), mp.mpf(310)
    M, G, C, S, T_c, T_B, T_D = (der[k] for k in ("M", "G", "C", "S", "T_c", "T_B", "T_D"))
    K_Z, K_u = 2 * kp * mp.eye(4), ki * mp.eye(4)
    cong = lambda X: T_B.T * X * T_B  # noqa: E731
    MB, GB, CB, SB = cong(M), cong(G), cong(C), cong(S)
    MBi = mp.inverse(MB)
    bearing = (MBi * (K_Z - SB), -MBi * (GB + CB), MBi * K_u)
    # direct: M T_B z_B'' + (G + C) T_B z_B' + S T_B z_B = T_c (K_Z z_B + K_u u)
    MTi = mp.inverse(M * T_B)
    direct_B = (MTi * (T_c * K_Z - S * T_B), -MTi * (G + C) * T_B, MTi * T_c * K_u)
    T_S = T_D * T_B
    T_Si = mp.inverse(T_S)
    sim = lambda X: T_S * X * T_Si  # noqa: E731
    MS, GS, CS, SS, KS = sim(MB), sim(GB), sim(CB), sim(SB), sim(K_Z)
    MSi = mp.inverse(MS)
    sensor = (MSi * (KS - SS), -MSi * (GS + CS), MSi * T_S * K_u)
    # direct: z = T_D^-1 z_S in the centre-of-gravity equations
    Mi, TDi = mp.inverse(M), mp.inverse(T_D)
    direct_S = (T_D * Mi * (T_c * K_Z * mp.inverse(T_B) - S) * TDi, -T_D * Mi * (G + C) * TDi, T_D * Mi * T_c * K_u)
    return bearing, direct_B, sensor, direct_S


@check("[4.13]")
def _():
    bearing, direct_B, _, _ = _coordinate_blocks()
    return (HOLDS if all(_close(a, b) for a, b in zip(bearing, direct_B)) else DIFFERS), "bearing coordinates"


@check("[4.14-4.15]")
def _():
    _, _, sensor, direct_S = _coordinate_blocks()
    return (HOLDS if all(_close(a, b) for a, b in zip(sensor, direct_S)) else DIFFERS), "sensor coordinates"


@check("[5.3 text] / SPEC 8.1.5")
def _():
    from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

    A = np.array([[0.0, 1.0], [2.0, -0.5]])
    B = np.array([[1.0, 0.0], [1.0, 1.0]])
    Q, R = np.eye(2), np.diag([1.0, 4.0])
    P = solve_continuous_are(A, B, Q, R)

    def cost(F):  # tr P_F of (A + B F)' P_F + P_F (A + B F) + Q + F' R F = 0
        Acl = A + B @ F
        assert np.all(np.linalg.eigvals(Acl).real < 0)
        return np.trace(solve_continuous_lyapunov(Acl.T, -(Q + F.T @ R @ F)))

    right, printed = -np.linalg.solve(R, B.T @ P), -B.T @ np.linalg.solve(R, P)
    assert cost(right) == pytest.approx(np.trace(P), rel=1e-9)  # -R^-1 B' P is the LQR gain
    assert cost(printed) > cost(right) * (1 + 1e-6)  # the printed one costs more: a counterexample
    Ri = np.eye(2)
    assert np.allclose(-np.linalg.solve(Ri, B.T @ P), -B.T @ np.linalg.solve(Ri, P))  # equal for R = I
    return (HOLDS if np.allclose(right, printed) else DIFFERS), f"cost {cost(printed):.6g} > {cost(right):.6g}"


@check("SPEC 8.1.6")
def _():
    m, Ixx, Izz = 4.91, 5.03e-2, 2.26e-6
    r = math.sqrt(2 * Izz / m)  # solid cylinder with this I_zz
    rho_osmium = 22_590.0  # densest element: the shortest such cylinder
    L = m / (rho_osmium * math.pi * r**2)
    Ixx_needed = m * (3 * r**2 + L**2) / 12  # its transverse inertia about the centre
    verdict = IMPLAUSIBLE if Ixx_needed > 10 * Ixx else HOLDS
    return verdict, f"radius {1e3 * r:.2g} mm, length {L:.3g} m, I_xx {Ixx_needed:.3g} >> {Ixx}"


# --------------------------------------------------------------------------------------------
# The pins.

def test_every_finding_is_pinned_and_checked():
    assert set(EXPECTED) == set(BY_ID), "a finding was added or removed: pin it here"
    assert set(CHECKS) == set(BY_ID), "every finding needs an independent check"
    for f in AUDIT:
        assert f["status"] in STATUSES and f["basis"] in BASES, f["id"]
        assert f["evidence"], f["id"]
        if f["status"] == "differs":
            assert f["corrected"] or f["basis"] == "spec", f["id"]


@pytest.mark.parametrize("fid", list(EXPECTED))
def test_verdict(fid, rotor):
    """The shipped status equals the pinned one, and an independent numeric check, made
    without the audit's code, reaches the same verdict for its own reason."""
    status, basis = EXPECTED[fid]
    assert (BY_ID[fid]["status"], BY_ID[fid]["basis"]) == (status, basis)
    with mp.workdps(DPS):
        fn = CHECKS[fid]
        verdict, reason = fn(rotor) if fid.startswith("[4] ") else fn()
    assert verdict == status, (fid, reason)


def test_rotor_counterexample_M_swaps_I_xx_and_I_yy(rotor):
    der, prn = rotor
    assert float(der["M"][1, 1]) == pytest.approx(float(ROT["Iyy"]))
    assert float(prn["M"][1, 1]) == pytest.approx(float(ROT["Ixx"]))
    same_I = dict(ROT, Iyy=ROT["Ixx"])
    with mp.workdps(DPS):
        assert _close(derived_rotor(same_I)["M"], printed_rotor(same_I)["M"])  # harmless when equal
    ev = BY_ID["[4] M"]["evidence"]
    assert "exchanged" in ev and "I_xx = 0.0503, I_yy = 0.0503" in ev


# The audit's sample points and constants (its evidence states them), for its quoted numbers.
class AuditPoint(Prm):
    h = mp.mpf(2) / 5000
    I0 = mp.mpf(117) / 100
    mu0 = mp.mpf(1) / 795775
    S = mp.mpf(3734) / 10**6
    neq = mp.mpf(3) / 5 * 165
    alpha = mp.mpf(7) / 10
    theta = mp.pi / 2


def _audit_points():
    h, I0 = AuditPoint.h, AuditPoint.I0
    return [(h / 7, -h / 5, I0 / 3, -I0 / 4), (-h / 3, h / 11, -I0 / 6, I0 / 5), (0, 0, 0, 0)]


def test_quoted_residuals_of_3_12_and_3_13():
    """The residuals the evidence prints are the printed closed forms minus an independent
    network, at the audit's stated sample points."""
    p = AuditPoint
    with mp.workdps(DPS):
        for fid, printed, axis in (("[3.12]", printed_f_Ax_closed, 0), ("[3.13]", printed_f_Ay_closed, 1)):
            ev = BY_ID[fid]["evidence"]
            got_th = numbers(ev, "residuals" if fid == "[3.12]" else "Residuals against the network:", "N")
            want_th = [float(printed(*v, p=p) - force(W_phase_a("thesis", p), axis)(*v)) for v in _audit_points()]
            want_c2 = [float(printed(*v, p=p) - force(W_phase_a("ch2", p), axis)(*v)) for v in _audit_points()]
            after = "the residuals are" if fid == "[3.12]" else "N ([3.1-3.4] currents),"
            got_c2 = numbers(ev, after, ":" if fid == "[3.12]" else "N (chapter-2")
            for got, want in ((got_th, want_th), (got_c2, want_c2)):
                for g, w in zip(got, want):
                    assert g == pytest.approx(w, rel=1e-3, abs=1e-9), (fid, got, want)


def test_quoted_percentages_of_the_combined_network():
    p = AuditPoint
    ev = BY_ID["[3.32-3.33] phases apart"]["evidence"]
    got = numbers(ev, "separate networks by", "at the first")
    with mp.workdps(DPS):
        want = []
        for v in _audit_points()[:2]:
            sep = force(W_phase_a("ch2", p), 0)(*v) + force(W_phase_b(p), 0)(*v)
            comb = force(W_combined("ch2", p), 0)(*v)
            want.append(float(100 * (comb - sep) / sep))
    assert got == pytest.approx(want, abs=0.006)


def test_inertia_evidence_numbers():
    ev = BY_ID["SPEC 8.1.6"]["evidence"]
    r_mm = 1e3 * math.sqrt(2 * 2.26e-6 / 4.91)
    w_r = 0.95 * 240 * math.pi / 2
    assert f"radius of {r_mm:.2g} mm" in ev
    assert f"{2.26e-6 * w_r / 5.03e-2:.3g} rad/s" in ev
    # the loader's criterion, verbatim
    from mancal.model.plausibility import check_spin_inertia

    assert check_spin_inertia(4.91, 5.03e-2, 2.26e-6, w_r).criterion in ev


def test_spec_based_finding_says_so():
    f = BY_ID["[3.5] / SPEC 8.1.4"]
    assert f["basis"] == "spec" and "not transcribed" in f["evidence"]
    assert sum(g["basis"] == "spec" for g in AUDIT) == 1


# --- the audit computes its statuses and evidence (mutations of its inputs) ---

def test_a_wrong_printed_formula_is_reported_with_its_difference(monkeypatch):
    pytest.importorskip("sympy")
    from mancal.derive import audit
    from mancal.derive import printed as pr

    monkeypatch.setattr(pr, "force_per_gap", 2 * pr.force_per_gap)
    f = next(f for f in audit._electromagnet() if f.id == "[2.6]")
    assert f.status == "differs"
    assert "minus the printed: -S_a*i**2*mu0*n**2/(8*h**2)" in f.evidence


def test_3_5_is_unsettled_not_holds_when_the_derivation_disagrees_with_spec(monkeypatch):
    sympy = pytest.importorskip("sympy")
    from mancal.derive import audit
    from mancal.derive import printed as pr

    s = sympy.Symbol("s")
    # the slip multiplying R_r instead of dividing it
    wrong = ((pr.L_r / (pr.L_r + pr.L_mag)) * (s + pr.sigma * pr.R_r / pr.L_r)
             / (s + pr.sigma * pr.R_r / (pr.L_r + pr.L_mag)))
    monkeypatch.setattr(pr, "H_zero_pole_spec", wrong)
    f = next(f for f in audit._magnetizing() if f.id.startswith("[3.5]"))
    assert f.status == "unsettled" and f.basis == "spec" and "does not confirm" in f.evidence
    assert "minus SPEC 8.1.4's corrected form: 0;" not in f.evidence


def test_inertia_status_follows_the_criterion(monkeypatch):
    pytest.importorskip("sympy")
    from mancal.derive import audit

    data = audit._prototype_data()
    data["rotor"]["I_zz"] = 4.91 * 0.02**2 / 2  # a plausible rotor
    monkeypatch.setattr(audit, "_prototype_data", lambda: data)
    f = audit._inertia()
    assert f.status == "holds" and "lies between" in f.evidence and "instead of the printed 2.26e-06" in f.evidence


def test_generated_audit_is_current():
    """Staleness only (the shipped table equals a fresh run); the verdicts are pinned above."""
    pytest.importorskip("sympy")
    from dataclasses import asdict

    from mancal.derive.audit import run_audit

    assert [asdict(f) for f in run_audit()] == list(AUDIT)


def test_cli_audit_json(capsys):
    assert main(["audit", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == len(AUDIT) and all("basis" in f for f in data)
    assert main(["audit", "--status", "differs", "--brief"]) == 0
    out = capsys.readouterr().out
    assert "[3.13]" in out and "[2.6]" not in out
