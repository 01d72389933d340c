"""What a value of the builder is: a number (an ``Expr``), a vector (a tuple of them), a
region, a predicate, a distribution or a string; and how call arguments pair with
parameters.  ``_I`` is the instance index as an expression.
"""

from __future__ import annotations

from ..diagnostics import Span
from . import symbolic as sym
from .abort import _fail
from .symbolic import INSTANCE, Const, Var
from .terms import DNormal, DUniform, PAnd, PAtom, POr, PRef, PTrue, SBall, SBox

__all__ = ["_I", "_arg_keys", "_is_number", "_is_vector", "_is_pred", "_kind", "_vadd",
           "_respan"]

_I = Var(INSTANCE)


def _arg_keys(owner: str, names: list[str], args, closed: bool = True):
    """Pair each argument with its parameter name: positional ones in ``names`` order, keyword
    ones by name (with ``closed``, a name not in ``names`` is E605)."""
    k = 0
    for a in args:
        if a.name is None:
            if k >= len(names):
                _fail("E605", f"{owner} takes at most {len(names)} arguments", a.span)
            key = names[k]
            k += 1
        else:
            key = a.name
            if closed and key not in names:
                _fail("E605", f"{owner} has no parameter '{key}'", a.span)
        yield key, a


def _is_number(v) -> bool:
    return isinstance(v, (Const, sym.Sum, sym.Mul, sym.Div, sym.Pow, sym.Func, sym.Iterate,
                          Var))


def _is_vector(v) -> bool:
    return isinstance(v, tuple) and all(_is_number(x) for x in v)


def _is_pred(v) -> bool:
    return isinstance(v, (PAtom, PTrue, PAnd, POr, PRef))


def _kind(v) -> str:
    if _is_number(v):
        return "a number"
    if _is_vector(v):
        return f"a {len(v)}-vector"
    if isinstance(v, (SBox, SBall)):
        return "a region"
    if _is_pred(v):
        return "a predicate"
    if isinstance(v, (DUniform, DNormal)):
        return "a distribution"
    if isinstance(v, str):
        return "a string"
    return "a value of unknown kind"


def _vadd(a: tuple, b: tuple) -> tuple:
    return tuple(sym.add(x, y) for x, y in zip(a, b))


def _respan(value, span: Span):
    if isinstance(value, PRef) and value.span != span:
        return PRef(value.name, value.indices, value.shift, value.scale, value.body, span=span)
    return value
