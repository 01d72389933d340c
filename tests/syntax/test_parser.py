"""The grammar and the parser: every rule alias, precedence, spans, optional parts, errors."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from spectrl_dsl.diagnostics import Span, SpecError
from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax.ast import (Achieve, And, Arg, BinOp, Call, Choice, ConstDef, EnvDecl,
                                    EnvUpdate, Ensuring, Index, InitItem, InitTransform,
                                    InstanceRange, LearnDecl, Name, Neg, Number, Or, PredDef,
                                    PredRewrite, PredTransform, RegionDef, RepeatCount,
                                    RepeatRange, Sequence, Setting, SpecDef, SpecItem, SpecRef,
                                    String, TaskDecl, TestDecl, TrainDecl, Tuple)
from spectrl_dsl.syntax.parser import (MAX_NESTING, RESERVED_WORDS, get_parser, grammar_text,
                                       parse)

ROOT = Path(__file__).resolve().parents[2]


def n(value):
    return Number(value)


def nm(ident):
    return Name(ident)


def decl(source: str):
    """The single declaration of ``source``."""
    module = parse(source)
    assert len(module.decls) == 1, module
    return module.decls[0]


def expr(source: str):
    """The expression ``source`` (parsed as a const's value)."""
    return decl(f"const x = {source}").value


def spec(source: str):
    """The specification ``source`` (parsed as a named spec's body)."""
    return decl(f"spec s = {source}").body


def item(source: str):
    """The single item of a task whose body is ``source``."""
    task = decl(f"task t {{ {source} }}")
    assert len(task.items) == 1, task
    return task.items[0]


def error(source: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        parse(source, "bad.spec")
    return info.value


# --------------------------------------------------------------------------- declarations


def test_module_keeps_declarations_in_source_order():
    module = parse("const a = 1\npred p = true\nconst b = 2\n")
    assert module == ast.Module((ConstDef("a", n(1)), PredDef("p", (), nm("true")),
                                 ConstDef("b", n(2))))


def test_empty_module_and_comment_only_module():
    assert parse("") == ast.Module(())
    assert parse("# nothing here\n\n   # still nothing\n") == ast.Module(())


def test_env_decl_with_keyword_and_positional_args():
    assert decl("env car2d(noise = 0.05)") == EnvDecl("car2d", (Arg("noise", n(0.05)),))
    assert decl('env gym("Pendulum-v1", g = 9.81)') == EnvDecl(
        "gym", (Arg(None, String("Pendulum-v1")), Arg("g", n(9.81))))


def test_env_decl_args_are_optional():
    assert decl("env cartpole") == EnvDecl("cartpole", ())
    assert decl("env cartpole()") == EnvDecl("cartpole", ())


def test_const_region_pred_spec_definitions():
    assert decl("const h = 8") == ConstDef("h", n(8))
    assert decl("region obs = box((4, 4), (6, 6))") == RegionDef(
        "obs", (), Call("box", (Arg(None, Tuple((n(4), n(4)))), Arg(None, Tuple((n(6), n(6)))))))
    assert decl("region lane[k, m] = ball((k, m), 1)") == RegionDef(
        "lane", ("k", "m"), Call("ball", (Arg(None, Tuple((nm("k"), nm("m")))), Arg(None, n(1)))))
    assert decl("pred goal = reach((5, 0), 1)") == PredDef(
        "goal", (), Call("reach", (Arg(None, Tuple((n(5), n(0)))), Arg(None, n(1)))))
    assert decl("pred source[j] = inside(r[j])") == PredDef(
        "source", ("j",), Call("inside", (Arg(None, Index("r", (nm("j"),))),)))
    assert decl("spec leg[k] = achieve g[k]; achieve goal") == SpecDef(
        "leg", ("k",), Sequence(Achieve(Index("g", (nm("k"),))), Achieve(nm("goal"))))


def test_pred_without_params_and_call_without_args():
    assert decl("pred p = f()") == PredDef("p", (), Call("f", ()))


def test_task_items_every_kind():
    task = decl("""
        task tower {
            init normal(center(source[h]), 0.3, trunc = 1)
            spec achieve target[0]
            update_pred source[j] -> source[j - 1]
            update_pred goal shift (0.5, 0)
            update_pred goal scale 1.1
            update_init shift (0, -2)
            update_init scale 2
            update_env length += 0.4
            update_env length -= 1
            update_env m *= 2
            update_env m = 2 * m - 0.1
        }""")
    assert task.name == "tower"
    assert task.items == (
        InitItem(Call("normal", (Arg(None, Call("center", (Arg(None, Index("source", (nm("h"),))),))),
                                 Arg(None, n(0.3)), Arg("trunc", n(1))))),
        SpecItem(Achieve(Index("target", (n(0),)))),
        PredRewrite("source", ("j",), Index("source", (BinOp("-", nm("j"), n(1)),))),
        PredTransform("goal", "shift", Tuple((n(0.5), n(0)))),
        PredTransform("goal", "scale", n(1.1)),
        InitTransform("shift", Tuple((n(0), n(-2)))),
        InitTransform("scale", n(2)),
        EnvUpdate("length", "+=", n(0.4)),
        EnvUpdate("length", "-=", n(1)),
        EnvUpdate("m", "*=", n(2)),
        EnvUpdate("m", "=", BinOp("-", BinOp("*", n(2), nm("m")), n(0.1))),
    )
    assert task.init == task.items[0]
    assert task.spec == Achieve(Index("target", (n(0),)))
    assert task.updates == task.items[2:]


def test_empty_task_and_empty_learn():
    assert decl("task t {}") == TaskDecl("t", ())
    assert decl("learn { }") == LearnDecl(())


def test_learn_settings_need_no_separators():
    assert decl("learn { degree = 1 directions = 30\n hidden = (30, 30) }") == LearnDecl((
        Setting("degree", n(1)), Setting("directions", n(30)),
        Setting("hidden", Tuple((n(30), n(30))))))


# --------------------------------------------------------------------------- instance ranges


@pytest.mark.parametrize("text, ranges", [
    ("3", (InstanceRange(n(3), None, False),)),
    ("0..3", (InstanceRange(n(0), n(3), False),)),
    ("8..", (InstanceRange(n(8), None, True),)),
    ("0, 2, 4..6", (InstanceRange(n(0), None), InstanceRange(n(2), None),
                    InstanceRange(n(4), n(6)))),
    ("1..2, 5..", (InstanceRange(n(1), n(2)), InstanceRange(n(5), None, True))),
    ("4.., 9", (InstanceRange(n(4), None, True), InstanceRange(n(9), None))),
    ("n - 1..2 * n", (InstanceRange(BinOp("-", nm("n"), n(1)), BinOp("*", n(2), nm("n"))),)),
    ("1.5..3", (InstanceRange(n(1.5), n(3)),)),
])
def test_instance_ranges(text, ranges):
    assert decl(f"train {text}") == TrainDecl(ranges)
    assert decl(f"test {text}") == TestDecl(ranges)


def test_open_flag_distinguishes_open_range_from_single_instance():
    single, open_ = decl("test 4, 4..").ranges
    assert single != open_
    assert (single.stop, single.open) == (None, False)
    assert (open_.stop, open_.open) == (None, True)


# --------------------------------------------------------------------------- specifications


def test_every_spec_form():
    assert spec("achieve p") == Achieve(nm("p"))
    assert spec("achieve (p or q)") == Achieve(Or(nm("p"), nm("q")))
    assert spec("achieve p ensuring avoid(o)") == Ensuring(
        Achieve(nm("p")), Call("avoid", (Arg(None, nm("o")),)))
    assert spec("achieve p; achieve q") == Sequence(Achieve(nm("p")), Achieve(nm("q")))
    assert spec("achieve p or achieve q") == Choice(Achieve(nm("p")), Achieve(nm("q")))
    assert spec("(achieve p)") == Achieve(nm("p"))
    assert spec("leg") == SpecRef("leg", ())
    assert spec("leg[k + 1, 2]") == SpecRef("leg", (BinOp("+", nm("k"), n(1)), n(2)))


def test_repeat_forms():
    assert spec("repeat 3 { achieve p }") == RepeatCount(n(3), Achieve(nm("p")))
    assert spec("repeat n + 1 { leg; leg }") == RepeatCount(
        BinOp("+", nm("n"), n(1)), Sequence(SpecRef("leg", ()), SpecRef("leg", ())))
    assert spec("repeat k in 0..h - 1 { achieve g[k] }") == RepeatRange(
        "k", n(0), BinOp("-", nm("h"), n(1)), Achieve(Index("g", (nm("k"),))))
    assert spec("repeat k in a..b { repeat 2 { leg[k] } }") == RepeatRange(
        "k", nm("a"), nm("b"), RepeatCount(n(2), SpecRef("leg", (nm("k"),))))


A, B, C = (Achieve(nm(x)) for x in "abc")


@pytest.mark.parametrize("text, tree", [
    # sequence binds tighter than choice, choice tighter than ensuring
    ("achieve a; achieve b or achieve c", Choice(Sequence(A, B), C)),
    ("achieve a or achieve b; achieve c", Choice(A, Sequence(B, C))),
    ("achieve a or achieve b ensuring c", Ensuring(Choice(A, B), nm("c"))),
    ("achieve a; achieve b ensuring c", Ensuring(Sequence(A, B), nm("c"))),
    # all three associate to the left
    ("achieve a; achieve b; achieve c", Sequence(Sequence(A, B), C)),
    ("achieve a or achieve b or achieve c", Choice(Choice(A, B), C)),
    ("achieve a ensuring b ensuring c", Ensuring(Ensuring(A, nm("b")), nm("c"))),
    # parentheses override
    ("(achieve a or achieve b); achieve c", Sequence(Choice(A, B), C)),
    ("achieve a; (achieve b; achieve c)", Sequence(A, Sequence(B, C))),
    ("achieve a; (achieve b ensuring c)", Sequence(A, Ensuring(B, nm("c")))),
])
def test_spec_precedence_and_associativity(text, tree):
    assert spec(text) == tree


def test_achieve_takes_an_atom():
    # `achieve p or q` is a choice whose right side must be a spec: q is a spec reference
    assert spec("achieve p or q") == Choice(Achieve(nm("p")), SpecRef("q", ()))
    assert error("spec s = achieve p and q").diagnostics[0].code == "E001"


# --------------------------------------------------------------------------- expressions


@pytest.mark.parametrize("text, tree", [
    ("a or b and c", Or(nm("a"), And(nm("b"), nm("c")))),
    ("a and b or c", Or(And(nm("a"), nm("b")), nm("c"))),
    ("a and b + c", And(nm("a"), BinOp("+", nm("b"), nm("c")))),
    ("a + b * c", BinOp("+", nm("a"), BinOp("*", nm("b"), nm("c")))),
    ("a * b + c", BinOp("+", BinOp("*", nm("a"), nm("b")), nm("c"))),
    ("a - b - c", BinOp("-", BinOp("-", nm("a"), nm("b")), nm("c"))),
    ("a - (b - c)", BinOp("-", nm("a"), BinOp("-", nm("b"), nm("c")))),
    ("a / b / c", BinOp("/", BinOp("/", nm("a"), nm("b")), nm("c"))),
    ("a / b * c", BinOp("*", BinOp("/", nm("a"), nm("b")), nm("c"))),
    ("a or b or c", Or(Or(nm("a"), nm("b")), nm("c"))),
    ("a and b and c", And(And(nm("a"), nm("b")), nm("c"))),
    ("-a * b", BinOp("*", Neg(nm("a")), nm("b"))),
    ("-(a * b)", Neg(BinOp("*", nm("a"), nm("b")))),
    ("--a", Neg(Neg(nm("a")))),
    ("(a + b) * c", BinOp("*", BinOp("+", nm("a"), nm("b")), nm("c"))),
])
def test_expression_precedence_and_associativity(text, tree):
    assert expr(text) == tree


def test_atoms():
    assert expr('"CartPole-v1"') == String("CartPole-v1")
    assert expr('"a # not a comment"') == String("a # not a comment")
    assert expr("x") == nm("x")
    assert expr("f[1, j]") == Index("f", (n(1), nm("j")))
    assert expr("f(1, eps = 2)") == Call("f", (Arg(None, n(1)), Arg("eps", n(2))))
    assert expr("(1, 2, 3)") == Tuple((n(1), n(2), n(3)))
    assert expr("((1))") == n(1)
    assert expr("(a or b, c)") == Tuple((Or(nm("a"), nm("b")), nm("c")))


@pytest.mark.parametrize("text, value", [
    ("-2", -2), ("-2.5", -2.5), ("- 2", -2), ("-(2)", -2), ("- -2", 2), ("-(-(3))", 3),
    ("-1e3", -1000.0),
])
def test_negative_literals_fold_into_numbers(text, value):
    tree = expr(text)
    assert isinstance(tree, Number)
    assert tree.value == value and type(tree.value) is type(value)


def test_unary_minus_of_a_non_literal_stays_neg():
    assert expr("-h") == Neg(nm("h"))
    assert expr("-(h + 1)") == Neg(BinOp("+", nm("h"), n(1)))
    assert expr("a - -2") == BinOp("-", nm("a"), n(-2))
    assert expr("a * -h") == BinOp("*", nm("a"), Neg(nm("h")))
    assert expr("-2 * a") == BinOp("*", n(-2), nm("a"))


@pytest.mark.parametrize("text, value, kind", [
    ("2", 2, int), ("007", 7, int), ("123456789012345678901234567890",
                                     123456789012345678901234567890, int),
    ("2.0", 2.0, float), ("0.5", 0.5, float), ("1e3", 1000.0, float), ("1E-3", 0.001, float),
    ("2.5e+2", 250.0, float), ("1e-05", 1e-05, float),
])
def test_int_and_float_literals(text, value, kind):
    tree = expr(text)
    assert tree == Number(value)
    assert type(tree.value) is kind


def test_true_is_an_ordinary_name():
    assert decl("pred p = true").value == nm("true")


# --------------------------------------------------------------------------- spans


def test_spans_of_names_and_numbers_come_from_their_tokens():
    d = decl("const x = alpha + 12")
    assert d.span == Span(1, 1, 1, 21)
    assert d.value.left.span == Span(1, 11, 1, 16)
    assert d.value.right.span == Span(1, 19, 1, 21)
    assert d.value.span == Span(1, 11, 1, 21)


def test_spans_of_calls_and_args():
    d = decl("pred p =\n  reach((5, 0),\n        eps = 1)")
    call = d.value
    assert call.span == Span(2, 3, 3, 17)
    assert call.args[0].span == Span(2, 9, 2, 15)
    assert call.args[1].span == Span(3, 9, 3, 16)
    assert call.args[1].value.span == Span(3, 15, 3, 16)
    assert d.span == Span(1, 1, 3, 17)


def test_spans_of_spec_operators():
    body = decl("spec s = achieve a; achieve bb or leg[2]").body
    assert body.span == Span(1, 10, 1, 41)          # the choice: whole spec
    assert body.left.span == Span(1, 10, 1, 31)     # the sequence
    assert body.left.right.span == Span(1, 21, 1, 31)
    assert body.left.right.pred.span == Span(1, 29, 1, 31)
    assert body.right.span == Span(1, 35, 1, 41)    # leg[2]


def test_spans_of_negative_literals_cover_the_sign():
    value = decl("const x = -  5").value
    assert value == n(-5) and value.span == Span(1, 11, 1, 15)


def test_spans_of_block_items_and_task():
    task = decl("task t {\n    init uniform(r)\n    spec achieve g\n}")
    assert task.span == Span(1, 1, 4, 2)
    assert task.items[0].span == Span(2, 5, 2, 20)
    assert task.items[1].span == Span(3, 5, 3, 19)


# --------------------------------------------------------------------------- reserved words


def test_reserved_words_are_the_keywords_of_the_grammar():
    keywords = {w for w in re.findall(r'"([A-Za-z_]+)"', grammar_text())}
    assert keywords == RESERVED_WORDS
    assert RESERVED_WORDS == set(
        "env const region pred spec task init update_pred update_init update_env shift scale "
        "train test learn achieve always ensuring or and repeat in".split())


@pytest.mark.parametrize("word", sorted(RESERVED_WORDS))
@pytest.mark.parametrize("template", [
    "const {w} = 1", "pred {w} = true", "pred p[{w}] = true", "env {w}",
    "const x = f({w} = 1)", "task t {{ update_env {w} += 1 }}", "learn {{ {w} = 1 }}",
    "spec s = repeat {w} in 0..2 {{ achieve p }}",
])
def test_reserved_words_are_not_names(word, template):
    err = error(template.format(w=word))
    first = err.diagnostics[0]
    assert first.code == "E001"
    assert word in first.message


def test_reserved_word_diagnostic_explains():
    err = error("const region = 1")
    (d,) = err.diagnostics
    assert d.message == "unexpected keyword 'region'"
    assert d.span == Span(1, 7, 1, 13)
    assert "reserved word" in d.help


def test_names_that_merely_start_with_a_keyword_are_fine():
    assert decl("const environment = inside") == ConstDef("environment", nm("inside"))
    assert decl("const spec_x = or_else") == ConstDef("spec_x", nm("or_else"))


# --------------------------------------------------------------------------- syntax errors


def test_syntax_error_codes_and_positions():
    e1 = error("const x = 1 2").diagnostics[0]
    assert (e1.code, e1.span.line, e1.span.column) == ("E001", 1, 13)
    assert e1.message == "unexpected number '2'"
    e2 = error("const x = 1\nconst y = $").diagnostics[0]
    assert (e2.code, e2.span.line, e2.span.column) == ("E002", 2, 11)
    e2s = error('const x = "abc\n"').diagnostics[0]
    assert e2s.code == "E002" and "same line" in e2s.help
    e3 = error("pred p = a and").diagnostics[0]
    assert (e3.code, e3.span.line) == ("E003", 1)


def test_nesting_limit():
    ok = "(" * MAX_NESTING + "1" + ")" * MAX_NESTING
    assert expr(ok) == n(1)
    err = error("const x = " + "(" * (MAX_NESTING + 1) + "1" + ")" * (MAX_NESTING + 1))
    assert err.diagnostics[0].code == "E006"


def test_rendered_syntax_error_format():
    text = error("const x = 1 2").render()
    assert re.match(r"^bad\.spec:1:13: error\[E001\]: unexpected number '2'$",
                    text.splitlines()[0])


# --------------------------------------------------------------------------- parser construction


def test_parser_is_strict_lalr_with_positions():
    parser = get_parser()
    assert parser.options.parser == "lalr"
    assert parser.options.strict is True
    assert parser.options.lexer == "basic"
    assert parser.options.propagate_positions is True
    assert get_parser() is parser  # built once


def test_grammar_aliases_are_ast_class_names():
    aliases = set(re.findall(r"->\s*([a-z_]+)", grammar_text()))
    rules = set(re.findall(r"^\??([a-z_]+):", grammar_text(), flags=re.M))
    lowered = {a.rstrip("_") for a in aliases | rules}
    classes = {re.sub(r"(?<!^)(?=[A-Z])", "_", c).lower() for c in dir(ast)
               if isinstance(getattr(ast, c), type) and issubclass(getattr(ast, c), ast.Node)}
    # every AST class is produced by a rule of the same (snake_case) name, except the two
    # that gather several aliases: BinOp (add, sub, mul, div); Node is the base class
    assert classes - lowered == {"node", "bin_op"}
    assert {"keyword_arg", "positional_arg", "add", "sub", "mul", "div"} <= aliases


def test_grammar_text_is_the_checkout_grammar():
    text = grammar_text()
    assert text.strip()
    assert "start:" in text
    assert text == (ROOT / "grammar" / "spectrl.lark").read_text(encoding="utf-8")


def test_grammar_is_shipped_in_the_wheel():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    force = config["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert force["grammar/spectrl.lark"] == "spectrl_dsl/grammar/spectrl.lark"


def test_grammar_found_through_importlib_resources_when_installed(tmp_path):
    """Lay the package out as a wheel installs it (no checkout grammar/) and parse."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "spectrl_dsl", site / "spectrl_dsl",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (site / "spectrl_dsl" / "grammar").mkdir(exist_ok=True)
    shutil.copy(ROOT / "grammar" / "spectrl.lark", site / "spectrl_dsl" / "grammar")
    script = textwrap.dedent("""
        import spectrl_dsl.syntax.parser as p
        assert str(p.__file__).startswith(SITE), p.__file__
        assert not (p.Path(p.__file__).resolve().parents[2] / "grammar").exists()
        m = p.parse("const x = 1")
        print(len(p.grammar_text()) > 0, m.decls[0].name)
    """).replace("SITE", repr(str(site)))
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                            text=True, env={"PYTHONPATH": str(site), "PATH": ""}, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "x"]


@pytest.mark.parametrize("source, line, column", [
    ("const x =", 1, 10),
    ("const x =\n", 1, 10),
    ("const x =\r\n", 1, 10),
    ("const x =\n\n\n", 3, 1),
    # str.splitlines splits at these, Lark does not: the end stays on a real line
    ("# a\x1cb\x1dc\x1ed\x85e\u2028f\u2029g\nconst x =", 2, 10),
    ("const\fx =", 1, 10),
])
def test_unexpected_end_of_file_position(source, line, column):
    d = error(source).diagnostics[0]
    assert d.code == "E003"
    assert (d.span.line, d.span.column) == (line, column)
