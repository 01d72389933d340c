"""ARS: the update formula by hand, batched evaluation, schedule, and known optima."""

import math

import numpy as np
import pytest
import torch

from spectrl_dsl.learn.ars import ARSConfig, StepDecay, ars, ars_step
from spectrl_dsl.learn.kappa import softmin


def quadratic(target):
    return lambda c: -((c - target) ** 2).sum(dim=1)


def test_update_matches_hand_computation():
    theta = torch.tensor([0.0, 0.0], dtype=torch.float64)
    deltas = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], dtype=torch.float64)
    r_plus = torch.tensor([3.0, 1.0, 0.0])
    r_minus = torch.tensor([1.0, 2.0, 5.0])
    new, sigma = ars_step(theta, deltas, r_plus, r_minus, top=2, lr=0.5)
    # max(r+, r-) = [3, 2, 5]: directions 2 and 0 are kept; their rewards 0, 5, 3, 1
    # have mean 2.25 and population variance 14.75 / 4.
    hand_sigma = math.sqrt(14.75 / 4)
    assert sigma == pytest.approx(hand_sigma)
    # theta + 0.5 / (2 sigma) * ((0 - 5) * [1, 1] + (3 - 1) * [1, 0]) -- no extra nu factor
    expected = torch.tensor([-3.0, -5.0], dtype=torch.float64) * 0.5 / (2 * hand_sigma)
    torch.testing.assert_close(new, expected)


def test_update_ties_nonfinite_and_flat_rewards():
    theta = torch.zeros(2, dtype=torch.float64)
    deltas = torch.eye(2, dtype=torch.float64)
    # Tie on max(r+, r-): the lower index wins, so only direction 0 moves theta.
    new, _ = ars_step(theta, deltas, torch.tensor([2.0, 2.0]), torch.tensor([0.0, 0.0]), top=1, lr=1.0)
    assert new[0] > 0 and new[1] == 0
    # -inf / NaN become the worst finite reward: the result stays finite.
    new, sigma = ars_step(theta, deltas, torch.tensor([float("-inf"), 1.0]),
                          torch.tensor([float("nan"), 0.0]), top=2, lr=1.0)
    assert torch.isfinite(new).all() and sigma > 0
    # All rewards equal: sigma_R = 0 and no update (a copy, not an alias).
    new, sigma = ars_step(theta, deltas, torch.ones(2), torch.ones(2), top=2, lr=1.0)
    assert sigma == 0 and torch.equal(new, theta) and new is not theta


def test_one_batched_call_per_iteration_with_all_candidates():
    n, p, nu = 6, 4, 0.05
    calls = []

    def evaluate(candidates):
        calls.append(candidates.clone())
        return -(candidates ** 2).sum(dim=1)

    config = ARSConfig(directions=n, top_directions=2, exploration_noise=nu, iterations=5)
    result = ars(evaluate, torch.ones(p), config, seed=3)
    assert len(calls) == 5 == result.evaluations
    for c in calls:
        assert c.shape == (2 * n + 1, p)
        plus, minus, center = c[:n], c[n:2 * n], c[2 * n]
        torch.testing.assert_close((plus + minus) / 2, center.expand(n, -1))
        assert ((plus - center) / nu).std() > 0.3  # genuine N(0, I) directions
    # Without the centre row: exactly the 2N perturbed candidates.
    calls.clear()
    ars(evaluate, torch.ones(p), ARSConfig(directions=n, top_directions=2, iterations=2,
                                           include_center=False), seed=3)
    assert [c.shape for c in calls] == [(2 * n, p)] * 2


def test_converges_on_quadratic_20d():
    target = torch.randn(20, generator=torch.Generator().manual_seed(42)) * 2
    start = torch.zeros(20)
    result = ars(quadratic(target), start, ARSConfig(iterations=150), seed=0)
    assert (start - target).norm() > 8
    assert (result.best_params - target).norm() < 0.3
    # The best parameters are really the best evaluated theta, and a private copy.
    assert quadratic(target)(result.best_params.unsqueeze(0)).item() == pytest.approx(result.best_reward)
    assert result.best_params.data_ptr() != result.final_params.data_ptr()
    assert result.best_reward == max(r.reward for r in result.history)


def lqr_problem():
    """Double integrator, x' = A x + B u, cost sum x'Qx + u'Ru, x0 ~ N(0, I)."""
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.0], [0.1]])
    Q, R = np.eye(2), np.array([[0.1]])
    P = Q.copy()
    for _ in range(5000):  # discrete algebraic Riccati equation by value iteration
        P = Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    k_opt = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A).reshape(-1)
    At, Bt, Qt, Rt = (torch.tensor(m, dtype=torch.float64) for m in (A, B, Q, R))

    def reward(candidates):
        """-E[cost] of u = K x for every candidate gain at once (exact, by Lyapunov)."""
        K = candidates.to(torch.float64).reshape(-1, 1, 2)
        closed = At + Bt @ K
        radius = torch.linalg.eigvals(closed).abs().max(dim=1).values
        M = Qt + K.transpose(1, 2) @ Rt @ K
        kron = torch.einsum("cij,ckl->cikjl", closed.transpose(1, 2),
                            closed.transpose(1, 2)).reshape(-1, 4, 4)
        Pk = torch.linalg.solve_ex(torch.eye(4, dtype=torch.float64) - kron, M.reshape(-1, 4, 1)).result
        cost = Pk.reshape(-1, 2, 2).diagonal(dim1=1, dim2=2).sum(dim=1)
        return torch.where(radius < 1, -cost, torch.full_like(cost, float("-inf")))

    return reward, k_opt, -np.trace(P)


