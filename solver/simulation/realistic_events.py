"""Events and peak figures of realistic-loop trajectories, with event times between output points.

Both realistic-loop simulations (:mod:`mancal.simulation.fast_realistic` and the reference
:mod:`mancal.simulation.realistic_reference`) hand their output points, sample after sample,
to :class:`TrajectoryWatch`; it keeps the maxima and the final states, ends a trajectory at
a bearing contact or a non-finite state, and records the events:

``"current"``
    a coil control current ``|u_op,k + i_k|`` exceeds the bias current ``I_0`` (``u_op`` the
    operating input of a plant linearised at a loaded operating point, whose ``i`` are
    deviations from it; zero elsewhere): ``i_k`` reaches ``I_0 - u_op,k`` or ``-I_0 - u_op,k``,
    the event's ``level`` (the deviation, as the state-feedback events record the command).
    Between two output points of a sample the amplifier's current is exactly ``i(t) = r +
    (i_a - r) exp(-w_a (t - t_a))`` (``r`` the held, clipped reference), so the crossing is the
    root of that exponential, in closed form (:func:`current_crossing`); with a continuous
    controller (no held reference) the root of the linear interpolant.
``"contact"``
    a bearing's radial displacement (of ``x_op + x``: the gap is measured from the stator)
    reaches the gap: the root, by Brent's method, of
    ``|z_B(t)|^2 - h^2`` on the cubic Hermite interpolant of the bearing coordinates between
    the two output points (positions and velocities at both ends; error ``O(dt^4)``,
    :func:`contact_crossing`).
``"voltage"``
    a voltage amplifier's control voltage ``|v_k|`` reaches its headroom (``V_bus`` less the bias voltage)
    (the bus limit; the amplifier saturates): at the sample instant where the new command
    asks for it (``v`` jumps there with the held command), else at the root of the linear
    interpolant between the output points. Its ``level`` is the headroom (V).
``"diverged"``
    the integration left the finite numbers (the nonlinear network is singular at the gap):
    at the first non-finite output point.

Examples
--------
>>> from mancal.simulation.realistic_events import current_crossing
>>> round(current_crossing(0.0, 1.0, 2.0, 1e-4, 1e4, 1.5) * 1e6, 3)   # i = 2 - e^{-w t}: ln 2 / w
69.315
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mancal.simulation.simulate import Event

__all__ = ["TrajectoryWatch", "current_crossing", "contact_crossing"]


def current_crossing(t_a: float, i_a: float, r: float, dt: float, wa: float | None, level: float,
                     i_b: float | None = None) -> float:
    """Time in ``[t_a, t_a + dt]`` where a coil current reaches ``level`` (A).

    Parameters
    ----------
    t_a : float
        Time of the output point before the crossing (s).
    i_a : float
        Current there (A), on the near side of ``level``.
    r : float
        Held current reference over the interval (A).
    dt : float
        Length of the interval (s).
    wa : float or None
        Amplifier bandwidth ``-pole`` (rad/s); ``None``: the current between the points is
        not a known exponential (continuous controller), use the linear interpolant to ``i_b``.
    level : float
        ``+I_0`` or ``-I_0``.
    i_b : float, optional
        Current at ``t_a + dt`` (needed when ``wa is None``).

    Returns
    -------
    float
        The crossing time (s), clipped to the interval.

    Examples
    --------
    >>> from mancal.simulation.realistic_events import current_crossing
    >>> current_crossing(1.0, 0.0, 0.0, 0.5, None, 1.0, i_b=2.0)
    1.25
    """
    if wa is None:
        assert i_b is not None
        frac = (level - i_a) / (i_b - i_a) if i_b != i_a else 1.0
    else:
        # i(t) = r + (i_a - r) exp(-wa tau) = level  =>  tau = -ln((level - r) / (i_a - r)) / wa
        ratio = (level - r) / (i_a - r) if i_a != r else 1.0
        frac = -np.log(ratio) / (wa * dt) if ratio > 0 else 1.0
    return float(t_a + dt * min(1.0, max(0.0, frac)))


def contact_crossing(t_a: float, x_a: np.ndarray, t_b: float, x_b: np.ndarray, T_sb: np.ndarray,
                     gap: float) -> tuple[float, int]:
    """First time in ``[t_a, t_b]`` where a bearing's radial displacement reaches ``gap``.

    Parameters
    ----------
    t_a, t_b : float
        The output points around the contact (s); at ``t_a`` every bearing is inside the gap,
        at ``t_b`` at least one is not.
    x_a, x_b : ndarray, shape (n,)
        Mechanical states ``[positions; velocities]`` there.
    T_sb : ndarray, shape (p, p)
        Sensor coordinates to bearing coordinates ``[x_a, x_b, y_a, y_b]``.
    gap : float
        The air gap (m).

    Returns
    -------
    time : float
        The root on the cubic Hermite interpolant (s).
    bearing : int
        The bearing that touches first (0 = ``a``, 1 = ``b``).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.simulation.realistic_events import contact_crossing
    >>> xa, xb = np.array([0.0, 0, 0, 0, 1, 0, 0, 0]), np.array([1.0, 0, 0, 0, 1, 0, 0, 0])
    >>> t, b = contact_crossing(0.0, xa, 1.0, xb, np.eye(4), 0.25)     # uniform motion: z = t
    >>> round(t, 12), b
    (0.25, 0)
    """
    from scipy.optimize import brentq  # loaded on use: ~0.1 s of start-up

    p = T_sb.shape[1]
    half_n = x_a.size // 2
    dt = t_b - t_a
    za, zb = T_sb @ x_a[:p], T_sb @ x_b[:p]
    va, vb = T_sb @ x_a[half_n:half_n + p] * dt, T_sb @ x_b[half_n:half_n + p] * dt
    half = T_sb.shape[0] // 2

    def z(s: float) -> np.ndarray:
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        return h00 * za + h10 * va + h01 * zb + h11 * vb

    def excess(s: float, c: int) -> float:
        zz = z(s)
        return float(zz[c] ** 2 + zz[c + half] ** 2 - gap ** 2)

    best, which = 1.0, int(np.argmax(np.hypot(zb[:half], zb[half:])))
    for c in range(half):
        if excess(1.0, c) >= 0.0:
            s = 0.0 if excess(0.0, c) >= 0.0 else brentq(excess, 0.0, 1.0, args=(c,), xtol=1e-15, rtol=1e-14)
            if s < best:
                best, which = s, c
    return float(t_a + dt * best), which


class TrajectoryWatch:
    """Maxima, final states and events of a batch, fed sample after sample (module docstring).

    Parameters
    ----------
    X0 : ndarray, shape (B, N)
        Initial states ``[x; i; s]``.
    U0 : ndarray, shape (B, m)
        The command at ``t = 0`` (the first held one).
    n, m : int
        Mechanical states and inputs.
    mech : mancal.simulation.mechanics.Mechanics
    stop_at_contact : bool
    check_finite : bool
        End a trajectory at a non-finite point (only the nonlinear model can fail).
    amplifier : tuple (w_a, g_a, I_max) or None
        The first-order amplifier, for the exact current between points (``None``: continuous
        controller or a voltage amplifier: the linear interpolant).
    coils : mancal.loop.plant.CoilFigures or None
        A voltage amplifier's coils: the control voltage is watched (its peak and the
        ``"voltage"`` event); ``X`` then ends with the PI integrators ``xi`` (``[x; i; s; xi]``).
    """

    def __init__(self, X0: np.ndarray, U0: np.ndarray, n: int, m: int, mech: Any, stop_at_contact: bool,
                 check_finite: bool = True, amplifier: tuple[float, float, float | None] | None = None,
                 coils: Any = None) -> None:
        B = X0.shape[0]
        self.check_finite, self.amplifier = check_finite, amplifier
        self.n, self.m, self.mech, self.stop = n, m, mech, stop_at_contact
        self.coils = coils
        self.max_v = None if coils is None else np.abs(self._voltage(X0, U0))
        self.flagged_v = np.zeros((B, m), dtype=bool)
        self.alive = np.ones(B, dtype=bool)
        self.terminated = np.zeros(B, dtype=bool)
        self.events: list[list[Event]] = [[] for _ in range(B)]
        self.flagged = np.zeros((B, m), dtype=bool)
        self.max_i = np.abs(X0[:, n:n + m])
        # a loaded plant's deviations: the limits apply to u_op + i and x_op + x (None: the centre)
        self.u_op, self.x_op = mech.operating_input, mech.operating_state
        self.max_total = None if self.u_op is None else np.abs(X0[:, n:n + m] + self.u_op)
        self.max_u = np.abs(U0)
        self.max_x = np.abs(X0[:, : n // 2])
        self.Tsb = mech.sensor_to_bearing
        self.max_zb = None if self.Tsb is None else np.abs(self._bearing(X0))
        self.final = X0.copy()
        self.t_last = 0.0
        self.points = np.ones(B, dtype=int)

    @property
    def max_total_current(self) -> np.ndarray:
        """``max |u_op + i|`` (B, m) (A): the current limit's figure (``max |i|`` at the centre)."""
        return self.max_i if self.max_total is None else self.max_total

    def _bearing(self, X: np.ndarray) -> np.ndarray:
        """Bearing coordinates (..., p) of the points ``X`` (..., N), from the centre (``x_op`` added)."""
        p = self.Tsb.shape[0]
        z = X[..., :p] if self.x_op is None else X[..., :p] + self.x_op[:p]
        return z @ self.Tsb.T

    def _voltage(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Control voltages (..., m) at points ``X`` (..., N) under the held commands ``U`` (..., m)."""
        n, m = self.n, self.m
        return self.coils.voltage(U, X[..., n:n + m], X[..., X.shape[-1] - m:])

    def _voltage_figures(self, ts: np.ndarray, X: np.ndarray, U: np.ndarray, sample: np.ndarray,
                         valid: np.ndarray, prev: np.ndarray, count: int) -> None:
        """The voltage peak and the ``"voltage"`` events of the points (and of each sample's start,
        where the held command changes)."""
        sub = X.shape[0] // count
        starts = np.concatenate([prev[None], X[sub - 1:-1:sub]], axis=0) if count > 1 else prev[None]
        t_starts = np.concatenate([[self.t_last], ts[sub - 1:-1:sub]]) if count > 1 else np.array([self.t_last])
        ok_s = valid[::sub]                                                  # (count, B)
        Vs = np.where(ok_s[..., None], np.abs(self._voltage(starts, U)), 0.0)
        Vp = np.where(valid[..., None], np.abs(self._voltage(X, U[sample])), 0.0)
        np.maximum(self.max_v, np.max(Vs, axis=0), out=self.max_v)
        np.maximum(self.max_v, np.max(Vp, axis=0), out=self.max_v)
        H = self.coils.headroom
        if H is None:
            return
        tol = 1e-9 * H                     # the clip holds |v| at the headroom exactly: reaching it counts
        hit_s, hit_p = Vs >= H - tol, Vp >= H - tol
        for b, k in zip(*np.nonzero((hit_s.any(axis=0) | hit_p.any(axis=0)) & ~self.flagged_v)):
            b, k = int(b), int(k)
            c = int(np.argmax(hit_s[:, b, k])) if hit_s[:, b, k].any() else count
            j = int(np.argmax(hit_p[:, b, k])) if hit_p[:, b, k].any() else X.shape[0]
            if c * sub <= j:
                t = float(t_starts[c])
            else:                          # reached inside a sample: between the points before and at j
                t_a = float(ts[j - 1]) if j % sub else float(t_starts[j // sub])
                va = float(Vp[j - 1, b, k]) if j % sub else float(Vs[j // sub, b, k])
                frac = (H[k] - va) / (Vp[j, b, k] - va) if Vp[j, b, k] != va else 1.0
                t = t_a + (float(ts[j]) - t_a) * min(1.0, max(0.0, float(frac)))
            self.flagged_v[b, k] = True
            self.events[b].append(Event("voltage", t, k, float(H[k])))

    def _before(self, j: int, b: int, ts: np.ndarray, X: np.ndarray, prev: np.ndarray) -> tuple[float, np.ndarray]:
        """The output point before point ``j`` of trajectory ``b``."""
        return (float(ts[j - 1]), X[j - 1, b]) if j > 0 else (self.t_last, prev[b])

    def _hits(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(finite (P, B), contact (P, B), bearing coordinates (P, B, p) or None)."""
        P, B = X.shape[0], X.shape[1]
        with np.errstate(invalid="ignore", over="ignore"):
            finite = np.isfinite(X.sum(axis=2)) if self.check_finite else np.ones((P, B), dtype=bool)
            hit = np.zeros((P, B), dtype=bool)
            zB = None
            if self.Tsb is not None:
                zB = self._bearing(X)
                if self.mech.gap is not None and self.stop:
                    half = zB.shape[2] // 2
                    r2 = zB[..., :half] ** 2 + zB[..., half:] ** 2
                    hit = np.any(r2 >= self.mech.gap ** 2, axis=2) & finite
        return finite, hit, zB

    def _current_events(self, ts: np.ndarray, X: np.ndarray, U: np.ndarray, sample: np.ndarray,
                        Iabs: np.ndarray, peak_i: np.ndarray, prev: np.ndarray) -> None:
        """The ``"current"`` events: ``Iabs`` (P, B, m) and ``peak_i`` (B, m) of the total ``|u_op + i|``."""
        n, I0 = self.n, self.mech.bias_current
        for b, k in ((int(u), int(v)) for u, v in zip(*np.nonzero((peak_i > I0) & ~self.flagged))):
            j = int(np.argmax(Iabs[:, b, k] > I0))
            t_a, xa = self._before(j, b, ts, X, prev)
            i_a, i_b = float(xa[n + k]), float(X[j, b, n + k])
            u_op = 0.0 if self.u_op is None else float(self.u_op[k])
            # the total reaches +-I_0 where the deviation i reaches +-I_0 - u_op
            level = float(np.copysign(I0, u_op + i_b)) - u_op
            if self.amplifier is None:
                t = current_crossing(t_a, i_a, 0.0, float(ts[j]) - t_a, None, level, i_b=i_b)
            else:
                wa, ga, Imax = self.amplifier
                r = ga * float(U[sample[j], b, k])
                r = r if Imax is None else min(Imax, max(-Imax, r))
                t = current_crossing(t_a, i_a, r, float(ts[j]) - t_a, wa, level)
            self.flagged[b, k] = True
            self.events[b].append(Event("current", t, int(k), level))

    def update(self, ts: np.ndarray, X: np.ndarray, U: np.ndarray, count: int) -> np.ndarray:
        """Take the points ``X`` (P, B, N) at ``ts`` (P,) of ``count`` samples (``P = count *
        substeps``) with the commands ``U`` (count, B, m).

        Returns
        -------
        ndarray of bool, shape (P, B)
            The points that belong to the trajectories (False after an end).
        """
        n, m, mech = self.n, self.m, self.mech
        P, B = X.shape[0], X.shape[1]
        sub = P // count
        sample = np.repeat(np.arange(count), sub)
        last = np.where(self.alive, count - 1, -1)
        prev = self.final.copy()
        finite, hit, zB = self._hits(X)
        ended = (hit | ~finite) & self.alive[None, :]
        for b in (int(v) for v in np.flatnonzero(ended.any(axis=0))):
            j = int(np.argmax(ended[:, b]))
            if hit[j, b]:
                t_a, xa = self._before(j, b, ts, X, prev)
                x_op = 0.0 if self.x_op is None else self.x_op     # zero velocities: an equilibrium
                t, bc = contact_crossing(t_a, xa[:n] + x_op, float(ts[j]), X[j, b, :n] + x_op, self.Tsb, mech.gap)
                self.events[b].append(Event("contact", t, bc, float(mech.gap)))
                last[b] = sample[j]
            else:
                self.events[b].append(Event("diverged", float(ts[j]), -1, float("nan")))
                last[b] = sample[j] - 1                            # the sample that failed is dropped
        if np.all(last == count - 1):
            valid = np.ones((P, B), dtype=bool)
            Xv, Uv, zBv = X, U, zB
        else:
            valid = sample[:, None] <= last[None, :]                    # (P, B)
            Xv = np.where(valid[..., None], X, 0.0)
            Uv = np.where((np.arange(count)[:, None] <= last[None, :])[..., None], U, 0.0)
            zBv = None if zB is None else np.where(valid[..., None], zB, 0.0)
        Iabs = np.abs(Xv[:, :, n:n + m])
        peak_i = np.max(Iabs, axis=0)
        if self.u_op is None:
            Itot, peak_tot = Iabs, peak_i
        else:
            Itot = np.where(valid[..., None], np.abs(Xv[:, :, n:n + m] + self.u_op), 0.0)
            peak_tot = np.max(Itot, axis=0)
            np.maximum(self.max_total, peak_tot, out=self.max_total)
        if mech.bias_current is not None:
            self._current_events(ts, X, U, sample, Itot, peak_tot, prev)
        np.maximum(self.max_i, peak_i, out=self.max_i)
        np.maximum(self.max_x, np.max(np.abs(Xv[:, :, : n // 2]), axis=0), out=self.max_x)
        if self.max_zb is not None and zBv is not None:
            np.maximum(self.max_zb, np.max(np.abs(zBv), axis=0), out=self.max_zb)
        np.maximum(self.max_u, np.max(np.abs(Uv), axis=0), out=self.max_u)
        if self.coils is not None:
            self._voltage_figures(ts, X, U, sample, valid, prev, count)
        nvalid = (last + 1) * sub
        rows = np.flatnonzero(nvalid > 0)
        self.final[rows] = X[nvalid[rows] - 1, rows]
        self.points += np.maximum(nvalid, 0)
        self.t_last = float(ts[-1])
        ended_now = np.flatnonzero(ended.any(axis=0))
        self.alive[ended_now] = False
        self.terminated[ended_now] = True
        return valid

    def sorted_events(self) -> tuple[tuple[Event, ...], ...]:
        """Per trajectory, the events in time order."""
        return tuple(tuple(sorted(e, key=lambda ev: ev.time)) for e in self.events)
