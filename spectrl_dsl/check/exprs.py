"""Expressions: the kind and, when constant, the value of every expression node.

Numbers (out of range: E301), names and family members, tuples, unary minus and
arithmetic (kinds E2xx, division by zero and overflow E302/E303), ``and`` / ``or``
chains of predicates (E211), and where a predicate is expected (E201, E202).  Calls of
built-in functions are ``calls.CallsMixin``'s.  Every node is visited once; an error
makes the expression's kind ``error``, which every context accepts silently.
"""

from __future__ import annotations

import math
from typing import Callable

from .. import catalog
from ..syntax import ast
from . import kinds as K
from .calls import CallsMixin
from .common import (_ERR, INSTANCE_NAME, Scope, _arith, _neg, _Result, finite, fmt, is_int,
                     plural)
from .help_texts import INSTANCE_HELP, _pred_help, _ref_name
from .kinds import ERROR, NUMBER, SPEC, STRING, Kind
from .names import FUNCTIONS

__all__ = ["ExprMixin"]


class ExprMixin:
    """The checker's expressions (part of ``_Checker``)."""

    def expr(self, node: ast.Node, scope: Scope, role: str | None = None) -> _Result:
        """Kind and (when constant) value of an expression; reports its errors."""
        kind = type(node)
        if kind in _ROLE_TYPES:  # Name and Index: the role picks the message for unknowns
            return _EXPR_METHODS[kind](self, node, scope, role)
        return _EXPR_METHODS.get(kind, ExprMixin.expr_other)(self, node, scope)

    def expr_other(self, node: ast.Node, scope: Scope) -> _Result:  # pragma: no cover
        return _ERR

    def expr_number(self, node: ast.Number, scope: Scope) -> _Result:
        try:
            value = float(node.value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            self.error("E301", "number is out of range", node.span,
                       help="numbers must be finite, at most about 1.8e308 in magnitude")
            return _Result(NUMBER)
        return _Result(NUMBER, value)

    def expr_string(self, node: ast.String, scope: Scope) -> _Result:
        return _Result(STRING)

    def expr_name(self, node: ast.Name, scope: Scope, role: str | None = None) -> _Result:
        name = node.id
        if name in scope:
            return _Result(NUMBER)
        if name in self.defs:
            info = self.defs[name]
            if info.params:
                n = len(info.params)
                self.error("E204", f"'{name}' is {info.describe()} and needs "
                           f"{plural(n, 'index') if n > 1 else 'an index'}", node.span,
                           help=f"write '{name}[{', '.join(info.params)}]' with the "
                                f"{'indices' if n > 1 else 'index'} you mean")
                return _ERR
            if info.sort == "spec":
                return _Result(SPEC)
            return _Result(info.kind or ERROR, info.value)
        if name in catalog.MATH_CONSTANTS:
            return _Result(NUMBER, float(catalog.MATH_CONSTANTS[name]))
        if name in catalog.BUILTIN_PREDICATE_NAMES:
            return _Result(Kind("pred", None, frozenset({name}), True))
        if name in FUNCTIONS:
            self.error("E213", f"'{name}' is {FUNCTIONS[name][0]}; call it", node.span,
                       help=f"write '{name}(...)'")
            return _ERR
        if name == INSTANCE_NAME:
            if self.no_instance is None:
                return _Result(NUMBER)  # symbolic: no value known here
            self.error("E109", f"the instance index '{name}' cannot be used in "
                       f"{self.no_instance}", node.span,
                       help=INSTANCE_HELP.get(self.no_instance))
            return _ERR
        self.unknown(name, node.span, scope, role)
        return _ERR

    def index_values(self, indices: tuple, scope: Scope) -> None:
        for index in indices:
            result = self.expr(index, scope)
            if not K.accepts("number", result.kind):
                self.error("E201", f"a family index must be a number, found "
                           f"{K.describe(result.kind)}", index.span)
            elif isinstance(result.value, float) and not is_int(result.value):
                self.error("E306", f"a family index must be an integer, found "
                           f"{fmt(result.value)}", index.span)
            elif isinstance(result.value, float) and result.value < 0:
                self.error("E308", f"a family index must be >= 0, found {fmt(result.value)}",
                           index.span, help="family members are numbered from 0")

    def expr_index(self, node: ast.Index, scope: Scope, role: str | None = None) -> _Result:
        self.index_values(node.indices, scope)
        info = self.lookup_family(node.name, len(node.indices), node.span, scope, role)
        if info is None:
            return _ERR
        if info.sort == "spec":
            return _Result(SPEC)
        return _Result(info.kind or ERROR)

    def expr_tuple(self, node: ast.Tuple, scope: Scope) -> _Result:
        values: list[float] = []
        ok = True
        for item in node.items:
            result = self.expr(item, scope)
            if result.kind.is_error:
                ok = False
            elif result.kind.tag != "number":
                self.error("E201", f"the components of a vector must be numbers, found "
                           f"{K.describe(result.kind)}", item.span)
                ok = False
            elif isinstance(result.value, float) and values is not None:
                values.append(result.value)
            else:
                values = None  # type: ignore[assignment]
        if not ok:
            return _ERR
        return _Result(K.vector(len(node.items)), tuple(values) if values is not None else None)

    def expr_neg(self, node: ast.Neg, scope: Scope) -> _Result:
        result = self.expr(node.operand, scope)
        if result.kind.is_error:
            return _ERR
        if result.kind.tag not in ("number", "vector"):
            self.error("E211", f"cannot negate {K.describe(result.kind)}", node.span,
                       help="only numbers and vectors have a negation")
            return _ERR
        return _Result(result.kind, _neg(result.value))

    def expr_binop(self, node: ast.BinOp, scope: Scope) -> _Result:
        left = self.expr(node.left, scope)
        right = self.expr(node.right, scope)
        if left.kind.is_error or right.kind.is_error:
            return _ERR
        lt, rt = left.kind.tag, right.kind.tag
        verb = {"+": "add", "-": "subtract", "*": "multiply", "/": "divide"}[node.op]
        kind: Kind | None = None
        if lt == rt == "number":
            kind = NUMBER
        elif node.op in "+-" and lt == rt == "vector":
            if left.kind.dim != right.kind.dim:
                self.error("E212", f"cannot {verb} vectors of lengths {left.kind.dim} and "
                           f"{right.kind.dim}", node.span)
                return _ERR
            kind = left.kind
        elif node.op == "*" and {lt, rt} == {"number", "vector"}:
            kind = left.kind if lt == "vector" else right.kind
        elif node.op == "/" and lt == "vector" and rt == "number":
            kind = left.kind
        if kind is None:
            if node.op == "+":
                what = f"cannot add {K.describe(left.kind)} and {K.describe(right.kind)}"
            elif node.op == "-":
                what = f"cannot subtract {K.describe(right.kind)} from {K.describe(left.kind)}"
            elif node.op == "*":
                what = f"cannot multiply {K.describe(left.kind)} by {K.describe(right.kind)}"
            else:
                what = f"cannot divide {K.describe(left.kind)} by {K.describe(right.kind)}"
            help_text = ("combine predicates with 'and' / 'or'" if "pred" in (lt, rt) else
                         "arithmetic works on numbers and vectors (number * vector, "
                         "vector + vector)")
            self.error("E211", what, node.span, help=help_text)
            return _ERR
        value = None
        if left.value is not None and right.value is not None:
            if node.op == "/" and right.value == 0:
                self.error("E302", "division by zero", node.span)
                return _Result(kind)
            value = _arith(node.op, left.value, right.value)
            if not finite(value):
                self.error("E303", "the value of this expression is not a finite number",
                           node.span, help="it overflows: use smaller numbers")
                value = None
        return _Result(kind, value)

    def expr_logic(self, node: ast.And | ast.Or, scope: Scope) -> _Result:
        word = "and" if isinstance(node, ast.And) else "or"
        kinds = []
        for side in ast.chain(node, type(node)):  # a chain of any length, in a loop
            result = self.expr(side, scope, role="predicate")
            if not result.kind.is_error and result.kind.tag != "pred":
                self.error("E211", f"'{word}' combines predicates, found "
                           f"{K.describe(result.kind)}", side.span,
                           help=_pred_help(result.kind, side))
                result = _ERR
            kinds.append(result.kind)
        if any(k.is_error for k in kinds):
            return _ERR
        dim = next((k.dim for k in kinds if k.dim is not None), None)
        return _Result(Kind("pred", dim, frozenset().union(*(k.atoms for k in kinds)), False))

    # ---- expectations
    def expect_pred(self, kind: Kind, node: ast.Node) -> bool:
        if kind.is_error or kind.tag == "pred":
            return True
        if kind.tag == "spec":
            name = _ref_name(node)
            self.error("E202", f"'{name}' is a spec, where a predicate is needed"
                       if name else "a spec is used where a predicate is needed", node.span,
                       help=f"'{name}' is a spec; use it directly, without achieve"
                       if name else None)
            return False
        self.error("E201", f"expected a predicate, found {K.describe(kind)}", node.span,
                   help=_pred_help(kind, node))
        return False


_EXPR_METHODS: dict[type, Callable] = {
    ast.Number: ExprMixin.expr_number,
    ast.String: ExprMixin.expr_string,
    ast.Name: ExprMixin.expr_name,
    ast.Index: ExprMixin.expr_index,
    ast.Call: CallsMixin.expr_call,
    ast.Tuple: ExprMixin.expr_tuple,
    ast.Neg: ExprMixin.expr_neg,
    ast.BinOp: ExprMixin.expr_binop,
    ast.And: ExprMixin.expr_logic,
    ast.Or: ExprMixin.expr_logic,
}

_ROLE_TYPES = frozenset({ast.Name, ast.Index})
