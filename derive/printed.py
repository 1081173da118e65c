"""The thesis's printed formulas, transcribed from SPEC.md for the audit only.

Nothing in the model uses these: the derivations start from reluctances, MMFs, energies and
kinematics, and the audit compares them with what is transcribed here.
"""
from __future__ import annotations

import sympy as sp

from .network import theta, u_x, u_y, x, y
from .symbols import P

mu0, S_a, h, I0 = P["mu0"], P["S_a"], P["h"], P["I_0"]
n_eq = P["gamma"] * P["n"]
alpha = sp.Symbol("alpha", positive=True)
n, i = sp.symbols("n i", positive=True)
i_b, i_x = sp.symbols("i_b i_x", real=True)
xs = sp.Symbol("x", real=True)
sigma, tau_r, tau_mag, w = P["sigma"], P["tau_r"], P["tau_mag"], P["w"]
s = sp.Symbol("s")


def force_face(Phi):  # [2.5]
    return Phi**2 / (2 * mu0 * S_a)


force_per_gap = mu0 * S_a * n**2 * i**2 / (8 * h**2)  # [2.6]
force_both_gaps = mu0 * S_a * n**2 * i**2 / (4 * h**2)  # [2.7]
f_left = -(mu0 * S_a * n**2 / 4) * ((i_b - i_x) / (h + xs)) ** 2  # [2.8]-[2.12]
f_right = (mu0 * S_a * n**2 / 4) * ((i_b + i_x) / (h - xs)) ** 2
k_p_pair = mu0 * S_a * n**2 * i_b**2 / h**3  # [2.13]
k_i_pair = mu0 * S_a * n**2 * i_b / h**2

H = (1 + sigma * tau_r * s) / (1 + sigma * (tau_r + tau_mag) * s)  # [3.6]
alpha_printed = sp.sqrt((1 + tau_r**2 * (sigma * w) ** 2) / (1 + (tau_r + tau_mag) ** 2 * (sigma * w) ** 2))
beta_printed = sp.atan(-(sigma * w) * tau_mag / (1 + (sigma * w) ** 2 * tau_r * (tau_r + tau_mag)))
L_r, L_mag, R_r = (sp.Symbol(k, positive=True) for k in ("L_r", "L_mag", "R_r"))
#: What SPEC 8.1 item 4 says the circuit gives (and calls [3.6]).
H_zero_pole_spec = (L_r / (L_r + L_mag)) * (s + R_r / (sigma * L_r)) / (s + (R_r / sigma) / (L_r + L_mag))

# [3.8]-[3.11]
R_gaps = ((h - x) / (mu0 * S_a), (h - y) / (mu0 * S_a), (h + x) / (mu0 * S_a), (h + y) / (mu0 * S_a))

# The superposition of [3.12]-[3.15]: magnitudes Phi_jk (flux in pole j from source k) and
# the printed signs of the total pole fluxes.
SUPERPOSITION_SIGNS = {
    "r": {"r": 1, "u": 1, "l": -1, "d": 1},
    "l": {"r": -1, "u": 1, "l": 1, "d": 1},
    "u": {"r": -1, "u": -1, "l": -1, "d": 1},
    "d": {"r": -1, "u": 1, "l": -1, "d": -1},
}

# [3.12]-[3.15], SPEC 8.2
H1 = ((h - x) * (h - y) * (h + x) + (h - x) * (h - y) * (h + y) + (h - x) * (h + x) * (h + y)
      + (h - y) * (h + x) * (h + y))
