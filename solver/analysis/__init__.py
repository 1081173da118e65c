"""Analyses of a closed loop: stabilizing region, Floquet, ISO 14839-3 margins, region of attraction."""
