"""Fixed-order controllers as static output feedback on the augmented plant (SPEC section 9.2).

Plant ``xp' = A xp + B u``, ``y = C xp``; controller ``z' = A_K z + B_K y``,
``u = C_K z + D_K y``. With ``xbar = [xp; z]``::

    Abar = [[A, 0], [0, 0]]    Bbar = [[B, 0], [0, I]]    Cbar = [[C, 0], [0, I]]
    ubar = [u; z'] = K ybar,   ybar = [y; z],   K = [[D_K, C_K], [B_K, A_K]]

and the closed loop is ``xbar' = (Abar + Bbar K Cbar) xbar``. A controller structure is an
affine parametrization ``K(theta) = K_0 + sum_j theta_j E_j``: fixed entries (filter poles)
in ``K_0``, free or tied gains in the ``E_j``.

Structures built here, each channel pairing input ``i`` with sensor output ``j``
(default ``i`` with ``i``):

* ``decentralized_p``: ``u_i = k_p y_j`` (no controller state);
* ``filtered_pd``: ``u_i = k_p y_j + k_d (y_j - z)/tau``, ``z' = (y_j - z)/tau`` -- the
  derivative through a first-order filter of fixed time constant ``tau``
  (``C(s) = k_p + k_d s / (tau s + 1)``); one state per channel;
* ``pid``: the filtered PD plus ``k_i w``, ``w' = y_j``; two states per channel;
* ``pd2p``: the thesis's PD2p realized from the sensors: the filtered PD with one ``k_p`` and
  one ``k_d`` shared by every channel (``tied=True``).

Signs follow the thesis (``u = F x``): a stabilizing PD has negative gains.

Examples
--------
>>> from mancal.loop.augment import filtered_pd
>>> par = filtered_pd(2, 2, tau=1e-4)
>>> par.names, par.nk
(('kp1', 'kd1', 'kp2', 'kd2'), 2)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.nlp.lq_engine import AffineGain, LQLoop

__all__ = ["AugmentedLoop", "augment_blocks", "check_order",
           "AugmentedPlant", "ControllerParametrization", "augment", "decentralized_p",
           "filtered_pd", "pid", "pd2p", "closed_loop", "augment_plant"]


@dataclass(frozen=True)
class AugmentedLoop:
    """The static-output-feedback form ``ubar = K Cbar xbar`` common to every augmented loop.

    The continuous (:class:`AugmentedPlant`), sampled
    (:class:`mancal.loop.sampled.DiscreteAugmented`) and time-periodic sampled loop
    (:class:`mancal.loop.periodic.PeriodicAugmented`) all extend it with their weights and
    bookkeeping; the blocks come from :func:`augment_blocks`.

    Attributes
    ----------
    Abar : ndarray, shape (..., nbar, nbar)
        One matrix, or one per sample (a periodic loop: shape (steps, nbar, nbar)).
    Bbar : ndarray, shape (..., nbar, m + nk)
    Cbar : ndarray, shape (q + nk, nbar)
    m, q, nk : int
        Plant inputs, measured outputs, controller order.
    """

    Abar: np.ndarray = field(repr=False)
    Bbar: np.ndarray = field(repr=False)
    Cbar: np.ndarray = field(repr=False)
    m: int
    q: int
    nk: int

    @property
    def K_shape(self) -> tuple[int, int]:
        """Shape ``(m + nk, q + nk)`` of ``K``."""
        return (self.m + self.nk, self.q + self.nk)

    @property
    def nbar(self) -> int:
        """Number of loop states (plant, delay line and controller)."""
        return self.Abar.shape[-1]

    def closed_loop(self, K: Any) -> np.ndarray:
        """``Abar + Bbar K Cbar``, shape (..., nbar, nbar) (one per sample for a periodic loop).

        Examples
        --------
        >>> from mancal.loop.augment import augment
        >>> augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], nk=0).closed_loop([[-2.0]]).tolist()
        [[0.0, 1.0], [-1.0, 0.0]]
        """
        K = np.asarray(K, dtype=float)
        if K.shape != self.K_shape:
            raise ArgumentError(f"K must have shape {self.K_shape}, got {K.shape}")
        return self.Abar + self.Bbar @ (K @ self.Cbar)


def augment_blocks(A: np.ndarray, B: np.ndarray, C: np.ndarray, nk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Abar = blkdiag(A, 0)``, ``Bbar = blkdiag(B, I)``, ``Cbar = blkdiag(C, I)`` for a
    controller of order ``nk`` (``A``, ``B`` may be stacks, one per sample).

    Parameters
    ----------
    A : ndarray, shape (..., N, N)
    B : ndarray, shape (..., N, m)
    C : ndarray, shape (q, N)
    nk : int

    Returns
    -------
    Abar : ndarray, shape (..., N + nk, N + nk)
    Bbar : ndarray, shape (..., N + nk, m + nk)
    Cbar : ndarray, shape (q + nk, N + nk)

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment_blocks
    >>> Abar, Bbar, Cbar = augment_blocks(np.zeros((2, 2)), np.ones((2, 1)), np.ones((1, 2)), 1)
    >>> Bbar.tolist()
    [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    """
    lead = A.shape[:-2]
    N, m, q = A.shape[-1], B.shape[-1], C.shape[0]
    Abar = np.zeros(lead + (N + nk, N + nk))
    Abar[..., :N, :N] = A
    Bbar = np.zeros(lead + (N + nk, m + nk))
    Bbar[..., :N, :m] = B
    Bbar[..., N:, m:] = np.eye(nk)
    Cbar = np.zeros((q + nk, N + nk))
    Cbar[:q, :N] = C
    Cbar[q:, N:] = np.eye(nk)
    return Abar, Bbar, Cbar


