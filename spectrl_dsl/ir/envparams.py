"""The environment's parameters: each one's value at instance 0 and at instance ``i``.

Given values (expressions of ``i``) or the catalog's defaults, range-checked at
instance 0 (E602) and recorded as instance checks where they vary; parameters changed
by ``update_env`` rules are ``Iterate`` nodes, those whose steps read each other
iterated together (``env_values``).
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import Span
from ..syntax import ast
from . import symbolic as sym
from .abort import _fail
from .graph import EnvIR, EnvParam
from .kinds import _I, _arg_keys, _is_number
from .symbolic import INSTANCE, Const, Expr

__all__ = ["EnvParamsMixin"]


class EnvParamsMixin:
    """The builder's environment (part of ``build._Builder``)."""

    def build_env(self, decl: ast.EnvDecl, task: ast.TaskDecl) -> EnvIR:
        given: dict[str, tuple[Expr, Span]] = {}
        gym_id = None
        if decl.name == catalog.GYM_ENV:
            positional = [a for a in decl.args if a.name is None]
            if len(positional) != 1 or not isinstance(positional[0].value, ast.String):
                _fail("E605", 'env gym(...) takes the gymnasium id as its one positional '
                      'argument: env gym("Pendulum-v1", g = 9.81)', decl.span)
            gym_id = positional[0].value.value
            specs = None
        else:
            sig = catalog.ENVIRONMENTS.get(decl.name)
            if sig is None:
                _fail("E605", f"unknown environment '{decl.name}'", decl.span)
            specs = sig.params
        names = [p.name for p in specs] if specs is not None else []
        args = [a for a in decl.args if not (decl.name == catalog.GYM_ENV and a.name is None)]
        for key, a in _arg_keys(decl.name, names, args, closed=specs is not None):
            v = self.eval(a.value, {})
            if not _is_number(v) or (sym.free_vars(v) - {INSTANCE}):
                _fail("E605", f"environment parameter '{key}' must be a number (of 'i')",
                      a.value.span)
            given[key] = (v, a.span)
        base: list[tuple[str, Expr, str, Span]] = []
        if specs is not None:
            for p in specs:
                value, span = given.get(p.name, (Const(sym.exact(p.default)), decl.span))
                base.append((p.name, value, p.constraint, span))
        else:
            for key, (value, span) in given.items():
                base.append((key, value, "any", span))
        known = {b[0] for b in base}
        for name, steps in self.env_rules.items():
            if name not in known:
                span = steps[0][1].span
                if specs is None:
                    _fail("E610", f"update_env {name}: give its value at instance 0 in "
                          f'env gym("{gym_id}", {name} = ...)', span)
                _fail("E610", f"{decl.name} has no parameter '{name}'", span)
        params = []
        values = self.env_values(base)
        for name, given_value, constraint, span in base:
            value = sym.substitute(given_value, {INSTANCE: Const(0)})  # at instance 0
            why = catalog.check_constraint(float(value.value), constraint)
            if why is not None:
                _fail("E602", f"environment parameter {name} = "
                      f"{sym.format_number(value.value)} {why}", span)
            steps = self.env_rules.get(name, [])
            rules = tuple(r for _, r in steps)
            sym_value = values[name]
            if steps:
                self.check("E602", f"environment parameter {name}", sym_value, constraint,
                           rules, steps[0][1].span)
            elif sym.depends_on_instance(sym_value):  # written as an expression of i
                self.check("E602", f"environment parameter {name}", sym_value, constraint,
                           (), span)
            params.append(EnvParam(name, value, sym_value, constraint, rules, span=span))
        return EnvIR(decl.name, gym_id, tuple(params), span=decl.span)

    def env_values(self, base) -> dict[str, Expr]:
        """Each parameter's value at instance i.

        A parameter without rules is its env-line value (an expression of ``i`` or a
        number).  The rules of a parameter compose in source order into one step;
        a step that reads only its own parameter is a one-variable ``Iterate``; steps
        that read other parameters are iterated together, as one ``Iterate`` over the
        parameters they read (directly or through others), each step reading the
        values of instance i (a simultaneous update).  A parameter without rules
        read by a rule is a constant there.
        """
        given = {name: value for name, value, _, _ in base}
        out: dict[str, Expr] = dict(given)
        steps: dict[str, Expr] = {}
        for name, rules in self.env_rules.items():
            if sym.depends_on_instance(given[name]):
                _fail("E610", f"update_env {name}: '{name}' already varies with the instance "
                      "index on the env line", rules[0][1].span)
            step = self.compose(rules, name)
            fixed = {q: given[q] for q in sym.free_vars(step)
                     if q != name and q in given and q not in self.env_rules}
            for q, v in fixed.items():
                if sym.depends_on_instance(v):
                    _fail("E610", f"update_env {name} reads '{q}', which varies with the "
                          "instance index on the env line", rules[0][1].span)
            steps[name] = sym.substitute(step, fixed)
        order = [name for name, _, _, _ in base]
        for name in steps:
            group, todo = {name}, [name]
            while todo:  # the parameters this one's step reads, directly or not
                for q in sym.free_vars(steps[todo.pop()]):
                    if q in steps and q not in group:
                        group.add(q)
                        todo.append(q)
            rules = tuple(r for q in order if q in group for _, r in self.env_rules[q])
            if group == {name}:
                out[name] = sym.make_iterate((name,), (steps[name],), (given[name],), _I, 0,
                                             rules=tuple(r for _, r in self.env_rules[name]))
                continue
            members = tuple(q for q in order if q in group)
            out[name] = sym.make_iterate(members, tuple(steps[q] for q in members),
                                         tuple(given[q] for q in members), _I,
                                         members.index(name), rules=rules)
        return out
