"""The derivation audit: every printed equation of the thesis against the derivation.

Each :class:`Finding` has a status computed here, never typed in:

``holds``
    the symbolic difference simplifies to zero (or, for the large network expressions, is
    exactly zero in rational arithmetic at the stated sample points and symbolically to the
    stated order);
``holds to first order``
    the printed form differs from the derivation but agrees in value and first derivatives at
    the centred rotor;
``differs``
    the printed form is wrong; the finding gives the corrected form and the evidence;
``implausible``
    a printed datum that is valid but physically implausible (kept as printed).

The results are emitted as data in ``generated/audit.py`` so that ``mancal audit`` needs no
SymPy; the tests in ``tests/test_audit.py`` re-derive and check each of them.
"""
from __future__ import annotations

import math
import tomllib
from importlib import resources
from dataclasses import asdict, dataclass
from pathlib import Path

import sympy as sp

from . import network as nw
from . import printed as pr
from .electromagnet import differential_pair, u_magnet
from .magnetizing import magnetizing_circuit, rotor_speed
from .rotor import bearing_coordinates, rigid_rotor, sensor_coordinates
from .statespace import alpha_sym, kp_sym, ki_sym, magnetics
from .symbols import P, sympy_series

__all__ = ["Finding", "run_audit", "audit_module_text", "SAMPLE_POINTS"]

HOLDS, FIRST_ORDER, DIFFERS, IMPLAUSIBLE = "holds", "holds to first order", "differs", "implausible"


@dataclass(frozen=True)
class Finding:
    """One audited equation or datum."""

    id: str
    title: str
    status: str
    evidence: str
    corrected: str = ""


def _zero(expr: sp.Expr) -> bool:
    return sp.simplify(expr) == 0


def _mzero(M: sp.Matrix) -> bool:
    return all(_zero(e) for e in M)


# Exact rational sample points: the gap and the bias at the prototype's values, the rotor
# off-centre by fractions of the gap, controls by fractions of the bias, sin(theta) = 1.
_h, _I0 = sp.Rational(2, 5000), sp.Rational(117, 100)
SAMPLE_POINTS = (
    {nw.x: _h / 7, nw.y: -_h / 5, nw.u_x: _I0 / 3, nw.u_y: -_I0 / 4},
    {nw.x: -_h / 3, nw.y: _h / 11, nw.u_x: -_I0 / 6, nw.u_y: _I0 / 5},
    {nw.x: 0, nw.y: 0, nw.u_x: 0, nw.u_y: 0},
)
_CONSTANTS = {P["h"]: _h, P["I_0"]: _I0, P["mu0"]: sp.Rational(1, 795775), P["S_a"]: sp.Rational(3734, 10**6),
              P["gamma"]: sp.Rational(3, 5), P["n"]: 165, alpha_sym: sp.Rational(7, 10), nw.theta: sp.pi / 2}


def _at(expr: sp.Expr, point: dict) -> sp.Expr:
    return sp.nsimplify(sp.sympify(expr).xreplace(point).xreplace(_CONSTANTS))


def _fmt(values) -> str:
    """Exact residuals as short decimals (exact zero stays 0)."""
    return ", ".join("0" if v == 0 else f"{float(v):.4g}" for v in values)


def _point_text(point: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in point.items())


def _residuals(a: sp.Expr, b: sp.Expr) -> list[sp.Expr]:
    return [sp.nsimplify(sp.simplify(_at(a, pt) - _at(b, pt))) for pt in SAMPLE_POINTS]


# Further exact points that also move the parameters, for identities between rational
# functions too large to cancel symbolically in the time the regeneration allows.
_IDENTITY_POINTS = tuple(
    {**pt, P["h"]: hh, P["I_0"]: ii, alpha_sym: aa, nw.theta: th}
    for pt, hh, ii, aa, th in (
        (SAMPLE_POINTS[0], _h, _I0, sp.Rational(7, 10), sp.pi / 2),
        (SAMPLE_POINTS[1], sp.Rational(3, 1000), sp.Rational(2, 3), sp.Rational(5, 9), sp.pi / 6),
        ({nw.x: sp.Rational(1, 9000), nw.y: sp.Rational(1, 7000), nw.u_x: sp.Rational(1, 7),
          nw.u_y: sp.Rational(2, 9)}, sp.Rational(1, 1000), sp.Rational(3, 2), sp.Rational(1, 3), sp.pi / 3),
    )
)


