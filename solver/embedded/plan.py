"""What the embedded controller computes each sample: the numbers and the rule, before any C.

An :class:`EmbeddedPlan` holds everything the generated code needs from a controller with a
discrete realization (:class:`mancal.loop.controller.Controller`): the matrices
``(A, B, C, D)``, the settled-initialization map ``S`` (``z0 = S y0``), the command limit, the
integrating states, the delay, the channels and their units, and the operation count of one
sample. :mod:`mancal.embedded.c_code` only prints it.

The rule of one sample ``k`` (reading ``y_k``)::

    v_k = C z_k + D y_k                                   (the command computed now)
    s_k = clip(v_k, -L, L),  e_k = v_k - s_k              (L = I_max / g_a, if limited)
    z_{k+1} = A z_k + B y_k, except integrating states i frozen where (B y_k)_i (C' e_k)_i > 0
    u_k = s_{k-d}  (zero for k < d)                        (the command applied at t_k)

* The delay ``d`` is the loop's computation delay (:class:`mancal.loop.elements.DigitalSpec`):
  the command computed from the sample at ``t_k`` is applied from ``t_{k+d}``, exactly as
  :func:`mancal.simulation.realistic.simulate_realistic` and :mod:`mancal.loop.sampled` model
  it. The code holds the ``d`` commands on their way and returns, at each sample, the one to
  latch now, so the firmware writes it to the amplifiers at the sample instant.
* Saturation: the realistic loop clips the amplifier's reference ``g_a u`` to
  ``[-I_max, I_max]``; clipping the command to ``L = I_max / g_a`` before it leaves the
  controller gives the same reference, so the saturated command is what the amplifier really
  follows, and is what the anti-windup sees.
* Anti-windup by conditional integration (clamping) of the integrating states: the states
  whose row of ``I - A`` is exactly zero, the rule :func:`mancal.loop.controller.settled_state`
  uses for "only integrates" (``z_i <- z_i + (B y)_i``). Their increment is skipped in a sample
  where it would deepen the saturation, i.e. where it has the sign of
  ``(C' e)_i = d/dz_i (|e|^2 / 2)``. Why this rule and not back-calculation: it needs no
  tracking gain to tune (back-calculation's ``z += L_aw (s - v)`` does, and a poor one changes
  the loop when the limit is not reached), it leaves the controller exactly linear whenever the
  command is inside the limit, and it costs comparisons, not multiplications, on the target.
  The other states (derivative filters, lead-lag blocks with a fixed point) follow their
  linear recursion: a Schur-stable filter driven by bounded readings stays bounded whatever
  the actuator does, so it cannot wind up, and freezing it would corrupt the derivative the
  loop needs when it leaves the limit.
* Initialization: ``z_0 = S y_0`` with ``settled_state(A, B, y0) = S y0``: the settled state
  is linear in the reading, so the target multiplies by ``S`` (:func:`settled_map`, solved
  exactly) instead of solving ``(I - A) z = B y0``. The delay line starts at zero, as in the
  Python loop.

Examples
--------
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded.plan import embedded_plan
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> plan = embedded_plan(ctl)
>>> plan.nk, plan.q, plan.m, plan.delay_samples, plan.integrators, plan.command_limit
(4, 4, 4, 1, (), None)
>>> plan.operations
{'mul': 16, 'add': 8, 'cmp': 0}
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.jsonable import to_jsonable
from mancal.loop.controller import Controller, settled_state

__all__ = ["EmbeddedPlan", "embedded_plan", "integrating_states", "settled_map", "nonzero_terms", "PRECISIONS",
           "EXACT_SETTLED_STATES"]

#: The C floating types the generator writes.
PRECISIONS: tuple[str, ...] = ("double", "float")


def integrating_states(A: Any) -> tuple[int, ...]:
    """The states of a discrete realization that only integrate: their row of ``I - A`` is zero.

    The same test as :func:`mancal.loop.controller.settled_state` (exactly zero, so that a
    filter pole at ``1 - 1e-12`` is a filter, not an integrator).

    Parameters
    ----------
    A : array_like, shape (nk, nk)

    Returns
    -------
    tuple of int
        Indices, ascending.

    Examples
    --------
    >>> integrating_states([[0.5, 0.0], [0.0, 1.0]])
    (1,)
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    if A.size == 0:
        return ()
    M = np.eye(A.shape[0]) - A
    return tuple(int(i) for i in np.flatnonzero(~np.any(np.abs(M) > 0, axis=1)))


#: Up to this many states the settled map is solved in exact rational arithmetic (a 24-state
#: controller takes about 0.3 s); above it by least squares, whose last bits may differ between
#: LAPACK builds.
EXACT_SETTLED_STATES = 32


