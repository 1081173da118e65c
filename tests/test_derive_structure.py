"""The derivations' structure and their docstring examples.

``tests/test_doctests.py`` leaves ``mancal.derive`` out (it needs the ``derive`` extra); here the
examples of the derivation modules run, and the package is held to the project's structure:
modules under 800 lines, functions under 100, imports at the top of each module, no private
name imported from another module, and one map between the model's parameter names and the
long names of model packages.
"""
from __future__ import annotations

import ast
import doctest
import importlib
import json
import re
from pathlib import Path

import pytest

pytest.importorskip("sympy")

from mancal.derive.package import package_files  # noqa: E402
from mancal.derive.parameters import LONG_NAMES, long_name, parameter_aliases  # noqa: E402
from mancal.errors import ArgumentError  # noqa: E402
from mancal.model.machine import load_machine, shipped_machines  # noqa: E402

DERIVE = Path(importlib.import_module("mancal.derive").__file__).parent

#: Imports kept inside a function, each with its reason.
DEFERRED_IMPORTS = {
    # The module must import without SymPy (the CLI asks it for source_checkout() first), and
    # SymPy is loaded once, after the re-execution with a fixed hash seed.
    ("__main__.py", "main"): 2,
    # The code generators' driver imports the audit only when it runs it.
    ("generate.py", "generate"): 1,
}

#: Modules whose examples run here (the audit's take a minute: tests/test_audit.py covers it).
EXAMPLE_MODULES = ["dag", "exact", "nodal", "parameters", "topology", "bearings", "machine", "formula",
                   "claims_file", "claim_systems", "claims"]


def _modules() -> list[Path]:
    return sorted(DERIVE.glob("*.py"))


def _trees() -> dict[str, ast.Module]:
    return {p.name: ast.parse(p.read_text(encoding="utf-8")) for p in _modules()}


def test_modules_under_800_lines_and_functions_under_100():
    long_modules = {p.name: n for p in _modules() if (n := p.read_text(encoding="utf-8").count("\n") + 1) > 800}
    long_functions = {}
    for name, tree in _trees().items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                size = node.end_lineno - node.lineno + 1
                if size > 100:
                    long_functions[f"{name}:{node.lineno} {node.name}"] = size
    assert not long_modules, f"modules over 800 lines: {long_modules}"
    assert not long_functions, f"functions over 100 lines: {long_functions}"


def test_imports_at_module_top_and_no_private_names_across_modules():
    deferred: dict[tuple[str, str], int] = {}
    private = []
    for name, tree in _trees().items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = sum(isinstance(sub, (ast.Import, ast.ImportFrom)) for sub in ast.walk(node) if sub is not node)
                if n:
                    deferred[(name, node.name)] = deferred.get((name, node.name), 0) + n
            if isinstance(node, ast.ImportFrom) and (node.level > 0 or (node.module or "").startswith("mancal")):
                private += [f"{name}:{node.lineno} {a.name}" for a in node.names
                            if a.name.startswith("_") and not a.name.startswith("__")]
    assert deferred == DEFERRED_IMPORTS
    assert not private, f"private names imported from another module: {private}"


def test_no_words_of_process_in_the_derivations():
    # codegen.py is left out: there "helpers" are the functions its generated modules define.
    words = re.compile(r"\bissues? ?#?\d+\b|\bhelpers?\b|\bdone[- ]when\b|\bH\d's\b|\bgroundwork\b", re.I)
    found = [f"{p.name}:{i}" for p in _modules() if p.name != "codegen.py"
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if words.search(line)]
    assert not found, found


@pytest.mark.parametrize("name", EXAMPLE_MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"mancal.derive.{name}")
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in doctest.DocTestFinder().find(module, module.__name__) if t.examples]
    assert tests, f"mancal.derive.{name} has no examples"
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in mancal.derive.{name}"


def test_long_names_are_one_map():
    """The model packages' parameter names are the topology's long names (the claims' names), per
    bearing and phase: both come from derive.parameters."""
    for machine_name in shipped_machines():
        machine = load_machine(machine_name)
        manifest = json.loads(package_files(machine_name)["manifest.json"])
        names = {p["name"] for p in manifest["parameters"]}
        for bearing in machine.bearings:
            for phase in bearing.phases:
                prefix = ("" if machine.kind == "topology" else f"{bearing.name}.") + \
                    (f"{phase.name}." if phase.name else "")
                try:
                    aliases = parameter_aliases(phase.topology, uniform=True)
                except ArgumentError:
                    aliases = parameter_aliases(phase.topology, uniform=False)
                expected = {prefix + long for long in aliases}
                assert expected <= names, (machine_name, sorted(expected - names))
                assert {n for n in names if n.startswith(prefix) and n[len(prefix):] in set(aliases)} == expected


def test_long_name_refuses_what_is_not_a_parameter_name():
    assert [long_name(k) for k in LONG_NAMES] == list(LONG_NAMES.values())
    assert long_name("R_fe_12") == "iron_reluctance_12"
    for bad in ("A_x", "R_fe", "gap", "I_bias_"):
        with pytest.raises(ArgumentError, match=repr(bad)):
            long_name(bad)