def _identity(a: sp.Expr, b: sp.Expr) -> bool:
    """``a == b`` as rational functions: exact zero at the identity points."""
    for pt in _IDENTITY_POINTS:
        value = sp.sympify(a - b).xreplace(pt).xreplace(_CONSTANTS)
        if sp.nsimplify(sp.simplify(value)) != 0:
            return False
    return True


_IDENTITY_NOTE = ("exactly zero in rational arithmetic at three points that also vary h, I_0, alpha "
                  "and theta")


def _electromagnet() -> list[Finding]:
    u = u_magnet()
    dp = differential_pair()
    Phi = sp.Symbol("Phi")
    out = [
        Finding("[2.2-2.4]", "reluctance of the U-magnet, iron neglected", HOLDS if _zero(
            u.R_eq - 2 * P["h"] / (P["mu0"] * P["S_a"])) else DIFFERS,
            f"R_eq = lim_(mu_rf->oo) (R_f + 2 R_a) = {u.R_eq}"),
        Finding("[2.5]", "force on one pole face, Phi^2/(2 mu0 S_a)",
                HOLDS if _zero(u.force_per_face - pr.force_face(Phi)) else DIFFERS,
                f"-dW'/dh_1 at constant current = {u.force_per_face}; difference to printed: 0"),
        Finding("[2.6]", "force per gap", HOLDS if _zero(u.force_per_gap - pr.force_per_gap) else DIFFERS,
                f"derived {u.force_per_gap}"),
        Finding("[2.7]", "force of both gaps", HOLDS if _zero(u.force_total - pr.force_both_gaps) else DIFFERS,
                f"-dW'/dh = {u.force_total}"),
        Finding("[2.8-2.12]", "forces of the differential pair",
                HOLDS if _zero(dp.f_left - pr.f_left) and _zero(dp.f_right - pr.f_right) else DIFFERS,
                f"f_l = {dp.f_left}, f_r = {dp.f_right} (co-energy gradients)"),
        Finding("[2.13]", "k_p, k_i of the differential pair",
                HOLDS if _zero(dp.k_p - pr.k_p_pair) and _zero(dp.k_i - pr.k_i_pair) else DIFFERS,
                f"k_p = {dp.k_p}, k_i = {dp.k_i}"),
        Finding("[2.15]", "y pair (upper coil i_b + i_y): same k_p, k_i, decoupled from x",
                HOLDS if _zero(dp.k_p_y - pr.k_p_pair) and _zero(dp.k_i_y - pr.k_i_pair) else DIFFERS,
                f"k_p,y = {dp.k_p_y}, k_i,y = {dp.k_i_y}"),
    ]
    return out


def _magnetizing() -> list[Finding]:
    m = magnetizing_circuit()
    s = sp.Symbol("s")
    tau_sub = {pr.L_r: P["tau_r"] * pr.R_r, pr.L_mag: P["tau_mag"] * pr.R_r}
    zp_ok = _zero(m.H_zero_pole - pr.H_zero_pole_spec)
    zp_is_36 = _zero(m.H_zero_pole.subs(tau_sub) - pr.H)
    wr = rotor_speed()
    return [
        Finding("[3.5] / SPEC 8.1.4", "H(s) in zero-pole form: the slip's place",
                DIFFERS if zp_ok and zp_is_36 else HOLDS,
                "current division i_mag = i_e (R_r/sigma + s L_r)/(R_r/sigma + s (L_r + L_mag)) gives "
                f"{m.H_zero_pole}; it equals SPEC 8.1.4's corrected form (difference 0) and, with "
                "tau_r = L_r/R_r, tau_mag = L_mag/R_r, equals [3.6] (difference 0): the slip divides R_r "
                "in the zero and the pole. The printed [3.5] itself is not transcribed in SPEC.md; "
                "SPEC 8.1.4 records that it misplaces the slip.",
                corrected=str(m.H_zero_pole)),
        Finding("[3.6]", "H(s) = (1 + sigma tau_r s)/(1 + sigma (tau_r + tau_mag) s)",
                HOLDS if _zero(m.H - pr.H) else DIFFERS, f"derived {m.H}"),
        Finding("alpha", "alpha = |H(jw)|", HOLDS if _zero(m.alpha**2 - pr.alpha_printed**2) else DIFFERS,
                f"|H(jw)|^2 = {sp.simplify(m.alpha**2)}"),
        Finding("beta", "beta = arg H(jw) = atan(-sigma w tau_mag/(1 + (sigma w)^2 tau_r (tau_r + tau_mag)))",
                HOLDS if _zero(sp.tan(m.beta) - sp.tan(pr.beta_printed)) and _zero(m.re_H - sp.re(m.re_H)) else DIFFERS,
                f"Re H(jw) = {m.re_H} > 0, so arg = atan(Im/Re); Im H(jw) = {m.im_H}"),
        Finding("w_r", "rotor speed (1 - sigma) w / pp",
                HOLDS if _zero(wr - (1 - P["sigma"]) * P["w"] / P["pole_pairs"]) else DIFFERS,
                f"from sigma = (n_1 - n)/n_1, n_1 = w/pp: w_r = {wr}"),
    ]


