"""The interpolation bound of the best achievable sensitivity peak, ``inf ||S||_inf >= L`` over
every stabilizing controller, and the bilinear map between sampled and continuous systems
that the H-infinity reference (:mod:`mancal.loop.peak_reference`) is solved through
(:mod:`mancal.linalg.bilinear`).

The sensitivity is the one at the sensor point (:mod:`mancal.loop.sensitivity`):
``S = (I - G K)^-1`` with ``u = K e``, ``e = y + d``.

Interpolation
-------------
Internal stability forces interpolation conditions on ``S`` in the unstable region (the
right half plane, or outside the unit circle):

* at an unstable pole ``p`` of ``G`` with output direction ``u_p = C v_p``: ``S(p) u_p = 0``;
* at a zero ``z`` of ``G`` there with left direction ``y_z`` (``y_z^H G(z) = 0``):
  ``y_z^H S(z) = y_z^H``;
* the sampled loop's delay. A sampled plant is strictly proper and the computation delay adds
  one sample more: ``G(z) = C A^(r-1) B z^-r + ...`` with ``r = delay + 1`` (the first Markov
  parameter that is not exactly zero). ``z = infinity`` lies in the unstable region of a
  discrete loop, and there ``S = I + G K S = I + O(z^-r)`` in every direction: ``S(inf) = I``
  and its first ``r - 1`` derivatives in ``1/z`` vanish, whatever the controller. (The
  delay's pole is at ``z = 0``, inside the circle, and constrains nothing; its zero at
  infinity is what costs. In the backward-shift variable ``lambda = 1/z``, where the stable
  region is the disc, this is the delay's zero at ``lambda = 0``: ``S(0) = I`` there, with
  ``r - 1`` vanishing derivatives. For a SISO plant with one unstable pole ``p`` and no other
  zero the bound is ``|p|^r``: each sample of delay multiplies the least achievable peak by
  ``|p|``.) The bilinear map sends ``z = inf`` to ``s = 1``: a zero of
  multiplicity ``r`` in all directions. A continuous strictly proper plant has its zero at
  infinity on the boundary, which only gives ``||S|| >= 1``.

A stable ``S / gamma`` of norm at most one meeting these conditions exists only if the
bitangential Pick matrix (Ball, Gohberg and Rodman 1990) is positive semidefinite. In the
half plane, with the zeros as left data ``(J, X, X / gamma)`` (``J`` in Jordan form for the
multiple zero at ``s = 1``) and the poles as right data ``(P, U, 0)``::

    J Z + Z J^H = X X^H,   P^H R + R P = U^H U,   Gam P - J Gam = -X U,
    [[(1 - 1 / gamma^2) Z, Gam / gamma], [Gam^H / gamma, R]] >= 0

(the zeros' values ``X / gamma`` are their directions scaled, so one Lyapunov solution serves
both terms), so ``L = sqrt(1 + lambda_max(Z^-1 Gam R^-1 Gam^H))``
(:func:`sensitivity_lower_bound`). For one pole and one zero this is Skogestad and
Postlethwaite's ``sqrt(sin^2 phi + cos^2 phi |z + p|^2 / |z - p|^2)``, and for a SISO plant
with one unstable pole ``|(z + p) / (z - p)|``; for a sampled SISO plant whose only zero
outside the circle is a simple one at infinity (``r = 1``) it is ``prod |p_i|`` over the
discrete unstable poles (``1 / |B(0)|``, ``B`` their Blaschke product in ``1/z``), and with
one unstable pole ``|p|^r``. When the data are all of the
constraints the bound is the exact infimum (Nevanlinna-Pick); the zeros are computed from the
Rosenbrock pencil of a square plant (a non-square plant contributes only its poles and its
zero at infinity), so L is a valid bound to the accuracy of the computed poles and zeros.

Examples
--------
>>> import mancal
>>> from mancal.loop.plant import realistic_plant
>>> from mancal.loop.sampled import sampled_plant
>>> from mancal.loop.sensitivity_bound import sensitivity_lower_bound
>>> b = sensitivity_lower_bound(sampled_plant(realistic_plant(mancal.load_system("prototype"))))
>>> round(b.value, 4), b.delay_multiplicity, b.unstable_poles.size
(1.1794, 2, 4)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import AugmentedLoop
from mancal.loop.sampled import SampledPlant

__all__ = ["plant_matrices", "SensitivityLowerBound", "sensitivity_lower_bound"]


def plant_matrices(plant: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None]:
    """``(A, B, C, Ts)`` of a sampled plant (``Ts`` its period) or a continuous one (``None``).

    Parameters
    ----------
    plant : SampledPlant or object with ``A, B, C``
        Not an augmented loop (the references choose their own controller order).

    Returns
    -------
    A, B, C : ndarray, shapes (n, n), (n, m), (q, n)
    Ts : float or None

    Raises
    ------
    ArgumentError
        An augmented loop, an object without ``A, B, C``, or matrices of mismatched shapes.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from mancal.loop.sensitivity_bound import plant_matrices
    >>> A, B, C, Ts = plant_matrices(SimpleNamespace(A=[[1.0]], B=[[1.0]], C=[[1.0]]))
    >>> A.shape, Ts
    ((1, 1), None)
    """
    if isinstance(plant, SampledPlant):
        return plant.A, plant.B, plant.C, plant.Ts
    if isinstance(plant, AugmentedLoop):
        raise ArgumentError("plant must be the plant (a SampledPlant, or an object with A, B, C), not an augmented "
                            "loop: the reference chooses its own controller order")
    try:
        A, B, C = (np.asarray(getattr(plant, k), dtype=float) for k in ("A", "B", "C"))
    except AttributeError:
        raise ArgumentError(f"plant must be a SampledPlant or have A, B, C, got {type(plant).__name__}") from None
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n or C.ndim != 2 or C.shape[1] != n:
        raise ArgumentError(f"plant A, B, C must have shapes (n, n), (n, m), (q, n), got {A.shape}, {B.shape}, "
                            f"{C.shape}")
    return A, B, C, None


@dataclass(frozen=True)
class SensitivityLowerBound:
    """The interpolation bound ``inf ||S||_inf >= value`` of a plant (module docstring).

    Attributes
    ----------
    value : float
        The bound (``>= 1``).
    unstable_poles : ndarray, shape (k,)
        The plant's poles in the unstable region (``z``, or ``s`` for a continuous plant).
    zeros : ndarray, shape (l,)
        Its finite zeros there that entered the bound.
    delay_multiplicity : int
        ``r`` of the zero at ``z = inf`` (``S = I + O(z^-r)``); ``0`` for a continuous plant.
    discrete : bool
    """

    value: float
    unstable_poles: np.ndarray = field(repr=False)
    zeros: np.ndarray = field(repr=False)
    delay_multiplicity: int
    discrete: bool


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _to_half_plane(points: np.ndarray, discrete: bool) -> np.ndarray:
    return (points - 1.0) / (points + 1.0) if discrete else points


def _unstable_poles(A: np.ndarray, C: np.ndarray, discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """Unstable eigenvalues and their output directions ``C v`` (columns)."""
    lam, V = scipy.linalg.eig(A)
    bad = np.abs(lam) > 1.0 if discrete else lam.real > 0.0
    return lam[bad], C @ V[:, bad]


def _unstable_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, poles: np.ndarray,
                    discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """Finite transmission zeros of a square plant in the unstable region, with their left
    directions ``y`` (``y^H G(z) = 0``, rows), from the Rosenbrock pencil."""
    n, m = B.shape
    q = C.shape[0]
    if m != q:
        return np.zeros(0, complex), np.zeros((0, q), complex)
    M = np.block([[A, B], [C, np.zeros((q, m))]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    ab, VL = scipy.linalg.eig(M, N, left=True, right=False, homogeneous_eigvals=True)
    alpha, beta = ab
    # beta ~ 0: the zeros at infinity (the delay's among them, accounted for exactly apart)
    finite = np.abs(beta) > 1e-10 * np.abs(alpha)
    z = alpha[finite] / beta[finite]
    Y = VL[n:, finite].conj().T
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)))
    keep = (np.abs(z) > 1.0) & (np.abs(z) < 1e8 * scale) if discrete else (z.real > 0.0) & (np.abs(z) < 1e8 * scale)
    # a zero on an unstable pole is a cancelled (hidden) mode: the loop cannot be stabilized
    # through it and the pencil's vector there is no zero direction
    for p in poles:
        keep &= np.abs(z - p) > 1e-8 * max(1.0, abs(p))
    keep &= np.linalg.norm(Y, axis=1) > 1e-12
    return z[keep], np.array([_unit(y) for y in Y[keep]]).reshape(-1, q)


def _delay_multiplicity(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> int:
    """``r``: one more than the number of leading Markov parameters ``C A^k B`` that are
    exactly zero (structurally, through the delay line; a tiny but nonzero one counts as not
    zero, which keeps the bound valid)."""
    r, AkB = 1, B
    while r <= A.shape[0] and not np.any(C @ AkB):
        AkB = A @ AkB
        r += 1
    return r


def _left_data(zeros_s: np.ndarray, Y: np.ndarray, r: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """``(J, X)``: the zeros as left-tangential data, the delay's ``s = 1`` as ``q`` Jordan
    blocks of size ``r`` (rows ``r - 1 - k`` of a block carry the ``k``-th derivative)."""
    blocks, rows = [], []
    if r > 0:
        Jr = np.eye(r) + np.eye(r, k=1)
        for lam in range(q):
            blocks.append(Jr)
            X = np.zeros((r, q))
            X[-1, lam] = 1.0
            rows.append(X)
    for s, y in zip(zeros_s, Y):
        blocks.append(np.array([[s]]))
        rows.append(y.conj()[None, :])
    if not blocks:
        return np.zeros((0, 0), complex), np.zeros((0, q), complex)
    return scipy.linalg.block_diag(*blocks).astype(complex), np.vstack(rows).astype(complex)


def _pick_value(J: np.ndarray, X: np.ndarray, poles_s: np.ndarray, U: np.ndarray) -> float:
    """The smallest ``gamma`` at which the bitangential Pick matrix is positive semidefinite."""
    if J.shape[0] == 0 or poles_s.size == 0:
        return 1.0
    P = np.diag(poles_s)
    L1 = scipy.linalg.solve_continuous_lyapunov(J, X @ X.conj().T)
    R = scipy.linalg.solve_continuous_lyapunov(P.conj().T, U.conj().T @ U)
    Gam = scipy.linalg.solve_sylvester(-J, P, -X @ U)
    # pseudo-inverses on the ranges: repeated data (the same point and direction twice) adds
    # nothing and leaves the matrices singular
    def half_inv(M: np.ndarray) -> np.ndarray:
        w, V = np.linalg.eigh(0.5 * (M + M.conj().T))
        ok = w > 1e-13 * max(float(w.max()), 1e-300)
        return V[:, ok] / np.sqrt(w[ok])
    Li, Ri = half_inv(L1), half_inv(R)
    T = Li.conj().T @ Gam @ Ri
    return math.sqrt(1.0 + float(np.linalg.norm(T, 2)) ** 2)


def sensitivity_lower_bound(plant: Any) -> SensitivityLowerBound:
    """``inf ||S||_inf >= L`` over all stabilizing controllers, by the bitangential Pick matrix
    of the unstable poles, the zeros in the unstable region and (sampled) the delay's zero at
    infinity (module docstring).

    Parameters
    ----------
    plant : SampledPlant or object with ``A, B, C``
        Sampled (with its delay line) or continuous, strictly proper.

    Returns
    -------
    SensitivityLowerBound

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> from mancal.loop.sensitivity_bound import sensitivity_lower_bound
    >>> # G = (4 - s) / ((s - 1)(s + 1)): one unstable pole p = 1, one zero z = 4
    >>> A, B, C = np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[4.0, -1.0]])
    >>> b = sensitivity_lower_bound(SimpleNamespace(A=A, B=B, C=C))
    >>> round(b.value, 12), round(5 / 3, 12)
    (1.666666666667, 1.666666666667)
    """
    A, B, C, Ts = plant_matrices(plant)
    discrete = Ts is not None
    poles, Upole = _unstable_poles(A, C, discrete)
    zeros, Y = _unstable_zeros(A, B, C, poles, discrete)
    r = _delay_multiplicity(A, B, C) if discrete else 0
    if np.any(np.linalg.norm(Upole, axis=0) == 0.0):
        raise NumericalError("an unstable pole of the plant is not seen by the sensors: no controller stabilizes it")
    U = np.column_stack([_unit(u) for u in Upole.T]) if poles.size else Upole
    J, X = _left_data(_to_half_plane(zeros, discrete), Y, r, C.shape[0])
    value = _pick_value(J, X, _to_half_plane(poles, discrete), U)
    return SensitivityLowerBound(value=value, unstable_poles=poles, zeros=zeros, delay_multiplicity=r,
                                 discrete=discrete)
