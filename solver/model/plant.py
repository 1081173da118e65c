"""The plant protocol: the one interface through which every layer reads a system's model.

Every :class:`~mancal.model.systems.System` has a ``plant`` that answers the same calls,
whatever model is behind it:

- :class:`mancal.model.evaluate.ThesisPlant`: the shipped motor-bearing model
  (:mod:`mancal.generated`) at a parameter set;
- :class:`mancal.model.package_plant.PackagePlant`: a generated model package
  (``mancal derive --topology FILE --out DIR``) at a parameter set;
- :class:`MatrixPlant`: a system given by its matrices (the academic system, a state-space
  file, a ROSS modal plant): ``B_t(t) = B``, ``rhs = A x + B u``, no gap, bias or ripple.

Only :mod:`mancal.model` touches generated code: a simulation asks ``system.plant.rhs`` or
``system.plant.casadi("rhs")``, a sweep ``system.plant.state_space_batch(P)``, and none asks
which kind of plant it has. The calls:

``A``, ``B``
    The averaged (design) model, shapes (n, n) and (n, m).
``B_t(t)``
    Input matrix at times ``t`` (s): shape ``t.shape + (n, m)``.
``rhs(x, u, t)``, ``rhs_jacobian(x, u, t)``
    Nonlinear ``x'`` at states (..., n), inputs (..., m), times (...), and its Jacobians
    ``(J_x, J_u)`` of shapes (..., n, n), (..., n, m).
``casadi(name)``
    A CasADi Function of the model with the plant's parameters bound: ``"rhs"``
    ``(x, u, t) -> dx``, ``"rhs_jacobian"`` ``(x, u, t) -> (J_x, J_u)``, ``"B_t"``
    ``(t) -> B_t`` (the same signatures for every plant), and, for a generated model, any of
    its other functions with ``p`` removed from the inputs.
``sensor_to_bearing``, ``gap``, ``bias_current``
    ``z_B = T z_S`` (p, p) and the contact and current limits (m, A); ``None`` for a matrix
    system, which has no bearings.
``operating_state``, ``operating_input`` (optional)
    A plant linearised at a loaded operating point
    (:class:`mancal.model.loaded_plant.LoadedPlant`) works in deviations ``dx``, ``du`` from
    ``x_op`` (n,), ``u_op`` (m,): the contact check applies to ``x_op + dx``, the current limit
    to ``u_op + du``. Other plants have none (zero offsets); :func:`operating_offsets` reads
    them for any plant.
``omega``, ``period``, ``time_periodic``
    Electrical frequency (rad/s) and the period ``pi / omega`` (s) of ``B_t``; ``None``
    where there is no ripple.
``state_names``, ``state_units``, ``input_names``, ``input_units``
    Labels and units of the states and inputs.
``parameter_names``, ``packed``, ``omega_parameter``
    The packed parameter order, the packed vector (k,) and the name of the frequency
    parameter in it (``None`` without one); a matrix system has ``k = 0``.
``coils``
    The coil equation of voltage-driven coils (:class:`~mancal.model.coils.PlantCoils`: flux
    linkages, inductances, back-EMF, per-channel figures; the thesis's prototype's windings,
    fed through the magnetizing circuit, as :class:`~mancal.model.coils.WindingCoils`), or
    ``None`` for a plant without coil data: a matrix system, a user's package of a magnetizing
    circuit (no winding resistance) or one written before the coil equation.
``state_space_batch(P)``, ``evaluate_batch(name, P, *args)``
    ``A``, ``B`` stacks and any generated function at stacked packed vectors ``P``
    (..., k), in one call of the broadcasting generated code.

Examples
--------
>>> import mancal
>>> from mancal.model.plant import Plant
>>> [isinstance(mancal.load_system(s).plant, Plant) for s in ("prototype", "academic")]
[True, True]
>>> acad = mancal.load_system("academic").plant
>>> acad.B_t(0.0).shape, acad.gap, acad.period, acad.parameter_names
((4, 2), None, None, ())
"""
from __future__ import annotations

import inspect
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["Plant", "MatrixPlant", "bind_casadi", "batch_call", "matrix_signals", "operating_offsets"]


