"""``mancal derive [--check] [--out DIR] [--topology FILE]``: regenerate the generated model from the
derivations, or derive a machine file into a model package of one's own."""
from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

from mancal.derive.__main__ import source_checkout
from mancal.errors import ArgumentError
from mancal.guards import prepare_output_dir
from mancal.model.machine import load_machine

def run(args: argparse.Namespace) -> int:
    if args.topology is not None and args.out is None:
        raise ArgumentError("--topology needs --out DIR, the folder that receives the model package "
                            "(plain `mancal derive` regenerates the shipped model in generated/)")
    if args.out is None:
        if source_checkout() is None:
            raise ArgumentError("this mancal is installed, not a source checkout: its generated modules "
                                "are part of the installation; pass --out DIR to write a model package "
                                "into a folder of your own")
    if importlib.util.find_spec("sympy") is None:
        raise ArgumentError("regeneration needs SymPy: pip install 'mancal[derive]'")
    child_env = dict(os.environ, PYTHONHASHSEED="0")
    topology = args.topology
    if args.topology is not None:
        # SymPy is an optional extra: the derivation is imported only when it runs.
        from mancal.derive.topology import derive_topology

        # A bad file is refused (exit 2, named) before DIR is made: its values at parse time, its
        # bias point (saturation; a warning off equilibrium) by deriving each bearing network,
        # a fraction of the package's derivation. The warnings are shown here, one line each.
        machine = load_machine(args.topology)
        for top in {id(ph.topology): ph.topology for b in machine.bearings for ph in b.phases}.values():
            derive_topology(top)
        # The child derives the same networks again: not the same warnings twice.
        child_env["PYTHONWARNINGS"] = "ignore::UserWarning"
        # The child gets the file this process resolved: a shipped name given with the same
        # --out (`--topology eight_pole_rotor --out eight_pole_rotor`) would otherwise name the
        # folder made below. The package records the file's name only, so its bytes are the same.
        topology = str(Path(machine.source).resolve())
    if args.out is not None and not args.check:
        prepare_output_dir(args.out, flag="--out")  # refused before the ~20 s derivation
    # A subprocess: derive re-executes itself with a fixed hash seed for byte-identical output.
    cmd = [sys.executable, "-m", "mancal.derive", *(["--check"] if args.check else []),
           *(["--out", args.out] if args.out else []),
           *(["--topology", topology] if topology is not None else [])]
    # The fixed hash seed is set here, so that the child need not re-execute itself for it.
    return subprocess.call(cmd, env=child_env)
