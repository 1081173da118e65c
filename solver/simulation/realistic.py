"""Simulation of the realistic loop: plant model, amplifiers, sensors and the digital controller.

The loop of SPEC section 9.2 around any of the three plant models of
:mod:`mancal.simulation.simulate` (``"lti"`` averaged [5.6], ``"ltp"`` time-periodic [5.4],
``"nonlinear"`` the network forces):

* plant ``x' = A x + B i`` / ``A x + B(t) i`` / ``f(x, i, t)``, driven by the coil control
  currents ``i`` (the amplifier outputs; the coil amplitudes are ``I_0 -+ i_k``);
* amplifiers ``i' = w_a (r - i)`` with the current reference ``r = clip(g_a u, -I_max, I_max)``
  (``I_max`` the amplifier's ``current_limit``; no clipping when it is ``None``): the current
  that flows never leaves ``[-I_max, I_max]`` once inside, the saturation of the amplifier's
  output;
* sensors ``s' = w_s (g_s C_p x - s)``, read by the controller as ``y_k = s(t_k) + n_k`` with
  seeded white noise ``n_k`` of the sensor's ``noise_rms`` (only when ``noise=True``);
* the digital controller (:class:`mancal.loop.controller.Controller` with a discrete
  realization): at ``t_k = k T_s`` it reads ``y_k``, computes ``v_k = C_d z_k + D_d y_k``,
  ``z_{k+1} = A_d z_k + B_d y_k``, and ``v_k`` is held (zero-order hold) from ``t_{k+d}`` to
  ``t_{k+d+1}`` (``d`` the computation delay in samples; the command is zero before the
  first one arrives). A continuous controller (``loop.digital is None``) is integrated with
  the plant.

Hybrid integration: between two sample instants the command is constant, so on the LTI model
the continuous part (plant, amplifiers, sensors; linear even with the clipping, which acts on
the held reference) is advanced exactly by the matrix exponential on ``substeps`` points of
the sample; on the LTP and nonlinear models SciPy's ``DOP853`` integrates each sample
interval (dense output at the same points). The LTI result is therefore exactly the sampled
closed loop of :mod:`mancal.loop.sampled` at the sample instants.

Initial state: the mechanical ``x0``, amplifier currents zero, sensors settled on ``x0``
(``s0 = g_s C_p x0``, as :meth:`mancal.loop.plant.RealisticPlant.embed`) unless
``sensors_settled=False``; controller states zero (``controller_init="zero"``) or settled
on the first reading (``"settled"``: ``z0`` the fixed point
``(I - A_d) z0 = B_d y0``, or ``A z0 + B y0 = 0`` for a continuous controller, over the
states that have a fixed point; pure integrators start at zero); the delay line holds zero.
The default is what the controller's design assumed (its ``initial_controller_state``).

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.simulation.realistic import simulate_realistic
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> res = simulate_realistic("prototype", ctl, 1e-4 * np.eye(8)[0], 0.02)
>>> res.t.shape, res.x.shape, res.i.shape, bool(abs(res.x[-1, 0]) < 1e-6)
((801,), (801, 8), (801, 4), True)
>>> round(float(res.max_abs_input[0]), 2)      # controller state at rest: the derivative kicks
13.95
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from mancal.errors import ArgumentError, NumericalError
from mancal.simulation.simulate import Event

__all__ = ["RealisticEvent", "RealisticResult", "simulate_realistic", "MODELS"]

MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")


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
        Coil control currents (amplifier outputs, A).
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
        ``max |z_B|`` per bearing coordinate ``[x_a, x_b, y_a, y_b]`` (motor-bearings).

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
    events: tuple[RealisticEvent, ...]
    terminated: bool
    bias_current: float | None = None
    max_abs_bearing_displacement: np.ndarray | None = field(default=None, repr=False)

    @property
    def max_abs_input(self) -> np.ndarray:
        """``max_t |i_k(t)|`` per input (A): the coil currents that flow, shape (m,)."""
        return np.max(np.abs(self.i), axis=0)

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
                                    else bool(np.all(self.max_abs_input <= self.bias_current))),
            "final_state": self.x[-1],
            "message": ("stopped at a bearing contact" if self.terminated
                        else "integrated to t_end"),
        }
        if samples:
            d.update(t=self.t, x=self.x, u=self.u, i=self.i, y=self.y)
        return d


# ------------------------------------------------------------------------------- the plant models


@dataclass(frozen=True, eq=False)
class _Mechanics:
    """The plant's mechanical model and limits, taken from the system."""

    A: np.ndarray
    B: np.ndarray
    B_t: Callable[[float], np.ndarray] | None
    rhs: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None
    sensor_to_bearing: np.ndarray | None
    gap: float | None
    bias_current: float | None
    period: float | None


