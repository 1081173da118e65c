"""The bilinear map between discrete and continuous systems: ``z = (1 + s) / (1 - s)`` (the
unit circle onto the imaginary axis, its outside onto the right half plane), which leaves
H-infinity norms and the stability of interconnections unchanged, and Tustin's
``z = (1 + s Ts / 2) / (1 - s Ts / 2)``, the same map on the time scale ``Ts / 2``.

Examples
--------
>>> from mancal.linalg.bilinear import bilinear_to_continuous
>>> [float(x[0, 0]) for x in bilinear_to_continuous([[0.0]], [[1.0]], [[1.0]], [[0.0]])]
[-1.0, 1.4142135623730951, 1.4142135623730951, -1.0]
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from mancal.errors import NumericalError

__all__ = ["bilinear_to_continuous", "bilinear_to_discrete", "tustin_to_continuous"]


def bilinear_to_continuous(A: Any, B: Any, C: Any, D: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The continuous system ``Gc(s) = Gd((1 + s) / (1 - s))`` of a discrete one.

    The map takes the unit circle onto the imaginary axis (``w Ts = 2 atan(nu)``) and the
    outside of the circle onto the right half plane: H-infinity norms and the stability of
    interconnections are unchanged. With ``M = (A + I)^-1``:
    ``Ac = M (A - I)``, ``Bc = sqrt(2) M B``, ``Cc = sqrt(2) C M``, ``Dc = D - C M B``.

    Parameters
    ----------
    A, B, C, D : array_like, shapes (n, n), (n, m), (p, n), (p, m)
        The discrete system; no eigenvalue of ``A`` at ``z = -1``.

    Returns
    -------
    Ac, Bc, Cc, Dc : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
        The continuous system.

    Raises
    ------
    NumericalError
        ``A`` has an eigenvalue at ``-1`` (the Nyquist frequency maps to infinity).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.bilinear import bilinear_to_continuous
    >>> Ac, Bc, Cc, Dc = bilinear_to_continuous([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> z = (1 + 2j) / (1 - 2j)             # the point s = 2j
    >>> bool(np.isclose(Dc[0, 0] + Cc[0, 0] * Bc[0, 0] / (2j - Ac[0, 0]), 1 / (z - 0.5)))
    True
    """
    A, B, C, D = (np.asarray(X, dtype=float) for X in (A, B, C, D))
    n = A.shape[0]
    try:
        M = np.linalg.inv(A + np.eye(n))
    except np.linalg.LinAlgError:
        raise NumericalError("the discrete system has a pole at z = -1: no bilinear image") from None
    return M @ (A - np.eye(n)), math.sqrt(2.0) * M @ B, math.sqrt(2.0) * C @ M, D - C @ M @ B


def bilinear_to_discrete(A: Any, B: Any, C: Any, D: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The inverse of :func:`bilinear_to_continuous`: ``Gd(z) = Gc((z - 1) / (z + 1))``.

    With ``M = (I - A)^-1``: ``Ad = (I + A) M``, ``Bd = sqrt(2) M B``, ``Cd = sqrt(2) C M``,
    ``Dd = D + C M B``.

    Parameters
    ----------
    A, B, C, D : array_like, shapes (n, n), (n, m), (p, n), (p, m)
        The continuous system; no eigenvalue of ``A`` at ``s = 1`` (it would map to ``z = inf``).

    Returns
    -------
    Ad, Bd, Cd, Dd : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
        The discrete system.

    Raises
    ------
    NumericalError
        ``A`` has an eigenvalue at ``1``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.linalg.bilinear import bilinear_to_continuous, bilinear_to_discrete
    >>> sys = ([[0.5, 0.1], [0.0, -0.3]], [[1.0], [2.0]], [[1.0, -1.0]], [[0.2]])
    >>> back = bilinear_to_discrete(*bilinear_to_continuous(*sys))
    >>> all(np.allclose(a, b) for a, b in zip(back, sys))
    True
    """
    A, B, C, D = (np.asarray(X, dtype=float) for X in (A, B, C, D))
    n = A.shape[0]
    try:
        M = np.linalg.inv(np.eye(n) - A)
    except np.linalg.LinAlgError:
        raise NumericalError("the continuous system has a pole at s = 1: no bilinear image") from None
    return (np.eye(n) + A) @ M, math.sqrt(2.0) * M @ B, math.sqrt(2.0) * C @ M, D + C @ M @ B


def tustin_to_continuous(A: Any, B: Any, C: Any, D: Any, Ts: float) -> tuple[np.ndarray, ...]:
    """The continuous realization whose Tustin discretization is ``(A, B, C, D)``.

    The inverse of the Tustin transform of :func:`mancal.loop.sampled.discretize_parametrization`
    and :func:`mancal.loop.controller.discretize_controller` (``A_d = M (I + A Ts/2)``,
    ``B_d = M B Ts``, ``C_d = C M``, ``D_d = D + C M B Ts/2``, ``M = (I - A Ts/2)^-1``), state for
    state: ``A_c = (2/Ts)(A - I)(A + I)^-1``, ``B_c = 2 (A + I)^-1 B / Ts``,
    ``C_c = 2 C (A + I)^-1``, ``D_c = D - C (A + I)^-1 B``.

    Parameters
    ----------
    A, B, C, D : array_like, shapes (n, n), (n, m), (p, n), (p, m)
        The discrete system (a Tustin image); no eigenvalue of ``A`` at ``z = -1``.
    Ts : float
        Sample time (s).

    Returns
    -------
    Ac, Bc, Cc, Dc : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
        The continuous system, state for state.

    Raises
    ------
    NumericalError
        ``A`` has an eigenvalue at ``-1`` (no continuous equivalent).

    Examples
    --------
    >>> from mancal.loop.controller import discretize_controller
    >>> from mancal.linalg.bilinear import tustin_to_continuous
    >>> dc = discretize_controller([[-3.0]], [[2.0]], [[1.5]], [[0.5]], 0.1, "tustin")
    >>> [round(float(x[0, 0]), 12) for x in tustin_to_continuous(dc.A, dc.B, dc.C, dc.D, 0.1)]
    [-3.0, 2.0, 1.5, 0.5]
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    n = A.shape[0]
    if n and float(np.min(np.abs(np.linalg.eigvals(A) + 1.0))) < 1e-9:
        raise NumericalError("the discrete system has an eigenvalue at z = -1: no Tustin equivalent")
    Pi = np.linalg.inv(A + np.eye(n)) if n else np.zeros((0, 0))
    return 2.0 / Ts * (A - np.eye(n)) @ Pi, 2.0 * Pi @ B / Ts, 2.0 * C @ Pi, D - C @ Pi @ B
