"""The derivation audit: every printed equation of the thesis against the derivation.

Each :class:`Finding` has a status computed here, never typed in, and evidence built from what
the check returned (the simplified difference, the residuals, the verdict's numbers), whatever
it is:

``holds``
    the symbolic difference simplifies to zero (or, for the large network expressions, is
    exactly zero in rational arithmetic at the stated sample points; the evidence says which);
    for a datum, it passes the stated plausibility criterion;
``holds to first order``
    the printed form differs from the derivation but agrees in value and first derivatives at
    the centred rotor (the evidence gives the residuals away from the centre and the
    differences of the gradients);
``differs``
    the printed form is wrong; the finding gives the corrected form and the evidence;
``implausible``
    a printed datum that is valid but fails the physical criterion of
    :func:`mancal.model.plausibility.check_spin_inertia` (the loader's; kept as printed);
``unsettled``
    the finding rests on SPEC.md's word and the computation does not confirm SPEC's account.

Each finding also has a ``basis``:

``computed``
    the status follows from the comparison made here, the printed side being SPEC.md's
    transcription of the thesis (in :mod:`mancal.derive.printed`);
``spec``
    the status repeats a statement of SPEC.md about a printed equation that SPEC.md does not
    transcribe, so it cannot be compared; the evidence gives what was computed in support.

The results are emitted as data in ``generated/audit.py`` so that ``mancal audit`` needs no
SymPy; ``tests/test_audit.py`` pins every verdict against independent numeric evaluations.
"""
from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass
from importlib import resources

import numpy as np
import sympy as sp
from sympy.polys.fields import sfield
from sympy.polys.matrices import DomainMatrix

from mancal.model.plausibility import check_spin_inertia

from . import network as nw
from . import printed as pr
from .electromagnet import differential_pair, u_magnet
from .exact import exactly_zero
from .magnetizing import magnetizing_circuit, rotor_speed
from .rotor import bearing_coordinates
from .statespace import alpha_sym, ki_sym, kp_sym, magnetics, state_space
from .symbols import P, PARAMETERS, sympy_series

__all__ = ["Finding", "run_audit", "audit_module_text", "SAMPLE_POINTS", "STATUSES", "BASES"]

HOLDS, FIRST_ORDER, DIFFERS, IMPLAUSIBLE, UNSETTLED = (
    "holds", "holds to first order", "differs", "implausible", "unsettled")
STATUSES = (HOLDS, FIRST_ORDER, DIFFERS, IMPLAUSIBLE, UNSETTLED)
COMPUTED, SPEC = "computed", "spec"
BASES = (COMPUTED, SPEC)


@dataclass(frozen=True)
class Finding:
    """One audited equation or datum.

    Attributes
    ----------
    id : str
        The thesis's equation number or SPEC's item.
    title : str
        What is audited.
    status : str
        One of :data:`STATUSES`, computed.
    evidence : str
        What the check computed (differences, residuals, numbers).
    corrected : str
        The corrected form where the printed one differs.
    basis : str
        One of :data:`BASES`: whether the status is computed or SPEC.md's word.
    """

    id: str
    title: str
    status: str
    evidence: str
    corrected: str = ""
    basis: str = COMPUTED


def _equal(a, b) -> bool:
    """``a == b`` as rational functions (as :func:`~mancal.derive.exact.exactly_zero` of ``a - b``; each side is
    brought over one denominator separately, which is cheaper for two large fractions)."""
    _, (ea, eb) = sfield([sp.together(a), sp.together(b)])
    return ea == eb


def _simplified(expr) -> sp.Expr:
    """``0`` when :func:`~mancal.derive.exact.exactly_zero`, else ``sp.simplify(expr)`` (the evidence's form).

    The exact field test is far cheaper than ``simplify`` (whose ``factor`` dominated the
    regeneration's profile) and most differences the audit forms are zero.
    """
    return sp.Integer(0) if exactly_zero(expr) else sp.simplify(expr)


def _d(a, b) -> sp.Expr:
    """``a - b`` simplified: what the evidence prints and the status tests against 0."""
    return _simplified(a - b)


