"""The import structure of ``testbed/`` and ``solvers/``, read from the source (nothing is
imported): no import cycle, every module in one layer, imports only down the layers, and the
developer guide's picture of the layers as the code has it (:mod:`tests.import_graph`)."""

from __future__ import annotations

import ast

from tests import import_graph as ig


def _where(found: list[ig.Edge]) -> str:
    return "\n".join(f"{e.source} -> {e.target} ({e.kind}, line {e.line})" for e in found)


def test_no_import_cycle_at_import_time():
    assert ig.cycles(ig.graph(ig.edges(), ["module"])) == []


def test_no_import_cycle_with_function_level_imports_but_the_known_ones():
    """Function-level imports count too (they run when called); the only cycles left pass
    through an import of :data:`tests.import_graph.EXCEPTIONS`."""
    rest = [e for e in ig.edges() if (e.source, e.target) not in ig.EXCEPTIONS]
    assert ig.cycles(ig.graph(rest, ["module", "function"])) == []


def test_every_module_is_in_one_layer():
    assert [m for m in ig.module_files() if ig.layer_of(m) is None] == []
    held = [name for layer in ig.LAYERS for name in layer.holds]
    assert len(held) == len(set(held))
    assert all(name in ig.module_files() for name in held)


def test_imports_run_down_the_layers():
    up = ig.upward(ig.edges())
    assert [e for e in up if (e.source, e.target) not in ig.EXCEPTIONS] == [], _where(up)
    assert {(e.source, e.target) for e in up} == set(ig.EXCEPTIONS), "an exception is gone: " \
        "remove it from tests/import_graph.py EXCEPTIONS and rewrite the guide's picture"


def test_the_core_imports_neither_the_harness_nor_solvers():
    core = next(layer for layer in ig.LAYERS if layer.name == "core")
    out = [e for e in ig.edges() if e.kind != "typing" and ig.layer_of(e.source) is core
           and ig.layer_of(e.target) is not core]
    assert out == [], _where(out)


def test_solvers_import_only_solvers_and_the_core():
    allowed = {"solvers", "core"}
    out = [e for e in ig.edges() if e.kind != "typing" and e.source.startswith("solvers")
           and getattr(ig.layer_of(e.target), "name", None) not in allowed]
    assert out == [], _where(out)


def test_the_graph_reads_imports_as_python_runs_them(tmp_path):
    """A toy tree: relative imports, submodules named by ``from``, packages run on the way,
    function-level and ``TYPE_CHECKING`` imports told apart."""
    files = {
        "testbed/__init__.py": "",
        "testbed/a.py": "from testbed.pkg import b\nfrom . import c\n",
        "testbed/c.py": "def f():\n    from testbed.pkg.b import x\n",
        "testbed/pkg/__init__.py": "from .b import x\n",
        "testbed/pkg/b.py": "from typing import TYPE_CHECKING\nx = 1\n"
                            "if TYPE_CHECKING:\n    from testbed import a\n",
        "solvers/__init__.py": "",
    }
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    found = {(e.source, e.target, e.kind) for e in ig.edges(ig.module_files(tmp_path))}
    assert found == {
        ("testbed.a", "testbed.pkg", "module"), ("testbed.a", "testbed.pkg.b", "module"),
        ("testbed.a", "testbed.c", "module"), ("testbed.c", "testbed.pkg", "function"),
        ("testbed.c", "testbed.pkg.b", "function"), ("testbed.pkg", "testbed.pkg.b", "module"),
        ("testbed.pkg.b", "testbed.a", "typing"),
    }
    assert ig.cycles({"a": {"b"}, "b": {"c", "a"}, "c": set(), "d": {"d"}}) == [["a", "b"],
                                                                                ["d"]]


def test_the_developer_guide_shows_the_layers_as_the_code_has_them():
    assert ig.docs_picture() == ig.picture(), \
        "the layers changed: python -m tests.import_graph --write-docs rewrites the picture"


ERRORS_ELSEWHERE = {
    "testbed.executors": {"WorkersLost", "ShardCrashed"},
    "testbed.shard_run": {"ForeignShardError"},
}
"""Public error classes defined outside :mod:`testbed.errors` (to be moved there)."""


def test_error_classes_are_defined_in_testbed_errors():
    """Every public exception class is in ``testbed/errors.py`` (a private one that only
    carries control flow inside a module, such as ``_DeadlineReached``, may stay)."""
    found: dict[str, set[str]] = {}
    for module, path in ig.module_files().items():
        if module == "testbed.errors":
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            bases = {getattr(b, "id", getattr(b, "attr", "")) for b in getattr(node, "bases", ())}
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_") and any(
                    b.endswith(("Error", "Exception", "Interrupt")) for b in bases):
                found.setdefault(module, set()).add(node.name)
    assert found == ERRORS_ELSEWHERE
