"""The benchmarks name rlbam's API as it is: every ``from rlbam... import name`` in benchmarks/*.py
(inside functions and inside the child scripts they run, too) resolves.

A benchmark is run by hand, rarely, so a renamed function broke two of them unnoticed
(``dql_pool_size.py`` imported ``run_scene_episodes`` months after it became ``run_pool_once``;
``kernel_compile.py`` called a kernel with its old arguments). Imports written for an older
layout, in an ``except ImportError`` fallback for ``--previous`` checkouts, are left out.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


def _fallbacks(tree: ast.AST) -> set[int]:
    """ids of the import nodes inside an ``except ImportError`` (or ModuleNotFoundError) handler."""
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ExceptHandler) and node.type is not None:
            names = {n.id for n in ast.walk(node.type) if isinstance(n, ast.Name)}
            if names & {"ImportError", "ModuleNotFoundError"}:
                inside |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return inside


def _trees(path: Path) -> list[ast.AST]:
    """The benchmark's code and the child scripts it holds as strings (``CHILD = \"\"\"...\"\"\"``)."""
    tree = ast.parse(path.read_text())
    trees: list[ast.AST] = [tree]
    for node in ast.walk(tree):
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
                and any(isinstance(t, ast.Name) and "CHILD" in t.id for t in node.targets)):
            trees.append(ast.parse(node.value.value))
    return trees


def _imports(path: Path) -> list[tuple[str, str | None]]:
    found: list[tuple[str, str | None]] = []
    for tree in _trees(path):
        skip = _fallbacks(tree)
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "rlbam":
                found += [(node.module or "", alias.name) for alias in node.names]
            elif isinstance(node, ast.Import):
                found += [(alias.name, None) for alias in node.names if alias.name.split(".")[0] == "rlbam"]
    return found


def test_the_benchmarks_are_found():
    assert len(BENCHMARKS) >= 15 and any(p.name == "study_wall.py" for p in BENCHMARKS)
    assert ("rlbam.learning.crowd_evaluation", "run_pool_once") in _imports(
        next(p for p in BENCHMARKS if p.name == "dql_pool_size.py"))


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.name)
def test_every_rlbam_import_of_a_benchmark_resolves(path):
    for module, name in _imports(path):
        mod = importlib.import_module(module)
        if name is not None and not hasattr(mod, name):
            importlib.import_module(f"{module}.{name}")  # a submodule imported by name; raises if there is none
