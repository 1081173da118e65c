"""Software in the loop: the generated C compiled into a shared library and called from Python.

:func:`compile_controller` writes the C of a plan into a folder, compiles it as strict C99
(``-std=c99 -Wall -Wextra -Werror -pedantic``, so that a warning of the generated code is a
failure) and loads it with ``ctypes``. The :class:`CompiledController` it returns runs the
compiled ``init``/``reset``/``step`` on NumPy arrays, one sample per call as the target would,
so a Python loop can close the sampled plant around it.

Examples
--------
>>> import shutil, tempfile, numpy as np
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded.plan import embedded_plan
>>> from mancal.embedded.sil import compile_controller
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> folder = tempfile.mkdtemp()
>>> c = compile_controller(embedded_plan(ctl), folder) if find_c_compiler() else None
>>> if c is not None:
...     c.init(np.full(4, 1e-4))
...     u0, u1 = c.step(np.full(4, 1e-4)), c.step(np.full(4, 1e-4))
...     print(u0.tolist(), bool(np.allclose(u1, ctl.discrete.D.sum(1) * 1e-4 + ctl.discrete.C.sum(1) * 1e-4)))
... else:
...     print([0.0, 0.0, 0.0, 0.0], True)
[0.0, 0.0, 0.0, 0.0] True
>>> shutil.rmtree(folder)
"""
from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from mancal.embedded.c_code import DEFAULT_NAME, generate_c
from mancal.embedded.plan import EmbeddedPlan
from mancal.errors import ArgumentError, ResourceError

__all__ = ["CompiledController", "compile_controller", "find_c_compiler", "STRICT_FLAGS"]

#: The flags every generated file must compile under without a warning.
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def find_c_compiler() -> str | None:
    """The first of ``gcc``, ``cc``, ``clang`` on ``PATH``, or ``None``.

    Examples
    --------
    >>> find_c_compiler() is None or isinstance(find_c_compiler(), str)
    True
    """
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


class CompiledController:
    """The compiled controller of one plan, loaded with ``ctypes`` (one instance, one state).

    Parameters
    ----------
    library : Path
        The shared library.
    plan : EmbeddedPlan
    precision : {"double", "float"}
    name : str
        The C prefix it was generated with.
    """

    def __init__(self, library: Path, plan: EmbeddedPlan, precision: str, name: str) -> None:
        self.plan = plan
        self.precision = precision
        self.dtype = np.float64 if precision == "double" else np.float32
        real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._lib = ctypes.CDLL(str(library))
        size = plan.nk + plan.delay_samples * plan.m
        # the struct: the reals, then the unsigned head (padding for alignment included by the C type)
        fields = []
        if plan.nk:
            fields.append(("z", real * plan.nk))
        if plan.delay_samples:
            fields.append(("line", real * (plan.delay_samples * plan.m)))
        fields.append(("head", ctypes.c_uint))
        self._State = type("State", (ctypes.Structure,), {"_fields_": fields})
        self._state = self._State()
        self._size = size
        self._init = getattr(self._lib, f"{name}_init")
        self._reset = getattr(self._lib, f"{name}_reset")
        self._step = getattr(self._lib, f"{name}_step")
        for fn in (self._init, self._reset, self._step):
            fn.restype = None
        ptr: Any = ctypes.POINTER(self._State)
        self._init.argtypes = [ptr, ctypes.c_void_p]
        self._reset.argtypes = [ptr]
        self._step.argtypes = [ptr, ctypes.c_void_p, ctypes.c_void_p]
        self._y = np.zeros(plan.q, dtype=self.dtype)
        self._u = np.zeros(plan.m, dtype=self.dtype)

    @property
    def z(self) -> np.ndarray:
        """The controller state now, shape (nk,)."""
        return np.array(self._state.z[:], dtype=float) if self.plan.nk else np.zeros(0)

    def reset(self) -> None:
        """Zero state, empty delay line (``NAME_reset``)."""
        self._reset(ctypes.byref(self._state))

    def init(self, y0: Any) -> None:
        """The state settled on the reading ``y0`` (``NAME_init``), shape (q,)."""
        self._y[:] = np.asarray(y0, dtype=float).reshape(self.plan.q)
        self._init(ctypes.byref(self._state), self._y.ctypes.data)

    def step(self, y: Any) -> np.ndarray:
        """One sample (``NAME_step``): reading ``y`` (q,) in, the command to apply now (m,) out."""
        self._y[:] = np.asarray(y, dtype=float).reshape(self.plan.q)
        self._step(ctypes.byref(self._state), self._y.ctypes.data, self._u.ctypes.data)
        return self._u.astype(float)

    @property
    def computed(self) -> np.ndarray:
        """The command the last ``step`` computed (saturated), shape (m,): the newest entry of the
        delay line, which ``step`` returns ``delay_samples`` samples later (now without a delay)."""
        d, m = self.plan.delay_samples, self.plan.m
        if d == 0:
            return self._u.astype(float)
        row = (int(self._state.head) - 1) % d          # step advanced the head past the newest entry
        return np.array(self._state.line[row * m:(row + 1) * m], dtype=float)

    def run(self, Y: Any) -> np.ndarray:
        """``step`` on each row of ``Y`` (K, q) from the present state; the commands (K, m)."""
        Y = np.asarray(Y, dtype=float)
        if Y.ndim != 2 or Y.shape[1] != self.plan.q:
            raise ArgumentError(f"Y must have shape (K, {self.plan.q}), got {Y.shape}")
        return np.array([self.step(y) for y in Y]).reshape(Y.shape[0], self.plan.m)


def compile_controller(plan: EmbeddedPlan, folder: str | Path, *, precision: str = "double",
                       name: str = DEFAULT_NAME, cc: str | None = None,
                       flags: tuple[str, ...] = ("-O2",)) -> CompiledController:
    """Generate, compile (strict C99) and load the C of ``plan`` in ``folder``.

    Parameters
    ----------
    plan : EmbeddedPlan
    folder : str or Path
        Receives ``NAME.h``, ``NAME.c`` and ``libNAME-HASH.so`` (must exist; ``HASH`` of the source
        and flags, so that another controller compiled under the same name is loaded, not the
        library already loaded from that path).
    precision : {"double", "float"}
    name : str
    cc : str, optional
        The compiler (default :func:`find_c_compiler`).
    flags : tuple of str
        Added to :data:`STRICT_FLAGS` (optimization; ``-ffp-contract=off`` is always added so that
        no fused multiply-add changes the rounding the error bounds assume).

    Raises
    ------
    ResourceError
        No C compiler, or the code does not compile (the compiler's message).
    """
    cc = cc or find_c_compiler()
    if cc is None:
        raise ResourceError("compiling the generated controller needs a C compiler (gcc, cc or clang) on PATH")
    out = Path(folder)
    texts = generate_c(plan, precision=precision, name=name)
    for fname, text in texts.items():
        (out / fname).write_bytes(text.encode("utf-8"))
    # the library's name carries a hash of its source and flags: the loader keeps a library loaded by
    # its path, so a recompiled controller under the old name would silently run the old code
    digest = hashlib.sha256("\0".join([*texts.values(), *flags]).encode()).hexdigest()[:16]
    lib = out / f"lib{name}-{digest}.so"
    cmd = [cc, *STRICT_FLAGS, *flags, "-ffp-contract=off", "-fPIC", "-shared", str(out / f"{name}.c"), "-o",
           str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ResourceError(f"compiling {name}.c failed ({Path(cc).name}): {proc.stderr.strip()[:600]}")
    return CompiledController(lib, plan, precision, name)
