"""The shipped prototype model written as a model package (what tests and examples load).

It stands above :mod:`mancal.model.systems`, which it uses to read the prototype's names and
weights; the loader (:mod:`mancal.model.package_loader`) stays below the systems.

The package's modules are the prototype's runtime model with the thesis's parameter names: the
shipped package of ``thesis.toml`` (``mancal.generated.prototype``) through
:mod:`mancal.model.prototype_map`, and the thesis pipeline's ``sensor_to_bearing``, the calls
:class:`mancal.model.evaluate.ThesisPlant` makes, so that a run through the package is the
shipped system's run to the last bit.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from mancal.model.evaluate import PARAMETERS, pack
from mancal.model.package_loader import FORMAT, MANIFEST
from mancal.model.params import load_parameters
from mancal.model.systems import load_system

__all__ = ["write_test_package"]

_NUMPY_MODEL = '''"""The shipped prototype's runtime model with the thesis's packed parameters (NumPy).

Written by ``mancal.model.package.write_test_package``: the package of ``thesis.toml``
(``mancal.generated.prototype``) at ``mancal.model.prototype_map.package_vector(p)``.
"""
import numpy

from mancal.generated import numpy_model as _thesis
from mancal.generated.prototype import numpy_model as _package
from mancal.model.prototype_map import THESIS_PARAMETERS, package_vector as _mapped

PARAMETERS = tuple(THESIS_PARAMETERS)
N_PARAMETERS = len(PARAMETERS)


def A(p):
    """State matrix (..., 8, 8) at packed vectors ``p`` (..., 22)."""
    return _package.A(_mapped(p))


def B(p):
    """Input matrix (..., 8, 4) at packed vectors ``p`` (..., 22)."""
    return _package.B(_mapped(p))


def B_t(p, t):
    """Time-periodic input matrix (..., 8, 4) at ``p`` (..., 22) and times ``t`` (s)."""
    return _package.B_t(_mapped(p), t)


def rhs(x, u, t, p):
    """Nonlinear state derivative (..., 8) at ``x`` (..., 8), ``u`` (..., 4), ``t``, ``p`` (..., 22)."""
    return _package.rhs(x, u, t, _mapped(p))


def rhs_jacobian(x, u, t, p):
    """Jacobians ``(d rhs/dx, d rhs/du)`` of ``rhs``."""
    return _package.rhs_jacobian(x, u, t, _mapped(p))


def sensor_to_bearing(p):
    """Sensor to bearing displacements (..., 4, 4) (the thesis pipeline's)."""
    return _thesis.sensor_to_bearing(p)


__all__ = ["PARAMETERS", "N_PARAMETERS", "A", "B", "B_t", "rhs", "rhs_jacobian", "sensor_to_bearing", "numpy"]
'''

_CASADI_MODEL = '''"""The shipped prototype's runtime model with the thesis's packed parameters (CasADi).

Written by ``mancal.model.package.write_test_package``: the package's CasADi functions with
``p`` (22) mapped by ``mancal.model.prototype_map.package_entries``.
"""
import functools

import casadi

from mancal.generated import casadi_model as _thesis
from mancal.generated.prototype import casadi_model as _package
from mancal.model.prototype_map import THESIS_PARAMETERS, package_entries

PARAMETERS = tuple(THESIS_PARAMETERS)
N_PARAMETERS = len(PARAMETERS)
_MAPPED = ("A", "B", "B_t", "rhs", "rhs_jacobian")


@functools.cache
def _mapped(name):
    fn = _package.function(name)
    p = casadi.SX.sym("p", N_PARAMETERS)
    q = casadi.vertcat(*[casadi.SX(v) if isinstance(v, float) else v
                         for v in package_entries([p[k] for k in range(N_PARAMETERS)])])
    names = fn.name_in()
    syms = [p if n == "p" else casadi.SX.sym(n, *fn.size_in(k)) for k, n in enumerate(names)]
    out = fn.call([q if n == "p" else s for n, s in zip(names, syms)])
    return casadi.Function(name, syms, out, names, fn.name_out())


def functions():
    """All CasADi functions by name."""
    table = {name: _mapped(name) for name in _MAPPED}
    table["sensor_to_bearing"] = _thesis.function("sensor_to_bearing")
    return table


def function(name):
    """One CasADi function by name; see ``functions()`` for the list."""
    table = functions()
    if name not in table:
        raise KeyError(f"no CasADi function {name!r}; available: {', '.join(table)}")
    return table[name]


__all__ = ["PARAMETERS", "N_PARAMETERS", "functions", "function"]
'''


def write_test_package(folder: str | Path, name: str = "prototype-package") -> str:
    """Write the shipped prototype model as a model package in ``folder``.

    A package by the contract built without the generator: ``numpy_model.py`` and
    ``casadi_model.py`` call the shipped generated modules (the prototype's runtime model, see
    the module docstring) with the thesis's packed parameters, the manifest carries the prototype's
    parameter values, weights and names (no per-bearing figures). It is what the tests and
    examples use to exercise the runtime on a model known to 1e-12; a real package comes
    from ``mancal derive --topology FILE --out DIR``.

    Parameters
    ----------
    folder : str or pathlib.Path
        The folder to write into (created if missing).
    name : str
        The package's name in its manifest.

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
    (folder / "numpy_model.py").write_text(_NUMPY_MODEL)
    (folder / "casadi_model.py").write_text(_CASADI_MODEL)
    (folder / "__init__.py").write_text('"""Model package of the shipped prototype (mancal.generated.prototype)."""\n')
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
