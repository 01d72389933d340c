"""Per-instance conditions (phase 5): the ranges of predicate, region and distribution
arguments (``catalog.ARG_CONSTRAINTS``; a box's widths >= 0), of family indices and of
environment parameters, as ``InstanceCheck``s for ``instantiate``; one that does not
depend on ``i`` is checked at once (E601-E603).
"""

from __future__ import annotations

from typing import Iterable

from .. import catalog
from ..diagnostics import Span
from . import symbolic as sym
from .abort import _fail
from .graph import InstanceCheck
from .kinds import _is_number
from .symbolic import Const, Expr, RuleRef
from .terms import DNormal, DUniform, PAtom, SBall, SBox, SDist, SPred, atoms

__all__ = ["ChecksMixin"]

#: Each built-in function's constrained arguments, ``(argument, constraint)`` in the
#: order of ``catalog.ARG_CONSTRAINTS``.
_ARG_CONSTRAINTS: dict[str, tuple[tuple[str, str], ...]] = {
    func: tuple((arg, c) for (f, arg), c in catalog.ARG_CONSTRAINTS.items() if f == func)
    for func, _ in catalog.ARG_CONSTRAINTS}


class ChecksMixin:
    """The builder's instance conditions (part of ``build._Builder``)."""

    def check(self, code: str, what: str, expr: Expr, constraint: str,
              rules: tuple[RuleRef, ...], span: Span) -> None:
        """Record (or, when it does not depend on i, perform) an instance condition."""
        if isinstance(expr, Const):
            why = catalog.check_constraint(float(expr.value), constraint)
            if why is not None:
                _fail(code, f"{what} is {sym.format_number(expr.value)}: {why}", span)
            return
        if not sym.depends_on_instance(expr):
            return
        if not rules:
            rules = tuple(dict.fromkeys(r for it in sym.iterates(expr) for r in it.rules))
        key = (code, what, expr, constraint)
        if key not in self.checks:
            self.checks[key] = InstanceCheck(code, what, expr, constraint, rules, span=span)

    def collect_checks(self, vertices, edges, init: SDist) -> None:
        seen: set[int] = set()
        for pred in _all_preds(vertices, edges):
            for atom in atoms(pred):
                if id(atom) in seen:
                    continue
                seen.add(id(atom))
                self.atom_checks(atom)
        if isinstance(init, DNormal):
            self.check("E603", "std of the initial distribution", init.std,
                       catalog.ARG_CONSTRAINTS["normal", "std"], (), init.span)
            self.check("E603", "trunc of the initial distribution", init.trunc,
                       catalog.ARG_CONSTRAINTS["normal", "trunc"], (), init.span)
        elif isinstance(init, DUniform):
            self.region_checks(init.box, "the initial distribution's box", init.span)

    def atom_checks(self, atom: PAtom) -> None:
        text = f"{atom.kind}(...)"
        for arg, constraint in _ARG_CONSTRAINTS.get(atom.kind, ()):
            v = atom.arg(arg)
            if v is not None and _is_number(v):
                self.check("E603", f"{arg} of {text}", v, constraint, (), atom.span)
        for _, v in atom.args:
            if isinstance(v, (SBox, SBall)):
                self.region_checks(v, f"the region of {text}", atom.span)

    def region_checks(self, r, what: str, span: Span) -> None:
        if isinstance(r, SBall):
            self.check("E603", f"radius of {what}", r.radius,
                       catalog.ARG_CONSTRAINTS["ball", "radius"], (), span)
            return
        for k, (a, b) in enumerate(zip(r.lo, r.hi)):
            self.check("E603", f"width {k + 1} (hi - lo) of {what}", sym.sub(b, a),
                       "nonnegative", (), span)


def _all_preds(vertices, edges) -> Iterable[SPred]:
    for v in vertices:
        yield v.region
        if v.final_safety is not None:
            yield v.final_safety
    for e in edges:
        yield e.target
        yield e.safety
