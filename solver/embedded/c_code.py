"""C99 text of an :class:`~mancal.embedded.plan.EmbeddedPlan`: a header and a source file.

The code is straight-line: every sum of the plan is unrolled with its coefficients as literals,
exact zeros skipped, ``+-1`` without a multiplication; fixed-size arrays in one state struct,
no allocation, no library call (not even ``libm``: the saturation is two comparisons). The
text depends only on the plan, the precision and the name: no date, no path, numbers printed
by ``repr`` (double, the shortest string that reads back to the same double) or ``%.9g``
(float, enough digits to read back to the same float), so a rerun is byte-identical.

Examples
--------
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded.plan import embedded_plan
>>> from mancal.embedded.c_code import generate_c
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> files = generate_c(embedded_plan(ctl), name="pd")
>>> sorted(files)
['pd.c', 'pd.h']
>>> print(next(ln for ln in files["pd.c"].splitlines() if ln.startswith("    v[0]")))
    v[0] = 217330.0 * s->z[0] - 228485.7 * y[0];
"""
from __future__ import annotations

import re

import numpy as np

import mancal
from mancal.embedded.plan import PRECISIONS, EmbeddedPlan, nonzero_terms
from mancal.errors import ArgumentError, ParameterError

__all__ = ["generate_c", "c_literal", "check_name", "DEFAULT_NAME"]

#: The prefix of the generated files, types and functions unless ``--name`` says otherwise.
DEFAULT_NAME = "mancal_controller"

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,30}\Z")
_FLOAT_MAX = float(np.finfo(np.float32).max)


def check_name(name: str, flag: str = "--name") -> str:
    """Refuse a prefix that is not a C identifier of at most 31 characters (C99's external limit).

    Examples
    --------
    >>> check_name("pd_ctl")
    'pd_ctl'
    >>> check_name("9lives")
    Traceback (most recent call last):
    ...
    mancal.errors.ArgumentError: --name '9lives': must be a C identifier (a letter or _, ...
    """
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise ArgumentError(f"{flag} {name!r}: must be a C identifier (a letter or _, then letters, digits, _; "
                            "at most 31 characters)")
    return name


def c_literal(x: float, precision: str) -> str:
    """A C literal of ``x`` in ``precision`` that reads back to the same number.

    Examples
    --------
    >>> c_literal(0.1, "double"), c_literal(0.1, "float"), c_literal(2.0, "float"), c_literal(1e-5, "double")
    ('0.1', '0.100000001f', '2.0f', '1e-05')
    """
    if precision == "double":
        text = repr(float(x))
        return text if any(ch in text for ch in ".e") else text + ".0"
    text = "%.9g" % float(np.float32(x))
    if not any(ch in text for ch in ".e"):
        text += ".0"
    return text + "f"


def _comment(text: str) -> str:
    # names come from a file: keep them printable and unable to close the comment
    return "".join(ch if " " <= ch <= "~" else "?" for ch in str(text)).replace("*/", "* /")


def _sum(terms: list[tuple[float, str]], precision: str) -> str:
    """``c0 * x0 + c1 * x1 ...`` left to right (the summation order of the error bound)."""
    if not terms:
        return c_literal(0.0, precision)
    parts = []
    for k, (c, x) in enumerate(terms):
        mag = abs(c)
        prod = x if mag == 1.0 else f"{c_literal(mag, precision)} * {x}"
        if k == 0:
            parts.append(prod if c > 0 else f"-{prod}")
        else:
            parts.append(f"{'+' if c > 0 else '-'} {prod}")
    sep = "\n        " if len(parts) > 4 else " "
    return sep.join(parts)


def _row(coef_z: np.ndarray | None, coef_y: np.ndarray | None, precision: str, z: str = "s->z",
         y: str = "y") -> str:
    terms = []
    if coef_z is not None:
        terms += [(c, f"{z}[{j}]") for j, c in nonzero_terms(coef_z)]
    if coef_y is not None:
        terms += [(c, f"{y}[{j}]") for j, c in nonzero_terms(coef_y)]
    return _sum(terms, precision)


