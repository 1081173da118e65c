"""Exact trajectories of the closed loop ``u = F x`` and the limit events located on them.

One propagation per model, each the fastest path that is exact (to rounding or to a tight
integration tolerance), for any number of initial states at once:

``"lti"``
    The exact discretization ``x_{k+1} = expm(A_F dt) x_k`` on the grid (one matrix
    exponential per distinct step); between samples ``x(t_k + s) = expm(A_F s) x_k``.
``"ltp"``
    Floquet: ``x(jT + tau) = Phi(tau) M^j x0`` with ``Phi`` the fundamental matrix over one
    ripple period ``T = pi/w`` (an ``n x n`` matrix ODE integrated once, DOP853 at
    ``rtol = 1e-13``, near its rounding floor, with dense output: two right-hand sides that agree
    to 1e-12, a model package's and the shipped model's, then give trajectories that agree to
    about as much) and ``M = Phi(T)`` the monodromy; any time, on the grid or between, costs a
    matrix product.
``"nonlinear"``
    CasADi's CVODES (SUNDIALS, variable-order BDF) on the generated CasADi right-hand side with
    the feedback substituted symbolically, in states scaled to the gap (displacements by ``h``,
    velocities by ``h w_n``) so that one absolute tolerance fits all of them. The grid is one
    integrator call; a time between samples is a second, time-scaled integrator started from
    the sample before it (``x' = dt f(x, F x, t_k + s dt)`` on ``s`` in ``[0, 1]``).

Events (:func:`locate_events`): a margin of :func:`mancal.simulation.events.limit_margins`
falling through zero. Candidates come from the samples: a sign change between two samples, or a
sample that is a local minimum whose parabola through its neighbours comes within a twentieth of
its second difference of zero (a dip between samples: the parabola's error at 32 samples per
ripple period is ~1e-3 of the second difference). Each candidate is then solved on the exact
solution between its samples: Brent's root (and a bounded minimization first for a dip), so an
event time is as exact as the trajectory. The nonlinear network model is singular at contact:
CVODES stops there, and the failure counts as a crossing found by bisection.

Examples
--------
>>> import numpy as np
>>> import mancal
>>> from mancal.simulation.exact import output_grid, propagate
>>> proto = mancal.load_system("prototype")
>>> F = mancal.design(proto, "lqr").F
>>> run = propagate(proto, F, 1e-4 * np.eye(8)[:2], output_grid(proto, 0.01), model="ltp")
>>> run.x.shape, run.method
((2001, 2, 8), 'floquet')
>>> bool(np.allclose(run.state(0, 100, run.t[100]), run.x[100, 0], rtol=1e-12, atol=0))
True
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np
from scipy.linalg import expm

from mancal.errors import ArgumentError, NumericalError
from mancal.model.unbalance import SynchronousForcing
from mancal.simulation.closed_loop import Event, Limits, closed_loop_rhs, natural_frequency, require_plant
from mancal.simulation.events import event_at, limit_margins

__all__ = ["SAMPLES_PER_PERIOD", "CVODES_MAX_STEPS", "Propagation", "output_grid", "check_t_end", "state_scale",
           "lti_propagation", "propagate", "locate_events"]

#: Output samples per ripple period by default.
SAMPLES_PER_PERIOD = 32

#: CVODES steps allowed between two samples (a sample interval needs tens; the rest is a
#: singular network at contact, where CVODES should give up quickly).
CVODES_MAX_STEPS = 20_000

#: A dip between samples is examined when the parabola's minimum is below this fraction of the
#: second difference (see the module docstring).
_DIP_BUFFER = 0.05


@dataclass(frozen=True, eq=False)
class Propagation:
    """Trajectories of a batch of initial states on a grid, with their exact dense solution.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Grid (s).
    x : ndarray, shape (N, batch, n)
        States; NaN after a nonlinear trajectory failed (contact).
    method : str
        ``"expm"``, ``"floquet"`` or ``"cvodes"``.
    failed : ndarray of int, shape (batch,)
        Index of the first grid sample a trajectory did not reach (-1: reached the end).
    state : callable ``(b, k, time) -> ndarray (n,)``
        State of trajectory ``b`` at ``time`` in ``[t[k], t[-1]]``, from sample ``k``; NaN where
        the nonlinear model could not be integrated.
    """

    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    method: str
    failed: np.ndarray = field(repr=False)
    state: Callable[[int, int, float], np.ndarray] = field(repr=False)


def check_t_end(t_end) -> float:
    """``t_end`` as a positive finite float (s), or ArgumentError.

    Parameters
    ----------
    t_end : float or str
        The horizon (s).

    Returns
    -------
    float
        ``t_end`` as a float.

    Raises
    ------
    ArgumentError
        Not a number, not finite or not positive.

    Examples
    --------
    >>> check_t_end("0.5")
    0.5
    """
    try:
        t_end = float(t_end)
    except (TypeError, ValueError):
        raise ArgumentError(f"t_end must be a number of seconds, got {t_end!r}") from None
    if not (math.isfinite(t_end) and t_end > 0):
        raise ArgumentError(f"t_end must be a positive number of seconds, got {t_end!r}")
    return t_end


def output_grid(system, t_end: float) -> np.ndarray:
    """The default output times: :data:`SAMPLES_PER_PERIOD` per ripple period (at least 2001).

    Parameters
    ----------
    system : System
        The system (its ripple period, for a motor-bearing).
    t_end : float
        Seconds, positive.

    Returns
    -------
    ndarray, shape (N,)
        Equally spaced times from 0 to ``t_end`` (s).

    Examples
    --------
    >>> import mancal
    >>> output_grid(mancal.load_system("academic"), 1.0).shape
    (2001,)
    """
    t_end = check_t_end(t_end)
    period = system.plant.period
    count = max(2001, int(math.ceil(SAMPLES_PER_PERIOD * t_end / period)) + 1) if period else 2001
    return np.linspace(0.0, t_end, count)


def state_scale(system, gap: float | None = None) -> np.ndarray:
    """Natural size of each state: ``h`` for displacements, ``h w_n`` for velocities.

    ``gap`` defaults to the plant's ``h`` (1 for a system given by its matrices); ``w_n`` is
    :func:`mancal.simulation.closed_loop.natural_frequency`. The reference tolerances of
    :func:`mancal.simulation.closed_loop.default_tolerances` are ``1e-9`` of this.

    Parameters
    ----------
    system : System
        The system.
    gap : float, optional
        The displacement scale ``h`` (m).

    Returns
    -------
    ndarray, shape (n,)
        ``h`` (m) for each displacement, ``h w_n`` (m/s) for each velocity.

    Examples
    --------
    >>> import mancal
    >>> [f"{v:.3g}" for v in state_scale(mancal.load_system("prototype"))[[0, 4]]]   # m, m/s
    ['0.0004', '0.251']
    """
    if gap is None:
        gap = float(system.plant.gap) if system.is_physical else 1.0
    p = system.n // 2
    return np.concatenate([np.full(p, gap), np.full(system.n - p, gap * natural_frequency(system.A))])


# --------------------------------------------------------------------------- propagation


def lti_propagation(A_F: np.ndarray, X0: np.ndarray, t: np.ndarray) -> Propagation:
    """``x(t) = expm(A_F t) x0`` on the grid ``t`` for each row of ``X0``: the exact LTI path.

    Parameters
    ----------
    A_F : ndarray, shape (n, n)
        Closed-loop state matrix ``A + B F``.
    X0 : ndarray, shape (batch, n)
        Initial states at ``t[0]``.
    t : ndarray, shape (N,)
        Increasing times, the first that of ``X0``.

    Returns
    -------
    Propagation
        ``method = "expm"``; its ``state`` is ``expm(A_F (time - t_k)) x_k``.

    Examples
    --------
    >>> import numpy as np
    >>> run = lti_propagation(np.array([[-1.0]]), np.ones((1, 1)), np.linspace(0.0, 1.0, 3))
    >>> np.round(run.x[:, 0, 0], 6).tolist(), round(float(run.state(0, 1, 0.75)[0]), 6)
    ([1.0, 0.606531, 0.367879], 0.472367)
    """
    x = np.empty((t.size, *X0.shape))
    x[0] = X0
    # A uniform grid needs one exponential; otherwise one per distinct step.
    cache: dict[float, np.ndarray] = {}
    for k, h in enumerate(np.diff(t)):
        key = float(h)
        if key not in cache:
            cache[key] = expm(A_F * h).T
        x[k + 1] = x[k] @ cache[key]

    def state(b: int, k: int, time: float) -> np.ndarray:
        return expm(A_F * (time - t[k])) @ x[k, b]

    return Propagation(t=t, x=x, method="expm", failed=np.full(X0.shape[0], -1), state=state)


def _ltp(system, F: np.ndarray, X0: np.ndarray, t: np.ndarray, ripple: float,
         forcing: SynchronousForcing | None = None) -> Propagation:
    T = require_plant(system, "the time-periodic model").period
    if not T:
        # Not time-periodic (a DC bearing package): the LTP model is the LTI one.
        A_F = system.A + np.asarray(system.plant.B_t(0.0)) @ F
        if forcing is None:
            return lti_propagation(A_F, X0, t)
        return _strip(lti_propagation(forcing.augment(A_F), _exo_start(X0, forcing, float(t[0])), t), system.n)
    g = closed_loop_rhs(system, F, "ltp", ripple)
    if forcing is None:
        return _floquet(g, system.n, T, X0, t)
    n = system.n
    # exosystem states scaled to the static deflection they cause, so that the fundamental
    # matrix's blocks are of one size and its absolute tolerance means the same in all of them
    sw = max(float(np.max(np.abs(forcing.phasor))) / natural_frequency(system.A) ** 2, 1e-300)
    G, W = forcing.input_matrix() / sw, forcing.exosystem()

    def g_aug(s, y):
        # the exosystem w = [cos, sin] keeps the augmented loop periodic with the ripple
        y = np.asarray(y)
        return np.concatenate([g(s, y[..., :n]) + y[..., n:] @ G.T, y[..., n:] @ W.T], axis=-1)

    return _strip(_floquet(g_aug, n + 2, T, _exo_start(X0, forcing, float(t[0]), scale=sw), t), n)


def _floquet(g, n: int, T: float, X0: np.ndarray, t: np.ndarray) -> Propagation:
    """``x(jT + tau) = Phi(tau) M^j x0`` of the ``T``-periodic linear ``x' = g(t, x)`` (module docstring)."""
    from scipy.integrate import solve_ivp  # loaded on use: ~0.1 s of start-up

    def matrix_ode(s, y):
        # Columns of Phi are states: g works on rows, so transpose in and out.
        return g(s, y.reshape(n, n).T).T.ravel()

    sol = solve_ivp(matrix_ode, (0.0, T), np.eye(n).ravel(), method="DOP853", rtol=1e-13, atol=1e-16,
                    dense_output=True)
    if sol.status != 0:
        raise NumericalError(f"the fundamental matrix over one ripple period failed: {sol.message}")
    M = sol.y[:, -1].reshape(n, n)
    periods = [X0.T]  # M^j x0, (n, batch), one period at a time

    def level(time) -> tuple[np.ndarray, np.ndarray]:
        j = np.floor(np.asarray(time) / T + 1e-9).astype(int)
        while len(periods) <= int(np.max(j)):
            periods.append(M @ periods[-1])
        return j, np.clip(time - j * T, 0.0, T)

    j, tau = level(t)
    Phi = sol.sol(tau).T.reshape(t.size, n, n)
    x = np.empty((t.size, *X0.shape))
    for jj in np.unique(j):
        rows = np.nonzero(j == jj)[0]
        x[rows] = np.swapaxes(Phi[rows] @ periods[jj], 1, 2)

    def state(b: int, k: int, time: float) -> np.ndarray:
        jj, tt = level(float(time))
        return sol.sol(float(tt)).reshape(n, n) @ periods[int(jj)][:, b]

    return Propagation(t=t, x=x, method="floquet", failed=np.full(X0.shape[0], -1), state=state)


