"""Controllers assembled from blocks: a nonaffine parametrization ``K(theta)`` of the static
output feedback ``K = [[D_K, C_K], [B_K, A_K]]`` (:mod:`mancal.loop.augment`).

A channel's controller (sensor ``j`` to input ``i``) is a series of *stages*, a stage the
parallel sum of its blocks (blocks sharing a ``parallel`` label form one stage; a block
without a label is a stage of its own). The signal passes the stages in list order. Blocks
(SISO transfer functions; ``w = 2 pi f``):

==============  ====================================================  ==========================
kind            transfer function                                     parameters (unit)
==============  ====================================================  ==========================
``gain``        ``k``                                                 ``k`` (A/m)
``integrator``  ``k / s`` (no ``leak_hz``) or ``k / (s + w_l)``        ``k`` (A/(m s)), ``leak_hz``
``derivative``  ``k s / (tau s + 1)``                                 ``k`` (A s/m), ``tau_s`` (s)
``leadlag``     ``(s / w_z + 1) / (s / w_p + 1)``                     ``f_zero_hz``, ``f_pole_hz``
``lowpass``     ``w / (s + w)``                                       ``f_hz``
``lowpass2``    ``w^2 / (s^2 + 2 zeta w s + w^2)``                    ``f_hz``, ``zeta``
``notch``       ``(s^2 + 2 zeta_z w s + w^2) / (s^2 + 2 zeta_p w s    ``f_hz``, ``zeta_z``,
                + w^2)`` (a notch for ``zeta_z < zeta_p``, a peak     ``zeta_p``
                for ``zeta_z > zeta_p``; depth ``zeta_z / zeta_p``)
``statespace``  ``C (sI - A)^-1 B + D`` of a given ``order``          ``A11``.., ``B1``..,
                                                                      ``C1``.., ``D``
==============  ====================================================  ==========================

A ``statespace`` block with ``mimo = True`` is one controller from every sensor to every input
(``B`` of shape (order, q), ``C`` (m, order), ``D`` (m, q)), in parallel with the channels.

Parameters are named ``<channel>.<block>.<parameter>`` (``a.x.notch.f_hz``; tied channels
share one name: ``a.notch.f_hz`` for x and y of bearing a, ``notch.f_hz`` for all). Each free
parameter ``v`` maps from the design variable ``theta`` so that every ``theta`` gives a proper
block that is stable where it must be:

* frequencies, time constants and damping ratios (positive): ``v = exp(theta)``, the log map
  (the natural scale of a frequency, and ``v > 0`` for every ``theta``: the block stays proper
  and its poles in the left half plane wherever the design goes);
* gains and ``statespace`` entries: ``v = theta`` (no bound: the loop's stability is the
  design's to keep).

A block's ``bounds = (lo, hi)`` on a free parameter are box bounds of its design variable
(``[ln lo, ln hi]`` for a positive one; :meth:`BlockStructure.theta_bounds`), for the NLP to
keep with a multiplier (an optimum on a bound is then reached and reported as active, which
a saturating map would only approach).

The map ``theta -> K(theta)`` is built once as a CasADi expression; its Jacobian and the
contraction ``<G, d^2K/dtheta^2>`` are CasADi's exact AD of it. A sampled controller
(:meth:`BlockStructure.discretized`) is the exact zero-order hold of each unit, ``expm`` of
``[[A, B], [0, 0]] Ts`` by scaling and squaring (``2^-10`` and a degree-8 Taylor series:
relative error below ``1e-11`` while each block's ``||A|| Ts <= 100``, checked at every evaluation: the
series' remainder ``3e-15`` of a scaled step, grown by the ``2^10`` of the squarings).

Examples
--------
>>> import numpy as np
>>> from mancal.loop.blocks import Block, block_structure
>>> par = block_structure([Block("gain", {"k": -2.0}, free=("k",), parallel="pd"),
...                        Block("derivative", {"k": -1.0, "tau_s": 0.5}, free=("k", "tau_s"), parallel="pd")],
...                       m=1, q=1)
>>> par.names, par.nk
(('c1.gain.k', 'c1.derivative.k', 'c1.derivative.tau_s'), 1)
>>> AK, BK, CK, DK = par.blocks(par.start())
>>> AK.tolist(), BK.tolist(), CK.tolist(), DK.tolist()
([[-2.0]], [[2.0]], [[2.0]], [[-4.0]])
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.loop.augment import ControllerParametrization
from mancal.loop.block_realize import ZOH_RANGE, parallel, realize, series, zoh_unit
from mancal.loop.controller_loop import settled_state

__all__ = ["Block", "BlockStructure", "block_structure", "check_block", "KINDS", "ZOH_RANGE"]

#: Per kind: its parameters ``(name, unit, positive)``; ``statespace`` parameters depend on the order.
KINDS: dict[str, tuple[tuple[str, str, bool], ...]] = {
    "gain": (("k", "A/m", False),),
    "integrator": (("k", "A/(m s)", False), ("leak_hz", "Hz", True)),
    "derivative": (("k", "A s/m", False), ("tau_s", "s", True)),
    "leadlag": (("f_zero_hz", "Hz", True), ("f_pole_hz", "Hz", True)),
    "lowpass": (("f_hz", "Hz", True),),
    "lowpass2": (("f_hz", "Hz", True), ("zeta", "1", True)),
    "notch": (("f_hz", "Hz", True), ("zeta_z", "1", True), ("zeta_p", "1", True)),
    "statespace": (),
}


@dataclass(frozen=True)
class Block:
    """One block of a channel's controller (see the module docstring for the kinds).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    values : mapping of str to float (or array for ``statespace``)
        The parameters' values: the start of free ones, the value of fixed ones. A
        ``statespace`` block takes ``A`` (order, order), ``B``, ``C``, ``D``.
    free : tuple of str
        The design parameters among them (``statespace``: ``"A"``, ``"B"``, ``"C"``, ``"D"``
        free every entry of that matrix).
    name : str
        Its label in parameter names (default the kind); unique in a channel.
    parallel : str
        Blocks with one label are summed into one stage; ``""``: a stage of its own.
    bounds : mapping of str to (lo, hi)
        Bounds of free parameters, in their units (box bounds of the design variables).
    mimo : bool
        A ``statespace`` block from every sensor to every input, beside the channels.

    Examples
    --------
    >>> from mancal.loop.blocks import Block
    >>> Block("notch", {"f_hz": 240.0, "zeta_z": 0.05, "zeta_p": 0.5}, free=("zeta_z",)).label
    'notch'
    """

    kind: str
    values: Mapping[str, Any] = field(default_factory=dict)
    free: tuple[str, ...] = ()
    name: str = ""
    parallel: str = ""
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    mimo: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"block kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        object.__setattr__(self, "free", tuple(self.free))
        if self.mimo and self.kind != "statespace":
            raise ParameterError(f"block {self.label}: only a statespace block can be mimo")

    @property
    def label(self) -> str:
        """The name in parameter names."""
        return self.name or self.kind


@dataclass(frozen=True)
class _Param:
    """One scalar parameter: its name, unit, start value, map and the block it belongs to."""

    name: str
    unit: str
    value: float
    free: bool
    positive: bool
    bounds: tuple[float, float] | None


def _check_value(blk: Block, key: str, v: Any, positive: bool) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"block {blk.label}: {key} must be a number, got {v!r}") from None
    if not math.isfinite(x) or (positive and x <= 0.0):
        rule = "finite and > 0" if positive else "finite"
        raise ParameterError(f"block {blk.label}: {key} must be {rule} (a proper, stable block), "
                             f"got {v!r}")
    return x


def _bounds(blk: Block, key: str, value: float, positive: bool) -> tuple[float, float] | None:
    if key not in blk.bounds:
        return None
    try:
        lo, hi = (float(b) for b in blk.bounds[key])
    except (TypeError, ValueError):
        raise ParameterError(f"block {blk.label}: bounds.{key} must be [lo, hi], got {blk.bounds[key]!r}") from None
    if not (lo <= value <= hi) or (positive and lo <= 0.0) or not lo < hi:
        raise ParameterError(f"block {blk.label}: bounds.{key} = [{lo:g}, {hi:g}] must hold its value {value:g} "
                             "with lo < hi" + (" and lo > 0" if positive else ""))
    return lo, hi


def _statespace_params(blk: Block, m: int, q: int) -> list[tuple[str, str, float, bool, bool]]:
    """``(name, unit, value, free, positive)`` of every entry of a statespace block."""
    vals = blk.values
    for key in ("A", "B", "C", "D"):
        if key not in vals:
            raise ParameterError(f"block {blk.label}: a statespace block needs A, B, C and D")
    A = np.asarray(vals["A"], dtype=float)
    n = A.shape[0] if A.ndim == 2 else -1
    mi, qi = (m, q) if blk.mimo else (1, 1)
    shapes = {"A": (n, n), "B": (n, qi), "C": (mi, n), "D": (mi, qi)}
    out = []
    for key, shape in shapes.items():
        X = np.asarray(vals[key], dtype=float)
        if n < 0 or X.shape != shape or not np.all(np.isfinite(X)):
            raise ParameterError(f"block {blk.label}: {key} must be a finite array of shape {shape}, "
                                 f"got {np.shape(vals[key])}")
        for idx in np.ndindex(*shape):
            nm = key + "".join(str(i + 1) for i in idx) if X.size > 1 else key
            out.append((nm, "-", float(X[idx]), key in blk.free, False))
    unknown = set(blk.free) - {"A", "B", "C", "D"}
    if unknown:
        raise ParameterError(f"block {blk.label}: free names {sorted(unknown)} are not among A, B, C, D")
    return out


def _block_params(blk: Block, m: int, q: int) -> list[_Param]:
    """The block's scalar parameters, checked."""
    if blk.kind == "statespace":
        rows = _statespace_params(blk, m, q)
        return [_Param(nm, u, v, f, p, None) for nm, u, v, f, p in rows]
    spec = KINDS[blk.kind]
    names = {nm for nm, _, _ in spec}
    bad = (set(blk.values) - names) | (set(blk.free) - names) | (set(blk.bounds) - set(blk.free))
    if bad:
        raise ParameterError(f"block {blk.label}: unknown or fixed parameter(s) {sorted(bad)}; a {blk.kind} block "
                             f"has {', '.join(sorted(names))} (bounds only on free ones)")
    out = []
    for nm, unit, positive in spec:
        if nm not in blk.values:
            if blk.kind == "integrator" and nm == "leak_hz" and nm not in blk.free:
                continue                        # a pure integrator
            raise ParameterError(f"block {blk.label}: missing {nm} ({unit})")
        v = _check_value(blk, nm, blk.values[nm], positive)
        out.append(_Param(nm, unit, v, nm in blk.free, positive, _bounds(blk, nm, v, positive)))
    return out


