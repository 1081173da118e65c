"""Subcommands of ``mancal``; two modules each: ``NAME_args`` (the parser) and ``NAME`` (the run)
(see :mod:`mancal.cli.main`)."""
