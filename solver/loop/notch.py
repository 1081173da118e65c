"""Synchronous rejection: the generalized notch filter at the rotor speed (Herzog et al. 1996).

Herzog, Buehler, Gahler and Larsonneur ("Unbalance compensation using generalized notch filters
in the multivariable feedback of magnetic bearings", IEEE TCST 4(5), 1996) reject the
synchronous part of an unbalance response with a block ``N`` of poles at ``s = +-j Omega`` in
the feedback. Here its output ``w`` is added to the controller's input, ``u = K (y + w)``, and
its input ``e`` is:

``"force"`` (unbalance-force rejection)
    the controller's input itself, ``e = y + w``: the notch sits in the feedback path, and
    ``y + w = (I - N)^-1 y`` has zeros at ``+-j Omega``. The controller sees no synchronous
    signal and commands no synchronous current: the rotor spins about its inertia axis.
``"displacement"`` (unbalance-displacement rejection)
    the sensor reading, ``e = y``: the notch is in parallel with the identity,
    ``u = K (I + N) y``, poles at ``+-j Omega``. The loop drives the synchronous sensor signal,
    hence the rotor's displacement at the sensors, to zero.

Each sensor plane's ``(x, y)`` pair (the readings are ordered all ``x`` by plane, then all
``y``) gets two resonators per channel: ``xi_1' = Omega xi_2 + e``, ``xi_2' = -Omega xi_1``,
``w = eps (Re T xi_1 + Im T xi_2)``, so that
``N(s) = eps (Re T s - Omega Im T) / (s^2 + Omega^2)``, whose residue at ``j Omega`` is
``eps T / 2``. With the notch open, the loop maps ``w`` to ``e`` by ``H``: the sensitivity at
the sensor point ``S = (I - G K)^-1`` (:func:`mancal.loop.sensitivity.sensor_sensitivity`) in
force mode, ``S - I`` in displacement mode. The closed-loop poles that the notch adds lie where
``I - N H`` is singular; to first order in ``eps`` at ``s = j Omega + (eps / 2) eig(T H(j Omega))``.
Herzog et al.'s choice ``T(Omega) = -H(j Omega)^-1`` (the sensitivity inverse) moves all of them to
``j Omega - eps / 2``: stable for a small enough ``eps`` (1/s), the rate at which the notch
converges. ``coupling="pair"`` inverts only each pair's 2x2 block of ``H`` (a decentralized notch;
its stability is what the eigenvalue check says).

A sampled controller gets the sampled notch: rotation ``expm(A_n Ts)`` (poles exactly at
``z = e^{+-j Omega Ts}``), input ``Ts [I; 0]`` (residue ``eps Ts T / 2``) and
``T = -z0 H(z0)^-1`` with the sampled loop's ``H`` at ``z0 = e^{j Omega Ts}``, which moves the
poles radially to ``z0 (1 - eps Ts / 2)``. The composed discrete controller is exact; its
continuous realization is the one whose zero-order hold it is (the matrix logarithm of
``[[Ad, Bd], [0, I]]``), so a controller file of it is one controller
(:func:`mancal.loop.controller.check_realizations`).

The notch tuned at one speed is a new :class:`~mancal.loop.controller.Controller` (``2 q``
more states: two per channel), so the realistic loop, its simulation, the C export and
the analyses take it unchanged. Scheduled with the speed, a notch is designed at each speed
(:func:`notch_stability` checks the closed loop on a grid of speeds and reports the worst
margin). Where the system has the parameter ``rotor.spin`` the loop is taken at the speed
(:func:`system_at_speed`: the gyroscopic terms follow it).

Examples
--------
>>> import mancal
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.loop.notch import notch_controller
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733], system="prototype")
>>> d = notch_controller(mancal.load_system("prototype"), ctl, 300.0, mode="force", gain=60.0)
>>> d.controller.nk - ctl.nk, d.stabilizing, round(abs(d.predicted_pole), 4)
(8, True, 0.997)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.linalg import expm, logm

from mancal.errors import ArgumentError, NumericalError
from mancal.loop.controller import RESULT_KEYS, Controller, DiscreteController, check_realizations
from mancal.loop.controller_loop import controller_loop
from mancal.loop.sensitivity import sensor_sensitivity

__all__ = ["NOTCH_MODES", "COUPLINGS", "DEFAULT_GAIN_RATIO", "NotchSpec", "NotchDesign", "NotchStability",
           "system_at_speed", "default_notch_gain", "notch_matrix", "notch_blocks", "compose_notch",
           "notch_controller", "notch_stability"]

#: What the notch suppresses: the synchronous current (force) or the synchronous sensor signal.
NOTCH_MODES: tuple[str, ...] = ("force", "displacement")
#: ``T(Omega)``: the inverse of the full ``H`` or of each (x, y) pair's 2x2 block.
COUPLINGS: tuple[str, ...] = ("full", "pair")
#: Default ``eps = DEFAULT_GAIN_RATIO * Omega``: the notch poles then sit a twentieth of the
#: speed left of ``j Omega``, slow beside the loop's own poles (the first-order placement holds)
#: yet settling in ``2 / eps``, some three revolutions.
DEFAULT_GAIN_RATIO = 0.1


def _speed(value: Any, what: str = "notch speed") -> float:
    try:
        om = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{what} must be a spin speed (rad/s), got {value!r}") from None
    if not (math.isfinite(om) and om > 0):
        raise ArgumentError(f"{what} must be a positive finite spin speed (rad/s), got {value!r}")
    return om


@dataclass(frozen=True)
class NotchSpec:
    """What notch to add: its mode, gain and speed (``None``: scheduled with the speed).

    Attributes
    ----------
    mode : {"force", "displacement"}
        Suppress the synchronous current or the synchronous sensor signal.
    gain : float or None
        ``eps`` (1/s), positive; ``None``: :func:`default_notch_gain` at each speed.
    speed : float or None
        The speed (rad/s) of a fixed notch; ``None``: tuned at each speed of an analysis.
    coupling : {"full", "pair"}
        ``T`` the inverse of the full loop map or of each (x, y) pair's block.

    Examples
    --------
    >>> NotchSpec("force").gain is None, NotchSpec("displacement", 50.0, 300.0).speed
    (True, 300.0)
    """

    mode: str = "force"
    gain: float | None = None
    speed: float | None = None
    coupling: str = "full"

    def __post_init__(self) -> None:
        if self.mode not in NOTCH_MODES:
            raise ArgumentError(f"notch mode must be one of {', '.join(NOTCH_MODES)}, got {self.mode!r}")
        if self.coupling not in COUPLINGS:
            raise ArgumentError(f"notch coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")
        if self.gain is not None:
            object.__setattr__(self, "gain", _speed(self.gain, "notch gain eps (1/s)"))
        if self.speed is not None:
            object.__setattr__(self, "speed", _speed(self.speed))


@dataclass(frozen=True, eq=False)
class NotchDesign:
    """A notch tuned at one speed and the controller it composes into.

    Attributes
    ----------
    speed : float
        ``Omega`` (rad/s).
    mode : str
        ``"force"`` or ``"displacement"``.
    gain : float
        ``eps`` (1/s).
    T : ndarray (complex), shape (q, q)
        The phase/input matrix ``T(Omega)``.
    Ts : float or None
        Sampling period of the notch (s); ``None``: continuous.
    controller : Controller
        The original controller with the notch (``2 q`` more states).
    predicted_pole : complex
        Where the first-order theory puts the notch poles: ``j Omega - eps / 2`` (``s``), or
        ``z0 (1 - eps Ts / 2)`` (``z``).
    eigenvalues : ndarray (complex)
        Of the realistic closed loop with the notch (``s`` or ``z`` plane).
    margin : float
        Stability margin: ``-max Re(s)`` (1/s) or ``1 - max |z|``; positive when stable.
    """

    speed: float
    mode: str
    gain: float
    T: np.ndarray = field(repr=False)
    Ts: float | None
    controller: Controller = field(repr=False)
    predicted_pole: complex
    eigenvalues: np.ndarray = field(repr=False)
    margin: float

    @property
    def stabilizing(self) -> bool:
        """Whether the closed loop with the notch is stable."""
        return bool(self.margin > 0)


def system_at_speed(system: Any, speed: float) -> Any:
    """The system with its gyroscopic terms at ``speed`` where it has the parameter ``rotor.spin``.

    Parameters
    ----------
    system : mancal.System
        Any system.
    speed : float
        Spin speed (rad/s).

    Returns
    -------
    mancal.System
        ``system.with_parameters(rotor.spin=speed)``, or ``system`` itself without that parameter
        (the prototype: its speed is set by the excitation, its ``A`` stays).

    Examples
    --------
    >>> import mancal
    >>> s = mancal.load_system("prototype")
    >>> system_at_speed(s, 100.0) is s
    True
    """
    if getattr(system, "is_package", False) and "rotor.spin" in system.plant.parameter_names:
        return system.with_parameters(**{"rotor.spin": float(speed)})
    return system


def default_notch_gain(speed: float) -> float:
    """``eps = DEFAULT_GAIN_RATIO * Omega`` (1/s): see :data:`DEFAULT_GAIN_RATIO`.

    Parameters
    ----------
    speed : float
        ``Omega`` (rad/s).

    Returns
    -------
    float
        The notch gain (1/s).

    Examples
    --------
    >>> default_notch_gain(300.0)
    30.0
    """
    return DEFAULT_GAIN_RATIO * _speed(speed)


def _pairs(q: int) -> list[list[int]]:
    if q % 2:
        raise ArgumentError(f"coupling 'pair' needs (x, y) pairs of readings; the controller has {q} inputs")
    return [[k, k + q // 2] for k in range(q // 2)]


def notch_matrix(system: Any, controller: Controller, speed: float, mode: str = "force",
                 coupling: str = "full") -> np.ndarray:
    """``T(Omega)`` of the notch at ``speed``: minus the inverse of the loop map ``H`` (module docstring).

    Parameters
    ----------
    system : mancal.System
        The plant (taken at the speed: :func:`system_at_speed`).
    controller : Controller
        The controller the notch is added to; its own loop spec (sampled or continuous).
    speed : float
        ``Omega`` (rad/s); below the Nyquist frequency ``pi / Ts`` of a sampled controller.
    mode : {"force", "displacement"}
        ``H = S`` or ``S - I``.
    coupling : {"full", "pair"}
        Invert the whole ``H`` or each (x, y) pair's 2x2 block.

    Returns
    -------
    ndarray (complex), shape (q, q)
        ``-H(j Omega)^-1`` (continuous) or ``-z0 H(z0)^-1`` (sampled).

    Raises
    ------
    ArgumentError
        A bad mode, coupling or speed, or a speed at or above the Nyquist frequency.
    NumericalError
        The controller does not stabilize the loop, or ``H`` is singular at the speed.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> notch_matrix(mancal.load_system("prototype"), ctl, 300.0).shape
    (4, 4)
    """
    NotchSpec(mode, None, speed, coupling)
    om = _speed(speed)
    cl = controller_loop(system_at_speed(system, om), controller)
    if not cl.stabilizing:
        raise NumericalError("the controller does not stabilize the realistic loop: no notch can be tuned on it")
    if cl.Ts is not None and om * cl.Ts >= math.pi:
        raise ArgumentError(f"notch speed {om:.6g} rad/s is at or above the Nyquist frequency pi/Ts = "
                            f"{math.pi / cl.Ts:.6g} rad/s of the sampled controller")
    H = sensor_sensitivity(cl.loop, cl.K, [om], Ts=cl.Ts)[0]
    if mode == "displacement":
        H = H - np.eye(H.shape[0])
    blocks = [list(range(H.shape[0]))] if coupling == "full" else _pairs(H.shape[0])
    T = np.zeros_like(H)
    for idx in blocks:
        Hb = H[np.ix_(idx, idx)]
        if np.linalg.cond(Hb) > 1e12:
            raise NumericalError(f"the loop map H of the {mode} notch is singular at {om:.6g} rad/s "
                                 f"(condition {np.linalg.cond(Hb):.3g}): no T(Omega) inverts it")
        T[np.ix_(idx, idx)] = -np.linalg.inv(Hb)
    return T if cl.Ts is None else np.exp(1j * om * cl.Ts) * T


def notch_blocks(speed: float, gain: float, T: Any,
                 Ts: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The notch ``xi' = A_n xi + B_n e``, ``w = C_n xi`` (or its sampled form), ``2 q`` states.

    Parameters
    ----------
    speed : float
        ``Omega`` (rad/s).
    gain : float
        ``eps`` (1/s).
    T : array_like (complex), shape (q, q)
        The phase/input matrix.
    Ts : float, optional
        Sampling period (s): ``A_n`` is then the rotation ``expm(A_n Ts)`` and ``B_n = Ts [I; 0]``.

    Returns
    -------
    tuple of ndarray
        ``A_n`` (2q, 2q), ``B_n`` (2q, q), ``C_n = eps [Re T, Im T]`` (q, 2q).

    Examples
    --------
    >>> import numpy as np
    >>> An, Bn, Cn = notch_blocks(10.0, 2.0, np.eye(1))
    >>> ev = np.linalg.eigvals(An)
    >>> np.sort(ev.imag).round(12).tolist(), float(np.max(np.abs(ev.real))), Cn.tolist()
    ([-10.0, 10.0], 0.0, [[2.0, 0.0]])
    """
    om, eps = _speed(speed), _speed(gain, "notch gain eps (1/s)")
    T = np.atleast_2d(np.asarray(T, dtype=complex))
    q = T.shape[0]
    if T.shape != (q, q) or not np.all(np.isfinite(T)):
        raise ArgumentError(f"notch T must be a finite square matrix, got shape {T.shape}")
    I, Z = np.eye(q), np.zeros((q, q))
    An = np.block([[Z, om * I], [-om * I, Z]])
    Bn = np.vstack([I, Z])
    if Ts is not None:
        An = expm(An * float(Ts))
        Bn = float(Ts) * Bn
    return An, Bn, eps * np.hstack([T.real, T.imag])


