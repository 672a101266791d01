"""The layout the README promises: imports point one way (softarm_fem <- fidelity_levels <- controllers <- training <-
validation), no import cycle (at module level or inside functions), no file over 500 lines outside a short reviewed
list, no private name used across modules, no `Any` where a level, an arm or a plant is meant, argparse and rich only
in the CLI, one `__init__` policy, and no reference to a file outside the repository."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("softarm_fem", "fidelity_levels", "controllers", "training", "validation")
MAX_LINES = 500
LONG_FILES: dict[str, str] = {}
"""Modules allowed over MAX_LINES, each with the reason it was reviewed and kept whole (none today)."""


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _executed_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of `tree` that can run (everything but the bodies of `if TYPE_CHECKING:` blocks)."""
    out: list[ast.AST] = []
    stack = [tree]
    while stack:
        node = stack.pop()
        out.append(node)
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                stack.extend(child.orelse)
            else:
                stack.append(child)
    return out


def _imports(module: str, path: Path, *, module_level_only: bool) -> set[str]:
    """Modules that `module` imports when it runs: at module level only, or anywhere (functions included);
    relative imports resolved; imports under `if TYPE_CHECKING:` never run, so they are not counted."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    nodes = (
        [n for n in tree.body if not (isinstance(n, ast.If) and _is_type_checking(n))]
        if module_level_only
        else _executed_nodes(tree)
    )
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            # `from pkg import submodule` needs the submodule, not the package's other names
            names.update(f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names)
    return names


def _graph(module_level_only: bool) -> dict[str, set[str]]:
    return {
        m: {t for t in _imports(m, p, module_level_only=module_level_only) if t in MODULES and t != m}
        for m, p in MODULES.items()
    }


MODULE_GRAPH = _graph(module_level_only=True)
FULL_GRAPH = _graph(module_level_only=False)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` (a package's __init__ importing its own submodules is not a cycle by itself)."""
    seen: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(m: str, path: list[str]) -> list[str] | None:
        seen[m] = 1
        for t in sorted(graph[m]):
            if seen.get(t) == 1:
                return [*path, m, t]
            if t not in seen and (cycle := visit(t, [*path, m])):
                return cycle
        seen[m] = 2
        return None

    for m in sorted(graph):
        if m not in seen and (cycle := visit(m, [])):
            return cycle
    return None


def test_imports_point_one_way():
    rank = {p: k for k, p in enumerate(PACKAGES)}
    upward = sorted(
        (m, t) for m, targets in FULL_GRAPH.items() for t in targets if rank[t.split(".")[0]] > rank[m.split(".")[0]]
    )
    assert upward == []


@pytest.mark.parametrize("graph", ["module level", "function level"])
def test_no_import_cycle(graph):
    assert _cycle(MODULE_GRAPH if graph == "module level" else FULL_GRAPH) is None


def test_the_cycle_check_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_a_function_level_import_is_seen(tmp_path):
    path = tmp_path / "m.py"
    path.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import x.hidden\ndef f():\n    import x.late\n"
    )
    assert "x.late" in _imports("pkg.m", path, module_level_only=False)
    assert "x.late" not in _imports("pkg.m", path, module_level_only=True)
    assert "x.hidden" not in _imports("pkg.m", path, module_level_only=False)
    path.write_text("from validation import trajectories\nfrom .sibling import f\n")
    assert _imports("validation.studies.m", path, module_level_only=True) == {
        "validation.trajectories",  # the submodule, not the package
        "validation.studies.sibling",  # a relative import, resolved
    }


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_file_is_about_one_thing(module):
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES or module in LONG_FILES, f"{MODULES[module].relative_to(ROOT)} has {lines} lines"


def test_the_long_file_list_is_current():
    assert sorted(m for m in LONG_FILES if len(MODULES[m].read_text().splitlines()) <= MAX_LINES) == []


def _private_definitions(tree: ast.AST) -> set[str]:
    """Private names a module defines: functions, classes, methods, module names and `self._x` attributes."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.add(node.target.id)
    return {n for n in out if n.startswith("_") and not n.startswith("__")}


TREES = {m: ast.parse(p.read_text()) for m, p in MODULES.items()}
PRIVATE = {m: _private_definitions(t) for m, t in TREES.items()}


def _private_uses(module: str) -> list[str]:
    """`x._name` (x not self or cls) and `from m import _name` where `_name` is another project module's."""
    own = PRIVATE[module]
    elsewhere = set().union(*(names for m, names in PRIVATE.items() if m != module))
    hits = []
    for node in ast.walk(TREES[module]):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES:
            hits += [f"{module}: from {node.module} import {a.name}" for a in node.names if a.name.startswith("_")]
        elif isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            holder = node.value
            if isinstance(holder, ast.Name) and holder.id in ("self", "cls"):
                continue
            if node.attr in elsewhere and node.attr not in own:
                hits.append(f"{module}:{node.lineno}: .{node.attr}")
    return hits


def test_no_private_name_is_used_across_modules():
    assert [h for m in sorted(MODULES) for h in _private_uses(m)] == []


def test_no_any_where_a_level_an_arm_or_a_plant_is_meant():
    pattern = re.compile(r"\b(level|spec|plant|config)\s*:\s*Any\b")
    hits = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in MODULES.values()
        for n, line in enumerate(p.read_text().splitlines(), start=1)
        if pattern.search(line)
    ]
    assert hits == []


def test_argparse_and_rich_live_only_in_the_cli():
    outside = sorted(
        str(p.relative_to(ROOT))
        for m, p in MODULES.items()
        if not m.startswith("validation.cli")
        and any(i.split(".")[0] in ("argparse", "rich") for i in _imports(m, p, module_level_only=False))
    )
    assert outside == []


@pytest.mark.parametrize("package", sorted(m for m, p in MODULES.items() if p.name == "__init__.py"))
def test_every_package_says_what_it_holds_and_exports(package):
    """One `__init__` policy: a docstring saying what the package holds, and `__all__` naming what it re-exports."""
    tree = TREES[package]
    assert ast.get_docstring(tree), f"{package}/__init__.py has no docstring"
    assigned = {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    assigned |= {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}
    assert "__all__" in assigned, f"{package}/__init__.py has no __all__"


def test_no_reference_outside_the_repository():
    # spelled in pieces, so that this file does not match itself
    design, outside, paper, number = "DESIGN" + r"\.md", r"\.\./" + "shared", "shared" + "/paper", "[Ii]ssue" + r" \d+"
    pattern = re.compile("|".join((design, outside, paper, number)))
    files = [*ROOT.glob("*.md"), *(ROOT / "docs").rglob("*.md"), *(p for p in MODULES.values())]
    files += list((ROOT / "tests").rglob("*.py"))
    hits = [f"{p.relative_to(ROOT)}: {m.group()}" for p in files for m in pattern.finditer(p.read_text())]
    assert hits == []
