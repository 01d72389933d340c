"""Best-probability paths through the abstract graph and Algorithm 2's datasets.

Pure bookkeeping over a networkx ``DiGraph`` (any hashable node ids), with no
torch: given the estimated success probability ``p[e][i]`` of each edge's policy
for each training instance ``i``, GenRL's phase 1 (paper, section 5) records

    P(u0, i) = 1,   P(u, i) = max_{w->u} P(w, i) * p_i(w->u)
    bestIn(u0, i) = {},   bestIn(u, i) = argmax_{w} P(w, i) * p_i(w->u)

vertex by vertex in topological order; phase 2 (appendix, Algorithm 2) walks
back from the final vertices to find, per edge ``e``, the instances ``D_e``
whose best path uses ``e``, and builds one dataset per branching vertex.

Determinism: vertices are visited in ``nx.lexicographical_topological_sort``
order, keyed by the node ids themselves when they are mutually comparable and
by ``repr`` otherwise; that *canonical order* also orders in-edges, out-edges,
``bestIn`` sets and finals. Two values within ``tie_tol`` (absolute, default
``1e-9``) of the maximum are ties: ``bestIn`` keeps all of them in canonical
order. A vertex no path reaches with positive probability for instance ``i``
has ``P = 0`` and an empty ``bestIn``.

Where this differs from the paper's Algorithm 2 pseudocode (see
docs/algorithm.md): the pseudocode adds ``i`` to the edge ``v -> u`` whenever
``v`` is in ``bestIn(u, i)``, even if ``u`` itself is not on ``i``'s best path
(and it names the edge ``u -> v``); here ``i`` is added only along its best
path(s), i.e. from the best final vertex of ``i`` backwards. Vertices are
processed in reverse canonical topological order, which is the order the
pseudocode's queue produces, and also covers sinks that are not final.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

__all__ = [
    "PathError",
    "PathTable",
    "canonical_order",
    "vertex_probabilities",
    "best_paths",
    "empty_table",
    "instance_edges",
    "best_path",
    "GuardDataset",
    "guard_datasets",
]

Node = Hashable
Edge = tuple[Node, Node]
EdgeSuccess = Mapping[Edge, Mapping[int, float]]


class PathError(ValueError):
    """A graph or probability table that the path bookkeeping cannot use."""


def canonical_order(graph: nx.DiGraph) -> list[Node]:
    """The deterministic topological order used everywhere in this module."""
    if not nx.is_directed_acyclic_graph(graph):
        cycle = nx.find_cycle(graph)
        raise PathError(f"the abstract graph must be a DAG; it has the cycle {cycle}")
    nodes = list(graph.nodes)
    try:
        ranked = sorted(nodes)
    except TypeError:
        ranked = sorted(nodes, key=repr)
    rank = {n: r for r, n in enumerate(ranked)}
    return list(nx.lexicographical_topological_sort(graph, key=rank.__getitem__))


@dataclass
class PathTable:
    """``P(u, i)`` and ``bestIn(u, i)`` for every vertex and training instance."""

    graph: nx.DiGraph
    initial: Node
    finals: tuple[Node, ...]
    instances: tuple[int, ...]
    order: tuple[Node, ...]
    prob: dict[Node, dict[int, float]] = field(default_factory=dict)
    best_in: dict[Node, dict[int, tuple[Node, ...]]] = field(default_factory=dict)
    tie_tol: float = 1e-9

    def rank(self, node: Node) -> int:
        return self._rank[node]

    def __post_init__(self) -> None:
        self._rank = {n: r for r, n in enumerate(self.order)}

    def out_edges(self, u: Node) -> list[Edge]:
        """Out-edges of ``u`` in canonical order of their targets."""
        return sorted(self.graph.out_edges(u), key=lambda e: self._rank[e[1]])

    def best_finals(self, i: int) -> tuple[Node, ...]:
        """The final vertices of maximal ``P(f, i)`` (empty when all are 0), canonical order."""
        values = {f: self.prob[f][i] for f in self.finals}
        top = max(values.values(), default=0.0)
        if top <= 0:
            return ()
        return tuple(f for f in self.finals if values[f] >= top - self.tie_tol)

    def best_path_to(self, u: Node, i: int) -> tuple[Node, ...] | None:
        """The best-probability path ``u0 -> ... -> u`` for instance ``i`` (first of each
        ``bestIn`` tie), or None when ``P(u, i) = 0``. This is the path along which
        the state distribution ``eta_i^u`` is induced."""
        if self.prob[u][i] <= 0:
            return None
        path = [u]
        while path[-1] != self.initial:
            path.append(self.best_in[path[-1]][i][0])
        return tuple(reversed(path))

    def success(self, i: int) -> float:
        """``max_f P(f, i)``: the estimated success of instance ``i``'s best path."""
        return max((self.prob[f][i] for f in self.finals), default=0.0)