def check_block(block: Block) -> None:
    """Check a block's values, free names and bounds on their own (a ``mimo`` block's shapes
    are checked against the plant when the structure is built).

    Parameters
    ----------
    block : Block

    Raises
    ------
    ParameterError
        The first problem, named.

    Examples
    --------
    >>> from mancal.loop.blocks import Block, check_block
    >>> try:
    ...     check_block(Block("derivative", {"k": -1.0, "tau_s": 0.0}))
    ... except Exception as exc:
    ...     print(exc)
    block derivative: tau_s must be finite and > 0 (a proper, stable block), got 0.0
    """
    if not block.mimo:
        _block_params(block, 1, 1)


def _to_theta(p: _Param) -> float:
    """The design variable of a free parameter at its value (inverse of :func:`_from_theta`)."""
    return math.log(p.value) if p.positive else p.value


def _from_theta(p: _Param, t: Any) -> Any:
    """The parameter's value at the design variable ``t`` (float or CasADi expression)."""
    import casadi as ca  # CasADi loads only where a block map is built

    return ca.exp(t) if p.positive else t


@dataclass(frozen=True)
class _Unit:
    """A controller between sensors ``inputs`` and plant inputs ``outputs``: its blocks and the
    parameter group (channel name) that names its parameters."""

    group: str
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    blocks: tuple[Block, ...]


