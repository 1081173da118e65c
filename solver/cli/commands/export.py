"""``mancal export c CONTROLLER.json --out DIR [--precision double|float] [--name PREFIX] [--check]``:
the embedded C code of a designed discrete controller (:mod:`mancal.embedded`)."""
from __future__ import annotations

import argparse
import sys

from mancal.embedded.files import export_c
from mancal.errors import EXIT_STATUS

def run(args: argparse.Namespace) -> int:
    res = export_c(args.controller, args.out, precision=args.precision, name=args.name, check=args.check)
    ops = res.plan.operations
    if args.check:
        if res.stale:
            print(f"mancal export: stale: {', '.join(res.stale)} (regenerate: mancal export c {args.controller} "
                  f"--out {args.out} --precision {args.precision} --name {args.name})", file=sys.stderr)
            return EXIT_STATUS["failed result"]
        print(f"up to date: {', '.join(str(f) for f in res.files)}")
        return 0
    print(f"wrote {', '.join(str(f) for f in res.files)} ({args.precision}; {res.plan.nk} states, "
          f"{res.plan.q} readings, {res.plan.m} commands; {ops['mul']} multiplications, {ops['add']} additions, "
          f"{ops['cmp']} comparisons per step)")
    return 0
