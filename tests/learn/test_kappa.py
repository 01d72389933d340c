"""Kappa-polynomial unrolling against the explicit formula, guards, and softmin."""

import functools
import math

import pytest
import torch

from spectrl_dsl.learn.ars import ARSConfig, StepDecay, ars
from spectrl_dsl.learn.kappa import KappaTemplate, kappa_objective, kappa_penalty, softmin


def explicit(base, kappa, i, degree):
    """[pi_i] by a plain loop over steps and polynomial terms (no Horner)."""
    pi = base.clone()
    for _ in range(i):
        if degree == 0:
            pi = pi + kappa[0]
        else:
            pi = sum(kappa[k] * pi ** k for k in range(degree + 1))
    return pi


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_unroll_matches_explicit_formula(degree):
    g = torch.Generator().manual_seed(degree)
    p, k = 7, 5
    template = KappaTemplate(degree, p)
    base = torch.randn(p, generator=g, dtype=torch.float64)
    # Coefficients near the identity, so that repeated application stays bounded.
    kappa = template.identity(dtype=torch.float64).expand(k, -1, -1) \
        + 0.1 * torch.randn(k, degree + 1, p, generator=g, dtype=torch.float64)
    instances = [int(i) for i in torch.randint(0, 9, (6,), generator=g)] + [0, 3, 3]
    out = template.unroll(base, kappa, instances)
    assert out.params.shape == (k, len(instances), p)
    assert not out.diverged.any()
    for c in range(k):
        for col, i in enumerate(instances):
            torch.testing.assert_close(out.params[c, col], explicit(base, kappa[c], i, degree))


def test_templates_by_name_and_degree_zero_is_constant_update():
    base = torch.tensor([1.0, -2.0])
    kappa0 = torch.tensor([[0.5, 1.0]])
    assert KappaTemplate(0, 2).name == "constant" and KappaTemplate(1, 2).name == "linear"
    out = KappaTemplate(0, 2).unroll(base, kappa0, [0, 1, 4]).params[0]
    torch.testing.assert_close(out, torch.tensor([[1.0, -2.0], [1.5, -1.0], [3.0, 2.0]]))
    # Linear template: pi_1 = k1 * pi_0 + k0.
    kappa1 = torch.tensor([[0.5, 1.0], [2.0, -1.0]])
    out = KappaTemplate(1, 2).unroll(base, kappa1, [1]).params[0, 0]
    torch.testing.assert_close(out, torch.tensor([2.5, 3.0]))


@pytest.mark.parametrize("degree", [0, 1, 3])
def test_identity_initialisation_reproduces_the_base_policy(degree):
    template = KappaTemplate(degree, 4)
    base = torch.tensor([0.3, -1.2, 2.0, 0.0])
    out = template.unroll(base, template.identity(), [0, 1, 5, 12])
    torch.testing.assert_close(out.params[0], base.expand(4, -1))
    noisy = template.identity(torch.Generator().manual_seed(0), noise=0.01)
    assert noisy.shape == (degree + 1, 4) and not torch.equal(noisy, template.identity())
    with pytest.raises(ValueError, match="generator"):
        template.identity(noise=0.1)


def test_nan_and_infinite_coefficients_count_as_diverged():
    """One coordinate NaN, +inf or past the bound is enough; the others stay untouched."""
    template = KappaTemplate(1, 3, max_abs=10.0)
    base = torch.ones(3)
    kappas = template.identity().repeat(4, 1, 1)
    kappas[0, 0, 1] = float("nan")
    kappas[1, 0, 2] = float("inf")
    kappas[2, 0, 0] = 20.0          # 1 + 20 > 10 at step 1
    out = template.unroll(base, kappas, [0, 1, 2])
    assert out.diverged.tolist() == [[False, True, True]] * 3 + [[False, False, False]]
    assert torch.isfinite(out.params).all()


