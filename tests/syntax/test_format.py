"""The canonical formatter: goldens, comments, idempotence and the law parse(format(m)) == m."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax import format as format_mod
from spectrl_dsl.syntax.format import (Comment, format_decl, format_expr, format_module,
                                       format_source, format_spec, scan_comments)
from spectrl_dsl.syntax.parser import RESERVED_WORDS, parse

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.spec"))


def fmt(text: str) -> str:
    return format_source(textwrap.dedent(text))


def same_tree(a: ast.Node, b: ast.Node) -> bool:
    """Structural equality that also tells an int literal from a float (2 == 2.0 in Python)."""
    return a == b and repr(a) == repr(b)


def assert_canonical(text: str) -> str:
    """Format ``text``, check both laws, return the formatted text."""
    once = format_source(text)
    assert same_tree(parse(once), parse(text))
    assert format_source(once) == once
    return once


# --------------------------------------------------------------------------- goldens


def test_golden_messy_tower():
    messy = """\
        env   arm2link( l1=10,l2 = 10 )
        const h=8
        pred source[ j ]=inside(box((12,2*j),(14,2*j+2)))
        pred target[j] = inside(box((4, 2*j),
                   (6, (2*j) + 2)))
        task destack{ init  normal(center(source[h]),0.3)
        spec  achieve target[0];achieve source[h-1]
           update_pred  source[j]->source[j-1]
        update_pred target[j] -> target[j + 1]   update_init  shift (0,-2) }
        train 0..3   test 4..7
        """
    assert fmt(messy) == textwrap.dedent("""\
        env arm2link(l1 = 10, l2 = 10)

        const h = 8

        pred source[j] = inside(box((12, 2 * j), (14, 2 * j + 2)))
        pred target[j] = inside(box((4, 2 * j), (6, 2 * j + 2)))

        task destack {
            init normal(center(source[h]), 0.3)
            spec achieve target[0]; achieve source[h - 1]
            update_pred source[j] -> source[j - 1]
            update_pred target[j] -> target[j + 1]
            update_init shift (0, -2)
        }

        train 0..3
        test 4..7
        """)


def test_golden_parentheses_are_minimal_but_kept_where_needed():
    messy = """\
        const a = ((x + y)) * (z)
        const b = x - (y - z)
        const c = (x - y) - z
        const d = x / (y * z)
        const e = -(x + 1) * -2 - -3.5
        const f = (p and q) or (r and (s or t))
        const g = ((1, 2))
        const n = x - -h
        spec s1 = (achieve a or achieve b); achieve c
        spec s2 = (achieve a; achieve b) or (achieve c)
        spec s3 = (achieve a ensuring b); (achieve c ensuring (d and e))
        spec s4 = achieve (-2) ensuring (-h)
        spec s5 = repeat (n) { (leg[(k)]) } ; repeat k in (0)..(n-1) { achieve g[k] }
        """
    assert fmt(messy) == textwrap.dedent("""\
        const a = (x + y) * z
        const b = x - (y - z)
        const c = x - y - z
        const d = x / (y * z)
        const e = -(x + 1) * -2 - -3.5
        const f = p and q or r and (s or t)
        const g = (1, 2)
        const n = x - -h

        spec s1 = (achieve a or achieve b); achieve c
        spec s2 = achieve a; achieve b or achieve c
        spec s3 = (achieve a ensuring b); (achieve c ensuring (d and e))
        spec s4 = achieve (-2) ensuring (-h)
        spec s5 = repeat n { leg[k] }; repeat k in 0..n - 1 { achieve g[k] }
        """)


def test_golden_numbers_strings_and_blocks():
    messy = """\
        env gym( "Pendulum-v1",g=9.81 )
        env car2d()
        const i = 007
        const f = 2.0
        const e = 1E-5
        const big = 1e16
        learn {degree=1 directions = 30 hidden=(30,30)}
        learn {}
        task empty {}
        test 8.., 2,3..4
        """
    assert fmt(messy) == textwrap.dedent("""\
        env gym("Pendulum-v1", g = 9.81)
        env car2d

        const i = 7
        const f = 2.0
        const e = 1e-05
        const big = 1e+16

        learn {
            degree = 1
            directions = 30
            hidden = (30, 30)
        }

        learn {
        }

        task empty {
        }

        test 8.., 2, 3..4
        """)


def test_golden_env_updates_and_transforms():
    assert fmt("task t { update_env m=2*m-0.1 update_env l+=0.4 update_env k *= 2 "
               "update_env j -= 1 update_pred g shift (0.5,0) update_pred g scale 1.1 "
               "update_init scale 2 }") == textwrap.dedent("""\
        task t {
            update_env m = 2 * m - 0.1
            update_env l += 0.4
            update_env k *= 2
            update_env j -= 1
            update_pred g shift (0.5, 0)
            update_pred g scale 1.1
            update_init scale 2
        }
        """)


def test_empty_inputs():
    assert format_source("") == ""
    assert format_source("\n\n  \n") == ""
    assert format_source("# only a comment\n") == "# only a comment\n"


# --------------------------------------------------------------------------- comments


def test_comments_survive_in_place():
    messy = """\
        # Tower destacking (paper Fig. 1)

        env   arm2link(l1=10,l2 = 10)   # the arm
        const h=8
        pred source[j]=inside(r[j])  # sources
        # targets
        pred target[j] = inside(box((4, 2*j),
              # inner comment
              (6, 2*j + 2)))   # tail
        task destack {   # the task
            init  normal(center(source[h]), 0.3)
            # the spec

            spec  achieve target[0]
            update_pred  source[j] -> source[j - 1]  # down
            # last item comment
        } # end of task
        train 0..3
        learn { a = "#not a comment" # but this is
        }
        # end of file 1

        # end of file 2
        """
    out = fmt(messy)
    assert out == textwrap.dedent("""\
        # Tower destacking (paper Fig. 1)

        env arm2link(l1 = 10, l2 = 10)  # the arm

        const h = 8

        pred source[j] = inside(r[j])  # sources
        # targets
        # inner comment
        pred target[j] = inside(box((4, 2 * j), (6, 2 * j + 2)))  # tail

        task destack {  # the task
            init normal(center(source[h]), 0.3)
            # the spec

            spec achieve target[0]
            update_pred source[j] -> source[j - 1]  # down
            # last item comment
        }  # end of task

        train 0..3

        learn {
            a = "#not a comment"  # but this is
        }
        # end of file 1

        # end of file 2
        """)
    assert format_source(out) == out
    assert [c.text for c in scan_comments(out)] == [c.text for c in scan_comments(messy)]


def test_comment_between_same_group_declarations_keeps_its_blank_line():
    text = "pred a = true\n\n# the second family\npred b = true\n"
    assert format_source(text) == text
    assert format_source("pred a = true\n# b next\npred b = true\n") == \
        "pred a = true\n# b next\npred b = true\n"


def test_several_declarations_on_a_line_with_a_trailing_comment():
    out = format_source("const a = 1 const b = 2  # about b\n")
    assert out == "const a = 1\nconst b = 2  # about b\n"


def test_two_trailing_comments_of_one_header():
    out = format_source("task t  # one\n{  # two\n spec achieve g }\n")
    assert out == "# one\ntask t {  # two\n    spec achieve g\n}\n"
    assert format_source(out) == out


def test_comment_just_after_block_header_gets_no_blank_line():
    out = format_source("task t {\n\n   # first\n\n   spec achieve g\n}\n")
    assert out == "task t {\n    # first\n\n    spec achieve g\n}\n"
    assert format_source(out) == out


def test_comment_before_closing_brace_gets_no_blank_line_after():
    out = format_source("learn {\n  a = 1\n\n  # done\n\n}\n")
    assert out == "learn {\n    a = 1\n\n    # done\n}\n"
    assert format_source(out) == out


def test_scan_comments_skips_strings():
    comments = scan_comments('env gym("A#B")  # real\n  # own\nconst x = 1\n')
    assert comments == (
        Comment(1, 17, "# real", own_line=False, blank_before=False, blank_after=False),
        Comment(2, 3, "# own", own_line=True, blank_before=False, blank_after=False),
    )


def test_crlf_line_endings():
    text = "const a = 1  # one\r\n# two\r\nconst b = 2\r\n"
    assert format_source(text) == "const a = 1  # one\n# two\nconst b = 2\n"


def test_format_source_reports_syntax_errors():
    with pytest.raises(SpecError) as info:
        format_source("const = 1", "bad.spec")
    assert info.value.diagnostics[0].code == "E001"


def test_format_source_refuses_a_tree_too_deep_with_a_diagnostic(monkeypatch):
    deep = "const x = " + " - ".join(["a"] * 20000)
    with pytest.raises(SpecError) as info:
        format_source(deep)
    assert info.value.diagnostics[0].code == "E006"
    # whatever parses also formats from a shallow stack; from a deep one, E006 again
    longest = "const x = " + " - ".join(["a"] * 400)
    assert format_source(longest) == longest + "\n"

    def exhausted(*args):
        raise RecursionError

    monkeypatch.setattr(format_mod, "format_module", exhausted)
    with pytest.raises(SpecError) as info:
        format_source(longest)
    assert info.value.diagnostics[0].code == "E006"


def test_format_module_of_a_too_deep_tree_raises_recursion_error():
    tree = ast.Name("a")
    for _ in range(5000):
        tree = ast.BinOp("-", tree, ast.Name("b"))
    with pytest.raises(RecursionError):
        format_module(ast.Module((ast.ConstDef("x", tree),)))


# --------------------------------------------------------------------------- the printers


def test_format_expr_and_format_spec():
    e = ast.BinOp("-", ast.Name("a"), ast.BinOp("-", ast.Name("b"), ast.Number(-2)))
    assert format_expr(e) == "a - (b - -2)"
    assert format_expr(ast.Neg(ast.Neg(ast.Name("x")))) == "- -x"
    many = "const x = " + "-" * 300 + "h\n"
    assert format_source(many) == "const x = " + "- " * 299 + "-h\n"
    assert format_expr(ast.Number(float("inf"))) == "1e999"
    assert format_expr(ast.Number(float("-inf"))) == "-1e999"
    assert format_source("const x = 1e400 - -2e400\n") == "const x = 1e999 - -1e999\n"
    s = ast.Sequence(ast.Choice(ast.SpecRef("a", ()), ast.SpecRef("b", ())),
                     ast.Ensuring(ast.Achieve(ast.Or(ast.Name("p"), ast.Name("q"))),
                                  ast.Number(-1)))
    assert format_spec(s) == "(a or b); (achieve (p or q) ensuring (-1))"
    assert format_decl(ast.TaskDecl("t", (ast.InitTransform("shift", ast.Number(1)),))) == \
        "task t {\n    update_init shift 1\n}\n"


# --------------------------------------------------------------------------- examples


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_round_trip(path):
    text = path.read_text(encoding="utf-8")
    once = assert_canonical(text)
    assert [c.text for c in scan_comments(once)] == [c.text for c in scan_comments(text)]


# --------------------------------------------------------------------------- the law, on generated trees

names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True).filter(
    lambda s: s not in RESERVED_WORDS)
params = st.lists(names, min_size=1, max_size=3).map(tuple)
numbers = st.one_of(
    st.integers(min_value=-10**20, max_value=10**20),
    st.floats(allow_nan=False, allow_infinity=False),
).map(ast.Number)
strings = st.text(st.characters(blacklist_characters='"\n', blacklist_categories=("Cs",)),
                  max_size=8).map(ast.String)
# the instance index `i` (issue 13) is a name like any other to the parser and formatter
leaves = st.one_of(numbers, strings, names.map(ast.Name), st.just(ast.Name("i")))


def _extend(children):
    items = st.lists(children, min_size=1, max_size=3).map(tuple)
    args = st.lists(st.builds(ast.Arg, st.none() | names, children), max_size=3).map(tuple)
    return st.one_of(
        st.builds(ast.Index, names, items),
        st.builds(ast.Call, names, args),
        st.builds(ast.Tuple, st.lists(children, min_size=2, max_size=3).map(tuple)),
        # the parser folds `-<number>` into a Number: Neg(Number) never occurs
        st.builds(ast.Neg, children.filter(lambda e: not isinstance(e, ast.Number))),
        st.builds(ast.BinOp, st.sampled_from("+-*/"), children, children),
        st.builds(ast.And, children, children),
        st.builds(ast.Or, children, children),
    )


exprs = st.recursive(leaves, _extend, max_leaves=10)
indices = st.lists(exprs, min_size=1, max_size=2).map(tuple)


def _extend_spec(children):
    return st.one_of(
        st.builds(ast.Ensuring, children, exprs),
        st.builds(ast.Sequence, children, children),
        st.builds(ast.Choice, children, children),
        st.builds(ast.RepeatCount, exprs, children),
        st.builds(ast.RepeatRange, names, exprs, exprs, children),
    )


specs = st.recursive(
    st.one_of(st.builds(ast.Achieve, exprs), st.builds(ast.Always, exprs),
              st.builds(ast.SpecRef, names, st.just(())),
              st.builds(ast.SpecRef, names, indices)),
    _extend_spec, max_leaves=6)

ops = st.sampled_from(["shift", "scale"])
task_items = st.one_of(
    st.builds(ast.InitItem, exprs),
    st.builds(ast.SpecItem, specs),
    st.builds(ast.PredRewrite, names, params, exprs),
    st.builds(ast.PredTransform, names, ops, exprs),
    st.builds(ast.InitTransform, ops, exprs),
    st.builds(ast.EnvUpdate, names, st.sampled_from(["+=", "-=", "*=", "="]), exprs),
)
instance_ranges = st.lists(st.one_of(
    st.builds(ast.InstanceRange, exprs, st.none(), st.just(False)),
    st.builds(ast.InstanceRange, exprs, exprs, st.just(False)),
    st.builds(ast.InstanceRange, exprs, st.none(), st.just(True)),
), min_size=1, max_size=3).map(tuple)
maybe_params = st.just(()) | params

decls = st.one_of(
    st.builds(ast.EnvDecl, names, st.lists(st.builds(ast.Arg, st.none() | names, exprs),
                                           max_size=3).map(tuple)),
    st.builds(ast.ConstDef, names, exprs),
    st.builds(ast.RegionDef, names, maybe_params, exprs),
    st.builds(ast.PredDef, names, maybe_params, exprs),
    st.builds(ast.SpecDef, names, maybe_params, specs),
    st.builds(ast.TaskDecl, names, st.lists(task_items, max_size=4).map(tuple)),
    st.builds(ast.TrainDecl, instance_ranges),
    st.builds(ast.TestDecl, instance_ranges),
    st.builds(ast.LearnDecl, st.lists(st.builds(ast.Setting, names, exprs),
                                      max_size=3).map(tuple)),
)
modules = st.lists(decls, max_size=6).map(lambda ds: ast.Module(tuple(ds)))

LAW = settings(max_examples=200, deadline=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@LAW
@given(modules)
def test_parse_of_format_is_identity(module):
    text = format_module(module)
    reparsed = parse(text)
    assert same_tree(reparsed, module), text
    # canonical text is a fixed point, and the spans of the reparse place no comment wrongly
    assert format_module(reparsed, scan_comments(text)) == text


@LAW
@given(exprs)
def test_format_expr_reads_back(expr):
    assert same_tree(parse(f"const x = {format_expr(expr)}").decls[0].value, expr)


@LAW
@given(specs)
def test_format_spec_reads_back(spec):
    assert same_tree(parse(f"spec s = {format_spec(spec)}").decls[0].body, spec)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(modules, st.data())
def test_comments_survive_formatting_of_generated_modules(module, data):
    """Sprinkle own-line and trailing comments over the canonical text, reformat."""
    lines = format_module(module).split("\n")[:-1]  # not splitlines: strings may hold \x1e
    noisy, expected = [], []
    for k, line in enumerate(lines):
        if line and data.draw(st.booleans(), label=f"own {k}"):
            indent = line[: len(line) - len(line.lstrip())]
            noisy.append(f"{indent}# own {k}")
            expected.append(f"# own {k}")
        if line and data.draw(st.booleans(), label=f"trailing {k}"):
            line = f"{line}   # trailing {k} \"quoted\""
            expected.append(f"# trailing {k} \"quoted\"")
        noisy.append(line)
    if data.draw(st.booleans(), label="eof"):
        noisy.append("# eof")
        expected.append("# eof")
    text = "\n".join(noisy) + "\n"
    out = format_source(text)
    assert same_tree(parse(out), module)
    assert [c.text for c in scan_comments(out)] == expected
    assert format_source(out) == out
