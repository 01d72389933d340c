"""Issue 13's examples: one per new form, each compiled and checked against what it claims."""

from __future__ import annotations

from pathlib import Path

import pytest

from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.ir.terms import pred_str
from spectrl_dsl.pipeline import compile_file

from .test_issue13_language import closed_text

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_issue13_nreach_written_with_i_is_nreach():
    rules, index = compile_file(EXAMPLES / "nreach.spec"), compile_file(EXAMPLES / "nreach_together.spec")
    assert [e.key for e in rules.edges] == [e.key for e in index.edges]
    assert closed_text(rules) == closed_text(index)
    for i in (0, 1, 5, 6, 13, 40):
        a, b = instantiate(rules, i), instantiate(index, i)
        assert (a.vertices, a.edges, a.init) == (b.vertices, b.edges, b.init)
    assert [text for _, text in rules.instance_parameters()] == \
        [text for _, text in index.instance_parameters()]


def test_issue13_pendulum_growing_length_reads_the_mass():
    ir = compile_file(EXAMPLES / "pendulum_growing.spec")
    for i in range(10):
        params = instantiate(ir, i).params
        assert params["m"] == pytest.approx(1 + 0.1 * i)
        assert params["l"] == pytest.approx(1 + 0.1 * i + 0.005 * i * (i - 1))
    assert [round(instantiate(ir, i).params["l"], 3) for i in range(5)] == \
        [1.0, 1.1, 1.21, 1.33, 1.46]


def test_issue13_cartpole_always_keeps_the_pole_up_on_its_only_edge():
    ir = compile_file(EXAMPLES / "cartpole_always.spec")
    (edge,) = ir.edges
    assert pred_str(edge.target) == pred_str(edge.safety) == "upright"
    assert pred_str(ir.vertex(ir.finals[0]).final_safety) == "upright"
    assert [instantiate(ir, i).params["length"] for i in range(3)] == pytest.approx([0.4, 0.8, 1.2])


def test_issue13_compile_prints_a_huge_path_count_as_a_magnitude(tmp_path):
    # 2^9000 paths: a count of 2,710 digits used to be printed in full (issue 13, item 8).
    from click.testing import CliRunner

    from spectrl_dsl.cli.compile_cmd import compile_command

    spec = tmp_path / "many.spec"
    spec.write_text("env car2d()\npred a = reach((1, 1), 1)\npred b = reach((2, 2), 1)\n"
                    "task t { spec repeat 90 { repeat 100 { achieve a or achieve b } } }\n")
    result = CliRunner().invoke(compile_command, [str(spec), "-o", str(tmp_path),
                                                  "--emit", "ir", "--dump-ir"])
    assert result.exit_code == 0, result.output
    assert "35998 edges, about 1.86e2709 paths from v0" in result.output
    assert "edges (35998), paths about 1.86e2709" in result.output
