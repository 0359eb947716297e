"""The package's import graph, read from the source with ast: one-way (no cycle, counting the
imports inside functions too), the shared reporting package below the reports that use it, and
no module reaching into another's private names."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "rlbam"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, str | None, str | None]]:
    """(rlbam module, name taken from it or None, the local name bound to the module or None)
    for every import of the file, relative ones resolved; ``from package import module`` counts
    as importing the module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, None, a.asname) for a in node.names if a.name.split(".")[0] == "rlbam"]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                kept = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(kept + ([node.module] if node.module else []))
            if base.split(".")[0] != "rlbam":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, None, a.asname or a.name) if sub in MODULES else (base, a.name, None))
    return out


def _graph() -> dict[str, set[str]]:
    return {name: {m for m, _, _ in _imports(name, path) if m in MODULES and m != name}
            for name, path in MODULES.items()}


def _reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for m in graph[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    return seen


def test_the_graph_is_read_from_the_source():
    graph = _graph()
    # a few edges every reader of the code can check, so an empty graph cannot pass
    assert "rlbam.study.stats" in graph["rlbam.study.claims"]
    assert "rlbam.reporting.document" in graph["rlbam.study.report"]
    assert "rlbam.reporting.document" in graph["rlbam.validation.report"]
    assert len(graph) > 50 and sum(map(len, graph.values())) > 100


def test_no_import_cycle_within_rlbam():
    try:
        tuple(graphlib.TopologicalSorter(_graph()).static_order())
    except graphlib.CycleError as err:
        pytest.fail(f"import cycle: {' -> '.join(err.args[1])}")


#: The layers, lowest first: a module may import its own layer and those before it, never one
#: after (rlbam/__init__.py and each package's docstring say the same). The runtime and its ROS
#: shells are one layer; the top-level ``rlbam`` package (the env registration) is outside it.
LAYERS = (
    ("rlbam.files",),
    ("rlbam.reporting",),
    ("rlbam.world",),
    ("rlbam.envs",),
    ("rlbam.agents",),
    ("rlbam.learning",),
    ("rlbam.runtime",),
    ("rlbam.study",),
    ("rlbam.validation",),
    ("rlbam.cross_profile",),
    ("rlbam.cli", "rlbam.__main__"),
)


def _layer(module: str) -> int | None:
    for i, packages in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in packages):
            return i
    return None


def test_every_module_sits_in_a_layer_package():
    loose = sorted(m for m in MODULES if m != "rlbam" and _layer(m) is None)
    assert not loose, f"modules outside every layer package (put each in one): {loose}"


def test_no_module_imports_a_layer_above_its_own():
    up = sorted(f"{a} (layer {_layer(a)}) -> {b} (layer {_layer(b)})" for a, targets in _graph().items()
                for b in targets if a != "rlbam" and b != "rlbam" and _layer(b) > _layer(a))
    assert not up, "upward imports:\n" + "\n".join(up)


def test_the_layer_check_sees_an_upward_import():
    # the check must be able to fail: the evaluation importing the study is refused
    assert _layer("rlbam.learning.evaluation") < _layer("rlbam.study.stats")
    assert _layer("rlbam.runtime.ros.bridge") == _layer("rlbam.runtime.loop")
    assert _layer("rlbam.files.jsonio") == 0


def test_the_reporting_package_imports_no_report_that_uses_it():
    graph = _graph()
    for name in [m for m in MODULES if m.startswith("rlbam.reporting")]:
        above = {m for m in _reachable(graph, name) if m.startswith(("rlbam.study", "rlbam.validation", "rlbam.cli"))}
        assert not above, f"{name} reaches {sorted(above)}"


def _private(attr: str) -> bool:
    return attr.startswith("_") and not attr.startswith("__")


def test_no_module_imports_a_private_name_of_another():
    found = []
    for name, path in MODULES.items():
        aliases = {}  # local name -> the rlbam module bound to it
        for module, taken, bound in _imports(name, path):
            if taken is not None and _private(taken):
                found.append(f"{name}: from {module} import {taken}")
            if bound is not None and module != name:
                aliases[bound] = module
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and _private(node.attr)):
                found.append(f"{name}: {aliases[node.value.id]}.{node.attr}")
    left = sorted(set(found))
    assert not left, "private names used across modules:\n" + "\n".join(left)