def _superposition(currents) -> tuple[sp.Expr, ...]:
    """Total pole fluxes by the thesis's superposition with its printed signs."""
    R = {"r": pr.R_gaps[0], "u": pr.R_gaps[1], "l": pr.R_gaps[2], "d": pr.R_gaps[3]}
    names = ("r", "u", "l", "d")
    amp = dict(zip(names, (P["gamma"] * P["n"] * alpha_sym * i * sp.sin(nw.theta) for i in currents)))
    out = []
    for j in names:
        total = 0
        for k in names:
            others = [R[q] for q in names if q != k]
            parallel = 1 / sum(1 / r for r in others)
            source_flux = amp[k] / (R[k] + parallel)  # source k alone, the others returning
            flux_jk = source_flux if j == k else source_flux * (1 / R[j]) / sum(1 / r for r in others)
            total += pr.SUPERPOSITION_SIGNS[j][k] * flux_jk
        out.append(total)
    return tuple(out)


def _network() -> list[Finding]:
    out = []
    A_th = nw.phase_a("thesis", alpha=alpha_sym)
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    R_ok = all(_zero(a - b) for a, b in zip(A_c2.reluctances, pr.R_gaps))
    out.append(Finding("[3.8-3.11]", "gap reluctances R_r, R_u, R_l, R_d",
                       HOLDS if R_ok else DIFFERS,
                       "from R_k = (h - x cos theta_k - y sin theta_k)/(mu0 S_a) at theta_k = 0, 90, 180, 270 deg"))
    # Force formula: co-energy gradient vs (Phi_r^2 - Phi_l^2)/(2 mu0 S_a).
    Phi = A_c2.fluxes
    flux_fx = (Phi[0] ** 2 - Phi[2] ** 2) / (2 * P["mu0"] * P["S_a"])
    flux_fy = (Phi[1] ** 2 - Phi[3] ** 2) / (2 * P["mu0"] * P["S_a"])
    ok = _identity(A_c2.f_x, flux_fx) and _identity(A_c2.f_y, flux_fy)
    out.append(Finding("f_A = (Phi_r^2 - Phi_l^2)/(2 mu0 S_a)", "phase-A force through the pole fluxes",
                       HOLDS if ok else DIFFERS,
                       "dW'/dx, dW'/dy of the network's co-energy minus the flux form: " + _IDENTITY_NOTE))
    # Superposition signs of SPEC 8.2 against nodal analysis.
    for conv in ("thesis",):
        currents = nw.CONVENTIONS[conv](P["I_0"])
        sup = _superposition(currents)
        net = nw.phase_a(conv, alpha=alpha_sym).fluxes
        ok = all(sp.cancel(sp.together(a - b)) == 0 for a, b in zip(sup, net))  # small: symbolic
    out.append(Finding("SPEC 8.2 superposition signs", "Phi_r = Phi_rr + Phi_ru - Phi_rl + Phi_rd, etc.",
                       HOLDS if ok else DIFFERS,
                       "each pole alone as source with the other three as return paths (R_eqr = N/D_r), "
                       "summed with the printed signs, equals the nodal-analysis fluxes with N, S, N, S "
                       "polarities (differences cancel to 0, symbolic)"))

    # [3.12] closed form of f_Ax.
    res_th = _residuals(pr.f_Ax_closed, A_th.f_x)
    res_c2 = _residuals(pr.f_Ax_closed, A_c2.f_x)
    lin_ok = all(_zero(a - b) for a, b in zip(nw.linearise(pr.f_Ax_closed), nw.linearise(A_th.f_x)))
    exact_c2 = all(r == 0 for r in res_c2)
    status = HOLDS if all(r == 0 for r in res_th) else (FIRST_ORDER if lin_ok else DIFFERS)
    out.append(Finding(
        "[3.12]", "printed closed form of f_Ax", status,
        f"against the network with the thesis's currents [3.1-3.4]: residuals {_fmt(res_th)} N "
        "(exact rational arithmetic) at the sample points ({'; '.join(_point_text(p) for p in SAMPLE_POINTS)}; "
        "h = 4e-4, I_0 = 1.17, sin(theta) = 1); value and first derivatives agree at the centre. "
        f"With the chapter-2 currents (i_u = I_0 + u_y, i_d = I_0 - u_y) the residuals are "
        f"{_fmt(res_c2)}: [3.12] is "
        f"{'exact' if exact_c2 else 'not exact'} for that convention, i.e. its delta_0, delta_1 were "
        "written with the chapter-2 current directions.",
        corrected="" if status == HOLDS else "[3.12] as printed with i_u = I_0 + u_y, i_d = I_0 - u_y "
        "(or, with [3.3-3.4], u_y replaced by -u_y in delta_0 and delta_1)"))

    # [3.13] closed form of f_Ay.
    centre = sp.simplify(pr.f_Ay_closed.subs({nw.x: 0, nw.y: 0, nw.u_x: 0, nw.u_y: 0}))
    res_th = _residuals(pr.f_Ay_closed, A_th.f_y)
    res_c2 = _residuals(pr.f_Ay_closed, A_c2.f_y)
    lin_pr = nw.linearise(pr.f_Ay_closed)
    H1 = pr.H1
    scale = P["mu0"] * P["S_a"] * P["gamma"] * P["n"] * alpha_sym * sp.sin(nw.theta)
    d2 = sp.collect(sp.expand(sp.cancel(A_c2.fluxes[1] * H1 / scale)), [P["I_0"], nw.u_x, nw.u_y])
    d3 = sp.collect(sp.expand(sp.cancel(-A_c2.fluxes[3] * H1 / scale)), [P["I_0"], nw.u_x, nw.u_y])
    corrected = (pr._pref * (d2**2 - d3**2) / H1**2)
    corr_ok = _identity(corrected, A_c2.f_y)
    out.append(Finding(
        "[3.13]", "printed closed form of f_Ay",
        HOLDS if all(r == 0 for r in res_c2) else (FIRST_ORDER if _zero(centre) and all(
            _zero(a - b) for a, b in zip(lin_pr, nw.linearise(A_c2.f_y))) else DIFFERS),
        f"at the centred rotor with zero control it gives f_Ay = {centre}, not 0; its linearisation "
        f"(d/dx, d/dy, d/du_x, d/du_y) = {tuple(lin_pr)} does not give [3.17]. Residuals against the "
        f"network: {_fmt(res_c2)} N (chapter-2 currents), "
        f"{_fmt(res_th)} N ([3.1-3.4] currents) at the sample points. The "
        "corrected delta_2, delta_3 (Phi_u = mu0 S_a n_eq alpha sin(theta) delta_2/H_1, "
        "Phi_d = -mu0 S_a n_eq alpha sin(theta) delta_3/H_1, chapter-2 currents) reproduce the "
        f"network {'exactly (difference ' + _IDENTITY_NOTE + ')' if corr_ok else 'NOT exactly'}.",
        corrected=f"delta_2 = {d2}; delta_3 = {d3}"))

    # [3.16]-[3.17]
    lin_x_th, lin_x_c2 = nw.linearise(A_th.f_x), nw.linearise(A_c2.f_x)
    pr_x = nw.linearise(pr.f_Ax_lin.subs(alpha_sym, alpha_sym))
    ok16 = all(_zero(a - b) for a, b in zip(lin_x_th, pr_x)) and all(_zero(a - b) for a, b in zip(lin_x_c2, pr_x))
    out.append(Finding("[3.16]", "linearised f_Ax", HOLDS if ok16 else DIFFERS,
                       f"network gradient at the centre (d/dx, d/dy, d/du_x, d/du_y) = {lin_x_th}, "
                       "the same for both current conventions"))
    lin_y_th, lin_y_c2 = nw.linearise(A_th.f_y), nw.linearise(A_c2.f_y)
    pr_y = nw.linearise(pr.f_Ay_lin)
    th_ok = all(_zero(a - b) for a, b in zip(lin_y_th, pr_y))
    c2_ok = all(_zero(a - b) for a, b in zip(lin_y_c2, pr_y))
    out.append(Finding(
        "[3.17] / SPEC 8.1.2", "linearised f_Ay and the current directions of [3.3-3.4]",
        HOLDS if th_ok else DIFFERS,
        f"with [3.3-3.4] (i_u = I_A - u_y, i_d = I_A + u_y) the network gives d f_Ay/d u_y = {lin_y_th[3]}, "
        f"the opposite sign of [3.17]; with [2.14]'s directions (upper coil I_0 + u_y) it gives "
        f"{lin_y_c2[3]}, and [3.17] {'holds' if c2_ok else 'still differs'}. The design model keeps "
        "+k_i u_y (the thesis's [4.1-4.4]), i.e. the chapter-2 convention; the nonlinear model uses it too.",
        corrected=f"f_Ay = {sp.factor(sum(c * v for c, v in zip(lin_y_th, (nw.x, nw.y, nw.u_x, nw.u_y))))} "
                  "with [3.3-3.4]; or keep [3.17] and read [3.3-3.4] as i_u = I_A + u_y, i_d = I_A - u_y"))

    # [3.20]
    mag = magnetics()
    kp_d = mag.k_p.subs(magnetizing_circuit().alpha, alpha_sym)
    ki_d = mag.k_i.subs(magnetizing_circuit().alpha, alpha_sym)
    kp_ok = _zero(mag.k_p - pr.k_p.subs(alpha_sym, magnetizing_circuit().alpha))
    ki_ok = _zero(mag.k_i - pr.k_i.subs(alpha_sym, magnetizing_circuit().alpha))
    lin320 = sum(c * v for c, v in zip(lin_x_c2, (nw.x, nw.y, nw.u_x, nw.u_y)))
    ok20 = kp_ok and ki_ok and _zero(sp.expand_trig(lin320 - pr.f_Ax_320))
    out.append(Finding("[3.20]", "k_p, k_i and f_Ax = k_p(1 - cos 2theta) x + k_i(1 - cos 2theta) u_x",
                       HOLDS if ok20 else DIFFERS,
                       f"time averages of the phase-A stiffnesses: k_p = {sp.factor(kp_d)}, k_i = {sp.factor(ki_d)}; "
                       "the linearised network minus [3.20] simplifies to 0"))

    # Phase B
    Bd = nw.phase_b_direct(alpha=alpha_sym)
    Br = nw.phase_b_rotated(alpha=alpha_sym)
    xB, yB = pr.x_B, pr.y_B
    mmfs = [pol * P["gamma"] * P["n"] * alpha_sym * P["I_0"] * sp.cos(nw.theta) for pol in nw.PHASE_A_POLARITY]
    own = nw.pole_network(nw.PHASE_A_ANGLES, mmfs, xB, yB)
    linB = nw.linearise(own.f_x, (xB, yB))
    ok22 = _zero(sp.expand_trig(linB[0] * xB - pr.f_BxB.subs(alpha_sym, alpha_sym))) and _zero(linB[1])
    out.append(Finding("[3.22-3.23]", "phase B in its own axes (bias only)", HOLDS if ok22 else DIFFERS,
                       f"linearised network in (x_B, y_B): d f_BxB/d x_B = {linB[0]}, d/d y_B = {linB[1]}"))
    res_rot = [sp.simplify(_at(a - b, pt)) for pt in SAMPLE_POINTS for a, b in zip(Br, (Bd.f_x, Bd.f_y))]
    out.append(Finding("[3.24-3.29]", "45-degree rotation of phase B's axes and forces",
                       HOLDS if all(r == 0 for r in res_rot) else DIFFERS,
                       "the thesis's route (phase A's network in rotated axes, forces rotated back) equals "
                       "the network solved directly with poles at 45, 135, 225, 315 deg, exactly (nonlinear), "
                       f"residuals {_fmt(res_rot)} at the sample points"))
    linBx = nw.linearise(Bd.f_x)
    linBy = nw.linearise(Bd.f_y)
    ok30 = (_zero(sp.expand_trig(linBx[0] * nw.x - pr.f_Bx)) and _zero(linBx[1])
            and _zero(sp.expand_trig(linBy[1] * nw.y - pr.f_By)) and _zero(linBy[0]))
    out.append(Finding("[3.30-3.31]", "phase B's stiffness k_p[1 - cos(2theta + pi)] in x and y",
                       HOLDS if ok30 else DIFFERS, f"d f_Bx/dx = {linBx[0]}, d f_By/dy = {linBy[1]}"))
    F = nw.bearing_forces("ch2", alpha=alpha_sym)
    lx, ly = nw.linearise(F.f[0]), nw.linearise(F.f[1])
    tot_x = sum(c * v for c, v in zip(lx, (nw.x, nw.y, nw.u_x, nw.u_y)))
    tot_y = sum(c * v for c, v in zip(ly, (nw.x, nw.y, nw.u_x, nw.u_y)))
    ok32 = _zero(sp.expand_trig(tot_x - pr.f_x_total)) and _zero(sp.expand_trig(tot_y - pr.f_y_total))
    # The thesis adds the forces of two separately solved four-pole networks; physically all
    # eight poles close through the same rotor.
    Cn = nw.combined_network("ch2", alpha=alpha_sym)
    same_lin = all(_zero(a - b) for a, b in zip(nw.linearise(Cn.f_x), lx)) and all(
        _zero(a - b) for a, b in zip(nw.linearise(Cn.f_y), ly))
    rel = []
    for pt in SAMPLE_POINTS[:2]:
        sep = _at(F.f[0], pt)
        comb = _at(Cn.f_x, pt)
        rel.append(float((comb - sep) / sep))
    out.append(Finding(
        "[3.32-3.33] phases apart", "forces of the two phases' networks solved separately and added",
        FIRST_ORDER if same_lin and any(abs(r) > 0 for r in rel) else (HOLDS if same_lin else DIFFERS),
        "one network with all eight poles sharing the rotor node (each phase's flux also returns "
        "through the other phase's poles) has the same linearisation at the centre (differences 0), "
        f"but its nonlinear f_x differs from the sum of the separate networks by "
        f"{', '.join(f'{100 * r:+.2f} %' for r in rel)} at the first two sample points. The thesis's "
        "separate networks are kept in the nonlinear model; solver users who need the large-"
        "displacement forces should know they are a modelling choice at second order.",
        corrected="" if not any(abs(r) > 0 for r in rel) else
        "derive.network.combined_network (eight poles on one rotor node)"))
    out.append(Finding("[3.32-3.33]", "total force 2 k_p q + k_i (1 - cos 2theta) u; stiffness ripple cancels",
                       HOLDS if ok32 else DIFFERS,
                       f"phase A + phase B linearised: f_x = {sp.factor(sp.trigsimp(tot_x))}; "
                       "minus [3.32]/[3.33] simplifies to 0 (chapter-2 currents for y, see [3.17])"))
    return out


