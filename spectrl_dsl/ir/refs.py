"""Predicate terms: references to named predicates and regions at instance ``i``.

A reference is its definition with the family indices rewritten ``i`` times (E601 where
an index can leave its range), then shifted and scaled ``i`` times
(``catalog.PREDICATE_TRANSFORMS`` says which argument of each built-in predicate moves
and which resizes; E610 for a scale without extent).  References are cached: every
reference to one member is one object.
"""

from __future__ import annotations

from dataclasses import replace

from .. import catalog
from ..diagnostics import Span
from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .kinds import _I, _is_pred, _kind, _respan, _vadd
from .rules import _Transform
from .symbolic import Const, Expr
from .terms import TRUE, PAnd, PAtom, POr, PRef, PTrue, SBall, SBox, SPred, ref_str

__all__ = ["RefsMixin"]

#: Per predicate kind: (argument moved by ``shift``, argument resized by ``scale``).
_TRANSFORMABLE = catalog.PREDICATE_TRANSFORMS


class RefsMixin:
    """The builder's references to named predicates and regions (part of ``build._Builder``)."""

    def reference(self, name: str, indices: tuple[Expr, ...], span: Span):
        d = self.defs.get(name)
        if d is None:
            _fail("E605", f"unknown predicate or region '{name}'", span)
        if len(indices) != len(d.params):
            _fail("E605", f"'{name}' takes {len(d.params)} index(es), got {len(indices)}", span)
        key = (name, indices, self.base_only)
        hit = self.ref_cache.get(key)
        if hit is not None:
            return _respan(hit, span)
        if name in self.active:
            chain = " -> ".join(self.active[self.active.index(name):] + [name])
            _fail("E606", f"'{name}' is defined in terms of itself ({chain})", d.span)
        rw = None if self.base_only else self.rewrites.get(name)
        if rw is not None:
            idx = tuple(sym.make_iterate(rw.params, rw.step, indices, _I, k, rules=tuple(rw.rules))
                        for k in range(len(indices)))
        else:
            idx = indices
        label = name + ("[" + ", ".join(sym.to_str(sym.closed_view(x)) for x in idx) + "]"
                        if idx else "")
        for k, x in enumerate(idx):
            what = (f"index of {name}" if len(idx) == 1 else f"index {k + 1} of {name}")
            self.check("E601", f"{what} (in {label})", x, "int>=0",
                       tuple(rw.rules) if rw else (), span)
        self.active.append(name)
        outer = self.instance_value
        if self.base_only and outer is not None:
            self.instance_value = Const(0)  # the base task's predicate: i = 0 in its body
        try:
            body = self.eval(d.value, dict(zip(d.params, idx)))
        finally:
            self.active.pop()
            self.instance_value = outer
        is_pred = isinstance(d, ast.PredDef)
        if is_pred and not _is_pred(body):
            _fail("E605", f"predicate '{name}' is defined as {_kind(body)}", d.value.span)
        if not is_pred and not isinstance(body, (SBox, SBall)):
            _fail("E605", f"region '{name}' is defined as {_kind(body)}", d.value.span)
        t = None if self.base_only else self.transforms.get(name)
        shift = scale = None
        if t is not None:
            scale = self.factor(t.scales)
            body = self.transform(body, t, scale, name)
            shift = self.offset(t.shifts, self.shift_dim(body, t), name) if t.shifts else None
        if is_pred:
            result = PRef(name, idx, shift, scale, body, span=span)
        else:
            result = replace(body, label=ref_str(PRef(name, idx, shift, scale, TRUE)))
        self.ref_cache[key] = result
        return result

    def shift_dim(self, body, t: _Transform) -> int:
        vec = next((a for a, _ in t.shifts if isinstance(a, tuple)), None)
        return len(vec) if vec is not None else 1

    def transform(self, body, t: _Transform, factor: Expr | None, name: str):
        offsets: dict[int, tuple] = {}

        def offset(dim: int, what: str):
            if not t.shifts:
                return None
            if dim not in offsets:
                offsets[dim] = self.offset(t.shifts, dim, what)
            return offsets[dim]

        def region(r, what):
            dim = len(r.lo) if isinstance(r, SBox) else len(r.center)
            return self.move_region(r, offset(dim, what), factor)

        if isinstance(body, (SBox, SBall)):
            return region(body, f"region '{name}'")

        def walk(p: SPred) -> SPred:
            if isinstance(p, PTrue):
                return p
            if isinstance(p, PAnd):
                return PAnd(walk(p.left), walk(p.right), span=p.span)
            if isinstance(p, POr):
                return POr(walk(p.left), walk(p.right), span=p.span)
            if isinstance(p, PRef):
                return PRef(p.name, p.indices, p.shift, p.scale, walk(p.body), span=p.span)
            moved, sized = _TRANSFORMABLE.get(p.kind, (None, None))
            if factor is not None and sized is None:
                rule = t.scales[0][1]
                _fail("E610", f"{rule.text}: {p.kind}(...) in '{name}' has no extent to scale",
                      rule.span, help="scale resizes eps, radii and boxes; shift moves "
                      "positions and thresholds")
            args = dict(p.args)
            what = f"{p.kind}(...) in '{name}'"
            if moved is not None and t.shifts:
                v = args[moved]
                if isinstance(v, (SBox, SBall)):
                    pass  # moved with the region below
                elif isinstance(v, tuple):
                    args[moved] = _vadd(v, offset(len(v), what))
                else:
                    args[moved] = sym.add(v, offset(1, what)[0])
            if moved == "region" or isinstance(args.get(moved), (SBox, SBall)):
                key = moved
                args[key] = region(args[key], what)
            elif factor is not None and sized is not None and args.get(sized) is not None:
                args[sized] = sym.mul(args[sized], factor)
            return PAtom(p.kind, tuple((k, args[k]) for k, _ in p.args), span=p.span)

        return walk(body)
