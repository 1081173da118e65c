"""Structured LQ optimisation: the cost and its derivatives, Newton and CasADi/IPOPT, certificates."""
