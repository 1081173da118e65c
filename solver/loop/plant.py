"""The realistic plant: the averaged model with current amplifiers and position sensors.

From any :class:`mancal.System` ``x' = A x + B i`` (``i`` the coil control currents), the
realistic plant of SPEC section 9.2 adds

* a first-order current amplifier on every input: ``i' = w_a (g_a u - i)`` (``u`` the
  commanded current, ``w_a = 2 pi f_a``);
* a first-order low-pass position sensor on every position output:
  ``s' = w_s (g_s C_p x - s)`` (``C_p`` selects the positions);

and measures only the sensor outputs: ``y = s``. The state is ``xp = [x; i; s]``
(``n + m + q`` states). The LQ weight on it weights the mechanical states with the system's
``Q`` and the *actual* coil currents ``i`` (amplifier states) with ``current_weight``
(default the system's ``R``: the thesis's input weight moved onto the currents that flow);
the commanded current ``u`` has the weight ``command_weight`` (default zero).

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> plant.A.shape, plant.B.shape, plant.C.shape
((16, 16), (16, 4), (4, 16))
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.linalg.second_order import second_order_blocks
from mancal.loop.elements import AmplifierSpec, LoopSpec, SensorSpec
from mancal.model.systems import load_system

__all__ = ["RealisticPlant", "realistic_plant", "position_selector"]


@dataclass(frozen=True)
class RealisticPlant:
    """``xp' = A xp + B u``, ``y = C xp`` with LQ weights, state ``xp = [x; i; s]``.

    Attributes
    ----------
    A : ndarray, shape (N, N)
        ``N = n + m + q``.
    B : ndarray, shape (N, m)
        Commanded currents (A) into the amplifiers.
    C : ndarray, shape (q, N)
        The sensor outputs.
    Q : ndarray, shape (N, N)
        State weight ``blkdiag(Q_system, current_weight, 0_q)``.
    R : ndarray, shape (m, m)
        Weight on the commanded current (``command_weight``), possibly zero.
    n, m, q : int
        Mechanical states, inputs, position outputs.
    positions : ndarray, shape (q, n)
        ``C_p``: the positions the sensors read.
    state_names : tuple of str
    spec : LoopSpec
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    n: int
    m: int
    q: int
    positions: np.ndarray = field(repr=False)
    state_names: tuple[str, ...] = field(repr=False)
    spec: LoopSpec = field(repr=False)

    @property
    def N(self) -> int:
        """Number of plant states ``n + m + q``."""
        return self.A.shape[0]

    @property
    def mechanical(self) -> slice:
        """Slice of the mechanical states ``x`` in ``xp``."""
        return slice(0, self.n)

    @property
    def currents(self) -> slice:
        """Slice of the amplifier (coil current) states ``i`` in ``xp``."""
        return slice(self.n, self.n + self.m)

    @property
    def sensors(self) -> slice:
        """Slice of the sensor states ``s`` in ``xp``."""
        return slice(self.n + self.m, self.N)

    def embed(self, x0: Any, *, sensors_settled: bool = True) -> np.ndarray:
        """The plant state ``xp0`` of a mechanical initial state ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        sensors_settled : bool
            ``True`` (default): the sensors read the initial displacement already
            (``s0 = g_s C_p x0``, as after a long rest there); ``False``: ``s0 = 0``. The
            amplifier currents start at zero either way.

        Returns
        -------
        ndarray, shape (N,)

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> plant = realistic_plant(mancal.load_system("prototype"))
        >>> plant.embed([1e-4, 0, 0, 0, 0, 0, 0, 0])[[0, 8, 12]].tolist()
        [0.0001, 0.0, 0.0001]
        """
        return self.embedding(sensors_settled=sensors_settled) @ _vector(x0, self.n, "x0")

    def embedding(self, *, sensors_settled: bool = True) -> np.ndarray:
        """The matrix ``T``, shape (N, n), with ``xp0 = T x0`` (see :meth:`embed`).

        Examples
        --------
        >>> import mancal
        >>> from mancal.loop.plant import realistic_plant
        >>> realistic_plant(mancal.load_system("academic")).embedding().shape
        (8, 4)
        """
        T = np.zeros((self.N, self.n))
        T[self.mechanical] = np.eye(self.n)
        if sensors_settled:
            T[self.sensors] = self.spec.sensor.gain * self.positions
        return T


