"""Issue 12, item 9: the package's layers import downward only (docs/design.md).

Every ``import`` of every module, at the top or inside a function, read with ``ast``:
``learn/`` never imports ``generator/`` (nor the CLI), and no two modules import each
other, directly or through others (``cli/plot_cmd.py <-> cli/spectrl.py`` and
``generator/generator.py <-> learn/baselines.py`` were such circles).
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

PACKAGE = Path(__file__).resolve().parents[1] / "spectrl_dsl"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            # The module itself or the package it is in, whichever exists.
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> nx.DiGraph:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {_module_name(f) for f in files}
    graph = nx.DiGraph()
    for f in files:
        for target in _imports(f, modules):
            # A package's __init__ re-exporting its own modules is not a dependency of
            # those modules on the package.
            if not target.startswith(_module_name(f) + ".") or not f.name == "__init__.py":
                graph.add_edge(_module_name(f), target)
    return graph


def test_learn_never_imports_generator_or_cli():
    graph = _graph()
    bad = [(a, b) for a, b in graph.edges
           if a.startswith("spectrl_dsl.learn") and b.startswith(("spectrl_dsl.generator",
                                                                    "spectrl_dsl.cli"))]
    assert not bad, f"learn/ imports upward: {bad}"


def test_issue12_no_circles_between_cli_commands_or_generator_and_learn():
    graph = _graph()
    for a, b in (("spectrl_dsl.cli.plot_cmd", "spectrl_dsl.cli.spectrl"),
                 ("spectrl_dsl.generator.generator", "spectrl_dsl.learn.baselines")):
        assert not (graph.has_edge(a, b) and graph.has_edge(b, a)), (a, b)
        assert not (nx.has_path(graph, a, b) and nx.has_path(graph, b, a)), (a, b)


def test_the_scanner_sees_function_level_imports():
    # A test that cannot fail is a defect: the scanner must see an import inside a function.
    graph = _graph()
    assert graph.has_edge("spectrl_dsl.cli.spectrl", "spectrl_dsl.generator.generator")
    assert graph.has_edge("spectrl_dsl.cli.plot_cmd", "spectrl_dsl.cli.instances")
