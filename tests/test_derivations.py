"""Symbolic checks of the derivations against the thesis's printed equations (SPEC 1-4, 8).

These re-derive with SymPy; the runtime never imports it.
"""
import pytest

sp = pytest.importorskip("sympy")

from mancal.derive import network as nw  # noqa: E402
from mancal.derive import printed as pr  # noqa: E402
from mancal.derive.electromagnet import differential_pair, u_magnet  # noqa: E402
from mancal.derive.magnetizing import magnetizing_circuit  # noqa: E402
from mancal.derive.rotor import rigid_rotor  # noqa: E402
from mancal.derive.statespace import alpha_sym, magnetics, state_space  # noqa: E402
from mancal.derive.symbols import P  # noqa: E402

X = (nw.x, nw.y, nw.u_x, nw.u_y)


def zero(e):
    return sp.simplify(e) == 0


def test_electromagnet_forces_2_5_to_2_7():
    u = u_magnet()
    assert zero(u.force_per_gap - pr.force_per_gap)
    assert zero(u.force_total - pr.force_both_gaps)
    assert zero(u.force_total - 2 * u.force_per_gap)


def test_differential_pair_2_13():
    dp = differential_pair()
    assert zero(dp.f_left - pr.f_left) and zero(dp.f_right - pr.f_right)
    assert zero(dp.k_p - pr.k_p_pair) and zero(dp.k_i - pr.k_i_pair)


def test_magnetizing_3_6_alpha_beta():
    m = magnetizing_circuit()
    assert zero(m.H - pr.H)
    assert zero(m.alpha**2 - pr.alpha_printed**2)
    assert zero(sp.tan(m.beta) - sp.tan(pr.beta_printed))
    # SPEC 8.1.4: the zero-pole form the circuit gives
    assert zero(m.H_zero_pole - pr.H_zero_pole_spec)


@pytest.fixture(scope="module")
def phase_a():
    return {c: nw.phase_a(c, alpha=alpha_sym) for c in ("thesis", "ch2")}


def test_centred_rotor_feels_no_force(phase_a):
    for net in phase_a.values():
        at0 = {v: 0 for v in X}
        assert zero(net.f_x.subs(at0)) and zero(net.f_y.subs(at0))


def test_3_16_and_3_17_sign_convention(phase_a):
    lin_x = nw.linearise(phase_a["thesis"].f_x)
    assert all(zero(a - b) for a, b in zip(lin_x, nw.linearise(pr.f_Ax_lin)))
    lin_y_th = nw.linearise(phase_a["thesis"].f_y)
    lin_y_c2 = nw.linearise(phase_a["ch2"].f_y)
    printed = nw.linearise(pr.f_Ay_lin)
    assert zero(lin_y_th[3] + printed[3])  # [3.3-3.4] give -k_i u_y (SPEC 8.1.2)
    assert all(zero(a - b) for a, b in zip(lin_y_c2, printed))


def test_3_12_exact_only_with_chapter_2_currents(phase_a):
    pts = [{nw.x: sp.Rational(1, 17500), nw.y: -sp.Rational(1, 12500), nw.u_x: sp.Rational(2, 5),
            nw.u_y: -sp.Rational(3, 10)}]
    consts = {P["h"]: sp.Rational(1, 2500), P["I_0"]: sp.Rational(117, 100), P["mu0"]: 1, P["S_a"]: 1,
              P["gamma"]: 1, P["n"]: 1, alpha_sym: 1, nw.theta: sp.pi / 2}
    for pt in pts:
        ev = lambda e: sp.nsimplify(e.xreplace(pt).xreplace(consts))  # noqa: E731
        assert ev(pr.f_Ax_closed) - ev(phase_a["ch2"].f_x) == 0
        assert ev(pr.f_Ax_closed) - ev(phase_a["thesis"].f_x) != 0
    # ... and first-order agreement with the thesis's currents
    assert all(zero(a - b) for a, b in zip(nw.linearise(pr.f_Ax_closed), nw.linearise(phase_a["thesis"].f_x)))


def test_3_13_printed_is_not_zero_at_centre():
    at0 = {v: 0 for v in X}
    assert not zero(pr.f_Ay_closed.subs(at0))


def test_superposition_signs_match_nodal_analysis(phase_a):
    from mancal.derive.audit import _superposition

    sup = _superposition(nw.CONVENTIONS["thesis"](P["I_0"]))
    for a, b in zip(sup, phase_a["thesis"].fluxes):
        assert sp.cancel(sp.together(a - b)) == 0


def test_3_32_total_force_and_ripple():
    mag = magnetics()
    assert mag.K_pos == 2 * mag.k_p * sp.eye(2)  # the stiffness ripple of the two phases cancels
    assert mag.ripple == 1 - sp.cos(2 * nw.theta)
    assert zero(mag.k_p - pr.k_p.subs(alpha_sym, mag.alpha))
    assert zero(mag.k_i - pr.k_i.subs(alpha_sym, mag.alpha))


