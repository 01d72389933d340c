"""Issue 11: evaluation is linear in the instances; the incremental unroll equals the old one."""

import numpy as np
import pytest
import torch

from spectrl_dsl.generator import load_generator
from spectrl_dsl.generator.generator import UnrollDiverged
from spectrl_dsl.generator.unroll import IncrementalUnroll
from spectrl_dsl.learn.kappa import KappaTemplate


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_incremental_unroll_is_bit_identical_to_the_per_instance_unroll(degree):
    g = torch.Generator().manual_seed(degree)
    template = KappaTemplate(degree, 37)
    base = torch.randn(37, generator=g)
    kappa = template.identity(generator=g, noise=0.05)
    unroll = IncrementalUnroll(template, base, kappa)
    order = list(range(0, 60)) + [5, 0, 59, 61, 200, 3, 3]  # increasing, then back and on
    for i in order:
        expected = template.unroll(base, kappa.unsqueeze(0), [i])
        params, diverged = unroll.at(i)
        assert diverged == bool(expected.diverged[0, 0])
        assert torch.equal(params, expected.params[0, 0]), i


def test_incremental_unroll_diverges_where_the_unroll_does():
    template = KappaTemplate(1, 4)
    base = torch.ones(4)
    kappa = torch.stack([torch.zeros(4), torch.full((4,), 3.0)])  # x -> 3x: > 1e6 at i = 13
    unroll = IncrementalUnroll(template, base, kappa)
    flags = []
    for i in range(20):
        expected = template.unroll(base, kappa.unsqueeze(0), [i])
        params, diverged = unroll.at(i)
        assert diverged == bool(expected.diverged[0, 0])
        assert torch.equal(params, expected.params[0, 0])
        flags.append(diverged)
    assert flags.index(True) == 13 and all(flags[13:])
    params, diverged = unroll.at(2)  # back below: restarts from the base
    assert not diverged and torch.equal(params, torch.full((4,), 9.0))


def test_generator_params_and_evaluations_equal_the_per_instance_unroll(trained_artifact):
    gen = load_generator(trained_artifact)
    (key,) = gen.edges
    model = gen.edges[key]
    for i in [0, 1, 2, 7, 3, 30, 29, 31]:
        expected = gen.template.unroll(model.base, model.kappa.unsqueeze(0), [i])
        if bool(expected.diverged[0, 0]):
            with pytest.raises(UnrollDiverged):
                gen.edge_params(key, i)
        else:
            assert torch.equal(gen.edge_params(key, i), expected.params[0, 0])
    # Evaluations in any order give the same numbers (each instance's own seed).
    forward = [gen.evaluate(i, rollouts=20, seed=4) for i in range(6)]
    fresh = load_generator(trained_artifact)
    backward = [fresh.evaluate(i, rollouts=20, seed=4) for i in reversed(range(6))][::-1]
    assert [r.success for r in forward] == [r.success for r in backward]


def test_instance_indices_are_bounded(trained_artifact):
    gen = load_generator(trained_artifact)
    with pytest.raises(ValueError, match="0..1000000"):
        gen.policy(1_000_001)
    with pytest.raises(ValueError, match="0..1000000"):
        gen.evaluate(10**12)
    assert np.isfinite(gen.evaluate(0, rollouts=5).success)


def test_open_ranges_end_at_the_largest_instance_index():
    from spectrl_dsl.generator import evaluate_instances
    from spectrl_dsl.generator.generator import Evaluation

    class Failing:  # every instance fails: only the index bound can end the range early
        settings = {"max_failures": 10, "max_open_instances": 200}

        def evaluate(self, i, rollouts=None, seed=None):
            assert i <= 1_000_000
            return Evaluation(i, ("v0", "v1"), 0.0, 1, False, False)

    results = list(evaluate_instances(Failing(), [(999_998, None)]))
    assert [r.index for r in results] == [999_998, 999_999, 1_000_000]