def _new_table(graph: nx.DiGraph, initial: Node, finals: Iterable[Node], instances: Iterable[int],
               tie_tol: float) -> PathTable:
    if initial not in graph:
        raise PathError(f"the initial vertex {initial!r} is not in the graph")
    finals = list(finals)
    missing = [f for f in finals if f not in graph]
    if missing:
        raise PathError(f"final vertices {missing!r} are not in the graph")
    order = canonical_order(graph)
    rank = {n: r for r, n in enumerate(order)}
    finals_sorted = tuple(sorted(set(finals), key=rank.__getitem__))
    instances = tuple(sorted(set(int(i) for i in instances)))
    return PathTable(graph=graph, initial=initial, finals=finals_sorted, instances=instances,
                     order=tuple(order), tie_tol=tie_tol)


def vertex_probabilities(table: PathTable, u: Node, edge_success: EdgeSuccess) -> None:
    """Fill ``P(u, .)`` and ``bestIn(u, .)`` from ``u``'s in-edges.

    Every predecessor of ``u`` must already be filled (canonical order
    guarantees it), and ``edge_success[(w, u)][i]`` must be given for every
    in-edge and instance. Algorithm 1 calls this once per vertex, after the
    policies of ``u``'s in-edges have been learned and measured.
    """
    if u == table.initial:
        table.prob[u] = {i: 1.0 for i in table.instances}
        table.best_in[u] = {i: () for i in table.instances}
        return
    preds = sorted(table.graph.predecessors(u), key=table.rank)
    prob: dict[int, float] = {}
    best: dict[int, tuple[Node, ...]] = {}
    for i in table.instances:
        values = []
        for w in preds:
            if w not in table.prob:
                raise PathError(f"vertex {w!r} is processed after its successor {u!r}")
            values.append(table.prob[w][i] * _success(edge_success, (w, u), i))
        top = max(values, default=0.0)
        prob[i] = top
        best[i] = () if top <= 0 else tuple(
            w for w, v in zip(preds, values) if v >= top - table.tie_tol)
    table.prob[u] = prob
    table.best_in[u] = best


def _success(edge_success: EdgeSuccess, edge: Edge, i: int) -> float:
    try:
        value = float(edge_success[edge][i])
    except KeyError:
        raise PathError(f"no success probability for edge {edge[0]!r} -> {edge[1]!r}, "
                        f"instance {i}") from None
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        raise PathError(f"success probability of edge {edge[0]!r} -> {edge[1]!r}, instance {i} "
                        f"must lie in [0, 1], got {value!r}")
    return value


def best_paths(graph: nx.DiGraph, initial: Node, finals: Iterable[Node], edge_success: EdgeSuccess,
               instances: Iterable[int], tie_tol: float = 1e-9) -> PathTable:
    """Phase 1's bookkeeping for the whole graph at once (see :func:`vertex_probabilities`)."""
    table = _new_table(graph, initial, finals, instances, tie_tol)
    for u in table.order:
        vertex_probabilities(table, u, edge_success)
    return table


def empty_table(graph: nx.DiGraph, initial: Node, finals: Iterable[Node], instances: Iterable[int],
                tie_tol: float = 1e-9) -> PathTable:
    """A table to fill vertex by vertex with :func:`vertex_probabilities`."""
    return _new_table(graph, initial, finals, instances, tie_tol)


def instance_edges(table: PathTable) -> dict[Edge, tuple[int, ...]]:
    """Algorithm 2's backward traversal: ``D_e`` for every edge (sorted instance tuples).

    ``i`` is in ``D_e`` iff ``e`` lies on a best-probability path of ``i`` from
    the initial vertex to one of ``i``'s best final vertices (ties included).
    Instances whose every final has ``P = 0`` appear in no ``D_e``.
    """
    _check_complete(table)
    on_path: dict[Node, set[int]] = {u: set() for u in table.order}
    for i in table.instances:
        for f in table.best_finals(i):
            on_path[f].add(i)
    sets: dict[Edge, set[int]] = {e: set() for e in table.graph.edges}
    for u in reversed(table.order):
        for i in sorted(on_path[u]):
            for w in table.best_in[u][i]:
                sets[(w, u)].add(i)
                on_path[w].add(i)
    ordered = sorted(sets, key=lambda e: (table.rank(e[0]), table.rank(e[1])))
    return {e: tuple(sorted(sets[e])) for e in ordered}