def _nonlinear(system, F: np.ndarray, X0: np.ndarray, t: np.ndarray, rtol: float, atol: float,
               forcing: SynchronousForcing | None = None) -> Propagation:
    plant = require_plant(system, "the nonlinear model")
    rhs = plant.casadi("rhs")  # (x, u, t) -> dx, the parameters bound
    D = state_scale(system)
    zs, ts, ss, q = ca.SX.sym("z", system.n), ca.SX.sym("t"), ca.SX.sym("s"), ca.SX.sym("q", 2)
    xs = ca.DM(D) * zs
    dx = rhs(xs, ca.DM(F) @ xs, ts)
    if forcing is not None:
        dx = dx + ca.DM(forcing.input_matrix()) @ ca.vertcat(ca.cos(forcing.omega * ts), ca.sin(forcing.omega * ts))
    ode = dx / ca.DM(D)
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": CVODES_MAX_STEPS, "disable_internal_warnings": True}
    grid = ca.integrator("closed_loop", "cvodes", {"x": zs, "t": ts, "ode": ode}, float(t[0]), list(t[1:]), opts)
    steps: list = []  # the interval integrator, built when a time between samples is asked for

    def advance(z: np.ndarray, t0: float, dt: float) -> np.ndarray:
        if dt == 0.0:
            return z
        if not steps:
            # From t0 over dt: s in [0, 1], so that one integrator serves every interval.
            scaled = q[1] * ca.substitute(ode, ts, q[0] + q[1] * ss)
            steps.append(ca.integrator("closed_loop_step", "cvodes", {"x": zs, "p": q, "t": ss, "ode": scaled},
                                       0.0, 1.0, opts))
        try:
            return steps[0](x0=z, p=[t0, dt])["xf"].full().ravel()
        except RuntimeError:
            return np.full(z.size, np.nan)

    x = np.full((t.size, *X0.shape), np.nan)
    x[0] = X0
    failed = np.full(X0.shape[0], -1)
    for b in range(X0.shape[0]):
        try:
            x[1:, b] = grid(x0=X0[b] / D)["xf"].full().T * D
            continue
        except RuntimeError:
            pass
        # CVODES gives up where the network is singular (contact): step to the failure.
        z = X0[b] / D
        for k in range(t.size - 1):
            z = advance(z, float(t[k]), float(t[k + 1] - t[k]))
            if not np.all(np.isfinite(z)):
                failed[b] = k + 1
                break
            x[k + 1, b] = z * D

    def state(b: int, k: int, time: float) -> np.ndarray:
        return advance(x[k, b] / D, float(t[k]), float(time - t[k])) * D

    return Propagation(t=t, x=x, method="cvodes", failed=failed, state=state)