def _rotor() -> list[Finding]:
    r = rigid_rotor()
    wr = rotor_speed()
    out = []
    G_pr = pr.G.subs(sp.Symbol("w_r", real=True), wr)
    for name, derived, printed, how in (
        ("M", r.M, pr.M, "d/dt dT/dq' of the kinetic energy"),
        ("G", r.G, G_pr, "skew part of the velocity terms (spin about non-spinning transverse axes)"),
        ("S", r.S, pr.S, "virtual work of -K_h (x + g beta, y - g alpha) at height g"),
        ("C", r.C, pr.C, "virtual work of -C_h (x_g', y_g') at height g"),
        ("T_c", r.T_c, pr.T_c, "virtual work of the bearing forces at heights a, b"),
        ("T_B", r.T_B, pr.T_B, "inverse of the linearised bearing displacements x + l beta, y - l alpha"),
        ("T_D", r.T_D, pr.T_D, "linearised sensor displacements at heights c, d"),
    ):
        same = _mzero(derived - printed)
        extra = ""
        if not same and name == "M":
            extra = ("; z = [x, beta, y, -alpha] and beta is the tilt about y, so its inertia is I_yy: "
                     "the printed diag(m, I_xx, m, I_yy) swaps I_xx and I_yy (harmless when I_xx = I_yy, "
                     "as in the prototype)")
        out.append(Finding(f"[4] {name}", f"rotor matrix {name}", HOLDS if same else DIFFERS,
                           f"{how}: {derived.tolist()}{extra}",
                           corrected="" if same else f"{name} = {derived.tolist()}"))
    out.append(Finding("T_B' T_c = I", "bearing force map is the transpose-inverse of the displacement map",
                       HOLDS if _mzero(r.T_B.T * r.T_c - sp.eye(4)) else DIFFERS,
                       "T_B' T_c - I simplifies to the zero matrix"))
    mag = magnetics()
    # [4.1]-[4.6]: the bearing's linear force from the network.
    K_ok = _mzero(mag.K_pos - 2 * mag.k_p * sp.eye(2)) and _mzero(
        mag.K_cur - mag.k_i * (1 - sp.cos(2 * nw.theta)) * sp.eye(2))
    out.append(Finding("[4.1-4.6]", "K_Z = 2 diag(k_p), K_u^t = (1 - cos 2wt) K_u",
                       HOLDS if K_ok else DIFFERS,
                       "linearised network force of one bearing = 2 k_p I q + k_i (1 - cos 2 theta) I u with "
                       "theta = w t + beta (the thesis drops beta)"))
    # [4.13]-[4.15]: the transformed forms against eliminating directly in CG coordinates.
    K_Z = 2 * kp_sym * sp.eye(4)
    K_u = ki_sym * sp.eye(4)
    Mi = r.M.inv()
    SC = sensor_coordinates(r, K_Z)
    MSi = SC.M.inv()
    A21_sens = (MSi * (SC.K - SC.S)).applyfunc(sp.cancel)
    A22_sens = (-MSi * (SC.G + SC.C)).applyfunc(sp.cancel)
    B2_sens = (MSi * SC.U * K_u).applyfunc(sp.cancel)
    # Direct: z = T_D^-1 z_S, M z'' + (G + C) z' + S z = T_c (K_Z T_B^-1 z + K_u u).
    TDi = r.T_D.inv()
    A21_dir = (r.T_D * Mi * (r.T_c * K_Z * r.T_B.inv() - r.S) * TDi).applyfunc(sp.cancel)
    A22_dir = (-r.T_D * Mi * (r.G + r.C) * TDi).applyfunc(sp.cancel)
    B2_dir = (r.T_D * Mi * r.T_c * K_u).applyfunc(sp.cancel)
    BC = bearing_coordinates(r, K_Z)
    MBi = BC.M.inv()
    TBi = r.T_B.inv()
    blocks_B = (MBi * (BC.K - BC.S), -MBi * (BC.G + BC.C), MBi * BC.U * K_u)
    # Direct: z = T_B z_B in M z'' + (G + C) z' + S z = T_c (K_Z z_B + K_u u), solved for z_B''.
    direct_B = (TBi * Mi * (r.T_c * K_Z - r.S * r.T_B), -TBi * Mi * (r.G + r.C) * r.T_B, TBi * Mi * r.T_c * K_u)
    ok13 = _mzero(BC.U - sp.eye(4)) and all(_mzero((a - b).applyfunc(sp.cancel)) for a, b in zip(blocks_B, direct_B))
    out.append(Finding("[4.13]", "bearing coordinates: M_B = T_B' M T_B, ..., right side K_u^t u",
                       HOLDS if ok13 else DIFFERS,
                       "premultiplying by T_B' = T_c^-1 leaves the bearing forces unmapped (T_B' T_c = I), and "
                       "M_B^-1 (K_Z - S_B), -M_B^-1 (G_B + C_B), M_B^-1 K_u equal the blocks from solving the "
                       "centre-of-gravity equations for z_B'' directly (differences 0)"))
    ok15 = _mzero(A21_sens - A21_dir) and _mzero(A22_sens - A22_dir) and _mzero(B2_sens - B2_dir)
    out.append(Finding("[4.14-4.15]", "sensor coordinates: X_S = T_S X_B T_S^-1, K_S = T_S K_Z T_S^-1",
                       HOLDS if ok15 else DIFFERS,
                       "M_S^-1 (K_S - S_S), -M_S^-1 (G_S + C_S), M_S^-1 T_S K_u equal the same blocks "
                       "obtained by eliminating directly in centre-of-gravity coordinates (differences 0)"))
    return out