def test_converges_to_lqr_optimal_gain():
    reward, k_opt, best = lqr_problem()
    assert reward(torch.tensor(k_opt).unsqueeze(0)).item() == pytest.approx(best)
    result = ars(reward, torch.tensor([-1.0, -1.0], dtype=torch.float64),
                 ARSConfig(iterations=100), seed=0)
    np.testing.assert_allclose(result.best_params.numpy(), k_opt, atol=0.1)
    assert result.best_reward == pytest.approx(best, rel=1e-3)


def test_unstable_candidates_give_minus_inf_and_never_nan():
    reward, _, _ = lqr_problem()
    # From K = 0 (marginally unstable) many candidates are unstable: reward -inf.
    result = ars(reward, torch.zeros(2, dtype=torch.float64), ARSConfig(iterations=40), seed=1)
    assert sum(r.nonfinite for r in result.history) > 0
    assert torch.isfinite(result.final_params).all()
    assert math.isfinite(result.best_reward)


def test_learning_rate_reaches_final_step_size_on_plateau():
    config = ARSConfig(iterations=80, schedule=StepDecay(patience=5))
    result = ars(lambda c: torch.zeros(c.shape[0]), torch.zeros(3), config, seed=0)
    lrs = [r.lr for r in result.history]
    assert lrs[0] == 1.0 and min(lrs) == 0.1
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))
    assert lrs.index(0.1) < 40  # dropped by plateaus, long before the fixed fractions


def test_fixed_fraction_schedule_when_always_improving():
    config = ARSConfig(iterations=64)
    c = torch.ones(5)
    result = ars(lambda x: x @ c, torch.zeros(5), config, seed=0)  # unbounded: always improves
    lrs = [r.lr for r in result.history]
    assert lrs[:32] == [1.0] * 32
    assert lrs[32] == 0.5 and lrs[40] == 0.25 and lrs[48] == 0.125
    assert lrs[56:] == [0.1] * 8


def test_early_stopping_and_target():
    flat = lambda c: torch.zeros(c.shape[0])
    config = ARSConfig(iterations=500, early_stopping=True, schedule=StepDecay(patience=5))
    result = ars(flat, torch.zeros(3), config, seed=0)
    assert result.stopped_early == "plateau" and result.iterations_run < 100
    assert result.history[-1].lr == 0.1
    target = torch.full((4,), 3.0)
    result = ars(quadratic(target), torch.zeros(4), ARSConfig(iterations=500, target=-1.0), seed=0)
    assert result.stopped_early == "target" and result.best_reward >= -1.0
    assert result.iterations_run < 500


def test_per_instance_rewards_need_an_aggregator():
    targets = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 2.0]])

    def per_instance(c):  # (C, 3): one reward per "instance"
        return -((c.unsqueeze(1) - targets) ** 2).sum(dim=2)

    with pytest.raises(ValueError, match="aggregator"):
        ars(per_instance, torch.zeros(2), ARSConfig(iterations=1))
    result = ars(per_instance, torch.zeros(2), ARSConfig(iterations=120), seed=0,
                 aggregate=lambda r: softmin(r, temperature=0.05))
    # Max-min point of three squared distances: the circumcentre (0, 0.75).
    np.testing.assert_allclose(result.best_params.numpy(), [0.0, 0.75], atol=0.15)
    assert len(result.history[0].instance_rewards) == 3


def test_seeded_runs_are_reproducible():
    target = torch.arange(6, dtype=torch.float32)
    a = ars(quadratic(target), torch.zeros(6), ARSConfig(iterations=20), seed=7)
    b = ars(quadratic(target), torch.zeros(6), ARSConfig(iterations=20), seed=7)
    c = ars(quadratic(target), torch.zeros(6), ARSConfig(iterations=20), seed=8)
    assert torch.equal(a.final_params, b.final_params)
    assert [r.reward for r in a.history] == [r.reward for r in b.history]
    assert not torch.equal(a.final_params, c.final_params)


def test_config_from_settings_and_validation():
    config = ARSConfig.from_settings({"directions": 12, "top_directions": 4, "step_size": 2.0})
    assert (config.directions, config.top_directions, config.exploration_noise) == (12, 4, 0.05)
    from spectrl_dsl import catalog

    assert config.schedule.step_size == 2.0
    assert config.schedule.final_step_size == catalog.LEARN_SETTINGS["final_step_size"].default
    assert ARSConfig.from_settings({}, iterations_key="kappa_iterations").iterations == 200
    with pytest.raises(ValueError, match="top_directions"):
        ARSConfig(directions=4, top_directions=5)
    with pytest.raises(ValueError, match="final_step_size"):
        StepDecay(step_size=0.1, final_step_size=1.0)