def propagate(system, F: np.ndarray, X0: np.ndarray, t: np.ndarray, *, model: str = "lti", ripple: float = 1.0,
              rtol: float = 1e-10, atol: float | None = None, forcing: SynchronousForcing | None = None) -> Propagation:
    """Trajectories of ``u = F x`` from each row of ``X0`` on the grid ``t``, on the exact path.

    Arguments are not checked here (the simulators check them).

    Parameters
    ----------
    system : System
        The plant (:func:`mancal.load_system`); ``n`` states, ``m`` inputs.
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m for a motor-bearing).
    X0 : ndarray, shape (batch, n)
        Initial states at ``t[0]`` (m, m/s).
    t : ndarray, shape (N,)
        Increasing grid (s).
    model : {"lti", "ltp", "nonlinear"}
    ripple : float
        ``"ltp"`` only: the ripple scale of :func:`mancal.simulation.closed_loop.closed_loop_rhs`.
    rtol : float
        ``"nonlinear"`` only: CVODES's relative tolerance.
    atol : float, optional
        ``"nonlinear"`` only: CVODES's absolute tolerance on the states scaled by
        :func:`state_scale`; default ``1e-12`` (a thousandth of the reference DOP853's: BDF's
        error estimate is looser than an explicit order-8 pair's, and at ``1e-9`` CVODES is
        ~1e-6 of the response off a tight solution, at ``1e-12`` ~1e-9, for the same cost),
        tightened to ``1e-9`` of the largest scaled initial state when that is smaller.
    forcing : SynchronousForcing, optional
        A synchronous forcing ``d(t) = G [cos Omega t, sin Omega t]`` added to ``x'`` (an
        unbalance). The LTI and LTP paths append its two-state exosystem to the state, so they
        stay exact (the augmented loop is still periodic with the ripple); CVODES integrates
        ``d(t)`` with the rest.

    Returns
    -------
    Propagation
        The grid (s), the states (shape (N, batch, n)), the method (``"expm"``, ``"floquet"``
        or ``"cvodes"``), the first sample each trajectory did not reach and the dense solution.

    Raises
    ------
    NumericalError
        The one-period fundamental matrix could not be integrated.

    Examples
    --------
    >>> import numpy as np
    >>> import mancal
    >>> acad = mancal.load_system("academic")
    >>> run = propagate(acad, mancal.design(acad, "lqr").F, np.eye(4)[:1], np.linspace(0, 1, 5))
    >>> run.x.shape, run.method, run.failed.tolist()
    ((5, 1, 4), 'expm', [-1])
    """
    if model == "lti":
        if forcing is None:
            return lti_propagation(system.A + system.B @ F, X0, t)
        A_aug = forcing.augment(system.A + system.B @ F)
        return _strip(lti_propagation(A_aug, _exo_start(X0, forcing, float(t[0])), t), system.n)
    if model == "ltp":
        return _ltp(system, F, X0, t, ripple, forcing)
    if atol is None:
        size = float(np.max(np.abs(X0) / state_scale(system)))
        if forcing is not None:
            # a start at rest is driven by the forcing: size the tolerance by its static deflection
            size = max(size, float(np.max(np.abs(forcing.phasor)) / natural_frequency(system.A) ** 2
                                   / np.max(state_scale(system)[: system.n // 2])))
        atol = max(min(1e-12, 1e-9 * size), 1e-20)
    return _nonlinear(system, F, X0, t, rtol, atol, forcing)


def _exo_start(X0: np.ndarray, forcing: SynchronousForcing, t0: float, scale: float = 1.0) -> np.ndarray:
    """``[x0, scale w(t0)]`` per row of ``X0`` (batch, n + 2): the forcing's phase at the grid's start."""
    return np.hstack([X0, np.tile(scale * forcing.exo_state(t0), (X0.shape[0], 1))])


def _strip(run: Propagation, n: int) -> Propagation:
    """The propagation of the augmented state, seen on the plant's ``n`` states."""
    inner = run.state
    return Propagation(t=run.t, x=run.x[..., :n], method=run.method, failed=run.failed,
                       state=lambda b, k, time: inner(b, k, time)[:n])


# --------------------------------------------------------------------------- events


def _candidates(g: np.ndarray, t: np.ndarray) -> list[tuple[int, int, bool]]:
    """``(column, sample, is_dip)``: a sign change after ``sample``, or a dip around ``sample + 1``."""
    out = []
    down = (g[:-1] > 0) & (g[1:] <= 0)
    for k, j in zip(*np.nonzero(down)):
        out.append((int(j), int(k), False))
    if g.shape[0] >= 3:
        a, m, c = g[:-2], g[1:-1], g[2:]
        h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
        # Parabola through the three samples: its curvature and its minimum.
        d1, d2 = (m - a) / h1, (c - m) / h2
        curv = (d2 - d1) / (h1 + h2)
        slope_mid = (d1 * h2 + d2 * h1) / (h1 + h2)
        with np.errstate(divide="ignore", invalid="ignore"):
            low = m - slope_mid ** 2 / (4 * curv)
        second = (a - m) + (c - m)
        dip = (m < a) & (m <= c) & (a > 0) & (m > 0) & (c > 0) & (low < _DIP_BUFFER * second)
        for k, j in zip(*np.nonzero(dip)):
            out.append((int(j), int(k), True))
    return out


def _first_crossing(f: Callable[[float], float], lo: float, hi: float, f_hi: float) -> float:
    """Time where ``f`` first falls to 0 in ``(lo, hi]`` with ``f(lo) > 0``; ``f = -inf`` past a failure."""
    from scipy.optimize import brentq  # loaded on use: ~0.1 s of start-up

    tol = 1e-12 * (hi - lo)
    f_hi = f(hi) if math.isfinite(f_hi) else f_hi  # on the dense solution, which may differ from the sample
    if f_hi > 0:
        return math.nan  # the sample's violation is not on the dense solution (rounding at a touch)
    while not math.isfinite(f_hi) and hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if fm > 0:
            lo = mid
        else:
            hi, f_hi = mid, fm
    if not math.isfinite(f_hi):
        return lo  # the model fails at the limit itself: the last time it still holds
    if f_hi == 0.0:
        return hi
    return float(brentq(f, lo, hi, xtol=max(tol, 1e-300), rtol=4 * np.finfo(float).eps))


def locate_events(run: Propagation, b: int, limits: Limits, F: np.ndarray,
                  stops: frozenset) -> tuple[list[Event], int | None, np.ndarray | None]:
    """Events of trajectory ``b`` of ``run``, up to and including the first terminal one.

    Parameters
    ----------
    run : Propagation
        The trajectories and their dense solution (:func:`propagate`).
    b : int
        Trajectory index.
    limits : Limits
        The gap, bias current and contact criterion watched.
    F : ndarray, shape (m, n)
        State-feedback gain of ``u = F x`` (A/m, A s/m).
    stops : frozenset of str
        Terminal event kinds (:func:`mancal.simulation.events.terminal_kinds`).

    Returns
    -------
    events : list of Event
        In time order; a margin falling through zero (one that starts violated has no event here).
    sample : int or None
        With a terminal event: the last grid sample before it, else None.
    state : ndarray, shape (n,), or None
        With a terminal event: the state at it.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.model.systems import System
    >>> from mancal.simulation.closed_loop import Limits
    >>> A = np.block([[np.zeros((4, 4)), np.eye(4)], [2500 * np.eye(4), np.zeros((4, 4))]])
    >>> toy = System(name="toy", A=A, B=np.zeros((8, 4)), Q=np.eye(8), R=np.eye(4), parameters=None)
    >>> run = propagate(toy, np.zeros((4, 8)), 1e-4 * np.eye(8)[:1], np.linspace(0, 0.1, 11))
    >>> events, k, x = locate_events(run, 0, Limits(4e-4, 1.0, np.eye(4)), np.zeros((4, 8)), frozenset({"contact"}))
    >>> events[0].kind, bool(abs(events[0].time * 50 - np.arccosh(4.0)) < 1e-9), k
    ('contact', True, 4)
    """
    from scipy.optimize import minimize_scalar  # loaded on use: ~0.1 s of start-up

    t = run.t
    x = run.x[:, b]
    valid = t.size if run.failed[b] < 0 else int(run.failed[b])
    g, labels = limit_margins(limits, x[:valid], F)
    found: list[tuple[float, int, int]] = []  # (time, column, start sample)

    def margin(j: int, k: int) -> Callable[[float], float]:
        def f(time: float) -> float:
            xs = run.state(b, k, time)
            return float(limit_margins(limits, xs, F)[0][j]) if np.all(np.isfinite(xs)) else -math.inf
        return f

    for j, k, dip in _candidates(g, t[:valid]):
        if not dip:
            found.append((_first_crossing(margin(j, k), t[k], t[k + 1], g[k + 1, j]), j, k))
            continue
        f = margin(j, k)
        lo, hi = float(t[k]), float(t[k + 2])
        best = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * (hi - lo)})
        if best.fun <= 0:
            found.append((_first_crossing(f, lo, float(best.x), float(best.fun)), j, k))
    if valid < t.size:
        # The nonlinear model failed in the interval after the last sample reached: at contact
        # (the network is singular there) the failure is the event, found by bisection.
        k = valid - 1
        contact = [j for j, (kind, _) in enumerate(labels) if kind == "contact"]

        def nearest(time: float) -> float:
            xs = run.state(b, k, time)
            return float(np.min(limit_margins(limits, xs, F)[0][contact])) if np.all(np.isfinite(xs)) else -math.inf

        if contact and np.all(g[k, contact] > 0):
            time = _first_crossing(nearest, float(t[k]), float(t[valid]), -math.inf)
            gs = limit_margins(limits, run.state(b, k, time), F)[0]
            j = min(contact, key=lambda c: gs[c])
            if gs[j] <= 1e-6 * limits.gap:
                found.append((time, j, k))
    found = sorted(e for e in found if math.isfinite(e[0]))
    events, stop_k, stop_x = [], None, None
    for time, j, k in found:
        kind, ch = labels[j]
        xe = run.state(b, k, time)
        events.append(event_at(limits, F, kind, ch, time, xe))
        if kind in stops:
            stop_k = int(np.searchsorted(t, time, side="left")) - 1
            stop_x = xe
            break
    return events, stop_k, stop_x
