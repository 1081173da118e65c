"""Flexible rotors from ROSS: the uncertainty of the modal frequencies, and the margin a controller
keeps against it.

A finite-element rotor's bending frequencies are known to a few per cent (the shaft's modulus,
the disks' fits, the mesh); a controller that stabilizes the nominal modal plant
(:func:`mancal.interop.ross_plant.rotor_plant`) may lose a non-collocated mode when its
frequency moves. This module builds the frequency-shifted plants, measures how far the
frequencies may move before the loop goes unstable, and gives the scenario models of a design
that keeps a decay rate on all of them.

Shifted plants
--------------
In the plant's modal coordinates ``x = [eta; eta']`` the kept modes have ``eta'' + D_m eta' +
Lambda eta = Phi' B_f K_i i`` with ``D_m = Phi' (C + Omega G) Phi``. A scaling ``F = diag(f_k)``
of the flexible modes' natural frequencies (``f_k = 1`` on the unstable rigid-body modes, whose
``lambda < 0`` is the bearings' negative stiffness and no structural frequency) gives

    Lambda -> F^2 Lambda,      Phi' C Phi -> F_d (Phi' C Phi) F_d,      Phi' Omega G Phi unchanged,

with the mode shapes ``Phi`` (hence ``B``, the sensor readings and the cost) kept. ``C`` and
``Omega G`` are the symmetric and skew parts of ``D_m``. The damping law says how the shaft's
structural damping follows the stiffness: ``"stiffness"`` (the default, ``F_d = F``) keeps
the example rotor's stiffness-proportional law ``C = beta K``: a mode whose stiffness is scaled
by ``f^2`` has its damping scaled by ``f^2`` too, its damping ratio ``beta f w / 2`` by ``f``;
``"ratio"`` (``F_d = F^(1/2)``) keeps each mode's damping ratio. The gyroscopic part is inertia
and does not move. An axially symmetric rotor's modes come in x and y copies of one frequency
(any rotation of the pair is a mode too): the factors act on *groups* of kept modes of one
frequency (:func:`flexible_groups`), so the result does not depend on the basis LAPACK
returned. The shifted plant's :meth:`~mancal.interop.ross_plant.FlexiblePlant.full_order` model
has the same kept modes shifted in physical coordinates (``K_t -> K_t + M Phi_k (F^2 - I)
Lambda_k Phi_k' M`` and the damping likewise) and the dropped ones as they were.

The margins
-----------
:func:`frequency_margin` finds, for one controller, the smallest fraction ``delta`` at which
the loop reaches its boundary (the sampled loop's spectral radius 1, the continuous loop's
spectral abscissa 0, or the decay rate or damping ratio of a
:class:`~mancal.loop.requirements.ModalRequirement`) when every flexible frequency is scaled
by ``1 + delta`` or ``1 - delta`` together, and when each frequency group is shifted alone. Each
direction is scanned outwards from ``delta = 0`` in steps of ``step`` to the first sign change
of the boundary function (so that the first crossing is found, not a later one), and the
crossing is located in that step by Brent's method. The margin is the smallest of these
crossings, with the scenario and direction that give it. It is the margin over the scenarios
examined, an upper bound of the margin over every combination of factors in
``[1 - delta, 1 + delta]`` (an excursion past the boundary and back within one step is not seen).

:func:`gain_margin` is the classical one: the factors ``k`` on the controller's output (every
channel together) between which the loop stays stable. An open-loop unstable plant has a lower
gain margin as well as an upper one.

Examples
--------
>>> import numpy as np
>>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
>>> from mancal.interop.ross_scenarios import flexible_groups, shifted_plant
>>> ex = example_rotor()
>>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
>>> plant = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, modes=8)
>>> flexible_groups(plant)
((4, 5), (6, 7))
>>> np.round(shifted_plant(plant, 1.05).frequencies[4:], 2).tolist()
[75.56, 75.56, 153.26, 153.26]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from mancal.errors import ArgumentError, NumericalError
from mancal.interop.ross_plant import FlexiblePlant
from mancal.loop.augment import ControllerParametrization, augment_plant
from mancal.loop.elements import LoopSpec
from mancal.loop.plant import realistic_plant
from mancal.loop.requirements import ModalRequirement, attained, modal_spectrum
from mancal.loop.sampled import discrete_augment, sampled_plant
from mancal.model.params import MatrixSystemParameters
from mancal.model.systems import load_system

__all__ = ["DAMPING_LAWS", "flexible_groups", "shifted_plant", "scenario_factors", "scenario_loop",
           "frequency_scenarios", "ShiftBoundary", "FrequencyMargin", "frequency_margin", "GainMargin",
           "gain_margin"]

#: How the structural damping follows a shifted frequency (module docstring).
DAMPING_LAWS = ("stiffness", "ratio")
#: Relative distance of two kept frequencies below which they are one group (x and y copies).
_SAME = 1e-6


def flexible_groups(flex: FlexiblePlant) -> tuple[tuple[int, ...], ...]:
    """The kept flexible modes grouped by natural frequency, lowest first.

    Parameters
    ----------
    flex : FlexiblePlant

    Returns
    -------
    tuple of tuple of int
        Indices into the kept modes (``flex.frequencies``) of each group: the modes with
        ``lambda > 0`` whose frequencies agree to a relative ``1e-6`` (the x and y copies of a
        mode of an axially symmetric rotor). The unstable rigid-body modes are in none.

    Examples
    --------
    See the module docstring.
    """
    k = flex.frequencies.size
    lam = -np.diag(np.asarray(flex.system.A)[k:, :k])
    idx = [int(i) for i in np.argsort(flex.frequencies, kind="stable") if lam[i] > 0]
    groups: list[list[int]] = []
    for i in idx:
        if groups and abs(flex.frequencies[i] - flex.frequencies[groups[-1][0]]) <= _SAME * flex.frequencies[i]:
            groups[-1].append(i)
        else:
            groups.append([i])
    return tuple(tuple(g) for g in groups)


def _mode_factors(flex: FlexiblePlant, factors: Any) -> np.ndarray:
    """Per kept mode: 1 on the rigid-body modes, the group's factor on each flexible one."""
    groups = flexible_groups(flex)
    f = np.asarray(factors, dtype=float).reshape(-1)
    if f.size == 1:
        f = np.full(len(groups), float(f[0]))
    if f.size != len(groups):
        raise ArgumentError(f"factors: give one factor or one per flexible frequency group ({len(groups)}: "
                            f"{', '.join(f'{flex.frequencies[g[0]]:.1f}' for g in groups)} Hz), got {f.size}")
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ArgumentError(f"factors must be finite and > 0 (frequency scalings), got {f.tolist()}")
    out = np.ones(flex.frequencies.size)
    for g, fg in zip(groups, f):
        out[list(g)] = fg
    return out


