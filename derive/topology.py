"""A bearing topology's model from first principles (SPEC 9.1).

From a :class:`~mancal.model.topology.Topology` this module builds, in SymPy:

1. the reluctance network. Pole ``k`` is an MMF source ``F_k = s_k N_k i_c(k)`` in series with
   its gap reluctance ``g_k / (mu0 k_f A_k)``, ``g_k = h - x cos(theta_k) - y sin(theta_k)``
   (``k_f`` the fringing factor: the effective gap area over the face area), and with its pole
   body ``R_fe,k`` if the file gives one. The optional parts:

   - the **yoke**: one segment between each pair of neighbouring pole roots (neighbours in the
     order of the pole angles), of reluctance ``R_yoke * spacing / 360 deg`` with
     ``R_yoke = length / (mu0 mu_r area)`` the whole ring's;
   - **leakage**: a permeance ``P_leak`` between the tips of each pair of neighbouring poles.
     Leakage is modelled between neighbouring tips rather than in parallel with each gap
     because that is where the slot flux of a heteropolar bearing goes: from a pole's tip
     straight to its neighbour's, driven by the difference of their magnetic potentials. So it
     is largest inside a horseshoe (an N next to an S pole), vanishes between equal
     neighbours at bias (the S S and N N boundaries of an NSSN bearing), links the coils
     (it passes through the pole bodies) but never crosses the gap. With ideal iron it changes
     the inductances only; with pole bodies or a yoke it also takes MMF from the gaps.
     (The older ``leakage_factor`` ``k_l`` still multiplies every coil's linkage.)

   The nodes are the rotor, the pole roots (only with a yoke; without one the roots are all
   the stator's reference node, so the network is the thesis's star with one unknown, and
   ``V = sum P_k F_k / sum P_k``) and the pole tips (only where a pole body and leakage are
   both present; elsewhere a tip is its root plus the pole's MMF). Nodal analysis: with a
   branch ``j`` from node ``a`` to ``b`` carrying ``Phi_j = P_j (V_a - V_b + E_j)``, Kirchhoff's
   law at every node is the symmetric positive definite system ``K V = -sum_j P_j E_j (e_a - e_b)``,
   solved by Gaussian elimination in a fixed order (roots and tips around the stator, the
   rotor last, so the fill stays in the rotor's row), without expanding: the expressions are
   nested and shared, and :func:`sympy.cse` (the code generator, and :meth:`TopologyModel.evaluate`)
   keeps them cheap;
2. the co-energy ``W' = 1/2 sum_j E_j Phi_j`` and the force ``f = grad_(x,y) W'`` at constant
   coil currents, computed by the virtual-work identity of a linear network,
   ``f = -1/2 sum_k Phi_k^2 dR_k/dq`` (only the gaps move), which equals ``grad W'`` exactly
   (the node potentials make ``W'`` stationary, so only the explicit dependence counts);
3. the linearisation at the centre (``x = y = 0``, ``u = 0``, coil currents at their bias):
   ``stiffness = df/dq`` (2x2, N/m, positive = destabilizing), ``current_gain = df/du``
   (2 x m, N/A), the bias force ``f0`` (N). The derivatives of the fluxes come from the
   linearised nodal equations at the centre, ``K0 dV = -sum_j dP_j d0_j (e_a - e_b)``
   (``d0_j`` the MMF across branch ``j`` at bias), one more solve with the same elimination,
   rather than by differentiating the nested solution;
4. the coil flux linkages ``lambda_c = k_l dW'/di_c = k_l sum_j (dE_j/di_c) Phi_j`` (the flux
   through each of the coil's MMF sources, leakage included, times ``k_l``) and the inductance
   matrix ``L = d lambda / d i`` (H) at the centre;
5. the flux density ``B_k = Phi_k / A_k`` of every pole face at bias (T), and of every iron
   part (pole body: its flux over its cross-section; yoke segment: its flux over the yoke's).

The control coefficients, polarities and pole angles are structure (exact numbers in the
expressions); areas, turns, bias currents, gap, ``mu0``, the fringing and leakage factors, the
leakage permeance and the iron reluctances are symbols, evaluated at the topology's values by
:meth:`TopologyModel.evaluate` (NumPy, through :func:`sympy.lambdify` with common
subexpressions eliminated).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import sympy as sp

from mancal.errors import ArgumentError, ParameterError, ParameterWarning
from mancal.model.topology import Topology

__all__ = ["TopologyModel", "BearingFigures", "derive_topology", "check_operating_point",
           "EQUILIBRIUM_TOLERANCE", "parameter_values", "parameter_units", "parameter_figure",
           "parameter_aliases", "LONG_NAMES", "staged", "substitute", "x", "y"]

x, y = sp.symbols("x y", real=True)

#: The centred rotor is an equilibrium when the bias force is below this fraction of the sum of
#: the pole pulls ``sum_k B_k^2 A_k / (2 mu0)``: a symmetric bearing's force cancels to rounding,
#: about ``n_poles * 1e-16`` of that sum, six decades below.
EQUILIBRIUM_TOLERANCE = 1e-9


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


@dataclass(frozen=True, repr=False)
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
        Per pole, functions of ``x, y``, the currents and the parameters: the gap (m), the
        pole path's reluctance (gap plus pole body, 1/H), the MMF (A) and the flux crossing the
        gap (Wb, positive from the stator into the rotor).
    rotor_potential : sympy.Expr
        ``V`` of the nodal solution (rotor's magnetic potential, A, in ``x, y``, the currents
        and the parameters), from :attr:`rotor_potential_reference`.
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
        At the centre the pole (gap) fluxes are linear in the currents, ``Phi = J i``; shape
        (n_poles, n_coils), Wb/A.
    uniform : bool
        Whether the model was derived with shared pole symbols (see :func:`derive_topology`).
    iron_labels : tuple of str
        The iron parts whose flux density is checked besides the pole faces: ``poles[k].iron``
        (a pole body) and ``yoke(poles[k]-poles[l])`` (the yoke segment between two neighbours).
    iron_flux_density : tuple of sympy.Expr
        Their flux densities at the centre and bias (T), in the parameters; the cross-sections
        are the file's numbers (exact), not symbols.
    rotor_potential_reference : str
        The node ``rotor_potential`` is measured from: ``"stator"`` (no yoke) or ``"poles[k] root"``.
    flux_current_gradient : sympy.Matrix
        ``dPhi_k/di_c`` at ``(x, y)``, shape (n_poles, n_coils), Wb/A, in ``x, y`` and the
        parameters (the fluxes are linear in the currents: ``fluxes = flux_current_gradient i``).
    flux_position_gradient : sympy.Matrix
        ``dPhi_k/d(x, y)`` at ``(x, y)`` and the currents, shape (n_poles, 2), Wb/m, from the
        linearised nodal equations (equal to differentiating :attr:`fluxes`, without walking
        the nested solution: with a yoke ``sympy.diff`` of a flux takes a minute).

    Notes
    -----
    With a yoke or pole tips (more than one unknown node) the expressions are nested and built
    unevaluated; walk them only through their shared graph (:func:`staged`, which also renames
    symbols): ``xreplace``, ``diff``, ``sympy.cse`` and printing walk the unshared trees, which
    are exponentially larger.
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
    iron_labels: tuple[str, ...] = ()
    iron_flux_density: tuple[sp.Expr, ...] = ()
    rotor_potential_reference: str = "stator"
    flux_current_gradient: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 0))
    flux_position_gradient: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 0))
    _compiled: dict[str, Callable[..., Any]] = field(default_factory=dict, repr=False, compare=False)

    def __repr__(self) -> str:
        # Not the expressions: with a yoke their printed (unshared) form is exponentially long.
        return (f"TopologyModel(topology={self.topology.name!r}, poles={len(self.topology.poles)}, "
                f"coils={len(self.currents)}, inputs={[u.name for u in self.inputs]}, "
                f"parameters={[p.name for p in self.parameters]}, uniform={self.uniform})")

    def _fn(self, key: str) -> Callable[..., Any]:
        # Compiled on first use and kept with the model (not module state). Through staged():
        # the nodal solution is nested, and sympy.cse / lambdify would walk its unshared trees.
        if key not in self._compiled:
            if key == "figures":
                # One function for evaluate(): the five figures share the centre's solution.
                exprs = [*self.stiffness, *self.current_gain, *self.bias_force, *self.inductance,
                         *self.flux_density]
                fn = _compile(self.parameters, exprs)
                self._compiled[key] = lambda *p, fn=fn: np.array(fn(*p), dtype=float).reshape(-1)
            elif key == "force":
                self._compiled[key] = _compile((x, y, *self.inputs, *self.parameters), list(self.force))
            elif key == "force_hessian":
                H = self.force_hessian
                fn = _compile(self.parameters, list(H[0]) + list(H[1]))
                n = H[0].shape[0]
                self._compiled[key] = (lambda *p, fn=fn, n=n:
                                       tuple(np.array(fn(*p), dtype=float).reshape(2, n, n)))
            else:
                value = getattr(self, key)
                shape = value.shape if isinstance(value, sp.MatrixBase) else None
                fn = _compile(self.parameters, list(value))
                self._compiled[key] = (lambda *p, fn=fn, shape=shape:
                                       np.array(fn(*p), dtype=float).reshape(shape if shape else -1))
        return self._compiled[key]

    def evaluate(self, values: dict[str, float] | None = None) -> BearingFigures:
        """The linearisation as NumPy arrays.

        No saturation check (random or exploratory values may exceed ``B_sat``):
        :meth:`check_saturation` is this with the check.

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
        out = np.asarray(self._fn("figures")(*self._vector(values)), dtype=float)
        m, nc, n = len(self.inputs), len(self.currents), len(self.topology.poles)
        sizes = np.cumsum([4, 2 * m, 2, nc * nc])
        K, G, f0, L, B = np.split(out, sizes)
        return BearingFigures(K.reshape(2, 2), G.reshape(2, m), f0, L.reshape(nc, nc), B.reshape(n))

    def check_saturation(self, values: dict[str, float] | None = None,
                         B_sat: float | None = None) -> BearingFigures:
        """:meth:`evaluate`, refusing a bias that drives a pole (or an iron part) above ``B_sat``.

        Parameters
        ----------
        values : dict, optional
            Parameter values by name, as in :meth:`evaluate`.
        B_sat : float, optional
            Saturation flux density (T); default the topology's ``magnetic.B_sat``.

        Returns
        -------
        BearingFigures

        Raises
        ------
        ParameterError
            Some pole face's ``|B_k|`` (or a pole body's, or a yoke segment's) at bias exceeds
            ``B_sat``; the message names each such part (``poles[k]`` with its angle,
            ``poles[k].iron``, ``yoke(poles[k]-poles[l])``) and its flux density.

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
        poles[0] (90.0 deg): flux density 1.21 T at bias exceeds magnetic.B_sat = 1.2 T
        """
        fig = self.evaluate(values)
        t = self.topology
        limit = t.B_sat if B_sat is None else float(B_sat)
        what = "magnetic.B_sat" if B_sat is None else "B_sat"
        over = [(f"poles[{k}] ({t.poles[k].angle} deg)", b) for k, b in enumerate(fig.flux_density)]
        if self.iron_labels:
            iron = self._fn("iron_flux_density")(*self._vector(values))
            over += list(zip(self.iron_labels, iron))
        bad = [f"{label}: flux density {abs(b):.3g} T at bias exceeds {what} = {limit:g} T"
               for label, b in over if abs(b) > limit]
        if bad:
            raise ParameterError(f"{t.source}: {'; '.join(bad)}")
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
        Hx, Hy = self._fn("force_hessian")(*vec)
        J = np.array(self._fn("flux_jacobian")(*vec), dtype=float)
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

    Names: ``h`` (gap, m), ``mu0`` (H/m), ``k_fringe``, ``k_leak`` (factors), ``P_leak`` (the
    leakage permeance between neighbouring tips, H; only with ``magnetic.leakage_permeance``),
    ``R_yoke`` (the whole yoke ring's reluctance ``length / (mu0 mu_r area)``, 1/H; only with a
    ``[yoke]``), per pole ``A_k`` (m^2), ``N_k`` and (with a pole body) ``R_fe_k`` (1/H), per coil
    ``I_bias_c`` (A) (``k``, ``c`` 0-based positions in the file). With ``uniform=True``
    (identical poles, one bias current) the per-pole and per-coil names become the shared
    ``A``, ``N`` and ``I_bias`` (see :func:`parameter_aliases` for their long names ``gap``,
    ``pole_area``, ``turns_per_pole``, ``bias_current``).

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
    >>> list(parameter_values(load_topology("eight_pole"), uniform=True))
    ['h', 'mu0', 'k_fringe', 'k_leak', 'A', 'N', 'I_bias']
    """
    t = topology
    out: dict[str, float] = {"h": t.gap, "mu0": t.mu0, "k_fringe": t.fringing_factor,
                             "k_leak": t.leakage_factor}
    if t.leakage_permeance is not None:
        out["P_leak"] = t.leakage_permeance
    if t.yoke is not None:
        out["R_yoke"] = t.yoke.length / (t.mu0 * t.yoke.mu_r * t.yoke.area)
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


_UNITS = {"h": "m", "mu0": "H/m", "k_fringe": "1", "k_leak": "1", "P_leak": "H", "R_yoke": "1/H",
          "A": "m^2", "N": "1", "I_bias": "A", "R_fe": "1/H"}


def parameter_units(topology: Topology, uniform: bool = False) -> dict[str, str]:
    """SI unit of every parameter of :func:`parameter_values`, by symbol name, in the same order.

    Turns and factors are ``"1"``; reluctances ``"1/H"``; the leakage permeance ``"H"``.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> units = parameter_units(load_topology("three_pole"))
    >>> units["h"], units["A_0"], units["N_0"], units["I_bias_1"]
    ('m', 'm^2', '1', 'A')
    """
    out = {}
    for name in parameter_values(topology, uniform):
        base = name if name in _UNITS else name.rsplit("_", 1)[0]
        out[name] = _UNITS[base]
    return out


#: Long names of the shared parameter symbols (those of ``mancal model --json`` and of model
#: packages, without the bearing prefix), and of the per-pole and per-coil ones by their stem.
LONG_NAMES = {"h": "gap", "mu0": "mu0", "k_fringe": "fringing_factor", "k_leak": "leakage_factor",
              "P_leak": "leakage_permeance", "R_yoke": "yoke_reluctance", "A": "pole_area",
              "N": "turns_per_pole", "I_bias": "bias_current"}
_LONG_STEMS = {"A": "pole_area", "N": "turns", "I_bias": "bias_current", "R_fe": "iron_reluctance"}


def parameter_aliases(topology: Topology, uniform: bool = False) -> dict[str, str]:
    """Long names of the model's parameter symbols: ``{long name: symbol name}``, every parameter.

    The long names are the topology's parameter names as a model package and ``mancal model
    --json`` write them (:data:`LONG_NAMES`; per pole ``pole_area_k``, ``turns_k``,
    ``iron_reluctance_k``, per coil ``bias_current_c``), so an expression in them (a claim) can be
    turned into one in the model's symbols and back.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> parameter_aliases(load_topology("eight_pole"), uniform=True)
    {'gap': 'h', 'mu0': 'mu0', 'fringing_factor': 'k_fringe', 'leakage_factor': 'k_leak',
     'pole_area': 'A', 'turns_per_pole': 'N', 'bias_current': 'I_bias'}
    >>> list(parameter_aliases(load_topology("three_pole")))[4:7]
    ['pole_area_0', 'turns_0', 'pole_area_1']
    """
    out = {}
    for name in parameter_values(topology, uniform):    # refuses differing poles with uniform
        if name in LONG_NAMES:
            out[LONG_NAMES[name]] = name
        else:
            stem, k = name.rsplit("_", 1)
            out[f"{_LONG_STEMS[stem]}_{k}"] = name
    return out


def parameter_figure(topology: Topology) -> dict[str, float]:
    """The ``parameters`` figure of a bearing: every numeric parameter of the topology by name (SI).

    Keys, in this order:

    - ``gap`` (m), ``B_sat`` (T), ``mu0`` (H/m), ``fringing_factor``, ``leakage_factor`` and,
      when the file has them, ``leakage_permeance`` (H), ``yoke_length`` (m), ``yoke_area``
      (m^2), ``yoke_mu_r``;
    - when all poles have one face area: ``pole_area`` (m^2); one number of turns:
      ``turns_per_pole``; when all coils have one bias: ``bias_current`` (A); when all poles
      have identical bodies:
      ``pole_iron_length``, ``pole_iron_area``, ``pole_iron_mu_r``;
    - always, each pole's and coil's own: ``poles[k].area``, ``poles[k].turns``,
      ``poles[k].iron.length`` / ``.area`` / ``.mu_r`` and ``coils[c].bias``, named like the
      file's keys.

    Pole angles, polarities and control coefficients are the topology's structure (exact
    numbers in the derivation, not parameters); they are not listed.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> fig = parameter_figure(load_topology("eight_pole"))
    >>> fig["gap"], fig["pole_area"], fig["turns_per_pole"], fig["bias_current"], fig["B_sat"]
    (0.0005, 0.0008, 120.0, 2.0, 1.2)
    >>> fig["poles[3].turns"], fig["coils[1].bias"]
    (120.0, 2.0)
    """
    t = topology
    out: dict[str, float] = {"gap": t.gap, "B_sat": t.B_sat, "mu0": t.mu0,
                             "fringing_factor": t.fringing_factor, "leakage_factor": t.leakage_factor}
    if t.leakage_permeance is not None:
        out["leakage_permeance"] = t.leakage_permeance
    if t.yoke is not None:
        out.update(yoke_length=t.yoke.length, yoke_area=t.yoke.area, yoke_mu_r=t.yoke.mu_r)
    if len({p.area for p in t.poles}) == 1:
        out["pole_area"] = t.poles[0].area
    if len({p.turns for p in t.poles}) == 1:
        out["turns_per_pole"] = t.poles[0].turns
    if len({c.bias for c in t.coils}) == 1:
        out["bias_current"] = t.coils[0].bias
    irons = {p.iron for p in t.poles}
    if len(irons) == 1 and t.poles[0].iron is not None:
        iron = t.poles[0].iron
        out.update(pole_iron_length=iron.length, pole_iron_area=iron.area, pole_iron_mu_r=iron.mu_r)
    for k, pole in enumerate(t.poles):
        out[f"poles[{k}].area"] = pole.area
        out[f"poles[{k}].turns"] = pole.turns
        if pole.iron is not None:
            out[f"poles[{k}].iron.length"] = pole.iron.length
            out[f"poles[{k}].iron.area"] = pole.iron.area
            out[f"poles[{k}].iron.mu_r"] = pole.iron.mu_r
    for c, coil in enumerate(t.coils):
        out[f"coils[{c}].bias"] = coil.bias
    return out


def _exact(value: float) -> sp.Expr:
    """A file's number as an exact rational (its decimal value), so that angles like 22.5
    degrees give ``cos(pi/8)`` and integer coefficients stay integers."""
    return sp.Rational(repr(float(value)))


def _raw(func, args) -> sp.Expr:
    """An unevaluated node built without SymPy's cache.

    ``Add(..., evaluate=False)`` and ``Pow`` go through SymPy's global cache, whose lookup
    compares the new node with earlier ones of equal hash: a second derivation of the same
    network builds equal but distinct nested trees, and comparing those walks them unshared
    (exponential). Plain arithmetic nodes are made directly; other functions (``cos`` of an
    angle) have small arguments and take the normal route.
    """
    if func is sp.Add or func is sp.Mul:
        return func._from_args(tuple(args), is_commutative=True)
    if func is sp.Pow:
        obj = sp.Expr.__new__(sp.Pow, *args)
        obj.is_commutative = True
        return obj
    return func(*args, evaluate=False)


class _Ops:
    """Arithmetic for the nodal solution, evaluated (``lazy=False``) or not (``lazy=True``).

    SymPy's evaluation of a product or sum queries the assumptions of its arguments, and for
    the nested expressions of a network with more than one unknown node (a yoke, pole tips)
    those queries cost most of the derivation (seconds for an 8-pole yoke). Unevaluated
    ``Add``/``Mul``/``Pow`` nodes are built in constant time; they are exact, share their
    subexpressions, and :func:`sympy.cse` (with ``order="none"``), :func:`sympy.lambdify` and
    :func:`sympy.simplify` take them as they are. The star (one unknown) stays evaluated: its
    expressions are short and read as closed forms.
    """

    def __init__(self, lazy: bool):
        self.lazy = lazy

    def add(self, terms) -> sp.Expr:
        terms = [t for t in terms if t != 0]
        if not terms:
            return sp.Integer(0)
        if len(terms) == 1:
            return terms[0]
        return _raw(sp.Add, terms) if self.lazy else sp.Add(*terms)

    def mul(self, *factors) -> sp.Expr:
        kept = []
        for f in factors:
            if f == 0:
                return sp.Integer(0)
            if f != 1:
                kept.append(sp.sympify(f))
        if not kept:
            return sp.Integer(1)
        if len(kept) == 1:
            return kept[0]
        return _raw(sp.Mul, kept) if self.lazy else sp.Mul(*kept)

    def neg(self, a) -> sp.Expr:
        a = sp.sympify(a)
        return -a if (a.is_Number or not self.lazy) else self.mul(sp.Integer(-1), a)

    def sub(self, a, b) -> sp.Expr:
        return self.add([a, self.neg(b)]) if b != 0 else a

    def inv(self, b) -> sp.Expr:
        b = sp.sympify(b)
        return 1 / b if (b.is_Number or not self.lazy) else _raw(sp.Pow, (b, sp.Integer(-1)))

    def div(self, a, b) -> sp.Expr:
        return self.mul(a, self.inv(b))

    def sq(self, a) -> sp.Expr:
        return a ** 2 if not self.lazy else _raw(sp.Pow, (a, sp.Integer(2)))

    def dot(self, coeffs, values) -> sp.Expr:
        return self.add([self.mul(c, v) for c, v in zip(coeffs, values) if c != 0 and v != 0])


def staged(exprs, prefix: str = "_t", rename: dict | None = None
           ) -> tuple[tuple[tuple[sp.Symbol, sp.Expr], ...], list[sp.Expr]]:
    """Common subexpressions of nested expressions, in time linear in their shared size.

    Every compound subexpression used more than once (counted over the distinct nodes of the
    expressions' graph) becomes an intermediate symbol, in dependency order. Unlike
    :func:`sympy.cse`, this never walks the unshared trees, which for a nodal solution with a
    yoke are exponentially larger than the graph (``sympy.cse`` orders and sign-normalizes
    sums by walking them). Deterministic: the order of first use.

    Parameters
    ----------
    exprs : sequence of sympy.Expr
    prefix : str
        Names of the intermediates: ``prefix0``, ``prefix1``, ... (choose one that no parameter
        or input uses).
    rename : dict, optional
        Atoms (symbols) to replace on the way (``xreplace`` would walk the unshared trees).

    Returns
    -------
    assignments : tuple of (Symbol, Expr)
        Each expression in the original free symbols and earlier intermediates.
    outputs : list of sympy.Expr
        ``exprs`` in the intermediates.

    Examples
    --------
    >>> a, b = sp.symbols("a b")
    >>> s = sp.cos(a + b)
    >>> staged([s**2 + 1, 2 * s])
    (((_t0, cos(a + b)),), [_t0**2 + 1, 2*_t0])
    """
    exprs = [sp.sympify(e) for e in exprs]
    parents: dict[sp.Basic, int] = {}
    order: list[sp.Basic] = []          # post-order of the distinct nodes
    seen: set[sp.Basic] = set()
    for root in exprs:
        parents[root] = parents.get(root, 0) + 1
        stack = [(root, False)]
        while stack:
            node, done = stack.pop()
            if done:
                order.append(node)
                continue
            if node in seen:
                continue
            seen.add(node)
            stack.append((node, True))
            for arg in reversed(node.args):
                parents[arg] = parents.get(arg, 0) + 1
                if arg not in seen:
                    stack.append((arg, False))
    new: dict[sp.Basic, sp.Basic] = {}
    assignments: list[tuple[sp.Symbol, sp.Expr]] = []
    for node in order:
        if not node.args:
            new[node] = rename.get(node, node) if rename else node
            continue
        args = [new[a] for a in node.args]
        rebuilt = node if all(n is o for n, o in zip(args, node.args)) else _raw(node.func, args)
        if parents.get(node, 0) > 1 and not isinstance(node, (sp.Symbol, sp.Number)) and \
                not (isinstance(node, sp.Mul) and len(node.args) == 2 and node.args[0] == -1
                     and not node.args[1].args):
            sym = sp.Symbol(f"{prefix}{len(assignments)}", real=True)
            assignments.append((sym, rebuilt))
            new[node] = sym
        else:
            new[node] = rebuilt
    return tuple(assignments), [new[e] for e in exprs]


def substitute(exprs, mapping: dict) -> list[sp.Expr]:
    """``xreplace`` of atoms over the shared graph of the expressions (each node rebuilt once).

    ``expr.xreplace`` rebuilds every occurrence of a shared subexpression again: exponential
    for the nested nodal solution of a network with a yoke. The rebuilt nodes stay unevaluated.

    Examples
    --------
    >>> a, b, c = sp.symbols("a b c")
    >>> substitute([sp.cos(a + b) ** 2, a * b], {a: c})
    [cos(b + c)**2, b*c]
    """
    new: dict[sp.Basic, sp.Basic] = {}

    def rebuild(root: sp.Basic) -> sp.Basic:
        stack = [(root, False)]
        while stack:
            node, done = stack.pop()
            if node in new:
                continue
            if not node.args:
                new[node] = mapping.get(node, node)
            elif done:
                args = [new[a] for a in node.args]
                new[node] = node if all(n is o for n, o in zip(args, node.args)) else _raw(node.func, args)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in new)
        return new[root]

    return [rebuild(sp.sympify(e)) for e in exprs]


def _compile(args, exprs) -> Callable[..., Any]:
    """A NumPy function of ``args`` returning the list ``exprs`` (through :func:`staged`)."""
    from sympy.printing.numpy import NumPyPrinter

    names = {a: sp.Symbol(f"_a{i}") for i, a in enumerate(args)}
    steps, outs = staged(exprs, rename=names)
    printer = NumPyPrinter({"fully_qualified_modules": True, "order": "none"})
    lines = [f"def _f({', '.join(str(v) for v in names.values())}):"]
    lines += [f"    {sym} = {printer.doprint(e)}" for sym, e in steps]
    lines.append(f"    return [{', '.join(printer.doprint(e) for e in outs)}]")
    scope: dict[str, Any] = {"numpy": np}
    exec(compile("\n".join(lines), "<mancal.derive.topology>", "exec"), scope)   # noqa: S102
    return scope["_f"]


class _Elimination:
    """Gaussian elimination of a symmetric positive definite nodal matrix, kept for several
    right-hand sides.

    ``K`` is given as ``{(i, j): expr}`` (both triangles, structural zeros absent). No pivoting:
    the pivots of a connected network's grounded Laplacian are positive. Nothing is expanded or
    simplified; the results share their subexpressions.
    """

    def __init__(self, n: int, K: dict[tuple[int, int], sp.Expr], ops: _Ops):
        rows: list[dict[int, sp.Expr]] = [dict() for _ in range(n)]
        for (i, j), v in K.items():
            rows[i][j] = v
        self.n, self.ops = n, ops
        self.mult: list[dict[int, sp.Expr]] = [dict() for _ in range(n)]   # i -> {k: m_ik}
        for k in range(n):
            piv = rows[k][k]
            for i in [i for i in rows[k] if i > k]:
                m_ik = ops.div(rows[i][k], piv)
                self.mult[i][k] = m_ik
                for j, v in rows[k].items():
                    if j > k:
                        rows[i][j] = ops.sub(rows[i].get(j, sp.Integer(0)), ops.mul(m_ik, v))
                del rows[i][k]
        self.upper = rows            # row k: the pivot at k and U_kj for j > k

    def solve(self, rhs: list[sp.Expr]) -> list[sp.Expr]:
        ops = self.ops
        b = list(rhs)
        for i in range(self.n):
            for k, m_ik in self.mult[i].items():
                if b[k] != 0:
                    b[i] = ops.sub(b[i], ops.mul(m_ik, b[k]))
        v: list[sp.Expr] = [sp.Integer(0)] * self.n
        for k in reversed(range(self.n)):
            acc = ops.add([b[k]] + [ops.neg(ops.mul(u, v[j])) for j, u in self.upper[k].items()
                                    if j > k and v[j] != 0])
            v[k] = ops.div(acc, self.upper[k][k]) if acc != 0 else sp.Integer(0)
        return v


@dataclass
class _Branch:
    a: int | None          # node the flux leaves (None: the reference node)
    b: int | None          # node it enters
    R: sp.Expr | None      # reluctance (1/H); None for the leakage branches (given as P)
    P: sp.Expr             # permeance (H) = 1/R
    E: tuple[sp.Expr, ...]  # MMF driving a -> b per unit coil current (A/A), one per coil
    gap: int | None = None  # the pole whose gap this branch crosses
    label: str = ""
    area: sp.Expr | None = None   # cross-section for the iron flux density (m^2)


def _network(t: Topology, syms: dict[str, sp.Expr], moving: bool) -> tuple[int, list[_Branch], int, str]:
    """The nodes and branches of the topology's network (see the module docstring).

    With ``moving`` the gaps depend on ``x, y``; otherwise they are at the centre. Returns the
    number of unknown node potentials, the branches, the rotor's node and the reference's name.
    """
    n_coils = len(t.coils)
    neigh = t.neighbours()
    order = [k for k, _, _ in neigh]
    tips = _tips(t)
    nodes: dict[str, int] = {}

    def node(name: str) -> int:
        nodes[name] = len(nodes)
        return nodes[name]

    root: dict[int, int | None] = {}
    tip: dict[int, int] = {}
    for k in order:                 # around the stator, so the elimination's fill stays local
        if k in tips:
            tip[k] = node(f"tip{k}")
        root[k] = node(f"root{k}") if (t.yoke is not None and k != order[0]) else None
    rotor = node("rotor")
    reference = f"poles[{order[0]}] root" if t.yoke is not None else "stator"

    def unit(k: int) -> tuple[sp.Expr, ...]:
        # The pole's MMF per unit current of each coil: s_k N_k on its own coil.
        c = t.coil_index(t.poles[k].coil)
        return tuple(t.poles[k].polarity * syms[f"N_{k}"] if j == c else sp.Integer(0)
                     for j in range(n_coils))

    zero = tuple(sp.Integer(0) for _ in range(n_coils))
    branches: list[_Branch] = []
    tip_at: dict[int, tuple[int | None, tuple[sp.Expr, ...]]] = {}   # tip = node + offset MMF
    for k, pole in enumerate(t.poles):
        R_gap = _gap(pole, syms, moving) / (syms["mu0"] * syms["k_fringe"] * syms[f"A_{k}"])
        area_fe = _exact(pole.iron.area) if pole.iron is not None else None
        if k in tip:
            # Pole body (root -> tip, carrying the MMF) and gap (tip -> rotor) as two branches.
            R_fe = syms[f"R_fe_{k}"]
            branches.append(_Branch(root[k], tip[k], R_fe, 1 / R_fe, unit(k), label=f"poles[{k}].iron",
                                    area=area_fe))
            branches.append(_Branch(tip[k], rotor, R_gap, 1 / R_gap, zero, gap=k))
            tip_at[k] = (tip[k], zero)
        else:
            R = R_gap + syms[f"R_fe_{k}"] if pole.iron is not None else R_gap
            branches.append(_Branch(root[k], rotor, R, 1 / R, unit(k), gap=k,
                                    label=f"poles[{k}].iron" if pole.iron is not None else "",
                                    area=area_fe))
            tip_at[k] = (root[k], unit(k))
    if t.yoke is not None:
        for k, l, spacing in neigh:
            R = syms["R_yoke"] * _exact(spacing) / 360
            branches.append(_Branch(root[k], root[l], R, 1 / R, zero, label=f"yoke(poles[{k}]-poles[{l}])",
                                    area=_exact(t.yoke.area)))
    if t.leakage_permeance is not None:
        for k, l, _ in neigh:
            (na, oa), (nb, ob) = tip_at[k], tip_at[l]
            branches.append(_Branch(na, nb, None, syms["P_leak"], tuple(p - q for p, q in zip(oa, ob))))
    return len(nodes), branches, rotor, reference


def _gap(pole, syms: dict[str, sp.Expr], moving: bool) -> sp.Expr:
    th = _exact(pole.angle) * sp.pi / 180
    return syms["h"] - (x * sp.cos(th) + y * sp.sin(th)) if moving else syms["h"]


def _laplacian(n: int, branches: list[_Branch], ops: _Ops) -> dict[tuple[int, int], sp.Expr]:
    """The grounded nodal matrix ``K = sum_j P_j (e_a - e_b)(e_a - e_b)'`` as ``{(i, j): expr}``."""
    terms: dict[tuple[int, int], list[sp.Expr]] = {}
    for br in branches:
        if br.a == br.b:
            continue            # both ends on the reference: no unknown potential involved
        ends = [(i, s) for i, s in ((br.a, 1), (br.b, -1)) if i is not None]
        for i, si in ends:
            for j, sj in ends:
                terms.setdefault((i, j), []).append(br.P if si * sj > 0 else ops.neg(br.P))
    return {key: ops.add(v) for key, v in terms.items()}


def _injection(n: int, branches: list[_Branch], sources: list[sp.Expr], ops: _Ops) -> list[sp.Expr]:
    """Right-hand side ``-sum_j w_j (e_a - e_b)`` for branch flux sources ``w_j`` (Wb)."""
    terms: list[list[sp.Expr]] = [[] for _ in range(n)]
    for br, w in zip(branches, sources):
        if w == 0 or br.a == br.b:
            continue
        if br.a is not None:
            terms[br.a].append(ops.neg(w))
        if br.b is not None:
            terms[br.b].append(w)
    return [ops.add(v) for v in terms]


def _drop(br: _Branch, V: list[sp.Expr], ops: _Ops) -> sp.Expr:
    """``V_a - V_b`` across a branch."""
    va = V[br.a] if br.a is not None else sp.Integer(0)
    vb = V[br.b] if br.b is not None else sp.Integer(0)
    return ops.sub(va, vb)


def _unit_solutions(n: int, branches: list[_Branch], n_coils: int,
                    ops: _Ops) -> tuple[list[list[sp.Expr]], list[list[sp.Expr]], _Elimination]:
    """Per coil ``c`` (unit current, others zero): the node potentials and the MMF across
    every branch's reluctance, ``D[j][c] = V_a - V_b + E_jc`` (so ``Phi_j = P_j sum_c D[j][c] i_c``)."""
    elim = _Elimination(n, _laplacian(n, branches, ops), ops)
    Vs, D = [], [[sp.Integer(0)] * n_coils for _ in branches]
    for c in range(n_coils):
        V = elim.solve(_injection(n, branches, [ops.mul(br.P, br.E[c]) for br in branches], ops))
        Vs.append(V)
        for j, br in enumerate(branches):
            D[j][c] = ops.add([_drop(br, V, ops), br.E[c]])
    return Vs, D, elim


def _tips(t: Topology) -> set[int]:
    """Poles whose tip is a node of its own (a pole body and leakage both present)."""
    if t.leakage_permeance is None:
        return set()
    return {k for k, p in enumerate(t.poles) if p.iron is not None}


def derive_topology(topology: Topology, uniform: bool = False, simplify: bool = False,
                    check: bool = True) -> TopologyModel:
    """Derive a topology's model from its reluctance network (see the module docstring).

    Parameters
    ----------
    topology : Topology
    uniform : bool
        One symbol each for the pole area ``A``, the turns ``N`` and the bias ``I_bias`` (all
        poles identical, one bias): the closed forms are then short enough to read.
    simplify : bool
        Cancel and factor the centre/bias expressions (readable closed forms). Off by default:
        the numeric evaluation and the generated code do not need it, and with distinct symbols
        per pole (or a yoke) the factorization is slow.
    check : bool
        Check the file's bias point (:func:`check_operating_point`: saturation refused, a
        non-equilibrium centre warned). ``False`` derives a network only to explore it at other
        values (:meth:`TopologyModel.evaluate`).

    Returns
    -------
    TopologyModel

    Raises
    ------
    ArgumentError
        ``uniform=True`` for a topology whose poles or biases differ.
    ParameterError
        With ``check``: the bias drives a pole or an iron part above ``magnetic.B_sat``.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> model = derive_topology(load_topology("eight_pole"))
    >>> model.stiffness.shape, model.current_gain.shape, model.inductance.shape
    ((2, 2), (2, 2), (4, 4))
    >>> model.rotor_potential_reference
    'stator'
    """
    t = topology
    names = list(parameter_values(t, uniform))
    syms = {n: sp.Symbol(n, positive=True) if not n.startswith("I_bias") else sp.Symbol(n, real=True)
            for n in names}
    if uniform:
        # Every pole and coil refers to the shared symbols.
        for k in range(len(t.poles)):
            syms[f"A_{k}"], syms[f"N_{k}"] = syms["A"], syms["N"]
        for c in range(len(t.coils)):
            syms[f"I_bias_{c}"] = syms["I_bias"]
    mu0, k_f, k_l = syms["mu0"], syms["k_fringe"], syms["k_leak"]
    inputs = tuple(sp.Symbol(u, real=True) for u in t.inputs)
    currents = tuple(sp.Symbol(f"i_{c}", real=True) for c in range(len(t.coils)))
    nc, m, n_poles = len(currents), len(inputs), len(t.poles)
    C = [[_exact(cj) for cj in coil.control] for coil in t.coils]
    bias = [syms[f"I_bias_{c}"] for c in range(nc)]
    law = tuple(bias[c] + sum((C[c][j] * inputs[j] for j in range(m)), sp.Integer(0)) for c in range(nc))

    def tidy(expr: sp.Expr) -> sp.Expr:
        return sp.factor(sp.cancel(expr)) if simplify else expr

    # -- the moving rotor: fluxes, co-energy, force, linkages as functions of x, y, currents
    n_nodes, branches, rotor, reference = _network(t, syms, moving=True)
    ops = _Ops(lazy=n_nodes > 1)
    lin = ops.dot
    Vs, D, elim = _unit_solutions(n_nodes, branches, nc, ops)
    gap_branch = {br.gap: j for j, br in enumerate(branches) if br.gap is not None}
    # g_rk = -dR_k/dq_r: the gap shortens by q . (cos, sin) of the pole axis.
    grad_R = []
    for k, pole in enumerate(t.poles):
        th = _exact(pole.angle) * sp.pi / 180
        grad_R.append((sp.cos(th) / (mu0 * k_f * syms[f"A_{k}"]), sp.sin(th) / (mu0 * k_f * syms[f"A_{k}"])))
    J_q = [[ops.mul(branches[j].P, D[j][c]) for c in range(nc)] for j in range(len(branches))]  # Phi = J_q i
    phi_i = [lin(J_q[j], currents) for j in range(len(branches))]
    phi_u = [lin(J_q[j], law) for j in range(len(branches))]
    fluxes = tuple(phi_i[gap_branch[k]] for k in range(n_poles))
    V = lin([Vs[c][rotor] for c in range(nc)], currents)
    W = ops.mul(sp.Rational(1, 2), ops.add([ops.mul(lin(br.E, currents), phi_i[j])
                                             for j, br in enumerate(branches)]))
    force = tuple(ops.mul(sp.Rational(1, 2), ops.add([ops.mul(ops.sq(phi_u[gap_branch[k]]), grad_R[k][r])
                                                       for k in range(n_poles)]))
                  for r in range(2))
    # Gradients of the gap fluxes at (x, y), without differentiating the nested solution:
    # dPhi/di is J_q; dPhi/dq follows from the linearised nodal equations, as at the centre.
    d_i = [lin(D[j], currents) for j in range(len(branches))]        # MMF across each branch
    dq_cols = []
    for s_ in range(2):
        dP = [ops.mul(ops.sq(br.P), grad_R[br.gap][s_]) if br.gap is not None else sp.Integer(0)
              for br in branches]
        dV = elim.solve(_injection(n_nodes, branches, [ops.mul(dp, d) for dp, d in zip(dP, d_i)], ops))
        dq_cols.append([ops.add([ops.mul(dP[j], d_i[j]), ops.mul(branches[j].P, _drop(branches[j], dV, ops))])
                        for j in (gap_branch[k] for k in range(n_poles))])
    flux_di = sp.Matrix(n_poles, nc, lambda k, c: J_q[gap_branch[k]][c])
    flux_dq = sp.Matrix(n_poles, 2, lambda k, s_: dq_cols[s_][k])
    linkages = tuple(ops.mul(k_l, ops.add([ops.mul(br.E[c], phi_i[j]) for j, br in enumerate(branches)
                                           if br.E[c] != 0])) for c in range(nc))

    # -- the centre: one elimination at x = y = 0 serves every coefficient
    n0, br0, _, _ = _network(t, syms, moving=False)
    _, D0, elim0 = _unit_solutions(n0, br0, nc, ops)
    J0 = [[ops.mul(br0[j].P, D0[j][c]) for c in range(nc)] for j in range(len(br0))]
    d0 = [lin(D0[j], bias) for j in range(len(br0))]          # MMF across each branch at bias
    phi0 = [ops.mul(br0[j].P, d0[j]) for j in range(len(br0))]
    gap0 = [next(j for j, br in enumerate(br0) if br.gap == k) for k in range(n_poles)]
    # dPhi/dq_s: the gap permeances move (dP = P^2 g_s), the potentials follow from
    # K0 dV = -sum_j dP_j d0_j (e_a - e_b).
    dphi = []
    for s_ in range(2):
        dP = [ops.mul(ops.sq(br.P), grad_R[br.gap][s_]) if br.gap is not None else sp.Integer(0) for br in br0]
        dV = elim0.solve(_injection(n0, br0, [ops.mul(dp, d) for dp, d in zip(dP, d0)], ops))
        dphi.append([ops.add([ops.mul(dP[j], d0[j]), ops.mul(br.P, _drop(br, dV, ops))])
                     for j, br in enumerate(br0)])
    stiffness = sp.Matrix(2, 2, lambda r, s_: tidy(ops.add([ops.mul(phi0[gap0[k]], dphi[s_][gap0[k]], grad_R[k][r])
                                                           for k in range(n_poles)])))
    JC = [[lin([J0[gap0[k]][c] for c in range(nc)], [C[c][j] for c in range(nc)]) for j in range(m)]
          for k in range(n_poles)]
    gain = sp.Matrix(2, m, lambda r, j: tidy(ops.add([ops.mul(phi0[gap0[k]], JC[k][j], grad_R[k][r])
                                                     for k in range(n_poles)])))
    f0 = sp.Matrix(2, 1, lambda r, _: tidy(ops.mul(sp.Rational(1, 2), ops.add(
        [ops.mul(ops.sq(phi0[gap0[k]]), grad_R[k][r]) for k in range(n_poles)]))))
    L = [[ops.mul(k_l, ops.add([ops.mul(br.E[a], J0[j][b]) for j, br in enumerate(br0) if br.E[a] != 0]))
          for b in range(nc)] for a in range(nc)]
    # L is symmetric (reciprocity); averaging makes the evaluated matrix exactly symmetric.
    inductance = sp.Matrix(nc, nc, lambda a, b: tidy(L[a][b] if a == b else
                                                     ops.mul(sp.Rational(1, 2), ops.add([L[a][b], L[b][a]]))))
    density = tuple(tidy(ops.div(phi0[gap0[k]], syms[f"A_{k}"])) for k in range(n_poles))
    jac = sp.Matrix(n_poles, nc, lambda k, c: tidy(J0[gap0[k]][c]))
    # The centre force as a quadratic form in the currents (virtual work, Phi = J i):
    # H_r = sum_k g_rk J_k' J_k.
    hessian = tuple(sp.Matrix(nc, nc, lambda a, b, r=r: tidy(ops.add([ops.mul(grad_R[k][r], jac[k, a], jac[k, b])
                                                                      for k in range(n_poles)])))
                    for r in range(2))
    iron = [(br.label, tidy(ops.div(phi0[j], br.area))) for j, br in enumerate(br0) if br.area is not None]

    model = TopologyModel(
        topology=t, parameters=tuple(syms[n] for n in names), inputs=inputs, currents=currents,
        current_law=law, gaps=tuple(_gap(p, syms, True) for p in t.poles),
        reluctances=tuple(branches[gap_branch[k]].R if k not in _tips(t)
                          else branches[gap_branch[k]].R + syms[f"R_fe_{k}"] for k in range(n_poles)),
        mmfs=tuple(t.poles[k].polarity * syms[f"N_{k}"] * currents[t.coil_index(t.poles[k].coil)]
                   for k in range(n_poles)),
        rotor_potential=V, fluxes=fluxes, coenergy=W, force=force, stiffness=stiffness,
        current_gain=gain, bias_force=f0, flux_linkages=linkages, inductance=inductance,
        flux_density=density, force_hessian=hessian, flux_jacobian=jac, uniform=uniform,
        iron_labels=tuple(lbl for lbl, _ in iron), iron_flux_density=tuple(e for _, e in iron),
        rotor_potential_reference=reference, flux_current_gradient=flux_di,
        flux_position_gradient=flux_dq)
    if check:
        check_operating_point(model)
    return model


def check_operating_point(model: TopologyModel) -> BearingFigures:
    """Check the bias point a topology file describes: below saturation, and an equilibrium or not.

    Every derivation runs it (:func:`derive_topology`), so that ``mancal derive --topology``
    refuses what ``mancal model`` would refuse later.

    Parameters
    ----------
    model : TopologyModel

    Returns
    -------
    BearingFigures
        The figures at the file's values.

    Raises
    ------
    ParameterError
        A pole face or iron part above ``magnetic.B_sat`` at bias (:meth:`TopologyModel.check_saturation`);
        the message names the file, the parts and the ``coils[k].bias`` keys that drive them.

    Warns
    -----
    ParameterWarning
        The bias currents pull the centred rotor (more than :data:`EQUILIBRIUM_TOLERANCE` of
        the pole pulls): the linear model is about a point that is not an equilibrium.

    Examples
    --------
    >>> import warnings
    >>> from mancal.model.topology import load_topology
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     fig = derive_topology(load_topology("three_pole"))
    >>> print(str(caught[0].message).split(": ", 1)[1][:62])
    the bias currents pull the centred rotor with 115.8 N (f_x = 0
    """
    t = model.topology
    try:
        fig = model.check_saturation()
    except ParameterError as exc:
        biases = ", ".join(f"coils[{c}].bias = {coil.bias:g} A" for c, coil in enumerate(t.coils))
        raise ParameterError(f"{exc} (the bias currents {biases}; lower them, or raise magnetic.B_sat if "
                             "the iron allows)") from None
    pulls = sum(float(b) ** 2 * p.area / (2.0 * t.mu0) for b, p in zip(fig.flux_density, t.poles))
    force = float(np.hypot(*fig.bias_force))
    if force > EQUILIBRIUM_TOLERANCE * pulls:
        fx, fy = (float(v) for v in fig.bias_force)
        warnings.warn(f"{t.source}: the bias currents pull the centred rotor with {force:.4g} N (f_x = {fx:.4g} N, "
                      f"f_y = {fy:.4g} N): the centre is not an equilibrium, and the linear model (stiffness, "
                      "current gain) is about a non-equilibrium point; something else (the rotor's weight, a "
                      "constant control current) must carry that force", ParameterWarning, stacklevel=3)
    return fig

