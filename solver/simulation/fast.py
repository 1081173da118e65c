"""Fast closed-loop simulation of ``u = F x``, batched over initial states.

:func:`mancal.simulate` integrates one trajectory with SciPy's DOP853 and a Python right-hand
side, and locates contact and current events exactly. It is the reference. This module gives
the same trajectories one to two orders of magnitude faster by using what each model is:

``"lti"``
    Linear and time-invariant: the exact discretization ``x_{k+1} = expm(A_F dt) x_k`` on the
    output grid (one matrix exponential per distinct step), applied to every initial state at
    once. Exact up to rounding: nothing is integrated.
``"ltp"``
    Linear and ``pi/w``-periodic: by Floquet's theorem ``x(kT + tau) = Phi(tau) M^k x0`` with
    ``Phi`` the fundamental matrix over one ripple period and ``M = Phi(T)`` the monodromy.
    ``Phi`` is integrated once (an ``n x n`` matrix ODE over one period, DOP853 at
    ``rtol = 1e-12`` with dense output), after which any number of initial states over any
    horizon costs matrix products only. The error is the one-period integration error
    amplified by at most ``||M||^k``, far below DOP853's ``rtol = 1e-8`` of the reference.
``"nonlinear"``
    CasADi's CVODES (SUNDIALS, variable-order BDF) on the generated CasADi right-hand side
    with the feedback substituted symbolically, so the integrator's inner loop, Newton
    Jacobians included, runs in compiled code; a batch of initial states is CasADi's ``map``
    of the integrator.

What is not done here: event location. The result reports, per initial state, the largest
``|u_k|`` and the largest bearing displacement *on the output grid* and the first grid time at
which a limit is exceeded; :func:`mancal.simulate` locates a crossing to the integrator's
accuracy. The grid defaults to 32 samples per ripple period, so a crossing is found to within
``T/32`` (``0.13 ms`` for the prototype). The nonlinear network model is singular at contact:
a trajectory that reaches the gap is reported as such and its samples after the failure are NaN.

Examples
--------
Eight initial displacements of the prototype's PD2p loop on the time-periodic model, 20 ms:

>>> import numpy as np
>>> import mancal
>>> from mancal.simulation.fast import simulate_batch
>>> proto = mancal.load_system("prototype")
>>> F = mancal.design(proto, "pd2p").F
>>> X0 = 1e-5 * np.vstack([np.eye(8)[:4], -np.eye(8)[:4]])   # +- each displacement
>>> res = simulate_batch(proto, F, X0, 0.02, model="ltp")
>>> res.x.shape[1:], res.method
((8, 8), 'floquet')
>>> bool(np.all(np.abs(res.x[-1, :, :4]) < 1e-6))            # decayed below 10 % of x0
True
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from mancal.errors import ArgumentError, NumericalError
from mancal.simulation.simulate import (_check_gain, _check_model, _plant, closed_loop_rhs, contact_margin,
                                        physical_limits)

__all__ = ["BatchResult", "simulate_batch", "output_grid"]

#: Output samples per ripple period by default (as :func:`mancal.simulate`).
SAMPLES_PER_PERIOD = 32


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Closed-loop trajectories of a batch of initial states.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Output times (s).
    x : ndarray, shape (N, batch, n)
        States; NaN after a nonlinear trajectory failed (contact).
    u : ndarray, shape (N, batch, m)
        Commands ``u = F x``.
    model : str
        ``"lti"``, ``"ltp"`` or ``"nonlinear"``.
    method : str
        ``"expm"``, ``"floquet"`` or ``"cvodes"``.
    max_abs_input : ndarray, shape (batch, m)
        Largest ``|u_k|`` on the grid (A).
    current_exceeded_at : ndarray, shape (batch,)
        First grid time with ``|u_k| >= I_0`` for some ``k`` (NaN: never; all NaN without limits).
    contact_at : ndarray, shape (batch,)
        First grid time with a bearing displacement at or past the gap (NaN: never).
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    model: str
    method: str
    max_abs_input: np.ndarray = field(repr=False)
    current_exceeded_at: np.ndarray = field(repr=False)
    contact_at: np.ndarray = field(repr=False)

    @property
    def batch(self) -> int:
        """Number of initial states."""
        return self.x.shape[1]


def output_grid(system, t_end: float) -> np.ndarray:
    """The default output times: :data:`SAMPLES_PER_PERIOD` per ripple period (at least 2001).

    Parameters
    ----------
    system : System
    t_end : float
        Seconds, positive.

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> import mancal
    >>> from mancal.simulation.fast import output_grid
    >>> output_grid(mancal.load_system("academic"), 1.0).shape
    (2001,)
    """
    t_end = _t_end(t_end)
    plant = getattr(system, "plant", None)
    period = getattr(plant, "period", None) if plant is not None else None
    if period:
        count = max(2001, int(math.ceil(SAMPLES_PER_PERIOD * t_end / period)) + 1)
    else:
        count = 2001
    return np.linspace(0.0, t_end, count)


def _t_end(t_end) -> float:
    try:
        t_end = float(t_end)
    except (TypeError, ValueError):
        raise ArgumentError(f"t_end must be a number of seconds, got {t_end!r}") from None
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be a positive number of seconds, got {t_end!r}")
    return t_end


def _initial_states(system, X0) -> np.ndarray:
    X0 = np.asarray(X0, dtype=float)
    if X0.ndim == 1:
        X0 = X0[None, :]
    if X0.ndim != 2 or X0.shape[1] != system.n:
        raise ArgumentError(f"X0 must have shape (batch, {system.n}) or ({system.n},), got {X0.shape}")
    if X0.shape[0] == 0:
        raise ArgumentError("X0 holds no initial state")
    if not np.all(np.isfinite(X0)):
        raise ArgumentError("X0 has non-finite entries")
    return X0


def _grid(system, t_end: float, t_eval) -> np.ndarray:
    if t_eval is None:
        return output_grid(system, t_end)
    t = np.asarray(t_eval, dtype=float)
    if t.ndim != 1 or t.size < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or t[-1] > t_end:
        raise ArgumentError("t_eval must be increasing, start at 0 and lie in [0, t_end]")
    return t


def _lti(A_F: np.ndarray, X0: np.ndarray, t: np.ndarray) -> np.ndarray:
    dt = np.diff(t)
    x = np.empty((t.size, *X0.shape))
    x[0] = X0
    # A uniform grid needs one exponential; otherwise one per distinct step, cached.
    cache: dict[float, np.ndarray] = {}
    for k, h in enumerate(dt):
        key = float(h)
        if key not in cache:
            cache[key] = expm(A_F * h).T
        x[k + 1] = x[k] @ cache[key]
    return x


def _ltp(system, F: np.ndarray, X0: np.ndarray, t: np.ndarray, ripple: float) -> np.ndarray:
    n = system.n
    g = closed_loop_rhs(system, F, "ltp", ripple)
    T = _plant(system, "the time-periodic model").period
    if not T:
        # Not time-periodic (a DC bearing package): the LTP model is the LTI one.
        return _lti(system.A + np.asarray(system.plant.B_t(0.0)) @ F, X0, t)

    def matrix_ode(s, y):
        # Columns of Phi are states: g works on rows, so transpose in and out.
        return g(s, y.reshape(n, n).T).T.ravel()

    sol = solve_ivp(matrix_ode, (0.0, T), np.eye(n).ravel(), method="DOP853", rtol=1e-12, atol=1e-14,
                    dense_output=True)
    if sol.status != 0:
        raise NumericalError(f"the fundamental matrix over one ripple period failed: {sol.message}")
    M = sol.y[:, -1].reshape(n, n)
    k = np.floor(t / T + 1e-9).astype(int)
    tau = np.clip(t - k * T, 0.0, T)
    Phi = sol.sol(tau).T.reshape(t.size, n, n)
    x = np.empty((t.size, *X0.shape))
    Z = X0.T  # (n, batch): M^k x0, advanced one period at a time
    level = 0
    for i in range(t.size):
        while level < k[i]:
            Z = M @ Z
            level += 1
        x[i] = (Phi[i] @ Z).T
    return x


def _casadi_rhs(plant):
    """The generated CasADi right-hand side ``rhs(x, u, t, p)`` of a plant's model."""
    package = getattr(plant, "package", None)
    if package is not None:
        module = package.casadi_model
    else:
        from mancal.generated import casadi_model as module
    return module.function("rhs")


