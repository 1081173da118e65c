"""Interoperation with other rotordynamics and control tools.

Modules
-------
:mod:`mancal.interop.ross`
    Flexible rotors from ROSS (``pip install 'mancal[ross]'``): the plant of a finite-element
    rotor with mancal's bearing coefficients, modal truncation, export of a controller to
    ROSS's ``MagneticBearingElement``, and ROSS's own frequency response for comparison.

python-control interop lives with the controllers (:meth:`mancal.loop.controller.Controller.to_statespace`).
"""
