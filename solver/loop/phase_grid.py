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
the same map of ``K(theta)`` again, so its exact ``theta`` derivatives come from the same forward
sensitivities (:func:`mancal.loop.response.propagate` with :class:`PhaseStep`; a block
structure's curvature ``d^2K`` enters both ``F_k`` and ``G_k``).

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
from mancal.loop.periodic import (PeriodicAugmented, PeriodicResponse, PeriodicTransitions, periodic_augment,
                                  periodic_sampled_plant, time_varying_input)
from mancal.loop.ltv_step import gain_directions, ltv_loop_step
from mancal.loop.response import LinearStep

__all__ = ["ripple_period", "PhaseStep", "PeriodicPhaseGrid", "periodic_phase_grid"]


def ripple_period(system: Any) -> float:
    """The period (s) of the time-periodic model's ripple where one is required: the plant
    protocol's ``system.plant.period`` (:mod:`mancal.model.plant`; ``pi / w`` for a
    motor-bearing, the ``2 w`` ripple of the control gain), or the one error that says there is
    none. Where no ripple is an answer (a DC-biased model package), read
    ``system.plant.period`` itself (``None``).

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
    period = getattr(getattr(system, "plant", None), "period", None)     # the plant protocol's
    if period is None or not (math.isfinite(float(period)) and float(period) > 0):
        raise ArgumentError(f"system {getattr(system, 'name', '?')!r} has no ripple period (no time-periodic "
                            "model): a limit over the ripple phases needs one")
    return float(period)


class PhaseStep:
    """The stacked recursion ``[x; s]_{k+1} = [[F_k, 0], [G_k, F_k]] [x; s]_k`` of the response
    and its phase derivative, a step of :func:`mancal.loop.response.propagate` that never forms
    the stacked matrices (``G_k = dF_k / dt0``).

    Parameters
    ----------
    F, G : LinearStep
        ``F_k`` and ``G_k`` with their ``theta`` derivatives (time-varying, batch of phases).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.response import LinearStep, propagate
    >>> from mancal.loop.phase_grid import PhaseStep
    >>> F = LinearStep(np.full((2, 1, 1), 0.5), np.ones((2, 1, 1, 1)), time_varying=True)
    >>> G = LinearStep(np.ones((2, 1, 1)), np.zeros((2, 1, 1, 1)), time_varying=True)
    >>> propagate(PhaseStep(F, G), [1.0, 0.0]).X.tolist()         # s_{k+1} = 0.5 s_k + x_k
    [[1.0, 0.0], [0.5, 1.0], [0.25, 1.0]]
    """

    def __init__(self, F: LinearStep, G: LinearStep):
        self.F, self.G = F, G
        self.n, self.p, self.steps = 2 * F.n, F.p, F.steps
        self.batch_shape = np.broadcast_shapes(tuple(F.batch_shape), tuple(G.batch_shape))

    def apply(self, k: int, v: np.ndarray) -> np.ndarray:
        """``[F x; G x + F s]`` for ``v = [x; s]`` (..., e, 2n)."""
        n = self.F.n
        x, s = v[..., :n], v[..., n:]
        return np.concatenate([self.F.apply(k, x), self.G.apply(k, x) + self.F.apply(k, s)], axis=-1)

    def dapply(self, k: int, v: np.ndarray) -> np.ndarray:
        """``[D_i x; Dg_i x + D_i s]`` (..., e, p, 2n)."""
        n = self.F.n
        x, s = v[..., :n], v[..., n:]
        return np.concatenate([self.F.dapply(k, x), self.G.dapply(k, x) + self.F.dapply(k, s)], axis=-1)

    def d2apply(self, k: int, v: np.ndarray) -> np.ndarray | None:
        """``[D2_ij x; D2g_ij x + D2_ij s]`` (..., p, p, 2n), or ``None`` where both blocks are
        affine in ``theta``."""
        n = self.F.n
        x, s = v[..., :n], v[..., n:]
        fx = self.F.d2apply(k, x)
        if fx is None:
            return None
        gx = self.G.d2apply(k, x)
        fs = self.F.d2apply(k, s)
        return np.concatenate([fx, fs if gx is None else gx + fs], axis=-1)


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

    #: :meth:`response` takes ``steps`` (a shorter horizon: the rows a problem keeps end early)
    partial_response = True

    def response(self, par: ControllerParametrization, theta: Any, x0: Any, second: bool = True,
                 steps: int | None = None) -> PeriodicResponse:
        """The rows' states ``x_k +- (Delta / 2) s_k`` of every phase, with exact ``theta``
        derivatives (stacked phase-major, then sign, then ``k``), over the first ``steps``
        samples (default all).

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
        x0 = np.asarray(x0, dtype=float)
        if not self.margin:
            parts = [lp.response(par, theta, x0, second, steps) for lp in self.loops]
            ax = x0.ndim - 1                                            # the samples' axis
            return PeriodicResponse(X=np.concatenate([r.X for r in parts], axis=ax),
                                    dX=np.concatenate([r.dX for r in parts], axis=ax),
                                    d2X=None if not second else np.concatenate([r.d2X for r in parts], axis=ax))
        H = self._batched(par, theta, x0, second, steps)               # (J, b, steps+1, cols, 2, n)
        J, b, K1, _, _, n = H.shape
        p = np.asarray(theta, dtype=float).size
        h = 0.5 * self.spacing
        lead = (b,) if x0.ndim > 1 else ()

        def rows(sl: slice, tail: tuple[int, ...]) -> np.ndarray:
            # the columns sl of x +- h s as rows (point, phase, sign, k), contiguous (the constraint
            # rows' products over the rows then read them without a copy)
            x, hs = H[:, :, :, sl, 0], h * H[:, :, :, sl, 1]                # (J, b, steps+1, cs, n)
            out = np.empty((b, J, 2, K1) + x.shape[-2:])
            np.add(x, hs, out=np.swapaxes(out[:, :, 0], 0, 1))
            np.subtract(x, hs, out=np.swapaxes(out[:, :, 1], 0, 1))
            return out.reshape(lead + (J * 2 * K1,) + tail + (n,))

        return PeriodicResponse(X=rows(slice(0, 1), ()), dX=rows(slice(1, 1 + p), (p,)),
                                d2X=rows(slice(1 + p, None), (p, p)) if second else None)

    def phase_step(self, par: ControllerParametrization, theta: Any) -> PhaseStep:
        """The grid's stacked recursion ``[x; s]`` at ``theta`` as a step of
        :func:`mancal.loop.response.propagate` (batch shape ``(phases,)``): the formulation
        :meth:`response` computes column by column, kept as its reference.

        Examples
        --------
        >>> import mancal, numpy as np
        >>> from mancal.loop.plant import realistic_plant
        >>> from mancal.loop.augment import filtered_pd
        >>> from mancal.loop.sampled import discretize_parametrization
        >>> from mancal.loop.phase_grid import periodic_phase_grid
        >>> from mancal.loop.response import propagate
        >>> s = mancal.load_system("prototype")
        >>> par = discretize_parametrization(filtered_pd(4, 4, tau=1e-4, tied=True), 1e-4)
        >>> g = periodic_phase_grid(realistic_plant(s), s, None, phases=2, nk=par.nk, steps=3)
        >>> th, x0 = [-11155.7, -21.733], np.eye(24)[0] * 1e-4
        >>> r = propagate(g.phase_step(par, th), np.r_[x0, np.zeros(24)])
        >>> h = 0.5 * g.spacing
        >>> bool(np.allclose(g.response(par, th, x0).X[:4], r.X[0, :, :24] + h * r.X[0, :, 24:], rtol=1e-12))
        True
        """
        if any(lp.dAbar is None or lp.dBbar is None for lp in self.loops):
            raise ArgumentError("the phase margin needs loops sampled with phase_sensitivity")
        A, B, dA, dB = (np.stack([getattr(lp, k) for lp in self.loops]) for k in ("Abar", "Bbar", "dAbar", "dBbar"))
        C = self.loops[0].Cbar
        # G_k = dA_k + dB_k K C: the same map of K as F_k's (its Jacobian and curvature with dB_k)
        return PhaseStep(ltv_loop_step(A, B, C, par, theta), ltv_loop_step(dA, dB, C, par, theta))

    def _blocks(self) -> np.ndarray:
        """The step of the stacked recursion for row vectors ``[x', w', s', w_s']`` of every
        phase: ``[[A_k | B_k]', [dA_k | dB_k]'; 0, [A_k | B_k]']``, shape (steps, phases,
        2 (nbar + m + nk), 2 nbar) (theta-free, built once)."""
        got = self._fine.get("blocks")
        if got is None:
            if any(lp.dAbar is None or lp.dBbar is None for lp in self.loops):
                raise ArgumentError("the phase margin needs loops sampled with phase_sensitivity")
            M1T = _stacked_blocks([lp.Abar for lp in self.loops], [lp.Bbar for lp in self.loops])
            M2T = _stacked_blocks([lp.dAbar for lp in self.loops], [lp.dBbar for lp in self.loops])
            r, n = M1T.shape[-2:]
            got = np.zeros(M1T.shape[:2] + (2 * r, 2 * n))
            got[..., :r, :n], got[..., :r, n:], got[..., r:, n:] = M1T, M2T, M1T
            self._fine["blocks"] = got
        return got

    def _batched(self, par: ControllerParametrization, theta: Any, x0: np.ndarray, second: bool,
                 steps: int | None = None) -> np.ndarray:
        """``[x_k; s_k]`` of every phase with their ``theta`` derivatives from ``x0`` (nbar,) or
        (b, nbar): shape (J, b, steps + 1, cols, 2, nbar), ``cols`` = ``[x, dx_i, d2x_ij]``, then
        ``x`` and ``s``
        (:func:`_advance_columns`, the recursion of :class:`PhaseStep` with every derivative a
        column)."""
        M = self._blocks()
        if steps is not None:
            if isinstance(steps, bool) or int(steps) != steps or not 0 <= steps <= self.steps:
                raise ArgumentError(f"steps must be a whole number in [0, {self.steps}], got {steps!r}")
            M = M[: int(steps)]
        theta = np.asarray(theta, dtype=float).reshape(-1)
        K, J, d2K = gain_directions(par, theta, second)
        inputs = _ColumnInputs(self.loops[0].Cbar, K, J, second, d2K)
        pts = np.atleast_2d(x0)
        Z0 = np.zeros((len(self.loops), pts.shape[0], inputs.cols, 2, pts.shape[-1]))
        Z0[:, :, 0, 0] = pts                                            # s_0 = 0 at every phase
        return _advance_columns(M, inputs, Z0)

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
        blocks = self._fine.get(refine)
        if blocks is None:
            plant, system, digital, table = self._fine["source"]
            t0s = self.period * np.arange(refine * len(self.loops)) / (refine * len(self.loops))
            lps = [periodic_augment(periodic_sampled_plant(plant, system, digital, steps=self.steps, t0=float(t),
                                                           transitions=table), self.nk) for t in t0s]
            blocks = self._fine[refine] = _stacked_blocks([lp.Abar for lp in lps], [lp.Bbar for lp in lps])
        c = np.asarray(c, dtype=float)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        theta = np.asarray(theta, dtype=float).reshape(-1)
        K = par.K(theta)
        # the response does not depend on c: the limits checked at one point share it (the last kept)
        key = (refine, K.tobytes(), pts.tobytes())
        last = self._fine.get("peaks")
        if last is None or last[0] != key:
            inputs = _ColumnInputs(self.loops[0].Cbar, K, np.zeros((0,) + K.shape), False)
            Z0 = np.broadcast_to(pts[None, :, None, None, :],
                                 (blocks.shape[1],) + pts.shape[:1] + (1, 1) + pts.shape[1:])
            H = _advance_columns(blocks, inputs, Z0)                          # (J, b, steps+1, 1, 1, n)
            last = self._fine["peaks"] = (key, H[:, :, :, 0, 0])
        return np.max(np.abs(last[1] @ c), axis=(1, 2))


def _stacked_blocks(A: list[np.ndarray], B: list[np.ndarray]) -> np.ndarray:
    """``[A_k | B_k]'`` of the phases' blocks (each (steps, n, n) and (steps, n, r)), shape
    (steps, phases, n + r, n): the right operand of a row vector ``[x', w']``."""
    M = np.concatenate([np.stack(A, axis=1), np.stack(B, axis=1)], axis=-1)     # (steps, J, n, n + r)
    return np.ascontiguousarray(np.swapaxes(M, -1, -2))


class _ColumnInputs:
    """The controller inputs ``w`` that drive the columns ``[x, dx_i, (d2x_ij)]`` (each a loop
    state, n) of the forward sensitivities (:mod:`mancal.loop.response`; ``F = A + B K C``
    affine in ``theta``, ``D_i = B E_i C``)::

        w = K C x,   K C dx_i + E_i C x,   K C d2x_ij + E_i C dx_j + E_j C dx_i

    with ``C`` applied first (``q + nk`` readings, fewer than the states) and the ``E_i`` only to
    the columns of ``x`` and ``dx``. ``E_i`` is ``dK/dtheta_i`` at the current ``theta``; a
    nonaffine map (blocks) adds its curvature ``d^2K/dtheta_i dtheta_j C x`` to ``d2x_ij``'s input
    (``d2K``, shape (p, p, m + nk, q + nk))."""

    def __init__(self, C: np.ndarray, K: np.ndarray, E: np.ndarray, second: bool, d2K: np.ndarray | None = None):
        self.p = E.shape[0]
        self.cols = 1 + self.p + (self.p * self.p if second else 0)
        self.KCT = np.ascontiguousarray((K @ C).T)                            # (n, m + nk)
        self.ECT = np.ascontiguousarray((E @ C).reshape(-1, C.shape[1]).T)    # (n, p (m + nk))
        self.D2T = (None if d2K is None or not second or not np.any(d2K)
                    else np.ascontiguousarray((d2K @ C).reshape(-1, C.shape[1]).T))   # (n, p p (m + nk))

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """``w`` of the columns ``Z`` (J, b, cols, parts, n) -> (J, b, cols, parts, m + nk)."""
        p, n = self.p, Z.shape[-1]
        # 2-D products (one BLAS call each, not one per stacked column)
        W = (Z.reshape(-1, n) @ self.KCT).reshape(Z.shape[:-1] + (-1,))
        if p == 0:
            return W
        J, b, _, parts, _ = Z.shape
        EY = (Z[:, :, : 1 + p].reshape(-1, n) @ self.ECT).reshape(J, b, 1 + p, parts, p, -1)   # [col, part, i]
        W[:, :, 1:1 + p] += np.swapaxes(EY[:, :, 0], 2, 3)
        if self.cols > 1 + p:
            A = np.transpose(EY[:, :, 1:], (0, 1, 4, 2, 3, 5))          # [i, j, part] = E_i C dx_j
            W[:, :, 1 + p:] += (A + np.swapaxes(A, 2, 3)).reshape(J, b, p * p, parts, -1)
            if self.D2T is not None:
                Y2 = (Z[:, :, 0].reshape(-1, n) @ self.D2T).reshape(J, b, parts, p * p, -1)   # d2K_ij C x
                W[:, :, 1 + p:] += np.swapaxes(Y2, 2, 3)
        return W


def _advance_columns(M: np.ndarray, inputs: Any, Z0: np.ndarray) -> np.ndarray:
    """Run the recursion ``z_{k+1} = A_k z_k + B_k w_k`` of every phase, point and column at
    once, one product per sample: ``Z0`` (J, b, cols, parts, n), ``w`` of each column and part
    from ``inputs`` (:class:`_ColumnInputs`), ``M`` (steps, J, parts (n + r), parts n) the step
    for the row vectors ``[z', w']`` of the parts side by side (one part: ``[A_k | B_k]'``; two,
    the response and its phase derivative ``s_{k+1} = dA_k z_k + dB_k w_k + A_k s_k + B_k w^s_k``:
    :meth:`PeriodicPhaseGrid._blocks`). Returns every sample, shape (J, b, steps + 1, cols, parts, n)."""
    steps, J = M.shape[0], M.shape[1]
    _, b, cols, parts, n = Z0.shape
    H = np.empty((J, b, steps + 1, cols, parts, n))
    Z = H[:, :, 0] = Z0
    for k in range(steps):
        P = np.concatenate([Z, inputs(Z)], axis=-1).reshape(J, b * cols, -1)       # rows [z', w', s', w_s']
        Z = H[:, :, k + 1] = (P @ M[k]).reshape(J, b, cols, parts, n)
    return H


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
    if digital is None:
        digital = getattr(getattr(plant, "spec", None), "digital", None) or DigitalSpec()
    # one table of transitions for the grid and the finer grids of the check: an interval whose
    # start is the same modulo the period is computed once
    table = PeriodicTransitions(plant, time_varying_input(system), digital.Ts, P)
    loops = tuple(periodic_augment(periodic_sampled_plant(plant, system, digital, steps=steps, horizon_s=horizon_s,
                                                          t0=float(t), phase_sensitivity=margin,
                                                          transitions=table), nk) for t in t0s)
    grid = PeriodicPhaseGrid(loops=loops, period=P, margin=margin)
    grid._fine["source"] = (plant, system, digital, table)
    return grid
