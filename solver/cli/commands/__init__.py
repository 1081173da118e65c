"""Subcommands of ``mancal``; one module each (see :mod:`solver.cli`)."""
