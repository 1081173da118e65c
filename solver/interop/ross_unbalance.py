"""Unbalance on a flexible rotor from ROSS: mancal's closed loop against ROSS's ``run_unbalance_response``.

An unbalance ``U`` (kg m) at phase ``phi`` on node ``k`` pulls with the forward-turning force
``U Omega^2 e^{j phi} [1, -j]`` on the node's ``x`` and ``y`` (as in
:mod:`mancal.analysis.unbalance`, and as ROSS's ``Rotor._unbalance_force`` builds it). mancal's
side is the full-order lateral loop of :func:`mancal.interop.ross_response.synchronous_response`
(each bearing's collocated SISO controller on its ``x`` and ``y`` readings, the gyroscopic
matrix at the spin ``Omega``), solved for the force's two components; ROSS's side is its own
``run_unbalance_response`` on the rotor whose AMBs carry, at each speed, their tabulated
coefficients at that speed as constant bearing coefficients
(:func:`~mancal.interop.ross_response.rotor_at_table_frequency`; ROSS's spline reading of the
tables misses its own table points, see :func:`~mancal.interop.ross_response.to_ross_bearing`).

Examples
--------
See ``tests/test_unbalance.py`` (the comparison needs ``pip install 'mancal[ross]'``).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.interop.ross_response import rotor_at_table_frequency, synchronous_response

__all__ = ["flexible_unbalance_response", "ross_unbalance_response"]


def _checked(frequency: Any, magnitude: float) -> np.ndarray:
    w = np.atleast_1d(np.asarray(frequency, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ArgumentError(f"frequency must hold positive spin speeds (rad/s), got {frequency!r}")
    if not (np.isfinite(magnitude) and magnitude >= 0):
        raise ArgumentError(f"unbalance magnitude must be a non-negative mass times length (kg m), got {magnitude!r}")
    return w


def flexible_unbalance_response(plant_matrices: dict, controllers: Sequence[Any], rotor, frequency, node: int,
                                magnitude: float, phase: float, response_node: int) -> np.ndarray:
    """mancal's synchronous response ``(x, y)`` (m, phasors) at ``response_node`` to an unbalance at ``node``.

    Parameters
    ----------
    plant_matrices : dict
        :attr:`~mancal.interop.ross_plant.FlexiblePlant.matrices` of the rotor's plant.
    controllers : sequence of control.StateSpace or TransferFunction
        One SISO ``K(s)`` per bearing (displacement to current), on both axes.
    rotor : ross.Rotor
        The free-free shaft and disks of the plant.
    frequency : array_like, shape (N,)
        Spin speeds (rad/s).
    node : int
        Node of the unbalance.
    magnitude : float
        ``U`` (kg m).
    phase : float
        ``phi`` (rad).
    response_node : int

    Returns
    -------
    ndarray, complex, shape (N, 2)
        ``x`` and ``y`` phasors, ``x(t) = Re(X e^{j Omega t})``.

    Examples
    --------
    See ``tests/test_unbalance.py``.
    """
    w = _checked(frequency, magnitude)
    H = {(i, j): synchronous_response(plant_matrices, controllers, rotor, w, node, response_node, force_axis=j,
                                      response_axis=i)
         for i in (0, 1) for j in (0, 1)}
    force = magnitude * w**2 * np.exp(1j * phase)
    return np.stack([force * (H[i, 0] - 1j * H[i, 1]) for i in (0, 1)], axis=1)


def ross_unbalance_response(rotor, ambs: Sequence[Any], frequency, node: int, magnitude: float, phase: float,
                            response_node: int) -> np.ndarray:
    """ROSS's ``run_unbalance_response`` ``(x, y)`` (m) at ``response_node``, the AMBs' coefficients exact.

    Parameters
    ----------
    rotor : ross.Rotor
        Free-free shaft and disks.
    ambs : sequence of ross.MagneticBearingElement
        From :func:`~mancal.interop.ross_response.to_ross_bearing`; every ``frequency`` must be one
        of their table frequencies.
    frequency : array_like, shape (N,)
        rad/s.
    node, magnitude, phase, response_node
        As in :func:`flexible_unbalance_response`.

    Returns
    -------
    ndarray, complex, shape (N, 2)

    Examples
    --------
    See ``tests/test_unbalance.py``.
    """
    w = _checked(frequency, magnitude)
    out = np.empty((w.size, 2), dtype=complex)
    for k, om in enumerate(w):
        full = rotor_at_table_frequency(rotor, ambs, float(om))
        res = full.run_unbalance_response(node, magnitude, phase, frequency=np.array([om]))
        nd = int(full.number_dof)
        resp = np.asarray(res.forced_resp)
        out[k] = resp[nd * response_node, 0], resp[nd * response_node + 1, 0]
    return out
