"""One entry point for every design: ``design(system, law, method, ...) -> Design``.

Laws and methods available here:

==============  ===============  ==============================================================
law             method           algorithm
==============  ===============  ==============================================================
``lqr``         ``riccati``      Riccati solution (closed form; ``fixed-point`` is accepted as
                                 a name for a uniform command line)
``lqrd``        ``fixed-point``  Bleuler's fixed point for a given ``x0``
                                 (:mod:`mancal.laws.lqrd`)
``pd2p``        ``fixed-point``  Case II fixed point [6.70-6.71] (:mod:`mancal.laws.pd2p`)
``lqrd``,       ``nlp-reduced``  structured LQR by Newton's method in the gain parameters with
``pd2p``,                        exact adjoint gradients and Hessians
``structured``                   (:mod:`mancal.laws.structured`); the default for these laws
same            ``nlp``          the full-space CasADi/IPOPT NLP (:mod:`mancal.nlp.full_space`)
==============  ===============  ==============================================================

``lqrd`` is the ``decentralized`` structure and ``pd2p`` the ``pd2p`` one; ``structured``
takes any structure (``structure=`` preset name, file or :class:`~mancal.laws.structure.GainStructure`).
The NLP methods take ``criterion`` ``"trace"``, ``"x0"`` or ``"lambda_max"`` (default ``"x0"``
when ``x0`` is given, else ``"trace"``); the fixed points solve one criterion each (lqrd:
``x0``; pd2p: ``trace``).

Every combination returns the same :class:`~mancal.laws.results.Design`. The fixed points'
results get the structured NLPs' certificate (:func:`mancal.laws.structured.attach_certificate`),
so ``optimal`` -- the certificate's verdict -- means the same whatever the method; the LQR gain
is optimal by the Riccati equation.

Methods are functions registered in :data:`METHODS` under ``(law, method)``, called as
``fn(system, x0=..., init=..., tol=..., max_iter=..., **kw) -> Design`` with ``init`` already
resolved to a gain matrix (or ``None``).
"""
from __future__ import annotations

import json
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mancal.laws.cost import check_max_iter, check_tol, check_x0, system_matrices
from mancal.laws.lqr import lqr, lqr_gain
from mancal.laws.lqrd import check_mask, lqrd, mask_structure, pd_mask
from mancal.linalg.lyapunov import UnstableError, check_matrix
from mancal.linalg.stability import is_hurwitz
from mancal.laws.pd2p import pd2p
from mancal.laws.results import Design
from mancal.laws.structured import attach_certificate, design_structured
from mancal.errors import ArgumentError, MancalWarning
from mancal.laws.registry import DEFAULT_METHODS, LAWS, METHOD_NAMES, available_methods

__all__ = ["LAWS", "METHODS", "DEFAULT_METHODS", "design", "resolve_init", "load_gain", "available_methods",
           "sign_convention_hint"]

_PRESET_OF_LAW = {"lqrd": "decentralized", "pd2p": "pd2p"}


def _lqr(system, x0=None, init=None, tol=None, max_iter=None, **kw) -> Design:
    if kw:
        raise ArgumentError(f"lqr takes no options {sorted(kw)}")
    given = [name for name, v in (("init", init), ("tol", tol), ("max_iter", max_iter)) if v is not None]
    if given:
        raise ArgumentError(f"lqr is solved in closed form (Riccati); {', '.join(given)} do(es) not apply")
    t_start = time.perf_counter()
    d = lqr(system, x0=x0)
    # The Riccati gain minimizes every criterion over all gains: optimal by construction.
    return replace(d, optimal=True, suboptimality=0.0, time_s=time.perf_counter() - t_start)


def _certified(d: Design, system, structure, criterion: str, global_check_grid) -> Design:
    return attach_certificate(d, system, structure, criterion, global_check_grid=global_check_grid)


def _lqrd(system, x0=None, init=None, tol=None, max_iter=None, mask=None, criterion=None, global_check_grid=None,
          **kw) -> Design:
    if criterion not in (None, "x0"):
        raise ArgumentError(f"the lqrd fixed point minimizes x0'P x0 only (criterion x0), not {criterion!r}; "
                         "use method nlp-reduced for other criteria")
    if kw:
        raise ArgumentError(f"lqrd fixed-point takes no options {sorted(kw)}")
    if x0 is None:
        raise ArgumentError("lqrd needs an initial state x0 (its gain depends on x0; e.g. --x0 1e-4,1e-4,0,0)")
    args: dict[str, Any] = {"mask": mask, "init": init, "tol": tol}
    if max_iter is not None:
        args["max_iter"] = max_iter
    d = lqrd(system, x0, **args)
    A, B, _, _ = system_matrices(system)
    n, m = B.shape
    S = pd_mask(n, m) if mask is None else check_mask(mask, m, n)
    return _certified(d, system, mask_structure(S), "x0", global_check_grid)


