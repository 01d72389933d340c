"""The batched monitors against brute-force recursive evaluation of the semantics."""

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from spectrl_dsl.envs.monitor import PathEdge, monitor_path, monitor_spec
from spectrl_dsl.envs.predicates import holds, robustness
from spectrl_dsl.values import AndP, Atom, OrP, SAchieve, SChoice, SEnsuring, SSeq, TrueP

DIMS = 3


def atom(dim, value, kind="above"):
    return Atom(kind, (("dim", float(dim)), ("value", float(value))))


preds = st.recursive(
    st.one_of(st.builds(atom, st.integers(0, DIMS - 1), st.sampled_from([-0.5, 0.0, 0.5]),
                        st.sampled_from(["above", "below"])), st.just(TrueP())),
    lambda sub: st.one_of(st.builds(AndP, sub, sub), st.builds(OrP, sub, sub)),
    max_leaves=3)

specs = st.recursive(
    st.builds(SAchieve, preds),
    lambda sub: st.one_of(st.builds(SEnsuring, sub, preds), st.builds(SSeq, sub, sub),
                          st.builds(SChoice, sub, sub)),
    max_leaves=5)


def brute(spec, r, h, a, b):
    """(satisfied, value) of spec on the segment [a, b] of one trace, by the definition."""
    if isinstance(spec, SAchieve):
        rr, hh = r[spec.pred], h[spec.pred]
        return any(hh[a:b + 1]), max(rr[a:b + 1])
    if isinstance(spec, SEnsuring):
        s, v = brute(spec.spec, r, h, a, b)
        rr, hh = r[spec.pred], h[spec.pred]
        return s and all(hh[a:b + 1]), min(v, min(rr[a:b + 1]))
    if isinstance(spec, SChoice):
        s1, v1 = brute(spec.left, r, h, a, b)
        s2, v2 = brute(spec.right, r, h, a, b)
        return s1 or s2, max(v1, v2)
    sat, val = False, -math.inf
    for i in range(a, b):  # zeta[a:i] |= left and zeta[i+1:b] |= right
        s1, v1 = brute(spec.left, r, h, a, i)
        s2, v2 = brute(spec.right, r, h, i + 1, b)
        sat, val = sat or (s1 and s2), max(val, min(v1, v2))
    return sat, val


def pred_list(spec, out):
    if isinstance(spec, SAchieve):
        out.append(spec.pred)
    elif isinstance(spec, SEnsuring):
        out.append(spec.pred)
        pred_list(spec.spec, out)
    else:
        pred_list(spec.left, out)
        pred_list(spec.right, out)
    return out


@settings(max_examples=300, deadline=None)
@given(spec=specs, length=st.integers(1, 6), seed=st.integers(0, 2**16))
def test_spec_monitor_matches_brute_force(spec, length, seed):
    rng = np.random.default_rng(seed)
    B = 5
    q = {"obs": rng.choice([-1.0, -0.5, 0.0, 0.25, 0.5, 1.0], size=(B, length, DIMS))}
    res = monitor_spec(spec, q)
    ps = pred_list(spec, [])
    for b in range(B):
        r = {p: robustness(p, q)[b] for p in ps}
        h = {p: holds(p, q)[b] for p in ps}
        sat, val = brute(spec, r, h, 0, length - 1)
        assert bool(res.satisfied[b]) == sat
        assert res.value[b] == val


def test_seq_split_is_strict_and_ensuring_covers_the_whole_trace():
    a, c = atom(0, 0.0), atom(1, 0.0)
    q = {"obs": np.array([[[1.0, 1.0, 0.0]], [[1.0, -1.0, 0.0]]])}  # one state each
    q2 = {"obs": np.array([[[1.0, 1.0, 1.0], [-1.0, -1.0, 1.0]],    # a at 0, c nowhere after
                           [[1.0, -1.0, 1.0], [-1.0, 1.0, -1.0]]])}  # a at 0, c at 1
    seq = SSeq(SAchieve(a), SAchieve(c))
    assert not monitor_spec(seq, q).satisfied.any()  # both at one state is not a ';'
    assert monitor_spec(seq, q).value[0] == -math.inf
    assert monitor_spec(seq, q2).satisfied.tolist() == [False, True]
    safe = atom(2, 0.0)
    ens = SEnsuring(seq, safe)
    assert monitor_spec(ens, q2).satisfied.tolist() == [False, False]  # row 1 unsafe at t=1
    np.testing.assert_allclose(monitor_spec(ens, q2).value, [-1.0, -1.0])


def brute_path(target_ok, safe_ok, final_ok):
    """Greedy path-policy semantics for one trace (single-predicate safeties)."""
    N = len(final_ok)
    start = 0
    for z, (hit, safe) in enumerate(zip(target_ok, safe_ok)):
        low = start if z == 0 else start + 1
        k = next((t for t in range(low, N) if hit[t]), None)
        if k is None or not all(safe[start:k + 1]):
            return False
        start = k
    return all(final_ok[start:])


@settings(max_examples=200, deadline=None)
@given(n_edges=st.integers(1, 3), length=st.integers(1, 7), seed=st.integers(0, 2**16))
def test_path_monitor_matches_brute_force_and_spec(n_edges, length, seed):
    rng = np.random.default_rng(seed)
    B = 6
    q = {"obs": rng.choice([-1.0, 1.0], p=[0.4, 0.6], size=(B, length, 2 * n_edges + 1))}
    targets = [atom(z, 0.0) for z in range(n_edges)]
    safeties = [atom(n_edges + z, 0.0) if z % 2 else TrueP() for z in range(n_edges)]
    final = atom(2 * n_edges, 0.0)
    res = monitor_path(q, [PathEdge(t, s) for t, s in zip(targets, safeties)], final)
    for b in range(B):
        expect = brute_path([holds(t, q)[b] for t in targets], [holds(s, q)[b] for s in safeties],
                            holds(final, q)[b])
        assert bool(res.success[b]) == expect
    # a chain of achieves ensuring g is the path with targets t_z & g, safety g
    g = final
    spec = SAchieve(targets[0])
    for t in targets[1:]:
        spec = SSeq(spec, SAchieve(t))
    spec = SEnsuring(spec, g) if n_edges == 1 else spec
    path = [PathEdge(AndP(t, g) if n_edges == 1 else t, g if n_edges == 1 else TrueP())
            for t in targets]
    fin = g if n_edges == 1 else TrueP()
    np.testing.assert_array_equal(monitor_path(q, path, fin).success,
                                  monitor_spec(spec, q).satisfied)


def test_path_switch_times_and_constraint_lists():
    a, c = atom(0, 0.0), atom(1, 0.0)
    obs = np.array([[[1, -1, 1, -1], [-1, -1, 1, -1], [-1, 1, -1, 1], [-1, -1, -1, 1]]], float)
    q = {"obs": obs}
    res = monitor_path(q, [PathEdge(a), PathEdge(c)])
    assert res.switch_times.tolist() == [[0, 2]] and res.success.tolist() == [True]
    # safety (c2* then c3*): dims 2 then 3 hold in order -> fine; reversed order fails
    p2, p3 = atom(2, 0.0), atom(3, 0.0)
    ok = monitor_path(q, [PathEdge(a), PathEdge(c, (p2, p3))])
    bad = monitor_path(q, [PathEdge(a), PathEdge(c, (p3, p2))])
    assert ok.success.tolist() == [True] and bad.success.tolist() == [False]
    assert bad.progress.tolist() == [1]
