"""Expressions in i: printing, closed forms against i-fold iteration, JSON."""

from __future__ import annotations

from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spectrl_dsl.ir import symbolic as sym
from spectrl_dsl.ir.symbolic import Const, Var

I = Var("i")


def test_printing_is_canonical():
    assert str(sym.add(Const(5), sym.mul(Const(Fraction(1, 2)), I))) == "5 + 0.5*i"
    assert str(sym.sub(Const(7), I)) == "7 - i"
    assert str(sym.add(sym.scale(I, Fraction(2, 5)), Const(Fraction(2, 5)))) == "0.4 + 0.4*i"
    assert str(sym.power(Const(Fraction(11, 10)), I)) == "1.1^i"
    assert str(sym.sub(I, I)) == "0"
    assert str(sym.scale(I, Fraction(1, 3))) == "1/3*i"


def test_literals_are_exact():
    assert sym.exact(0.4) == Fraction(2, 5)
    assert sym.exact(3) == 3


def _iterate(a, b, x0):
    step = sym.add(sym.scale(Var("x"), a), Const(b))
    return sym.make_iterate(("x",), (step,), (Const(x0),), I, 0)


_nums = st.fractions(min_value=-3, max_value=3, max_denominator=10)


@settings(max_examples=200, deadline=None)
@given(a=_nums, b=_nums, x0=_nums, n=st.integers(0, 40))
def test_affine_closed_form_equals_iteration(a, b, x0, n):
    it = _iterate(a, b, x0)
    assert it.closed is not None
    assert sym.evaluate(it, {"i": n}) == sym.evaluate(it, {"i": n}, "iterate")


def test_non_affine_rule_has_no_closed_form_and_iterates():
    it = sym.make_iterate(("m",), (sym.mul(Var("m"), Var("m")),), (Const(2),), I, 0)
    assert it.closed is None
    assert sym.evaluate(it, {"i": 4}) == 2 ** 16
    assert "iterate(m -> m*m; 2; i times)" == str(sym.closed_view(it))


def test_closed_view_substitutes_closed_forms():
    it = _iterate(1, -1, 7)
    assert str(sym.closed_view(it)) == "7 - i"
    it = _iterate(2, 1, 3)       # x -> 2x + 1 from 3: 4*2^i - 1
    assert str(sym.closed_view(it)) == "-1 + 4*2^i"
    assert sym.evaluate(it, {"i": 5}) == 4 * 32 - 1


def test_huge_powers_fall_back_to_floats_and_overflow_is_an_error():
    it = sym.make_iterate(("s",), (sym.scale(Var("s"), Fraction(11, 10)),), (Const(1),), I, 0)
    assert isinstance(sym.evaluate(it, {"i": 7000}), float)
    with pytest.raises(sym.SymbolicError):
        sym.evaluate(it, {"i": 10_000})
    with pytest.raises(sym.SymbolicError):
        sym.evaluate(sym.div(Const(1), I), {"i": 0})


@settings(max_examples=50, deadline=None)
@given(a=_nums, b=_nums, x0=_nums)
def test_json_round_trip(a, b, x0):
    e = sym.add(sym.func("sqrt", sym.add(I, Const(1))), _iterate(a, b, x0))
    assert sym.expr_from_json(sym.expr_to_json(e)) == e
