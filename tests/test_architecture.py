"""The package's import graph, read from the source with ``ast``: no cycle, no upward import.

The layers (README, Architecture), lowest first; a module may import its own layer and the
layers below, never above:

    errors, validate, geometry, stats, tables, output, sphero
    learners, noise, camera
    robot, arena, sim
    controller, drivers, session, model_store, run_directory
    tracking, experiments, robots_file
    reports, live, reproduce
    ros
    cli, __main__

Cycles are checked twice: between the top-level units above (a package counts as one), and
between modules (a module importing ``driftlab.x`` depends on ``driftlab/x/__init__.py``).
Imports inside functions count too: they are dependencies all the same.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

import driftlab

PACKAGE = Path(driftlab.__file__).parent
LAYERS = (
    ("errors", "validate", "geometry", "geometry_kernel", "stats", "tables", "output", "sphero", "kernel", "simd"),
    ("learners", "noise", "camera"),
    ("robot", "arena", "sim"),
    ("controller", "drivers", "session", "model_store", "run_directory"),
    ("tracking", "experiments", "robots_file"),
    ("reports", "live", "reproduce"),
    ("ros",),
    ("cli", "__main__"),
)
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str) -> set[str]:
    """The driftlab modules ``name`` imports (resolved to modules that exist)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
        for target in targets:
            if target.split(".")[0] != "driftlab":
                continue
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


GRAPH = {name: imports(name) for name in MODULES}


def unit(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_every_unit_has_a_layer():
    units = {unit(m) for m in MODULES} - {None}
    assert units <= set(RANK), f"add {sorted(units - set(RANK))} to LAYERS (and to the README's architecture)"


def test_no_layer_imports_upward():
    upward = sorted(f"{m} imports {t}" for m, targets in GRAPH.items() for t in targets
                    if unit(m) and unit(t) and RANK[unit(t)] > RANK[unit(m)])
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_no_cycle_between_units():
    units: dict[str, set[str]] = defaultdict(set)
    for m, targets in GRAPH.items():
        for t in targets:
            if unit(m) and unit(t) and unit(m) != unit(t):
                units[unit(m)].add(unit(t))
    assert find_cycle(units) is None, f"import cycle between packages: {' -> '.join(find_cycle(units))}"


def test_no_cycle_between_modules():
    cycle = find_cycle(GRAPH)
    assert cycle is None, f"import cycle between modules: {' -> '.join(cycle)}"


@pytest.mark.parametrize("graph, cycle", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c", "a"]),
    ({"a": {"b"}, "b": {"c"}, "c": set()}, None),
])
def test_the_cycle_finder_finds_cycles(graph, cycle):
    assert find_cycle(graph) == cycle


def test_imports_are_read_from_the_source():
    assert "driftlab.experiments.simulation" in GRAPH["driftlab.reproduce"]
    assert "driftlab.reports.simulation_report" in GRAPH["driftlab.reproduce"]  # imported inside a function
    assert "driftlab.errors" in GRAPH["driftlab"]