def _unit_system(unit: _Unit, vals: dict[tuple[str, str, str], Any], m: int, q: int) -> tuple:
    """The unit's ``(A, B, C, D)``: its stages in series, each the sum of its blocks; and the
    blocks' orders in the order of the unit's states (the diagonal blocks of ``A``)."""
    stages: list[list[tuple]] = []
    labels: dict[str, int] = {}
    n_in, n_out = (len(unit.inputs), len(unit.outputs))
    for blk in unit.blocks:
        v = {nm: x for (g, b, nm), x in vals.items() if g == unit.group and b == blk.label}
        order = np.asarray(blk.values["A"]).shape[0] if blk.kind == "statespace" else 0
        sys = realize(blk.kind, v, order, n_in if blk.mimo else 1, n_out if blk.mimo else 1)
        if blk.mimo or not blk.parallel:
            stages.append([sys])
        elif blk.parallel in labels:
            stages[labels[blk.parallel]].append(sys)
        else:
            labels[blk.parallel] = len(stages)
            stages.append([sys])
    total = None
    stages = stages if not unit.blocks[0].mimo else [[s[0] for s in stages]]
    for stage in stages:
        one = stage[0]
        for other in stage[1:]:
            one = parallel(one, other)
        total = one if total is None else series(total, one)
    return total, [sys[0].shape[0] for stage in stages for sys in stage]