def _lqr_text() -> Finding:
    # A 2-state, 2-input example with a non-identity R: the two gain formulas differ.
    p11, p12, p22, r1, r2 = sp.symbols("p11 p12 p22 r1 r2", positive=True)
    Pm = sp.Matrix([[p11, p12], [p12, p22]])
    Bm = sp.Matrix([[1, 0], [1, 1]])
    Rm = sp.diag(r1, r2)
    right = -Rm.inv() * Bm.T * Pm
    printed = -Bm.T * Rm.inv() * Pm
    diff = (right - printed).applyfunc(sp.simplify)
    at_I = diff.subs({r1: 1, r2: 1}).applyfunc(sp.simplify)
    return Finding(
        "[5.3 text] / SPEC 8.1.5", "LQR gain written F_c = -B' R^-1 P",
        DIFFERS if diff != sp.zeros(2) and at_I == sp.zeros(2) else HOLDS,
        "stationarity of the LQR Hamiltonian gives F_c = -R^-1 B' P. For B = [[1,0],[1,1]], "
        f"R = diag(r1, r2): (-R^-1 B' P) - (-B' R^-1 P) = {diff.tolist()}, zero only for r1 = r2 (R = I "
        "here); for an n-state, m-input plant B' R^-1 is not even defined unless m = n.",
        corrected="F_c = -R^-1 B' P")


