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

One simulator: :func:`simulate_realistic` is the batched
:func:`mancal.simulation.fast_realistic.simulate_realistic_batch` for one initial state
(the same code, the same numbers): between two sample instants the command is constant, so
the continuous part (plant, amplifiers, sensors) is advanced by the exact zero-order-hold
pair on the LTI model, by fourth-order Magnus products on the LTP model and by the compiled
eighth-order sample function on the nonlinear model. The LTI result is exactly the sampled
closed loop of :mod:`mancal.loop.sampled` at the sample instants. A rotor unbalance
(``unbalance=``, ``speed=``) forces the plant on every model as in the reference. Events (a coil current
above ``I_0``, a bearing contact) are located between the output points by root finding
(:mod:`mancal.simulation.realistic_events`). A continuous controller (no digital part) is
integrated with the plant by :func:`mancal.simulation.realistic_reference.simulate_realistic_reference`,
which also holds the plain ``DOP853`` integration the fast paths are tested against; so is a
voltage amplifier's bus limit on the LTI and LTP models (:mod:`mancal.simulation.fast_realistic`
holds it on the nonlinear model only).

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

from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.loop.controller import Controller
from mancal.model.unbalance import SynchronousForcing, resolve_forcing
from mancal.simulation.fast_realistic import FastRealisticLoop
from mancal.simulation.mechanics import MODELS
from mancal.simulation.realistic_reference import simulate_realistic_reference
from mancal.simulation.realistic_result import RealisticEvent, RealisticResult

__all__ = ["RealisticEvent", "RealisticResult", "simulate_realistic", "MODELS"]


def simulate_realistic(system: Any, controller: Any, x0: Any, t_end: float, *, model: str = "lti",
                       controller_init: str | None = None, sensors_settled: bool = True, noise: bool = False,
                       seed: int | None = 0, substeps: int = 4, output_step: float | None = None,
                       positions: Any = None, stop_at_contact: bool = True,
                       loop: FastRealisticLoop | None = None, unbalance: Any = None,
                       speed: float | None = None) -> RealisticResult:
    """Simulate the realistic loop of ``controller`` (its own ``loop`` spec) on ``system``.

    Parameters
    ----------
    system : mancal.System or a name/path :func:`mancal.load_system` takes
        The plant; its ``n`` mechanical states and ``m`` inputs must fit the controller.
    controller : mancal.loop.controller.Controller
        The controller and its loop spec (sensors, amplifiers, sampling and delay); a sampled
        controller is simulated sample by sample, a continuous one by the reference path.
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
    stop_at_contact : bool
        End at the sample in which a bearing's radial displacement reaches the gap.
    loop : FastRealisticLoop, optional
        A prepared loop of this system, controller, model and substeps (reused across calls:
        the LTP transitions and the compiled nonlinear sample function are built once); it
        carries its own unbalance, which ``unbalance``/``speed`` must then equal.
    unbalance : Unbalance or SynchronousForcing, optional
        A rotor unbalance at ``speed`` (default the rotor's own), its force added to the plant
        on every model (:func:`mancal.model.unbalance.resolve_forcing`): exactly in the LTI and
        LTP transitions (its exosystem appended), as a function of time in the compiled
        nonlinear step (:mod:`mancal.simulation.fast_realistic`).
    speed : float, optional
        The unbalance's spin speed (rad/s).

    Returns
    -------
    RealisticResult
        Times (s, shape (K,)), mechanical states (shape (K, n)), applied commands and coil
        currents (A, shape (K, m)), sensor outputs, the samples the controller read and
        computed, the limit events (contact, current), and the largest bearing displacement
        (m) of a motor-bearing.

    Raises
    ------
    ArgumentError
        An unknown model; a model the system lacks; ``x0`` of the wrong size; a controller
        whose sizes do not fit the plant; noise with a continuous controller; a bad unbalance
        or speed, or a prepared ``loop`` of another unbalance.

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
    if not isinstance(controller, Controller):
        raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got {type(controller).__name__}")
    amp = controller.loop.amplifier
    bus_on_linear = model != "nonlinear" and getattr(amp, "bus_voltage", None) is not None
    if controller.loop.digital is None or bus_on_linear:
        # a continuous controller, or a bus clip the exact LTI/LTP transitions cannot hold: DOP853
        return simulate_realistic_reference(system, controller, x0, t_end, model=model,
                                            controller_init=controller_init, sensors_settled=sensors_settled,
                                            noise=noise, seed=seed, substeps=substeps, output_step=output_step,
                                            positions=positions, stop_at_contact=stop_at_contact,
                                            unbalance=unbalance, speed=speed)
    if loop is None:
        loop = FastRealisticLoop(system, controller, model=model, substeps=substeps, positions=positions,
                                 unbalance=unbalance, speed=speed)
    elif loop.controller is not controller or loop.model != model or loop.substeps != substeps:
        raise ArgumentError("loop: a prepared FastRealisticLoop of another controller, model or substeps")
    elif not _same_forcing(loop.forcing, resolve_forcing(loop.system, unbalance, speed)):
        raise ArgumentError("loop: a prepared FastRealisticLoop of another unbalance (give the loop's own, "
                            "or none to the loop and here)")
    x0 = _one_state(x0, loop.n)
    res = loop.simulate(x0, t_end, controller_init=controller_init, sensors_settled=sensors_settled, noise=noise,
                        seed=seed, stop_at_contact=stop_at_contact)
    return res.trajectory(0)


def _same_forcing(a: SynchronousForcing | None, b: SynchronousForcing | None) -> bool:
    """Whether two synchronous forcings (or their absence) are the same."""
    if a is None or b is None:
        return a is b
    return a.omega == b.omega and bool(np.array_equal(a.phasor, b.phasor))


def _one_state(x0: Any, n: int) -> Any:
    """``x0`` as the batch of one the fast path takes, refused with the reference's message."""
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise ArgumentError(f"x0 must be {n} finite numbers, got shape {x.shape}")
    return x
