"""The package's import graph: layers that only look down, and no circle.

Every ``import`` of a quadjax module counts, the lazy ones inside functions too: a lazy
import is still a dependency, only a later one.
"""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

LAYERS = [
    ("core", {"optional", "errors", "files", "schema", "resources", "rotations", "params", "swarm",
              "dynamics", "integrators", "sim", "render"}),
    ("controllers", {"controllers"}),
    ("plant", {"plant"}),
    ("tasks", {"tasks", "registry"}),
    ("envs", {"envs"}),
    ("sysid", {"sysid"}),
    ("training", {"training"}),
    ("front door", {"cli", "demo", "schema_export"}),
]  # fmt: skip
"""Bottom up; a module may import its own layer and those below it."""


def _modules() -> dict[str, Path]:
    out = {}
    for f in (SRC / "quadjax").rglob("*.py"):
        parts = list(f.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _imports(name: str, path: Path, known) -> set[str]:
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.add(module)
            out |= {f"{module}.{a.name}" for a in node.names}
    return {m for m in out if m in known and m != name}


def _graph():
    mods = _modules()
    return {name: _imports(name, path, mods) for name, path in mods.items()}


def _layer(module: str) -> int:
    if module == "quadjax":
        return len(LAYERS)  # the package's front door re-exports from every layer
    top = module.split(".")[1]
    for i, (_, members) in enumerate(LAYERS):
        if top in members:
            return i
    raise AssertionError(f"{module}: in no layer of tests/test_import_graph.py")


def test_every_module_imports_only_its_layer_and_those_below():
    graph = _graph()
    wrong = [
        f"{m} ({LAYERS[_layer(m)][0]}) imports {d} ({LAYERS[_layer(d)][0]})"
        for m, deps in sorted(graph.items())
        for d in sorted(deps)
        if _layer(d) > _layer(m)
    ]
    assert not wrong, "\n".join(wrong)


def _circles(graph) -> list[str]:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    circles = []

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                circles.append(" -> ".join(path[path.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return circles


def test_the_import_graph_has_no_circle():
    circles = _circles(_graph())
    assert not circles, "\n".join(circles)


def test_the_checks_see_circles_and_lazy_imports():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a -> b -> c -> a"]
    assert _circles({"a": {"b"}, "b": set()}) == []
    graph = _graph()
    assert "quadjax.dynamics" in graph["quadjax.sim"]
    assert "quadjax.training.compilation" in graph["quadjax.cli"]  # imported in a function
    assert _layer("quadjax.dynamics") < _layer("quadjax.envs.core") < _layer("quadjax.cli")
