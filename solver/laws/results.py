"""Design results as data: one frozen :class:`Design` for every law and method, and its JSON.

Every design -- ``lqr`` (Riccati), the fixed points of ``lqrd`` and ``pd2p``, and the
structured NLPs (``nlp-reduced``, ``nlp``) of any law -- returns a :class:`Design` with the
same attributes and the same :meth:`Design.to_dict` keys; what does not apply to a law or
method is ``None`` (``null`` in JSON), never missing. Its iteration history is a tuple of
:class:`IterationRecord`, whatever the algorithm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mancal.laws.cost import GainEvaluation, evaluate_gain

if TYPE_CHECKING:  # the certificate types live in the NLP layer, which imports this module
    from mancal.nlp.certificate import Certificate, GlobalCheck

__all__ = ["IterationRecord", "Design", "design_from_gain", "evaluate_gain", "GainEvaluation", "JSON_KEYS"]

#: Keys of :meth:`Design.to_dict` (without ``history``), in order; every design has all of them.
JSON_KEYS = (
    "law", "method", "system", "F", "cost_trace", "cost_x0", "x0", "eigenvalues", "iterations",
    "converged", "stabilizing", "message", "optimal", "suboptimality", "structure", "criterion",
    "parameters", "theta", "cost", "cost_lambda_max", "p", "d", "channel_gains", "gradient",
    "gradient_norm", "stationarity", "hessian_eigenvalues", "second_order", "spectral_abscissa",
    "time_s", "projection_residual", "stabilization", "global_check", "start_gain_only",
)

# Keys of Design.to_dict that describe the gain; null when no gain was reached (start_gain_only).
_OF_THE_GAIN = ("F", "cost_trace", "cost_x0", "cost", "cost_lambda_max", "p", "d", "channel_gains", "theta",
                "parameters", "gradient", "gradient_norm", "stationarity", "hessian_eigenvalues", "second_order",
                "spectral_abscissa", "suboptimality", "global_check")

# Structures whose gains are one (position, velocity) pair per channel.
_PD_STRUCTURES = ("decentralized", "pd2p")


@dataclass(frozen=True)
class IterationRecord:
    """One iteration of a design algorithm (fixed point or Newton).

    Attributes
    ----------
    iteration : int
        1-based; record ``k`` describes the iterate that iteration ``k`` starts from.
    cost : float
        The method's criterion at that iterate, physical units (``x0'Px0`` for the lqrd
        fixed point, ``tr(P)/n`` for pd2p, the chosen criterion for the NLPs); ``inf`` if the
        iterate does not stabilize.
    step : float
        Size of the update made by iteration ``k``: ``||F_new - F||_2`` (lqrd),
        ``||(p,d)_new - (p,d)_old||^2`` (pd2p; ``nan`` for ``k = 1``), the accepted
        line-search step length (Newton; ``nan`` where no step was taken).
    abscissa : float
        Spectral abscissa of ``A + B F`` at the iterate (1/s); ``nan`` where the method does
        not record it.
    stationarity : float
        Relative stationarity ``||grad J|| ||theta|| / J`` at the iterate (dimensionless);
        ``nan`` where the method does not compute a gradient (the fixed points).

    Examples
    --------
    >>> from mancal import IterationRecord
    >>> IterationRecord(1, 3.9, float("nan"), -0.4).to_dict()
    {'iteration': 1, 'cost': 3.9, 'step': None, 'abscissa': -0.4, 'stationarity': None}
    """

    iteration: int
    cost: float
    step: float
    abscissa: float
    stationarity: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form; non-finite numbers become ``None``."""
        return {"iteration": int(self.iteration), "cost": _num(self.cost), "step": _num(self.step),
                "abscissa": _num(self.abscissa), "stationarity": _num(self.stationarity)}


