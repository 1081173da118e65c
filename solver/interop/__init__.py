"""Interoperation with other rotordynamics and control tools.

Modules
-------
:mod:`mancal.interop.ross`
    Flexible rotors from ROSS (``pip install 'mancal[ross]'``): the plant of a finite-element
    rotor with mancal's bearing coefficients, modal truncation, export of a controller to
    ROSS's ``MagneticBearingElement``, and ROSS's own frequency response for comparison.
:mod:`mancal.interop.ross_fixed_order`
    An observer controller per bearing plane that damps a flexible rotor's non-collocated
    bending modes, with its damping, sensitivity, spillover and LQG-price checks.
:mod:`mancal.interop.ross_scenarios`
    Frequency-shifted modal plants (the modal frequency uncertainty), a controller's frequency
    and gain margins against it, and the scenario models of a robust design.

python-control interop lives with the controllers (:meth:`mancal.loop.controller.Controller.to_statespace`).
"""
