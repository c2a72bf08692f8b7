"""Architecture rules of the package, checked on the source with ``ast`` (nothing is imported).

What and why:

* no import cycle inside ``piezotail_env``: a cycle makes import order matter, yields
  partially-initialised modules and blocks splitting the package into layers. Imports inside
  functions count too: a deferred import hides a cycle, it does not remove it;
* no ``fidelity == "fast"``-style branch in the drivers (``simulate``, ``env``, ``sweep``,
  ``reproduce``, ``cli``, ``render``, ``agents/``): what a fidelity means lives in
  ``piezotail_env.solvers.registry``, so a new solver is one registration, not an edit of every driver;
* the physics (``structure/``, ``fluid/``, ``solvers/``, ``config``, ``kinematics``, ``diagnostics``,
  ``simulate``, ``tasks``) imports no RL stack (``gymnasium``, ``stable_baselines3``, ``torch``), so it
  stays usable and testable without it;
* ``agents/`` reads the task names from ``piezotail_env.tasks.TASKS`` instead of repeating them.

Each failure message names the file and line to change.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "piezotail_env"
PACKAGE_DIR = ROOT / PACKAGE
AGENTS_DIR = ROOT / "agents"

DRIVER_FILES = [f"{PACKAGE}/{name}.py" for name in ("simulate", "env", "sweep", "reproduce", "cli", "render")]
PHYSICS_DIRS = [f"{PACKAGE}/{name}" for name in ("structure", "fluid", "solvers")]
PHYSICS_FILES = [
    f"{PACKAGE}/{name}.py" for name in ("config", "kinematics", "diagnostics", "simulate", "tasks")
]
RL_PACKAGES = ("gymnasium", "stable_baselines3", "torch")
MAX_CYCLES_REPORTED = 50


# ---------------------------------------------------------------------------------------------------------
# Source walking and import collection
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Import:
    """One import statement (or one name of a ``from`` import), as written in the source."""

    module: str  # absolute dotted module of ``import m`` / ``from m import ...``; "" when unresolvable
    name: str | None  # the imported name of ``from m import name`` (None for ``import m``)
    path: str  # file relative to the repository root
    line: int
    deferred: bool  # inside a function or method (runs on call, not on import)
    type_checking: bool  # under ``if TYPE_CHECKING:`` (never runs)

    @property
    def where(self) -> str:
        kind = " (in a function)" if self.deferred else ""
        kind += " (under TYPE_CHECKING)" if self.type_checking else ""
        return f"{self.path}:{self.line}{kind}"


def rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def module_name(path: Path) -> str:
    """``piezotail_env/a/b.py`` -> ``piezotail_env.a.b``; ``.../a/__init__.py`` -> ``piezotail_env.a``."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def python_files(*dirs: Path) -> list[Path]:
    return sorted(p for d in dirs for p in d.rglob("*.py") if "__pycache__" not in p.parts)


def parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


