"""Seeded sampling of initial distributions."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from spectrl_dsl.envs.distributions import (DistributionError, sample, sample_init,
                                            truncated_standard_normal)
from spectrl_dsl.values import Box, EnvDefault, Normal, Uniform


def test_reproducible_for_a_seed():
    d = [(Normal((1.0, 2.0), 0.3, 1.0), 50), (Uniform(Box((0.0, 0.0), (1.0, 3.0))), 20)]
    a = sample_init(d, np.random.default_rng(5))
    b = sample_init(d, np.random.default_rng(5))
    c = sample_init(d, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c) and a.shape == (70, 2)


@settings(max_examples=30, deadline=None)
@given(trunc=st.floats(0.01, 4.0), std=st.floats(0.0, 3.0), seed=st.integers(0, 1000))
def test_truncated_normal_within_bounds(trunc, std, seed):
    x = sample(Normal((0.5, -1.0), std, trunc), 500, np.random.default_rng(seed))
    assert x.shape == (500, 2)
    assert np.all(np.abs(x - [0.5, -1.0]) <= std * trunc + 1e-12)


def test_truncated_normal_has_the_right_spread():
    rng = np.random.default_rng(0)
    for trunc, var in ((1.0, 0.29112), (2.0, 0.77374), (0.5, 0.08057)):
        z = truncated_standard_normal((200_000,), trunc, rng)
        assert abs(z.mean()) < 0.01 and abs(z.var() - var) < 0.004
    assert np.all(truncated_standard_normal((3,), 0.0, rng) == 0)


def test_uniform_and_errors():
    x = sample(Uniform(Box((0.0, 1.0), (2.0, 1.5))), 1000, np.random.default_rng(1))
    assert np.all((x >= [0, 1]) & (x <= [2, 1.5]))
    with pytest.raises(DistributionError):
        sample(EnvDefault(), 3, np.random.default_rng(0))
    with pytest.raises(DistributionError):
        sample_init(Normal((0.0,), 1.0), np.random.default_rng(0))  # no n
    with pytest.raises(DistributionError):
        sample_init([(Normal((0.0,), 1.0), 2), (Normal((0.0, 0.0), 1.0), 2)],
                    np.random.default_rng(0))