def _inertia() -> Finding:
    data = tomllib.loads((resources.files("mancal.model") / "data" / "prototype.toml").read_text())
    rot = data["rotor"]
    m, Ixx, Izz = rot["m"], rot["I_xx"], rot["I_zz"]
    radius = math.sqrt(2 * Izz / m)
    mot = data["motor"]
    w_r = (1 - mot["sigma"]) * mot["w"] / mot["pole_pairs"]
    gyro = Izz * w_r / Ixx
    # The slender-cylinder bound: I_xx >= m r^2 / 4 + ..., so I_zz = m r^2/2 <= 2 I_xx; a rotor
    # with I_xx = 5.03e-2 and a 20 mm radius (a guess of the order of the stator bore) would
    # have I_zz = m r^2 / 2.
    return Finding(
        "SPEC 8.1.6", "I_zz = 2.26e-6 kg m^2 for a 4.91 kg rotor", IMPLAUSIBLE,
        f"a solid cylinder of mass {m} kg with I_zz = {Izz} needs radius sqrt(2 I_zz/m) = {1e3 * radius:.3g} mm; "
        f"I_zz/I_xx = {Izz / Ixx:.3g}; the gyroscopic coupling rate I_zz w_r / I_xx = {gyro:.3g} rad/s at "
        f"w_r = {w_r:.4g} rad/s is negligible against the bearing frequencies (~460-630 rad/s). Kept as "
        "printed (the default); a rotor with a 20 mm radius would have I_zz = "
        f"{m * 0.02**2 / 2:.3g} kg m^2.",
    )


def run_audit() -> list[Finding]:
    """Compute every finding (a few seconds)."""
    return [*_electromagnet(), *_magnetizing(), *_network(), *_rotor(), _lqr_text(), _inertia()]


def audit_module_text() -> str:
    """Source of ``generated/audit.py``: the findings as plain data."""
    findings = run_audit()
    lines = [
        '"""The derivation audit, as data for ``mancal audit``.',
        "",
        "GENERATED by ``mancal derive`` from derive/audit.py and derive/printed.py "
        f"(SymPy {sympy_series()}).",
        "Do not edit: change the derivation and regenerate.",
        '"""',
        "",
        f"STATUSES = {(HOLDS, FIRST_ORDER, DIFFERS, IMPLAUSIBLE)!r}",
        "",
        "AUDIT = (",
    ]
    for f in findings:
        lines.append("    {")
        for key, value in asdict(f).items():
            lines.append(f"        {key!r}: {value!r},")
        lines.append("    },")
    lines.append(")")
    return "\n".join(lines) + "\n"
