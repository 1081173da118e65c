"""The shipped generated model, as the layers above the model reach it.

``mancal.generated`` is the code that ``derive/`` writes from the SymPy derivation of the
prototype's four-pole network: :mod:`~mancal.generated.numpy_model` (NumPy functions that
broadcast over leading axes), :mod:`~mancal.generated.casadi_model` (the CasADi functions the
exact simulation integrates) and :mod:`~mancal.generated.audit` (the derivation's audit,
read without SymPy). Only the model layer imports the generated code; the simulation, the
sweep and the CLI take it from here, so that a change of the generated layout touches one
module.

Examples
--------
>>> from mancal.model.shipped import AUDIT_STATUSES, casadi_model, numpy_model
>>> numpy_model.PARAMETERS[:3]
('a', 'b', 'c')
>>> casadi_model.function("rhs").n_in()
4
>>> "holds" in AUDIT_STATUSES
True
"""
from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING

import mancal.generated as generated
from mancal.generated import numpy_model
from mancal.generated.audit import AUDIT, STATUSES as AUDIT_STATUSES

if TYPE_CHECKING:  # at run time, module __getattr__ below imports it on first access
    from mancal.generated import casadi_model

__all__ = ["numpy_model", "casadi_model", "AUDIT", "AUDIT_STATUSES"]


def __getattr__(name: str) -> ModuleType:
    """``casadi_model``, imported on first access (PEP 562).

    The generated CasADi module imports CasADi at its top; loading it here on first use keeps
    CasADi out of the commands that evaluate the model with NumPy only (``mancal model``).
    """
    if name == "casadi_model":
        return importlib.import_module(f"{generated.__name__}.casadi_model")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