class BlockStructure:
    """A controller assembled from blocks: ``K(theta)``, its Jacobian and curvature (the LQ
    engine's :class:`mancal.nlp.lq_engine.GainMap`), in place of a
    :class:`mancal.loop.augment.ControllerParametrization` (built by :func:`block_structure`).

    Attributes
    ----------
    names : tuple of str
        The design parameters (``a.x.notch.f_hz``; see the module docstring for their maps).
    units : tuple of str
        Their physical units.
    m, q, nk : int
        Plant inputs, sensors, controller order.
    Ts : float or None
        None: the continuous controller; else its exact zero-order hold at ``Ts`` s.
    form : str
        ``"blocks"``.
    affine : bool
        ``False``: ``E`` and ``K0`` exist only locally (:meth:`local`).

    Examples
    --------
    >>> from mancal.loop.blocks import Block, block_structure
    >>> par = block_structure([Block("lowpass", {"f_hz": 100.0}, free=("f_hz",))], m=1, q=1)
    >>> par.names, par.units, round(par.values(par.start())["c1.lowpass.f_hz"], 9)
    (('c1.lowpass.f_hz',), ('Hz',), 100.0)
    """

    affine = False
    form = "blocks"

    def __init__(self, units: Sequence[_Unit], m: int, q: int, spec: dict, Ts: float | None = None):
        self._units, self.m, self.q, self.Ts, self._spec = tuple(units), m, q, Ts, spec
        self._params: dict[tuple[str, str, str], _Param] = {}
        for u in self._units:
            seen: set[str] = set()
            for blk in u.blocks:
                if blk.label in seen:
                    raise ParameterError(f"two blocks are named {blk.label!r} in one channel: give them names")
                seen.add(blk.label)
                for p in _block_params(blk, len(u.outputs) if blk.mimo else m, len(u.inputs) if blk.mimo else q):
                    self._params.setdefault((u.group, blk.label, p.name), p)
        self._free = [k for k, p in self._params.items() if p.free]
        self.names = tuple(".".join(x for x in k if x) for k in self._free)
        self.units = tuple(self._params[k].unit for k in self._free)
        self._fun: dict[str, Any] = {}
        given = {k: p.value for k, p in self._params.items()}
        self._pieces = [_unit_system(u, given, m, q)[1] for u in self._units]
        self._orders = [sum(p) for p in self._pieces]
        self.nk = int(sum(self._orders))

    @property
    def size(self) -> int:
        """Number of design parameters."""
        return len(self.names)

    @property
    def k(self) -> int:
        """Number of design parameters (the engine's name)."""
        return self.size

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(m + nk, q + nk)`` of ``K``."""
        return (self.m + self.nk, self.q + self.nk)

    @property
    def K0(self) -> np.ndarray:
        """Refused: a block structure is not affine (:meth:`local` gives the tangent map)."""
        raise ArgumentError("a block-structured controller is not affine in its parameters: it has no fixed K0/E "
                            "(this computation does not accept a nonaffine structure yet)")

    @property
    def E(self) -> np.ndarray:
        """Refused: a block structure is not affine (:meth:`local` gives the tangent map)."""
        return self.K0

    # -- the CasADi map -------------------------------------------------------------------
    def _functions(self) -> dict[str, Any]:
        if self._fun:
            return self._fun
        import casadi as ca  # CasADi loads only where a block map is built

        th = ca.SX.sym("theta", self.size)
        vals = {k: (_from_theta(p, th[self._free.index(k)]) if p.free else p.value) for k, p in self._params.items()}
        Ks = np.zeros(self.shape, dtype=object)
        Kc = np.zeros(self.shape, dtype=object)
        m, q, off = self.m, self.q, 0
        for u, n in zip(self._units, self._orders):
            sys = _unit_system(u, vals, m, q)[0]
            for K, (A, B, C, D) in ((Kc, sys), (Ks, zoh_unit(sys, self.Ts) if self.Ts else sys)):
                o, i = np.array(u.outputs), np.array(u.inputs)
                K[np.ix_(o, i)] += D
                K[np.ix_(o, q + off + np.arange(n))] = C
                K[np.ix_(m + off + np.arange(n), i)] = B
                K[m + off:m + off + n, q + off:q + off + n] = A
            off += n
        flat = ca.vertcat(*[ca.SX(x) for x in Ks.ravel()])
        G = ca.SX.sym("G", flat.shape[0])
        self._fun = {"K": ca.Function("K", [th], [flat]),
                     "Kc": ca.Function("Kc", [th], [ca.vertcat(*[ca.SX(x) for x in Kc.ravel()])]),
                     "J": ca.Function("J", [th], [ca.jacobian(flat, th)]),
                     "H": ca.Function("H", [th, G], [ca.hessian(ca.dot(G, flat), th)[0]]),
                     "J2": ca.Function("J2", [th], [ca.jacobian(ca.vec(ca.jacobian(flat, th)), th)]),
                     "v": ca.Function("v", [th], [ca.vertcat(*[ca.SX(vals[k]) for k in self._free])])}
        return self._fun

    def _theta(self, theta: Any) -> np.ndarray:
        th = np.asarray(theta, dtype=float).reshape(-1)
        if th.shape != (self.size,):
            raise ArgumentError(f"theta must have {self.size} entries ({', '.join(self.names)}), got {th.size}")
        if self.Ts is not None:
            self._check_range(th)
        return th

    def _check_range(self, th: np.ndarray) -> None:
        """Refuse a point where the sampled map's series is not exact (a pole far beyond 1/Ts)."""
        Kc = np.asarray(self._functions()["Kc"](th)).reshape(self.shape)
        # The hold's B block is linear in B_K and a unit's A_K is block triangular (stages in
        # series) with the couplings entering linearly: the blocks' own A set the accuracy.
        off = 0
        for pieces in self._pieces:
            for n in pieces:
                A = Kc[self.m + off:self.m + off + n, self.q + off:self.q + off + n]
                off += n
                if n and np.abs(A).sum(axis=1).max() * float(self.Ts) > ZOH_RANGE:   # type: ignore[arg-type]
                    raise NumericalError(f"a controller pole is far beyond the sampling rate (a block's ||A|| Ts > "
                                         f"{ZOH_RANGE:g}): the sampled block map is not exact there")

    def K(self, theta: Any) -> np.ndarray:
        """``K(theta)``, shape (m + nk, q + nk).

        Examples
        --------
        >>> from mancal.loop.blocks import Block, block_structure
        >>> block_structure([Block("gain", {"k": 3.0}, free=("k",))], 1, 1).K([2.0]).tolist()
        [[2.0]]
        """
        return np.asarray(self._functions()["K"](self._theta(theta))).reshape(self.shape)

    def jacobian(self, theta: Any) -> np.ndarray:
        """``dK/dtheta_j``, shape (p, m + nk, q + nk) (CasADi AD of the assembled map).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> np.round(par.jacobian([0.0])[0], 6).tolist()        # d(2 pi e^t)/dt at t = 0
        [[0.0, 0.0], [6.283185, -6.283185]]
        """
        J = np.asarray(self._functions()["J"](self._theta(theta)))
        return J.T.reshape((self.size,) + self.shape)

    def curvature(self, theta: Any, G: Any) -> np.ndarray:
        """``sum_ab G_ab d^2 K_ab / dtheta^2``, shape (p, p).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> np.round(par.curvature([0.0], [[0.0, 0.0], [0.0, 1.0]]), 6).tolist()
        [[-6.283185]]
        """
        G = np.asarray(G, dtype=float)
        if G.shape != self.shape:
            raise ArgumentError(f"G must have shape {self.shape}, got {G.shape}")
        return np.asarray(self._functions()["H"](self._theta(theta), G.ravel()))

    def casadi_gain(self, theta: Any) -> Any:
        """``K(theta)`` as a CasADi expression of the symbol ``theta`` (shape (p, 1)), shape
        (m + nk, q + nk): the assembled map itself (for models built in CasADi).

        Examples
        --------
        >>> import casadi as ca
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> par.casadi_gain(ca.SX.sym("t", 1)).shape
        (2, 2)
        """
        import casadi as ca  # CasADi loads only where a block map is built

        flat = self._functions()["K"](theta)
        return ca.reshape(flat, self.shape[1], self.shape[0]).T     # the map is flattened row by row

    def second(self, theta: Any) -> np.ndarray:
        """``d^2 K / dtheta_i dtheta_j``, shape (p, p, m + nk, q + nk) (for recursions that carry
        the second derivative of ``K`` itself, e.g. the sampled response's rows).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> np.round(par.second([0.0])[0, 0], 6).tolist()        # d^2(2 pi e^t)/dt^2 = 2 pi
        [[0.0, 0.0], [6.283185, -6.283185]]
        """
        th = self._theta(theta)
        p, (a, b) = self.size, self.shape
        # J2[(r, j), i] = d^2 K_r / dtheta_j dtheta_i, r row-major over K, (r, j) column-major over J
        J2 = np.asarray(self._functions()["J2"](th)).reshape(p, a * b, p)     # [j, r, i]
        return np.transpose(J2, (2, 0, 1)).reshape(p, p, a, b)

    def gain_map(self) -> "BlockStructure":
        """The map the LQ engine takes (this structure itself)."""
        return self

    def blocks(self, theta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_K, B_K, C_K, D_K)`` at ``theta``.

        Examples
        --------
        >>> from mancal.loop.blocks import Block, block_structure
        >>> AK, BK, CK, DK = block_structure([Block("lowpass", {"f_hz": 1.0})], 1, 1).blocks([])
        >>> round(float(AK[0, 0]), 6), DK.tolist()
        (-6.283185, [[0.0]])
        """
        K = self.K(theta)
        m, q = self.m, self.q
        return K[m:, q:], K[m:, :q], K[:m, q:], K[:m, :q]

    def local(self, theta: Any) -> ControllerParametrization:
        """The tangent affine structure at ``theta``: ``K0 = K(theta) - J theta``, ``E = J``.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> bool(np.allclose(par.local([0.3]).K([0.3]), par.K([0.3])))
        True
        """
        th = self._theta(theta)
        J = self.jacobian(th)
        return ControllerParametrization(K0=self.K(th) - np.tensordot(th, J, axes=1), E=J, names=self.names,
                                         m=self.m, q=self.q, nk=self.nk, form="blocks (tangent)")

    def start(self) -> np.ndarray:
        """The design variables of the blocks' given values, shape (p,)."""
        return np.array([_to_theta(self._params[k]) for k in self._free])

    def settled(self, theta: Any, y0: Any, discrete: bool, source: str = "controller spec") -> np.ndarray:
        """The controller state settled on the readings ``y0`` (:func:`mancal.loop.controller_loop.settled_state`),
        shape (nk, k), refused where it depends on the parameters (the design's initial weight
        would then move with ``theta``).

        Parameters
        ----------
        theta : array_like, shape (p,)
        y0 : array_like, shape (q, k)
            Readings as columns.
        discrete : bool
            The fixed point of the sampled controller (the same one under zero-order hold).
        source : str
            Named in the message.

        Returns
        -------
        ndarray, shape (nk, k)

        Raises
        ------
        ParameterError
            The settled state changes with a free parameter.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 5.0}, free=("f_hz",))], 1, 1)
        >>> par.settled(par.start(), np.array([[2.0]]), discrete=False).tolist()
        [[2.0]]
        """
        th = np.asarray(theta, dtype=float).reshape(-1)
        AK, BK, _, _ = self.blocks(th)
        z0 = settled_state(AK, BK, y0, discrete)
        for j in range(self.size):
            for step in (-0.1, 0.1):
                AKj, BKj, _, _ = self.blocks(th + step * np.eye(self.size)[j])
                zj = settled_state(AKj, BKj, y0, discrete)
                if not np.allclose(zj, z0, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(z0).max(initial=0.0)))):
                    raise ParameterError(f"{source}: controller.initial_state = \"settled\" needs a settled controller "
                                         f"state that does not move with the parameters, and {self.names[j]} moves "
                                         "it; put the blocks with a DC gain other than 1 (gains, PD) after the "
                                         "filters, or set initial_state = \"zero\"")
        return z0

    def theta_bounds(self) -> dict[str, tuple[float, float]]:
        """The blocks' bounds as bounds of the design variables (``ln`` of a positive one).

        Examples
        --------
        >>> import math
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 2.0}, free=("f_hz",), bounds={"f_hz": (1.0, 4.0)})], 1, 1)
        >>> lo, hi = par.theta_bounds()["c1.lowpass.f_hz"]
        >>> lo, round(hi, 12) == round(math.log(4.0), 12)
        (0.0, True)
        """
        out = {}
        for nm, k in zip(self.names, self._free):
            p = self._params[k]
            if p.bounds is not None:
                lo, hi = p.bounds
                out[nm] = (math.log(lo), math.log(hi)) if p.positive else (lo, hi)
        return out

    def physical(self, j: int, t: float) -> float:
        """Parameter ``j``'s value (in its unit) at the design variable ``t``.

        Examples
        --------
        >>> import math
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> round(par.physical(0, math.log(3.0)), 12)
        3.0
        """
        return math.exp(t) if self._params[self._free[j]].positive else float(t)

    def values(self, theta: Any) -> dict[str, float]:
        """The free parameters' physical values at ``theta`` (name to value, in :attr:`units`).

        Examples
        --------
        >>> import math
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> round(par.values([math.log(50.0)])["c1.lowpass.f_hz"], 9)
        50.0
        """
        v = np.asarray(self._functions()["v"](np.asarray(theta, dtype=float).reshape(-1))).reshape(-1)
        return dict(zip(self.names, v.tolist()))

    def discretized(self, Ts: float, method: str = "zoh") -> "BlockStructure":
        """The same blocks as a sampled controller: each unit's exact zero-order hold at ``Ts``.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.blocks import Block, block_structure
        >>> d = block_structure([Block("lowpass", {"f_hz": 1.0})], 1, 1).discretized(0.1)
        >>> bool(np.isclose(d.K([])[1, 1], np.exp(-0.2 * np.pi)))
        True
        """
        if method != "zoh":
            raise ArgumentError(f"a block structure is sampled by zero-order hold (method 'zoh'), got {method!r}")
        t = float(Ts)
        if not (math.isfinite(t) and t > 0):
            raise ArgumentError(f"Ts must be finite and > 0 (s), got {Ts!r}")
        return BlockStructure(self._units, self.m, self.q, self._spec, Ts=t)

    def to_dict(self, theta: Any = None) -> dict:
        """The structure as recorded in a controller file: the blocks with their values at
        ``theta`` (default the start), how channels are tied, the sampling.

        Examples
        --------
        >>> from mancal.loop.blocks import Block, block_structure
        >>> block_structure([Block("gain", {"k": 3.0}, free=("k",))], 1, 1).to_dict([2.0])["blocks"][0]["values"]
        {'k': 2.0}
        """
        got = self.values(self.start() if theta is None else theta)
        unit = self._units[0] if self._units else None
        out = []
        for blk in self._spec["blocks"]:
            vals = {k: (np.asarray(x).tolist() if np.ndim(x) else float(x)) for k, x in blk.values.items()}
            grp = "mimo" if blk.mimo else (unit.group if unit else "")
            for nm in list(vals):
                key = ".".join(x for x in (grp, blk.label, nm) if x)
                if key in got:
                    vals[nm] = got[key]
            out.append({"kind": blk.kind, "name": blk.label, "values": vals, "free": list(blk.free),
                        "parallel": blk.parallel, "bounds": {k: list(b) for k, b in blk.bounds.items()},
                        "mimo": blk.mimo})
        return {"form": "blocks", "m": self.m, "q": self.q, "blocks": out,
                **{k: self._spec[k] for k in ("channels", "pairing", "groups", "group_names")},
                "names": list(self.names), "units": list(self.units), "values": got, "Ts": self.Ts,
                "hold": None if self.Ts is None else "zoh",
                "note": "blocks[].values at the first group (every group's under values); a statespace block's "
                        "entries are named A11.., B1.., C1.., D"}

    def theta_of(self, values: Mapping[str, float]) -> np.ndarray:
        """The design variables of the free parameters' values (inverse of :meth:`values`).

        Parameters
        ----------
        values : mapping of str to float
            A value for each of :attr:`names`, in its unit.

        Returns
        -------
        ndarray, shape (p,)

        Examples
        --------
        >>> import math
        >>> from mancal.loop.blocks import Block, block_structure
        >>> par = block_structure([Block("lowpass", {"f_hz": 1.0}, free=("f_hz",))], 1, 1)
        >>> bool(math.isclose(par.theta_of({"c1.lowpass.f_hz": 50.0})[0], math.log(50.0)))
        True
        """
        missing = [nm for nm in self.names if nm not in values]
        if missing:
            raise ParameterError(f"the block structure's values lack {', '.join(missing)}")
        out = []
        for nm, k in zip(self.names, self._free):
            positive = self._params[k].positive
            v = values[nm]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
                raise ParameterError(f"the value of {nm} must be a finite number{' > 0' if positive else ''}, "
                                     f"got {v!r}")
            out.append(math.log(v) if positive else float(v))
        return np.array(out)


