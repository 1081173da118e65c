"""The getting-started tutorial (``docs/tutorial.rst``) runs as written.

In one empty folder, in the order of the page: every ``.. code-block:: toml`` with a
``:caption:`` is written to the file it names, every ``$ mancal ...`` line of a console block is
run through the CLI (it must exit 0), and every ``>>>`` example is a doctest whose printed result
must match the page.
"""
from __future__ import annotations

import doctest
import re
import shlex
from pathlib import Path

import pytest

from mancal.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "tutorial.rst"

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
            for line in body.splitlines():
                if line.startswith("$ "):
                    steps.append((m.start(), ("command", line[2:], "")))
    # Doctest paragraphs: consecutive lines from one starting with ">>>" to the next blank line.
    for m in re.finditer(r"^>>> .*\n(?:.+\n)*", text, re.MULTILINE):
        steps.append((m.start(), ("doctest", str(text.count("\n", 0, m.start()) + 1), m.group(0))))
    return [step for _, step in sorted(steps, key=lambda s: s[0])]


def test_the_page_has_every_stage():
    kinds = [kind for kind, _, _ in _steps(PAGE.read_text(encoding="utf-8"))]
    assert kinds.count("file") == 3 and kinds.count("command") >= 4 and kinds.count("doctest") >= 4
    commands = " ".join(arg for kind, arg, _ in _steps(PAGE.read_text(encoding="utf-8")) if kind == "command")
    for stage in ("derive --topology", "model", "design controller", "simulate --controller", "sweep"):
        assert f"mancal {stage}" in commands


def test_tutorial_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    pytest.importorskip("sympy")  # the derivation step needs the derive extra
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    namespace: dict = {"__name__": "tutorial"}
    for kind, arg, body in _steps(PAGE.read_text(encoding="utf-8")):
        if kind == "file":
            (tmp_path / arg).write_text(body, encoding="utf-8")
        elif kind == "command":
            argv = shlex.split(arg)
            assert argv[0] == "mancal"
            try:
                code = main(argv[1:])
            except SystemExit as exc:
                code = exc.code
            captured = capsys.readouterr()
            assert int(code or 0) == 0, f"`{arg}` exited {code}: {captured.err[-2000:]}"
        else:
            test = parser.get_doctest(body, namespace, f"tutorial line {arg}", str(PAGE), int(arg) - 1)
            result = runner.run(test, clear_globs=False)
            namespace.update(test.globs)
            assert result.failed == 0, f"tutorial line {arg}: {result.failed} of {result.attempted} examples failed"
