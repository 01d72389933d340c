"""The initial distribution and the accumulated moves of ``shift`` and ``scale`` rules.

``build_init`` evaluates ``init`` on the base task's predicates (instance 0) and moves
it by the ``update_init`` rules; ``offset`` and ``factor`` are the accumulated shift
and scale at instance ``i`` (``Iterate`` nodes, shared by every reference that the
same rules move), and ``move_region`` applies them to a box or ball.
"""

from __future__ import annotations

from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .kinds import _I, _kind, _vadd
from .symbolic import Const, Expr, RuleRef, Var
from .terms import DEnvDefault, DNormal, DUniform, SBall, SBox, SDist

__all__ = ["InitMixin"]


class InitMixin:
    """The builder's initial distribution and moves (part of ``build._Builder``)."""

    def build_init(self, task: ast.TaskDecl) -> SDist:
        item = next((it for it in task.items if isinstance(it, ast.InitItem)), None)
        rules = [r for _, r in self.init_shifts + self.init_scales]
        if item is None:
            if rules:
                _fail("E610", "update_init needs an `init` distribution to move",
                      rules[0].span, help="add e.g. `init normal((0, 0), 0.3)` to the task")
            return DEnvDefault(span=task.span)
        # eta_0 reads the predicates of the base task; only update_init moves it
        self.base_only = True
        try:
            d = self.eval(item.dist, {})
        finally:
            self.base_only = False
        if not isinstance(d, (DUniform, DNormal)):
            _fail("E605", f"init needs a distribution (uniform(...) or normal(...)), "
                  f"not {_kind(d)}", item.dist.span)
        dim = len(d.mean) if isinstance(d, DNormal) else len(d.box.lo)
        offset = self.offset(self.init_shifts, dim, "the initial distribution")
        factor = self.factor(self.init_scales)
        if isinstance(d, DNormal):
            mean = _vadd(d.mean, offset) if offset else d.mean
            std = sym.mul(d.std, factor) if factor is not None else d.std
            return DNormal(mean, std, d.trunc, span=d.span)
        return DUniform(self.move_region(d.box, offset, factor), span=d.span)

    def offset(self, shifts: list[tuple[object, RuleRef]], dim: int, what: str) -> tuple | None:
        """The accumulated shift at instance i, one Iterate per coordinate (None: no shift)."""
        if not shifts:
            return None
        key = ("offset", id(shifts), len(shifts), dim)
        hit = self.move_cache.get(key)
        if hit is not None and hit[0] is shifts:
            return hit[1]
        per_step = [Const(0)] * dim
        for amount, rule in shifts:
            if isinstance(amount, tuple):
                if len(amount) != dim:
                    _fail("E610", f"{rule.text}: a shift by a {len(amount)}-vector cannot move "
                          f"{what}, which is {dim}-dimensional", rule.span)
                per_step = [sym.add(a, b) for a, b in zip(per_step, amount)]
            else:
                per_step = [sym.add(a, amount) for a in per_step]
        rules = tuple(r for _, r in shifts)
        result = tuple(sym.make_iterate(("o",), (sym.add(Var("o"), v),), (Const(0),), _I, 0,
                                        rules=rules) for v in per_step)
        self.move_cache[key] = (shifts, result)
        return result

    def factor(self, scales: list[tuple[Expr, RuleRef]]) -> Expr | None:
        if not scales:
            return None
        key = ("factor", id(scales), len(scales))
        hit = self.move_cache.get(key)
        if hit is not None and hit[0] is scales:
            return hit[1]
        c: Expr = Const(1)
        for amount, _ in scales:
            c = sym.mul(c, amount)
        rules = tuple(r for _, r in scales)
        result = sym.make_iterate(("s",), (sym.mul(Var("s"), c),), (Const(1),), _I, 0,
                                  rules=rules)
        self.move_cache[key] = (scales, result)
        return result

    @staticmethod
    def move_region(r, offset: tuple | None, factor: Expr | None):
        if isinstance(r, SBall):
            center = _vadd(r.center, offset) if offset else r.center
            radius = sym.mul(r.radius, factor) if factor is not None else r.radius
            return SBall(center, radius)
        if factor is None:
            if not offset:
                return r
            return SBox(_vadd(r.lo, offset), _vadd(r.hi, offset))
        lo, hi = [], []
        for k, (a, b) in enumerate(zip(r.lo, r.hi)):
            c = sym.div(sym.add(a, b), Const(2))
            if offset:
                c = sym.add(c, offset[k])
            w = sym.mul(sym.div(sym.sub(b, a), Const(2)), factor)
            lo.append(sym.sub(c, w))
            hi.append(sym.add(c, w))
        return SBox(tuple(lo), tuple(hi))