def _mechanics(system: Any) -> _Mechanics:
    A = np.asarray(system.A, dtype=float)
    B = np.asarray(system.B, dtype=float)
    plant = getattr(system, "plant", None)
    if system.is_physical:
        # a System that carries its own model (the shipped thesis model or a generated package)
        def opt(name: str) -> Any:
            try:
                return getattr(plant, name)
            except Exception:  # a package without that function: the model is not available
                return None
        return _Mechanics(A, B, getattr(plant, "B_t", None), getattr(plant, "rhs", None),
                          None if opt("sensor_to_bearing") is None else np.asarray(opt("sensor_to_bearing"), float),
                          opt("gap"), opt("bias_current"), opt("period"))
    if not getattr(system, "is_physical", False):
        return _Mechanics(A, B, None, None, None, None, None, None)
    # the shipped motor-bearing through the generated code
    from mancal.generated import numpy_model as gen
    from mancal.model.evaluate import pack

    p = pack(system.parameters)
    pr = system.parameters
    return _Mechanics(A, B, lambda t: np.asarray(gen.B_t(p, t), dtype=float),
                      lambda x, u, t: np.asarray(gen.rhs(x, u, t, p), dtype=float),
                      np.asarray(gen.sensor_to_bearing(p), dtype=float), float(pr.h), float(pr.I_0),
                      math.pi / float(pr.w))


def _mechanical_rhs(mech: _Mechanics, model: str, name: str) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    if model == "lti":
        return lambda t, x, i: mech.A @ x + mech.B @ i
    if model == "ltp":
        if mech.B_t is None:
            raise ArgumentError(f"--model ltp needs a time-periodic model; system {name!r} has none (use lti)")
        Bt = mech.B_t
        return lambda t, x, i: mech.A @ x + np.asarray(Bt(t), dtype=float) @ i
    if mech.rhs is None:
        raise ArgumentError(f"--model nonlinear needs a nonlinear model; system {name!r} has none (use lti)")
    f = mech.rhs
    return lambda t, x, i: np.asarray(f(x, i, t), dtype=float).reshape(-1)


# ------------------------------------------------------------------------------- simulation


def _settled_state(A: np.ndarray, B: np.ndarray, y0: np.ndarray, discrete: bool) -> np.ndarray:
    # the design layer's rule (mancal.loop.controller.settled_state)
    from mancal.loop.controller import settled_state

    return settled_state(A, B, y0, discrete)


