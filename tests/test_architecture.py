"""The package's import graph, read statically: data flows one way (no circles).

An edge A -> B means module A imports B anywhere in its file (at the top, in a
function, under a condition). ``from P import n`` is an edge to ``P.n`` where
``n`` is a submodule of ``P`` and to ``P`` itself otherwise, so a name taken
from a package's ``__init__`` counts as importing everything that ``__init__``
imports. Python also runs the ``__init__`` of every package above an imported
module; that implicit edge is left out, or no package could re-export its own
submodules.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = "aicsm_jax"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> file, for every module and package under root."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is a module of the package."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in mods:
            return candidate
        parts.pop()
    return None


def _base(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    # a relative import counts from the module's package (itself for __init__)
    here = module.split(".") if is_package else module.split(".")[:-1]
    here = here[: len(here) - (node.level - 1)]
    return ".".join(here + ([node.module] if node.module else []))


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (see the module docstring)."""
    mods = modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for module, path in mods.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [_resolve(a.name, mods) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _base(node, module, is_package)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in mods else _resolve(base, mods))
            graph[module].update(t for t in targets if t and t != module)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as a path [a, b, ..., a], or None if there is none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n) :] + [n]
            if n not in state and (cycle := visit(n)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)):
            return cycle
    return None


def test_graph_sees_function_level_and_submodule_imports():
    """The reader sees what the circle check depends on (guards the reader)."""
    graph = import_graph()
    # the console's commands import their modules inside functions only
    assert "aicsm_jax.study" in graph["aicsm_jax.console.cmd_run"]
    # `from aicsm_jax import csm` is an edge to the submodule, not the package
    assert "aicsm_jax.csm" in graph["aicsm_jax.results.histories"]
    # a package's __init__ imports what it re-exports
    assert "aicsm_jax.tasks.protocol" in graph["aicsm_jax.tasks"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])


def test_layers():
    """The contracts of docs/architecture.md, edge by edge."""
    graph = import_graph()
    pkg = f"{PACKAGE}."
    for name in ("dmp", "power", "gp", "csm", "learning_rate", "acquisition"):
        for module in (
            m for m in graph if m == pkg + name or m.startswith(f"{pkg}{name}.")
        ):
            bad = {t for t in graph[module] if t.startswith(pkg + "tasks")}
            assert not bad, f"{module} imports {bad}"
    for module, targets in graph.items():
        if module.startswith(pkg + "tasks"):
            studies = {pkg + "study", pkg + "study_checks", pkg + "spec"}
            bad = targets & studies
            bad |= {
                t
                for t in targets
                if t.startswith(pkg + "results") or t.startswith(pkg + "learners")
            }
            assert not bad, f"{module} imports {bad}"
        # the results format knows nothing of the loop that saves to it
        if module.startswith(pkg + "results"):
            bad = targets & {pkg + "study", pkg + "study_checks"}
            assert not bad, f"{module} imports {bad}"
        # only the console's parser reaches into experiments/, for its subcommand
        if not module.startswith(pkg + "experiments"):
            bad = {t for t in targets if t.startswith(pkg + "experiments")}
            allowed = {pkg + "experiments.command"}
            assert bad <= (allowed if module == pkg + "console.parser" else set())
    assert not graph[pkg + "tasks.protocol"] - {pkg + "_types"}
    # the console sits on top: only the console imports its modules
    console = {pkg + "cli", pkg + "console"} | {
        m for m in graph if m.startswith(pkg + "console.")
    }
    for module, targets in graph.items():
        if module not in console:
            assert not targets & console, f"{module} imports {targets & console}"
    assert not graph[pkg + "console"], "console/__init__ stays empty"
    # a task's config holds checked values: it builds no task, runs no physics
    assert graph[pkg + "tasks.task_config"] <= {pkg + "batching", pkg + "tasks.scene"}
    # the tools' entry points into a task's physics take a task; they build none
    assert graph[pkg + "tasks.inspect"] <= {
        pkg + "_types",
        pkg + "tasks.base",
        pkg + "tasks.physics",
    }
    # the task choosers and the core's pieces sit below the schedule core
    for name in ("active", "random", "dasilva", "blocks", "refit", "context"):
        assert pkg + "learners.core" not in graph[f"{pkg}learners.{name}"], name
    assert pkg + "cli" not in set().union(*graph.values())
