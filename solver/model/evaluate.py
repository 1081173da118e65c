"""The motor-bearing model at a parameter set, evaluated through the generated code."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mancal.generated import numpy_model as gen

from mancal.model.params import MotorBearingParameters

__all__ = ["PARAMETERS", "pack", "Magnetics", "magnetics", "state_space", "periodic_input_matrix"]

#: Packed parameter order of the generated functions.
PARAMETERS: tuple[str, ...] = gen.PARAMETERS


def pack(params: MotorBearingParameters) -> np.ndarray:
    """Packed parameter vector, shape ``(len(PARAMETERS),)``, in the generated order."""
    if not isinstance(params, MotorBearingParameters):
        raise TypeError(f"pack needs MotorBearingParameters, got {type(params).__name__}")
    return np.array([float(getattr(params, name)) for name in PARAMETERS])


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
    """Evaluate ``alpha``, ``beta``, ``k_p``, ``k_i`` and the rotor speed."""
    p = pack(params)
    return Magnetics(
        alpha=float(gen.alpha(p)), beta=float(gen.beta(p)), k_p=float(gen.k_p(p)),
        k_i=float(gen.k_i(p)), w_r=float(gen.w_r(p)),
    )


def state_space(params: MotorBearingParameters) -> tuple[np.ndarray, np.ndarray]:
    """Averaged model [5.6]: ``A`` of shape (8, 8) and ``B`` of shape (8, 4)."""
    p = pack(params)
    return gen.A(p), gen.B(p)


def periodic_input_matrix(params: MotorBearingParameters, t: np.ndarray | float) -> np.ndarray:
    """Time-periodic input matrix of [5.4] at times ``t``: shape ``t.shape + (8, 4)``."""
    return gen.B_t(pack(params), np.asarray(t, dtype=float))
