"""The package's import graph has no cycle.

Every module under ``src/mobman`` is parsed with ``ast`` (nothing is imported). Each
``import`` and ``from ... import`` counts, inside functions too, except those in the body of
``if TYPE_CHECKING:``. An edge goes to the module that runs: ``from pkg import name`` is an
edge to ``pkg.name`` when that is a submodule and to ``pkg`` (its ``__init__``) otherwise,
so the quiet cycle (a submodule importing a name from its own package's face while the face
imports the submodule) is found too. A cycle is a strongly connected component of more than
one module.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "mobman"


def module_files(root: Path = ROOT, package: str = PACKAGE) -> dict[str, Path]:
    """Map each module's dotted name to its file (a package to its ``__init__.py``)."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _where(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _is_type_checking(test: ast.expr) -> bool:
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(tree: ast.AST):
    """Yield the import nodes of a tree, leaving out the bodies of ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
            continue
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _base_of(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module a ``from`` import names (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    parts = module.split(".")
    if not is_package:
        parts = parts[:-1]
    if node.level > 1:
        parts = parts[:len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def import_edges(files: dict[str, Path]) -> tuple[dict[str, dict[str, int]], list[str]]:
    """Return ``{module: {imported module: line}}`` and the imports that name no module."""
    edges: dict[str, dict[str, int]] = {m: {} for m in files}
    unresolved = []
    for module, path in files.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in sorted(_imports(tree), key=lambda n: n.lineno):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = _base_of(module, is_package, node)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in files else base)
            for target in targets:
                if target != PACKAGE and not target.startswith(PACKAGE + "."):
                    continue
                if target not in files:
                    unresolved.append(f"{_where(path)}:{node.lineno}: {target}")
                    continue
                if target != module:
                    edges[module].setdefault(target, node.lineno)
    return edges, unresolved


def strongly_connected(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one node, each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return sorted(out)


def describe(component: list[str], edges: dict[str, dict[str, int]], files: dict[str, Path]) -> str:
    """The edges inside one component, with the line of each import."""
    inside = set(component)
    lines = [" <-> ".join(component)]
    for module in component:
        for target, line in sorted(edges[module].items()):
            if target in inside:
                lines.append(f"    {_where(files[module])}:{line} imports {target}")
    return "\n".join(lines)


def test_the_graph_is_read():
    files = module_files()
    edges, _ = import_edges(files)
    assert "mobman.fast" in files and "mobman.model.model" in files
    # the package face re-exports Model from mobman.model, a package __init__
    assert "mobman.model" in edges["mobman"]
    # function-level imports count
    assert sum(len(v) for v in edges.values()) > 200


def test_no_import_cycle():
    files = module_files()
    edges, _ = import_edges(files)
    cycles = strongly_connected(edges)
    assert not cycles, "import cycles:\n" + "\n".join(describe(c, edges, files) for c in cycles)


def test_every_internal_import_names_a_module():
    _, unresolved = import_edges(module_files())
    assert not unresolved, "imports of modules that do not exist:\n" + "\n".join(unresolved)


def test_the_reader_finds_each_kind(tmp_path):
    """The reader on a small made-up package: each rule once."""
    pkg = tmp_path / PACKAGE
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from mobman.sub import face_name\n")
    (pkg / "sub" / "__init__.py").write_text("from .inner import x\n")
    (pkg / "sub" / "inner.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from mobman import other\n"
        "def f():\n    from mobman.sub import x\n")          # the quiet kind, inside a function
    (pkg / "other.py").write_text("from . import sub\nfrom .sub import inner\nimport mobman.sub.inner\n")
    files = module_files(tmp_path)
    edges, unresolved = import_edges(files)
    assert not unresolved
    assert edges["mobman"] == {"mobman.sub": 1}
    assert edges["mobman.sub"] == {"mobman.sub.inner": 1}
    assert edges["mobman.sub.inner"] == {"mobman.sub": 5}     # TYPE_CHECKING left out
    assert edges["mobman.other"] == {"mobman.sub": 1, "mobman.sub.inner": 2}
    assert strongly_connected(edges) == [["mobman.sub", "mobman.sub.inner"]]
