"""Design results as data: the :class:`Design` frozen dataclass and its JSON form."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.design.cost import GainEvaluation, evaluate_gain

__all__ = ["IterationRecord", "Design", "design_from_gain", "evaluate_gain", "GainEvaluation"]


@dataclass(frozen=True)
class IterationRecord:
    """One iteration of a design algorithm.

    Attributes
    ----------
    iteration : int
        1-based.
    cost : float
        The criterion at the iterate (``tr(P)/n`` or ``x0'Px0``; ``inf`` if the iterate does
        not stabilize).
    step : float
        Size of the change that the stopping rule tests (e.g. spectral norm of ``F_new - F``,
        or ``||(p,d)_new - (p,d)_old||^2``); ``nan`` where there is no previous iterate.
    abscissa : float
        Spectral abscissa of the closed loop at the iterate.
    """

    iteration: int
    cost: float
    step: float
    abscissa: float

    def to_dict(self) -> dict[str, Any]:
        return {"iteration": self.iteration, "cost": _num(self.cost), "step": _num(self.step),
                "abscissa": _num(self.abscissa)}


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def core_dict(design) -> dict[str, Any]:
    """The keys every design result shares in ``mancal design --json``.

    ``law``, ``method``, ``system``, ``F``, ``cost_trace``, ``cost_x0`` (``null`` when infinite
    or absent), ``x0``, ``eigenvalues`` (``[re, im]`` sorted by real then imaginary part),
    ``iterations``, ``converged``, ``stabilizing`` and ``message``; used by :class:`Design` and
    :class:`mancal.nlp.structured.StructuredDesign`.
    """
    ev = np.asarray(design.eigenvalues, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return {
        "law": design.law,
        "method": design.method,
        "system": design.system,
        "F": np.asarray(design.F, dtype=float).tolist(),
        "cost_trace": _num(design.cost_trace),
        "cost_x0": _num(design.cost_x0),
        "x0": None if design.x0 is None else np.asarray(design.x0, dtype=float).tolist(),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in ev],
        "iterations": int(design.iterations),
        "converged": bool(design.converged),
        "stabilizing": bool(design.stabilizing),
        "message": design.message,
    }


@dataclass(frozen=True)
class Design:
    """A static state feedback ``u = F x`` and how it was obtained.

    Attributes
    ----------
    law : str
        ``"lqr"``, ``"lqrd"``, ``"pd2p"`` (or a law added later).
    F : ndarray, shape (m, n)
    cost_trace : float
        ``tr(P)/n``; ``inf`` when ``F`` does not stabilize.
    cost_x0 : float or None
        ``x0' P x0`` when an ``x0`` was given.
    x0 : ndarray, shape (n,), or None
    eigenvalues : ndarray of complex, shape (n,)
        Of ``A + B F``.
    iterations : int
        Iterations performed (0 for a closed-form design).
    converged : bool
        The stopping rule was met (for a closed-form design: always ``True``).
    stabilizing : bool
        ``A + B F`` is Hurwitz.
    history : tuple of IterationRecord
    message : str
        One line saying what happened (e.g. why the iteration stopped).
    p, d : float or None
        The two PD2p gains (``F = [p I, d I]``); ``None`` for other laws.
    method : str
        ``"riccati"`` for LQR, ``"fixed-point"`` for the iterations here.
    system : str
        Name of the system designed for.
    P : ndarray, shape (n, n), or None
        Cost matrix (``None`` when not stabilizing).

    Notes
    -----
    A design *succeeded* (:attr:`ok`) only if it converged **and** stabilizes; a converged but
    non-stabilizing fixed point (SPEC section 5.3) is a failure, and its ``cost_trace`` is
    ``inf``, never the value of the indefinite Lyapunov solution.
    """

    law: str
    F: np.ndarray = field(repr=False)
    cost_trace: float
    cost_x0: float | None
    x0: np.ndarray | None = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    iterations: int
    converged: bool
    stabilizing: bool
    history: tuple[IterationRecord, ...] = field(repr=False, default=())
    message: str = ""
    p: float | None = None
    d: float | None = None
    method: str = "fixed-point"
    system: str = ""
    P: np.ndarray | None = field(repr=False, default=None)

    @property
    def ok(self) -> bool:
        """Converged and stabilizing."""
        return bool(self.converged and self.stabilizing)

    def to_dict(self, history: bool = False) -> dict[str, Any]:
        """Plain-JSON form with the keys of ``mancal design --json``.

        Keys: ``law``, ``method``, ``system``, ``F`` (nested lists), ``cost_trace`` and
        ``cost_x0`` (``null`` when infinite or absent), ``x0``, ``eigenvalues`` (``[re, im]``
        pairs sorted by real then imaginary part), ``iterations``, ``converged``,
        ``stabilizing``, ``message``; ``p`` and ``d`` for pd2p; ``history`` if asked.
        """
        out = core_dict(self)
        if self.law == "pd2p" or self.p is not None or self.d is not None:
            out["p"] = _num(self.p)
            out["d"] = _num(self.d)
        if history:
            out["history"] = [h.to_dict() for h in self.history]
        return out


def design_from_gain(system, F, *, law: str, x0=None, iterations: int = 0, converged: bool = True,
                     history: tuple[IterationRecord, ...] = (), message: str = "", method: str = "fixed-point",
                     p: float | None = None, d: float | None = None) -> Design:
    """Build a :class:`Design` for gain ``F`` by evaluating its cost and spectrum.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
    F : array_like, shape (m, n)
    law, x0, iterations, converged, history, message, method, p, d
        As in :class:`Design`.
    """
    ev = evaluate_gain(system, F, x0)
    return Design(law=law, F=ev.F, cost_trace=ev.cost_trace, cost_x0=ev.cost_x0, x0=ev.x0,
                  eigenvalues=ev.eigenvalues, iterations=int(iterations), converged=bool(converged),
                  stabilizing=ev.stabilizing, history=tuple(history), message=message,
                  p=None if p is None else float(p), d=None if d is None else float(d), method=method,
                  system=str(getattr(system, "name", "")), P=ev.P)