H2 = (h + x) * (h - y) + (h + x) * (h + y) + (h - y) * (h + y)
H3 = (h + x) * (h + y)
H4 = (h - y) * (h + y)
H5 = (h + x) * (h - y)
H6 = (h - x) * (h - y) + (h - x) * (h + y) + (h - y) * (h + y)
H7 = (h - x) * (h + y)
H8 = (h - x) * (h - y)
H9 = (h + x) * (h - x)
delta0 = (I0 + u_x) * H2 + (I0 + u_y) * H3 - (I0 - u_x) * H4 + (I0 - u_y) * H5
delta1 = (I0 - u_x) * H6 - (I0 + u_x) * H4 + (I0 + u_y) * H7 + (I0 - u_y) * H8
delta2 = -(I0 + u_y) * H2 - (I0 + u_x) * H4 - (I0 - u_x) * H3 + (I0 - u_y) * H9
delta3 = -(I0 - u_y) * H6 + (I0 + u_x) * H4 + (I0 + u_y) * H9 + (I0 - u_x) * H8
_pref = (mu0 * S_a / 2) * n_eq**2 * alpha**2 * sp.sin(theta) ** 2
f_Ax_closed = _pref * (delta0**2 - delta1**2) / H1**2  # [3.12]
f_Ay_closed = _pref * (delta2**2 - delta3**2) / H1**2  # [3.13]

# [3.16]-[3.17], [3.20]
f_Ax_lin = 2 * mu0 * S_a * n_eq**2 * alpha**2 * (I0**2 / h**3 * x + I0 / h**2 * u_x) * sp.sin(theta) ** 2
f_Ay_lin = 2 * mu0 * S_a * n_eq**2 * alpha**2 * (I0**2 / h**3 * y + I0 / h**2 * u_y) * sp.sin(theta) ** 2
k_p = mu0 * S_a * n_eq**2 * I0**2 * alpha**2 / h**3
k_i = mu0 * S_a * n_eq**2 * I0 * alpha**2 / h**2
f_Ax_320 = k_p * (1 - sp.cos(2 * theta)) * x + k_i * (1 - sp.cos(2 * theta)) * u_x
f_Ay_320 = k_p * (1 - sp.cos(2 * theta)) * y + k_i * (1 - sp.cos(2 * theta)) * u_y
# [3.22]-[3.23] in phase B's axes, [3.30]-[3.31] rotated back
x_B, y_B = sp.symbols("x_B y_B", real=True)
f_BxB = k_p * (1 - sp.cos(2 * (theta + sp.pi / 2))) * x_B
f_ByB = k_p * (1 - sp.cos(2 * (theta + sp.pi / 2))) * y_B
f_Bx = k_p * (1 - sp.cos(2 * theta + sp.pi)) * x
f_By = k_p * (1 - sp.cos(2 * theta + sp.pi)) * y
# [3.32]-[3.33]
f_x_total = 2 * k_p * x + k_i * (1 - sp.cos(2 * theta)) * u_x
f_y_total = 2 * k_p * y + k_i * (1 - sp.cos(2 * theta)) * u_y

# Chapter 4
a, b, c, d, g = (P[k] for k in "abcdg")
M = sp.diag(P["m"], P["I_xx"], P["m"], P["I_yy"])
_wr = sp.Symbol("w_r", real=True)
G = sp.zeros(4)
G[1, 3] = P["I_zz"] * _wr
G[3, 1] = -P["I_zz"] * _wr
T_c = sp.Matrix([[1, 1, 0, 0], [a, b, 0, 0], [0, 0, 1, 1], [0, 0, a, b]])
_Sg = sp.Matrix([[1, g, 0, 0], [g, g**2, 0, 0], [0, 0, 1, g], [0, 0, g, g**2]])
S = P["K_h"] * _Sg
C = P["C_h"] * _Sg
T_B = sp.Matrix([[b, -a, 0, 0], [-1, 1, 0, 0], [0, 0, b, -a], [0, 0, -1, 1]]) / (b - a)
T_D = sp.Matrix([[1, c, 0, 0], [1, d, 0, 0], [0, 0, 1, c], [0, 0, 1, d]])

# SPEC 7.1 (thesis Example 5.2): the printed rotor data that SPEC 8.1 item 6 questions.
m_rotor, I_xx_rotor, I_zz_rotor = 4.91, 5.03e-2, 2.26e-6
