"""The design a controller spec describes, verified by simulation.

:func:`design_from_spec` runs the unconstrained design, the constrained one (when there are
constraints), the continuous reference (for a sampled loop: what sampling and delay cost), the
sensitivity at the sensor point and, with limits on the time-periodic model, the realistic-loop
simulations that check them (:mod:`mancal.synthesis.simulation_check`). It sits above the
simulation and analysis layers because of that check; the spec files themselves are parsed by
:mod:`mancal.loop.spec`.

Examples
--------
>>> from mancal.synthesis.spec_design import design_from_spec
>>> design_from_spec("proto-pd").ok
True
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, cast

import numpy as np

from mancal.errors import ParameterError
from mancal.iso import iso_zone
from mancal.loop.augment import augment_plant
from mancal.loop.command_output import CommandRow
from mancal.loop.constrained import (InitialSet, OutputLimit, PeriodicTrajectoryLimit, SensitivityLimit,
                                     TrajectoryLimit, design_constrained)
from mancal.loop.constraint_specs import CurrentLimitSpec, GapLimitSpec, OutputLimitSpec, VoltageLimitSpec
from mancal.loop.controller import controller_from_parametrization, settled_state
from mancal.loop.nonlinear_loop import NonlinearSampledLoop
from mancal.loop.periodic import periodic_augment, periodic_sampled_plant
from mancal.loop.phase_grid import periodic_phase_grid
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant
from mancal.loop.sensitivity import sensor_sensitivity_peaks
from mancal.loop.spec import ControllerSpec, load_spec, spec_parametrization, spec_start
from mancal.loop.trajectory_limits import voltage_rows
from mancal.model.plant import operating_offsets
from mancal.model.systems import load_system
from mancal.simulation.simulate import physical_limits
from mancal.synthesis.simulation_check import ltp_tables, simulation_check, tighten_ltp_rows

__all__ = ["SpecDesign", "DesignSetup", "design_from_spec"]


@dataclass(frozen=True)
class SpecDesign:
    """What :func:`design_from_spec` found.

    Attributes
    ----------
    controller : mancal.loop.controller.Controller
        With the design's results (``cost``, ``constraints``, ``sensitivity``, ...: the keys of
        :meth:`mancal.loop.controller.Controller.to_dict`).
    unconstrained, constrained : ConstrainedDesign or None
    continuous : ConstrainedDesign or None
        The unconstrained design on the continuous loop (reference for sampling + delay).
    ok : bool
        Stabilizing, converged, every constraint satisfied.
    """

    controller: Any
    unconstrained: Any
    constrained: Any
    continuous: Any
    ok: bool
    message: str = ""

    def to_dict(self) -> dict:
        """The controller JSON (:meth:`mancal.loop.controller.Controller.to_dict`).

        Examples
        --------
        >>> from mancal.synthesis.spec_design import SpecDesign
        >>> SpecDesign.to_dict.__doc__.split()[1]
        'controller'
        """
        return self.controller.to_dict()


class DesignSetup:
    """The loop, parametrization, weights and limits of a spec on a system."""

    def __init__(self, spec: ControllerSpec, system: Any, sampled: bool):

        self.spec, self.system = spec, system
        self._periodic: dict[Any, Any] = {}
        # the prepared realistic-loop simulations per model (their LTP transitions serve every controller)
        self.sim_loops: dict[str, Any] = {}
        # their peaks per model, horizon, phases and controller (a controller is simulated once)
        self.sim_peaks: dict[tuple, dict] = {}
        # the LTP rows' limit as a fraction of the spec's (tightened by a verify_model check)
        self.ltp_scale = {"current": 1.0, "gap": 1.0, "voltage": 1.0}
        plant = realistic_plant(system, spec.loop)
        self.plant = plant
        self.cpar = spec_parametrization(spec, plant.m, plant.q, system)
        self.sampled = sampled
        if sampled:
            dig = spec.loop.digital
            self.par = discretize_parametrization(self.cpar, dig.Ts)
            self.sp = sampled_plant(plant, dig)
            self.loop = discrete_augment(self.sp, self.par.nk)
            extra = self.sp.Nd - plant.N
        else:
            self.par = self.cpar
            self.loop = augment_plant(plant, self.par.nk)
            extra = 0
        nk = self.par.nk
        n = plant.n
        self.nbar = self.loop.Abar.shape[0]
        # T maps a mechanical state to the loop state: sensors settled, delay line at rest,
        # controller settled on the first reading (or zero)
        T = np.zeros((self.nbar, n))
        T[: plant.N] = plant.embedding()
        self.theta0 = spec_start(spec, self.par)
        if spec.initial_state == "settled" and nk:
            y0 = plant.C @ plant.embedding()                   # (q, n)
            if self.par.affine:
                AK, BK = self.par.K0[plant.m:, plant.q:], self.par.K0[plant.m:, :plant.q]
                T[plant.N + extra:] = settled_state(AK, BK, y0, sampled)
            else:
                T[plant.N + extra:] = self.par.settled(self.theta0, y0, sampled, spec.source)
        self.T = T
        x0 = None if spec.x0 is None else np.asarray(spec.x0, dtype=float)
        if x0 is not None and x0.size != n:
            raise ParameterError(f"{spec.source}: design.x0 must have {n} entries (one per state of "
                                 f"{system.name!r}), got {x0.size}")
        self.x0 = None if x0 is None else T @ x0
        self.W = np.outer(cast(Any, self.x0), cast(Any, self.x0)) if spec.criterion == "x0" else T @ T.T / n
        self.G = T if spec.criterion == "lambda_max" else None

    def limits(self, which: tuple[str, ...] = ("current", "gap", "voltage", "zone")) -> dict:

        spec, plant, system = self.spec, self.plant, self.system
        out: dict[str, Any] = {"outputs": [], "trajectories": [], "periodic": [], "sensitivity": None}
        names = tuple(getattr(system, "input_names", ()))
        eye = np.eye(self.nbar)

        def rows(kind: str) -> list[tuple[str, np.ndarray, float, str]]:
            if kind == "current":
                lim = cast(CurrentLimitSpec, spec.current).amperes(system, spec.source)
                r = [(f"current i({names[j] if j < len(names) else j + 1})", eye[plant.currents.start + j], lim, "A")
                     for j in range(plant.m)]
                if self.sampled:
                    # the held command: the amplifier's input between samples (convexity argument)
                    g = spec.loop.amplifier.gain
                    if self.sp.delay:
                        base = plant.N + (self.sp.delay - 1) * plant.m
                        r += [(f"held command u({names[j] if j < len(names) else j + 1})", g * eye[base + j], lim, "A")
                              for j in range(plant.m)]
                return r

            if not getattr(system, "is_physical", False):
                raise ParameterError(f"{spec.source}: constraints.gap needs a motor-bearing system (a gap)")
            lims = physical_limits(system, contact="axis")
            Tsb = lims.sensor_to_bearing @ plant.positions[: lims.sensor_to_bearing.shape[1]]
            labels = ("x_a", "x_b", "y_a", "y_b")
            zmax = cast(GapLimitSpec, spec.gap).fraction * lims.gap
            return [(f"gap at {labels[k] if k < 4 else k}", np.r_[Tsb[k], np.zeros(self.nbar - plant.n)], zmax, "m")
                    for k in range(Tsb.shape[0])]

        def initial(t: OutputLimitSpec) -> InitialSet:
            if t.set == "x0":
                return InitialSet.point(self.x0)
            w = np.asarray(t.widths, dtype=float)
            npos = plant.q
            if w.size != npos:
                raise ParameterError(f"{spec.source}: a {t.set} of initial displacements needs {npos} widths (m)")
            Tp = self.T[:, :npos]
            return InitialSet.box(Tp, w) if t.set == "box" else InitialSet.ellipsoid(Tp, w)

        for kind in ("current", "gap", "voltage"):
            t: OutputLimitSpec | None = getattr(spec, kind)
            if t is None or kind not in which:
                continue
            X = initial(t)
            if kind == "voltage":
                all_rows = voltage_rows(plant, self.loop, self.par, cast(VoltageLimitSpec, t).volts(
                    plant.coils, spec.source), self.sp.delay if self.sampled else None, names)
            else:
                all_rows = self._with_command(kind, rows(kind))
            # a loaded plant's loop runs in deviations: a coil carries u_op + du (the current
            # rows are the m currents, then the m held commands)
            u_op = operating_offsets(system.plant)[1] if kind == "current" else np.zeros(plant.m)
            offsets = [float(u_op[r % plant.m]) for r in range(len(all_rows))]
            for (name, c, lim, unit, cmd), off in zip(all_rows, offsets):
                if t.method == "ellipsoid":
                    out["outputs"].append(OutputLimit(name, c, lim, X, command=cmd, kind=kind, unit=unit, offset=off))
                elif "lti" in t.models:
                    step = None if self.sampled else t.step_s
                    h = spec.loop.digital.Ts if self.sampled else t.step_s
                    steps = max(1, int(math.ceil(t.horizon_s / h)))
                    out["trajectories"].append(TrajectoryLimit(name, c, lim, X.states, steps, step, command=cmd,
                                                               kind=kind, unit=unit, offset=off))
            for model in ("ltp", "nonlinear"):
                if t.method != "trajectory" or model not in t.models:
                    continue
                pl = (self.periodic_loop(t.ltp_horizon_s, t.phases) if model == "ltp"
                      else self.nonlinear_loop(t.nonlinear_horizon_s))
                label = "LTP" if model == "ltp" else "nonlinear"
                for (name, c, lim, unit, cmd), off in zip(all_rows, offsets):
                    out["periodic"].append(PeriodicTrajectoryLimit(f"{name} on the {label} model", c,
                                                                   lim * self.ltp_scale[kind], X.states, pl,
                                                                   command=cmd, kind=kind, unit=unit, offset=off))
        if spec.zone is not None and "zone" in which:
            Ts = spec.loop.digital.Ts if self.sampled else None
            hi = (math.pi / Ts) * 0.999 if Ts else 2 * math.pi * 2e4
            w = np.logspace(math.log10(2 * math.pi * 10.0), math.log10(hi), spec.zone.points)
            out["sensitivity"] = SensitivityLimit(spec.zone.peak, w, Ts, mimo=spec.zone.mimo)
        return out

    def periodic_loop(self, horizon_s: float, phases: int = 0):
        """The sampled loop on the time-periodic model over ``horizon_s``, from ``phases`` ripple
        start phases with the margin between them (:mod:`mancal.loop.phase_grid`), or from
        ``t0 = 0`` only (``phases = 0``). Cached: it does not depend on the controller's parameters."""

        cache = self._periodic
        key = (horizon_s, phases)
        if key not in cache:
            dig = self.spec.loop.digital
            cache[key] = (periodic_phase_grid(self.plant, self.system, dig, phases=phases, nk=self.par.nk,
                                              horizon_s=horizon_s) if phases else
                          periodic_augment(periodic_sampled_plant(self.plant, self.system, dig, horizon_s=horizon_s),
                                           self.par.nk))
        return cache[key]

    def nonlinear_loop(self, horizon_s: float):
        """The sampled loop on the nonlinear model over ``horizon_s`` (its CasADi functions are
        built once)."""

        key = ("nonlinear", horizon_s)
        if key not in self._periodic:
            Ts = self.spec.loop.digital.Ts
            steps = max(1, int(math.ceil(horizon_s / Ts - 1e-9)))
            self._periodic[key] = NonlinearSampledLoop(self.system, self.plant, self.loop, self.par,
                                                       self.spec.loop.digital, steps=steps)
        return self._periodic[key]

    def _with_command(self, kind: str, rows: list) -> list:
        """``(name, c, limit, unit, command)``: the rows, and for the current of a sampled loop
        without computation delay the held command ``g (K(theta) Cbar x_k)_j`` (a
        :class:`mancal.loop.command_output.CommandRow`: the amplifier's input between samples,
        the convexity argument of mancal.loop.constrained)."""
        out = [(name, c, lim, unit, None) for name, c, lim, unit in rows]
        if kind != "current" or not self.sampled or self.sp.delay:
            return out
        plant, g = self.plant, self.spec.loop.amplifier.gain
        names = tuple(getattr(self.system, "input_names", ()))
        lim = out[0][2]
        for j in range(plant.m):
            out.append((f"held command u({names[j] if j < len(names) else j + 1})", np.zeros(self.nbar), lim, "A",
                        CommandRow(j, float(g), self.loop.Cbar)))
        return out

    def design(self, theta0: np.ndarray, which: tuple[str, ...] | None, bounds: bool = True):

        lim = self.limits(which) if which else {"outputs": [], "trajectories": [], "periodic": [],
                                                "sensitivity": None}
        box = dict(self.spec.bounds) if bounds else {}
        if not self.par.affine:
            box.update(self.par.theta_bounds())     # a block's bounds are the domain of its parameters
        return design_constrained(self.loop, self.par, theta0, criterion=self.spec.criterion, W=self.W, G=self.G,
                                  outputs=lim["outputs"], trajectories=lim["trajectories"], periodic=lim["periodic"],
                                  sensitivity=lim["sensitivity"], bounds=box or None,
                                  requirements=self.spec.requirements if which else ())