def _full_order_shift(flex: FlexiblePlant, F: np.ndarray, Fd: np.ndarray) -> dict:
    """The physical matrices with the kept flexible modes shifted (module docstring)."""
    mt = flex.matrices
    M, K_t, D = mt["M"], mt["K_t"], mt["D"]
    C, Gy = (D + D.T) / 2, (D - D.T) / 2
    lam, Phi = sla.eigh(K_t, M)
    k = flex.frequencies.size
    kept = -np.diag(np.asarray(flex.system.A)[k:, :k])
    fa, fda = np.ones(lam.size), np.ones(lam.size)
    for j in np.flatnonzero(F != 1.0):
        # a kept mode's eigenvalue names its eigenspace (a repeated one: the pair as a whole)
        hit = np.abs(lam - kept[j]) <= 1e-7 * abs(kept[j])
        fa[hit], fda[hit] = F[j], Fd[j]
    MP = M @ Phi
    K_t2 = MP @ np.diag(fa ** 2 * lam) @ MP.T
    C2 = MP @ (fda[:, None] * (Phi.T @ C @ Phi) * fda[None, :]) @ MP.T
    out = dict(mt)
    out.update(K_t=(K_t2 + K_t2.T) / 2, D=(C2 + C2.T) / 2 + Gy, K_free=mt["K_free"] + (K_t2 + K_t2.T) / 2 - K_t)
    return out


