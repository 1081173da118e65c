"""The motor-bearing model at a parameter set, evaluated through the generated code.

The prototype's runtime model is the general pipeline's package of the shipped machine file
``thesis.toml`` (``mancal.generated.prototype``), reached with the thesis's parameter names and
packed order (:data:`PARAMETERS`) through :mod:`mancal.model.prototype_map`: ``A``, ``B``,
``B_t``, ``rhs``, ``rhs_jacobian`` and their CasADi functions, and every other function of the
package. The thesis pipeline's modules (``mancal.generated.numpy_model``, ``casadi_model``)
stay the reference the audit and the regression tests check, and give the thesis-only figures
the package has no counterpart of: the magnetizing circuit's ``alpha``, ``beta``, the
stiffnesses ``k_p``, ``k_i`` and the rotor speed ``w_r`` (:func:`magnetics`), the sensor maps,
and the differential-current ``bearing_force``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.model import shipped
from mancal.model.coils import PlantCoils, winding_coils
from mancal.model.params import MotorBearingParameters
from mancal.model.plant import batch_call, bind_casadi
from mancal.model.prototype_map import PACKAGE_PARAMETERS, package_vector
from mancal.model.shipped import numpy_model as gen, prototype_numpy_model as pkg

__all__ = ["PARAMETERS", "RUNTIME_FUNCTIONS", "pack", "Magnetics", "magnetics", "state_space",
           "periodic_input_matrix", "evaluate_batch", "ThesisPlant"]

#: Packed parameter order of the prototype's parameters (the thesis names).
PARAMETERS: tuple[str, ...] = gen.PARAMETERS

#: The functions evaluated on the prototype's model package (the rest come from the thesis pipeline).
RUNTIME_FUNCTIONS: frozenset[str] = frozenset(
    name for name in pkg.__all__ if callable(getattr(pkg, name)) and not name.startswith("_"))


def _numpy_function(name: str) -> tuple[Callable[..., Any], bool] | None:
    """The NumPy function ``name`` and whether it takes the package's parameters, or ``None``."""
    if name.startswith("_"):
        return None
    if name in RUNTIME_FUNCTIONS:
        return getattr(pkg, name), True
    fn = getattr(gen, name, None)
    return (fn, False) if callable(fn) and name in gen.__all__ else None


def pack(params: MotorBearingParameters) -> np.ndarray:
    """Packed parameter vector, shape ``(len(PARAMETERS),)``, in the generated order.

    Parameters
    ----------
    params : MotorBearingParameters
        The physical parameters of the rotor and its two motor-bearings.

    Returns
    -------
    ndarray, shape (len(PARAMETERS),)
        SI values, in the order of :data:`PARAMETERS`.

    Raises
    ------
    ArgumentError
        ``params`` is not a :class:`MotorBearingParameters`.

    Examples
    --------
    >>> import mancal
    >>> p = mancal.pack(mancal.load_parameters("prototype"))
    >>> p.shape == (len(PARAMETERS),), float(p[PARAMETERS.index("m")])
    (True, 4.91)
    """
    if not isinstance(params, MotorBearingParameters):
        raise ArgumentError(f"pack needs MotorBearingParameters, got {type(params).__name__}")
    return np.array([float(getattr(params, name)) for name in PARAMETERS])


def _finite(name: str, value, params: MotorBearingParameters):
    # Parameters built in memory (not through the loader's ranges) can still overflow the model.
    if not np.all(np.isfinite(np.asarray(value, dtype=float))):
        raise ParameterError(f"{params.name}: the model's {name} is not finite at these parameters (a value "
                             "far outside the plausible ranges of mancal.model.plausibility?)")
    return value


def _evaluate(name: str, what: str, params: MotorBearingParameters, *args):
    # ``what``: the function (the package's where it has it, see RUNTIME_FUNCTIONS); ``name``: its label.
    found = _numpy_function(what)
    if found is None:
        raise ArgumentError(f"the shipped model has no generated function {what!r}")
    fn, on_package = found
    p = pack(params)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        try:
            value = fn(package_vector(p, params.name) if on_package else p, *args)
        except (ArithmeticError, ValueError) as exc:
            raise ParameterError(f"{params.name}: the model's {name} cannot be evaluated at these parameters "
                                 f"({type(exc).__name__}: {exc})") from None
    return _finite(name, value, params)