def _vector(v: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be {n} finite numbers, got shape {np.shape(v)}")
    return arr


def position_selector(system: Any, positions: Any = None) -> np.ndarray:
    """``C_p``, shape (q, n): the rows selecting the measured positions.

    Parameters
    ----------
    system : mancal.System
    positions : None, sequence of int, or array_like of shape (q, n)
        ``None``: the first ``n/2`` states of a second-order model ``A = [[0, I], [A21, A22]]``
        (positions then velocities, as every motor-bearing model); a sequence of state
        indices; or the matrix itself.

    Raises
    ------
    ArgumentError
        ``None`` for a system not in second-order form; indices out of range; a matrix of
        the wrong width.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import position_selector
    >>> position_selector(mancal.load_system("academic")).tolist()
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]
    """
    n = system.A.shape[0]
    if positions is None:
        blocks = second_order_blocks(system.A)
        if blocks is None:
            raise ArgumentError(
                f"system {system.name!r} is not in second-order form (positions then velocities); "
                "pass positions= (state indices or a (q, n) matrix) to say what the sensors read")
        return np.eye(n)[: blocks.p]
    arr = np.asarray(positions)
    if arr.ndim == 1:
        idx = [int(i) for i in arr]
        if any(i < 0 or i >= n for i in idx) or not idx:
            raise ArgumentError(f"positions must be state indices in 0..{n - 1}, got {list(arr)}")
        return np.eye(n)[idx]
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] == 0 or not np.all(np.isfinite(arr)):
        raise ArgumentError(f"positions as a matrix must be finite of shape (q, {n}), got {arr.shape}")
    return arr


def _weight(W: Any, size: int, name: str) -> np.ndarray:
    arr = np.asarray(W, dtype=float)
    if arr.ndim == 1:
        arr = np.diag(arr)
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be a finite ({size}, {size}) matrix or {size} diagonal entries")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ParameterError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(0.5 * (arr + arr.T)).min() < -1e-12 * max(1.0, np.abs(arr).max()):
        raise ParameterError(f"{name} must be positive semidefinite")
    return 0.5 * (arr + arr.T)


def realistic_plant(system: Any, spec: LoopSpec | None = None, *, positions: Any = None,
                    current_weight: Any = None, command_weight: Any = None) -> RealisticPlant:
    """Assemble the realistic plant of a system (amplifiers on the inputs, sensors on positions).

    Parameters
    ----------
    system : mancal.System or anything :func:`mancal.load_system` takes
    spec : LoopSpec, optional
        The loop's elements; default :class:`LoopSpec` (SPEC section 9.2 defaults). Only the
        sensor and amplifier are used here; the digital part is :mod:`mancal.loop.sampled`.
    positions : optional
        What the sensors read (:func:`position_selector`).
    current_weight : array_like, shape (m, m) or (m,), optional
        Weight on the coil currents ``i``; default the system's ``R``.
    command_weight : array_like, shape (m, m) or (m,), optional
        Weight on the commanded currents ``u``; default zero.

    Returns
    -------
    RealisticPlant

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.plant import realistic_plant
    >>> plant = realistic_plant(mancal.load_system("academic"))
    >>> np.round(np.diag(plant.A)[4:], 1).tolist()
    [-9424.8, -9424.8, -62831.9, -62831.9]
    """
    system = load_system(system)
    spec = LoopSpec() if spec is None else spec
    if not isinstance(spec, LoopSpec):
        raise ArgumentError(f"spec must be a LoopSpec, got {type(spec).__name__}")
    amp: AmplifierSpec = spec.amplifier
    sen: SensorSpec = spec.sensor
    A = np.asarray(system.A, dtype=float)
    B = np.asarray(system.B, dtype=float)
    n, m = B.shape
    Cp = position_selector(system, positions)
    q = Cp.shape[0]
    N = n + m + q
    wa, ws = -amp.pole, -sen.pole
    Ap = np.zeros((N, N))
    Ap[:n, :n] = A
    Ap[:n, n:n + m] = B                       # the force comes from the current that flows
    Ap[n:n + m, n:n + m] = -wa * np.eye(m)
    Ap[n + m:, :n] = ws * sen.gain * Cp
    Ap[n + m:, n + m:] = -ws * np.eye(q)
    Bp = np.zeros((N, m))
    Bp[n:n + m] = wa * amp.gain * np.eye(m)
    Cy = np.zeros((q, N))
    Cy[:, n + m:] = np.eye(q)
    Qi = _weight(system.R if current_weight is None else current_weight, m, "current_weight")
    Ru = _weight(np.zeros((m, m)) if command_weight is None else command_weight, m, "command_weight")
    Qp = np.zeros((N, N))
    Qp[:n, :n] = system.Q
    Qp[n:n + m, n:n + m] = Qi
    names = tuple(system.state_names) + tuple(f"i({u})" for u in system.input_names)
    names += tuple(f"s{k + 1}" for k in range(q))
    return RealisticPlant(A=Ap, B=Bp, C=Cy, Q=Qp, R=Ru, n=n, m=m, q=q, positions=Cp,
                          state_names=names, spec=spec)
