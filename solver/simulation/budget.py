"""The work of one simulation, estimated from its arguments before it runs.

:func:`simulation_work` counts the output samples and bounds the integration steps of
:func:`mancal.simulation.simulate.simulate`; :func:`check_simulation_budget` refuses a run above
the budgets :data:`mancal.guards.SIMULATION_MAX_SAMPLES` and
:data:`mancal.guards.SIMULATION_MAX_STEPS`. The estimate needs the model's ripple period, so it
lives here, with the simulation, rather than with the budgets.
"""
from __future__ import annotations

import math

import numpy as np

from mancal.guards import SIMULATION_MAX_SAMPLES, SIMULATION_MAX_STEPS, refuse

__all__ = ["EXPLICIT_STABILITY_BOUND", "simulation_work", "check_simulation_budget"]

#: ``h rho(A)`` beyond which no explicit Runge-Kutta method of SciPy stays stable (DOP853's
#: real stability interval is about 6; RK45's 3.3): a lower bound on the steps a decayed
#: trajectory still needs. Taken generously, so the estimate never exceeds the true count.
EXPLICIT_STABILITY_BOUND: float = 7.0
_EXPLICIT = ("RK23", "RK45", "DOP853")


def simulation_work(system, t_end: float, *, F=None, t_eval=None, max_step: float | None = None,
                    method: str = "DOP853") -> tuple[int, float]:
    """Output samples and a lower bound on the integration steps of :func:`mancal.simulation.simulate.simulate`.

    Parameters
    ----------
    system : System
        The plant (:func:`mancal.load_system`); ``n`` states, ``m`` inputs.
    t_end : float
        Final time (s), positive.
    F : array_like, shape (m, n), optional
        The gain; with it, an explicit method's stability limit ``h rho(A + B F) <=``
        :data:`EXPLICIT_STABILITY_BOUND` bounds the step as well.
    t_eval, max_step, method
        As :func:`~mancal.simulation.simulate.simulate` takes them.

    Returns
    -------
    samples : int
        Output samples the run would store.
    steps : float
        At least this many steps (``inf`` never: 0 when nothing bounds the step).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> acad = mancal.load_system("academic")
    >>> samples, steps = simulation_work(acad, 1e9, F=-np.hstack([4 * np.eye(2), 4.5 * np.eye(2)]))
    >>> samples, f"{steps:.2g}"
    (2001, '3.7e+08')
    """
    physical = getattr(system, "is_physical", False)
    period = None
    if physical:
        period = system.plant.period          # None: a model package without ripple
    if t_eval is not None:
        samples = int(np.size(t_eval))
    elif period:
        samples = max(2001, int(min(math.ceil(32 * t_end / period) + 1, 1e18)))
    else:
        samples = 2001
    step = max_step if max_step is not None else (period / 16 if period else math.inf)
    steps = t_end / step if step and math.isfinite(step) else 0.0
    if F is not None and method in _EXPLICIT:
        rho = float(np.max(np.abs(np.linalg.eigvals(system.A + system.B @ np.asarray(F, dtype=float)))))
        steps = max(steps, t_end * rho / EXPLICIT_STABILITY_BOUND)
    return samples, steps


def check_simulation_budget(system, t_end, *, F=None, t_eval=None, max_step=None, method: str = "DOP853",
                            flag: str = "t_end") -> None:
    """Refuse a simulation above the budgets of :mod:`mancal.guards` (output samples, integration steps).

    Arguments the simulation would refuse anyway (non-positive ``t_end``, a gain of the wrong
    shape) pass here silently, so that its own message names them.

    Parameters
    ----------
    system, t_end, F, t_eval, max_step, method
        As :func:`simulation_work` takes them.
    flag : str
        How the message names ``t_end`` (``"--t-end"`` on the command line).

    Raises
    ------
    ResourceError

    Examples
    --------
    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> check_simulation_budget(proto, 0.02)      # the default horizon: 2001 samples
    >>> try:
    ...     check_simulation_budget(proto, 1e9, flag="--t-end")
    ... except mancal.ResourceError as exc:
    ...     print(str(exc).split(";")[0])
    --t-end 1e+09 s would need 7.68e+12 output samples (32 per ripple period)
    """
    try:
        t_end = float(t_end)
        if not (math.isfinite(t_end) and t_end > 0):
            return
        samples, steps = simulation_work(system, t_end, F=F, t_eval=t_eval, max_step=max_step, method=method)
    except (TypeError, ValueError, AttributeError, np.linalg.LinAlgError):
        return  # malformed arguments: the simulation's own checks name them
    # Both counts grow in proportion to t_end: the largest horizon that fits is the smaller ratio.
    step_fit = t_end * SIMULATION_MAX_STEPS / steps if steps > 0 else math.inf
    if t_eval is None and samples > SIMULATION_MAX_SAMPLES:
        fit = min(t_end * SIMULATION_MAX_SAMPLES / samples, step_fit)
        refuse(f"{flag} {t_end:g} s would need {samples:.3g} output samples (32 per ripple period); the "
               f"budget is {SIMULATION_MAX_SAMPLES:.0e}: at most {flag} {fit:.3g} s")
    if t_eval is not None and samples > SIMULATION_MAX_SAMPLES:
        refuse(f"t_eval has {samples:.3g} samples; the budget is {SIMULATION_MAX_SAMPLES:.0e}")
    if steps > SIMULATION_MAX_STEPS:
        fit = step_fit
        refuse(f"{flag} {t_end:g} s would need at least {steps:.3g} integration steps; the budget is "
               f"{SIMULATION_MAX_STEPS:.0e}: at most {flag} {fit:.3g} s")
