"""Structured LQ engine: the cost and its derivatives, Newton, stabilization, CasADi/IPOPT, certificates.

The designs built on it (:func:`mancal.laws.structured.design_structured`) live in the laws layer;
nothing here imports :mod:`mancal.laws`.
"""
