"""Figures (matplotlib, without pyplot); the computation they draw lives elsewhere.

Modules: :mod:`~mancal.plot.figures` (creating and saving figures), :mod:`~mancal.plot.region`
(stabilizing region), :mod:`~mancal.plot.floquet` (multipliers against the electrical
frequency), :mod:`~mancal.plot.margins` (ISO 14839-3 sensitivities),
:mod:`~mancal.plot.attraction` (region of attraction), :mod:`~mancal.plot.simulation`
(responses on several models), :mod:`~mancal.plot.states` (the report's time responses) and
:mod:`~mancal.plot.landscape` (a cost over the (p, d) plane). No computation module imports
matplotlib.
"""
