"""The recursive-descent fast path (``syntax/descent.py``) against Lark, the reference.

Whatever the fast path accepts, Lark accepts with the identical AST: same node types, same
fields, same value types (``1`` an int, ``1.0`` a float) and the same spans (compared here,
although AST equality ignores them).  What it does not accept it hands to Lark
(``Fallback``), so every syntax diagnostic is Lark's.  Inputs: every example and test spec,
hand-picked cases for positions (parentheses widen a parent's span, not the child's), the
formatter's hypothesis modules re-spaced at random, and the crash test's seeded mutants.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import random
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax.descent import Fallback, parse_fast
from spectrl_dsl.syntax.format import format_module
from spectrl_dsl.syntax.parser import MAX_NESTING, parse, parse_with_lark

ROOT = Path(__file__).resolve().parents[2]
SPECS = sorted([*ROOT.glob("examples/*.spec"), *ROOT.glob("tests/data/**/*.spec"),
                *ROOT.glob("benchmarks/**/*.spec")])


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


_format_tests = _load("_descent_format_tests", ROOT / "tests" / "syntax" / "test_format.py")
_crash_tests = _load("_descent_crash_tests", ROOT / "tests" / "test_crash.py")


def identical(a: object, b: object) -> str | None:
    """Where two ASTs differ, spans and value types included (None when identical)."""
    stack = [(a, b, "module")]
    while stack:
        x, y, where = stack.pop()
        if type(x) is not type(y):
            return f"{where}: {type(x).__name__} vs {type(y).__name__}"
        if isinstance(x, tuple):
            if len(x) != len(y):
                return f"{where}: {len(x)} vs {len(y)} items"
            stack.extend((p, q, f"{where}[{k}]") for k, (p, q) in enumerate(zip(x, y)))
        elif dataclasses.is_dataclass(x):
            stack.extend((getattr(x, f.name), getattr(y, f.name), f"{where}.{f.name}")
                         for f in dataclasses.fields(x))
            if vars(x).keys() != vars(y).keys():
                return f"{where}: attributes {list(vars(x))} vs {list(vars(y))}"
        elif x != y or repr(x) != repr(y):
            return f"{where}: {x!r} vs {y!r}"
    return None


def fast_or_none(text: str):
    try:
        return parse_fast(text, MAX_NESTING)
    except Fallback:
        return None


def assert_same_as_lark(text: str, *, must_be_fast: bool = False) -> None:
    fast = fast_or_none(text)
    try:
        reference = parse_with_lark(text)
    except SpecError as err:
        assert fast is None, f"the fast path accepts what Lark rejects " \
                             f"({err.diagnostics[0].message}):\n{text}"
        with pytest.raises(SpecError) as again:  # parse() gives Lark's diagnostic
            parse(text)
        assert again.value.diagnostics == err.diagnostics
        return
    if fast is None:
        assert not must_be_fast, f"the fast path refused a valid text:\n{text}"
        return
    difference = identical(fast, reference)
    assert difference is None, f"{difference}\n{text}"


@pytest.mark.parametrize("path", SPECS, ids=[str(p.relative_to(ROOT)) for p in SPECS])
def test_every_spec_file(path):
    assert_same_as_lark(path.read_text(encoding="utf-8"))


CASES = [
    "",
    "# only a comment",
    "env car2d",
    "env car2d()",
    "env gym(\"Pendulum-v1\", g = 9.81)",
    "const x = ((1) + (2)) * (-(3))",
    "const x = --2 - - -y / (z)",
    "const x = -(a + b) * -c",
    "const x = 1.5e-3 + 2E4 + 7 + 0.25",
    "const x = \u0663\u0664 + 1",  # Unicode digits are NUMBER in Lark too
    "const v = ((1, 2), (a), (-b, 3 * c))",
    "pred p = f((a), b = (c), d = e)",
    "pred p = (a) and (b) and c or (d or e) and f",
    "pred p = (a or b)",
    "pred q[j, k] = reach((j, k + 1), 0.5) and avoid(obs[j - 1, (k)])",
    "region r[j] = box((0, 2 * j), (1, 2 * j + 2))",
    "spec s = (achieve (p)) ; (a or b) ensuring (q)",
    "spec s = achieve p; achieve q or always r; t[1] ensuring u ensuring (v)",
    "spec s = repeat 3 { achieve p } ; repeat k in 0..(n - 1) { achieve g[k] }",
    "spec s = repeat n + 1 { (a) }",
    "spec s = ((a); (b)) or (c)",
    "train 0..5\ntest 6..",
    "train (0)..(5), (7).., 9, 2 * n\ntest 6.., 1",
    "train 0..5 test 6.. learn { directions = 30 rate = (0.02) }",
    "task t {\n init normal((0, 0), 0.3)\n spec achieve g\n update_pred g shift (0.5, 0)\n"
    " update_pred g scale 1.1\n update_pred s[j] -> s[j - 1]\n update_init shift (0, -2)\n"
    " update_env m += 0.1 update_env m -= (1) update_env m *= 2 update_env m = 2 * m\n}",
    "task t {}",
    "learn {}",
    "const a = \"a string\" pred b = c",
    "const x = 1\r\nconst y = 2\r\n",
    "const x =\t1\f\n\n   const y = 2 # trailing\n# last, no newline",
    "const x = f()",
    "const x = f(a)[1]",  # an error: indexing a call
    "const x = 1e5x",
    "const x = 0..5",
    "const x = (1,)",
    "const x = (1, 2",
    "const env = 1",
    "spec s = achieve (achieve p)",
    "spec s = achieve p and q",
    "train 0..",
    "train ..",
    "const x = a $ b",
    "const x = \"unterminated\nconst y = 2",
    "task t { spec achieve a }}",
    "const x = " + "(" * (MAX_NESTING + 1) + "1" + ")" * (MAX_NESTING + 1),
    "const x = " + "(" * MAX_NESTING + "1" + ")" * MAX_NESTING,
    "const x = " + "-" * 3000 + "1",  # deep without brackets: the fast path falls back
    "spec s = " + "; ".join(["achieve a"] * 500),
    "pred p = " + " or ".join(["a"] * 500),
]


@pytest.mark.parametrize("text", CASES)
def test_cases(text):
    assert_same_as_lark(text)


def test_valid_cases_take_the_fast_path():
    assert fast_or_none("const x = " + "(" * MAX_NESTING + "1" + ")" * MAX_NESTING) is not None
    assert fast_or_none(CASES[24]) is not None
    assert fast_or_none("const x = a $ b") is None
    assert fast_or_none("const x = " + "(" * (MAX_NESTING + 1) + "1"
                        + ")" * (MAX_NESTING + 1)) is None


def _respace(text: str, rng: random.Random) -> str:
    """Change the layout without changing the tokens: spaces become runs of spaces, tabs,
    newlines or comments; some parenthesised groups get one more pair of parentheses."""
    out = []
    for ch in text:
        if ch == " " and rng.random() < 0.3:
            out.append(rng.choice(["  ", "\t", "\n", " # c\n ", "\f", "\r\n"]))
        elif ch == "(" and rng.random() < 0.1:
            out.append("((")  # balanced below
            out.append("\0")
        else:
            out.append(ch)
    text = "".join(out)
    # every "((\0" opened one extra '(' that must close with its group's ')'
    result, extra = [], []
    depth = 0
    for ch in text:
        if ch == "\0":
            extra.append(depth)
            continue
        if ch == "(":
            depth += 1
        elif ch == ")":
            if extra and extra[-1] == depth:  # closing the inner group: close the extra too
                extra.pop()
                result.append(")")
                depth -= 1
            depth -= 1
        result.append(ch)
    return "".join(result)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(_format_tests.modules, st.integers(0, 2**32 - 1))
def test_generated_modules(module, seed):
    text = format_module(module)
    assert_same_as_lark(text, must_be_fast=True)
    assert_same_as_lark(_respace(text, random.Random(seed)))


def test_crash_test_mutants():
    rng = random.Random(20261216)
    for name, text in _crash_tests.samples():
        for _ in range(60):
            data = _crash_tests.mutate(rng, text)
            try:
                mutant = data.decode("utf-8")
            except UnicodeDecodeError:
                continue
            assert_same_as_lark(mutant)
