"""Issue 31, item 5: an acyclic module graph, and function-local imports only where they pay.

Every module of ``spectrl_dsl`` is read with ``ast`` (nothing of the package is imported but
the method registry's table) and every ``import`` in it is an edge of the module graph,
whether it stands at the top of the module or inside a function:

* ``import a.b.c`` is an edge to ``a.b.c`` and to the packages ``a.b`` and ``a`` (Python
  runs their ``__init__`` first); ``from a.b import c`` one to ``a.b``, ``a`` and, where
  ``a.b.c`` is a module, ``a.b.c``; relative imports are resolved;
* an edge from a module to itself or to a package it lies in is left out (that
  ``__init__`` has run already), and so are imports under ``if TYPE_CHECKING:``;
* the method registry (``spectrl_dsl.learn.methods``) imports its method modules with
  ``importlib``, from its fixed table: an edge to each (a function-local one).

The rules:

1. no circle: the graph has no cycle (each one found is printed, with the lines of its
   imports);
2. a function-local import of a ``spectrl_dsl`` module must keep something heavy out of
   the importing module: the module imported brings in one of :data:`HEAVY` (at its top,
   itself or through its own top-level ``spectrl_dsl`` imports) that the importing module
   does not import at its top already. Any other ``spectrl_dsl`` import belongs at the
   top of its module. :data:`HEAVY` is torch and the optional dependencies (Ray,
   matplotlib, ONNX, TensorBoard) and the libraries a light command (``spectrl --help``,
   ``spectrlc check``) must not pay for: numpy, gymnasium and safetensors
   (``tests/cli/test_issue12_startup.py``), networkx (0.16 s), scikit-learn (1.3 s) and
   pydot (the drawings: ``spectrl_dsl.render`` with the IR stack it draws, 0.1 s); and
   :data:`HEAVY_MODULES`, modules of the package that count as such a library.
   One test per file, offenders listed as ``file:line``; :data:`EXEMPT` names the two
   lazy imports kept for another reason.
"""

from __future__ import annotations

import ast
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "spectrl_dsl"
REGISTRY = PACKAGE / "learn" / "methods" / "__init__.py"

#: What a function-local import may keep out of its module (see the module docstring).
HEAVY = ("torch", "ray", "matplotlib", "onnx", "onnxruntime", "tensorboard",
         "numpy", "gymnasium", "safetensors", "networkx", "sklearn", "pydot")

#: spectrl_dsl modules that count as a heavy library (see the module docstring), and why.
HEAVY_MODULES = {
    "spectrl_dsl.pipeline": "the compiler: importing it imports the whole front end (syntax, "
                            "check, ir; 90 ms), which spectrl --help and a loaded artifact "
                            "never need",
}

#: (module, function) -> why its function-local imports of spectrl_dsl modules stay there.
EXEMPT = {
    ("spectrl_dsl", "__getattr__"):
        "PEP 562: the package's lazy attributes (importing spectrl_dsl imports no stage)",
    ("spectrl_dsl.cli.entry", "_start"):
        "the console scripts install the signal handlers before they import the command "
        "(spectrl_dsl/interrupts.py)",
}