@runtime_checkable
class Plant(Protocol):
    """What every ``System.plant`` answers (see the module docstring for each call).

    Examples
    --------
    >>> import mancal
    >>> plant = mancal.load_system("prototype").plant
    >>> isinstance(plant, Plant), plant.casadi("rhs").name_in()
    (True, ['x', 'u', 't'])
    """

    time_periodic: bool

    @property
    def A(self) -> np.ndarray: ...

    @property
    def B(self) -> np.ndarray: ...

    def B_t(self, t: Any) -> np.ndarray: ...

    def rhs(self, x: Any, u: Any, t: Any) -> np.ndarray: ...

    def rhs_jacobian(self, x: Any, u: Any, t: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def casadi(self, name: str) -> Any: ...

    @property
    def sensor_to_bearing(self) -> np.ndarray | None: ...

    @property
    def gap(self) -> float | None: ...

    @property
    def bias_current(self) -> float | None: ...

    @property
    def omega(self) -> float | None: ...

    @property
    def period(self) -> float | None: ...

    @property
    def state_names(self) -> tuple[str, ...]: ...

    @property
    def state_units(self) -> tuple[str, ...]: ...

    @property
    def input_names(self) -> tuple[str, ...]: ...

    @property
    def input_units(self) -> tuple[str, ...]: ...

    @property
    def parameter_names(self) -> tuple[str, ...]: ...

    @property
    def packed(self) -> np.ndarray: ...

    @property
    def omega_parameter(self) -> str | None: ...

    @property
    def coils(self) -> Any: ...

    def state_space_batch(self, P: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def evaluate_batch(self, name: str, P: Any, *args: Any) -> np.ndarray: ...


def operating_offsets(plant: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(x_op, u_op)``: the operating point a plant's states and inputs are deviations from.

    Zero for a plant linearised at the centre (every plant but a loaded package's
    :class:`~mancal.model.loaded_plant.LoadedPlant`), whose states and inputs are absolute.

    Parameters
    ----------
    plant : Plant
        The plant of a system (``system.plant``).

    Returns
    -------
    x_op : ndarray, shape (n,)
        States at the operating point, in the states' SI units.
    u_op : ndarray, shape (m,)
        Inputs at the operating point, in the inputs' units (A for coil currents).

    Examples
    --------
    >>> import mancal
    >>> x_op, u_op = operating_offsets(mancal.load_system("academic").plant)
    >>> x_op.tolist(), u_op.tolist()
    ([0.0, 0.0, 0.0, 0.0], [0.0, 0.0])
    """
    n, m = np.shape(plant.B)
    x_op = getattr(plant, "operating_state", None)
    u_op = getattr(plant, "operating_input", None)
    return (np.zeros(n) if x_op is None else np.asarray(x_op, dtype=float),
            np.zeros(m) if u_op is None else np.asarray(u_op, dtype=float))


def bind_casadi(fn: Any, p: np.ndarray) -> Any:
    """The CasADi Function ``fn`` with its input ``p`` fixed to the packed vector ``p``.

    The other inputs keep their names, sizes and order; the outputs are ``fn``'s. The bound
    function is built on SX symbols (the generated functions are SX), so calling it on SX
    inlines the expressions with ``p``'s values as constants, and on MX makes one call node.

    Parameters
    ----------
    fn : casadi.Function
        A generated function with an input named ``p``.
    p : ndarray, shape (k,)
        The packed parameters (SI units, in the package's order).

    Returns
    -------
    casadi.Function
        ``fn`` without its input ``p``.

    Raises
    ------
    ArgumentError
        ``fn`` has no input named ``p``.

    Examples
    --------
    >>> from mancal.generated import casadi_model
    >>> from mancal.model.evaluate import pack
    >>> import mancal
    >>> f = bind_casadi(casadi_model.function("B_t"), pack(mancal.load_parameters("prototype")))
    >>> f.name_in(), f(0.0).shape
    (['t'], (8, 4))
    """
    import casadi as ca  # CasADi loads only where a CasADi function is asked for

    names = fn.name_in()
    if "p" not in names:
        raise ArgumentError(f"the CasADi function {fn.name()!r} has no parameter input p")
    syms, args = [], []
    for k, name in enumerate(names):
        if name == "p":
            args.append(ca.DM(np.asarray(p, dtype=float).reshape(-1, 1)))
        else:
            s = ca.SX.sym(name, *fn.size_in(k))
            syms.append(s)
            args.append(s)
    out = fn.call(args)
    return ca.Function(fn.name(), syms, out, [n for n in names if n != "p"], fn.name_out())


def batch_call(fn: Callable[..., Any], P: Any, k: int, args: tuple, where: str) -> np.ndarray:
    """A generated NumPy function at stacked packed vectors ``P`` (..., k) and further ``args``.

    ``P`` takes the place of the function's argument ``p`` (first for ``A(p)``, ``B_t(p, t)``,
    last for ``rhs(x, u, t, p)``); the generated functions broadcast over leading axes.
    Non-finite entries are returned as they are (a sweep flags its meaningless scenarios).

    Parameters
    ----------
    fn : callable
        A function of the generated ``numpy_model``.
    P : array_like, shape (..., k)
        The packed parameter vectors.
    k : int
        Length of the packed vector.
    args : tuple
        The function's other arguments, in order.
    where : str
        Names the model in error messages.

    Returns
    -------
    ndarray or tuple of ndarray
        The function's value(s), with the leading axes of ``P`` (the generated functions'
        shapes after them).

    Raises
    ------
    ArgumentError
        ``P``'s last axis is not ``k`` long.

    Examples
    --------
    >>> from mancal.generated import numpy_model as gen
    >>> import mancal, numpy as np
    >>> p = mancal.load_system("prototype").plant.packed
    >>> batch_call(gen.A, np.stack([p, p]), 22, (), "prototype").shape
    (2, 8, 8)
    """
    P = np.asarray(P, dtype=float)
    if P.ndim < 1 or P.shape[-1] != k:
        raise ArgumentError(f"{where}: packed parameter vectors must have a last axis of {k}, got shape {P.shape}")
    try:
        params = list(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        params = []
    if "p" not in params:
        raise ArgumentError(f"{where}: {getattr(fn, '__name__', fn)!r} is not a generated function of p")
    pos = params.index("p")
    call = list(args[:pos]) + [P] + list(args[pos:])
    with np.errstate(all="ignore"):
        value = fn(*call)
    if isinstance(value, tuple):
        return tuple(np.asarray(v, dtype=float) for v in value)
    return np.asarray(value, dtype=float)


def matrix_signals(parameters: Any, n: int, m: int) -> tuple[tuple[str, ...], ...]:
    """``(state_names, state_units, input_names, input_units)`` of a matrix system.

    The names of its file's ``[signals]`` table, else ``q1..qp, q1'..qp'`` (second-order) or
    ``x1..xn`` (state-space) and ``u1..um``; units ``""`` unless the file gives them.

    Parameters
    ----------
    parameters : MatrixSystemParameters or None
        The parameters read from the file (``None`` or another object: the default names).
    n : int
        Number of states.
    m : int
        Number of inputs.

    Returns
    -------
    tuple of tuple of str
        The state names and units (``n`` each) and the input names and units (``m`` each).

    Examples
    --------
    >>> import mancal
    >>> matrix_signals(mancal.load_parameters("academic"), 4, 2)[0]
    ('q1', 'q2', "q1'", "q2'")
    """
    signals = getattr(parameters, "signals", None) or {}
    states = signals.get("states")
    if states:
        state_names = tuple(states)
    elif getattr(parameters, "kind", "") == "second-order":
        q = tuple(f"q{i + 1}" for i in range(n // 2))
        state_names = q + tuple(f"{v}'" for v in q)
    else:
        state_names = tuple(f"x{i + 1}" for i in range(n))
    inputs = signals.get("inputs")
    input_names = tuple(inputs) if inputs else tuple(f"u{k + 1}" for k in range(m))
    return (state_names, tuple(signals.get("state_units", ("",) * n)), input_names,
            tuple(signals.get("input_units", ("",) * m)))


class MatrixPlant:
    """The plant of a system given by its matrices: ``x' = A x + B u``, time-invariant.

    ``B_t(t)`` is ``B`` at every ``t``, ``rhs`` is ``A x + B u`` and its Jacobians are
    ``(A, B)``; there are no bearings (``sensor_to_bearing``, ``gap``, ``bias_current`` are
    ``None``), no ripple (``omega``, ``period`` ``None``) and no parameters to vary
    (``parameter_names`` is empty; ``state_space_batch`` repeats ``A``, ``B``).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    parameters : MatrixSystemParameters or None
        Where the signal names and units come from (its ``signals`` and ``kind``).

    Examples
    --------
    >>> import mancal, numpy as np
    >>> plant = mancal.load_system("academic").plant
    >>> x, u = np.ones(4), np.ones(2)
    >>> bool(np.allclose(plant.rhs(x, u, 0.0), plant.A @ x + plant.B @ u)), plant.time_periodic
    (True, False)
    """

    time_periodic = False
    sensor_to_bearing = None
    gap = None
    bias_current = None
    omega = None
    period = None
    omega_parameter = None
    coils = None             # no coils: the matrices are the whole model
    parameter_names: tuple[str, ...] = ()

    def __init__(self, A: Any, B: Any, parameters: Any = None):
        self._A = np.array(A, dtype=float)
        self._B = np.array(B, dtype=float)
        for M in (self._A, self._B):
            M.setflags(write=False)
        self.parameters = parameters
        n, m = self._B.shape
        self._signals = matrix_signals(parameters, n, m)

    @property
    def A(self) -> np.ndarray:
        """State matrix (n, n)."""
        return self._A

    @property
    def B(self) -> np.ndarray:
        """Input matrix (n, m)."""
        return self._B

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._signals[0]

    @property
    def state_units(self) -> tuple[str, ...]:
        return self._signals[1]

    @property
    def input_names(self) -> tuple[str, ...]:
        return self._signals[2]

    @property
    def input_units(self) -> tuple[str, ...]:
        return self._signals[3]

    @property
    def packed(self) -> np.ndarray:
        """The empty packed vector, shape (0,)."""
        return np.zeros(0)

    def B_t(self, t: Any) -> np.ndarray:
        """``B`` at times ``t``: shape ``t.shape + (n, m)``."""
        t = np.asarray(t, dtype=float)
        return np.broadcast_to(self._B, t.shape + self._B.shape).copy()

    def rhs(self, x: Any, u: Any, t: Any) -> np.ndarray:
        """``A x + B u`` at states ``x`` (..., n), inputs ``u`` (..., m); ``t`` broadcasts."""
        x, u, t = (np.asarray(v, dtype=float) for v in (x, u, t))
        dx = x @ self._A.T + u @ self._B.T
        return np.broadcast_to(dx, np.broadcast_shapes(dx.shape, t.shape + (self._A.shape[0],))).copy()

    def rhs_jacobian(self, x: Any, u: Any, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` broadcast over the batch of ``x``, ``u``, ``t``."""
        x, u, t = (np.asarray(v, dtype=float) for v in (x, u, t))
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], t.shape)
        return (np.broadcast_to(self._A, batch + self._A.shape).copy(),
                np.broadcast_to(self._B, batch + self._B.shape).copy())

    def casadi(self, name: str) -> Any:
        """``"rhs"`` ``(x, u, t) -> dx``, ``"rhs_jacobian"`` ``(x, u, t) -> (J_x, J_u)`` or
        ``"B_t"`` ``(t) -> B_t`` as CasADi Functions (SX)."""
        import casadi as ca  # CasADi loads only where a CasADi function is asked for

        n, m = self._B.shape
        A, B = ca.DM(self._A), ca.DM(self._B)
        x, u, t = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("t", 1)
        if name == "rhs":
            return ca.Function("rhs", [x, u, t], [ca.mtimes(A, x) + ca.mtimes(B, u)], ["x", "u", "t"], ["dx"])
        if name == "rhs_jacobian":
            return ca.Function("rhs_jacobian", [x, u, t], [ca.SX(A), ca.SX(B)], ["x", "u", "t"], ["J_x", "J_u"])
        if name == "B_t":
            return ca.Function("B_t", [t], [ca.SX(B)], ["t"], ["B_t"])
        raise ArgumentError(f"a system given by its matrices has no CasADi function {name!r} "
                            "(it has rhs, rhs_jacobian and B_t)")

    def state_space_batch(self, P: Any) -> tuple[np.ndarray, np.ndarray]:
        """``A``, ``B`` repeated over the leading axes of ``P`` (..., 0)."""
        return self.evaluate_batch("A", P), self.evaluate_batch("B", P)

    def evaluate_batch(self, name: str, P: Any, *args: Any) -> np.ndarray:
        """``A``, ``B`` or ``B_t`` (``args``: the times) over the leading axes of ``P`` (..., 0)."""
        P = np.asarray(P, dtype=float)
        if P.ndim < 1 or P.shape[-1] != 0:
            raise ArgumentError(f"a system given by its matrices has no parameters: packed vectors must have a "
                                f"last axis of 0, got shape {P.shape}")
        batch = P.shape[:-1]
        if name == "A":
            return np.broadcast_to(self._A, batch + self._A.shape).copy()
        if name == "B":
            return np.broadcast_to(self._B, batch + self._B.shape).copy()
        if name == "B_t" and len(args) == 1:
            t = np.asarray(args[0], dtype=float)
            return np.broadcast_to(self._B, np.broadcast_shapes(batch, t.shape) + self._B.shape).copy()
        raise ArgumentError(f"a system given by its matrices has no batched function {name!r} (it has A, B, B_t(t))")