def _final_loop_figures(setup: DesignSetup, theta: np.ndarray, pos_names: list[str],
                        Ts: float | None) -> tuple[dict, np.ndarray]:
    """The final controller's sensitivity at the sensor point (per channel and MIMO) and its
    closed-loop eigenvalues (equivalent continuous ones for a sampled loop)."""

    pk = sensor_sensitivity_peaks(setup.loop, setup.par.K(theta), Ts=Ts, points=4000)
    qnames = [f"s{k + 1}" for k in range(setup.plant.q)]
    if len(pos_names) == setup.plant.q:
        qnames = [f"sensor {nm}" for nm in pos_names]
    sens = {"channels": [{"output": qnames[i], "peak": float(v), "frequency_hz": float(f), "zone": iso_zone(v)}
                         for i, (v, f) in enumerate(zip(pk.peaks, pk.peak_hz))],
            "mimo_peak": float(pk.mimo_peak), "mimo_peak_hz": float(pk.mimo_peak_hz),
            "point": "sensor signal (ISO 14839-3), per channel with the others closed"}
    ev = np.linalg.eigvals(setup.loop.Abar + setup.loop.Bbar @ setup.par.K(theta) @ setup.loop.Cbar)
    # a sampled loop's eigenvalues as equivalent continuous ones
    return sens, (np.log(ev.astype(complex)) / Ts if Ts is not None else ev)


