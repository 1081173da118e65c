"""The realistic plant: the averaged model with current amplifiers and position sensors.

From any :class:`mancal.System` ``x' = A x + B i`` (``i`` the coil control currents), the
realistic plant of SPEC section 9.2 adds

* a first-order current amplifier on every input: ``i' = w_a (g_a u - i)`` (``u`` the
  commanded current, ``w_a = 2 pi f_a``);
* a first-order low-pass position sensor on every position output:
  ``s' = w_s (g_s C_p x - s)`` (``C_p`` selects the positions);

and measures only the sensor outputs: ``y = s``. The state is ``xp = [x; i; s]``
(``n + m + q`` states).

With a voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) every input
channel is a coil driven by a PI current loop instead:
``L_j i_j' = Kp_j (g u_j - i_j) + Ki_j xi_j - R_j i_j - k_e z_b,j'``, ``xi_j' = g u_j - i_j``
(``z_b,j'`` the velocity of the bearing axis of channel ``j``), and the PI integrators are
appended: ``xp = [x; i; s; xi]`` (``n + 2 m + q`` states), so that every linear design
(sampled, time-periodic, constrained) takes the amplifier with the plant. The control voltage
``v = Kp (g u - i) + Ki xi`` is an output of the loop (:meth:`RealisticPlant.voltage_output`).
With the default gains (``Kp = 2 pi f_c L``, ``Ki = 2 pi f_c R``) and no back-EMF the PI zero
cancels the coil's pole: the current follows the reference as the first-order amplifier of
bandwidth ``f_c`` does, and the loop has the first-order loop's eigenvalues plus ``-R/L``.
The coil figures (:func:`coil_figures`): each of ``L``, ``R``, ``k_e`` the spec's, else the
model's (``plant.coils``, :mod:`mancal.model.coils`: the coil equation of a model package at
the centre and bias -- ``L`` the coil inductance ``inductance_<b>``, projected on the channel
``c' L c / c' c`` for the differential pair ``I_0 +- u_j``, ``R`` the winding resistance,
``k_e`` the flux linkage's motional derivative, by reciprocity the current-force map), and the
bias drop the model's ``bias_voltage`` (``R I_0``). The thesis's prototype has no coil data:
its control currents flow in the two-phase motor-bearing windings, fed through the
magnetizing circuit, whose inductance and resistance the thesis gives for the motor only, so
there ``L`` and ``R`` must be given.

The LQ weight on the plant state weights the mechanical states with the system's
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
from mancal.loop.elements import LoopSpec, SensorSpec, VoltageAmplifierSpec
from mancal.model.systems import load_system

__all__ = ["RealisticPlant", "CoilFigures", "coil_figures", "realistic_plant", "position_selector"]


@dataclass(frozen=True, eq=False)
class CoilFigures:
    """The per-channel coil and current-loop figures of a voltage amplifier, SI units.

    Attributes
    ----------
    inductance, resistance : ndarray, shape (m,)
        ``L`` (H), ``R`` (Ohm).
    emf : ndarray or None, shape (m, n)
        The back-EMF map: ``emf @ x`` the motional voltage of each channel's coil (V) at the
        mechanical state ``x``; ``None``: no back-EMF.
    kp, ki : ndarray, shape (m,)
        PI gains (V/A, V/(A s)).
    gain : float
        ``g`` (A per unit command).
    headroom : ndarray or None, shape (m,)
        ``V_bus`` less the bias drop (V): the largest ``|v|`` the bus leaves to the control;
        ``None`` without a bus limit.
    bias_drop : ndarray, shape (m,)
        The bias drop ``R I_0`` of each channel's coils (V; the model's ``bias_voltage`` when
        its resistance is used).
    current_limit : float or None
        ``I_max`` (A) of the current reference ``r = clip(g u, -I_max, I_max)``.
    source : str
        Where ``L``, ``R`` and ``k_e`` came from (``"spec"`` or ``"model"`` each).
    """

    inductance: np.ndarray
    resistance: np.ndarray
    emf: np.ndarray | None
    kp: np.ndarray
    ki: np.ndarray
    gain: float
    headroom: np.ndarray | None
    bias_drop: np.ndarray
    current_limit: float | None
    source: str

    def reference(self, u: Any) -> Any:
        """The current reference ``r = clip(g u, -I_max, I_max)`` (A) of commands ``u``.

        Examples
        --------
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0, current_limit=1.0)
        >>> float(coil_figures("academic", amp).reference(3.0))
        1.0
        """
        r = self.gain * np.asarray(u, dtype=float)
        return r if self.current_limit is None else np.clip(r, -self.current_limit, self.current_limit)

    def voltage(self, u: Any, i: Any, xi: Any) -> np.ndarray:
        """The control voltage ``v`` (V, clipped to the headroom) at commands ``u``, currents
        ``i`` and integrators ``xi`` (arrays of shape (..., m)).

        Examples
        --------
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> c = coil_figures("academic", VoltageAmplifierSpec(inductance=0.05, resistance=1.0, kp=100.0, ki=1.0))
        >>> c.voltage([0.5, 0.0], [0.0, 0.0], [0.0, 2.0]).tolist()
        [50.0, 2.0]
        """
        return np.asarray(self.rates(self.reference(u), np.asarray(i, dtype=float), np.asarray(xi, dtype=float))[0])

    def rates(self, r: Any, i: Any, xi: Any, emf: Any = None, *, clip: Any = None,
              lift: Any = np.asarray) -> tuple[Any, Any, Any]:
        """``(v, i', xi')`` of the coils: the control voltage (clipped to the headroom, V) and the
        rates of the currents and PI integrators.

        The law of :class:`mancal.model.coils.CurrentLoop` (back-calculation anti-windup with
        the tracking time ``Kp/Ki``: ``xi' = e + (v - v_unclipped) / Kp``), per channel, in a
        form CasADi can trace too.

        Parameters
        ----------
        r, i, xi : array_like, shape (m,) or (..., m)
            Current references (A), coil currents (A), integrators (A s).
        emf : array_like, optional
            The motional voltages ``emf @ x`` (V); ``None``: none.
        clip : callable ``(v, lo, hi) -> v``, optional
            The clipping (default :func:`numpy.clip`; CasADi passes ``fmin``/``fmax``).
        lift : callable
            Turns the figures into the arithmetic's constants (NumPy arrays, or ``casadi.DM``).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.elements import VoltageAmplifierSpec
        >>> from mancal.loop.plant import coil_figures
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0, kp=100.0, ki=1.0, bus_voltage=10.0)
        >>> c = coil_figures("academic", amp)
        >>> [round(float(a[0]), 9) for a in c.rates(np.ones(2), np.zeros(2), np.zeros(2))]  # 100 V asked, 10 V given
        [10.0, 200.0, 0.1]
        """
        kp, ki, R, L = lift(self.kp), lift(self.ki), lift(self.resistance), lift(self.inductance)
        e = r - i
        vu = kp * e + ki * xi
        v = vu
        if self.headroom is not None:
            H = lift(self.headroom)
            v = (clip or np.clip)(vu, -H, H)
        drop = v - R * i
        if emf is not None:
            drop = drop - emf
        return v, drop / L, e + (v - vu) / kp


def _model_channels(system: Any) -> tuple[Any, ...] | None:
    """The model's per-input coil figures at the centre and bias (``plant.coils``), or ``None``."""
    if not getattr(system, "is_physical", False):
        return None
    coils = getattr(system.plant, "coils", None)
    return None if coils is None else coils.channels()


