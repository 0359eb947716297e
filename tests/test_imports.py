"""The package's import graph, read from the source with ast: one-way (no cycle, counting the
imports inside functions too), the shared reporting package below the reports that use it, and
no module reaching into another's private names."""

from __future__ import annotations

import ast
import graphlib
import re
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


#: A module a newcomer can read in one sitting; past this, split it by what it holds.
MAX_MODULE_LINES = 600


def test_no_module_is_over_600_lines():
    long = {m: n for m, path in MODULES.items() if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split each by what it holds): {long}"


def test_every_package_docstring_states_its_layer():
    # each package says what it holds and what it may import: its layer number, as LAYERS has it
    wrong = []
    for name, path in MODULES.items():
        if path.name != "__init__.py" or name == "rlbam":
            continue
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        if not re.search(rf"\b[Ll]ayer {_layer(name)}\b", doc) or "import" not in doc or len(doc) < 120:
            wrong.append(name)
    assert not wrong, f"package docstrings without what they hold and 'Layer N: may import ...': {wrong}"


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


TESTS = {f"tests.{p.stem}": p for p in sorted((SRC.parent / "tests").glob("*.py"))}


def test_no_module_imports_a_private_name_of_another():
    found = []
    for name, path in {**MODULES, **TESTS}.items():
        aliases = {}  # local name -> the rlbam module bound to it
        for module, taken, bound in _imports(name, path):
            if taken is not None and _private(taken):
                found.append(f"{name}: from {module} import {taken}")
            if bound is not None and module != name:
                aliases[bound] = module
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and _private(node.attr)):
                if (name, node.attr) not in ALLOWED_REACHES:  # the tests' justified few, below
                    found.append(f"{name}: {aliases[node.value.id]}.{node.attr}")
    left = sorted(set(found))
    assert not left, "private names used across modules:\n" + "\n".join(left)


# ------------------------------------------------------------------ reaches into objects
#
# ``obj._x`` is a reach into another module's object when nothing in the module itself defines
# ``_x`` (a def, a class-body or module name, a ``self._x``/``cls._x`` assignment): the object's
# class then lives elsewhere. A class whose base is defined in another module must not touch
# that base's private attributes either, reading or writing (``self._state = ...`` in a subclass
# writes the base's state). The check goes by names, not types: a name defined in the module
# itself is trusted, so two classes of one module share their privates (a module is the unit
# of privacy here, as for ``from m import _x``).


