"""Layering, checked on the source: schemas and skills import no transport, logger or simulator; actors
(but the recorder) import no transport; only recorder, body and eval actors see the ``truth/`` keys."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def sources(folder: str) -> list[Path]:
    root = REPO / folder
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts) if root.is_dir() else []


def imported_modules(source: str, filename: str = "<test>") -> set[str]:
    """Every absolute module an ``import`` or ``from ... import`` names, anywhere in the file (also inside
    functions and ``if TYPE_CHECKING``), plus string arguments of ``importlib.import_module``/``__import__``."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                found.add(node.args[0].value)
    return found


def offending(path: Path, banned: tuple[str, ...]) -> list[str]:
    mods = imported_modules(path.read_text(), str(path))
    return sorted(m for m in mods if any(m == b or m.startswith(b + ".") for b in banned))


def rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


PURE = sources("schemas") + sources("skills")
ACTORS = sources("actors")
TRANSPORT = ("zenoh", "runtime.zenoh_transport", "runtime.zenoh_config")


def _is(path: Path, *words: str) -> bool:
    parts = path.relative_to(REPO / "actors").with_suffix("").parts
    return any(word in part for part in parts for word in words)


def test_there_is_something_to_check() -> None:
    assert len(sources("schemas")) >= 5
    assert any(p.name == "recorder.py" for p in ACTORS)
    assert any(not _is(p, "recorder") and p.name != "__init__.py" for p in ACTORS)


@pytest.mark.parametrize(
    "source,expected",
    [
        ("import zenoh", {"zenoh"}),
        ("import rerun as rr", {"rerun"}),
        ("from sapien import core", {"sapien", "sapien.core"}),
        ("def f():\n    import zenoh.ext\n", {"zenoh.ext"}),
        ("import importlib\nimportlib.import_module('zenoh')", {"importlib", "zenoh"}),
        ("__import__('rerun')", {"rerun"}),
        ("from . import base", set()),
        ("x = 'import zenoh'", set()),
    ],
)
def test_the_import_finder(source: str, expected: set[str]) -> None:
    assert imported_modules(source) == expected


@pytest.mark.parametrize("path", PURE, ids=rel)
def test_schemas_and_skills_import_no_transport_logger_or_simulator(path: Path) -> None:
    assert offending(path, ("zenoh", "rerun", "sapien")) == [], rel(path)


@pytest.mark.parametrize("path", [p for p in ACTORS if not _is(p, "recorder")], ids=rel)
def test_actors_import_no_transport(path: Path) -> None:
    assert offending(path, TRANSPORT) == [], f"{rel(path)}: actors talk through their host, not Zenoh"


TRUTH_ALLOWED = ("recorder", "body", "eval")


@pytest.mark.parametrize("path", [p for p in ACTORS if not _is(p, *TRUTH_ALLOWED)], ids=rel)
def test_only_recorder_body_and_eval_actors_see_truth(path: Path) -> None:
    text = path.read_text()
    lines = [n for n, line in enumerate(text.splitlines(), 1) if "truth/" in line]
    assert lines == [], f"{rel(path)} refers to the truth/ key space on line(s) {lines}"


# The servo's ``analytic`` baseline (issue 9) is the one control actor that may use a kinematic model (a coarse one).
ANALYTIC_BASELINE = "servo_analytic"


@pytest.mark.parametrize("path", [p for p in ACTORS if not _is(p, "body", "eval", ANALYTIC_BASELINE)], ids=rel)
def test_no_learning_or_control_actor_uses_the_analytic_kinematics(path: Path) -> None:
    # The robot learns its maps; sim.kinematics (and the coarse model built on it) is for tests, evaluation and
    # the analytic servo baseline only.
    assert offending(path, ("sim.kinematics", "sim.coarse_model")) == [], \
        f"{rel(path)} imports the analytic kinematics"
