"""The README says what the code does: its examples run, its numbers and its tables are true.

* Every fenced ``python`` block runs, in order, in one namespace; blocks written with ``>>>``
  prompts are doctests, so their printed results are checked too.
* The quick start's ``mancal design`` command prints the numbers the README quotes for it.
* Every row of the commands table names a real command, and every flag and choice it shows is
  in that command's ``--help``; the exit-status table is :data:`mancal.errors.EXIT_STATUS`.
* Relative links point at files of the repository.
"""
from __future__ import annotations

import doctest
import re
from pathlib import Path

from mancal.cli.main import main
from mancal.errors import EXIT_STATUS

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")

_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _python_blocks_at() -> list[tuple[int, str]]:
    """``(line number of the block's first line, text)`` of every fenced Python block."""
    return [(README.count("\n", 0, m.start(2)), m.group(2)) for m in _FENCE.finditer(README)
            if m.group(1) in ("python", "py", "pycon")]


def _python_blocks() -> list[str]:
    return [body for _, body in _python_blocks_at()]


def _indented_commands() -> list[str]:
    """The shell commands of the README's indented code blocks that run ``mancal``."""
    commands = []
    for line in README.splitlines():
        if line.startswith("    ") and "mancal " in line:
            for part in line.strip().split("&&"):
                part = part.strip()
                if part.startswith("mancal "):
                    commands.append(part)
    return commands


def test_readme_has_python_examples():
    blocks = _python_blocks()
    assert len(blocks) >= 3
    text = "\n".join(blocks)
    for entry in ("mancal.load_system", "mancal.design", "mancal.stabilizing_region", "mancal.simulate",
                  "mancal.floquet_analysis", "mancal.stability_margins", "mancal.region_of_attraction",
                  "mancal.pack", "numpy_model"):
        assert entry in text, f"the README's Python section does not show {entry}"


def test_python_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an example that writes files writes them here
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    namespace: dict = {"__name__": "readme"}
    for k, (line, block) in enumerate(_python_blocks_at()):
        name = f"README.md python block {k + 1} (line {line + 1})"
        if ">>>" in block:
            test = parser.get_doctest(block, namespace, name, str(ROOT / "README.md"), line)
            result = runner.run(test, clear_globs=False)
            namespace.update(test.globs)  # the DocTest ran on a copy; later blocks build on it
            assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
        else:
            exec(compile(block, name, "exec"), namespace)  # noqa: S102 (the README's own code)


def test_quick_start_prints_what_the_readme_says(capsys):
    command = next(c for c in _indented_commands() if c.startswith("mancal design"))
    code, out = _cli(command.split()[1:], capsys)
    assert code == 0
    quick = README[README.index("## Quick start"):README.index("## Python API")]
    said = {key: float(v) for key, v in re.findall(r"`(p|d|tr\(P\)/n) = (-?[\d.]+)`", quick)}
    assert set(said) == {"p", "d", "tr(P)/n"}, said
    for key, value in said.items():
        m = re.search(rf"(?<![\w(]){re.escape(key)}\s*=\s*(-?[\d.]+(?:e[-+]?\d+)?)", out)
        assert m, f"the quick start's output has no '{key} =': {out}"
        printed = float(m.group(1))
        digits = len(str(value).split(".")[1]) if "." in str(value) else 0
        assert round(printed, digits) == value, (key, printed, value)


def _command_rows() -> list[str]:
    section = README[README.index("## Commands"):]
    section = section[:section.index("\n## ", 1)]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if cells and cells[0].startswith("`mancal "):
            rows.append(cells[0].strip("`").replace("\\|", "|"))
    return rows


def _cli(args: list[str], capsys) -> tuple[int, str]:
    """Exit status and stdout of ``mancal ARGS`` (``--help`` may exit or return)."""
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    return int(code or 0), capsys.readouterr().out


def test_commands_table_matches_the_cli(capsys):
    rows = _command_rows()
    commands = [row.split()[1] for row in rows]
    assert len(commands) == len(set(commands)) >= 8
    code, top = _cli(["--help"], capsys)
    assert code == 0
    for row in rows:
        name = row.split()[1]
        assert re.search(rf"^\s+{name}\b", top, re.MULTILINE), f"'mancal {name}' is not a command"
        code, help_text = _cli([name, "--help"], capsys)
        assert code == 0
        help_text = " ".join(help_text.split())
        for flag in re.findall(r"--[a-z][a-z0-9-]*", row):
            assert flag in help_text, f"README row '{row}': {flag} is not an option of mancal {name}"
        for choices in re.findall(r"\{([^}]*)\}", row):
            assert "{" + choices + "}" in help_text.replace(" ", ""), \
                f"README row '{row}': choices {{{choices}}} differ from mancal {name} --help"
        for choices in re.findall(r"\b(\w+(?:\|\w+)+)\b", row.replace("NAME|FILE", "")):
            for choice in choices.split("|"):
                assert choice in help_text, f"README row '{row}': {choice} is not in mancal {name} --help"


def test_exit_status_table_is_the_code():
    section = README[README.index("Exit statuses"):]
    table = dict(re.findall(r"^\| (\d+) \| ([^|]+)\|", section, re.MULTILINE))
    assert sorted(int(k) for k in table) == sorted(EXIT_STATUS.values())
    for meaning, status in EXIT_STATUS.items():
        assert table[str(status)].strip().startswith(f"`{meaning}`"), \
            f"README's exit status {status} should start with `{meaning}` (mancal.errors.EXIT_STATUS)"


def test_relative_links_exist():
    headings = {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-")
                for h in re.findall(r"^#+ (.+)$", README, re.MULTILINE)}
    for target in re.findall(r"\]\(([^)\s]+)\)", README):
        if target.startswith(("http://", "https://")):
            continue
        if target.startswith("#"):
            assert target[1:] in headings, f"README link to a missing heading: {target}"
        else:
            assert (ROOT / target.split("#")[0]).exists(), f"README links to a missing file: {target}"


def test_install_commands_name_real_extras():
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for extra in re.findall(r"\.\[(\w+)\]", README):
        assert extra in extras, f"the README installs the extra [{extra}], which pyproject.toml lacks"
