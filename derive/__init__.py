"""First-principles SymPy derivations of the motor-bearing model and the code generators."""
