"""Decision-tree guards: learned with scikit-learn, evaluated from plain data."""

import json

import networkx as nx
import numpy as np
import pytest

from spectrl_dsl.learn.guards import Guard, learn_guard, learn_guards, route
from spectrl_dsl.learn.paths import GuardDataset, best_path, best_paths, guard_datasets

E1, E2, E3 = ("v0", "v1"), ("v0", "v2"), ("v0", "v3")


def dataset(labels, features=None, names=("i",), integer=(True,), outs=(E1, E2)):
    n = len(labels)
    x = np.arange(n, dtype=float).reshape(-1, 1) if features is None else np.asarray(features, float)
    return GuardDataset(vertex="v0", out_edges=outs, instances=tuple(range(n)), features=x,
                        feature_names=names, labels=tuple(labels), integer_features=integer)


def test_guard_reads_i_le_4_and_predicts_from_plain_data():
    guard = learn_guard(dataset([E1] * 5 + [E2] * 5))
    assert str(guard) == "i <= 4 -> v0->v1 else v0->v2"
    assert guard.condition(0) == "i <= 4" and guard.threshold[0] == 4.5
    # Plain data only: through JSON and back, no scikit-learn object involved.
    plain = Guard.from_dict(json.loads(json.dumps(guard.to_dict())))
    assert plain == guard
    assert [plain.predict(i) for i in range(12)] == [E1] * 5 + [E2] * 7
    assert plain.predict([4.0]) == E1 and plain.predict(4.4) == E1 and plain.predict(4.6) == E2


def test_plain_prediction_agrees_with_sklearn():
    from sklearn.tree import DecisionTreeClassifier

    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, size=(60, 2))
    labels = [E1 if a + b > 0 else (E2 if a > -1 else E3) for a, b in x]
    ds = dataset(labels, features=x, names=("x", "y"), integer=(False, False), outs=(E1, E2, E3))
    guard = learn_guard(ds, random_state=0)
    present = [e for e in ds.out_edges if e in labels]
    tree = DecisionTreeClassifier(random_state=0).fit(x, [present.index(e) for e in labels])
    probe = rng.uniform(-4, 4, size=(300, 2))
    assert guard.predict_many(probe) == [present[k] for k in tree.predict(probe)]
    assert "x <= " in str(guard) and "(" in str(guard)  # nested, non-integer thresholds


def test_constant_and_empty_guards():
    guard = learn_guard(dataset([E2, E2, E2]))
    assert guard.is_constant and str(guard) == "always v0->v2"
    assert guard.predict(100) == E2
    empty = learn_guard(dataset([]))
    assert empty.is_constant and empty.predict(0) == E1 and empty.n_samples == 0


def test_guard_validation():
    guard = learn_guard(dataset([E1] * 3 + [E2] * 3))
    with pytest.raises(ValueError, match="expects features"):
        guard.predict([1.0, 2.0])
    data = guard.to_dict()
    data["children_left"] = [1, -1, 0]
    with pytest.raises(ValueError, match="one child|out of order"):
        Guard.from_dict(data)
    with pytest.raises(ValueError, match="malformed"):
        Guard.from_dict({"vertex": 0})


def test_guards_route_every_training_instance_along_its_best_path():
    """Choice-like diamond: instances 0..4 do better through vertex 1, 5..9 through 2."""
    g = nx.DiGraph([(0, 1), (0, 2), (1, 3), (2, 3)])
    p = {(0, 1): {i: 0.95 if i <= 4 else 0.1 for i in range(10)},
         (0, 2): {i: 0.1 if i <= 4 else 0.95 for i in range(10)},
         (1, 3): {i: 1.0 for i in range(10)}, (2, 3): {i: 1.0 for i in range(10)}}
    table = best_paths(g, 0, [3], p, range(10))
    guards = learn_guards(guard_datasets(table))
    assert str(guards[0]) == "i <= 4 -> 0->1 else 0->2"
    outs = {u: table.out_edges(u) for u in g}
    for i in range(10):
        assert route(guards, outs, 0, [3], i) == best_path(table, i)
    assert route(guards, outs, 0, [3], 17) == (0, 2, 3)  # an unseen instance
