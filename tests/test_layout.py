"""The package's layout (ARCHITECTURE.md): its parts import one way, no module imports
itself back, and every module is short enough to hold in one's head.

Read from the source with :mod:`ast` (nothing is imported). An import counts where it runs:
at module level or inside a function (a lazy import is still a dependency); only imports
under ``if TYPE_CHECKING:`` (annotations) are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "fwat_des"

#: the parts, from the bottom up: a module may import its own part and the parts before it
PARTS = ("model", "scenario", "reference", "output", "engine", "studies", "testing", "cli")
#: top-level modules above every part (the package's front door and its command line)
TOP = ("fwat_des", "fwat_des.__main__")
#: a module longer than this is split along the seams its docstring names
MAX_LINES = 450


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_package(name: str) -> bool:
    return name in MODULES and MODULES[name].name == "__init__.py"


def _resolve(current: str, level: int, module: str | None) -> str:
    """The absolute name of ``from <level dots><module> import ...`` inside ``current``."""
    if level == 0:
        return module or ""
    base = current.split(".")
    if not _is_package(current):
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _type_checking_only(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(name: str) -> set[str]:
    """The package's modules ``name`` imports at run time."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _type_checking_only(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(name, node.level, node.module)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES else target)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return {_owner(m) for m in found if _owner(m) is not None} - {name}


def _owner(imported: str) -> str | None:
    """The package module an import names (``fwat_des.model.laws.FwAT`` → its module)."""
    while imported and imported not in MODULES:
        imported = imported.rpartition(".")[0]
    return imported or None


GRAPH = {name: _imports(name) for name in MODULES}


def _part(name: str) -> str | None:
    if name in TOP:
        return None
    return name.split(".")[1]


def _rank(name: str) -> int:
    part = _part(name)
    return len(PARTS) if part is None else PARTS.index(part)


def test_every_module_belongs_to_a_part():
    strays = [m for m in MODULES if m not in TOP and _part(m) not in PARTS]
    assert not strays, f"modules outside the parts {PARTS}: {strays}"


def test_every_part_is_a_package_that_says_what_it_holds_and_may_import():
    for part in PARTS:
        name = f"fwat_des.{part}"
        assert name in MODULES, f"no part {name}"
        if not _is_package(name):
            continue  # a single module (the command line may be one)
        doc = ast.get_docstring(ast.parse(MODULES[name].read_text(encoding="utf-8")))
        assert doc, f"{MODULES[name]} has no docstring"
        assert "import" in doc.lower(), f"{name}'s docstring does not say what it may import"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_run_one_way(name):
    against = sorted(m for m in GRAPH[name] if _rank(m) > _rank(name))
    assert not against, (
        f"{name} (part {_part(name)}) imports {against}, of a part above it; the order is "
        f"{' < '.join(PARTS)}"
    )


def test_no_import_circle():
    # Tarjan's strongly connected components over the runtime imports
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(GRAPH):
        if v not in index:
            connect(v)
    assert not circles, f"import circles: {circles}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_are_short(name):
    lines = len(MODULES[name].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{MODULES[name]} has {lines} lines (> {MAX_LINES}): split it"


def test_the_checker_sees_what_it_checks():
    # the checker itself: a relative, a lazy and a TYPE_CHECKING-only import
    src = (
        "from typing import TYPE_CHECKING\n"
        "from .b import f\n"
        "def g():\n    from ..c import h\n"
        "if TYPE_CHECKING:\n    from .d import k\n"
    )
    tree = ast.parse(src)
    lazy = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level]
    assert [_resolve("fwat_des.x.a", n.level, n.module) for n in lazy] == [
        "fwat_des.x.b",
        "fwat_des.c",
        "fwat_des.x.d",
    ]
    guarded = [n for n in ast.walk(tree) if isinstance(n, ast.If)]
    assert _type_checking_only(guarded[0])