@dataclass(frozen=True)
class Import:
    source: str                    # the importing module
    targets: tuple[str, ...]       # the spectrl_dsl modules the statement runs: the edges
    third_party: tuple[str, ...]   # the top-level names of the other modules it imports
    path: Path
    line: int                      # 0: the registry's importlib table
    function: str | None           # the enclosing function (None: the module's top level)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _statements(tree: ast.AST):
    """``(node, function)`` for every import statement that can run; ``function``: the
    outermost enclosing function's name, or None at the module's top level."""
    def walk(node, function):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:   # the body never runs
                    yield from one(sub, function)
                continue
            yield from one(child, function)

    def one(node, function):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node, function
            return
        if function is None and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            function = node.name
        elif function is None and isinstance(node, ast.Lambda):
            function = "<lambda>"
        yield from walk(node, function)

    yield from walk(tree, None)


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def imports_of(path: Path, modules: set[str], text: str | None = None) -> list[Import]:
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    own = {*_ancestors(name), name}
    tree = ast.parse(text if text is not None else path.read_text(encoding="utf-8"))
    found = []
    for node, function in _statements(tree):
        if isinstance(node, ast.Import):
            runs = [m for alias in node.names for m in (*_ancestors(alias.name), alias.name)]
        else:
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                anchor = parts[: len(parts) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            runs = [*_ancestors(base), base] + [f"{base}.{alias.name}" for alias in node.names
                                                if f"{base}.{alias.name}" in modules]
        targets = tuple(dict.fromkeys(m for m in runs if m in modules and m not in own))
        third = tuple(dict.fromkeys(m.split(".")[0] for m in runs
                                    if m and m.split(".")[0] != "spectrl_dsl"))
        if targets or third:
            found.append(Import(name, targets, third, path, node.lineno, function))
    return found


def registry_imports(modules: set[str]) -> list[Import]:
    """The method registry's lazy imports: ``importlib`` of each module of its table."""
    if not REGISTRY.exists():
        return []
    sys.path.insert(0, str(ROOT))
    try:
        from spectrl_dsl.learn import methods
    finally:
        sys.path.remove(str(ROOT))
    source = module_name(REGISTRY)
    out = []
    for method in methods.REGISTRY.values():
        targets = tuple(m for m in (*_ancestors(method.module), method.module)
                        if m in modules and m not in {*_ancestors(source), source})
        out.append(Import(source, targets, (), REGISTRY, 0, "load"))
    return out


def collect(texts: dict[Path, str] | None = None) -> list[Import]:
    """Every import statement of the package (``texts``: the text of some files, instead
    of what is on disk)."""
    files = package_files()
    modules = {module_name(f) for f in files}
    out = []
    for f in files:
        out.extend(imports_of(f, modules, (texts or {}).get(f)))
    return out + registry_imports(modules)


def graph_of(imports: list[Import]) -> nx.DiGraph:
    graph = nx.DiGraph()
    for imp in imports:
        graph.add_node(imp.source)
        for target in imp.targets:
            graph.add_edge(imp.source, target)
    return graph


def heavy_at_top(imports: list[Import]) -> dict[str, frozenset[str]]:
    """Per module: the :data:`HEAVY` libraries importing it imports (its top-level imports
    and, through its top-level spectrl_dsl imports, theirs)."""
    top = nx.DiGraph()
    direct: dict[str, set[str]] = {}
    for imp in imports:
        if imp.function is not None:
            continue
        top.add_node(imp.source)
        direct.setdefault(imp.source, set()).update(t for t in imp.third_party if t in HEAVY)
        direct[imp.source].update(t for t in imp.targets if t in HEAVY_MODULES)
        for target in imp.targets:
            top.add_edge(imp.source, target)
    for module in HEAVY_MODULES:
        direct.setdefault(module, set()).add(module)
    return {m: frozenset().union(direct.get(m, ()), *(direct.get(d, ()) for d in nx.descendants(top, m)))
            for m in top.nodes}


def cycles(imports: list[Import]) -> list[list[str]]:
    return [sorted(c) for c in nx.strongly_connected_components(graph_of(imports)) if len(c) > 1]


def needless_local_imports(imports: list[Import]) -> list[Import]:
    """Function-local spectrl_dsl imports that keep nothing heavy out of their module."""
    heavy = heavy_at_top(imports)
    out = []
    for imp in imports:
        if imp.function is None or not imp.targets or imp.line == 0 or \
                (imp.source, imp.function) in EXEMPT:
            continue
        brings = frozenset().union(*(heavy.get(t, frozenset()) for t in imp.targets))
        if not brings - heavy.get(imp.source, frozenset()):
            out.append(imp)
    return out


def where(imp: Import) -> str:
    return f"{imp.path.relative_to(ROOT)}:{imp.line}" if imp.line else \
        f"{imp.path.relative_to(ROOT)} (its importlib table)"


def describe_cycle(imports: list[Import], members: list[str]) -> str:
    loop = nx.find_cycle(graph_of(imports).subgraph(members))
    lines = {}
    for imp in imports:
        for target in imp.targets:
            lines.setdefault((imp.source, target), where(imp))
    return " -> ".join(f"{a} ({lines[(a, b)]})" for a, b in loop) + f" -> {loop[0][0]}"


@functools.lru_cache(maxsize=1)
def _package_imports() -> tuple[Import, ...]:
    return tuple(collect())


# --------------------------------------------------------------------------- the tests


def test_the_module_graph_has_no_circle():
    imports = list(_package_imports())
    found = cycles(imports)
    assert not found, "import circles (module-level and function-local imports count):\n" + \
        "\n".join(describe_cycle(imports, c) for c in found)


@pytest.mark.parametrize("path", [str(p.relative_to(ROOT)) for p in package_files()])
def test_function_local_imports_keep_something_heavy_out(path):
    offenders = [imp for imp in needless_local_imports(list(_package_imports()))
                 if str(imp.path.relative_to(ROOT)) == path]
    assert not offenders, (
        "function-local imports of spectrl_dsl modules that bring in none of "
        f"{', '.join(HEAVY)} beyond what the module imports at its top (move them there):\n"
        + "\n".join(f"{where(imp)}: {', '.join(imp.targets)}" for imp in offenders))


def test_the_checks_can_fail():
    """A test that cannot fail is a defect: a circle through a function-local import, a
    function-local import of a light module and one of a heavy module into a module that
    imports torch already are all found; one that keeps torch out is not."""
    base, api = PACKAGE / "envs" / "base.py", PACKAGE / "api.py"
    texts = {base: base.read_text(encoding="utf-8")
             + "\n\ndef _circle():\n    from spectrl_dsl import api\n",
             api: api.read_text(encoding="utf-8")
             + "\n\ndef _light():\n    from spectrl_dsl import values\n"
               "\n\ndef _heavy():\n    from spectrl_dsl.learn import policy\n"}
    imports = collect(texts)
    assert any({"spectrl_dsl.api", "spectrl_dsl.envs.base"} <= set(c) for c in cycles(imports))
    described = "\n".join(describe_cycle(imports, c) for c in cycles(imports))
    assert "spectrl_dsl/envs/base.py:" in described and "-> spectrl_dsl.api (" in described
    needless = {(imp.source, imp.function) for imp in needless_local_imports(imports)}
    assert ("spectrl_dsl.api", "_light") in needless
    assert ("spectrl_dsl.api", "_heavy") not in needless      # torch stays out of api
    heavy = heavy_at_top(imports)
    assert "torch" in heavy["spectrl_dsl.generator.generator"]
    assert not heavy["spectrl_dsl.values"]
    # a heavy module imported lazily into a module that imports torch itself keeps nothing out
    rollout = PACKAGE / "learn" / "rollout.py"
    texts = {rollout: rollout.read_text(encoding="utf-8")
             + "\n\ndef _late():\n    from spectrl_dsl.learn import policy\n"}
    assert ("spectrl_dsl.learn.rollout", "_late") in {
        (imp.source, imp.function) for imp in needless_local_imports(collect(texts))}
