"""The realistic loop: sensors, amplifiers, a digital fixed-order controller.

Modules
-------
:mod:`mancal.loop.elements`
    Frozen, validated specs of the sensor, amplifier and digital controller (SPEC section
    9.2 defaults: ``T_s = 100 us``, one-sample delay, amplifier 1.5 kHz, sensor 10 kHz).
:mod:`mancal.loop.plant`
    The realistic plant of any :class:`mancal.System` (amplifiers on the inputs, low-pass
    position sensors as the only outputs).
:mod:`mancal.loop.augment`
    Fixed-order controllers as static output feedback on the augmented plant, with affine
    parametrizations (decentralized P, filtered PD, PID, PD2p).
:mod:`mancal.loop.cost`
    The continuous loop's LQ cost, its exact gradient (Levine-Athans) and Hessian.
:mod:`mancal.loop.sampled`
    ZOH discretization, delay states, Van Loan weights, the sampled loop's cost, gradient
    and Hessian.
:mod:`mancal.loop.sensitivity`
    ISO 14839-3 sensitivity at the sensor point (per channel with the others closed, MIMO).
:mod:`mancal.loop.design`
    Unconstrained stabilizing Newton descent on the continuous or sampled cost.
:mod:`mancal.loop.ellipsoid`
    Invariant-ellipsoid bounds on linear outputs (currents, displacements) with gradients.
:mod:`mancal.loop.blocks`
    Controllers assembled from blocks (gain, integrator, filtered derivative, lead-lag,
    low-passes, notch, state space) in series and parallel stages: a nonaffine map
    ``K(theta)`` (log map on positive parameters) with its exact Jacobian and curvature for
    the LQ engine, and its exact zero-order hold; :mod:`mancal.loop.block_realize` holds the
    realizations, :mod:`mancal.loop.block_spec` the ``[[controller.blocks]]`` tables.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop import realistic_plant, pd2p, augment_plant, closed_loop
>>> plant = realistic_plant(mancal.load_system("prototype"))
>>> par = pd2p(plant.m, plant.q, tau=1e-4)
>>> Acl = closed_loop(augment_plant(plant, par.nk), par.K([-11155.7, -21.733]))
>>> bool(np.linalg.eigvals(Acl).real.max() < 0)
True
"""
# ``augment(A, B, C, ...)`` stays in its module: re-exported here it would shadow the module
# ``mancal.loop.augment`` itself.
from mancal.loop.augment import (AugmentedPlant, ControllerParametrization, augment_plant, closed_loop,
                                 decentralized_p, filtered_pd, pd2p, pid)
from mancal.loop.cost import LoopCost, loop_cost, parametrized_cost, parametrized_hessian
from mancal.loop.design import LoopDesign, design_continuous, design_sampled
from mancal.loop.ellipsoid import OutputBound, output_bound, trace_gradient
from mancal.loop.elements import AmplifierSpec, DigitalSpec, LoopSpec, SensorSpec
from mancal.loop.sensitivity import SensorSensitivity, sensor_sensitivity, sensor_sensitivity_peaks
from mancal.loop.plant import RealisticPlant, position_selector, realistic_plant
from mancal.loop.sampled import (DiscreteAugmented, DiscreteLoopCost, SampledPlant, discrete_augment,
                                 discrete_cost, discrete_hessian, discretize_parametrization, is_schur, sampled_plant,
                                 spectral_radius, van_loan, zoh)

__all__ = [
    "SensorSensitivity", "sensor_sensitivity", "sensor_sensitivity_peaks", "OutputBound", "output_bound",
    "trace_gradient", "LoopDesign", "design_continuous", "design_sampled",
    "AmplifierSpec", "AugmentedPlant", "ControllerParametrization", "DigitalSpec", "DiscreteAugmented",
    "DiscreteLoopCost", "LoopCost", "LoopSpec", "RealisticPlant", "SampledPlant", "SensorSpec",
    "augment_plant", "closed_loop", "decentralized_p", "discrete_augment", "discrete_cost",
    "discrete_hessian", "discretize_parametrization", "filtered_pd", "is_schur", "loop_cost",
    "parametrized_cost", "parametrized_hessian", "pd2p", "pid", "position_selector", "realistic_plant",
    "sampled_plant", "spectral_radius", "van_loan", "zoh",
]
