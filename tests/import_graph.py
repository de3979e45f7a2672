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
import textwrap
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
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node, kind
            continue
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) \
                and kind == "module":
            kind = "function"
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack += [(sub, "typing") for sub in node.body]
            stack += [(sub, kind) for sub in node.orelse]
            continue
        stack += [(child, kind) for child in ast.iter_child_nodes(node)]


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


@dataclass(frozen=True)
class Layer:
    """One layer of the project: its name, what it is, and the modules it holds (a name holds
    that module and, for a package, every module inside it; the longest name decides)."""

    name: str
    says: str
    holds: tuple[str, ...]


LAYERS: tuple[Layer, ...] = (
    Layer("interfaces", "what a user calls: the Python API and the command line",
          ("testbed.api", "testbed.cli", "testbed.__main__")),
    Layer("tools", "benchmarks, paper reproductions, renders, ROS, the viewer, the config docs",
          ("testbed.bag", "testbed.bench", "testbed.bench_rules", "testbed.config_docs",
           "testbed.foxglove_shot", "testbed.hot_path_bench", "testbed.overhead",
           "testbed.reproduce", "testbed.ros_bench", "testbed.ros_node", "testbed.ros_scene",
           "testbed.scale_bench", "testbed.simulate", "testbed.stream_bench",
           "testbed.tracking_bench", "testbed.viewer")),
    Layer("analysis", "what a finished run says: reports, figures, tables, comparisons",
          ("testbed.compare", "testbed.feasible_figure", "testbed.figures",
           "testbed.group_stats", "testbed.latex", "testbed.report", "testbed.reverify")),
    Layer("harness", "configs, task kinds, the run and its crash-safe directory, the schema",
          ("testbed.config", "testbed.config_template", "testbed.dry_run", "testbed.executors",
           "testbed.integrity", "testbed.journal", "testbed.metadata", "testbed.paths",
           "testbed.plan", "testbed.results", "testbed.runner", "testbed.shard_run",
           "testbed.shards", "testbed.staging", "testbed.targets", "testbed.tasks",
           "testbed.verify_batch")),
    Layer("solvers", "the solvers behind one interface, and their registry",
          ("solvers",)),
    Layer("core", "the model every layer shares: errors, poses, robots, verdicts, files",
          ("testbed", "testbed.errors", "testbed.files", "testbed.metrics", "testbed.plugins",
           "testbed.poses", "testbed.robots", "testbed.suggest", "testbed.verify")),
)
"""The layers, top first. A module imports only from its own layer and the layers below it
(function-level imports included, ``if TYPE_CHECKING:`` left out), except :data:`EXCEPTIONS`:
the core imports nothing but itself, ``solvers`` nothing but itself and the core.
``docs/developers.md`` shows them (:func:`picture`)."""

EXCEPTIONS: dict[tuple[str, str], str] = {
    ("testbed.results", "testbed.report"): "Results.summary, the report's aggregates",
    ("testbed.results", "testbed.figures"): "Results.plot, the report's figures",
}
"""The imports that run up a layer today (function level), with what needs them: the
conveniences of :class:`testbed.results.Results` that call the analysis above it."""


def layer_of(module: str) -> Layer | None:
    """The layer that holds ``module`` (the longest name that holds it), or None."""
    best: tuple[int, Layer] | None = None
    for layer in LAYERS:
        for name in layer.holds:
            if in_layer(module, (name,)) and (best is None or len(name) > best[0]):
                best = (len(name), layer)
    return None if best is None else best[1]


def upward(all_edges: Iterable[Edge]) -> list[Edge]:
    """The run-time imports from a layer to a layer above it (:data:`EXCEPTIONS` included)."""
    rank = {layer.name: i for i, layer in enumerate(LAYERS)}  # 0 = top
    out = []
    for edge in all_edges:
        source, target = layer_of(edge.source), layer_of(edge.target)
        if edge.kind != "typing" and source and target and rank[target.name] < rank[source.name]:
            out.append(edge)
    return out


def _shown(module: str) -> str:
    """A module as the picture names it, inside its top package: a package as ``name/``, a
    top package's own ``__init__`` as such."""
    parts = module.split(".")[1:]
    if not parts:
        return "__init__ (the lazy face)" if module == "testbed" else "__init__"
    package = len(parts) > 1 or module in PACKAGE_NAMES
    return parts[0] + ("/" if package else "")