def test_divergence_is_flagged_never_nan():
    template = KappaTemplate(2, 3, max_abs=1e6)
    base = torch.full((3,), 2.0)
    blowing_up = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])  # pi -> pi^2
    tame = template.identity()
    out = template.unroll(base, torch.stack([blowing_up, tame]), [0, 2, 4, 6])
    # 2, 4, 16, 256, 65536, 2^32 (> 1e6): diverged from step 5 on.
    assert out.diverged.tolist() == [[False, False, False, True], [False, False, False, False]]
    assert torch.isfinite(out.params).all()
    torch.testing.assert_close(out.params[0, 2], torch.full((3,), 65536.0))

    def evaluate(params):  # reward = -sum of squares; would be huge/NaN without the guard
        return -(params ** 2).sum(dim=2)

    objective = kappa_objective(template, base, [0, 6], evaluate)
    rewards = objective(torch.stack([blowing_up, tame]).reshape(2, -1))
    assert rewards[0, 1] == float("-inf") and math.isfinite(rewards[1, 1])
    assert softmin(rewards)[0] == float("-inf")


def test_unroll_rejects_bad_shapes():
    template = KappaTemplate(1, 3)
    with pytest.raises(ValueError, match="kappa"):
        template.unroll(torch.zeros(3), torch.zeros(2, 3, 3), [1])
    with pytest.raises(ValueError, match=">= 0"):
        template.unroll(torch.zeros(3), template.identity(), [-1])
    with pytest.raises(ValueError, match="degree"):
        KappaTemplate(-1, 3)


def test_softmin_properties():
    r = torch.tensor([[3.0, 1.0, 2.0], [5.0, 5.0, 5.0]], dtype=torch.float64)
    for t in (0.01, 0.5, 1.0, 4.0):
        s = softmin(r, temperature=t)
        assert (s <= r.min(dim=1).values + 1e-12).all()
        assert (s >= r.min(dim=1).values - t * math.log(3) - 1e-12).all()
    torch.testing.assert_close(softmin(r, 1e-3), r.min(dim=1).values, atol=1e-3 * math.log(3), rtol=0)
    assert softmin(r, 1.0)[1].item() == pytest.approx(5.0 - math.log(3))
    # Weighted form: between the minimum and the mean; equal rewards give that reward.
    w = softmin(r, 1.0, mode="weighted")
    assert r.min(dim=1).values[0] <= w[0] <= r.mean(dim=1)[0] and w[1] == pytest.approx(5.0)
    # Monotone in each reward; -inf and NaN dominate.
    bumped = r.clone()
    bumped[0, 2] += 1
    assert softmin(bumped)[0] > softmin(r)[0]
    bad = torch.tensor([[1.0, float("nan")], [1.0, float("-inf")]])
    assert softmin(bad).tolist() == [float("-inf")] * 2
    assert softmin(bad, mode="weighted").tolist() == [float("-inf")] * 2
    with pytest.raises(ValueError, match="temperature"):
        softmin(r, 0.0)


def test_kappa_by_ars_learns_a_linear_inductive_relation():
    """Instance i's best parameters are c_i = 2 + 0.5 i (per entry); from the base
    policy c_0 the linear template can express the relation exactly (k1 = 1,
    k0 = 0.5): ARS over the softmin of per-instance rewards should find it.

    The step size is 0.1 -> 0.01, not the paper's 1 -> 0.1: without the public
    code's extra nu factor, a unit learning rate moves every kappa entry by
    about 1/sqrt(top_directions) per iteration, far too much for kappa near 1
    unrolled several times (docs/algorithm.md, "Step size")."""
    p = 3
    template = KappaTemplate(1, p)
    base = torch.full((p,), 2.0)
    instances = [0, 1, 2, 3]
    optimum = torch.tensor([2.0 + 0.5 * i for i in instances])

    def evaluate(params):  # (C, n, P) -> (C, n)
        return -((params - optimum.view(1, -1, 1)) ** 2).sum(dim=2)

    objective = kappa_objective(template, base, instances, evaluate)
    start = template.identity().reshape(-1)
    config = ARSConfig(iterations=150, schedule=StepDecay(step_size=0.1, final_step_size=0.01))
    start_reward = softmin(objective(start.unsqueeze(0)), temperature=0.1).item()
    result = ars(objective, start, config, seed=0,
                 aggregate=functools.partial(softmin, temperature=0.1))
    assert start_reward < -6.5 and result.best_reward > -0.2  # the floor is -0.1 log 4
    kappa = template.reshape(result.best_params)
    generated = template.unroll(base, kappa, instances).params[0]
    torch.testing.assert_close(generated, optimum.view(-1, 1).expand(-1, p), atol=0.1, rtol=0)


