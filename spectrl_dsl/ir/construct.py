"""Graph construction: DiGraph fragments by DiRL's rules over flat arrays, and the check
that the result is a DAG whose every vertex is reachable from the initial one.

``_GraphBuilder`` builds achieve, ensuring, sequence and choice (docs/ir.md,
"Constructs and their graphs") in one pass: each fragment is a contiguous range of
vertex and edge numbers, so that sequencing never copies a sub-graph (linear in the
size of the result); ``finish`` renumbers the live vertices and edges.
``validate_graph`` is the internal consistency check (E608), in plain Python.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..diagnostics import Span
from .abort import _fail
from .graph import Edge, Vertex
from .terms import TRUE, SPred, conj

__all__ = ["_Frag", "_GraphBuilder", "validate_graph"]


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


def validate_graph(initial: str, vertices, edges, finals, span: Span) -> None:
    """E608 unless the graph is a DAG (no two edges with the same ends) whose every vertex
    lies on a path from ``initial``, which has no incoming edge, and has a final vertex.

    A cycle is reported as the first one a depth-first search meets, from the vertices in
    order and each vertex's out-edges in order: ``v1 -> v2 -> v1``.
    """
    out: dict[str, list[str]] = {v.id: [] for v in vertices}
    indegree: dict[str, int] = dict.fromkeys(out, 0)
    seen = set()
    for e in edges:
        if e.key in seen:
            _fail("E608", f"internal error: two edges {e.source} -> {e.dest}", span)
        seen.add(e.key)
        for end in (e.source, e.dest):
            if end not in out:
                out[end] = []
                indegree[end] = 0
        out[e.source].append(e.dest)
        indegree[e.dest] += 1
    cycle = _find_cycle(out)
    if cycle:
        _fail("E608", "the abstract graph has a cycle: " + " -> ".join(cycle)
              + f" -> {cycle[0]}", span)
    if indegree.get(initial, 0) != 0:
        _fail("E608", "internal error: the initial vertex has incoming edges", span)
    reach = {initial}
    todo = [initial]
    while todo:
        for w in out.get(todo.pop(), ()):
            if w not in reach:
                reach.add(w)
                todo.append(w)
    unreachable = [v.id for v in vertices if v.id not in reach]
    if unreachable or not finals:
        _fail("E608", "internal error: vertices not reachable from the initial vertex: "
              + ", ".join(unreachable), span)


def _find_cycle(out: dict[str, list[str]]) -> list[str]:
    """The vertices of a cycle, in order, from its first vertex on the search path; [] when
    the graph is acyclic (iterative depth-first search: no recursion limit)."""
    state: dict[str, int] = {}  # 1 on the search path, 2 done
    for root in out:
        if root in state:
            continue
        state[root] = 1
        path = [root]
        work = [iter(out[root])]
        while work:
            for w in work[-1]:
                mark = state.get(w)
                if mark == 1:
                    return path[path.index(w):]
                if mark is None:
                    state[w] = 1
                    path.append(w)
                    work.append(iter(out[w]))
                    break
            else:
                work.pop()
                state[path.pop()] = 2
    return []