def _shifted_system(flex: FlexiblePlant, F: np.ndarray, Fd: np.ndarray) -> Any:
    """The modal system with the kept modes' factors ``F`` (stiffness) and ``Fd`` (damping)."""
    A = np.array(flex.system.A, dtype=float)
    k = F.size
    lam = -np.diag(A[k:, :k])
    Dm = -A[k:, k:]
    S, Gy = (Dm + Dm.T) / 2, (Dm - Dm.T) / 2
    A[k:, :k] = -np.diag(F ** 2 * lam)
    A[k:, k:] = -(Fd[:, None] * S * Fd[None, :] + Gy)
    return load_system(MatrixSystemParameters(name="ross-modal", A=A, B=np.asarray(flex.system.B),
                                              Q=np.asarray(flex.system.Q), R=np.asarray(flex.system.R),
                                              kind="second-order",
                                              description="flexible rotor from ROSS (modal), frequencies shifted"))


def _law(flex: FlexiblePlant, factors: Any, damping: str) -> tuple[np.ndarray, np.ndarray]:
    """``(F, Fd)`` per kept mode of a damping law."""
    if damping not in DAMPING_LAWS:
        raise ArgumentError(f"damping must be one of {', '.join(DAMPING_LAWS)}, got {damping!r}")
    F = _mode_factors(flex, factors)
    return F, (F if damping == "stiffness" else np.sqrt(F))


def shifted_plant(flex: FlexiblePlant, factors: float | Sequence[float] | np.ndarray, *,
                  damping: str = "stiffness") -> FlexiblePlant:
    """The plant with its kept flexible modes' natural frequencies scaled, mode shapes kept.

    Parameters
    ----------
    flex : FlexiblePlant
    factors : float or sequence of float
        One factor for every flexible mode, or one per group of :func:`flexible_groups`
        (each > 0).
    damping : {"stiffness", "ratio"}
        How the structural damping follows (module docstring): stiffness-proportional
        (the damping ratio scales with the frequency) or a fixed damping ratio.

    Returns
    -------
    FlexiblePlant
        The same fields, its ``system`` (same inputs, states and weights), ``frequencies``,
        ``matrices`` (for :meth:`~mancal.interop.ross_plant.FlexiblePlant.full_order`) and
        ``truncation`` (the scaling, in words) those of the shifted rotor.

    Raises
    ------
    ArgumentError
        A factor not finite and positive, a count that is neither 1 nor the number of groups, an
        unknown damping law.

    Examples
    --------
    See the module docstring.
    """
    F, Fd = _law(flex, factors, damping)
    groups = flexible_groups(flex)
    shown = ", ".join(f"{flex.frequencies[g[0]]:.1f} Hz x {F[g[0]]:.6g}" for g in groups)
    return replace(flex, system=_shifted_system(flex, F, Fd), frequencies=flex.frequencies * F,
                   matrices=_full_order_shift(flex, F, Fd),
                   truncation=f"{flex.truncation}; flexible frequencies scaled ({damping} damping law): {shown}")


