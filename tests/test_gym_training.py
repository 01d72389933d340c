"""A spec naming a gymnasium environment by id trains and evaluates end to end.

Regression: the adapter made a fresh vector env for a batch size it had not reset, and
gymnasium refused to step it (ResetNeeded), so training any `env gym(...)` spec crashed.
"""

import numpy as np

from spectrl_dsl.envs import make_env
from spectrl_dsl.generator.generator import evaluate_instances, load_generator, train_to_artifact
from spectrl_dsl.pipeline import compile_source

SPEC = """env gym("MountainCarContinuous-v0", power = 0.0015)
pred right = above(0, -0.4)
task climb {
    spec achieve right
    update_env power += 0.0002
}
train 0..1
test 2
learn { iterations = 3 kappa_iterations = 3 rollouts = 10 edge_rollouts = 10 horizon = 10 test_horizon = 20 hidden = (4, 4) }
"""


def test_adapter_steps_a_batch_of_another_size_than_it_reset():
    env = make_env("gym", {}, gym_id="CartPole-v1")
    rng = np.random.default_rng(0)
    states = env.reset(rng, n=3)
    more = np.repeat(states[:1], 5, axis=0)
    stepped = env.step(more, np.ones((5, 1)))
    assert stepped.shape == (5, 4)
    assert np.allclose(stepped, stepped[0])  # same state, same action: same next state
    assert not np.allclose(stepped[0], more[0])


def test_gym_spec_trains_and_evaluates(tmp_path):
    ir = compile_source(SPEC, "climb.spec")
    path = tmp_path / "climb.genrl"
    train_to_artifact(ir, path, {}, seed=0)
    generator = load_generator(path)
    results = list(evaluate_instances(generator, ((0, 2),), rollouts=10, seed=0))
    assert [r.index for r in results] == [0, 1, 2]
    assert all(r.error is None and 0.0 <= r.success <= 1.0 for r in results)
