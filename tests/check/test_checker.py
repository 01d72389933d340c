"""Unit tests of the semantic checker: valid specs, kinds, did-you-mean, constants, totality."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spectrl_dsl.check import check_module
from spectrl_dsl.check.checker import fmt
from spectrl_dsl.check.graph import find_cycle, strongly_connected_components
from spectrl_dsl.check.kinds import NUMBER, Kind, accepts, describe, vector
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.pipeline import check_source
from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax.parser import parse

TOWER = (Path(__file__).parents[1] / "data" / "specs" / "tower.spec").read_text()

CHOICE = """
env car2d()
pred g1 = reach((2, 4), 0.5)
pred g2 = reach((2, -4), 0.5)
pred goal = reach((5, 0), 1)
region obs = box((1, -1), (3, 1))
task choice {
    init normal((0, 0), 0.3)
    spec (achieve g1 or achieve g2); achieve goal ensuring avoid(obs)
    update_init shift (1, 0)
}
train 0..5
test 6..
"""

CARTPOLE = """
env cartpole(length = 0.4)
task balance {
    spec achieve hold_angle(0, 0.1, 20)
    update_env length += 0.4
}
train 0..4
test 5..
"""

MORE_VALID = [
    # named specs, families of specs, repeat forms, every learn setting kind
    """
    env car2d(noise = 0.05, max_speed = 1)
    const step = 0.5
    const d = (step, 0)
    pred g[k] = reach(ball((2 * k, 0) + d, 0.5))
    spec leg[k] = achieve g[k] ensuring avoid(ball((2 * k + 1, 3), 1))
    spec all = repeat k in 0..3 { leg[k] }
    task n {
        init uniform(box((-0.5, -0.5), (0.5, 0.5)))
        spec all; repeat 2 { achieve g[4] }
        update_pred g shift d
        update_pred g scale 1.1
        update_init scale 1.05
    }
    train 0, 2, 4..6
    test 7..9, 12
    learn { degree = 2 directions = 20 top_directions = 20 hidden = (30, 30)
            guard_features = inputs threshold = 0.9 horizon = 2 * 10 }
    """,
    # predicates defined after use, disjunctive predicates, center of a predicate
    """
    env arm2link()
    task t {
        init normal(center(start), 0.3 * sqrt(2))
        spec achieve (near or far) ensuring true
        update_pred far shift (0, 1)
    }
    pred near = reach((pi, cos(0)), 0.5) and inside(box((0, 0), (5, 5)))
    pred far = reach((10, -1), 1)
    pred start = inside(box((1, 1), (2, 2)))
    """,
    """
    env pendulum(m = 1)
    task swing { spec achieve reach_angle(0, 0.2) update_env m = 1 + 0.1 * m }
    """,
    """
    env acrobot()
    task up { spec achieve tip_above(1.0) update_env link_mass_1 *= 1.1 }
    """,
    """
    env gym("MountainCarContinuous-v0", power = 0.002)
    task climb { spec achieve above(0, 0.45) }
    """,
]


def codes(source: str) -> list[str]:
    return sorted(d.code for d in check_module(parse(source)))


@pytest.mark.parametrize("source", [TOWER, CHOICE, CARTPOLE, *MORE_VALID])
def test_valid_specs_have_no_diagnostics(source: str) -> None:
    assert check_module(parse(source)) == []
    assert isinstance(check_source(source), ast.Module)


# --------------------------------------------------------------------------- kinds


def test_kind_descriptions_and_acceptance() -> None:
    assert describe(vector(3)) == "a vector of length 3"
    assert describe(Kind("box", 2)) == "a box"
    assert accepts("region", Kind("ball", 2)) and accepts("region", Kind("box", 2))
    assert not accepts("point", Kind("box", 2))
    assert accepts("point|ball", Kind("ball", 2)) and accepts("point|ball", vector(2))
    assert accepts("number", Kind("error"))  # errors never cascade
    assert not accepts("pred", NUMBER)


@pytest.mark.parametrize("expr, ok", [
    ("(1, 2) + (3, 4)", True),
    ("(1, 2) - (3, 4)", True),
    ("2 * (1, 2)", True),
    ("(1, 2) * 2", True),
    ("(1, 2) / 2", True),
    ("-(1, 2)", True),
    ("2 / (1, 2)", False),
    ("(1, 2) * (1, 2)", False),
    ("(1, 2) + 1", False),
    ("(1, 2) + (1, 2, 3)", False),
])
def test_vector_arithmetic(expr: str, ok: bool) -> None:
    source = f"env car2d()\nconst c = {expr}\ntask t {{ spec achieve true }}"
    assert (codes(source) == []) == ok


def test_kind_errors_do_not_cascade() -> None:
    # one unknown name deep inside: exactly one diagnostic, not one per enclosing node
    source = ("env car2d()\npred g = reach((1, 2) + 2 * (nope, 1), 1) and true\n"
              "task t { init normal(center(g), 0.3) spec achieve g update_pred g shift (1, 0) }")
    assert codes(source) == ["E101"]


def test_point_dimension_follows_the_environment() -> None:
    source = "env {env}\ntask t {{ spec achieve reach((1, 2, 3), 1) }}"
    assert codes(source.format(env="car2d()")) == ["E212"]
    # cartpole has no position at all: the predicate is the error, not its dimension
    assert codes(source.format(env="cartpole()")) == ["E508"]


def test_center_needs_one_region() -> None:
    base = "env car2d()\npred a = reach((1, 1), 1)\npred b = {body}\n" \
           "task t {{ init normal(center(b), 0.3) spec achieve a }}"
    assert codes(base.format(body="inside(box((0, 0), (1, 1)))")) == []
    assert codes(base.format(body="a and a")) == ["E201"]
    assert codes(base.format(body="true")) == ["E201"]


def test_shift_kind_depends_on_the_predicate() -> None:
    base = "env cartpole()\npred p = hold_angle(0, 0.1)\n" \
           "task t {{ spec achieve p update_pred p shift {amount} }}"
    assert codes(base.format(amount="0.05")) == []
    assert codes(base.format(amount="(0.05, 0)")) == ["E408"]


# --------------------------------------------------------------------------- did you mean


def diagnostics(source: str):
    return sorted(check_module(parse(source)), key=lambda d: d.sort_key())


@pytest.mark.parametrize("source, code, hint", [
    ("env car2d()\npred goal = reach((1, 1), 1)\ntask t { spec achieve gaol }", "E103", "goal"),
    ("env car2d()\nconst width = 2\npred g = reach((widht, 1), 1)\ntask t { spec achieve g }",
     "E101", "width"),
    ("env car2d()\ntask t { spec achieve raech((1, 1), 1) }", "E102", "reach"),
    ("env car2d()\ntask t { spec achieve reach((1, 1), ep = 1) }", "E207", "eps"),
    ("env carr2d()\ntask t { spec achieve true }", "E503", "car2d"),
    ("env car2d(max_sped = 2)\ntask t { spec achieve true }", "E504", "max_speed"),
    ("env car2d()\ntask t { spec achieve true }\nlearn { iteration = 3 }", "E701", "iterations"),
    ("env car2d()\ntask t { spec achieve reach((1, pii), 1) }", "E101", "pi"),
])
def test_did_you_mean(source: str, code: str, hint: str) -> None:
    (diag,) = diagnostics(source)
    assert diag.code == code
    assert diag.help == f"did you mean '{hint}'?"


def test_no_suggestion_when_nothing_is_close() -> None:
    (diag,) = diagnostics("env car2d()\ntask t { spec achieve zzzzzz }")
    assert diag.code == "E103" and diag.help is None


# --------------------------------------------------------------------------- constants


@pytest.mark.parametrize("expr, code", [
    ("1 / 0", "E302"),
    ("1 / (2 - 2)", "E302"),
    ("1e999", "E301"),
    ("1" + "0" * 400, "E301"),
    ("1e200 * 1e200", "E303"),
    ("sqrt(-2)", "E303"),
    ("-(1e308 + 1e308)", "E303"),
])
def test_constant_evaluation_errors(expr: str, code: str) -> None:
    assert codes(f"env car2d()\nconst c = {expr}\ntask t {{ spec achieve true }}") == [code]


@pytest.mark.parametrize("expr, value", [
    ("2 * pi", 2 * math.pi),
    ("sqrt(16) + abs(-1)", 5.0),
    ("cos(0) - sin(0)", 1.0),
    ("(7 - 1) / 4", 1.5),
])
def test_constants_are_evaluated(expr: str, value: float) -> None:
    # the value reaches the range checks: reach's eps must be > 0
    ok = f"env car2d()\nconst c = {expr}\ntask t {{ spec achieve reach((0, 0), c) }}"
    bad = f"env car2d()\nconst c = {expr}\ntask t {{ spec achieve reach((0, 0), c - {value!r}) }}"
    assert codes(ok) == []
    (diag,) = diagnostics(bad)
    assert diag.code == "E304" and diag.message.endswith("found 0")


def test_constant_index_and_instance_values() -> None:
    source = ("env car2d()\nconst h = 3\npred g[j] = reach((j, 0), 1)\n"
              "task t { spec achieve g[h / 2] }\ntrain 0..h\ntest h + 1..")
    assert codes(source) == ["E306"]
    assert codes(source.replace("h / 2", "h - 1")) == []
    assert codes(source.replace("test h + 1..", "test h..")) == ["E306", "E414"]


def test_fmt() -> None:
    assert fmt(3.0) == "3" and fmt(0.5) == "0.5" and fmt((1.0, -2.5)) == "(1, -2.5)"
    assert fmt(1e300) == "1e+300"


# --------------------------------------------------------------------------- structure and decisions


def test_definitions_may_come_in_any_order() -> None:
    source = "task t { spec achieve a }\npred a = b\npred b = reach(p, 1)\nconst p = (1, 2)\nenv car2d()"
    assert codes(source) == []


def test_cycles_are_reported_once_per_cycle() -> None:
    source = ("env car2d()\npred a = b\npred b = a\nconst x = y + 1\nconst y = x\n"
              "pred c = a\ntask t { spec achieve c }")
    diags = diagnostics(source)
    assert [d.code for d in diags] == ["E106", "E106"]
    assert "'a' -> 'b' -> 'a'" in diags[0].message
    assert "'x' -> 'y' -> 'x'" in diags[1].message


def test_several_rules_for_one_target_compose() -> None:
    source = ("env car2d()\npred g = reach((1, 1), 1)\ntask t { spec achieve g\n"
              "update_pred g shift (1, 0) update_pred g shift (0, 1) update_pred g scale 2 }")
    assert codes(source) == []


def test_all_errors_reported_and_sorted() -> None:
    source = ("learn { seed = -1 }\ntest 0..2\ntrain 0..3\n"
              "task t { spec achieve nope }\nenv car2d(noise = -1)")
    with pytest.raises(SpecError) as info:
        check_source(source)
    diags = info.value.diagnostics
    assert [d.code for d in diags] == ["E703", "E414", "E103", "E505"]
    assert [d.span.line for d in diags] == [1, 2, 4, 5]


def test_spans_point_at_the_offending_node() -> None:
    (diag,) = diagnostics("env car2d()\ntask t {\n  spec achieve reach((1, 1), -2)\n}")
    assert (diag.code, diag.span.line, diag.span.column, diag.span.end_column) == \
        ("E304", 3, 30, 32)


# --------------------------------------------------------------------------- graph helpers


def test_scc_order_is_dependencies_first() -> None:
    edges = {"a": ["b"], "b": ["c"], "c": [], "d": ["d"], "e": ["f"], "f": ["e"]}
    comps = strongly_connected_components(list(edges), edges)
    flat = [n for comp in comps for n in comp]
    assert flat.index("c") < flat.index("b") < flat.index("a")
    assert sorted(map(sorted, comps)) == [["a"], ["b"], ["c"], ["d"], ["e", "f"]]
    assert find_cycle("e", ["e", "f"], edges) == ["e", "f", "e"]
    assert find_cycle("d", ["d"], edges) == ["d", "d"]


def test_long_definition_chains_do_not_recurse() -> None:
    lines = ["env car2d()", "const c0 = 1"] + [f"const c{i} = c{i - 1} + 1" for i in range(1, 3000)]
    lines.append("task t { spec achieve reach((0, 0), c2999) }")
    assert codes("\n".join(lines)) == []


# --------------------------------------------------------------------------- totality

_ATOMS = ["1", "-2.5", "1e999", "x", "g", "g[1]", "h", "pi", "true", '"s"', "(1, 2)",
          "(1, 2, 3)", "box((0, 0), (1, 1))", "ball((0, 0), 1)", "reach((1, 1))",
          "center(g)", "normal((0, 0), 1)", "uniform(g)", "sqrt(-1)", "leg"]


@st.composite
def exprs(draw, depth: int = 0):
    if depth > 2 or draw(st.booleans()):
        return draw(st.sampled_from(_ATOMS))
    op = draw(st.sampled_from(["+", "-", "*", "/", "and", "or", "call", "tuple"]))
    a, b = draw(exprs(depth + 1)), draw(exprs(depth + 1))
    if op == "call":
        f = draw(st.sampled_from(["reach", "inside", "box", "ball", "center", "normal",
                                  "sqrt", "hold_angle", "above", "nosuch"]))
        return f"{f}({a}, {b})"
    if op == "tuple":
        return f"({a}, {b})"
    return f"({a} {op} {b})"


@settings(max_examples=150, deadline=None)
@given(exprs(), exprs(), st.sampled_from(["car2d()", "cartpole()", 'gym("X-v0")', "nope()"]))
def test_checker_is_total(e1: str, e2: str, env: str) -> None:
    source = (f"env {env}\nconst h = {e1}\npred g[j] = {e2}\nspec leg = achieve g[0]\n"
              f"task t {{ init {e1} spec achieve {e2}; leg update_pred g shift {e1} "
              f"update_init scale {e2} update_env length = {e1} }}\n"
              f"train {e1}..{e2}\ntest {e2}\nlearn {{ hidden = {e1} guard_features = {e2} }}")
    try:
        module = parse(source)
    except SpecError:
        return
    for diag in check_module(module):
        assert diag.code[0] == "E" and diag.message and not diag.message[0].isupper()
        assert not diag.message.endswith(".")
