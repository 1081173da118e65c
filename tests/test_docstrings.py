"""The public API's docstrings are complete numpydoc (the docs build checks the same).

Every function ``import mancal`` offers documents each parameter with a description, says
what it returns, and has an Examples section; each class has a docstring. The checks are
numpydoc's own validator (:func:`numpydoc.validate.validate`), the one the Sphinx build runs
with ``numpydoc_validation_checks`` (``docs/conf.py``). The same function checks hold for the
public functions (each module's ``__all__``) of the analysis, simulation, sweep and laws
subpackages, and for every public name of the model, nlp and linalg subpackages (their
classes have a docstring). There, besides, a function that raises a :mod:`mancal.errors`
exception itself says so under Raises, and every array it takes or returns states its shape.
"""
from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest

import mancal
from mancal.errors import MancalError

numpydoc_validate = pytest.importorskip("numpydoc.validate")
numpydoc_docscrape = pytest.importorskip("numpydoc.docscrape")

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


def _core_functions():
    for qualified, is_class in _core_names():
        if not is_class:
            module_name, name = qualified.rsplit(".", 1)
            yield getattr(importlib.import_module(module_name), name)


def _raised_mancal_errors(func) -> set[str]:
    """Names of the :mod:`mancal.errors` classes that ``func``'s own body raises."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(target, ast.Name):
                obj = func.__globals__.get(target.id)
                if inspect.isclass(obj) and issubclass(obj, MancalError):
                    names.add(target.id)
    return names


def test_raises_detection_sees_a_raise():
    # The AST scan below must find a raise written in the usual form, or the next test passes idly.
    from mancal.model.tomlfile import number
    assert _raised_mancal_errors(number) == {"ParameterError"}


@pytest.mark.parametrize("func", list(_core_functions()), ids=lambda f: f"{f.__module__}.{f.__name__}")
def test_core_function_documents_what_it_raises(func):
    raised = _raised_mancal_errors(func)
    if raised:
        sections = numpydoc_docscrape.FunctionDoc(func)["Raises"]
        assert sections, f"{func.__module__}.{func.__name__} raises {sorted(raised)} but has no Raises section"


#: An array's shape is stated in its type or its description (``shape (n, m)``, ``any shape``,
#: ``the leading axes of P``).
_SHAPE_WORDS = re.compile(r"\bshapes?\b|\baxes\b")


@pytest.mark.parametrize("func", list(_core_functions()), ids=lambda f: f"{f.__module__}.{f.__name__}")
def test_core_function_arrays_state_their_shapes(func):
    doc = numpydoc_docscrape.FunctionDoc(func)
    missing = []
    for section in ("Parameters", "Returns"):
        for entry in doc[section]:
            is_array = "ndarray" in entry.type or "array_like" in entry.type
            text = entry.type + " " + " ".join(entry.desc)
            if is_array and not _SHAPE_WORDS.search(text):
                missing.append(f"{section}: {entry.name or entry.type}")
    assert not missing, f"{func.__module__}.{func.__name__}: no shape for " + "; ".join(missing)