class _ImportCollector(ast.NodeVisitor):
    """Every import of one file, at any depth (module level, functions, methods, classes, branches)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.module = module_name(path)
        # the package that relative imports resolve against: the module itself for an __init__.py
        self.package = self.module if path.name == "__init__.py" else self.module.rpartition(".")[0]
        self.imports: list[Import] = []
        self._function_depth = 0
        self._type_checking_depth = 0

    def _add(self, module: str, name: str | None, node: ast.AST) -> None:
        deferred, type_checking = self._function_depth > 0, self._type_checking_depth > 0
        self.imports.append(Import(module, name, rel(self.path), node.lineno, deferred, type_checking))

    def _function(self, node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> None:
        self._function_depth += 1
        self.generic_visit(node)
        self._function_depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_If(self, node: ast.If) -> None:
        self.visit(node.test)
        if _is_type_checking(node.test):
            self._type_checking_depth += 1
            for child in node.body:
                self.visit(child)
            self._type_checking_depth -= 1
            for child in node.orelse:  # the ``else:`` of ``if TYPE_CHECKING:`` does run
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, None, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base_parts = self.package.split(".") if self.package else []
            if node.level - 1 > len(base_parts):
                base = ""  # beyond the top package: cannot be resolved
            else:
                anchor = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        for alias in node.names:
            self._add(base, None if alias.name == "*" else alias.name, node)

    def visit_Call(self, node: ast.Call) -> None:
        # importlib.import_module("x") and __import__("x") with a literal name are imports too
        func = node.func
        called = getattr(func, "attr", None) or getattr(func, "id", "")
        if (
            called in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and not node.args[0].value.startswith(".")
        ):
            self._add(node.args[0].value, None, node)
        self.generic_visit(node)


def imports_of(path: Path) -> list[Import]:
    collector = _ImportCollector(path)
    collector.visit(parse(path))
    return collector.imports


def top_level_package(module: str) -> str:
    return module.partition(".")[0]


# ---------------------------------------------------------------------------------------------------------
# Import graph and cycle finder
# ---------------------------------------------------------------------------------------------------------


def resolve(imp: Import, modules: set[str]) -> str | None:
    """The module of the package that ``imp`` makes Python load, or None when it is outside the package.

    ``import p.a.b`` -> ``p.a.b``; ``from p.a import b`` -> ``p.a.b`` when that is a module (``p/a/b.py`` or
    ``p/a/b/__init__.py``), else ``p.a`` (``b`` is a name defined in ``p.a``). No implicit edges to the
    parent packages are added.
    """
    if top_level_package(imp.module) != PACKAGE:
        return None
    if imp.name is not None and f"{imp.module}.{imp.name}" in modules:
        return f"{imp.module}.{imp.name}"
    return imp.module


def find_sccs(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of ``graph`` (Tarjan, iterative), each sorted, in sorted order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    sccs: list[list[str]] = []
    nodes = sorted(set(graph) | {w for targets in graph.values() for w in targets})
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    sccs.append(sorted(component))
    return sorted(sccs)


def find_cycles(graph: dict[str, set[str]], limit: int = 10_000) -> list[list[str]]:
    """The elementary cycles of ``graph`` as closed paths ``[a, b, ..., a]``, each from its smallest node.

    Self-loops count as cycles ``[a, a]``. Cycles are only searched inside strongly connected components,
    so an acyclic graph costs one Tarjan pass; at most ``limit`` cycles are returned.
    """
    cycles: list[list[str]] = []
    for component in find_sccs(graph):
        members = set(component)
        if len(component) == 1 and component[0] not in graph.get(component[0], ()):
            continue
        for start in component:  # cycles through ``start`` whose other nodes are all larger than it
            allowed = {m for m in members if m > start}
            path = [start]
            work = [iter(sorted(graph.get(start, set()) & (allowed | {start})))]
            while work:
                for w in work[-1]:
                    if w == start:
                        cycles.append([*path, start])
                        if len(cycles) >= limit:
                            return sorted(cycles, key=lambda c: (len(c), c))
                    elif w not in path:
                        path.append(w)
                        work.append(iter(sorted(graph.get(w, set()) & (allowed | {start}))))
                        break
                else:
                    work.pop()
                    path.pop()
    return sorted(cycles, key=lambda c: (len(c), c))


def shortest_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """For each edge on a cycle, the shortest cycle through it (deduplicated): every bad edge shows up once.

    Used to report when there are too many elementary cycles to list them all.
    """
    found: set[tuple[str, ...]] = set()
    for component in find_sccs(graph):
        members = set(component)
        for a in component:
            for b in sorted(graph.get(a, set()) & members):
                # breadth-first search b -> a inside the component
                previous: dict[str, str | None] = {b: None}
                queue = [b]
                while queue and a not in previous:
                    v = queue.pop(0)
                    for w in sorted(graph.get(v, set()) & members):
                        if w not in previous:
                            previous[w] = v
                            queue.append(w)
                path = [a]
                while path[-1] != b:
                    path.append(previous[path[-1]])  # walks a -> ... -> b backwards
                ring = [a, *reversed(path[1:])]  # a -> b -> ... (without closing a)
                if a == b:
                    ring = [a]
                i = ring.index(min(ring))
                found.add(tuple(ring[i:] + ring[:i]))
    return sorted(([*c, c[0]] for c in found), key=lambda c: (len(c), c))


def package_modules() -> dict[str, Path]:
    return {module_name(p): p for p in python_files(PACKAGE_DIR)}


def package_import_graph() -> tuple[dict[str, set[str]], dict[tuple[str, str], list[Import]]]:
    """Module -> imported package modules, and the imports behind each edge.

    Imports under ``if TYPE_CHECKING:`` are left out: they never execute, so they cannot form a runtime
    cycle (that is the purpose of such a block). Self-edges (``from . import name`` in an ``__init__.py``
    where ``name`` is defined there) are left out too.
    """
    modules = package_modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    edges: dict[tuple[str, str], list[Import]] = {}
    for module, path in modules.items():
        for imp in imports_of(path):
            if imp.type_checking:
                continue
            target = resolve(imp, set(modules))
            if target is None or target == module:
                continue
            graph[module].add(target)
            where = edges.setdefault((module, target), [])
            if all(i.line != imp.line for i in where):  # one entry per statement
                where.append(imp)
    return graph, edges


def test_cycle_finder_finds_cycles_in_a_hand_made_graph():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}, "f": {"g"}, "g": {"f"}}
    assert find_cycles(graph) == [["e", "e"], ["f", "g", "f"], ["a", "b", "c", "a"]]
    assert find_sccs(graph) == [["a", "b", "c"], ["d"], ["e"], ["f", "g"]]
    # two cycles through a shared node are both reported
    assert find_cycles({"a": {"b", "c"}, "b": {"a"}, "c": {"a"}}) == [["a", "b", "a"], ["a", "c", "a"]]
    assert shortest_cycles(graph) == [["e", "e"], ["f", "g", "f"], ["a", "b", "c", "a"]]
    # a -> d -> c is covered by a longer cycle than the 2-cycles a <-> b and b <-> c
    braid = {"a": {"b", "d"}, "b": {"a", "c"}, "c": {"b"}, "d": {"c"}}
    assert shortest_cycles(braid) == [["a", "b", "a"], ["b", "c", "b"], ["a", "d", "c", "b", "a"]]


def test_cycle_finder_finds_nothing_in_an_acyclic_graph():
    diamond = {"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set(), "e": {"a", "d"}}
    assert find_cycles(diamond) == [] and shortest_cycles(diamond) == []
    assert all(len(c) == 1 for c in find_sccs(diamond))


def test_import_resolution_follows_the_rules():
    mods = {PACKAGE, f"{PACKAGE}.render", f"{PACKAGE}.solvers", f"{PACKAGE}.solvers.fast"}

    def imp(module: str, name: str | None = None) -> Import:
        return Import(module, name, "x.py", 1, False, False)

    assert resolve(imp(f"{PACKAGE}.solvers.fast"), mods) == f"{PACKAGE}.solvers.fast"
    assert resolve(imp(f"{PACKAGE}.solvers", "fast"), mods) == f"{PACKAGE}.solvers.fast"
    assert resolve(imp(f"{PACKAGE}.solvers", "Solver"), mods) == f"{PACKAGE}.solvers"
    assert resolve(imp(PACKAGE, "render"), mods) == f"{PACKAGE}.render"
    assert resolve(imp("numpy"), mods) is None


def test_import_collector_sees_nested_relative_and_type_checking_imports(tmp_path, monkeypatch):
    pkg = tmp_path / PACKAGE / "sub"
    pkg.mkdir(parents=True)
    src = pkg / "mod.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "from . import sibling\n"
        "from ..config import TailConfig\n"
        "if TYPE_CHECKING:\n"
        "    from .. import env\n"
        "class C:\n"
        "    def m(self):\n"
        "        import piezotail_env.render\n",
        encoding="utf-8",
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    found = {(i.module, i.name, i.deferred, i.type_checking) for i in imports_of(src)}
    assert found == {
        ("typing", "TYPE_CHECKING", False, False),
        (f"{PACKAGE}.sub", "sibling", False, False),
        (f"{PACKAGE}.config", "TailConfig", False, False),
        (PACKAGE, "env", False, True),
        (f"{PACKAGE}.render", None, True, False),
    }


def test_no_import_cycle_inside_the_package():
    graph, edges = package_import_graph()
    assert len(graph) >= 20, f"the module walk of {PACKAGE_DIR} found only {len(graph)} modules"
    cycles = find_cycles(graph, limit=MAX_CYCLES_REPORTED + 1)
    if not cycles:
        return
    advice = (
        "imports inside functions count; break each cycle by moving the shared code down a layer or "
        "importing from the defining submodule instead of a package __init__"
    )
    if len(cycles) <= MAX_CYCLES_REPORTED:
        lines = [f"{len(cycles)} import cycle(s) inside {PACKAGE} ({advice}):"]
    else:
        cycles = shortest_cycles(graph)
        lines = [
            f"more than {MAX_CYCLES_REPORTED} import cycles inside {PACKAGE}; the shortest cycle through "
            f"each import edge involved ({advice}):"
        ]
    for cycle in cycles:
        lines.append("  " + " -> ".join(cycle))
        for a, b in zip(cycle, cycle[1:], strict=False):
            where = ", ".join(i.where for i in edges[(a, b)])
            lines.append(f"      {a} -> {b}: {where}")
    sccs = [c for c in find_sccs(graph) if len(c) > 1]
    lines.append("strongly connected groups: " + "; ".join(", ".join(c) for c in sccs))
    pytest.fail("\n".join(lines), pytrace=False)


# ---------------------------------------------------------------------------------------------------------
# Fidelity branches
# ---------------------------------------------------------------------------------------------------------


def _names_fidelity(node: ast.expr) -> bool:
    return (isinstance(node, ast.Name) and "fidelity" in node.id.lower()) or (
        isinstance(node, ast.Attribute) and "fidelity" in node.attr.lower()
    )


def _is_str(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, str)


def _is_str_collection(node: ast.expr) -> bool:
    collection = isinstance(node, ast.Tuple | ast.List | ast.Set)
    return collection and bool(node.elts) and all(map(_is_str, node.elts))


def fidelity_branches(path: Path) -> list[str]:
    """``file:line: source`` of each comparison of a fidelity name with string literals, or match on one."""
    tree = parse(path)
    source = path.read_text(encoding="utf-8").splitlines()
    found = []
    for node in ast.walk(tree):
        hit = False
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            for op, left, right in zip(node.ops, operands, operands[1:], strict=False):
                for named, other in ((left, right), (right, left)):
                    if _names_fidelity(named) and (
                        _is_str(other) or (isinstance(op, ast.In | ast.NotIn) and _is_str_collection(other))
                    ):
                        hit = True
        elif isinstance(node, ast.Match) and _names_fidelity(node.subject):
            hit = True  # ``match fidelity: case "fast": ...`` is the same branch
        if hit:
            found.append(f"{rel(path)}:{node.lineno}: {source[node.lineno - 1].strip()}")
    return sorted(set(found), key=lambda s: (s.split(":")[0], int(s.split(":")[1])))


def test_fidelity_branch_detector_flags_literal_comparisons_only(tmp_path, monkeypatch):
    src = tmp_path / "drv.py"
    src.write_text(
        "if fidelity == 'fast': pass\n"
        "if self.fidelity in ('fast', 'medium'): pass\n"
        "ok = cfg.fidelity == other\n"
        "if 'uvlm' != self._fidelity: pass\n"
        "ok = fidelity in FIDELITIES\n",
        encoding="utf-8",
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert [s.split(":")[1] for s in fidelity_branches(src)] == ["1", "2", "4"]


def test_no_fidelity_branch_outside_the_registry():
    missing = [f for f in DRIVER_FILES if not (ROOT / f).is_file()]
    assert not missing, f"driver files moved or renamed; update DRIVER_FILES in this test: {missing}"
    files = [ROOT / f for f in DRIVER_FILES] + python_files(AGENTS_DIR)
    assert len(files) > len(DRIVER_FILES), f"no Python file found under {AGENTS_DIR}"
    branches = [b for f in files for b in fidelity_branches(f)]
    assert not branches, (
        "drivers branch on fidelity string literals; ask piezotail_env.solvers.registry (the solver's spec "
        "or capabilities) instead:\n  " + "\n  ".join(branches)
    )


# ---------------------------------------------------------------------------------------------------------
# Layering and registries
# ---------------------------------------------------------------------------------------------------------


def test_physics_modules_import_no_gymnasium():
    missing = [f for f in PHYSICS_DIRS + PHYSICS_FILES if not (ROOT / f).exists()]
    assert not missing, f"physics paths moved or renamed; update this test: {missing}"
    files = python_files(*(ROOT / d for d in PHYSICS_DIRS)) + [ROOT / f for f in PHYSICS_FILES]
    offending = [
        f"{imp.where}: imports {imp.module}{'.' + imp.name if imp.name else ''}"
        for path in files
        for imp in imports_of(path)  # all of them: module level, in functions and under TYPE_CHECKING
        if top_level_package(imp.module) in RL_PACKAGES
    ]
    assert not offending, (
        f"physics modules must not depend on the RL stack {RL_PACKAGES}; move this code to "
        "piezotail_env/env.py or agents/:\n  " + "\n  ".join(offending)
    )


def test_task_names_come_from_the_registry():
    files = sorted(AGENTS_DIR.glob("*.py"))
    assert files, f"no Python file found in {AGENTS_DIR}"
    hard_coded = []
    for path in files:
        for node in ast.walk(parse(path)):
            if isinstance(node, ast.Tuple | ast.List | ast.Set):
                strings = {e.value for e in node.elts if _is_str(e)}
                if {"tradeoff", "thrust_tracking"} <= strings:
                    hard_coded.append(f"{rel(path)}:{node.lineno}")
    assert not hard_coded, (
        "agents/ hard-codes the task names; use sorted(piezotail_env.tasks.TASKS) so a new task needs no "
        "edit here:\n  " + "\n  ".join(hard_coded)
    )