def _pd2p(system, x0=None, init=None, tol=None, max_iter=None, criterion=None, global_check_grid=None,
          **kw) -> Design:
    if criterion not in (None, "trace"):
        raise ArgumentError(f"the pd2p fixed point solves Case II (criterion trace) only, not {criterion!r}; "
                         "use method nlp-reduced (Case I is criterion x0)")
    if kw:
        raise ArgumentError(f"pd2p fixed-point takes no options {sorted(kw)}")
    args: dict[str, Any] = {"init": init, "tol": tol, "x0": x0}
    if max_iter is not None:
        args["max_iter"] = max_iter
    return _certified(pd2p(system, **args), system, "pd2p", "trace", global_check_grid)


def _structured(law: str, method: str) -> Callable[..., Any]:
    def run(system, x0=None, init=None, tol=None, max_iter=None, structure=None, criterion=None, W=None,
            global_check_grid=None, **kw) -> Design:
        if kw:
            raise ArgumentError(f"{law} {method} takes no options {sorted(kw)}")
        if law in _PRESET_OF_LAW:
            if structure is not None:
                raise ArgumentError(f"law {law} is the {_PRESET_OF_LAW[law]!r} structure; use law structured "
                                 "to give another structure")
            structure = _PRESET_OF_LAW[law]
        elif structure is None:
            raise ArgumentError("law structured needs a structure (a preset: full, decentralized, pd2p, "
                             "diagonal-blocks; or a .json/.npy/.csv file)")
        if criterion is None:
            criterion = "x0" if x0 is not None else "trace"
        args: dict[str, Any] = {"criterion": criterion, "method": method, "x0": x0, "W": W, "init": init,
                                "global_check_grid": global_check_grid}
        if tol is not None:
            args["tol"] = tol
        if max_iter is not None:
            args["max_iter"] = max_iter
        d = design_structured(system, structure, **args)
        return replace(d, law=law) if law != "structured" else d

    return run


#: ``(law, method) -> function``, one for each pair of :data:`mancal.laws.registry.METHOD_NAMES`.
METHODS: dict[tuple[str, str], Callable[..., Any]] = {
    (law, m): _structured(law, m) if m in ("nlp-reduced", "nlp") else {"lqr": _lqr, "lqrd": _lqrd, "pd2p": _pd2p}[law]
    for (law, m) in METHOD_NAMES
}


def load_gain(path: str | Path, shape: tuple[int, int] | None = None, name: str | None = None) -> np.ndarray:
    """Read a gain matrix from ``.npy``, ``.csv`` (comma separated) or ``.json``.

    A JSON file holds a nested list, or an object with key ``"F"`` such as the output of
    ``mancal design --json``.

    Parameters
    ----------
    path : str or Path
        The gain file; the suffix (``.npy``, ``.csv``, ``.json``) says how to read it.
    shape : (m, n), optional
        Required shape.
    name : str, optional
        What the gain is, for error messages (default ``"init gain in <file>"``).

    Returns
    -------
    ndarray, shape (m, n)
        The gain of ``u = F x`` (input units per state unit), finite.

    Raises
    ------
    ValueError
        Missing file, unknown suffix, unreadable content, wrong shape or non-finite entries.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "gain.json"
    ...     _ = path.write_text(json.dumps({"F": [[-4, 0, -4.5, 0], [0, -4, 0, -4.5]]}))
    ...     load_gain(path, shape=(2, 4))
    array([[-4. ,  0. , -4.5,  0. ],
           [ 0. , -4. ,  0. , -4.5]])
    """
    path = Path(path)
    label = name or f"init gain in {path.name}"
    if not path.is_file():
        raise ArgumentError(f"{label}: no such file {str(path)!r} (gain file not found)")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            F = np.load(path, allow_pickle=False)
        elif suffix == ".csv":
            F = np.loadtxt(path, delimiter=",", ndmin=2)
        elif suffix == ".json":
            data = json.loads(path.read_text())
            if isinstance(data, dict):
                if "F" not in data:
                    raise ArgumentError("the JSON object has no key 'F'")
                data = data["F"]
            F = np.asarray(data, dtype=float)
        else:
            raise ArgumentError(f"the file must be .npy, .csv or .json, got {path.name!r}")
    except (OSError, ValueError, TypeError) as exc:
        raise ArgumentError(f"{label}: cannot read {str(path)!r}: {exc}") from None
    return check_matrix(F, label, shape)