def _check_float_range(plan: EmbeddedPlan) -> None:
    for key in "ABCDS":
        M = getattr(plan, key)
        if M.size and float(np.max(np.abs(M))) > _FLOAT_MAX:
            raise ParameterError(f"{plan.source_name}: discrete {key if key != 'S' else 'settled map'} has entries "
                                 f"of {float(np.max(np.abs(M))):.3g}, beyond float's range: use --precision double")
    if plan.command_limit is not None and plan.command_limit > _FLOAT_MAX:
        raise ParameterError(f"{plan.source_name}: the command limit {plan.command_limit:.3g} is beyond float's "
                             "range: use --precision double")


def _header(plan: EmbeddedPlan, precision: str, name: str, version: str) -> str:
    N = name.upper()
    ops, ops0 = plan.operations, plan.init_operations
    d = plan.delay_samples
    lim = plan.command_limit
    start = f"call {name}_init with the first reading" if plan.initial_state == "settled" else f"call {name}_reset"
    lines = [
        f"/* {name}.h: a discrete controller, generated by mancal {_comment(version)} (mancal export c).",
        " * Do not edit: regenerate it from the controller file (mancal export c ... --check tells when stale).",
        " *",
        f" * Source: {_comment(plan.source_name)}",
        f" *   sha256 {plan.source_sha256}",
        f" * System: {_comment(plan.system) or '(not named)'}",
        f" * Arithmetic: {precision}",
        f" * Sample time: Ts = {c_literal(plan.Ts, 'double')} s; computation delay: {d} sample(s): the command",
        f" *   computed from the reading at t_k is applied from t_(k+{d}).",
        f" * States: {plan.nk}; the design assumed the {plan.initial_state} initial state ({start}).",
        " * Inputs y (sensor readings), in this order:",
        *[f" *   y[{j}]  {_comment(n)}  [{_comment(u)}]" for j, (n, u) in enumerate(zip(plan.input_names,
                                                                                         plan.input_units))],
        " * Outputs u (coil current commands), in this order:",
        *[f" *   u[{j}]  {_comment(n)}  [{_comment(u)}]" for j, (n, u) in enumerate(zip(plan.output_names,
                                                                                         plan.output_units))],
    ]
    if lim is None:
        lines.append(" * Saturation: none (the loop's amplifier has no current limit).")
    else:
        lines += [f" * Saturation: each command is clipped to [-{c_literal(lim, 'double')}, "
                  f"{c_literal(lim, 'double')}] (amplifier current limit / gain).",
                  " * Anti-windup: conditional integration of the integrating states "
                  f"({', '.join(f'z[{i}]' for i in plan.integrators) or 'none in this controller'}):",
                  " *   an increment that would deepen the saturation is skipped; the other states run linear."]
    lines += [
        f" * Operations per step: {ops['mul']} multiplications, {ops['add']} additions, {ops['cmp']} comparisons"
        f" (init: {ops0['mul']} multiplications, {ops0['add']} additions).",
        " */",
        f"#ifndef {N}_H",
        f"#define {N}_H",
        "",
        f"typedef {precision} {name}_real;",
        "",
        f"#define {N}_TS {c_literal(plan.Ts, 'double')}  /* s */",
        f"#define {N}_Q {plan.q}  /* sensor readings */",
        f"#define {N}_M {plan.m}  /* commands */",
        f"#define {N}_NK {plan.nk}  /* controller states */",
        f"#define {N}_DELAY_SAMPLES {d}",
    ]
    if lim is not None:
        lines.append(f"#define {N}_COMMAND_LIMIT {c_literal(lim, precision)}")
    lines += [
        f"#define {N}_OPS_MUL {ops['mul']}",
        f"#define {N}_OPS_ADD {ops['add']}",
        f"#define {N}_OPS_CMP {ops['cmp']}",
        "",
        "typedef struct {",
    ]
    if plan.nk:
        lines.append(f"    {name}_real z[{N}_NK];  /* controller state */")
    if d:
        lines.append(f"    {name}_real line[{N}_DELAY_SAMPLES][{N}_M];  /* commands on their way (saturated) */")
    lines += [
        "    unsigned int head;  /* oldest entry of line */",
        f"}} {name}_state;",
        "",
        "/* Zero state, empty delay line. */",
        f"void {name}_reset({name}_state *s);",
        "/* The state settled on a constant reading y0 (the fixed point of the state recursion over the",
        " * states that have one, integrators at zero), empty delay line. */",
        f"void {name}_init({name}_state *s, const {name}_real y0[{N}_Q]);",
        "/* One sample: the readings y at t_k in; u out, the command to apply from t_k on (computed",
        f" * {d} sample(s) ago; zero until the first one arrives). */",
        f"void {name}_step({name}_state *s, const {name}_real y[{N}_Q], {name}_real u[{N}_M]);",
        "",
        f"#endif /* {N}_H */",
        "",
    ]
    return "\n".join(lines)


