"""``always b`` trains where ``b`` already holds at the start (issue 33).

``always b`` compiles to one edge whose target is ``b`` into a final vertex that keeps ``b``.
The target holds at the first state, so an edge reward that stops at the target's first hit
taught nothing: every policy scored the same. Such an edge now *holds* its final vertex's
safety: a rollout succeeds only if ``b`` is kept from the hit to the horizon, and it trains
on episodes of the test horizon.
"""

import numpy as np
import pytest

from spectrl_dsl import api
from spectrl_dsl.envs import make_env
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.learn.methods.protocol import edge_problem
from spectrl_dsl.learn.policy import PolicyShape
from spectrl_dsl.learn.rollout import edge_reward
from spectrl_dsl.pipeline import compile_source

ALWAYS = """env cartpole(length = 0.5)
pred up = above(2, -0.2) and below(2, 0.2)
task keep_up {
    spec always up
    update_env length += 0.1
}
train 0..3
test 4..
"""


def test_a_kept_safety_decides_success_and_reward_after_the_hit():
    target = np.full((2, 6), 0.5)               # the target holds from the first state
    safe = np.ones((2, 6), dtype=bool)
    kept = np.ones((2, 6), dtype=bool)
    kept[1, 3:] = False                          # row 1 loses it at step 3
    reward, success, first = edge_reward(target, safe, True, 0.0, kept)
    assert list(success) == [True, False] and list(first) == [0, 0]
    assert reward[0] == pytest.approx(0.5) and reward[1] < 0    # (0.5 * 2 - 1 * 3) / 5
    plain, plain_success, _ = edge_reward(target, safe, True, 0.0)
    assert list(plain_success) == [True, True] and plain[1] == pytest.approx(0.5)


def _problem(ir):
    env = make_env(ir.env.name)
    return edge_problem(ir, env, PolicyShape(env.obs_dim, env.action_dim), {0: instantiate(ir, 0)},
                        (0,), ir.edges[0].key, {0: np.zeros((4, 4))}, 15, 0.0, hold_horizon=60)


def test_only_an_edge_whose_target_is_its_final_safety_holds_it():
    held = _problem(compile_source(ALWAYS, "always.spec"))
    assert held.hold is not None and held.horizon == 60
    reach = compile_source("env cartpole\npred up = above(2, -0.2) and below(2, 0.2)\n"
                           "pred right = above(0, 0.5)\n"
                           "task t { spec achieve right ensuring up }\ntrain 0..1\n", "reach.spec")
    plain = _problem(reach)   # reaching `right` is the job; `up` is kept as safety anyway
    assert plain.hold is None and plain.horizon == 15


@pytest.mark.slow
def test_always_up_trains_and_generalises_to_longer_poles():
    gen = api.train(ALWAYS, filename="always.spec")
    assert all(gen.evaluate(i, rollouts=200, seed=1).passed for i in range(4))
    assert gen.evaluate(6, rollouts=200, seed=1).passed   # a pole 0.2 longer than any trained
