"""The controller's command as an output of the loop state: ``u_j = g (K(theta) Cbar x)_j``.

On a sampled loop without computation delay (and on a continuous loop) the amplifier's input
between two samples is the command the controller computed from the last sample, not a state
of the loop: a limit on it (the held command, a coil voltage) is a row ``c(theta)' x`` whose
``c`` depends on the controller's parameters. For an affine structure ``c`` is linear in
``theta``; for a block structure it is as nonlinear as ``K(theta)``, and the Hessian of a row
``c(theta)' x(theta)`` gains the term ``(d^2 c / dtheta^2)' x``, the contraction of
``d^2 K / dtheta^2`` with ``g e_j (Cbar x)'`` (:meth:`mancal.nlp.lq_engine.GainMap.curvature`).

:func:`output_at` and :func:`output_curvature` are what every limit on the loop state
(:mod:`mancal.loop.output_limits`, :mod:`mancal.loop.trajectory_limits`,
:mod:`mancal.loop.periodic_limits`) evaluates its output with: ``c + theta' dc`` (a fixed or
affine output) plus the command's row.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.augment import augment, decentralized_p
>>> from mancal.loop.command_output import CommandRow
>>> from mancal.loop.loop_derivatives import LoopDerivatives
>>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
>>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-2.0])
>>> c, dc = CommandRow(0, 0.5, aug.Cbar).at(ev)
>>> c.tolist(), dc.tolist()                 # 0.5 * K * x with K = theta = -2
([-1.0], [[0.5]])
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["CommandRow", "output_at", "output_curvature"]


@dataclass(frozen=True)
class CommandRow:
    """The output ``gain (K(theta) Cbar x)_row`` of the loop state ``x``.

    Attributes
    ----------
    row : int
        The controller output (input of the plant) ``j``.
    gain : float
        What multiplies it (the amplifier's gain: A per unit of command).
    Cbar : ndarray, shape (q + nk, nbar)
        The loop's measurement matrix (:attr:`mancal.loop.augment.AugmentedLoop.Cbar`).
    """

    row: int
    gain: float
    Cbar: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        C = np.asarray(self.Cbar, dtype=float)
        if C.ndim != 2:
            raise ArgumentError(f"Cbar of a command row must be a matrix, got shape {C.shape}")
        if int(self.row) != self.row or self.row < 0:
            raise ArgumentError(f"the row of a command must be a whole number >= 0, got {self.row!r}")
        object.__setattr__(self, "Cbar", C)

    def at(self, ev: Any) -> tuple[np.ndarray, np.ndarray]:
        """``c(theta)`` (shape (nbar,)) and ``dc/dtheta`` (shape (p, nbar)) at ``ev.theta``.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.command_output import CommandRow
        >>> from mancal.loop.loop_derivatives import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-3.0])
        >>> CommandRow(0, 1.0, aug.Cbar).at(ev)[0].tolist()
        [-3.0]
        """
        if self.row >= ev.K.shape[0] or self.Cbar.shape != (ev.K.shape[1], ev.loop.Abar.shape[0]):
            raise ArgumentError(f"a command row {self.row} with Cbar {self.Cbar.shape} does not fit the loop "
                                f"(K {ev.K.shape}, {ev.loop.Abar.shape[0]} states)")
        J = np.asarray(ev.par.jacobian(ev.theta), dtype=float)      # (p, m + nk, q + nk)
        return self.gain * (ev.K[self.row] @ self.Cbar), self.gain * (J[:, self.row, :] @ self.Cbar)

    def curvature(self, ev: Any, x: Any) -> np.ndarray:
        """``sum_n x_n d^2 c_n / dtheta^2``, shape (p, p) (zero for an affine structure).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment, decentralized_p
        >>> from mancal.loop.command_output import CommandRow
        >>> from mancal.loop.loop_derivatives import LoopDerivatives
        >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
        >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-3.0])
        >>> CommandRow(0, 1.0, aug.Cbar).curvature(ev, [2.0]).tolist()
        [[0.0]]
        """
        p = ev.theta.size
        if ev.par.affine:
            return np.zeros((p, p))
        G = np.zeros(ev.K.shape)
        G[self.row] = self.gain * (self.Cbar @ np.asarray(x, dtype=float))
        return np.asarray(ev.par.curvature(ev.theta, G), dtype=float).reshape(p, p)


def output_at(lim: Any, ev: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """A limit's output at ``ev.theta``: ``c`` (shape (nbar,)) and ``dc/dtheta`` (shape
    (p, nbar), ``None`` for a fixed output), from its ``c``, ``dc`` (linear in ``theta``) and
    ``command`` (:class:`CommandRow`) attributes.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> from mancal.loop.command_output import output_at
    >>> lim = SimpleNamespace(c=np.array([1.0, 0.0]), dc=None, command=None)
    >>> output_at(lim, SimpleNamespace(theta=np.array([2.0])))[0].tolist()
    [1.0, 0.0]
    """
    c = np.asarray(lim.c, dtype=float)
    dc = getattr(lim, "dc", None)
    if dc is not None:
        dc = np.asarray(dc, dtype=float)
        c = c + ev.theta @ dc
    cmd = getattr(lim, "command", None)
    if cmd is not None:
        cc, dcc = cmd.at(ev)
        c, dc = c + cc, dcc if dc is None else dc + dcc
    return c, dc


def output_curvature(lim: Any, ev: Any, x: Any) -> np.ndarray | None:
    """``sum_n x_n d^2 c_n / dtheta^2`` of a limit's output (shape (p, p)), or ``None`` when
    the output is at most linear in ``theta``.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from mancal.loop.command_output import output_curvature
    >>> output_curvature(SimpleNamespace(command=None), None, [1.0]) is None
    True
    """
    cmd = getattr(lim, "command", None)
    if cmd is None or ev.par.affine:
        return None
    return cmd.curvature(ev, x)