def scenario_factors(flex: FlexiblePlant, fraction: float, *, common: bool = True, per_mode: bool = True,
                     random: int = 0, seed: int = 0) -> list[tuple[str, np.ndarray]]:
    """Named factor vectors (one factor per flexible group) of the frequency scenarios.

    Parameters
    ----------
    flex : FlexiblePlant
    fraction : float
        In (0, 1): the scenarios scale frequencies by ``1 - fraction`` and ``1 + fraction``.
    common : bool
        Every group scaled together, down and up.
    per_mode : bool
        Each group shifted alone, down and up (``2 x groups`` scenarios).
    random : int
        That many more, each group's factor uniform in ``[1 - fraction, 1 + fraction]``.
    seed : int
        Of the random factors (:func:`numpy.random.default_rng`).

    Returns
    -------
    list of (str, ndarray)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
    >>> from mancal.interop.ross_scenarios import scenario_factors
    >>> ex = example_rotor()
    >>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    >>> plant = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, modes=8)
    >>> [(name, f.tolist()) for name, f in scenario_factors(plant, 0.05, common=False)][:2]
    [('72.0 Hz -5%', [0.95, 1.0]), ('72.0 Hz +5%', [1.05, 1.0])]
    """
    fr = float(fraction)
    if not (0.0 < fr < 1.0):
        raise ArgumentError(f"fraction must be in (0, 1), got {fraction!r}")
    groups = flexible_groups(flex)
    ng = len(groups)
    out: list[tuple[str, np.ndarray]] = []
    pct = f"{100 * fr:g}%"
    if common:
        out += [(f"all -{pct}", np.full(ng, 1 - fr)), (f"all +{pct}", np.full(ng, 1 + fr))]
    if per_mode:
        for j, g in enumerate(groups):
            for sign, s in ((-1.0, "-"), (1.0, "+")):
                f = np.ones(ng)
                f[j] = 1 + sign * fr
                out.append((f"{flex.frequencies[g[0]]:.1f} Hz {s}{pct}", f))
    rng = np.random.default_rng(seed)
    for r in range(int(random)):
        out.append((f"random {r + 1}", rng.uniform(1 - fr, 1 + fr, ng)))
    return out


def scenario_loop(flex: FlexiblePlant, spec: LoopSpec | None, nk: int) -> Any:
    """The augmented loop of a (shifted) flexible plant: realistic plant, sampled when the spec is.

    Parameters
    ----------
    flex : FlexiblePlant
    spec : LoopSpec or None
        The loop elements (default :class:`~mancal.loop.elements.LoopSpec`); its ``digital``
        part, when there is one, samples the loop.
    nk : int
        Controller order.

    Returns
    -------
    DiscreteAugmented or AugmentedPlant

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
    >>> from mancal.interop.ross_scenarios import scenario_loop
    >>> ex = example_rotor()
    >>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    >>> scenario_loop(rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, modes=8), None, 4).K_shape
    (8, 8)
    """
    return _closed(flex.system, flex.positions, spec, nk)


def _closed(system: Any, positions: np.ndarray, spec: LoopSpec | None, nk: int) -> Any:
    """The augmented loop of a modal system (:func:`scenario_loop`)."""
    spec = LoopSpec() if spec is None else spec
    rp = realistic_plant(system, spec, positions=positions)
    if spec.digital is None:
        return augment_plant(rp, nk)
    return discrete_augment(sampled_plant(rp, spec.digital), nk)


def frequency_scenarios(flex: FlexiblePlant, spec: LoopSpec | None, nk: int, fraction: float = 0.05, *,
                        common: bool = True, per_mode: bool = True, random: int = 0, seed: int = 0,
                        damping: str = "stiffness") -> tuple[Any, ...]:
    """The loops of the frequency scenarios, for ``ModalRequirement(..., scenarios=...)``.

    Parameters
    ----------
    flex, spec, nk
        As :func:`scenario_loop`.
    fraction, common, per_mode, random, seed
        As :func:`scenario_factors` (its order).
    damping : str
        As :func:`shifted_plant`.

    Returns
    -------
    tuple of DiscreteAugmented or AugmentedPlant

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
    >>> from mancal.interop.ross_scenarios import frequency_scenarios
    >>> ex = example_rotor()
    >>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    >>> len(frequency_scenarios(rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, modes=8), None, 4))
    6
    """
    return tuple(scenario_loop(shifted_plant(flex, f, damping=damping), spec, nk)
                 for _, f in scenario_factors(flex, fraction, common=common, per_mode=per_mode, random=random,
                                              seed=seed))


