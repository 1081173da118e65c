"""The sampled LTP loop started at every ripple phase: a grid of start phases with the exact
derivative of the response in the phase, so a limit holds between the grid points too.

A machine does not choose the phase of the ``2 w`` ripple at which a disturbance finds it: the
response from ``x0`` at start time ``t0`` is ``x_k(t0)``, periodic in ``t0`` with the ripple's
period ``P = pi / w``. On a grid ``t0_j = j P / n`` (spacing ``Delta = P / n``) every ``t0`` is
within ``Delta / 2`` of a grid point, and for each sample ``k``::

    |y_k(t0)| <= |y_k(t0_j)| + (Delta / 2) |y_k'(t0_j)| + (Delta^2 / 8) max |y_k''|

(Taylor's theorem, ``y_k = c' x_k``, ``'`` the derivative in ``t0``). The rows
``y_k(t0_j) +- (Delta / 2) y_k'(t0_j)`` in ``[-limit, limit]`` (both signs: together they bound
``|y| + (Delta / 2) |y'|``, smooth in ``theta``) hold the first-order part, the Lipschitz
margin from the derivative at the grid point; the second-order remainder, ``(pi / n)^2 / 2``
of the ripple's share of ``y_k`` (under 2 % of it at ``n = 16``), is checked after the design
on a finer grid (:meth:`PeriodicPhaseGrid.peaks`). The derivative ``s_k = dx_k / dt0`` follows
the loop: with ``G_k = dF_k / dt0 = dAbar_k + dBbar_k K Cbar`` (the blocks' phase derivatives,
:func:`mancal.loop.periodic.phase_derivative`), ``s_{k+1} = F_k s_k + G_k x_k``, ``s_0 = 0``
(the state at the start is ``x0`` whatever the phase). The stacked recursion of ``[x; s]`` is
affine in ``theta`` again, so its exact ``theta`` derivatives come from the same forward
sensitivities (:func:`mancal.loop.periodic.ltv_response`).

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> from mancal.loop.phase_grid import periodic_phase_grid, ripple_period
>>> s = mancal.load_system("prototype")
>>> g = periodic_phase_grid(realistic_plant(s), s, None, phases=4, nk=4, steps=3)
>>> round(ripple_period(s) * 1e3, 4), g.samples, [round(float(t) * 1e3, 4) for t in g.phases]
(4.1667, 32, [0.0, 1.0417, 2.0833, 3.125])
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError
from mancal.loop.augment import ControllerParametrization
from mancal.loop.elements import DigitalSpec
from mancal.loop.periodic import (PeriodicAugmented, PeriodicResponse, periodic_augment,
                                  periodic_sampled_plant)

__all__ = ["ripple_period", "PeriodicPhaseGrid", "periodic_phase_grid"]


def ripple_period(system: Any) -> float:
    """The period (s) of the time-periodic model's ripple: ``pi / w`` for a motor-bearing (the
    ``2 w`` ripple of the control gain), else the model package's ``period``.

    Raises
    ------
    ArgumentError
        The system has no time-periodic model.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.phase_grid import ripple_period
    >>> round(ripple_period(mancal.load_system("prototype")) * 1e3, 4)
    4.1667
    """
    plant = getattr(system, "plant", None)
    period = None
    if plant is not None:
        try:
            period = getattr(plant, "period", None)
        except Exception:  # a model package without a time-periodic model
            period = None
    if period is None and getattr(system, "is_physical", False):
        period = math.pi / float(system.parameters.w)
    if period is None or not (math.isfinite(float(period)) and float(period) > 0):
        raise ArgumentError(f"system {getattr(system, 'name', '?')!r} has no ripple period (no time-periodic "
                            "model): a limit over the ripple phases needs one")
    return float(period)


@dataclass(frozen=True)
class PeriodicPhaseGrid:
    """The LTP sampled loop from each start phase of a grid over one ripple period.

    The constraint rows it yields per initial point are, for each phase ``j`` and sign, the
    samples ``c' (x_k +- (Delta / 2) s_k)`` (module docstring); without ``margin``, only
    ``c' x_k``.

    Attributes
    ----------
    loops : tuple of PeriodicAugmented
        One per phase, sampled with ``phase_sensitivity`` when ``margin``.
    period : float
        The ripple period ``P`` (s); the phases are ``j P / len(loops)``.
    margin : bool
        Add the first-order phase margin rows.
    """

    loops: tuple[PeriodicAugmented, ...] = field(repr=False)
    period: float
    margin: bool = True
    # the finer grids of the check after the design (built on first use)
    _fine: dict = field(default_factory=dict, repr=False, compare=False)

    method = "ltp-phase-grid"

    @property
    def phases(self) -> np.ndarray:
        """Start times ``t0_j`` (s), shape (n,)."""
        return np.array([lp.t0 for lp in self.loops])

    @property
    def spacing(self) -> float:
        """``Delta = P / n`` (s)."""
        return self.period / len(self.loops)

    @property
    def steps(self) -> int:
        """Samples of the horizon after the initial one."""
        return self.loops[0].steps

    @property
    def nbar(self) -> int:
        """Loop states."""
        return self.loops[0].nbar

    @property
    def nk(self) -> int:
        """Controller order."""
        return self.loops[0].nk

    @property
    def samples(self) -> int:
        """Rows per initial point: ``phases x (2 with the margin) x (steps + 1)``."""
        return len(self.loops) * (2 if self.margin else 1) * (self.steps + 1)

    def first_phase_rows(self) -> np.ndarray:
        """Mask of the rows of the first phase (``t0_0``) among one point's rows, shape (samples,).

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.phase_grid import periodic_phase_grid
        >>> s = mancal.load_system("prototype")
        >>> g = periodic_phase_grid(realistic_plant(s), s, None, phases=2, nk=0, steps=1)
        >>> g.first_phase_rows().tolist()
        [True, True, True, True, False, False, False, False]
        """
        mask = np.zeros(self.samples, dtype=bool)
        mask[: self.samples // len(self.loops)] = True
        return mask

    def describe(self) -> str:
        """Where the rows hold, in words (the constraint report's ``phases``)."""
        how = "grid + Lipschitz margin" if self.margin else "grid only"
        return f"all phases ({len(self.loops)}-point {how})"

    def response(self, par: ControllerParametrization, theta: Any, x0: Any, second: bool = True) -> PeriodicResponse:
        """The rows' states ``x_k +- (Delta / 2) s_k`` of every phase, with exact ``theta``
        derivatives (stacked phase-major, then sign, then ``k``).

        Examples
        --------
        >>> import mancal, numpy as np
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.augment import filtered_pd
        >>> from mancal.loop.sampled import discretize_parametrization
        >>> from mancal.loop.phase_grid import periodic_phase_grid
        >>> s = mancal.load_system("prototype")
        >>> par = discretize_parametrization(filtered_pd(4, 4, tau=1e-4, tied=True), 1e-4)
        >>> g = periodic_phase_grid(realistic_plant(s), s, None, phases=2, nk=par.nk, steps=3)
        >>> g.response(par, [-11155.7, -21.733], np.eye(24)[0] * 1e-4).X.shape
        (16, 24)
        """
        if not self.margin:
            parts = [lp.response(par, theta, x0, second) for lp in self.loops]
            return PeriodicResponse(X=np.concatenate([r.X for r in parts]),
                                    dX=np.concatenate([r.dX for r in parts]),
                                    d2X=None if not second else np.concatenate([r.d2X for r in parts]))
        X, dX, d2X = self._batched(par, theta, x0, second)
        h = 0.5 * self.spacing

        def rows(A: np.ndarray) -> np.ndarray:
            # (J, steps+1, ..., 2n) -> rows (J, sign, k) of x +- h s
            n = A.shape[-1] // 2
            R = np.stack([A[..., :n] + h * A[..., n:], A[..., :n] - h * A[..., n:]], axis=1)
            return R.reshape((-1,) + R.shape[3:])

        return PeriodicResponse(X=rows(X), dX=rows(dX), d2X=None if not second else rows(d2X))

    def _blocks(self) -> tuple[np.ndarray, ...]:
        """The loops' blocks stacked over the phases (built once)."""
        got = self._fine.get("blocks")
        if got is None:
            if any(lp.dAbar is None or lp.dBbar is None for lp in self.loops):
                raise ArgumentError("the phase margin needs loops sampled with phase_sensitivity")
            got = tuple(np.stack([getattr(lp, k) for lp in self.loops]) for k in ("Abar", "Bbar", "dAbar", "dBbar"))
            self._fine["blocks"] = got
        return got

    def _batched(self, par: ControllerParametrization, theta: Any, x0: Any,
                 second: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``[x_k; s_k]`` of every phase with ``theta`` derivatives, all phases advanced together.

        With ``F = F0 + sum theta_i D_i``, ``G = G0 + sum theta_i Dg_i``: ``s' = F s + G x``,
        ``ds_i' = F ds_i + D_i s + G dx_i + Dg_i x``, ``d2s_ij' = F d2s_ij + D_i ds_j + D_j ds_i
        + G d2x_ij + Dg_i dx_j + Dg_j dx_i`` (and the same for ``x`` without the ``G`` terms).
        """
        A, B, dA, dB = self._blocks()
        theta = np.asarray(theta, dtype=float).reshape(-1)
        C = self.loops[0].Cbar
        KC = par.K(theta) @ C
        # one BLAS product over all phases and samples
        F = A + (B.reshape(-1, B.shape[-1]) @ KC).reshape(A.shape)          # (J, K, n, n)
        G = dA + (dB.reshape(-1, dB.shape[-1]) @ KC).reshape(A.shape)
        key = ("D", par.E.tobytes())
        if key not in self._fine:
            # dF/dtheta and dG/dtheta do not depend on theta
            EC = par.E @ C                                                  # (p, m+nk, n)
            self._fine[key] = (B[:, :, None] @ EC[None, None], dB[:, :, None] @ EC[None, None])
        D, Dg = self._fine[key]                                             # (J, K, p, n, n)
        J, steps, n = F.shape[0], F.shape[1], F.shape[2]
        p = par.size
        x = np.broadcast_to(np.asarray(x0, dtype=float).reshape(-1), (J, n)).copy()
        s = np.zeros((J, n))
        dx, ds = np.zeros((J, p, n)), np.zeros((J, p, n))
        d2x, d2s = np.zeros((J, p, p, n)), np.zeros((J, p, p, n))
        X = np.empty((J, steps + 1, 2 * n))
        dX = np.empty((J, steps + 1, p, 2 * n))
        d2X = np.empty((J, steps + 1, p, p, 2 * n)) if second else None

        def mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
            return (M @ v[..., None])[..., 0]

        def cross(M: np.ndarray, v: np.ndarray) -> np.ndarray:
            # [j, p, q] = M_p v_q for M (J, p, n, n), v (J, q, n)
            return np.swapaxes(M @ np.swapaxes(v, -1, -2)[:, None], -1, -2)

        for k in range(steps + 1):
            X[:, k, :n], X[:, k, n:] = x, s
            dX[:, k, :, :n], dX[:, k, :, n:] = dx, ds
            if second:
                d2X[:, k, :, :, :n], d2X[:, k, :, :, n:] = d2x, d2s
            if k == steps:
                break
            Fk, Gk, Dk, Dgk = F[:, k], G[:, k], D[:, k], Dg[:, k]
            FT, GT = np.swapaxes(Fk, -1, -2), np.swapaxes(Gk, -1, -2)
            if second:
                cx = cross(Dk, dx)
                cs = cross(Dk, ds) + cross(Dgk, dx)
                d2s = d2s @ FT[:, None] + cs + np.swapaxes(cs, 1, 2) + d2x @ GT[:, None]
                d2x = d2x @ FT[:, None] + cx + np.swapaxes(cx, 1, 2)
            ds = ds @ FT + mv(Dk, s[:, None]) + dx @ GT + mv(Dgk, x[:, None])
            dx = dx @ FT + mv(Dk, x[:, None])
            s = mv(Fk, s) + mv(Gk, x)
            x = mv(Fk, x)
        return X, dX, d2X

    def peaks(self, par: ControllerParametrization, theta: Any, points: Any, c: Any, refine: int = 4) -> np.ndarray:
        """``max_k |c' x_k(t0)|`` over the points at ``refine`` times as many phases, without any
        margin: the check of the second-order remainder. Shape (refine n,).

        Examples
        --------
        >>> import mancal, numpy as np
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.augment import filtered_pd
        >>> from mancal.loop.sampled import discretize_parametrization
        >>> from mancal.loop.phase_grid import periodic_phase_grid
        >>> s = mancal.load_system("prototype")
        >>> par = discretize_parametrization(filtered_pd(4, 4, tau=1e-4, tied=True), 1e-4)
        >>> g = periodic_phase_grid(realistic_plant(s), s, None, phases=2, nk=par.nk, steps=3)
        >>> g.peaks(par, [-11155.7, -21.733], np.eye(24)[:1] * 1e-4, np.eye(24)[0], refine=2).shape
        (4,)
        """
        loops = self._fine.get(refine)
        if loops is None:
            src = self._fine["source"]
            loops = tuple(periodic_augment(periodic_sampled_plant(src[0], src[1], src[2], steps=self.steps, t0=t),
                                           self.nk) for t in self.period * np.arange(refine * len(self.loops))
                          / (refine * len(self.loops)))
            self._fine[refine] = loops
        c = np.asarray(c, dtype=float)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.array([max(float(np.max(np.abs(lp.response(par, theta, x, second=False).X @ c))) for x in pts)
                         for lp in loops])


def periodic_phase_grid(plant: Any, system: Any, digital: DigitalSpec | None, *, phases: int, nk: int,
                        horizon_s: float = 0.02, steps: int | None = None, margin: bool = True,
                        period: float | None = None) -> PeriodicPhaseGrid:
    """The sampled LTP loop at ``phases`` start phases over one ripple period.

    Parameters
    ----------
    plant : RealisticPlant
    system : mancal.System
        Where ``B(t)`` and the ripple period come from.
    digital : DigitalSpec or None
        Default the plant's.
    phases : int
        Grid points ``n`` over the period (>= 1).
    nk : int
        Controller order.
    horizon_s : float
        Horizon (s), unless ``steps`` is given.
    steps : int, optional
    margin : bool
        The first-order phase margin rows (module docstring).
    period : float, optional
        Default :func:`ripple_period`.

    Returns
    -------
    PeriodicPhaseGrid

    Raises
    ------
    ArgumentError
        ``phases`` is not a whole number >= 1, or the system has no time-periodic model.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.phase_grid import periodic_phase_grid
    >>> s = mancal.load_system("prototype")
    >>> periodic_phase_grid(realistic_plant(s), s, None, phases=3, nk=0, steps=2).describe()
    'all phases (3-point grid + Lipschitz margin)'
    """
    if isinstance(phases, bool) or int(phases) != phases or phases < 1:
        raise ArgumentError(f"phases must be a whole number >= 1, got {phases!r}")
    P = ripple_period(system) if period is None else float(period)
    t0s = P * np.arange(int(phases)) / int(phases)
    loops = tuple(periodic_augment(periodic_sampled_plant(plant, system, digital, steps=steps, horizon_s=horizon_s,
                                                          t0=float(t), phase_sensitivity=margin), nk) for t in t0s)
    grid = PeriodicPhaseGrid(loops=loops, period=P, margin=margin)
    grid._fine["source"] = (plant, system, digital)
    return grid
