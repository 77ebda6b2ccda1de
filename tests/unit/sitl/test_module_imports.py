"""The SITL's modules import one another in one direction only: no two depend on each other.

"Two files that import each other are one idea split in the wrong place" (STYLE.md). Imports
under ``TYPE_CHECKING`` count too: a type-only circle is the same design fault.
"""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SITL = ROOT / "sitl"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _sitl_imports(path: Path, modules: set[str]) -> set[str]:
    """The sitl modules ``path`` imports (``from sitl import messages`` is ``sitl.messages``)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module in modules:
            submodules = {f"{node.module}.{alias.name}" for alias in node.names}
            found.update(submodules & modules or {node.module})
    return found


def test_sitl_modules_form_no_import_cycle() -> None:
    paths = sorted(SITL.rglob("*.py"))
    modules = {_module_name(path) for path in paths}
    assert {"sitl.endpoint", "sitl.commands", "sitl.param_protocol"} <= modules
    graph = {_module_name(path): _sitl_imports(path, modules) - {_module_name(path)} for path in paths}
    # A package's __init__ importing its own submodules is how packages work, not a cycle.
    for package in [name for name in graph if (SITL.parent / name.replace(".", "/")).is_dir()]:
        graph[package] = {dep for dep in graph[package] if not dep.startswith(package + ".")}
    try:
        TopologicalSorter(graph).prepare()
    except CycleError as error:
        raise AssertionError(f"sitl import cycle: {' -> '.join(error.args[1])}") from None
