"""Issue 13: the instance index `i`, induced parameters that read others, `always`, long flat
chains, path counts and the IR dump's parentheses."""

from __future__ import annotations

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.ir.graph import count_text
from spectrl_dsl.ir.instantiate import (apply_updates_once, initial_state, instance_from_state,
                                        instantiate)
from spectrl_dsl.ir.serialize import dump_json, dump_text, load_json
from spectrl_dsl.ir.terms import dist_str, pred_str
from spectrl_dsl.pipeline import compile_source

INDEX_FORM = """\
env car2d()
pred g[k] = reach((4 + k, 5 + 0.5 * i), 1)
region wall = box((2, 2 + 0.5 * i), (3, 3 + 0.5 * i))
task t {
    init normal((0, 0.5 * i), 0.3)
    spec achieve g[0]; achieve g[1] ensuring avoid(wall)
}
"""

RULE_FORM = """\
env car2d()
pred g[k] = reach((4 + k, 5), 1)
region wall = box((2, 2), (3, 3))
pred avoid_wall = avoid(wall)
task t {
    init normal((0, 0), 0.3)
    spec achieve g[0]; achieve g[1] ensuring avoid_wall
    update_pred g shift (0, 0.5)
    update_pred avoid_wall shift (0, 0.5)
    update_init shift (0, 0.5)
}
"""


def closed_text(ir) -> list[str]:
    """The IR's graph with every predicate expanded to built-ins in closed form, the initial
    distribution and the environment: what the two ways of writing a task must share."""
    out = [f"{v.id} {pred_str(v.region, expand=True)} | "
           f"{pred_str(v.final_safety, expand=True) if v.final_safety else '-'}"
           for v in ir.vertices]
    out += [f"{e.source}->{e.dest} {pred_str(e.target, expand=True)} | "
            f"{pred_str(e.safety, expand=True)}" for e in ir.edges]
    out.append(dist_str(ir.init))
    out += [f"{p.name} = {p.value}" for p in ir.env.params]
    return out


def test_issue13_instance_index_and_update_rules_compile_to_the_same_ir():
    a, b = compile_source(INDEX_FORM), compile_source(RULE_FORM)
    assert [e.key for e in a.edges] == [e.key for e in b.edges]
    assert closed_text(a) == closed_text(b)
    assert "reach((4, 5 + 0.5*i), 1)" in closed_text(a)[1]
    for i in (0, 1, 2, 7, 1000):
        ia, ib = instantiate(a, i), instantiate(b, i)
        assert ia.vertices == ib.vertices and ia.edges == ib.edges and ia.init == ib.init


def test_issue13_instance_index_is_listed_as_instance_dependent():
    texts = dict(compile_source(INDEX_FORM).instance_parameters())
    assert texts["init"] == "normal((0, 0.5*i), 0.3, trunc = 3)" or "0.5*i" in texts["init"]
    assert texts["g[0]"] == "reach((4, 5 + 0.5*i), 1)"


def test_issue13_instance_index_in_a_family_index_and_the_env():
    ir = compile_source("""\
env cartpole(length = 0.4 + 0.4 * i)
pred up = hold_angle(0, 0.2)
task t { spec achieve up }
""")
    assert [instantiate(ir, i).params["length"] for i in (0, 1, 4)] == \
        pytest.approx([0.4, 0.8, 2.0])
    rule = compile_source("""\
env cartpole(length = 0.4)
pred up = hold_angle(0, 0.2)
task t { spec achieve up
  update_env length += 0.4 }
""")
    for i in range(6):
        assert instantiate(ir, i).params == instantiate(rule, i).params
    tower = compile_source("""\
env arm2link(l1 = 10, l2 = 10)
pred source[j] = inside(box((12, 2 * j), (14, 2 * j + 2)))
task t { spec achieve source[7 - i] }
train 0..3
""")
    assert "source[7 - i]" in dump_text(tower)


def test_issue13_instance_index_out_of_range_is_reported_with_the_instance():
    with pytest.raises(SpecError) as info:
        compile_source("""\
env cartpole(length = 0.4 - 0.1 * i)
pred up = hold_angle(0, 0.2)
task t { spec achieve up }
""")
    assert info.value.diagnostics[0].code == "E602"
    assert "training instance 4" in info.value.diagnostics[0].message


def test_issue13_instance_index_in_a_predicate_used_by_the_init_is_the_base_task():
    # The init reads the base task's predicates (i = 0); only update_init moves it.
    ir = compile_source("""\
env car2d()
pred g = reach((4, 5 + 0.5 * i), 1)
task t {
    init normal(center(g), 0.3)
    spec achieve g
}
""")
    assert instantiate(ir, 3).init == instantiate(ir, 0).init
    assert instantiate(ir, 3).vertices != instantiate(ir, 0).vertices


def test_issue13_family_parameter_named_i_shadows_the_instance_index():
    ir = compile_source("""\
env car2d()
pred g[i] = reach((i, 0), 1)
task t {
    spec achieve g[2]
}
""")
    assert instantiate(ir, 5).vertices == instantiate(ir, 0).vertices
    assert "reach((2, 0), 1)" in pred_str(ir.edges[0].target, expand=True)


def test_issue13_a_constant_named_i_shadows_the_instance_index():
    ir = compile_source("""\
env car2d()
const i = 3
pred g = reach((i, 0), 1)
task t { spec achieve g }
""")
    assert instantiate(ir, 5).vertices == instantiate(ir, 0).vertices