def _nonlinear(system, F: np.ndarray, X0: np.ndarray, t: np.ndarray, rtol: float) -> np.ndarray:
    import casadi as ca

    plant = _plant(system, "the nonlinear model")
    rhs = _casadi_rhs(plant)
    p = np.asarray(plant.p, dtype=float)
    xs = ca.SX.sym("x", system.n)
    ts = ca.SX.sym("t")
    ode = rhs(xs, ca.DM(F) @ xs, ts, ca.DM(p))
    scale = np.maximum(np.abs(X0).max(axis=0), 1e-300)
    # Absolute tolerance a millionth of the largest initial state (per state), as the
    # reference's atol is a millionth of a micrometre on a 0.4 mm gap.
    atol = float(max(1e-6 * scale.max(), 1e-16))
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 200000}
    integ = ca.integrator("closed_loop", "cvodes", {"x": xs, "t": ts, "ode": ode}, 0.0, list(t[1:]), opts)
    x = np.full((t.size, *X0.shape), np.nan)
    x[0] = X0
    for b in range(X0.shape[0]):
        try:
            out = integ(x0=X0[b])
        except RuntimeError:
            # CVODES gives up where the network is singular (contact): keep NaN and let the
            # contact check report it; rerun step by step to keep the samples before it.
            x[1:, b] = _nonlinear_until_failure(integ, ca, xs, ts, ode, X0[b], t, opts)
            continue
        x[1:, b] = np.asarray(out["xf"]).T
    return x


