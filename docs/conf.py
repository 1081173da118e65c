"""Sphinx configuration of mancal's documentation.

Build (warnings are errors, as in CI)::

    python -m sphinx -W --keep-going -b html docs /tmp/docs-html

The API pages are read from the docstrings of the installed package ``mancal`` (an editable
install of this checkout, ``pip install -e '.[docs]'``); nothing is generated into ``docs/``.
"""
from __future__ import annotations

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

html_theme = "alabaster"
html_title = f"mancal {release}"
html_static_path: list[str] = []

# The public names are documented twice, under ``mancal.X`` (the API page) and under the module
# that defines them (the subpackage pages); a bare type name in a signature then matches both,
# which Sphinx reports as an ambiguous cross-reference ("ref.python"). Either target is right.
suppress_warnings = ["ref.python"]
