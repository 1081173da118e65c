"""Modal requirements of the closed loop as smooth NLP rows: a minimum damping ratio of every
mode and a minimum decay rate, with exact first and second derivatives in ``theta``.

Rows
----
For each closed-loop eigenvalue ``s`` (continuous loop: the eigenvalues of ``Acl``; sampled
loop: ``s = log(z) / Ts`` of the eigenvalues ``z`` of ``Phi``, its continuous equivalent) with
``x = Re s``, ``y = Im s``, ``r = |s|`` and the damping ratio ``zeta = -x / r``:

* damping ``zeta >= zeta_min``: the row ``1 - zeta(s) / zeta_min <= 0`` (a real negative
  eigenvalue has ``zeta = 1``);
* decay ``Re s <= -sigma_min``: the row ``1 + Re(s) / sigma_min <= 0``.

Both are normalized by their limit, so that a row's multiplier ``mu`` (in units of the cost)
gives the price of the requirement: ``dJ* / d limit = mu / limit`` at an active row.

Both are functions of ``(x, y)`` that are even in ``y``, so a conjugate pair has one value:
the member with ``Im s > 0`` and every real eigenvalue carry the rows, the member with
``Im s < 0`` carries a constant inactive row (``1 - 1 / zeta_min``, the value of a real
eigenvalue, and ``-1``) so that the number of rows stays the loop's order while pairs split
and merge. The rows are ordered by decreasing ``Im s``, then decreasing ``Re s``: an order
that changes only where two modes cross in frequency. The branch cut of ``log`` on the
negative real ``z`` axis does not matter: ``Re s`` and ``|s|`` are continuous across it.

Derivatives
-----------
``K(theta) = K0 + sum_i theta_i E_i`` (:class:`mancal.loop.augment.ControllerParametrization`)
makes the closed loop affine in ``theta``, ``dA_i = Bbar E_i Cbar`` and ``d2A = 0`` (a structure
whose ``K(theta)`` is not affine adds ``y_k Bbar d2K_ij Cbar v_k``, its gain map's curvature). For a
simple eigenvalue ``lambda_k`` with right and left eigenvectors ``v_k``, ``w_k``
(``w_k^H A = lambda_k w_k^H``) and ``y_k = w_k^H / (w_k^H v_k)``::

    d lambda_k / d theta_i = y_k dA_i v_k
    d2 lambda_k / d theta_i d theta_j = sum_{l != k} ((y_k dA_i v_l)(y_l dA_j v_k)
                                                     + (y_k dA_j v_l)(y_l dA_i v_k)) / (lambda_k - lambda_l)

and for the sampled loop ``ds = dz / (z Ts)``, ``d2s = (d2z / z - dz_i dz_j / z^2) / Ts``. The
rows then follow by the chain rule with ``zeta_x = -y^2 / r^3``, ``zeta_y = x y / r^3``,
``zeta_xx = 3 x y^2 / r^5``, ``zeta_xy = y (y^2 - 2 x^2) / r^5``, ``zeta_yy = x (x^2 - 2 y^2) / r^5``.

At a repeated eigenvalue the rows are not differentiable (a defective one moves as the
square root of the step, a semisimple one along directions that depend on the step); there
the first derivative above is that of the eigenvector pair LAPACK returns, and the second
leaves out the terms of eigenvalue pairs closer than ``1e-9`` of the spectrum's scale, where
``1 / (lambda_k - lambda_l)`` has no meaning. A double eigenvalue that a symmetry of the loop
keeps double (an axially symmetric rotor at rest with the x and y channels tied: every mode is
an x and a y copy) is differentiable along the parameters that keep the symmetry: ``dA``
acts on its eigenspace as a multiple of the identity, so the formula gives the same derivative
for any basis LAPACK returns, and the cross terms inside the pair, zero in exact arithmetic,
are the ones left out. :class:`ModalSpectrum` reports each
eigenvalue's condition number ``|v_k| |w_k| / |w_k^H v_k|`` and the smallest gap, so that a
result at such a point can be recognized; a generic optimum has simple eigenvalues.

Examples
--------
>>> import numpy as np
>>> from mancal.loop.requirements import modal_spectrum
>>> sp = modal_spectrum([[0.0, 1.0], [-4.0, -0.4]], [])       # s^2 + 0.4 s + 4: zeta = 0.1
>>> np.round(sp.zeta[sp.carries], 6).tolist()
[0.1]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence, cast

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.augment import ControllerParametrization
from mancal.loop.loop_derivatives import sym

__all__ = ["KINDS", "ModalRequirement", "ModalSpectrum", "modal_spectrum", "modal_rows", "attained",
           "requirement_spectra", "damping_ratios", "spectrum_of", "parameter_directions", "requirement_rows"]

#: The requirement kinds: a minimum damping ratio and a minimum decay rate (1/s).
KINDS = ("damping", "decay")
#: Relative eigenvalue gap below which a pair is treated as repeated in the second derivative.
_GAP = 1e-9


@dataclass(frozen=True)
class ModalRequirement:
    """A minimum damping ratio or decay rate of every closed-loop mode.

    Attributes
    ----------
    kind : {"damping", "decay"}
    limit : float
        ``zeta_min`` in (0, 1) for damping; ``sigma_min > 0`` (1/s) for decay.
    name : str
        The report's name (default from kind and limit).
    scenarios : tuple of AugmentedPlant or DiscreteAugmented
        Further models of the same loop (another speed, modal frequencies shifted by their
        uncertainty: the multi-model scenarios of :mod:`mancal.laws.robust`) on which the
        requirement holds as well, with the same controller; their rows follow the nominal
        loop's, ``n`` per model. A point where the controller does not stabilize one of them
        has no rows (the optimizer backtracks); since a damping row does not see a real
        eigenvalue creep towards zero (its damping ratio stays 1) and a scenario model has no
        cost that grows there, pair a damping requirement on scenarios with a decay one.

    Examples
    --------
    >>> from mancal.loop.requirements import ModalRequirement
    >>> ModalRequirement("damping", 0.05).name
    'damping ratio >= 0.05'
    >>> ModalRequirement("decay", 0.0)
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: decay: sigma_min must be finite and > 0 (1/s), got 0.0
    """

    kind: str
    limit: float
    name: str = ""
    scenarios: tuple = field(default=(), repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ArgumentError(f"a modal requirement is one of {', '.join(KINDS)}, got {self.kind!r}")
        v = float(self.limit)
        if self.kind == "damping" and not (0.0 < v < 1.0):
            raise ArgumentError(f"damping: zeta_min must be in (0, 1), got {self.limit!r}")
        if self.kind == "decay" and not (math.isfinite(v) and v > 0.0):
            raise ArgumentError(f"decay: sigma_min must be finite and > 0 (1/s), got {self.limit!r}")
        object.__setattr__(self, "limit", v)
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        if not self.name:
            shown = f"damping ratio >= {v:g}" if self.kind == "damping" else f"decay rate >= {v:g} 1/s"
            if self.scenarios:
                shown += f" (nominal and {len(self.scenarios)} scenario models)"
            object.__setattr__(self, "name", shown)

    def row_count(self, n: int) -> int:
        """Rows of the requirement on a loop of order ``n``: ``n`` per model.

        Examples
        --------
        >>> from mancal.loop.requirements import ModalRequirement
        >>> ModalRequirement("decay", 2.0).row_count(6)
        6
        """
        return n * (1 + len(self.scenarios))

    @property
    def unit(self) -> str:
        """``""`` for a damping ratio, ``"1/s"`` for a decay rate."""
        return "" if self.kind == "damping" else "1/s"


@dataclass(frozen=True)
class ModalSpectrum:
    """The closed loop's modes in row order with their first derivatives.

    Attributes
    ----------
    s : ndarray, shape (n,), complex
        Continuous(-equivalent) eigenvalues (1/s), ordered by decreasing ``Im``, then ``Re``.
    carries : ndarray, shape (n,), bool
        Whether the mode carries a row (``Im s >= 0`` and ``z != 0``).
    ds : ndarray, shape (n, p), complex
        ``ds_k / dtheta_i``.
    condition : ndarray, shape (n,)
        Eigenvalue condition numbers ``|v_k| |w_k| / |w_k^H v_k|``.
    min_gap : float
        Smallest ``|lambda_k - lambda_l|`` over distinct ``k, l`` relative to the largest
        ``|lambda|`` (of ``Acl``, or of ``Phi``).
    lam : ndarray, shape (n,), complex
        The eigenvalues of ``Acl`` (``Phi``) in the same order.
    M : ndarray, shape (p, n, n), complex
        ``y_k dA_i v_l``: the parameter directions in the eigenbasis (for the second derivatives).
    Ts : float or None
        Sampling period of a sampled loop.
    curvature : callable or None
        ``k -> y_k (d2Acl / dtheta2) v_k``, shape (p, p), for a closed loop that is not affine
        in ``theta`` (``None``: affine, ``d2A = 0``).
    """

    s: np.ndarray = field(repr=False)
    carries: np.ndarray = field(repr=False)
    ds: np.ndarray = field(repr=False)
    condition: np.ndarray = field(repr=False)
    min_gap: float
    lam: np.ndarray = field(repr=False)
    M: np.ndarray = field(repr=False)
    Ts: float | None = None
    curvature: Callable[[int], np.ndarray] | None = field(default=None, repr=False)
    left: np.ndarray | None = field(default=None, repr=False)
    right: np.ndarray | None = field(default=None, repr=False)

    @property
    def zeta(self) -> np.ndarray:
        """Damping ratios ``-Re s / |s|`` of the modes (1 where ``s`` is ``-inf``)."""
        return damping_ratios(self.s)


def damping_ratios(s: Any) -> np.ndarray:
    """``zeta = -Re s / |s|`` of continuous eigenvalues (``1`` for ``s = -inf`` or ``0``).

    Examples
    --------
    >>> from mancal.loop.requirements import damping_ratios
    >>> damping_ratios([-1 + 1j, -2.0, 3j]).round(6).tolist()
    [0.707107, 1.0, -0.0]
    """
    s = np.asarray(s, dtype=complex).reshape(-1)
    r = np.abs(s)
    out = np.ones(s.size)
    ok = np.isfinite(r) & (r > 0)
    out[ok] = -s.real[ok] / r[ok]
    return out


def modal_spectrum(Acl: Any, dA: Sequence[np.ndarray], Ts: float | None = None) -> ModalSpectrum:
    """Eigenvalues of the closed loop, continuous equivalents, and their first derivatives.

    Parameters
    ----------
    Acl : array_like, shape (n, n)
        ``Acl`` of a continuous loop, ``Phi`` of a sampled one.
    dA : sequence of ndarray, each shape (n, n)
        ``dAcl / dtheta_i`` (``Bbar E_i Cbar``).
    Ts : float, optional
        Sampling period (s) of a sampled loop: ``s = log(z) / Ts``.

    Returns
    -------
    ModalSpectrum

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.requirements import modal_spectrum
    >>> sp = modal_spectrum([[0.0, 1.0], [-4.0, -0.4]], [np.array([[0.0, 0.0], [-1.0, 0.0]])])
    >>> np.round(sp.s, 6).tolist(), sp.carries.tolist()
    ([(-0.2+1.989975j), (-0.2-1.989975j)], [True, False])
    """
    A = np.asarray(Acl, dtype=float)
    n = A.shape[0]
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    den = np.einsum("ik,ik->k", vl.conj(), vr)
    cond = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0) / np.maximum(np.abs(den), 1e-300)
    Y = (vl.conj() / den[None, :]).T                         # rows y_k, y_k v_k = 1
    dAs = np.asarray(list(dA), dtype=float).reshape(-1, n, n)
    M = np.einsum("ka,iab,bl->ikl", Y, dAs, vr) if dAs.size else np.zeros((0, n, n), dtype=complex)
    dlam = np.einsum("ikk->ki", M) if M.size else np.zeros((n, 0), dtype=complex)
    if Ts is None:
        s, ds = lam.astype(complex), dlam
        zero = np.zeros(n, dtype=bool)
    else:
        zero = np.abs(lam) < 1e-300
        z = np.where(zero, 1.0, lam)
        s = np.where(zero, -np.inf, np.log(z.astype(complex)) / Ts)
        ds = dlam / (z[:, None] * Ts)
    order = np.lexsort((-np.nan_to_num(s.real, neginf=-1e300), -s.imag))
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    diff = np.abs(lam[:, None] - lam[None, :]) + np.diag(np.full(n, np.inf))
    gap = float(np.min(diff)) / scale if n > 1 else math.inf
    carries = (s.imag >= 0) & ~zero
    return ModalSpectrum(s=s[order], carries=carries[order], ds=ds[order], condition=cond[order], min_gap=gap,
                         lam=lam[order], M=M[:, order][:, :, order], Ts=Ts, left=Y[order], right=vr[:, order])


def _second(sp: ModalSpectrum, k: int) -> np.ndarray:
    """``d2 s_k / dtheta_i dtheta_j``, shape (p, p), complex (pairs closer than the gap left out)."""
    lam, M = sp.lam, sp.M
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    dl = lam[k] - lam
    ok = np.abs(dl) > _GAP * scale
    ok[k] = False
    inv = np.zeros(lam.size, dtype=complex)
    inv[ok] = 1.0 / dl[ok]
    # sum_l M_i[k, l] M_j[l, k] / (lambda_k - lambda_l), symmetrized in (i, j)
    T = np.einsum("il,jl->ij", M[:, k, :] * inv[None, :], M[:, :, k])
    d2lam = T + T.T
    if sp.curvature is not None:
        d2lam = d2lam + sp.curvature(k)
    if sp.Ts is None:
        return d2lam
    z = lam[k]
    dz = M[:, k, k]
    return (d2lam / z - np.outer(dz, dz) / z ** 2) / sp.Ts


def _row_derivatives(kind: str, limit: float, s: complex, ds: np.ndarray, d2s: np.ndarray | None
                     ) -> tuple[float, np.ndarray, np.ndarray | None]:
    """Value, gradient and Hessian of one carrying row from ``s``, ``ds``, ``d2s``."""
    x, y = s.real, s.imag
    dx, dy = ds.real, ds.imag
    if kind == "decay":
        return 1.0 + x / limit, dx / limit, None if d2s is None else d2s.real / limit
    r = math.hypot(x, y)
    zx, zy = -y * y / r ** 3, x * y / r ** 3
    value = 1.0 + x / (r * limit)
    grad = -(zx * dx + zy * dy) / limit
    if d2s is None:
        return value, grad, None
    zxx, zxy, zyy = 3 * x * y * y / r ** 5, y * (y * y - 2 * x * x) / r ** 5, x * (x * x - 2 * y * y) / r ** 5
    H = (zxx * np.outer(dx, dx) + zxy * (np.outer(dx, dy) + np.outer(dy, dx)) + zyy * np.outer(dy, dy)
         + zx * d2s.real + zy * d2s.imag)
    return value, grad, -H / limit


def modal_rows(ev: Any, req: ModalRequirement, hessian: bool = False, weights: np.ndarray | None = None,
               spectrum: ModalSpectrum | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The rows of one requirement at the loop point ``ev``, their Jacobian and weighted Hessian.

    Parameters
    ----------
    ev : LoopDerivatives
        Its ``Acl`` (``Phi``), ``dA`` and ``discrete``; the loop's ``Ts`` for a sampled one.
    req : ModalRequirement
    hessian : bool
    weights : ndarray, shape (n,), optional
        The rows' multipliers: the Hessian is ``sum_k weights_k d2 g_k`` (default ones).
    spectrum : ModalSpectrum, optional
        Reused when given (the same point).

    Returns
    -------
    g : ndarray, shape (n,)
        ``<= 0`` where the requirement holds (module docstring).
    jac : ndarray, shape (n, p)
    hess : ndarray, shape (p, p) or None

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, filtered_pd
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.requirements import ModalRequirement, modal_rows
    >>> aug = augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], nk=1, Q=np.eye(2), R=[[1.0]])
    >>> ev = LoopDerivatives(aug, filtered_pd(1, 1, tau=0.01), [-3.0, -0.2])
    >>> g, J, _ = modal_rows(ev, ModalRequirement("damping", 0.5))
    >>> g.shape, J.shape, bool(g.max() > 0)          # the pair is damped by 0.08 < 0.5
    ((3,), (3, 2), True)
    """
    sp = spectrum if spectrum is not None else spectrum_of(ev)
    n, p = sp.s.size, sp.ds.shape[1]
    g = np.empty(n)
    jac = np.zeros((n, p))
    H = np.zeros((p, p)) if hessian else None
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float).reshape(n)
    idle = 1.0 - 1.0 / req.limit if req.kind == "damping" else -1.0
    for k in range(n):
        if not sp.carries[k]:
            g[k] = idle
            continue
        need = hessian and w[k] != 0.0
        v, gr, Hk = _row_derivatives(req.kind, req.limit, complex(sp.s[k]), sp.ds[k], _second(sp, k) if need
                                     else None)
        g[k], jac[k] = v, gr
        if need and H is not None and Hk is not None:
            H += w[k] * Hk
    return g, jac, None if H is None else sym(H)


