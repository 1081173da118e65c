"""Scenarios of a sweep: their parameter values (grid x seeded Monte Carlo) and their models, batched.

Seeding
-------
The random draws are defined per *seed block* of :data:`SEED_BLOCK` consecutive scenarios:
block ``b`` draws from ``numpy.random.SeedSequence(seed, spawn_key=(b,))`` -- the ``b``-th child
of ``SeedSequence(seed).spawn`` -- each random parameter in the spec's order, ``SEED_BLOCK``
values at a time. A chunk evaluates the blocks it overlaps and keeps its rows. So scenario ``i``
has the same parameters whatever the chunk size, the number of workers or the order in which
chunks finish, and the first ``k`` scenarios of a sweep of ``count`` are those of any larger
``count`` (with the same grid).

Scenario ``i`` sits at grid point ``i // count`` (grid axes in the spec's order, the first
varying slowest) with the random values of index ``i``.

Models
------
:class:`BatchedModel` evaluates ``A`` and ``B`` (and, for the ripple loop, ``w`` and ``beta``)
for a stack of packed parameter vectors in one call of the generated code
(:mod:`mancal.generated.numpy_model`, whose functions broadcast over leading axes). Circuit
values that the packed vector does not hold are mapped as
:meth:`mancal.MotorBearingParameters.replace` maps them: varying ``L_r``, ``L_mag`` or ``R_r``
sets ``tau_r = L_r / R_r`` and ``tau_mag = L_mag / R_r`` (unless the time constant is varied too).

Examples
--------
>>> from mancal.sweep.spec import load_spec
>>> from mancal.sweep.scenarios import model_of, scenario_values
>>> import mancal
>>> spec = load_spec("prototype-envelope")
>>> model = model_of(mancal.load_system("prototype"))
>>> v = scenario_values(spec, model, 0, 5)
>>> sorted(v), v["w"].shape
(['I_0', 'h', 'w'], (5,))
>>> bool(abs(v["h"] - 4e-4).max() <= 4e-5)
True
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.model.evaluate import PARAMETERS, evaluate_batch, pack
from mancal.model.operating_point import LoadedStateSpace, is_loaded, load_parameter_names, loaded_state_space
from mancal.model.package_plant import PackageParameters, PackagePlant
from mancal.model.params import MotorBearingParameters
from mancal.model.plausibility import RANGES
from mancal.model.shipped import numpy_model

__all__ = ["SEED_BLOCK", "BatchedModel", "model_of", "scenario_values", "packed_parameters", "valid_mask"]

#: Scenarios per seed block (the unit of the random streams, not of the work).
SEED_BLOCK = 1024

#: Parameters of a motor-bearing that are not packed but act through the packed time constants.
_CIRCUIT = ("L_r", "L_mag", "R_r")


@dataclass(frozen=True, eq=False)
class BatchedModel:
    """The linear model of a physical system as a function of a stack of packed parameter vectors.

    Attributes
    ----------
    name : str
    names : tuple of str
        Packed parameter names (the generated module's ``PARAMETERS``).
    nominal : ndarray, shape (k,)
        The system's packed vector.
    extras : dict
        Nominal values of further parameters a sweep may vary (``L_r``, ``L_mag``, ``R_r``).
    package : mancal.model.package.ModelPackage or None
        The model package, or ``None`` for :mod:`mancal.generated`.
    ranges : dict
        ``name -> (low, high, signed)``: where the model has a meaning (from
        :data:`mancal.model.plausibility.RANGES` and the parameter file's rules).
    units : dict
        ``name -> unit`` where known (for labels).
    """

    name: str
    names: tuple[str, ...]
    nominal: np.ndarray = field(repr=False)
    extras: Mapping[str, float] = field(default_factory=dict, repr=False)
    package: Any = None
    ranges: Mapping[str, tuple[float, float, bool]] = field(default_factory=dict, repr=False)
    units: Mapping[str, str] = field(default_factory=dict, repr=False)

    @property
    def variable(self) -> tuple[str, ...]:
        """Every parameter name a sweep may vary."""
        return self.names + tuple(self.extras)

    def nominal_value(self, name: str) -> float:
        """Nominal value of a parameter (packed or extra)."""
        if name in self.extras:
            return float(self.extras[name])
        return float(self.nominal[self.names.index(name)])

    def module(self) -> Any:
        """The NumPy model module: the package's, or the shipped generated model."""
        if self.package is None:
            return numpy_model
        return self.package.numpy_model

    @property
    def loaded(self) -> bool:
        """Whether each scenario has its own operating point: a model package with static loads."""
        return self.package is not None and is_loaded(self.package)

    def matrices(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (N, n, n) and ``B`` (N, n, m) at the packed vectors ``P`` (N, k) (:meth:`linearised`).

        Examples
        --------
        >>> import mancal, numpy as np
        >>> model = model_of(mancal.load_system("prototype"))
        >>> A, B = model.matrices(np.tile(model.nominal, (3, 1)))
        >>> A.shape, B.shape, bool(np.allclose(A[1], mancal.load_system("prototype").A))
        ((3, 8, 8), (3, 8, 4), True)
        """
        lin = self.linearised(P)
        return lin.A, lin.B

    def linearised(self, P: np.ndarray) -> LoadedStateSpace:
        """``A``, ``B``, the operating inputs ``u_op`` (N, m) and each scenario's failure at ``P`` (N, k).

        A package with static loads is linearised at each scenario's own operating point
        (:func:`~mancal.model.operating_point.loaded_state_space`: NaN matrices and a ``failure``
        where the loads are not balanced within the bearings' capacity); any other model at the
        centre, ``u_op = 0``, no failure.

        Examples
        --------
        >>> import mancal, numpy as np
        >>> lin = model_of(mancal.load_system("prototype")).linearised(np.tile(model_of(
        ...     mancal.load_system("prototype")).nominal, (2, 1)))
        >>> lin.u.shape, float(np.abs(lin.u).max()), lin.failure.tolist()
        ((2, 4), 0.0, ['', ''])
        """
        if self.loaded:
            return loaded_state_space(self.package, P)
        if self.package is None:  # the motor-bearing's runtime model (non-finite entries returned as well)
            A, B = evaluate_batch("A", P, where=self.name), evaluate_batch("B", P, where=self.name)
        else:
            mod = self.module()
            with np.errstate(all="ignore"):  # a meaningless scenario gives non-finite entries, flagged later
                A, B = np.asarray(mod.A(P), dtype=float), np.asarray(mod.B(P), dtype=float)
        return LoadedStateSpace(A=A, B=B, u=np.zeros(B.shape[:-2] + B.shape[-1:]),
                                failure=np.full(B.shape[:-2], "", dtype=str))

    def bias_currents(self, P: np.ndarray, varied: tuple[str, ...]) -> np.ndarray | None:
        """Each scenario's current limit (A) (N,) where the sweep varies what sets it, else ``None``.

        A model package's limit is :attr:`mancal.model.package_plant.PackagePlant.bias_current`
        of its coils' bias parameters: where ``varied`` holds one of them, it is evaluated at
        each packed vector of ``P`` (N, k). A motor-bearing's ``I_0`` is a varied value itself.

        Examples
        --------
        >>> import mancal, numpy as np
        >>> model = model_of(mancal.load_system("prototype"))
        >>> model.bias_currents(model.nominal[None], ("I_0",)) is None
        True
        """
        if self.package is None:
            return None
        biases = {name for b in self.package.bearings for name in (b.bias or ())}
        if not biases & set(varied):
            return None
        out = np.full(P.shape[0], np.nan)
        for j, p in enumerate(P):
            if np.all(np.isfinite(p)):
                out[j] = PackagePlant(PackageParameters(package=self.package, values=p, name=self.name)).bias_current
        return out

    def ripple(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Electrical frequency ``w`` (N,) and ripple phase ``2 beta`` (N,) for the Floquet figure."""
        mod = self.module()
        if self.package is not None or "w" not in self.names or not hasattr(mod, "beta"):
            raise ArgumentError(f"system {self.name!r} has no time-periodic (ripple) model: the floquet figure "
                                "needs a motor-bearing with a supply frequency w")
        with np.errstate(all="ignore"):
            return P[:, self.names.index("w")].copy(), 2.0 * np.asarray(mod.beta(P), dtype=float)


def _motor_bearing_units() -> dict[str, str]:
    return {key.split(".", 1)[1]: r.unit for key, r in RANGES.items()} | {"w": "rad/s", "sigma": "", "gamma": ""}


def _motor_bearing_ranges() -> dict[str, tuple[float, float, bool]]:
    out = {key.split(".", 1)[1]: (r.meaningful[0], r.meaningful[1], r.signed) for key, r in RANGES.items()}
    # The parameter file's own rules (mancal.model.params): slip in (0, 1), winding factor in (0, 1].
    out["sigma"] = (0.0, 1.0, False)
    out["gamma"] = (0.0, 1.0, False)
    return out


def model_of(system: Any) -> BatchedModel:
    """The :class:`BatchedModel` of a loaded system.

    Parameters
    ----------
    system : mancal.System
        A motor-bearing (through :mod:`mancal.generated`) or a system loaded from a model
        package (its ``numpy_model``).

    Returns
    -------
    BatchedModel
        The packed parameter names, nominal vector, units and the batched ``A``, ``B`` (and
        ripple) functions of the system's model.

    Raises
    ------
    ArgumentError
        A system given by its matrices: it has no parameters to vary.

    Examples
    --------
    >>> import mancal
    >>> m = model_of(mancal.load_system("prototype"))
    >>> len(m.names), "L_r" in m.variable
    (22, True)
    """
    params = system.parameters
    if isinstance(params, MotorBearingParameters):
        extras = {k: float(getattr(params, k)) for k in _CIRCUIT}
        return BatchedModel(name=system.name, names=tuple(PARAMETERS), nominal=np.asarray(pack(params), dtype=float),
                            extras=extras, ranges=_motor_bearing_ranges(), units=_motor_bearing_units())
    if getattr(system, "is_package", False):
        # A generated model package; the ModelPackage pickles as its folder, so a
        # worker loads and verifies it again.
        pkg = params.package
        # A static load may be zero or change sign (gravity.g is nonnegative by its own rule).
        loads = {n: (0.0, math.inf, n != "gravity.g") for n in load_parameter_names(pkg)}
        return BatchedModel(name=system.name, names=tuple(pkg.parameter_names),
                            nominal=np.asarray(params.values, dtype=float), package=pkg, ranges=loads,
                            units=dict(zip(pkg.parameter_names, pkg.parameter_units)))
    raise ArgumentError(f"system {system.name!r} is given by its matrices: it has no physical parameters to vary "
                        "(give a motor-bearing parameter file or a model package)")


def check_parameters(spec: Any, model: BatchedModel) -> None:
    """Refuse a spec that varies a parameter the model does not have, naming the key.

    Examples
    --------
    >>> import mancal
    >>> from mancal.sweep.spec import parse_spec
    >>> spec = parse_spec({"kind": "sweep", "system": "prototype", "gain": {"design": "pd2p"},
    ...                    "parameters": {"speed": {"relative": 0.1}}, "scenarios": {"count": 2, "seed": 0}},
    ...                   source="s.toml")
    >>> try:
    ...     check_parameters(spec, model_of(mancal.load_system("prototype")))
    ... except mancal.ParameterError as exc:
    ...     print(str(exc)[:60])
    s.toml: parameters.speed: system 'prototype' has no paramete
    """
    for p in spec.parameters:
        if p.name not in model.variable:
            raise ParameterError(f"{spec.source}: parameters.{p.name}: system {model.name!r} has no parameter "
                                 f"{p.name!r}; its parameters are {', '.join(model.variable)}")
        if p.name == "pole_pairs" or (p.name == "mu0"):
            raise ParameterError(f"{spec.source}: parameters.{p.name}: {p.name} is "
                                 f"{'an integer of the winding' if p.name == 'pole_pairs' else 'a constant'}; "
                                 "it cannot be swept")


def _block_draws(spec: Any, model: BatchedModel, block: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(block,)))
    return {p.name: p.draw(rng, SEED_BLOCK, model.nominal_value(p.name)) for p in spec.random}


def scenario_values(spec: Any, model: BatchedModel, start: int, stop: int) -> dict[str, np.ndarray]:
    """Values (SI) of every varied parameter for scenarios ``start <= i < stop``, each shape ``(stop - start,)``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep: its parameter distributions, grid, count and seed.
    model : BatchedModel
        The model (:func:`model_of`): the nominal values that relative distributions scale.
    start, stop : int
        ``0 <= start < stop <= spec.n_scenarios``.

    Returns
    -------
    dict name -> ndarray
        In the spec's parameter order.

    Examples
    --------
    The values do not depend on how the range is cut:

    >>> import mancal, numpy as np
    >>> from mancal.sweep.spec import load_spec
    >>> spec, model = load_spec("prototype-envelope"), model_of(mancal.load_system("prototype"))
    >>> a = scenario_values(spec, model, 1000, 1100)["w"]
    >>> b = np.r_[scenario_values(spec, model, 1000, 1030)["w"], scenario_values(spec, model, 1030, 1100)["w"]]
    >>> bool(np.array_equal(a, b))
    True
    """
    if not 0 <= start < stop <= spec.n_scenarios:
        raise ArgumentError(f"scenario range [{start}, {stop}) is outside 0..{spec.n_scenarios}")
    idx = np.arange(start, stop)
    out: dict[str, np.ndarray] = {}
    if spec.grid:
        axes = [p.grid_values(model.nominal_value(p.name)) for p in spec.grid]
        where = np.unravel_index(idx // spec.count, spec.grid_shape)
        grid = {p.name: axes[k][where[k]] for k, p in enumerate(spec.grid)}
    else:
        grid = {}
    rand: dict[str, np.ndarray] = {}
    if spec.random:
        first, last = start // SEED_BLOCK, (stop - 1) // SEED_BLOCK
        blocks = [_block_draws(spec, model, b) for b in range(first, last + 1)]
        off = start - first * SEED_BLOCK
        for p in spec.random:
            rand[p.name] = np.concatenate([blk[p.name] for blk in blocks])[off:off + (stop - start)]
    for p in spec.parameters:
        out[p.name] = grid[p.name] if p.is_grid else rand[p.name]
    return out


def packed_parameters(model: BatchedModel, values: Mapping[str, np.ndarray], size: int) -> np.ndarray:
    """The packed parameter stack ``(size, k)``: the nominal vector with the varied values set.

    Parameters
    ----------
    model : BatchedModel
        The model (:func:`model_of`).
    values : mapping name -> ndarray, shape (size,)
        The varied parameters (SI), as :func:`scenario_values` gives them.
    size : int
        Number of scenarios.

    Returns
    -------
    ndarray, shape (size, k)
        One packed parameter vector per scenario (the derived parameters recomputed).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> model = model_of(mancal.load_system("prototype"))
    >>> P = packed_parameters(model, {"R_r": np.array([2 * 13.97])}, 1)
    >>> tau = P[0, model.names.index("tau_r")]
    >>> bool(np.isclose(tau, 3.4240e-2 / (2 * 13.97)))
    True
    """
    P = np.tile(model.nominal, (size, 1))
    for name, v in values.items():
        if name in model.names:
            P[:, model.names.index(name)] = v
    if any(k in values for k in _CIRCUIT):
        circuit = {k: np.asarray(values.get(k, model.extras[k]), dtype=float) for k in _CIRCUIT}
        if "tau_r" not in values and ("L_r" in values or "R_r" in values):
            P[:, model.names.index("tau_r")] = circuit["L_r"] / circuit["R_r"]
        if "tau_mag" not in values and ("L_mag" in values or "R_r" in values):
            P[:, model.names.index("tau_mag")] = circuit["L_mag"] / circuit["R_r"]
    return P


def valid_mask(model: BatchedModel, values: Mapping[str, np.ndarray], size: int) -> np.ndarray:
    """Scenarios whose varied values are where the model has a meaning, shape ``(size,)`` of bool.

    A motor-bearing uses the loader's bounds (:data:`mancal.model.plausibility.RANGES`, slip in
    (0, 1), winding factor in (0, 1]); a parameter without a stated bound (and any parameter of a
    model package) must keep the sign of its nominal value and not be zero. A normal
    distribution's tail can cross such a bound: those scenarios are kept in the table, marked
    ``valid = False``, with no figures.

    Parameters
    ----------
    model : BatchedModel
        The model (:func:`model_of`).
    values : mapping name -> ndarray, shape (size,)
        The varied parameters (SI).
    size : int
        Number of scenarios.

    Returns
    -------
    ndarray of bool, shape (size,)
        True where every varied value is within its bound.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> model = model_of(mancal.load_system("prototype"))
    >>> valid_mask(model, {"h": np.array([4e-4, -1e-4]), "sigma": np.array([0.05, 1.0])}, 2).tolist()
    [True, False]
    """
    ok = np.ones(size, dtype=bool)
    for name, v in values.items():
        v = np.asarray(v, dtype=float)
        ok &= np.isfinite(v)
        if name in model.ranges:
            lo, hi, signed = model.ranges[name]
            mag = np.abs(v) if signed else v
            if name in ("sigma", "gamma"):
                ok &= (v > lo) & ((v < hi) if name == "sigma" else (v <= hi))
            else:
                ok &= (mag <= hi) & ((mag >= lo) | (signed & (mag == 0.0)))
        else:
            nominal = model.nominal_value(name)
            ok &= (np.sign(v) == math.copysign(1.0, nominal)) & (v != 0.0) if nominal != 0 else True
    return ok
