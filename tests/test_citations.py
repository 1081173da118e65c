"""Every citation in the repository resolves to an entry of the reference notes in ``docs/``.

Citations are thesis equation numbers (``[3.16]``, ``[3.3-3.4]``, ``[5.3 text]``, the chapter
tag ``[4] M`` of the audit), examples (``Ex. 6.3``, ``Examples 5.1, 5.3 and 6.3``), chapters and
sections (``thesis ch. 6.2``, ``chapter-2``), ``Theorem 6.1`` and sections of the project's
specification (``SPEC 8.1.4``, ``SPEC 8.1 items 1 and 7``, ``SPEC section 5.3``,
``SPEC.md section 7.1``, ``SPEC 2-4``). Each is reduced to a key (``eq-3.16``, ``ex-6.3``,
``ch-6.2``, ``thm-6.1``, ``spec-8.1.4``) that must be an explicit target (``.. _key:``) of a
reStructuredText file under ``docs/`` — in practice of ``docs/reference/citations.rst``.
"""
from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCANNED_DIRS = ("solver", "derive", "generated", "tests", "benchmarks", "docs", ".ci")
SCANNED_FILES = ("README.md", "pyproject.toml")
SUFFIXES = {".py", ".md", ".rst", ".toml", ".txt", ".json", ".cfg", ""}

# A thesis equation or range (chapters 2-7 have numbered equations): [3.16], [3.3-3.4],
# [3.3–3.4], [5.3 text]. Not preceded by a name, a bracket or a parenthesis (indexing, nested
# lists, calls: x[2.5], [[2.5]], f([2.5])).
_EQ = re.compile(r"(?<![\w\])(\[])\[([2-7])\.([1-9]\d?)(?:\s*[-–]\s*(?:([2-7])\.)?([1-9]\d?))?(?: text)?\]")
# The audit's chapter tag: "[4] M", f"[4] {name}".
_CHAPTER_TAG = re.compile(r"(?<![\w\])(])\[([2-7])\](?= [A-Za-z{])")
_SPEC = re.compile(
    r"\bSPEC(?:\.md)?(?:'s)?\s*(?:§|section\s+|sec\.\s*)?(\d+(?:\.\d+)*)"
    r"(?:\s*[-–]\s*(\d+(?:\.\d+)*))?"
    r"(?:,?\s+items?\s+(\d+(?:\s*(?:,|and|, and)\s*\d+)*))?")
_EXAMPLE = re.compile(r"\b(?:Ex\.|Examples?)\s*(\d\.\d+(?:\s*(?:,|/|and|, and)\s*\d\.\d+)*)")
_CHAPTER = re.compile(r"\b(?:ch\.|[Cc]hapters?)[\s-]*(\d(?:\.\d+)?(?:\s*(?:,|and)\s*\d(?:\.\d+)?)*)")
_THEOREM = re.compile(r"\bTheorem\s+(\d\.\d+)")
_LABEL = re.compile(r"^\.\. _([\w.\-]+):\s*$", re.MULTILINE)
_NUMBER = re.compile(r"\d+(?:\.\d+)*")


def _range(first: str, last: str | None) -> list[str]:
    """``"2.2", "2.3"`` -> both; ``"1", "4"`` -> 1..4; ends must share all but the last part."""
    if last is None:
        return [first]
    a, b = first.split("."), last.split(".")
    if len(b) == 1 and len(a) > 1:  # "3.24-29" style: only the last part given
        b = a[:-1] + b
    if a[:-1] != b[:-1] or int(b[-1]) < int(a[-1]):
        return [first, last]
    prefix = ".".join(a[:-1])
    return [f"{prefix}.{k}" if prefix else str(k) for k in range(int(a[-1]), int(b[-1]) + 1)]


