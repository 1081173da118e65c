"""The shipped generated model, as the layers above the model reach it.

``mancal.generated`` is the code that ``derive/`` writes. The thesis pipeline's SymPy derivation
of the prototype's four-pole network gives :mod:`~mancal.generated.numpy_model` (NumPy
functions that broadcast over leading axes, of the packed thesis-named parameters),
:mod:`~mancal.generated.casadi_model` (their CasADi twins) and :mod:`~mancal.generated.audit`
(the derivation's audit, read without SymPy): the reference the audit and the regression tests
check. The general pipeline's model package of the shipped machine file ``thesis.toml`` is
``mancal.generated.prototype`` (:data:`prototype_numpy_model`, ``prototype_casadi_model`` and
the folder :data:`PROTOTYPE_PACKAGE` with its ``manifest.json``): the prototype's runtime
model, reached through :mod:`mancal.model.prototype_map`. Only the model layer imports the
generated code; the simulation, the sweep and the CLI take it from here, so that a change of
the generated layout touches one module.

Examples
--------
>>> from mancal.model.shipped import AUDIT_STATUSES, casadi_model, numpy_model
>>> numpy_model.PARAMETERS[:3]
('a', 'b', 'c')
>>> casadi_model.function("rhs").n_in()
4
>>> "holds" in AUDIT_STATUSES
True
>>> prototype_numpy_model.PARAMETERS[:2], (PROTOTYPE_PACKAGE / "manifest.json").is_file()
(('rotor.mass', 'rotor.I_xx'), True)
"""
from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import mancal.generated as generated
import mancal.generated.prototype as prototype_package
from mancal.generated import numpy_model
from mancal.generated.audit import AUDIT, STATUSES as AUDIT_STATUSES
from mancal.generated.prototype import numpy_model as prototype_numpy_model

if TYPE_CHECKING:  # at run time, module __getattr__ below imports them on first access
    from mancal.generated import casadi_model
    from mancal.generated.prototype import casadi_model as prototype_casadi_model

__all__ = ["numpy_model", "casadi_model", "AUDIT", "AUDIT_STATUSES", "prototype_numpy_model",
           "prototype_casadi_model", "PROTOTYPE_PACKAGE"]

#: Folder of the prototype's model package (``manifest.json``, ``numpy_model.py``, ``casadi_model.py``).
PROTOTYPE_PACKAGE: Path = Path(prototype_package.__file__).resolve().parent

_LAZY = {"casadi_model": f"{generated.__name__}.casadi_model",
         "prototype_casadi_model": f"{prototype_package.__name__}.casadi_model"}


def __getattr__(name: str) -> ModuleType:
    """``casadi_model`` and ``prototype_casadi_model``, imported on first access (PEP 562).

    The generated CasADi modules import CasADi at their top; loading them here on first use keeps
    CasADi out of the commands that evaluate the model with NumPy only (``mancal model``).
    """
    if name in _LAZY:
        return importlib.import_module(_LAZY[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
