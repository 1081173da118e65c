"""The result of a realistic-loop simulation: one trajectory and its figures.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.controller import controller_from_gain
>>> from mancal.simulation.realistic import simulate_realistic
>>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
>>> type(simulate_realistic("academic", ctl, [1e-4, 0, 0, 0], 0.001)).__name__
'RealisticResult'
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.simulation.simulate import Event

__all__ = ["RealisticEvent", "RealisticResult", "assemble_result"]


#: One event record for every simulation: :class:`mancal.simulation.simulate.Event` (``kind``
#: ``"contact"``, ``"current"``, or ``"diverged"`` from the fast batched simulation).
RealisticEvent = Event


@dataclass(frozen=True, eq=False)
class RealisticResult:
    """A realistic-loop trajectory.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Output times (s): the sample instants and ``substeps - 1`` points inside each sample.
    x : ndarray, shape (K, n)
        Mechanical states.
    u : ndarray, shape (K, m)
        Command applied to the amplifiers (A; the held, delayed controller output).
    i : ndarray, shape (K, m)
        Coil control currents (amplifier outputs, A); on a plant linearised at a loaded
        operating point the deviations from its operating input ``u_op``.
    y : ndarray, shape (K, q)
        Sensor outputs ``s(t)`` (without the sampled noise).
    t_samples : ndarray, shape (k,)
        Sample instants.
    y_samples : ndarray, shape (k, q)
        What the controller read (noise included).
    v_samples : ndarray, shape (k, m)
        What it computed.
    model : str
    events : tuple of RealisticEvent
    terminated : bool
        Stopped at a contact before ``t_end``.
    bias_current : float or None
        ``I_0`` of a motor-bearing (``None`` for a matrix system).
    max_abs_bearing_displacement : ndarray or None, shape (p,)
        ``max |z_B|`` per bearing coordinate ``[x_a, x_b, y_a, y_b]`` (motor-bearings), from
        the centre (of ``x_op + x`` on a loaded plant).
    voltage : ndarray or None, shape (K, m)
        A voltage amplifier's control voltage at the output points (V; ``None``: a first-order
        current amplifier), under the command held up to each point.
    max_abs_voltage : ndarray or None, shape (m,)
        ``max |v_k|`` (V) over the trajectory, the instants just after each sample (where the
        new command makes ``v`` jump) included.
    voltage_headroom : ndarray or None, shape (m,)
        ``V_bus`` less the bias voltage (V; ``R I_0`` for DC coils at the centre), the bus limit
        of ``|v_k|`` (``None``: unlimited).
    operating_input : ndarray or None, shape (m,)
        ``u_op`` (A) of a plant linearised at a loaded operating point (``None``: the centre);
        the current limit applies to ``u_op + i``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import controller_from_gain
    >>> from mancal.simulation.realistic import simulate_realistic
    >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
    >>> res = simulate_realistic("academic", ctl, [1e-4, 0, 0, 0], 0.002)
    >>> res.max_abs_input.shape, res.max_abs_displacement.shape
    ((2,), (2,))
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    i: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    t_samples: np.ndarray = field(repr=False)
    y_samples: np.ndarray = field(repr=False)
    v_samples: np.ndarray = field(repr=False)
    model: str
    events: tuple[Event, ...]
    terminated: bool
    bias_current: float | None = None
    max_abs_bearing_displacement: np.ndarray | None = field(default=None, repr=False)
    voltage: np.ndarray | None = field(default=None, repr=False)
    max_abs_voltage: np.ndarray | None = field(default=None, repr=False)
    voltage_headroom: np.ndarray | None = field(default=None, repr=False)
    operating_input: np.ndarray | None = field(default=None, repr=False)

    @property
    def max_abs_input(self) -> np.ndarray:
        """``max_t |i_k(t)|`` per input (A): the coil control currents, shape (m,)."""
        return np.max(np.abs(self.i), axis=0)

    @property
    def max_abs_total_current(self) -> np.ndarray:
        """``max_t |u_op,k + i_k(t)|`` per input (A), shape (m,): what the bias current bounds
        (:attr:`max_abs_input` where the plant is linearised at the centre)."""
        return self.max_abs_input if self.operating_input is None else np.max(np.abs(self.i + self.operating_input),
                                                                                 axis=0)

    @property
    def max_abs_command(self) -> np.ndarray:
        """``max_t |u_k(t)|`` per input (A): the commands, shape (m,)."""
        return np.max(np.abs(self.u), axis=0)

    @property
    def max_abs_displacement(self) -> np.ndarray:
        """``max_t |x_j(t)|`` per position state (m, at the sensors), shape (n/2,)."""
        return np.max(np.abs(self.x[:, : self.x.shape[1] // 2]), axis=0)

    def to_dict(self, samples: bool = False) -> dict:
        """JSON-ready summary (``samples``: with ``t``, ``x``, ``u``, ``i``, ``y``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import controller_from_gain
        >>> from mancal.simulation.realistic import simulate_realistic
        >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
        >>> sorted(simulate_realistic("academic", ctl, [1e-4, 0, 0, 0], 0.001).to_dict())[:4]
        ['events', 'final_state', 'max_abs_bearing_displacement', 'max_abs_command']
        """
        d: dict[str, Any] = {
            "model": self.model,
            "t_final": float(self.t[-1]),
            "terminated": self.terminated,
            "events": [e.to_dict() for e in self.events],
            "max_abs_state": np.max(np.abs(self.x), axis=0),
            "max_abs_input": self.max_abs_input,
            "max_abs_command": self.max_abs_command,
            "max_abs_displacement": self.max_abs_displacement,
            "max_abs_bearing_displacement": self.max_abs_bearing_displacement,
            "within_bias_current": (None if self.bias_current is None
                                    else bool(np.all(self.max_abs_total_current <= self.bias_current))),
            "final_state": self.x[-1],
            "message": ("stopped at a bearing contact" if self.terminated
                        else "integrated to t_end"),
        }
        if self.operating_input is not None:      # a loaded plant: the total current u_op + i
            d["operating_input"] = self.operating_input
            d["max_abs_total_current"] = self.max_abs_total_current
        if self.max_abs_voltage is not None:       # a voltage amplifier: its peak against the bus
            d["max_abs_voltage"] = self.max_abs_voltage
            d["within_bus_voltage"] = (None if self.voltage_headroom is None else
                                       bool(np.all(self.max_abs_voltage <= self.voltage_headroom * (1 + 1e-9))))
        if samples:
            d.update(t=self.t, x=self.x, u=self.u, i=self.i, y=self.y)
        return d


def assemble_result(t: np.ndarray, X: np.ndarray, U: np.ndarray, n: int, m: int, q: int, ts: np.ndarray,
                    ys: np.ndarray, vs: np.ndarray, model: str, events: Any, terminated: bool,
                    mech: Any, coils: Any = None, max_abs_voltage: np.ndarray | None = None) -> RealisticResult:
    """A :class:`RealisticResult` from the output points ``X = [x, i, s]`` (K, n + m + q), the
    commands ``U`` (K, m), the samples ``ts``, ``ys``, ``vs`` and the events (sorted here).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Output times (s).
    X : ndarray, shape (K, n + m + q)
        Output points ``[x, i, s]``: mechanical states, coil currents (A), sensor outputs.
    U : ndarray, shape (K, m)
        The held commands (A).
    n, m, q : int
        Numbers of mechanical states, inputs and sensor outputs.
    ts : ndarray, shape (k,)
        Sample instants (s).
    ys : ndarray, shape (k, q)
        What the controller read.
    vs : ndarray, shape (k, m)
        What it computed.
    model : str
        ``"lti"``, ``"ltp"`` or ``"nonlinear"``.
    events : sequence of RealisticEvent
        The limit events (contact, current), in any order.
    terminated : bool
        The run stopped at a contact before its horizon.
    mech : Mechanics
        The plant's limits (bias current, sensor-to-bearing map, operating point) for the maxima.
    coils : mancal.loop.plant.CoilFigures, optional
        A voltage amplifier's coils: ``X`` is ``[x, i, s, xi]`` (K, n + 2 m + q) and the
        control voltage is computed at the points.
    max_abs_voltage : ndarray, optional, shape (m,)
        The voltage peak the simulation's watch kept (between the points included).

    Returns
    -------
    RealisticResult
        The trajectory, with the largest ``|u|`` (A) and bearing displacement (m).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.simulation.mechanics import plant_mechanics
    >>> from mancal.simulation.realistic_result import assemble_result
    >>> r = assemble_result(np.zeros(1), np.zeros((1, 8)), np.zeros((1, 2)), 4, 2, 2, np.zeros(0),
    ...                     np.zeros((0, 2)), np.zeros((0, 2)), "lti", [], False, plant_mechanics("academic"))
    >>> r.max_abs_input.shape
    (2,)
    """
    bearing = None
    if mech.sensor_to_bearing is not None:
        p = mech.sensor_to_bearing.shape[0]
        z = X[:, :p] if mech.operating_state is None else X[:, :p] + mech.operating_state[:p]
        bearing = np.max(np.abs(z @ mech.sensor_to_bearing.T), axis=0)      # from the centre
    volt = None if coils is None else coils.voltage(U, X[:, n:n + m], X[:, n + m + q:])
    return RealisticResult(t=t, x=X[:, :n], u=U, i=X[:, n:n + m], y=X[:, n + m:n + m + q], t_samples=ts,
                           y_samples=ys.reshape(-1, q), v_samples=vs.reshape(-1, m), model=model,
                           events=tuple(sorted(events, key=lambda e: e.time)), terminated=terminated,
                           bias_current=mech.bias_current, max_abs_bearing_displacement=bearing, voltage=volt,
                           max_abs_voltage=(None if coils is None else max_abs_voltage if max_abs_voltage is not None
                                            else np.max(np.abs(volt), axis=0)),
                           voltage_headroom=None if coils is None else coils.headroom,
                           operating_input=mech.operating_input)