@dataclass(frozen=True)
class Magnetics:
    """Magnetizing gain and phase and the bearing stiffnesses at a parameter set.

    Attributes
    ----------
    alpha : float
        ``|H(jw)|`` of the magnetizing circuit.
    beta : float
        ``arg H(jw)`` (rad).
    k_p : float
        Position stiffness of one phase (N/m); a bearing's is ``2 k_p``.
    k_i : float
        Current stiffness (N/A).
    w_r : float
        Rotor speed (rad/s).
    """

    alpha: float
    beta: float
    k_p: float
    k_i: float
    w_r: float


def magnetics(params: MotorBearingParameters) -> Magnetics:
    """Evaluate ``alpha``, ``beta``, ``k_p``, ``k_i`` and the rotor speed.

    Parameters
    ----------
    params : MotorBearingParameters
        The physical parameters of the rotor and its two motor-bearings.

    Returns
    -------
    Magnetics
        ``alpha``, ``beta``, ``k_p``, ``k_i`` and the rotor speed at ``params``.

    Raises
    ------
    ParameterError
        A value is not finite at these parameters.

    Examples
    --------
    >>> import mancal
    >>> mag = mancal.magnetics(mancal.load_parameters("prototype"))
    >>> round(mag.k_p, -2), round(mag.w_r, 2)   # N/m, rad/s
    (477600.0, 358.14)
    """
    return Magnetics(**{k: float(_evaluate(k, k, params))
                        for k in ("alpha", "beta", "k_p", "k_i", "w_r")})


def state_space(params: MotorBearingParameters) -> tuple[np.ndarray, np.ndarray]:
    """Averaged model [5.6]: ``A`` of shape (8, 8) and ``B`` of shape (8, 4).

    States ``x = [x_c, x_d, y_c, y_d, x_c', x_d', y_c', y_d']`` (m, m/s: displacements at the
    lower sensor ``c`` and the upper sensor ``d``, then their velocities), inputs
    ``u = [a.u_x, b.u_x, a.u_y, b.u_y]``
    (the thesis's ``u_ax, u_bx, u_ay, u_by``) (A: control currents of the lower bearing ``a`` and the
    upper bearing ``b``).

    Parameters
    ----------
    params : MotorBearingParameters
        The physical parameters of the rotor and its two motor-bearings.

    Returns
    -------
    A : ndarray, shape (8, 8)
        State matrix ``A`` of the averaged model [5.6].
    B : ndarray, shape (8, 4)
        Input matrix ``B``.

    Raises
    ------
    ParameterError
        The model is not finite at these parameters.

    Examples
    --------
    >>> import mancal
    >>> A, B = mancal.state_space(mancal.load_parameters("prototype"))
    >>> A.shape, B.shape
    ((8, 8), (8, 4))
    """
    return _evaluate("A", "A", params), _evaluate("B", "B", params)


def periodic_input_matrix(params: MotorBearingParameters, t: np.ndarray | float) -> np.ndarray:
    """Time-periodic input matrix of [5.4] at times ``t``: shape ``t.shape + (8, 4)``.

    Parameters
    ----------
    params : MotorBearingParameters
        The physical parameters of the rotor and its two motor-bearings.
    t : float or ndarray, any shape
        Times (s).

    Returns
    -------
    ndarray, shape t.shape + (8, 4)
        ``B(t)`` of the prototype's model package.

    Raises
    ------
    ParameterError
        The model is not finite at these parameters.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> p = mancal.load_parameters("prototype")
    >>> periodic_input_matrix(p, np.linspace(0.0, 1e-3, 3)).shape
    (3, 8, 4)
    """
    return _evaluate("B(t)", "B_t", params, np.asarray(t, dtype=float))


def evaluate_batch(name: str, P, *args, where: str = "prototype") -> np.ndarray:
    """The prototype's generated NumPy function ``name`` at stacked thesis-packed vectors ``P``.

    The package's function (at the mapped vectors, (..., 44)) where it has one
    (:data:`RUNTIME_FUNCTIONS`), else the thesis pipeline's (``"beta"``, ``"k_p"``, ...).
    Non-finite entries (a meaningless parameter set) are returned, not refused.

    Parameters
    ----------
    name : str
        ``"A"``, ``"B"``, ``"B_t"``, ``"rhs"``, ``"beta"``, ...
    P : array_like, shape (..., 22)
        Packed parameters in the order of :data:`PARAMETERS`.
    *args
        The function's other arguments in order (see :func:`mancal.model.plant.batch_call`).
    where : str
        Names the model in error messages.

    Returns
    -------
    ndarray or tuple of ndarray
        The function's outputs, with ``P``'s leading axes broadcast against ``args``'.

    Raises
    ------
    ArgumentError
        No generated function of that name, or ``P``'s last axis is not 22 long.

    Examples
    --------
    >>> import mancal, numpy as np
    >>> p = mancal.pack(mancal.load_parameters("prototype"))
    >>> evaluate_batch("A", np.stack([p, p])).shape, evaluate_batch("beta", p[None]).shape
    ((2, 8, 8), (1,))
    """
    found = _numpy_function(name)
    if found is None:
        raise ArgumentError(f"the shipped model has no generated function {name!r}")
    fn, on_package = found
    if on_package:
        return batch_call(fn, package_vector(P, where), len(PACKAGE_PARAMETERS), args, where)
    return batch_call(fn, P, len(PARAMETERS), args, where)


