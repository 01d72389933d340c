"""Issue 31, item 6: ``ir/build.py`` split into modules of one job each, without networkx.

The graph checks that used networkx (the builder's E608 validation, ``TaskIR``'s
topological order) are plain Python now and give what networkx gave, on every example
and on random graphs; checking and compiling a spec import no networkx (only
``TaskIR.graph``, the learner's view, does).  The package's modules form no circle and
import inside functions only the one third-party module that a function needs alone.
"""

from __future__ import annotations

import ast
import random
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import networkx as nx
import pytest

from spectrl_dsl.diagnostics import NO_SPAN, SpecError
from spectrl_dsl.ir.abort import _Abort
from spectrl_dsl.ir.build import build_ir
from spectrl_dsl.ir.construct import validate_graph
from spectrl_dsl.ir.graph import Edge, Vertex, vertex_index
from spectrl_dsl.ir.terms import TRUE
from spectrl_dsl.pipeline import compile_file
from spectrl_dsl.syntax.parser import parse
from example_extras import usable_examples

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "spectrl_dsl" / "ir"
EXAMPLES = usable_examples()   # those this install can compile (tests/example_extras.py)


def _networkx_validation(initial, vertices, edges, finals) -> str | None:
    """The E608 message of the builder's networkx validation before issue 31, or None."""
    g = nx.DiGraph()
    g.add_nodes_from(v.id for v in vertices)
    seen = set()
    for e in edges:
        if e.key in seen:
            return f"internal error: two edges {e.source} -> {e.dest}"
        seen.add(e.key)
        g.add_edge(e.source, e.dest)
    if not nx.is_directed_acyclic_graph(g):
        cycle = nx.find_cycle(g)
        return ("the abstract graph has a cycle: " + " -> ".join(u for u, _ in cycle)
                + f" -> {cycle[0][0]}")
    if g.in_degree(initial) != 0:
        return "internal error: the initial vertex has incoming edges"
    reach = nx.descendants(g, initial) | {initial}
    unreachable = [v.id for v in vertices if v.id not in reach]
    if unreachable or not finals:
        return ("internal error: vertices not reachable from the initial vertex: "
                + ", ".join(unreachable))
    return None


def _validation(initial, vertices, edges, finals) -> str | None:
    try:
        validate_graph(initial, vertices, edges, finals, NO_SPAN)
    except _Abort as abort:
        assert abort.diagnostic.code == "E608"
        return abort.diagnostic.message
    return None


def _random_graph(rng: random.Random, dag: bool):
    n = rng.randint(1, 9)
    ids = [f"v{k}" for k in range(n)]
    vertices = tuple(Vertex(v, TRUE) for v in ids)
    edges = []
    for _ in range(rng.randint(0, 2 * n)):
        a, b = rng.randrange(n), rng.randrange(n)
        if dag and a >= b:
            continue
        edges.append(Edge(ids[a], ids[b], TRUE, TRUE))
    finals = tuple(rng.sample(ids, rng.randint(0, min(2, n))))
    return "v0", vertices, tuple(edges), finals


@pytest.mark.parametrize("dag", [True, False])
def test_validation_is_networkx_s_on_random_graphs(dag: bool):
    rng = random.Random(31 + dag)
    cycles = 0
    for _ in range(3000):
        graph = _random_graph(rng, dag)
        expected = _networkx_validation(*graph)
        assert _validation(*graph) == expected, graph
        cycles += bool(expected and "cycle" in expected)
    assert dag or cycles > 100  # the cycle messages were compared too


def test_topological_order_is_networkx_s():
    rng = random.Random(6)
    irs = [compile_file(path) for path in EXAMPLES]
    base = irs[0]
    for _ in range(300):
        _, vertices, edges, finals = _random_graph(rng, dag=True)
        irs.append(replace(base, vertices=vertices, edges=edges, initial="v0",
                           finals=finals or ("v0",)))
    for ir in irs:
        expected = tuple(nx.lexicographical_topological_sort(ir.graph, key=vertex_index))
        assert ir.topological_order() == expected
    for ir in irs[:len(EXAMPLES)]:  # the path count reads the order
        assert ir.path_count() == sum(1 for _ in ir.paths())


