"""A bearing topology's model from first principles (SPEC 9.1).

From a :class:`~mancal.model.topology.Topology` this module builds, in SymPy:

1. the reluctance network: pole ``k`` is an MMF source ``F_k = s_k N_k i_c(k)`` in series with
   its gap reluctance ``g_k / (mu0 k_f A_k)``, ``g_k = h - x cos(theta_k) - y sin(theta_k)``
   (``k_f`` the fringing factor), plus its pole body ``R_fe,k`` if the file gives one. With the
   yoke's iron neglected all pole roots are one stator node (potential 0) and the rotor is the
   other, so nodal analysis at the rotor gives ``V = sum P_k F_k / sum P_k`` (``P_k = 1/R_k``)
   and the pole fluxes ``Phi_k = P_k (F_k - V)`` (positive from the stator into the rotor);
2. the co-energy ``W' = 1/2 sum_k F_k Phi_k`` and the force ``f = grad_(x,y) W'`` at constant
   coil currents;
3. the linearisation at the centre (``x = y = 0``, ``u = 0``, coil currents at their bias):
   ``stiffness = df/dq`` (2x2, N/m, positive = destabilizing), ``current_gain = df/du``
   (2 x m, N/A), the bias force ``f0`` (N);
4. the coil flux linkages ``lambda_c = k_l sum_{k in c} s_k N_k Phi_k`` (``k_l`` the leakage
   factor; leakage flux does not cross the gap, so it changes inductances, not forces) and the
   inductance matrix ``L = d lambda / d i`` (H) at the centre;
5. the flux density ``B_k = Phi_k / A_k`` of every pole at bias (T).

The control coefficients, polarities and pole angles are structure (exact numbers in the
expressions); areas, turns, bias currents, gap, ``mu0``, the fringing and leakage factors and
the pole-iron reluctances are symbols, evaluated at the topology's values by
:meth:`TopologyModel.evaluate` (NumPy, through :func:`sympy.lambdify`). The yoke is parsed by the
loader but not derived yet: a topology with ``[yoke]`` is refused here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import sympy as sp

from mancal.errors import ArgumentError, ParameterError
from mancal.model.topology import Topology

__all__ = ["TopologyModel", "BearingFigures", "derive_topology", "parameter_values", "x", "y"]

x, y = sp.symbols("x y", real=True)


@dataclass(frozen=True)
class BearingFigures:
    """Numeric linearisation of a topology at the centre and bias (SI units).

    Attributes
    ----------
    stiffness : ndarray, shape (2, 2)
        ``df/d(x, y)`` in N/m (positive entries on the diagonal: the magnets pull).
    current_gain : ndarray, shape (2, m)
        ``df/du`` in N/A.
    bias_force : ndarray, shape (2,)
        Force at the centre with bias currents (N).
    inductance : ndarray, shape (n_coils, n_coils)
        ``d lambda / d i`` at the centre (H).
    flux_density : ndarray, shape (n_poles,)
        ``Phi_k / A_k`` at bias (T), signed (positive into the rotor).
    """

    stiffness: np.ndarray
    current_gain: np.ndarray
    bias_force: np.ndarray
    inductance: np.ndarray
    flux_density: np.ndarray


@dataclass(frozen=True)
class TopologyModel:
    """The symbolic model of a topology (see the module docstring for the physics).

    Attributes
    ----------
    topology : Topology
    parameters : tuple of sympy.Symbol
        The numeric parameters, in the order :meth:`evaluate` and :attr:`force_function` take
        them (their names are the keys of :func:`parameter_values`).
    inputs : tuple of sympy.Symbol
        Control inputs ``u_j``.
    currents : tuple of sympy.Symbol
        Coil currents ``i_c`` (independent variables of the network).
    current_law : tuple of sympy.Expr
        Each coil's current as ``bias + sum_j c_cj u_j``.
    gaps, reluctances, mmfs, fluxes : tuple of sympy.Expr
        Per pole, functions of ``x, y``, the currents and the parameters.
    rotor_potential : sympy.Expr
        ``V`` of the nodal solution.
    coenergy : sympy.Expr
    force : tuple of sympy.Expr
        ``(f_x, f_y)`` in ``x, y`` and the inputs (currents replaced by the current law).
    stiffness, current_gain, bias_force : sympy.Matrix
        Shapes (2, 2), (2, m), (2, 1), in the parameters only.
    flux_linkages : tuple of sympy.Expr
        ``lambda_c`` in ``x, y``, the currents and the parameters.
    inductance : sympy.Matrix
        Shape (n_coils, n_coils), at the centre.
    flux_density : tuple of sympy.Expr
        Per pole at the centre and bias.
    force_hessian : (sympy.Matrix, sympy.Matrix)
        At the centre the force is a quadratic form in the coil currents,
        ``f_r = 1/2 i' H_r i``; ``H_x``, ``H_y`` of shape (n_coils, n_coils), N/A^2 (from the
        virtual-work identity ``f = -1/2 sum_k Phi_k^2 dR_k/dq``, equal to ``grad W'``).
    flux_jacobian : sympy.Matrix
        At the centre the pole fluxes are linear in the currents, ``Phi = J i``; shape
        (n_poles, n_coils), Wb/A.
    uniform : bool
        Whether the model was derived with shared pole symbols (see :func:`derive_topology`).
    """

    topology: Topology
    parameters: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    currents: tuple[sp.Symbol, ...]
    current_law: tuple[sp.Expr, ...]
    gaps: tuple[sp.Expr, ...]
    reluctances: tuple[sp.Expr, ...]
    mmfs: tuple[sp.Expr, ...]
    rotor_potential: sp.Expr
    fluxes: tuple[sp.Expr, ...]
    coenergy: sp.Expr
    force: tuple[sp.Expr, sp.Expr]
    stiffness: sp.Matrix
    current_gain: sp.Matrix
    bias_force: sp.Matrix
    flux_linkages: tuple[sp.Expr, ...]
    inductance: sp.Matrix
    flux_density: tuple[sp.Expr, ...]
    force_hessian: tuple[sp.Matrix, sp.Matrix]
    flux_jacobian: sp.Matrix
    uniform: bool = False
    _compiled: dict[str, Callable[..., Any]] = field(default_factory=dict, repr=False, compare=False)

    def _fn(self, key: str) -> Callable[..., Any]:
        # Compiled on first use and kept with the model (not module state): lambdify is the
        # slow part of a numeric evaluation.
        if key not in self._compiled:
            if key == "force":
                args = (x, y, *self.inputs, *self.parameters)
                self._compiled[key] = sp.lambdify(args, list(self.force), "numpy")
            else:
                self._compiled[key] = sp.lambdify(self.parameters, getattr(self, key), "numpy")
        return self._compiled[key]

    def evaluate(self, values: dict[str, float] | None = None) -> BearingFigures:
        """The linearisation as NumPy arrays.

        Parameters
        ----------
        values : dict, optional
            Parameter values by name (see :func:`parameter_values`); missing names take the
            topology's values.

        Returns
        -------
        BearingFigures

        Raises
        ------
        ArgumentError
            ``values`` names an unknown parameter.

        Examples
        --------
        >>> from mancal.model.topology import load_topology
        >>> model = derive_topology(load_topology("thesis_phase_a"))
        >>> fig = model.evaluate()
        >>> float(round(fig.stiffness[0, 0] / 1e6, 4)), float(round(fig.current_gain[1, 1], 2))   # MN/m, N/A
        (1.9673, 672.59)
        """
        vec = self._vector(values)
        K = np.array(self._fn("stiffness")(*vec), dtype=float).reshape(2, 2)
        G = np.array(self._fn("current_gain")(*vec), dtype=float).reshape(2, len(self.inputs))
        f0 = np.array(self._fn("bias_force")(*vec), dtype=float).reshape(2)
        L = np.array(self._fn("inductance")(*vec), dtype=float).reshape(len(self.currents), -1)
        B = np.array(self._fn("flux_density")(*vec), dtype=float).reshape(-1)
        return BearingFigures(K, G, f0, L, B)

    def check_saturation(self, values: dict[str, float] | None = None) -> BearingFigures:
        """:meth:`evaluate`, refusing a bias that drives a pole above ``B_sat``.

        Returns
        -------
        BearingFigures

        Raises
        ------
        ParameterError
            Some pole's ``|B_k|`` at bias exceeds ``magnetic.B_sat``; the message names each such
            pole (``poles[k]``, its angle and flux density).

        Examples
        --------
        >>> from mancal.model.topology import load_topology
        >>> model = derive_topology(load_topology("three_pole"))
        >>> [round(float(b), 2) for b in model.check_saturation().flux_density]
        [0.8, -0.4, -0.4]
        >>> try:
        ...     model.check_saturation({"I_bias_0": 4.0})
        ... except ParameterError as exc:
        ...     print(str(exc).split(": ", 1)[1])
        poles[0] (90.0 deg) has |B| = 1.21 T at bias, above magnetic.B_sat = 1.2 T
        """
        fig = self.evaluate(values)
        t = self.topology
        over = [f"poles[{k}] ({t.poles[k].angle} deg) has |B| = {abs(b):.3g} T at bias"
                for k, b in enumerate(fig.flux_density) if abs(b) > t.B_sat]
        if over:
            raise ParameterError(f"{t.source}: {'; '.join(over)}, above magnetic.B_sat = {t.B_sat:g} T")
        return fig

    def load_capacity(self, values: dict[str, float] | None = None, directions: int = 72,
                      starts: int = 4, seed: int = 0) -> tuple[float, np.ndarray]:
        """Largest centred-rotor force in each direction with every pole at ``|B_k| <= B_sat`` (N).

        At the centre the force is quadratic in the coil currents and the fluxes are linear, so
        for each direction ``d`` this maximizes ``d . f(bias + C u)`` over the inputs ``u``
        subject to ``|Phi_k| / A_k <= B_sat`` (SLSQP from ``u = 0`` and ``starts`` random
        points; a pole's ``|B_k|`` may exceed ``B_sat`` by 1e-6 relative, the optimizer's
        tolerance). The problem is not convex in general: the figures are the best found, a lower
        bound of the true capacity. Current limits are not part of the topology format yet.

        Parameters
        ----------
        values : dict, optional
            Parameter values by name, as in :meth:`evaluate`.
        directions : int
            Number of evenly spaced directions.
        starts, seed : int
            Random starts per direction and their seed.

        Returns
        -------
        capacity : float
            The minimum over the directions (N): the bearing's load capacity.
        per_direction : ndarray, shape (directions,)
            The largest force found along ``(cos(2 pi j/directions), sin(2 pi j/directions))``.

        Examples
        --------
        >>> from mancal.model.topology import load_topology
        >>> model = derive_topology(load_topology("thesis_phase_a"))
        >>> round(model.load_capacity(directions=8)[0])   # N, phase A alone, DC bias
        1808
        """
        from scipy.optimize import minimize

        t = self.topology
        if not self.inputs:
            raise ArgumentError("load_capacity: the topology has no control inputs")
        vec = self._vector(values)
        Hx = np.array(sp.lambdify(self.parameters, self.force_hessian[0], "numpy")(*vec), dtype=float)
        Hy = np.array(sp.lambdify(self.parameters, self.force_hessian[1], "numpy")(*vec), dtype=float)
        J = np.array(sp.lambdify(self.parameters, self.flux_jacobian, "numpy")(*vec), dtype=float)
        vals = dict(zip((p.name for p in self.parameters), vec))
        bias = np.array([vals[f"I_bias_{c}"] if not self.uniform else vals["I_bias"]
                         for c in range(len(t.coils))])
        area = np.array([vals[f"A_{k}"] if not self.uniform else vals["A"] for k in range(len(t.poles))])
        C = np.array([c.control for c in t.coils], dtype=float)
        D = J / area[:, None]                     # B = D i
        rng = np.random.default_rng(seed)
        i_scale = max(1.0, float(np.max(np.abs(bias))))
        out = np.empty(directions)
        for j in range(directions):
            a = 2 * np.pi * j / directions
            H = np.cos(a) * Hx + np.sin(a) * Hy    # d . f = 1/2 i' H i
            best = -np.inf
            cons = [{"type": "ineq", "fun": lambda u: t.B_sat - D @ (bias + C @ u),
                     "jac": lambda u: -D @ C},
                    {"type": "ineq", "fun": lambda u: t.B_sat + D @ (bias + C @ u),
                     "jac": lambda u: D @ C}]
            for s in range(starts + 1):
                u0 = np.zeros(len(self.inputs)) if s == 0 else rng.normal(0, i_scale, len(self.inputs))
                res = minimize(lambda u: -0.5 * (bias + C @ u) @ H @ (bias + C @ u), u0,
                               jac=lambda u: -(C.T @ H @ (bias + C @ u)), constraints=cons,
                               method="SLSQP", options={"maxiter": 200})
                b = D @ (bias + C @ res.x)
                # SLSQP meets its constraints to about 1e-8 relative; 1e-6 accepts that.
                if np.all(np.abs(b) <= t.B_sat * (1 + 1e-6)):
                    best = max(best, -float(res.fun))
            out[j] = best
        return float(np.min(out)), out

    def force_at(self, xx: float, yy: float, u: np.ndarray | None = None,
                 values: dict[str, float] | None = None) -> np.ndarray:
        """Nonlinear force ``(f_x, f_y)`` (N) at rotor position ``(xx, yy)`` (m), inputs ``u`` (A).

        Examples
        --------
        >>> from mancal.model.topology import load_topology
        >>> model = derive_topology(load_topology("three_pole"))
        >>> [round(float(v), 2) + 0.0 for v in model.force_at(0.0, 0.0)]   # centred: the bias pulls up
        [0.0, 115.81]
        """
        u = np.zeros(len(self.inputs)) if u is None else np.asarray(u, dtype=float).reshape(-1)
        if u.shape != (len(self.inputs),):
            raise ArgumentError(f"u must have {len(self.inputs)} entries, got {u.shape}")
        return np.array(self._fn("force")(xx, yy, *u, *self._vector(values)), dtype=float)

    def _vector(self, values: dict[str, float] | None) -> list[float]:
        base = parameter_values(self.topology, self.uniform)
        if values:
            unknown = sorted(set(values) - set(base))
            if unknown:
                raise ArgumentError(f"values: unknown parameter(s) {', '.join(unknown)}; "
                                    f"known: {', '.join(base)}")
            base.update(values)
        return [base[s.name] for s in self.parameters]


def parameter_values(topology: Topology, uniform: bool = False) -> dict[str, float]:
    """The topology's numeric parameters by symbol name (SI), in :attr:`TopologyModel.parameters` order.

    Names: ``h`` (gap), ``mu0``, ``k_fringe``, ``k_leak``, per pole ``A_k``, ``N_k`` and (with
    a pole body) ``R_fe_k``, per coil ``I_bias_c`` (``k``, ``c`` 0-based positions in the file).
    With ``uniform=True`` (identical poles, one bias current) the per-pole and per-coil names
    become the shared ``A``, ``N`` and ``I_bias``.

    Raises
    ------
    ArgumentError
        ``uniform=True`` but the poles' areas or turns, or the coils' biases, differ.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> vals = parameter_values(load_topology("three_pole"))
    >>> vals["h"], vals["N_0"], vals["I_bias_2"]
    (0.0005, 120.0, 2.0)
    """
    t = topology
    out: dict[str, float] = {"h": t.gap, "mu0": t.mu0, "k_fringe": t.fringing_factor,
                             "k_leak": t.leakage_factor}
    if uniform:
        for key, vals in (("A", {p.area for p in t.poles}), ("N", {p.turns for p in t.poles}),
                          ("I_bias", {c.bias for c in t.coils})):
            if len(vals) != 1:
                raise ArgumentError(f"uniform: {t.source} has different values of {key} "
                                    f"({', '.join(map(repr, sorted(vals)))})")
            out[key] = vals.pop()
    for k, pole in enumerate(t.poles):
        if not uniform:
            out[f"A_{k}"] = pole.area
            out[f"N_{k}"] = pole.turns
        if pole.iron is not None:
            out[f"R_fe_{k}"] = pole.iron.length / (t.mu0 * pole.iron.mu_r * pole.iron.area)
    if not uniform:
        for c, coil in enumerate(t.coils):
            out[f"I_bias_{c}"] = coil.bias
    return out


def _exact(value: float) -> sp.Expr:
    """A file's number as an exact rational (its decimal value), so that angles like 22.5
    degrees give ``cos(pi/8)`` and integer coefficients stay integers."""
    return sp.Rational(repr(float(value)))


def derive_topology(topology: Topology, uniform: bool = False, simplify: bool = False) -> TopologyModel:
    """Derive a topology's model from its reluctance network (see the module docstring).

    Parameters
    ----------
    topology : Topology
    uniform : bool
        One symbol each for the pole area ``A``, the turns ``N`` and the bias ``I_bias`` (all
        poles identical, one bias): the closed forms are then short enough to read.
    simplify : bool
        Cancel and factor the centre/bias expressions (readable closed forms). Off by default:
        with distinct symbols per pole the factorization of an 8-pole network takes minutes,
        and the numeric evaluation does not need it.

    Returns
    -------
    TopologyModel

    Raises
    ------
    ParameterError
        The topology has a ``[yoke]`` (parsed, not derived yet).
    ArgumentError
        ``uniform=True`` for a topology whose poles or biases differ.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> model = derive_topology(load_topology("eight_pole"))
    >>> model.stiffness.shape, model.current_gain.shape, model.inductance.shape
    ((2, 2), (2, 2), (4, 4))
    """
    t = topology
    if t.yoke is not None:
        raise ParameterError(f"{t.source}: yoke: the yoke's iron path is not derived yet; "
                             "remove [yoke] (pole bodies, poles[k].iron, are derived)")
    names = list(parameter_values(t, uniform))
    syms = {n: sp.Symbol(n, positive=True) if not n.startswith("I_bias") else sp.Symbol(n, real=True)
            for n in names}
    if uniform:
        # Every pole and coil refers to the shared symbols.
        for k in range(len(t.poles)):
            syms[f"A_{k}"], syms[f"N_{k}"] = syms["A"], syms["N"]
        for c in range(len(t.coils)):
            syms[f"I_bias_{c}"] = syms["I_bias"]
    h, mu0, k_f, k_l = syms["h"], syms["mu0"], syms["k_fringe"], syms["k_leak"]
    inputs = tuple(sp.Symbol(u, real=True) for u in t.inputs)
    currents = tuple(sp.Symbol(f"i_{c}", real=True) for c in range(len(t.coils)))
    law = tuple(syms[f"I_bias_{c}"] + sum((_exact(cj) * u for cj, u in zip(coil.control, inputs)),
                                         sp.Integer(0))
                for c, coil in enumerate(t.coils))

    gaps, rels, mmfs, perms = [], [], [], []
    for k, pole in enumerate(t.poles):
        th = _exact(pole.angle) * sp.pi / 180
        g = h - x * sp.cos(th) - y * sp.sin(th)
        R = g / (mu0 * k_f * syms[f"A_{k}"])
        if pole.iron is not None:
            R = R + syms[f"R_fe_{k}"]       # the pole body is in series with its gap
        F = pole.polarity * syms[f"N_{k}"] * currents[t.coil_index(pole.coil)]
        gaps.append(g)
        rels.append(R)
        mmfs.append(F)
        perms.append(1 / R)
    # Nodal analysis at the rotor node (the stator node is the reference): sum of fluxes = 0.
    V = sum(p * f for p, f in zip(perms, mmfs)) / sum(perms)
    fluxes = [p * (f - V) for p, f in zip(perms, mmfs)]
    W = sum(f * phi for f, phi in zip(mmfs, fluxes)) / 2
    grad = [sp.diff(W, q) for q in (x, y)]          # at constant currents

    centre = {x: 0, y: 0}
    bias = {i: syms[f"I_bias_{c}"] for c, i in enumerate(currents)}

    def tidy(expr: sp.Expr) -> sp.Expr:
        return sp.factor(sp.cancel(expr)) if simplify else expr

    def at_bias(expr: sp.Expr) -> sp.Expr:
        return tidy(expr.subs(centre).subs(bias))

    stiffness = sp.Matrix(2, 2, lambda r, s: at_bias(sp.diff(grad[r], (x, y)[s])))
    dfdi = [[sp.diff(grad[r], i) for i in currents] for r in range(2)]
    C = [[_exact(cj) for cj in coil.control] for coil in t.coils]
    m = len(inputs)
    gain = sp.Matrix(2, m, lambda r, j: at_bias(sum((dfdi[r][c] * C[c][j] for c in range(len(currents))),
                                                   sp.Integer(0))))
    f0 = sp.Matrix(2, 1, lambda r, _: at_bias(grad[r]))

    linkages = []
    for c, coil in enumerate(t.coils):
        lam = sum((pole.polarity * syms[f"N_{k}"] * fluxes[k]
                   for k, pole in enumerate(t.poles) if pole.coil == coil.name), sp.Integer(0))
        linkages.append(k_l * lam)
    inductance = sp.Matrix(len(currents), len(currents),
                           lambda a, b: tidy(sp.diff(linkages[a], currents[b]).subs(centre)))
    density = tuple(at_bias(fluxes[k] / syms[f"A_{k}"]) for k in range(len(t.poles)))

    jac = sp.Matrix(len(t.poles), len(currents),
                    lambda k, c: tidy(sp.diff(fluxes[k].subs(centre), currents[c])))
    # The centre force as a quadratic form in the currents, by the virtual-work identity of a
    # linear network, f = -1/2 sum_k Phi_k^2 dR_k/dq, with Phi = J i: H_r = -sum_k dR_k/dq_r J_k' J_k.
    # Differentiating grad W' twice in the currents gives the same (the tests check 1/2 b'H b
    # against the co-energy's bias force) but costs several times the whole derivation.
    dR = [[sp.diff(R, q).subs(centre) for R in rels] for q in (x, y)]
    hessian = tuple(sp.Matrix(len(currents), len(currents),
                              lambda a, b, r=r: tidy(-sum((dR[r][k] * jac[k, a] * jac[k, b]
                                                           for k in range(len(t.poles))), sp.Integer(0))))
                    for r in range(2))

    with_law = dict(zip(currents, law))
    force = (grad[0].subs(with_law), grad[1].subs(with_law))
    return TopologyModel(
        topology=t, parameters=tuple(syms[n] for n in names), inputs=inputs, currents=currents,
        current_law=law, gaps=tuple(gaps), reluctances=tuple(rels), mmfs=tuple(mmfs),
        rotor_potential=V, fluxes=tuple(fluxes), coenergy=W, force=force, stiffness=stiffness,
        current_gain=gain, bias_force=f0, flux_linkages=tuple(linkages), inductance=inductance,
        flux_density=density, force_hessian=hessian, flux_jacobian=jac, uniform=uniform)
