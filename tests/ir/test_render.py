"""The pydot drawing: marks, labels, concrete labels, the overlay; the Graphviz command."""

from __future__ import annotations

import shutil
import subprocess

import pydot
import pytest

from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.render import LARGE_GRAPH_EDGES, Overlay, layout_flags, to_pydot, write_outputs

from .helpers import compile_text, task


def _node(dot, name):
    (node,) = dot.get_node(name)
    return node


def test_initial_and_final_marks_and_labels():
    ir = compile_text(task("(achieve a or achieve b); achieve c ensuring d"))
    dot = to_pydot(ir)
    assert dot.get_rankdir() == "LR"
    assert "bold" in _node(dot, "n0").get("style")
    assert _node(dot, "n3").get("peripheries") == "2"
    assert "keep d" in _node(dot, "n3").get("label")
    (edge,) = dot.get_edge("n1", "n3")
    assert "reach c and d" in edge.get("label") and "safe d" in edge.get("label")
    assert len(dot.get_edges()) == 4
    assert sorted(n.get_name() for n in dot.get_nodes() if n.get_name()[1:].isdigit()) == \
        ["n0", "n1", "n2", "n3"]


def test_concrete_labels_and_overlay():
    ir = compile_text("pred g = reach((1, 2), 1)\npred h = reach((5, 5), 1)\n"
                      "task t { init normal((0, 0), 0.3)\n spec achieve g or achieve h\n"
                      " update_pred g shift (1, 0) }\n")
    dot = to_pydot(ir, instance=instantiate(ir, 3))
    assert "reach((4, 2), 1)" in _node(dot, "n1").get("label")
    overlay = Overlay(guards=(("v0", "i <= 4 -> v1"),), paths=(("instance 2", ("v0", "v1")),
                                                                ("instance 7", ("v0", "v2"))),
                      edge_notes=((("v0", "v1"), "p = 0.97"),))
    dot = to_pydot(ir, overlay=overlay)
    assert "guard i <= 4" in _node(dot, "n0").get("label")
    (e1,) = dot.get_edge("n0", "n1")
    (e2,) = dot.get_edge("n0", "n2")
    assert e1.get("penwidth") == "2.5" and e1.get("color") != e2.get("color")
    assert "p = 0.97" in e1.get("label")
    assert "instance 7: v0 -> v2" in dot.get_label()


def _chain(edges: int) -> pydot.Dot:
    dot = pydot.Dot(graph_type="digraph", rankdir="LR")
    for k in range(edges):
        dot.add_edge(pydot.Edge(f"n{k}", f"n{k + 1}"))
    return dot


def test_issue14_large_drawings_are_laid_out_without_the_balancing_pass(tmp_path, monkeypatch):
    assert layout_flags(_chain(LARGE_GRAPH_EDGES)) == []
    assert layout_flags(_chain(LARGE_GRAPH_EDGES + 1)) == ["-Gnslimit=0"]
    commands = []

    def run(command, **kwargs):
        commands.append(command)
        return subprocess.CompletedProcess(command, 0, "", "")

    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/dot")
    monkeypatch.setattr(subprocess, "run", run)
    for edges in (3, LARGE_GRAPH_EDGES + 1):
        written, note = write_outputs(_chain(edges), tmp_path, f"c{edges}", ("dot", "svg", "png"))
        assert note is None and [p.name for p in written] == [f"c{edges}.{f}" for f in
                                                               ("dot", "svg", "png")]
        # the flag is for the layout only: the .dot file is the drawing as built
        assert "nslimit" not in (tmp_path / f"c{edges}.dot").read_text()
    small, large = commands
    stem = tmp_path / f"c{LARGE_GRAPH_EDGES + 1}"
    assert small[1:3] == ["-Tsvg", "-o"] and "-Gnslimit=0" not in small
    assert large == ["/usr/bin/dot", "-Gnslimit=0", "-Tsvg", "-o", f"{stem}.svg", "-Tpng", "-o",
                     f"{stem}.png", f"{stem}.dot"]


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed")
def test_issue14_a_large_drawing_renders_with_graphviz(tmp_path):
    written, note = write_outputs(_chain(LARGE_GRAPH_EDGES + 1), tmp_path, "chain", ("svg",))
    assert note is None, note
    svg = (tmp_path / "chain.svg").read_text()
    assert svg.count('class="node"') == LARGE_GRAPH_EDGES + 2
    assert svg.count('class="edge"') == LARGE_GRAPH_EDGES + 1
