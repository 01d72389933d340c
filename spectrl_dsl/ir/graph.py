"""The IR of an inductive task: the abstract graph of the base task, symbolic in ``i``.

``TaskIR`` holds (paper section 3, DiRL's abstract graph ``G = (U, E, u0, F,
beta, Z_safe)``):

* ``vertices``: ``Vertex(id, region, final_safety)``; ids ``v0`` (the initial
  vertex), ``v1``, ... in construction order; ``region`` is the vertex's
  predicate ``beta(u)`` (``true`` for the initial vertex, whose states come from
  the initial distribution), ``final_safety`` the safety a final vertex must
  keep after it is reached (``None`` for the others);
* ``edges``: ``Edge(source, dest, target, safety)``: the edge policy of
  ``source -> dest`` must reach ``target`` (``== dest``'s region) while
  ``safety`` holds;
* ``initial``, ``finals``; ``init`` (the initial distribution), ``env`` (its
  parameters), ``spec`` (the expanded specification), ``learn``, ``train``,
  ``test``; ``checks``: the conditions each instance must meet (a family index
  that stays >= 0, a mass that stays positive) with the rules responsible.

Every number is an ``ir.symbolic.Expr`` of the instance index ``i``; by the
paper's lemma every instance shares this one DAG (``instantiate(ir, i)`` only
evaluates the expressions).  Objects are frozen; spans (and the source text)
are excluded from equality.  ``TaskIR.graph`` is a frozen ``networkx.DiGraph``
view (node attribute ``vertex``, edge attribute ``edge``) for the learning stage; the
accessors below (topological order and path counts included) are plain Python and
return tuples in a deterministic order, so compiling and checking never import networkx.
"""

from __future__ import annotations

import functools
import heapq
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterator

from ..diagnostics import NO_SPAN, Span
from . import symbolic as sym
from .symbolic import Expr, RuleRef
from .terms import (SDist, SPred, SSpec, dist_exprs, dist_str, pred_exprs, pred_str, refs,
                    ref_str)

if TYPE_CHECKING:
    import networkx as nx

__all__ = [
    "Vertex", "Edge", "EnvParam", "EnvIR", "InstanceSet", "LearnSetup", "InstanceCheck",
    "TaskIR", "vertex_index",
]


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False, kw_only=True)


def vertex_index(vid: str) -> int:
    """``"v12"`` -> 12 (vertex ids sort by this, not as strings)."""
    return int(vid[1:])


@dataclass(frozen=True)
class Vertex:
    id: str
    region: SPred
    final_safety: SPred | None = None
    span: Span = _span()

    @property
    def final(self) -> bool:
        return self.final_safety is not None


@dataclass(frozen=True)
class Edge:
    source: str
    dest: str
    target: SPred
    safety: SPred
    span: Span = _span()

    @property
    def key(self) -> tuple[str, str]:
        return (self.source, self.dest)


def count_text(n: int) -> str:
    """An integer as text: exact below 10^12, else its order of magnitude (``about 1.23e45``),
    computed without converting the whole number to decimal."""
    if n < 10 ** 12:
        return str(n)
    shift = max(n.bit_length() - 64, 0)
    log = math.log10(n >> shift) + shift * 0.30102999566398120
    digits = int(math.floor(log))
    mantissa = 10 ** (log - digits)
    if mantissa >= 9.995:
        mantissa, digits = 1.0, digits + 1
    return f"about {mantissa:.2f}e{digits}"


@dataclass(frozen=True)
class EnvParam:
    """An environment parameter: value at instance 0 and at instance ``i``."""

    name: str
    base: Expr
    value: Expr
    constraint: str = "any"
    rules: tuple[RuleRef, ...] = ()
    span: Span = _span()

    @property
    def varies(self) -> bool:
        return sym.depends_on_instance(self.value)


@dataclass(frozen=True)
class EnvIR:
    """``env car2d(noise = 0.1)`` (every catalog parameter, defaults filled in) or
    ``env gym("Pendulum-v1", g = 9.81)`` (``name == "gym"``, only the given parameters)."""

    name: str
    gym_id: str | None
    params: tuple[EnvParam, ...]
    span: Span = _span()

    def param(self, name: str) -> EnvParam:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)


