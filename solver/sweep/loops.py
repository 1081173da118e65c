"""Sweeping a controller file: the realistic loop of a fixed (dynamic, output-feedback) controller, batched.

A controller file (:mod:`mancal.loop.controller`) carries its loop -- sensor and amplifier
dynamics and, for a digital controller, the sampling period and computation delay. Its linear
closed loop on the nominal system is :func:`mancal.loop.controller.controller_loop`. Across
scenarios only the mechanical model ``A``, ``B`` changes, and it enters that loop in two places:

continuous controller
    the closed-loop matrix ``Abar + Bbar K Cbar`` has the rows of the mechanical states equal to
    ``[A, B, 0, ...]`` (the force comes from the amplifier's current state; no feedback acts on
    those rows directly), so each scenario's closed loop is the nominal one with that block
    replaced;
sampled (digital) controller
    the zero-order-hold discretization ``Ad = expm(Ap Ts)``, ``Bd = int expm(Ap s) ds Bp`` of the
    realistic plant ``Ap`` (whose mechanical block holds ``A``, ``B``) enters the sampled plant;
    each scenario's ``Ad``, ``Bd`` come from one batched matrix exponential of
    ``[[Ap, Bp], [0, 0]] Ts`` and replace the nominal ones.

With a voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) the coil's own
rows of the realistic plant (``L i' = Kp (g u - i) + Ki xi - R i - k_e z_b'``) hold the coil
figures ``L``, ``R``, ``k_e`` and the PI gains that follow from them
(:func:`mancal.loop.plant.coil_figures`): each scenario's rows are those of its own system,
``system.with_parameters(...)`` at the scenario's values (a sweep over ``a.coil_resistance``
changes ``R`` there), not the nominal ones.

Both layouts are checked on the nominal loop when the template is built (so a change in
:mod:`mancal.loop` cannot silently give wrong figures), and the tests compare scenarios with
:func:`~mancal.loop.controller.controller_loop` on ``system.with_parameters(...)``.

Figures: ``spectral_abscissa`` (for a sampled loop the equivalent ``log(rho) / Ts`` of its
spectral radius ``rho``, also reported as ``spectral_radius``) and ``stable``; the cost and the
other figures of a state feedback are not defined here.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> s = mancal.load_system("prototype")
>>> tpl = loop_template(s, ctl)
>>> out = loop_figures(s.A[None], s.B[None], tpl)
>>> tpl.sampled, bool(out["stable"][0]), round(float(out["spectral_radius"][0]), 3)
(True, True, 0.983)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mancal.errors import NumericalError
from mancal.linalg.stability import abscissa_is_hurwitz
from mancal.loop.controller import controller_loop
from mancal.loop.elements import VoltageAmplifierSpec
from mancal.loop.plant import realistic_plant

__all__ = ["LoopTemplate", "loop_template", "loop_figures"]


@dataclass(frozen=True, eq=False)
class LoopTemplate:
    """The nominal closed loop of a controller and where the mechanical model enters it.

    Attributes
    ----------
    sampled : bool
    n, m : int
        Mechanical states and inputs.
    Acl : ndarray
        Continuous: the nominal closed loop ``Abar + Bbar K Cbar``. Sampled: ``Abar``.
    Bbar_KC : ndarray or None
        Sampled: ``K Cbar`` (the closed loop is ``Abar + Bbar K Cbar``).
    Bbar : ndarray or None
    Ap : ndarray or None
        Sampled: the nominal realistic plant (mechanical block replaced per scenario).
    Bp : ndarray or None
    Ts : float or None
    N : int
        Realistic plant states.
    delay_cols : slice or None
        Sampled with delay: the columns of ``Abar`` that hold ``Bd``; ``None``: ``Bd`` is in
        ``Bbar[:N, :m]``.
    K : ndarray
        The controller's SOF gain (continuous or discrete).
    KC : ndarray or None
        A continuous loop with a voltage amplifier: the command rows of ``K Cbar``, (m, nbar)
        (the coil rows of the closed loop are the plant's coil rows plus ``Bp[coil rows] KC``).
    system : mancal.System or None
        With a voltage amplifier: the nominal system, whose ``with_parameters`` gives each
        scenario's coil rows.
    loop_spec : mancal.loop.elements.LoopSpec or None
        With a voltage amplifier: the controller's loop.
    """

    sampled: bool
    n: int
    m: int
    Acl: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    N: int = 0
    Bbar_KC: np.ndarray | None = field(default=None, repr=False)
    Bbar: np.ndarray | None = field(default=None, repr=False)
    Ap: np.ndarray | None = field(default=None, repr=False)
    Bp: np.ndarray | None = field(default=None, repr=False)
    Ts: float | None = None
    delay_cols: slice | None = None
    KC: np.ndarray | None = field(default=None, repr=False)
    system: Any = field(default=None, repr=False)
    loop_spec: Any = field(default=None, repr=False)

    @property
    def voltage(self) -> bool:
        """Whether the loop's amplifier is a voltage amplifier (coil rows per scenario)."""
        return self.loop_spec is not None

    @property
    def coil_rows(self) -> slice:
        """The coil-current rows of the realistic plant (``n .. n + m``)."""
        return slice(self.n, self.n + self.m)


def _zoh(Ap: np.ndarray, Bp: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Batched ZOH: ``Ad`` (K, N, N), ``Bd`` (K, N, m) of a stack ``Ap`` (K, N, N) and ``Bp``
    (one (N, m), or a stack (K, N, m))."""
    from scipy.linalg import expm

    K, N = Ap.shape[0], Ap.shape[-1]
    m = Bp.shape[-1]
    M = np.zeros((K, N + m, N + m))
    M[:, :N, :N] = Ap * Ts
    M[:, :N, N:] = Bp * Ts
    E = expm(M)
    return E[:, :N, :N], E[:, :N, N:]


def loop_template(system: Any, controller: Any) -> LoopTemplate:
    """Build the :class:`LoopTemplate` of ``controller`` on the nominal ``system``.

    Parameters
    ----------
    system : mancal.System
        The nominal plant (``n`` mechanical states, ``m`` inputs).
    controller : mancal.loop.controller.Controller
        The controller, continuous or sampled, with its loop spec.

    Returns
    -------
    LoopTemplate
        The nominal closed loop (continuous) or sampled loop matrices, the controller's gain and
        where each scenario's mechanical ``A``, ``B`` go in them.

    Raises
    ------
    ArgumentError
        The controller does not fit the system (from :func:`~mancal.loop.controller.controller_loop`).
    NumericalError
        The loop's layout is not the one this module relies on (checked on the nominal loop).

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> tpl = loop_template(mancal.load_system("prototype"), ctl)
    >>> tpl.sampled, tpl.n, tpl.m, tpl.N
    (True, 8, 4, 16)
    """
    cl = controller_loop(system, controller)
    plant, loop, K = cl.plant, cl.loop, np.asarray(cl.K, dtype=float)
    n, m = plant.n, plant.m
    A, B = np.asarray(system.A, dtype=float), np.asarray(system.B, dtype=float)
    volt = _voltage_fields(system, controller, plant)
    if cl.Ts is None:
        Acl = loop.Abar + loop.Bbar @ K @ loop.Cbar
        if not (np.array_equal(Acl[:n, :n], A) and np.array_equal(Acl[:n, n:n + m], B)
                and not np.any(loop.Bbar[:n])):
            raise NumericalError("the realistic loop's mechanical rows are not [A, B, 0]: mancal.sweep cannot "
                                 "re-use it across scenarios (a change in mancal.loop?)")
        KC = None
        if volt:
            KC = (K @ loop.Cbar)[:m]            # the command u: the first m outputs of the controller
            rows = slice(n, n + m)
            if not np.allclose(Acl[rows], _pad(plant.A[rows], Acl.shape[1]) + plant.B[rows] @ KC, rtol=1e-12,
                               atol=1e-12 * float(np.max(np.abs(Acl[rows])))):
                raise NumericalError("the continuous loop's coil rows are not the plant's plus Bp K Cbar: "
                                     "mancal.sweep cannot re-use them across scenarios (a change in mancal.loop?)")
        return LoopTemplate(sampled=False, n=n, m=m, Acl=Acl, K=K, N=plant.N, KC=KC, **volt)
    Ts = float(cl.Ts)
    Ap, Bp, N = np.asarray(plant.A, dtype=float), np.asarray(plant.B, dtype=float), plant.N
    Ad, Bd = _zoh(Ap[None], Bp, Ts)
    Abar, Bbar = np.asarray(loop.Abar, dtype=float), np.asarray(loop.Bbar, dtype=float)
    d = int(controller.discrete.delay_samples) if getattr(controller, "discrete", None) is not None else 0
    Nd = loop.Nd
    cols = slice(N + (d - 1) * m, Nd) if d > 0 else None
    held = Abar[:N, cols] if cols is not None else Bbar[:N, :m]
    scale = max(1.0, float(np.max(np.abs(Ad))))
    if not (np.allclose(Abar[:N, :N], Ad[0], rtol=1e-9, atol=1e-12 * scale)
            and np.allclose(held, Bd[0], rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(Bd)))))):
        raise NumericalError("the sampled loop's ZOH blocks are not where mancal.sweep expects them "
                             "(a change in mancal.loop.sampled?)")
    return LoopTemplate(sampled=True, n=n, m=m, Acl=Abar, K=K, N=N, Bbar_KC=K @ loop.Cbar, Bbar=Bbar, Ap=Ap,
                        Bp=Bp, Ts=Ts, delay_cols=cols, **volt)


def _pad(rows: np.ndarray, width: int) -> np.ndarray:
    """Plant rows (..., r, N) widened with zeros to the loop's ``width`` columns."""
    out = np.zeros(rows.shape[:-1] + (width,))
    out[..., :rows.shape[-1]] = rows
    return out


def _voltage_fields(system: Any, controller: Any, plant: Any) -> dict[str, Any]:
    """The template's fields of a voltage amplifier (``system``, ``loop_spec``; none for a
    current amplifier), once the nominal plant's coil rows are those :func:`_coil_rows` rebuilds."""
    spec = controller.loop
    if not isinstance(spec.amplifier, VoltageAmplifierSpec):
        return {}
    again = realistic_plant(system, spec)
    if not (np.array_equal(again.A, plant.A) and np.array_equal(again.B, plant.B)):
        raise NumericalError("the controller's realistic plant is not realistic_plant(system, loop): mancal.sweep "
                             "cannot rebuild its coil rows per scenario (a change in mancal.loop?)")
    return {"system": system, "loop_spec": spec}


def _coil_rows(tpl: LoopTemplate, values: Mapping[str, np.ndarray] | None,
               valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each scenario's coil rows ``Ap[rows]`` (K, m, N) and ``Bp[rows]`` (K, m, m): of the realistic
    plant of ``system.with_parameters(**values[k])`` (the nominal rows without ``values``, and
    for an invalid scenario)."""
    nominal = realistic_plant(tpl.system, tpl.loop_spec)
    rows = tpl.coil_rows
    K = valid.shape[0]
    RA = np.broadcast_to(nominal.A[rows], (K,) + nominal.A[rows].shape).copy()
    RB = np.broadcast_to(nominal.B[rows], (K,) + nominal.B[rows].shape).copy()
    if not values:
        return RA, RB
    for k in np.flatnonzero(valid):
        plant = realistic_plant(tpl.system.with_parameters(**{name: float(v[k]) for name, v in values.items()}),
                                tpl.loop_spec)
        RA[k], RB[k] = plant.A[rows], plant.B[rows]
    return RA, RB


def loop_figures(A: np.ndarray, B: np.ndarray, tpl: LoopTemplate,
                 values: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Stability figures of the controller's loop on a stack of plants ``A`` (K, n, n), ``B`` (K, n, m).

    Parameters
    ----------
    A : ndarray, shape (K, n, n)
        Mechanical state matrices of the scenarios (non-finite: invalid).
    B : ndarray, shape (K, n, m)
        Their input matrices.
    tpl : LoopTemplate
        The nominal loop (:func:`loop_template`).
    values : mapping of str to ndarray of shape (K,), optional
        The scenarios' parameter values (SI): with a voltage amplifier each scenario's coil rows
        are its own system's (``None``: the nominal coil rows; ignored for a current amplifier).

    Returns
    -------
    dict of ndarray, each shape (K,)
        ``valid``, ``spectral_abscissa`` (1/s; sampled: ``log(rho)/Ts``), ``stable`` and, for a
        sampled loop, ``spectral_radius``.

    Examples
    --------
    The nominal prototype and an invalid (non-finite) scenario:

    >>> import numpy as np, mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> proto = mancal.load_system("prototype")
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> f = loop_figures(np.stack([proto.A, np.full_like(proto.A, np.nan)]), np.stack([proto.B] * 2),
    ...                  loop_template(proto, ctl))
    >>> f["valid"].tolist(), f["stable"].tolist(), bool(f["spectral_radius"][0] < 1)
    ([True, False], [True, False], True)
    """
    Kn, n, m = A.shape[0], tpl.n, tpl.m
    valid = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    A = np.where(valid[:, None, None], A, 0.0)
    B = np.where(valid[:, None, None], B, 0.0)
    RA, RB = _coil_rows(tpl, values, valid) if tpl.voltage else (None, None)
    rows = tpl.coil_rows
    if not tpl.sampled:
        Acl = np.broadcast_to(tpl.Acl, (Kn,) + tpl.Acl.shape).copy()
        Acl[:, :n, :n] = A
        Acl[:, :n, n:n + m] = B
        if RA is not None and RB is not None:
            Acl[:, rows] = _pad(RA, Acl.shape[-1]) + RB @ tpl.KC
        alpha = np.linalg.eigvals(Acl).real.max(axis=1)
        stable = abscissa_is_hurwitz(alpha, Acl) & valid
        return {"valid": valid, "spectral_abscissa": np.where(valid, alpha, np.nan), "stable": stable}
    assert tpl.Ap is not None and tpl.Bp is not None and tpl.Bbar is not None and tpl.Bbar_KC is not None
    N, Ts = tpl.N, float(tpl.Ts or math.nan)
    Ap = np.broadcast_to(tpl.Ap, (Kn,) + tpl.Ap.shape).copy()
    Bp = tpl.Bp
    if RA is not None and RB is not None:
        Ap[:, rows] = RA
        Bp = np.broadcast_to(tpl.Bp, (Kn,) + tpl.Bp.shape).copy()
        Bp[:, rows] = RB
    Ap[:, :n, :n] = A
    Ap[:, :n, n:n + m] = B
    Ad, Bd = _zoh(Ap, Bp, Ts)
    Abar = np.broadcast_to(tpl.Acl, (Kn,) + tpl.Acl.shape).copy()
    Bbar = np.broadcast_to(tpl.Bbar, (Kn,) + tpl.Bbar.shape).copy()
    Abar[:, :N, :N] = Ad
    if tpl.delay_cols is not None:
        Abar[:, :N, tpl.delay_cols] = Bd
    else:
        Bbar[:, :N, :m] = Bd
    Phi = Abar + Bbar @ tpl.Bbar_KC
    rho = np.abs(np.linalg.eigvals(Phi)).max(axis=1)
    with np.errstate(divide="ignore"):
        alpha = np.log(rho) / Ts
    stable = valid & (rho < 1.0)
    return {"valid": valid, "spectral_abscissa": np.where(valid, alpha, np.nan), "stable": stable,
            "spectral_radius": np.where(valid, rho, np.nan)}
