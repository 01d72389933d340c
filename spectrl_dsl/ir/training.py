"""The learning setup: ``train`` / ``test`` instance sets and the ``learn`` settings
(``catalog.LEARN_SETTINGS`` defaults overridden), errors E609, E611.
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import NO_SPAN
from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .graph import InstanceSet, LearnSetup
from .symbolic import Const

__all__ = ["TrainingMixin"]


class TrainingMixin:
    """The builder's train, test and learn (part of ``build._Builder``)."""

    def instances(self, decls, cls, default) -> InstanceSet:
        found = [d for d in decls if isinstance(d, cls)]
        if not found:
            return InstanceSet(tuple(default))
        if len(found) > 1:
            _fail("E609", f"more than one `{'train' if cls is ast.TrainDecl else 'test'}` "
                  "declaration", found[1].span)
        ranges = []
        for r in found[0].ranges:
            a = self.instance_index(r.start)
            b = None if r.open else (a if r.stop is None else self.instance_index(r.stop))
            if b is not None and b < a:
                _fail("E611", f"empty instance range {a}..{b}", r.span,
                      help="ranges are inclusive: write a..b with a <= b")
            ranges.append((a, b))
        return InstanceSet(tuple(ranges), span=found[0].span)

    def instance_index(self, e: ast.Expr) -> int:
        v = self.eval(e, {})
        if not isinstance(v, Const) or v.value != int(v.value) or v.value < 0:
            _fail("E611", "an instance index must be a constant integer >= 0", e.span)
        return int(v.value)

    def learn(self, decls) -> LearnSetup:
        values = {k: s.default for k, s in catalog.LEARN_SETTINGS.items()}
        explicit = []
        found = [d for d in decls if isinstance(d, ast.LearnDecl)]
        for decl in found:
            for s in decl.settings:
                spec = catalog.LEARN_SETTINGS.get(s.key)
                if spec is None:
                    _fail("E611", f"unknown learn setting '{s.key}'", s.span)
                values[s.key] = self.setting(spec, s)
                if s.key not in explicit:
                    explicit.append(s.key)
        span = found[0].span if found else NO_SPAN
        return LearnSetup(tuple(values.items()), tuple(explicit), span=span)

    def setting(self, spec, s: ast.Setting):
        if spec.kind == "word":
            if isinstance(s.value, ast.Name):
                word = s.value.id
            elif isinstance(s.value, ast.String):
                word = s.value.value
            else:
                _fail("E611", f"{s.key} takes a word", s.value.span)
            if spec.choices and word not in spec.choices:
                _fail("E611", f"{s.key} must be one of {', '.join(spec.choices)}", s.value.span)
            return word
        v = self.eval(s.value, {})
        items = v if spec.kind == "ints" and isinstance(v, tuple) else (v,)
        out = []
        for x in items:
            if not isinstance(x, Const):
                _fail("E611", f"{s.key} takes a constant number", s.value.span)
            why = catalog.check_constraint(float(x.value), spec.constraint)
            if why is not None:
                _fail("E611", f"{s.key} = {sym.format_number(x.value)} {why}", s.value.span)
            if spec.kind in ("int", "ints"):
                if x.value != int(x.value):
                    _fail("E611", f"{s.key} must be an integer", s.value.span)
                out.append(int(x.value))
            else:
                out.append(float(x.value))
        return tuple(out) if spec.kind == "ints" else out[0]