def _num(x: float | None) -> float | None:
    """A finite float, or ``None`` for ``None``, ``inf`` and ``nan`` (JSON has neither)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _floats(a) -> list[float] | None:
    return None if a is None else [float(v) for v in np.asarray(a, dtype=float).ravel()]


@dataclass(frozen=True)
class Design:
    """A static state feedback ``u = F x`` and how it was obtained -- for every law and method.

    Attributes
    ----------
    law : str
        ``"lqr"``, ``"lqrd"``, ``"pd2p"`` or ``"structured"``.
    F : ndarray, shape (m, n)
        The gain (input units per state unit; on the prototype A/m and A s/m).
    cost_trace : float
        ``tr(P)/n``; ``inf`` when ``F`` does not stabilize.
    cost_x0 : float or None
        ``x0' P x0`` when an ``x0`` was given (``inf`` when not stabilizing).
    x0 : ndarray, shape (n,), or None
    eigenvalues : ndarray of complex, shape (n,)
        Of ``A + B F`` (1/s).
    iterations : int
        Iterations performed (0 for a closed-form design).
    converged : bool
        The method's stopping rule was met (for a closed-form design: always ``True``; for
        the NLPs also confirmed by the certificate's relative stationarity ``<= tol``). It
        says the iteration stopped as asked, not that the gain is optimal: see ``optimal``.
    stabilizing : bool
        ``A + B F`` is Hurwitz.
    history : tuple of IterationRecord
    message : str
        What happened, starting with the verdict (converged and certified optimal; stopping
        rule met but *not* certified optimal; not converged) and saying why.
    method : str
        ``"riccati"``, ``"fixed-point"``, ``"nlp-reduced"`` or ``"nlp"`` (the method that
        produced the gain).
    system : str
        Name of the system designed for.
    P : ndarray, shape (n, n), or None
        Cost matrix (``None`` when not stabilizing).
    structure : str or None
        Name of the gain structure (``"decentralized"``, ``"pd2p"``, a preset or file name,
        ``"mask"`` for an lqrd mask); ``None`` for lqr.
    parameter_names : tuple of str
        One per entry of ``theta`` (``("p", "d")`` for pd2p, ``p1..pm, d1..dm`` for
        decentralized); empty without a structure.
    theta : ndarray, shape (k,), or None
        Structure parameters, ``F = F0 + sum_k theta_k E_k`` (physical units).
    criterion : str or None
        ``"trace"`` (``tr(P W)``, default ``W = I/n``), ``"x0"`` or ``"lambda_max"``; ``None``
        for lqr, whose gain minimizes every one of them.
    cost : float or None
        The criterion's value (``inf`` when not stabilizing).
    cost_lambda_max : float or None
        ``lambda_max(P)`` for the ``lambda_max`` criterion.
    certificate : Certificate or None
        Gradient, relative stationarity and reduced Hessian at ``theta``
        (:class:`mancal.nlp.certificate.Certificate`); ``None`` for lqr, a non-stabilizing
        gain, or a fixed point called outside :func:`mancal.design`.
    global_check : GlobalCheck or None
        Grid search of the stabilizing set for other minima (two-parameter structures).
    optimal : bool or None
        The certificate's verdict: converged (so never ``True`` beside "not converged"),
        stabilizing, reduced Hessian positive definite, ``suboptimality <= 1e-8`` and not
        beaten in the global check (when one ran). ``True`` for lqr (the Riccati gain is the global optimum); ``None``
        when no certificate was computed.
    suboptimality : float or None
        ``g' H^-1 g / (2 J)``: the relative cost decrease a Newton step predicts from here,
        an estimate of the distance to the local minimum in cost (meaningful when the
        Hessian is positive definite; ``inf`` when it is not).
    stabilization : dict or None
        NLPs: ``needed``, ``success``, ``iterations``, ``shifts`` (1/s), ``message``.
    projection_residual : float or None
        Frobenius residual of projecting a full ``init`` gain onto the structure.
    time_s : float or None
        Wall time of the design (s), not counting the certificate and the global check.
    scaling : dict or None
        NLPs: ``omega0``, ``sigma_u``, ``state_scale`` used internally.
    start_gain_only : bool
        The method stopped before its first update (a breakdown on the first iteration): ``F``
        is the gain it started from (the LQR gain by default), kept for reference and never a
        result of ``law``. Such a design is never :attr:`ok`, and :meth:`to_dict` reports no
        gain (``F``, the costs, the certificate ``null``; ``eigenvalues`` empty;
        ``stabilizing`` false).

    Notes
    -----
    A design *succeeded* (:attr:`ok`) only if it converged **and** stabilizes; a converged but
    non-stabilizing fixed point (SPEC section 5.3) is a failure, and its ``cost_trace`` is
    ``inf``, never the value of the indefinite Lyapunov solution. Whether the gain is the
    optimum is :attr:`optimal`.

    Examples
    --------
    >>> import mancal
    >>> system = mancal.load_system("academic")
    >>> r = mancal.design(system, "pd2p", method="fixed-point")
    >>> r.ok, r.optimal, round(r.p, 4), round(r.d, 4)
    (True, True, -3.6959, -4.3791)
    >>> r.channel_gains.shape
    (2, 2)
    >>> sorted(r.to_dict()) == sorted(mancal.design(system, "lqr").to_dict())
    True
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
    method: str = "fixed-point"
    system: str = ""
    P: np.ndarray | None = field(repr=False, default=None)
    structure: str | None = None
    parameter_names: tuple[str, ...] = ()
    theta: np.ndarray | None = None
    criterion: str | None = None
    cost: float | None = None
    cost_lambda_max: float | None = None
    certificate: Certificate | None = field(repr=False, default=None)
    global_check: GlobalCheck | None = field(repr=False, default=None)
    optimal: bool | None = None
    suboptimality: float | None = None
    stabilization: dict | None = field(repr=False, default=None)
    projection_residual: float | None = None
    time_s: float | None = None
    scaling: dict | None = field(repr=False, default=None)
    start_gain_only: bool = False

    def __post_init__(self) -> None:
        # One verdict: a design that did not converge, does not stabilize or never left its
        # starting gain is never also "optimal", whatever a certificate at its last iterate says.
        if self.optimal and not (self.converged and self.stabilizing and not self.start_gain_only):
            object.__setattr__(self, "optimal", False)
        if self.start_gain_only and self.converged:
            object.__setattr__(self, "converged", False)

    @property
    def ok(self) -> bool:
        """Converged and stabilizing."""
        return bool(self.converged and self.stabilizing)

    @property
    def p(self) -> float | None:
        """Proportional gain of a ``pd2p`` design (``F = [p I, d I]``); ``None`` otherwise."""
        return float(self.theta[0]) if self.structure == "pd2p" and self.theta is not None else None

    @property
    def d(self) -> float | None:
        """Derivative gain of a ``pd2p`` design (``F = [p I, d I]``); ``None`` otherwise."""
        return float(self.theta[1]) if self.structure == "pd2p" and self.theta is not None else None

    @property
    def channel_gains(self) -> np.ndarray | None:
        """``(p_i, d_i)`` of each channel, shape (m, 2), for the decentralized and pd2p structures.

        Row ``i`` is ``(F[i, i], F[i, n/2 + i])``: what input ``i`` applies per unit of its own
        position and velocity. ``None`` for other structures (and when no structured gain
        was reached).
        """
        if self.structure not in _PD_STRUCTURES or self.theta is None:
            return None
        F = np.asarray(self.F, dtype=float)
        m, n = F.shape
        idx = np.arange(m)
        return np.column_stack([F[idx, idx], F[idx, n // 2 + idx]])

    @property
    def parameters(self) -> dict[str, float] | None:
        """``{name: value}`` of the structure parameters; ``None`` without a structure."""
        if self.theta is None:
            return None
        return dict(zip(self.parameter_names, map(float, self.theta)))

    @property
    def spectral_abscissa(self) -> float:
        """``max Re eig(A + B F)`` (1/s)."""
        return float(np.max(np.asarray(self.eigenvalues).real))

    # The certificate's numbers, flat (as ``mancal design --json`` prints them).
    @property
    def gradient(self) -> np.ndarray | None:
        """Projected gradient ``<dJ/dF, E_k>``, shape (k,); ``None`` without a certificate."""
        return None if self.certificate is None else self.certificate.gradient

    @property
    def gradient_norm(self) -> float | None:
        """``||gradient||``; ``None`` without a certificate."""
        return None if self.certificate is None else float(self.certificate.gradient_norm)

    @property
    def stationarity(self) -> float | None:
        """Relative stationarity ``||grad J|| ||theta|| / J``; ``None`` without a certificate."""
        return None if self.certificate is None else float(self.certificate.stationarity)

    @property
    def hessian_eigenvalues(self) -> np.ndarray | None:
        """Eigenvalues of the reduced Hessian (ascending); ``None`` without a certificate."""
        return None if self.certificate is None else self.certificate.hessian_eigenvalues

    @property
    def second_order(self) -> bool | None:
        """Reduced Hessian positive definite; ``None`` without a certificate."""
        return None if self.certificate is None else bool(self.certificate.positive_definite)

    def to_dict(self, history: bool = False) -> dict[str, Any]:
        """Plain-JSON form: the keys :data:`JSON_KEYS` (plus ``history`` if asked), always all.

        ``F`` is nested lists, ``eigenvalues`` ``[re, im]`` pairs sorted by real then imaginary
        part, ``parameters`` ``{name: value}``, ``channel_gains`` ``[[p_i, d_i], ...]``,
        ``global_check`` an object; non-finite numbers and what does not apply are ``null``.

        Examples
        --------
        >>> import json, mancal
        >>> d = mancal.design(mancal.load_system("academic"), "lqr").to_dict()
        >>> d["law"], d["p"], d["optimal"], d["structure"]
        ('lqr', None, True, None)
        >>> json.loads(json.dumps(d)) == d
        True
        """
        ev = np.asarray(self.eigenvalues, dtype=complex)
        ev = ev[np.lexsort((ev.imag, ev.real))]
        cg = self.channel_gains
        out: dict[str, Any] = {
            "law": self.law,
            "method": self.method,
            "system": self.system,
            "F": np.asarray(self.F, dtype=float).tolist(),
            "cost_trace": _num(self.cost_trace),
            "cost_x0": _num(self.cost_x0),
            "x0": None if self.x0 is None else np.asarray(self.x0, dtype=float).tolist(),
            "eigenvalues": [[float(z.real), float(z.imag)] for z in ev],
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "stabilizing": bool(self.stabilizing),
            "message": self.message,
            "optimal": None if self.optimal is None else bool(self.optimal),
            "suboptimality": _num(self.suboptimality),
            "structure": self.structure,
            "criterion": self.criterion,
            "parameters": self.parameters,
            "theta": _floats(self.theta),
            "cost": _num(self.cost),
            "cost_lambda_max": _num(self.cost_lambda_max),
            "p": _num(self.p),
            "d": _num(self.d),
            "channel_gains": None if cg is None else cg.tolist(),
            "gradient": _floats(self.gradient),
            "gradient_norm": _num(self.gradient_norm),
            "stationarity": _num(self.stationarity),
            "hessian_eigenvalues": _floats(self.hessian_eigenvalues),
            "second_order": self.second_order,
            "spectral_abscissa": _num(self.spectral_abscissa),
            "time_s": _num(self.time_s),
            "projection_residual": _num(self.projection_residual),
            "stabilization": None if self.stabilization is None else
            {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.stabilization.items()},
            "global_check": None if self.global_check is None else self.global_check.to_dict(),
            "start_gain_only": bool(self.start_gain_only),
        }
        if self.start_gain_only:
            # No gain of this design exists: the start gain's numbers are not reported as its own.
            out.update({k: None for k in _OF_THE_GAIN}, eigenvalues=[], stabilizing=False)
        if history:
            out["history"] = [h.to_dict() for h in self.history]
        return out


def design_from_gain(system, F, /, *, law: str, x0=None, iterations: int = 0, converged: bool = True,
                     history: tuple[IterationRecord, ...] = (), message: str = "", method: str = "fixed-point",
                     p: float | None = None, d: float | None = None, **fields: Any) -> Design:
    """Build a :class:`Design` for gain ``F`` by evaluating its cost and spectrum.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    F : array_like, shape (m, n)
        The gain of ``u = F x`` (input units per state unit).
    law, x0, iterations, converged, history, message, method
        As in :class:`Design`.
    p, d : float, optional
        PD2p gains: shorthand for ``structure="pd2p"``, ``parameter_names=("p", "d")``,
        ``theta=(p, d)``.
    **fields
        Other :class:`Design` fields (``structure``, ``theta``, ``criterion``, ...). When
        ``criterion`` is given and ``cost`` is not, ``cost`` is set from the evaluation for
        ``trace`` (with ``W = I/n``) and ``x0``.

    Returns
    -------
    Design
        ``system`` is the system's name (``""`` for a tuple) unless ``system=`` is given in
        ``fields`` (``system`` and ``F`` are positional-only, so a field may share the name).

    Examples
    --------
    >>> import mancal
    >>> from mancal.laws.results import design_from_gain
    >>> from mancal.laws.pd2p import pd2p_gain
    >>> r = design_from_gain(mancal.load_system("academic"), pd2p_gain(-4.0, -4.5, 4), law="pd2p", p=-4.0, d=-4.5)
    >>> r.stabilizing, r.p, round(r.cost_trace, 4)
    (True, -4.0, 3.8618)
    """
    ev = evaluate_gain(system, F, x0)
    if p is not None or d is not None:
        if p is None or d is None:
            raise TypeError("design_from_gain: give both p and d, or neither")
        fields.setdefault("structure", "pd2p")
        fields.setdefault("parameter_names", ("p", "d"))
        fields.setdefault("theta", np.array([float(p), float(d)]))
    if "theta" in fields and fields["theta"] is not None:
        fields["theta"] = np.asarray(fields["theta"], dtype=float)
    crit = fields.get("criterion")
    if crit is not None and fields.get("cost") is None:
        fields["cost"] = {"trace": ev.cost_trace, "x0": ev.cost_x0}.get(crit)
    fields.setdefault("system", str(getattr(system, "name", "")))
    return Design(law=law, F=ev.F, cost_trace=ev.cost_trace, cost_x0=ev.cost_x0, x0=ev.x0,
                  eigenvalues=ev.eigenvalues, iterations=int(iterations), converged=bool(converged),
                  stabilizing=ev.stabilizing, history=tuple(history), message=message, method=method,
                  P=ev.P, **fields)
