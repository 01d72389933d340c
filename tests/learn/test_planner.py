"""The zero-learning ``planner`` method, and what learning adds beside it (issue 32).

* the planner drives car2d at each edge's waypoint with no learned parameter, and is refused
  before training where it has no rule (classic control);
* on the car with inertia a trained genrl-ir generator that observes the velocity parks on
  an instance outside its training range, where the planner (full acceleration at the
  goal, never braking) and a constant policy fail the same test (the success threshold,
  0.9): a test that fails when generalisation breaks, and that no fixed policy passes.
"""

import dataclasses

import numpy as np
import pytest
import torch

from spectrl_dsl import api
from spectrl_dsl.learn.training import MethodNotApplicable

CAR2D = """env car2d
region wall = box((1, 3), (5, 5))
pred goal = reach((4, 8), 1)
task detour {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(wall)
    update_pred goal shift (0.5, 0)
}
train 0..3
test 4..
learn { edge_rollouts = 50  rollouts = 200 }
"""

#: Arrive and stop: the goal moves 0.5 per instance; the target also bounds the speed.
PARK = """env inertia_car
pred goal = reach((4, 8), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow
task park {
    init normal((0, 0), 0.3)
    spec achieve park
    update_pred goal shift (0.5, 0)
}
train 0..3
test 4..
learn { horizon = 30  rollouts = 200 }
"""

#: An instance far outside the training range 0..3 (its goal 4 units further right).
UNSEEN = 8


def test_the_planner_learns_nothing_and_drives_car2d_round_the_wall():
    gen = api.train(CAR2D, method="planner", filename="detour.spec")
    assert gen.method == "planner" and gen.shape.is_rule and gen.shape.num_params == 1
    assert gen.layout.detour > 0 and gen.layout.frame == "goal"
    for key in gen.edges:
        assert torch.equal(gen.edge_params(key, 0), torch.ones(1))   # the gain, untouched
    for i in (0, 3, UNSEEN):
        assert gen.evaluate(i, rollouts=200, seed=1).success > 0.9, i


def test_the_planner_is_refused_before_training_where_it_has_no_rule():
    spec = "env cartpole\npred up = hold_angle(0, 0.2)\ntask t { spec achieve up }\ntrain 0..1\n"
    events = []
    with pytest.raises(MethodNotApplicable, match="planner does not apply.*cartpole"):
        api.train(spec, method="planner", filename="cp.spec", progress=events.append)
    assert not [e for e in events if getattr(e, "phase", None) == "base"]


def test_learning_parks_an_unseen_car_where_no_fixed_policy_does():
    learned = api.train(PARK, method="genrl-ir", filename="park.spec")
    assert learned.layout.state == (2, 3)   # it reads the velocity
    result = learned.evaluate(UNSEEN, rollouts=200, seed=3)
    assert result.passed and result.success >= 0.95 and not result.train

    # full acceleration at the goal swings through it; it stops there only by chance, where
    # a swing turns round inside the goal (about 0.8 of the rollouts: below the threshold)
    planner = api.train(PARK, method="planner", filename="park.spec")
    result = planner.evaluate(UNSEEN, rollouts=200, seed=3)
    assert not result.passed and result.success < 0.9

    # the learned generator with every edge policy replaced by one constant action
    constant = api.train(PARK, method="genrl-ir", filename="park.spec",
                         settings={"iterations": 1, "kappa_iterations": 1})
    for key, model in list(constant.edges.items()):   # odd family: tanh(W 0) = 0 -> a = 0
        constant.edges[key] = dataclasses.replace(model, base=torch.zeros_like(model.base))
    assert constant.evaluate(UNSEEN, rollouts=200, seed=3).success < 0.5
    assert np.isfinite(constant.evaluate(0, rollouts=50, seed=3).success)
