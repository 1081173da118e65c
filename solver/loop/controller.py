"""Controller objects and controller files (their keys: :meth:`Controller.to_dict`).

A :class:`Controller` is a linear dynamic output feedback from the sensor readings ``y``
(``q`` of them) to the commanded currents ``u`` (``m``), in the thesis's sign convention
(``u = K e``, no minus)::

    z' = A z + B y,    u = C z + D y                      (continuous realization)
    z[k+1] = Ad z[k] + Bd y[k],  v[k] = Cd z[k] + Dd y[k]   (discrete realization, period Ts)

The discrete command ``v[k]`` computed from the sample at ``t_k`` is applied (zero-order
hold) from ``t_{k + delay_samples}``: the delay belongs to the loop
(:class:`mancal.loop.elements.DigitalSpec`), not to the controller's realization, exactly as
in :mod:`mancal.loop.sampled`.

The augmented static-output-feedback gain of :mod:`mancal.loop.augment` is
``K = [[D, C], [B, A]]``; :func:`controller_from_gain` and
:func:`controller_from_parametrization` build a controller from it, discretizing it for the
loop's sampling period (zero-order hold of the sampled input by default, as
:func:`mancal.loop.sampled.discretize_parametrization` does) unless a discrete gain is given.

Controller files are JSON (``kind = "mancal-controller"``, ``format = 1``); see
:meth:`Controller.to_dict`. :func:`load_controller` reads one, every error a
:class:`~mancal.errors.ParameterError` naming the file and the key.

Examples
--------
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization, controller_from_dict
>>> par = pd2p(4, 4, tau=1e-4)
>>> ctl = controller_from_parametrization(par, [-11155.7, -21.733], system="prototype")
>>> ctl.nk, ctl.m, ctl.q, ctl.discrete.Ts, ctl.discrete.delay_samples
(4, 4, 4, 0.0001, 1)
>>> again = controller_from_dict(ctl.to_dict())
>>> bool((again.A == ctl.A).all()), again.parameters
(True, {'kp': -11155.7, 'kd': -21.733})
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.jsonable import to_jsonable
from mancal.loop.controller_loop import ControllerLoop, controller_loop, settled_state
from mancal.loop.elements import LoopSpec, loop_spec_from_dict, loop_spec_to_dict
from mancal.loop.sampled import zoh
from mancal.model.plausibility import MATRIX_ENTRY_LIMIT

__all__ = ["DiscreteController", "Controller", "controller_from_gain", "controller_from_parametrization",
           "discretize_controller", "controller_from_dict", "load_controller", "KIND", "FORMAT",
           "RESULT_KEYS", "ControllerLoop", "controller_loop", "settled_state", "check_realizations",
           "REALIZATION_TOLERANCE"]

#: ``kind`` of a controller file.
KIND = "mancal-controller"
#: ``format`` of a controller file this version writes and reads.
FORMAT = 1
#: Design-result keys of a controller file (written as ``null`` when not known; kept on reading).
RESULT_KEYS = ("cost", "stabilizing", "criterion", "constraints", "sensitivity", "closed_loop_eigenvalues",
               "certificate")


def _matrix(value: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a matrix of numbers") from None
    if arr.size == 0:
        arr = arr.reshape(shape)        # [] or [[]] for an empty block
    if arr.ndim != 2 or arr.shape != shape:
        raise ParameterError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{what} has non-finite entries")
    return arr


def _order(A: Any, what: str) -> int:
    """Number of states of a square state matrix (0 for an empty one)."""
    try:
        arr = np.asarray(A, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a matrix of numbers") from None
    if arr.size == 0:
        return 0
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ParameterError(f"{what} must be square, got shape {arr.shape}")
    return arr.shape[0]


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """A discrete realization ``z[k+1] = A z + B y``, ``v = C z + D y`` of period ``Ts``.

    Attributes
    ----------
    Ts : float
        Sampling period in s.
    A : ndarray, shape (nk, nk)
    B : ndarray, shape (nk, q)
    C : ndarray, shape (m, nk)
    D : ndarray, shape (m, q)
    delay_samples : int
        The loop's computation delay (whole samples) this realization was designed with.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import DiscreteController
    >>> dc = DiscreteController(1e-4, np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-2.0]], 1)
    >>> dc.nk, dc.D.tolist()
    (0, [[-2.0]])
    """

    Ts: float
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    delay_samples: int = 1

    def __post_init__(self) -> None:
        Ts = float(self.Ts) if isinstance(self.Ts, (int, float)) and not isinstance(self.Ts, bool) else math.nan
        if not math.isfinite(Ts) or Ts <= 0.0:
            raise ParameterError(f"discrete Ts must be finite and > 0 (s), got {self.Ts!r}")
        d = self.delay_samples
        if isinstance(d, bool) or not isinstance(d, (int, float)) or int(d) != d or d < 0:
            raise ParameterError(f"discrete delay_samples must be a whole number >= 0, got {d!r}")
        D = np.asarray(self.D, dtype=float)
        if D.ndim != 2:
            raise ParameterError(f"discrete D must be a matrix, got shape {D.shape}")
        m, q = D.shape
        nk = _order(self.A, "discrete A")
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "delay_samples", int(d))
        object.__setattr__(self, "A", _matrix(self.A, (nk, nk), "discrete A"))
        object.__setattr__(self, "B", _matrix(self.B, (nk, q), "discrete B"))
        object.__setattr__(self, "C", _matrix(self.C, (m, nk), "discrete C"))
        object.__setattr__(self, "D", _matrix(D, (m, q), "discrete D"))

    @property
    def nk(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    def gain(self) -> np.ndarray:
        """The augmented SOF gain ``[[D, C], [B, A]]``, shape (m + nk, q + nk).

        Examples
        --------
        >>> import numpy as np
        >>> from mancal.loop.controller import DiscreteController
        >>> DiscreteController(1.0, [[0.5]], [[1.0]], [[2.0]], [[3.0]]).gain().tolist()
        [[3.0, 2.0], [1.0, 0.5]]
        """
        return np.block([[self.D, self.C], [self.B, self.A]])


@dataclass(frozen=True, eq=False)
class Controller:
    """A linear output-feedback controller for the realistic loop (see the module docstring).

    Attributes
    ----------
    A : ndarray, shape (nk, nk)
    B : ndarray, shape (nk, q)
    C : ndarray, shape (m, nk)
    D : ndarray, shape (m, q)
        Continuous realization: ``z' = A z + B y``, ``u = C z + D y`` (``y`` the sensor
        readings, ``u`` the commanded currents in A; thesis sign: a stabilizing PD has
        negative gains).
    discrete : DiscreteController or None
        The realization the digital controller runs; ``None`` with a sampled ``loop``
        means the continuous realization under zero-order hold (:func:`discretize_controller`),
        and must be ``None`` with a continuous loop (``loop.digital is None``).
    loop : LoopSpec
        The loop the controller was designed for (sensor, amplifier, digital).
    system : str
        Name (or package folder) of the system it was designed for.
    input_names : tuple of str, length q
        The controller's inputs (sensor readings, in the order of the plant's position
        outputs).
    output_names : tuple of str, length m
        The controller's outputs (the plant's inputs, e.g. ``a.u_x``).
    parameters : dict of str to float
        Named controller parameters ``theta`` (empty if not from a parametrization).
    results : dict
        Design results kept with the controller (keys :data:`RESULT_KEYS` and any other keys
        a file had); written back by :meth:`to_dict`.

    Examples
    --------
    >>> from mancal.loop.controller import Controller
    >>> ctl = Controller(A=[[-1e4]], B=[[1e4]], C=[[2e5]], D=[[-2e5]])
    >>> ctl.m, ctl.q, ctl.nk, ctl.input_names, ctl.output_names
    (1, 1, 1, ('y1',), ('u1',))
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    discrete: DiscreteController | None = None
    loop: LoopSpec = field(default_factory=LoopSpec)
    system: str = ""
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    parameters: dict[str, float] = field(default_factory=dict)
    results: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        D = np.asarray(self.D, dtype=float)
        if D.ndim != 2:
            raise ParameterError(f"controller D must be a matrix (m, q), got shape {D.shape}")
        m, q = D.shape
        nk = _order(self.A, "controller A")
        object.__setattr__(self, "A", _matrix(self.A, (nk, nk), "controller A"))
        object.__setattr__(self, "B", _matrix(self.B, (nk, q), "controller B"))
        object.__setattr__(self, "C", _matrix(self.C, (m, nk), "controller C"))
        object.__setattr__(self, "D", _matrix(D, (m, q), "controller D"))
        if not isinstance(self.loop, LoopSpec):
            raise ParameterError(f"controller loop must be a LoopSpec, got {type(self.loop).__name__}")
        dc = self.discrete
        dig = self.loop.digital
        if dc is None and dig is not None:
            # a sampled loop runs a discrete controller: without one given, the continuous
            # realization under zero-order hold of the sampled input
            dc = discretize_controller(self.A, self.B, self.C, self.D, dig.Ts, "zoh", dig.delay_samples)
            object.__setattr__(self, "discrete", dc)
        if dc is not None:
            if not isinstance(dc, DiscreteController):
                raise ParameterError(f"controller discrete must be a DiscreteController, got {type(dc).__name__}")
            if dc.D.shape != (m, q) or dc.nk != nk:
                raise ParameterError(f"the discrete realization has {dc.nk} states and D {dc.D.shape}; the "
                                     f"continuous one {nk} states and D {(m, q)}")
            if dig is None:
                raise ParameterError("the controller has a discrete realization but loop.digital is None "
                                     "(a continuous loop)")
            if not (math.isclose(dc.Ts, dig.Ts, rel_tol=1e-12) and dc.delay_samples == dig.delay_samples):
                raise ParameterError(f"discrete Ts/delay_samples ({dc.Ts:g} s, {dc.delay_samples}) disagree with "
                                     f"loop.digital ({dig.Ts:g} s, {dig.delay_samples})")
        names_in = tuple(self.input_names) or tuple(f"y{k + 1}" for k in range(q))
        names_out = tuple(self.output_names) or tuple(f"u{k + 1}" for k in range(m))
        if len(names_in) != q or not all(isinstance(s, str) for s in names_in):
            raise ParameterError(f"controller input_names must be {q} strings, got {list(names_in)}")
        if len(names_out) != m or not all(isinstance(s, str) for s in names_out):
            raise ParameterError(f"controller output_names must be {m} strings, got {list(names_out)}")
        object.__setattr__(self, "input_names", names_in)
        object.__setattr__(self, "output_names", names_out)
        params = {}
        for k, v in dict(self.parameters).items():
            try:
                params[str(k)] = float(v)
            except (TypeError, ValueError):
                raise ParameterError(f"controller parameter {k!r} must be a number, got {v!r}") from None
        object.__setattr__(self, "parameters", params)
        object.__setattr__(self, "results", dict(self.results))
        object.__setattr__(self, "system", str(self.system))

    @property
    def m(self) -> int:
        """Number of controller outputs (plant inputs)."""
        return self.D.shape[0]

    @property
    def q(self) -> int:
        """Number of controller inputs (sensor readings)."""
        return self.D.shape[1]

    @property
    def nk(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def sampled(self) -> bool:
        """Whether the controller runs digitally (has a discrete realization)."""
        return self.discrete is not None

    def gain(self, discrete: bool = False) -> np.ndarray:
        """The augmented SOF gain ``K = [[D, C], [B, A]]``, shape (m + nk, q + nk).

        Parameters
        ----------
        discrete : bool
            The discrete realization's gain (for :mod:`mancal.loop.sampled`).

        Raises
        ------
        ArgumentError
            ``discrete=True`` for a continuous controller.

        Examples
        --------
        >>> from mancal.loop.controller import Controller
        >>> Controller(A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[3.0]]).gain().tolist()
        [[3.0, 2.0], [1.0, -1.0]]
        """
        if discrete:
            if self.discrete is None:
                raise ArgumentError("the controller is continuous: it has no discrete realization")
            return self.discrete.gain()
        return np.block([[self.D, self.C], [self.B, self.A]])

    def to_statespace(self, discrete: bool = False, *, with_delay: bool = False) -> Any:
        """The controller as a python-control ``StateSpace``.

        Parameters
        ----------
        discrete : bool
            ``False``: the continuous realization (``dt = 0``); ``True``: the discrete one
            (``dt = Ts``).
        with_delay : bool
            ``discrete=True`` only: append the loop's computation delay as ``delay_samples``
            blocks of ``m`` shift-register states, so the output is the command actually
            applied (``u[k] = v[k - d]``).

        Returns
        -------
        control.StateSpace
            Inputs named by :attr:`input_names`, outputs by :attr:`output_names` (a "." written "_":
            python-control allows none).

        Raises
        ------
        ArgumentError
            ``discrete=True`` for a continuous controller, or ``with_delay`` without it.

        Examples
        --------
        >>> from mancal.loop.augment import pd2p
        >>> from mancal.loop.controller import controller_from_parametrization
        >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
        >>> ss = ctl.to_statespace(discrete=True, with_delay=True)
        >>> ss.nstates, ss.dt, ss.ninputs, ss.noutputs
        (8, 0.0001, 4, 4)
        """
        import control

        if with_delay and not discrete:
            raise ArgumentError("with_delay applies to the discrete realization only (discrete=True)")
        # python-control's signal names allow no '.', which a model package's names have
        # (``a.u_x``: bearing a's input u_x): it gets them with '_' instead
        names = {"inputs": [n.replace(".", "_") for n in self.input_names],
                 "outputs": [n.replace(".", "_") for n in self.output_names]}
        if not discrete:
            return control.ss(self.A, self.B, self.C, self.D, **names)
        dc = self.discrete
        if dc is None:
            raise ArgumentError("the controller is continuous: it has no discrete realization (discrete=False)")
        A, B, C, D = dc.A, dc.B, dc.C, dc.D
        d = dc.delay_samples if with_delay else 0
        if d:
            m, q, nk = self.m, self.q, self.nk
            N = nk + d * m
            Ab = np.zeros((N, N))
            Ab[:nk, :nk] = A
            Ab[nk:nk + m, :nk] = C          # w_1[k+1] = v[k]
            for lag in range(1, d):          # w_{l+1}[k+1] = w_l[k]
                Ab[nk + lag * m:nk + (lag + 1) * m, nk + (lag - 1) * m:nk + lag * m] = np.eye(m)
            Bb = np.zeros((N, q))
            Bb[:nk] = B
            Bb[nk:nk + m] = D
            Cb = np.zeros((m, N))
            Cb[:, N - m:] = np.eye(m)
            A, B, C, D = Ab, Bb, Cb, np.zeros((m, q))
        return control.ss(A, B, C, D, dc.Ts, **names)

    def to_dict(self) -> dict:
        """The controller-file form (JSON-ready after :func:`mancal.jsonable.to_jsonable`).

        Every key of the contract is present: ``kind``, ``format``, ``system``, ``inputs``
        (the controller's inputs: sensor readings), ``outputs`` (its outputs: the plant's
        inputs), ``controller`` (``A``, ``B``, ``C``, ``D``), ``discrete`` (``Ts``, ``A``..``D``,
        ``delay_samples``, or ``None``), ``loop``, ``parameters`` and the design results
        :data:`RESULT_KEYS` (``None`` when unknown), then any other result keys.

        Examples
        --------
        >>> from mancal.loop.controller import Controller
        >>> d = Controller(A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[3.0]]).to_dict()
        >>> d["kind"], d["format"], d["controller"]["D"], d["discrete"]["Ts"], d["cost"]
        ('mancal-controller', 1, [[3.0]], 0.0001, None)
        """
        dc = self.discrete
        out: dict[str, Any] = {
            "kind": KIND,
            "format": FORMAT,
            "system": self.system,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "controller": {k: getattr(self, k).tolist() for k in "ABCD"},
            "discrete": None if dc is None else {"Ts": dc.Ts, **{k: getattr(dc, k).tolist() for k in "ABCD"},
                                                 "delay_samples": dc.delay_samples},
            "loop": loop_spec_to_dict(self.loop),
            "parameters": dict(self.parameters),
        }
        for k in RESULT_KEYS:
            out[k] = self.results.get(k)
        for k, v in self.results.items():
            if k not in out:
                out[k] = v
        return out

    def with_results(self, **results: Any) -> "Controller":
        """A copy with design results added (e.g. ``cost=``, ``sensitivity=``).

        Examples
        --------
        >>> from mancal.loop.controller import Controller
        >>> Controller(A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[3.0]]).with_results(cost=2.5).to_dict()["cost"]
        2.5
        """
        return replace(self, results={**self.results, **results})

    def write(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON (indent 1, trailing newline) to ``path``.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> from mancal.loop.controller import Controller, load_controller
        >>> ctl = Controller(A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[3.0]])
        >>> with tempfile.TemporaryDirectory() as d:
        ...     p = ctl.write(pathlib.Path(d) / "c.json")
        ...     load_controller(p).D.tolist()
        [[3.0]]
        """
        p = Path(path)
        p.write_text(json.dumps(to_jsonable(self.to_dict()), indent=1) + "\n")
        return p


def discretize_controller(A: Any, B: Any, C: Any, D: Any, Ts: float, method: str = "zoh",
                          delay_samples: int = 1) -> DiscreteController:
    """A discrete realization of ``(A, B, C, D)`` for period ``Ts``.

    ``method="zoh"``: the controller's input (the sampled sensor signal) held over the
    sample: ``Ad = e^{A Ts}``, ``Bd = int_0^Ts e^{A t} dt B``, ``C``, ``D`` unchanged (what
    ``control.c2d(..., "zoh")`` gives). ``"tustin"``: the bilinear transform, as
    :func:`mancal.loop.sampled.discretize_parametrization`.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import discretize_controller
    >>> dc = discretize_controller([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    >>> bool(np.isclose(dc.A[0, 0], np.exp(-1.0))), bool(np.isclose(dc.B[0, 0], 1 - np.exp(-1.0)))
    (True, True)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    D = np.asarray(D, dtype=float)
    T = float(Ts)
    if not math.isfinite(T) or T <= 0.0:
        raise ArgumentError(f"Ts must be finite and > 0 (s), got {Ts!r}")
    nk = A.shape[0]
    if method not in ("zoh", "tustin"):
        raise ArgumentError(f"method must be 'zoh' or 'tustin', got {method!r}")
    if nk == 0:
        return DiscreteController(T, A.reshape(0, 0), B.reshape(0, D.shape[1]), C.reshape(D.shape[0], 0), D,
                                  delay_samples)
    if method == "zoh":
        Ad, Bd = zoh(A, B, T)
        return DiscreteController(T, Ad, Bd, C, D, delay_samples)
    M = np.linalg.inv(np.eye(nk) - A * (T / 2.0))
    CM = C @ M
    return DiscreteController(T, M @ (np.eye(nk) + A * (T / 2.0)), M @ B * T, CM, D + CM @ B * (T / 2.0),
                              delay_samples)


def controller_from_gain(K: Any, m: int, q: int, *, loop: LoopSpec | None = None, system: str = "",
                         discrete_K: Any = None, method: str = "zoh", input_names: Sequence[str] = (),
                         output_names: Sequence[str] = (), parameters: Mapping[str, float] | None = None,
                         results: Mapping[str, Any] | None = None) -> Controller:
    """A :class:`Controller` from an augmented SOF gain ``K = [[D_K, C_K], [B_K, A_K]]``.

    Parameters
    ----------
    K : array_like, shape (m + nk, q + nk)
        The continuous controller's gain.
    m, q : int
        Controller outputs (plant inputs) and inputs (sensor readings).
    loop : LoopSpec, optional
        Default :class:`LoopSpec` (sampled, SPEC 9.2 defaults). With ``loop.digital`` set the
        controller gets a discrete realization: ``discrete_K`` if given (a design made on the
        sampled loop), else ``K`` discretized by ``method`` for ``loop.digital.Ts``.
    system : str
    discrete_K : array_like, shape (m + nk, q + nk), optional
        The discrete realization's gain.
    method : {"zoh", "tustin"}
        How ``K`` is discretized when ``discrete_K`` is not given (:func:`discretize_controller`).
    input_names, output_names : sequence of str, optional
    parameters : mapping, optional
    results : mapping, optional
        Design results (:data:`RESULT_KEYS`).

    Raises
    ------
    ArgumentError
        Shapes that do not fit ``m``, ``q``; a ``discrete_K`` for a continuous loop.

    Examples
    --------
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.controller import controller_from_gain
    >>> par = filtered_pd(1, 1, tau=0.5)
    >>> ctl = controller_from_gain(par.K([2.0, 1.0]), 1, 1)
    >>> ctl.A.tolist(), ctl.B.tolist(), ctl.C.tolist(), ctl.D.tolist()
    ([[-2.0]], [[2.0]], [[-2.0]], [[4.0]])
    """
    loop = LoopSpec() if loop is None else loop
    if not isinstance(loop, LoopSpec):
        raise ArgumentError(f"loop must be a LoopSpec, got {type(loop).__name__}")
    K = np.asarray(K, dtype=float)
    m, q = int(m), int(q)
    if K.ndim != 2 or K.shape[0] - m != K.shape[1] - q or K.shape[0] < m or K.shape[1] < q:
        raise ArgumentError(f"K must have shape (m + nk, q + nk) = ({m} + nk, {q} + nk), got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ArgumentError("K has non-finite entries")
    A, B, C, D = K[m:, q:], K[m:, :q], K[:m, q:], K[:m, :q]
    discrete = None
    if discrete_K is not None:
        if loop.digital is None:
            raise ArgumentError("discrete_K needs a sampled loop (loop.digital is None)")
        Kd = np.asarray(discrete_K, dtype=float)
        if Kd.shape != K.shape:
            raise ArgumentError(f"discrete_K must have the shape of K {K.shape}, got {Kd.shape}")
        discrete = DiscreteController(loop.digital.Ts, Kd[m:, q:], Kd[m:, :q], Kd[:m, q:], Kd[:m, :q],
                                      loop.digital.delay_samples)
    elif loop.digital is not None:
        discrete = discretize_controller(A, B, C, D, loop.digital.Ts, method, loop.digital.delay_samples)
    return Controller(A=A, B=B, C=C, D=D, discrete=discrete, loop=loop, system=system,
                      input_names=tuple(input_names), output_names=tuple(output_names),
                      parameters=dict(parameters or {}), results=dict(results or {}))


def controller_from_parametrization(par: Any, theta: Any, *, loop: LoopSpec | None = None, system: str = "",
                                    discrete_par: Any = None, method: str = "zoh",
                                    input_names: Sequence[str] = (), output_names: Sequence[str] = (),
                                    results: Mapping[str, Any] | None = None) -> Controller:
    """A :class:`Controller` from a :class:`~mancal.loop.augment.ControllerParametrization`.

    Parameters
    ----------
    par : ControllerParametrization or mancal.loop.blocks.BlockStructure
        The continuous structure.
    theta : array_like, shape (p,)
        Its parameters (recorded under ``par.names``; a block structure's in their units,
        with the structure itself under ``results["structure"]``).
    loop : LoopSpec, optional
    system : str
    discrete_par : ControllerParametrization, optional
        The discrete structure the sampled design used (e.g.
        :func:`mancal.loop.sampled.discretize_parametrization` of ``par``); its ``K(theta)``
        is the discrete realization. Default: ``par.K(theta)`` discretized by ``method``.
    method : {"zoh", "tustin"}
    input_names, output_names : sequence of str, optional
    results : mapping, optional

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.sampled import discretize_parametrization
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> par = pd2p(4, 4, tau=1e-4)
    >>> ctl = controller_from_parametrization(par, [-11155.7, -21.733],
    ...                                       discrete_par=discretize_parametrization(par, 1e-4))
    >>> bool(np.allclose(ctl.discrete.A, np.exp(-1.0) * np.eye(4)))
    True
    """
    th = np.asarray(theta, dtype=float).reshape(-1)
    K = par.K(th)
    Kd = None if discrete_par is None else discrete_par.K(th)
    params = dict(zip(par.names, th.tolist()))
    if not par.affine:
        # a block structure: its parameters in their units, and the blocks that rebuild it
        params = par.values(th)
        results = {**dict(results or {}), "structure": par.to_dict(th)}
    return controller_from_gain(K, par.m, par.q, loop=loop, system=system, discrete_K=Kd, method=method,
                                input_names=input_names, output_names=output_names,
                                parameters=params, results=results)


def _names(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise ParameterError(f"{where} must be a list of names (strings)")
    return tuple(value)


def controller_from_dict(data: Any, source: str = "controller") -> Controller:
    """A :class:`Controller` from its file form (:meth:`Controller.to_dict`).

    Requires ``kind``, ``format``, ``controller``, ``loop``, ``inputs``, ``outputs``; accepts
    extra keys (kept in :attr:`Controller.results`).

    Parameters
    ----------
    data : dict
    source : str
        Named in error messages (the file).

    Raises
    ------
    ParameterError
        A missing or invalid key; the message names ``source`` and the key.

    Examples
    --------
    >>> from mancal.loop.controller import controller_from_dict
    >>> controller_from_dict({"kind": "mancal-controller", "format": 1, "inputs": ["y"],
    ...                       "outputs": ["u"], "loop": {"digital": None},
    ...                       "controller": {"A": [], "B": [], "C": [], "D": [[-2.0]]}}).D.tolist()
    [[-2.0]]
    >>> controller_from_dict({"kind": "gain"}, source="f.json")
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: f.json: kind must be 'mancal-controller', got 'gain'
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: a controller file holds a JSON object, got {type(data).__name__}")
    if data.get("kind") != KIND:
        raise ParameterError(f"{source}: kind must be {KIND!r}, got {data.get('kind')!r}")
    for key in ("format", "controller", "loop", "inputs", "outputs"):
        if key not in data:
            raise ParameterError(f"{source}: missing key {key!r}")
    if data["format"] != FORMAT or isinstance(data["format"], bool):
        raise ParameterError(f"{source}: format must be {FORMAT}, got {data['format']!r}")
    inputs = _names(data["inputs"], f"{source}: inputs")
    outputs = _names(data["outputs"], f"{source}: outputs")
    q, m = len(inputs), len(outputs)
    loop = loop_spec_from_dict(data["loop"], source, "loop")
    ctl = data["controller"]
    if not isinstance(ctl, dict):
        raise ParameterError(f"{source}: controller must be an object with keys A, B, C, D")
    for k in "ABCD":
        if k not in ctl:
            raise ParameterError(f"{source}: missing key controller.{k}")
    nk = _order(ctl["A"], f"{source}: controller.A")
    shapes = {"A": (nk, nk), "B": (nk, q), "C": (m, nk), "D": (m, q)}
    mats = {k: _matrix(ctl[k], shapes[k], f"{source}: controller.{k} (inputs {q}, outputs {m}, states {nk})")
            for k in "ABCD"}
    discrete = None
    dd = data.get("discrete")
    if dd is not None:
        if not isinstance(dd, dict):
            raise ParameterError(f"{source}: discrete must be an object or null")
        for k in ("Ts", "A", "B", "C", "D", "delay_samples"):
            if k not in dd:
                raise ParameterError(f"{source}: missing key discrete.{k}")
        dm = {k: _matrix(dd[k], shapes[k], f"{source}: discrete.{k}") for k in "ABCD"}
        try:
            discrete = DiscreteController(dd["Ts"], dm["A"], dm["B"], dm["C"], dm["D"], dd["delay_samples"])
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None
    elif loop.digital is not None:
        raise ParameterError(f"{source}: loop.digital is set but discrete is null (give the discrete realization "
                             "or set loop.digital to null for a continuous controller)")
    check_realizations(mats["A"], mats["B"], mats["C"], mats["D"], discrete, source)
    params = data.get("parameters") or {}
    if not isinstance(params, dict):
        raise ParameterError(f"{source}: parameters must be an object {{name: value}}")
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"{source}: parameters.{k} must be a number, got {v!r}")
    system = data.get("system") or ""
    if not isinstance(system, str):
        raise ParameterError(f"{source}: system must be a string")
    skip = {"kind", "format", "system", "inputs", "outputs", "controller", "discrete", "loop", "parameters"}
    results = {k: v for k, v in data.items() if k not in skip}
    try:
        return Controller(A=mats["A"], B=mats["B"], C=mats["C"], D=mats["D"], discrete=discrete, loop=loop,
                          system=system, input_names=inputs, output_names=outputs, parameters=params,
                          results=results)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


#: Relative agreement a file's discrete realization must have with the discretization of its
#: continuous one, per unit of ``1 + ||[A B] Ts||_1``: the matrix exponential (scaling and
#: squaring) is accurate to a few units of rounding (1e-16) times that norm, and the file keeps
#: every digit (JSON of ``repr``), so 1e-8 is eight decades above what a rerun on another
#: machine can differ by, and far below any edit that changes the controller.
REALIZATION_TOLERANCE = 1e-8


def check_realizations(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       discrete: DiscreteController | None, source: str = "controller") -> None:
    """Refuse a controller file whose two realizations are not one controller.

    ``simulate --controller`` runs the discrete realization and the analyses may use the
    continuous one, so a file must not hold two different controllers: the discrete one must be
    the zero-order hold (or the Tustin transform, the other discretization
    :func:`discretize_controller` writes) of the continuous one at ``discrete.Ts``, each matrix
    to :data:`REALIZATION_TOLERANCE` of its scale. Every entry must also be at most
    :data:`~mancal.model.plausibility.MATRIX_ENTRY_LIMIT` in magnitude (finite is not enough:
    ``-1e300`` overflows the first product).

    Raises
    ------
    ParameterError
        Naming ``source`` and the key (``controller.A``, ``discrete.B``, ...).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.controller import check_realizations, discretize_controller
    >>> A, B, C, D = np.array([[-1e4]]), np.array([[1e4]]), np.array([[2.0]]), np.array([[3.0]])
    >>> check_realizations(A, B, C, D, discretize_controller(A, B, C, D, 1e-4))
    >>> try:
    ...     check_realizations(-A, B, C, D, discretize_controller(A, B, C, D, 1e-4), "c.json")
    ... except ParameterError as exc:
    ...     print(str(exc)[:75])
    c.json: discrete.A is not the zero-order hold of controller.A, controller.B
    """
    blocks = {"controller": (A, B, C, D)}
    if discrete is not None:
        blocks["discrete"] = (discrete.A, discrete.B, discrete.C, discrete.D)
    for where, mats in blocks.items():
        for key, M in zip("ABCD", mats):
            if M.size and float(np.max(np.abs(M))) > MATRIX_ENTRY_LIMIT:
                raise ParameterError(f"{source}: {where}.{key} has entries of {float(np.max(np.abs(M))):.3g}, above "
                                     f"{MATRIX_ENTRY_LIMIT:.0e} in magnitude: the loop's products overflow")
    if discrete is None:
        return
    given = blocks["discrete"]
    scale = 1.0 + float(np.linalg.norm(np.hstack([A, B]) * discrete.Ts, 1)) if A.size else 1.0
    mismatch = {}
    for method in ("zoh", "tustin"):
        try:
            with np.errstate(all="ignore"):
                ref = discretize_controller(A, B, C, D, discrete.Ts, method, discrete.delay_samples)
        except (ParameterError, ArgumentError, np.linalg.LinAlgError):
            mismatch[method] = ("A", math.inf)          # not representable: no such discretization
            continue
        worst = ("", 0.0)
        for key, G, R in zip("ABCD", given, (ref.A, ref.B, ref.C, ref.D)):
            if G.size:
                err = float(np.max(np.abs(G - R))) / (1.0 + float(np.max(np.abs(R))))
                if not err <= REALIZATION_TOLERANCE * scale and not err < worst[1]:
                    worst = (key, err)
        if not worst[0]:
            return
        mismatch[method] = worst
    key, err = mismatch["zoh"]
    raise ParameterError(f"{source}: discrete.{key} is not the zero-order hold of controller.A, controller.B "
                         f"(nor their Tustin transform) at discrete.Ts = {discrete.Ts:g} s: relative difference "
                         f"{err:.3g}, tolerance {REALIZATION_TOLERANCE * scale:.1g}; the file holds two different "
                         "controllers (write it again with mancal design controller --out)")


def load_controller(path: str | Path) -> Controller:
    """Read a controller file (JSON, :meth:`Controller.to_dict`).

    Parameters
    ----------
    path : str or Path
        The controller file written by ``mancal design controller --out`` (or
        :meth:`Controller.to_dict` saved as JSON).

    Returns
    -------
    Controller
        Its continuous and discrete realizations, the loop it was designed for and its
        results; checked (shapes, finite values, the discrete realization the ZOH of the
        continuous one at the file's ``Ts``).

    Raises
    ------
    ParameterError
        The file is missing, unreadable, not JSON, or a key is missing or invalid; the
        message names the file (and the key).

    Examples
    --------
    >>> from mancal.loop.controller import load_controller
    >>> load_controller("/no/such/controller.json")
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: controller file /no/such/controller.json: not found
    """
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"controller file {p}: not found")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"controller file {p}: cannot be read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError(f"controller file {p}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return controller_from_dict(data, source=f"controller file {p}")
