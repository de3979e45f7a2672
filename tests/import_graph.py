"""The import graph of ``testbed/`` and ``solvers/``, read from the source with :mod:`ast`
(nothing is imported or run).

Every ``import`` and ``from ... import`` statement of a module becomes an edge to the project
module it loads, marked by where it stands:

- ``module``: at import time (module body, class bodies, ``try``/``if`` blocks);
- ``function``: inside a function or lambda (runs when the function is called);
- ``typing``: under ``if TYPE_CHECKING:`` (never runs; left out of every cycle).

Importing ``a.b.c`` also runs the packages ``a/__init__.py`` and ``a/b/__init__.py``, so an edge
to ``a.b.c`` brings edges to those packages, except to the importer's own packages (which are
always loaded before the importer). ``from P import name`` is an edge to ``P.name`` when that is
a module and to ``P`` otherwise.

``python -m tests.import_graph`` prints the cycles at import time, then those that also take
function-level imports into account, then the layer rules that are broken (see
:data:`LAYERS`).
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("testbed", "solvers")

KINDS = ("module", "function", "typing")


@dataclass(frozen=True)
class Edge:
    """One import: ``source`` loads ``target`` (both dotted module names)."""

    source: str
    target: str
    kind: str
    line: int


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Every module of :data:`PACKAGES` under ``root``: dotted name → file."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> Iterator[tuple[ast.Import | ast.ImportFrom, str]]:
    """Every import statement of ``tree`` with its kind (see the module docstring)."""
    stack: list[tuple[ast.AST, str]] = [(tree, "module")]
    while stack:
        node, kind = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, kind
                continue
            child_kind = kind
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) \
                    and kind == "module":
                child_kind = "function"
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.body:
                    stack.append((sub, "typing"))
                for sub in child.orelse:
                    stack.append((sub, child_kind))
                continue
            stack.append((child, child_kind))


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute name of a ``from`` import's module (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if not is_package:
        base.pop()
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _with_packages(target: str, importer: str, modules: dict[str, Path]) -> Iterator[str]:
    """``target`` and the packages it runs on the way, without the importer's own."""
    parts = target.split(".")
    own = {".".join(importer.split(".")[:i]) for i in range(1, importer.count(".") + 2)}
    for i in range(1, len(parts) + 1):
        name = ".".join(parts[:i])
        if name in modules and name != importer and (name == target or name not in own):
            yield name


def edges(modules: dict[str, Path] | None = None) -> list[Edge]:
    """Every import from a project module to another, with its kind."""
    modules = module_files() if modules is None else modules
    found: set[Edge] = set()
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node, kind in _imports(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = _resolve(module, is_package, node)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in modules else base)
            for target in targets:
                for name in _with_packages(target, module, modules):
                    found.add(Edge(module, name, kind, node.lineno))
    return sorted(found, key=lambda e: (e.source, e.target, KINDS.index(e.kind), e.line))


def graph(all_edges: Iterable[Edge], kinds: Iterable[str]) -> dict[str, set[str]]:
    """The adjacency of the edges of the given kinds."""
    wanted = set(kinds)
    adjacency: dict[str, set[str]] = {}
    for edge in all_edges:
        if edge.kind in wanted:
            adjacency.setdefault(edge.source, set()).add(edge.target)
    return adjacency


def cycles(adjacency: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted, and
    the modules that import themselves."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    counter = 0

    def visit(start: str) -> None:
        nonlocal counter
        work: list[tuple[str, Iterator[str]]] = [(start, iter(sorted(adjacency.get(start, ()))))]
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
                    work.append((child, iter(sorted(adjacency.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1 or node in adjacency.get(node, ()):
                    components.append(sorted(component))

    for node in sorted(adjacency):
        if node not in index:
            visit(node)
    return sorted(components)


def in_layer(module: str, prefixes: Iterable[str]) -> bool:
    """Whether ``module`` is one of ``prefixes`` or inside one of those packages."""
    return any(module == p or module.startswith(p + ".") for p in prefixes)


LAYERS: dict[str, tuple[str, ...]] = {
    "core": ("testbed.errors", "testbed.poses", "testbed.robots", "testbed.verify",
             "testbed.plugins", "testbed.atomic"),
}
"""The core: modules that import only each other (and no harness module, no ``solvers``)."""


def layer_breaks(all_edges: Iterable[Edge], layer: str = "core") -> list[Edge]:
    """The run-time imports (module or function level) that leave ``layer``."""
    members = LAYERS[layer]
    return [e for e in all_edges if e.kind != "typing" and in_layer(e.source, members)
            and not in_layer(e.target, members)]


def _print_cycles(title: str, all_edges: list[Edge], kinds: tuple[str, ...]) -> None:
    found = cycles(graph(all_edges, kinds))
    print(f"{title}: {len(found)}")
    for component in found:
        members = set(component)
        print("  " + ", ".join(component))
        for edge in all_edges:
            if edge.kind in kinds and edge.source in members and edge.target in members:
                print(f"    {edge.source} -> {edge.target} ({edge.kind}, line {edge.line})")


def main() -> int:
    """Print the cycles and the broken layer rules; exit status 1 if there are any."""
    all_edges = edges()
    _print_cycles("cycles at import time", all_edges, ("module",))
    _print_cycles("cycles with function-level imports", all_edges, ("module", "function"))
    breaks = layer_breaks(all_edges)
    print(f"imports leaving the core: {len(breaks)}")
    for edge in breaks:
        print(f"  {edge.source} -> {edge.target} ({edge.kind}, line {edge.line})")
    return int(bool(breaks or cycles(graph(all_edges, KINDS[:2]))))


if __name__ == "__main__":
    sys.exit(main())
