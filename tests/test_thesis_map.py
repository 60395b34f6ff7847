"""docs/thesis-map.md stays current: every cited ``module:name`` imports, every cited test exists, every row says
where it is implemented or which issue will, and every module of the thesis packages is cited somewhere."""

from __future__ import annotations

import ast
import importlib
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "docs" / "thesis-map.md"
HEADER = ["thesis § / eq.", "what", "module:function", "test"]
PACKAGES = ("actors", "benches", "experiments", "runtime", "schemas", "sim", "skills", "supervisor")
COVERED = ("actors", "benches", "experiments", "sim", "skills")
"""Packages every module of which must be cited (a module is covered when it or a package above it is cited)."""

TICKED = re.compile(r"`([^`]+)`")
CODE_REF = re.compile(r"^(?P<module>[a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)*)"
                      r"(?::(?P<attr>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*))?$")
TEST_REF = re.compile(r"^(?P<path>tests/[\w/]+\.py)?(?P<names>(?:::[A-Za-z_]\w*)+)?$")
NOT_YET = re.compile(r"not yet \(issues? \d+(?:, \d+)*\)")


@dataclass(frozen=True)
class Row:
    line: int
    section: str
    code: str
    test: str


def parse(text: str) -> list[Row]:
    """The body rows of every table with the map's header, in order."""
    rows: list[Row] = []
    in_table = False
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line.startswith("|"):
            in_table = False
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells == HEADER:
            in_table = True
            continue
        if not in_table or set("".join(cells)) <= set("-: "):
            continue
        assert len(cells) == len(HEADER), f"line {n}: {len(cells)} cells, want {len(HEADER)}: {raw}"
        rows.append(Row(n, cells[0], cells[2], cells[3]))
    return rows


def code_refs(row: Row) -> list[tuple[str, str | None]]:
    refs = []
    for token in TICKED.findall(row.code):
        m = CODE_REF.match(token)
        assert m and m["module"].split(".")[0] in PACKAGES, (
            f"line {row.line}: {token!r} in the code column is not a package.module[:name] of {PACKAGES}")
        refs.append((m["module"], m["attr"]))
    return refs


def cited_tests(row: Row) -> list[tuple[str, tuple[str, ...]]]:
    """``(path, names)`` per cited test; ``::name`` alone continues the file cited before it in the cell."""
    refs: list[tuple[str, tuple[str, ...]]] = []
    path = None
    for token in TICKED.findall(row.test):
        m = TEST_REF.match(token)
        assert m and (m["path"] or (m["names"] and path)), f"line {row.line}: {token!r} is not a test node id"
        path = m["path"] or path
        refs.append((path, tuple(m["names"].split("::")[1:]) if m["names"] else ()))
    return refs


@cache
def rows() -> list[Row]:
    return parse(MAP.read_text(encoding="utf-8"))


@cache
def functions_of(path: str) -> frozenset[str]:
    """``name`` and ``Class::name`` of every (async) function of a test file, found without importing it."""
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.update(f"{node.name}::{f.name}" for f in node.body
                         if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef))
    return frozenset(names)


def project_modules(package: str) -> list[str]:
    return sorted(".".join(p.relative_to(ROOT).with_suffix("").parts) for p in (ROOT / package).rglob("*.py")
                  if p.name != "__init__.py")


# ----------------------------------------------------------------------------------------------- the parser


def test_the_parser_reads_cells_refs_and_continued_test_names() -> None:
    text = "\n".join([
        "| " + " | ".join(HEADER) + " |", "| --- | --- | --- | --- |",
        "| 2.3.2, eq. 2.13 | prediction | `skills.lwr:predict`, `skills.lwr` "
        "| `tests/a/test_x.py::test_one`, `::test_two` |",
        "| 3.1 | grasp | not yet (issue 10) | — |",
        "", "| other | table |", "| --- | --- |", "| not | read |",
    ])
    parsed = parse(text)
    assert [r.section for r in parsed] == ["2.3.2, eq. 2.13", "3.1"]
    assert code_refs(parsed[0]) == [("skills.lwr", "predict"), ("skills.lwr", None)]
    assert cited_tests(parsed[0]) == [("tests/a/test_x.py", ("test_one",)), ("tests/a/test_x.py", ("test_two",))]
    assert code_refs(parsed[1]) == [] and cited_tests(parsed[1]) == [] and NOT_YET.search(parsed[1].code)
    with pytest.raises(AssertionError):
        code_refs(Row(1, "x", "`skils.lwr:predict`", ""))
    with pytest.raises(AssertionError):
        cited_tests(Row(1, "x", "", "`::test_orphan`"))


# ----------------------------------------------------------------------------------------------- the map


def test_the_map_has_a_table_per_chapter_and_cites_code_and_tests() -> None:
    text = MAP.read_text(encoding="utf-8")
    for heading in ("Chapter 2", "Chapter 3", "Chapter 4", "Chapter 5", "Appendix A", "Infrastructure"):
        assert f"## {heading}" in text, heading
    assert len(rows()) >= 60
    assert sum(len(code_refs(r)) for r in rows()) >= 100
    assert sum(len(cited_tests(r)) for r in rows()) >= 100


def test_every_row_cites_code_or_says_which_issue_builds_it() -> None:
    for row in rows():
        refs = code_refs(row)
        assert refs or NOT_YET.search(row.code) or "not planned" in row.code, (
            f"line {row.line} ({row.section}): no code cited and no 'not yet (issue N)' or 'not planned'")
        if refs:
            assert cited_tests(row), f"line {row.line} ({row.section}): code cited without a test"


def test_every_cited_module_and_name_exists() -> None:
    missing = []
    for row in rows():
        for module, attr in code_refs(row):
            try:
                obj = importlib.import_module(module)
            except ImportError as e:
                missing.append(f"line {row.line}: {module}: {e}")
                continue
            for part in (attr or "").split(".") if attr else ():
                if not hasattr(obj, part):
                    missing.append(f"line {row.line}: {module}:{attr} has no {part!r}")
                    break
                obj = getattr(obj, part)
    assert not missing, "\n".join(missing)


def test_every_cited_test_exists() -> None:
    missing = []
    for row in rows():
        for path, names in cited_tests(row):
            if not (ROOT / path).is_file():
                missing.append(f"line {row.line}: no file {path}")
            elif names and "::".join(names) not in functions_of(path):
                missing.append(f"line {row.line}: {path} has no {'::'.join(names)}")
    assert not missing, "\n".join(missing)


def test_every_module_of_the_thesis_packages_is_cited() -> None:
    cited = {module for row in rows() for module, _ in code_refs(row)}
    uncited = [m for pkg in COVERED for m in project_modules(pkg)
               if not any(m == c or m.startswith(c + ".") for c in cited)]
    assert project_modules("skills"), "no modules found: wrong root?"
    assert not uncited, f"modules missing from {MAP.relative_to(ROOT)}: {uncited}"