PACKAGE_NAMES = ("testbed.robots", "testbed.tasks", "testbed.viewer", "solvers.arm_angle")
"""The subpackages (shown as one name each)."""


def picture(modules: dict[str, Path] | None = None, width: int = 96) -> str:
    """The layers as text, top first: each layer's modules and the layers its imports reach
    (measured from the code), then :data:`EXCEPTIONS`. ``docs/developers.md`` holds it."""
    modules = module_files() if modules is None else modules
    all_edges = [e for e in edges(modules) if e.kind != "typing"]
    lines = []
    for layer in LAYERS:
        names: dict[str, list[str]] = {}
        for module in sorted(m for m in modules if layer_of(m) is layer):
            shown = names.setdefault(module.split(".")[0], [])
            if _shown(module) not in shown:
                shown.append(_shown(module))
        reached = {getattr(layer_of(e.target), "name", None) for e in all_edges
                   if layer_of(e.source) is layer and (e.source, e.target) not in EXCEPTIONS}
        below = [other.name for other in LAYERS if other is not layer and other.name in reached]
        lines.append(f"{layer.name:<11} {layer.says}")
        for package, shown in names.items():
            lines += textwrap.wrap(f"{package}/: " + ", ".join(shown), width,
                                   initial_indent=" " * 12, subsequent_indent=" " * 14,
                                   break_on_hyphens=False)
        lines.append(" " * 12 + ("↓ imports " + ", ".join(below) if below
                                 else "imports no other layer"))
    lines += ["", "up a layer (function level), to be removed:"]
    lines += [f"  {source} -> {target}: {why}" for (source, target), why in EXCEPTIONS.items()]
    return "\n".join(lines) + "\n"


DOCS = ROOT / "docs" / "developers.md"
BEGIN, END = "<!-- layers: begin -->", "<!-- layers: end -->"


def docs_picture(path: Path = DOCS) -> str:
    """The text between the layer markers of the developer guide, inside its fence."""
    text = path.read_text(encoding="utf-8")
    body = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip("\n").splitlines()
    return "\n".join(body[1:-1]) + "\n"


def write_docs_picture(path: Path = DOCS) -> None:
    """Write :func:`picture` between the layer markers of the developer guide."""
    head, rest = path.read_text(encoding="utf-8").split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    path.write_text(f"{head}{BEGIN}\n```text\n{picture()}```\n{END}{tail}", encoding="utf-8")


def _print_cycles(title: str, all_edges: list[Edge], kinds: tuple[str, ...]) -> None:
    found = cycles(graph(all_edges, kinds))
    print(f"{title}: {len(found)}")
    for component in found:
        members = set(component)
        print("  " + ", ".join(component))
        for edge in all_edges:
            if edge.kind in kinds and edge.source in members and edge.target in members:
                print(f"    {edge.source} -> {edge.target} ({edge.kind}, line {edge.line})")


def main(argv: list[str] | None = None) -> int:
    """Print the cycles and the imports up a layer; exit status 1 if there are any besides
    :data:`EXCEPTIONS`. ``--picture`` prints :func:`picture`; ``--write-docs`` writes it into
    the developer guide."""
    argv = sys.argv[1:] if argv is None else argv
    if "--picture" in argv:
        print(picture(), end="")
        return 0
    if "--write-docs" in argv:
        write_docs_picture()
        return 0
    all_edges = edges()
    _print_cycles("cycles at import time", all_edges, ("module",))
    _print_cycles("cycles with function-level imports", all_edges, ("module", "function"))
    up = upward(all_edges)
    print(f"imports up a layer: {len(up)}")
    for edge in up:
        known = "  (known: EXCEPTIONS)" if (edge.source, edge.target) in EXCEPTIONS else ""
        print(f"  {edge.source} -> {edge.target} ({edge.kind}, line {edge.line}){known}")
    unknown = [e for e in up if (e.source, e.target) not in EXCEPTIONS]
    rest = [e for e in all_edges if (e.source, e.target) not in EXCEPTIONS]
    return int(bool(unknown or cycles(graph(rest, KINDS[:2]))))


if __name__ == "__main__":
    sys.exit(main())
