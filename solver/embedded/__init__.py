"""Embedded C code of a designed discrete controller, generated deterministically.

``mancal export c CONTROLLER.json --out DIR`` writes ``DIR/NAME.h`` and ``DIR/NAME.c``: C99 with
fixed-size arrays, no allocation and no library calls, in ``double`` or ``float``; a state
struct, ``NAME_init`` (the settled state on a first reading), ``NAME_reset`` and ``NAME_step``
(readings in, the command to apply now out: the loop's computation delay inside), saturation at
the amplifier's current limit with conditional-integration anti-windup. The contract is
``docs/reference/embedded.rst``.

Modules
-------
:mod:`mancal.embedded.plan`
    The numbers and the rule of one sample (:class:`EmbeddedPlan`), the operation count.
:mod:`mancal.embedded.c_code`
    The C text of a plan.
:mod:`mancal.embedded.files`
    Controller file in, C files out, or ``--check`` that they are current.
:mod:`mancal.embedded.sil`
    The generated code compiled and called through ``ctypes`` (software in the loop).
:mod:`mancal.embedded.in_the_loop`
    The compiled code closing the realistic loop (nonlinear, LTP or LTI plant).

Examples
--------
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded import embedded_plan, generate_c
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> files = generate_c(embedded_plan(ctl), name="pd", version="0")
>>> files == generate_c(embedded_plan(ctl), name="pd", version="0")      # byte-identical on rerun
True
"""
from mancal.embedded.c_code import DEFAULT_NAME, c_literal, check_name, generate_c
from mancal.embedded.files import ExportResult, export_c, read_plan
from mancal.embedded.plan import (EXACT_SETTLED_STATES, PRECISIONS, EmbeddedPlan, embedded_plan, integrating_states,
                                  nonzero_terms, settled_map)
from mancal.embedded.in_the_loop import PlantInterval, simulate_in_the_loop
from mancal.embedded.sil import STRICT_FLAGS, CompiledController, compile_controller, find_c_compiler

__all__ = ["DEFAULT_NAME", "c_literal", "check_name", "generate_c", "ExportResult", "export_c", "read_plan",
           "PRECISIONS", "EXACT_SETTLED_STATES", "EmbeddedPlan", "embedded_plan", "integrating_states", "settled_map",
           "nonzero_terms", "STRICT_FLAGS",
           "CompiledController", "compile_controller", "find_c_compiler", "PlantInterval", "simulate_in_the_loop"]