def sign_convention_hint(system, F) -> str:
    """A sentence when ``F`` does not stabilize but ``-F`` does: the gain is probably ``K`` of ``u = -K x``.

    mancal's gains act as ``u = F x``; ``control.lqr`` and MATLAB's ``lqr`` return ``K`` for
    ``u = -K x``, so their gain must be passed as ``F = -K``.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant ``x' = A x + B u`` (``n`` states, ``m`` inputs) and the cost weights ``Q``
        (shape (n, n)) and ``R`` (shape (m, m)) of ``int x' Q x + u' R u dt``.
    F : array_like, shape (m, n)
        The gain as given (``u = F x``).

    Returns
    -------
    str
        ``""`` when ``F`` stabilizes or ``-F`` does not either.

    Examples
    --------
    >>> import mancal
    >>> system = mancal.load_system("academic")
    >>> K = -mancal.design(system, "lqr").F          # what control.lqr returns
    >>> sign_convention_hint(system, K).startswith("-F stabilizes")
    True
    >>> sign_convention_hint(system, -K)
    ''
    """
    A, B, _, _ = system_matrices(system)
    F = np.asarray(F, dtype=float)
    if is_hurwitz(A + B @ F) or not is_hurwitz(A - B @ F):
        return ""
    return ("-F stabilizes: mancal's convention is u = F x (F = -K for the K of u = -K x that control.lqr "
            "and MATLAB's lqr return); negate the gain")


def resolve_init(system, law: str, init, x0=None) -> np.ndarray | None:
    """Turn ``init`` into a gain matrix.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        The plant and weights (``n`` states, ``m`` inputs).
    law : str
        The design law the gain starts (``"lqrd"`` reads ``"decentralized"`` differently).
    init : None, "lqr", "decentralized", path, or array_like (m, n)
        ``"lqr"``: the LQR gain. ``"decentralized"``: for ``lqrd``, the LQR gain restricted
        to the PD pattern (must stabilize); for the other laws, the LQRd gain for ``x0``
        (as the thesis starts PD2p from ``F_D``). A path: :func:`load_gain`.
    x0 : array_like, shape (n,), optional
        Initial state of the LQRd start (``"decentralized"`` for a law other than ``lqrd``).

    Returns
    -------
    ndarray, shape (m, n) or None
        The starting gain of ``u = F x``; ``None`` when ``init`` is ``None`` (the law's default).

    Raises
    ------
    ArgumentError
        ``"decentralized"`` without ``x0``, or its LQRd design failed; an unreadable gain.
    UnstableError
        ``"decentralized"`` for ``lqrd``: the restricted LQR gain does not stabilize.

    Examples
    --------
    >>> import mancal
    >>> system = mancal.load_system("academic")
    >>> resolve_init(system, "pd2p", "lqr").shape, resolve_init(system, "pd2p", None)
    ((2, 4), None)
    """
    A, B, Q, R = system_matrices(system)
    n, m = B.shape
    if init is None:
        return None
    if isinstance(init, str) and init == "lqr":
        return lqr_gain(A, B, Q, R)[0]
    if isinstance(init, str) and init == "decentralized":
        if law == "lqrd":
            F = lqr_gain(A, B, Q, R)[0] * pd_mask(n, m)
            if not is_hurwitz(A + B @ F):
                raise UnstableError("init 'decentralized' (the LQR gain restricted to the PD pattern) does "
                                    "not stabilize; start from 'lqr'", np.linalg.eigvals(A + B @ F))
            return F
        if x0 is None:
            raise ArgumentError("init 'decentralized' means the LQRd gain, which needs x0 (give --x0)")
        d = lqrd(system, x0)
        if not d.ok:
            raise ArgumentError(f"init 'decentralized': the LQRd design failed: {d.message}")
        return d.F
    if not isinstance(init, (str, Path)):
        return check_matrix(init, "init", (m, n))
    F = load_gain(init, (m, n))
    # A gain file may come from another tool's convention (u = -K x); say so when -F stabilizes.
    hint = sign_convention_hint((A, B, Q, R), F)
    if hint:
        warnings.warn(f"the init gain in {Path(init).name} does not stabilize; {hint}", MancalWarning, stacklevel=2)
    return F


