"""Issue 34: ``make_env(i, reward="robustness")``, a dense reward from the robustness of the
current edge's target and safety, beside the sparse one; the success signal unchanged."""

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from cli_helpers import TINY_SPEC
from spectrl_dsl.generator import load_generator
from spectrl_dsl.generator.instance_env import (EDGE_BONUS, REWARDS, SAFETY_PENALTY,
                                                InstanceEnv)
from spectrl_dsl.pipeline import compile_file, compile_source

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _toward(obs, goal, speed=1.0):
    """Car2D's action driving from ``obs`` toward ``goal`` (heading = pi * a1)."""
    d = np.asarray(goal, dtype=np.float64) - obs
    return np.array([2 * speed - 1, np.arctan2(d[1], d[0]) / np.pi], dtype=np.float32)


def _episode(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    out = []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        out.append((obs.copy(), reward, terminated, truncated, dict(info)))
        if terminated or truncated:
            return out


def test_the_robustness_reward_is_dense_and_pays_for_progress():
    ir = compile_source(TINY_SPEC, "tiny.spec")           # achieve a (2, 0); achieve b (2, 2)
    env = InstanceEnv(ir, 0, horizon=30, reward="robustness")
    goals = [(2.0, 0.0), (2.0, 2.0)]
    steps = _episode(env, lambda obs, info: _toward(obs, goals[min(info["progress"], 1)], 0.2))
    assert steps[-1][4]["is_success"] and steps[-1][2]
    # before any edge is completed: every step toward the target pays what the target's
    # robustness gained (reach: 1 - distance), nonzero and varying with the state
    first = [s for s in steps if s[4]["progress"] == 0]
    assert len(first) >= 3
    rewards = [s[1] for s in first]
    assert all(r > 0 for r in rewards) and len(set(np.round(rewards, 9))) > 1
    rho = [s[4]["target_robustness"] for s in first]
    assert np.allclose(np.diff(rho), rewards[1:])
    # the step that completes edge 1 pays the edge bonus, the last one the bonus and success
    switch = next(k for k, s in enumerate(steps) if s[4]["progress"] == 1)
    assert steps[switch][1] == pytest.approx(EDGE_BONUS)
    assert steps[-1][1] == pytest.approx(EDGE_BONUS + 1.0)


def test_moving_away_costs_and_toward_pays_on_reach_goal():
    env = InstanceEnv(compile_file(EXAMPLES / "reach_goal.spec"), 1, horizon=60,
                      reward="robustness")
    obs, info = env.reset(seed=3)
    goal = (4.5, 8.0)                                     # instance 1: (4, 8) + (0.5, 0)
    before = info["target_robustness"]
    obs, toward, _, _, info = env.step(_toward(obs, goal))
    assert toward > 0 and info["target_robustness"] > before
    away = _toward(obs, goal)
    away[1] = away[1] - 1 if away[1] > 0 else away[1] + 1  # the opposite heading
    _, reward, *_ = env.step(away)
    assert reward < 0
    still = env.step(np.array([-1.0, 0.0], np.float32))[1]   # speed 0: only the noise moves it
    assert abs(still) < abs(reward)


def test_is_success_and_the_episode_are_the_same_in_both_modes():
    ir = compile_file(EXAMPLES / "reach_goal.spec")
    for policy in (lambda obs, info: _toward(obs, (4.5, 8.0)),
                   lambda obs, info: np.array([0.0, -0.5], np.float32)):   # drives away
        runs = {m: _episode(InstanceEnv(ir, 1, horizon=40, reward=m), policy, seed=5)
                for m in REWARDS}
        sparse, dense = runs["sparse"], runs["robustness"]
        assert len(sparse) == len(dense)
        for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(sparse, dense):
            assert np.array_equal(o1, o2) and (te1, tr1) == (te2, tr2)
            assert i1["is_success"] == i2["is_success"] and i1["progress"] == i2["progress"]
            assert r1 == (1.0 if i1["is_success"] else 0.0)
    assert sparse[-1][4]["is_success"] is False and sparse[-1][3]   # the second policy failed


def test_breaking_the_safety_costs_the_penalty():
    env = InstanceEnv(compile_file(EXAMPLES / "choice.spec"), 4, horizon=60, reward="robustness")
    steps = _episode(env, lambda obs, info: np.array([1.0, 0.5], np.float32))  # into the wall
    obs, reward, terminated, truncated, info = steps[-1]
    assert terminated and not info["is_success"] and reward == -SAFETY_PENALTY
    assert info["target_robustness"] is None


def test_the_dense_env_passes_check_env():
    env = InstanceEnv(compile_file(EXAMPLES / "choice.spec"), 7, horizon=20, reward="robustness")
    check_env(env, skip_render_check=True)
    assert "reward='robustness'" in repr(env)


def test_an_unknown_reward_is_a_value_error_naming_the_choices(trained_artifact):
    ir = compile_source(TINY_SPEC, "tiny.spec")
    with pytest.raises(ValueError, match=r"unknown reward 'dense'; choose one of: sparse, robustness"):
        InstanceEnv(ir, 0, horizon=5, reward="dense")
    gen = load_generator(trained_artifact)
    with pytest.raises(ValueError, match="choose one of: sparse, robustness"):
        gen.make_env(0, reward=None)
    assert gen.make_env(0).reward == "sparse"
    env = gen.make_env(3, reward="robustness", horizon=7)
    assert env.reward == "robustness" and env.horizon == 7
    _, info = env.reset(seed=0)
    assert info["target_robustness"] < 0                   # the goal is a few steps away
