"""The bound's plant with voltage-driven coils: the coil currents as states, the bus voltage as the input limit.

With a voltage amplifier the control current of each input channel is a state of the coil
equation (:class:`mancal.loop.plant.CoilFigures`, per channel ``L``, ``R``, the back-EMF map
``E``)::

    x' = A x + B i,        L i' = v - R i - E x,        |v_j| <= V_bus - bias drop_j,

so the augmented plant ``z = [x; i]``, ``z' = A_a z + B_a v`` has

    A_a = [[A, B], [-L^-1 E, -L^-1 R]],        B_a = [[0], [L^-1]].

The cost keeps today's terms on the mechanical state and on the current and adds a small weight
on the control voltage (needed for a regular Riccati tail and a strongly convex dual bound)::

    l = x'Qx + i'R i + v'R_v v,      R_v = rho diag(R_jj / R_coil,j^2)

(``rho`` ``voltage_weight``, default :data:`DEFAULT_VOLTAGE_WEIGHT`): ``R_v`` weighs a voltage
as ``rho`` times the current it holds in the coil's resistance at DC. With ``L -> 0`` and a
large bus, ``i`` follows ``(v - E x) / R`` at once and the cost tends to today's ``x'Qx + u'Ru``
up to the ``rho`` term, so the bound tends to today's. The limit ``|i_j| <= I_max`` is a state
limit, imposed at the nodes as the gap limit is (a relaxation, so still a lower bound): it
enters the gap rows as rows ``e_{n+j} glim / I_max`` (``|i_j| glim / I_max <= glim``), with
multipliers, costate jumps and all. The bound argument of :mod:`mancal.analysis.bound` holds
unchanged for the augmented LTI plant: the tail weight is the augmented plant's Riccati solution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mancal.analysis.bound_transcription import BoundPlant, BoundProblem, GapRows, Tail
from mancal.errors import ArgumentError, ParameterError
from mancal.laws.lqr import lqr_gain
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.plant import CoilFigures, coil_figures

__all__ = ["DEFAULT_VOLTAGE_WEIGHT", "CoilAugmentation", "VoltageBoundProblem", "coil_augmentation",
           "voltage_bound_problem", "voltage_activity"]

#: ``rho`` of ``R_v``: a voltage weighs 1e-6 of the current it holds in the coil resistance.
DEFAULT_VOLTAGE_WEIGHT = 1e-6


@dataclass(frozen=True, eq=False)
class CoilAugmentation:
    """The augmented plant ``z = [x; i]``, ``z' = A z + B v`` and its cost weights.

    Attributes
    ----------
    A : ndarray, shape (n + m, n + m)
    B : ndarray, shape (n + m, m)
        Input: the control voltage ``v`` (V).
    Q : ndarray, shape (n + m, n + m)
        ``diag(Q, R)``: the system's weights on the state and on the current.
    R : ndarray, shape (m, m)
        ``R_v`` (1/V^2 in cost units).
    headroom : ndarray, shape (m,)
        ``V_bus`` less each channel's bias drop (V): the box on ``v``.
    bus_voltage : float
        ``V_bus`` (V).
    figures : CoilFigures
        The channel figures used (``L``, ``R``, back-EMF; their source).
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    headroom: np.ndarray
    bus_voltage: float
    figures: CoilFigures


