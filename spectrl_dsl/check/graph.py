"""Strongly connected components, for cyclic-definition errors and definition order.

Top-level definitions may appear in any order (the language is declarative),
so the checker orders them by their references: a definition is checked after
everything it refers to.  A strongly connected component with more than one
member, or a member that refers to itself, is a cycle.  Iterative (Tarjan's
algorithm with an explicit stack): a long chain of definitions does not
exhaust Python's stack.
"""

from __future__ import annotations

from typing import Hashable, Iterable, Mapping, Sequence, TypeVar

__all__ = ["strongly_connected_components", "find_cycle"]

N = TypeVar("N", bound=Hashable)


def strongly_connected_components(nodes: Sequence[N],
                                  edges: Mapping[N, Sequence[N]]) -> list[list[N]]:
    """The SCCs of the graph, each listed after every SCC it has an edge to.

    With edges pointing from a definition to the definitions it uses, the
    result lists dependencies first: a valid checking order.  Deterministic
    for a given order of ``nodes`` and of each edge list.
    """
    index: dict[N, int] = {}
    low: dict[N, int] = {}
    stack: list[N] = []
    on_stack: set[N] = set()
    out: list[list[N]] = []

    def visit(node: N) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)

    for root in nodes:
        if root in index:
            continue
        visit(root)
        work = [(root, iter(edges.get(root, ())))]
        while work:
            node, successors = work[-1]
            for succ in successors:
                if succ not in index:
                    visit(succ)
                    work.append((succ, iter(edges.get(succ, ()))))
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    out.append(component)
    return out


def find_cycle(start: N, members: Iterable[N], edges: Mapping[N, Sequence[N]]) -> list[N]:
    """A shortest cycle through ``start`` inside ``members``: [start, ..., start]."""
    allowed = set(members)
    parents: dict[N, N] = {}
    frontier = [start]
    seen = {start}
    while frontier:
        nxt = []
        for node in frontier:
            for succ in edges.get(node, ()):
                if succ == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return path[::-1] + [start]
                if succ in allowed and succ not in seen:
                    seen.add(succ)
                    parents[succ] = node
                    nxt.append(succ)
        frontier = nxt
    return [start, start]
