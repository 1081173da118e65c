"""The parser of ``mancal export`` (its run: :mod:`mancal.cli.commands.export`)."""
from __future__ import annotations

import argparse


NAME = "export"
HELP = "write the embedded C99 code of a designed discrete controller (init, step, saturation, anti-windup)"
DESCRIPTION = """Write DIR/PREFIX.h and DIR/PREFIX.c from a controller file (mancal design controller
--out): C99, fixed-size arrays, no allocation, no library calls; a state struct, PREFIX_init (the
settled state on a first reading), PREFIX_reset, PREFIX_step (readings in, the command to apply now
out, the loop's computation delay inside), saturation at the amplifier's current limit with
conditional-integration anti-windup. The header states the sample time, the channel order with
units, the file's sha256, the mancal version and the operations per step. The output is
byte-identical on rerun; --check writes nothing and exits 1 naming the files that are missing or
differ."""
ORDER = 50


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=("c",), help="the language (c: C99)")
    parser.add_argument("controller", metavar="CONTROLLER.json",
                        help="a controller file with a discrete realization (mancal design controller --out)")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder of the C files (created)")
    parser.add_argument("--precision", choices=("double", "float"), default="double",
                        help="arithmetic of the generated code (default: double)")
    parser.add_argument("--name", default="mancal_controller", metavar="PREFIX",
                        help="prefix of the files, the state type and the functions, a C identifier "
                             "(default: mancal_controller)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 and name the files that are missing or out of date")