def coil_augmentation(system, bus_voltage: float, coils: VoltageAmplifierSpec | None = None,
                      voltage_weight: float = DEFAULT_VOLTAGE_WEIGHT) -> CoilAugmentation:
    """The augmented plant of ``system`` with voltage-driven coils on a bus of ``bus_voltage``.

    Parameters
    ----------
    system : System
        A loaded system; its coil figures come from ``system.plant.coils`` (the coil equation of
        a model package) unless ``coils`` gives them.
    bus_voltage : float
        ``V_bus`` (V), above every channel's bias drop.
    coils : VoltageAmplifierSpec, optional
        Overrides of the figures: its ``inductance`` (H), ``resistance`` (Ohm) and ``back_emf``
        (V s/m) where not ``None`` (its bus voltage is ignored: ``bus_voltage`` is used).
    voltage_weight : float
        ``rho`` of ``R_v`` (module docstring), ``> 0``.

    Returns
    -------
    CoilAugmentation
        The augmented matrices, the weights ``diag(Q, R)`` and ``R_v``, the headroom (V) and the
        channel figures used.

    Raises
    ------
    ArgumentError
        A bad ``bus_voltage`` (not positive, or not above a bias drop) or ``voltage_weight``;
        a system with no coil data and no ``coils`` figures (the message names ``bus_voltage``).

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> s = mancal.load_system("prototype")
    >>> aug = coil_augmentation(s, 100.0, VoltageAmplifierSpec(inductance=0.05, resistance=1.0))
    >>> aug.A.shape, aug.B.shape, round(float(aug.headroom[0]), 2)     # the bus less the winding's carrier
    ((12, 12), (12, 4), 28.56)
    """
    V = _positive_value(bus_voltage, "bus_voltage")
    rho = _positive_value(voltage_weight, "voltage_weight")
    spec = coils if coils is not None else VoltageAmplifierSpec()
    if not isinstance(spec, VoltageAmplifierSpec):
        raise ArgumentError(f"coils must be a VoltageAmplifierSpec (inductance, resistance, back_emf), got "
                            f"{type(coils).__name__}")
    has_model = getattr(system, "is_physical", False) and getattr(system.plant, "coils", None) is not None
    if not has_model and (spec.inductance is None or spec.resistance is None):
        raise ArgumentError(f"bus_voltage needs the coil figures: system {system.name!r} has no coil data (a model "
                            "package with the coil equation has it); give coils=VoltageAmplifierSpec(inductance=..., "
                            "resistance=...)")
    try:
        fig = coil_figures(system, replace(spec, bus_voltage=None))
    except ParameterError as exc:      # e.g. back-EMF figures on a system without bearing axes
        raise ArgumentError(f"bus_voltage: {exc}") from None
    if np.any(V <= fig.bias_drop):
        raise ArgumentError(f"bus_voltage = {V:g} V leaves no headroom over the bias drop of "
                            f"{float(np.max(fig.bias_drop)):.4g} V (the coils' bias voltage: R I_0, or a "
                            "winding's carrier)")
    fig = replace(fig, headroom=V - fig.bias_drop)
    A, B = np.asarray(system.A, dtype=float), np.asarray(system.B, dtype=float)
    n, m = B.shape
    invL = 1.0 / fig.inductance
    Aa = np.zeros((n + m, n + m))
    Aa[:n, :n], Aa[:n, n:] = A, B
    Aa[n:, n:] = -np.diag(invL * fig.resistance)
    if fig.emf is not None:
        Aa[n:, :n] = -invL[:, None] * fig.emf
    Ba = np.zeros((n + m, m))
    Ba[n:] = np.diag(invL)
    R = np.asarray(system.R, dtype=float)
    Qa = np.zeros((n + m, n + m))
    Qa[:n, :n], Qa[n:, n:] = np.asarray(system.Q, dtype=float), R
    Rv = rho * np.diag(np.diag(R) / fig.resistance ** 2)
    return CoilAugmentation(A=Aa, B=Ba, Q=Qa, R=Rv, headroom=V - fig.bias_drop, bus_voltage=V,
                            figures=fig)


