"""Fast simulation of the realistic loop, batched over initial states.

:func:`mancal.simulation.realistic.simulate_realistic` is the reference: the loop of SPEC
section 9.2 (plant, amplifiers ``i' = w_a (r - i)`` with ``r = clip(g_a u, +-I_max)``, sensors
``s' = w_s (g_s C_p x - s)``, the sampled controller with zero-order hold and the computation
delay) with SciPy's ``DOP853`` over every sample interval on the LTP and nonlinear models, one
trajectory at a time from Python. This module gives the same trajectories (same initial state,
same output grid, same result fields) for many initial states at once, by using what each
model is between two sample instants, where the held reference ``r_k`` is constant:

``"lti"``
    ``xp(t + h) = Phi xp(t) + Gamma r_k`` with the exact zero-order-hold pair of the plant
    (the same matrices as the reference, which is exact here too); every initial state of the
    batch is one row of a matrix product.
``"ltp"``
    The continuous part is linear time-varying (``B(t)``), so ``xp(t_{k,j+1}) = Phi_{k,j}
    xp(t_{k,j}) + Gamma_{k,j} r_k`` on the ``substeps`` output intervals of every sample.
    ``Phi_{k,j}``, ``Gamma_{k,j}`` do not depend on the state nor on the controller: they are
    computed once, by the fourth-order Magnus product of
    :func:`mancal.loop.periodic.periodic_transitions` (same formula, here with all the
    exponentials of the cycle evaluated at once, ``magnus_steps`` per output interval), over
    one common period of the sampling and the ripple (125 samples for the prototype) and
    reused cyclically; then each sample is one product ``[xp_k, r_k] G_{k mod L}`` giving its
    output points for the whole batch. The current limit clips the *held reference*, which
    keeps the map affine in the state over each interval: clipping is applied per sample,
    exactly as the reference does, so no fall-back to an integrator is needed.
``"nonlinear"``
    One sample interval is a CasADi function: the controller update, the clipped reference,
    then ``steps`` (default ``substeps``) fixed steps of the ``DOP853`` tableau (eighth
    order) on the mechanical states ``x' = f(x, i(t), t)`` (the generated CasADi right-hand
    side), with the amplifier current taken exactly, ``i(t) = r + (i_k - r) exp(-w_a (t -
    t_k))``, and the sensor advanced exactly over the quintic Hermite interpolant of
    ``C_p x`` (values, first and second derivatives at the step ends, the second by forward
    AD): ``s(t + h) = exp(-w_s h) s(t) + g_s C_p sum_j a_j x^(j)``. The stiff parts (sensor
    pole ``w_s h ~ 1.6``, amplifier ``w_a h ~ 0.24``) are thus integrated exactly and the
    explicit scheme only sees the mechanical time scales (``|lambda| h ~ 0.016``). The
    function is written out as C (``casadi.CodeGenerator``) with a small driver that loops
    over the samples and the batch, compiled with the system's C compiler (``-O1``, a few
    seconds; ``cache_dir`` keeps the library) and called through ``ctypes`` on NumPy
    buffers. Without a compiler (or ``compiled=False``) the same function runs in CasADi's
    virtual machine (``mapaccum`` over chunks of samples; slower, the same numbers to
    rounding).

Accuracy and speed (measured on this 2-core machine, shared, thesis PD2p, x0 = 1e-4 e1,
benchmarks/bench_fast_realistic.py): against ``DOP853`` at ``rtol = 1e-12`` over 5 ms the
nonlinear result deviates by ``1.7e-9`` of each state's range and the LTP one by ``3e-10``,
while the reference at its default ``rtol = 1e-9`` deviates by ``2.3e-6`` (mostly the sensor
states, through its absolute tolerance): the fast results are the more accurate ones. One
second of the nonlinear loop: 0.12 s CPU (0.4-0.5 s wall under load) against 10 s CPU
(45-55 s wall) for the reference. 1000 LTP initial states over 0.1 s: 1.1 s CPU (3.8 s wall),
transitions included. The LTI results equal the reference's to ``1e-14``.

Events are those of the reference, on the same output grid: a ``"current"`` event at the
first output point where ``|i_k| > I_0``; a ``"contact"`` at the first point where a
bearing's radial displacement reaches the gap (with ``stop_at_contact``, that trajectory ends
after the sample in which it happened; its later grid values are NaN). A nonlinear trajectory
whose fixed-step integration leaves the finite numbers (the network is singular at the gap)
ends there with an event ``"diverged"``.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.simulation.fast_realistic import simulate_realistic_batch
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> X0 = 1e-4 * np.eye(8)[:2]
>>> res = simulate_realistic_batch("prototype", ctl, X0, 0.02, model="ltp", controller_init="settled")
>>> res.x.shape, res.max_abs_input.shape
((801, 2, 8), (2, 4))
>>> round(float(res.max_abs_input[0, 0]), 3)
2.179
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError, ResourceError
from mancal.simulation.realistic import (MODELS, RealisticEvent, RealisticResult, _mechanics, _settled_state,
                                         _zoh)

#: Optimization of the compiled sample function (-O1: a third of -O2's compile time, same speed here).
_CFLAGS = "-O1"

# The driver: samples after samples, trajectories after trajectories, in C. Appended to CasADi's
# generated source of ``mancal_realistic_sample`` (arguments w, t, nu; results w+, points, u, v).
_DRIVER = r"""
#include <stdlib.h>
#include <string.h>
int mancal_realistic_run(const casadi_real* w0, const casadi_real* t, const casadi_real* nu,
                         long long K, long long B, long long nw, long long npts, long long m, long long q,
                         casadi_real* pts, casadi_real* U, casadi_real* V) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long b, k;
  int flag = 0;
  const casadi_real** arg; casadi_real** res; casadi_int* iw; casadi_real* w; casadi_real *wa, *wb, *sw;
  mancal_realistic_sample_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_arg < 3) sz_arg = 3;
  if (sz_res < 4) sz_res = 4;
  arg = (const casadi_real**) malloc(sizeof(casadi_real*) * sz_arg);
  res = (casadi_real**) malloc(sizeof(casadi_real*) * sz_res);
  iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  wa = (casadi_real*) malloc(sizeof(casadi_real) * nw);
  wb = (casadi_real*) malloc(sizeof(casadi_real) * nw);
  if (!arg || !res || !iw || !w || !wa || !wb) { flag = -1; goto done; }
  for (b = 0; b < B; ++b) {
    memcpy(wa, w0 + b * nw, sizeof(casadi_real) * nw);
    for (k = 0; k < K; ++k) {
      arg[0] = wa; arg[1] = t + k; arg[2] = nu + k * q;
      res[0] = wb; res[1] = pts + (b * K + k) * npts; res[2] = U + (b * K + k) * m; res[3] = V + (b * K + k) * m;
      if (mancal_realistic_sample(arg, res, iw, w, 0)) { flag = 1; goto done; }
      sw = wa; wa = wb; wb = sw;
    }
  }
