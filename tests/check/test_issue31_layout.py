"""Issue 31, item 6: ``check/checker.py`` split into modules of one job each.

The parts (names, exprs, calls, env, tasks, instances, learn, help_texts, common) are
mixins of one ``_Checker``; they form no circle, import inside functions only gymnasium
(``gym_info``, for a spec that names a gym environment), and checking a spec imports
neither numpy nor gymnasium unless it names one.  ``spectrlc check`` imports none of
the compile command's modules (the renderer, pydot) nor networkx.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

from spectrl_dsl.check import checker

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "spectrl_dsl" / "check"


def _imports(path: Path):
    """``(module, local)`` for each import of ``path`` (relative ones resolved)."""
    out = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                out.extend((a.name, local) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = ["spectrl_dsl", "check"][: 3 - child.level]
                    base = ".".join(anchor + ([base] if base else []))
                out.append((base, local))
                out.extend((f"{base}.{a.name}", local) for a in child.names
                           if base == "spectrl_dsl.check"
                           and (PACKAGE / f"{a.name}.py").exists())
            else:
                visit(child, inner)

    visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return out


def test_check_imports_inside_functions_only_gymnasium():
    found = {(p.name, m) for p in sorted(PACKAGE.glob("*.py")) for m, local in _imports(p)
             if local}
    assert found == {("gym_info.py", "gymnasium")}


def test_check_modules_form_no_circle():
    graph = nx.DiGraph()
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name == "__init__.py":
            continue
        name = f"spectrl_dsl.check.{path.stem}"
        graph.add_node(name)
        for target, _ in _imports(path):
            if target.startswith("spectrl_dsl.check.") and target != name:
                graph.add_edge(name, target)
    assert graph.has_edge("spectrl_dsl.check.checker", "spectrl_dsl.check.names")
    assert nx.is_directed_acyclic_graph(graph), nx.find_cycle(graph)


def test_the_checker_is_its_parts():
    parts = {cls.__module__.rpartition(".")[2] for cls in checker._Checker.__mro__[1:-1]}
    assert parts == {"names", "exprs", "calls", "env", "tasks", "instances", "learn"}
    # no method is defined twice: each lives in the one part whose job it is
    seen: dict[str, str] = {}
    for cls in checker._Checker.__mro__[:-1]:
        for name, value in vars(cls).items():
            if callable(value) and not name.startswith("__"):
                assert name not in seen, (name, seen.get(name), cls.__name__)
                seen[name] = cls.__name__


_PROBE = """
import sys
from spectrl_dsl.check import check_module
from spectrl_dsl.syntax.parser import parse
errors = [d for d in check_module(parse(sys.stdin.read())) if d.severity == "error"]
print(len(errors), sorted(m for m in ("numpy", "gymnasium", "networkx", "spectrl_dsl.envs")
                          if m in sys.modules))
"""

GYM = ('env gym("Pendulum-v1", g = 9.81)\npred up = above(0, 0.9)\n'
       "task t {\n    spec achieve up\n}\n")


@pytest.mark.parametrize("name, text, heavy", [
    ("tower", (ROOT / "examples" / "tower.spec").read_text(encoding="utf-8"), []),
    ("gym", GYM, ["gymnasium", "numpy"]),
])
def test_checking_imports_gymnasium_only_for_a_gym_environment(name, text, heavy):
    done = subprocess.run([sys.executable, "-c", _PROBE], input=text, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"0 {heavy}"


_SPECTRLC = """
import sys
sys.argv = ["spectrlc", "check", sys.argv[1]]
from spectrl_dsl.cli import entry
try:
    entry.spectrlc()
except SystemExit as done:
    code = done.code
print(code, sorted(m for m in ("networkx", "pydot", "lark", "torch", "spectrl_dsl.render",
                               "spectrl_dsl.cli.compile_cmd") if m in sys.modules))
"""


def test_spectrlc_check_imports_nothing_of_compile():
    done = subprocess.run([sys.executable, "-c", _SPECTRLC, str(ROOT / "examples" / "tower.spec")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "0 []"
