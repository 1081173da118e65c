"""Controller specification files (TOML): their parsing and the parametrization they name.

A spec names the controller form, its parametrization, the loop elements, the criterion, the
constraints and the start. :func:`mancal.synthesis.spec_design.design_from_spec` runs the design
it describes and returns the controller, its results recorded under the keys of
:meth:`mancal.loop.controller.Controller.to_dict` (the controller file, docs/reference/control.rst).

File format (every table optional except ``[controller]``; unknown keys are refused, errors
name the file and the key; the ``[constraints]`` tables are parsed by
:mod:`mancal.loop.constraint_specs`)::

    system = "prototype"                  # default; --system overrides
    [controller]
    form = "filtered-pd"                  # "p", "filtered-pd", "pid", "pd2p", "blocks"
    tied = "axes"                         # false (per channel), true (one set), "axes" (x, y alike)
    tau = 1e-4                            # derivative filter time constant, s (fixed)
    initial = [-11155.7, -21.733]         # start: one value per parameter, or one per kind (kp, kd)
    initial_state = "settled"             # controller state at t = 0: "settled" on y0, or "zero"
    [[controller.blocks]]                 # form = "blocks": one table per block, in signal order
    kind = "notch"                        # (mancal.loop.block_spec; no tau, no initial: the
    f_hz = 240.0                          # blocks' values are the start)
    zeta_z = 0.05
    zeta_p = 0.5
    free = ["zeta_z", "zeta_p"]
    [loop.sensor]     bandwidth_hz = 10e3, gain = 1.0, noise_rms = 0.0
    [loop.amplifier]  bandwidth_hz = 1.5e3, gain = 1.0
                      (kind = "voltage": inductance, resistance, back_emf, kp, ki, bus_voltage too)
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
    [constraints.voltage]                 # |v_j| <= limit for a voltage amplifier's coils
    limit = 148.0                         # V; default the headroom: V_bus less the bias voltage
    [constraints.gap]                     # |z_B,k(t)| <= fraction * h at every bearing axis
    fraction = 0.5
    [constraints.zone]                    # every channel's sensitivity peak at the sensor point
    peak = 3.0                            # or zone = "A" / "B" / "C"
    points = 150
    mimo = false                          # true: sigma_max(S) <= peak as well; a number: its bound
    [constraints.bounds]
    kd = [-100.0, 0.0]                    # per parameter name: [lo, hi]

The zone table bounds the sensitivity at the sensor point, each channel's ``|S_ii(w)|`` with
the other loops closed (the ISO 14839-3 figure) on a logarithmic grid of ``points``
frequencies from 10 Hz to the Nyquist frequency (20 kHz for a continuous loop). ``mimo``
adds the rows of the MIMO sensitivity ``sigma_max(S(w)) <= bound`` on the same grid
(:func:`mancal.loop.sensitivity.mimo_sensitivity_rows`): the worst-direction disturbance
amplification, which the channel peaks do not bound (a disturbance on several axes at once
can be amplified more than on any one). ``mimo = true`` takes the channels' ``peak`` as its
bound, a number > 1 sets its own; ``|S_ii| <= sigma_max(S)``, so a MIMO bound below ``peak``
bounds the channels as well. After the solve both are certified off the grid by the
Hamiltonian iteration (:func:`mancal.loop.sensitivity.hinf_peak`), the grid refined where a
peak slipped between its points.

Examples
--------
>>> from mancal.loop.spec import load_spec, shipped_specs
>>> "proto-pd" in shipped_specs()
True
>>> load_spec("proto-pd").form
'filtered-pd'
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.loop.augment import ControllerParametrization, decentralized_p, filtered_pd, pid
from mancal.loop.block_spec import parse_blocks, spec_block_structure
from mancal.loop.blocks import Block, BlockStructure
from mancal.loop.constraint_specs import (CurrentLimitSpec, GapLimitSpec, VoltageLimitSpec, ZoneSpec,
                                          parse_constraints)
from mancal.loop.elements import LoopSpec, loop_spec_from_dict
from mancal.loop.requirements import ModalRequirement
from mancal.model.catalog import CONTROLLER_SPEC_DIR, shipped_controller_specs as shipped_specs
from mancal.model.tomlfile import boolean, check_keys, choice, numbers, positive, read_toml, resolve_file, table

__all__ = ["ControllerSpec", "load_spec", "spec_from_dict", "shipped_specs", "tie_channels", "spec_parametrization",
           "spec_start"]

DATA_DIR = CONTROLLER_SPEC_DIR
FORMS = ("p", "filtered-pd", "pid", "pd2p", "blocks")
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
    voltage: VoltageLimitSpec | None = field(default=None, repr=False)
    blocks: tuple[Block, ...] = field(default=(), repr=False)
    requirements: tuple[ModalRequirement, ...] = field(default=(), repr=False)

    @property
    def constrained(self) -> bool:
        """Whether the spec has any constraint."""
        return bool(self.current or self.gap or self.zone or self.bounds or self.voltage or self.requirements)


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
    >>> try:
    ...     spec_from_dict({"controller": {"form": "lead"}})
    ... except Exception as exc:
    ...     print(exc)
    controller spec: controller.form must be one of p, filtered-pd, pid, pd2p, blocks, got 'lead'
    """
    src = source
    if not isinstance(data, Mapping):
        raise ParameterError(f"{src}: a controller spec is a TOML table")
    check_keys(data, {"system", "controller", "loop", "design", "constraints"}, "", src)
    system = data.get("system", "prototype")
    if not isinstance(system, str) or not system:
        raise ParameterError(f"{src}: system must be a system name or file, got {system!r}")
    ctl = table(data, "controller", src)
    form, tied, tau, initial, istate = _controller_table(ctl, src)
    blocks = parse_blocks(ctl.get("blocks"), src) if form == "blocks" else ()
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
    if blocks and cons.bounds:
        # the design variables of positive block parameters are their logarithms: a bound in
        # the parameter's unit belongs to the block, which maps it
        raise ParameterError(f"{src}: constraints.bounds do not apply to form = \"blocks\"; give a block's "
                             "bounds in its table (bounds = {{ name = [lo, hi] }}, in the parameter's unit)")
    return ControllerSpec(source=src, system=system, form=form, tied=tied, tau=tau, initial=initial,
                          initial_state=istate, loop=loop, criterion=criterion, x0=x0, continuous_reference=cref,
                          current=cons.current, gap=cons.gap, zone=cons.zone, bounds=cons.bounds,
                          voltage=cons.voltage, blocks=blocks, requirements=cons.requirements)


