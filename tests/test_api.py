"""The public API ``import mancal``: lazy, complete, one installed name.

Checks that run in a fresh interpreter (what ``import mancal`` loads, import-order effects, the
import names an installation provides) use a subprocess started outside the checkout, so that
the repository's folders on ``sys.path`` cannot make a wrong name importable.
"""
from __future__ import annotations

import importlib
import inspect
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import mancal

ROOT = Path(__file__).resolve().parent.parent


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_import_is_lazy(tmp_path):
    r = _run("""
        import sys
        import mancal
        heavy = sorted(m for m in ("numpy", "scipy", "matplotlib", "casadi", "sympy") if m in sys.modules)
        assert not heavy, heavy
        loaded = [m for m in sys.modules if m.startswith("mancal.")]
        assert not loaded, loaded
        print("ok")
    """, tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.mark.parametrize("name", sorted(mancal._EXPORTS))
def test_every_export_resolves(name):
    value = getattr(mancal, name)
    assert value is not None
    assert name in dir(mancal)
    # The export is the object its module defines (or, for ``design``, the subpackage itself).
    module = mancal._EXPORTS[name]
    expected = importlib.import_module(module) if module == f"mancal.{name}" else \
        getattr(importlib.import_module(module), name)
    assert value is expected


def test_all_lists_the_exports():
    assert mancal.__all__ == sorted(mancal._EXPORTS)
    assert set(mancal.__all__) <= set(dir(mancal))


def test_public_callables_are_documented():
    for name in mancal.__all__:
        obj = getattr(mancal, name)
        doc = inspect.getdoc(obj) or ""
        assert doc.strip(), f"mancal.{name} has no docstring"


def test_subpackages_are_attributes():
    for name in mancal._SUBMODULES:
        if name == "derive":  # needs SymPy (the derive extra); checked in test_installed_names
            continue
        assert getattr(mancal, name) is importlib.import_module(f"mancal.{name}")
        assert name in dir(mancal)
    assert mancal.errors.EXIT_STATUS["bad input"] == 2


def test_unknown_attribute_names_it():
    with pytest.raises(AttributeError, match="no_such_name"):
        mancal.no_such_name  # noqa: B018


@pytest.mark.parametrize("first", ["", "import mancal.laws.structure", "from mancal.laws.lqr import lqr_gain",
                                   "import mancal.cli.main"])
def test_design_is_one_callable_whatever_was_imported_first(first, tmp_path):
    r = _run(f"""
        {first}
        import sys
        import mancal
        from mancal.laws.dispatch import design
        assert mancal.design is design, mancal.design
        import mancal.laws.lqr as lqr_module
        assert lqr_module is sys.modules["mancal.laws.lqr"]
        result = mancal.design(mancal.load_system("academic"), "pd2p", method="fixed-point")
        print(round(result.p, 4), round(result.d, 4))
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["-3.6959", "-4.3791"]


def test_installed_names(tmp_path):
    """Only ``mancal`` is installed: the repository's folder names are not import names."""
    r = _run("""
        import importlib, json
        out = {}
        for name in ("solver", "generated", "derive", "mancal", "mancal.generated", "mancal.derive",
                     "mancal.generated.numpy_model"):
            try:
                module = importlib.import_module(name)
                out[name] = getattr(module, "__file__", None) or "namespace"
            except ImportError as exc:
                out[name] = None
        print(json.dumps(out))
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    import json

    found = json.loads(r.stdout)
    assert found["solver"] is None and found["generated"] is None and found["derive"] is None, found
    for name in ("mancal", "mancal.generated", "mancal.derive", "mancal.generated.numpy_model"):
        assert found[name] and found[name] != "namespace", (name, found)
    assert Path(found["mancal"]).name == "__init__.py"


def test_version_is_the_distribution_version():
    from importlib.metadata import version

    assert mancal.__version__ == version("mancal")