def test_phase_b_rotation_equals_direct_network():
    Bd = nw.phase_b_direct(alpha=alpha_sym)
    Br = nw.phase_b_rotated(alpha=alpha_sym)
    pt = {nw.x: sp.Rational(1, 9000), nw.y: -sp.Rational(1, 7000), P["h"]: sp.Rational(1, 2500),
          P["I_0"]: 1, P["mu0"]: 1, P["S_a"]: 1, P["gamma"]: 1, P["n"]: 1, alpha_sym: 1, nw.theta: sp.pi / 3}
    for a, b in zip(Br, (Bd.f_x, Bd.f_y)):
        # 60-digit evaluation: agreement to 50 digits cannot be a rounding accident.
        va, vb = a.xreplace(pt).evalf(60), b.xreplace(pt).evalf(60)
        assert abs(va) > 0 and abs(va - vb) <= 1e-50 * abs(va)


def test_rotor_matrices_and_maps():
    r = rigid_rotor()
    assert r.G == pr.G.subs(sp.Symbol("w_r", real=True), (1 - P["sigma"]) * P["w"] / P["pole_pairs"])
    for name in ("S", "C", "T_c", "T_B", "T_D"):
        assert sp.simplify(getattr(r, name) - getattr(pr, name)) == sp.zeros(4), name
    assert sp.simplify(r.T_B.T * r.T_c) == sp.eye(4)
    # beta is the tilt about y: the printed M swaps I_xx and I_yy
    assert r.M == sp.diag(P["m"], P["I_yy"], P["m"], P["I_xx"])


def test_state_space_structure():
    ss = state_space()
    assert ss.A_k[:4, :4] == sp.zeros(4) and ss.A_k[:4, 4:] == sp.eye(4)
    assert ss.B_k[:4, :] == sp.zeros(4)


def test_combined_eight_pole_network_same_linearisation():
    """Phases solved apart (the thesis) or sharing the rotor node: same linear model."""
    C = nw.combined_network(alpha=alpha_sym)
    S = nw.bearing_forces(alpha=alpha_sym)
    for fc, fs in ((C.f_x, S.f[0]), (C.f_y, S.f[1])):
        assert all(zero(a - b) for a, b in zip(nw.linearise(fc), nw.linearise(fs)))


# --- the code printers: table-driven, refusing what they cannot print ---

@pytest.fixture(scope="module")
def printers():
    from mancal.derive.codegen import _CasadiPrinter, _KernelPrinter

    return {"kernel": _KernelPrinter(), "CasADi": _CasadiPrinter()}


_x, _y = sp.symbols("x y", real=True)


@pytest.mark.parametrize("expr, name", [
    (sp.Max(_x, _y), "Max"), (sp.Min(_x, _y), "Min"), (sp.sign(_x), "sign"),
    (sp.Piecewise((_x, _x > 0), (_y, True)), "Piecewise"), (sp.Function("f")(_x), "f"),
    (sp.erf(_x), "erf"), (sp.Heaviside(_x), "Heaviside"), (sp.floor(_x), "floor"),
    (sp.cos(sp.Max(_x, 1)), "Max"),  # nested: found inside a mapped function
])
def test_printers_refuse_functions_without_counterpart(printers, expr, name):
    """Regression: CasADi's guard never fired -- Max, Piecewise, sign printed as Python or
    math calls inside CasADi code. Every printer now raises, naming the function."""
    from mancal.derive.codegen import CodegenError
    from mancal.errors import MancalError

    for target, printer in printers.items():
        with pytest.raises(CodegenError, match=rf"{target} printer .*function {name}\b") as info:
            printer.doprint(expr + _y)
        assert isinstance(info.value, MancalError)


@pytest.mark.parametrize("expr", [sp.I * _x, _x > _y, sp.oo * _x, sp.nan + _x])
def test_printers_refuse_non_real_arithmetic(printers, expr):
    from mancal.derive.codegen import CodegenError

    for printer in printers.values():
        with pytest.raises(CodegenError, match="no counterpart"):
            printer.doprint(expr)


def test_printers_map_each_table_function_to_its_target(printers):
    """Every table entry prints as its own target's call (asin once printed as math.asin
    inside CasADi code), and the printed code evaluates to SymPy's value: the kernel's on
    both of its modules, math and numpy."""
    import math

    import casadi
    import numpy

    from mancal.derive.codegen import FUNCTION_TABLE

    assert sp.asin in FUNCTION_TABLE
    values = {"x": 0.3, "y": 0.7}
    for func, names in FUNCTION_TABLE.items():
        expr = func(_x, _y) if func is sp.atan2 else func(_x)
        want = float(expr.subs({_x: values["x"], _y: values["y"]}).evalf(30))
        for (target, printer), target_name in zip(printers.items(), names):
            text = printer.doprint(expr)
            assert text.startswith(target_name + "("), (func, target, text)
            for xp in ((math, numpy) if target == "kernel" else (None,)):
                got = eval(text, {"xp": xp, "casadi": casadi}, dict(values))
                assert float(got) == pytest.approx(want, rel=1e-14), (func, target, xp)


def test_casadi_printer_prints_no_python_or_math_calls(printers):
    """The derivation's expressions print with casadi.* functions only (math.pi is a float)."""
    import re

    from mancal.derive.generate import function_specs
    from mancal.derive.codegen import casadi_function

    spec = next(s for s in function_specs() if s.name == "beta")
    text = casadi_function(spec)
    assert "casadi.atan(" in text
    assert not re.search(r"\bmath\.(?!pi\b)\w+", text)