@dataclass(frozen=True)
class InstanceSet:
    """Instance indices: inclusive ranges ``(start, stop)``; ``stop is None`` is open."""

    ranges: tuple[tuple[int, int | None], ...]
    span: Span = _span()

    @property
    def is_open(self) -> bool:
        return any(stop is None for _, stop in self.ranges)

    def __contains__(self, i: int) -> bool:
        return any(start <= i and (stop is None or i <= stop) for start, stop in self.ranges)

    def __iter__(self) -> Iterator[int]:
        """Indices in increasing order without repeats (endless for an open set)."""
        if not self.is_open:
            yield from self.indices()
            return
        i = min(start for start, _ in self.ranges)
        while True:
            if i in self:
                yield i
            i += 1

    def indices(self) -> tuple[int, ...]:
        """Every index of a closed set; for an open set, the closed part and the first
        index of each open range."""
        out: set[int] = set()
        for start, stop in self.ranges:
            out.update(range(start, (start if stop is None else stop) + 1))
        return tuple(sorted(out))

    def __str__(self) -> str:
        if not self.ranges:
            return "(none)"
        return ", ".join(f"{a}.." if b is None else (str(a) if a == b else f"{a}..{b}")
                         for a, b in self.ranges)


@dataclass(frozen=True)
class LearnSetup:
    """``catalog.LEARN_SETTINGS`` defaults with the ``learn { }`` overrides; ``explicit``
    names the keys the file set."""

    settings: tuple[tuple[str, object], ...]
    explicit: tuple[str, ...] = ()
    span: Span = _span()

    def __getitem__(self, key: str):
        for k, v in self.settings:
            if k == key:
                return v
        raise KeyError(key)

    def get(self, key: str, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def as_dict(self) -> dict[str, object]:
        return dict(self.settings)


@dataclass(frozen=True)
class InstanceCheck:
    """A condition every instance must meet: ``catalog.check_constraint(expr(i), constraint)``.

    ``code`` is the diagnostic it raises (E601 family index, E602 environment
    parameter, E603 predicate or distribution argument), ``what`` names the
    quantity (``index of source in source[7 - i]``), ``rules`` the update rules
    that make it change; ``span`` points at the reference or definition.
    """

    code: str
    what: str
    expr: Expr
    constraint: str
    rules: tuple[RuleRef, ...] = ()
    span: Span = _span()


@dataclass(frozen=True)
class TaskIR:
    """A compiled inductive task (see the module docstring)."""

    name: str
    env: EnvIR
    vertices: tuple[Vertex, ...]
    edges: tuple[Edge, ...]
    initial: str
    finals: tuple[str, ...]
    init: SDist
    spec: SSpec
    learn: LearnSetup
    train: InstanceSet
    test: InstanceSet
    checks: tuple[InstanceCheck, ...] = ()
    span: Span = _span()
    source: str | None = field(default=None, compare=False, repr=False, kw_only=True)
    filename: str = field(default="<input>", compare=False, repr=False, kw_only=True)

    # ---- the graph

    @functools.cached_property
    def graph(self) -> nx.DiGraph:
        """The abstract graph as a frozen DiGraph (attributes ``vertex`` and ``edge``).

        The one use of networkx in the compile stage, for the learner (``learn.paths``
        works on networkx graphs): imported here, so that checking and compiling a spec
        never import it."""
        import networkx as nx

        g = nx.DiGraph(name=self.name)
        for v in self.vertices:
            g.add_node(v.id, vertex=v)
        for e in self.edges:
            g.add_edge(e.source, e.dest, edge=e)
        return nx.freeze(g)

    @functools.cached_property
    def _vertex_map(self) -> dict[str, Vertex]:
        return {v.id: v for v in self.vertices}

    @functools.cached_property
    def _edge_map(self) -> dict[tuple[str, str], Edge]:
        return {e.key: e for e in self.edges}

    @functools.cached_property
    def _out(self) -> dict[str, tuple[Edge, ...]]:
        out: dict[str, list[Edge]] = {v.id: [] for v in self.vertices}
        for e in self.edges:
            out[e.source].append(e)
        return {k: tuple(v) for k, v in out.items()}

    @functools.cached_property
    def _in(self) -> dict[str, tuple[Edge, ...]]:
        inc: dict[str, list[Edge]] = {v.id: [] for v in self.vertices}
        for e in self.edges:
            inc[e.dest].append(e)
        return {k: tuple(v) for k, v in inc.items()}

    def vertex(self, vid: str) -> Vertex:
        return self._vertex_map[vid]

    def edge(self, source: str, dest: str) -> Edge:
        return self._edge_map[(source, dest)]

    def out_edges(self, vid: str) -> tuple[Edge, ...]:
        return self._out[vid]

    def in_edges(self, vid: str) -> tuple[Edge, ...]:
        return self._in[vid]

    def is_final(self, vid: str) -> bool:
        return self._vertex_map[vid].final

    @functools.cached_property
    def _topo(self) -> tuple[str, ...]:
        """Kahn's algorithm, the smallest-numbered ready vertex first (what
        ``networkx.lexicographical_topological_sort(graph, key=vertex_index)`` gives)."""
        indegree = {v.id: 0 for v in self.vertices}
        for e in self.edges:
            indegree[e.dest] += 1
        ready = [(vertex_index(vid), vid) for vid, n in indegree.items() if n == 0]
        heapq.heapify(ready)
        order = []
        while ready:
            _, vid = heapq.heappop(ready)
            order.append(vid)
            for e in self._out[vid]:
                indegree[e.dest] -= 1
                if indegree[e.dest] == 0:
                    heapq.heappush(ready, (vertex_index(e.dest), e.dest))
        if len(order) != len(indegree):
            raise ValueError(f"the abstract graph of {self.name!r} has a cycle")
        return tuple(order)

    def topological_order(self) -> tuple[str, ...]:
        """Vertex ids in topological order (ties broken by vertex number)."""
        return self._topo

    def path_count(self) -> int:
        """The number of paths from the initial vertex to a final vertex (no enumeration)."""
        ways = {vid: 0 for vid in self._topo}
        ways[self.initial] = 1
        for vid in self._topo:
            for e in self._out[vid]:
                ways[e.dest] += ways[vid]
        return sum(ways[f] for f in self.finals)

    def path_count_text(self) -> str:
        """``path_count`` as a person reads it: exact up to 12 digits, else ``about 1.23e2399``
        (a nested ``repeat`` can have a count of thousands of digits)."""
        return count_text(self.path_count())

    def paths(self) -> Iterator[tuple[str, ...]]:
        """Every path from the initial vertex to a final vertex, depth first, edges in
        order (there can be exponentially many: take what you need)."""
        stack: list[tuple[str, ...]] = [(self.initial,)]
        while stack:
            path = stack.pop()
            last = path[-1]
            if self.is_final(last):
                yield path
            for e in reversed(self._out[last]):
                stack.append(path + (e.dest,))

    # ---- instance dependence

    def instance_parameters(self) -> tuple[tuple[str, str], ...]:
        """What changes with ``i``, in closed form: ``(label, text)`` pairs, in the order
        env parameters, initial distribution, then named predicates as they occur."""
        out: list[tuple[str, str]] = []
        memo: dict = {}  # terms.Memo: each shared expression printed once
        for p in self.env.params:
            if p.varies:
                out.append((f"env {p.name}", sym.to_str(sym.closed_view(p.value))))
        if any(sym.depends_on_instance(x) for x in dist_exprs(self.init)):
            out.append(("init", dist_str(self.init, memo)))
        seen: set[str] = set()
        for pred in self._all_preds():
            for r in refs(pred):
                label = ref_str(r, memo)
                if label in seen:
                    continue
                seen.add(label)
                deps = (any(sym.depends_on_instance(x) for x in r.indices)
                        or r.shift is not None or r.scale is not None
                        or any(sym.depends_on_instance(x) for x in pred_exprs(r.body)))
                if deps:
                    out.append((label, pred_str(r.body, expand=True, memo=memo)))
        return tuple(out)

    def _all_preds(self) -> Iterator[SPred]:
        for v in self.vertices:
            yield v.region
            if v.final_safety is not None:
                yield v.final_safety
        for e in self.edges:
            yield e.target
            yield e.safety
