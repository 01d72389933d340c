"""The predicate library: formulas on hand-picked points, dispatch, errors."""

import math

import numpy as np
import pytest

from spectrl_dsl.envs.predicates import (ATOMS, PredicateError, history_needed, holds_states,
                                         quantities_needed, robustness, robustness_states)
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, TrueP


def A(kind, **args):
    return Atom(kind, tuple(args.items()))


def pos(*points):
    p = np.array(points, dtype=float)
    return {"position": p, "obs": p}


def test_reach_point_and_ball_are_euclidean():
    q = pos((3.0, 4.0), (0.0, 0.5))
    np.testing.assert_allclose(robustness_states(A("reach", target=(0.0, 0.0), eps=1.0), q),
                               [1.0 - 5.0, 0.5])
    np.testing.assert_allclose(robustness_states(A("reach", target=Ball((0.0, 0.0), 2.0), eps=None), q),
                               [-3.0, 1.5])


def test_inside_and_avoid_box_signed_distances():
    box = Box((0.0, 0.0), (4.0, 2.0))
    q = pos((1.0, 1.0), (3.5, 1.0), (7.0, 6.0), (4.0, 1.0), (-1.0, 1.0))
    np.testing.assert_allclose(robustness_states(A("inside", region=box), q),
                               [1.0, 0.5, -4.0, 0.0, -1.0])
    np.testing.assert_allclose(robustness_states(A("avoid", region=box), q),
                               [-1.0, -0.5, 5.0, 0.0, 1.0])
    assert holds_states(A("inside", region=box), q).tolist() == [True, True, False, False, False]
    assert holds_states(A("avoid", region=box), q).tolist() == [False, False, True, False, True]
    ball = Ball((0.0, 0.0), 1.0)
    np.testing.assert_allclose(robustness_states(A("avoid", region=ball), pos((3.0, 4.0))), [4.0])
    # reach(box) is inside(box) (the arm's blocks)
    np.testing.assert_allclose(robustness_states(A("reach", target=box, eps=None), q),
                               robustness_states(A("inside", region=box), q))


def test_angle_predicates_wrap():
    q = {"angle": np.array([math.pi - 0.05, 0.3]), "obs": np.zeros((2, 3))}
    r = robustness_states(A("reach_angle", target=-math.pi + 0.05, eps=0.2), q)
    np.testing.assert_allclose(r, [0.1, 0.2 - (math.pi - 0.25)])
    assert r[0] > 0 and r[1] < 0


def test_hold_angle_is_a_sliding_window():
    angles = np.array([[0.0, 0.05, 0.3, 0.0, 0.0, 0.0, 0.01]])
    q = {"pole_angle": angles, "obs": np.zeros((1, 7, 4))}
    r = robustness(A("hold_angle", target=0.0, eps=0.1, steps=3), q)
    assert (r > 0).tolist() == [[False, False, False, False, False, True, True]]
    np.testing.assert_allclose(r[0, 5:], [0.1, 0.09])
    assert np.all(r[0, :2] <= 0)
    r1 = robustness(A("hold_angle", target=0.0, eps=0.1, steps=1), q)
    np.testing.assert_allclose(r1, 0.1 - np.abs(angles))
    assert history_needed(AndP(TrueP(), A("hold_angle", target=0.0, eps=0.1, steps=3))) == 3


def test_tip_above_obs_bounds_and_connectives():
    q = {"tip_height": np.array([1.5, 0.5]), "obs": np.array([[0.0, 2.0], [0.0, -1.0]])}
    tip = A("tip_above", height=1.0)
    ab = A("above", dim=1.0, value=0.0)
    be = A("below", dim=1.0, value=0.0)
    np.testing.assert_allclose(robustness_states(tip, q), [0.5, -0.5])
    np.testing.assert_allclose(robustness_states(ab, q), [2.0, -1.0])
    np.testing.assert_allclose(robustness_states(be, q), [-2.0, 1.0])
    np.testing.assert_allclose(robustness_states(AndP(tip, ab), q), [0.5, -1.0])
    np.testing.assert_allclose(robustness_states(OrP(tip, be), q), [0.5, 1.0])
    np.testing.assert_allclose(robustness_states(TrueP(), q), [1.0, 1.0])
    assert quantities_needed(AndP(tip, ab)) == {"tip_height", "obs"}


def test_every_catalog_predicate_has_an_implementation():
    from spectrl_dsl.catalog import PREDICATES
    assert set(PREDICATES) <= set(ATOMS)


def test_errors_are_clear():
    with pytest.raises(PredicateError, match="unknown predicate kind 'rech'"):
        robustness_states(A("rech", target=(0.0, 0.0), eps=1.0), pos((0.0, 0.0)))
    with pytest.raises(PredicateError, match="pole_angle"):
        robustness_states(A("hold_angle", target=0.0, eps=0.1, steps=1), pos((0.0, 0.0)))
    with pytest.raises(PredicateError, match="out of range"):
        robustness_states(A("above", dim=5.0, value=0.0), pos((0.0, 0.0)))
