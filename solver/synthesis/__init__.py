"""Controllers designed from a spec and verified on the realistic loop.

The layer above the simulations and the analyses: a spec (:mod:`mancal.loop.spec`) names the
controller, the loop, the criterion and the constraints; :mod:`mancal.synthesis.spec_design`
designs it and :mod:`mancal.synthesis.simulation_check` simulates the result on the averaged,
time-periodic and nonlinear loops where the constraints are not proven.
"""
