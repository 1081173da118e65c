"""Controller specification files (TOML) and the design they describe.

A spec names the controller form, its parametrization, the loop elements, the criterion, the
constraints and the start; :func:`design_from_spec` runs the unconstrained design, the
constrained one (when there are constraints), the continuous reference (for a sampled loop:
what sampling and delay cost) and returns the controller, its results recorded under the keys of
:meth:`mancal.loop.controller.Controller.to_dict` (the controller file, docs/reference/control.rst).

File format (every table optional except ``[controller]``; unknown keys are refused, errors
name the file and the key; the ``[constraints]`` tables are parsed by
:mod:`mancal.loop.constraint_specs`)::

    system = "prototype"                  # default; --system overrides
    [controller]
    form = "filtered-pd"                  # "p", "filtered-pd", "pid", "pd2p"
    tied = "axes"                         # false (per channel), true (one set), "axes" (x, y alike)
    tau = 1e-4                            # derivative filter time constant, s (fixed)
    initial = [-11155.7, -21.733]         # start: one value per parameter, or one per kind (kp, kd)
    initial_state = "settled"             # controller state at t = 0: "settled" on y0, or "zero"
    [loop.sensor]     bandwidth_hz = 10e3, gain = 1.0, noise_rms = 0.0
    [loop.amplifier]  bandwidth_hz = 1.5e3, gain = 1.0
    [loop.digital]    Ts = 1e-4, delay_samples = 1        (loop.digital = false: continuous)
    [design]
    criterion = "trace"                   # "trace", "x0", "lambda_max"
    x0 = [1e-4, 0, 0, 0, 0, 0, 0, 0]      # initial mechanical state (x0 criterion, limits)
    continuous_reference = true           # also design on the continuous loop
    [constraints.current]                 # |i_j(t)| <= limit for every coil
    limit = 1.17                          # A; default the system's bias I_0
    set = "x0"                            # "x0", or box = [...] / ellipsoid = [...] (m, positions)
    method = "trajectory"                 # or "ellipsoid" (SPEC 9.3; any set)
    horizon_s = 0.02
    model = "lti"                         # "lti"; "ltp": the time-periodic sampled loop over
                                          # the horizon; "nonlinear": the nonlinear one; "both"
                                          # (lti + ltp) or a list (method trajectory, sampled loop)
    ltp_horizon_s = 0.03                  # horizon of the LTP rows (default horizon_s)
    nonlinear_horizon_s = 0.01            # horizon of the nonlinear rows (default ltp_horizon_s)
    verify_model = "none"                 # "ltp" / "nonlinear": simulate from the initial set and
                                          # tighten the LTP rows' limit until the peak keeps the limit
    verify_rounds = 6                     # at most this many redesigns
    phases = 16                           # LTP rows at this many ripple start phases, with the
                                          # Lipschitz margin between them (0: the phase t0 = 0 only)
    verify_phases = 64                    # start phases of the verify_model simulations
    [constraints.gap]                     # |z_B,k(t)| <= fraction * h at every bearing axis
    fraction = 0.5
    [constraints.zone]                    # every channel's sensitivity peak at the sensor point
    peak = 3.0                            # or zone = "A" / "B" / "C"
    points = 150
    [constraints.bounds]
    kd = [-100.0, 0.0]                    # per parameter name: [lo, hi]

Examples
--------
>>> from mancal.loop.spec import load_spec, shipped_specs
>>> "proto-pd" in shipped_specs()
True
>>> load_spec("proto-pd").form
'filtered-pd'
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, cast, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.loop.augment import ControllerParametrization, augment_plant, decentralized_p, filtered_pd, pid
from mancal.loop.constraint_specs import (CurrentLimitSpec, GapLimitSpec, OutputLimitSpec, ZoneSpec,
                                          parse_constraints)
from mancal.loop.elements import LoopSpec, loop_spec_from_dict
from mancal.loop.simulation_check import ltp_tables, simulation_check, tighten_ltp_rows
from mancal.model.tomlfile import boolean, check_keys, choice, numbers, positive, read_toml, resolve_file, table

__all__ = ["ControllerSpec", "load_spec", "spec_from_dict", "shipped_specs", "design_from_spec", "SpecDesign",
           "tie_channels"]

DATA_DIR = Path(__file__).parent / "data" / "specs"
FORMS = ("p", "filtered-pd", "pid", "pd2p")
CRITERIA = ("trace", "x0", "lambda_max")


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller spec (see the module docstring for the file format).

    Examples
    --------
    >>> from mancal.loop.spec import spec_from_dict
    >>> spec_from_dict({"controller": {"form": "pd2p"}}).tied
    True
    """

    source: str
    system: str
    form: str
    tied: bool | str
    tau: float
    initial: tuple[float, ...] | None
    initial_state: str
    loop: LoopSpec
    criterion: str
    x0: tuple[float, ...] | None
    continuous_reference: bool
    current: CurrentLimitSpec | None = field(default=None, repr=False)
    gap: GapLimitSpec | None = field(default=None, repr=False)
    zone: ZoneSpec | None = field(default=None, repr=False)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict, repr=False)

    @property
    def constrained(self) -> bool:
        """Whether the spec has any constraint."""
        return bool(self.current or self.gap or self.zone or self.bounds)


