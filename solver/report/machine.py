"""Report section "From the thesis to the machine": the designs on the loop a bearing runs.

The thesis designs static state feedback on an ideal loop (every state measured, instantaneous
amplifier, continuous controller). This section puts its designs on the realistic loop of
SPEC section 9.2 (default :class:`mancal.loop.elements.LoopSpec`: sampled controller
``T_s = 100 us`` with a one-sample computation delay, amplifiers of 1.5 kHz, sensors of
10 kHz) and sets the output-feedback designs of the shipped controller specs
(``mancal/loop/data/specs/*.toml``) beside them, each against the constrained optimal bound
of SPEC section 9.4.

* **The thesis's designs from the sensors.** A state feedback ``u = F x = F_p p + F_v p'``
  (``p`` the sensor-plane positions) is realized from the position sensors with the velocity
  part through a filtered derivative: the full-matrix filtered PD
  ``u = F_p y + F_v s/(tau s + 1) y`` (:func:`sensor_pd_parametrization`, ``tau = T_s``), one
  filter state per sensor, discretized exactly under zero-order hold like the spec designs.
  PD2p (``F = [p I, d I]``) is then exactly the tied filtered PD of
  :func:`mancal.loop.augment.pd2p`.
* **Stability** on the sampled loop: the spectral radius of its closed-loop matrix.
* **Current peaks** ``max_t |i_k(t)|`` from ``x0 = 1e-4 e1`` on the LTI, time-periodic and
  nonlinear models (:func:`mancal.simulation.realistic.simulate_realistic`), with the
  controller state *settled* on the first reading and *zero* (then the filtered derivative
  sees a step at ``t = 0`` and kicks).
* **ISO 14839-3 sensitivity at the sensor point** (SPEC 9.5,
  :func:`mancal.loop.sensitivity.sensor_sensitivity_peaks`, certified by the Hamiltonian
  bisection of :func:`~mancal.loop.sensitivity.hinf_peak`), and, labelled as such, the state
  feedback's sensitivity broken at the plant input on the ideal loop
  (:func:`mancal.analysis.margins.stability_margins`).
* **Costs against the bound.** :func:`mancal.analysis.bound.optimal_bound` (LTI model) bounds
  ``int_0^inf (x'Qx + i'Ri) dt`` over the coil currents ``i`` of the mechanical plant. The
  spec designs' own criterion (the trace criterion on the augmented loop, averaged over unit
  initial states) is not that quantity, so each design's cost from the *same* ``x0`` is
  computed on the sampled LTI loop exactly (:func:`loop_costs`: Van Loan weights over each
  sample, discrete Lyapunov equation; the currents that flow weighted by ``R``, the mechanical
  states by ``Q``: the bound's functional on the bound's model) and divided by the bound.

Phases: :func:`compute_machine` (everything, into a :class:`MachineResults`),
:func:`machine_figures`, the Markdown (``_md_*``, every result sentence built from the
computed values) and :func:`machine_merit`; :func:`machine_section` strings them together.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mancal.analysis.bound import compare_controller, optimal_bound
from mancal.analysis.margins import stability_margins
from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import ControllerParametrization, filtered_pd
from mancal.loop.controller import controller_from_parametrization, controller_loop, settled_state
from mancal.loop.elements import LoopSpec
from mancal.loop.sampled import discretize_parametrization, discrete_cost
from mancal.loop.sensitivity import sensor_sensitivity_peaks, sensor_sensitivity
from mancal.loop.spec import load_spec, shipped_specs
from mancal.synthesis.spec_design import design_from_spec
from mancal.model.systems import load_system
from mancal.plot.figures import new_figure, save_png_svg
from mancal.report.beyond import prototype_designs
from mancal.report.machine_markdown import machine_markdown
from mancal.report.machine_results import (COST_SUBSTEPS, INITS, MODELS, SAME_CONTROLLER_RTOL,  # noqa: F401
                                           DesignOnLoop, MachineResults, Progress)
from mancal.simulation.fast_realistic import FastRealisticLoop
from mancal.simulation.realistic import simulate_realistic

__all__ = ["machine_section", "compute_machine", "machine_figures", "machine_merit", "MachineResults",
           "DesignOnLoop", "sensor_pd_parametrization", "state_feedback_controller", "loop_initial_state",
           "loop_costs", "MODELS", "INITS"]


#: ISO 14839-3 zone limits drawn on the sensitivity figure (linear peak magnitude).
_ZONE_LINES = ((3.0, "A/B"), (4.0, "B/C"), (5.0, "C/D"))
_THESIS_LABELS = {"pd2p": "PD2p", "lqr": "LQR", "lqrd": "LQRd"}


# ----------------------------------------------------------------------------- realization
def sensor_pd_parametrization(m: int, q: int, tau: float) -> Any:
    """The full-matrix filtered PD ``u = F_p y + F_v s/(tau s + 1) y`` as a parametrization.

    One first-order filter per sensor, ``z' = (y - z)/tau`` (fixed, in ``K0``), and
    ``u = F_p y + F_v (y - z)/tau``; the parameters are the entries of ``F_p`` then of ``F_v``
    (row-major, named ``fp<i><j>``, ``fv<i><j>``), so ``theta = [F_p.ravel(), F_v.ravel()]``.

    Parameters
    ----------
    m, q : int
        Controller outputs (plant inputs) and inputs (position sensors).
    tau : float
        Derivative filter time constant (s).

    Returns
    -------
    mancal.loop.augment.ControllerParametrization
        ``form = "custom"``, ``nk = q``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.report.machine import sensor_pd_parametrization
    >>> par = sensor_pd_parametrization(4, 4, 1e-4)
    >>> par.size, par.nk
    (32, 4)
    >>> theta = np.r_[(-11155.7 * np.eye(4)).ravel(), (-21.733 * np.eye(4)).ravel()]
    >>> bool(np.allclose(par.K(theta), pd2p(4, 4, tau=1e-4).K([-11155.7, -21.733])))
    True
    """
    K0 = filtered_pd(q, q, tau).K0       # the q filter rows; its m = q output rows are all zero
    K0 = np.vstack([np.zeros((m, q + q)), K0[q:]])
    t = float(tau)
    E, names = [], []
    for kind in ("fp", "fv"):
        for i in range(m):
            for j in range(q):
                Ej = np.zeros_like(K0)
                if kind == "fp":
                    Ej[i, j] = 1.0
                else:                     # F_v (y_j - z_j)/tau: the filtered derivative of y_j
                    Ej[i, j] = 1.0 / t
                    Ej[i, q + j] = -1.0 / t
                E.append(Ej)
                names.append(f"{kind}{i + 1}{j + 1}")
    return ControllerParametrization(K0=K0, E=np.array(E), names=tuple(names), m=m, q=q, nk=q, form="custom")


def state_feedback_controller(system: Any, F: Any, loop: Any = None, tau: float | None = None) -> Any:
    """A state feedback ``u = [F_p, F_v] x`` realized from the position sensors (filtered derivative).

    Parameters
    ----------
    system : System
        A second-order model (positions, then velocities), e.g. the prototype.
    F : array_like, shape (m, n)
        The gain (A/m, A s/m).
    loop : LoopSpec, optional
        Default :class:`mancal.loop.elements.LoopSpec` (SPEC 9.2 defaults).
    tau : float, optional
        Derivative filter time constant; default the sampling period (1e-4 s if continuous).

    Returns
    -------
    mancal.loop.controller.Controller
        With the discrete realization of the ZOH-discretized filters (as the spec designs).

    Raises
    ------
    ArgumentError
        ``F`` does not have ``m`` rows and ``2 q`` columns.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.controller import controller_loop
    >>> from mancal.report.machine import state_feedback_controller
    >>> s = mancal.load_system("prototype")
    >>> ctl = state_feedback_controller(s, mancal.design(s, "pd2p").F)
    >>> cl = controller_loop(s, ctl)
    >>> cl.stabilizing, round(cl.spectral_radius, 3)
    (True, 0.983)
    """
    loop = LoopSpec() if loop is None else loop
    F = np.asarray(F, dtype=float)
    m = np.asarray(system.B).shape[1]
    n = np.asarray(system.A).shape[0]
    q = n // 2
    if F.shape != (m, 2 * q):
        raise ArgumentError(f"F must have shape ({m}, {2 * q}) (positions then velocities), got {F.shape}")
    if tau is None:
        tau = loop.digital.Ts if loop.digital is not None else 1e-4
    par = sensor_pd_parametrization(m, q, tau)
    theta = np.r_[F[:, :q].ravel(), F[:, q:].ravel()]
    dpar = discretize_parametrization(par, loop.digital.Ts) if loop.digital is not None else None
    names = tuple(system.state_names)[:q]
    return controller_from_parametrization(par, theta, loop=loop, system=system.name, discrete_par=dpar,
                                           input_names=[f"sensor {nm}" for nm in names],
                                           output_names=tuple(system.input_names))


def loop_initial_state(system: Any, controller: Any, init: str = "settled") -> tuple[np.ndarray, Any]:
    """The map ``T`` from a mechanical state to the sampled loop's initial state, and the loop.

    The same initial state as :func:`mancal.simulation.realistic.simulate_realistic`: sensors
    settled on ``x0``, currents and delay line zero, controller state settled on the first
    reading (``init="settled"``) or zero.

    Parameters
    ----------
    system : System
    controller : Controller
        With a discrete realization (a sampled loop).
    init : {"settled", "zero"}

    Returns
    -------
    T : ndarray, shape (Nd + nk, n)
    cl : mancal.loop.controller.ControllerLoop

    Raises
    ------
    ArgumentError
        A continuous controller, or an unknown ``init``.

    Examples
    --------
    >>> import mancal
    >>> from mancal.report.machine import loop_initial_state, state_feedback_controller
    >>> s = mancal.load_system("prototype")
    >>> T, cl = loop_initial_state(s, state_feedback_controller(s, mancal.design(s, "pd2p").F))
    >>> T.shape, float(T[-4, 0])          # the first filter starts on the first reading
    ((24, 8), 1.0)
    """
    if init not in INITS:
        raise ArgumentError(f"init must be one of {', '.join(INITS)}, got {init!r}")
    if controller.discrete is None:
        raise ArgumentError("loop_initial_state needs a sampled controller (a discrete realization)")

    cl = controller_loop(system, controller)
    plant, da = cl.plant, cl.loop
    nbar = da.Abar.shape[0]
    T = np.zeros((nbar, plant.n))
    E = plant.embedding()                 # sensors settled, currents zero
    T[: plant.N] = E
    if init == "settled" and controller.nk:
        Y0 = plant.C @ E                      # (q, n): the first reading per unit state
        d = controller.discrete
        T[nbar - controller.nk:] = settled_state(d.A, d.B, Y0)
    return T, cl


def loop_costs(system: Any, controller: Any, x0: Any, init: str = "settled") -> dict[str, float]:
    """Exact LQ costs of the sampled LTI loop: the trace criterion and the cost from ``x0``.

    ``x0`` cost: ``xbar0' P xbar0``, ``xbar0 = T x0`` (:func:`loop_initial_state`), ``P`` the
    sampled loop's cost matrix (:func:`mancal.loop.sampled.discrete_cost`), i.e.
    ``int_0^inf (x'Qx + i'Ri) dt`` of the hybrid loop with the coil currents ``i`` that flow
    (command weight zero), between samples included. Trace criterion: ``tr(P T T')/n``, the
    criterion of the shipped specs.

    Parameters
    ----------
    system : System
    controller : Controller
    x0 : array_like, shape (n,)
    init : {"settled", "zero"}

    Returns
    -------
    dict
        ``trace``, ``x0``, ``spectral_radius``.

    Raises
    ------
    NumericalError
        The sampled loop is not stable (it has no cost).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.report.machine import loop_costs, state_feedback_controller
    >>> s = mancal.load_system("prototype")
    >>> c = loop_costs(s, state_feedback_controller(s, mancal.design(s, "pd2p").F), 1e-4 * np.eye(8)[0])
    >>> bool(c["x0"] > 0), round(c["spectral_radius"], 3)
    (True, 0.983)
    """
    T, cl = loop_initial_state(system, controller, init)
    x = np.asarray(x0, dtype=float).reshape(-1)
    xb = T @ x
    res = discrete_cost(cl.loop, cl.K, T @ T.T / T.shape[1])
    return {"trace": res.J, "x0": float(xb @ res.P @ xb), "spectral_radius": res.rho}


def _sensitivity(cl: Any) -> Any:
    return sensor_sensitivity_peaks(cl.loop, cl.K, Ts=cl.Ts, method="hamiltonian")




def _same_controller(a: Any, b: Any) -> bool:
    ga, gb = a.gain(discrete=True), b.gain(discrete=True)
    if ga.shape != gb.shape:
        return False
    return bool(np.max(np.abs(ga - gb)) <= SAME_CONTROLLER_RTOL * max(1e-300, float(np.max(np.abs(ga)))))


def _prepared(loops: dict, system, ctl, model: str) -> Any:
    """The prepared realistic loop of ``ctl`` on ``model``, from the one kept for an earlier
    controller of the same loop (its LTP transitions reused); ``None`` where the fast path does
    not hold (a voltage amplifier's bus limit on the LTI or LTP model: the clip makes the loop
    nonlinear, and :func:`~mancal.simulation.realistic.simulate_realistic` takes the reference
    path)."""
    if model != "nonlinear" and getattr(ctl.loop.amplifier, "bus_voltage", None) is not None:
        return None
    prev = loops.get(model)
    loop = FastRealisticLoop(system, ctl, model=model) if prev is None else prev.with_controller(ctl)
    loops[model] = loop
    return loop


def _on_loop(system, name: str, kind: str, ctl, x0, bound, inits: Sequence[str], t_end: float,
             done: Sequence[DesignOnLoop], say: Progress, loops: dict | None = None, **extra) -> DesignOnLoop:

    loops = {} if loops is None else loops

    cl = controller_loop(system, ctl)
    costs, ratio = {}, {}
    if cl.stabilizing:
        for init in inits:
            costs[init] = loop_costs(system, ctl, x0, init)
            ratio[init] = bound.ratio(costs[init]["x0"])
            # the bound's own check of its limits (currents and gap on the LTI run over its horizon),
            # and its simulated cost: the exact one less the tail beyond the horizon
            cmp = compare_controller(system, bound, ctl, controller_init=init, substeps=COST_SUBSTEPS)
            costs[init]["admissible"] = bool(cmp["admissible"])
            costs[init]["simulated_x0"] = float(cmp["cost"])
    twin = next((d for d in done if _same_controller(d.controller, ctl)), None)
    runs: dict = {}
    if twin is not None:
        runs = {k: v for k, v in twin.runs.items() if k[1] in inits}
    missing = [(m, i) for i in inits for m in MODELS if (m, i) not in runs]
    if missing:
        say(f"machine: {name} on the {', '.join(sorted({m for m, _ in missing}))} models")
    for m, i in missing:
        try:
            run = simulate_realistic(system, ctl, x0, t_end, model=m, controller_init=i,
                                     loop=_prepared(loops, system, ctl, m))
        except NumericalError:          # an unstable loop may blow up: no peak to report
            if cl.stabilizing:
                raise
            continue
        if any(e.kind == "diverged" for e in run.events):
            if cl.stabilizing:
                raise NumericalError(f"{name}: the {m} simulation left the finite numbers "
                                     f"(t = {run.events[-1].time:.6g} s)")
            continue                    # an unstable loop may blow up: no peak to report
        runs[(m, i)] = run
    # the same controller as an earlier design: the same sensitivity (the certified peaks cost a bisection)
    same_loop = twin is not None and twin.sensitivity is not None and twin.controller.loop == ctl.loop
    sens = (twin.sensitivity if same_loop else _sensitivity(cl)) if cl.stabilizing else None
    return DesignOnLoop(name=name, kind=kind, controller=ctl, spectral_radius=float(cl.spectral_radius),
                        stabilizing=bool(cl.stabilizing), costs=costs, ratio=ratio, runs=runs, sensitivity=sens,
                        same_as=None if twin is None else twin.name, **extra)


def _base_key(spec) -> tuple:
    # the unconstrained design a spec starts from: everything but the constraints
    return (spec.system, spec.form, spec.tied, spec.tau, spec.initial, spec.initial_state, spec.loop,
            spec.criterion, spec.x0, repr(spec.blocks))


def _spec_order(names: Sequence[str]) -> list:
    specs = [load_spec(n) for n in names]
    # unconstrained specs first (their designs are the others' "without constraints")
    return sorted(zip(names, specs), key=lambda p: (p[1].constrained, names.index(p[0])))


def compute_machine(system: Any = "prototype", *, specs: Sequence[str] | None = None, t_end: float = 0.02,
                    bound_intervals: int = 60, thesis_gains: Mapping[str, Any] | None = None,
                    say: Progress = lambda msg: None) -> MachineResults:
    """The thesis's designs and the shipped specs' designs on the realistic loop, against the bound.

    Parameters
    ----------
    system : str or System
        A motor-bearing (default the prototype).
    specs : sequence of str, optional
        Shipped spec names (or paths); default every shipped spec for this system.
    t_end : float
        Simulated time (s) for the current peaks.
    bound_intervals : int
        Input intervals of :func:`mancal.analysis.bound.optimal_bound`.
    thesis_gains : mapping law -> F (m, n), optional
        Default :func:`mancal.report.beyond.prototype_designs`.
    say : callable(str)

    Returns
    -------
    MachineResults

    Raises
    ------
    ArgumentError
        Not a motor-bearing.
    NumericalError
        A design or the bound failed.
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    system = load_system(system)
    if not system.is_physical:
        raise ArgumentError(f"the thesis-to-machine section needs a motor-bearing, not {system.name!r}")
    loop = LoopSpec()
    x0 = 1e-4 * np.eye(system.n)[0]
    tau = loop.digital.Ts
    say(f"machine: constrained optimal bound (LTI, {bound_intervals} intervals)")
    tb = time.perf_counter()
    bound = optimal_bound(system, x0, "lti", intervals=bound_intervals)
    timings["bound"] = time.perf_counter() - tb

    say("machine: the thesis's designs from the sensors")
    tt = time.perf_counter()
    gains = dict(prototype_designs(system) if thesis_gains is None else thesis_gains)
    thesis: list[DesignOnLoop] = []
    loops: dict[str, Any] = {}          # model -> prepared realistic loop, shared by the designs
    for law in ("pd2p", "lqr", "lqrd"):
        if law not in gains:
            continue
        F = np.asarray(gains[law], dtype=float)
        ctl = state_feedback_controller(system, F, loop, tau)
        thesis.append(_on_loop(system, _THESIS_LABELS[law], "thesis", ctl, x0, bound, INITS, t_end, thesis, say,
                               loops, state_feedback=stability_margins(system, F)))
    timings["thesis"] = time.perf_counter() - tt

    if specs is None:
        specs = [nm for nm in shipped_specs() if load_spec(nm).system == system.name]
    out: list[DesignOnLoop] = []
    bases: dict[tuple, str] = {}
    for name, spec in _spec_order(list(specs)):
        say(f"machine: designing spec {name}")
        ts = time.perf_counter()
        base = bases.get(_base_key(spec))
        # the sampling cost (continuous reference) is reported with the unconstrained designs only
        sd = design_from_spec(spec if base is None else replace(spec, continuous_reference=False), system)
        res = sd.controller.results
        timings[f"design {name}"] = time.perf_counter() - ts
        if not spec.constrained:
            bases.setdefault(_base_key(spec), name)
        info = {"constraints": list(res.get("constraints") or []), "cost": res.get("cost"),
                "criterion": res.get("criterion"), "penalty": res.get("penalty"), "sampling": res.get("sampling"),
                "base": base if spec.constrained else None, "constrained": spec.constrained, "ok": sd.ok,
                "message": sd.message, "parameters": dict(sd.controller.parameters), "form": spec.form,
                "design_time_s": res.get("time_s")}
        out.append(_on_loop(system, name, "spec", sd.controller, x0, bound, (sd.controller.results.get(
            "initial_controller_state") or "settled",), t_end, thesis + out, say, loops, spec=info))
        timings[f"spec {name}"] = time.perf_counter() - ts
    I0 = float(system.parameters.I_0)
    cons = [d for d in out if d.spec and d.spec["constrained"] and d.stabilizing and d.costs]
    keep = [d for d in cons if all(d.within(I0).values()) and len(d.within(I0)) == len(MODELS)]
    if keep:
        best = min(keep, key=lambda d: d.costs[d.init]["x0"])
        rule = (f"the constrained design with the lowest cost from x0 among those whose simulated currents stay "
                f"within I_0 = {I0:g} A on all three models")
    elif cons:
        best = min(cons, key=lambda d: max(d.peak(m) or 0.0 for m in MODELS))
        rule = ("no constrained design keeps I_0 on all three models; the one with the smallest largest current "
                "peak")
    else:
        best, rule = None, "no constrained spec design"
    return MachineResults(system=system, loop=loop, x0=x0, t_end=float(t_end), tau=tau, bound=bound,
                          thesis=tuple(thesis), specs=tuple(out), best=None if best is None else best.name,
                          best_rule=rule, seconds=time.perf_counter() - t0, timings=timings)


# ----------------------------------------------------------------------------- figures
def _sensitivity_curves(system, d: DesignOnLoop, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cl = controller_loop(system, d.controller)
    S = sensor_sensitivity(cl.loop, cl.K, omega, Ts=cl.Ts)
    siso = np.abs(np.einsum("kii->ki", S))
    mimo = np.linalg.norm(S, ord=2, axis=(1, 2))
    return siso, mimo


def machine_figures(res: MachineResults, out_dir: str | Path) -> list[Path]:
    """``machine_responses`` and ``machine_sensitivity`` (``.png`` and ``.svg``).

    Responses: the first coil current against time on the three models for the thesis's PD2p
    (controller settled, and zero) and the best constrained design. Sensitivity: ``|S_ii|`` per
    channel at the sensor point and the MIMO ``sigma_max``, with the zone limits 3, 4, 5.
    """
    out_dir = Path(out_dir)
    sysm = res.system
    I0 = float(sysm.parameters.I_0)
    first = sysm.input_names[0]
    styles = {"lti": dict(color="k", lw=1.5), "ltp": dict(color="tab:blue", lw=1.0),
              "nonlinear": dict(color="tab:red", lw=1.0, ls="--")}
    panels = []
    if any(d.name == "PD2p" for d in res.thesis):
        pd = res.get("PD2p")
        panels += [(pd, "settled", "thesis PD2p, controller settled"), (pd, "zero", "thesis PD2p, controller zero")]
    if res.best is not None:
        b = res.get(res.best)
        panels.append((b, b.init, f"{b.name}, controller {b.init}"))
    files: list[Path] = []
    if panels:
        fig = new_figure((4.2 * len(panels), 3.6))
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (d, init, title) in zip(axes, panels):
            for m in MODELS:
                r = d.runs.get((m, init))
                if r is None:
                    continue
                ax.plot(1e3 * r.t, r.i[:, 0], label=f"{m}: peak {np.max(np.abs(r.i[:, 0])):.2f} A", **styles[m])
            for s in (1, -1):
                ax.axhline(s * I0, color="0.4", lw=0.8, ls=":")
            ax.text(0.98, I0, "I_0", transform=ax.get_yaxis_transform(), ha="right", va="bottom", fontsize=7)
            ax.set_xlim(0, 1e3 * res.t_end / 2)
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("t (ms)")
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=7, loc="lower right")
        axes[0].set_ylabel(f"coil current i({first}) (A)")
        fig.suptitle(f"{sysm.name}: realistic loop from x0 = 1e-4 e1 (m)", fontsize=10)
        fig.tight_layout()
        files += save_png_svg(fig, out_dir / "machine_responses.png")

    shown = [d for d in res.designs if d.stabilizing and d.sensitivity is not None and d.same_as is None]
    if shown:
        Ts = res.loop.digital.Ts
        omega = np.logspace(math.log10(2 * math.pi * 1.0), math.log10(0.999 * math.pi / Ts), 600)
        f = omega / (2 * math.pi)
        cols = min(4, len(shown))
        rows = int(math.ceil(len(shown) / cols))
        fig = new_figure((3.9 * cols, 3.1 * rows))
        axes = fig.subplots(rows, cols, squeeze=False, sharey=True).ravel()
        names = [nm for nm in sysm.state_names[: shown[0].sensitivity.peaks.__len__()]]
        for ax, d in zip(axes, shown):
            siso, mimo = _sensitivity_curves(sysm, d, omega)
            for k in range(siso.shape[1]):
                ax.semilogx(f, 20 * np.log10(siso[:, k]), lw=1.0,
                            label=f"{names[k]}: peak {d.sensitivity.peaks[k]:.2f}, zone {d.sensitivity.zones[k]}")
            ax.semilogx(f, 20 * np.log10(mimo), "k--", lw=0.9, label=f"MIMO: peak {d.sensitivity.mimo_peak:.2f}")
            for z, lab in _ZONE_LINES:
                ax.axhline(20 * math.log10(z), color="0.35", lw=0.7, ls=":")
                ax.text(f[0] * 1.1, 20 * math.log10(z) + 0.3, f"{z:g} ({lab})", fontsize=6, color="0.35")
            ax.set_ylim(-30, 20)
            ax.set_xlim(f[0], f[-1])
            ax.set_title(d.name if d.kind == "spec" else f"thesis {d.name}", fontsize=9)
            ax.set_xlabel("frequency (Hz)")
            ax.grid(True, which="both", lw=0.3)
            ax.legend(fontsize=6, loc="lower right")
        for ax in axes[len(shown):]:
            ax.set_visible(False)
        for r in range(rows):
            axes[r * cols].set_ylabel("|S| at the sensor (dB)")
        fig.suptitle(f"{sysm.name}: ISO 14839-3 sensitivity at the sensor point (sampled loop, up to Nyquist)",
                     fontsize=10)
        fig.tight_layout()
        files += save_png_svg(fig, out_dir / "machine_sensitivity.png")
    return files


def machine_merit(res: MachineResults) -> dict[str, Any]:
    """``{design: {...}}`` of the key figures, plus the bound and the timings (JSON-ready).

    Per design: ``kind``, ``spectral_radius``, ``stabilizing``, ``current_peak`` (``{init: {model:
    A}}``), ``cost_x0`` and ``ratio`` (``{init: ...}``), ``trace_cost``, ``sensor_peaks``,
    ``sensor_zones``, ``mimo_peak``; the thesis designs also ``state_feedback_peaks`` and
    ``state_feedback_zone``; the spec designs ``design_cost``, ``constraints``, ``penalty``.
    """
    b = res.bound
    merit: dict[str, Any] = {"bound": {"cost": b.cost, "unconstrained_cost": b.unconstrained_cost,
                                       "horizon_s": b.horizon_s, "intervals": b.intervals, "certified": b.certified,
                                       "claim": b.claim, "model": b.model},
                             "x0": res.x0.tolist(), "t_end": res.t_end, "tau": res.tau, "best_constrained": res.best,
                             "best_rule": res.best_rule, "seconds": res.seconds, "timings": dict(res.timings)}
    designs: dict[str, Any] = {}
    for d in res.designs:
        e: dict[str, Any] = {"kind": d.kind, "spectral_radius": d.spectral_radius, "stabilizing": d.stabilizing,
                             "initial_controller_state": d.init, "same_as": d.same_as,
                             "current_peak": {i: {m: d.peak(m, i) for m in MODELS if (m, i) in d.runs}
                                              for i in INITS if any((m, i) in d.runs for m in MODELS)},
                             "cost_x0": {i: c["x0"] for i, c in d.costs.items()},
                             "cost_x0_simulated": {i: c["simulated_x0"] for i, c in d.costs.items()},
                             "admissible": {i: c["admissible"] for i, c in d.costs.items()},
                             "trace_cost": {i: c["trace"] for i, c in d.costs.items()},
                             "ratio": dict(d.ratio)}
        if d.sensitivity is not None:
            e.update(sensor_peaks=list(d.sensitivity.peaks), sensor_zones=list(d.sensitivity.zones),
                     mimo_peak=d.sensitivity.mimo_peak)
        if d.state_feedback is not None:
            e.update(state_feedback_peaks=[lp.sensitivity_peak for lp in d.state_feedback.loops],
                     state_feedback_zone=d.state_feedback.worst_zone,
                     state_feedback_mimo_peak=d.state_feedback.mimo_sensitivity_peak)
        if d.spec is not None:
            e.update(design_cost=d.spec["cost"], criterion=d.spec["criterion"], constraints=d.spec["constraints"],
                     penalty=d.spec["penalty"], base=d.spec["base"], ok=d.spec["ok"], parameters=d.spec["parameters"])
        designs[d.name] = e
    merit["designs"] = designs
    return merit


def machine_section(out_dir, progress: Progress | None = None, *, system="prototype",
                    specs: Sequence[str] | None = None, t_end: float = 0.02, bound_intervals: int = 60,
                    thesis_gains: Mapping[str, Any] | None = None) -> tuple[str, dict]:
    """Compute, plot and describe "From the thesis to the machine" (a ``mancal reproduce`` section).

    Parameters
    ----------
    out_dir : str or Path
        Where the figures go (``machine_responses`` and ``machine_sensitivity``, PNG and SVG).
    progress : callable(str), optional
        Told what is being done.
    system : str or System
        Default the shipped prototype.
    specs : sequence of str, optional
        Spec names; default every shipped spec of the system (a shorter list runs faster).
    t_end : float
        Simulated time of the current peaks (s).
    bound_intervals : int
        Input intervals of the bound.
    thesis_gains : mapping law -> F, optional
        The thesis's gains if already designed.

    Returns
    -------
    markdown : str
        Starts with a level-2 heading (unnumbered).
    merit : dict
        :func:`machine_merit`.

    Raises
    ------
    ArgumentError
        Not a motor-bearing.

    Examples
    --------
    A run designs and simulates (tens of seconds); a matrix system is refused at once:

    >>> from mancal.report.machine import machine_section
    >>> machine_section("m", system="academic")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: the thesis-to-machine section needs a motor-bearing, not 'academic'
    """
    say = progress or (lambda msg: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = compute_machine(system, specs=specs, t_end=t_end, bound_intervals=bound_intervals,
                          thesis_gains=thesis_gains, say=say)
    say("machine: figures")
    machine_figures(res, out_dir)
    md = machine_markdown(res)
    return "\n".join(md), machine_merit(res)