def _boundary(loop: Any, K: np.ndarray, requirement: ModalRequirement | None) -> float:
    """Negative inside: ``rho - 1`` (sampled), ``max Re`` (continuous), or the requirement's
    normalized row (``1 + Re s / sigma``, ``1 - zeta / zeta_min``) at its worst mode."""
    Acl = loop.closed_loop(K)
    Ts = getattr(loop, "Ts", None)
    lam = np.linalg.eigvals(Acl)
    if requirement is None:
        return float(np.max(np.abs(lam)) - 1.0) if Ts is not None else float(np.max(lam.real))
    if requirement.kind == "decay":
        top = math.log(float(np.max(np.abs(lam)))) / Ts if Ts is not None else float(np.max(lam.real))
        return 1.0 + top / requirement.limit
    value, _ = attained(requirement, modal_spectrum(Acl, [], Ts))
    return 1.0 - value / requirement.limit


def _first_crossing(fun: Callable[[float], float], step: float, limit: float) -> float:
    """The smallest ``d`` in ``(0, limit]`` with ``fun(d) = 0`` after the first sign change of a
    scan in ``step`` (``inf`` if none); ``fun(0) < 0``."""
    lo = 0.0
    n = max(1, int(math.ceil(limit / step - 1e-9)))
    for i in range(1, n + 1):
        hi = min(i * step, limit)
        v = fun(hi)
        if v >= 0.0:
            return hi if v == 0.0 else float(brentq(fun, lo, hi, xtol=1e-13, rtol=4 * np.finfo(float).eps))
        lo = hi
    return math.inf


@dataclass(frozen=True)
class ShiftBoundary:
    """Where one kind of shift takes the loop to its boundary.

    Attributes
    ----------
    scenario : str
        ``"all"`` (every flexible frequency scaled together) or ``"<f> Hz"`` (that group alone).
    group : int or None
        Index in :func:`flexible_groups` (``None`` for ``"all"``).
    down, up : float
        The fractions ``delta`` of the first crossing for the factor ``1 - delta`` and
        ``1 + delta`` (``inf``: none up to the search limit).
    """

    scenario: str
    group: int | None
    down: float
    up: float

    def factors(self, groups: int, direction: str) -> np.ndarray:
        """The factor vector (one per group) at the boundary in ``direction`` (``"down"``/``"up"``).

        Examples
        --------
        >>> ShiftBoundary("all", None, 0.1, 0.2).factors(2, "up").tolist()
        [1.2, 1.2]
        """
        d = self.down if direction == "down" else self.up
        f = 1.0 - d if direction == "down" else 1.0 + d
        out = np.ones(groups)
        if self.group is None:
            out[:] = f
        else:
            out[self.group] = f
        return out


@dataclass(frozen=True)
class FrequencyMargin:
    """The margin of a controller against the flexible modes' frequency uncertainty.

    Attributes
    ----------
    delta : float
        The smallest crossing over the scenarios (``inf``: none up to ``limit``).
    scenario : str
        The limiting scenario (``"all"`` or a group's frequency).
    direction : str
        ``"down"`` or ``"up"``: the limiting direction.
    common : ShiftBoundary
    modes : tuple of ShiftBoundary
        One per group shifted alone (every group of :func:`flexible_groups` by default, in its
        order).
    boundary : str
        What was crossed: ``"spectral radius 1"``, ``"spectral abscissa 0"`` or a requirement's name.
    limit : float
        The search limit.
    """

    delta: float
    scenario: str
    direction: str
    common: ShiftBoundary
    modes: tuple[ShiftBoundary, ...] = field(repr=False)
    boundary: str
    limit: float

    @property
    def limiting(self) -> ShiftBoundary:
        """The :class:`ShiftBoundary` of the limiting scenario."""
        return next(b for b in (self.common,) + self.modes if b.scenario == self.scenario)

    @property
    def text(self) -> str:
        """The margin in one sentence, from the computed values.

        Examples
        --------
        >>> b = ShiftBoundary("all", None, 0.1, 0.2)
        >>> FrequencyMargin(0.1, "all", "down", b, (), "spectral radius 1", 0.5).text
        'spectral radius 1 kept for frequency shifts within +/-10.00 %: limited by all frequencies -10.00 %'
        """
        if not math.isfinite(self.delta):
            return f"{self.boundary} kept for every shift examined, up to +/-{100 * self.limit:.2f} %"
        who = "all frequencies" if self.scenario == "all" else f"the {self.scenario} mode alone"
        sign = "-" if self.direction == "down" else "+"
        return (f"{self.boundary} kept for frequency shifts within +/-{100 * self.delta:.2f} %: limited by {who} "
                f"{sign}{100 * self.delta:.2f} %")