def design(system, law: str, method: str | None = None, x0=None, init=None, tol: float | None = None,
           max_iter: int | None = None, **kw) -> Design:
    """Design a static state feedback ``u = F x``: every law and method, one result type.

    Parameters
    ----------
    system : System or tuple (A, B, Q, R)
        E.g. ``mancal.load_system("academic")``; ``A`` (n, n), ``B`` (n, m), ``Q`` (n, n),
        ``R`` (m, m).
    law : {"lqr", "lqrd", "pd2p", "structured"}
    method : str, optional
        See :func:`available_methods`; default :data:`DEFAULT_METHODS` (``nlp-reduced``
        except for lqr, ``riccati``).
    x0 : array_like, shape (n,), optional
        Initial state (state units: m and m/s on the prototype): required for ``lqrd`` by the
        fixed point, the default criterion ``x0`` of the NLPs when given; otherwise only
        ``cost_x0`` is reported.
    init : None, "lqr", "decentralized", path or array_like (m, n)
        Starting gain (see :func:`resolve_init`); default the law's own default (LQR).
    tol : float, optional
        Stopping tolerance of the method, ``0 < tol < 1`` (a relative stationarity for the
        NLPs, a step size for the fixed points); default the method's.
    max_iter : int, optional
        Iteration limit, ``>= 1``; default the method's.
    **kw
        Passed to the method: ``structure=`` (law structured), ``criterion=``, ``W=`` (NLPs),
        ``mask=`` (lqrd fixed point), ``global_check_grid=`` (two-parameter structures; ``0``
        skips the grid search).

    Returns
    -------
    Design
        The same type and the same :meth:`~mancal.laws.results.Design.to_dict` keys for
        every law and method. Check ``result.ok`` (converged and stabilizing): a design that
        did not converge or does not stabilize is returned with ``converged``/``stabilizing``
        false and a ``message``, never as a solution; ``result.optimal`` is the certificate's
        verdict on the gain (``True`` for lqr). ``p``/``d`` (pd2p), ``channel_gains`` (lqrd,
        pd2p: (m, 2) array of ``(p_i, d_i)``) and ``theta``/``parameters`` (any structure)
        give the gains by name.

    Raises
    ------
    ArgumentError
        Unknown law or method (the message lists the available ones), bad inputs, ``tol``
        outside ``(0, 1)``.
    NumericalError
        E.g. the system is not stabilizable, no stabilizing gain exists in the structure.

    Examples
    --------
    >>> import mancal
    >>> system = mancal.load_system("academic")
    >>> r = mancal.design(system, "pd2p")
    >>> r.method, r.ok, r.optimal, round(r.p, 4), round(r.d, 4)
    ('nlp-reduced', True, True, -3.6959, -4.3791)
    >>> fd = mancal.design(system, "lqrd", method="fixed-point", x0=[1e-4, 1e-4, 0, 0])
    >>> fd.channel_gains.round(4).tolist()
    [[-3.2271, -4.4479], [-4.7713, -4.2231]]
    >>> mancal.design(system, "lqr").F.shape
    (2, 4)
    """
    if law not in {l for (l, _) in METHODS}:
        raise ArgumentError(f"unknown law {law!r}; available: {', '.join(sorted({l for (l, _) in METHODS}))}")
    if method is None:
        method = DEFAULT_METHODS[law]
    fn = METHODS.get((law, method))
    if fn is None:
        raise ArgumentError(f"unknown method {method!r} for law {law!r}; available: "
                         f"{', '.join(available_methods(law))}")
    A, B, Q, R = system_matrices(system)
    if x0 is not None:
        x0 = check_x0(x0, A.shape[0])
    if tol is not None:
        tol = check_tol(tol)
    if max_iter is not None:
        max_iter = check_max_iter(max_iter)
    F0 = resolve_init(system, law, init, x0)
    return fn(system, x0=x0, init=F0, tol=tol, max_iter=max_iter, **kw)
