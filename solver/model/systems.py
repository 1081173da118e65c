"""Systems ready for design: the linear model with its weights, from any parameter source."""
from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np

from mancal.errors import ArgumentError
from mancal.model.evaluate import ThesisPlant, state_space
from mancal.model.loaded_plant import LoadedPlant
from mancal.model.operating_point import is_loaded
from mancal.model.package_loader import is_model_package, load_model_package
from mancal.model.package_plant import PackageParameters, PackagePlant, parse_package_file
from mancal.model.params import (MatrixSystemParameters, MotorBearingParameters, load_parameters, parse_parameters,
                                 shipped_path, shipped_systems)
from mancal.model.plant import MatrixPlant, Plant
from mancal.model.tomlfile import read_toml, resolve_file

__all__ = ["System", "load_system", "system_from_parameters", "plant_of"]


@dataclass(frozen=True)
class System:
    """A linear(ised) plant ``x' = A x + B u`` with LQ weights.

    Attributes
    ----------
    name : str
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    Q : ndarray, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : ndarray, shape (m, m)
        Input weight, symmetric positive definite.
    parameters : MotorBearingParameters, PackageParameters or MatrixSystemParameters
        Where the matrices came from. For a motor-bearing, the physical parameters, which
        the time-periodic and nonlinear models need; for a generated model package
        (:mod:`mancal.model.package`), the package and its packed parameter vector.
    plant : Plant
        The model behind the matrices, built once (:mod:`mancal.model.plant`):
        :class:`~mancal.model.evaluate.ThesisPlant`, :class:`~mancal.model.package.PackagePlant`
        or :class:`~mancal.model.plant.MatrixPlant`; every layer reads ``B_t``, ``rhs``, the
        gap and the CasADi functions from it. Not compared: two systems are equal as before.
    built_plant : Plant, optional
        The plant of ``parameters`` when the caller has built it already (the loaded operating
        point of a package is then solved once, not again here); by default built from
        ``parameters``.

    Examples
    --------
    >>> import mancal
    >>> s = mancal.load_system("academic")
    >>> s.n, s.m, s.is_physical, type(s.plant).__name__
    (4, 2, False, 'MatrixPlant')
    """

    name: str
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    parameters: "MotorBearingParameters | MatrixSystemParameters | PackageParameters" = field(repr=False)
    #: The model behind ``A``, ``B`` (:class:`mancal.model.plant.Plant`), built once from ``parameters``.
    plant: Plant = field(init=False, repr=False, compare=False)
    built_plant: InitVar["Plant | None"] = None

    def __post_init__(self, built_plant: "Plant | None"):
        plant = plant_of(self.parameters, self.A, self.B) if built_plant is None else built_plant
        object.__setattr__(self, "plant", plant)

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def is_physical(self) -> bool:
        """True when the system comes from a physical model: motor-bearing parameters (the shipped
        generated model) or a generated model package. Its :attr:`plant` then has time-periodic
        and nonlinear models, a gap and a bias, and SI units; a matrix system's plant is a
        :class:`~mancal.model.plant.MatrixPlant` (``B_t = B``, no gap, bias or ripple)."""
        return isinstance(self.parameters, MotorBearingParameters) or self.is_package

    @property
    def is_package(self) -> bool:
        """True when the system comes from a generated model package (``--system DIR``)."""
        return isinstance(self.parameters, PackageParameters)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the states, in order (the plant's).

        A motor-bearing: the sensor displacements ``x_c, x_d, y_c, y_d`` (``c`` the lower
        sensor at height ``geometry.c``, ``d`` the upper one at ``geometry.d``; ``x``, ``y`` the
        horizontal axes), then their velocities ``x_c', ...``. A matrix system: the names of
        its file's ``[signals]`` table, else ``q1..qp, q1'..qp'`` (second-order) or
        ``x1..xn`` (state-space).

        Examples
        --------
        >>> import mancal
        >>> mancal.load_system("prototype").state_names[:4]
        ('x_c', 'x_d', 'y_c', 'y_d')
        >>> mancal.load_system("academic").state_names
        ('q1', 'q2', "q1'", "q2'")
        """
        return self.plant.state_names

    @property
    def state_units(self) -> tuple[str, ...]:
        """Units of the states (``"m"``, ``"m/s"`` for a motor-bearing; ``""`` for a matrix system).

        Examples
        --------
        >>> import mancal
        >>> mancal.load_system("prototype").state_units[3:5]
        ('m', 'm/s')
        """
        return self.plant.state_units

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs: a motor-bearing's control currents
        ``a.u_x, b.u_x, a.u_y, b.u_y`` (the thesis's ``u_ax, ...``)
        (bearing ``a`` the lower, ``b`` the upper; ``x``, ``y`` the force axes), else ``u1..um``.

        Examples
        --------
        >>> import mancal
        >>> mancal.load_system("academic").input_names
        ('u1', 'u2')
        """
        return self.plant.input_names

    @property
    def input_units(self) -> tuple[str, ...]:
        """Units of the inputs (``"A"`` for a motor-bearing; ``""`` for a matrix system).

        Examples
        --------
        >>> import mancal
        >>> mancal.load_system("prototype").input_units
        ('A', 'A', 'A', 'A')
        """
        return self.plant.input_units

    def with_parameters(self, **changes) -> "System":
        """The same system re-derived with some physical parameters changed (e.g. ``w``).

        For a model package the names are the package's parameter names (SI values); names
        with dots go through a dict: ``s.with_parameters(**{"a.gap": 6e-4})``.

        Examples
        --------
        >>> import mancal, math
        >>> s = mancal.load_system("prototype").with_parameters(w=2 * math.pi * 60)
        >>> round(s.parameters.w, 3)
        376.991
        """
        if not self.is_physical:
            raise ArgumentError(f"system {self.name!r} is given by its matrices; it has no physical parameters")
        return system_from_parameters(self.parameters.replace(**changes))


def plant_of(parameters: "MotorBearingParameters | MatrixSystemParameters | PackageParameters | None",
             A: np.ndarray, B: np.ndarray) -> Plant:
    """The :class:`~mancal.model.plant.Plant` of a parameter set (the one place that picks the runtime).

    Parameters
    ----------
    parameters : MotorBearingParameters, PackageParameters, MatrixSystemParameters or None
        Motor-bearing parameters give a :class:`~mancal.model.evaluate.ThesisPlant`, a model
        package's a :class:`~mancal.model.package.PackagePlant`, or, where its machine states
        gravity or bearing loads, a :class:`~mancal.model.loaded_plant.LoadedPlant` at the
        loaded operating point; anything else (matrices from
        a file, ROSS, or none) a :class:`~mancal.model.plant.MatrixPlant` of ``A``, ``B``.
    A : ndarray, shape (n, n)
        The design model's state matrix.
    B : ndarray, shape (n, m)
        Its input matrix.

    Returns
    -------
    Plant
        The plant, which evaluates the model at any operating point.

    Examples
    --------
    >>> import numpy as np
    >>> type(plant_of(None, np.zeros((2, 2)), np.ones((2, 1)))).__name__
    'MatrixPlant'
    """
    if isinstance(parameters, MotorBearingParameters):
        return ThesisPlant(parameters)
    if isinstance(parameters, PackageParameters):
        # A package with static loads is linearised where they are balanced, not at the centre.
        return LoadedPlant(parameters) if is_loaded(parameters.package) else PackagePlant(parameters)
    return MatrixPlant(A, B, parameters)


def system_from_parameters(params: "MotorBearingParameters | MatrixSystemParameters | PackageParameters") -> System:
    """Build the design model of a parameter set (through the generated code if physical).

    A model package's ``A`` and ``B`` are its ``numpy_model.A(p)``, ``B(p)``.

    Parameters
    ----------
    params : MotorBearingParameters, MatrixSystemParameters or PackageParameters
        The parameter set, e.g. from :func:`mancal.load_parameters`.

    Returns
    -------
    System
        ``A`` (n, n), ``B`` (n, m), the weights ``Q``, ``R`` and the plant behind them.

    Raises
    ------
    ArgumentError
        A model package whose ``A(p)``, ``B(p)`` do not have the shapes its manifest states.

    Examples
    --------
    >>> import mancal
    >>> system_from_parameters(mancal.load_parameters("prototype")).A.shape
    (8, 8)
    """
    plant = None
    if isinstance(params, MotorBearingParameters):
        A, B = state_space(params)
    elif isinstance(params, PackageParameters):
        # The plant that gives A and B is the system's: its operating point is solved once.
        plant = plant_of(params, np.zeros((0, 0)), np.zeros((0, 0)))
        A, B = np.array(plant.A), np.array(plant.B)
        n, m = params.package.n, params.package.m
        if A.shape != (n, n) or B.shape != (n, m):
            raise ArgumentError(f"model package {params.package.name!r}: A(p) has shape {A.shape} and B(p) "
                                f"{B.shape}; its manifest has {n} states and {m} inputs")
    else:
        A, B = params.A, params.B
    return System(name=params.name, A=A, B=B, Q=params.Q, R=params.R, parameters=params, built_plant=plant)


def load_system(system: "str | Path | System | MotorBearingParameters | MatrixSystemParameters | PackageParameters"
                ) -> System:
    """Load a system by shipped name, TOML path, model package folder, or parameters.

    Parameters
    ----------
    system : str, Path, System, MotorBearingParameters, MatrixSystemParameters or PackageParameters
        A shipped name (:func:`mancal.shipped_systems`: ``"prototype"``, ``"academic"``,
        ``"amb-axis"``), the path of a TOML parameter file (a ``kind = "model-package"`` file
        names a package and overrides parameters by name, see :mod:`mancal.model.package`), the
        folder of a generated model package (``mancal derive --topology FILE --out DIR``), or
        parameters already loaded (a :class:`System` is returned as it is).

    Returns
    -------
    System
        The system: its ``A``, ``B``, weights, names and units, and its plant (the model behind them).

    Raises
    ------
    ParameterError
        Unknown name, unreadable or invalid file, a folder that is not a valid model package
        (the message names the file and the key).

    Examples
    --------
    >>> import mancal
    >>> proto = mancal.load_system("prototype")
    >>> proto.A.shape, proto.B.shape, proto.input_names
    ((8, 8), (8, 4), ('a.u_x', 'b.u_x', 'a.u_y', 'b.u_y'))
    """
    if isinstance(system, System):
        return system
    if isinstance(system, (MotorBearingParameters, MatrixSystemParameters, PackageParameters)):
        return system_from_parameters(system)
    if isinstance(system, (str, Path)) and is_model_package(system):
        pkg = load_model_package(system)
        return system_from_parameters(PackageParameters(package=pkg, values=pkg.pack(), name=pkg.name,
                                                        description=pkg.description, source=str(system)))
    if isinstance(system, (str, Path)):
        # load_parameters' three steps, with the kind a package file adds.
        path, shown = resolve_file(system, "parameter file", shipped_path,
                                   f" (shipped systems: {', '.join(shipped_systems())})")
        data = read_toml(path, shown, "parameter file")
        if data.get("kind") == "model-package":
            return system_from_parameters(parse_package_file(data, path))
        return system_from_parameters(parse_parameters(data, source=str(path)))
    return system_from_parameters(load_parameters(system))
