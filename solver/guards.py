"""Checks made before the work: output locations and resource budgets.

Output locations
    :func:`prepare_output_file` and :func:`prepare_output_dir` create (or refuse) where a
    command will write, *before* it computes, so that results are never lost to a bad path:
    a folder under a regular file, a read-only folder, a directory given where a file is
    expected, a file given where a folder is expected, a suffix the writer would silently
    replace.

Resource budgets
    Each long computation estimates, from its arguments alone and in microseconds, how much it
    would need (output samples, integration steps, rays, trajectory steps, sweep points) and
    refuses with :class:`mancal.errors.ResourceError` above a stated budget, naming the
    argument (or, from the command line, the flag) and the largest value that fits. The
    budgets (module constants) are set where a call would take minutes or allocate GiB on a
    laptop; the defaults of every command are two or more decades below them. The estimates
    that need a model's quantities live with them: a simulation's samples and steps in
    :mod:`mancal.simulation.budget`, a region of attraction's trajectory steps in
    :mod:`mancal.analysis.attraction`; the checks here need only their arguments.

    =====================================  ===========  ============================================
    budget                                 value        what it bounds (measured cost)
    =====================================  ===========  ============================================
    :data:`SIMULATION_MAX_SAMPLES`          1,000,000    output samples of one simulation (t, x, u)
    :data:`SIMULATION_MAX_STEPS`            200,000      integration steps (nonlinear: ~0.7 ms each)
    :data:`REGION_MAX_RAYS`                 200,000      rays of a stabilizing region (~40 us each)
    :data:`ATTRACTION_MAX_WORK`             5,000,000    direction x RK4 step x bisection trial
    :data:`SWEEP_MAX_POINTS`                20,000       frequencies of a Floquet sweep (~1.3 ms each)
    :data:`FLOQUET_MAX_STEPS`               65,536       RK4 steps over one ripple period ``pi/w``
    =====================================  ===========  ============================================

Examples
--------
>>> import mancal
>>> from mancal.guards import check_region_budget
>>> check_region_budget((-45.0, 180.0), 0.125)   # the thesis's 1801 rays
1801
>>> try:
...     check_region_budget((-45.0, 180.0), 1e-6, flag="--step-deg")
... except mancal.ResourceError as exc:
...     print(str(exc)[:60])
--step-deg 1e-06 over -45..180 deg would trace 225000001 ray
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from mancal.errors import ArgumentError, OutputPathError, ResourceError

__all__ = [
    "SIMULATION_MAX_SAMPLES",
    "SIMULATION_MAX_STEPS",
    "REGION_MAX_RAYS",
    "ATTRACTION_MAX_WORK",
    "SWEEP_MAX_POINTS",
    "prepare_output_file",
    "prepare_output_dir",
    "refuse",
    "check_region_budget",
    "check_sweep_budget",
    "FLOQUET_MAX_STEPS",
    "check_floquet_budget",
]

#: Output samples of one simulation (t, x and u are kept: 1e6 samples of 8 states are ~100 MB).
SIMULATION_MAX_SAMPLES: int = 1_000_000
#: Integration steps of one simulation (the nonlinear model costs ~0.7 ms a step: ~2.5 min).
SIMULATION_MAX_STEPS: int = 200_000
#: Rays of one stabilizing region (~40 us a ray for the prototype: ~8 s).
REGION_MAX_RAYS: int = 200_000
#: Directions x RK4 steps x bisection trials of one region of attraction (~20 us each: ~100 s).
ATTRACTION_MAX_WORK: int = 5_000_000
#: Frequencies of one Floquet sweep (~1.3 ms each: ~30 s).
SWEEP_MAX_POINTS: int = 20_000
#: RK4 steps over one ripple period for a monodromy matrix (``h T rho <= 0.8`` of
#: :mod:`mancal.analysis.floquet`; its fine pass is capped at this count too).
FLOQUET_MAX_STEPS: int = 1 << 16


# ----------------------------------------------------------------------------- output locations


def _first_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _make_folder(folder: Path, flag: str, what: Path) -> None:
    """Create ``folder`` (and parents) or raise OutputPathError naming ``flag`` and ``what``."""
    anchor = _first_existing(folder)
    if anchor.exists() and not anchor.is_dir():
        raise OutputPathError(f"{flag} {what}: cannot create folder {folder}: {anchor} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{flag} {what}: cannot create folder {folder}: {exc.strerror or exc}") from None


def _probe_writable(folder: Path, flag: str, what: Path) -> None:
    # A real write is the only test that holds for every user (root ignores permission bits, a
    # read-only mount refuses root too); the probe file is removed at once.
    try:
        fd, name = tempfile.mkstemp(prefix=".mancal-probe-", dir=folder)
    except OSError as exc:
        raise OutputPathError(f"{flag} {what}: cannot write in folder {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(name)


def prepare_output_file(path: str | os.PathLike, suffixes: Sequence[str] = (".png", ".svg"), *,
                        flag: str = "path", writes: Sequence[str] | None = None,
                        bare: bool = True) -> Path:
    """Check, before any work, that an output file can be written; create its folder.

    Parameters
    ----------
    path : str or path-like
        The file the user named.
    suffixes : sequence of str
        Accepted suffixes (lower case, with the dot). Anything else is refused rather than
        silently replaced by the writer.
    flag : str
        How the caller names the path in messages (``"--out"`` on the command line).
    writes : sequence of str, optional
        Suffixes of the files actually written from the one name (``(".png", ".svg")`` for a
        figure pair); each must be writable. Default: the file itself.
    bare : bool
        Accept a name without a suffix (the writer adds each of ``writes``).

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`, its folder created.

    Raises
    ------
    ArgumentError
        Unknown suffix (the accepted ones are listed).
    OutputPathError
        ``path`` is a directory, its folder cannot be created (a regular file on the way) or
        written, or a file to be written exists and cannot be overwritten.

    Examples
    --------
    >>> import mancal, os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> prepare_output_file(os.path.join(d, "sub", "fig.png"), flag="--out").name
    'fig.png'
    >>> try:
    ...     prepare_output_file(os.path.join(d, "fig.xyz"), flag="--out")
    ... except mancal.ArgumentError as exc:
    ...     print(str(exc).split(": ", 1)[1])
    unknown suffix '.xyz'; accepted: .png, .svg, or none
    >>> try:
    ...     prepare_output_file(d, flag="--out")
    ... except mancal.OutputPathError as exc:
    ...     print("directory" in str(exc))
    True
    """
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise ArgumentError(f"{flag} {str(path)!r}: give a file name")
    if p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a directory; give a file name such as {p / ('out' + suffixes[0])}")
    suffix = p.suffix.lower()
    if suffix not in suffixes and not (bare and suffix == ""):
        accepted = ", ".join(suffixes) + (", or none" if bare else "")
        raise ArgumentError(f"{flag} {p}: unknown suffix {p.suffix!r}; accepted: {accepted}")
    folder = p.parent
    _make_folder(folder, flag, p)
    _probe_writable(folder, flag, p)
    stem = p.with_suffix("") if suffix in suffixes else p
    targets = [p] if writes is None else [stem.parent / (stem.name + s) for s in writes]
    for t in targets:
        if t.is_dir():
            raise OutputPathError(f"{flag} {p}: would write {t}, which is a directory")
        if t.exists():
            try:
                with open(t, "ab"):  # opens for writing without changing the content
                    pass
            except OSError as exc:
                raise OutputPathError(f"{flag} {p}: cannot overwrite {t}: {exc.strerror or exc}") from None
    return p


def prepare_output_dir(path: str | os.PathLike, *, flag: str = "path") -> Path:
    """Create (or refuse), before any work, a folder for output files.

    Parameters
    ----------
    path : str or path-like
    flag : str
        How the caller names the path in messages (``"--out"`` on the command line).

    Returns
    -------
    Path
        The folder, created if it did not exist, and writable.

    Raises
    ------
    OutputPathError
        ``path`` is a file, a file lies on the way, or the folder cannot be created or written.

    Examples
    --------
    >>> import mancal, os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> prepare_output_dir(os.path.join(d, "report")).is_dir()
    True
    >>> open(os.path.join(d, "file.md"), "w").close()
    >>> try:
    ...     prepare_output_dir(os.path.join(d, "file.md"), flag="--out")
    ... except mancal.OutputPathError as exc:
    ...     print("is a file" in str(exc))
    True
    """
    p = Path(path)
    if str(path) == "":
        raise ArgumentError(f"{flag} '': give a folder")
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a file, not a folder")
    _make_folder(p, flag, p)
    _probe_writable(p, flag, p)
    return p


# ----------------------------------------------------------------------------- budgets


def refuse(message: str) -> None:
    """Raise the :class:`~mancal.errors.ResourceError` of a budget check (one place for its kind).

    Parameters
    ----------
    message : str
        What the run would need, the budget, and what fits it.

    Raises
    ------
    ResourceError
        Always.

    Examples
    --------
    >>> try:
    ...     refuse("too many rays")
    ... except ResourceError as exc:
    ...     print(exc)
    too many rays
    """
    raise ResourceError(message)


def check_region_budget(angles, step_deg, *, flag: str = "step_deg") -> int:
    """Refuse a stabilizing region of more than :data:`REGION_MAX_RAYS` rays; return the ray count.

    Parameters
    ----------
    angles : (float, float)
        First and last ray angle (degrees).
    step_deg : float
        Angle step (degrees).
    flag : str
        How the message names ``step_deg`` (``"--step-deg"`` on the command line).

    Returns
    -------
    int
        The number of rays (0 when the arguments are malformed: the region's own checks name them).

    Raises
    ------
    ResourceError

    Examples
    --------
    >>> check_region_budget((0.0, 90.0), 1.0)
    91
    """
    try:
        lo, hi, step = float(angles[0]), float(angles[1]), float(step_deg)
    except (TypeError, ValueError, IndexError):
        return 0
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo and math.isfinite(step) and step > 0):
        return 0
    rays = math.floor((hi - lo) / step + 1e-9) + 1
    if rays > REGION_MAX_RAYS:
        refuse(f"{flag} {step_deg:g} over {lo:g}..{hi:g} deg would trace {rays} rays; the budget is "
               f"{REGION_MAX_RAYS:.0e}: use {flag} >= {(hi - lo) / (REGION_MAX_RAYS - 1):.3g}")
    return int(rays)


def check_sweep_budget(count, *, flag: str = "count") -> None:
    """Refuse a Floquet sweep of more than :data:`SWEEP_MAX_POINTS` frequencies.

    Parameters
    ----------
    count : int
    flag : str
        How the message names ``count`` (``"--count"`` on the command line).

    Raises
    ------
    ResourceError

    Examples
    --------
    >>> check_sweep_budget(200)
    """
    try:
        count = int(count)
    except (TypeError, ValueError, OverflowError):
        return
    if count > SWEEP_MAX_POINTS:
        refuse(f"{flag} {count} frequencies exceed the budget of {SWEEP_MAX_POINTS} sweep points")


def check_floquet_budget(system, F, omega=None, *, flag: str = "omega") -> int:
    """Refuse a Floquet analysis whose ripple period ``pi / w`` needs more than :data:`FLOQUET_MAX_STEPS`.

    A monodromy is integrated by RK4 with ``h rho(A + B F) <= 0.8`` over the period ``pi / w``:
    a tiny ``w`` (a long period) makes that count explode.

    Parameters
    ----------
    system, F
        As :func:`mancal.analysis.floquet.floquet_analysis` takes them.
    omega : float, optional
        Electrical frequency (rad/s); default the system's (``system.plant.omega``: the
        motor-bearing's ``w`` or a time-periodic package's).
    flag : str
        How the message names ``omega`` (``"--omega"``, ``"--w-min"`` on the command line).

    Returns
    -------
    int
        The estimated steps per period (0 when the arguments are malformed).

    Raises
    ------
    ResourceError

    Examples
    --------
    >>> import mancal, numpy as np
    >>> acad = mancal.load_system("academic")
    >>> F = -np.hstack([4 * np.eye(2), 4.5 * np.eye(2)])
    >>> check_floquet_budget(acad, F, 100.0)
    1
    >>> try:
    ...     check_floquet_budget(acad, F, 1e-9, flag="--omega")
    ... except mancal.ResourceError as exc:
    ...     print(str(exc).split(" (h rho")[0])
    --omega 1e-09 rad/s: the ripple period pi/w = 3.14e+09 s needs about 1.03e+10 RK4 steps
    """
    try:
        if omega is None:
            plant = getattr(system, "plant", None)   # the motor-bearing or a model package
            omega = getattr(plant, "omega", None) if plant is not None else None
        w = float(omega)
        rho = float(np.max(np.abs(np.linalg.eigvals(system.A + system.B @ np.asarray(F, dtype=float)))))
        if not (math.isfinite(w) and w > 0 and math.isfinite(rho)):
            return 0
    except (TypeError, ValueError, AttributeError, np.linalg.LinAlgError):
        return 0
    period = math.pi / w
    steps = period * rho / 0.8
    if steps > FLOQUET_MAX_STEPS:
        fit = math.pi * rho / (0.8 * FLOQUET_MAX_STEPS)
        refuse(f"{flag} {w:g} rad/s: the ripple period pi/w = {period:.3g} s needs about {steps:.3g} RK4 steps "
               f"(h rho(A + B F) <= 0.8, rho = {rho:.3g} 1/s); the budget is {FLOQUET_MAX_STEPS}: use {flag} "
               f">= {fit:.3g} rad/s")
    return int(math.ceil(steps))
