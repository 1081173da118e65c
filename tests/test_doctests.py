"""The docstring examples of every mancal module run as doctests.

The modules are imported by their installed names (``mancal.…``), not collected from the
source folders, so that each is loaded once under one name.
"""
from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import mancal

_SKIP = ("mancal.generated.", "mancal.derive.")
#: Modules of an optional extra: their examples run where the extra is installed (CI installs it).
_EXTRAS = {"mancal.interop.ross": "ross", "mancal.loop.peak_reference": "slycot"}


def _modules() -> list[str]:
    names = ["mancal"]
    for info in pkgutil.walk_packages(mancal.__path__, "mancal."):
        if not info.name.startswith(_SKIP) and not info.name.endswith("__main__"):
            names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples(name, tmp_path, monkeypatch):
    # Examples that write files write them into a temporary working directory.
    monkeypatch.chdir(tmp_path)
    if name in _EXTRAS:
        pytest.importorskip(_EXTRAS[name])
    module = importlib.import_module(name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=flags)
    tests = [t for t in finder.find(module, name) if t.examples]
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} doctest examples failed in {name}"


def test_public_functions_have_examples():
    """Every public name of ``import mancal`` that is a function documents an Examples section."""
    missing = []
    for name in mancal.__all__:
        obj = getattr(mancal, name)
        if callable(obj) and not isinstance(obj, type) and "Examples" not in (obj.__doc__ or ""):
            missing.append(name)
    assert not missing, f"public functions without an Examples section: {missing}"