def block_structure(blocks: Sequence[Block], m: int, q: int, *, pairing: Sequence[tuple[int, int]] | None = None,
                    groups: Sequence[Sequence[int]] | None = None, group_names: Sequence[str] | None = None,
                    channel_names: Sequence[str] | None = None, tied: bool = False) -> BlockStructure:
    """One controller of ``blocks`` per channel (input ``i`` from sensor ``j``), tied by groups.

    Parameters
    ----------
    blocks : sequence of Block
        The channel's blocks in signal order (``mimo`` blocks: one controller beside them).
    m, q : int
        Plant inputs and sensors.
    pairing : sequence of (input, sensor), optional
        Default input ``i`` with sensor ``i``.
    groups : sequence of sequences of channel indices, optional
        Channels sharing their parameters (0-based); default each its own (or all: ``tied``).
    group_names : sequence of str, optional
        The groups' names in parameter names (default the first channel's name).
    channel_names : sequence of str, optional
        Default ``c1``, ``c2``, ...
    tied : bool
        One group of every channel (names without a channel prefix).

    Returns
    -------
    BlockStructure

    Raises
    ------
    ParameterError
        A bad block (kind, value, bound, free name) or grouping.

    Examples
    --------
    >>> from mancal.loop.blocks import Block, block_structure
    >>> par = block_structure([Block("gain", {"k": -1.0}, free=("k",))], 2, 2, tied=True)
    >>> par.names, par.K([-3.0]).tolist()
    (('gain.k',), [[-3.0, 0.0], [0.0, -3.0]])
    """
    if pairing is None:
        if m != q:
            raise ArgumentError(f"with m = {m} inputs and q = {q} sensors pass pairing= [(input, sensor), ...]")
        pairing = [(i, i) for i in range(m)]
    pairs = [(int(i), int(j)) for i, j in pairing]
    if any(not (0 <= i < m and 0 <= j < q) for i, j in pairs) or len({i for i, _ in pairs}) != len(pairs):
        raise ArgumentError(f"pairing entries must be distinct inputs in 0..{m - 1} with sensors in 0..{q - 1}, "
                            f"got {pairing!r}")
    nch = len(pairs)
    names = list(channel_names) if channel_names is not None else [f"c{c + 1}" for c in range(nch)]
    if tied:
        groups, group_names = [list(range(nch))], [""]
    groups = [list(g) for g in groups] if groups is not None else [[c] for c in range(nch)]
    flat = sorted(c for g in groups for c in g)
    if flat != list(range(nch)):
        raise ParameterError(f"channel groups must cover each of the {nch} channels once, got {groups}")
    gnames = list(group_names) if group_names is not None else [names[g[0]] for g in groups]
    chan = [b for b in blocks if not b.mimo]
    mimo = [b for b in blocks if b.mimo]
    if not blocks:
        raise ParameterError("a block-structured controller needs at least one block")
    of = {c: gnames[k] for k, g in enumerate(groups) for c in g}
    units = [_Unit(of[c], (j,), (i,), tuple(chan)) for c, (i, j) in enumerate(pairs)] if chan else []
    if mimo:
        units.append(_Unit("mimo", tuple(range(q)), tuple(range(m)), tuple(mimo)))
    spec = {"blocks": list(blocks), "groups": [[names[c] for c in g] for g in groups], "group_names": gnames,
            "channels": names, "pairing": [list(pr) for pr in pairs]}
    return BlockStructure(units, m, q, spec)
