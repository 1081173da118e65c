"""A model package linearised at its loaded operating point, as a :class:`~mancal.model.plant.Plant`.

A package whose machine states gravity or bearing loads (:mod:`mancal.model.operating_point`)
has no equilibrium at the centre with zero inputs. :class:`LoadedPlant` works in deviation
coordinates about the operating point ``(x_op, u_op)`` that :func:`loaded_operating_point`
finds: the state and input it takes and returns are ``dx = x - x_op`` and ``du = u - u_op``,

- ``rhs(dx, du, t) = f(x_op + dx, u_op + du, t)``: the generated nonlinear ``rhs``, whose loads
  are forces from the package's parameters, so the full nonlinear force acts;
- ``A``, ``B``: the Jacobians of ``f`` at the operating point (averaged over the period of a
  time-periodic package), ``B_t(t)`` the input Jacobian at ``t``;
- ``casadi("rhs")``, ``casadi("rhs_jacobian")``, ``casadi("B_t")`` likewise;
- ``gap`` is the stator's, measured from the centre: :attr:`operating_state` is the offset to add
  to ``dx`` before a contact check, and the current limit applies to ``u_op + du``
  (:attr:`operating_input`), the operating input being a shift of the bias that the control
  must stay within (:func:`mancal.simulation.closed_loop.physical_limits` carries both).

Every design, simulation, region of attraction and sweep of such a system runs about the
operating point without knowing it: :func:`mancal.model.systems.plant_of` picks this plant for
a loaded package.

For the shipped ``eight_pole_horizontal`` machine (derived with ``mancal derive --topology
eight_pole_horizontal --out DIR``), ``mancal.load_system(DIR).plant.operating_input`` is
``[0, 0, 0.0917, 0.0917]`` A: ``a.u_x, b.u_x, a.u_y, b.u_y``, each bearing carrying half the
8 kg rotor's weight.

Examples
--------
A package without loads is balanced at the centre with zero inputs:

>>> import tempfile, mancal
>>> from mancal.model.package import write_test_package
>>> plant = LoadedPlant(mancal.load_system(write_test_package(tempfile.mkdtemp())).parameters)
>>> float(abs(plant.operating_input).max()), plant.casadi("rhs").name_in()
(0.0, ['x', 'u', 't'])
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from mancal.model.operating_point import OperatingPoint, bearing_states, loaded_operating_point, loaded_state_space
from mancal.model.coils import PlantCoils
from mancal.model.package_plant import PackageParameters, PackagePlant

__all__ = ["LoadedPlant"]

_SHIFTED = ("rhs", "rhs_jacobian", "B_t")


class LoadedPlant:
    """A model package at a parameter set, linearised at its loaded operating point.

    Implements the :class:`~mancal.model.plant.Plant` protocol in deviation coordinates (see the
    module docstring); the underlying :class:`~mancal.model.package_plant.PackagePlant`, in
    absolute coordinates, is :attr:`base`.

    Parameters
    ----------
    params : PackageParameters

    Raises
    ------
    ParameterError
        The loads exceed a bearing's capacity (the message names the bearing and direction).

    Examples
    --------
    >>> import tempfile, mancal, numpy as np
    >>> from mancal.model.package import write_test_package
    >>> plant = LoadedPlant(mancal.load_system(write_test_package(tempfile.mkdtemp())).parameters)
    >>> bool(np.allclose(plant.operating_input, 0.0)), plant.A.shape
    (True, (8, 8))
    """

    def __init__(self, params: PackageParameters):
        self.parameters = params
        self.package = params.package
        self.base = PackagePlant(params)
        self.point: OperatingPoint = loaded_operating_point(self.base)
        self._cache: dict = {}

    def __getstate__(self):
        # CasADi functions are rebuilt where needed.
        return {"parameters": self.parameters, "package": self.package, "base": self.base, "point": self.point,
                "_cache": {}}

    # -- what the base answers unchanged ------------------------------------------------------
    time_periodic = property(lambda self: self.base.time_periodic)
    omega = property(lambda self: self.base.omega, doc="Electrical frequency (rad/s) or ``None``.")
    period = property(lambda self: self.base.period, doc="Period of ``B_t`` (s) or ``None``.")
    omega_parameter = property(lambda self: self.base.omega_parameter)
    parameter_names = property(lambda self: self.base.parameter_names)
    packed = property(lambda self: self.base.packed, doc="The packed parameter vector (k,).")
    state_names = property(lambda self: self.base.state_names)
    state_units = property(lambda self: self.base.state_units)
    input_names = property(lambda self: self.base.input_names)
    input_units = property(lambda self: self.base.input_units)
    sensor_to_bearing = property(lambda self: self.base.sensor_to_bearing)
    gap = property(lambda self: self.base.gap, doc="The smallest nominal air gap (m), from the centre.")

    @property
    def coils(self) -> PlantCoils | None:
        """The base's coil equation (absolute currents), its channel figures taken at the
        operating input ``u_op`` by default; ``None`` where the base has no coil data."""
        c = self.base.coils
        return None if c is None else replace(c, operating_input=self.point.u.copy())

    @property
    def bias_current(self) -> float:
        """The current limit (A) on ``u_op + du`` (not on ``du``): the base's bias bound."""
        return self.base.bias_current

    @property
    def operating_state(self) -> np.ndarray:
        """``x_op`` (n,): the state the deviation ``dx`` is measured from (positions m, velocities 0)."""
        return self.point.x

    @property
    def operating_input(self) -> np.ndarray:
        """``u_op`` (m,) (A): the inputs that balance the loads; the current limit applies to ``u_op + du``."""
        return self.point.u

    # -- the linearisation -------------------------------------------------------------------
    def _jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        if "AB" not in self._cache:
            t = self._times()
            J_x, J_u = self.base.rhs_jacobian(np.broadcast_to(self.point.x, t.shape + self.point.x.shape),
                                              np.broadcast_to(self.point.u, t.shape + self.point.u.shape), t)
            A, B = np.array(J_x.mean(axis=0)), np.array(J_u.mean(axis=0))
            for M in (A, B):
                M.setflags(write=False)
            self._cache["AB"] = (A, B)
        return self._cache["AB"]

    def _times(self) -> np.ndarray:
        # The period mean of a time-periodic model: its forces are quadratic in sin/cos, so
        # 8 equally spaced samples give the mean exactly.
        if not self.time_periodic or not self.period:
            return np.zeros(1)
        return self.period * np.arange(8) / 8

    @property
    def A(self) -> np.ndarray:
        """``d rhs / dx`` (n, n) at the operating point (period mean)."""
        return self._jacobians()[0]

    @property
    def B(self) -> np.ndarray:
        """``d rhs / du`` (n, m) at the operating point (period mean)."""
        return self._jacobians()[1]

    def B_t(self, t: Any) -> np.ndarray:
        """Input Jacobian at the operating point at times ``t``: shape ``t.shape + (n, m)``."""
        t = np.asarray(t, dtype=float)
        x = np.broadcast_to(self.point.x, t.shape + self.point.x.shape)
        u = np.broadcast_to(self.point.u, t.shape + self.point.u.shape)
        return self.base.rhs_jacobian(x, u, t)[1]

    def rhs(self, x: Any, u: Any, t: Any) -> np.ndarray:
        """``f(x_op + dx, u_op + du, t)`` at deviations ``dx`` (..., n), ``du`` (..., m)."""
        return self.base.rhs(np.asarray(x, dtype=float) + self.point.x, np.asarray(u, dtype=float) + self.point.u, t)

    def rhs_jacobian(self, x: Any, u: Any, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """The Jacobians of :meth:`rhs` at deviations ``dx``, ``du``: shapes (..., n, n), (..., n, m)."""
        return self.base.rhs_jacobian(np.asarray(x, dtype=float) + self.point.x,
                                      np.asarray(u, dtype=float) + self.point.u, t)

    def casadi(self, name: str) -> Any:
        """``"rhs"`` ``(dx, du, t) -> dx'``, ``"rhs_jacobian"``, ``"B_t"`` ``(t)`` about the operating
        point; any other generated function as the base's (absolute coordinates, ``p`` bound)."""
        if name not in _SHIFTED:
            return self.base.casadi(name)
        key = ("casadi", name)
        if key not in self._cache:
            import casadi as ca  # CasADi loads only where a CasADi function is asked for

            fn = self.base.casadi("rhs_jacobian" if name == "B_t" else name)
            n, m = self.package.n, self.package.m
            x, u, t = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("t", 1)
            x0, u0 = ca.DM(self.point.x.reshape(-1, 1)), ca.DM(self.point.u.reshape(-1, 1))
            if name == "B_t":
                out = self.base.casadi("rhs_jacobian")(x0, u0, t)[1]
                self._cache[key] = ca.Function("B_t", [t], [out], ["t"], ["B_t"])
            else:
                res = fn(x + x0, u + u0, t)
                outs = list(res) if isinstance(res, (tuple, list)) else [res]
                self._cache[key] = ca.Function(name, [x, u, t], outs, ["x", "u", "t"], fn.name_out())
        return self._cache[key]

    # -- batches (sweeps) --------------------------------------------------------------------
    def state_space_batch(self, P: Any) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (..., n, n), ``B`` (..., n, m) at the operating point of each packed vector of ``P`` (..., k)
        (:func:`~mancal.model.operating_point.loaded_state_space`; NaN where no inputs balance the loads
        within the bearings' capacity)."""
        lin = loaded_state_space(self.package, P, u0=self.point.u)
        return lin.A, lin.B

    def evaluate_batch(self, name: str, P: Any, *args: Any) -> np.ndarray:
        """``"A"``, ``"B"`` at the operating points (:meth:`state_space_batch`); any other generated
        function as the base's (absolute coordinates)."""
        if name in ("A", "B"):
            return self.state_space_batch(P)[0 if name == "A" else 1]
        return self.base.evaluate_batch(name, P, *args)

    def bearings(self) -> list:
        """Every bearing at the operating point (:func:`~mancal.model.operating_point.bearing_states`)."""
        return bearing_states(self.base, self.point)