def shipped_specs() -> tuple[str, ...]:
    """Names of the shipped specs.

    Examples
    --------
    >>> from mancal.loop.spec import shipped_specs
    >>> "proto-pd2p-current" in shipped_specs()
    True
    """
    return tuple(sorted(p.stem for p in DATA_DIR.glob("*.toml")))


def _shipped(name: str) -> Path:
    path = DATA_DIR / f"{name}.toml"
    if not path.is_file():
        raise ParameterError(f"no shipped controller spec {name!r}; shipped: {', '.join(shipped_specs())}")
    return path


def load_spec(spec: str | Path) -> ControllerSpec:
    """Read a controller spec by path or shipped name.

    Raises
    ------
    ParameterError
        Unreadable file, unknown key, bad value (the message names the file and key).

    Examples
    --------
    >>> from mancal.loop.spec import load_spec
    >>> s = load_spec("proto-pd-current")
    >>> s.current.set, s.loop.digital.Ts
    ('x0', 0.0001)
    """
    path, shown = resolve_file(spec, "controller spec", _shipped)
    return spec_from_dict(read_toml(path, shown, "controller spec"), shown)


def spec_from_dict(data: Mapping[str, Any], source: str = "controller spec") -> ControllerSpec:
    """A :class:`ControllerSpec` from the parsed TOML document.

    Examples
    --------
    >>> from mancal.loop.spec import spec_from_dict
    >>> spec_from_dict({"controller": {"form": "filtered-pd"}, "constraints": {"zone": {"zone": "A"}}}).zone.peak
    3.0
    >>> spec_from_dict({"controller": {"form": "lead"}})
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: controller spec: controller.form must be one of p, filtered-pd, pid, pd2p, got 'lead'
    """
    src = source
    if not isinstance(data, Mapping):
        raise ParameterError(f"{src}: a controller spec is a TOML table")
    check_keys(data, {"system", "controller", "loop", "design", "constraints"}, "", src)
    system = data.get("system", "prototype")
    if not isinstance(system, str) or not system:
        raise ParameterError(f"{src}: system must be a system name or file, got {system!r}")
    form, tied, tau, initial, istate = _controller_table(table(data, "controller", src), src)
    loop = loop_spec_from_dict(dict(table(data, "loop", src, required=False)), src, "loop")
    des = table(data, "design", src, required=False)
    check_keys(des, {"criterion", "x0", "continuous_reference"}, "design.", src)
    x0 = None if "x0" not in des else numbers(des["x0"], "design.x0", src)
    criterion = choice(des.get("criterion", "x0" if x0 is not None else "trace"), "design.criterion", src, CRITERIA)
    if criterion == "x0" and x0 is None:
        raise ParameterError(f"{src}: design.criterion x0 needs design.x0")
    cref = boolean(des.get("continuous_reference", True), "design.continuous_reference", src)
    cons = parse_constraints(table(data, "constraints", src, required=False), src, x0_given=x0 is not None,
                             sampled=loop.digital is not None)
    return ControllerSpec(source=src, system=system, form=form, tied=tied, tau=tau, initial=initial,
                          initial_state=istate, loop=loop, criterion=criterion, x0=x0, continuous_reference=cref,
                          current=cons.current, gap=cons.gap, zone=cons.zone, bounds=cons.bounds)