def test_a_cycle_in_a_loaded_ir_is_refused():
    base = compile_file(EXAMPLES[0])
    cyclic = replace(base, vertices=(Vertex("v0", TRUE), Vertex("v1", TRUE)),
                     edges=(Edge("v0", "v1", TRUE, TRUE), Edge("v1", "v0", TRUE, TRUE)),
                     finals=("v1",))
    with pytest.raises(ValueError, match="cycle"):
        cyclic.topological_order()


_PROBE = """
import sys
from spectrl_dsl.pipeline import check_source, compile_source
text = sys.stdin.read()
check_source(text, "probe.spec")
compile_source(text, "probe.spec")
print(sorted(m for m in ("networkx", "pydot", "torch") if m in sys.modules))
"""

SPECS = {
    "tower": (ROOT / "examples" / "tower.spec").read_text(encoding="utf-8"),
    "cartpole": (ROOT / "examples" / "cartpole.spec").read_text(encoding="utf-8"),
    "gym": 'env gym("Pendulum-v1", g = 9.81)\npred up = above(0, 0.9)\n'
           "task t {\n    spec achieve up\n    update_env g += 0.1\n}\n",
}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_checking_and_compiling_import_no_networkx(name: str):
    done = subprocess.run([sys.executable, "-c", _PROBE], input=SPECS[name],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_learner_s_view_is_still_a_frozen_networkx_graph():
    ir = compile_file(ROOT / "examples" / "tower.spec")
    assert isinstance(ir.graph, nx.DiGraph) and nx.is_frozen(ir.graph)
    assert sorted(ir.graph.edges) == sorted(e.key for e in ir.edges)


# --------------------------------------------------------------------------- the modules


def _imports(path: Path):
    """``(line, module, local)`` for each import of ``path`` (relative ones resolved within
    ``spectrl_dsl.ir``; ``local``: inside a function)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and getattr(child.test, "id", "") == "TYPE_CHECKING":
                continue
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                out.extend((child.lineno, a.name, local) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level == 1:
                    base = "spectrl_dsl.ir" + (f".{base}" if base else "")
                elif child.level == 2:
                    base = "spectrl_dsl" + (f".{base}" if base else "")
                names = [f"{base}.{a.name}" for a in child.names]
                out.append((child.lineno, base, local))
                out.extend((child.lineno, n, local) for n in names
                           if (PACKAGE / f"{n.rpartition('.')[2]}.py").exists()
                           and n.startswith("spectrl_dsl.ir."))
            else:
                visit(child, inner)

    visit(tree, False)
    return out


#: The function-local imports ``ir`` keeps: networkx for the learner's view of the graph.
LOCAL_IMPORTS = {("graph.py", "networkx")}


def test_ir_imports_inside_functions_only_networkx_for_the_learner():
    found = {(p.name, m) for p in sorted(PACKAGE.glob("*.py")) for _, m, local in _imports(p)
             if local}
    assert found == LOCAL_IMPORTS


def test_ir_modules_form_no_circle():
    graph = nx.DiGraph()
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name == "__init__.py":
            continue
        name = f"spectrl_dsl.ir.{path.stem}"
        graph.add_node(name)
        for _, target, _ in _imports(path):
            if target.startswith("spectrl_dsl.ir.") and target != name:
                graph.add_edge(name, target)
    assert "spectrl_dsl.ir.rules" in graph and graph.has_edge("spectrl_dsl.ir.build",
                                                              "spectrl_dsl.ir.specs")
    assert nx.is_directed_acyclic_graph(graph), nx.find_cycle(graph)


def test_build_errors_still_come_out_as_spec_errors():
    with pytest.raises(SpecError) as info:
        build_ir(parse("env car2d\n"))
    assert [d.code for d in info.value.diagnostics] == ["E609"]
