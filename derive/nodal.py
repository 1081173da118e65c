"""A topology's reluctance network and its nodal solution by elimination (SPEC 9.1).

The network (nodes, branches, MMF sources) is the one :mod:`mancal.derive.topology` describes:
poles in series with their gaps, optional pole bodies, yoke segments between neighbouring pole
roots and leakage permeances between neighbouring tips. Kirchhoff's law at every unknown node
is ``K V = -sum_j P_j E_j (e_a - e_b)``, solved by Gaussian elimination in a fixed order
without expanding (the results share their subexpressions; :class:`~mancal.derive.dag.GraphOps`
builds them lazily for more than one unknown node).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from mancal.model.topology import Topology

from .dag import GraphOps
from .exact import exact_rational
from .parameters import parameter_values

__all__ = ["x", "y", "Branch", "Elimination", "network", "gap", "laplacian", "injection", "drop",
           "unit_solutions", "tip_poles", "network_symbols"]

#: The rotor's displacement from the centre (m).
x, y = sp.symbols("x y", real=True)


class Elimination:
    """Gaussian elimination of a symmetric positive definite nodal matrix, kept for several
    right-hand sides.

    ``K`` is given as ``{(i, j): expr}`` (both triangles, structural zeros absent). No pivoting:
    the pivots of a connected network's grounded Laplacian are positive. Nothing is expanded or
    simplified; the results share their subexpressions.

    Examples
    --------
    >>> a, b = sp.symbols("a b", positive=True)
    >>> elim = Elimination(2, {(0, 0): a + b, (0, 1): -b, (1, 0): -b, (1, 1): b}, GraphOps(lazy=False))
    >>> [sp.simplify(v) for v in elim.solve([0, 1])]
    [1/a, (a + b)/(a*b)]
    """

    def __init__(self, n: int, K: dict[tuple[int, int], sp.Expr], ops: GraphOps):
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
        """``K^-1 rhs`` by forward and back substitution (``rhs``: one entry per unknown node)."""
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
class Branch:
    """One branch of the network: a permeance in series with an MMF source, from ``a`` to ``b``."""

    a: int | None          # node the flux leaves (None: the reference node)
    b: int | None          # node it enters
    R: sp.Expr | None      # reluctance (1/H); None for the leakage branches (given as P)
    P: sp.Expr             # permeance (H) = 1/R
    E: tuple[sp.Expr, ...]  # MMF driving a -> b per unit coil current (A/A), one per coil
    gap: int | None = None  # the pole whose gap this branch crosses
    label: str = ""
    area: sp.Expr | None = None   # cross-section for the iron flux density (m^2)


def network(t: Topology, syms: dict[str, sp.Expr], moving: bool) -> tuple[int, list[Branch], int, str]:
    """The nodes and branches of the topology's network (see the module docstring).

    With ``moving`` the gaps depend on ``x, y``; otherwise they are at the centre. Returns the
    number of unknown node potentials, the branches, the rotor's node and the reference's name.

    Parameters
    ----------
    t : Topology
    syms : dict
        The parameter symbols by name (:func:`network_symbols`).
    moving : bool

    Returns
    -------
    n_nodes : int
    branches : list of Branch
    rotor : int
        The rotor's node (an index of the node potentials).
    reference : str
        ``"stator"`` (no yoke) or ``"poles[k] root"``.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> t = load_topology("three_pole")
    >>> n, branches, rotor, reference = network(t, network_symbols(t), moving=True)
    >>> n, len(branches), rotor, reference
    (1, 3, 0, 'stator')
    """
    n_coils = len(t.coils)
    neigh = t.neighbours()
    order = [k for k, _, _ in neigh]
    tips = tip_poles(t)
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
    branches: list[Branch] = []
    tip_at: dict[int, tuple[int | None, tuple[sp.Expr, ...]]] = {}   # tip = node + offset MMF
    for k, pole in enumerate(t.poles):
        R_gap = gap(pole, syms, moving) / (syms["mu0"] * syms["k_fringe"] * syms[f"A_{k}"])
        area_fe = exact_rational(pole.iron.area) if pole.iron is not None else None
        if k in tip:
            # Pole body (root -> tip, carrying the MMF) and gap (tip -> rotor) as two branches.
            R_fe = syms[f"R_fe_{k}"]
            branches.append(Branch(root[k], tip[k], R_fe, 1 / R_fe, unit(k), label=f"poles[{k}].iron",
                                    area=area_fe))
            branches.append(Branch(tip[k], rotor, R_gap, 1 / R_gap, zero, gap=k))
            tip_at[k] = (tip[k], zero)
        else:
            R = R_gap + syms[f"R_fe_{k}"] if pole.iron is not None else R_gap
            branches.append(Branch(root[k], rotor, R, 1 / R, unit(k), gap=k,
                                    label=f"poles[{k}].iron" if pole.iron is not None else "",
                                    area=area_fe))
            tip_at[k] = (root[k], unit(k))
    if t.yoke is not None:
        for k, l, spacing in neigh:
            R = syms["R_yoke"] * exact_rational(spacing) / 360
            branches.append(Branch(root[k], root[l], R, 1 / R, zero, label=f"yoke(poles[{k}]-poles[{l}])",
                                    area=exact_rational(t.yoke.area)))
    if t.leakage_permeance is not None:
        for k, l, _ in neigh:
            (na, oa), (nb, ob) = tip_at[k], tip_at[l]
            branches.append(Branch(na, nb, None, syms["P_leak"], tuple(p - q for p, q in zip(oa, ob))))
    return len(nodes), branches, rotor, reference


def gap(pole, syms: dict[str, sp.Expr], moving: bool) -> sp.Expr:
    """A pole's air gap (m): ``h - x cos(theta_k) - y sin(theta_k)``, or ``h`` at the centre.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> t = load_topology("three_pole")
    >>> gap(t.poles[1], network_symbols(t), moving=True)
    h + sqrt(3)*x/2 + y/2
    """
    th = exact_rational(pole.angle) * sp.pi / 180
    return syms["h"] - (x * sp.cos(th) + y * sp.sin(th)) if moving else syms["h"]


def laplacian(n: int, branches: list[Branch], ops: GraphOps) -> dict[tuple[int, int], sp.Expr]:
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


def injection(n: int, branches: list[Branch], sources: list[sp.Expr], ops: GraphOps) -> list[sp.Expr]:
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


def drop(br: Branch, V: list[sp.Expr], ops: GraphOps) -> sp.Expr:
    """``V_a - V_b`` across a branch."""
    va = V[br.a] if br.a is not None else sp.Integer(0)
    vb = V[br.b] if br.b is not None else sp.Integer(0)
    return ops.sub(va, vb)


def unit_solutions(n: int, branches: list[Branch], n_coils: int,
                   ops: GraphOps) -> tuple[list[list[sp.Expr]], list[list[sp.Expr]], Elimination]:
    """Per coil ``c`` (unit current, others zero): the node potentials and the MMF across
    every branch's reluctance, ``D[j][c] = V_a - V_b + E_jc`` (so ``Phi_j = P_j sum_c D[j][c] i_c``),
    and the elimination (for further right-hand sides).

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> t = load_topology("three_pole")
    >>> syms = network_symbols(t)
    >>> n, branches, _, _ = network(t, syms, moving=False)
    >>> Vs, D, elim = unit_solutions(n, branches, len(t.coils), GraphOps(lazy=False))
    >>> sp.simplify(Vs[0][0])   # rotor potential per ampere of coil 0 (pole 0's), V = sum P F / sum P
    A_0*N_0/(A_0 + A_1 + A_2)
    """
    elim = Elimination(n, laplacian(n, branches, ops), ops)
    Vs, D = [], [[sp.Integer(0)] * n_coils for _ in branches]
    for c in range(n_coils):
        V = elim.solve(injection(n, branches, [ops.mul(br.P, br.E[c]) for br in branches], ops))
        Vs.append(V)
        for j, br in enumerate(branches):
            D[j][c] = ops.add([drop(br, V, ops), br.E[c]])
    return Vs, D, elim


def tip_poles(t: Topology) -> set[int]:
    """Poles whose tip is a node of its own (a pole body and leakage both present).

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> tip_poles(load_topology("three_pole")), sorted(tip_poles(load_topology("eight_pole_iron")))
    (set(), [0, 1, 2, 3, 4, 5, 6, 7])
    """
    if t.leakage_permeance is None:
        return set()
    return {k for k, p in enumerate(t.poles) if p.iron is not None}



def network_symbols(t: Topology, uniform: bool = False) -> dict[str, sp.Symbol]:
    """The parameter symbols of the network, by name (:func:`~mancal.derive.parameters.parameter_values`).

    Positive symbols, except the bias currents (real). With ``uniform`` every pole's ``A_k``,
    ``N_k`` and every coil's ``I_bias_c`` are also keys, mapped to the shared ``A``, ``N``,
    ``I_bias``, so that the network refers to pole ``k`` alike in both cases.

    Raises
    ------
    ArgumentError
        ``uniform=True`` for a topology whose poles or biases differ.

    Examples
    --------
    >>> from mancal.model.topology import load_topology
    >>> syms = network_symbols(load_topology("eight_pole"), uniform=True)
    >>> syms["A_3"] is syms["A"], syms["I_bias"].is_positive
    (True, None)
    """
    names = list(parameter_values(t, uniform))
    syms = {n: sp.Symbol(n, positive=True) if not n.startswith("I_bias") else sp.Symbol(n, real=True)
            for n in names}
    if uniform:
        # Every pole and coil refers to the shared symbols.
        for k in range(len(t.poles)):
            syms[f"A_{k}"], syms[f"N_{k}"] = syms["A"], syms["N"]
        for c in range(len(t.coils)):
            syms[f"I_bias_{c}"] = syms["I_bias"]
    return syms