def _design_results(spec: ControllerSpec, free: Any, cons: Any, final: Any, cont: Any, per: dict,
                    sens: dict, ev_show: np.ndarray) -> dict:
    """The ``results`` a spec design writes into its controller file."""
    cert = dict(final.certificate)
    cert["kind"] = "KKT (IPOPT) with the reduced Hessian of the Lagrangian"
    penalty = None
    if cons is not None:
        penalty = {"unconstrained_cost": free.J, "constrained_cost": cons.J, "total": cons.J - free.J,
                   "relative": (cons.J - free.J) / free.J, "per_constraint": per or None}
    return {
        "cost": final.J, "stabilizing": final.stabilizing, "criterion": spec.criterion,
        "constraints": [c.to_dict() for c in final.constraints],
        "sensitivity": sens,
        "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in ev_show],
        "certificate": cert,
        "initial_controller_state": spec.initial_state,
        "spec": spec.source, "form": spec.form,
        "unconstrained": {"cost": free.J, "parameters": dict(zip(free.names, free.theta.tolist())),
                          "time_s": free.time_s, "certificate": free.certificate},
        "penalty": penalty,
        "sampling": None if cont is None else {
            "continuous_cost": cont.J, "sampled_cost": free.J, "ratio": free.J / cont.J,
            "continuous_parameters": dict(zip(cont.names, cont.theta.tolist())),
            "note": "the sampled cost is the continuous integral of the hybrid loop (Van Loan); the ratio is what "
                    "sampling, hold and delay cost (unconstrained designs)"},
        "x0": None if spec.x0 is None else list(spec.x0),
        "design_time_s": final.time_s,
    }