def check_order(nk: Any) -> int:
    """The controller order ``nk`` as an ``int`` (a whole number ``>= 0``).

    Raises
    ------
    ArgumentError
        ``nk`` is not a whole number ``>= 0``.

    Examples
    --------
    >>> from mancal.loop.augment import check_order
    >>> check_order(2.0)
    2
    """
    if isinstance(nk, bool) or int(nk) != nk or nk < 0:
        raise ArgumentError(f"nk must be a whole number >= 0, got {nk!r}")
    return int(nk)


@dataclass(frozen=True)
class AugmentedPlant(AugmentedLoop):
    """The augmented plant of a plant and a controller order ``nk``, with its LQ weights.

    Attributes
    ----------
    Abar : ndarray, shape (N + nk, N + nk)
    Bbar : ndarray, shape (N + nk, m + nk)
    Cbar : ndarray, shape (q + nk, N + nk)
    Qbar : ndarray, shape (N + nk, N + nk)
        ``blkdiag(Q_plant, 0)``: controller states are not weighted.
    Rbar : ndarray, shape (m + nk, m + nk)
        ``blkdiag(R_plant, 0)``: only the command ``u`` of ``ubar = [u; z']`` is weighted.
    N, m, q, nk : int
    """

    Qbar: np.ndarray = field(repr=False)
    Rbar: np.ndarray = field(repr=False)
    N: int

    def initial_weight(self, Xp0: Any) -> np.ndarray:
        """``W = blkdiag(Xp0, 0_nk)``: plant initial-state second moment, controller at rest.

        Parameters
        ----------
        Xp0 : array_like, shape (N, N)
            ``E[xp0 xp0']`` (``xp0 xp0'`` for one initial state).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import augment
        >>> aug = augment(np.eye(2) * -1, np.ones((2, 1)), np.ones((1, 2)), nk=1)
        >>> aug.initial_weight(np.eye(2)).shape
        (3, 3)
        """
        X = np.asarray(Xp0, dtype=float)
        if X.shape != (self.N, self.N):
            raise ArgumentError(f"Xp0 must have shape ({self.N}, {self.N}), got {X.shape}")
        W = np.zeros((self.N + self.nk, self.N + self.nk))
        W[: self.N, : self.N] = X
        return W

    def lq_loop(self) -> LQLoop:
        """The loop data of the LQ engine (:mod:`mancal.nlp.lq_engine`), continuous.

        Examples
        --------
        >>> from mancal.loop.augment import augment
        >>> lp = augment([[-1.0]], [[1.0]], [[1.0]], nk=1).lq_loop()
        >>> lp.n, lp.m, lp.q, lp.discrete
        (2, 2, 2, False)
        """
        return LQLoop(A=self.Abar, B=self.Bbar, C=self.Cbar, Q=self.Qbar, R=self.Rbar, dt=None)