def _controller_table(ctl: Mapping[str, Any], src: str) -> tuple[str, bool | str, float, tuple[float, ...] | None,
                                                                 str]:
    """``(form, tied, tau, initial, initial_state)`` of the ``[controller]`` table."""
    check_keys(ctl, {"form", "tied", "tau", "initial", "initial_state"}, "controller.", src)
    form = choice(ctl.get("form", "filtered-pd"), "controller.form", src, FORMS)
    tied = ctl.get("tied", form == "pd2p")
    if not (isinstance(tied, bool) or tied == "axes"):
        raise ParameterError(f"{src}: controller.tied must be true, false or \"axes\", got {tied!r}")
    if form == "pd2p" and tied is not True:
        raise ParameterError(f"{src}: controller.tied of the pd2p form is true (one kp and one kd for every channel)")
    tau = positive(ctl.get("tau", 1e-4), "controller.tau", src)
    initial = None if "initial" not in ctl else numbers(ctl["initial"], "controller.initial", src)
    istate = choice(ctl.get("initial_state", "settled"), "controller.initial_state", src, ("settled", "zero"))
    return form, tied, tau, initial, istate


# ------------------------------------------------------------------ parametrizations

def tie_channels(par: ControllerParametrization, groups: list[list[int]]) -> ControllerParametrization:
    """Tie the parameters of channels that share a group (``E`` summed over the group).

    ``par`` must be per channel with names ``<kind><channel>`` (``kp1``, ``kd1``, ...).

    Examples
    --------
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.spec import tie_channels
    >>> tie_channels(filtered_pd(4, 4, tau=1e-4), [[1, 3], [2, 4]]).names
    ('kp1', 'kd1', 'kp2', 'kd2')
    """
    import re

    kinds: list[str] = []
    by: dict[tuple[str, int], int] = {}
    for j, nm in enumerate(par.names):
        mt = re.fullmatch(r"([a-z]+)(\d+)", nm)
        if mt is None:
            raise ArgumentError(f"tie_channels needs per-channel parameter names, got {nm!r}")
        if mt.group(1) not in kinds:
            kinds.append(mt.group(1))
        by[(mt.group(1), int(mt.group(2)))] = j
    E, names = [], []
    for g, members in enumerate(groups):
        for k in kinds:
            E.append(sum(par.E[by[(k, c)]] for c in members))
            names.append(f"{k}{g + 1}")
    return ControllerParametrization(K0=par.K0, E=np.array(E), names=tuple(names), m=par.m, q=par.q, nk=par.nk,
                                     form=par.form)


def _parametrization(spec: ControllerSpec, m: int, q: int, system: Any) -> ControllerParametrization:
    tied = spec.tied is True
    if spec.form == "p":
        par = decentralized_p(m, q, tied=tied)
    elif spec.form == "pid":
        par = pid(m, q, spec.tau, tied=tied)
    else:
        par = filtered_pd(m, q, spec.tau, tied=tied or spec.form == "pd2p")
        if spec.form == "pd2p":
            return par
    if spec.tied == "axes":
        if m != 4 or not getattr(system, "is_physical", False):
            raise ParameterError(f"{spec.source}: controller.tied = \"axes\" ties x and y of each bearing of a "
                                 "motor-bearing (4 channels)")
        par = tie_channels(par, [[1, 3], [2, 4]])       # u_ax with u_ay, u_bx with u_by
    return par


def _theta0(spec: ControllerSpec, par: ControllerParametrization) -> np.ndarray:
    kinds = []
    for nm in par.names:
        k = nm.rstrip("0123456789")
        if k not in kinds:
            kinds.append(k)
    if spec.initial is None:
        defaults = {"kp": -11155.7, "kd": -21.733, "ki": 0.0}     # the thesis's PD2p (A/m, A s/m)
        return np.array([defaults.get(nm.rstrip("0123456789"), 0.0) for nm in par.names])
    init = np.asarray(spec.initial, dtype=float)
    if init.size == par.size:
        return init
    if init.size == len(kinds):
        return np.array([init[kinds.index(nm.rstrip("0123456789"))] for nm in par.names])
    raise ParameterError(f"{spec.source}: controller.initial must have {par.size} entries ({', '.join(par.names)}) "
                         f"or one per kind ({', '.join(kinds)}), got {init.size}")


