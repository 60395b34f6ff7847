"""No import cycles among the project's modules: module-level imports only (not inside functions, not under
``if TYPE_CHECKING``), parsed with ast; importing ``a.b.c`` also runs ``a/__init__`` and ``a/b/__init__``."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("actors", "experiments", "runtime", "schemas", "sim", "skills", "supervisor", "bench")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        root = REPO / pkg
        if root.is_dir():
            out.update({module_name(p): p for p in root.rglob("*.py") if "__pycache__" not in p.parts})
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def module_level_imports(source: str, module: str, is_package: bool) -> set[str]:
    """Absolute names of what a module imports when it is executed (``from x import y``: ``x`` and ``x.y``)."""
    found: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".") if is_package else module.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                found.add(prefix)
                found.update(f"{prefix}.{a.name}" for a in node.names)
            elif isinstance(node, ast.If) and not _is_type_checking(node.test):
                visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for h in node.handlers:
                    visit(h.body)
                visit(node.orelse)
                visit(node.finalbody)

    visit(ast.parse(source).body)
    return found


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for mod, path in modules.items():
        edges = set()
        for name in module_level_imports(path.read_text(), mod, path.name == "__init__.py"):
            parts = name.split(".")
            for i in range(1, len(parts) + 1):  # a.b.c runs a, a.b and a.b.c
                target = ".".join(parts[:i])
                if target in modules and target != mod and not mod.startswith(target + "."):
                    edges.add(target)
        graph[mod] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := dfs(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := dfs(node)):
            return cycle
    return None


def test_the_cycle_finder() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    src = "import x.y\nfrom . import z\nif TYPE_CHECKING:\n    import t\ndef f():\n    import u\n"
    assert module_level_imports(src, "p.q", False) == {"x.y", "p", "p.z"}
    assert module_level_imports("from .m import k", "p", True) == {"p.m", "p.m.k"}
    graph = import_graph({"p": REPO / "sim" / "__init__.py"})
    assert graph == {"p": set()}


def test_there_is_no_import_cycle() -> None:
    modules = project_modules()
    assert {"sim.world", "sim.demonstrator", "runtime.registry", "skills.rotations"} <= set(modules)
    graph = import_graph(modules)
    assert "sim.scene_config" in graph["sim.world"] and "sim.world" not in graph["sim.demonstrator.script"]
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])