def _controller_table(ctl: Mapping[str, Any], src: str) -> tuple[str, bool | str, float, tuple[float, ...] | None,
                                                                 str]:
    """``(form, tied, tau, initial, initial_state)`` of the ``[controller]`` table."""
    form = choice(ctl.get("form", "filtered-pd"), "controller.form", src, FORMS)
    if form == "blocks":
        check_keys(ctl, {"form", "tied", "blocks", "initial_state"}, "controller.", src)
    else:
        check_keys(ctl, {"form", "tied", "tau", "initial", "initial_state"}, "controller.", src)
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


def spec_parametrization(spec: ControllerSpec, m: int, q: int,
                         system: Any) -> ControllerParametrization | BlockStructure:
    """The structure a spec names on a plant with ``m`` inputs and ``q`` sensors.

    Parameters
    ----------
    spec : ControllerSpec
    m, q : int
    system : System
        Its channels name a block structure's parameters; ``tied = "axes"`` needs a motor-bearing.

    Returns
    -------
    ControllerParametrization or BlockStructure
        Affine (``p``, ``filtered-pd``, ``pid``, ``pd2p``) or assembled from blocks.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.spec import load_spec, spec_parametrization
    >>> spec_parametrization(load_spec("proto-pd"), 4, 4, mancal.load_system("prototype")).names
    ('kp1', 'kd1', 'kp2', 'kd2')
    """
    if spec.form == "blocks":
        return spec_block_structure(spec.blocks, spec.tied, m, q, system, spec.source)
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
        par = tie_channels(par, [[1, 3], [2, 4]])       # a.u_x with a.u_y, b.u_x with b.u_y
    return par


def spec_start(spec: ControllerSpec, par: ControllerParametrization | BlockStructure) -> np.ndarray:
    """The design's start: ``controller.initial`` (per parameter or per kind), the thesis's PD2p
    gains by default; a block structure's start is its blocks' values.

    Parameters
    ----------
    spec : ControllerSpec
    par : ControllerParametrization or BlockStructure

    Returns
    -------
    ndarray, shape (p,)

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.spec import load_spec, spec_parametrization, spec_start
    >>> s = load_spec("proto-pd")
    >>> spec_start(s, spec_parametrization(s, 4, 4, mancal.load_system("prototype"))).tolist()
    [-11155.7, -21.733, -11155.7, -21.733]
    """
    if isinstance(par, BlockStructure):
        return par.start()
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
