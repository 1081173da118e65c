"""Sphinx configuration of mancal's documentation.

Build (warnings are errors, as in CI)::

    python -m sphinx -W --keep-going -b html docs /tmp/docs-html

The API pages are read from the docstrings of the installed package ``mancal`` (an editable
install of this checkout, ``pip install -e '.[docs]'``); the only files the build writes into
``docs/`` are the one-line pages of the modules, ``docs/api/modules/*.rst`` (not committed).
"""
from __future__ import annotations

import inspect
import re
import types

import mancal

project = "mancal"
author = "the mancal maintainers"
copyright = "the mancal maintainers"  # noqa: A001 (Sphinx's name)
release = mancal.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
]

# Sources are reStructuredText only (no Markdown parser needed).
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build"]

# autodoc: document what the modules declare public (``__all__``), in source order, and the
# signatures with their type hints as written.
autodoc_default_options = {"members": True, "member-order": "bysource", "show-inheritance": True}
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
# No stub files are written into the source tree: the API pages use automodule directly.
autosummary_generate = False

# numpydoc: the Attributes/Methods sections of the docstrings list the members; autodoc's
# member listing would repeat each one (and warn about the duplicates).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False


def _public_functions() -> list[str]:
    """The names under which the functions of ``mancal.__all__`` are documented: where they
    are defined (``mancal.laws.cost.evaluate_gain``) and where ``import mancal`` offers them
    (``mancal.evaluate_gain``)."""
    names = []
    for name in mancal.__all__:
        obj = getattr(mancal, name)
        if inspect.isfunction(obj):
            names += [f"{obj.__module__}.{obj.__qualname__}", f"mancal.{name}"]
    return sorted(set(names))


# numpydoc validates the public API's functions with the checks of tests/test_docstrings.py:
# each parameter documented (PR01), none unknown (PR02), each described (PR07), a Returns
# section (RT01) whose values are described (RT03), an Examples section (EX01). Every other
# object is excluded: one expression that matches any name but those (a negative lookahead).
numpydoc_validation_checks = {"PR01", "PR02", "PR07", "RT01", "RT03", "EX01"}
numpydoc_validation_exclude = {
    r"^(?!(?:" + "|".join(re.escape(name) for name in _public_functions()) + r")$)"}

html_theme = "alabaster"
html_title = f"mancal {release}"
html_static_path: list[str] = []

# The public names are documented twice, under ``mancal.X`` (the API page) and under the module
# that defines them (the subpackage pages); a bare type name in a signature then matches both,
# which Sphinx reports as an ambiguous cross-reference ("ref.python"). Either target is right.
suppress_warnings = ["ref.python"]


# ``.. mancal-modules:: PACKAGE`` in an API page stands for one ``automodule`` per module of
# PACKAGE (the package first, then its modules in name order), so that a module added to the
# code is documented without editing the page. ``.. mancal-modules:: mancal --top-level``
# lists the plain modules directly under ``mancal`` (not its subpackages), less those that
# have a page of their own.
import importlib  # noqa: E402
import pkgutil  # noqa: E402
from pathlib import Path  # noqa: E402

_OWN_PAGE = {"mancal.errors"}


def _modules(package: str, top_level: bool) -> list[str]:
    pkg = importlib.import_module(package)
    if top_level:
        return sorted(f"{package}.{info.name}" for info in pkgutil.iter_modules(pkg.__path__)
                      if not info.ispkg and not info.name.startswith("_")
                      and f"{package}.{info.name}" not in _OWN_PAGE)
    found = sorted(info.name for info in pkgutil.walk_packages(pkg.__path__, f"{package}.")
                   if not info.name.rsplit(".", 1)[-1].startswith("_"))
    return [package, *found]


def _page(name: str) -> str:
    # A package's page is its docstring; the names it re-exports are documented on the pages
    # of the modules that define them.
    package = hasattr(importlib.import_module(name), "__path__")
    return f"{name}\n{'=' * len(name)}\n\n.. automodule:: {name}\n" + ("   :no-members:\n" if package else "")


def _write_module_pages(app) -> None:
    """One page per module, ``api/modules/<module>.rst`` (a build product, not committed): a
    page per subpackage with every object of every module on it grew past what a browser shows
    comfortably. Rewritten only where the text changed, so incremental builds stay incremental."""
    folder = Path(app.srcdir) / "api" / "modules"
    folder.mkdir(exist_ok=True)
    for page in Path(app.srcdir, "api").glob("*.rst"):
        for m in _DIRECTIVE.finditer(page.read_text(encoding="utf-8")):
            for name in _modules(m.group(1), top_level=bool(m.group(2))):
                path = folder / f"{name}.rst"
                if not path.exists() or path.read_text(encoding="utf-8") != _page(name):
                    path.write_text(_page(name), encoding="utf-8")


_DIRECTIVE = re.compile(r"^\.\. mancal-modules:: (\S+)( --top-level)?[ \t]*$", re.MULTILINE)


def _expand_module_lists(app, docname, source) -> None:
    def expand(m: re.Match) -> str:
        names = _modules(m.group(1), top_level=bool(m.group(2)))
        return ".. toctree::\n   :maxdepth: 1\n\n" + "".join(f"   modules/{name}\n" for name in names)

    source[0] = _DIRECTIVE.sub(expand, source[0])


def _alias_signature(app, what, name, obj, options, signature, return_annotation):
    """No signature for a type alias (``GapRows = tuple[...]``): autodoc (Sphinx 9.0) documents
    it as a class whose signature it cannot introspect, and then fails on the one numpydoc
    supplies from ``tuple.__text_signature__`` (an IndexError, reported as a warning).
    ``(None, None)`` is the handler's documented "no signature"; run before numpydoc's."""
    if isinstance(obj, types.GenericAlias):
        return None, None
    return None


def setup(app):
    app.connect("builder-inited", _write_module_pages)
    app.connect("source-read", _expand_module_lists)
    app.connect("autodoc-process-signature", _alias_signature, priority=400)
    return {"parallel_read_safe": True}
