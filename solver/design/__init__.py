"""Static state-feedback designs: LQR, LQRd, PD2p, gain structures, the design result type.

``mancal.design`` is both this package and the public function
:func:`mancal.design.dispatch.design`: calling the package calls the function, so
``mancal.design(system, law, ...)`` works whether or not a module of the package was imported
first (importing one binds the name ``mancal.design`` to the package).

Examples
--------
>>> import mancal
>>> import mancal.design.structure  # binds mancal.design to this package
>>> result = mancal.design(mancal.load_system("academic"), "pd2p")
>>> round(result.p, 4), round(result.d, 4)
(-3.6959, -4.3791)
"""
from __future__ import annotations

import sys
import types
from typing import Any


class _CallablePackage(types.ModuleType):
    """The package type of ``mancal.design``: calling it is :func:`mancal.design.dispatch.design`."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from mancal.design.dispatch import design

        return design(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
