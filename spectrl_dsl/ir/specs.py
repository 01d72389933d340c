"""Specifications and their graphs: achieve, always, ensuring, sequence, choice,
``repeat`` and named specs, each built into a fragment of the abstract graph
(``construct._GraphBuilder``) beside its expanded form (``terms.SSpec``).

``repeat`` is unrolled; at most ``MAX_REPEAT_STEPS`` copies of repeat bodies in one
file (E607).  A spec that refers to itself is E606.
"""

from __future__ import annotations

from ..diagnostics import NO_SPAN, Span
from ..syntax import ast
from .abort import _fail
from .construct import _Frag
from .kinds import _is_pred, _kind
from .symbolic import Const
from .terms import PTrue, SAchieve, SChoice, SEnsuring, SSeq, SSpec

__all__ = ["MAX_REPEAT_STEPS", "SpecMixin"]


#: The most copies of ``repeat`` bodies one file may unroll into (docs/ir.md, E607).
MAX_REPEAT_STEPS = 100_000


class SpecMixin:
    """The builder's specifications (part of ``build._Builder``)."""

    def _expand(self, steps: int, span) -> None:
        """Count ``steps`` more copies of a ``repeat`` body; E607 past ``MAX_REPEAT_STEPS``
        copies in one file (memory stays bounded however large a count is written)."""
        self._expanded = getattr(self, "_expanded", 0) + steps
        if steps > MAX_REPEAT_STEPS or self._expanded > MAX_REPEAT_STEPS:
            _fail("E607", f"repeat unrolls to {self._expanded} copies of its body in this file; "
                          f"at most {MAX_REPEAT_STEPS}", span,
                  help="a repeat is unrolled into the abstract graph: use a smaller count")

    def spec(self, node: ast.Spec, scope: dict[str, object]) -> tuple[SSpec, _Frag]:
        g = self.graph
        if isinstance(node, ast.Achieve):
            p = self.eval(node.pred, scope)
            if not _is_pred(p):
                _fail("E605", f"achieve needs a predicate, not {_kind(p)}", node.pred.span)
            return SAchieve(p, span=node.span), g.achieve(p, node.span)
        if isinstance(node, ast.Always):  # sugar: achieve true ensuring b
            b = self.eval(node.pred, scope)
            if not _is_pred(b):
                _fail("E605", f"always needs a predicate, not {_kind(b)}", node.pred.span)
            top = PTrue(span=node.span)
            return (SEnsuring(SAchieve(top, span=node.span), b, span=node.span),
                    g.ensuring(g.achieve(top, node.span), b))
        if isinstance(node, ast.Ensuring):
            inner, frag = self.spec(node.spec, scope)
            b = self.eval(node.pred, scope)
            if not _is_pred(b):
                _fail("E605", f"ensuring needs a predicate, not {_kind(b)}", node.pred.span)
            return SEnsuring(inner, b, span=node.span), g.ensuring(frag, b)
        if isinstance(node, ast.Sequence):
            return self.sequence([(p, scope) for p in ast.chain(node, ast.Sequence)], node.span)
        if isinstance(node, ast.Choice):
            specs, frags = [], []
            for p in ast.chain(node, ast.Choice):
                s, f = self.spec(p, scope)
                specs.append(s)
                frags.append(f)
            return SChoice(tuple(specs), span=node.span), g.choice(frags, node.span)
        if isinstance(node, ast.RepeatCount):
            n = self.count(node.count, scope, "repeat count")
            if n < 1:
                _fail("E607", f"repeat count must be >= 1, got {n}", node.count.span)
            self._expand(n, node.count.span)
            return self.sequence([(node.body, scope)] * n, node.span)
        if isinstance(node, ast.RepeatRange):
            a = self.count(node.start, scope, "range start")
            b = self.count(node.stop, scope, "range end")
            if b < a:
                _fail("E607", f"empty repeat range {a}..{b}", node.span,
                      help="ranges are inclusive and must not be empty: write a..b with a <= b")
            self._expand(b - a + 1, node.span)
            parts = [(node.body, {**scope, node.var: Const(k)}) for k in range(a, b + 1)]
            return self.sequence(parts, node.span)
        if isinstance(node, ast.SpecRef):
            d = self.specs.get(node.name)
            if d is None:
                _fail("E605", f"unknown spec '{node.name}'", node.span)
            if len(node.indices) != len(d.params):
                _fail("E605", f"spec '{node.name}' takes {len(d.params)} index(es), "
                      f"got {len(node.indices)}", node.span)
            args = {}
            for pname, x in zip(d.params, node.indices):
                v = self.eval(x, scope)
                if not isinstance(v, Const):
                    _fail("E605", f"spec index must be a constant number, not {_kind(v)}",
                          x.span)
                args[pname] = v
            marker = "spec " + node.name
            if marker in self.active:
                _fail("E606", f"spec '{node.name}' refers to itself", d.span)
            self.active.append(marker)
            try:
                return self.spec(d.body, args)
            finally:
                self.active.pop()
        _fail("E605", "cannot compile this specification", getattr(node, "span", NO_SPAN))

    def sequence(self, parts, span: Span) -> tuple[SSpec, _Frag]:
        specs, frag = [], None
        for p, sc in parts:
            s, f = self.spec(p, sc)
            specs.extend(s.parts if isinstance(s, SSeq) else (s,))
            frag = f if frag is None else self.graph.sequence(frag, f)
        if len(specs) == 1:
            return specs[0], frag
        return SSeq(tuple(specs), span=span), frag

    def count(self, e: ast.Expr, scope, what: str) -> int:
        v = self.eval(e, scope)
        if not isinstance(v, Const) or v.value != int(v.value):
            _fail("E607", f"{what} must be a constant integer", e.span)
        return int(v.value)
