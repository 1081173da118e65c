"""ISO 14839-3 sensitivity of an output-feedback loop at the sensor point (SPEC section 9.5).

The standard injects a disturbance ``d`` into each sensor signal between the sensor and the
controller, with the other loops closed. With the controller input ``e = y + d`` and the
thesis's sign (``u = K e``, no minus), ``e = (I - G K)^-1 d``: the sensitivity matrix is
``S = (I - G K)^-1`` and its diagonal entry ``S_ii = 1 / (1 + L_i)`` is the sensitivity of
channel ``i`` with the loop broken there and the others closed. The MIMO figure is the
largest singular value of ``S``.

In the augmented static-output-feedback form (:mod:`mancal.loop.augment`,
:mod:`mancal.loop.sampled`) ``S`` has the realization::

    xbar' = Acl xbar + Bbar K [I; 0] d,    e = Cbar_y xbar + d,    Acl = Abar + Bbar K Cbar

evaluated at ``s = j w`` for a continuous loop and at ``z = exp(j w Ts)`` (``w`` up to the
Nyquist frequency ``pi / Ts``) for a sampled one, where the injection happens in the digital
signal and the discrete sensitivity is the exact one.

Examples
--------
>>> import mancal
>>> from mancal.loop import realistic_plant, pd2p, augment_plant
>>> from mancal.loop.sensitivity import sensor_sensitivity_peaks
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> par = pd2p(4, 4, tau=1e-4)
>>> res = sensor_sensitivity_peaks(augment_plant(plant, par.nk), par.K([-11155.7, -21.733]))
>>> len(res.peaks), res.zones[0] in "ABCD"
(4, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, NumericalError
from mancal.iso import iso_zone
from mancal.linalg.bilinear import bilinear_to_continuous

__all__ = ["sensor_sensitivity", "SensorSensitivity", "sensor_sensitivity_peaks", "hinf_peak", "mimo_sensitivity_rows"]


def _realization(loop: Any, K: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    K = np.asarray(K, dtype=float)
    if K.shape != loop.K_shape:
        raise ArgumentError(f"K must have shape {loop.K_shape}, got {K.shape}")
    q = loop.q
    Acl = loop.Abar + loop.Bbar @ K @ loop.Cbar
    Bd = loop.Bbar @ K[:, :q]
    Ce = loop.Cbar[:q]
    return Acl, Bd, Ce


def _points(omega: np.ndarray, Ts: float | None) -> np.ndarray:
    return np.exp(1j * omega * Ts) if Ts is not None else 1j * omega


def sensor_sensitivity(loop: Any, K: Any, omega: Any, *, Ts: float | None = None) -> np.ndarray:
    """``S = (I - G K)^-1`` at the sensor point, shape (len(omega), q, q).

    Parameters
    ----------
    loop : AugmentedPlant or DiscreteAugmented
    K : array_like, shape (m + nk, q + nk)
    omega : array_like, shape (k,)
        Angular frequencies in rad/s.
    Ts : float, optional
        Sampling period of a :class:`~mancal.loop.sampled.DiscreteAugmented` loop (evaluate
        at ``z = exp(j w Ts)``); ``None`` for a continuous one.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment
    >>> from mancal.loop.sensitivity import sensor_sensitivity
    >>> aug = augment([[0.0]], [[1.0]], [[1.0]], nk=0)     # G = 1/s, u = -2 e
    >>> S = sensor_sensitivity(aug, [[-2.0]], [2.0])
    >>> complex(np.round(S[0, 0, 0], 6))                    # s / (s + 2) at s = 2j
    (0.5+0.5j)
    """
    Acl, Bd, Ce = _realization(loop, K)
    w = np.asarray(omega, dtype=float).reshape(-1)
    lam = _points(w, Ts)
    n, q = Acl.shape[0], Ce.shape[0]
    out = np.empty((w.size, q, q), dtype=complex)
    I = np.eye(n)
    for k, l in enumerate(lam):
        out[k] = np.eye(q) + Ce @ np.linalg.solve(l * I - Acl, Bd)
    return out


@dataclass(frozen=True)
class SensorSensitivity:
    """Peaks of the sensitivity at the sensor point.

    Attributes
    ----------
    peaks : tuple of float
        ``max_w |S_ii(j w)|`` per channel (linear).
    peak_hz : tuple of float
        Where each peak is, Hz.
    zones : tuple of str
        ISO 14839-3 zone of each channel (:func:`mancal.iso.iso_zone`).
    mimo_peak : float
        ``max_w sigma_max(S)``.
    mimo_peak_hz : float
    omega : ndarray
        The grid used (rad/s), before the local refinement.
    """

    peaks: tuple[float, ...]
    peak_hz: tuple[float, ...]
    zones: tuple[str, ...]
    mimo_peak: float
    mimo_peak_hz: float
    omega: np.ndarray = field(repr=False)

    def to_dict(self, output_names: Any = None) -> dict:
        """JSON-ready form (the issue's ``sensitivity`` key): ``channels`` (each ``output``,
        ``peak``, ``peak_db``, ``frequency_hz``, ``zone``), ``mimo_peak``, ``mimo_peak_hz``.

        Parameters
        ----------
        output_names : sequence of str, optional
            The sensor channels' names (default ``y1``, ``y2``, ...).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment
        >>> from mancal.loop.sensitivity import sensor_sensitivity_peaks
        >>> res = sensor_sensitivity_peaks(augment([[0.0]], [[1.0]], [[1.0]], nk=0), [[-2.0]])
        >>> sorted(res.to_dict())
        ['channels', 'mimo_peak', 'mimo_peak_hz']
        """
        names = list(output_names) if output_names is not None else [f"y{k + 1}" for k in range(len(self.peaks))]
        if len(names) != len(self.peaks):
            raise ArgumentError(f"output_names must have {len(self.peaks)} names, got {len(names)}")
        return {
            "channels": [{"output": n, "peak": p, "peak_db": 20.0 * math.log10(p), "frequency_hz": f, "zone": z}
                         for n, p, f, z in zip(names, self.peaks, self.peak_hz, self.zones)],
            "mimo_peak": self.mimo_peak,
            "mimo_peak_hz": self.mimo_peak_hz,
        }


def _default_grid(Acl: np.ndarray, Ts: float | None, points: int) -> np.ndarray:
    if Ts is not None:
        hi = math.pi / Ts
        lo = hi * 1e-5
    else:
        mags = np.abs(np.linalg.eigvals(Acl))
        mags = mags[mags > 0]
        lo = (mags.min() if mags.size else 1.0) / 100.0
        hi = (mags.max() if mags.size else 1.0) * 100.0
    return np.logspace(math.log10(lo), math.log10(hi), points)


def _refine(fun, omega: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    from scipy.optimize import minimize_scalar  # loaded on use: ~0.1 s of start-up

    i = int(np.argmax(values))
    best_w, best_v = float(omega[i]), float(values[i])
    if 0 < i < omega.size - 1:
        res = minimize_scalar(lambda s: -fun(math.exp(s)), bounds=(math.log(omega[i - 1]), math.log(omega[i + 1])),
                              method="bounded", options={"xatol": 1e-10})
        if -res.fun > best_v:
            best_w, best_v = math.exp(res.x), float(-res.fun)
    return best_w, best_v


def _sigma_max(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, lam: complex) -> float:
    G = D + C @ np.linalg.solve(lam * np.eye(A.shape[0]) - A, B)
    return float(np.linalg.norm(G, 2))


def hinf_peak(A: Any, B: Any, C: Any, D: Any, *, Ts: float | None = None, lower: tuple[float, float] | None = None,
              rtol: float = 1e-10, max_iter: int = 50) -> tuple[float, float]:
    """The H-infinity norm ``max_w sigma_max(G(j w))`` of a stable system and where it is.

    Continuous ``G(s) = C (sI - A)^-1 B + D``: the Bruinsma-Steinbuch iteration on the
    Hamiltonian (Boyd, Balakrishnan and Kabamba 1989): ``gamma`` exceeds the norm exactly when

        H = [[A + B R^-1 D' C,             B R^-1 B'           ],
             [-C' (I + D R^-1 D') C,       -A' - C' D R^-1 B'  ]],   R = gamma^2 I - D'D

    has no eigenvalue on the imaginary axis; its imaginary eigenvalues ``j w_k`` bound the
    intervals where ``sigma_max > gamma``, and the next lower bound is the largest
    ``sigma_max`` at their midpoints -- a quadratically convergent lower bound, stopped when
    ``(1 + 2 rtol)`` times it leaves no imaginary eigenvalue: the result is certified to
    ``rtol``, independently of any frequency grid.

    Discrete (``Ts`` given, ``G(z)`` on ``|z| = 1``): the bilinear map ``z = (1 + s)/(1 - s)``,
    which maps the unit circle onto the imaginary axis and leaves the norm unchanged; the
    frequency comes back through ``w Ts = 2 atan(nu)``.

    Parameters
    ----------
    A, B, C, D : array_like
        A stable realization (Hurwitz, or Schur when ``Ts`` is given).
    Ts : float, optional
        Sampling period (s) of a discrete system.
    lower : (float, float), optional
        A known lower bound ``(value, w)`` (e.g. from a grid), to start from.
    rtol : float
        Relative accuracy of the certificate.
    max_iter : int

    Returns
    -------
    peak : float
    omega : float
        A frequency (rad/s) where ``sigma_max`` reaches ``peak`` (``0`` or ``inf``/Nyquist
        when the maximum is at an end).

    Raises
    ------
    NumericalError
        No convergence within ``max_iter`` iterations.

    Examples
    --------
    >>> from mancal.loop.sensitivity import hinf_peak
    >>> # 1 / (s^2 + 0.2 s + 1): peak 1 / (2 zeta sqrt(1 - zeta^2)) at sqrt(1 - 2 zeta^2)
    >>> peak, w = hinf_peak([[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    >>> round(peak, 8), round(w, 6), round(1 / (0.2 * 0.99 ** 0.5), 8), round(0.98 ** 0.5, 6)
    (5.02518908, 0.989949, 5.02518908, 0.989949)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    D = np.asarray(D, dtype=float)
    n = A.shape[0]
    if Ts is not None:
        # bilinear map to a continuous system with the same norm on the boundary
        Ac, Bc, Cc, Dc = bilinear_to_continuous(A, B, C, D)
        peak, nu = hinf_peak(Ac, Bc, Cc, Dc, lower=None if lower is None else
                             (lower[0], math.tan(lower[1] * Ts / 2.0)), rtol=rtol, max_iter=max_iter)
        return peak, (2.0 * math.atan(nu) / Ts if math.isfinite(nu) else math.pi / Ts)
    m = B.shape[1]
    p = C.shape[0]
    # start: the larger of the given bound, the ends (w = 0 and infinity) and the poles' frequencies
    cands = [(float(np.linalg.norm(D, 2)), math.inf)]
    if np.linalg.matrix_rank(A) == n:
        cands.append((_sigma_max(A, B, C, D, 0.0), 0.0))
    for lam in np.linalg.eigvals(A):
        w = abs(lam.imag) if abs(lam.imag) > 0 else abs(lam)
        cands.append((_sigma_max(A, B, C, D, 1j * w), w))
    if lower is not None:
        cands.append((float(lower[0]), float(lower[1])))
    g_lo, w_lo = max(cands, key=lambda c: c[0])
    for _ in range(max_iter):
        g = (1.0 + 2.0 * rtol) * g_lo
        R = g * g * np.eye(m) - D.T @ D
        Ri = np.linalg.inv(R)
        H = np.block([[A + B @ Ri @ D.T @ C, B @ Ri @ B.T],
                      [-C.T @ (np.eye(p) + D @ Ri @ D.T) @ C, -A.T - C.T @ D @ Ri @ B.T]])
        ev = np.linalg.eigvals(H)
        scale = max(1.0, float(np.max(np.abs(ev))))
        ws = np.sort(np.abs(ev[np.abs(ev.real) < 1e-8 * scale].imag))
        ws = np.unique(np.round(ws, 12)) if ws.size else ws
        if ws.size == 0:
            return float(g_lo), float(w_lo)
        # midpoints of consecutive crossings (and a lone crossing itself)
        mids = [ws[0]] if ws.size == 1 else [0.5 * (ws[k] + ws[k + 1]) for k in range(ws.size - 1)]
        best = max(((_sigma_max(A, B, C, D, 1j * w), w) for w in mids), key=lambda c: c[0])
        if best[0] <= g_lo * (1.0 + rtol):
            # the crossings are at the lower bound itself (a flat top): certified
            return float(g_lo), float(w_lo)
        g_lo, w_lo = float(best[0]), float(best[1])
    raise NumericalError(f"the H-infinity norm iteration did not converge in {max_iter} iterations")


def sensor_sensitivity_peaks(loop: Any, K: Any, *, Ts: float | None = None, omega: Any = None,
                             points: int = 2000, method: str = "grid") -> SensorSensitivity:
    """Per-channel and MIMO peaks of the sensitivity at the sensor point.

    The peak is searched on a log grid (default: two decades beyond the closed loop's
    eigenvalue moduli for a continuous loop; ``1e-5`` of Nyquist to Nyquist for a sampled
    one) and refined between the grid neighbours of the maximum. A grid can miss a very
    sharp peak; the verification by bisection on the Hamiltonian is left to the design layer.

    Parameters
    ----------
    loop : AugmentedPlant or DiscreteAugmented
    K : array_like
    Ts : float, optional
        Sampling period for a sampled loop.
    omega : array_like, optional
        Grid in rad/s.
    points : int
        Default grid size.
    method : {"grid", "hamiltonian"}
        ``"grid"``: the refined grid maximum (a lower bound of the peak). ``"hamiltonian"``:
        then certified to ``1e-10`` relative by :func:`hinf_peak` (a sharp peak the grid
        missed is found too).

    Returns
    -------
    SensorSensitivity

    Examples
    --------
    >>> from mancal.loop.augment import augment
    >>> from mancal.loop.sensitivity import sensor_sensitivity_peaks
    >>> res = sensor_sensitivity_peaks(augment([[0.0]], [[1.0]], [[1.0]], nk=0), [[-2.0]])
    >>> round(res.peaks[0], 3), res.zones               # s/(s+2) tends to 1 from below
    (1.0, ('A',))
    """
    if method not in ("grid", "hamiltonian"):
        raise ArgumentError(f"method must be 'grid' or 'hamiltonian', got {method!r}")
    Acl, Bd, Ce = _realization(loop, K)
    w = _default_grid(Acl, Ts, points) if omega is None else np.asarray(omega, dtype=float).reshape(-1)
    S = sensor_sensitivity(loop, K, w, Ts=Ts)
    q = Ce.shape[0]
    peaks, freqs, zones = [], [], []
    for i in range(q):
        def fi(x: float, i: int = i) -> float:
            return float(abs(sensor_sensitivity(loop, K, [x], Ts=Ts)[0, i, i]))
        wi, vi = _refine(fi, w, np.abs(S[:, i, i]))
        peaks.append(vi)
        freqs.append(wi / (2 * math.pi))
        zones.append(iso_zone(vi))

    def fm(x: float) -> float:
        return float(np.linalg.norm(sensor_sensitivity(loop, K, [x], Ts=Ts)[0], 2))

    wm, vm = _refine(fm, w, np.linalg.norm(S, ord=2, axis=(1, 2)))
    if method == "hamiltonian":
        I = np.eye(q)
        for i in range(q):
            vi, wi = hinf_peak(Acl, Bd[:, i:i + 1], Ce[i:i + 1], I[i:i + 1, i:i + 1], Ts=Ts,
                               lower=(peaks[i], 2 * math.pi * freqs[i]))
            peaks[i], freqs[i], zones[i] = vi, wi / (2 * math.pi), iso_zone(vi)
        vm, wm = hinf_peak(Acl, Bd, Ce, I, Ts=Ts, lower=(vm, wm))
    return SensorSensitivity(peaks=tuple(peaks), peak_hz=tuple(freqs), zones=tuple(zones), mimo_peak=vm,
                             mimo_peak_hz=wm / (2 * math.pi), omega=w)


def _resolvent_factors(ev: Any, z: complex) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(S, U, X, V)`` at the point ``z`` of the loop ``ev``: ``S = I + Ce R Bd`` and the factors
    of its derivatives ``dS_a = U E_a V``, ``d2S_ab = U (E_a X E_b + E_b X E_a) V`` with
    ``R = (zI - Acl)^-1`` (:mod:`mancal.loop.constrained`, section *Derivatives*)."""
    loop = ev.loop
    q = loop.q
    B, C = loop.Bbar, loop.Cbar
    Ibar = np.zeros((C.shape[0], q))
    Ibar[:q] = np.eye(q)
    n, mk = ev.Acl.shape[0], B.shape[1]
    sol = np.linalg.solve(z * np.eye(n) - ev.Acl, np.hstack([B, B @ ev.K @ Ibar]))
    U = C[:q] @ sol[:, :mk]
    X = C @ sol[:, :mk]
    V = C @ sol[:, mk:] + Ibar
    return Ibar.T @ V, U, X, V


def mimo_sensitivity_rows(ev: Any, omega: Any, Ts: float | None = None, hessian: bool = False,
                          weights: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``h_k = sigma_max(S(w_k))^2`` at the sensor point on a grid, with exact derivatives in ``theta``.

    With ``M = S^H S``, its largest eigenvalue ``lambda_1`` (simple) and eigenvectors ``u_k``:
    ``dh_a = u_1^H dM_a u_1``, ``dM_a = dS_a^H S + S^H dS_a``, and
    ``d2h_ab = Re(u_1^H d2M_ab u_1) + 2 Re sum_{k>1} (u_1^H dM_a u_k)(u_k^H dM_b u_1) / (lambda_1 - lambda_k)``
    with ``d2M_ab = d2S_ab^H S + S^H d2S_ab + dS_a^H dS_b + dS_b^H dS_a``. At a frequency where
    the peak of ``sigma_max`` is attained and strict, the derivative of the peak itself in
    ``theta`` is that of the row at the fixed frequency (Danskin: the peak frequency's own
    motion enters at second order only). A repeated ``sigma_max`` is not differentiable; the
    Hessian leaves out eigenvalue pairs closer than ``1e-12 lambda_1``. A structure whose
    ``K(theta)`` is not affine contributes its curvature ``<sum_k w_k dh_k/dK, d2K>``.

    Parameters
    ----------
    ev : LoopDerivatives
        The loop point (``Acl``, ``K``, ``loop``, ``par``).
    omega : array_like, shape (k,)
        rad/s.
    Ts : float, optional
        Sampling period of a sampled loop (``z = exp(j w Ts)``).
    hessian : bool
    weights : array_like, shape (k,), optional
        Multipliers of the rows for the Hessian (default ones).

    Returns
    -------
    h : ndarray, shape (k,)
    jac : ndarray, shape (k, p)
    hess : ndarray, shape (p, p) or None

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, decentralized_p
    >>> from mancal.loop.loop_derivatives import LoopDerivatives
    >>> from mancal.loop.sensitivity import mimo_sensitivity_rows
    >>> aug = augment([[0.0]], [[1.0]], [[1.0]], nk=0, Q=[[1.0]], R=[[1.0]])
    >>> h, J, _ = mimo_sensitivity_rows(LoopDerivatives(aug, decentralized_p(1, 1), [-2.0]), [2.0])
    >>> round(float(h[0]), 6)                      # |2j / (2j + 2)|^2
    0.5
    """
    w = np.asarray(omega, dtype=float).reshape(-1)
    lam = _points(w, Ts)
    par = ev.par
    affine = getattr(par, "affine", True)
    E = par.E if affine else par.jacobian(ev.theta)            # dK/dtheta_j at this point
    p = E.shape[0]
    h = np.empty(w.size)
    jac = np.empty((w.size, p))
    H = np.zeros((p, p)) if hessian else None
    GK = None if affine or not hessian else np.zeros(E.shape[1:])     # sum_k w_k dh_k/dK
    wts = np.ones(w.size) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    for k, z in enumerate(lam):
        S, U, X, V = _resolvent_factors(ev, complex(z))
        UE = np.einsum("ia,pab->pib", U, E)
        dS = UE @ V                                             # (p, q, q)
        ev_, Uv = np.linalg.eigh(S.conj().T @ S)
        u = Uv[:, -1]
        Su = S @ u
        dSu = dS @ u                                            # (p, q)
        h[k] = float(ev_[-1])
        jac[k] = 2.0 * (Su.conj() @ dSu.T).real
        if H is None or wts[k] == 0.0:
            continue
        EV = E @ V                                              # (p, m + nk, q)
        UEX = UE @ X                                            # (p, q, m + nk)
        d2Su = np.einsum("aic,bc->abi", UEX, EV @ u)            # (U E_a X E_b V) u
        d2Su = d2Su + np.transpose(d2Su, (1, 0, 2))
        Hk = 2.0 * (np.einsum("i,abi->ab", Su.conj(), d2Su).real + (dSu.conj() @ dSu.T).real)
        gap = ev_[-1] - ev_[:-1]
        ok = gap > 1e-12 * max(ev_[-1], 1e-300)
        if np.any(ok):
            # u_k^H dM_a u_1 = (S u_k)^H dS_a u_1 + (dS_a u_k)^H S u_1
            Uo = Uv[:, :-1][:, ok]
            C1 = np.einsum("qk,pq->pk", (S @ Uo).conj(), dSu) + np.einsum("pqk,q->pk", (dS @ Uo).conj(), Su)
            Hk = Hk + 2.0 * ((C1.conj() / gap[ok]) @ C1.T).real
        H += wts[k] * Hk
        if GK is not None:
            # dh/dK_ab = 2 Re((S u)^H U_a (V u)_b): the weight of a nonaffine map's curvature
            GK += 2.0 * wts[k] * np.outer(U.T @ Su.conj(), V @ u).real
    if H is not None and GK is not None:
        H += par.curvature(ev.theta, GK)
    return h, jac, None if H is None else 0.5 * (H + H.T)