done:
  free(arg); free(res); free(iw); free(w); free(wa); free(wb);
  return flag;
}
"""

__all__ = ["RealisticBatch", "FastRealisticLoop", "simulate_realistic_batch", "STORE"]

#: What a batch run keeps: every output point, or only the figures (maxima, events, final state).
STORE: tuple[str, ...] = ("grid", "summary")


@dataclass(frozen=True, eq=False)
class RealisticBatch:
    """Realistic-loop trajectories of a batch of initial states.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Output times (s): ``0`` and ``substeps`` points per sample, as the reference.
    x, u, i, y : ndarray or None, shapes (K, batch, n), (K, batch, m), (K, batch, m), (K, batch, q)
        Mechanical states (m, m/s), held commands (A), coil currents (A), sensor outputs;
        NaN after a trajectory ended; ``None`` with ``store="summary"``.
    t_samples : ndarray, shape (k,)
        Sample instants.
    y_samples, v_samples : ndarray or None, shapes (k, batch, q), (k, batch, m)
        What the controller read and computed (``None`` with ``store="summary"``).
    model, method : str
        The plant model and how it was advanced (``"zoh"``, ``"magnus"``, ``"dop853-c"`` or
        ``"dop853-vm"``).
    events : tuple of tuple of RealisticEvent
        Per trajectory, in time order.
    terminated : ndarray of bool, shape (batch,)
        Ended at a contact (or a diverged integration) before ``t_end``.
    final_state : ndarray, shape (batch, n + m + q)
        ``[x; i; s]`` at the last point of each trajectory.
    max_abs_input, max_abs_command : ndarray, shape (batch, m)
        ``max |i_k|`` and ``max |u_k|`` over each trajectory (A).
    max_abs_displacement : ndarray, shape (batch, n/2)
        ``max |x_j|`` per position state (m).
    max_abs_bearing_displacement : ndarray or None, shape (batch, p)
    bias_current : float or None
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray | None = field(repr=False)
    u: np.ndarray | None = field(repr=False)
    i: np.ndarray | None = field(repr=False)
    y: np.ndarray | None = field(repr=False)
    t_samples: np.ndarray = field(repr=False)
    y_samples: np.ndarray | None = field(repr=False)
    v_samples: np.ndarray | None = field(repr=False)
    model: str
    method: str
    events: tuple[tuple[RealisticEvent, ...], ...] = field(repr=False)
    terminated: np.ndarray = field(repr=False)
    final_state: np.ndarray = field(repr=False)
    max_abs_input: np.ndarray = field(repr=False)
    max_abs_command: np.ndarray = field(repr=False)
    max_abs_displacement: np.ndarray = field(repr=False)
    max_abs_bearing_displacement: np.ndarray | None = field(repr=False)
    bias_current: float | None
    points: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]

    @property
    def batch(self) -> int:
        """Number of initial states."""
        return int(self.terminated.size)

    def trajectory(self, b: int) -> RealisticResult:
        """Trajectory ``b`` as the reference's :class:`~mancal.simulation.realistic.RealisticResult`.

        Needs ``store="grid"``; the arrays are cut where the trajectory ended.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import controller_from_gain
        >>> from mancal.simulation.fast_realistic import simulate_realistic_batch
        >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
        >>> res = simulate_realistic_batch("academic", ctl, [[1e-4, 0, 0, 0], [0, 1e-4, 0, 0]], 0.002)
        >>> res.trajectory(1).max_abs_input.shape
        (2,)
        """
        if self.x is None or self.u is None or self.i is None or self.y is None:
            raise ArgumentError("trajectory() needs the grid: run with store='grid'")
        if isinstance(b, bool) or int(b) != b or not 0 <= b < self.batch:
            raise ArgumentError(f"b must be a whole number in [0, {self.batch}), got {b!r}")
        b = int(b)
        K = int(self.points[b])
        k = int(np.sum(self.t_samples < self.t[K - 1] - 1e-15)) if K > 1 else 0
        assert self.y_samples is not None and self.v_samples is not None
        return RealisticResult(t=self.t[:K], x=self.x[:K, b], u=self.u[:K, b], i=self.i[:K, b],
                               y=self.y[:K, b], t_samples=self.t_samples[:k], y_samples=self.y_samples[:k, b],
                               v_samples=self.v_samples[:k, b], model=self.model, events=self.events[b],
                               terminated=bool(self.terminated[b]), bias_current=self.bias_current,
                               max_abs_bearing_displacement=(None if self.max_abs_bearing_displacement is None
                                                             else self.max_abs_bearing_displacement[b]))


# ------------------------------------------------------------------------------- figures and events


