"""``python -m derive [--check]``: regenerate ``generated/`` or check that it is current."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m derive", description=__doc__)
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 and name the stale files if generated/ is out of date")
    parser.add_argument("--root", type=Path, default=ROOT, help="repository root (default: this checkout)")
    args = parser.parse_args(argv)
    # SymPy's term ordering can depend on set iteration order, hence on string hashing:
    # fix the hash seed so that regeneration is byte-identical.
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = dict(os.environ, PYTHONHASHSEED="0")
        os.execve(sys.executable, [sys.executable, "-m", "derive", *(argv if argv is not None else sys.argv[1:])], env)
    from .generate import generate

    start = time.perf_counter()
    files = generate()
    elapsed = time.perf_counter() - start
    stale = []
    for rel, text in sorted(files.items()):
        path = args.root / rel
        current = path.read_text() if path.is_file() else None
        if current != text:
            stale.append(rel)
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
    if args.check:
        if stale:
            print("generated/ is stale; run `python -m derive` to regenerate:", file=sys.stderr)
            for rel in stale:
                print(f"  {rel}", file=sys.stderr)
            return 1
        print(f"generated/ is up to date ({len(files)} files, derived in {elapsed:.1f} s)")
        return 0
    print(f"derived in {elapsed:.1f} s; wrote {len(stale)} of {len(files)} files"
          + (f": {', '.join(stale)}" if stale else " (all unchanged)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