def simulate_realistic(system: Any, controller: Any, x0: Any, t_end: float, *, model: str = "lti",
                       controller_init: str | None = None, sensors_settled: bool = True, noise: bool = False,
                       seed: int | None = 0, substeps: int = 4, output_step: float | None = None,
                       positions: Any = None, rtol: float = 1e-9, atol_scale: float = 1e-9,
                       method: str = "auto", stop_at_contact: bool = True) -> RealisticResult:
    """Simulate the realistic loop of ``controller`` (its own ``loop`` spec) on ``system``.

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
    controller : mancal.loop.controller.Controller
    x0 : array_like, shape (n,)
        Mechanical initial state.
    t_end : float
        Horizon in s.
    model : {"lti", "ltp", "nonlinear"}
    controller_init : {"zero", "settled"}, optional
        Initial controller state (module docstring). Default: the controller's
        ``results["initial_controller_state"]`` (what its design assumed, written by
        ``mancal design controller``), else ``"zero"``.
    sensors_settled : bool
        Sensors start reading ``x0`` (default) or zero.
    noise : bool
        Add the sensors' ``noise_rms`` white noise to the samples (needs a sampled controller).
    seed : int or None
        Seed of the noise (NumPy ``default_rng``).
    substeps : int
        Output points per sample (sampled controller), ``>= 1``.
    output_step : float, optional
        Output spacing for a continuous controller (default ``1e-5`` s).
    positions : optional
        What the sensors read (:func:`mancal.loop.plant.position_selector`).
    rtol, atol_scale : float
        ``DOP853`` tolerances; the absolute tolerance of each state is ``atol_scale`` times
        its scale: ``max(|x0|, 1e-4 m)`` for the positions and sensors, that times the largest
        eigenvalue modulus of the plant for the velocities, ``I_0`` (or 1 A) for the currents.
    method : {"auto", "ode"}
        ``"ode"`` forces ``DOP853`` on the LTI model too (a check of the hybrid machinery).
    stop_at_contact : bool
        End at the first sample where a bearing's radial displacement reaches the gap.

    Returns
    -------
    RealisticResult

    Raises
    ------
    ArgumentError
        An unknown model; a model the system lacks; ``x0`` of the wrong size; a controller
        whose sizes do not fit the plant; noise with a continuous controller.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.realistic import simulate_realistic
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> res = simulate_realistic("prototype", ctl, 1e-4 * np.eye(8)[0], 0.004, model="ltp")
    >>> res.model, bool(res.max_abs_input.max() > res.bias_current)    # the filtered derivative kicks
    ('ltp', True)
    """
    from mancal.loop.controller import Controller
    from mancal.loop.plant import realistic_plant
    from mancal.model.systems import load_system

    if model not in MODELS:
        raise ArgumentError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    if method not in ("auto", "ode"):
        raise ArgumentError(f"method must be 'auto' or 'ode', got {method!r}")
    if not isinstance(controller, Controller):
        raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got {type(controller).__name__}")
    if controller_init is None:
        controller_init = controller.results.get("initial_controller_state") or "zero"
    if controller_init not in ("zero", "settled"):
        raise ArgumentError(f"controller_init must be 'zero' or 'settled', got {controller_init!r}")
    T = float(t_end)
    if not math.isfinite(T) or T <= 0:
        raise ArgumentError(f"t_end must be finite and > 0 (s), got {t_end!r}")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
    substeps = int(substeps)
    system = load_system(system)
    loop = controller.loop
    plant = realistic_plant(system, loop, positions=positions)
    n, m, q = plant.n, plant.m, plant.q
    if controller.m != m or controller.q != q:
        raise ArgumentError(f"the controller maps {controller.q} sensor readings to {controller.m} inputs; system "
                            f"{system.name!r} has {q} sensors and {m} inputs")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise ArgumentError(f"x0 must be {n} finite numbers, got shape {x0.shape}")
    mech = _mechanics(system)
    f_mech = _mechanical_rhs(mech, model, system.name)
    wa, ga = -loop.amplifier.pole, loop.amplifier.gain
    ws, gs = -loop.sensor.pole, loop.sensor.gain
    Imax = loop.amplifier.current_limit
    Cp = plant.positions
    N = plant.N

    def reference(u: np.ndarray) -> np.ndarray:
        r = ga * u
        return np.clip(r, -Imax, Imax) if Imax is not None else r

    # the continuous part with the current reference r as input (exact for the LTI model)
    Br = np.zeros((N, m))
    Br[n:n + m] = wa * np.eye(m)

    def f_cont(t: float, xc: np.ndarray, r: np.ndarray) -> np.ndarray:
        x, i, s = xc[:n], xc[n:n + m], xc[n + m:]
        return np.concatenate([f_mech(t, x, i), wa * (r - i), ws * (gs * (Cp @ x) - s)])

    xc0 = plant.embed(x0, sensors_settled=sensors_settled)
    pos_scale = max(float(np.max(np.abs(x0[: n // 2]))) if n >= 2 else 0.0, 1e-4)
    wmax = float(np.max(np.abs(np.linalg.eigvals(plant.A)))) or 1.0
    i_scale = mech.bias_current if mech.bias_current is not None else 1.0
    scale = np.concatenate([np.full(n // 2, pos_scale), np.full(n - n // 2, pos_scale * wmax),
                            np.full(m, i_scale), np.full(q, pos_scale * gs)])
    atol = atol_scale * scale

    Tsb = mech.sensor_to_bearing
    events: list[RealisticEvent] = []
    flagged: set[int] = set()

    def watch(ts: np.ndarray, X: np.ndarray) -> bool:
        """Record current events; ``True`` at a contact (terminal)."""
        if mech.bias_current is not None:
            over = np.abs(X[:, n:n + m]) > mech.bias_current
            for k in range(m):
                if k not in flagged and over[:, k].any():
                    j = int(np.argmax(over[:, k]))
                    flagged.add(k)
                    events.append(RealisticEvent("current", float(ts[j]), k, float(X[j, n + k])))
        if Tsb is not None and mech.gap is not None and stop_at_contact:
            zB = X[:, : Tsb.shape[0]] @ Tsb.T
            half = zB.shape[1] // 2
            r = np.hypot(zB[:, :half], zB[:, half:])
            hit = r >= mech.gap
            if hit.any():
                jc, bc = (int(v) for v in np.unravel_index(int(np.argmax(hit)), hit.shape))
                events.append(RealisticEvent("contact", float(ts[jc]), bc, float(r[jc, bc])))
                return True
        return False

    rng = np.random.default_rng(seed)
    dig = loop.digital
    if dig is None:
        if noise:
            raise ArgumentError("noise applies to a sampled controller (the loop has no digital part)")
        return _continuous(controller, f_cont, reference, xc0, T, n, m, q, model, method, mech, Br, plant,
                           output_step, rtol, atol, controller_init, watch, events, Imax is not None)
    dc = controller.discrete
    if dc is None:  # a Controller always has one with a sampled loop; keep the type checker honest
        raise ArgumentError("the controller has no discrete realization for its sampled loop")
    Ts, d = dig.Ts, dig.delay_samples
    k_total = int(math.floor(T / Ts + 1e-9))
    if k_total < 1:
        raise ArgumentError(f"t_end = {T:g} s is shorter than one sample ({Ts:g} s)")
    h = Ts / substeps
    exact = model == "lti" and method == "auto"
    if exact:
        Ah, Bh = _zoh(plant.A, Br, h)
    noise_rms = loop.sensor.noise_rms if noise else 0.0
    y0 = xc0[n + m:]
    z = np.zeros(dc.nk) if controller_init == "zero" else _settled_state(dc.A, dc.B, y0, True)
    line = [np.zeros(m) for _ in range(d)]        # commands on their way (oldest first)
    T_out = [np.zeros(1)]
    X_out = [xc0[None, :]]
    U_out = []
    ts_list, ys_list, vs_list = [], [], []
    xc = xc0.copy()
    terminated = False
    for k in range(k_total):
        tk = k * Ts
        yk = xc[n + m:] + (noise_rms * rng.standard_normal(q) if noise_rms else 0.0)
        vk = dc.C @ z + dc.D @ yk
        z = dc.A @ z + dc.B @ yk
        if d:
            line.append(vk)
            uk = line.pop(0)
        else:
            uk = vk
        ts_list.append(tk)
        ys_list.append(yk)
        vs_list.append(vk)
        rk = reference(uk)
        if exact:
            pts = np.empty((substeps, N))
            for j in range(substeps):
                xc = Ah @ xc + Bh @ rk
                pts[j] = xc
        else:
            tt = tk + h * np.arange(1, substeps + 1)
            sol = solve_ivp(lambda t, s: f_cont(t, s, rk), (tk, tk + Ts), xc, method="DOP853", t_eval=tt,
                            rtol=rtol, atol=atol)
            if sol.status != 0 or sol.y.shape[1] != substeps or not np.all(np.isfinite(sol.y)):
                # the nonlinear forces blow up as a gap closes: a failure at a contact is the contact
                dense = solve_ivp(lambda t, s: f_cont(t, s, rk), (tk, tk + Ts), xc, method="DOP853",
                                  dense_output=True, rtol=rtol, atol=atol)
                if dense.sol is not None and dense.t.size > 1:
                    t_ok = dense.t[np.all(np.isfinite(dense.y), axis=0)]
                    tt_ok = np.concatenate([tt[tt < t_ok[-1]], t_ok[-1:]])
                    pts_ok = dense.sol(tt_ok).T
                    if np.all(np.isfinite(pts_ok)) and watch(tt_ok, pts_ok):
                        T_out.append(tt_ok)
                        X_out.append(pts_ok)
                        U_out.append(np.repeat(uk[None, :], tt_ok.size, axis=0))
                        terminated = True
                        break
                raise NumericalError(f"the {model} model could not be integrated over the sample at "
                                     f"t = {tk:.6g} s ({sol.message})")
            pts = sol.y.T
            xc = pts[-1].copy()
        tt = tk + h * np.arange(1, substeps + 1)
        T_out.append(tt)
        X_out.append(pts)
        U_out.append(np.repeat(uk[None, :], substeps, axis=0))
        if watch(tt, pts):
            terminated = True
            break
    t = np.concatenate(T_out)
    X = np.concatenate(X_out)
    U = np.concatenate([U_out[0][:1]] + U_out)          # the command at t = 0 is the first held one
    return _result(t, X, U, n, m, q, np.array(ts_list), np.array(ys_list), np.array(vs_list), model, events,
                   terminated, mech)


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    from mancal.loop.sampled import zoh

    return zoh(A, B, h)


def _result(t, X, U, n, m, q, ts, ys, vs, model, events, terminated, mech) -> RealisticResult:
    bearing = None
    if mech.sensor_to_bearing is not None:
        p = mech.sensor_to_bearing.shape[0]
        bearing = np.max(np.abs(X[:, :p] @ mech.sensor_to_bearing.T), axis=0)
    return RealisticResult(t=t, x=X[:, :n], u=U, i=X[:, n:n + m], y=X[:, n + m:], t_samples=ts,
                           y_samples=ys.reshape(-1, q), v_samples=vs.reshape(-1, m), model=model,
                           events=tuple(sorted(events, key=lambda e: e.time)), terminated=terminated,
                           bias_current=mech.bias_current, max_abs_bearing_displacement=bearing)


def _continuous(controller, f_cont, reference, xc0, T, n, m, q, model, method, mech, Br, plant, output_step,
                rtol, atol, controller_init, watch, events, clipped) -> RealisticResult:
    A, B, C, D = controller.A, controller.B, controller.C, controller.D
    nk = A.shape[0]
    N = xc0.size
    step = 1e-5 if output_step is None else float(output_step)
    if not math.isfinite(step) or step <= 0:
        raise ArgumentError(f"output_step must be finite and > 0 (s), got {output_step!r}")
    npts = int(math.ceil(T / step)) + 1
    t = np.linspace(0.0, T, npts)
    y0 = xc0[n + m:]
    z0 = np.zeros(nk) if controller_init == "zero" else _settled_state(A, B, y0, False)
    w0 = np.concatenate([xc0, z0])
    linear = model == "lti" and method == "auto" and not clipped
    if linear:
        # no clipping: the closed loop is linear; exact on the output grid
        Acl = np.zeros((N + nk, N + nk))
        Acl[:N, :N] = plant.A + Br @ (plant.spec.amplifier.gain * D) @ plant.C
        Acl[:N, N:] = Br @ (plant.spec.amplifier.gain * C)
        Acl[N:, :N] = B @ plant.C
        Acl[N:, N:] = A
        E = scipy.linalg.expm(Acl * (t[1] - t[0]))
        W = np.empty((npts, N + nk))
        W[0] = w0
        for k in range(1, npts):
            W[k] = E @ W[k - 1]
    else:
        def f(tt: float, w: np.ndarray) -> np.ndarray:
            xc, zc = w[:N], w[N:]
            y = xc[n + m:]
            u = C @ zc + D @ y
            return np.concatenate([f_cont(tt, xc, reference(u)), A @ zc + B @ y])

        scale_z = np.full(nk, float(np.max(atol)))
        sol = solve_ivp(f, (0.0, T), w0, method="DOP853", t_eval=t, rtol=rtol,
                        atol=np.concatenate([atol, scale_z]))
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            raise NumericalError(f"the {model} model with the continuous controller could not be integrated "
                                 f"({sol.message})")
        W = sol.y.T
        t = sol.t
    X = W[:, :N]
    U = (W[:, N:] @ C.T) + X[:, n + m:] @ D.T
    terminated = False
    # contact: cut the trajectory at the first output point that reaches the gap
    if watch(t, X) and events and events[-1].kind == "contact":
        j = int(np.searchsorted(t, events[-1].time)) + 1
        t, X, U = t[:j], X[:j], U[:j]
        terminated = True
    return _result(t, X, U, n, m, q, t, X[:, n + m:], U, model, events, terminated, mech)
