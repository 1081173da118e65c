"""``mancal derive [--check] [--out DIR]``: regenerate ``generated/`` or check that it is current.

``generated/`` holds the thesis pipeline's modules and, in ``generated/prototype/``, the model
package of the shipped machine file ``thesis.toml`` (the prototype's runtime model).

``mancal derive --topology FILE --out DIR [--check]`` derives a machine file (or a topology
file with ``[rotor] mass``) into a model package in ``DIR`` (:mod:`mancal.derive.package`).

Also ``python -m mancal.derive``. In a source checkout the default output is the checkout's
``generated/`` folder. An installed (non-editable) package has no such folder to write: the
generated modules live inside site-packages, and rewriting them there would silently change an
installation. There ``--out DIR`` is required.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from mancal.errors import MancalError

__all__ = ["main", "source_checkout"]


def source_checkout() -> Path | None:
    """The repository root when this package runs from a source checkout, else ``None``.

    A checkout has ``pyproject.toml``, ``derive/`` (this package) and ``generated/`` side by side.
    """
    root = Path(__file__).resolve().parent.parent
    if (root / "pyproject.toml").is_file() and (root / "generated").is_dir() and (root / "derive").is_dir():
        return root
    return None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="mancal derive", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 and name the stale files if the output is out of date")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="folder that receives the generated modules (default: the source "
                             "checkout's generated/)")
    parser.add_argument("--topology", default=None, metavar="FILE",
                        help="a machine file (kind = \"machine\"), a topology file with [rotor] mass, or "
                             "a shipped machine's name: write its model package into --out DIR")
    args = parser.parse_args(argv)
    if args.topology is not None and args.out is None:
        print("mancal derive: error: --topology needs --out DIR, the folder that receives the model "
              "package (plain `mancal derive` regenerates the shipped model in generated/)", file=sys.stderr)
        return 2
    if args.out is None:
        root = source_checkout()
        if root is None:
            print("mancal derive: error: this mancal is installed, not a source checkout; "
                  "pass --out DIR to write the generated modules into a folder of your own",
                  file=sys.stderr)
            return 2
        out = root / "generated"
    else:
        out = args.out
        if out.exists() and not out.is_dir():
            print(f"mancal derive: error: --out {out} exists and is not a folder", file=sys.stderr)
            return 2
    # SymPy's term ordering can depend on set iteration order, hence on string hashing:
    # fix the hash seed so that regeneration is byte-identical.
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = dict(os.environ, PYTHONHASHSEED="0")
        sys.stdout.flush()
        os.execve(sys.executable, [sys.executable, "-m", "mancal.derive", *argv], env)
    start = time.perf_counter()
    if args.topology is None:  # about ten seconds: say what runs (a topology takes two or three)
        print("mancal derive: deriving the thesis model, its audit and the prototype's model package from "
              "first principles (SymPy) ...",
              file=sys.stderr, flush=True)
    # The derivations (SymPy) are imported here, not at the top: this module must import without
    # the derive extra (the CLI asks it for source_checkout() before it checks for SymPy), and
    # SymPy is loaded only once, after the re-execution with the fixed hash seed.
    if args.topology is not None:
        from mancal.derive.package import package_files

        try:
            files = package_files(args.topology)
        except MancalError as exc:
            print(f"mancal derive: error: {exc}", file=sys.stderr)
            return 2
        regen = f"mancal derive --topology {args.topology} --out {out}"
    else:
        from mancal.derive.generate import generate

        files = generate()
        regen = "mancal derive"
    elapsed = time.perf_counter() - start
    stale = []
    for name, text in sorted(files.items()):
        path = out / name
        current = path.read_text() if path.is_file() else None
        if current != text:
            stale.append(name)
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
    if args.check:
        if stale:
            print(f"{out} is stale; run `{regen}` to regenerate:", file=sys.stderr)
            for name in stale:
                print(f"  {name}", file=sys.stderr)
            return 1
        print(f"{out} is up to date ({len(files)} files, derived in {elapsed:.1f} s)")
        return 0
    print(f"derived in {elapsed:.1f} s; wrote {len(stale)} of {len(files)} files to {out}"
          + (f": {', '.join(stale)}" if stale else " (all unchanged)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