def best_path(table: PathTable, i: int, edges: Mapping[Edge, Sequence[int]] | None = None) -> tuple[Node, ...] | None:
    """Instance ``i``'s best path from the initial vertex to a best final vertex.

    Walks forward choosing, at each vertex, the first out-edge (canonical
    order) whose ``D_e`` holds ``i``: the same rule that labels the guard
    datasets, so the guards learned on them reproduce these paths. None when
    no final vertex is reachable with positive probability.
    """
    finals = set(table.best_finals(i))
    if not finals:
        return None
    edges = instance_edges(table) if edges is None else edges
    path = [table.initial]
    while path[-1] not in finals:
        chosen = next((e for e in table.out_edges(path[-1]) if i in edges[e]), None)
        if chosen is None:  # cannot happen for a table filled by this module
            raise PathError(f"instance {i}: no best out-edge at vertex {path[-1]!r}")
        path.append(chosen[1])
    return tuple(path)


@dataclass(frozen=True)
class GuardDataset:
    """The training set of the guard at a branching vertex.

    Row ``r`` is instance ``instances[r]`` with features ``features[r]`` and
    label ``labels[r]`` (an out-edge of ``vertex``); ``out_edges`` lists all
    out-edges of the vertex in canonical order (the possible classes).
    """

    vertex: Node
    out_edges: tuple[Edge, ...]
    instances: tuple[int, ...]
    features: np.ndarray          # (n_rows, n_features) float64
    feature_names: tuple[str, ...]
    labels: tuple[Edge, ...]
    integer_features: tuple[bool, ...]


def guard_datasets(table: PathTable, edges: Mapping[Edge, Sequence[int]] | None = None,
                   features: Mapping[int, Sequence[float]] | None = None,
                   feature_names: Sequence[str] | None = None) -> dict[Node, GuardDataset]:
    """One :class:`GuardDataset` per vertex with more than one out-edge.

    Features: the instance index ``i`` (name ``"i"``) by default, or
    ``features[i]`` (e.g. the centre of instance ``i``'s initial distribution)
    with ``feature_names``. Labels follow the paper's three rules, which all
    amount to one: an instance in ``D_e`` of several out-edges of the vertex
    (only possible with tied best paths here) is labelled with the *first* such
    out-edge in canonical order and counted once; an instance on one out-edge
    gets that edge; an instance on none is not in the dataset.
    """
    edges = instance_edges(table) if edges is None else edges
    if features is None:
        names = ("i",)
        row_of = {i: (float(i),) for i in table.instances}
        integer = (True,)
    else:
        row_of = {i: tuple(float(x) for x in features[i]) for i in table.instances}
        width = {len(r) for r in row_of.values()}
        if len(width) > 1:
            raise PathError(f"guard feature rows have different lengths {sorted(width)}")
        n_features = width.pop() if width else len(feature_names or ())
        names = tuple(feature_names) if feature_names is not None else tuple(
            f"x{k}" for k in range(n_features))
        if len(names) != n_features:
            raise PathError(f"{len(names)} feature names for {n_features} features")
        integer = tuple(all(float(r[k]).is_integer() for r in row_of.values()) for k in range(n_features))
    datasets = {}
    for u in table.order:
        outs = tuple(table.out_edges(u))
        if len(outs) < 2:
            continue
        label_of: dict[int, Edge] = {}
        for e in outs:
            for i in edges.get(e, ()):
                label_of.setdefault(i, e)
        rows = sorted(label_of)
        matrix = np.array([row_of[i] for i in rows], dtype=np.float64).reshape(len(rows), len(names))
        datasets[u] = GuardDataset(vertex=u, out_edges=outs, instances=tuple(rows), features=matrix,
                                   feature_names=names, labels=tuple(label_of[i] for i in rows),
                                   integer_features=integer)
    return datasets


def _check_complete(table: PathTable) -> None:
    missing = [u for u in table.order if u not in table.prob]
    if missing:
        raise PathError(f"P(u, i) is not computed yet for vertices {missing!r}")
