"""Generalisation as an outcome: a generator trained on a small family of the car with
inertia parks in an instance outside its training range, and a constant or a random
policy, scored by the same episodes, does not (issue 32: a test a constant policy passes
cannot fail)."""

import numpy as np
import pytest

from spectrl_dsl.generator import load_generator, train_to_artifact
from spectrl_dsl.pipeline import compile_source

PARK = """env inertia_car
pred goal = reach((3, 4), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow
task park {
    init normal((0, 0), 0.3)
    spec achieve park
    update_pred goal shift (0.5, 0)
}
train 0..3
test 4..
learn { horizon = 30 }
"""

UNSEEN = 10          # the goal at (8, 4): twice as far as instance 3's
EPISODES = 40


def _success(env, act, episodes: int = EPISODES, seed: int = 0) -> float:
    """The fraction of ``episodes`` of ``env`` (an instance's gymnasium env) that succeed
    when ``act(obs, rng)`` chooses every action."""
    rng = np.random.default_rng(seed)
    wins = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        act.reset(obs) if hasattr(act, "reset") else None
        done, success = False, False
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs, rng))
            success = success or bool(info.get("is_success"))
            done = terminated or truncated
        wins += success
    return wins / episodes


class _Controller:
    def __init__(self, generator, i):
        self.controller = generator.controller(i)

    def reset(self, obs):
        self.controller.reset(obs)

    def __call__(self, obs, rng):
        return self.controller.act(obs)


@pytest.fixture(scope="module")
def generator(tmp_path_factory):
    ir = compile_source(PARK, "park.spec")
    _, path = train_to_artifact(ir, tmp_path_factory.mktemp("park") / "park.genrl",
                                {"rollouts": 200}, method="genrl-ir")
    return load_generator(path)


@pytest.mark.slow
def test_the_generator_parks_outside_its_training_range(generator):
    assert UNSEEN > max(generator.ir.train.indices())
    env = generator.make_env(UNSEEN)
    assert _success(env, _Controller(generator, UNSEEN)) >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("name, policy", [
    ("zero action", lambda obs, rng: np.zeros(2, dtype=np.float32)),
    ("constant action", lambda obs, rng: np.array([0.8, 0.3], dtype=np.float32)),
    ("random", lambda obs, rng: rng.uniform(-1, 1, 2).astype(np.float32)),
])
def test_a_constant_or_random_policy_fails_the_same_test(generator, name, policy):
    assert _success(generator.make_env(UNSEEN), policy) < 0.5, name