def frequency_margin(flex: FlexiblePlant, par: ControllerParametrization, theta: Any, spec: LoopSpec | None = None,
                     *, requirement: ModalRequirement | None = None, limit: float = 0.2, step: float = 0.01,
                     per_mode: bool | Sequence[int] = True, damping: str = "stiffness") -> FrequencyMargin:
    """The largest fraction of modal frequency shift the controller keeps the loop stable for.

    Parameters
    ----------
    flex : FlexiblePlant
        The nominal plant.
    par : ControllerParametrization
        The controller's structure on the loop of ``spec`` (discretized for a sampled loop:
        :func:`mancal.loop.sampled.discretize_parametrization`).
    theta : array_like, shape (p,)
    spec : LoopSpec, optional
        The loop (:func:`scenario_loop`).
    requirement : ModalRequirement, optional
        The boundary is this decay rate or damping ratio instead of stability.
    limit : float
        Largest fraction searched, in (0, 1).
    step : float
        The outward scan's step (module docstring).
    per_mode : bool or sequence of int
        Also shift each frequency group alone (``True``), none (``False``), or the groups of
        these indices in :func:`flexible_groups`.
    damping : str
        As :func:`shifted_plant`.

    Returns
    -------
    FrequencyMargin

    Raises
    ------
    ArgumentError
        ``limit`` or ``step`` out of range.
    NumericalError
        The nominal loop is already outside the boundary (no margin to measure).

    Examples
    --------
    See ``docs/reference/modal_uncertainty.rst`` (the ROSS rotor's filtered PD).
    """
    if not (0.0 < limit < 1.0) or not (0.0 < step <= limit):
        raise ArgumentError(f"limit must be in (0, 1) and step in (0, limit], got limit={limit!r}, step={step!r}")
    K = par.K(np.asarray(theta, dtype=float))
    ng = len(flexible_groups(flex))

    def value(f: np.ndarray) -> float:
        # only the modal system: the full-order matrices of shifted_plant are not needed here
        return _boundary(_closed(_shifted_system(flex, *_law(flex, f, damping)), flex.positions, spec, par.nk), K,
                         requirement)

    nominal = _boundary(scenario_loop(flex, spec, par.nk), K, requirement)
    what = (requirement.name if requirement is not None
            else "spectral radius 1" if (spec or LoopSpec()).digital is not None else "spectral abscissa 0")
    if nominal >= 0.0:
        raise NumericalError(f"the nominal loop is not inside the boundary ({what}; value {nominal:.4g}): "
                             "no frequency margin")

    def crossings(name: str, group: int | None) -> ShiftBoundary:
        def shifted(sign: float) -> Callable[[float], float]:
            def fun(d: float) -> float:
                f = np.ones(ng)
                if group is None:
                    f[:] = 1 + sign * d
                else:
                    f[group] = 1 + sign * d
                return value(f)
            return fun
        return ShiftBoundary(name, group, _first_crossing(shifted(-1.0), step, limit),
                             _first_crossing(shifted(1.0), step, limit))

    common = crossings("all", None)
    groups = flexible_groups(flex)
    chosen = range(ng) if per_mode is True else () if per_mode is False else [int(j) for j in per_mode]
    if any(not 0 <= j < ng for j in chosen):
        raise ArgumentError(f"per_mode: group indices are 0..{ng - 1} (flexible_groups), got {list(chosen)}")
    modes = tuple(crossings(f"{flex.frequencies[groups[j][0]]:.1f} Hz", j) for j in chosen)
    best = min([(b.down, b.scenario, "down") for b in (common,) + modes]
               + [(b.up, b.scenario, "up") for b in (common,) + modes], key=lambda t: t[0])
    return FrequencyMargin(delta=best[0], scenario=best[1], direction=best[2], common=common, modes=modes,
                           boundary=what, limit=limit)