def _reset_body(plan: EmbeddedPlan, precision: str) -> list[str]:
    zero = c_literal(0.0, precision)
    out = [f"    s->z[{i}] = {zero};" for i in range(plan.nk)]
    out += [f"    s->line[{k}][{j}] = {zero};" for k in range(plan.delay_samples) for j in range(plan.m)]
    out.append("    s->head = 0u;")
    return out


def _step_body(plan: EmbeddedPlan, precision: str, name: str) -> list[str]:
    N = name.upper()
    lim = plan.command_limit
    clamp = lim is not None and bool(plan.integrators)
    zero = c_literal(0.0, precision)
    out = [f"    {name}_real v[{N}_M];"]
    if clamp:
        out.append(f"    {name}_real e[{N}_M];")
    if plan.nk:
        out.append(f"    {name}_real zn[{N}_NK];")
    out.append("")
    out.append("    /* the command from the state and the reading of this sample */")
    out += [f"    v[{i}] = {_row(plan.C[i], plan.D[i], precision)};" for i in range(plan.m)]
    if lim is not None:
        out.append("")
        out.append("    /* saturation at the amplifier's limit; e: by how much the command exceeds it */")
        for i in range(plan.m):
            L = f"{N}_COMMAND_LIMIT"
            if clamp:
                out += [f"    if (v[{i}] > {L}) {{ e[{i}] = v[{i}] - {L}; v[{i}] = {L}; }}",
                        f"    else if (v[{i}] < -{L}) {{ e[{i}] = v[{i}] + {L}; v[{i}] = -{L}; }}",
                        f"    else {{ e[{i}] = {zero}; }}"]
            else:
                out += [f"    if (v[{i}] > {L}) {{ v[{i}] = {L}; }}",
                        f"    else if (v[{i}] < -{L}) {{ v[{i}] = -{L}; }}"]
    if plan.nk:
        out.append("")
        out.append("    /* the next state (from the old one: zn first) */")
        for i in range(plan.nk):
            if i not in plan.integrators:
                out.append(f"    zn[{i}] = {_row(plan.A[i], plan.B[i], precision)};")
                continue
            inc = _row(None, plan.B[i], precision)
            if not clamp:
                out.append(f"    zn[{i}] = s->z[{i}] + ({inc});")
                continue
            grad = _sum([(c, f"e[{j}]") for j, c in nonzero_terms(plan.C[:, i])], precision)
            out += ["    {",
                    f"        const {name}_real inc = {inc};",
                    f"        const {name}_real push = {grad};",
                    "        /* conditional integration: skip an increment that deepens the saturation */",
                    f"        zn[{i}] = (inc * push > {zero}) ? s->z[{i}] : s->z[{i}] + inc;",
                    "    }"]
        out += [f"    s->z[{i}] = zn[{i}];" for i in range(plan.nk)]
    out.append("")
    d = plan.delay_samples
    if d == 0:
        out.append("    /* no computation delay: the command applies now */")
        out += [f"    u[{i}] = v[{i}];" for i in range(plan.m)]
    else:
        out.append(f"    /* the delay line: out goes the command of {d} sample(s) ago, in the new one */")
        row = "0" if d == 1 else "s->head"
        for i in range(plan.m):
            out += [f"    u[{i}] = s->line[{row}][{i}];", f"    s->line[{row}][{i}] = v[{i}];"]
        if d > 1:
            out.append(f"    if (++s->head == {N}_DELAY_SAMPLES) {{ s->head = 0u; }}")
    return out