def _own_privates(tree: ast.AST) -> set[str]:
    """The private names a module defines itself."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
              and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
    return {n for n in out if _private(n)}


def _class_privates(cls: ast.ClassDef) -> set[str]:
    """The private attributes a class defines: its methods and class-body names, and what its
    methods assign to ``self._x`` / ``cls._x``."""
    return _own_privates(ast.Module(body=cls.body, type_ignores=[])) - {
        n.id for n in ast.walk(cls) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)
        and not any(n is t for s in cls.body if isinstance(s, (ast.Assign, ast.AnnAssign))
                    for t in ast.walk(s))}


def _imported_names(module: str, tree: ast.AST, is_package: bool) -> dict[str, tuple[str, str]]:
    """Local name -> (rlbam module, name in it) for ``from rlbam.m import Name [as local]``."""
    package = module if is_package else module.rpartition(".")[0]
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                kept = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(kept + ([node.module] if node.module else []))
            if base.split(".")[0] == "rlbam":
                out.update({a.asname or a.name: (base, a.name) for a in node.names})
    return out


def attribute_reaches(sources: dict[str, tuple[str, bool]]) -> list[tuple[str, str, str]]:
    """Every ``obj._x`` reach across modules in ``sources`` (module -> (source, is a package)),
    as (module, the private name, ``"line: what"``); see the comment above for the rule."""
    trees = {m: ast.parse(text) for m, (text, _) in sources.items()}
    imported = {m: _imported_names(m, t, sources[m][1]) for m, t in trees.items()}
    classes = {m: {n.name: n for n in ast.walk(t) if isinstance(n, ast.ClassDef)} for m, t in trees.items()}

    def resolve(module: str, name: str, depth: int = 0) -> tuple[str, ast.ClassDef] | None:
        """Where a class named in ``module`` is defined (through re-exports)."""
        if name in classes.get(module, {}):
            return module, classes[module][name]
        if depth < 5 and name in imported.get(module, {}):
            return resolve(*imported[module][name], depth=depth + 1)
        return None

    def foreign_base_privates(module: str, cls: ast.ClassDef, depth: int = 0) -> set[str]:
        """The private attributes of ``cls``'s bases (transitively) defined in other modules."""
        out: set[str] = set()
        for base in cls.bases:
            if not isinstance(base, ast.Name) or depth > 10:
                continue
            found = resolve(module, base.id)
            if found is None:
                continue
            where, base_cls = found
            if where != module:
                out |= _class_privates(base_cls)
            out |= foreign_base_privates(where, base_cls, depth + 1)
        return out

    found: list[tuple[str, str, str]] = []
    for module, tree in trees.items():
        own = _own_privates(tree)
        inherited: dict[int, set[str]] = {}  # id of an Attribute node -> its class's foreign base privates
        for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
            privates = foreign_base_privates(module, cls)
            for node in ast.walk(cls):
                if isinstance(node, ast.Attribute):
                    inherited[id(node)] = privates
            # overriding a base's private method or class attribute is a reach too
            found += [(module, name, f"{s.lineno}: {cls.name}.{name} overrides a private of a base elsewhere")
                      for s in cls.body for name in _defined_names(s) if name in privates]
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and _private(node.attr)):
                continue
            on_self = ((isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                       or (isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
                           and node.value.func.id == "super"))
            if node.attr not in own or (on_self and node.attr in inherited.get(id(node), set())):
                found.append((module, node.attr, f"{node.lineno}: {ast.unparse(node)}"))
    return found


def _defined_names(statement: ast.stmt) -> list[str]:
    """The names a class-body statement defines (a method, a nested class, assigned names)."""
    if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [statement.name]
    targets = statement.targets if isinstance(statement, ast.Assign) else (
        [statement.target] if isinstance(statement, ast.AnnAssign) else [])
    return [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]


#: Underscored names that are another package's documented interface, not its private state.
FOREIGN_CONVENTIONS = {
    "_exit": "os._exit, documented in the standard library (leave without running atexit handlers)",
    "_type": "genpy/rospy message and service classes name their type so (rospy's own API)",
    "_md5sum": "genpy message classes carry their checksum so (rosbag and rospy check it)",
    "_full_text": "genpy message classes carry their definition so (what a bag's connection records)",
    "_request_class": "rospy service classes name their request type so",
}

#: (module, private name) -> why the reach stays. The entries of other issues' modules are for
#: the lead to remove once those branches merge; an entry that matches nothing fails the test.
ALLOWED_REACHES = {
    # tests: white-box checks whose point is the private part itself
    ("tests.test_dql", "_adam"): "a spy on the Adam step reads the gradient of the TD target (Eq. 1)",
    ("tests.test_learning_curves_report", "_bars"): "one figure helper's paper markers, without a whole figure",
    ("tests.test_option_table", "_actions"): "argparse lists a parser's options nowhere public",
}


def _sources_of_package_and_tests() -> dict[str, tuple[str, bool]]:
    out = {name: (path.read_text(encoding="utf-8"), path.name == "__init__.py") for name, path in MODULES.items()}
    out.update({name: (path.read_text(encoding="utf-8"), False) for name, path in TESTS.items()})
    return out


def test_no_module_or_test_reaches_into_another_modules_objects():
    reaches = [r for r in attribute_reaches(_sources_of_package_and_tests()) if r[1] not in FOREIGN_CONVENTIONS]
    left = sorted(f"{m}:{where}" for m, name, where in reaches if (m, name) not in ALLOWED_REACHES)
    assert not left, "private attributes of another module's objects:\n" + "\n".join(left)
    stale = sorted(set(ALLOWED_REACHES) - {(m, name) for m, name, _ in reaches})
    assert not stale, f"allow-list entries that match nothing any more (remove them): {stale}"


SYNTHETIC = {
    "rlbam.base": ("""
class Base:
    def __init__(self):
        self._state = 0
    def _hook(self):
        return self._state
""", False),
    "rlbam.user": ("""
from rlbam.base import Base

class Child(Base):
    def _hook(self):                 # overrides the base's private hook
        self._state = 1              # writes the base's private state
        return super()._hook()

class Own:
    def __init__(self):
        self._mine = 0
    def peek(self, other):
        return other._mine           # the module's own private name: fine

def reach(obj):
    return obj._elsewhere            # defined in no line of this module
""", False),
}


def test_the_reach_check_sees_each_kind_of_reach():
    found = {(m, name, where.split(":")[0]) for m, name, where in attribute_reaches(SYNTHETIC)}
    assert found == {
        ("rlbam.user", "_hook", "5"),       # the override
        ("rlbam.user", "_state", "6"),      # the write into the base's state
        ("rlbam.user", "_hook", "7"),       # super()._hook
        ("rlbam.user", "_elsewhere", "16"),
    }