def _constrained_stage(setup: DesignSetup, free: Any, kinds: tuple[str, ...], penalties: bool,
                       say: Callable[[str], None]) -> tuple[Any, list[dict], dict[str, float]]:
    """The constrained design from the unconstrained optimum, its LTP tightening rounds and the
    per-constraint penalties: ``(constrained or None, rounds, penalties)``."""

    spec, system, sampled = setup.spec, setup.system, setup.sampled
    cons = None
    rounds: list[dict] = []
    per: dict[str, float] = {}
    if spec.constrained:
        start = free.theta
        lo_hi = spec.bounds
        if lo_hi:
            # the unconstrained optimum may lie outside the bounds: start from the clipped
            # thesis start instead when it does
            names = setup.par.names
            outside = any(nm in lo_hi and not (lo_hi[nm][0] <= start[names.index(nm)] <= lo_hi[nm][1]) for nm in names)
            if outside:
                start = setup.theta0
        say(f"{spec.source}: the constrained design ({', '.join(kinds)})")
        cons = setup.design(start, kinds)
        if ltp_tables(spec):
            def make_controller(theta: np.ndarray) -> Any:
                return controller_from_parametrization(setup.cpar, theta, loop=spec.loop, system=system.name,
                                                       discrete_par=setup.par if sampled else None)

            cons, rounds = tighten_ltp_rows(setup, cons, kinds, make_controller, say)
        if penalties and len(kinds) + bool(spec.bounds) > 1:
            for k in kinds:
                say(f"{spec.source}: the penalty of the {k} constraint")
                per[k] = setup.design(free.theta, (k,), bounds=False).J - free.J
    return cons, rounds, per


