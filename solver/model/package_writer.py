"""The shipped prototype model written as a model package (what tests and examples load).

It stands above :mod:`mancal.model.systems`, which it uses to read the prototype's names and
weights; the loader (:mod:`mancal.model.package_loader`) stays below the systems.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import mancal.generated as generated

from mancal.model.evaluate import PARAMETERS, pack
from mancal.model.package_loader import FORMAT, MANIFEST
from mancal.model.params import load_parameters
from mancal.model.systems import load_system

__all__ = ["write_test_package"]


def write_test_package(folder: str | Path, name: str = "prototype-package") -> str:
    """Write the shipped prototype model (``mancal.generated``) as a model package in ``folder``.

    A package by the contract built without the generator: ``numpy_model.py`` and
    ``casadi_model.py`` are the shipped generated modules, the manifest carries the prototype's
    parameter values, weights and names (no per-bearing figures). It is what the tests and
    examples use to exercise the runtime on a model known to 1e-12; a real package comes
    from ``mancal derive --topology FILE --out DIR``.

    Returns
    -------
    str
        ``folder``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = write_test_package(tempfile.mkdtemp())
    >>> sorted(p.name for p in pathlib.Path(folder).iterdir())
    ['__init__.py', 'casadi_model.py', 'manifest.json', 'numpy_model.py']
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    gen_dir = Path(generated.__file__).parent
    for fname in ("numpy_model.py", "casadi_model.py"):
        shutil.copyfile(gen_dir / fname, folder / fname)
    (folder / "__init__.py").write_text('"""Model package of the shipped prototype (mancal.generated)."""\n')
    params = load_parameters("prototype")
    system = load_system(params)
    units = {"a": "m", "b": "m", "c": "m", "d": "m", "g": "m", "h": "m", "m": "kg", "w": "rad/s", "I_0": "A"}
    fns = ("A", "B", "B_t", "rhs", "rhs_jacobian", "sensor_to_bearing")
    manifest = {
        "format": FORMAT, "generator": "mancal (test package)", "sympy": "", "name": name,
        "description": "the shipped prototype model as a package",
        "source": {"file": "prototype.toml", "sha256": "", "kind": "machine"}, "includes": [],
        "parameters": [{"name": k, "value": float(v), "unit": units.get(k, "")}
                       for k, v in zip(PARAMETERS, pack(params))],
        "states": [{"name": s, "unit": u} for s, u in zip(system.state_names, system.state_units)],
        "inputs": [{"name": s, "unit": u} for s, u in zip(system.input_names, system.input_units)],
        "weights": {"Q": system.Q.tolist(), "R": system.R.tolist()},
        "time_periodic": True, "excitation": {"omega": "w"}, "bearings": [],
        "functions": {f: {"args": [], "shape": []} for f in fns},
        "files": {f: hashlib.sha256((folder / f).read_bytes()).hexdigest()
                  for f in ("numpy_model.py", "casadi_model.py", "__init__.py")},
    }
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return str(folder)
