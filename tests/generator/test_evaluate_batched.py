"""``spectrl_dsl.evaluate`` runs its episodes as one batch by default; judged state by state
as the gymnasium environment judges an episode, it gives what one episode at a time gives
(the same distribution of outcomes, from other random numbers)."""

import pytest

from spectrl_dsl import api
from spectrl_dsl.generator import load_generator


@pytest.mark.parametrize("index", [0, 3, 40])
def test_batched_episodes_agree_with_one_at_a_time(trained_artifact, index):
    gen = load_generator(trained_artifact)
    one = api.evaluate(gen, index, n_episodes=100, seed=0, batched=False)
    batch = api.evaluate(gen, index, n_episodes=100, seed=0)
    assert batch.episodes == one.episodes == 100 and batch.path == one.path
    assert abs(batch.success - one.success) <= 0.15, (batch, one)
    # lengths spread over the horizon (15 steps here): within sampling error of each other
    assert abs(batch.mean_length - one.mean_length) <= 6.0, (batch.mean_length, one.mean_length)
    assert batch.mean_return == pytest.approx(batch.success)   # the sparse reward


def test_batched_is_deterministic_in_its_seed(trained_artifact):
    gen = load_generator(trained_artifact)
    a = api.evaluate(gen, 2, n_episodes=50, seed=3)
    assert a.to_dict() == api.evaluate(gen, 2, n_episodes=50, seed=3).to_dict()


def test_a_short_horizon_truncates_the_batched_episodes(trained_artifact):
    gen = load_generator(trained_artifact)
    short = api.evaluate(gen, 0, n_episodes=20, seed=0, horizon=1)
    assert short.mean_length <= 1.0 and short.success <= api.evaluate(gen, 0, 20, seed=0).success
