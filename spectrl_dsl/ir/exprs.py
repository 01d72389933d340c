"""Expressions: an AST expression -> a number or vector ``Expr``, a region, a predicate,
a distribution or a string (phase 3's evaluation; errors E604, E605).

Names resolve to the scope (family parameters, repeat variables), constants, named
predicates and regions (``refs.RefsMixin.reference``), ``true``, math constants and the
instance index; calls of built-in functions bind their arguments with the catalog's
defaults.  Long ``and`` / ``or`` chains are balanced.
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import NO_SPAN, Span
from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .kinds import _arg_keys, _is_number, _is_pred, _is_vector, _kind
from .symbolic import INSTANCE, Const
from .terms import DNormal, DUniform, PAnd, PAtom, POr, PRef, PTrue, SBall, SBox

__all__ = ["ExprMixin"]

#: Chains of ``and`` / ``or`` up to this long nest to the left; longer ones are balanced.
_FOLD_LEFT = 32


class ExprMixin:
    """The builder's expressions (part of ``build._Builder``)."""

    def indices(self, exprs, scope: dict[str, object], code: str) -> list:
        """The values of family indices, each a number (else error ``code`` at it)."""
        values = []
        for x in exprs:
            v = self.eval(x, scope)
            if not _is_number(v):
                _fail(code, f"a family index must be a number, not {_kind(v)}", x.span)
            values.append(v)
        return values

    def eval(self, e: ast.Expr, scope: dict[str, object]):
        """An AST expression -> a number/vector Expr, region, predicate, distribution or str."""
        if isinstance(e, ast.Number):
            return Const(sym.exact(e.value))
        if isinstance(e, ast.String):
            return e.value
        if isinstance(e, ast.Name):
            return self.name(e, scope)
        if isinstance(e, ast.Index):
            return self.reference(e.name, tuple(self.indices(e.indices, scope, "E605")), e.span)
        if isinstance(e, ast.Tuple):
            items = tuple(self.eval(x, scope) for x in e.items)
            for x, node in zip(items, e.items):
                if not _is_number(x):
                    _fail("E605", f"a vector's items must be numbers, not {_kind(x)}", node.span)
            return items
        if isinstance(e, ast.Neg):
            return self.arith("-", Const(0), self.eval(e.operand, scope), e)
        if isinstance(e, ast.BinOp):
            return self.arith(e.op, self.eval(e.left, scope), self.eval(e.right, scope), e)
        if isinstance(e, (ast.And, ast.Or)):
            return self.logic(e, scope)
        if isinstance(e, ast.Call):
            return self.call(e, scope)
        _fail("E605", "cannot compile this expression", getattr(e, "span", NO_SPAN))

    def logic(self, e: ast.And | ast.Or, scope: dict[str, object]):
        """``p and q and ...`` / ``p or q or ...``: a chain is evaluated in a loop.

        Up to ``_FOLD_LEFT`` operands nest to the left, as written; a longer chain
        becomes a balanced tree (min and max are associative: the same predicate),
        so a 10,000-term disjunction is 14 levels deep, not 10,000.
        """
        cls = PAnd if isinstance(e, ast.And) else POr
        parts = ast.chain(e, type(e))
        values = []
        for node in parts:
            v = self.eval(node, scope)
            if not _is_pred(v):
                _fail("E605", f"'{'and' if cls is PAnd else 'or'}' combines predicates, not "
                      f"{_kind(v)}", node.span)
            values.append((v, node.span))
        if len(values) <= _FOLD_LEFT:
            out = values[0][0]
            for v, span in values[1:]:
                out = cls(out, v, span=e.span)
            return out
        level = values
        while len(level) > 1:
            nxt = [(cls(a, b, span=sa.merge(sb)), sa.merge(sb))
                   for (a, sa), (b, sb) in zip(level[::2], level[1::2])]
            if len(level) % 2:
                nxt.append(level[-1])
            level = nxt
        top = level[0][0]
        return cls(top.left, top.right, span=e.span)

    def name(self, e: ast.Name, scope: dict[str, object]):
        n = e.id
        if n in scope:
            return scope[n]
        if n in self.consts:
            return self.consts[n]
        if n in self.defs:
            if self.defs[n].params:
                _fail("E605", f"'{n}' is a family: give its index, e.g. {n}[0]", e.span)
            return self.reference(n, (), e.span)
        if n == "true":
            return PTrue(span=e.span)
        if n in catalog.MATH_CONSTANTS:
            return Const(catalog.MATH_CONSTANTS[n])
        if n == INSTANCE:
            if self.instance_value is None:
                _fail("E605", "the instance index 'i' cannot be used in a constant or an "
                      "update rule", e.span)
            return self.instance_value
        _fail("E605", f"unknown name '{n}'", e.span)

    def arith(self, op: str, a, b, node: ast.Node):
        if _is_number(a) and _is_number(b):
            try:
                if op == "+":
                    return sym.add(a, b)
                if op == "-":
                    return sym.sub(a, b)
                if op == "*":
                    return sym.mul(a, b)
                return sym.div(a, b)
            except sym.SymbolicError as err:
                _fail("E604", f"cannot compute this: {err}", node.span)
        if op in "+-" and _is_vector(a) and _is_vector(b) and len(a) == len(b):
            f = sym.add if op == "+" else sym.sub
            return tuple(f(x, y) for x, y in zip(a, b))
        if op == "*" and _is_number(a) and _is_vector(b):
            return tuple(sym.mul(a, y) for y in b)
        if op in "*/" and _is_vector(a) and _is_number(b):
            f = sym.mul if op == "*" else sym.div
            try:
                return tuple(f(x, b) for x in a)
            except sym.SymbolicError as err:
                _fail("E604", f"cannot compute this: {err}", node.span)
        _fail("E605", f"cannot apply '{op}' to {_kind(a)} and {_kind(b)}", node.span)

    def bind(self, sig: catalog.FunctionSignature, e: ast.Call, scope) -> dict[str, object]:
        names = [p[0] for p in sig.params]
        out: dict[str, object] = {}
        for key, a in _arg_keys(sig.name, names, e.args):
            if key in out:
                _fail("E605", f"{sig.name}: '{key}' given twice", a.span)
            out[key] = (self.eval(a.value, scope), a.value.span)
        result = {}
        for pname, kind, default in sig.params:
            if pname in out:
                result[pname] = out[pname]
            elif default is catalog.REQUIRED:
                _fail("E605", f"{sig.name} needs '{pname}'", e.span)
            else:
                dv = None if default is None else Const(sym.exact(default))
                result[pname] = (dv, e.span)
        return result

    def expect(self, v, kind: str, span: Span, fn: str, pname: str):
        ok = {
            "number": _is_number(v),
            "point": _is_vector(v),
            "region": isinstance(v, (SBox, SBall)),
            "box": isinstance(v, SBox),
            "point|ball": _is_vector(v) or isinstance(v, SBall),
            "region|pred": isinstance(v, (SBox, SBall)) or _is_pred(v),
        }.get(kind, True)
        if v is None and kind == "number":
            return v
        if not ok:
            _fail("E605", f"{fn}: '{pname}' must be {kind.replace('|', ' or ')}, "
                  f"not {_kind(v)}", span)
        return v

    def call(self, e: ast.Call, scope):
        f = e.func
        if f in catalog.MATH_FUNCTIONS:
            (arg,) = [a.value for a in e.args] if len(e.args) == 1 else _fail(
                "E605", f"{f} takes one argument", e.span)
            v = self.eval(arg, scope)
            if not _is_number(v):
                _fail("E605", f"{f} takes a number, not {_kind(v)}", arg.span)
            try:
                return sym.func(f, v)
            except sym.SymbolicError as err:
                _fail("E604", f"cannot compute this: {err}", e.span)
        for table in (catalog.PREDICATES, catalog.REGIONS, catalog.DISTRIBUTIONS):
            if f in table:
                sig = table[f]
                break
        else:
            _fail("E605", f"unknown function '{f}'", e.span)
        bound = self.bind(sig, e, scope)
        args = {}
        for pname, kind, _ in sig.params:
            v, span = bound[pname]
            args[pname] = self.expect(v, kind, span, f, pname)
        if f in catalog.PREDICATES:
            return PAtom(f, tuple((p[0], args[p[0]]) for p in sig.params), span=e.span)
        if f == "box":
            lo, hi = args["lo"], args["hi"]
            if len(lo) != len(hi):
                _fail("E605", "box corners have different dimensions", e.span)
            return SBox(lo, hi)
        if f == "ball":
            return SBall(args["center"], args["radius"])
        if f == "center":
            return self.center(args["of"], e.span)
        if f == "uniform":
            return DUniform(args["region"], span=e.span)
        if f == "normal":
            return DNormal(args["mean"], args["std"], args["trunc"], span=e.span)
        _fail("E605", f"cannot compile a call of '{f}'", e.span)  # pragma: no cover

    def center(self, v, span: Span):
        while isinstance(v, PRef):
            v = v.body
        if isinstance(v, PAtom):
            if v.kind in ("inside", "avoid"):
                v = v.arg("region")
            elif v.kind == "reach":
                v = v.arg("target")
                if _is_vector(v):
                    return v
        if isinstance(v, SBox):
            return tuple(sym.div(sym.add(a, b), Const(2)) for a, b in zip(v.lo, v.hi))
        if isinstance(v, SBall):
            return v.center
        _fail("E605", "center(...) needs a region, or a predicate that is reach/inside/avoid "
              "of one region", span)