class _Watch:
    """Maxima and events of a batch on the output grid, sample after sample (the reference's rules)."""

    def __init__(self, X0: np.ndarray, U0: np.ndarray, n: int, m: int, mech: Any, stop_at_contact: bool,
                 check_finite: bool = True) -> None:
        B = X0.shape[0]
        self.check_finite = check_finite
        self.n, self.m, self.mech, self.stop = n, m, mech, stop_at_contact
        self.alive = np.ones(B, dtype=bool)
        self.terminated = np.zeros(B, dtype=bool)
        self.events: list[list[RealisticEvent]] = [[] for _ in range(B)]
        self.flagged = np.zeros((B, m), dtype=bool)
        self.max_i = np.abs(X0[:, n:n + m])
        self.max_u = np.abs(U0)
        self.max_x = np.abs(X0[:, : n // 2])
        self.Tsb = mech.sensor_to_bearing
        self.max_zb = None if self.Tsb is None else np.abs(X0[:, : self.Tsb.shape[0]] @ self.Tsb.T)
        self.final = X0.copy()
        self.points = np.ones(B, dtype=int)

    def update(self, ts: np.ndarray, X: np.ndarray, U: np.ndarray, count: int) -> np.ndarray:
        """Points ``X`` (P, B, N) at ``ts`` (P,) of ``count`` samples (P = count * substeps) with
        commands ``U`` (count, B, m). Returns the mask (P, B) of the points that belong to the
        trajectories (False after an end)."""
        n, m, mech = self.n, self.m, self.mech
        P, B = X.shape[0], X.shape[1]
        sub = P // count
        sample = np.repeat(np.arange(count), sub)
        last = np.where(self.alive, count - 1, -1)
        with np.errstate(invalid="ignore"):
            # (P, B): a NaN or inf anywhere (only the nonlinear model can fail: the linear ones are matrix products)
            finite = np.isfinite(X.sum(axis=2)) if self.check_finite else np.ones((P, B), dtype=bool)
            hit = np.zeros((P, B), dtype=bool)
            zB = None
            if self.Tsb is not None:
                zB = X[..., : self.Tsb.shape[0]] @ self.Tsb.T               # (P, B, p) bearing coordinates
                if mech.gap is not None and self.stop:
                    half = zB.shape[2] // 2
                    r2 = zB[..., :half] ** 2 + zB[..., half:] ** 2
                    hit = np.any(r2 >= mech.gap ** 2, axis=2) & finite
        ended = (hit | ~finite) & self.alive[None, :]
        stop_kind: dict[int, str] = {}
        for b in np.flatnonzero(ended.any(axis=0)):
            j = int(np.argmax(ended[:, b]))
            if hit[j, b]:
                assert zB is not None
                half = zB.shape[2] // 2
                radius = np.hypot(zB[j, b, :half], zB[j, b, half:])
                bc = int(np.argmax(radius >= mech.gap * (1 - 1e-15)))
                self.events[b].append(RealisticEvent("contact", float(ts[j]), bc, float(radius[bc])))
                last[b] = sample[j]
                stop_kind[int(b)] = "contact"
            else:
                self.events[b].append(RealisticEvent("diverged", float(ts[j]), -1, float("nan")))
                last[b] = sample[j] - 1                            # the sample that failed is dropped
                stop_kind[int(b)] = "diverged"
        everything = bool(np.all(last == count - 1))
        if everything:
            valid = np.ones((P, B), dtype=bool)
            Xv, Uv, zBv = X, U, zB
        else:
            valid = sample[:, None] <= last[None, :]                    # (P, B)
            Xv = np.where(valid[..., None], X, 0.0)
            Uv = np.where((np.arange(count)[:, None] <= last[None, :])[..., None], U, 0.0)
            zBv = None if zB is None else np.where(valid[..., None], zB, 0.0)
        Iabs = np.abs(Xv[:, :, n:n + m])
        peak_i = np.max(Iabs, axis=0)
        if mech.bias_current is not None:
            for b, k in zip(*np.nonzero((peak_i > mech.bias_current) & ~self.flagged)):
                j = int(np.argmax(Iabs[:, b, k] > mech.bias_current))
                self.flagged[b, k] = True
                self.events[b].append(RealisticEvent("current", float(ts[j]), int(k), float(X[j, b, n + k])))
        np.maximum(self.max_i, peak_i, out=self.max_i)
        np.maximum(self.max_x, np.max(np.abs(Xv[:, :, : n // 2]), axis=0), out=self.max_x)
        if self.max_zb is not None and zBv is not None:
            np.maximum(self.max_zb, np.max(np.abs(zBv), axis=0), out=self.max_zb)
        np.maximum(self.max_u, np.max(np.abs(Uv), axis=0), out=self.max_u)
        nvalid = (last + 1) * sub
        rows = np.flatnonzero(nvalid > 0)
        self.final[rows] = X[nvalid[rows] - 1, rows]
        self.points += np.maximum(nvalid, 0)
        for b, kind in stop_kind.items():
            self.alive[b] = False
            self.terminated[b] = True
        return valid


# ------------------------------------------------------------------------------- the prepared loop


#: Points x states a nonlinear summary run holds at once (25 M doubles = 200 MB).
_NONLINEAR_POINTS = 25_000_000


def _concatenate(parts: list[RealisticBatch]) -> RealisticBatch:
    """Summary results of consecutive groups of a batch as one."""
    first = parts[0]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts], axis=0)   # noqa: E731
    return RealisticBatch(t=first.t, x=None, u=None, i=None, y=None, t_samples=first.t_samples, y_samples=None,
                          v_samples=None, model=first.model, method=first.method,
                          events=tuple(e for p in parts for e in p.events), terminated=cat("terminated"),
                          final_state=cat("final_state"), max_abs_input=cat("max_abs_input"),
                          max_abs_command=cat("max_abs_command"), max_abs_displacement=cat("max_abs_displacement"),
                          max_abs_bearing_displacement=(None if first.max_abs_bearing_displacement is None
                                                        else cat("max_abs_bearing_displacement")),
                          bias_current=first.bias_current, points=cat("points"))


def _cycle(Ts: float, period: float | None, cap: int) -> int:
    """Smallest ``L <= cap`` with ``L Ts`` a whole number of ripple periods (else ``cap``)."""
    if not period:
        return 1
    ratio = Fraction(Ts / period).limit_denominator(10 ** 6)
    if abs(float(ratio) - Ts / period) > 1e-12 * (Ts / period):
        return cap
    return min(cap, ratio.denominator)


def _magnus_transitions(plant: Any, B_t: Any, h: float, steps: int, substeps: int,
                        t0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mancal.loop.periodic.periodic_transitions` over ``steps`` intervals of ``h`` from ``t0``."""
    from mancal.loop.periodic import periodic_transitions

    return periodic_transitions(plant, B_t, h, steps, t0=t0, substeps=substeps)


def _compiler() -> str | None:
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


class FastRealisticLoop:
    """The realistic loop of ``controller`` on ``system``, prepared for fast batched runs.

    Preparing builds what does not depend on the initial states: the transition matrices
    (LTI, LTP: on first use for a horizon, then cached) or the compiled sample function
    (nonlinear). :meth:`simulate` then runs any batch. Parameters as
    :func:`simulate_realistic_batch`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> loop = FastRealisticLoop("prototype", ctl, model="lti")
    >>> res = loop.simulate(1e-4 * np.eye(8)[0], 0.02, controller_init="settled")
    >>> res.method, bool(abs(res.final_state[0, 0]) < 1e-5)
    ('zoh', True)
    """

    def __init__(self, system: Any, controller: Any, *, model: str = "lti", substeps: int = 4,
                 positions: Any = None, compiled: bool | None = None, cache_dir: str | os.PathLike | None = None,
                 magnus_steps: int = 8, steps: int | None = None) -> None:
        from mancal.loop.controller import Controller
        from mancal.loop.plant import realistic_plant
        from mancal.model.systems import load_system

        if model not in MODELS:
            raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
        if not isinstance(controller, Controller):
            raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got "
                                f"{type(controller).__name__}")
        if controller.loop.digital is None or controller.discrete is None:
            raise ArgumentError("controller: the fast realistic simulation needs a sampled controller "
                                "(loop.digital set); use mancal.simulation.realistic.simulate_realistic")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
        if isinstance(magnus_steps, bool) or int(magnus_steps) != magnus_steps or magnus_steps < 1:
            raise ArgumentError(f"magnus_steps must be a whole number >= 1, got {magnus_steps!r}")
        if compiled not in (None, True, False):
            raise ArgumentError(f"compiled must be None, True or False, got {compiled!r}")
        self.system = load_system(system)
        self.controller = controller
        self.model = model
        self.substeps = int(substeps)
        if steps is None:
            steps = self.substeps
        if isinstance(steps, bool) or int(steps) != steps or steps < 1 or self.substeps % int(steps):
            raise ArgumentError(f"steps must be a whole number >= 1 that divides substeps = {self.substeps}, "
                                f"got {steps!r}")
        self.steps = int(steps)
        self.magnus_steps = int(magnus_steps)
        loop = controller.loop
        self.plant = plant = realistic_plant(self.system, loop, positions=positions)
        self.n, self.m, self.q, self.N = plant.n, plant.m, plant.q, plant.N
        if controller.m != self.m or controller.q != self.q:
            raise ArgumentError(f"the controller maps {controller.q} sensor readings to {controller.m} inputs; "
                                f"system {self.system.name!r} has {self.q} sensors and {self.m} inputs")
        self.mech = _mechanics(self.system)
        self.dc = controller.discrete
        self.Ts = float(loop.digital.Ts)
        self.delay = int(loop.digital.delay_samples)
        self.ga = float(loop.amplifier.gain)
        self.Imax = loop.amplifier.current_limit
        n, m, N = self.n, self.m, self.N
        self.Br = np.zeros((N, m))
        self.Br[n:n + m] = -loop.amplifier.pole * np.eye(m)           # the reference r drives the amplifiers
        self._transitions: dict[float, tuple[int, np.ndarray, np.ndarray]] = {}     # per start time t0
        self._step: Any = None
        self.method = {"lti": "zoh", "ltp": "magnus"}.get(model, "")
        if model == "ltp" and self.mech.B_t is None:
            raise ArgumentError(f"--model ltp needs a time-periodic model; system {self.system.name!r} has none "
                                "(use lti)")
        if model == "nonlinear":
            if self.mech.rhs is None:
                raise ArgumentError(f"--model nonlinear needs a nonlinear model; system {self.system.name!r} "
                                    "has none (use lti)")
            cc = _compiler()
            if compiled is True and cc is None:
                raise ResourceError("compiled=True needs a C compiler (gcc, cc or clang) on PATH")
            step = self._build_step()
            self._step, self.method = step, "dop853-vm"
            if compiled is not False and cc is not None:
                try:
                    self._step, self.method = self._compile(step, cc, cache_dir), "dop853-c"
                except (ResourceError, OSError):
                    if compiled is True:
                        raise
                    # compiled=None: a compiler that fails leaves the (slower, same) virtual machine

    # ---------------------------------------------------------------- linear models

    def _linear_transitions(self, k_total: int, t0: float = 0.0) -> tuple[int, np.ndarray, np.ndarray]:
        """``(L, Phi, Gamma)``: per output interval of ``L`` samples from ``t0``, reused cyclically."""
        sub, h = self.substeps, self.Ts / self.substeps
        if self.model == "lti":
            Ah, Bh = _zoh(self.plant.A, self.Br, h)
            return 1, np.broadcast_to(Ah, (sub, self.N, self.N)), np.broadcast_to(Bh, (sub, self.N, self.m))
        L = _cycle(self.Ts, self.mech.period, k_total)
        cached = self._transitions.get(t0)
        if cached is not None and (cached[0] == L or cached[0] >= k_total):
            return cached
        from mancal.loop.periodic import time_varying_input

        Phi, Gam = _magnus_transitions(replace(self.plant, B=self.Br), time_varying_input(self.system), h, L * sub,
                                       self.magnus_steps, t0)
        self._transitions[t0] = (L, Phi, Gam)
        return self._transitions[t0]

    # ---------------------------------------------------------------- nonlinear model

    def _casadi_rhs(self) -> Any:
        from mancal.simulation.fast import _casadi_rhs

        plant = getattr(self.system, "plant", None)
        if plant is None:
            from mancal.generated import casadi_model

            return casadi_model.function("rhs"), None
        return _casadi_rhs(plant), np.asarray(plant.p, dtype=float)

    def _build_step(self) -> Any:
        """One sample as a CasADi function ``(w, t, nu) -> (w+, points, u, v)``.

        ``w = [x; i; s; z; delay line]``; ``points`` the ``substeps`` output points
        ``[x; i; s]`` (columns); ``nu`` the sensor noise of the sample.
        """
        import casadi as ca
        from scipy.integrate import DOP853

        rhs, p = self._casadi_rhs()
        if p is None:
            from mancal.model.evaluate import pack

            p = np.asarray(pack(self.system.parameters), dtype=float)
        n, m, q, N = self.n, self.m, self.q, self.N
        dc, d = self.dc, self.delay
        nk = dc.nk
        loop = self.controller.loop
        wa, ws, gs = -loop.amplifier.pole, -loop.sensor.pole, loop.sensor.gain
        sub, steps = self.substeps, self.steps
        per = sub // steps                         # output points per integration step
        h = self.Ts / steps
        P = ca.DM(p)
        Cp = ca.DM(self.plant.positions)
        A_rk, B_rk, C_rk = DOP853.A, DOP853.B, DOP853.C

        # x'' along the solution, by forward AD: f_x f + f_i i' + f_t with i' = w_a (r - i)
        xa, ia, ra, ta = ca.SX.sym("x", n), ca.SX.sym("i", m), ca.SX.sym("r", m), ca.SX.sym("t")
        fa = rhs(xa, ia, ta, P)
        second = ca.Function("second", [xa, ia, ta, ra],
                             [ca.jtimes(fa, ca.vertcat(xa, ia, ta), ca.vertcat(fa, wa * (ra - ia), 1))])
        # the quintic Hermite basis on [0, 1] from p(0), p'(0), p''(0), p(1), p'(1), p''(1) (monomial
        # coefficients), and for each output fraction theta of a step: the basis values (x between the step
        # ends) and the weights of the exact sensor step over the interpolant of C_p x,
        # int_0^{theta h} w_s exp(-w_s (theta h - tau)) H_j(tau / h) dtau, by 40-point Gauss-Legendre
        e = np.arange(6.0)
        cond = np.zeros((6, 6))
        cond[0, 0], cond[1, 1], cond[2, 2] = 1.0, 1.0, 2.0
        cond[3], cond[4], cond[5] = 1.0, e, e * (e - 1.0)
        basis = np.linalg.inv(cond)
        gx, gw = np.polynomial.legendre.leggauss(40)
        thetas = [(k + 1) / per for k in range(per)]
        hermite, sensor = [], []
        for th in thetas:
            sig, wq = th * (gx + 1.0) / 2.0, th * gw / 2.0
            kernel = ws * h * np.exp(-ws * h * (th - sig))
            sensor.append(np.array([np.sum(wq * kernel * sig ** k) for k in range(6)]) @ basis)
            hermite.append(th ** e @ basis)

        # one integration step: (x, i, s, f, g; r, t) -> same at t + h (f = x', g = x''), and the
        # per output points [x; i; s] of the step (the last one at its end)
        x, i, s = ca.SX.sym("x", n), ca.SX.sym("i", m), ca.SX.sym("s", q)
        f, g = ca.SX.sym("f", n), ca.SX.sym("g", n)
        r, t = ca.SX.sym("r", m), ca.SX.sym("t")
        K = [f]
        for st in range(1, len(B_rk)):
            xs = x + h * sum(A_rk[st, j] * K[j] for j in range(st) if A_rk[st, j] != 0.0)
            cur = r + (i - r) * math.exp(-wa * C_rk[st] * h)
            K.append(rhs(xs, cur, t + C_rk[st] * h, P))
        xn = x + h * sum(B_rk[j] * K[j] for j in range(len(B_rk)) if B_rk[j] != 0.0)
        i_n = r + (i - r) * math.exp(-wa * h)
        fn = rhs(xn, i_n, t + h, P)
        gn = second(xn, i_n, t + h, r)
        ends = [x, h * f, h * h * g, xn, h * fn, h * h * gn]
        out = []
        for th, hw, sw in zip(thetas, hermite, sensor):
            x_th = xn if th == 1.0 else sum(hw[j] * ends[j] for j in range(6))
            i_th = r + (i - r) * math.exp(-wa * th * h)
            s_th = math.exp(-ws * th * h) * s + gs * (Cp @ sum(sw[j] * ends[j] for j in range(6)))
            out.append(ca.vertcat(x_th, i_th, s_th))
        s_n = out[-1][n + m:]
        interval = ca.Function("interval", [x, i, s, f, g, r, t], [xn, i_n, s_n, fn, gn, ca.horzcat(*out)])
        chain = interval.mapaccum("chain", steps, 5)

        # the sample: read, compute, shift the delay line, clip, integrate (MX: the interval is called)
        w = ca.MX.sym("w", N + nk + d * m)
        tk, nu = ca.MX.sym("t"), ca.MX.sym("nu", q)
        xk, ik, sk = w[:n], w[n:n + m], w[n + m:N]
        z, line = w[N:N + nk], w[N + nk:]
        yk = sk + nu
        v = ca.mtimes(ca.DM(dc.C), z) + ca.mtimes(ca.DM(dc.D), yk)
        zn = ca.mtimes(ca.DM(dc.A), z) + ca.mtimes(ca.DM(dc.B), yk)
        if d:
            u, line_n = line[:m], ca.vertcat(line[m:], v)
        else:
            u, line_n = v, line
        rk = self.ga * u
        if self.Imax is not None:
            rk = ca.fmin(ca.fmax(rk, -self.Imax), self.Imax)
        f0 = rhs(xk, ik, tk, P)
        g0 = second(xk, ik, tk, rk)
        times = tk + h * ca.DM(np.arange(steps)).T
        pts = chain(xk, ik, sk, f0, g0, ca.repmat(rk, 1, steps), times)[5]
        w_next = ca.vertcat(pts[:, -1], zn, line_n)
        return ca.Function("mancal_realistic_sample", [w, tk, nu], [w_next, pts, u, v])

    def _compile(self, step: Any, cc: str, cache_dir: str | os.PathLike | None) -> Any:
        """C source of the sample function plus a driver loop over samples and batch, compiled and
        loaded with ctypes (the driver reads and writes NumPy buffers: no copies, no per-call overhead)."""
        import ctypes

        import casadi as ca

        cg = ca.CodeGenerator("mancal_realistic_sample.c", {"with_header": False})
        cg.add(step)
        source = cg.dump() + _DRIVER
        digest = hashlib.sha256((source + _CFLAGS).encode()).hexdigest()[:20]
        if cache_dir is None:
            # no persistent state: a private directory that lives as long as this object
            self._tmp = tempfile.TemporaryDirectory(prefix="mancal-fast-realistic-")
            folder = Path(self._tmp.name)
        else:
            folder = Path(cache_dir)
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ArgumentError(f"cache_dir {str(folder)!r} cannot be created ({exc})") from None
        lib_path = folder / f"mancal_realistic_{digest}.so"
        if not lib_path.exists():
            src = folder / f"mancal_realistic_{digest}.{os.getpid()}.c"
            src.write_text(source)
            part = folder / f"mancal_realistic_{digest}.{os.getpid()}.so"
            cmd = [cc, "-shared", "-fPIC", _CFLAGS, str(src), "-o", str(part), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise ResourceError(f"compiling the realistic-loop sample function failed ({cc}): "
                                    f"{proc.stderr.strip()[:400]}")
            os.replace(part, lib_path)              # atomic: a concurrent run never loads half a file
            src.unlink(missing_ok=True)
        lib = ctypes.CDLL(str(lib_path))
        fn = lib.mancal_realistic_run
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_longlong] * 6 + [ctypes.c_void_p] * 3
        self._lib = lib                              # keep the library loaded as long as the function
        return fn

    # ---------------------------------------------------------------- runs

    def simulate(self, X0: Any, t_end: float, *, controller_init: str | None = None, sensors_settled: bool = True,
                 noise: bool = False, seed: int | None = 0, stop_at_contact: bool = True,
                 store: str = "grid", t0: float = 0.0) -> RealisticBatch:
        """Run the batch ``X0`` (rows: mechanical initial states) over ``t_end`` seconds.

        See :func:`simulate_realistic_batch` for the parameters (``t0``: the start on the
        model's clock, the ripple / rotor phase; the outputs' times count from the start).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import controller_from_gain
        >>> from mancal.simulation.fast_realistic import FastRealisticLoop
        >>> ctl = controller_from_gain(np.diag([-6000.0, -6000.0]), 2, 2)
        >>> FastRealisticLoop("academic", ctl).simulate([1e-4, 0, 0, 0], 0.001).x.shape
        (41, 1, 4)
        """
        n, m, q, N = self.n, self.m, self.q, self.N
        if controller_init is None:
            controller_init = self.controller.results.get("initial_controller_state") or "zero"
        if controller_init not in ("zero", "settled"):
            raise ArgumentError(f"controller_init must be 'zero' or 'settled', got {controller_init!r}")
        if store not in STORE:
            raise ArgumentError(f"store must be one of {', '.join(STORE)}; got {store!r}")
        try:
            T = float(t_end)
        except (TypeError, ValueError):
            raise ArgumentError(f"t_end must be a number of seconds, got {t_end!r}") from None
        if not math.isfinite(T) or T <= 0:
            raise ArgumentError(f"t_end must be finite and > 0 (s), got {t_end!r}")
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ArgumentError(f"t0 must be finite (s), got {t0!r}")
        k_total = int(math.floor(T / self.Ts + 1e-9))
        if k_total < 1:
            raise ArgumentError(f"t_end = {T:g} s is shorter than one sample ({self.Ts:g} s)")
        X0 = np.asarray(X0, dtype=float)
        if X0.ndim == 1:
            X0 = X0[None, :]
        if X0.ndim != 2 or X0.shape[1] != n or X0.shape[0] == 0:
            raise ArgumentError(f"X0 must have shape (batch, {n}) or ({n},), got {np.shape(X0)}")
        if not np.all(np.isfinite(X0)):
            raise ArgumentError("X0 has non-finite entries")
        B = X0.shape[0]
        T_embed = self.plant.embedding(sensors_settled=sensors_settled)
        XC0 = X0 @ T_embed.T                                         # (B, N)
        dc = self.dc
        if controller_init == "zero":
            Z0 = np.zeros((B, dc.nk))
        else:
            Z0 = np.array([_settled_state(dc.A, dc.B, XC0[b, n + m:], True) for b in range(B)]).reshape(B, dc.nk)
        if noise:
            rms = self.controller.loop.sensor.noise_rms
            # the reference draws standard_normal(q) sample after sample from default_rng(seed): the same numbers
            Nu = rms * np.random.default_rng(seed).standard_normal((k_total, q)) if rms else np.zeros((k_total, q))
        else:
            Nu = np.zeros((k_total, q))
        sub = self.substeps
        h = self.Ts / sub
        t_samples = self.Ts * np.arange(k_total)
        t = np.concatenate([[0.0], (t_samples[:, None] + h * np.arange(1, sub + 1)[None, :]).ravel()])
        grid = store == "grid"
        group = max(1, _NONLINEAR_POINTS // (k_total * sub * N))
        if self.model == "nonlinear" and not grid and B > group:
            # the C driver writes every point of its trajectories: bound the memory by running groups
            parts = [self.simulate(X0[g:g + group], T, controller_init=controller_init,
                                   sensors_settled=sensors_settled, noise=noise, seed=seed,
                                   stop_at_contact=stop_at_contact, store="summary", t0=t0)
                     for g in range(0, B, group)]
            return _concatenate(parts)
        if self.model == "nonlinear":
            chunks: Any = [(0, k_total, *self._run_nonlinear(XC0, Z0, Nu, k_total, t0))]
        else:
            # the maxima need every point; without the grid only a chunk of samples is held at a time
            chunk = max(1, min(k_total, 2_000_000 // max(1, B * sub * N)))
            chunks = self._run_linear(XC0, Z0, Nu, k_total, chunk, t0)
        watch = None
        kept: list[tuple[np.ndarray, ...]] = []
        for k0, k1, pts, U, V, Y in chunks:
            if watch is None:     # the command at t = 0 is the first held one (as the reference)
                watch = _Watch(XC0, U[0], n, m, self.mech, stop_at_contact, check_finite=self.model == "nonlinear")
            valid = watch.update(t[1 + k0 * sub:1 + k1 * sub], pts, U, k1 - k0)
            if grid:
                pts[~valid] = np.nan
                U = U.copy()
                U[~valid[sub - 1::sub]] = np.nan
                kept.append((pts, U, V, Y))
        assert watch is not None
        x = u = i = y = ys = vs = None
        if grid:
            full = np.concatenate([XC0[None]] + [c[0] for c in kept], axis=0)
            x, i, y = full[..., :n], full[..., n:n + m], full[..., n + m:]
            U = np.concatenate([c[1] for c in kept], axis=0)
            u = np.concatenate([U[:1], np.repeat(U, sub, axis=0)], axis=0)
            ys = np.concatenate([c[3] for c in kept], axis=0)
            vs = np.concatenate([c[2] for c in kept], axis=0)
        events = tuple(tuple(sorted(e, key=lambda ev: ev.time)) for e in watch.events)
        return RealisticBatch(t=t, x=x, u=u, i=i, y=y, t_samples=t_samples, y_samples=ys, v_samples=vs,
                              model=self.model, method=self.method,
                              events=events, terminated=watch.terminated,
                              final_state=watch.final, max_abs_input=watch.max_i, max_abs_command=watch.max_u,
                              max_abs_displacement=watch.max_x, max_abs_bearing_displacement=watch.max_zb,
                              bias_current=self.mech.bias_current, points=watch.points)

    def _run_linear(self, XC0: np.ndarray, Z0: np.ndarray, Nu: np.ndarray, k_total: int, chunk: int,
                    t0: float = 0.0):
        """Yield ``(k0, k1, points, U, V, Y)`` for chunks of ``chunk`` samples."""
        n, m, N = self.n, self.m, self.N
        sub = self.substeps
        L, Phi, Gam = self._linear_transitions(k_total, t0)
        # from the sample instant to each of its output points at once: [xp_k, r_k] @ G[c] gives the
        # substeps points of sample k (c = k mod L) side by side, one product per sample
        G = np.empty((L, N + m, sub * N))
        for c in range(L):
            P_acc, G_acc = np.eye(N), np.zeros((N, m))
            for j in range(sub):
                P_acc = Phi[c * sub + j] @ P_acc
                G_acc = Phi[c * sub + j] @ G_acc + Gam[c * sub + j]
                G[c, :N, j * N:(j + 1) * N] = P_acc.T
                G[c, N:, j * N:(j + 1) * N] = G_acc.T
        dc, d = self.dc, self.delay
        AdT, BdT, CdT, DdT = dc.A.T, dc.B.T, dc.C.T, dc.D.T
        B = XC0.shape[0]
        xc, z = XC0.copy(), Z0.copy()
        line = [np.zeros((B, m)) for _ in range(d)]           # commands on their way (oldest first)
        Imax = self.Imax
        for k0 in range(0, k_total, chunk):
            k1 = min(k_total, k0 + chunk)
            pts = np.empty(((k1 - k0) * sub, B, N))
            U = np.empty((k1 - k0, B, m))
            V = np.empty((k1 - k0, B, m))
            Y = np.empty((k1 - k0, B, self.q))
            for k in range(k0, k1):
                yk = xc[:, n + m:] + Nu[k]
                vk = z @ CdT + yk @ DdT
                z = z @ AdT + yk @ BdT
                if d:
                    line.append(vk)
                    uk = line.pop(0)
                else:
                    uk = vk
                rk = self.ga * uk
                if Imax is not None:
                    rk = np.clip(rk, -Imax, Imax)
                row = (k - k0) * sub
                block = np.hstack([xc, rk]) @ G[k % L]                  # (B, sub * N)
                pts[row:row + sub] = block.reshape(B, sub, N).transpose(1, 0, 2)
                xc = block[:, (sub - 1) * N:]
                U[k - k0], V[k - k0], Y[k - k0] = uk, vk, yk
            yield k0, k1, pts, U, V, Y

    def _run_nonlinear(self, XC0: np.ndarray, Z0: np.ndarray, Nu: np.ndarray, k_total: int, t0: float = 0.0):
        n, m, q, N = self.n, self.m, self.q, self.N
        B = XC0.shape[0]
        sub = self.substeps
        W0 = np.ascontiguousarray(np.hstack([XC0, Z0, np.zeros((B, self.delay * m))]))
        times = t0 + self.Ts * np.arange(k_total)
        nu = np.ascontiguousarray(Nu, dtype=float)
        if self.method == "dop853-c":
            P = np.empty((B, k_total, sub, N))
            Ub = np.empty((B, k_total, m))
            Vb = np.empty((B, k_total, m))
            flag = self._step(W0.ctypes.data, times.ctypes.data, nu.ctypes.data, k_total, B, W0.shape[1], sub * N,
                              m, q, P.ctypes.data, Ub.ctypes.data, Vb.ctypes.data)
            if flag:
                raise NumericalError(f"the compiled realistic-loop sample function failed (code {flag})")
            pts = P.reshape(B, k_total * sub, N).transpose(1, 0, 2)
            U, V = Ub.transpose(1, 0, 2), Vb.transpose(1, 0, 2)
        else:
            pts, U, V = self._run_vm(W0, times, nu, k_total)
        # what the controller read: the sensor state at the sample instants, plus the noise
        S = np.concatenate([XC0[None, :, n + m:], pts[sub - 1::sub][:-1, :, n + m:]], axis=0)
        Y = S + Nu[:, None, :]
        return np.ascontiguousarray(pts), np.ascontiguousarray(U), np.ascontiguousarray(V), Y

    def _run_vm(self, W0: np.ndarray, times: np.ndarray, nu: np.ndarray, k_total: int):
        """CasADi's virtual machine, in chunks of samples (``mapaccum`` costs time in its length)."""
        import casadi as ca

        N, m = self.N, self.m
        sub = self.substeps
        B = W0.shape[0]
        size = min(k_total, 256)
        fns: dict[int, Any] = {}
        pts = np.empty((k_total * sub, B, N))
        U = np.empty((k_total, B, m))
        V = np.empty((k_total, B, m))
        for b in range(B):
            w = ca.DM(W0[b])
            for k0 in range(0, k_total, size):
                k1 = min(k_total, k0 + size)
                if k1 - k0 not in fns:
                    fns[k1 - k0] = self._step.mapaccum("chunk", k1 - k0)
                out = fns[k1 - k0](w, ca.DM(times[k0:k1]).T, ca.DM(nu[k0:k1].T))
                w = out[0][:, -1]
                pts[k0 * sub:k1 * sub, b] = np.asarray(out[1]).T
                U[k0:k1, b] = np.asarray(out[2]).T
                V[k0:k1, b] = np.asarray(out[3]).T
        return pts, U, V


def simulate_realistic_batch(system: Any, controller: Any, X0: Any, t_end: float, *, model: str = "lti",
                             controller_init: str | None = None, sensors_settled: bool = True,
                             noise: bool = False, seed: int | None = 0, substeps: int = 4, positions: Any = None,
                             stop_at_contact: bool = True, store: str = "grid", compiled: bool | None = None,
                             cache_dir: str | os.PathLike | None = None, magnus_steps: int = 8,
                             steps: int | None = None, t0: float = 0.0) -> RealisticBatch:
    """Simulate the realistic loop from many initial states, fast (see the module docstring).

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
    controller : mancal.loop.controller.Controller
        With a sampled loop (``loop.digital``); a continuous controller is refused.
    X0 : array_like, shape (batch, n) or (n,)
        Mechanical initial states (the plant state is built from each as the reference does).
    t_end : float
        Horizon (s), at least one sample.
    model : {"lti", "ltp", "nonlinear"}
    controller_init : {"zero", "settled"}, optional
        As :func:`~mancal.simulation.realistic.simulate_realistic` (default: the controller's
        ``initial_controller_state``, else ``"zero"``).
    sensors_settled : bool
        Sensors start reading ``x0`` (default) or zero.
    noise : bool
        The sensors' white noise, seeded by ``seed``: the same realization for every initial
        state, and the same numbers as the reference with that seed.
    seed : int or None
    substeps : int
        Output points per sample (as the reference), ``>= 1``; on the nonlinear model also the
        number of integration steps per sample.
    positions : optional
        What the sensors read (:func:`mancal.loop.plant.position_selector`).
    stop_at_contact : bool
        End a trajectory after the sample in which a bearing reaches the gap.
    store : {"grid", "summary"}
        Keep every output point (``(K, batch, .)`` arrays), or only the maxima, events and
        final states (for large batches: 1000 states over 0.1 s are 0.9 GB on the grid).
    compiled : bool, optional
        Nonlinear model: compile the sample function to C (default: when a C compiler is found,
        falling back to CasADi's virtual machine if there is none or it fails; ``True`` requires
        the compilation to succeed, ``False`` uses the virtual machine).
    cache_dir : path, optional
        Keep the compiled library there (reused across runs and processes, keyed by a hash of
        its C source); default a temporary directory per call (compilation takes seconds).
    magnus_steps : int
        LTP model: Magnus steps per output interval (:func:`mancal.loop.periodic.periodic_transitions`).
    steps : int, optional
        Nonlinear model: integration steps per sample, a divisor of ``substeps`` (default
        ``substeps``); the output points inside a step come from the quintic Hermite interpolant.
        Measured on the prototype's PD2p (4 output points): ``steps=2`` is 1.7x faster with a
        deviation of ``1e-7`` (settled controller) but ``3e-5`` after the zero-state derivative
        kick; the default stays at ``1e-9``.
    t0 : float
        Start on the model's clock (s): the phase of the ripple (LTP) and of the rotor
        (nonlinear) the loop starts at; the outputs' times count from the start. No effect
        on the LTI model.

    Returns
    -------
    RealisticBatch

    Raises
    ------
    ArgumentError
        An unknown model or store; a model the system lacks; ``X0`` of the wrong shape or not
        finite; a non-positive or too short ``t_end``; a controller that is not sampled or does
        not fit the plant; bad ``substeps``, ``controller_init``, ``compiled``.
    ResourceError
        ``compiled=True`` without a C compiler, or the compilation failed.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import simulate_realistic_batch
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> res = simulate_realistic_batch("prototype", ctl, 1e-4 * np.eye(8)[0], 0.004, model="ltp")
    >>> res.model, res.events[0][0].kind     # zero controller state: the derivative kicks
    ('ltp', 'current')
    """
    loop = FastRealisticLoop(system, controller, model=model, substeps=substeps, positions=positions,
                             compiled=compiled, cache_dir=cache_dir, magnus_steps=magnus_steps, steps=steps)
    return loop.simulate(X0, t_end, controller_init=controller_init, sensors_settled=sensors_settled, noise=noise,
                         seed=seed, stop_at_contact=stop_at_contact, store=store, t0=t0)
