"""Closed-loop simulation of ``u = F x`` batched over initial states.

The trajectories are those of :mod:`mancal.simulation.exact` (the same propagation as
:func:`mancal.simulate`): ``expm`` for the averaged model, the Floquet transition for the
time-periodic one, CVODES for the nonlinear one, every initial state of the batch on the same
grid. What this adds is a summary per initial state *on the grid*: the largest ``|u_k|``, and the
first grid time at which a limit is exceeded (:func:`mancal.simulate` locates each crossing on
the exact solution between samples; the grid defaults to 32 samples per ripple period, so a grid
time is within ``T/32``, ``0.13 ms`` for the prototype, of it). The nonlinear network model is
singular at contact: a trajectory that reaches the gap is reported as such and its samples after
the failure are NaN.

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

from mancal.errors import ArgumentError
from mancal.model.unbalance import resolve_forcing
from mancal.simulation.closed_loop import (check_gain, check_model, contact_margin, current_margin, physical_limits,
                                           require_plant)
from mancal.simulation.exact import SAMPLES_PER_PERIOD, check_t_end, output_grid, propagate

__all__ = ["BatchResult", "simulate_batch", "output_grid", "SAMPLES_PER_PERIOD"]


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


def simulate_batch(system, F, X0, t_end: float, *, model: str = "lti", t_eval=None, ripple: float = 1.0,
                   rtol: float = 1e-10, unbalance=None, speed: float | None = None) -> BatchResult:
    """Simulate ``u = F x`` from many initial states at once, fast (see the module docstring).

    Parameters
    ----------
    system : System
        The plant (:func:`mancal.load_system`); ``n`` states, ``m`` inputs. Limits (bias
        current, contact) are watched for a physical system only.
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
        ``"ltp"`` only: the ripple scale of :func:`mancal.simulation.closed_loop.closed_loop_rhs`.
    rtol : float
        ``"nonlinear"`` only: CVODES's relative tolerance.
    unbalance : Unbalance or SynchronousForcing, optional
        A rotor unbalance at ``speed`` added to the plant of every trajectory, as
        :func:`mancal.simulate` takes it.
    speed : float, optional
        The unbalance's spin speed (rad/s); default the rotor's own.

    Returns
    -------
    BatchResult
        Times ``t`` (s, shape (N,)), states ``x`` (shape (N, batch, n); NaN after a nonlinear
        trajectory failed) and commands ``u`` (A, shape (N, batch, m)), the largest ``|u_k|``
        per trajectory (A, shape (batch, m)), and per trajectory the first time (s) the bias
        current was reached or a bearing touched (NaN: never).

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
    check_model(model)
    F = check_gain(system, F)
    X0 = _initial_states(system, X0)
    t_end = check_t_end(t_end)
    t = _grid(system, t_end, t_eval)
    if not math.isfinite(ripple):
        raise ArgumentError(f"ripple must be finite, got {ripple!r}")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1e-2):
        raise ArgumentError(f"rtol must be in (0, 0.01), got {rtol!r}")
    if model != "lti":
        require_plant(system, f"model {model!r}")
    forcing = resolve_forcing(system, unbalance, speed)
    run = propagate(system, F, X0, t, model=model, ripple=ripple, rtol=rtol, forcing=forcing)
    x, method = run.x, run.method
    u = x @ F.T
    current_at = np.full(X0.shape[0], np.nan)
    contact_at = np.full(X0.shape[0], np.nan)
    if system.is_physical:
        limits = physical_limits(system)
        over = np.any(current_margin(limits, u) <= 0, axis=-1)   # u_op + u at a loaded operating point
        hit = np.any(contact_margin(limits, np.nan_to_num(x, nan=np.inf)) <= 0, axis=-1)
        for b in range(X0.shape[0]):
            if over[:, b].any():
                current_at[b] = t[np.argmax(over[:, b])]
            if hit[:, b].any():
                contact_at[b] = t[np.argmax(hit[:, b])]
    max_u = np.nanmax(np.abs(u), axis=0)
    return BatchResult(t=t, x=x, u=u, model=model, method=method, max_abs_input=max_u,
                       current_exceeded_at=current_at, contact_at=contact_at)