def design_from_spec(spec: ControllerSpec | str | Path, system: Any = None, *,
                     penalties: bool = True, simulate_check: bool = True,
                     say: Callable[[str], None] = lambda msg: None) -> SpecDesign:
    """Design the controller a spec describes.

    Steps: the unconstrained design from the spec's start (IPOPT, certified); the constrained
    one from the unconstrained optimum (when there are constraints), and, with more than one
    kind of constraint, each kind alone (its own cost penalty); for a sampled loop the
    continuous loop's unconstrained design (what sampling and delay cost). The sensitivity at
    the sensor point is reported for the final controller (fine grid with refinement).

    Limits on the time-periodic model (``model = "ltp"`` or ``"both"``) bound the sampled LTV
    loop's response over ``ltp_horizon_s``; with ``verify_model`` the realistic loop is then
    simulated on that model from the initial set and, while a peak exceeds the limit, the LTP
    rows' limit is scaled by ``(1 - 2e-3) / (peak / limit)`` and the design repeated from the
    last point (``verify_rounds`` at most; the rounds are in ``results["ltp_tightening"]``). Neither
    step is a proof after the horizon or on the nonlinear model; the final simulations on the
    three models (twice the horizon) are recorded as ``results["simulation_check"]``.

    Parameters
    ----------
    spec : ControllerSpec, or a spec file path / shipped name
        The controller spec: parsed, a TOML file's path, or a shipped spec's name (``mancal design --help`` lists them).
    system : optional
        Overrides the spec's ``system``.
    penalties : bool
        Compute the per-constraint penalties (one more solve per constraint kind).
    simulate_check : bool
        With limits on the time-periodic model, simulate the realistic loop (LTI, LTP,
        nonlinear) from their initial points and record the peaks in
        ``results["simulation_check"]``.
    say : callable(str)
        Told each stage (the designs, the tightening rounds, the simulations).

    Returns
    -------
    SpecDesign
        The controller with its realizations, the certificate, the constraints (value, limit,
        model and phases each), the sensitivity at the sensor point and the simulation check.

    Raises
    ------
    ParameterError
        A bad spec.
    NumericalError
        A constraint cannot be met (named), or a design failed numerically.

    Examples
    --------
    >>> from mancal.loop.spec import spec_from_dict
    >>> from mancal.synthesis.spec_design import design_from_spec
    >>> s = spec_from_dict({"controller": {"form": "pd2p"}, "loop": {"digital": False},
    ...                     "design": {"continuous_reference": False}})
    >>> res = design_from_spec(s)
    >>> res.ok, res.to_dict()["stabilizing"]
    (True, True)
    """

    t0 = time.perf_counter()
    if not isinstance(spec, ControllerSpec):
        spec = load_spec(spec)
    system = load_system(spec.system if system is None else system)
    sampled = spec.loop.digital is not None
    setup = DesignSetup(spec, system, sampled)
    say(f"{spec.source}: the unconstrained design")
    free = setup.design(setup.theta0, None, bounds=False)
    kinds = tuple(k for k in ("current", "gap", "voltage", "zone") if getattr(spec, k) is not None)
    kinds += tuple(r.kind for r in spec.requirements)        # "damping", "decay": modal rows
    cons, rounds, per = _constrained_stage(setup, free, kinds, penalties, say)
    final = cons if cons is not None else free
    cont = None
    if sampled and spec.continuous_reference:
        say(f"{spec.source}: the continuous loop's design (the cost of sampling)")
        cset = DesignSetup(replace(spec, loop=replace(spec.loop, digital=None)), system, False)
        cont = cset.design(cset.theta0, None, bounds=False)
    Ts = spec.loop.digital.Ts if sampled else None
    pos_names = list(getattr(system, "state_names", ()))[: setup.plant.q]
    sens, ev_show = _final_loop_figures(setup, final.theta, pos_names, Ts)
    results = _design_results(spec, free, cons, final, cont, per, sens, ev_show)
    if not setup.par.affine:
        # a block structure's parameters in their units (theta holds the log of positive ones)
        results["unconstrained"]["parameters"] = setup.par.values(free.theta)
        if cont is not None:
            results["sampling"]["continuous_parameters"] = setup.cpar.values(cont.theta)
    results["time_s"] = time.perf_counter() - t0
    if ltp_tables(spec):
        results["ltp_tightening"] = {"ltp_limit_scale": dict(setup.ltp_scale), "rounds": rounds,
                                     "note": "the LTP rows' limit is the spec's times this scale; each round "
                                             "simulated the verify_model from the initial set"}
    ctl = controller_from_parametrization(setup.cpar, final.theta, loop=spec.loop, system=system.name,
                                          discrete_par=setup.par if sampled else None,
                                          input_names=[f"sensor {nm}" for nm in pos_names] if pos_names else (),
                                          output_names=tuple(getattr(system, "input_names", ())),
                                          results=results)
    if simulate_check and ltp_tables(spec):
        say(f"{spec.source}: the simulation check (LTI, LTP, nonlinear)")
        ctl = ctl.with_results(simulation_check=simulation_check(setup, ctl))
    ok = final.converged and final.stabilizing and all(c.satisfied for c in final.constraints)
    msg = "" if ok else ("not converged: " + str(final.certificate.get("status")))
    return SpecDesign(controller=ctl, unconstrained=free, constrained=cons, continuous=cont, ok=ok, message=msg)