# ------------------------------------------------------------------ the design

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
        >>> from mancal.loop.spec import SpecDesign
        >>> SpecDesign.to_dict.__doc__.split()[1]
        'controller'
        """
        return self.controller.to_dict()


class _Setup:
    """The loop, parametrization, weights and limits of a spec on a system."""

    def __init__(self, spec: ControllerSpec, system: Any, sampled: bool):
        from mancal.loop.plant import realistic_plant
        from mancal.loop.sampled import discrete_augment, discretize_parametrization, sampled_plant

        self.spec, self.system = spec, system
        self._periodic: dict[Any, Any] = {}
        # the prepared realistic-loop simulations per model (their LTP transitions serve every controller)
        self.sim_loops: dict[str, Any] = {}
        # the LTP rows' limit as a fraction of the spec's (tightened by a verify_model check)
        self.ltp_scale = {"current": 1.0, "gap": 1.0}
        plant = realistic_plant(system, spec.loop)
        self.plant = plant
        self.cpar = _parametrization(spec, plant.m, plant.q, system)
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
        if spec.initial_state == "settled" and nk:
            from mancal.loop.controller import settled_state

            AK, BK = self.par.K0[plant.m:, plant.q:], self.par.K0[plant.m:, :plant.q]
            y0 = plant.C @ plant.embedding()                   # (q, n)
            T[plant.N + extra:] = settled_state(AK, BK, y0, sampled)
        self.T = T
        self.theta0 = _theta0(spec, self.par)
        x0 = None if spec.x0 is None else np.asarray(spec.x0, dtype=float)
        if x0 is not None and x0.size != n:
            raise ParameterError(f"{spec.source}: design.x0 must have {n} entries (one per state of "
                                 f"{system.name!r}), got {x0.size}")
        self.x0 = None if x0 is None else T @ x0
        self.W = np.outer(cast(Any, self.x0), cast(Any, self.x0)) if spec.criterion == "x0" else T @ T.T / n
        self.G = T if spec.criterion == "lambda_max" else None

    def limits(self, which: tuple[str, ...] = ("current", "gap", "zone")) -> dict:
        from mancal.loop.constrained import (InitialSet, OutputLimit, PeriodicTrajectoryLimit, SensitivityLimit,
                                             TrajectoryLimit)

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
            from mancal.simulation.simulate import physical_limits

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

        for kind in ("current", "gap"):
            t: OutputLimitSpec | None = getattr(spec, kind)
            if t is None or kind not in which:
                continue
            X = initial(t)
            all_rows = self._with_command(kind, rows(kind))
            for name, c, lim, unit, dc in all_rows:
                if t.method == "ellipsoid":
                    out["outputs"].append(OutputLimit(name, c, lim, X, dc=dc, kind=kind, unit=unit))
                elif "lti" in t.models:
                    step = None if self.sampled else t.step_s
                    h = spec.loop.digital.Ts if self.sampled else t.step_s
                    steps = max(1, int(math.ceil(t.horizon_s / h)))
                    out["trajectories"].append(TrajectoryLimit(name, c, lim, X.states, steps, step, dc=dc,
                                                               kind=kind, unit=unit))
            for model in ("ltp", "nonlinear"):
                if t.method != "trajectory" or model not in t.models:
                    continue
                pl = (self.periodic_loop(t.ltp_horizon_s, t.phases) if model == "ltp"
                      else self.nonlinear_loop(t.nonlinear_horizon_s))
                label = "LTP" if model == "ltp" else "nonlinear"
                for name, c, lim, unit, dc in all_rows:
                    out["periodic"].append(PeriodicTrajectoryLimit(f"{name} on the {label} model", c,
                                                                   lim * self.ltp_scale[kind], X.states, pl,
                                                                   dc=dc, kind=kind, unit=unit))
        if spec.zone is not None and "zone" in which:
            Ts = spec.loop.digital.Ts if self.sampled else None
            hi = (math.pi / Ts) * 0.999 if Ts else 2 * math.pi * 2e4
            w = np.logspace(math.log10(2 * math.pi * 10.0), math.log10(hi), spec.zone.points)
            out["sensitivity"] = SensitivityLimit(spec.zone.peak, w, Ts)
        return out

    def periodic_loop(self, horizon_s: float, phases: int = 0):
        """The sampled loop on the time-periodic model over ``horizon_s``, from ``phases`` ripple
        start phases with the margin between them (:mod:`mancal.loop.phase_grid`), or from
        ``t0 = 0`` only (``phases = 0``). Cached: it does not depend on the controller's parameters."""
        from mancal.loop.periodic import periodic_augment, periodic_sampled_plant
        from mancal.loop.phase_grid import periodic_phase_grid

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
        from mancal.loop.nonlinear_loop import NonlinearSampledLoop

        key = ("nonlinear", horizon_s)
        if key not in self._periodic:
            Ts = self.spec.loop.digital.Ts
            steps = max(1, int(math.ceil(horizon_s / Ts - 1e-9)))
            self._periodic[key] = NonlinearSampledLoop(self.system, self.plant, self.loop, self.par,
                                                       self.spec.loop.digital, steps=steps)
        return self._periodic[key]

    def _with_command(self, kind: str, rows: list) -> list:
        """``(name, c, limit, unit, dc)``: the rows, and for the current of a sampled loop without
        computation delay the held command ``g (K(theta) Cbar x_k)_j`` (linear in theta: the
        amplifier's input between samples, the convexity argument of mancal.loop.constrained)."""
        out = [(name, c, lim, unit, None) for name, c, lim, unit in rows]
        if kind != "current" or not self.sampled or self.sp.delay:
            return out
        plant, g = self.plant, self.spec.loop.amplifier.gain
        names = tuple(getattr(self.system, "input_names", ()))
        C = self.loop.Cbar
        lim = out[0][2]
        for j in range(plant.m):
            c = g * (self.par.K0[j] @ C)
            dc = g * np.array([Ei[j] @ C for Ei in self.par.E])
            out.append((f"held command u({names[j] if j < len(names) else j + 1})", c, lim, "A", dc))
        return out

    def design(self, theta0: np.ndarray, which: tuple[str, ...] | None, bounds: bool = True):
        from mancal.loop.constrained import design_constrained

        lim = self.limits(which) if which else {"outputs": [], "trajectories": [], "periodic": [],
                                                "sensitivity": None}
        return design_constrained(self.loop, self.par, theta0, criterion=self.spec.criterion, W=self.W, G=self.G,
                                  outputs=lim["outputs"], trajectories=lim["trajectories"], periodic=lim["periodic"],
                                  sensitivity=lim["sensitivity"], bounds=dict(self.spec.bounds) if bounds else None)


