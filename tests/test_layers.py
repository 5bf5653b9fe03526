"""The package's import graph: no cycles, and no module imports a layer above its own.

The graph is read from the source with :mod:`ast`, so it includes function-level (deferred)
imports: a cycle hidden inside a function is still a cycle. Imports under
``if TYPE_CHECKING:`` are annotations only and never run, so they are left out.

Layers, lowest first (a module may import its own layer and those below)::

    0 core       ops/ flow/ metrics/                     pure math, torch only
    1 models     models/ data/ optim knn                 networks, data, optimiser schedule
    2 build/IO   models.build modelfile                  build from config + Dims; model files
    3 pipeline   pipeline inputs streaming evaluation    inference, scoring, export, drawing
                 export report/ viz/ bench/
    4 lit        lit/                                    Lightning only
    5 tasks      tasks/                                  orchestration
    6 commands   */__main__                              command-line entry points
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "prediflow"

#: Module-name prefix -> layer; the longest matching prefix wins. The package's own
#: ``__init__`` is layer 0; a new top-level module must be given a layer here.
LAYERS = {
    "prediflow.ops": 0,
    "prediflow.flow": 0,
    "prediflow.metrics": 0,
    "prediflow.models": 1,
    "prediflow.data": 1,
    "prediflow.optim": 1,
    "prediflow.knn": 1,
    "prediflow.models.build": 2,
    "prediflow.modelfile": 2,
    "prediflow.pipeline": 3,
    "prediflow.inputs": 3,
    "prediflow.streaming": 3,
    "prediflow.residuals": 3,
    "prediflow.evaluation": 3,
    "prediflow.export": 3,
    "prediflow.report": 3,
    "prediflow.viz": 3,
    "prediflow.bench": 3,
    "prediflow.lit": 4,
    "prediflow.tasks": 5,
}
COMMAND = 6  # any ``__main__`` module


def modules() -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of ``tree`` except the bodies of ``if TYPE_CHECKING:`` blocks."""
    out, todo = [], [tree]
    while todo:
        node = todo.pop()
        out.append(node)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere (module or function level)."""
    mods = modules()

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in mods.items():
        targets: set[str | None] = set()
        for node in _runtime_nodes(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets |= {resolve(a.name) for a in node.names if a.name.startswith("prediflow")}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("prediflow"):
                # ``from pkg import sub`` imports the submodule when there is one.
                targets |= {resolve(f"{node.module}.{a.name}") for a in node.names}
        graph[name] = {t for t in targets if t is not None and t != name}
    return graph


def layer(name: str) -> int:
    """The layer of a module (see the module docstring)."""
    if name.endswith(".__main__"):
        return COMMAND
    if name == "prediflow":
        return 0
    prefixes = [p for p in LAYERS if name == p or name.startswith(p + ".")]
    if not prefixes:
        raise KeyError(f"{name} has no layer: add it to LAYERS in {__file__}")
    return LAYERS[max(prefixes, key=len)]


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as ``[a, b, ..., a]``, or ``None`` if it is acyclic."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_find_cycle_finds_a_cycle_and_accepts_a_dag() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_function_level_imports() -> None:
    tree = "def f():\n    from prediflow.pipeline import PrediFlow\n"
    nodes = _runtime_nodes(ast.parse(tree))
    assert any(isinstance(n, ast.ImportFrom) and n.module == "prediflow.pipeline" for n in nodes)
    guarded = "if TYPE_CHECKING:\n    from prediflow.pipeline import PrediFlow\n"
    assert not any(isinstance(n, ast.ImportFrom) for n in _runtime_nodes(ast.parse(guarded)))


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_package_has_no_import_cycle(graph: dict[str, set[str]]) -> None:
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_every_module_has_a_layer() -> None:
    for name in modules():
        assert layer(name) in range(COMMAND + 1), name


def test_no_module_imports_a_higher_layer(graph: dict[str, set[str]]) -> None:
    upward = [
        f"{name} (layer {layer(name)}) -> {t} (layer {layer(t)})"
        for name, targets in sorted(graph.items())
        for t in sorted(targets)
        if layer(t) > layer(name)
    ]
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_the_layer_check_catches_an_upward_import() -> None:
    assert layer("prediflow.lit.refiner_module") > layer("prediflow.pipeline")
    assert layer("prediflow.models.build") > layer("prediflow.models.registry")
    assert layer("prediflow.viz.__main__") > layer("prediflow.tasks.evaluate")
    with pytest.raises(KeyError, match="no layer"):
        layer("prediflow.somewhere_new")