def _dm(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    return (A - B).applyfunc(_simplified)


def _show(value) -> str:
    """Text of a check's result: a matrix as its rows (``zeros(r, c)`` when all zero)."""
    if isinstance(value, sp.MatrixBase):
        return f"zeros({value.rows}, {value.cols})" if value.is_zero_matrix else str(value.tolist())
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(_show(v) for v in value) + ")"
    return str(value)


def _all_zero(values) -> bool:
    return all(v == 0 for v in values)


# Exact rational sample points: the gap and the bias at the prototype's values, the rotor
# off-centre by fractions of the gap, controls by fractions of the bias, sin(theta) = 1.
_h, _I0 = sp.Rational(2, 5000), sp.Rational(117, 100)
SAMPLE_POINTS = (
    {nw.x: _h / 7, nw.y: -_h / 5, nw.u_x: _I0 / 3, nw.u_y: -_I0 / 4},
    {nw.x: -_h / 3, nw.y: _h / 11, nw.u_x: -_I0 / 6, nw.u_y: _I0 / 5},
    {nw.x: 0, nw.y: 0, nw.u_x: 0, nw.u_y: 0},
)
_CENTRE = 2  # index of the centred point in SAMPLE_POINTS
_CONSTANTS = {P["h"]: _h, P["I_0"]: _I0, P["mu0"]: sp.Rational(1, 795775), P["S_a"]: sp.Rational(3734, 10**6),
              P["gamma"]: sp.Rational(3, 5), P["n"]: 165, alpha_sym: sp.Rational(7, 10), nw.theta: sp.pi / 2}
_POINTS_TEXT = "; ".join(", ".join(f"{k} = {v}" for k, v in pt.items()) for pt in SAMPLE_POINTS)


def _at(expr: sp.Expr, point: dict) -> sp.Expr:
    return sp.nsimplify(sp.sympify(expr).xreplace(point).xreplace(_CONSTANTS))


def _fmt(values) -> str:
    """Exact residuals as short decimals (exact zero stays 0)."""
    return ", ".join("0" if v == 0 else f"{float(v):.4g}" for v in values)


def _residuals(a: sp.Expr, b: sp.Expr) -> list[sp.Expr]:
    return [sp.nsimplify(_simplified(_at(a, pt) - _at(b, pt))) for pt in SAMPLE_POINTS]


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
_IDENTITY_TEXT = "in exact rational arithmetic at three points that also vary h, I_0, alpha and theta"


def _identity_residuals(a: sp.Expr, b: sp.Expr) -> list[sp.Expr]:
    """``a - b`` at the identity points, exactly (all zero: ``a == b`` there)."""
    return [sp.nsimplify(_simplified(sp.sympify(a - b).xreplace(pt).xreplace(_CONSTANTS)))
            for pt in _IDENTITY_POINTS]


def _electromagnet() -> list[Finding]:
    u = u_magnet()
    dp = differential_pair()
    Phi = sp.Symbol("Phi")
    d_R = _d(u.R_eq, 2 * P["h"] / (P["mu0"] * P["S_a"]))
    d_face = _d(u.force_per_face, pr.force_face(Phi))
    d_gap = _d(u.force_per_gap, pr.force_per_gap)
    d_both = _d(u.force_total, pr.force_both_gaps)
    d_l, d_r = _d(dp.f_left, pr.f_left), _d(dp.f_right, pr.f_right)
    d_kp, d_ki = _d(dp.k_p, pr.k_p_pair), _d(dp.k_i, pr.k_i_pair)
    d_kpy, d_kiy = _d(dp.k_p_y, pr.k_p_pair), _d(dp.k_i_y, pr.k_i_pair)
    # Decoupling: the x pair's force has no y or i_y in it, and the y pair's none of x, i_x.
    cross = sorted(str(s) for s in dp.f_x.free_symbols | dp.f_y.free_symbols
                   if (s in dp.f_x.free_symbols and s.name in ("y", "i_y"))
                   or (s in dp.f_y.free_symbols and s.name in ("x", "i_x")))
    status = lambda *ds: HOLDS if _all_zero(ds) else DIFFERS  # noqa: E731
    return [
        Finding("[2.2-2.4]", "reluctance of the U-magnet, iron neglected", status(d_R),
                f"R_eq = lim_(mu_rf->oo) (R_f + 2 R_a) = {u.R_eq}; minus the printed 2 h/(mu0 S_a): {d_R}"),
        Finding("[2.5]", "force on one pole face, Phi^2/(2 mu0 S_a)", status(d_face),
                f"-dW'/dh_1 at constant current = {u.force_per_face}; minus the printed: {d_face}"),
        Finding("[2.6]", "force per gap", status(d_gap), f"derived {u.force_per_gap}; minus the printed: {d_gap}"),
        Finding("[2.7]", "force of both gaps", status(d_both),
                f"-dW'/dh = {u.force_total}; minus the printed: {d_both}"),
        Finding("[2.8-2.12]", "forces of the differential pair", status(d_l, d_r),
                f"f_l = {dp.f_left}, f_r = {dp.f_right} (co-energy gradients); minus the printed: "
                f"{d_l}, {d_r}"),
        Finding("[2.13]", "k_p, k_i of the differential pair", status(d_kp, d_ki),
                f"k_p = {dp.k_p}, k_i = {dp.k_i}; minus the printed: {d_kp}, {d_ki}"),
        Finding("[2.15]", "y pair (upper coil i_b + i_y): same k_p, k_i, decoupled from x",
                HOLDS if _all_zero((d_kpy, d_kiy)) and not cross else DIFFERS,
                f"k_p,y = {dp.k_p_y}, k_i,y = {dp.k_i_y}; minus [2.13]'s: {d_kpy}, {d_kiy}; variables of "
                f"the other axis in each pair's force: {', '.join(cross) if cross else 'none'}"),
    ]


def _magnetizing() -> list[Finding]:
    m = magnetizing_circuit()
    s = sp.Symbol("s")
    sigma = P["sigma"]
    tau_sub = {pr.L_r: P["tau_r"] * pr.R_r, pr.L_mag: P["tau_mag"] * pr.R_r}
    d_spec = _d(m.H_zero_pole, pr.H_zero_pole_spec)
    d_36 = _d(m.H_zero_pole.subs(tau_sub), pr.H)
    num, den = sp.fraction(sp.together(m.H_zero_pole))
    zeros, poles = sp.solve(num, s), sp.solve(den, s)
    # "The slip divides R_r": each root times sigma is free of sigma, and proportional to R_r.
    slip_divides = all(sp.simplify(r * sigma).free_symbols.isdisjoint({sigma})
                       and sp.simplify(r * sigma / pr.R_r).free_symbols.isdisjoint({pr.R_r})
                       for r in zeros + poles)
    confirmed = d_spec == 0
    zp_text = (
        f"current division i_mag = i_e (R_r/sigma + s L_r)/(R_r/sigma + s (L_r + L_mag)) gives "
        f"{m.H_zero_pole}, zero at s = {_show(zeros)}, pole at s = {_show(poles)}"
        f"{' (sigma divides R_r in both)' if slip_divides else ''}; minus SPEC 8.1.4's corrected form: "
        f"{d_spec}; with tau_r = L_r/R_r, tau_mag = L_mag/R_r, minus [3.6]: {d_36}. The printed [3.5] "
        "is not transcribed in SPEC.md and is not compared here: the status is SPEC 8.1.4's word that "
        "[3.5] misplaces the slip, ")
    zp_text += ("which the computed zero-pole form supports (it is SPEC's corrected form)." if confirmed else
                "which the computation does not confirm (the circuit does not give SPEC's corrected form).")

    d_H = _d(m.H, pr.H)
    d_a2 = _d(m.alpha**2, pr.alpha_printed**2)
    # beta = arg H(jw) is atan(Im/Re) only where Re H(jw) > 0; the printed beta is such an atan.
    d_tan = _d(sp.tan(pr.beta_printed), m.im_H / m.re_H)
    re_pos = bool(m.re_H.is_positive)
    wr = rotor_speed()
    d_wr = _d(wr, (1 - sigma) * P["w"] / P["pole_pairs"])
    return [
        Finding("[3.5] / SPEC 8.1.4", "H(s) in zero-pole form: the slip's place",
                DIFFERS if confirmed else UNSETTLED, zp_text,
                corrected=str(m.H_zero_pole) if confirmed else "", basis=SPEC),
        Finding("[3.6]", "H(s) = (1 + sigma tau_r s)/(1 + sigma (tau_r + tau_mag) s)",
                HOLDS if d_H == 0 else DIFFERS, f"derived {m.H}; minus the printed: {d_H}"),
        Finding("alpha", "alpha = |H(jw)|", HOLDS if d_a2 == 0 else DIFFERS,
                f"|H(jw)|^2 = {sp.simplify(m.alpha**2)}; minus the printed alpha^2: {d_a2} (both "
                "alphas are square roots, so equal squares mean equal values)"),
        Finding("beta", "beta = arg H(jw) = atan(-sigma w tau_mag/(1 + (sigma w)^2 tau_r (tau_r + tau_mag)))",
                HOLDS if d_tan == 0 and re_pos else DIFFERS,
                f"Re H(jw) = {m.re_H}, positive: {re_pos}, so arg H(jw) = atan(Im/Re) with Im H(jw) = "
                f"{m.im_H}; tan(printed beta) minus Im/Re: {d_tan}"),
        Finding("w_r", "rotor speed (1 - sigma) w / pp", HOLDS if d_wr == 0 else DIFFERS,
                f"from sigma = (n_1 - n)/n_1, n_1 = w/pp: w_r = {wr}; minus the printed: {d_wr}"),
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


def _combined_network(convention: str) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """Permeances and MMFs of :func:`mancal.derive.network.combined_network`'s eight poles.

    The same poles and sources (phase A at 0, 90, 180, 270 deg, phase B at 45, 135, 225, 315
    deg, one rotor node), kept as pieces: the audit needs its force only at the centre and at
    the sample points, where the pieces are small (``tests/test_audit.py`` checks these
    against an independent evaluation of the combined network).
    """
    amp = P["gamma"] * P["n"] * alpha_sym
    currents = nw.CONVENTIONS[convention](P["I_0"])
    mmf = [pol * amp * i * sp.sin(nw.theta) for pol, i in zip(nw.PHASE_A_POLARITY, currents)]
    mmf += [pol * amp * P["I_0"] * sp.cos(nw.theta) for pol in nw.PHASE_A_POLARITY]
    angles = list(nw.PHASE_A_ANGLES) + [sp.pi / 4 + k * sp.pi / 2 for k in range(4)]
    perm = [P["mu0"] * P["S_a"] / (P["h"] - nw.x * sp.cos(a) - nw.y * sp.sin(a)) for a in angles]
    return perm, mmf


def _network_force(perm, mmf, vars_at: dict) -> tuple[sp.Expr, sp.Expr]:
    """``(f_x, f_y)`` of a one-rotor-node network with the variables in ``vars_at`` replaced.

    By virtual work, ``f_q = 1/2 sum_k dP_k/dq (F_k - V)^2``: the co-energy
    ``1/2 sum P_k (F_k - V)^2`` is stationary in the rotor potential ``V`` (its derivative in
    ``V`` is the nodal equation), so only the explicit dependence on ``q`` remains. Exact, and
    it never forms the full rational function of the network.
    """
    Pv = [p.xreplace(vars_at) for p in perm]
    Fv = [f.xreplace(vars_at) for f in mmf]
    V = sum(p * f for p, f in zip(Pv, Fv)) / sum(Pv)
    return tuple(sum(sp.diff(p, q).xreplace(vars_at) * (f - V) ** 2 for p, f in zip(perm, Fv)) / 2
                 for q in (nw.x, nw.y))


def _network_gradient(perm, mmf) -> tuple[tuple[sp.Expr, ...], tuple[sp.Expr, ...]]:
    """Gradients of ``f_x`` and ``f_y`` in ``(x, y, u_x, u_y)`` at the centre, in the form of
    :func:`mancal.derive.network.linearise` (each partial derivative from the force restricted
    to its variable's axis, cancelled and factored)."""
    variables = (nw.x, nw.y, nw.u_x, nw.u_y)
    grads: tuple[list[sp.Expr], list[sp.Expr]] = ([], [])
    for v in variables:
        on_axis = _network_force(perm, mmf, {w: 0 for w in variables if w is not v})
        for g, f in zip(grads, on_axis):
            g.append(sp.factor(sp.cancel(sp.diff(f, v).subs(v, 0))))
    return tuple(grads[0]), tuple(grads[1])


def _lin_diffs(a: tuple, b: tuple) -> tuple[sp.Expr, ...]:
    return tuple(_d(p, q) for p, q in zip(a, b))


def _phase_a_network() -> list[Finding]:
    """Phase A's gap reluctances [3.8-3.11], its force through the pole fluxes, and SPEC 8.2's
    superposition signs against nodal analysis."""
    out = []
    A_th = nw.phase_a("thesis", alpha=alpha_sym)
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    d_R = tuple(_d(a, b) for a, b in zip(A_c2.reluctances, pr.R_gaps))
    out.append(Finding("[3.8-3.11]", "gap reluctances R_r, R_u, R_l, R_d", HOLDS if _all_zero(d_R) else DIFFERS,
                       "from R_k = (h - x cos theta_k - y sin theta_k)/(mu0 S_a) at theta_k = 0, 90, 180, "
                       f"270 deg; minus the printed R_r, R_u, R_l, R_d: {_show(d_R)}"))
    # Force formula: co-energy gradient vs (Phi_r^2 - Phi_l^2)/(2 mu0 S_a).
    Phi = A_c2.fluxes
    flux_fx = (Phi[0] ** 2 - Phi[2] ** 2) / (2 * P["mu0"] * P["S_a"])
    flux_fy = (Phi[1] ** 2 - Phi[3] ** 2) / (2 * P["mu0"] * P["S_a"])
    res_fx, res_fy = _identity_residuals(A_c2.f_x, flux_fx), _identity_residuals(A_c2.f_y, flux_fy)
    out.append(Finding("f_A = (Phi_r^2 - Phi_l^2)/(2 mu0 S_a)", "phase-A force through the pole fluxes",
                       HOLDS if _all_zero(res_fx + res_fy) else DIFFERS,
                       "dW'/dx, dW'/dy of the network's co-energy minus the flux forms, "
                       f"{_IDENTITY_TEXT}: x {_fmt(res_fx)}; y {_fmt(res_fy)} N"))
    # Superposition signs of SPEC 8.2 against nodal analysis (small: symbolic).
    sup = _superposition(nw.CONVENTIONS["thesis"](P["I_0"]))
    d_sup = tuple(sp.Integer(0) if _equal(a, b) else sp.cancel(sp.together(a - b))
                  for a, b in zip(sup, A_th.fluxes))
    out.append(Finding("SPEC 8.2 superposition signs", "Phi_r = Phi_rr + Phi_ru - Phi_rl + Phi_rd, etc.",
                       HOLDS if _all_zero(d_sup) else DIFFERS,
                       "each pole alone as source with the other three as return paths (R_eqr = N/D_r), "
                       "summed with the printed signs, minus the nodal-analysis fluxes with N, S, N, S "
                       f"polarities ([3.1-3.4] currents; cancelled symbolically): {_show(d_sup)}"))

    return out

def _closed_form_fx() -> list[Finding]:
    """[3.12], the printed closed form of f_Ax, against the thesis's own currents [3.1-3.4] and
    the chapter-2 currents."""
    out = []
    A_th = nw.phase_a("thesis", alpha=alpha_sym)
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    res_th = _residuals(pr.f_Ax_closed, A_th.f_x)
    res_c2 = _residuals(pr.f_Ax_closed, A_c2.f_x)
    dlin = _lin_diffs(nw.linearise(pr.f_Ax_closed), nw.linearise(A_th.f_x))
    exact_th, exact_c2 = _all_zero(res_th), _all_zero(res_c2)
    first = res_th[_CENTRE] == 0 and _all_zero(dlin)
    status = HOLDS if exact_th else (FIRST_ORDER if first else DIFFERS)
    out.append(Finding(
        "[3.12]", "printed closed form of f_Ax", status,
        f"against the network with the thesis's currents [3.1-3.4]: residuals {_fmt(res_th)} N "
        f"(exact rational arithmetic) at the sample points ({_POINTS_TEXT}; sin(theta) = 1); gradient "
        f"(d/dx, d/dy, d/du_x, d/du_y) at the centre minus the network's: {_show(dlin)}. With the "
        f"chapter-2 currents (i_u = I_0 + u_y, i_d = I_0 - u_y) the residuals are {_fmt(res_c2)}: "
        f"[3.12] is {'exact' if exact_c2 else 'not exact'} for that convention"
        + (", i.e. its delta_0, delta_1 were written with the chapter-2 current directions."
           if exact_c2 and not exact_th else "."),
        corrected="" if status == HOLDS or not exact_c2 else
        "[3.12] as printed with i_u = I_0 + u_y, i_d = I_0 - u_y (or, with [3.3-3.4], u_y replaced by "
        "-u_y in delta_0 and delta_1)"))

    return out

def _closed_form_fy() -> list[Finding]:
    """[3.13], the printed closed form of f_Ay, by the same rule as [3.12], and the corrected
    delta_2, delta_3."""
    out = []
    A_th = nw.phase_a("thesis", alpha=alpha_sym)
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    centre = sp.simplify(pr.f_Ay_closed.subs({nw.x: 0, nw.y: 0, nw.u_x: 0, nw.u_y: 0}))
    res_th = _residuals(pr.f_Ay_closed, A_th.f_y)
    res_c2 = _residuals(pr.f_Ay_closed, A_c2.f_y)
    lin_pr = nw.linearise(pr.f_Ay_closed)
    lin_317 = nw.linearise(pr.f_Ay_lin)
    d_317 = _lin_diffs(lin_pr, lin_317)
    dlin = _lin_diffs(lin_pr, nw.linearise(A_th.f_y))
    first = centre == 0 and _all_zero(dlin)
    status = HOLDS if _all_zero(res_th) else (FIRST_ORDER if first else DIFFERS)
    H1 = pr.H1
    scale = P["mu0"] * P["S_a"] * P["gamma"] * P["n"] * alpha_sym * sp.sin(nw.theta)
    d2 = sp.collect(sp.expand(sp.cancel(A_c2.fluxes[1] * H1 / scale)), [P["I_0"], nw.u_x, nw.u_y])
    d3 = sp.collect(sp.expand(sp.cancel(-A_c2.fluxes[3] * H1 / scale)), [P["I_0"], nw.u_x, nw.u_y])
    res_corr = _identity_residuals(pr._pref * (d2**2 - d3**2) / H1**2, A_c2.f_y)
    out.append(Finding(
        "[3.13]", "printed closed form of f_Ay", status,
        f"at the centred rotor with zero control it gives f_Ay = {centre}; its linearisation "
        f"(d/dx, d/dy, d/du_x, d/du_y) = {_show(lin_pr)}, minus [3.17]'s: {_show(d_317)}, minus the "
        f"network's ([3.1-3.4] currents): {_show(dlin)}. Residuals against the network: "
        f"{_fmt(res_th)} N ([3.1-3.4] currents), {_fmt(res_c2)} N (chapter-2 currents) at the sample "
        "points. The corrected delta_2, delta_3 (Phi_u = mu0 S_a n_eq alpha sin(theta) delta_2/H_1, "
        "Phi_d = -mu0 S_a n_eq alpha sin(theta) delta_3/H_1, chapter-2 currents) minus the network, "
        f"{_IDENTITY_TEXT}: {_fmt(res_corr)} N.",
        corrected="" if status == HOLDS or not _all_zero(res_corr) else f"delta_2 = {d2}; delta_3 = {d3}"))

    return out

def _linearised_phase_a() -> list[Finding]:
    """[3.16]-[3.17]: the linearised phase-A forces, and the current directions of [3.3-3.4]
    (SPEC 8.1.2)."""
    out = []
    A_th = nw.phase_a("thesis", alpha=alpha_sym)
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    lin_x_th, lin_x_c2 = nw.linearise(A_th.f_x), nw.linearise(A_c2.f_x)
    pr_x = nw.linearise(pr.f_Ax_lin)
    d16_th, d16_c2 = _lin_diffs(lin_x_th, pr_x), _lin_diffs(lin_x_c2, pr_x)
    out.append(Finding("[3.16]", "linearised f_Ax", HOLDS if _all_zero(d16_th + d16_c2) else DIFFERS,
                       f"network gradient at the centre (d/dx, d/dy, d/du_x, d/du_y) = {_show(lin_x_th)} "
                       f"([3.1-3.4] currents), {_show(lin_x_c2)} (chapter-2 currents); minus [3.16]'s: "
                       f"{_show(d16_th)}, {_show(d16_c2)}"))
    lin_y_th, lin_y_c2 = nw.linearise(A_th.f_y), nw.linearise(A_c2.f_y)
    pr_y = nw.linearise(pr.f_Ay_lin)
    d17_th, d17_c2 = _lin_diffs(lin_y_th, pr_y), _lin_diffs(lin_y_c2, pr_y)
    th_ok, c2_ok = _all_zero(d17_th), _all_zero(d17_c2)
    ratio = sp.simplify(lin_y_th[3] / pr_y[3])
    mag = magnetics()
    out.append(Finding(
        "[3.17] / SPEC 8.1.2", "linearised f_Ay and the current directions of [3.3-3.4]",
        HOLDS if th_ok else DIFFERS,
        f"with [3.3-3.4] (i_u = I_A - u_y, i_d = I_A + u_y) the network gives d f_Ay/d u_y = {lin_y_th[3]}, "
        f"{ratio} times [3.17]'s {pr_y[3]} (gradient minus [3.17]'s: {_show(d17_th)}); with [2.14]'s "
        f"directions (upper coil I_0 + u_y) it gives {lin_y_c2[3]} (minus [3.17]'s: {_show(d17_c2)}), and "
        f"[3.17] {'holds' if c2_ok else 'still differs'}. The design model's current stiffness on u_y, "
        f"derived with the chapter-2 currents, is {mag.K_cur[1, 1]} (SPEC 8.1.2: +k_i u_y, as the thesis's "
        "[4.1-4.4]).",
        corrected="" if th_ok else
        f"f_Ay = {sp.factor(sum(c * v for c, v in zip(lin_y_th, (nw.x, nw.y, nw.u_x, nw.u_y))))} with [3.3-3.4]"
        + ("; or keep [3.17] and read [3.3-3.4] as i_u = I_A + u_y, i_d = I_A - u_y" if c2_ok else "")))

    return out

def _averaged_phase_a() -> list[Finding]:
    """[3.20]: the time-averaged phase-A stiffnesses k_p, k_i and the linearised f_Ax."""
    out = []
    A_c2 = nw.phase_a("ch2", alpha=alpha_sym)
    lin_x_c2 = nw.linearise(A_c2.f_x)
    mag = magnetics()
    alpha_d = magnetizing_circuit().alpha
    kp_d, ki_d = mag.k_p.subs(alpha_d, alpha_sym), mag.k_i.subs(alpha_d, alpha_sym)
    d_kp = _d(mag.k_p, pr.k_p.subs(alpha_sym, alpha_d))
    d_ki = _d(mag.k_i, pr.k_i.subs(alpha_sym, alpha_d))
    lin320 = sum(c * v for c, v in zip(lin_x_c2, (nw.x, nw.y, nw.u_x, nw.u_y)))
    d_320 = _simplified(sp.expand_trig(lin320 - pr.f_Ax_320))
    out.append(Finding("[3.20]", "k_p, k_i and f_Ax = k_p(1 - cos 2theta) x + k_i(1 - cos 2theta) u_x",
                       HOLDS if _all_zero((d_kp, d_ki, d_320)) else DIFFERS,
                       f"time averages of the phase-A stiffnesses: k_p = {sp.factor(kp_d)}, k_i = "
                       f"{sp.factor(ki_d)}; minus the printed k_p, k_i: {d_kp}, {d_ki}; the linearised "
                       f"network minus [3.20]: {d_320}"))

    return out

def _phase_b() -> list[Finding]:
    """Phase B [3.22-3.31]: in its own axes, the thesis's 45-degree rotation against the network
    solved directly, and its stiffness in x and y."""
    out = []
    Bd = nw.phase_b_direct(alpha=alpha_sym)
    Br = nw.phase_b_rotated(alpha=alpha_sym)
    xB, yB = pr.x_B, pr.y_B
    mmfs = [pol * P["gamma"] * P["n"] * alpha_sym * P["I_0"] * sp.cos(nw.theta) for pol in nw.PHASE_A_POLARITY]
    own = nw.pole_network(nw.PHASE_A_ANGLES, mmfs, xB, yB)
    linB = nw.linearise(own.f_x, (xB, yB))
    d22 = _simplified(sp.expand_trig(linB[0] * xB - pr.f_BxB))
    out.append(Finding("[3.22-3.23]", "phase B in its own axes (bias only)",
                       HOLDS if d22 == 0 and linB[1] == 0 else DIFFERS,
                       f"linearised network in (x_B, y_B): d f_BxB/d x_B = {linB[0]}, d/d y_B = {linB[1]}; "
                       f"the x_B term minus [3.22]: {d22}"))
    res_rot = [_simplified(_at(a - b, pt)) for pt in SAMPLE_POINTS for a, b in zip(Br, (Bd.f_x, Bd.f_y))]
    ok_rot = _all_zero(res_rot)
    out.append(Finding("[3.24-3.29]", "45-degree rotation of phase B's axes and forces",
                       HOLDS if ok_rot else DIFFERS,
                       "the thesis's route (phase A's network in rotated axes, forces rotated back) minus "
                       "the network solved directly with poles at 45, 135, 225, 315 deg (nonlinear), "
                       f"(f_x, f_y) at the sample points: {_fmt(res_rot)} N"))
    linBx = nw.linearise(Bd.f_x)
    linBy = nw.linearise(Bd.f_y)
    d30 = (_simplified(sp.expand_trig(linBx[0] * nw.x - pr.f_Bx)), _simplified(linBx[1]),
           _simplified(sp.expand_trig(linBy[1] * nw.y - pr.f_By)), _simplified(linBy[0]))
    out.append(Finding("[3.30-3.31]", "phase B's stiffness k_p[1 - cos(2theta + pi)] in x and y",
                       HOLDS if _all_zero(d30) else DIFFERS,
                       f"d f_Bx/dx = {linBx[0]}, d f_By/dy = {linBy[1]}; minus [3.30]/[3.31] and the cross "
                       f"terms d f_Bx/dy, d f_By/dx: {_show(d30)}"))
    return out

def _both_phases() -> list[Finding]:
    """[3.32]-[3.33]: the two phases' forces added, and against one network with all eight poles
    sharing the rotor node."""
    out = []
    F = nw.bearing_forces("ch2", alpha=alpha_sym)
    lx, ly = nw.linearise(F.f[0]), nw.linearise(F.f[1])
    tot_x = sum(c * v for c, v in zip(lx, (nw.x, nw.y, nw.u_x, nw.u_y)))
    tot_y = sum(c * v for c, v in zip(ly, (nw.x, nw.y, nw.u_x, nw.u_y)))
    d32 = (_simplified(sp.expand_trig(tot_x - pr.f_x_total)), _simplified(sp.expand_trig(tot_y - pr.f_y_total)))
    # The thesis adds the forces of two separately solved four-pole networks; physically all
    # eight poles close through the same rotor.
    perm, mmf = _combined_network("ch2")
    gx, gy = _network_gradient(perm, mmf)
    d_comb = _lin_diffs(gx, lx) + _lin_diffs(gy, ly)
    same_lin = _all_zero(d_comb)
    centre_pt = SAMPLE_POINTS[_CENTRE]
    centre_diff = [_simplified(_at(c - f, centre_pt))
                   for c, f in zip(_network_force(perm, mmf, centre_pt), (F.f[0], F.f[1]))]
    rel = []
    for pt in SAMPLE_POINTS[:2]:
        # The 45-degree poles bring sqrt(2): a 30-digit evaluation of the exact value suffices
        # for a percentage, and is far cheaper than rationalising the large expression.
        sep = sp.sympify(F.f[0]).xreplace(pt).xreplace(_CONSTANTS)
        comb = _network_force(perm, mmf, {**pt, **_CONSTANTS})[0]
        rel.append(float(((comb - sep) / sep).evalf(30)))
    nonlinear_differs = any(r != 0 for r in rel)
    first = same_lin and _all_zero(centre_diff)
    out.append(Finding(
        "[3.32-3.33] phases apart", "forces of the two phases' networks solved separately and added",
        (FIRST_ORDER if nonlinear_differs else HOLDS) if first else DIFFERS,
        "one network with all eight poles sharing the rotor node (each phase's flux also returns "
        "through the other phase's poles) minus the separate networks of derive.network.bearing_forces "
        "(the nonlinear model's force): at the centre "
        f"{_show(centre_diff)}, gradients of (f_x, f_y) {_show(d_comb)}; its nonlinear f_x differs from "
        f"the sum of the separate networks by {', '.join(f'{100 * r:+.2f} %' for r in rel)} at the first "
        "two sample points" + (": keeping the thesis's separate networks is a modelling choice that "
                               "matters only beyond first order, at large displacements." if first else
                               ": the separate networks differ from the shared one already at first order."),
        corrected="" if not nonlinear_differs else
        "mancal.derive.network.combined_network (eight poles on one rotor node)"))
    out.append(Finding("[3.32-3.33]", "total force 2 k_p q + k_i (1 - cos 2theta) u; stiffness ripple cancels",
                       HOLDS if _all_zero(d32) else DIFFERS,
                       f"phase A + phase B linearised: f_x = {sp.factor(sp.trigsimp(tot_x))}; minus "
                       f"[3.32], [3.33]: {_show(d32)} (chapter-2 currents for y, see [3.17])"))
    return out


def _network() -> list[Finding]:
    """The thesis's magnetic network, chapter 3: phase A, its closed forms and linearisations, phase B,
    both phases together."""
    return [*_phase_a_network(), *_closed_form_fx(), *_closed_form_fy(), *_linearised_phase_a(),
            *_averaged_phase_a(), *_phase_b(), *_both_phases()]


def _field_matrices(**mats: sp.Matrix) -> dict:
    """The matrices as :class:`~sympy.polys.matrices.DomainMatrix` over one field of rational
    functions in all their symbols (exact, canonical: zero iff identically zero)."""
    gens = sorted(set().union(*(m.free_symbols for m in mats.values())), key=str)
    field = sp.QQ.frac_field(*gens)
    return {k: DomainMatrix.from_Matrix(m).convert_to(field) for k, m in mats.items()}


def _prototype_data() -> dict:
    return tomllib.loads((resources.files("mancal.model") / "data" / "prototype.toml").read_text())


def _rotor() -> list[Finding]:
    ss = state_space()
    r = ss.rotor  # the model's rigid_rotor(), derived once
    wr = rotor_speed()
    rot = _prototype_data()["rotor"]
    out = []
    G_pr = pr.G.subs(sp.Symbol("w_r", real=True), wr)
    Ixx, Iyy = P["I_xx"], P["I_yy"]
    for name, derived, printed, how in (
        ("M", r.M, pr.M, "d/dt dT/dq' of the kinetic energy"),
        ("G", r.G, G_pr, "skew part of the velocity terms (spin about non-spinning transverse axes)"),
        ("S", r.S, pr.S, "virtual work of -K_h (x + g beta, y - g alpha) at height g"),
        ("C", r.C, pr.C, "virtual work of -C_h (x_g', y_g') at height g"),
        ("T_c", r.T_c, pr.T_c, "virtual work of the bearing forces at heights a, b"),
        ("T_B", r.T_B, pr.T_B, "inverse of the linearised bearing displacements x + l beta, y - l alpha"),
        ("T_D", r.T_D, pr.T_D, "linearised sensor displacements at heights c, d"),
    ):
        diff = _dm(derived, printed)
        same = diff.is_zero_matrix
        extra = ""
        if not same:
            swapped = _dm(derived, printed.xreplace({Ixx: Iyy, Iyy: Ixx}))
            equal_I = diff.xreplace({Iyy: Ixx}).applyfunc(sp.simplify)
            if swapped.is_zero_matrix:
                extra = ("; with I_xx and I_yy exchanged the printed matrix equals the derivation: it "
                         "swaps them (z = [x, beta, y, -alpha], beta the tilt about y)")
            extra += (f"; at I_yy = I_xx the difference is {_show(equal_I)}; the shipped prototype has "
                      f"I_xx = {rot['I_xx']}, I_yy = {rot['I_yy']}")
        out.append(Finding(f"[4] {name}", f"rotor matrix {name}", HOLDS if same else DIFFERS,
                           f"{how}: {derived.tolist()}; minus the printed: {_show(diff)}{extra}",
                           corrected="" if same else f"{name} = {derived.tolist()}"))
    d_tt = _dm(r.T_B.T * r.T_c, sp.eye(4))
    out.append(Finding("T_B' T_c = I", "bearing force map is the transpose-inverse of the displacement map",
                       HOLDS if d_tt.is_zero_matrix else DIFFERS, f"T_B' T_c - I simplifies to {_show(d_tt)}"))
    mag = magnetics()
    # [4.1]-[4.6]: the bearing's linear force from the network.
    d_pos = _dm(mag.K_pos, 2 * mag.k_p * sp.eye(2))
    d_cur = (mag.K_cur - mag.k_i * (1 - sp.cos(2 * nw.theta)) * sp.eye(2)).applyfunc(
        lambda e: _simplified(sp.expand_trig(e)))
    out.append(Finding("[4.1-4.6]", "K_Z = 2 diag(k_p), K_u^t = (1 - cos 2wt) K_u",
                       HOLDS if d_pos.is_zero_matrix and d_cur.is_zero_matrix else DIFFERS,
                       "linearised network force of one bearing (both phases, chapter-2 currents) "
                       f"minus 2 k_p I q: {_show(d_pos)}; minus k_i (1 - cos 2 theta) I u: {_show(d_cur)}; "
                       "theta = w t + beta (SPEC 3: the thesis drops beta)"))
    # [4.13]-[4.15]: the transformed forms against eliminating directly in CG coordinates.
    # The matrices are rational in the rotor's parameters: their inverses, products and
    # differences are formed in the field of rational functions (DomainMatrix), where every
    # element has one canonical reduced form, so a difference is zero exactly when it is.
    K_Z = 2 * kp_sym * sp.eye(4)
    K_u = ki_sym * sp.eye(4)
    BC = bearing_coordinates(r, K_Z)
    # The sensor-coordinate blocks M_S^-1 (K_S - S_S), -M_S^-1 (G_S + C_S), M_S^-1 T_S K_u are
    # those of the model itself: state_space() forms them from sensor_coordinates(rotor, K_Z)
    # with this K_Z and K_u, as A_k = [[0, I], [A21, A22]], B_k = [[0], [B2]].
    D = _field_matrices(M=r.M, T_D=r.T_D, T_B=r.T_B, T_c=r.T_c, S=r.S, G=r.G, C=r.C, K_Z=K_Z, K_u=K_u,
                        A21=ss.A_k[4:, :4], A22=ss.A_k[4:, 4:], B2=ss.B_k[4:, :],
                        BM=BC.M, BK=BC.K, BS=BC.S, BG=BC.G, BC=BC.C, BU=BC.U, I=sp.eye(4))
    Mi, TDi, TBi, MBi = (D[k].inv() for k in ("M", "T_D", "T_B", "BM"))
    sens = (D["A21"], D["A22"], D["B2"])
    # Direct: z = T_D^-1 z_S, M z'' + (G + C) z' + S z = T_c (K_Z T_B^-1 z + K_u u).
    direct_S = (D["T_D"] * Mi * (D["T_c"] * D["K_Z"] * TBi - D["S"]) * TDi,
                -D["T_D"] * Mi * (D["G"] + D["C"]) * TDi, D["T_D"] * Mi * D["T_c"] * D["K_u"])
    blocks_B = (MBi * (D["BK"] - D["BS"]), -MBi * (D["BG"] + D["BC"]), MBi * D["BU"] * D["K_u"])
    # Direct: z = T_B z_B in M z'' + (G + C) z' + S z = T_c (K_Z z_B + K_u u), solved for z_B''.
    direct_B = (TBi * Mi * (D["T_c"] * D["K_Z"] - D["S"] * D["T_B"]), -TBi * Mi * (D["G"] + D["C"]) * D["T_B"],
                TBi * Mi * D["T_c"] * D["K_u"])
    d_U = (D["BU"] - D["I"]).to_Matrix()
    d13 = tuple((a - b).to_Matrix() for a, b in zip(blocks_B, direct_B))
    out.append(Finding("[4.13]", "bearing coordinates: M_B = T_B' M T_B, ..., right side K_u^t u",
                       HOLDS if d_U.is_zero_matrix and all(d.is_zero_matrix for d in d13) else DIFFERS,
                       f"premultiplying by T_B' leaves the bearing forces mapped by T_B' T_c (minus I: "
                       f"{_show(d_U)}); M_B^-1 (K_Z - S_B), -M_B^-1 (G_B + C_B), M_B^-1 K_u minus the blocks "
                       f"from solving the centre-of-gravity equations for z_B'' directly: {_show(d13)}"))
    d15 = tuple((a - b).to_Matrix() for a, b in zip(sens, direct_S))
    out.append(Finding("[4.14-4.15]", "sensor coordinates: X_S = T_S X_B T_S^-1, K_S = T_S K_Z T_S^-1",
                       HOLDS if all(d.is_zero_matrix for d in d15) else DIFFERS,
                       "M_S^-1 (K_S - S_S), -M_S^-1 (G_S + C_S), M_S^-1 T_S K_u minus the same blocks "
                       f"obtained by eliminating directly in centre-of-gravity coordinates: {_show(d15)}"))
    return out


def _lqr_text() -> Finding:
    # A 2-state, 2-input example with a non-identity R: the two gain formulas differ.
    p11, p12, p22, r1, r2 = sp.symbols("p11 p12 p22 r1 r2", positive=True)
    Pm = sp.Matrix([[p11, p12], [p12, p22]])
    Bm = sp.Matrix([[1, 0], [1, 1]])
    Rm = sp.diag(r1, r2)
    # Stationarity of the Hamiltonian x'Qx + u'Ru + 2 x'P(Ax + Bu) in u: solve for u = F x.
    xs, us = sp.Matrix(sp.symbols("x1 x2", real=True)), sp.Matrix(sp.symbols("u1 u2", real=True))
    ham_u = (us.T * Rm * us)[0] + 2 * (xs.T * Pm * Bm * us)[0]
    sol = sp.solve([sp.diff(ham_u, v) for v in us], list(us), dict=True)[0]
    F_stat = sp.Matrix([[sp.diff(sol[u], xv) for xv in xs] for u in us])
    right = -Rm.inv() * Bm.T * Pm
    printed = -Bm.T * Rm.inv() * Pm
    d_stat = _dm(F_stat, right)
    diff = _dm(right, printed)
    at_equal = diff.subs(r2, r1).applyfunc(sp.simplify)
    return Finding(
        "[5.3 text] / SPEC 8.1.5", "LQR gain written F_c = -B' R^-1 P",
        HOLDS if diff.is_zero_matrix else DIFFERS,
        f"stationarity of the LQR Hamiltonian in u gives u = F x with F = {F_stat.tolist()}, minus "
        f"-R^-1 B' P: {_show(d_stat)}. For B = [[1,0],[1,1]], R = diag(r1, r2): (-R^-1 B' P) - (-B' R^-1 P) "
        f"= {_show(diff)}; at r2 = r1: {_show(at_equal)}. For an n-state, m-input plant B' (m x n) times "
        "R^-1 (m x m) is defined only if n = m.",
        corrected="" if diff.is_zero_matrix else "F_c = -R^-1 B' P")


def _inertia() -> Finding:
    data = _prototype_data()
    rot, mot = data["rotor"], data["motor"]
    m, Izz = rot["m"], rot["I_zz"]
    I_t = min(rot["I_xx"], rot["I_yy"])
    w_r = (1 - mot["sigma"]) * mot["w"] / mot["pole_pairs"]
    verdict = check_spin_inertia(m, I_t, Izz, w_r)
    # The open-loop rates of the averaged model at the prototype: the scale the gyroscopic
    # rate is to be compared with.
    flat = {k: v for table in data.values() if isinstance(table, dict) for k, v in table.items()}
    values = {P[k]: flat[k] for k in PARAMETERS}
    A = np.array(state_space().A.xreplace(values).evalf(), dtype=float)
    rates = np.abs(np.linalg.eigvals(A))
    kept = "keeps the printed value" if Izz == pr.I_zz_rotor else f"uses {Izz} instead of the printed {pr.I_zz_rotor}"
    r20 = m * 0.02**2 / 2
    return Finding(
        "SPEC 8.1.6", f"I_zz = {pr.I_zz_rotor} kg m^2 for a {pr.m_rotor} kg rotor with I_xx = {pr.I_xx_rotor} kg m^2",
        HOLDS if verdict.plausible else IMPLAUSIBLE,
        f"criterion of mancal.model.plausibility.check_spin_inertia (the loader's): {verdict.criterion}. "
        f"The gyroscopic rate {verdict.gyroscopic_rate:.3g} rad/s at w_r = {w_r:.4g} rad/s is "
        f"{verdict.gyroscopic_rate / rates.min():.2g} of the smallest open-loop rate |lambda| = "
        f"{rates.min():.4g} rad/s of the averaged model (largest {rates.max():.4g} rad/s). The shipped "
        f"prototype.toml {kept}; a solid cylinder of this mass with a 20 mm radius would have "
        f"I_zz = {r20:.3g} kg m^2 ({'plausible' if check_spin_inertia(m, I_t, r20, w_r).plausible else 'implausible'} "
        "by the same criterion).",
    )


def run_audit() -> list[Finding]:
    """Compute every finding.

    Takes some 20 s alone; within ``mancal derive`` the networks and the state-space model
    are shared with (cached from) the model's derivation.

    Returns
    -------
    list of Finding
        In the order of the thesis's chapters.

    Examples
    --------
    >>> findings = run_audit()
    >>> f = next(f for f in findings if f.id == "[3.17] / SPEC 8.1.2")
    >>> f.status, f.basis
    ('differs', 'computed')
    >>> sorted({f.basis for f in findings})
    ['computed', 'spec']
    """
    return [*_electromagnet(), *_magnetizing(), *_network(), *_rotor(), _lqr_text(), _inertia()]


def audit_module_text() -> str:
    """Source of ``generated/audit.py``: the findings as plain data (runs :func:`run_audit`).

    Returns
    -------
    str
        Python source defining ``STATUSES``, ``BASES`` and ``AUDIT`` (a tuple of dicts with
        the keys of :class:`Finding`).

    Examples
    --------
    >>> text = audit_module_text()
    >>> namespace = {}
    >>> exec(text, namespace)
    >>> sorted(namespace["AUDIT"][0])
    ['basis', 'corrected', 'evidence', 'id', 'status', 'title']
    """
    findings = run_audit()
    lines = [
        '"""The derivation audit, as data for ``mancal audit``.',
        "",
        "GENERATED by ``mancal derive`` from derive/audit.py and derive/printed.py "
        f"(SymPy {sympy_series()}).",
        "Do not edit: change the derivation and regenerate.",
        "",
        "Each finding has the keys id, title, status (one of STATUSES), evidence, corrected and",
        "basis (one of BASES: 'computed', the status follows from the comparison; 'spec', the",
        "status is SPEC.md's word about an equation SPEC.md does not transcribe).",
        '"""',
        "",
        f"STATUSES = {STATUSES!r}",
        f"BASES = {BASES!r}",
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
