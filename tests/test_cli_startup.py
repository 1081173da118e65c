"""``mancal --help``, ``mancal COMMAND --help`` and a usage error load the parsers, not the numerics.

Each case runs in a fresh interpreter (the test process has the numerics loaded already) and
reports the heavy libraries found in ``sys.modules`` afterwards, and which command run modules
(``mancal.cli.commands.NAME``, the half of a command that is not its parser) were imported.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mancal.cli.main import build_parser

#: What a parser has no use for: the numerics, plotting, tables, the cluster, the derivations.
HEAVY = ("casadi", "scipy", "matplotlib", "pandas", "dask", "sympy", "numpy")

_PROBE = """
import contextlib, io, json, sys
from mancal.cli.main import main
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    code = main(sys.argv[1:])
heavy = sorted({m.split(".")[0] for m in sys.modules} & set(%r))
runs = sorted(m for m in sys.modules if m.startswith("mancal.cli.commands.") and not m.endswith("_args")
              and not m.rsplit(".", 1)[1].startswith("_"))
print(json.dumps({"code": code, "heavy": heavy, "runs": runs, "out": out.getvalue(), "err": err.getvalue()}))
""" % (HEAVY,)


def _probe(argv: list[str]) -> dict:
    proc = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _commands() -> list[str]:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return list(sub.choices)


def test_top_level_help_imports_no_numerics():
    r = _probe(["--help"])
    assert r["code"] == 0 and "COMMAND" in r["out"]
    assert all(f"    {name}" in r["out"] for name in _commands())  # every command is listed
    assert r["heavy"] == [] and r["runs"] == []


@pytest.mark.parametrize("command", _commands())
def test_command_help_imports_no_numerics(command):
    r = _probe([command, "--help"])
    assert r["code"] == 0 and r["out"].startswith(f"usage: mancal {command}")
    assert r["heavy"] == [], f"mancal {command} --help imported {r['heavy']}"
    assert r["runs"] == [], f"mancal {command} --help imported the run module {r['runs']}"


@pytest.mark.parametrize("argv", [["--no-such-flag"], ["no-such-command"], ["model", "--no-such-flag"],
                                  ["design"], ["simulate", "--t-end", "nan"], ["region", "--step-deg", "-1"]],
                         ids=" ".join)
def test_usage_error_imports_no_numerics(argv):
    r = _probe(argv)
    assert r["code"] == 2 and "error:" in r["err"]
    assert r["heavy"] == [] and r["runs"] == []


def test_a_command_run_loads_its_run_module_only():
    # The contrast that shows the probe can fail: running a command loads its numerics.
    r = _probe(["model", "--system", "academic", "--json"])
    assert r["code"] == 0 and json.loads(r["out"])["A"]
    assert "numpy" in r["heavy"]
    assert r["runs"] == ["mancal.cli.commands.model"]
