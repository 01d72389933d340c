"""Update rules into step functions (phase 2 of ``build_ir``).

A family rewrite ``f[j] -> f[e(j)]`` is the step ``j -> e(j)`` (several rules on one
target compose in source order); ``shift v`` and ``scale c`` of a predicate or of the
initial distribution are collected per target with their constant amounts;
``update_env x op v`` is the step ``x -> x op v`` (``env_step``), composed per parameter.
Errors are E610.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import catalog
from ..diagnostics import Span
from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .kinds import _is_number, _is_vector, _kind
from .symbolic import Const, Expr, RuleRef, Var

__all__ = ["_Rewrite", "_Transform", "RulesMixin"]


@dataclass
class _Rewrite:
    params: tuple[str, ...]      # the definition's parameter names
    step: tuple[Expr, ...]       # new indices as expressions of the params
    rules: list[RuleRef]


@dataclass
class _Transform:
    shifts: list[tuple[object, RuleRef]]   # (number or vector Expr(s), rule)
    scales: list[tuple[Expr, RuleRef]]

    @property
    def rules(self) -> tuple[RuleRef, ...]:
        return tuple(r for _, r in self.shifts) + tuple(r for _, r in self.scales)


class RulesMixin:
    """The builder's update rules (part of ``build._Builder``)."""

    def collect_rules(self, task: ast.TaskDecl, env: ast.EnvDecl) -> None:
        sig = catalog.ENVIRONMENTS.get(env.name)
        self.env_names = (sig.param_names if sig is not None else
                          tuple(a.name for a in env.args if a.name is not None))
        self.env_rules: dict[str, list[tuple[Expr, RuleRef]]] = {}
        self.init_shifts: list[tuple[object, RuleRef]] = []
        self.init_scales: list[tuple[Expr, RuleRef]] = []
        for item in task.updates:
            rule = RuleRef(self.text(item), item.span)
            if isinstance(item, ast.PredRewrite):
                self.add_rewrite(item, rule)
            elif isinstance(item, ast.PredTransform):
                self.target_def(item.name, item.span)
                amount = self.constant_amount(item.amount, item.op, rule)
                t = self.transforms.setdefault(item.name, _Transform([], []))
                (t.shifts if item.op == "shift" else t.scales).append((amount, rule))
            elif isinstance(item, ast.InitTransform):
                amount = self.constant_amount(item.amount, item.op, rule)
                (self.init_shifts if item.op == "shift" else self.init_scales).append(
                    (amount, rule))
            elif isinstance(item, ast.EnvUpdate):
                self.env_rules.setdefault(item.param, []).append((self.env_step(item), rule))

    def target_def(self, name: str, span: Span):
        d = self.defs.get(name)
        if d is None:
            _fail("E610", f"update rule for '{name}', which is not a named predicate or region",
                  span)
        return d

    def add_rewrite(self, item: ast.PredRewrite, rule: RuleRef) -> None:
        d = self.target_def(item.name, item.span)
        if not d.params:
            _fail("E610", f"'{item.name}' is not a family: it has no index to rewrite",
                  item.span, help=f"use `update_pred {item.name} shift ...` to move it")
        if len(item.params) != len(d.params):
            _fail("E610", f"'{item.name}' has {len(d.params)} index(es); the rule names "
                  f"{len(item.params)}", item.span)
        res = item.result
        if not isinstance(res, ast.Index) or res.name != item.name:
            _fail("E610", f"a family rewrite must give a member of the same family "
                  f"('{item.name}[...]')", res.span,
                  help=f"write e.g. `update_pred {item.name}[j] -> {item.name}[j - 1]`")
        if len(res.indices) != len(d.params):
            _fail("E610", f"'{item.name}' takes {len(d.params)} index(es), the rewrite gives "
                  f"{len(res.indices)}", res.span)
        scope = {p: Var(q) for p, q in zip(item.params, d.params)}
        step = self.indices(res.indices, scope, "E610")
        old = self.rewrites.get(item.name)
        if old is None:
            self.rewrites[item.name] = _Rewrite(d.params, tuple(step), [rule])
        else:  # compose in source order: first the old step, then this one
            env = dict(zip(d.params, old.step))
            old.step = tuple(sym.substitute(s, env) for s in step)
            old.rules.append(rule)

    def constant_amount(self, e: ast.Expr, op: str, rule: RuleRef):
        v = self.eval(e, {})
        if op == "scale":
            if not (_is_number(v) and isinstance(v, Const)):
                _fail("E610", f"scale takes a constant number, not {_kind(v)}", e.span)
            return v
        if isinstance(v, Const) or (_is_vector(v) and all(isinstance(x, Const) for x in v)):
            return v
        _fail("E610", f"shift takes a constant number or vector, not {_kind(v)}", e.span)

    def env_step(self, item: ast.EnvUpdate) -> Expr:
        """The step ``x -> e`` of one rule; ``e`` may read every parameter (at instance i)."""
        x = Var(item.param)
        scope: dict[str, object] = {n: Var(n) for n in self.env_names
                                    if n not in self.consts and n not in self.defs}
        scope[item.param] = x
        v = self.eval(item.value, scope)
        if not _is_number(v):
            _fail("E610", f"update_env needs a number, not {_kind(v)}", item.value.span)
        other = sym.free_vars(v) - set(scope)
        if other:
            _fail("E610", f"update_env {item.param} may only use environment parameters and "
                  "constants", item.value.span)
        if item.op == "+=":
            return sym.add(x, v)
        if item.op == "-=":
            return sym.sub(x, v)
        if item.op == "*=":
            return sym.mul(x, v)
        return v

    @staticmethod
    def compose(steps: list[tuple[Expr, RuleRef]], var: str) -> Expr:
        out: Expr = Var(var)
        for step, _ in steps:
            out = sym.substitute(step, {var: out})
        return out
