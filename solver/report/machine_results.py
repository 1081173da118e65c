"""The results of the thesis-to-machine section: one controller on the realistic loop, and all of them.

Examples
--------
>>> from mancal.report.machine_results import MODELS, INITS
>>> MODELS, INITS
(('lti', 'ltp', 'nonlinear'), ('settled', 'zero'))
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["DesignOnLoop", "MachineResults", "MODELS", "INITS", "SAME_CONTROLLER_RTOL", "COST_SUBSTEPS", "Progress"]

Progress = Callable[[str], None]
#: The plant models every design is simulated on.
MODELS: tuple[str, ...] = ("lti", "ltp", "nonlinear")
#: Initial controller states: settled on the first reading, or zero.
INITS: tuple[str, ...] = ("settled", "zero")
#: Output points per sample of the LTI run whose trapezoidal cost cross-checks the exact one
#: (relative quadrature error about 5e-4 with 4 points, 5e-5 with 16 on the prototype).
COST_SUBSTEPS = 16
#: Two designs with discrete gains equal to this relative tolerance are the same controller (two
#: IPOPT solves that reach the same optimum, e.g. with an inactive constraint, agree to ~1e-8).
SAME_CONTROLLER_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class DesignOnLoop:
    """One controller on the realistic loop.

    Attributes
    ----------
    name : str
        ``"PD2p"``, ``"LQR"``, ``"LQRd"`` (thesis) or the spec's name.
    kind : str
        ``"thesis"`` or ``"spec"``.
    controller : Controller
    spectral_radius : float
    stabilizing : bool
    costs : dict
        Per initial controller state: :func:`loop_costs` (``trace``, ``x0``), or ``None``
        when the loop is unstable.
    ratio : dict
        ``costs[init]["x0"] / bound.cost`` per initial state.
    runs : dict
        ``(model, init) -> RealisticResult``.
    sensitivity : SensorSensitivity
        At the sensor point (Hamiltonian-certified).
    state_feedback : MarginsResult or None
        The thesis gain's input sensitivity on the ideal loop (thesis designs only).
    spec : dict or None
        Spec designs: ``constraints`` (list of dicts), ``cost`` (design criterion), ``criterion``,
        ``penalty``, ``sampling``, ``base`` (name of its unconstrained design), ``constrained``,
        ``ok``, ``parameters``.
    same_as : str or None
        Another design with the same controller (its runs are reused).
    """

    name: str
    kind: str
    controller: Any = field(repr=False)
    spectral_radius: float
    stabilizing: bool
    costs: dict = field(repr=False)
    ratio: dict = field(repr=False)
    runs: dict = field(repr=False)
    sensitivity: Any = field(repr=False)
    state_feedback: Any = field(default=None, repr=False)
    spec: dict | None = field(default=None, repr=False)
    same_as: str | None = None

    @property
    def init(self) -> str:
        """The initial controller state the design assumes (``"settled"`` for the thesis's)."""
        return str(self.controller.results.get("initial_controller_state") or "settled")

    def peak(self, model: str, init: str | None = None) -> float | None:
        """``max_t max_k |u_op,k + i_k(t)|`` (A) on ``model``, or ``None`` when not simulated: the
        coil currents that flow (``i`` alone at the centre; the loop's deviations added to the
        operating input on a loaded package)."""
        r = self.runs.get((model, init or self.init))
        return None if r is None else float(np.max(r.max_abs_total_current))

    def within(self, limit: float, init: str | None = None) -> dict[str, bool]:
        """Per model: the simulated run keeps every coil current ``u_op + i`` within ``limit`` and no contact."""
        out = {}
        for m in MODELS:
            r = self.runs.get((m, init or self.init))
            if r is not None:
                out[m] = bool(np.max(r.max_abs_total_current) <= limit and not r.terminated)
        return out


@dataclass(frozen=True, eq=False)
class MachineResults:
    """Everything :func:`compute_machine` computed."""

    system: Any = field(repr=False)
    loop: Any
    x0: np.ndarray = field(repr=False)
    t_end: float
    tau: float
    bound: Any = field(repr=False)
    thesis: tuple[DesignOnLoop, ...] = field(repr=False)
    specs: tuple[DesignOnLoop, ...] = field(repr=False)
    best: str | None
    best_rule: str
    seconds: float
    timings: dict = field(repr=False)

    @property
    def designs(self) -> tuple[DesignOnLoop, ...]:
        """Thesis designs, then spec designs."""
        return self.thesis + self.specs

    def get(self, name: str) -> DesignOnLoop:
        """The design called ``name``."""
        for d in self.designs:
            if d.name == name:
                return d
        raise ArgumentError(f"no design {name!r}; designs: {', '.join(d.name for d in self.designs)}")
