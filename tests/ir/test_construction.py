"""The abstract graph of each spec operator (REFERENCE.md section 1, DiRL's construction)."""

from __future__ import annotations

import networkx as nx
import pytest

from spectrl_dsl.ir.terms import pred_str

from .helpers import compile_text, shape, task


def test_achieve_is_one_edge_to_a_final_vertex():
    ir = compile_text(task("achieve a"))
    assert shape(ir) == ([("v0", "v1")], ["v1"])
    e = ir.edge("v0", "v1")
    assert pred_str(e.target) == "a" and pred_str(e.safety) == "true"
    assert pred_str(ir.vertex("v1").region) == "a"
    assert pred_str(ir.vertex("v1").final_safety) == "true"
    assert ir.vertex("v0").final_safety is None


def test_sequence_chains_vertices():
    ir = compile_text(task("achieve a; achieve b; achieve c"))
    assert shape(ir) == ([("v0", "v1"), ("v1", "v2"), ("v2", "v3")], ["v3"])
    assert [pred_str(e.target) for e in ir.edges] == ["a", "b", "c"]


def test_choice_gets_a_new_initial_vertex():
    ir = compile_text(task("achieve a or achieve b"))
    assert shape(ir) == ([("v0", "v1"), ("v0", "v2")], ["v1", "v2"])


def test_diamond_choice_then_sequence():
    """(achieve A or achieve B); achieve C: 0->1, 0->2, 1->3, 2->3, F = {3}."""
    ir = compile_text(task("(achieve a or achieve b); achieve c"))
    assert shape(ir) == ([("v0", "v1"), ("v0", "v2"), ("v1", "v3"), ("v2", "v3")], ["v3"])
    assert ir.path_count() == 2
    assert list(ir.paths()) == [("v0", "v1", "v3"), ("v0", "v2", "v3")]
    assert ir.initial == "v0"


def test_ensuring_conjoins_into_targets_safety_and_final_safety():
    ir = compile_text(task("(achieve a; achieve b) ensuring c"))
    for e in ir.edges:
        assert pred_str(e.safety) == "c"
        assert pred_str(e.target).endswith(" and c")
    assert pred_str(ir.vertex("v2").final_safety) == "c"
    assert pred_str(ir.vertex("v1").region) == "a and c"
    assert pred_str(ir.vertex("v0").region) == "true"


def test_sequence_edge_safety_is_first_final_safety_then_second_edge_safety():
    ir = compile_text(task("(achieve a ensuring c); (achieve b ensuring d)"))
    assert pred_str(ir.edge("v1", "v2").safety) == "c and d"
    assert pred_str(ir.vertex("v2").final_safety) == "d"
    assert ir.vertex("v1").final_safety is None


def test_several_finals_share_one_copy_of_the_second_graph():
    ir = compile_text(task("(achieve a or achieve b or achieve c); (achieve d or achieve e)"))
    edges, finals = shape(ir)
    assert len(ir.vertices) == 6          # v0, a, b, c, d, e: d and e appear once
    assert len(edges) == 3 + 3 * 2
    assert finals == ["v4", "v5"]
    assert nx.is_directed_acyclic_graph(ir.graph)


def test_repeat_count_unrolls_to_a_sequence():
    ir = compile_text(task("repeat 3 { achieve a }"))
    assert shape(ir) == ([("v0", "v1"), ("v1", "v2"), ("v2", "v3")], ["v3"])


def test_repeat_range_binds_the_index():
    src = "pred g[k] = reach((k, 0), 1)\ntask t { spec repeat k in 2..4 { achieve g[k] } }\n"
    ir = compile_text(src)
    assert [pred_str(e.target) for e in ir.edges] == ["g[2]", "g[3]", "g[4]"]


def test_named_spec_family_expands():
    src = ("pred g[k] = reach((k, 0), 1)\nspec leg[k] = achieve g[k] or achieve g[k + 10]\n"
           "task t { spec leg[1]; leg[2] }\n")
    ir = compile_text(src)
    assert ir.path_count() == 4
    assert sorted(pred_str(e.target) for e in ir.out_edges("v0")) == ["g[11]", "g[1]"]


def test_choice_nested_in_ensuring_inside_sequence():
    ir = compile_text(task("achieve a; ((achieve b or achieve c) ensuring d); achieve e"))
    edges, finals = shape(ir)
    assert edges == [("v0", "v1"), ("v1", "v2"), ("v1", "v3"), ("v2", "v4"), ("v3", "v4")]
    assert pred_str(ir.edge("v2", "v4").safety) == "d"
    assert pred_str(ir.edge("v1", "v2").target) == "b and d"


def test_vertex_ids_are_deterministic():
    a = compile_text(task("(achieve a or achieve b); achieve c"))
    b = compile_text(task("(achieve a or achieve b); achieve c"))
    assert a == b and [v.id for v in a.vertices] == ["v0", "v1", "v2", "v3"]


def test_graph_is_frozen_and_accessors_return_tuples():
    ir = compile_text(task("achieve a; achieve b"))
    assert nx.is_frozen(ir.graph)
    with pytest.raises(nx.NetworkXError):
        ir.graph.add_edge("v0", "v2")
    assert isinstance(ir.out_edges("v0"), tuple)
    assert ir.graph.nodes["v1"]["vertex"] is ir.vertex("v1")
    assert ir.graph.edges["v0", "v1"]["edge"] is ir.edge("v0", "v1")
    assert ir.topological_order() == ("v0", "v1", "v2")
    with pytest.raises(Exception):
        ir.name = "other"


def test_long_sequence_chain_does_not_recurse():
    """A 3000-long left-nested `;` chain (built directly: deeper than the parser allows)."""
    from dataclasses import replace

    from spectrl_dsl.ir.build import build_ir
    from spectrl_dsl.syntax import ast
    from spectrl_dsl.syntax.parser import parse

    module = parse(task("achieve a"))
    t = module.find(ast.TaskDecl)[0]
    leaf = t.spec
    chain = leaf
    for _ in range(2999):
        chain = ast.Sequence(chain, leaf)
    items = tuple(ast.SpecItem(chain) if isinstance(it, ast.SpecItem) else it for it in t.items)
    decls = tuple(replace(t, items=items) if d is t else d for d in module.decls)
    ir = build_ir(ast.Module(decls))
    assert len(ir.edges) == 3000 and ir.finals == ("v3000",)