def spectrum_of(ev: Any, loop: Any = None) -> ModalSpectrum:
    """The :class:`ModalSpectrum` of a :class:`mancal.loop.loop_derivatives.LoopDerivatives` point,
    or of the same controller on another model ``loop`` of the same shapes (a scenario).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.requirements import spectrum_of
    >>> aug = augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> spectrum_of(LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])).s.tolist()
    [(-2+0j)]
    """
    if loop is None:
        Ts = float(ev.loop.Ts) if ev.discrete else None
        sp = modal_spectrum(ev.Acl, ev.dA, Ts)
        loop = ev.loop
    else:
        if (loop.Abar.shape, loop.K_shape, type(loop)) != (ev.loop.Abar.shape, ev.loop.K_shape, type(ev.loop)):
            raise ArgumentError(f"a scenario model has {loop.Abar.shape[0]} loop states and gain {loop.K_shape}; "
                                f"the loop {ev.loop.Abar.shape[0]} and {ev.loop.K_shape}")
        jac = getattr(ev.par, "jacobian", None)
        dK = ev.par.E if jac is None else jac(ev.theta)
        sp = modal_spectrum(loop.Abar + loop.Bbar @ ev.K @ loop.Cbar, [loop.Bbar @ D @ loop.Cbar for D in dK],
                            float(loop.Ts) if ev.discrete else None)
    if getattr(ev.par, "affine", True):
        return sp
    # a nonaffine K(theta) (a block structure): y_k Bbar d2K Cbar v_k is the gain map's curvature
    # contracted with G = (y_k Bbar)' (Cbar v_k)', real and imaginary parts apart
    gm, B, C, theta = ev.par.gain_map(), loop.Bbar, loop.Cbar, ev.theta

    def curvature(k: int) -> np.ndarray:
        G = np.outer(cast(np.ndarray, sp.left)[k] @ B, C @ cast(np.ndarray, sp.right)[:, k])
        return np.asarray(gm.curvature(theta, G.real)) + 1j * np.asarray(gm.curvature(theta, G.imag))

    return replace(sp, curvature=curvature)