def citation_keys(text: str) -> set[str]:
    """The citation keys of a text.

    >>> sorted(citation_keys("as in [3.3-3.4] (SPEC 8.1 items 1 and 7; Ex. 6.1, 6.3)"))
    ['eq-3.3', 'eq-3.4', 'ex-6.1', 'ex-6.3', 'spec-8.1.1', 'spec-8.1.7']
    """
    keys: set[str] = set()
    for m in _EQ.finditer(text):
        chapter, first, chapter2, last = m.groups()
        if chapter2 not in (None, chapter):  # a range across chapters: cite both ends
            keys |= {f"eq-{chapter}.{first}", f"eq-{chapter2}.{last}"}
            continue
        stop = int(last) if last else int(first)
        keys |= {f"eq-{chapter}.{k}" for k in range(int(first), max(stop, int(first)) + 1)}
    keys |= {f"ch-{m.group(1)}" for m in _CHAPTER_TAG.finditer(text)}
    for m in _SPEC.finditer(text):
        sections = _range(m.group(1), m.group(2))
        if m.group(3):
            keys |= {f"spec-{sections[-1]}.{k}" for k in _NUMBER.findall(m.group(3))}
        else:
            keys |= {f"spec-{s}" for s in sections}
    for m in _EXAMPLE.finditer(text):
        keys |= {f"ex-{n}" for n in _NUMBER.findall(m.group(1))}
    for m in _CHAPTER.finditer(text):
        keys |= {f"ch-{n}" for n in _NUMBER.findall(m.group(1))}
    keys |= {f"thm-{m.group(1)}" for m in _THEOREM.finditer(text)}
    return keys


def _scanned_files() -> list[Path]:
    files = [ROOT / name for name in SCANNED_FILES if (ROOT / name).is_file()]
    for d in SCANNED_DIRS:
        for path in sorted((ROOT / d).rglob("*")):
            if (path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts
                    and not any(part.startswith("_build") for part in path.parts)):
                files.append(path)
    return files


def _labels() -> set[str]:
    labels: set[str] = set()
    for path in (ROOT / "docs").rglob("*.rst"):
        labels |= {m.lower() for m in _LABEL.findall(path.read_text(encoding="utf-8"))}
    return labels


@pytest.mark.parametrize("text, expected", [
    ("[3.16]", {"eq-3.16"}),
    ("[3.24-3.29]", {f"eq-3.{k}" for k in range(24, 30)}),
    ("[3.3–3.4]", {"eq-3.3", "eq-3.4"}),
    ("[3.5-3.7]", {"eq-3.5", "eq-3.6", "eq-3.7"}),
    ("[5.3 text] / SPEC 8.1.5", {"eq-5.3", "spec-8.1.5"}),
    ("'id': '[4] M',", {"ch-4"}),
    ("SPEC 8.1 item 6)", {"spec-8.1.6"}),
    ("SPEC section 5.3 Case II", {"spec-5.3"}),
    ("(SPEC.md section 7.1). SI units", {"spec-7.1"}),
    ("SPEC 2-4", {"spec-2", "spec-3", "spec-4"}),
    ("SPEC 2.2-2.3, thesis [3.8]-[3.33]", {"spec-2.2", "spec-2.3", "eq-3.8", "eq-3.33"}),
    ("Examples 5.1, 5.3, 6.1 and 6.3", {"ex-5.1", "ex-5.3", "ex-6.1", "ex-6.3"}),
    ("Ex. 6.3/6.4", {"ex-6.3", "ex-6.4"}),
    ("thesis ch. 6.2", {"ch-6.2"}),
    ("the chapter-2 current directions; thesis chapters 5 and 6", {"ch-2", "ch-5", "ch-6"}),
    ("Theorem 6.1", {"thm-6.1"}),
    # not citations: indexing, lists of numbers, calls
    ("x[2.5], [0.0, 1.0], np.array([2.5]), [[1.2]], [1.5], [2.0]", set()),
])
def test_citation_keys(text, expected):
    assert citation_keys(text) == expected


def test_every_citation_resolves():
    labels = _labels()
    where: dict[str, list[str]] = defaultdict(list)
    for path in _scanned_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for key in citation_keys(text):
            where[key].append(str(path.relative_to(ROOT)))
    # The scan must see the citations that are known to be there (a scan that finds nothing
    # would pass vacuously).
    assert {"eq-3.16", "eq-5.4", "ex-6.3", "spec-8.1.6", "ch-6.2"} <= set(where), sorted(where)
    missing = {key: files[:3] for key, files in sorted(where.items()) if key not in labels}
    assert not missing, f"citations without an entry in docs/ (add a '.. _key:' target): {missing}"


def test_no_reference_outside_the_repository():
    """The reference used to be a file outside the checkout; nothing may point there now."""
    offenders = [str(p.relative_to(ROOT)) for p in _scanned_files()
                 if p.suffix in {".md", ".rst", ".py", ".toml"} and p.name != "test_citations.py"
                 and re.search(r"shared/SPEC\.md|\.\./shared/", p.read_text(encoding="utf-8", errors="replace"))]
    assert not offenders, offenders
