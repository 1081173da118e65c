"""The package's layers, checked from the source (the contracts CI enforces).

``mancal`` is layered: a module imports only from its own layer or the layers below, so that
each concept has one home and the import graph is acyclic:

    errors, jsonable, guards, iso < linalg < model (with generated) < nlp < laws < loop
    < simulation < analysis < synthesis < plot < interop, embedded < sweep < report < cli

(the package root ``mancal/__init__`` loads the public names on first use and stands above all
of them). Beside the order, this file checks:

* an import of another ``mancal`` module sits at module top, where it is an edge of the graph
  anyone can see; inside a function only where start-up needs it (the CLI's subcommand
  dispatch, the package root) -- :data:`LAZY_ALLOWED`;
* no private name (``_x``) is imported from another module;
* only ``mancal.model`` imports the generated model (``mancal.generated``); the runtime never
  imports ``mancal.derive`` (SymPy), except the commands that run a derivation;
* no module over 800 lines, no function over 100 lines (a handful of table-like builders,
  :data:`LONG_FUNCTIONS_ALLOWED`, may be longer).
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOLVER = ROOT / "solver"

#: Layers from the bottom; a module may import from its own layer and every layer below.
LAYERS: tuple[frozenset[str], ...] = tuple(frozenset(x.split()) for x in (
    "errors jsonable guards iso",
    "linalg",
    "generated model",
    "nlp",
    "laws",
    "loop",
    "simulation",
    "analysis",
    "synthesis",
    "plot",
    "interop embedded",
    "sweep",
    "report",
    "cli",
))
#: Modules (relative to solver/) whose function-level imports of mancal modules are allowed.
LAZY_ALLOWED = {"__init__.py", "cli/main.py",
                # the commands that run a derivation import it (SymPy, an optional extra) when run
                "cli/commands/audit.py", "cli/commands/derive_cmd.py"}
#: Modules that may import ``mancal.derive``: the commands that run a derivation.
DERIVE_ALLOWED = {"cli/commands/derive_cmd.py", "cli/commands/audit.py", "cli/main.py"}
#: Functions allowed over 100 lines: ``path:function``.
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def _layer(module: str) -> int | None:
    """Layer index of ``mancal.X...`` (``None`` for the root or anything outside the layers)."""
    parts = module.split(".")
    if parts[0] != "mancal" or len(parts) == 1:
        return None
    for k, names in enumerate(LAYERS):
        if parts[1] in names:
            return k
    return None


@dataclass(frozen=True)
class Import:
    path: str          # relative to solver/
    line: int
    module: str        # absolute module name imported from
    names: tuple[str, ...]
    top: bool          # at module top (not inside a function or class body)


def _module_name(rel: Path) -> str:
    parts = ["mancal", *rel.with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> list[Import]:
    out = []
    for path in sorted(SOLVER.rglob("*.py")):
        rel = path.relative_to(SOLVER)
        me = _module_name(rel)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = {id(node) for node in tree.body}
        # imports guarded by `if TYPE_CHECKING:` at module top are annotations only
        for node in tree.body:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                top |= {id(n) for n in ast.walk(node)}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = me.split(".") if rel.name == "__init__.py" else me.split(".")[:-1]
                    base = base[:len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                names = tuple(a.name for a in node.names)
            elif isinstance(node, ast.Import):
                module, names = "", tuple(a.name for a in node.names)
                for name in names:
                    if name.startswith("mancal"):
                        out.append(Import(str(rel), node.lineno, name, (), id(node) in top))
                continue
            else:
                continue
            if module.startswith("mancal"):
                out.append(Import(str(rel), node.lineno, module, names, id(node) in top))
    return out


IMPORTS = _imports()


def _own_layer(rel: str) -> int | None:
    return _layer(_module_name(Path(rel)))


def test_imports_point_down_the_layers():
    upward = []
    for imp in IMPORTS:
        mine, theirs = _own_layer(imp.path), _layer(imp.module)
        if mine is None or theirs is None:
            continue
        if theirs > mine:
            upward.append(f"{imp.path}:{imp.line} imports {imp.module} "
                          f"({'/'.join(sorted(LAYERS[theirs]))} above {'/'.join(sorted(LAYERS[mine]))})")
    assert not upward, "imports against the layer order:\n" + "\n".join(upward)


def test_mancal_imports_sit_at_module_top():
    lazy = [f"{imp.path}:{imp.line} {imp.module}" for imp in IMPORTS
            if not imp.top and imp.path not in LAZY_ALLOWED]
    assert not lazy, f"{len(lazy)} imports of mancal modules inside functions:\n" + "\n".join(lazy)


def test_no_private_name_crosses_modules():
    private = [f"{imp.path}:{imp.line} {imp.module}.{name}" for imp in IMPORTS for name in imp.names
               if name.startswith("_") and not name.startswith("__")]
    assert not private, "private names imported from another module:\n" + "\n".join(private)


def test_only_the_model_layer_imports_generated_code_and_no_runtime_imports_sympy_derivations():
    generated = [f"{imp.path}:{imp.line} {imp.module}" for imp in IMPORTS
                 if imp.module.startswith("mancal.generated") and not imp.path.startswith("model/")]
    assert not generated, "generated model imported outside mancal.model:\n" + "\n".join(generated)
    derive = [f"{imp.path}:{imp.line} {imp.module}" for imp in IMPORTS
              if imp.module.startswith("mancal.derive") and imp.path not in DERIVE_ALLOWED]
    assert not derive, "mancal.derive imported by the runtime:\n" + "\n".join(derive)


def _sources():
    for root in ("solver", "derive"):
        yield from sorted((ROOT / root).rglob("*.py"))


@pytest.mark.parametrize("path", list(_sources()), ids=lambda p: str(p.relative_to(ROOT)))
def test_modules_and_functions_are_small(path):
    text = path.read_text(encoding="utf-8")
    lines = text.count("\n") + 1
    assert lines <= 800, f"{path.relative_to(ROOT)} has {lines} lines (at most 800: split it by idea)"
    long = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            size = (node.end_lineno or node.lineno) - node.lineno + 1
            key = f"{path.relative_to(ROOT)}:{node.name}"
            if size > 100 and key not in LONG_FUNCTIONS_ALLOWED:
                long.append(f"{key} ({size} lines)")
    assert not long, "functions over 100 lines: " + ", ".join(long)
