"""P(u, i), bestIn(u, i), best paths and Algorithm 2's datasets on hand-made graphs."""

import networkx as nx
import numpy as np
import pytest

from spectrl_dsl.learn.paths import (
    PathError,
    best_path,
    best_paths,
    canonical_order,
    empty_table,
    guard_datasets,
    instance_edges,
    vertex_probabilities,
)


def graph(*edges):
    g = nx.DiGraph()
    g.add_edges_from(edges)
    return g


def per_instance(table):
    return {e: dict(enumerate(v)) for e, v in table.items()}


# The Choice diamond: (achieve A or achieve B); achieve C.
DIAMOND = graph((0, 1), (0, 2), (1, 3), (2, 3))
DIAMOND_P = per_instance({
    (0, 1): [0.9, 0.8, 0.2, 0.0],
    (0, 2): [0.5, 0.8, 0.9, 0.0],
    (1, 3): [1.0, 0.5, 1.0, 1.0],
    (2, 3): [0.8, 0.5, 0.9, 1.0],
})


def test_diamond_probabilities_and_best_in():
    t = best_paths(DIAMOND, 0, [3], DIAMOND_P, range(4))
    assert t.order == (0, 1, 2, 3)
    assert t.prob[0] == {0: 1.0, 1: 1.0, 2: 1.0, 3: 1.0}
    assert t.prob[1] == {0: 0.9, 1: 0.8, 2: 0.2, 3: 0.0}
    # instance 0: max(0.9 * 1.0, 0.5 * 0.8); 1: 0.8 * 0.5 = 0.4 both ways (tie);
    # 2: max(0.2 * 1.0, 0.9 * 0.9); 3: nothing reaches vertex 1 or 2.
    assert t.prob[3] == pytest.approx({0: 0.9, 1: 0.4, 2: 0.81, 3: 0.0})
    assert t.best_in[3] == {0: (1,), 1: (1, 2), 2: (2,), 3: ()}
    assert t.best_in[0] == {i: () for i in range(4)}
    assert t.best_in[1][3] == ()  # unreachable for instance 3: P = 0, bestIn empty
    assert t.best_finals(0) == (3,) and t.best_finals(3) == ()
    assert t.best_path_to(3, 2) == (0, 2, 3) and t.best_path_to(3, 1) == (0, 1, 3)
    assert t.best_path_to(0, 0) == (0,) and t.best_path_to(1, 3) is None


def test_diamond_instance_edges_and_guard_dataset():
    t = best_paths(DIAMOND, 0, [3], DIAMOND_P, range(4))
    d = instance_edges(t)
    assert d == {(0, 1): (0, 1), (0, 2): (1, 2), (1, 3): (0, 1), (2, 3): (1, 2)}
    assert [best_path(t, i) for i in range(4)] == [(0, 1, 3), (0, 1, 3), (0, 2, 3), None]
    datasets = guard_datasets(t)
    assert list(datasets) == [0]
    ds = datasets[0]
    assert ds.out_edges == ((0, 1), (0, 2))
    # Instance 1 is on both out-edges (tie): labelled with the first, counted once.
    assert ds.instances == (0, 1, 2)
    assert ds.labels == ((0, 1), (0, 1), (0, 2))
    np.testing.assert_array_equal(ds.features, [[0.0], [1.0], [2.0]])
    assert ds.feature_names == ("i",) and ds.integer_features == (True,)


def test_chain():
    g = graph((0, 1), (1, 2), (2, 3))
    p = per_instance({(0, 1): [1.0, 0.5], (1, 2): [0.5, 0.5], (2, 3): [0.8, 0.0]})
    t = best_paths(g, 0, [3], p, [0, 1])
    assert t.prob[2] == {0: 0.5, 1: 0.25}
    assert t.prob[3] == pytest.approx({0: 0.4, 1: 0.0})
    assert t.best_in[3] == {0: (2,), 1: ()}
    assert t.best_in[2] == {0: (1,), 1: (1,)}
    assert instance_edges(t) == {(0, 1): (0,), (1, 2): (0,), (2, 3): (0,)}
    assert guard_datasets(t) == {}
    assert best_path(t, 0) == (0, 1, 2, 3) and best_path(t, 1) is None
    assert t.success(0) == pytest.approx(0.4) and t.success(1) == 0


def two_level():
    g = graph((0, 1), (0, 2), (1, 3), (2, 3), (3, 4), (3, 5), (4, 6), (5, 6))
    ones = [1.0] * 4
    p = per_instance({
        (0, 1): [0.9, 0.9, 0.5, 0.5], (0, 2): [0.5, 0.5, 0.9, 0.9],
        (1, 3): ones, (2, 3): ones,
        (3, 4): [0.9, 0.5, 0.9, 0.5], (3, 5): [0.5, 0.9, 0.5, 0.9],
        (4, 6): ones, (5, 6): ones,
    })
    return best_paths(g, 0, [6], p, range(4))