def test_issue13_the_ir_json_of_the_index_form_round_trips():
    ir = compile_source(INDEX_FORM)
    back = load_json(dump_json(ir))
    for i in (0, 3):
        assert instantiate(back, i).edges == instantiate(ir, i).edges


# ---- induced parameters that read others

COUPLED = """\
env pendulum(m = 1.0)
pred up = reach_angle(0, 0.1)
task swing {
    spec achieve up
    update_env l = l + m
    update_env m += 0.1
}
"""


def test_issue13_env_update_reads_another_parameter_at_instance_i():
    ir = compile_source(COUPLED)
    for i in range(8):
        params = instantiate(ir, i).params
        # m_i = 1 + 0.1 i; l_{i+1} = l_i + m_i (both read at instance i), l_0 = 1
        assert params["m"] == pytest.approx(1 + 0.1 * i)
        assert params["l"] == pytest.approx(1 + i + 0.05 * i * (i - 1))


def test_issue13_coupled_update_equals_stepwise_application():
    ir = compile_source(COUPLED)
    state = initial_state(ir)
    for i in range(6):
        assert instance_from_state(ir, state).params == \
            pytest.approx(instantiate(ir, i, mode="iterate").params)
        assert instantiate(ir, i).params == pytest.approx(instantiate(ir, i, "iterate").params)
        state = apply_updates_once(ir, state)


def test_issue13_update_reads_a_fixed_parameter_as_a_constant():
    ir = compile_source("""\
env pendulum(m = 2)
pred up = reach_angle(0, 0.1)
task swing {
    spec achieve up
    update_env l = l + 0.1 * m
}
""")
    assert instantiate(ir, 3).params["l"] == pytest.approx(1.6)
    assert "1 + 0.2*i" in dump_text(ir)  # one variable: the closed form is kept


# ---- always

def test_issue13_always_is_achieve_true_ensuring():
    a = compile_source("env car2d()\nregion r = box((0, 0), (9, 9))\n"
                       "task t { spec always inside(r) }\n")
    b = compile_source("env car2d()\nregion r = box((0, 0), (9, 9))\n"
                       "task t { spec achieve true ensuring inside(r) }\n")
    assert closed_text(a) == closed_text(b)
    assert dump_text(a).splitlines()[1:] == dump_text(b).splitlines()[1:]


def test_issue13_always_in_a_sequence():
    ir = compile_source("env cartpole()\npred up = hold_angle(0, 0.2)\n"
                        "task t { spec always up; achieve up }\n")
    assert [e.key for e in ir.edges] == [("v0", "v1"), ("v1", "v2")]
    # achieve true ensuring up: the edge's target is true and up, i.e. up; safety up
    assert pred_str(ir.edges[0].target) == pred_str(ir.edges[0].safety) == "up"


# ---- flat chains

@pytest.mark.parametrize("sep", ["; ", " or "])
def test_issue13_a_flat_chain_of_ten_thousand_compiles(sep):
    n = 10_000
    src = ("env car2d()\npred a = reach((1, 1), 1)\ntask t { spec "
           + sep.join(["achieve a"] * n) + " }\n")
    ir = compile_source(src)
    assert len(ir.edges) == n


def test_issue13_choice_chains_build_the_same_graph_as_nested_choices():
    flat = compile_source("env car2d()\npred a = reach((1, 1), 1)\npred b = reach((2, 2), 1)\n"
                          "task t { spec (achieve a or achieve b or achieve a); achieve b }\n")
    nested = compile_source("env car2d()\npred a = reach((1, 1), 1)\npred b = reach((2, 2), 1)\n"
                            "task t { spec ((achieve a or achieve b) or achieve a); achieve b }\n")
    assert [e.key for e in flat.edges] == [e.key for e in nested.edges]
    assert closed_text(flat) == closed_text(nested)
    assert [e.key for e in flat.edges] == [("v0", "v1"), ("v0", "v2"), ("v0", "v3"),
                                           ("v1", "v4"), ("v2", "v4"), ("v3", "v4")]


# ---- printing

def test_issue13_path_count_of_a_nested_repeat_is_a_magnitude():
    src = ("env car2d()\npred a = reach((1, 1), 1)\npred b = reach((2, 2), 1)\n"
           "task t { spec repeat 60 { repeat 60 { achieve a or achieve b } } }\n")
    ir = compile_source(src)
    assert ir.path_count() == 2 ** 3600
    assert ir.path_count_text() == "about 5.10e1083"
    assert "paths about 5.10e1083" in dump_text(ir)


def test_issue13_count_text():
    assert count_text(0) == "0"
    assert count_text(999_999_999_999) == "999999999999"
    assert count_text(10 ** 12) == "about 1.00e12"
    assert count_text(2 ** 100_000).startswith("about 9.99e30102")


def test_issue13_dump_parenthesises_a_sequence_inside_a_choice():
    ir = compile_source("env car2d()\n" + "".join(f"pred {n} = reach(({k}, 0), 1)\n"
                                                  for k, n in enumerate("ABCD"))
                        + "task t { spec ((achieve A or achieve B); achieve C) or achieve D }\n")
    assert "spec ((achieve A or achieve B); achieve C) or achieve D" in dump_text(ir)