def _source(plan: EmbeddedPlan, precision: str, name: str, version: str) -> str:
    N = name.upper()
    lines = [
        f"/* {name}.c: generated by mancal {_comment(version)} from {_comment(plan.source_name)}",
        f" * (sha256 {plan.source_sha256}); see {name}.h. Do not edit. */",
        f'#include "{name}.h"',
        "",
        f"void {name}_reset({name}_state *s)",
        "{",
        *_reset_body(plan, precision),
        "}",
        "",
        f"void {name}_init({name}_state *s, const {name}_real y0[{N}_Q])",
        "{",
        f"    {name}_reset(s);",
    ]
    for i in range(plan.nk):
        if nonzero_terms(plan.S[i]):
            lines.append(f"    s->z[{i}] = {_row(None, plan.S[i], precision, y='y0')};")
    if not any(nonzero_terms(plan.S[i]) for i in range(plan.nk)):
        lines.append("    (void)y0;  /* no state with a fixed point to settle */")
    body = _step_body(plan, precision, name)
    if not any("y[" in ln for ln in body):
        body.insert(0, "    (void)y;  /* the command does not depend on the reading */")
    lines += [
        "}",
        "",
        f"void {name}_step({name}_state *s, const {name}_real y[{N}_Q], {name}_real u[{N}_M])",
        "{",
        *body,
        "}",
        "",
    ]
    return "\n".join(lines)


def generate_c(plan: EmbeddedPlan, *, precision: str = "double", name: str = DEFAULT_NAME,
               version: str | None = None) -> dict[str, str]:
    """The C99 header and source of ``plan``: ``{"NAME.h": text, "NAME.c": text}``.

    Parameters
    ----------
    plan : EmbeddedPlan
    precision : {"double", "float"}
        The arithmetic of the generated code (coefficients rounded to it once, at generation).
    name : str
        Prefix of the files, the type ``NAME_state`` and the functions ``NAME_init``,
        ``NAME_reset``, ``NAME_step`` (a C identifier).
    version : str, optional
        The mancal version written into the header (default: this one).

    Raises
    ------
    ArgumentError
        An unknown precision or a name that is not a C identifier.
    ParameterError
        ``float`` with a coefficient beyond float's range.

    Examples
    --------
    >>> from mancal.loop.controller import Controller
    >>> from mancal.embedded.plan import embedded_plan
    >>> files = generate_c(embedded_plan(Controller(A=[[-1e4]], B=[[1e4]], C=[[2.0]], D=[[3.0]])), name="c1",
    ...                    precision="float", version="0")
    >>> [ln for ln in files["c1.c"].splitlines() if ln.startswith("    v[0]")]
    ['    v[0] = 2.0f * s->z[0] + 3.0f * y[0];']
    """
    if precision not in PRECISIONS:
        raise ArgumentError(f"--precision {precision!r}: must be one of {', '.join(PRECISIONS)}")
    check_name(name)
    if version is None:
        version = mancal.__version__
    if precision == "float":
        _check_float_range(plan)
    return {f"{name}.h": _header(plan, precision, name, version), f"{name}.c": _source(plan, precision, name, version)}