def test_kappa_penalty_is_the_squared_distance_from_the_identity_on_every_instance():
    template = KappaTemplate(1, 3)
    identity = template.identity().reshape(-1)
    moved = identity.clone()
    moved[0] = 1.0      # kappa_0[0] = 1
    moved[4] = 1.5      # kappa_1[1] = 1.5
    candidates = torch.stack([identity, moved])
    torch.testing.assert_close(kappa_penalty(template, candidates, 0.4),
                               torch.tensor([0.0, 0.4 * (1.0 + 0.25)], dtype=torch.float64))
    base = torch.zeros(3)
    flat = kappa_objective(template, base, [1, 2, 3], lambda params: torch.zeros(params.shape[:2]))
    penalised = kappa_objective(template, base, [1, 2, 3], lambda params: torch.zeros(params.shape[:2]),
                                regularization=0.4)
    torch.testing.assert_close(flat(candidates), torch.zeros(2, 3, dtype=torch.float64))
    torch.testing.assert_close(penalised(candidates),
                               torch.tensor([[0.0] * 3, [-0.5] * 3], dtype=torch.float64))
    # The same penalty for every instance: the softmin moves by exactly the penalty.
    torch.testing.assert_close(softmin(penalised(candidates)), softmin(flat(candidates)) - torch.tensor([0.0, 0.5], dtype=torch.float64))
    with pytest.raises(ValueError, match="regularization"):
        kappa_objective(template, base, [1], lambda params: torch.zeros(params.shape[:2]), regularization=-1.0)


def test_regularised_kappa_fits_the_instances_and_keeps_unconstrained_entries_at_the_identity():
    """Only entry 0 of the parameters matters (instance i wants 2 + 0.5 i there);
    the other 7 entries do not change any reward. Without the penalty ARS's
    noise moves their kappa, and the unroll carries that drift to every unseen
    instance; with it they stay near the identity while entry 0 is still fitted."""
    p = 8
    template = KappaTemplate(1, p)
    base = torch.full((p,), 2.0)
    instances = [1, 2, 3]
    optimum = torch.tensor([2.0 + 0.5 * i for i in instances])

    def evaluate(params):  # (C, n, P) -> (C, n)
        return -(params[..., 0] - optimum.view(1, -1)) ** 2

    config = ARSConfig(iterations=200, schedule=StepDecay(step_size=0.1, final_step_size=0.01))
    drift = {}
    for weight in (0.0, 0.05):
        objective = kappa_objective(template, base, instances, evaluate, regularization=weight)
        result = ars(objective, template.identity().reshape(-1), config, seed=0,
                     aggregate=functools.partial(softmin, temperature=0.1))
        kappa = template.reshape(result.best_params)
        generated = template.unroll(base, kappa, [1, 2, 3, 8]).params[0]
        assert torch.allclose(generated[:3, 0], optimum, atol=0.15), weight
        unseen = generated[3, 1:]  # instance 8's unconstrained entries; the base has 2 there
        drift[weight] = float((unseen - 2.0).abs().max())
    assert drift[0.05] < 0.5 * drift[0.0], drift