def augment(A: Any, B: Any, C: Any, nk: int, Q: Any = None, R: Any = None) -> AugmentedPlant:
    """Build ``Abar, Bbar, Cbar`` (and the weights) for a controller of order ``nk``.

    Parameters
    ----------
    A, B, C : array_like, shapes (N, N), (N, m), (q, N)
        The plant (e.g. a :class:`mancal.loop.plant.RealisticPlant`'s ``A, B, C``).
    nk : int
        Controller order, ``>= 0``.
    Q : array_like, shape (N, N), optional
        Plant state weight (default zero).
    R : array_like, shape (m, m), optional
        Weight on ``u`` (default zero).

    Returns
    -------
    AugmentedPlant

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment
    >>> aug = augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], nk=1)
    >>> aug.Bbar.tolist()
    [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ArgumentError(f"A must be square, got shape {A.shape}")
    N = A.shape[0]
    if B.ndim != 2 or B.shape[0] != N:
        raise ArgumentError(f"B must have {N} rows, got shape {B.shape}")
    if C.ndim != 2 or C.shape[1] != N:
        raise ArgumentError(f"C must have {N} columns, got shape {C.shape}")
    nk = check_order(nk)
    m, q = B.shape[1], C.shape[0]
    Abar, Bbar, Cbar = augment_blocks(A, B, C, nk)
    Qbar = np.zeros_like(Abar)
    if Q is not None:
        Qbar[:N, :N] = np.asarray(Q, dtype=float)
    Rbar = np.zeros((m + nk, m + nk))
    if R is not None:
        Rbar[:m, :m] = np.asarray(R, dtype=float)
    return AugmentedPlant(Abar=Abar, Bbar=Bbar, Cbar=Cbar, Qbar=Qbar, Rbar=Rbar, N=N, m=m, q=q, nk=nk)


def closed_loop(aug: AugmentedPlant, K: Any) -> np.ndarray:
    """``Abar + Bbar K Cbar``, shape (N + nk, N + nk).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import augment, closed_loop
    >>> aug = augment([[0.0, 1.0], [1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], nk=0)
    >>> closed_loop(aug, [[-2.0]]).tolist()
    [[0.0, 1.0], [-1.0, 0.0]]
    """
    return aug.closed_loop(K)


@dataclass(frozen=True)
class ControllerParametrization:
    """``K(theta) = K0 + sum_j theta_j E_j`` for a controller with ``m`` outputs, ``q`` inputs
    and ``nk`` states.

    Attributes
    ----------
    K0 : ndarray, shape (m + nk, q + nk)
    E : ndarray, shape (p, m + nk, q + nk)
    names : tuple of str
        One per parameter.
    m, q, nk : int
    form : str
        What it is (``"p"``, ``"filtered-pd"``, ``"pid"``, ``"pd2p"``, ``"custom"``).
    """

    K0: np.ndarray = field(repr=False)
    E: np.ndarray = field(repr=False)
    names: tuple[str, ...]
    m: int
    q: int
    nk: int
    form: str = "custom"
    #: ``K(theta)`` is affine: ``E`` holds everywhere (a block structure,
    #: :class:`mancal.loop.blocks.BlockStructure`, is not).
    affine: ClassVar[bool] = True

    def __post_init__(self) -> None:
        K0 = np.asarray(self.K0, dtype=float)
        E = np.asarray(self.E, dtype=float)
        shape = (self.m + self.nk, self.q + self.nk)
        if K0.shape != shape:
            raise ArgumentError(f"K0 must have shape {shape}, got {K0.shape}")
        if E.ndim != 3 or E.shape[1:] != shape or E.shape[0] != len(self.names):
            raise ArgumentError(f"E must have shape ({len(self.names)}, {shape[0]}, {shape[1]}), got {E.shape}")
        if not (np.all(np.isfinite(K0)) and np.all(np.isfinite(E))):
            raise ArgumentError("K0 and E must be finite")
        object.__setattr__(self, "K0", K0)
        object.__setattr__(self, "E", E)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.names)

    def K(self, theta: Any) -> np.ndarray:
        """``K(theta)``, shape (m + nk, q + nk).

        Examples
        --------
        >>> from mancal.loop.augment import decentralized_p
        >>> decentralized_p(2, 2).K([1.0, 2.0]).tolist()
        [[1.0, 0.0], [0.0, 2.0]]
        """
        th = np.asarray(theta, dtype=float).reshape(-1)
        if th.shape != (self.size,):
            raise ArgumentError(f"theta must have {self.size} entries ({', '.join(self.names)}), got {th.size}")
        return self.K0 + np.tensordot(th, self.E, axes=1)

    def blocks(self, theta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_K, B_K, C_K, D_K)`` of ``K(theta)``.

        Examples
        --------
        >>> from mancal.loop.augment import filtered_pd
        >>> AK, BK, CK, DK = filtered_pd(1, 1, tau=0.5).blocks([2.0, 1.0])
        >>> AK.tolist(), BK.tolist(), CK.tolist(), DK.tolist()
        ([[-2.0]], [[2.0]], [[-2.0]], [[4.0]])
        """
        K = self.K(theta)
        m, q = self.m, self.q
        return K[m:, q:], K[m:, :q], K[:m, q:], K[:m, :q]

    def gradient(self, dJ_dK: Any) -> np.ndarray:
        """The gradient in ``theta`` of a function of ``K``: ``g_j = <dJ/dK, E_j>``.

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.augment import decentralized_p
        >>> decentralized_p(2, 2, tied=True).gradient(np.eye(2)).tolist()
        [2.0]
        """
        G = np.asarray(dJ_dK, dtype=float)
        return np.tensordot(self.E, G, axes=([1, 2], [0, 1]))

    def affine_gain(self) -> AffineGain:
        """The same map ``K(theta)`` as the LQ engine's :class:`mancal.nlp.lq_engine.AffineGain`.

        Examples
        --------
        >>> from mancal.loop.augment import filtered_pd
        >>> filtered_pd(1, 1, tau=0.5).affine_gain().k
        2
        """
        return AffineGain(offset=self.K0, basis=self.E)

    def gain_map(self) -> AffineGain:
        """The map the LQ engine takes (:meth:`affine_gain`; a block structure returns itself).

        Examples
        --------
        >>> from mancal.loop.augment import decentralized_p
        >>> decentralized_p(2, 2).gain_map().affine
        True
        """
        return self.affine_gain()

    def jacobian(self, theta: Any) -> np.ndarray:
        """``dK/dtheta``, shape (p, m + nk, q + nk): ``E`` at every ``theta``.

        Examples
        --------
        >>> from mancal.loop.augment import decentralized_p
        >>> decentralized_p(2, 2).jacobian([1.0, 2.0]).shape
        (2, 2, 2)
        """
        self.K(theta)
        return self.E

    def casadi_gain(self, theta: Any) -> Any:
        """``K(theta)`` as a CasADi expression of the symbol ``theta`` (shape (p, 1)).

        Examples
        --------
        >>> import casadi as ca
        >>> from mancal.loop.augment import decentralized_p
        >>> K = decentralized_p(2, 2, tied=True).casadi_gain(ca.SX.sym("t", 1))
        >>> K.shape
        (2, 2)
        """
        import casadi as ca  # CasADi loads only where a CasADi expression is asked for

        K = ca.DM(self.K0)
        for j in range(self.size):
            K = K + theta[j] * ca.DM(self.E[j])
        return K

    def local(self, theta: Any) -> "ControllerParametrization":
        """The affine structure that agrees with this one to first order at ``theta``: itself.

        Examples
        --------
        >>> from mancal.loop.augment import decentralized_p
        >>> par = decentralized_p(2, 2)
        >>> par.local([1.0, 2.0]) is par
        True
        """
        return self


def _pairing(m: int, q: int, pairing: Sequence[tuple[int, int]] | None) -> list[tuple[int, int]]:
    if pairing is None:
        if m != q:
            raise ArgumentError(f"a decentralized controller pairs each input with one sensor; with m = {m} "
                                f"inputs and q = {q} outputs pass pairing= [(input, output), ...]")
        return [(i, i) for i in range(m)]
    pairs = [(int(i), int(j)) for i, j in pairing]
    if not pairs or any(not (0 <= i < m and 0 <= j < q) for i, j in pairs):
        raise ArgumentError(f"pairing entries must be (input in 0..{m - 1}, output in 0..{q - 1}), got {pairing!r}")
    if len({i for i, _ in pairs}) != len(pairs):
        raise ArgumentError(f"pairing gives an input more than one channel: {pairing!r}")
    return pairs


def _tau(tau: float) -> float:
    t = float(tau)
    if not np.isfinite(t) or t <= 0.0:
        raise ParameterError(f"filter time constant tau must be finite and > 0 (s), got {tau!r}")
    return t


def _assemble(m: int, q: int, nk: int, K0: np.ndarray, per_channel: list[dict[str, np.ndarray]],
              tied: bool, form: str) -> ControllerParametrization:
    keys = list(per_channel[0])
    if tied:
        E = [sum(ch[k] for ch in per_channel) for k in keys]
        names = tuple(keys)
    else:
        E = [ch[k] for ch in per_channel for k in keys]
        names = tuple(f"{k}{c + 1}" for c in range(len(per_channel)) for k in keys)
    return ControllerParametrization(K0=K0, E=np.array(E), names=names, m=m, q=q, nk=nk, form=form)


def decentralized_p(m: int, q: int, *, pairing: Sequence[tuple[int, int]] | None = None,
                    tied: bool = False) -> ControllerParametrization:
    """Decentralized proportional feedback ``u_i = k_p,i y_j`` (``tied``: one ``k_p``).

    Examples
    --------
    >>> from mancal.loop.augment import decentralized_p
    >>> decentralized_p(3, 3).names
    ('kp1', 'kp2', 'kp3')
    """
    pairs = _pairing(m, q, pairing)
    K0 = np.zeros((m, q))
    chans = []
    for i, j in pairs:
        Ep = np.zeros((m, q))
        Ep[i, j] = 1.0
        chans.append({"kp": Ep})
    return _assemble(m, q, 0, K0, chans, tied, "p")


def _pd_channels(m: int, q: int, nk: int, pairs: list[tuple[int, int]], t: float,
                 integral: bool) -> tuple[np.ndarray, list[dict[str, np.ndarray]]]:
    nc = len(pairs)
    shape = (m + nk, q + nk)
    K0 = np.zeros(shape)
    chans = []
    for c, (i, j) in enumerate(pairs):
        # filter state z_c: z' = (y_j - z)/tau (fixed pole, fixed input: in K0)
        K0[m + c, q + c] = -1.0 / t
        K0[m + c, j] = 1.0 / t
        Ep = np.zeros(shape)
        Ep[i, j] = 1.0
        Ed = np.zeros(shape)
        Ed[i, j] = 1.0 / t            # k_d (y - z)/tau: the filtered derivative
        Ed[i, q + c] = -1.0 / t
        ch = {"kp": Ep, "kd": Ed}
        if integral:
            K0[m + nc + c, j] = 1.0   # integrator w_c' = y_j
            Ei = np.zeros(shape)
            Ei[i, q + nc + c] = 1.0
            ch["ki"] = Ei
        chans.append(ch)
    return K0, chans


def filtered_pd(m: int, q: int, tau: float, *, pairing: Sequence[tuple[int, int]] | None = None,
                tied: bool = False) -> ControllerParametrization:
    """Decentralized PD with a filtered derivative, ``C(s) = k_p + k_d s / (tau s + 1)``.

    Parameters
    ----------
    m, q : int
        Inputs and sensor outputs of the plant.
    tau : float
        Derivative filter time constant in s (fixed: it sits in ``K0``).
    pairing : sequence of (input, output), optional
        Default input ``i`` with output ``i``.
    tied : bool
        ``True``: one ``k_p`` and one ``k_d`` for every channel (PD2p).

    Examples
    --------
    >>> from mancal.loop.augment import filtered_pd
    >>> filtered_pd(4, 4, tau=1e-4, tied=True).names
    ('kp', 'kd')
    """
    t = _tau(tau)
    pairs = _pairing(m, q, pairing)
    K0, chans = _pd_channels(m, q, len(pairs), pairs, t, integral=False)
    return _assemble(m, q, len(pairs), K0, chans, tied, "pd2p" if tied else "filtered-pd")


def pid(m: int, q: int, tau: float, *, pairing: Sequence[tuple[int, int]] | None = None,
        tied: bool = False) -> ControllerParametrization:
    """Decentralized PID ``k_p + k_d s/(tau s + 1) + k_i / s``; controller states: the
    derivative filters, then the integrators.

    Examples
    --------
    >>> from mancal.loop.augment import pid
    >>> par = pid(2, 2, tau=1e-4)
    >>> par.nk, par.names[:3]
    (4, ('kp1', 'kd1', 'ki1'))
    """
    t = _tau(tau)
    pairs = _pairing(m, q, pairing)
    K0, chans = _pd_channels(m, q, 2 * len(pairs), pairs, t, integral=True)
    return _assemble(m, q, 2 * len(pairs), K0, chans, tied, "pid")


def pd2p(m: int, q: int, tau: float, *, pairing: Sequence[tuple[int, int]] | None = None) -> ControllerParametrization:
    """The thesis's PD2p from the sensors: :func:`filtered_pd` with ``tied=True``.

    Examples
    --------
    >>> from mancal.loop.augment import pd2p
    >>> pd2p(4, 4, tau=1e-4).form
    'pd2p'
    """
    return filtered_pd(m, q, tau, pairing=pairing, tied=True)


def augment_plant(plant: Any, nk: int) -> AugmentedPlant:
    """:func:`augment` of a :class:`mancal.loop.plant.RealisticPlant` with its own weights.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.plant import realistic_plant
    >>> from mancal.loop.augment import augment_plant
    >>> augment_plant(realistic_plant(mancal.load_system("prototype")), nk=4).K_shape
    (8, 8)
    """
    return augment(plant.A, plant.B, plant.C, nk, Q=plant.Q, R=plant.R)
