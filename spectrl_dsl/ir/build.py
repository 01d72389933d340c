"""Checked AST -> ``TaskIR``: the abstract graph of the base task, symbolic in ``i``.

Phases of :func:`build_ir` (pure: no I/O, no global state):

1. **declarations**: the environment, constants (evaluated in order),
   regions, predicates, named specs, the task, ``train``/``test``/``learn``;
2. **update rules**, in source order, into step functions: a family rewrite
   ``f[j] -> f[e(j)]`` gives the step ``j -> e(j)``; several rules on one
   target compose in source order per step; ``shift v`` accumulates an offset
   (``o -> o + v``), ``scale c`` a factor (``s -> s*c``), ``update_env x op v``
   the step ``x -> x op v``.  Each quantity changed by rules is an
   ``Iterate`` node of its step from the base value, ``i`` times, with the
   closed form when the step is affine (``ir.symbolic``); env rules that read
   other ruled parameters are one ``Iterate`` over all of them;
3. **specification**: named specs and ``repeat`` forms expanded, ``always b``
   built as ``achieve true ensuring b``, predicates evaluated (a reference to
   a named predicate at instance ``i`` is its definition with the family
   indices rewritten ``i`` times, then shifted and scaled ``i`` times; the
   name ``i`` written in a definition, the init or the env line is the
   instance index itself, ``Var("i")``, 0 inside predicates the init reads);
4. **abstract graph** by DiRL's rules (docs/ir.md, "Constructs and their
   graphs"): achieve, ensuring, sequence (each final of G1 gets copies of
   G2's initial out-edges: several finals share one copy of G2), or (a new
   initial vertex), built in one pass over flat arrays, each fragment a
   contiguous range of vertex and edge numbers, so that sequencing never
   copies a sub-graph: linear in the size of the result;
5. **validation**: the result is a DAG whose every vertex lies on a path from
   the initial vertex; per-instance conditions (family indices >= 0,
   parameter constraints) are collected as ``InstanceCheck``s for
   ``instantiate``; the ones that do not depend on ``i`` are checked now.

Errors are ``SpecError``s with codes E601-E611 (docs/ir.md, "Diagnostics").
The checker (``spectrl_dsl.check``) runs first and reports most mistakes in
the user's terms; the ones here are the compiler's own, or a defence when it
is bypassed.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass, replace
from typing import Iterable

import networkx as nx

from .. import catalog
from ..diagnostics import NO_SPAN, Diagnostic, Span, SpecError
from ..syntax import ast
from . import symbolic as sym
from .graph import (Edge, EnvIR, EnvParam, InstanceCheck, InstanceSet, LearnSetup, TaskIR,
                    Vertex)
from .symbolic import INSTANCE, Const, Expr, RuleRef, Var
from .terms import (TRUE, DEnvDefault, DNormal, DUniform, PAnd, PAtom, POr, PRef, PTrue,
                    SAchieve, SBall, SBox, SChoice, SDist, SEnsuring, SPred, SSeq, SSpec,
                    atoms, conj, ref_str)

__all__ = ["build_ir", "DEFAULT_TRAIN"]

#: ``train`` when the file has none (design.md: |T| = 6, the paper's common setting).
DEFAULT_TRAIN = ((0, 5),)

_I = Var(INSTANCE)

#: Chains of ``and`` / ``or`` up to this long nest to the left; longer ones are balanced.
_FOLD_LEFT = 32


class _Abort(Exception):
    """Internal: one diagnostic, raised as SpecError by build_ir."""

    def __init__(self, diagnostic: Diagnostic):
        self.diagnostic = diagnostic


def _fail(code: str, message: str, span: Span = NO_SPAN, help: str | None = None,
          notes: tuple[str, ...] = ()):
    raise _Abort(Diagnostic(code, message, span, help=help, notes=notes))


def build_ir(module: ast.Module, source: str | None = None,
             filename: str = "<input>") -> TaskIR:
    """The IR of a checked module (see the module docstring for the phases).

    Raises ``SpecError`` (E6xx; E006 for a spec nested too deeply).  The cyclic
    garbage collector is paused while building (and restored after): the
    builder allocates many small objects and no cycles, and CPython's
    generational collections would otherwise make a large build superlinear
    (measured: 1.41x the time per edge from 1,000 to 4,000 edges, 1.0x paused).
    """
    paused = gc.isenabled()
    gc.disable()
    try:
        return _Builder(module, source).build(filename)
    except _Abort as abort:
        raise SpecError([abort.diagnostic], source, filename) from None
    except RecursionError:
        raise SpecError([Diagnostic("E006", "specification nested too deeply to compile",
                                    Span.point(1, 1),
                                    help="split it into named predicates and specs")],
                        source, filename) from None
    finally:
        if paused:
            gc.enable()


# --------------------------------------------------------------------------- helpers


def _arg_keys(owner: str, names: list[str], args, closed: bool = True):
    """Pair each argument with its parameter name: positional ones in ``names`` order, keyword
    ones by name (with ``closed``, a name not in ``names`` is E605)."""
    k = 0
    for a in args:
        if a.name is None:
            if k >= len(names):
                _fail("E605", f"{owner} takes at most {len(names)} arguments", a.span)
            key = names[k]
            k += 1
        else:
            key = a.name
            if closed and key not in names:
                _fail("E605", f"{owner} has no parameter '{key}'", a.span)
        yield key, a


def _is_number(v) -> bool:
    return isinstance(v, (Const, sym.Sum, sym.Mul, sym.Div, sym.Pow, sym.Func, sym.Iterate,
                          Var))


def _is_vector(v) -> bool:
    return isinstance(v, tuple) and all(_is_number(x) for x in v)


def _is_pred(v) -> bool:
    return isinstance(v, (PAtom, PTrue, PAnd, POr, PRef))


def _kind(v) -> str:
    if _is_number(v):
        return "a number"
    if _is_vector(v):
        return f"a {len(v)}-vector"
    if isinstance(v, (SBox, SBall)):
        return "a region"
    if _is_pred(v):
        return "a predicate"
    if isinstance(v, (DUniform, DNormal)):
        return "a distribution"
    if isinstance(v, str):
        return "a string"
    return "a value of unknown kind"


def _vadd(a: tuple, b: tuple) -> tuple:
    return tuple(sym.add(x, y) for x, y in zip(a, b))


@dataclass
class _Frag:
    """A sub-graph under construction: vertices [v_lo, v_hi), edges [e_lo, e_hi)."""

    initial: int
    finals: tuple[int, ...]
    v_lo: int
    v_hi: int
    e_lo: int
    e_hi: int


class _GraphBuilder:
    """DiRL's construction over flat arrays (dead entries are tombstones)."""

    def __init__(self):
        self.region: list[SPred] = []
        self.fsafe: list[SPred | None] = []
        self.valive: list[bool] = []
        self.vspan: list[Span] = []
        self.out: list[list[int]] = []
        self.src: list[int] = []
        self.dst: list[int] = []
        self.target: list[SPred] = []
        self.safety: list[SPred] = []
        self.ealive: list[bool] = []
        self.espan: list[Span] = []

    def _vertex(self, region: SPred, span: Span) -> int:
        self.region.append(region)
        self.fsafe.append(None)
        self.valive.append(True)
        self.vspan.append(span)
        self.out.append([])
        return len(self.region) - 1

    def _edge(self, u: int, v: int, target: SPred, safety: SPred, span: Span) -> int:
        self.src.append(u)
        self.dst.append(v)
        self.target.append(target)
        self.safety.append(safety)
        self.ealive.append(True)
        self.espan.append(span)
        self.out[u].append(len(self.src) - 1)
        return len(self.src) - 1

    def _kill_vertex(self, u: int) -> None:
        self.valive[u] = False
        self.out[u] = []

    def achieve(self, p: SPred, span: Span) -> _Frag:
        u0 = self._vertex(TRUE, span)
        u1 = self._vertex(p, span)
        self.fsafe[u1] = TRUE
        e = self._edge(u0, u1, p, TRUE, span)
        return _Frag(u0, (u1,), u0, u1 + 1, e, e + 1)

    def ensuring(self, g: _Frag, b: SPred) -> _Frag:
        for e in range(g.e_lo, g.e_hi):
            if self.ealive[e]:
                self.target[e] = conj(self.target[e], b)
                self.safety[e] = conj(self.safety[e], b)
        for v in range(g.v_lo, g.v_hi):
            if self.valive[v] and v != g.initial:
                self.region[v] = conj(self.region[v], b)
        for f in g.finals:
            self.fsafe[f] = conj(self.fsafe[f], b)
        return g

    def sequence(self, g1: _Frag, g2: _Frag) -> _Frag:
        starts = [e for e in self.out[g2.initial] if self.ealive[e]]
        for f in g1.finals:
            keep = self.fsafe[f]
            for e in starts:
                self._edge(f, self.dst[e], self.target[e], conj(keep, self.safety[e]),
                           self.espan[e])
            self.fsafe[f] = None
        for e in starts:
            self.ealive[e] = False
        self._kill_vertex(g2.initial)
        return _Frag(g1.initial, g2.finals, g1.v_lo, g2.v_hi, g1.e_lo, len(self.src))

    def choice(self, frags: list[_Frag], span: Span) -> _Frag:
        """``g1 or g2 or ...``: one new initial vertex takes every operand's initial
        out-edges (n-ary, so a chain of n choices moves each edge once)."""
        o = self._vertex(TRUE, span)
        for g in frags:
            for e in self.out[g.initial]:
                if self.ealive[e]:
                    self.src[e] = o
                    self.out[o].append(e)
            self._kill_vertex(g.initial)
        finals = tuple(f for g in frags for f in g.finals)
        return _Frag(o, finals, frags[0].v_lo, o + 1, frags[0].e_lo, len(self.src))

    def finish(self, g: _Frag) -> tuple[str, tuple[Vertex, ...], tuple[Edge, ...], tuple[str, ...]]:
        """Renumber: the initial vertex is v0, the others in construction order."""
        order = [g.initial] + [v for v in range(len(self.region))
                               if self.valive[v] and v != g.initial]
        ids = {v: f"v{k}" for k, v in enumerate(order)}
        vertices = tuple(Vertex(ids[v], self.region[v], self.fsafe[v], span=self.vspan[v])
                         for v in order)
        live = [e for e in range(len(self.src)) if self.ealive[e]]
        pos = {v: k for k, v in enumerate(order)}
        live.sort(key=lambda e: (pos[self.src[e]], pos[self.dst[e]]))
        edges = tuple(Edge(ids[self.src[e]], ids[self.dst[e]], self.target[e], self.safety[e],
                           span=self.espan[e]) for e in live)
        finals = tuple(ids[f] for f in sorted(g.finals, key=pos.__getitem__))
        return ids[g.initial], vertices, edges, finals


