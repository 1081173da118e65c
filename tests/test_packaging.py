"""The distribution's package list covers every subpackage, and every shipped data folder.

setuptools installs only the packages ``pyproject.toml`` names (the folders are mapped, not
discovered), so a new subpackage that is not listed works in an editable install and is
missing from a wheel. This test catches that before a user does.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _config():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_subpackage_is_listed():
    listed = set(_config()["packages"])
    found = set()
    for folder, name in (("solver", "mancal"), ("generated", "mancal.generated"), ("derive", "mancal.derive")):
        for init in (ROOT / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *parts)))
    assert found - listed == set(), f"subpackages missing from pyproject.toml: {sorted(found - listed)}"


def test_every_data_folder_is_shipped():
    cfg = _config()
    listed = set(cfg["packages"])
    data = cfg["package-data"]
    for toml in (ROOT / "solver").rglob("*.toml"):
        folder = toml.parent.relative_to(ROOT / "solver")
        package = ".".join(("mancal", *folder.parts))
        # A data folder is shipped when it is a listed package with package-data, or when an
        # enclosing package's package-data pattern names it.
        owners = [(".".join(("mancal", *folder.parts[:k])), "/".join(folder.parts[k:]))
                  for k in range(len(folder.parts) + 1)]
        shipped = any(owner in data and any(Path(sub, toml.name).match(pattern) for pattern in data[owner])
                      for owner, sub in owners)
        assert shipped and (package in listed or folder.parts == ()), f"{toml.relative_to(ROOT)} is not shipped"
