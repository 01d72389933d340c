"""Calls of built-in functions: arguments bound to parameters, their kinds and ranges.

Positional and keyword arguments (E206-E209, E214), their kinds (E201) and the ranges of
constant ones (E304, ``catalog.ARG_CONSTRAINTS``); then per result kind: predicates (the
quantity the environment must provide, E508; reach's tolerance, E210; dimensions, E212),
regions (an empty box, E305), ``center``, distributions and math functions (E303).
"""

from __future__ import annotations

import math
from typing import Callable

from .. import catalog
from ..diagnostics import did_you_mean
from ..syntax import ast
from . import kinds as K
from .common import _ERR, ARG_CONSTRAINTS, Scope, _arith, _Result, fmt, plural
from .help_texts import QUANTITY_WORDS, _arg_help, _signature
from .kinds import NUMBER, Kind
from .names import FUNCTIONS, _param_names

__all__ = ["CallsMixin"]


class CallsMixin:
    """The checker's calls of built-in functions (part of ``_Checker``)."""

    def expr_call(self, node: ast.Call, scope: Scope) -> _Result:
        results = [self.expr(arg.value, scope) for arg in node.args]
        if node.func not in FUNCTIONS:
            what = self.describe_name(node.func, scope)
            if what is not None:
                family = node.func in self.defs and self.defs[node.func].params
                self.error("E213", f"{what} is not a function", node.span,
                           help=f"index a family with brackets: '{node.func}[...]'" if family
                           else None)
            else:
                self.error("E102", f"unknown function '{node.func}'", node.span,
                           help=did_you_mean(node.func, FUNCTIONS))
            return _ERR
        sig = FUNCTIONS[node.func][1]
        bound = self.bind_args(node, sig, results)
        if bound is None:
            return _ERR
        return _CALL_RULES.get(sig.returns, CallsMixin.call_math)(self, node, sig, bound)

    def bind_args(self, node: ast.Call, sig: catalog.FunctionSignature,
                  results: list[_Result]) -> dict[str, tuple[ast.Arg, _Result]] | None:
        """Arguments by parameter name, kinds and ranges checked; None after an error."""
        names = _param_names(sig)
        bound: dict[str, tuple[ast.Arg, _Result]] = {}
        ok = True
        position = 0
        keyword_seen = False
        for arg, result in zip(node.args, results):
            if arg.name is None:
                if keyword_seen:
                    self.error("E214", "a positional argument follows a keyword argument",
                               arg.span, help="give positional arguments first")
                    ok = False
                    continue
                if position >= len(names):
                    self.error("E206", f"'{sig.name}' takes at most "
                               f"{plural(len(names), 'argument')}, found {len(node.args)}",
                               arg.span, help=f"'{sig.name}' takes " + _signature(sig))
                    ok = False
                    break
                name = names[position]
                position += 1
            else:
                keyword_seen = True
                name = arg.name
                if name not in names:
                    self.error("E207", f"'{sig.name}' has no parameter '{name}'", arg.span,
                               help=did_you_mean(name, names)
                               or f"'{sig.name}' takes " + _signature(sig))
                    ok = False
                    continue
                if name in bound:
                    self.error("E209", f"argument '{name}' of '{sig.name}' is given twice",
                               arg.span, notes=(f"first given at {bound[name][0].span}",))
                    ok = False
                    continue
            bound[name] = (arg, result)
        for name, _, default in sig.params:
            if default is catalog.REQUIRED and name not in bound:
                self.error("E208", f"'{sig.name}' is missing its argument '{name}'", node.span,
                           help=f"'{sig.name}' takes " + _signature(sig))
                ok = False
        for name, expected, _ in sig.params:
            if name not in bound:
                continue
            arg, result = bound[name]
            if not K.accepts(expected, result.kind):
                self.error("E201", f"argument '{name}' of '{sig.name}' must be "
                           f"{K.describe_expected(expected)}, found {K.describe(result.kind)}",
                           arg.value.span, help=_arg_help(sig.name, expected, result.kind))
                ok = False
            elif result.kind.is_error:
                ok = False
            elif (sig.name, name) in ARG_CONSTRAINTS and isinstance(result.value, float):
                why = catalog.check_constraint(result.value, ARG_CONSTRAINTS[sig.name, name])
                if why:
                    self.error("E304", f"argument '{name}' of '{sig.name}' {why}, found "
                               f"{fmt(result.value)}", arg.value.span)
        return bound if ok else None

    def call_pred(self, node: ast.Call, sig, bound) -> _Result:
        name = sig.name
        if self.env is not None and sig.needs not in self.env.quantities:
            usable = sorted(n for n, s in catalog.PREDICATES.items()
                            if s.needs in self.env.quantities)
            self.error("E508", f"'{name}' needs {QUANTITY_WORDS.get(sig.needs, sig.needs)}, "
                       f"which {self.env_phrase()} does not provide", node.span,
                       help=f"predicates {self.env.name} can evaluate: " + ", ".join(usable))
        dim = None
        if name == "reach":
            arg, target = bound["target"]
            if target.kind.tag == "vector" and "eps" not in bound:
                self.error("E210", "'reach' of a point needs a tolerance 'eps'", node.span,
                           help="write 'reach(point, eps)', or reach a ball: "
                                "'reach(ball(center, radius))'")
            if target.kind.tag == "ball" and "eps" in bound:
                self.error("E210", "'reach' of a ball takes no 'eps'", bound["eps"][0].span,
                           help="the ball's radius is the tolerance; drop 'eps'")
            dim = self.check_position_dim(name, target.kind, arg.value)
        elif name in ("inside", "avoid"):
            arg, region = bound["region"]
            dim = self.check_position_dim(name, region.kind, arg.value)
        elif name in ("above", "below"):
            arg, index = bound["dim"]
            obs_dim = self.env.obs_dim if self.env is not None else None
            if isinstance(index.value, float) and obs_dim is not None and index.value >= obs_dim:
                self.error("E304", f"argument 'dim' of '{name}' must be < {obs_dim} "
                           f"({self.env_label()}'s observation has {obs_dim} components), found "
                           f"{fmt(index.value)}", arg.value.span)
        return _Result(Kind("pred", dim, frozenset({name}), True))

    def check_position_dim(self, func: str, kind: Kind, node: ast.Node) -> int | None:
        want = self.env.position_dim if self.env is not None else None
        if want is not None and kind.dim is not None and kind.dim != want:
            self.error("E212", f"'{func}' needs a {want}-D {'point' if kind.tag == 'vector' else kind.tag}"
                       f" ({self.env.name}'s positions are {want}-D), found one of "
                       f"dimension {kind.dim}", node.span)
        return kind.dim

    def call_region(self, node: ast.Call, sig, bound) -> _Result:
        if sig.name == "box":
            lo_arg, lo = bound["lo"]
            hi_arg, hi = bound["hi"]
            if lo.kind.dim != hi.kind.dim:
                self.error("E212", f"the corners of a box have different dimensions "
                           f"({lo.kind.dim} and {hi.kind.dim})", node.span)
                return _ERR
            value = None
            lo_items = lo.value if isinstance(lo.value, tuple) else self.components(lo_arg.value)
            hi_items = hi.value if isinstance(hi.value, tuple) else self.components(hi_arg.value)
            for axis, (a, b) in enumerate(zip(lo_items, hi_items)):
                if a is not None and b is not None and a > b:  # known on this axis
                    self.error("E305", f"the box is empty: lo > hi on axis {axis} "
                               f"({fmt(a)} > {fmt(b)})", node.span,
                               help="write box(lo, hi) with the lower corner first")
                    break
            else:
                if isinstance(lo.value, tuple) and isinstance(hi.value, tuple):
                    value = ("box", lo.value, hi.value)
            return _Result(Kind("box", lo.kind.dim), value)
        if sig.name == "ball":
            _, center = bound["center"]
            _, radius = bound["radius"]
            value = None
            if isinstance(center.value, tuple) and isinstance(radius.value, float):
                value = ("ball", center.value, radius.value)
            return _Result(Kind("ball", center.kind.dim), value)
        return self.call_center(node, sig, bound)

    def components(self, node: ast.Node) -> tuple:
        """The constant components of a vector written ``(x, y)`` (None where not constant,
        e.g. ``2 * j``), without reporting anything; () for any other expression."""
        if not isinstance(node, ast.Tuple):
            return ()
        return tuple(self.constant(item) for item in node.items)

    def constant(self, node: ast.Node) -> float | None:
        """The value of a constant number expression (literals, constants, + - * /, unary
        minus), or None; silent (the expression has been checked already)."""
        if isinstance(node, ast.Number):
            value = float(node.value)
            return value if math.isfinite(value) else None
        if isinstance(node, ast.Name):
            info = self.defs.get(node.id)
            if info is not None and info.sort == "constant" and isinstance(info.value, float):
                return info.value
            if info is None and node.id in catalog.MATH_CONSTANTS:
                return float(catalog.MATH_CONSTANTS[node.id])
            return None
        if isinstance(node, ast.Neg):
            value = self.constant(node.operand)
            return -value if value is not None else None
        if isinstance(node, ast.BinOp):
            a, b = self.constant(node.left), self.constant(node.right)
            if a is None or b is None or (node.op == "/" and b == 0):
                return None
            value = _arith(node.op, a, b)
            return value if math.isfinite(value) else None
        return None

    def call_center(self, node: ast.Call, sig, bound) -> _Result:
        arg, of = bound["of"]
        kind = of.kind
        if kind.tag == "pred" and not (kind.single and kind.atoms <= K.POSITION_PREDICATES):
            self.error("E201", "'center' needs a predicate with one region (reach, inside or "
                       "avoid)", arg.value.span,
                       help="give the region itself: 'center(box(...))'")
            return _ERR
        value = None
        if isinstance(of.value, tuple) and of.value and of.value[0] == "box":
            value = tuple((a + b) / 2 for a, b in zip(of.value[1], of.value[2]))
        elif isinstance(of.value, tuple) and of.value and of.value[0] == "ball":
            value = of.value[1]
        return _Result(K.vector(kind.dim), value)

    def call_dist(self, node: ast.Call, sig, bound) -> _Result:
        first = bound["region" if sig.name == "uniform" else "mean"][1]
        return _Result(Kind("dist", first.kind.dim))

    def call_math(self, node: ast.Call, sig, bound) -> _Result:
        _, x = bound["x"]
        if not isinstance(x.value, float):
            return _Result(NUMBER)
        if sig.name == "sqrt" and x.value < 0:
            self.error("E303", f"'sqrt' of a negative number ({fmt(x.value)})", node.span)
            return _Result(NUMBER)
        value = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "abs": abs}[sig.name](
            x.value)
        return _Result(NUMBER, float(value))


_CALL_RULES: dict[str, Callable] = {
    "pred": CallsMixin.call_pred,
    "box": CallsMixin.call_region,
    "ball": CallsMixin.call_region,
    "point": CallsMixin.call_center,
    "dist": CallsMixin.call_dist,
    "number": CallsMixin.call_math,
}
