"""The layers, read from the code: every import of every module (function-level ones
too) forms a graph over ``ilc_gym`` and ``agents`` that has no cycle and only points
down the layers.

The graph is built with ``ast``, not by importing, so an import inside a function (a
lazy import that hides a circle at import time) counts like any other. An edge goes
to the most specific module named: ``from ilc_gym.sim import kernel`` is an edge to
``ilc_gym.sim.kernel``, ``from ilc_gym import run_ilc`` one to the ``ilc_gym``
package itself. The parent packages that Python imports on the way are not edges.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ilc_gym", "agents")

#: ilc_gym's layers, lowest first: a module may import its own layer and those below
ILC_LAYERS = ("common", "physics", "sim", "envs", ("bench", "reproduce"), "cli")
#: agents' layers, lowest first (sb3_vec: the SB3 adapter of the vector env)
AGENT_LAYERS = ("sb3_vec", "tuners", "study")


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted name -> source file of every module of the two packages."""
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


def imported_names(name: str, path: Path) -> list[str]:
    """Every dotted name the module imports, anywhere in its body (relative ones
    resolved), as written: ``from a.b import c`` gives ``a.b.c``."""
    is_pkg = path.name == "__init__.py"
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                here = name.split(".") if is_pkg else name.split(".")[:-1]
                here = here[: len(here) - (node.level - 1)]
                base = ".".join([*here, base] if base else here)
            names += [f"{base}.{a.name}" for a in node.names]
    return names


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (the most specific module named)."""
    graph = {}
    for name, path in mods.items():
        deps = set()
        for target in imported_names(name, path):
            while target and target not in mods:
                target = target.rpartition(".")[0]
            if target and target != name:
                deps.add(target)
        graph[name] = deps
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected component of two or more
    modules (Tarjan), each component's smallest module first."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for comp in components:
        start = min(comp)
        # breadth-first within the component: the shortest way from start back to start
        paths = {w: [start, w] for w in sorted(graph[start] & comp)}
        frontier = list(paths)
        while start not in paths:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & comp):
                    if w not in paths:
                        paths[w] = [*paths[v], w]
                        nxt.append(w)
            frontier = nxt
        cycles.append(paths[start])
    return sorted(cycles)


GRAPH = import_graph(module_files())


def _layer(name: str, layers: tuple) -> int | None:
    """The layer index of a module of a package (None for the package facade itself)."""
    parts = name.split(".")
    if len(parts) < 2:
        return None
    for i, layer in enumerate(layers):
        if parts[1] in (layer if isinstance(layer, tuple) else (layer,)):
            return i
    raise AssertionError(f"{name} is in no layer of {layers}: add its package to the test")


def test_the_cycle_finder_names_a_planted_cycle_and_passes_a_tree():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_the_graph_sees_function_level_and_type_checking_imports(tmp_path):
    pkg = tmp_path / "ilc_gym"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from ilc_gym import b\n")
    (pkg / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n"
    )
    (tmp_path / "agents").mkdir()
    graph = import_graph(module_files(tmp_path))
    assert graph["ilc_gym.a"] == {"ilc_gym.b"} and graph["ilc_gym.b"] == {"ilc_gym.a"}
    assert find_cycles(graph) == [["ilc_gym.a", "ilc_gym.b", "ilc_gym.a"]]


def test_the_packages_have_no_import_cycle():
    cycles = [" -> ".join(c) for c in find_cycles(GRAPH)]
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_graph_covers_every_layer():
    # a guard against a silently empty graph (a wrong ROOT, a renamed package)
    assert {"ilc_gym.sim.kernel", "ilc_gym.envs.core", "agents.tuners.protocol"} <= set(GRAPH)
    assert "ilc_gym.sim.simulator" in GRAPH["ilc_gym.sim.digital"]


@pytest.mark.parametrize(("package", "layers"), [("ilc_gym", ILC_LAYERS), ("agents", AGENT_LAYERS)])
def test_imports_point_down_the_layers_and_never_at_the_facade(package, layers):
    bad = []
    for name, deps in GRAPH.items():
        if not name.startswith(package + "."):
            continue
        mine = _layer(name, layers)
        for dep in deps:
            if dep == package:
                bad.append(f"{name} imports the {package} facade")
            elif dep.startswith(package + ".") and _layer(dep, layers) > mine:
                bad.append(f"{name} imports {dep}, a layer above it")
    assert not bad, "\n".join(sorted(bad))


def test_ilc_gym_imports_nothing_of_agents_nor_an_rl_library():
    bad = [
        f"{name} imports {target}"
        for name, path in module_files().items()
        if name.split(".")[0] == "ilc_gym"
        for target in imported_names(name, path)
        if target.split(".")[0] in ("agents", "stable_baselines3", "torch")
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer", ["common", "physics", "sim"])
def test_the_layers_below_the_envs_import_no_gymnasium(layer):
    bad = [
        f"{name} imports {target}"
        for name, path in module_files().items()
        if name.startswith(f"ilc_gym.{layer}")
        for target in imported_names(name, path)
        if target.split(".")[0] == "gymnasium"
    ]
    assert not bad, "\n".join(bad)
