"""Guards: a decision tree per branching vertex, kept and evaluated as plain data.

A guard maps an instance's features (the index ``i`` by default, or
environment inputs such as the centre of its initial distribution) to one
out-edge of its vertex (paper, section 4.2 and Algorithm 2). It is trained
with scikit-learn's ``DecisionTreeClassifier`` on a
:class:`~spectrl_dsl.learn.paths.GuardDataset`, then exported to plain lists
(``children_left/right``, ``feature``, ``threshold``, per-node class weights)
so that an artifact can store it as JSON and :meth:`Guard.predict` can run
without scikit-learn. Prediction follows scikit-learn exactly: features are
cast to float32 (as ``DecisionTreeClassifier.predict`` does) and a sample goes
left iff ``x[feature] <= threshold``; a leaf predicts the class of largest
weight (first on ties).

``str(guard)`` is the readable form, e.g. ``i <= 4 -> 0->1 else 0->2``; on a
feature whose training values are all integers, ``x <= 4.5`` is shown as the
equivalent ``x <= 4``. A vertex whose data has one class (or no data at all)
gets a constant guard, shown as ``always 0->1``.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from spectrl_dsl.learn.paths import GuardDataset

__all__ = ["Guard", "learn_guard", "learn_guards", "import_learner", "edge_label", "route"]

Node = Hashable
Edge = tuple[Node, Node]


def edge_label(edge: Edge) -> str:
    return f"{edge[0]}->{edge[1]}"


@dataclass(frozen=True)
class Guard:
    """A decision tree over instance features whose classes are out-edges of ``vertex``."""

    vertex: Node
    classes: tuple[Edge, ...]
    feature_names: tuple[str, ...]
    integer_features: tuple[bool, ...]
    children_left: tuple[int, ...]
    children_right: tuple[int, ...]
    feature: tuple[int, ...]
    threshold: tuple[float, ...]
    value: tuple[tuple[float, ...], ...]
    n_samples: int

    def __post_init__(self) -> None:
        n = len(self.children_left)
        if not (n >= 1 and len(self.children_right) == n and len(self.feature) == n
                and len(self.threshold) == n and len(self.value) == n):
            raise ValueError("guard tree arrays must be non-empty and of equal length")
        if not self.classes or any(len(v) != len(self.classes) for v in self.value):
            raise ValueError("guard class weights must have one entry per class")
        for node in range(n):
            left, right = self.children_left[node], self.children_right[node]
            if (left == -1) != (right == -1):
                raise ValueError(f"guard tree node {node} has exactly one child")
            if left != -1:
                if not (node < left < n and node < right < n):
                    raise ValueError(f"guard tree node {node} has children out of order")
                if not 0 <= self.feature[node] < len(self.feature_names):
                    raise ValueError(f"guard tree node {node} tests an unknown feature")

    @property
    def is_constant(self) -> bool:
        return self.children_left[0] == -1

    def _leaf_class(self, node: int) -> Edge:
        weights = self.value[node]
        return self.classes[max(range(len(weights)), key=lambda k: (weights[k], -k))]

    def predict(self, features) -> Edge:
        """The out-edge for one instance: ``features`` is a sequence of
        ``len(feature_names)`` numbers, or a single number for a one-feature guard."""
        x = np.atleast_1d(np.asarray(features, dtype=np.float64)).astype(np.float32)
        if x.shape != (len(self.feature_names),):
            raise ValueError(f"guard at {self.vertex!r} expects features {self.feature_names}, "
                             f"got {np.asarray(features).tolist()!r}")
        node = 0
        while self.children_left[node] != -1:
            go_left = float(x[self.feature[node]]) <= self.threshold[node]
            node = self.children_left[node] if go_left else self.children_right[node]
        return self._leaf_class(node)

    def predict_many(self, rows) -> list[Edge]:
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim == 1:
            rows = rows.reshape(-1, 1)
        return [self.predict(r) for r in rows]

    # -- readable form --------------------------------------------------------------

    def condition(self, node: int) -> str:
        """The test of an inner node, e.g. ``i <= 4``."""
        name = self.feature_names[self.feature[node]]
        t = self.threshold[node]
        if self.integer_features[self.feature[node]]:
            return f"{name} <= {math.floor(t)}"
        return f"{name} <= {t:.6g}"

    def describe(self, node: int = 0) -> str:
        if node == 0 and self.is_constant:
            return f"always {edge_label(self._leaf_class(0))}"
        if self.children_left[node] == -1:
            return edge_label(self._leaf_class(node))

        def sub(child: int) -> str:
            text = self.describe(child)
            return text if self.children_left[child] == -1 else f"({text})"

        return f"{self.condition(node)} -> {sub(self.children_left[node])} else {sub(self.children_right[node])}"

    def __str__(self) -> str:
        return self.describe()

    # -- plain data -----------------------------------------------------------------

    def to_dict(self) -> dict:
        """JSON-ready plain data (node ids must be JSON scalars: str or int)."""
        return {
            "vertex": self.vertex,
            "classes": [list(e) for e in self.classes],
            "feature_names": list(self.feature_names),
            "integer_features": list(self.integer_features),
            "children_left": list(self.children_left),
            "children_right": list(self.children_right),
            "feature": list(self.feature),
            "threshold": list(self.threshold),
            "value": [list(v) for v in self.value],
            "n_samples": self.n_samples,
            "text": self.describe(),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> "Guard":
        try:
            return cls(
                vertex=data["vertex"],
                classes=tuple(tuple(e) for e in data["classes"]),
                feature_names=tuple(str(n) for n in data["feature_names"]),
                integer_features=tuple(bool(b) for b in data["integer_features"]),
                children_left=tuple(int(c) for c in data["children_left"]),
                children_right=tuple(int(c) for c in data["children_right"]),
                feature=tuple(int(f) for f in data["feature"]),
                threshold=tuple(float(t) for t in data["threshold"]),
                value=tuple(tuple(float(x) for x in v) for v in data["value"]),
                n_samples=int(data["n_samples"]),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed guard data: {exc}") from None


def _constant(dataset: GuardDataset, edge: Edge) -> Guard:
    return Guard(vertex=dataset.vertex, classes=(edge,), feature_names=dataset.feature_names,
                 integer_features=dataset.integer_features, children_left=(-1,),
                 children_right=(-1,), feature=(-2,), threshold=(-2.0,),
                 value=((float(len(dataset.instances)),),), n_samples=len(dataset.instances))


def learn_guard(dataset: GuardDataset, max_depth: int | None = None, random_state: int = 0) -> Guard:
    """Fit the guard of one branching vertex.

    No rows (no training instance's best path passes the vertex): a constant
    guard on the first out-edge. One class: a constant guard on it. Otherwise
    ``DecisionTreeClassifier(max_depth, random_state)`` with classes ordered as
    the vertex's out-edges.
    """
    if not dataset.instances:
        return _constant(dataset, dataset.out_edges[0])
    present = [e for e in dataset.out_edges if e in set(dataset.labels)]
    if len(present) == 1:
        return _constant(dataset, present[0])
    from sklearn.tree import DecisionTreeClassifier

    y = np.array([present.index(e) for e in dataset.labels])
    tree = DecisionTreeClassifier(max_depth=max_depth, random_state=random_state)
    tree.fit(dataset.features, y)
    t = tree.tree_
    value = t.value[:, 0, :]
    weights = np.zeros((t.node_count, len(present)))
    weights[:, tree.classes_.astype(int)] = value
    return Guard(vertex=dataset.vertex, classes=tuple(present),
                 feature_names=dataset.feature_names, integer_features=dataset.integer_features,
                 children_left=tuple(int(c) for c in t.children_left),
                 children_right=tuple(int(c) for c in t.children_right),
                 feature=tuple(int(f) for f in t.feature),
                 threshold=tuple(float(x) for x in t.threshold),
                 value=tuple(tuple(float(x) for x in row) for row in weights),
                 n_samples=len(dataset.instances))


def import_learner() -> None:
    """Import the decision-tree learner (scikit-learn: 1-2 s) ahead of :func:`learn_guard`,
    for a caller that is idle meanwhile (training waits for its worker processes)."""
    import sklearn.tree  # noqa: F401


def learn_guards(datasets: Mapping[Node, GuardDataset], max_depth: int | None = None,
                 random_state: int = 0) -> dict[Node, Guard]:
    return {u: learn_guard(d, max_depth=max_depth, random_state=random_state)
            for u, d in datasets.items()}


def route(guards: Mapping[Node, Guard], out_edges: Mapping[Node, Sequence[Edge]], initial: Node,
          finals: Sequence[Node], features) -> tuple[Node, ...]:
    """The path the guards choose for one instance: from ``initial``, follow the
    single out-edge or the guard's choice until a final vertex (or a sink)."""
    path = [initial]
    finals = set(finals)
    while path[-1] not in finals:
        outs = list(out_edges.get(path[-1], ()))
        if not outs:
            break
        edge = guards[path[-1]].predict(features) if len(outs) > 1 else outs[0]
        if edge[1] in path:
            raise ValueError(f"guard routing revisits vertex {edge[1]!r} (the graph has a cycle)")
        path.append(edge[1])
    return tuple(path)