# --------------------------------------------------------------------------- rules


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


_ARG_CONSTRAINTS: dict[str, tuple[tuple[str, str], ...]] = {
    "reach": (("eps", "nonnegative"),),
    "hold_angle": (("eps", "nonnegative"), ("steps", "int>=1")),
    "reach_angle": (("eps", "nonnegative"),),
    "above": (("dim", "int>=0"),),
    "below": (("dim", "int>=0"),),
}

#: Per predicate kind: (argument moved by ``shift``, argument resized by ``scale``).
_TRANSFORMABLE: dict[str, tuple[str | None, str | None]] = {
    "reach": ("target", "eps"),
    "inside": ("region", "region"),
    "avoid": ("region", "region"),
    "hold_angle": ("target", "eps"),
    "reach_angle": ("target", "eps"),
    "tip_above": ("height", None),
    "above": ("value", None),
    "below": ("value", None),
}


#: The most copies of ``repeat`` bodies one file may unroll into (docs/ir.md, E607).
MAX_REPEAT_STEPS = 100_000


class _Builder:
    def _expand(self, steps: int, span) -> None:
        """Count ``steps`` more copies of a ``repeat`` body; E607 past ``MAX_REPEAT_STEPS``
        copies in one file (memory stays bounded however large a count is written)."""
        self._expanded = getattr(self, "_expanded", 0) + steps
        if steps > MAX_REPEAT_STEPS or self._expanded > MAX_REPEAT_STEPS:
            _fail("E607", f"repeat unrolls to {self._expanded} copies of its body in this file; "
                          f"at most {MAX_REPEAT_STEPS}", span,
                  help="a repeat is unrolled into the abstract graph: use a smaller count")

    def __init__(self, module: ast.Module, source: str | None):
        self.module = module
        self.source = source
        self.consts: dict[str, object] = {}
        self.defs: dict[str, ast.RegionDef | ast.PredDef] = {}
        self.specs: dict[str, ast.SpecDef] = {}
        self.rewrites: dict[str, _Rewrite] = {}
        self.transforms: dict[str, _Transform] = {}
        self.ref_cache: dict[tuple, object] = {}
        #: ``offset``/``factor`` of a rule list, by (id, length, dimension): every reference
        #: to a moved predicate shares its Iterate nodes (built and printed once).
        self.move_cache: dict[tuple, tuple[list, object]] = {}
        self.active: list[str] = []   # definitions being expanded (recursion check)
        self.base_only = False        # evaluate references at instance 0 (the init)
        #: What the name ``i`` (the instance index) stands for; None where it cannot be used.
        self.instance_value: Expr | None = None
        self.checks: dict[tuple, InstanceCheck] = {}
        self.graph = _GraphBuilder()

    # ---- source text of a node (for rule descriptions)

    def text(self, node: ast.Node) -> str:
        """The node's source text, whitespace collapsed (falls back to a rendering)."""
        return " ".join(self._text(node).split())

    def _text(self, node: ast.Node) -> str:
        span = node.span
        if self.source and span.line > 0:
            lines = self.source.splitlines()
            if span.end_line <= len(lines):
                if span.line == span.end_line:
                    return lines[span.line - 1][span.column - 1: span.end_column - 1]
                parts = [lines[span.line - 1][span.column - 1:]]
                parts += lines[span.line: span.end_line - 1]
                parts.append(lines[span.end_line - 1][: span.end_column - 1])
                return " ".join(p.strip() for p in parts)
        return _ast_text(node)

    # ---- the phases

    def build(self, filename: str) -> TaskIR:
        decls = self.module.decls
        tasks = [d for d in decls if isinstance(d, ast.TaskDecl)]
        if not tasks:
            _fail("E609", "the file declares no task", Span.point(1, 1),
                  help="add `task NAME { spec ... }`")
        if len(tasks) > 1:
            _fail("E609", "more than one task in one file", tasks[1].span,
                  help="put each task in its own .spec file")
        task = tasks[0]
        envs = [d for d in decls if isinstance(d, ast.EnvDecl)]
        if not envs:
            _fail("E609", "the file declares no environment", Span.point(1, 1),
                  help="add e.g. `env car2d`")
        for d in decls:
            if isinstance(d, ast.ConstDef):
                self.consts[d.name] = self.eval(d.value, {})
            elif isinstance(d, (ast.RegionDef, ast.PredDef)):
                self.defs[d.name] = d
            elif isinstance(d, ast.SpecDef):
                self.specs[d.name] = d
        self.collect_rules(task, envs[0])
        self.instance_value = _I  # from here on, `i` is the instance index
        env = self.build_env(envs[0], task)
        spec_item = next((it for it in task.items if isinstance(it, ast.SpecItem)), None)
        if spec_item is None:
            _fail("E609", f"task '{task.name}' has no spec", task.span,
                  help="add `spec achieve ...` to the task")
        spec, frag = self.spec(spec_item.spec, {})
        init = self.build_init(task)
        initial, vertices, edges, finals = self.graph.finish(frag)
        self.validate_graph(initial, vertices, edges, finals, spec_item.span)
        self.collect_checks(vertices, edges, init)
        train = self.instances(decls, ast.TrainDecl, DEFAULT_TRAIN)
        test = self.instances(decls, ast.TestDecl, ())
        learn = self.learn(decls)
        return TaskIR(task.name, env, vertices, edges, initial, finals, init, spec, learn,
                      train, test, tuple(self.checks.values()), span=task.span,
                      source=self.source, filename=filename)

    # ---- rules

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

    # ---- environment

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

    # ---- initial distribution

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

    # ---- expressions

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

    # ---- references to named predicates and regions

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

    # ---- specifications and the graph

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

    # ---- validation

    def validate_graph(self, initial, vertices, edges, finals, span: Span) -> None:
        g = nx.DiGraph()
        g.add_nodes_from(v.id for v in vertices)
        seen = set()
        for e in edges:
            if e.key in seen:
                _fail("E608", f"internal error: two edges {e.source} -> {e.dest}", span)
            seen.add(e.key)
            g.add_edge(e.source, e.dest)
        if not nx.is_directed_acyclic_graph(g):
            cycle = nx.find_cycle(g)
            _fail("E608", "the abstract graph has a cycle: "
                  + " -> ".join(u for u, _ in cycle) + f" -> {cycle[0][0]}", span)
        if g.in_degree(initial) != 0:
            _fail("E608", "internal error: the initial vertex has incoming edges", span)
        reach = nx.descendants(g, initial) | {initial}
        unreachable = [v.id for v in vertices if v.id not in reach]
        if unreachable or not finals:
            _fail("E608", "internal error: vertices not reachable from the initial vertex: "
                  + ", ".join(unreachable), span)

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
            self.check("E603", "std of the initial distribution", init.std, "nonnegative",
                       (), init.span)
            self.check("E603", "trunc of the initial distribution", init.trunc, "nonnegative",
                       (), init.span)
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
            self.check("E603", f"radius of {what}", r.radius, "nonnegative", (), span)
            return
        for k, (a, b) in enumerate(zip(r.lo, r.hi)):
            self.check("E603", f"width {k + 1} (hi - lo) of {what}", sym.sub(b, a),
                       "nonnegative", (), span)

    # ---- train, test, learn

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