def _model_emf(system: Any, channels: tuple[Any, ...]) -> np.ndarray:
    """The back-EMF map (m, n) of the model's channels: ``k_e . z_b'`` on each channel's bearing."""
    n = np.asarray(system.A).shape[0]
    tsb = np.asarray(system.plant.sensor_to_bearing, dtype=float)
    bearings = list(dict.fromkeys(ch.bearing for ch in channels))
    p = tsb.shape[0] // 2
    if len(bearings) != p:
        raise ParameterError(f"system {system.name!r}: {len(bearings)} bearings with coils, {p} in its "
                             "sensor_to_bearing map: the back-EMF cannot be placed")
    E = np.zeros((len(channels), n))
    for j, ch in enumerate(channels):
        k = bearings.index(ch.bearing)
        E[j, n // 2:n // 2 + tsb.shape[1]] = ch.back_emf[0] * tsb[k] + ch.back_emf[1] * tsb[p + k]
    return E


def coil_figures(system: Any, amp: VoltageAmplifierSpec) -> CoilFigures:
    """The coil figures of ``amp`` on ``system``'s input channels (see the module docstring).

    Each of ``L``, ``R``, ``k_e`` is the spec's when given, else the model's
    (:attr:`mancal.model.coils.PlantCoils.channels` at the centre and bias: the coil equation
    of a model package); a system without coil data needs ``L`` and ``R`` in the spec and has
    no back-EMF unless the spec gives ``k_e``.

    Parameters
    ----------
    system : mancal.System or anything :func:`mancal.load_system` takes
    amp : VoltageAmplifierSpec

    Returns
    -------
    CoilFigures

    Raises
    ------
    ParameterError
        ``L`` or ``R`` not given for a system without coil data; a bus voltage at or below
        the bias drop.

    Examples
    --------
    >>> from mancal.loop.elements import VoltageAmplifierSpec
    >>> from mancal.loop.plant import coil_figures
    >>> c = coil_figures("prototype", VoltageAmplifierSpec(inductance=0.05, resistance=1.0, bus_voltage=100.0))
    >>> c.inductance.tolist(), round(float(c.headroom[0]), 2), c.source
    ([0.05, 0.05, 0.05, 0.05], 98.83, 'inductance: spec, resistance: spec, back_emf: model')
    """
    system = load_system(system)
    m = np.asarray(system.B).shape[1]
    chans = _model_channels(system)
    for name in ("inductance", "resistance"):
        if getattr(amp, name) is None and chans is None:
            raise ParameterError(f"loop.amplifier.{name} is needed: system {system.name!r} carries no coil data "
                                 "(a model package with the coil equation has it)")
    L = np.full(m, amp.inductance) if amp.inductance is not None else np.array([c.inductance for c in chans or ()])
    R = np.full(m, amp.resistance) if amp.resistance is not None else np.array([c.resistance for c in chans or ()])
    if amp.back_emf is not None:
        emf = amp.back_emf * axis_velocities(system, m) if amp.back_emf > 0 else None
        emf_src = "spec"
    else:
        emf = None if chans is None else _model_emf(system, chans)
        emf_src = "none" if chans is None else "model"
    kp, ki = (np.array(v) for v in zip(*(amp.gains(float(L[j]), float(R[j])) for j in range(m))))
    if amp.resistance is None:
        drop = np.array([c.bias_voltage for c in chans or ()])
    else:
        bias = float(getattr(system.plant, "bias_current", None) or 0.0) if getattr(system, "is_physical", False) \
            else 0.0
        drop = R * bias
    headroom = None
    if amp.bus_voltage is not None:
        headroom = amp.bus_voltage - drop
        if np.any(headroom <= 0.0):
            raise ParameterError(f"loop.amplifier.bus_voltage = {amp.bus_voltage:g} V leaves no headroom over the "
                                 f"bias drop R I_0 = {float(np.max(drop)):g} V")
    src = ", ".join(f"{k}: {'spec' if getattr(amp, k) is not None else 'model'}" for k in ("inductance", "resistance"))
    return CoilFigures(inductance=L, resistance=R, emf=emf, kp=kp, ki=ki, gain=float(amp.gain), headroom=headroom,
                       bias_drop=drop, current_limit=amp.current_limit, source=f"{src}, back_emf: {emf_src}")


@dataclass(frozen=True)
class RealisticPlant:
    """``xp' = A xp + B u``, ``y = C xp`` with LQ weights, state ``xp = [x; i; s]`` (``[x; i; s; xi]``
    with a voltage amplifier).

    Attributes
    ----------
    A : ndarray, shape (N, N)
        ``N = n + m + q`` (``n + 2 m + q`` with a voltage amplifier).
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
    coils : CoilFigures or None
        The voltage amplifier's coil figures (``None``: the first-order current amplifier).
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
    coils: CoilFigures | None = field(default=None, repr=False)

    @property
    def N(self) -> int:
        """Number of plant states ``n + m + q`` (``n + 2 m + q`` with a voltage amplifier)."""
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
        return slice(self.n + self.m, self.n + self.m + self.q)

    @property
    def integrators(self) -> slice:
        """Slice of the voltage amplifier's PI integrator states ``xi`` (empty without one)."""
        return slice(self.n + self.m + self.q, self.N)

    def voltage_output(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Cv, Dv)``, shapes (m, N), (m, m): the control voltage ``v = Cv xp + Dv u`` (V).

        Raises
        ------
        ArgumentError
            The loop's amplifier is the first-order current source (no voltage).

        Examples
        --------
        >>> from mancal.loop.elements import LoopSpec, VoltageAmplifierSpec
        >>> from mancal.loop.plant import realistic_plant
        >>> amp = VoltageAmplifierSpec(inductance=0.05, resistance=1.0)
        >>> plant = realistic_plant("academic", LoopSpec(amplifier=amp))
        >>> Cv, Dv = plant.voltage_output()
        >>> Cv.shape, round(float(Dv[0, 0]), 2)
        ((2, 10), 471.24)
        """
        if self.coils is None:
            raise ArgumentError("the loop's amplifier is a first-order current source: it has no coil voltage "
                                "(loop.amplifier.kind = \"voltage\" models one)")
        c, m = self.coils, self.m
        Cv = np.zeros((m, self.N))
        Cv[:, self.currents] = -np.diag(c.kp)
        Cv[:, self.integrators] = np.diag(c.ki)
        return Cv, np.diag(c.kp * c.gain)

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
    sen: SensorSpec = spec.sensor
    A = np.asarray(system.A, dtype=float)
    B = np.asarray(system.B, dtype=float)
    n, m = B.shape
    Cp = position_selector(system, positions)
    q = Cp.shape[0]
    coils = coil_figures(system, spec.amplifier) if isinstance(spec.amplifier, VoltageAmplifierSpec) else None
    N = n + m + q + (0 if coils is None else m)
    ws = -sen.pole
    Ap = np.zeros((N, N))
    Ap[:n, :n] = A
    Ap[:n, n:n + m] = B                       # the force comes from the current that flows
    Ap[n + m:n + m + q, :n] = ws * sen.gain * Cp
    Ap[n + m:n + m + q, n + m:n + m + q] = -ws * np.eye(q)
    Bp = np.zeros((N, m))
    if coils is None:
        wa = -spec.amplifier.pole
        Ap[n:n + m, n:n + m] = -wa * np.eye(m)
        Bp[n:n + m] = wa * spec.amplifier.gain * np.eye(m)
    else:
        _coil_dynamics(Ap, Bp, coils, system, n, m, q)
    Cy = np.zeros((q, N))
    Cy[:, n + m:n + m + q] = np.eye(q)
    Qi = _weight(system.R if current_weight is None else current_weight, m, "current_weight")
    Ru = _weight(np.zeros((m, m)) if command_weight is None else command_weight, m, "command_weight")
    Qp = np.zeros((N, N))
    Qp[:n, :n] = system.Q
    Qp[n:n + m, n:n + m] = Qi
    names = tuple(system.state_names) + tuple(f"i({u})" for u in system.input_names)
    names += tuple(f"s{k + 1}" for k in range(q))
    if coils is not None:
        names += tuple(f"xi({u})" for u in system.input_names)
    return RealisticPlant(A=Ap, B=Bp, C=Cy, Q=Qp, R=Ru, n=n, m=m, q=q, positions=Cp,
                          state_names=names, spec=spec, coils=coils)


def _coil_dynamics(Ap: np.ndarray, Bp: np.ndarray, c: CoilFigures, system: Any, n: int, m: int, q: int) -> None:
    """Fill the PI current loop of every coil into ``Ap``, ``Bp`` (module docstring)."""
    cur, integ = slice(n, n + m), slice(n + m + q, n + 2 * m + q)
    invL = 1.0 / c.inductance
    Ap[cur, cur] = -np.diag(invL * (c.kp + c.resistance))
    Ap[cur, integ] = np.diag(invL * c.ki)
    Ap[integ, cur] = -np.eye(m)
    Bp[cur] = np.diag(invL * c.kp * c.gain)
    Bp[integ] = c.gain * np.eye(m)
    if c.emf is not None:
        Ap[cur, :n] = -invL[:, None] * c.emf


def axis_velocities(system: Any, m: int) -> np.ndarray:
    """``V``, shape (m, n): ``V x`` the velocity of the bearing axis each input channel acts on (m/s).

    The channels are the bearing axes in the order ``[x_a, x_b, ..., y_a, y_b, ...]`` of the
    model's ``sensor_to_bearing`` map (every motor-bearing model and package orders its inputs
    so); the velocities are the second half of the state.

    Raises
    ------
    ParameterError
        A system without bearing geometry (given by its matrices), or whose bearing axes do
        not match its inputs one to one.

    Examples
    --------
    >>> from mancal.loop.plant import axis_velocities
    >>> axis_velocities("prototype", 4).shape
    (4, 8)
    """
    system = load_system(system)
    tsb = None
    if getattr(system, "is_physical", False):
        tsb = getattr(system.plant, "sensor_to_bearing", None)
    if tsb is None or np.asarray(tsb).shape[0] != m:
        raise ParameterError(f"loop.amplifier.back_emf needs the bearing axes of system {system.name!r} "
                             f"({m} inputs, one per axis); give back_emf = 0 for a system without them")
    tsb = np.asarray(tsb, dtype=float)
    n = np.asarray(system.A).shape[0]
    V = np.zeros((m, n))
    V[:, n // 2:n // 2 + tsb.shape[1]] = tsb
    return V
