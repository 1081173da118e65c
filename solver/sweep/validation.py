"""Scenarios drawn from a sweep spec as linear models, and a gain validated on a sample.

:func:`scenario_set` draws a spec's scenarios (batched through the generated model) as the
``(A, B, Q, R)`` plants that :func:`mancal.laws.robust.robust_design` takes; :func:`validate_gain`
checks one gain on an independent sample (the averaged loop's eigenvalues and, where the spec
computes it, the ripple loop's Floquet multipliers). Both build on the sweep's scenarios and
figures, so they sit in the sweep layer, above the design laws.

Examples
--------
>>> import mancal
>>> from mancal.laws.robust import robust_design
>>> from mancal.sweep.validation import scenario_set, validate_gain
>>> train = scenario_set("prototype-envelope", count=10, seed=4)
>>> rd = robust_design(train.systems(), "pd2p")
>>> validate_gain(rd.F, scenario_set("prototype-envelope", count=40, seed=5)).stable_fraction
1.0
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.model.systems import load_system
from mancal.sweep.figures import floquet_multipliers, monodromy_scale
from mancal.sweep.scenarios import check_parameters, model_of, packed_parameters, scenario_values, valid_mask
from mancal.sweep.spec import SweepSpec, load_spec

__all__ = ["ScenarioSet", "scenario_set", "Validation", "validate_gain"]


@dataclass(frozen=True)
class ScenarioSet:
    """The linear models of a sweep spec's scenarios (the valid ones).

    Attributes
    ----------
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, m)
    Q, R : ndarray
        The system's weights, shared.
    values : dict name -> ndarray, shape (N,)
        The varied parameters (SI) of each kept scenario.
    dropped : int
        Scenarios outside the model's meaning (``valid`` false in a sweep: out of range, or a
        loaded package's loads beyond a bearing's capacity), not kept.
    spec : str
        The spec's name; ``seed`` and ``count`` as drawn.
    seed, count : int
    system : System
        The nominal system.
    ripple : (ndarray (N,), ndarray (N,)) or None
        Electrical frequency ``w`` (rad/s) and ripple phase ``2 beta`` of each kept scenario, when
        the spec computes the Floquet figure (then :func:`validate_gain` checks the ripple loop too).
    floquet_tol : float
        The spec's tolerance of the Floquet monodromy.
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    values: dict = field(repr=False)
    dropped: int
    spec: str
    seed: int
    count: int
    system: Any = field(repr=False)
    ripple: Any = field(default=None, repr=False)
    floquet_tol: float = 1e-6

    @property
    def size(self) -> int:
        """Number of kept scenarios."""
        return self.A.shape[0]

    def systems(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """The scenarios as ``(A, B, Q, R)`` tuples (what :func:`mancal.laws.robust.robust_design` takes)."""
        return [(self.A[i], self.B[i], self.Q, self.R) for i in range(self.size)]


def scenario_set(spec, *, count: int | None = None, seed: int | None = None) -> ScenarioSet:
    """Draw a sweep spec's scenarios as linear models (batched through the generated code).

    Parameters
    ----------
    spec : mancal.sweep.SweepSpec, str or Path
        A sweep spec (:mod:`mancal.sweep.spec`): the system and the parameter distributions.
        Its gain and figures are not used.
    count : int, optional
        Monte Carlo draws (per grid point); default the spec's.
    seed : int, optional
        Default the spec's. A validation sample uses another seed: independent draws from the
        same distributions.

    Returns
    -------
    ScenarioSet
        The kept scenarios' matrices ``A`` (shape (N, n, n)) and ``B`` (shape (N, n, m)), the
        shared weights ``Q`` and ``R``, the varied parameters (SI, shape (N,) each), how many
        draws were dropped as outside the model, and the ripple data when the spec computes
        the Floquet figure.

    Examples
    --------
    >>> from mancal.sweep.validation import scenario_set
    >>> s = scenario_set("prototype-envelope", count=20, seed=1)
    >>> s.size + s.dropped, s.A.shape[1:], sorted(s.values)
    (20, (8, 8), ['I_0', 'h', 'w'])
    """
    sp = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    changes = {k: v for k, v in (("count", count), ("seed", seed)) if v is not None}
    if changes:
        sp = sp.with_options(**changes)
    system = load_system(sp.system_path)
    model = model_of(system)
    check_parameters(sp, model)
    N = sp.n_scenarios
    values = scenario_values(sp, model, 0, N)
    ok = valid_mask(model, values, N)
    P = packed_parameters(model, values, N)[ok]
    A, B = model.matrices(P)
    finite = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    A, B = A[finite], B[finite]
    kept = {k: np.asarray(v)[ok][finite] for k, v in values.items()}
    ripple = None
    if "floquet" in sp.figures:  # the spec's yield includes the ripple loop: so does a validation
        omega, phase = model.ripple(P[finite])
        ripple = (np.asarray(omega, dtype=float), np.asarray(phase, dtype=float))
    return ScenarioSet(A=A, B=B, Q=np.asarray(system.Q, float), R=np.asarray(system.R, float), values=kept,
                       dropped=int(N - A.shape[0]), spec=sp.name, seed=int(sp.seed), count=int(N), system=system,
                       ripple=ripple, floquet_tol=float(sp.floquet_tol))


@dataclass(frozen=True)
class Validation:
    """A gain checked on a scenario sample.

    Attributes
    ----------
    stable_fraction : float
        The fraction of scenarios whose averaged closed loop is Hurwitz.
    worst_abscissa : float
        The largest closed-loop spectral abscissa over the sample (1/s).
    abscissa_quantiles : dict
        ``{"q01", "q50", "q99"}`` of the spectral abscissa (1/s).
    worst_values : dict
        The varied parameters of the worst scenario.
    size : int
    seed : int
    yield_fraction : float
        The fraction meeting every stability figure of the spec: the averaged loop and, where the
        spec computes it, the ripple loop (Floquet).
    n_unstable : int
        Scenarios whose averaged loop is not Hurwitz.
    floquet : dict or None
        With the Floquet figure: ``stable_fraction``, ``n_unstable`` (multiplier >= 1),
        ``n_not_integrated`` (ripple period too long to integrate: not certified, counted as
        failing), ``worst_multiplier`` and ``worst_values``.
    """

    stable_fraction: float
    worst_abscissa: float
    abscissa_quantiles: dict
    worst_values: dict
    size: int
    seed: int
    yield_fraction: float = math.nan
    n_unstable: int = 0
    floquet: dict | None = None

    def to_dict(self) -> dict:
        return {"stable_fraction": self.stable_fraction, "worst_abscissa": self.worst_abscissa,
                "abscissa_quantiles": self.abscissa_quantiles, "worst_values": self.worst_values,
                "size": self.size, "seed": self.seed, "yield": self.yield_fraction, "n_unstable": self.n_unstable,
                "floquet": self.floquet}

    def describe(self, name: str) -> str:
        """One sentence of the validation of the gain called ``name``, from the computed values.

        Examples
        --------
        >>> v = Validation(1.0, -212.7, {}, {}, 500, 3, 0.994, 0, {"stable_fraction": 0.994, "n_unstable": 3,
        ...                "n_not_integrated": 0, "worst_multiplier": 1.52, "worst_values": {}})
        >>> print(v.describe("robust"))  # doctest: +NORMALIZE_WHITESPACE
        validation on 500 independent scenarios (seed 3), robust: yield 99.4000%; averaged model stable
        100.0000% (0 fail), worst spectral abscissa -212.7 1/s; ripple loop stable (Floquet) 99.4000% (3 fail),
        largest multiplier 1.52
        """
        text = (f"validation on {self.size} independent scenarios (seed {self.seed}), {name}: yield "
                f"{self.yield_fraction:.4%}; averaged model stable {self.stable_fraction:.4%} ({self.n_unstable} "
                f"fail), worst spectral abscissa {self.worst_abscissa:.5g} 1/s")
        if self.floquet is not None:
            f = self.floquet
            text += (f"; ripple loop stable (Floquet) {f['stable_fraction']:.4%} ({f['n_unstable']} fail"
                     + (f", {f['n_not_integrated']} not integrated" if f["n_not_integrated"] else "")
                     + f"), largest multiplier {f['worst_multiplier']:.5g}")
        return text


def validate_gain(F, scenarios: ScenarioSet) -> Validation:
    """Closed-loop stability of one gain on every scenario of a sample (batched eigenvalues).

    Where the sample carries ripple data (a spec with the Floquet figure), the ripple loop's
    Floquet multipliers are computed too (:func:`mancal.sweep.figures.floquet_multipliers`) and
    the yield requires both.

    Parameters
    ----------
    F : array_like, shape (m, n)
        State-feedback gain of ``u = F x`` (input units per state unit; A/m, A s/m for a
        motor-bearing).
    scenarios : ScenarioSet
        The sample, from :func:`scenario_set`; ``N`` scenarios.

    Returns
    -------
    Validation
        The fraction of the ``N`` scenarios whose closed loop ``A + B F`` is Hurwitz, the worst
        spectral abscissa and its quantiles (1/s), the worst scenario's parameters, the yield
        over every stability figure of the spec and, with ripple data, the Floquet counts and
        largest multiplier.

    Examples
    --------
    >>> import mancal
    >>> from mancal.sweep.validation import scenario_set, validate_gain
    >>> F = mancal.design(mancal.load_system("prototype"), "pd2p").F
    >>> v = validate_gain(F, scenario_set("prototype-envelope", count=50, seed=2))
    >>> v.stable_fraction, bool(v.worst_abscissa < 0), v.floquet is None
    (1.0, True, True)
    >>> w = validate_gain(F, scenario_set("prototype-envelope-floquet", count=50, seed=2))
    >>> w.yield_fraction == w.floquet["stable_fraction"], w.floquet["worst_multiplier"] > 0
    (True, True)
    """
    F = np.asarray(F, dtype=float)
    Acl = scenarios.A + scenarios.B @ F
    lam = np.linalg.eigvals(Acl)
    absc = lam.real.max(axis=1)
    stable = np.asarray(abscissa_is_hurwitz(absc, Acl), dtype=bool)
    worst = int(np.argmax(absc)) if absc.size else 0
    meets = stable.copy()
    floquet = None
    if scenarios.ripple is not None and absc.size:
        mu = floquet_multipliers(scenarios.A, scenarios.B, F, scenarios.ripple[0], scenarios.ripple[1],
                                 monodromy_scale(scenarios.system.A), scenarios.floquet_tol)
        ok = mu < 1.0  # NaN (not integrated) is not certified
        meets &= ok
        known = np.isfinite(mu)
        k = int(np.flatnonzero(known)[np.argmax(mu[known])]) if known.any() else 0
        floquet = {"stable_fraction": float(np.mean(ok)), "n_unstable": int((known & ~ok).sum()),
                   "n_not_integrated": int((~known).sum()),
                   "worst_multiplier": float(mu[k]) if known.any() else math.nan,
                   "worst_values": {name: float(v[k]) for name, v in scenarios.values.items()}}
    return Validation(stable_fraction=float(np.mean(stable)) if absc.size else math.nan,
                      worst_abscissa=float(absc[worst]) if absc.size else math.nan,
                      abscissa_quantiles={f"q{int(100 * q):02d}": float(np.quantile(absc, q))
                                          for q in (0.01, 0.5, 0.99)} if absc.size else {},
                      worst_values={k: float(v[worst]) for k, v in scenarios.values.items()} if absc.size else {},
                      size=int(absc.size), seed=scenarios.seed,
                      yield_fraction=float(np.mean(meets)) if absc.size else math.nan,
                      n_unstable=int((~stable).sum()), floquet=floquet)
