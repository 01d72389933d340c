"""Instantiation: the shared DAG, closed forms against i-fold rule application, speed,
and instances out of range."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spectrl_dsl import values
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.ir.instantiate import (apply_updates_once, initial_state, instance_from_state,
                                        instantiate)
from spectrl_dsl.ir.terms import pred_str

from .helpers import compile_text

EXAMPLES = sorted((Path(__file__).parents[2] / "examples").glob("*.spec"))

TOWER = (Path(__file__).parents[1] / "data" / "specs" / "tower.spec").read_text()

RULES = """env cartpole(length = 0.5)
pred goal[j] = reach((j, 2 * j), 1)
pred far = reach((10, 0), 2) and avoid(ball((5, 5), 1))
task t {
    init uniform(box((0, 0), (1, 1)))
    spec achieve goal[3]; achieve far
    update_pred goal[j] -> goal[2 * j + 1]
    update_pred far shift (0.5, -0.25)
    update_pred far scale 1.1
    update_init shift (0.5, 0)
    update_init scale 0.9
    update_env length += 0.4
    update_env length *= 1.5
    update_env masspole = masspole * masspole + 0.1
}
"""


def _compile_file(path):
    source = path.read_text()
    return compile_text(source, str(path))


def test_tower_closed_forms():
    ir = compile_text(TOWER)
    params = dict(ir.instance_parameters())
    assert params["source[7 - i]"] == "inside(box((12, 14 - 2*i), (14, 16 - 2*i)))"
    assert params["target[i]"] == "inside(box((4, 2*i), (6, 2 + 2*i)))"
    assert params["init"] == "normal((13, 17 - 2*i), 0.3, trunc = 1)"
    inst = instantiate(ir, 3)
    assert inst.edge("v1", "v2").target == values.Atom(
        "inside", (("region", values.Box((12.0, 8.0), (14.0, 10.0))),))
    assert inst.init == values.Normal((13.0, 11.0), 0.3, 1.0)


def test_env_parameter_closed_form():
    ir = compile_text("env cartpole\npred up = hold_angle(0, 0.05)\n"
                      "task t { spec achieve up\n update_env length = 0.4 + 0.4 * length }\n")
    # x -> 0.4 x + 0.4 from 0.5
    assert ir.env.param("length").varies
    assert instantiate(ir, 2).params["length"] == pytest.approx(0.4 * (0.4 * 0.5 + 0.4) + 0.4)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_instance_shares_the_base_dag(path):
    ir = _compile_file(path)
    for i in range(0, 12):
        try:
            inst = instantiate(ir, i)
        except SpecError:
            continue  # out of range (tower at 8): covered below
        assert [v.id for v in inst.vertices] == [v.id for v in ir.vertices]
        assert [e.key for e in inst.edges] == [e.key for e in ir.edges]
        assert inst.finals == ir.finals and inst.initial == ir.initial


def _by_steps(ir, i):
    state = initial_state(ir)
    for _ in range(i):
        state = apply_updates_once(ir, state)
    return instance_from_state(ir, state)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_examples_closed_forms_equal_stepwise_updates(path):
    ir = _compile_file(path)
    for i in (0, 1, 2, 5, 7):
        expected = instantiate(ir, i)
        assert instantiate(ir, i, mode="iterate") == expected
        assert _by_steps(ir, i) == expected


@settings(max_examples=25, deadline=None)
@given(i=st.integers(0, 30))
def test_every_rule_kind_closed_form_equals_i_fold_application(i):
    ir = compile_text(RULES)
    closed = instantiate(ir, i)
    assert _by_steps(ir, i) == closed
    assert instantiate(ir, i, mode="iterate") == closed


def test_rules_compose_in_source_order_each_step():
    ir = compile_text(RULES)
    one = instantiate(ir, 1)
    assert one.params["length"] == pytest.approx((0.5 + 0.4) * 1.5)
    assert one.params["masspole"] == pytest.approx(0.1 * 0.1 + 0.1)
    # goal[3] -> goal[7]: reach((7, 14), 1)
    assert one.edge("v0", "v1").target.arg("target") == (7.0, 14.0)
    far = one.edge("v1", "v2").target
    assert far.left.arg("target") == (10.5, -0.25) and far.left.arg("eps") == pytest.approx(2.2)
    ball = far.right.arg("region")
    assert ball.center == (5.5, 4.75) and ball.radius == pytest.approx(1.1)
    lo, hi = one.init.box.lo, one.init.box.hi
    assert lo == pytest.approx((0.55, 0.05)) and hi == pytest.approx((1.45, 0.95))
    assert "masspole" in dict(ir.instance_parameters()).get("env masspole", "") or \
        "iterate" in dict(ir.instance_parameters())["env masspole"]


def test_instantiate_ten_thousand_is_fast():
    ir = compile_text(RULES.replace("update_env masspole = masspole * masspole + 0.1\n", "")
                      .replace("scale 1.1", "scale 1.0001").replace("*= 1.5", "*= 1.0001")
                      .replace("goal[2 * j + 1]", "goal[j + 1]"))
    for path in EXAMPLES:
        if "tower" in path.stem or "pick" in path.stem:
            continue
        start = time.perf_counter()
        instantiate(_compile_file(path), 10_000)
        assert time.perf_counter() - start < 0.5, path
    start = time.perf_counter()
    inst = instantiate(ir, 10_000)
    assert time.perf_counter() - start < 0.5
    assert inst.edge("v1", "v2").target.left.arg("target")[0] == pytest.approx(10 + 5000)


def test_family_index_below_zero_names_instance_and_rule():
    ir = compile_text(TOWER, "tower.spec")
    instantiate(ir, 7)
    with pytest.raises(SpecError) as info:
        instantiate(ir, 9)
    (d,) = info.value.diagnostics
    assert d.code == "E601"
    assert "instance 9" in d.message and "source[7 - i]" in d.message and "-2" in d.message
    assert d.span.line == 8                       # the update_pred source rule
    assert any("update_pred source[j] -> source[j - 1]" in n for n in d.notes)
    assert "0..7" in d.help
    assert "tower.spec:8:5: error[E601]" in info.value.render()


def test_non_positive_mass_at_some_instance():
    ir = compile_text("env pendulum\npred up = reach_angle(0, 0.1)\n"
                      "task t { spec achieve up\n  update_env m -= 0.3 }\n")
    instantiate(ir, 3)
    with pytest.raises(SpecError) as info:
        instantiate(ir, 4)
    (d,) = info.value.diagnostics
    assert d.code == "E602" and "instance 4" in d.message and "m" in d.message
    assert "must be > 0" in d.message and d.span.line == 4


def test_negative_eps_after_scaling():
    ir = compile_text("pred g = reach((1, 1), 1)\n"
                      "task t { spec achieve g\n  update_pred g scale -1 }\n")
    instantiate(ir, 0)
    with pytest.raises(SpecError) as info:
        instantiate(ir, 1)
    assert info.value.diagnostics[0].code == "E603"
    assert "eps" in info.value.diagnostics[0].message


def test_overflow_is_a_diagnostic():
    ir = compile_text("env pendulum\npred up = reach_angle(0, 0.1)\n"
                      "task t { spec achieve up\n  update_env m *= 10 }\n")
    with pytest.raises(SpecError) as info:
        instantiate(ir, 400)
    assert info.value.diagnostics[0].code == "E604"


def test_bad_instance_index_is_a_value_error():
    ir = compile_text("pred g = reach((1, 1), 1)\ntask t { spec achieve g }\n")
    with pytest.raises(ValueError):
        instantiate(ir, -1)


def test_predicate_updates_act_on_references_in_other_definitions():
    ir = compile_text("pred g[j] = reach((j, 0), 1)\npred both = g[2] and g[5]\n"
                      "task t { spec achieve both\n  update_pred g[j] -> g[j + 1] }\n")
    inst = instantiate(ir, 3)
    t = inst.edge("v0", "v1").target
    assert (t.left.arg("target"), t.right.arg("target")) == ((5.0, 0.0), (8.0, 0.0))
    assert pred_str(ir.edge("v0", "v1").target) == "both"