def _compose(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, An: np.ndarray, Bn: np.ndarray,
             Cn: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``u = K (y + w)``, ``w = C_n xi``, ``xi`` driven by ``y + w`` (force) or ``y`` (displacement)."""
    nk, q2 = A.shape[0], An.shape[0]
    Ac = np.zeros((nk + q2, nk + q2))
    Ac[:nk, :nk] = A
    Ac[:nk, nk:] = B @ Cn
    Ac[nk:, nk:] = An + (Bn @ Cn if mode == "force" else 0.0)
    return Ac, np.vstack([B, Bn]), np.hstack([C, D @ Cn]), D.copy()


def _zoh_inverse(Ad: np.ndarray, Bd: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` whose zero-order hold at ``Ts`` is ``(Ad, Bd)``: the logarithm of ``[[Ad, Bd], [0, I]]``."""
    n, q = Bd.shape
    M = np.eye(n + q)
    M[:n, :n], M[:n, n:] = Ad, Bd
    L = logm(M) / Ts
    if np.max(np.abs(np.imag(L))) > 1e-9 * max(np.max(np.abs(L)), 1.0):
        raise NumericalError("the sampled controller with the notch has no real continuous realization "
                             "(an eigenvalue of its state matrix on the negative real axis)")
    L = np.real(L)
    return L[:n, :n], L[:n, n:]


def compose_notch(controller: Controller, speed: float, gain: float, T: Any, mode: str = "force") -> Controller:
    """The controller with the notch of ``speed``, ``gain``, ``T`` added (module docstring).

    Parameters
    ----------
    controller : Controller
        Any controller (its realizations and loop spec are kept).
    speed : float
        ``Omega`` (rad/s).
    gain : float
        ``eps`` (1/s).
    T : array_like (complex), shape (q, q)
        The phase/input matrix (:func:`notch_matrix`).
    mode : {"force", "displacement"}
        Where the notch takes its input.

    Returns
    -------
    Controller
        States ``[z; xi]`` (``nk + 2 q``); a sampled controller gets the sampled notch and, as its
        continuous realization, the one whose zero-order hold the composed discrete one is. Its
        ``results`` hold the notch (``notch``) and the original's results (``base_design``); the
        design-result keys are ``None`` (:func:`notch_controller` sets the loop's eigenvalues).

    Raises
    ------
    ArgumentError
        A bad mode, speed or gain, or ``T`` not (q, q).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import Controller
    >>> from mancal.loop.elements import LoopSpec
    >>> ctl = Controller(A=np.zeros((0, 0)), B=np.zeros((0, 1)), C=np.zeros((1, 0)), D=[[-2.0]],
    ...                  loop=LoopSpec(digital=None))
    >>> compose_notch(ctl, 100.0, 5.0, [[1.0]], "displacement").nk
    2
    """
    NotchSpec(mode, gain, speed)
    T = np.atleast_2d(np.asarray(T, dtype=complex))
    if T.shape != (controller.q, controller.q):
        raise ArgumentError(f"notch T must have shape {(controller.q, controller.q)}, got {T.shape}")
    params = {**controller.parameters, "notch_speed": float(speed), "notch_gain": float(gain)}
    # the design results describe the controller without the notch: they move under base_design,
    # and the file's result keys are unknown until the loop with the notch is checked
    results: dict[str, Any] = {key: None for key in RESULT_KEYS}
    if "initial_controller_state" in controller.results:
        results["initial_controller_state"] = controller.results["initial_controller_state"]
    results["base_design"] = dict(controller.results)
    results["notch"] = {"mode": mode, "speed_rad_s": float(speed), "gain_1_s": float(gain),
                        "T_real": T.real.tolist(), "T_imag": T.imag.tolist()}
    dc = controller.discrete
    if dc is None:
        Ac, Bc, Cc, Dc = _compose(controller.A, controller.B, controller.C, controller.D,
                                  *notch_blocks(speed, gain, T), mode)
        return replace(controller, A=Ac, B=Bc, C=Cc, D=Dc, parameters=params, results=results)
    Ad, Bd, Cd, Dd = _compose(dc.A, dc.B, dc.C, dc.D, *notch_blocks(speed, gain, T, dc.Ts), mode)
    Ac, Bc = _zoh_inverse(Ad, Bd, dc.Ts)
    discrete = DiscreteController(dc.Ts, Ad, Bd, Cd, Dd, dc.delay_samples)
    check_realizations(Ac, Bc, Cd, Dd, discrete, "the controller with the notch")
    return replace(controller, A=Ac, B=Bc, C=Cd, D=Dd, discrete=discrete, parameters=params, results=results)


def notch_controller(system: Any, controller: Controller, speed: float, *, mode: str = "force",
                     gain: float | None = None, coupling: str = "full") -> NotchDesign:
    """Tune the notch at ``speed`` (``T`` by the sensitivity inverse), compose it and check the loop.

    Parameters
    ----------
    system : mancal.System
        The plant.
    controller : Controller
        The controller to add the notch to.
    speed : float
        ``Omega`` (rad/s).
    mode : {"force", "displacement"}
        Suppress the synchronous current or the synchronous sensor signal.
    gain : float, optional
        ``eps`` (1/s); default :func:`default_notch_gain`.
    coupling : {"full", "pair"}
        See :func:`notch_matrix`.

    Returns
    -------
    NotchDesign
        ``T``, the composed controller, the predicted notch pole and the closed loop's
        eigenvalues and margin.

    Raises
    ------
    ArgumentError
        Bad mode, coupling, speed or gain.
    NumericalError
        The controller does not stabilize the loop, ``H`` is singular, or the notch destabilizes
        it (a solver never hands back a non-stabilizing controller: lower the gain).

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> d = notch_controller(mancal.load_system("prototype"), ctl, 300.0, mode="displacement", gain=60.0)
    >>> d.mode, d.margin > 0, d.controller.results["notch"]["mode"]
    ('displacement', True, 'displacement')
    """
    om = _speed(speed)
    eps = default_notch_gain(om) if gain is None else _speed(gain, "notch gain eps (1/s)")
    T = notch_matrix(system, controller, om, mode, coupling)
    ctl = compose_notch(controller, om, eps, T, mode)
    cl = controller_loop(system_at_speed(system, om), ctl)
    if cl.Ts is None:
        margin, pole = -float(cl.spectral_abscissa), complex(-eps / 2, om)
    else:
        margin, pole = 1.0 - float(cl.spectral_radius), complex(np.exp(1j * om * cl.Ts) * (1 - eps * cl.Ts / 2))
    if margin <= 0:
        raise NumericalError(f"the {mode} notch at {om:.6g} rad/s with gain {eps:.6g} 1/s destabilizes the loop "
                             f"(margin {margin:.3g}): lower the notch gain")
    ctl = ctl.with_results(stabilizing=True,
                           closed_loop_eigenvalues=[[float(z.real), float(z.imag)] for z in cl.eigenvalues])
    return NotchDesign(om, mode, eps, T, cl.Ts, ctl, pole, cl.eigenvalues, margin)


@dataclass(frozen=True, eq=False)
class NotchStability:
    """The closed loop with a notch scheduled with the speed, on a grid of speeds.

    Attributes
    ----------
    speeds : ndarray, shape (s,)
        The grid (rad/s).
    margins : ndarray, shape (s,)
        The margin at each (``-max Re(s)`` in 1/s, or ``1 - max |z|``).
    gains : ndarray, shape (s,)
        ``eps`` at each speed (1/s).
    mode : str
        ``"force"`` or ``"displacement"``.
    sampled : bool
        Whether the margins are ``z``-plane ones.
    """

    speeds: np.ndarray = field(repr=False)
    margins: np.ndarray = field(repr=False)
    gains: np.ndarray = field(repr=False)
    mode: str
    sampled: bool

    @property
    def worst_margin(self) -> float:
        """The smallest margin over the grid."""
        return float(np.min(self.margins))

    @property
    def worst_speed(self) -> float:
        """The speed (rad/s) of the smallest margin."""
        return float(self.speeds[int(np.argmin(self.margins))])

    @property
    def stabilizing(self) -> bool:
        """Stable at every speed of the grid."""
        return bool(self.worst_margin > 0)

    def to_dict(self) -> dict:
        """JSON-ready summary: mode, grid range, worst margin and its speed."""
        return {"mode": self.mode, "sampled": self.sampled, "points": int(self.speeds.size),
                "speed_range_rad_s": [float(self.speeds[0]), float(self.speeds[-1])],
                "worst_margin": self.worst_margin, "worst_margin_speed_rad_s": self.worst_speed,
                "stabilizing": self.stabilizing}


def notch_stability(system: Any, controller: Controller, speeds: Any, *, mode: str = "force",
                    gain: float | None = None, coupling: str = "full") -> NotchStability:
    """The scheduled notch's closed-loop margin at each speed of a grid (the notch tuned at each).

    Parameters
    ----------
    system : mancal.System
        The plant.
    controller : Controller
        The controller without the notch.
    speeds : array_like, shape (s,)
        Spin speeds (rad/s), positive.
    mode : {"force", "displacement"}
        The notch's mode.
    gain : float, optional
        ``eps`` (1/s) at every speed; default :func:`default_notch_gain` of each.
    coupling : {"full", "pair"}
        See :func:`notch_matrix`.

    Returns
    -------
    NotchStability
        The margins (an unstable speed has a margin <= 0; nothing is raised for it), the worst
        one and its speed.

    Raises
    ------
    ArgumentError
        Bad speeds, mode, coupling or gain.
    NumericalError
        The controller alone does not stabilize the loop, or ``H`` is singular at a speed.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> st = notch_stability(mancal.load_system("prototype"), ctl, np.linspace(100.0, 400.0, 4), gain=40.0)
    >>> st.stabilizing, st.margins.shape
    (True, (4,))
    """
    w = np.atleast_1d(np.asarray(speeds, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ArgumentError(f"notch speeds must be positive finite spin speeds (rad/s), got {speeds!r}")
    margins, gains = np.empty(w.size), np.empty(w.size)
    sampled = controller.discrete is not None
    for k, om in enumerate(w):
        eps = default_notch_gain(om) if gain is None else _speed(gain, "notch gain eps (1/s)")
        T = notch_matrix(system, controller, om, mode, coupling)
        cl = controller_loop(system_at_speed(system, om), compose_notch(controller, om, eps, T, mode))
        margins[k] = 1.0 - cl.spectral_radius if sampled else -cl.spectral_abscissa
        gains[k] = eps
    return NotchStability(w, margins, gains, mode, sampled)
