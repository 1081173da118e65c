"""The ``mancal`` command line."""
from mancal.cli.main import build_parser, main

__all__ = ["main", "build_parser"]
