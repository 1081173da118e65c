"""Flexible rotors from ROSS: the plant, its modal truncation, and the way back to ROSS.

ROSS (``ross-rotordynamics``, installed by ``pip install 'mancal[ross]'``) assembles a
finite-element rotor, ``M q'' + (C + Omega G) q' + K q = f``, six degrees of freedom per node
(``x, y, z, alpha, beta, theta``). The lateral ones ``(x, y, alpha, beta)`` decouple from the
axial and torsional ones in linear beam theory (checked here, not assumed), so the plant uses
only them.

The plant
---------
A mancal bearing at node ``b`` acts with the force ``f_b = K_s q_b + K_i i`` (``K_s`` the
linearised stiffness, positive = destabilizing, ``K_i`` the current gain: the figures of a
bearing topology, ``stiffness`` and ``current_gain`` of ``mancal model --json``). With
``B_f`` placing each bearing's ``(f_x, f_y)`` at its node's ``(x, y)``:

    M q'' + (C + Omega G) q' + (K - B_f K_s B_f') q = B_f K_i i,       y = C_s q

(``C_s`` reads ``(x, y)`` at the sensor nodes). The negative stiffness makes the rigid-body
modes unstable. **Modal truncation:** with ``K_t = K - B_f K_s B_f'`` the mass-normalized modes
``K_t phi = lambda M phi`` (``lambda < 0`` for the unstable rigid-body modes) are kept up to
``max_frequency`` (``sqrt(|lambda|)/2pi``); in modal coordinates ``q = Phi eta`` the state is
``x = [eta; eta']`` with ``A = [[0, I], [-Lambda, -Phi'(C + Omega G) Phi]]``,
``B = [0; Phi' B_f K_i]`` and the sensor readings ``C_s Phi eta``. What is dropped is stated
(:attr:`FlexiblePlant.truncation`): the modes above the cut, whose effect on the loop
(spillover) is checked by closing the designed loop on the full-order model
(:meth:`FlexiblePlant.full_order`).

The way back to ROSS
--------------------
ROSS's ``MagneticBearingElement`` models a bearing with a *collocated* sensor and one SISO
controller ``C(s)`` for both axes: its force is ``-(k_eq(w) q + c_eq(w) q')`` with
``k_eq = k_s + k_i k_amp k_sense Re C(jw)`` and ``c_eq = k_i k_amp k_sense Im C(jw) / w``, the
electromagnet's ``k_s < 0``, ``k_i`` computed by ROSS's own formula from the gap, bias, area,
turns and pole angle. :func:`to_ross_bearing` passes electromagnet parameters that make ROSS's
``k_s`` and ``k_i`` *equal* to mancal's derived ones (ROSS's formula puts a ``cos(alpha)`` on
``k_s`` that the derivation does not find; see the claims audit of the 8-pole bearing), so the
comparison tests the dynamics, not the formula, and the controller ``C(s) = -K(s)`` (mancal's
``u = K(s) y``, ROSS's restoring convention). A non-collocated controller has no exact
``MagneticBearingElement`` form; it is compared on mancal's side only.

ROSS's frequency response (``Rotor.run_freq_response``) is the *synchronous* one: the rotor
spins at the excitation frequency and the bearing coefficients are evaluated there, as for an
unbalance. :func:`synchronous_response` computes the same quantity from mancal's closed loop in
state space (a different formulation: the plant and controller realizations, not ROSS's
dynamic-stiffness matrix), so the two agree only if both are right.

Examples
--------
>>> import numpy as np
>>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
>>> ex = example_rotor()
>>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
>>> plant = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=600.0)
>>> plant.system.n, plant.system.m, plant.positions.shape
(24, 4, (4, 24))
"""
from __future__ import annotations

from mancal.interop.ross_design import FlexibleDesign, design_filtered_pd
from mancal.interop.ross_fixed_order import DampingDesign, design_damping_controller
from mancal.interop.ross_plant import (MU0_ROSS, STRUCTURAL_DAMPING, BearingCoefficients, ExampleRotor, FlexiblePlant,
                                       bearing_coefficients, example_rotor, lateral_dofs, rotor_plant)
from mancal.interop.ross_response import (channel_controller, comparison_figure, ross_synchronous_response,
                                          synchronous_response, to_ross_bearing)

__all__ = ["BearingCoefficients", "bearing_coefficients", "FlexiblePlant", "FlexibleDesign", "design_filtered_pd",
           "DampingDesign", "design_damping_controller",
           "ExampleRotor", "example_rotor", "lateral_dofs", "rotor_plant", "to_ross_bearing", "synchronous_response",
           "channel_controller", "comparison_figure", "ross_synchronous_response", "MU0_ROSS", "STRUCTURAL_DAMPING"]