def parameter_directions(loop: Any, par: ControllerParametrization) -> list[np.ndarray]:
    """``dAcl / dtheta_i = Bbar E_i Cbar`` of a loop and a parametrization.

    Examples
    --------
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.requirements import parameter_directions
    >>> parameter_directions(augment([[-1.0]], [[1.0]], [[1.0]], nk=0), decentralized_p(1, 1))[0].tolist()
    [[1.0]]
    """
    return [loop.Bbar @ Ei @ loop.Cbar for Ei in par.E]


def requirement_spectra(ev: Any, req: ModalRequirement) -> list[ModalSpectrum]:
    """The spectra the requirement's rows come from: the loop's, then each scenario model's.

    Examples
    --------
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.requirements import ModalRequirement, requirement_spectra
    >>> aug, slow = (augment([[a]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]]) for a in (-1.0, -0.5))
    >>> ev = LoopDerivatives(aug, decentralized_p(1, 1), [-1.0])
    >>> [sp.s.tolist() for sp in requirement_spectra(ev, ModalRequirement("decay", 1.0, scenarios=(slow,)))]
    [[(-2+0j)], [(-1.5+0j)]]
    """
    return [spectrum_of(ev)] + [spectrum_of(ev, lp) for lp in req.scenarios]


def attained(req: ModalRequirement, spectrum: ModalSpectrum | Sequence[ModalSpectrum]) -> tuple[float, complex]:
    """The attained value of a requirement and the mode that attains it (over several models'
    spectra: the worst).

    Returns
    -------
    value : float
        The smallest damping ratio, or the smallest decay rate ``-max Re s`` (1/s), over the
        modes that carry rows (``+inf``/``1`` with none).
    s : complex
        That mode's continuous(-equivalent) eigenvalue (1/s).

    Examples
    --------
    >>> from mancal.loop.requirements import ModalRequirement, attained, modal_spectrum
    >>> sp = modal_spectrum([[0.0, 1.0], [-4.0, -0.4]], [])
    >>> v, s = attained(ModalRequirement("damping", 0.05), sp)
    >>> round(v, 6), round(s.real, 6)
    (0.1, -0.2)
    """
    if not isinstance(spectrum, ModalSpectrum):
        return min((attained(req, sp) for sp in spectrum), key=lambda vs: vs[0])
    s = spectrum.s[spectrum.carries]
    if s.size == 0:
        return (1.0 if req.kind == "damping" else math.inf), complex(-math.inf)
    vals = damping_ratios(s) if req.kind == "damping" else -s.real
    k = int(np.argmin(vals))
    return float(vals[k]), complex(s[k])


