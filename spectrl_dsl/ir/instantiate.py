"""``instantiate(ir, i)``: the concrete task of instance ``i`` (``spectrl_dsl.values`` objects).

Every instance shares the IR's DAG (the paper's lemma): instantiation only
evaluates the symbolic expressions at ``i``.  With the default
``mode="closed"`` affine rules cost the same at ``i = 10_000`` as at ``i = 1``;
a rule without a closed form iterates its step ``i`` times.

Before evaluating, every ``InstanceCheck`` of the IR is tested at ``i``: an
instance outside what the environment allows (a family index below 0, a mass
that is no longer positive, a negative ``eps``) raises ``SpecError`` (E601,
E602, E603; E604 when a value cannot be computed) naming the instance and the
update rule, with the rule's span.

``mode="iterate"`` evaluates every rule by applying its step ``i`` times
(never a closed form), and :func:`initial_state` / :func:`apply_updates_once`
/ :func:`instance_from_state` apply the update rules one step at a time: the
law ``instantiate(ir, i) == instance_from_state(ir, apply_updates_once^i(
initial_state(ir)))`` is what the tests check the closed forms against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Mapping

from .. import catalog, values
from ..diagnostics import Diagnostic, SpecError
from . import symbolic as sym
from .graph import TaskIR
from .symbolic import INSTANCE, Expr, Iterate, Number
from .terms import (DNormal, DUniform, PAnd, PAtom, POr, PRef, PTrue, SAchieve, SBall, SBox,
                    SEnsuring, SSeq, atoms, dist_exprs, value_exprs)

__all__ = [
    "Instance", "InstanceVertex", "InstanceEdge", "instantiate", "instantiate_at", "UpdateState",
    "initial_state", "apply_updates_once", "instance_from_state", "ir_iterates",
    "check_instance", "instance_exprs",
]

#: Arguments that are whole numbers in ``values.Atom`` (the rest are floats).
_INT_ARGS = frozenset(k for k, c in catalog.ARG_CONSTRAINTS.items() if c in ("int>=0", "int>=1"))


@dataclass(frozen=True)
class InstanceVertex:
    id: str
    region: values.Pred
    final_safety: values.Pred | None = None

    @property
    def final(self) -> bool:
        return self.final_safety is not None


@dataclass(frozen=True)
class InstanceEdge:
    source: str
    dest: str
    target: values.Pred
    safety: values.Pred

    @property
    def key(self) -> tuple[str, str]:
        return (self.source, self.dest)


@dataclass(frozen=True)
class Instance:
    """The concrete task of instance ``index``: same vertex ids and edges as the IR."""

    index: int
    vertices: tuple[InstanceVertex, ...]
    edges: tuple[InstanceEdge, ...]
    initial: str
    finals: tuple[str, ...]
    init: values.Dist
    env_name: str
    gym_id: str | None
    env_params: tuple[tuple[str, float], ...]
    spec: values.SpecV

    def vertex(self, vid: str) -> InstanceVertex:
        for v in self.vertices:
            if v.id == vid:
                return v
        raise KeyError(vid)

    def edge(self, source: str, dest: str) -> InstanceEdge:
        for e in self.edges:
            if e.source == source and e.dest == dest:
                return e
        raise KeyError((source, dest))

    def out_edges(self, vid: str) -> tuple[InstanceEdge, ...]:
        return tuple(e for e in self.edges if e.source == vid)

    def region(self, vid: str) -> values.Pred:
        return self.vertex(vid).region

    @property
    def params(self) -> dict[str, float]:
        """The environment parameters as a fresh dict."""
        return dict(self.env_params)


# --------------------------------------------------------------------------- evaluation


class _Eval:
    def __init__(self, ir: TaskIR, i: int, mode: str,
                 known: Mapping[Iterate, tuple[Number, ...]] | None = None):
        self.ir = ir
        self.env = {INSTANCE: i}
        self.i = i
        self.mode = mode
        self.known = known
        self.memo: dict[int, object] = {}
        #: ``sym.evaluate``'s memo for this instance (``env`` and ``mode`` fixed): each shared
        #: Iterate node evaluated once (not with ``known``, whose replacements are new
        #: objects at every call)
        self.values: dict | None = {} if known is None else None

    def num(self, e: Expr) -> Number:
        if self.known is not None:
            e = _replace_known(e, self.known)
        return sym.evaluate(e, self.env, self.mode, self.values)

    def real(self, e: Expr) -> float:
        return float(self.num(e))

    def vec(self, v: tuple) -> tuple[float, ...]:
        return tuple(self.real(x) for x in v)

    def region(self, r):
        if isinstance(r, SBox):
            return values.Box(self.vec(r.lo), self.vec(r.hi))
        return values.Ball(self.vec(r.center), self.real(r.radius))

    def arg(self, kind: str, name: str, v):
        if v is None:
            return None
        if isinstance(v, tuple):
            return self.vec(v)
        if isinstance(v, (SBox, SBall)):
            return self.region(v)
        if (kind, name) in _INT_ARGS:
            return int(self.num(v))
        return self.real(v)

    def pred(self, p) -> values.Pred:
        key = id(p)
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        if isinstance(p, PRef):
            out = self.pred(p.body)
        elif isinstance(p, PTrue):
            out = values.TrueP()
        elif isinstance(p, PAnd):
            out = values.AndP(self.pred(p.left), self.pred(p.right))
        elif isinstance(p, POr):
            out = values.OrP(self.pred(p.left), self.pred(p.right))
        elif isinstance(p, PAtom):
            out = values.Atom(p.kind, tuple((n, self.arg(p.kind, n, v)) for n, v in p.args))
        else:
            raise TypeError(f"not a predicate: {p!r}")
        self.memo[key] = out
        return out

    def dist(self, d) -> values.Dist:
        if isinstance(d, DUniform):
            return values.Uniform(self.region(d.box))
        if isinstance(d, DNormal):
            return values.Normal(self.vec(d.mean), self.real(d.std), self.real(d.trunc))
        return values.EnvDefault()

    def spec(self, s) -> values.SpecV:
        if isinstance(s, SAchieve):
            return values.SAchieve(self.pred(s.pred))
        if isinstance(s, SEnsuring):
            return values.SEnsuring(self.spec(s.spec), self.pred(s.pred))
        cls = values.SSeq if isinstance(s, SSeq) else values.SChoice
        out = self.spec(s.parts[0])
        for part in s.parts[1:]:  # left-nested, as the parser nests `a; b; c`
            out = cls(out, self.spec(part))
        return out


def _replace_known(e: Expr, known: Mapping[Iterate, tuple[Number, ...]]) -> Expr:
    if isinstance(e, Iterate) and e in known:
        return sym.Const(known[e][e.component])
    if isinstance(e, (sym.Const, sym.Var)):
        return e
    if isinstance(e, sym.Sum):
        return sym.Sum(e.const, tuple((_replace_known(b, known), k) for b, k in e.terms))
    if isinstance(e, (sym.Mul, sym.Div)):
        return type(e)(_replace_known(e.left, known), _replace_known(e.right, known))
    if isinstance(e, sym.Pow):
        return sym.Pow(_replace_known(e.base, known), _replace_known(e.exponent, known))
    if isinstance(e, sym.Func):
        return sym.Func(e.name, _replace_known(e.arg, known))
    if isinstance(e, Iterate):
        return Iterate(e.vars, e.step, tuple(_replace_known(x, known) for x in e.init),
                       _replace_known(e.count, known), e.component, e.closed, e.rules)
    raise TypeError(f"not an expression: {e!r}")


def _phrase(constraint: str) -> str:
    return {"int>=0": "an integer >= 0", "int>=1": "an integer >= 1", "positive": "> 0",
            "nonnegative": ">= 0", "unit": "in (0, 1]", "prob": "in [0, 1]",
            "any": "a finite number"}.get(constraint, constraint)


def _run_checks(ev: _Eval) -> None:
    ir = ev.ir
    diagnostics = []
    for c in ir.checks:
        rule = c.rules[0] if c.rules else None
        span = rule.span if rule is not None else c.span
        notes = tuple(f"rule: {r.text}" for r in c.rules)
        if c.span.line > 0 and rule is not None and c.span != rule.span:
            notes += (f"used at line {c.span.line}, column {c.span.column}",)
        try:
            value = ev.num(c.expr)
            why = catalog.check_constraint(float(value), c.constraint)
        except (sym.SymbolicError, OverflowError) as err:
            diagnostics.append(Diagnostic(
                "E604", f"instance {ev.i}: cannot compute the {c.what}: {err}", span,
                help="the update rules make this value overflow or undefined at this "
                     "instance; limit the instances with `train` / `test`", notes=notes))
            continue
        if why is None:
            continue
        shown = sym.format_number(value) if not isinstance(value, float) else f"{value:g}"
        diagnostics.append(Diagnostic(
            c.code, f"instance {ev.i} is out of range: the {c.what} is {shown}, "
            f"but it must be {_phrase(c.constraint)}", span,
            help=_range_help(ev, c), notes=notes))
    if diagnostics:
        raise SpecError(diagnostics, ir.source, ir.filename)


def _range_help(ev: _Eval, c) -> str:
    """Say which instances are valid, when the first failure is cheap to find."""
    if ev.known is None and isinstance(ev.i, int) and ev.i <= 10_000:
        for k in range(ev.i + 1):
            try:
                value = sym.evaluate(c.expr, {INSTANCE: k}, "closed")
                bad = catalog.check_constraint(float(value), c.constraint) is not None
            except (sym.SymbolicError, OverflowError):
                bad = True
            if bad:
                if k == 0:
                    break
                last = "instance 0" if k == 1 else f"instances 0..{k - 1}"
                return (f"the rules keep it valid for {last} only: limit "
                        f"`train` / `test` to those")
    return "limit the instances with `train` / `test`, or change the update rule"


def _build(ev: _Eval) -> Instance:
    ir = ev.ir
    _run_checks(ev)
    try:
        vertices = tuple(InstanceVertex(v.id, ev.pred(v.region),
                                        None if v.final_safety is None
                                        else ev.pred(v.final_safety)) for v in ir.vertices)
        edges = tuple(InstanceEdge(e.source, e.dest, ev.pred(e.target), ev.pred(e.safety))
                      for e in ir.edges)
        init = ev.dist(ir.init)
        params = tuple((p.name, ev.real(p.value)) for p in ir.env.params)
        spec = ev.spec(ir.spec)
    except (sym.SymbolicError, OverflowError) as err:
        raise SpecError([Diagnostic(
            "E604", f"instance {ev.i}: a value cannot be computed: {err}", ir.span,
            help="limit the instances with `train` / `test`")], ir.source, ir.filename) from None
    return Instance(ev.i, vertices, edges, ir.initial, ir.finals, init, ir.env.name,
                    ir.env.gym_id, params, spec)


def _check_index(i) -> int:
    if isinstance(i, bool) or not isinstance(i, int) or i < 0:
        raise ValueError(f"an instance index is an integer >= 0, got {i!r}")
    return i


def instantiate(ir: TaskIR, i: int, mode: str = "closed") -> Instance:
    """The concrete task of instance ``i`` (``mode="iterate"``: no closed forms)."""
    if mode not in ("closed", "iterate"):
        raise ValueError(f"mode is 'closed' or 'iterate', got {mode!r}")
    return _build(_Eval(ir, _check_index(i), mode))


def instantiate_at(ir: TaskIR, x: float) -> Instance:
    """The task at a real-valued index ``x >= 0``: every closed form of the update rules
    evaluated at ``x`` (at an integer ``x``, instance ``x``'s values). Training samples
    geometry between and beyond the integer instances this way (genrl-ir's
    ``ir_samples``). A :class:`SpecError` (E604) where a rule has no closed form, or a
    value is out of range there."""
    x = float(x)
    if not (x >= 0.0 and math.isfinite(x)):
        raise ValueError(f"a real instance index is a finite number >= 0, got {x!r}")
    return _build(_Eval(ir, x, "real"))


def instance_exprs(ir: TaskIR) -> tuple[Expr, ...]:
    """Every distinct expression ``instantiate`` evaluates (for :func:`check_instance`)."""
    return tuple(dict.fromkeys(_ir_exprs(ir)))


def check_instance(ir: TaskIR, i: int, exprs: tuple[Expr, ...] | None = None) -> None:
    """Raise what ``instantiate(ir, i)`` would raise, without building the instance.

    Runs the IR's instance checks at ``i`` (E601-E603), then evaluates each
    distinct expression once (E604): the cost is the number of distinct
    expressions, not the size of the graph (a 10,000-step sequence of one
    predicate has one).  ``exprs`` is :func:`instance_exprs` of ``ir``, computed
    once for many instances.
    """
    ev = _Eval(ir, _check_index(i), "closed")
    _run_checks(ev)
    try:
        for e in (instance_exprs(ir) if exprs is None else exprs):
            ev.num(e)
    except (sym.SymbolicError, OverflowError) as err:
        raise SpecError([Diagnostic(
            "E604", f"instance {ev.i}: a value cannot be computed: {err}", ir.span,
            help="limit the instances with `train` / `test`")], ir.source, ir.filename) from None


# --------------------------------------------------------------------------- stepwise updates


def _ir_exprs(ir: TaskIR) -> Iterator[Expr]:
    seen: set[int] = set()
    preds = [v.region for v in ir.vertices] + [v.final_safety for v in ir.vertices
                                               if v.final_safety is not None]
    preds += [e.target for e in ir.edges] + [e.safety for e in ir.edges]
    for p in preds:
        for atom in atoms(p):
            if id(atom) in seen:
                continue
            seen.add(id(atom))
            for _, v in atom.args:
                yield from value_exprs(v)
    yield from dist_exprs(ir.init)
    for p in ir.env.params:
        yield p.value
    for c in ir.checks:
        yield c.expr


def ir_iterates(ir: TaskIR) -> tuple[Iterate, ...]:
    """The recurrences of the IR that start from a fixed value (every update rule's state)."""
    found: dict[Iterate, None] = {}
    for e in _ir_exprs(ir):
        for it in sym.iterates(e):
            if it.count == sym.Var(INSTANCE) and not any(
                    sym.depends_on_instance(x) for x in it.init):
                found.setdefault(it)
    return tuple(found)


@dataclass(frozen=True)
class UpdateState:
    """The state of every update rule after ``index`` steps: each recurrence's values."""

    index: int
    values: tuple[tuple[Iterate, tuple[Number, ...]], ...]


def initial_state(ir: TaskIR) -> UpdateState:
    """Instance 0: every recurrence at its initial value."""
    vals = []
    for it in ir_iterates(ir):
        vals.append((it, tuple(sym.evaluate(x, {INSTANCE: 0}) for x in it.init)))
    return UpdateState(0, tuple(vals))


def apply_updates_once(ir: TaskIR, state: UpdateState) -> UpdateState:
    """One application of the update rules: each recurrence takes one step."""
    vals = []
    for it, current in state.values:
        local = dict(zip(it.vars, current))
        vals.append((it, tuple(sym.evaluate(s, local, "iterate") for s in it.step)))
    return UpdateState(state.index + 1, tuple(vals))


def instance_from_state(ir: TaskIR, state: UpdateState) -> Instance:
    """The instance whose rule states are ``state`` (recurrences nested inside others,
    such as a family referenced inside another family's definition, are iterated)."""
    return _build(_Eval(ir, state.index, "iterate", dict(state.values)))
