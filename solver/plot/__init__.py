"""Figures (matplotlib); computation lives elsewhere."""