def _all_preds(vertices, edges) -> Iterable[SPred]:
    for v in vertices:
        yield v.region
        if v.final_safety is not None:
            yield v.final_safety
    for e in edges:
        yield e.target
        yield e.safety


def _respan(value, span: Span):
    if isinstance(value, PRef) and value.span != span:
        return PRef(value.name, value.indices, value.shift, value.scale, value.body, span=span)
    return value


def _ast_text(node) -> str:
    """A rough rendering of an AST node, used when the source text is not at hand."""
    if isinstance(node, ast.Number):
        return sym.format_number(sym.exact(node.value))
    if isinstance(node, ast.String):
        return f'"{node.value}"'
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Index):
        return f"{node.name}[{', '.join(_ast_text(x) for x in node.indices)}]"
    if isinstance(node, ast.Tuple):
        return f"({', '.join(_ast_text(x) for x in node.items)})"
    if isinstance(node, ast.Neg):
        return f"-{_ast_text(node.operand)}"
    if isinstance(node, ast.BinOp):
        return f"{_ast_text(node.left)} {node.op} {_ast_text(node.right)}"
    if isinstance(node, ast.Call):
        args = ", ".join((f"{a.name} = " if a.name else "") + _ast_text(a.value)
                         for a in node.args)
        return f"{node.func}({args})"
    if isinstance(node, ast.PredRewrite):
        return f"update_pred {node.name}[{', '.join(node.params)}] -> {_ast_text(node.result)}"
    if isinstance(node, ast.PredTransform):
        return f"update_pred {node.name} {node.op} {_ast_text(node.amount)}"
    if isinstance(node, ast.InitTransform):
        return f"update_init {node.op} {_ast_text(node.amount)}"
    if isinstance(node, ast.EnvUpdate):
        return f"update_env {node.param} {node.op} {_ast_text(node.value)}"
    return type(node).__name__