def _final_loop_figures(setup: _Setup, theta: np.ndarray, pos_names: list[str],
                        Ts: float | None) -> tuple[dict, np.ndarray]:
    """The final controller's sensitivity at the sensor point (per channel and MIMO) and its
    closed-loop eigenvalues (equivalent continuous ones for a sampled loop)."""
    from mancal.analysis.margins import iso_zone
    from mancal.loop.sensitivity import sensor_sensitivity_peaks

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


def _constrained_stage(setup: _Setup, free: Any, kinds: tuple[str, ...], penalties: bool,
                       say: Callable[[str], None]) -> tuple[Any, list[dict], dict[str, float]]:
    """The constrained design from the unconstrained optimum, its LTP tightening rounds and the
    per-constraint penalties: ``(constrained or None, rounds, penalties)``."""
    from mancal.loop.controller import controller_from_parametrization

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

    Raises
    ------
    ParameterError
        A bad spec.
    NumericalError
        A constraint cannot be met (named), or a design failed numerically.

    Examples
    --------
    >>> from mancal.loop.spec import design_from_spec, spec_from_dict
    >>> s = spec_from_dict({"controller": {"form": "pd2p"}, "loop": {"digital": False},
    ...                     "design": {"continuous_reference": False}})
    >>> res = design_from_spec(s)
    >>> res.ok, res.to_dict()["stabilizing"]
    (True, True)
    """
    from mancal.loop.controller import controller_from_parametrization
    from mancal.model.systems import load_system

    t0 = time.perf_counter()
    if not isinstance(spec, ControllerSpec):
        spec = load_spec(spec)
    system = load_system(spec.system if system is None else system)
    sampled = spec.loop.digital is not None
    setup = _Setup(spec, system, sampled)
    say(f"{spec.source}: the unconstrained design")
    free = setup.design(setup.theta0, None, bounds=False)
    kinds = tuple(k for k in ("current", "gap", "zone") if getattr(spec, k) is not None)
    cons, rounds, per = _constrained_stage(setup, free, kinds, penalties, say)
    final = cons if cons is not None else free
    cont = None
    if sampled and spec.continuous_reference:
        say(f"{spec.source}: the continuous loop's design (the cost of sampling)")
        cset = _Setup(replace(spec, loop=replace(spec.loop, digital=None)), system, False)
        cont = cset.design(cset.theta0, None, bounds=False)
    Ts = spec.loop.digital.Ts if sampled else None
    pos_names = list(getattr(system, "state_names", ()))[: setup.plant.q]
    sens, ev_show = _final_loop_figures(setup, final.theta, pos_names, Ts)
    results = _design_results(spec, free, cons, final, cont, per, sens, ev_show)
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
