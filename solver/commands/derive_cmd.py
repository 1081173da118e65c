"""``mancal derive [--check]``: regenerate generated/ from the SymPy derivations."""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

NAME = "derive"
HELP = "regenerate generated/ from the SymPy derivations (needs the 'derive' extra: sympy)"
ORDER = 10


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", action="store_true",
                        help="exit 1 and name the stale files when generated/ is out of date; write nothing")


def run(args: argparse.Namespace) -> int:
    root = Path(__file__).resolve().parents[2]
    if not (root / "derive" / "__main__.py").is_file():
        raise ValueError(f"no derive/ package next to solver/ in {root}: regenerate from a source checkout")
    if importlib.util.find_spec("sympy") is None:
        raise ValueError("regeneration needs SymPy: pip install 'mancal[derive]'")
    # A subprocess: derive re-executes itself with a fixed hash seed for byte-identical output.
    cmd = [sys.executable, "-m", "derive", *(["--check"] if args.check else [])]
    return subprocess.call(cmd, cwd=root)
