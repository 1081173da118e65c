"""Systems ready for design: the linear model with its weights, from any parameter source."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mancal.model.params import MatrixSystemParameters, MotorBearingParameters, load_parameters
from mancal.errors import ArgumentError

__all__ = ["System", "load_system", "system_from_parameters"]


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
    parameters : MotorBearingParameters or MatrixSystemParameters
        Where the matrices came from. For a motor-bearing, the physical parameters, which
        the time-periodic and nonlinear models need.
    """

    name: str
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    parameters: MotorBearingParameters | MatrixSystemParameters = field(repr=False)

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
        """True when the system was derived from motor-bearing parameters."""
        return isinstance(self.parameters, MotorBearingParameters)

    def with_parameters(self, **changes) -> "System":
        """The same system re-derived with some physical parameters changed (e.g. ``w``)."""
        if not self.is_physical:
            raise ArgumentError(f"system {self.name!r} is given by its matrices; it has no physical parameters")
        return system_from_parameters(self.parameters.replace(**changes))


def system_from_parameters(params: MotorBearingParameters | MatrixSystemParameters) -> System:
    """Build the design model of a parameter set (through the generated code if physical)."""
    if isinstance(params, MotorBearingParameters):
        from mancal.model.evaluate import state_space

        A, B = state_space(params)
    else:
        A, B = params.A, params.B
    return System(name=params.name, A=A, B=B, Q=params.Q, R=params.R, parameters=params)


def load_system(system: "str | Path | System | MotorBearingParameters | MatrixSystemParameters") -> System:
    """Load a system by shipped name (``"prototype"``, ``"academic"``), TOML path, or parameters."""
    if isinstance(system, System):
        return system
    if isinstance(system, (MotorBearingParameters, MatrixSystemParameters)):
        return system_from_parameters(system)
    return system_from_parameters(load_parameters(system))
