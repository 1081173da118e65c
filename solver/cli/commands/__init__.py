"""Subcommands of ``mancal``; one module each (see :mod:`mancal.cli.main`)."""