def _solve_exact(M: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """``M X = R`` in exact rational arithmetic (Gauss-Jordan), rounded once to doubles; ``None``
    when ``M`` is singular."""
    n = M.shape[0]
    rows = [[Fraction(float(x)) for x in M[i]] + [Fraction(float(x)) for x in R[i]] for i in range(n)]
    for c in range(n):
        p = next((r for r in range(c, n) if rows[r][c] != 0), None)
        if p is None:
            return None
        rows[c], rows[p] = rows[p], rows[c]
        pivot = rows[c]
        for r in range(n):
            if r != c and rows[r][c] != 0:
                f = rows[r][c] / pivot[c]
                rows[r] = [x - f * y for x, y in zip(rows[r], pivot)]
    return np.array([[float(rows[i][n + j] / rows[i][i]) for j in range(R.shape[1])] for i in range(n)],
                    dtype=float).reshape(n, R.shape[1])


def settled_map(A: Any, B: Any) -> np.ndarray:
    """``S`` with ``settled_state(A, B, y0) = S y0``: the settled state is linear in the reading.

    The same fixed point as :func:`mancal.loop.controller.settled_state` (``(I - A) z = B y0``
    over the states that have one, :func:`integrating_states` at zero), solved in exact
    rational arithmetic and rounded once, so that the generated code's digits do not depend on
    the machine's LAPACK (``--check`` must agree everywhere). A singular fixed-point system, or
    one above :data:`EXACT_SETTLED_STATES` states, falls back to ``settled_state`` itself.

    Parameters
    ----------
    A : array_like, shape (nk, nk)
    B : array_like, shape (nk, q)

    Returns
    -------
    ndarray, shape (nk, q)

    Examples
    --------
    >>> settled_map([[0.5, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]).tolist()
    [[2.0, 0.0], [0.0, 0.0]]
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    nk = A.shape[0] if A.size else 0
    q = B.shape[1] if B.ndim == 2 else 0
    S = np.zeros((nk, q))
    if nk == 0 or q == 0:
        return S
    integ = set(integrating_states(A))
    rows = [i for i in range(nk) if i not in integ]
    X = None
    if rows and len(rows) <= EXACT_SETTLED_STATES:
        X = _solve_exact((np.eye(nk) - A)[np.ix_(rows, rows)], B[rows])
    if X is None:
        return settled_state(A, B, np.eye(q), discrete=True).reshape(nk, q)
    S[rows] = X
    return S


def nonzero_terms(row: np.ndarray) -> list[tuple[int, float]]:
    """``(column, coefficient)`` of the non-zero entries of a row, in column order.

    Examples
    --------
    >>> nonzero_terms(np.array([0.0, -2.5, 0.0, 1.0]))
    [(1, -2.5), (3, 1.0)]
    """
    return [(int(j), float(c)) for j, c in enumerate(np.asarray(row, dtype=float)) if c != 0.0]


def _sum_ops(n_terms: int, n_unit: int) -> tuple[int, int]:
    """Multiplications and additions of a sum of ``n_terms`` products, ``n_unit`` of them by +-1."""
    return n_terms - n_unit, max(n_terms - 1, 0)


@dataclass(frozen=True, eq=False)
class EmbeddedPlan:
    """The embedded controller of one controller file (module docstring: the rule).

    Attributes
    ----------
    Ts : float
        Sampling period in s.
    delay_samples : int
        Computation delay ``d`` in samples.
    A, B, C, D : ndarray, shapes (nk, nk), (nk, q), (m, nk), (m, q)
        The discrete realization.
    S : ndarray, shape (nk, q)
        Settled initialization ``z0 = S y0``.
    integrators : tuple of int
        Integrating states (clamped by the anti-windup).
    command_limit : float or None
        ``L = I_max / g_a`` in command units (A when ``g_a = 1``); ``None``: no saturation.
    input_names, input_units : tuple of str, length q
    output_names, output_units : tuple of str, length m
    initial_state : str
        What the design assumed: ``"settled"`` (call ``init`` with the first reading) or
        ``"zero"`` (call ``reset``).
    system : str
    source_sha256 : str
        Of the controller file's bytes (of its JSON form when built from an object).
    source_name : str
        The file's name (no folder), or ``"<controller>"``.
    """

    Ts: float
    delay_samples: int
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    integrators: tuple[int, ...]
    command_limit: float | None
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    initial_state: str
    system: str
    source_sha256: str
    source_name: str

    @property
    def nk(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def q(self) -> int:
        """Number of sensor readings (inputs)."""
        return self.D.shape[1]

    @property
    def m(self) -> int:
        """Number of commands (outputs)."""
        return self.D.shape[0]

    @property
    def operations(self) -> dict[str, int]:
        """Floating-point operations of one ``step``: multiplications, additions, comparisons.

        Counted on the code as written: exact zeros are skipped, a coefficient of +-1 costs no
        multiplication; the delay line is copies only.
        """
        mul = add = cmp = 0
        for i in range(self.m):
            terms = nonzero_terms(self.C[i]) + nonzero_terms(self.D[i])
            a, b = _sum_ops(len(terms), sum(abs(c) == 1.0 for _, c in terms))
            mul, add = mul + a, add + b
        if self.command_limit is not None:
            cmp += 2 * self.m                       # v > L, v < -L
            if self.integrators:
                add += self.m                       # the excess e = v -+ L (zero inside: no operation)
        for i in range(self.nk):
            if i in self.integrators:
                terms = nonzero_terms(self.B[i])
                a, b = _sum_ops(len(terms), sum(abs(c) == 1.0 for _, c in terms))
                mul, add = mul + a, add + b + 1     # the increment, then z_i + increment
                if self.command_limit is not None:
                    g = nonzero_terms(self.C[:, i])
                    a, b = _sum_ops(len(g), sum(abs(c) == 1.0 for _, c in g))
                    mul, add, cmp = mul + a + 1, add + b, cmp + 1   # (C' e)_i, its product with the increment
            else:
                terms = nonzero_terms(self.A[i]) + nonzero_terms(self.B[i])
                a, b = _sum_ops(len(terms), sum(abs(c) == 1.0 for _, c in terms))
                mul, add = mul + a, add + b
        return {"mul": mul, "add": add, "cmp": cmp}

    @property
    def init_operations(self) -> dict[str, int]:
        """Multiplications and additions of ``init`` (``z0 = S y0``)."""
        mul = add = 0
        for i in range(self.nk):
            terms = nonzero_terms(self.S[i])
            a, b = _sum_ops(len(terms), sum(abs(c) == 1.0 for _, c in terms))
            mul, add = mul + a, add + b
        return {"mul": mul, "add": add}


def _units(controller: Controller) -> tuple[tuple[str, ...], tuple[str, ...]]:
    gs = controller.loop.sensor.gain
    ga = controller.loop.amplifier.gain
    unit_in = "m" if gs == 1.0 else f"sensor units ({gs!r} per m)"
    unit_out = "A" if ga == 1.0 else f"command units ({ga!r} A each)"
    return (unit_in,) * controller.q, (unit_out,) * controller.m


def embedded_plan(controller: Controller, *, source_bytes: bytes | None = None,
                  source_name: str = "<controller>") -> EmbeddedPlan:
    """The :class:`EmbeddedPlan` of a controller's discrete realization.

    Parameters
    ----------
    controller : mancal.loop.controller.Controller
        With a discrete realization (a sampled loop).
    source_bytes : bytes, optional
        The controller file as read (hashed into the header); default its JSON form, as
        :meth:`Controller.write` writes it.
    source_name : str
        The file's name, for the header.

    Raises
    ------
    ArgumentError
        ``controller`` is not a Controller.
    ParameterError
        The controller has no discrete realization (a continuous loop), naming ``source_name``.

    Examples
    --------
    >>> from mancal.loop.controller import Controller
    >>> from mancal.loop.elements import LoopSpec
    >>> from mancal.embedded.plan import embedded_plan
    >>> embedded_plan(Controller(A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[3.0]], loop=LoopSpec(digital=None)))
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: <controller>: no discrete realization (loop.digital is null: ...
    """
    if not isinstance(controller, Controller):
        raise ArgumentError(f"controller must be a mancal.loop.controller.Controller, got {type(controller).__name__}")
    dc = controller.discrete
    if dc is None:
        raise ParameterError(f"{source_name}: no discrete realization (loop.digital is null: a continuous "
                             "controller); design it for a sampled loop")
    if source_bytes is None:
        source_bytes = (json.dumps(to_jsonable(controller.to_dict()), indent=1) + "\n").encode()
    amp = controller.loop.amplifier
    limit = None if amp.current_limit is None else float(amp.current_limit) / float(amp.gain)
    units_in, units_out = _units(controller)
    init = controller.results.get("initial_controller_state") or "zero"
    S = settled_map(dc.A, dc.B)
    return EmbeddedPlan(Ts=dc.Ts, delay_samples=dc.delay_samples, A=dc.A.copy(), B=dc.B.copy(), C=dc.C.copy(),
                        D=dc.D.copy(), S=S, integrators=integrating_states(dc.A), command_limit=limit,
                        input_names=controller.input_names, input_units=units_in,
                        output_names=controller.output_names, output_units=units_out,
                        initial_state=str(init), system=controller.system,
                        source_sha256=hashlib.sha256(source_bytes).hexdigest(), source_name=source_name)
