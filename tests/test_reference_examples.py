"""The runnable examples of the reference notes (``docs/reference/*.rst``) run as written.

A page with examples is run in one empty folder, in page order: every ``.. code-block:: toml``
with a ``:caption:`` is written to the file it names, every ``$ mancal ...`` line of a
``.. code-block:: console`` is run through the CLI (it must exit 0), and every ``>>>`` paragraph
is a doctest whose printed result must match the page. The figures these notes quote are the
printed results, so a change in what the code computes fails here, naming the page and line.
"""
from __future__ import annotations

import doctest
import re
import shlex
import warnings
from pathlib import Path

import pytest

from mancal.cli.main import main
from mancal.errors import ParameterWarning

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "docs" / "reference"
#: Pages whose examples derive model packages (they need SymPy, the derive extra).
DERIVING = {"loads.rst", "bearings.rst", "sweeps.rst"}

_DIRECTIVE = re.compile(r"^\.\. code-block:: (\w+)\n((?:   :\w+:.*\n)*)\n((?:(?:   .*)?\n)+)", re.MULTILINE)


def _steps(text: str) -> list[tuple[str, str, str]]:
    """``(kind, argument, body)`` in page order: ``("file", name, text)``, ``("command", line, "")``,
    ``("doctest", line number, source)``."""
    steps: list[tuple[int, tuple[str, str, str]]] = []
    for m in _DIRECTIVE.finditer(text):
        language, options, body = m.group(1), m.group(2), m.group(3)
        body = "\n".join(line[3:] for line in body.splitlines()).strip("\n") + "\n"
        caption = re.search(r":caption: (\S+)", options)
        if language == "toml" and caption:
            steps.append((m.start(), ("file", caption.group(1), body)))
        elif language == "console":
            steps += [(m.start(), ("command", line[2:], "")) for line in body.splitlines() if line.startswith("$ ")]
    for m in re.finditer(r"^>>> .*\n(?:.+\n)*", text, re.MULTILINE):
        steps.append((m.start(), ("doctest", str(text.count("\n", 0, m.start()) + 1), m.group(0))))
    return [step for _, step in sorted(steps, key=lambda s: s[0])]


def _pages() -> list[str]:
    return sorted(p.name for p in REFERENCE.glob("*.rst") if _steps(p.read_text(encoding="utf-8")))


def test_the_pages_with_examples():
    pages = _pages()
    assert {"loads.rst", "bearings.rst", "unbalance.rst"} <= set(pages)
    index = (REFERENCE / "index.rst").read_text(encoding="utf-8")
    toctree = index[index.index(".. toctree::"):]
    assert all(f"   {Path(p).stem}\n" in toctree for p in pages)


#: Pages whose examples take more than about 5 s (the project's mark "slow"): their derivations,
#: the 2000 loaded scenarios of sweeps.rst (each its own operating point).
SLOW = {"loads.rst", "sweeps.rst"}


@pytest.mark.parametrize("page", [pytest.param(p, marks=pytest.mark.slow) if p in SLOW else p for p in _pages()])
def test_reference_page_runs_as_written(page, tmp_path, monkeypatch, capsys):
    if page in DERIVING:
        pytest.importorskip("sympy")
    monkeypatch.chdir(tmp_path)
    path = REFERENCE / page
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    namespace: dict = {"__name__": f"reference.{Path(page).stem}"}
    with warnings.catch_warnings():
        # the 3-pole bearing's centre is no equilibrium: its packages warn once per derivation
        warnings.simplefilter("ignore", ParameterWarning)
        for kind, arg, body in _steps(path.read_text(encoding="utf-8")):
            if kind == "file":
                (tmp_path / arg).write_text(body, encoding="utf-8")
            elif kind == "command":
                argv = shlex.split(arg)
                assert argv[0] == "mancal"
                try:
                    code = main(argv[1:])
                except SystemExit as exc:
                    code = exc.code
                err = capsys.readouterr().err
                assert int(code or 0) == 0, f"{page}: `{arg}` exited {code}: {err[-2000:]}"
            else:
                test = parser.get_doctest(body, namespace, f"{page} line {arg}", str(path), int(arg) - 1)
                result = runner.run(test, clear_globs=False)
                namespace.update(test.globs)
                assert result.failed == 0, f"{page} line {arg}: {result.failed} of {result.attempted} examples failed"