def test_two_level_diamond():
    t = two_level()
    assert t.prob[3] == pytest.approx({i: 0.9 for i in range(4)})
    assert t.best_in[3] == {0: (1,), 1: (1,), 2: (2,), 3: (2,)}
    assert t.prob[4] == pytest.approx({0: 0.81, 1: 0.45, 2: 0.81, 3: 0.45})
    assert t.prob[6] == pytest.approx({i: 0.81 for i in range(4)})
    assert t.best_in[6] == {0: (4,), 1: (5,), 2: (4,), 3: (5,)}
    assert instance_edges(t) == {
        (0, 1): (0, 1), (0, 2): (2, 3), (1, 3): (0, 1), (2, 3): (2, 3),
        (3, 4): (0, 2), (3, 5): (1, 3), (4, 6): (0, 2), (5, 6): (1, 3),
    }
    assert [best_path(t, i) for i in range(4)] == [
        (0, 1, 3, 4, 6), (0, 1, 3, 5, 6), (0, 2, 3, 4, 6), (0, 2, 3, 5, 6)]
    datasets = guard_datasets(t)
    assert list(datasets) == [0, 3]
    assert datasets[0].labels == ((0, 1), (0, 1), (0, 2), (0, 2))
    assert datasets[3].labels == ((3, 4), (3, 5), (3, 4), (3, 5))


def test_instances_only_count_along_their_best_path():
    """achieve A or (achieve B; achieve C): 0 -> 1 (final), 0 -> 2 -> 3 (final).

    0 is in bestIn(1, i), but i's best final is 3, so i is not in D(0 -> 1)
    (the paper's pseudocode would add it there)."""
    g = graph((0, 1), (0, 2), (2, 3))
    p = per_instance({(0, 1): [0.5, 0.95], (0, 2): [0.9, 0.9], (2, 3): [0.9, 0.9]})
    t = best_paths(g, 0, [1, 3], p, [0, 1])
    assert t.best_in[1] == {0: (0,), 1: (0,)}
    assert t.best_finals(0) == (3,) and t.best_finals(1) == (1,)
    assert instance_edges(t) == {(0, 1): (1,), (0, 2): (0,), (2, 3): (0,)}
    assert [best_path(t, i) for i in (0, 1)] == [(0, 2, 3), (0, 1)]
    assert guard_datasets(t)[0].labels == ((0, 2), (0, 1))


def test_float_ties_and_incomparable_node_ids():
    g = nx.DiGraph([("start", ("a", 1)), ("start", 2), (("a", 1), "end"), (2, "end")])
    p = {("start", ("a", 1)): {0: 0.05}, (("a", 1), "end"): {0: 0.45},
         ("start", 2): {0: 0.15}, (2, "end"): {0: 0.15}}
    assert 0.05 * 0.45 != 0.15 * 0.15  # equal in exact arithmetic, not in floats
    t = best_paths(g, "start", ["end"], p, [0])
    assert set(t.best_in["end"][0]) == {("a", 1), 2}  # a tie within tie_tol
    order = canonical_order(g)
    assert order[0] == "start" and order[-1] == "end"
    assert t.best_in["end"][0] == tuple(v for v in order if v in (("a", 1), 2))
    assert best_path(t, 0) == ("start", t.best_in["end"][0][0], "end")
    strict = best_paths(g, "start", ["end"], p, [0], tie_tol=0.0)
    assert strict.best_in["end"][0] == (("a", 1),)


def test_incremental_filling_matches_whole_graph():
    t = empty_table(DIAMOND, 0, [3], range(4))
    for u in t.order:
        vertex_probabilities(t, u, DIAMOND_P)
    assert t.prob == best_paths(DIAMOND, 0, [3], DIAMOND_P, range(4)).prob
    partial = empty_table(DIAMOND, 0, [3], range(4))
    with pytest.raises(PathError, match="processed after"):
        vertex_probabilities(partial, 3, DIAMOND_P)
    with pytest.raises(PathError, match="not computed"):
        instance_edges(partial)


def test_environment_features():
    t = best_paths(DIAMOND, 0, [3], DIAMOND_P, range(4))
    feats = {i: (0.5 * i, 1.0) for i in range(4)}
    ds = guard_datasets(t, features=feats, feature_names=("x", "y"))[0]
    np.testing.assert_array_equal(ds.features, [[0.0, 1.0], [0.5, 1.0], [1.0, 1.0]])
    assert ds.integer_features == (False, True)
    with pytest.raises(PathError, match="feature names"):
        guard_datasets(t, features=feats, feature_names=("x",))


def test_bad_graphs_and_tables():
    with pytest.raises(PathError, match="DAG"):
        best_paths(graph((0, 1), (1, 0)), 0, [1], {}, [0])
    with pytest.raises(PathError, match="initial"):
        best_paths(DIAMOND, 9, [3], DIAMOND_P, [0])
    with pytest.raises(PathError, match="final"):
        best_paths(DIAMOND, 0, [7], DIAMOND_P, [0])
    with pytest.raises(PathError, match="edge 0 -> 1, instance 5"):
        best_paths(DIAMOND, 0, [3], DIAMOND_P, [5])
    bad = dict(DIAMOND_P)
    bad[(0, 1)] = {0: 1.5, 1: 0.0, 2: 0.0, 3: 0.0}
    with pytest.raises(PathError, match=r"\[0, 1\]"):
        best_paths(DIAMOND, 0, [3], bad, range(4))