def _nonlinear_until_failure(integ, ca, xs, ts, ode, x0, t, opts) -> np.ndarray:
    out = np.full((t.size - 1, x0.size), np.nan)
    state = np.asarray(x0, dtype=float)
    for k in range(t.size - 1):
        step = ca.integrator("closed_loop_step", "cvodes", {"x": xs, "t": ts, "ode": ode}, float(t[k]),
                             float(t[k + 1]), opts)
        try:
            state = np.asarray(step(x0=state)["xf"]).ravel()
        except RuntimeError:
            break
        out[k] = state
    return out


def simulate_batch(system, F, X0, t_end: float, *, model: str = "lti", t_eval=None, ripple: float = 1.0,
                   rtol: float = 1e-10) -> BatchResult:
    """Simulate ``u = F x`` from many initial states at once, fast (see the module docstring).

    Parameters
    ----------
    system : System
    F : array_like, shape (m, n)
        State feedback (A per m, A s per m); it need not stabilize.
    X0 : array_like, shape (batch, n) or (n,)
        Initial states ``[z_S; z_S']`` (m, m/s).
    t_end : float
        Final time (s).
    model : {"lti", "ltp", "nonlinear"}
        ``"ltp"`` and ``"nonlinear"`` need a physical system (the shipped motor-bearing or
        a model package).
    t_eval : array_like, shape (N,), optional
        Output times, increasing, from 0 to at most ``t_end``; default :func:`output_grid`.
    ripple : float
        ``"ltp"`` only: the ripple scale of :func:`mancal.simulation.simulate.closed_loop_rhs`.
    rtol : float
        ``"nonlinear"`` only: CVODES's relative tolerance.

    Returns
    -------
    BatchResult

    Raises
    ------
    ArgumentError
        Bad shapes or values, an unknown model, or a model that needs physical parameters.
    NumericalError
        The one-period fundamental matrix could not be integrated.

    Examples
    --------
    The prototype's LQR loop on the averaged model from two initial states, 10 ms:

    >>> import numpy as np
    >>> import mancal
    >>> from mancal.simulation.fast import simulate_batch
    >>> proto = mancal.load_system("prototype")
    >>> res = simulate_batch(proto, mancal.design(proto, "lqr").F, 1e-4 * np.eye(8)[:2], 0.01)
    >>> res.x.shape[1:], res.method, res.max_abs_input.shape
    ((2, 8), 'expm', (2, 4))
    """
    _check_model(model)
    F = _check_gain(system, F)
    X0 = _initial_states(system, X0)
    t_end = _t_end(t_end)
    t = _grid(system, t_end, t_eval)
    if not math.isfinite(ripple):
        raise ArgumentError(f"ripple must be finite, got {ripple!r}")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1e-2):
        raise ArgumentError(f"rtol must be in (0, 0.01), got {rtol!r}")
    if model == "lti":
        x, method = _lti(system.A + system.B @ F, X0, t), "expm"
    else:
        _plant(system, f"model {model!r}")
        if model == "ltp":
            x, method = _ltp(system, F, X0, t, ripple), "floquet"
        else:
            x, method = _nonlinear(system, F, X0, t, rtol), "cvodes"
    u = x @ F.T
    current_at = np.full(X0.shape[0], np.nan)
    contact_at = np.full(X0.shape[0], np.nan)
    if system.is_physical:
        limits = physical_limits(system)
        over = np.any(np.abs(u) >= limits.bias_current, axis=-1)
        hit = np.any(contact_margin(limits, np.nan_to_num(x, nan=np.inf)) <= 0, axis=-1)
        for b in range(X0.shape[0]):
            if over[:, b].any():
                current_at[b] = t[np.argmax(over[:, b])]
            if hit[:, b].any():
                contact_at[b] = t[np.argmax(hit[:, b])]
    max_u = np.nanmax(np.abs(u), axis=0)
    return BatchResult(t=t, x=x, u=u, model=model, method=method, max_abs_input=max_u,
                       current_exceeded_at=current_at, contact_at=contact_at)

