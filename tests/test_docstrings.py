"""The public API's docstrings are complete numpydoc (the docs build checks the same).

Every function ``import mancal`` offers documents each parameter with a description, says
what it returns, and has an Examples section; each class has a docstring. The checks are
numpydoc's own validator (:func:`numpydoc.validate.validate`), the one the Sphinx build runs
with ``numpydoc_validation_checks`` (``docs/conf.py``). The same function checks hold for the
public functions (each module's ``__all__``) of the analysis, simulation, sweep and laws
subpackages, and for every public name of the model, nlp and linalg subpackages (their
classes have a docstring).
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import mancal

numpydoc_validate = pytest.importorskip("numpydoc.validate")

#: numpydoc's codes: parameters documented (PR01), none unknown (PR02), each described (PR07),
#: a Returns section (RT01) whose values are described (RT03), an Examples section (EX01).
FUNCTION_CHECKS = ("PR01", "PR02", "PR07", "RT01", "RT03", "EX01")
#: A class: a docstring (GL08). Its fields are documented under Attributes, which numpydoc's
#: constructor-parameter check (PR01) does not read, so that check is left to the functions.
CLASS_CHECKS = ("GL08",)


def _api():
    for name in mancal.__all__:
        obj = getattr(mancal, name)
        if inspect.ismodule(obj) or not hasattr(obj, "__qualname__"):
            continue
        yield name, obj


@pytest.mark.parametrize("name, obj", list(_api()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_docstring_is_complete(name, obj):
    checks = CLASS_CHECKS if inspect.isclass(obj) else FUNCTION_CHECKS
    report = numpydoc_validate.validate(f"{obj.__module__}.{obj.__qualname__}")
    errors = [f"{code}: {msg}" for code, msg in report["errors"] if code in checks]
    assert not errors, f"mancal.{name}: " + "; ".join(errors)


#: Subpackages whose modules' public functions meet the same checks as ``mancal.__all__``.
SUBPACKAGES = ("mancal.analysis", "mancal.simulation", "mancal.sweep", "mancal.laws")


def _subpackage_functions():
    for package_name in SUBPACKAGES:
        package = importlib.import_module(package_name)
        modules = [package_name] + sorted(
            info.name for info in pkgutil.walk_packages(package.__path__, f"{package_name}.")
            if not info.name.rsplit(".", 1)[-1].startswith("_"))
        for module_name in modules:
            module = importlib.import_module(module_name)
            for name in getattr(module, "__all__", ()):
                obj = getattr(module, name)
                # A function re-exported from elsewhere is checked in the module that defines it.
                if inspect.isfunction(obj) and obj.__module__ == module_name:
                    yield f"{module_name}.{name}"


@pytest.mark.parametrize("qualified", list(_subpackage_functions()))
def test_subpackage_function_docstring_is_complete(qualified):
    report = numpydoc_validate.validate(qualified)
    errors = [f"{code}: {msg}" for code, msg in report["errors"] if code in FUNCTION_CHECKS]
    assert not errors, f"{qualified}: " + "; ".join(errors)


#: Subpackages whose modules' public names, functions and classes, are all checked.
CORE_SUBPACKAGES = ("mancal.model", "mancal.nlp", "mancal.linalg")


def _core_names():
    for package_name in CORE_SUBPACKAGES:
        package = importlib.import_module(package_name)
        for info in pkgutil.walk_packages(package.__path__, f"{package_name}."):
            module = importlib.import_module(info.name)
            for name in getattr(module, "__all__", ()):
                obj = getattr(module, name)
                if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == info.name:
                    yield f"{info.name}.{name}", inspect.isclass(obj)


def test_core_subpackages_have_public_names():
    # Guards the parametrization below against an import path change that would empty it.
    assert sum(1 for _ in _core_names()) > 100


@pytest.mark.parametrize("qualified, is_class", list(_core_names()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_core_docstring_is_complete(qualified, is_class):
    checks = CLASS_CHECKS if is_class else FUNCTION_CHECKS
    report = numpydoc_validate.validate(qualified)
    errors = [f"{code}: {msg}" for code, msg in report["errors"] if code in checks]
    assert not errors, f"{qualified}: " + "; ".join(errors)
