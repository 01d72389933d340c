"""Issue 13: flat chains of any length, `always`, and the parser's hints."""

from __future__ import annotations

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax.format import format_source
from spectrl_dsl.syntax.parser import parse

HEAD = "env car2d()\npred a = reach((1, 1), 1)\npred b = reach((2, 2), 1)\n"


def task_spec(text: str) -> ast.Spec:
    return parse(HEAD + f"task t {{ spec {text} }}\n").find(ast.TaskDecl)[0].spec


@pytest.mark.parametrize("sep, cls", [("; ", ast.Sequence), (" or ", ast.Choice)])
def test_issue13_flat_chains_of_ten_thousand_parse_left_nested(sep, cls):
    spec = task_spec(sep.join(["achieve a", "achieve b"] * 5000))
    parts = ast.chain(spec, cls)
    assert len(parts) == 10_000 and parts[0] == ast.Achieve(ast.Name("a"))
    assert isinstance(spec, cls) and isinstance(spec.left, cls)  # ((a; b); a); ...
    assert not isinstance(spec.right, cls)


@pytest.mark.parametrize("op, cls", [("and", ast.And), ("or", ast.Or)])
def test_issue13_flat_predicate_chains_parse(op, cls):
    text = f" {op} ".join(["a"] * 10_000)
    pred = parse(HEAD + f"pred p = {text}\n").find(ast.PredDef)[-1].value
    assert len(ast.chain(pred, cls)) == 10_000


def test_issue13_chains_nest_as_before():
    assert task_spec("achieve a; achieve b; achieve a") == ast.Sequence(
        ast.Sequence(ast.Achieve(ast.Name("a")), ast.Achieve(ast.Name("b"))),
        ast.Achieve(ast.Name("a")))
    assert task_spec("achieve a; (achieve b; achieve a)") == ast.Sequence(
        ast.Achieve(ast.Name("a")),
        ast.Sequence(ast.Achieve(ast.Name("b")), ast.Achieve(ast.Name("a"))))
    spec = task_spec("achieve a or achieve b; achieve a")
    assert isinstance(spec, ast.Choice) and isinstance(spec.right, ast.Sequence)


def test_issue13_chain_spans_cover_their_operands():
    spec = task_spec("achieve a; achieve b; achieve a")
    assert (spec.span.column, spec.span.end_column) == (15, 46)
    assert (spec.left.span.column, spec.left.span.end_column) == (15, 35)


def test_issue13_long_chains_format_and_round_trip():
    text = HEAD + "task t {\n    spec " + "; ".join(["achieve a"] * 5000) + "\n}\n"
    once = format_source(text)
    assert format_source(once) == once
    assert len(ast.chain(parse(once).find(ast.TaskDecl)[0].spec, ast.Sequence)) == 5000


def test_issue13_always_parses_and_formats():
    spec = task_spec("always a; achieve b")
    assert spec == ast.Sequence(ast.Always(ast.Name("a")), ast.Achieve(ast.Name("b")))
    out = format_source(HEAD + "task t { spec always (a and b) ensuring a }\n")
    assert "spec always (a and b) ensuring a" in out


def test_issue13_always_is_a_reserved_word():
    with pytest.raises(SpecError) as info:
        parse("const always = 1\n")
    assert info.value.diagnostics[0].code == "E001"
    assert "reserved word" in info.value.diagnostics[0].help


def test_issue13_unclosed_bracket_note_only_when_never_closed():
    with pytest.raises(SpecError) as info:
        parse(HEAD + "task t {\n  spec achieve a ensuring a and b\n}\n")
    d = info.value.diagnostics[0]
    assert not d.notes and "ensuring (a and ...)" in d.help
    with pytest.raises(SpecError) as info:
        parse(HEAD + "pred c = reach((1, 1), 1\ntask t { spec achieve c }\n")
    assert info.value.diagnostics[0].notes == (
        "the bracket '(' opened at 4:15 is not closed (a ')' is missing)",)


def test_issue13_deep_nesting_is_still_refused():
    with pytest.raises(SpecError) as info:
        parse("const x = " + "(" * 101 + "1" + ")" * 101 + "\n")
    assert info.value.diagnostics[0].code == "E006"
