"""mancal's numerics: models, designs, analysis and simulation. Does not import SymPy."""
