"""The package's structure: no import cycles, no private names used across packages."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "motionpatterns"


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the package that ``name`` imports, anywhere but under TYPE_CHECKING."""
    tree = ast.parse(path.read_text())
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for body in node.body
        for n in ast.walk(body)
    }
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & set(modules)
            found |= subs if len(subs) == len(node.names) else ({target} & set(modules)) | subs
    return found - {name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_the_graph_sees_imports() -> None:
    graph = _graph()
    assert "motionpatterns.io.sync" in graph["motionpatterns.simulate.write"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_cycle_between_packages() -> None:
    graph = _graph()
    packages: dict[str, set[str]] = {}
    for module, targets in graph.items():
        for t in targets:
            if _package(t) != _package(module) and _package(t) != "motionpatterns":
                packages.setdefault(_package(module), set()).add(_package(t))
    assert _cycle(packages) is None


def test_no_import_cycle_between_modules() -> None:
    graph = _graph()
    # a package's __init__ re-exports its modules; a module importing a sibling module
    # through the package is not a cycle of the code
    inits = {m for m, p in _modules().items() if p.name == "__init__.py"}
    modules = {m: {t for t in ts if t not in inits} for m, ts in graph.items() if m not in inits}
    assert _cycle(modules) is None


def test_no_private_module_imported_from_another_package() -> None:
    bad = []
    for module, targets in _graph().items():
        for t in targets:
            # the root package's own private modules (motionpatterns._lazy, ._progress) serve
            # every package; a subpackage's private module serves that subpackage only
            parts = t.split(".")[2:]
            private = any(part.startswith("_") and part != "__init__" for part in parts)
            if private and _package(t) != _package(module):
                bad.append(f"{module} -> {t}")
    assert bad == []