def requirement_rows(ev: Any, reqs: Sequence[ModalRequirement], hessian: bool = False,
                     weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The rows of several requirements at one point (one eigendecomposition), stacked.

    Parameters
    ----------
    ev : LoopDerivatives
    reqs : sequence of ModalRequirement
    hessian : bool
    weights : ndarray, shape (r,), optional
        Multipliers of the stacked rows (``r = sum req.row_count(n)``: each requirement's rows
        on the loop, then on each of its scenario models).

    Returns
    -------
    g : ndarray, shape (r,)
    jac : ndarray, shape (r, p)
    hess : ndarray, shape (p, p) or None

    Raises
    ------
    NumericalError
        The controller does not stabilize a scenario model (no rows there: the optimizer
        treats the point as it treats an unstable nominal loop).

    Examples
    --------
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.requirements import ModalRequirement, requirement_rows
    >>> ev = LoopDerivatives(augment([[-1.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]]),
    ...                      decentralized_p(1, 1), [-1.0])
    >>> requirement_rows(ev, [ModalRequirement("decay", 1.0)])[0].tolist()     # s = -2: 1 - 2/1
    [-1.0]
    """
    p = np.asarray(ev.theta).size
    if not reqs:
        return np.zeros(0), np.zeros((0, p)), np.zeros((p, p)) if hessian else None
    nominal = spectrum_of(ev)
    n = nominal.s.size
    wts = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    g, jac = [], []
    H = np.zeros((p, p)) if hessian else None
    r = 0
    for req in reqs:
        spectra = [nominal] + [spectrum_of(ev, lp) for lp in req.scenarios]
        for k, sp in enumerate(spectra[1:]):
            if np.any(sp.s.real >= 0):
                # an unstable model's real eigenvalue has a flat damping row (zeta = -1): refuse the
                # point as the nominal loop's own instability is refused (IPOPT backtracks)
                raise NumericalError(f"{req.name}: the controller does not stabilize scenario model {k + 1} "
                                     f"(an eigenvalue at Re s = {float(np.max(sp.s.real)):.4g} 1/s)")
        for sp in spectra:
            wa = None if wts is None else wts[r:r + n]
            need = bool(hessian and (wa is None or np.any(wa != 0.0)))
            v, j, h = modal_rows(ev, req, hessian=need, weights=wa, spectrum=sp)
            g.append(v)
            jac.append(j)
            if H is not None and h is not None:
                H += h
            r += n
    return np.concatenate(g), np.vstack(jac), H