def _positive_value(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ArgumentError(f"{name} must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class VoltageBoundProblem(BoundProblem):
    """A :class:`BoundProblem` on the augmented plant: the input box is the voltage headroom.

    ``gap`` holds the mechanical gap rows first (``mechanical_rows`` of them) and then one row
    per current limit; ``I_max`` is the current limit (A).
    """

    voltage_limit: np.ndarray | None = None     # (m,) V
    mechanical_rows: int = 0
    bus_voltage: float = math.inf
    mechanical_gap: GapRows | None = None       # the gap rows alone (n + m columns), for the report

    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``lo``, ``hi`` (m,) (V) on the control voltage: ``|v_j| <= headroom_j``.

        Examples
        --------
        >>> import numpy as np
        >>> pb = VoltageBoundProblem(plant=None, system=None, model="lti", x0=np.ones(2), T=1.0, I_max=1.0,
        ...                          gap=None, tail=None, xs=np.ones(2), us=1.0, max_iter=1,
        ...                          voltage_limit=np.array([3.0, 4.0]))
        >>> [v.tolist() for v in pb.input_box()]
        [[-3.0, -4.0], [3.0, 4.0]]
        """
        lim = np.asarray(self.voltage_limit, dtype=float)
        return -lim, lim


def _current_rows(gap: GapRows | None, n: int, m: int, I_max: float) -> tuple[GapRows | None, GapRows | None, int]:
    """The augmented gap rows: the mechanical ones widened to ``n + m`` columns, then the current rows."""
    mech = None
    if gap is not None:
        Tx, Ty, glim = gap
        mech = (np.pad(Tx, ((0, 0), (0, m))), np.pad(Ty, ((0, 0), (0, m))), glim)
    if not math.isfinite(I_max):
        return mech, mech, 0 if mech is None else mech[0].shape[0]
    glim = mech[2] if mech is not None else I_max
    Cx = np.zeros((m, n + m))
    Cx[:, n:] = np.eye(m) * (glim / I_max)
    if mech is None:
        return (Cx, np.zeros_like(Cx), glim), None, 0
    return (np.vstack([mech[0], Cx]), np.vstack([mech[1], np.zeros_like(Cx)]), glim), mech, mech[0].shape[0]


def voltage_bound_problem(problem: BoundProblem, aug: CoilAugmentation) -> VoltageBoundProblem:
    """Today's LTI ``problem`` moved onto the augmented plant of ``aug``.

    The start is ``[x0; 0]`` (the coils at their bias), the horizon and the mechanical scales are
    kept, the currents are scaled by ``I_max`` (or 1) and the voltage by the largest headroom;
    the tail is the augmented plant's Riccati solution (module docstring).

    Parameters
    ----------
    problem : BoundProblem
        The checked LTI problem of :func:`mancal.analysis.bound.optimal_bound`.
    aug : CoilAugmentation
        The augmented plant.

    Returns
    -------
    VoltageBoundProblem
        The problem on ``z = [x; i]`` with the voltage box, the current rows and the augmented tail.

    Raises
    ------
    ArgumentError
        A loaded system (operating input not zero): its current box is not symmetric.

    Examples
    --------
    >>> import numpy as np, mancal
    >>> from mancal.analysis.bound import optimal_bound
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> b = optimal_bound("prototype", 1e-4 * np.eye(8)[0], intervals=30, bus_voltage=100.0,
    ...                   coils=VoltageAmplifierSpec(inductance=0.01, resistance=1.0))
    >>> b.trajectory.x.shape, b.certified
    ((31, 12), True)
    """
    if problem.u_op is not None:
        raise ArgumentError(f"bus_voltage: system {problem.system.name!r} is linearised at a loaded operating point; "
                            "the bound with voltage-driven coils needs the centre and bias")
    n, m = problem.plant.B0.shape
    plant = BoundPlant(aug.A, aug.B, np.zeros_like(aug.B), np.zeros_like(aug.B), 0.0, aug.Q, aug.R)
    P = lqr_gain(aug.A, aug.B, aug.Q, aug.R)[1]
    tail = Tail(P_T=P, info={"periods": 0, "change": 0.0, "converged": True}, P_0=P, kind="riccati")
    gap, mech, k = _current_rows(problem.gap, n, m, problem.I_max)
    i_scale = problem.I_max if math.isfinite(problem.I_max) else 1.0
    return VoltageBoundProblem(
        plant=plant, system=problem.system, model="lti", x0=np.concatenate([problem.x0, np.zeros(m)]), T=problem.T,
        I_max=problem.I_max, gap=gap, tail=tail, xs=np.concatenate([problem.xs, np.full(m, i_scale)]),
        us=float(np.max(aug.headroom)), max_iter=problem.max_iter, voltage_limit=aug.headroom, mechanical_rows=k,
        bus_voltage=aug.bus_voltage, mechanical_gap=mech)


def voltage_activity(problem: VoltageBoundProblem, X: np.ndarray, U: np.ndarray) -> dict[str, Any]:
    """What the augmented optimum does at the limits.

    Parameters
    ----------
    problem : VoltageBoundProblem
        The problem solved: its current limit and voltage headroom.
    X : ndarray, shape (N + 1, n + m)
        The states ``[x; i]`` at the nodes.
    U : ndarray, shape (N, m)
        The control voltages (V).

    Returns
    -------
    dict
        ``max_abs_current`` (m,) A, ``max_abs_voltage`` (m,) V, and the counts ``current``
        (nodes with ``|i_j| >= I_max``), ``voltage`` (intervals with ``|v_j|`` at the headroom),
        both to 1e-6 relative.

    Examples
    --------
    >>> import numpy as np
    >>> pb = VoltageBoundProblem(plant=None, system=None, model="lti", x0=np.ones(3), T=1.0, I_max=1.0,
    ...                          gap=None, tail=None, xs=np.ones(3), us=1.0, max_iter=1,
    ...                          voltage_limit=np.array([2.0]))
    >>> a = voltage_activity(pb, np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 1.0]]), np.array([[-2.0]]))
    >>> a["current"], a["voltage"], a["max_abs_voltage"].tolist()
    (1, 1, [2.0])
    """
    m = U.shape[1]
    i = X[:, -m:]
    lim = np.asarray(problem.voltage_limit, dtype=float)
    cur = int(np.sum(np.abs(i[1:]) >= problem.I_max * (1 - 1e-6))) if math.isfinite(problem.I_max) else 0
    return {"max_abs_current": np.max(np.abs(i), axis=0), "max_abs_voltage": np.max(np.abs(U), axis=0),
            "current": cur, "voltage": int(np.sum(np.abs(U) >= lim * (1 - 1e-6)))}