class ThesisPlant:
    """The shipped motor-bearing model at a parameter set, with the thesis's parameter names.

    The model is the prototype's package (``mancal.generated.prototype``, the general pipeline's
    package of ``thesis.toml``) at :func:`~mancal.model.prototype_map.package_vector` of the
    thesis-packed parameters; the thesis-only figures (``alpha``, ``beta``, ``k_p``, ``k_i``,
    ``w_r``, the sensor maps, ``bearing_force``) come from the thesis pipeline's modules. One of
    the implementations of the :class:`~mancal.model.plant.Plant` protocol (a
    :class:`~mancal.model.systems.System`'s ``plant``; the others are
    :class:`mancal.model.package_plant.PackagePlant` and :class:`mancal.model.plant.MatrixPlant`):
    the simulations, the Floquet analysis and the region of attraction take ``B_t``, ``rhs``,
    the sensor-to-bearing map, the gap and the bias from it instead of importing
    ``mancal.generated`` themselves.

    Attributes
    ----------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 4)
    sensor_to_bearing : ndarray, shape (4, 4)
        ``z_B = T z_S``, ``z_B = [x_a, x_b, y_a, y_b]``.
    gap : float
        ``h`` (m).
    bias_current : float
        ``I_0`` (A): coil amplitudes ``I_0 -+ u_k``.
    omega : float
        Electrical frequency ``w`` (rad/s).
    period : float
        ``pi / w`` (s), the period of ``B_t``.
    time_periodic : bool
        True.
    parameter_names : tuple of str
        :data:`PARAMETERS`, the packed order; ``packed`` is :func:`pack` of the parameters.
    package_packed : ndarray, shape (44,)
        The same parameters in the package's order (:data:`~mancal.model.prototype_map.PACKAGE_PARAMETERS`).

    Examples
    --------
    >>> import mancal
    >>> plant = mancal.load_system("prototype").plant
    >>> plant.B_t(0.0).shape, plant.gap, plant.bias_current, round(plant.period * 1e3, 4)   # period in ms
    ((8, 4), 0.0004, 1.17, 4.1667)
    """

    time_periodic = True
    omega_parameter = "w"
    parameter_names: tuple[str, ...] = PARAMETERS
    #: States: the displacements at the lower sensor ``c`` and the upper sensor ``d`` (x, y axes), then their rates.
    state_names: tuple[str, ...] = ("x_c", "x_d", "y_c", "y_d", "x_c'", "x_d'", "y_c'", "y_d'")
    state_units: tuple[str, ...] = ("m",) * 4 + ("m/s",) * 4
    #: Inputs: the control currents of the lower bearing ``a`` and the upper bearing ``b`` (x, y force axes).
    input_names: tuple[str, ...] = ("a.u_x", "b.u_x", "a.u_y", "b.u_y")   # the thesis's u_ax, u_bx, u_ay, u_by
    input_units: tuple[str, ...] = ("A",) * 4

    def __init__(self, params: MotorBearingParameters):
        self.parameters = params
        self.p = pack(params)
        self.p.setflags(write=False)
        self.q = package_vector(self.p, params.name)
        self.q.setflags(write=False)
        self._cache: dict = {}

    def __getstate__(self):
        # The CasADi functions are rebuilt where needed (a copy travels as its parameters).
        return {"parameters": self.parameters, "p": self.p, "q": self.q, "_cache": {}}

    def _matrix(self, name: str) -> np.ndarray:
        if name not in self._cache:
            value = np.asarray(_evaluate(name, name, self.parameters), dtype=float)
            value.setflags(write=False)
            self._cache[name] = value
        return self._cache[name]

    @property
    def A(self) -> np.ndarray:
        """Averaged state matrix [5.6] (8, 8), evaluated once."""
        return self._matrix("A")

    @property
    def B(self) -> np.ndarray:
        """Averaged input matrix [5.6] (8, 4), evaluated once."""
        return self._matrix("B")

    @property
    def packed(self) -> np.ndarray:
        """The packed parameter vector (22,), read-only."""
        return self.p

    @property
    def package_packed(self) -> np.ndarray:
        """The packed vector of the prototype's model package (44,), read-only."""
        return self.q

    def B_t(self, t) -> np.ndarray:
        """``B(t)`` of [5.4] at times ``t``: shape ``t.shape + (8, 4)``."""
        return np.asarray(pkg.B_t(self.q, np.asarray(t, dtype=float)))

    def rhs(self, x, u, t) -> np.ndarray:
        """Nonlinear ``x'`` at states ``x`` (..., 8), inputs ``u`` (..., 4), time ``t`` (s)."""
        return np.asarray(pkg.rhs(x, u, t, self.q))

    def rhs_jacobian(self, x, u, t) -> tuple[np.ndarray, np.ndarray]:
        """``(d rhs/dx, d rhs/du)`` at ``x`` (..., 8), ``u`` (..., 4), ``t``: shapes (..., 8, 8), (..., 8, 4)."""
        J_x, J_u = pkg.rhs_jacobian(x, u, t, self.q)
        return np.asarray(J_x), np.asarray(J_u)

    def casadi(self, name: str):
        """The generated CasADi function ``name`` with ``p`` bound: ``"rhs"`` ``(x, u, t) -> dx``,
        ``"rhs_jacobian"`` ``(x, u, t) -> (J_x, J_u)``, ``"B_t"`` ``(t) -> B_t``, ``"A"`` ``() -> A``, ...

        The package's function where it has one (:data:`RUNTIME_FUNCTIONS`, its 44 parameters
        bound), else the thesis pipeline's (``"beta"``, ``"bearing_force"``, ...).

        Raises
        ------
        ArgumentError
            No generated function of that name.
        """
        key = ("casadi", name)
        if key not in self._cache:
            # CasADi loads on this first access to a CasADi model, not at import
            module, p = ((shipped.prototype_casadi_model, self.q) if name in RUNTIME_FUNCTIONS
                         else (shipped.casadi_model, self.p))
            try:
                fn = module.function(name)
            except KeyError:
                known = sorted(RUNTIME_FUNCTIONS | set(shipped.casadi_model.functions()))
                raise ArgumentError(f"the shipped model has no generated CasADi function {name!r}; available: "
                                    f"{', '.join(known)}") from None
            self._cache[key] = bind_casadi(fn, p)
        return self._cache[key]

    def state_space_batch(self, P) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (..., 8, 8) and ``B`` (..., 8, 4) at stacked packed vectors ``P`` (..., 22).

        Non-finite entries (a meaningless parameter set) are returned, not refused.
        """
        return self.evaluate_batch("A", P), self.evaluate_batch("B", P)

    def evaluate_batch(self, name: str, P, *args) -> np.ndarray:
        """The generated NumPy function ``name`` at stacked packed vectors ``P`` (..., 22), e.g.
        ``evaluate_batch("beta", P)`` (...,) or ``evaluate_batch("B_t", P, t)``; ``args`` are its
        other arguments in order (see :func:`mancal.model.plant.batch_call`). The package's
        function (at the mapped vectors, (..., 44)) where it has one, else the thesis pipeline's."""
        return evaluate_batch(name, P, *args, where=self.parameters.name)

    @property
    def sensor_to_bearing(self) -> np.ndarray:
        return np.asarray(gen.sensor_to_bearing(self.p), dtype=float)

    @property
    def coils(self) -> PlantCoils:
        """The windings' voltage equation (:class:`~mancal.model.coils.WindingCoils` per bearing):
        the package's time-periodic flux linkage ``winding_flux_linkage_<b>`` and the assumed
        winding resistance ``R_coil`` of the parameter file (the thesis gives none); the voltage
        amplifier's per-channel figures are its :meth:`~mancal.model.coils.WindingCoils.channel`."""
        if "coils" not in self._cache:
            manifest = json.loads((shipped.PROTOTYPE_PACKAGE / "manifest.json").read_text())
            self._cache["coils"] = winding_coils(manifest, lambda name: getattr(pkg, name), self.q,
                                                 float(self.parameters.R_coil))
        return self._cache["coils"]

    @property
    def gap(self) -> float:
        return float(self.parameters.h)

    @property
    def bias_current(self) -> float:
        return float(self.parameters.I_0)

    @property
    def omega(self) -> float:
        return float(self.parameters.w)

    @property
    def period(self) -> float:
        return math.pi / float(self.parameters.w)
