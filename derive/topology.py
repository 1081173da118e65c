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
:meth:`TopologyModel.evaluate` (NumPy, through :func:`~mancal.derive.dag.compile_numpy`, whose
common subexpressions are found over the expressions' shared graph).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import sympy as sp

from mancal.errors import ArgumentError, ParameterError, ParameterWarning
from mancal.model.bearing_report import load_capacity as _capacity_search
from mancal.model.topology import Topology

from .dag import GraphOps, compile_numpy, staged, substitute
from .exact import exact_rational
from .nodal import (Branch, Elimination, drop, gap, injection, network, network_symbols, tip_poles,
                    unit_solutions, x, y)
from .parameters import (LONG_NAMES, parameter_aliases, parameter_figure, parameter_units,
                         parameter_values)

__all__ = ["TopologyModel", "BearingFigures", "derive_topology", "check_operating_point",
           "EQUILIBRIUM_TOLERANCE", "parameter_values", "parameter_units", "parameter_figure",
           "parameter_aliases", "LONG_NAMES", "staged", "substitute", "x", "y"]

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
    network_linkages : tuple of sympy.Expr
        ``sum_j (dE_j/di_c) Phi_j``: the flux the network links with each coil (Wb-turns), in
        ``x, y``, the currents and the parameters, without the leakage factor ``k_l``
        (``flux_linkages = k_l network_linkages``). The co-energy's current gradient
        ``dW'/di_c``: by the symmetry of its second derivatives, ``d network_linkages/dq``
        is the transposed current gradient of :attr:`force` (reciprocity).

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
    network_linkages: tuple[sp.Expr, ...] = ()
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
                fn = compile_numpy(self.parameters, exprs)
                self._compiled[key] = lambda *p, fn=fn: np.array(fn(*p), dtype=float).reshape(-1)
            elif key == "force":
                self._compiled[key] = compile_numpy((x, y, *self.inputs, *self.parameters), list(self.force))
            elif key == "force_hessian":
                H = self.force_hessian
                fn = compile_numpy(self.parameters, list(H[0]) + list(H[1]))
                n = H[0].shape[0]
                self._compiled[key] = (lambda *p, fn=fn, n=n:
                                       tuple(np.array(fn(*p), dtype=float).reshape(2, n, n)))
            else:
                value = getattr(self, key)
                shape = value.shape if isinstance(value, sp.MatrixBase) else None
                fn = compile_numpy(self.parameters, list(value))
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
        The search is :func:`mancal.model.bearing_report.load_capacity`'s, on the model's exact
        quadratic form and flux Jacobian.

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
        t = self.topology
        if not self.inputs:
            raise ArgumentError("load_capacity: the topology has no control inputs")
        vec = self._vector(values)
        H = np.stack(self._fn("force_hessian")(*vec))          # f_r = 1/2 i' H_r i
        J = np.array(self._fn("flux_jacobian")(*vec), dtype=float)
        vals = dict(zip((p.name for p in self.parameters), vec))
        bias = np.array([vals[f"I_bias_{c}"] if not self.uniform else vals["I_bias"]
                         for c in range(len(t.coils))])
        area = np.array([vals[f"A_{k}"] if not self.uniform else vals["A"] for k in range(len(t.poles))])
        C = np.array([c.control for c in t.coils], dtype=float)
        D = J / area[:, None]                     # B = D i
        # The search itself is the runtime's (model packages use it on their generated functions).
        return _capacity_search(lambda i: 0.5 * np.einsum("a,rab,b->r", i, H, i), lambda i: D @ i, bias, C,
                                t.B_sat, directions=directions, starts=starts, seed=seed)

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


@dataclass(frozen=True)
class _DerivationSymbols:
    """The symbols of one derivation and the coil currents' law.

    Attributes
    ----------
    names : tuple of str
        The parameter names (:func:`parameter_values`), in the model's order.
    syms : dict
        Parameter symbols by name (:func:`~mancal.derive.nodal.network_symbols`).
    inputs, currents : tuple of sympy.Symbol
        Control inputs ``u_j`` and coil currents ``i_c``.
    control : tuple of tuple of sympy.Rational
        ``C[c][j]``, the exact control coefficients of each coil.
    bias : tuple of sympy.Symbol
        Each coil's bias-current symbol.
    law : tuple of sympy.Expr
        Each coil's current ``bias + sum_j C[c][j] u_j``.
    """

    names: tuple[str, ...]
    syms: dict[str, sp.Symbol]
    inputs: tuple[sp.Symbol, ...]
    currents: tuple[sp.Symbol, ...]
    control: tuple[tuple[sp.Expr, ...], ...]
    bias: tuple[sp.Symbol, ...]
    law: tuple[sp.Expr, ...]


@dataclass(frozen=True)
class _MovingRotor:
    """The network at rotor displacement ``(x, y)``: what :class:`TopologyModel` keeps of it.

    ``ops`` is the arithmetic of the derivation (lazy for more than one unknown node),
    ``branches`` and ``gap_branch`` (pole -> branch index) the moving network's.
    """

    ops: GraphOps
    branches: tuple[Branch, ...]
    gap_branch: dict[int, int]
    reference: str
    rotor_potential: sp.Expr
    fluxes: tuple[sp.Expr, ...]
    coenergy: sp.Expr
    force: tuple[sp.Expr, sp.Expr]
    flux_linkages: tuple[sp.Expr, ...]
    flux_current_gradient: sp.Matrix
    flux_position_gradient: sp.Matrix
    network_linkages: tuple[sp.Expr, ...]


@dataclass(frozen=True)
class _CentreFigures:
    """The linearisation at the centre and bias (symbolic; see :class:`TopologyModel`)."""

    stiffness: sp.Matrix
    current_gain: sp.Matrix
    bias_force: sp.Matrix
    inductance: sp.Matrix
    flux_density: tuple[sp.Expr, ...]
    flux_jacobian: sp.Matrix
    force_hessian: tuple[sp.Matrix, sp.Matrix]
    iron_labels: tuple[str, ...]
    iron_flux_density: tuple[sp.Expr, ...]


def _derivation_symbols(t: Topology, uniform: bool) -> _DerivationSymbols:
    """The parameter, input and current symbols of ``t`` and the coils' current law.

    Raises
    ------
    ArgumentError
        ``uniform=True`` for a topology whose poles or biases differ.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> s = _derivation_symbols(load_topology("eight_pole"), uniform=True)
    >>> s.names, s.law[0]
    (('h', 'mu0', 'k_fringe', 'k_leak', 'A', 'N', 'I_bias'), I_bias + u_x)
    """
    names = tuple(parameter_values(t, uniform))
    syms = network_symbols(t, uniform)
    inputs = tuple(sp.Symbol(u, real=True) for u in t.inputs)
    currents = tuple(sp.Symbol(f"i_{c}", real=True) for c in range(len(t.coils)))
    C = tuple(tuple(exact_rational(cj) for cj in coil.control) for coil in t.coils)
    bias = tuple(syms[f"I_bias_{c}"] for c in range(len(currents)))
    law = tuple(bias[c] + sum((C[c][j] * inputs[j] for j in range(len(inputs))), sp.Integer(0))
                for c in range(len(currents)))
    return _DerivationSymbols(names, syms, inputs, currents, C, bias, law)


def _gap_gradients(t: Topology, syms: dict[str, sp.Symbol]) -> tuple[tuple[sp.Expr, sp.Expr], ...]:
    """Per pole ``g_k = -dR_k/d(x, y)`` (1/(H m)): the gap shortens by ``q . (cos, sin)`` of its axis.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> t = load_topology("three_pole")
    >>> _gap_gradients(t, network_symbols(t))[0]
    (0, 1/(A_0*k_fringe*mu0))
    """
    mu0, k_f = syms["mu0"], syms["k_fringe"]
    out = []
    for k, pole in enumerate(t.poles):
        th = exact_rational(pole.angle) * sp.pi / 180
        out.append((sp.cos(th) / (mu0 * k_f * syms[f"A_{k}"]), sp.sin(th) / (mu0 * k_f * syms[f"A_{k}"])))
    return tuple(out)


def _flux_position_derivatives(elim: Elimination, n_nodes: int, branches: list[Branch], drops: list[sp.Expr],
                              grad_R: tuple, ops: GraphOps, rows: list[int]) -> list[list[sp.Expr]]:
    """``dPhi_j/dq_s`` for the branches ``rows`` and ``s`` = x, y, from the linearised nodal equations.

    The gap permeances move (``dP_j = P_j^2 g_s``), the potentials follow from
    ``K dV = -sum_j dP_j d_j (e_a - e_b)`` (``d_j`` the MMF ``drops`` across each branch), one
    more solve with the same elimination rather than differentiating the nested solution.
    Returns one list per ``s``, in the order of ``rows``.
    """
    cols = []
    for s_ in range(2):
        dP = [ops.mul(ops.sq(br.P), grad_R[br.gap][s_]) if br.gap is not None else sp.Integer(0)
              for br in branches]
        dV = elim.solve(injection(n_nodes, branches, [ops.mul(dp, d) for dp, d in zip(dP, drops)], ops))
        cols.append([ops.add([ops.mul(dP[j], drops[j]), ops.mul(branches[j].P, drop(branches[j], dV, ops))])
                     for j in rows])
    return cols


def _moving_rotor(t: Topology, s: _DerivationSymbols, grad_R: tuple) -> _MovingRotor:
    """Fluxes, rotor potential, co-energy, force, linkages and flux gradients at ``(x, y)``.

    The force by virtual work, ``f = -1/2 sum_k Phi_k^2 dR_k/dq`` over the gaps, in the inputs
    (currents replaced by their law); the rest in the currents.
    """
    nc, n_poles, syms = len(s.currents), len(t.poles), s.syms
    n_nodes, branches, rotor, reference = network(t, syms, moving=True)
    ops = GraphOps(lazy=n_nodes > 1)
    lin = ops.dot
    Vs, D, elim = unit_solutions(n_nodes, branches, nc, ops)
    gap_branch = {br.gap: j for j, br in enumerate(branches) if br.gap is not None}
    J_q = [[ops.mul(branches[j].P, D[j][c]) for c in range(nc)] for j in range(len(branches))]  # Phi = J_q i
    phi_i = [lin(J_q[j], s.currents) for j in range(len(branches))]
    phi_u = [lin(J_q[j], s.law) for j in range(len(branches))]
    fluxes = tuple(phi_i[gap_branch[k]] for k in range(n_poles))
    V = lin([Vs[c][rotor] for c in range(nc)], s.currents)
    W = ops.mul(sp.Rational(1, 2), ops.add([ops.mul(lin(br.E, s.currents), phi_i[j])
                                             for j, br in enumerate(branches)]))
    force = tuple(ops.mul(sp.Rational(1, 2), ops.add([ops.mul(ops.sq(phi_u[gap_branch[k]]), grad_R[k][r])
                                                       for k in range(n_poles)]))
                  for r in range(2))
    # Gradients of the gap fluxes at (x, y), without differentiating the nested solution:
    # dPhi/di is J_q; dPhi/dq follows from the linearised nodal equations, as at the centre.
    d_i = [lin(D[j], s.currents) for j in range(len(branches))]        # MMF across each branch
    dq_cols = _flux_position_derivatives(elim, n_nodes, branches, d_i, grad_R, ops,
                                        [gap_branch[k] for k in range(n_poles)])
    flux_di = sp.Matrix(n_poles, nc, lambda k, c: J_q[gap_branch[k]][c])
    flux_dq = sp.Matrix(n_poles, 2, lambda k, s_: dq_cols[s_][k])
    linked = tuple(ops.add([ops.mul(br.E[c], phi_i[j]) for j, br in enumerate(branches) if br.E[c] != 0])
                   for c in range(nc))
    linkages = tuple(ops.mul(syms["k_leak"], psi) for psi in linked)
    return _MovingRotor(ops, tuple(branches), gap_branch, reference, V, fluxes, W, force, linkages, flux_di, flux_dq,
                        linked)


def _tidy(expr: sp.Expr, simplify: bool) -> sp.Expr:
    """Cancelled and factored with ``simplify`` (readable closed forms), else as it is."""
    return sp.factor(sp.cancel(expr)) if simplify else expr


def _centre_figures(t: Topology, s: _DerivationSymbols, grad_R: tuple, ops: GraphOps,
                   simplify: bool) -> _CentreFigures:
    """The linearisation at ``x = y = 0`` and bias: one elimination serves every coefficient.

    ``stiffness = df/dq``, ``current_gain = df/du``, the bias force, ``L = d lambda/d i``, the
    pole and iron flux densities at bias, the flux Jacobian ``Phi = J i`` and the force's
    quadratic form ``f_r = 1/2 i' H_r i``.
    """
    syms, lin, tidy = s.syms, ops.dot, (lambda e: _tidy(e, simplify))
    nc, m, n_poles, C = len(s.currents), len(s.inputs), len(t.poles), s.control
    n0, br0, _, _ = network(t, syms, moving=False)
    _, D0, elim0 = unit_solutions(n0, br0, nc, ops)
    J0 = [[ops.mul(br0[j].P, D0[j][c]) for c in range(nc)] for j in range(len(br0))]
    d0 = [lin(D0[j], s.bias) for j in range(len(br0))]          # MMF across each branch at bias
    phi0 = [ops.mul(br0[j].P, d0[j]) for j in range(len(br0))]
    gap0 = [next(j for j, br in enumerate(br0) if br.gap == k) for k in range(n_poles)]
    dphi = _flux_position_derivatives(elim0, n0, br0, d0, grad_R, ops, list(range(len(br0))))
    stiffness = sp.Matrix(2, 2, lambda r, s_: tidy(ops.add([ops.mul(phi0[gap0[k]], dphi[s_][gap0[k]], grad_R[k][r])
                                                           for k in range(n_poles)])))
    JC = [[lin([J0[gap0[k]][c] for c in range(nc)], [C[c][j] for c in range(nc)]) for j in range(m)]
          for k in range(n_poles)]
    gain = sp.Matrix(2, m, lambda r, j: tidy(ops.add([ops.mul(phi0[gap0[k]], JC[k][j], grad_R[k][r])
                                                     for k in range(n_poles)])))
    f0 = sp.Matrix(2, 1, lambda r, _: tidy(ops.mul(sp.Rational(1, 2), ops.add(
        [ops.mul(ops.sq(phi0[gap0[k]]), grad_R[k][r]) for k in range(n_poles)]))))
    L = [[ops.mul(syms["k_leak"], ops.add([ops.mul(br.E[a], J0[j][b]) for j, br in enumerate(br0) if br.E[a] != 0]))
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
    return _CentreFigures(stiffness, gain, f0, inductance, density, jac, hessian,
                         tuple(lbl for lbl, _ in iron), tuple(e for _, e in iron))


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
    s = _derivation_symbols(t, uniform)
    syms = s.syms
    grad_R = _gap_gradients(t, syms)
    mov = _moving_rotor(t, s, grad_R)
    cen = _centre_figures(t, s, grad_R, mov.ops, simplify)
    tips = tip_poles(t)
    gap_R = [mov.branches[mov.gap_branch[k]].R for k in range(len(t.poles))]
    model = TopologyModel(
        topology=t, parameters=tuple(syms[n] for n in s.names), inputs=s.inputs, currents=s.currents,
        current_law=s.law, gaps=tuple(gap(p, syms, True) for p in t.poles),
        reluctances=tuple(R if k not in tips else R + syms[f"R_fe_{k}"] for k, R in enumerate(gap_R)),
        mmfs=tuple(p.polarity * syms[f"N_{k}"] * s.currents[t.coil_index(p.coil)] for k, p in enumerate(t.poles)),
        rotor_potential=mov.rotor_potential, fluxes=mov.fluxes, coenergy=mov.coenergy, force=mov.force,
        stiffness=cen.stiffness, current_gain=cen.current_gain, bias_force=cen.bias_force,
        flux_linkages=mov.flux_linkages, inductance=cen.inductance, flux_density=cen.flux_density,
        force_hessian=cen.force_hessian, flux_jacobian=cen.flux_jacobian, uniform=uniform,
        iron_labels=cen.iron_labels, iron_flux_density=cen.iron_flux_density,
        rotor_potential_reference=mov.reference, flux_current_gradient=mov.flux_current_gradient,
        flux_position_gradient=mov.flux_position_gradient, network_linkages=mov.network_linkages)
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

