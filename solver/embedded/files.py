"""Controller file in, C files out (or a check that the files on disk are current).

Examples
--------
>>> import pathlib, tempfile
>>> from mancal.loop.augment import pd2p
>>> from mancal.loop.controller import controller_from_parametrization
>>> from mancal.embedded.files import export_c
>>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
>>> with tempfile.TemporaryDirectory() as d:
...     src = ctl.write(pathlib.Path(d) / "pd.json")
...     first = export_c(src, pathlib.Path(d) / "c", name="pd")
...     again = export_c(src, pathlib.Path(d) / "c", name="pd", check=True)
>>> [p.name for p in first.files], first.stale, again.stale
(['pd.h', 'pd.c'], (), ())
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from mancal.embedded.c_code import DEFAULT_NAME, check_name, generate_c
from mancal.embedded.plan import PRECISIONS, EmbeddedPlan, embedded_plan
from mancal.errors import ArgumentError, OutputPathError, ParameterError
from mancal.guards import prepare_output_dir
from mancal.loop.controller import controller_from_dict

__all__ = ["ExportResult", "export_c", "read_plan"]


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_c` wrote or checked.

    Attributes
    ----------
    plan : EmbeddedPlan
    files : tuple of Path
        The header and the source (written, or compared with ``check=True``).
    stale : tuple of str
        ``check=True``: ``"FILE (missing)"`` or ``"FILE (differs)"`` for each out-of-date file;
        empty when all are current (always empty when writing).
    """

    plan: EmbeddedPlan
    files: tuple[Path, ...]
    stale: tuple[str, ...]


def read_plan(path: str | Path) -> EmbeddedPlan:
    """The :class:`EmbeddedPlan` of a controller file, its bytes hashed as read.

    Raises
    ------
    ParameterError
        The file is missing, unreadable, not JSON, not a controller file, or has no discrete
        realization; the message names the file.

    Examples
    --------
    >>> read_plan("/no/such/pd.json")
    Traceback (most recent call last):
    ...
    mancal.errors.ParameterError: controller file /no/such/pd.json: not found
    """
    p = Path(path)
    where = f"controller file {p}"
    if not p.is_file():
        raise ParameterError(f"{where}: not found")
    try:
        raw = p.read_bytes()
        data = json.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise ParameterError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ParameterError(f"{where}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    controller = controller_from_dict(data, source=where)
    return embedded_plan(controller, source_bytes=raw, source_name=p.name if p.name else str(p))


def export_c(path: str | Path, out: str | Path, *, precision: str = "double", name: str = DEFAULT_NAME,
             check: bool = False, version: str | None = None) -> ExportResult:
    """Generate ``out/NAME.h`` and ``out/NAME.c`` from a controller file, or check them.

    Parameters
    ----------
    path : str or Path
        The controller file (``mancal design controller --out``).
    out : str or Path
        The folder of the C files (created when writing).
    precision : {"double", "float"}
    name : str
        The C prefix (:func:`mancal.embedded.c_code.generate_c`).
    check : bool
        Write nothing; report in :attr:`ExportResult.stale` the files that are missing or differ
        from what would be written.
    version : str, optional
        The mancal version in the header (default: this one).

    Raises
    ------
    ArgumentError
        A bad ``precision`` or ``name`` (checked first).
    ParameterError
        A bad controller file (named; checked before ``out`` is created).
    OutputPathError
        ``out`` cannot be created or written (checked before any file is written).
    """
    if precision not in PRECISIONS:
        raise ArgumentError(f"--precision {precision!r}: must be one of {', '.join(PRECISIONS)}")
    check_name(name)
    folder = Path(out)
    # the input first (a bad file leaves no empty folder behind), then the folder, then the text
    plan = read_plan(path)
    if not check:
        prepare_output_dir(folder, flag="--out")
    elif folder.exists() and not folder.is_dir():
        raise OutputPathError(f"--out {folder}: is a file, not a folder")
    texts = generate_c(plan, precision=precision, name=name, version=version)
    files = tuple(folder / fname for fname in texts)
    if check:
        stale = []
        for f, text in zip(files, texts.values()):
            if not f.is_file():
                stale.append(f"{f} (missing)")
                continue
            try:
                current = f.read_bytes()
            except OSError as exc:
                raise OutputPathError(f"--out {folder}: {f.name} cannot be read ({exc.strerror or exc})") from None
            if current != text.encode("utf-8"):
                stale.append(f"{f} (differs)")
        return ExportResult(plan, files, tuple(stale))
    for f, text in zip(files, texts.values()):
        try:
            # bytes, not text mode: the same bytes on every platform (no CRLF translation)
            f.write_bytes(text.encode("utf-8"))
        except OSError as exc:
            raise OutputPathError(f"--out {folder}: {f.name} cannot be written ({exc.strerror or exc})") from None
    return ExportResult(plan, files, ())
