"""Markdown pieces of the report: number formats, comparison tables, the header, section numbers.

Sections write their headings without numbers (``## Title``, ``### Subtitle``);
:func:`number_headings` numbers the whole document once, so that the numbering is consistent
whatever sections ran.

Examples
--------
>>> print(number_headings("# Report\\n## One\\n### a\\n### b\\n## Two"))
# Report
## 1. One
### 1.1 a
### 1.2 b
## 2. Two
"""
from __future__ import annotations

import datetime as _dt
import math
import subprocess
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

import mancal

__all__ = ["fmt", "fmt_eigs", "fmt_matrix", "yes_no", "comparison_row", "TABLE_HEAD", "number_headings",
           "join_names", "source_revision", "report_header"]

TABLE_HEAD = "| quantity | thesis | ours | rel. diff. | to printed digits |\n|---|---|---|---|---|"


def fmt(x: float | None, digits: int = 5) -> str:
    """``x`` to ``digits`` significant digits; an em dash for ``None``, ``inf``/``nan`` as such.

    Examples
    --------
    >>> fmt(3.141592653), fmt(None), fmt(float("inf"))
    ('3.1416', '—', 'inf')
    """
    if x is None:
        return "—"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def fmt_eigs(ev) -> str:
    """Eigenvalues sorted by real then imaginary part, 4 decimals, ``a+bi``.

    Examples
    --------
    >>> fmt_eigs([-1 + 2j, -1 - 2j, -3])
    '-3.0000, -1.0000-2.0000i, -1.0000+2.0000i'
    """
    ev = np.asarray(ev, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return ", ".join(f"{z.real:.4f}{z.imag:+.4f}i" if abs(z.imag) > 1e-12 else f"{z.real:.4f}" for z in ev)


def fmt_matrix(M) -> str:
    """A matrix on one line, rows separated by ``;``.

    Examples
    --------
    >>> fmt_matrix([[1, 0], [0, 2]])
    '[1.0000 0.0000; 0.0000 2.0000]'
    """
    M = np.asarray(M, dtype=float)
    return "[" + "; ".join(" ".join(f"{v:.4f}" for v in row) for row in M) + "]"


def yes_no(flag: bool) -> str:
    """``"yes"`` or a bold ``"**no**"`` (a failed check stands out)."""
    return "yes" if flag else "**no**"


def comparison_row(name: str, cmp: Mapping[str, Any], thesis_txt: str | None = None,
                   ours_txt: str | None = None) -> str:
    """One row of :data:`TABLE_HEAD` from a comparison dict of :mod:`mancal.report.compare`.

    Examples
    --------
    >>> comparison_row("tr(P)/4", {"thesis": 3.1307, "ours": 3.130707, "rel_diff": 2.2e-6, "within_printed": True})
    '| tr(P)/4 | 3.1307 | 3.13071 | 2.2e-06 | yes |'
    """
    th = thesis_txt if thesis_txt is not None else fmt(cmp["thesis"])
    ou = ours_txt if ours_txt is not None else fmt(cmp["ours"], 6)
    return f"| {name} | {th} | {ou} | {cmp['rel_diff']:.1e} | {yes_no(cmp['within_printed'])} |"


def join_names(names: Iterable[str], empty: str = "none") -> str:
    """``a``, ``a and b``, ``a, b and c``; ``empty`` for no names.

    Examples
    --------
    >>> join_names(["lqr"]), join_names(["lqr", "lqrd", "pd2p"]), join_names([])
    ('lqr', 'lqr, lqrd and pd2p', 'none')
    """
    names = list(names)
    if not names:
        return empty
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def number_headings(markdown: str) -> str:
    """Number the level-2 and level-3 headings (``## 1. A``, ``### 1.1 a``) outside code blocks.

    Headings that already start with a number are renumbered.
    """
    out, top, sub, fence = [], 0, 0, False
    for line in markdown.split("\n"):
        if line.startswith("```"):
            fence = not fence
        elif not fence and line.startswith("## "):
            top, sub = top + 1, 0
            line = f"## {top}. {_strip_number(line[3:])}"
        elif not fence and line.startswith("### ") and top:
            sub += 1
            line = f"### {top}.{sub} {_strip_number(line[4:])}"
        out.append(line)
    return "\n".join(out)


def _strip_number(title: str) -> str:
    head, _, rest = title.partition(" ")
    return rest if rest and head.rstrip(".").replace(".", "").isdigit() else title


def source_revision(package_dir: Path | None = None) -> str:
    """The git commit of the source the running mancal was imported from.

    ``"<sha>"`` (with ``" (uncommitted changes)"`` if the work tree differs), or
    ``"not a git checkout"`` when mancal is not imported from a git work tree whose
    ``solver/`` it is (an installed package, or git missing).

    Examples
    --------
    >>> source_revision(Path("/")) in ("not a git checkout",)
    True
    """
    if package_dir is None:
        package_dir = Path(mancal.__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", "-C", str(package_dir), *args], capture_output=True, text=True,
                                 timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    # Only our own checkout counts: mancal installed inside some other repository is not one.
    if not top or Path(top).resolve() / "solver" != package_dir.resolve():
        return "not a git checkout"
    sha = git("rev-parse", "HEAD")
    if not sha:
        return "not a git checkout"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return sha + (" (uncommitted changes)" if dirty else "")


def report_header(title: str, parameter_files: Mapping[str, Path], *, version: str | None = None,
                  revision: str | None = None, date: str | None = None) -> tuple[str, dict[str, Any]]:
    """The report's title and header: mancal version, source commit, date, parameter files.

    Parameters
    ----------
    title : str
    parameter_files : mapping system name -> path of its parameter file
    version, revision, date : str, optional
        Default: ``mancal.__version__``, :func:`source_revision`, now (UTC, ISO 8601).

    Returns
    -------
    markdown : str
    header : dict
        The same as data, for ``merit.json``.

    Examples
    --------
    >>> md, h = report_header("R", {"academic": Path("a.toml")}, version="1", revision="abc", date="2026")
    >>> print(md)
    # R
    <BLANKLINE>
    - mancal 1, source commit abc
    - generated 2026
    - parameter files: academic `a.toml`
    """
    version = version or str(getattr(mancal, "__version__", "unknown"))
    revision = revision or source_revision()
    date = date or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    files = ", ".join(f"{name} `{path}`" for name, path in parameter_files.items())
    md = "\n".join([f"# {title}", "", f"- mancal {version}, source commit {revision}", f"- generated {date}",
                    f"- parameter files: {files}"])
    return md, {"mancal_version": version, "source_revision": revision, "date": date,
                "parameter_files": {k: str(v) for k, v in parameter_files.items()}}


def bullet_list(items: Sequence[str]) -> str:
    """Markdown bullets."""
    return "\n".join(f"- {s}" for s in items)
