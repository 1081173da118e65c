"""A bearing's coils driven by voltage amplifiers with PI current loops, simulated.

Each coil ``k`` has its own amplifier: ``v_k = sat(kp e_k + ki z_k, +-V_bus)``, ``e = i_ref - i``,
with the back-calculated integrator of :class:`~mancal.model.coils.CurrentLoop`; the coil
currents follow the coil equation of the generated flux linkages,
``i' = L(q, i)^-1 (v - R i - (d psi/dq) q')`` (:meth:`~mancal.model.coils.BearingCoils.current_rate`),
at a given rotor displacement and velocity. While a command saturates the current slews at
``(V_bus - R i) / L``: with the shipped 8-pole bearing's 57.9 mH, a 150 V bus moves the
current by about 2.6 A per millisecond.

The right-hand side is continuous (the back-calculation keeps the integrator continuous at
the limit) but has a kink where a command reaches ``+-V_bus``; DOP853 at tight tolerances
resolves it by its step control, and the crossings are located as events (reported, not
restarted at).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy.integrate import solve_ivp

from mancal.errors import ArgumentError, NumericalError
from mancal.model.coils import BearingCoils, CurrentLoop

__all__ = ["CoilDriveResult", "simulate_coil_drive"]


@dataclass(frozen=True)
class CoilDriveResult:
    """The coils' response under their current loops.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Times (s).
    i : ndarray, shape (n_t, n_coils)
        Coil currents (A).
    v : ndarray, shape (n_t, n_coils)
        Applied coil voltages (V), within ``+-v_bus``.
    integral : ndarray, shape (n_t, n_coils)
        The PI integrators' states (A s).
    saturated : ndarray of bool, shape (n_t, n_coils)
        Whether the command is at the limit.
    switches : tuple of (float, int, str)
        ``(time, coil, "saturates" | "leaves saturation")``, in time order.
    coils : tuple of str
    loop : CurrentLoop
    """

    t: np.ndarray
    i: np.ndarray
    v: np.ndarray
    integral: np.ndarray
    saturated: np.ndarray
    switches: tuple[tuple[float, int, str], ...]
    coils: tuple[str, ...]
    loop: CurrentLoop


def _checked(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ArgumentError(f"simulate_coil_drive: {name} must be finite of shape {shape}, got {arr.shape}")
    return arr


def simulate_coil_drive(coils: BearingCoils, loop: CurrentLoop, i_ref: Any, t_end: float, *,
                        i0: Any = None, q: Any = None, dq: Any = None,
                        motion: Callable[[float], tuple[Any, Any]] | None = None, t_eval: Any = None,
                        rtol: float = 1e-10) -> CoilDriveResult:
    """Simulate a bearing's coils, each on a voltage amplifier with a PI current loop.

    Parameters
    ----------
    coils : BearingCoils
        One bearing's coil equation (``plant.coils.bearing(name)``).
    loop : CurrentLoop
        Gains and bus voltage (the same for every coil's amplifier).
    i_ref : array_like, shape (n_coils,), or callable
        Reference currents (A), or ``t -> i_ref(t)``.
    t_end : float
        Horizon (s).
    i0 : array_like, shape (n_coils,), optional
        Initial currents (A); default the bias, with the integrators holding ``R i0`` so that
        the loop starts in equilibrium.
    q, dq : array_like, shape (2,), optional
        The rotor's displacement (m) and velocity (m/s) at the bearing, held (default: centred,
        at rest).
    motion : callable, optional
        ``t -> (q(t), dq(t))``: a prescribed rotor motion at the bearing instead of ``q``, ``dq``
        (its back-EMF ``(d psi/dq) q'`` loads the amplifiers).
    t_eval : array_like, optional
        Output times (default 401 points over ``[0, t_end]``).
    rtol : float
        Relative tolerance of DOP853 (absolute: ``rtol`` times the current scale).

    Returns
    -------
    CoilDriveResult
        Currents, voltages, integrator states and saturation at ``t_eval``, and the switches.

    Raises
    ------
    ArgumentError
        Shapes or values that do not fit the bearing, a non-positive horizon.
    NumericalError
        The integration fails.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.model.coils import BearingCoils, CurrentLoop
    >>> L, R = 0.058, 0.6                            # one 58 mH coil, no rotor motion
    >>> coil = BearingCoils("a", ("c",), ("u",), np.array([2.0]), np.array([[1.0]]), np.array([R]),
    ...                     lambda q, i: L * np.asarray(i),
    ...                     lambda q, i: np.array([[0.0, 0.0, L]]))
    >>> res = simulate_coil_drive(coil, CurrentLoop.for_bandwidth(L, R, 6000.0, 150.0), [3.0], 2e-3)
    >>> print(f"slope {np.gradient(res.i[:, 0], res.t)[5]:.0f} A/s, saturated {bool(res.saturated[5, 0])}")
    slope 2565 A/s, saturated True
    """
    n = len(coils.coils)
    if not (isinstance(t_end, (int, float)) and np.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"simulate_coil_drive: t_end must be a positive number of seconds, got {t_end!r}")
    if callable(i_ref):
        ref: Callable[[float], np.ndarray] = i_ref
    else:
        fixed = _checked(i_ref, (n,), "i_ref")

        def ref(t: float) -> np.ndarray:
            return fixed
    i_start = coils.bias.copy() if i0 is None else _checked(i0, (n,), "i0")
    if motion is None:
        held = (np.zeros(2) if q is None else _checked(q, (2,), "q"),
                np.zeros(2) if dq is None else _checked(dq, (2,), "dq"))

        def motion(t: float) -> tuple[Any, Any]:
            return held
    # The integrators hold the resistive drop, as a loop settled at i0 would (e = 0).
    z0 = coils.resistance * i_start / loop.ki if loop.ki > 0 else np.zeros(n)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        i, z = y[:n], y[n:]
        e = ref(t) - i
        v = loop.command(e, z)
        qt, dqt = motion(t)
        return np.concatenate([coils.current_rate(qt, dqt, i, v), loop.integral_rate(e, z)])

    def crossing(k: int) -> Callable[[float, np.ndarray], float]:
        def g(t: float, y: np.ndarray) -> float:
            return float(abs(loop.unsaturated(ref(t)[k] - y[k], y[n + k])) - loop.v_bus)
        return g

    events = [crossing(k) for k in range(n)]
    times = np.linspace(0.0, t_end, 401) if t_eval is None else np.asarray(t_eval, dtype=float)
    scale = max(float(np.max(np.abs(i_start))), float(np.max(np.abs(ref(0.0)))), 1e-3)
    sol = solve_ivp(rhs, (0.0, float(t_end)), np.concatenate([i_start, z0]), method="DOP853", t_eval=times,
                    events=events, rtol=rtol, atol=rtol * scale)
    if sol.status < 0:
        raise NumericalError(f"simulate_coil_drive: the integration failed ({sol.message})")
    i, z = sol.y[:n].T, sol.y[n:].T
    e = np.array([ref(t) for t in sol.t]) - i
    w = loop.unsaturated(e, z)
    return CoilDriveResult(t=sol.t, i=i, v=np.clip(w, -loop.v_bus, loop.v_bus), integral=z,
                           saturated=np.abs(w) >= loop.v_bus, switches=_switches(sol, rhs, ref, loop, n),
                           coils=coils.coils, loop=loop)


def _switches(sol: Any, rhs: Callable, ref: Callable, loop: CurrentLoop, n: int) -> tuple[tuple[float, int, str], ...]:
    """The located crossings of ``|w_k| = v_bus``, each told by the sign of ``|w_k|``'s rate
    there (``w' = -kp i' + ki z'`` for a held reference): outward, the command saturates."""
    out = []
    for k, (te, ye) in enumerate(zip(sol.t_events, sol.y_events)):
        for t_k, y_k in zip(te, ye):
            slope = rhs(float(t_k), y_k)
            dw = -loop.kp * slope[k] + loop.ki * slope[n + k]
            outward = np.sign(loop.unsaturated(ref(float(t_k))[k] - y_k[k], y_k[n + k])) * dw > 0
            out.append((float(t_k), k, "saturates" if outward else "leaves saturation"))
    return tuple(sorted(out))