@dataclass(frozen=True)
class GainMargin:
    """The factors on the controller's output between which the loop stays stable.

    Attributes
    ----------
    low : float
        The largest factor below 1 where it goes unstable (0: stable down to the search limit).
    high : float
        The smallest factor above 1 (``inf``: stable up to the search limit).
    """

    low: float
    high: float

    @property
    def low_db(self) -> float:
        """``20 log10(low)`` (dB, negative; ``-inf`` for none)."""
        return 20.0 * math.log10(self.low) if self.low > 0 else -math.inf

    @property
    def high_db(self) -> float:
        """``20 log10(high)`` (dB)."""
        return 20.0 * math.log10(self.high)


def gain_margin(loop: Any, K: Any, *, max_db: float = 60.0, step_db: float = 0.25) -> GainMargin:
    """The gain margins of a closed loop: every channel's controller output scaled by one factor.

    The command rows of ``K`` (the first ``m``, the controller's ``C_K`` and ``D_K``) are scaled
    by ``k``; the loop's boundary (spectral radius 1 of a sampled loop, abscissa 0 of a
    continuous one) is bracketed by a scan in ``log k`` from ``k = 1`` outwards in steps of
    ``step_db`` and located by Brent's method in ``log k``.

    Parameters
    ----------
    loop : DiscreteAugmented or AugmentedPlant
    K : array_like, shape loop.K_shape
        A stabilizing gain.
    max_db : float
        Search limit both ways (dB).
    step_db : float

    Returns
    -------
    GainMargin

    Raises
    ------
    ArgumentError
        ``K`` not of the loop's shape, a search limit or step that is not positive.
    NumericalError
        ``K`` does not stabilize the loop.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment
    >>> from mancal.interop.ross_scenarios import gain_margin
    >>> loop = augment([[1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])   # x' = x + k u
    >>> gm = gain_margin(loop, np.array([[-2.0]]))                               # stable for k > 1/2
    >>> round(gm.low, 9), gm.high
    (0.5, inf)
    """
    K = np.asarray(K, dtype=float)
    if K.shape != tuple(loop.K_shape):
        raise ArgumentError(f"gain_margin: K must have the loop's shape {tuple(loop.K_shape)}, got {K.shape}")
    if not (max_db > 0 and 0 < step_db <= max_db):
        raise ArgumentError(f"gain_margin: max_db must be > 0 and step_db in (0, max_db], got {max_db!r}, {step_db!r}")
    m = loop.m

    def fun(logk: float) -> float:
        Kk = K.copy()
        Kk[:m] *= 10.0 ** logk
        return _boundary(loop, Kk, None)

    if fun(0.0) >= 0.0:
        raise NumericalError("gain_margin needs a stabilizing gain (the loop at k = 1 is unstable)")
    step, lim = step_db / 20.0, max_db / 20.0
    up = _first_crossing(fun, step, lim)
    down = _first_crossing(lambda d: fun(-d), step, lim)
    return GainMargin(low=10.0 ** -down if math.isfinite(down) else 0.0,
                      high=10.0 ** up if math.isfinite(up) else math.inf)
