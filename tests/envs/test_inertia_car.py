"""The car with inertia (envs/inertia_car.py): its formulas against a plain per-row loop,
per-row parameters, clipping, seeding, the reachability bound, gymnasium, and the physics
that make it a different task from car2d's (a car that must brake)."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from spectrl_dsl.envs import EnvError, make_env
from spectrl_dsl.envs.base import PreDrawnNoise
from spectrl_dsl.envs.distributions import truncated_standard_normal
from spectrl_dsl.envs.predicates import holds
from spectrl_dsl.envs.reach import out_of_reach
from spectrl_dsl.generator.controller import state_from_observation
from spectrl_dsl.ir import instantiate
from spectrl_dsl.pipeline import compile_file
from spectrl_dsl.values import Atom, Box, Normal, Uniform

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("dt", "max_accel", "drag", "max_speed", "noise")


def _reference_step(state, action, dt, max_accel, drag, max_speed, noise=0.0, z=(0.0, 0.0)):
    """One row, written out with Python floats: the documented formulas."""
    x, y, vx, vy = (float(c) for c in state)
    ax, ay = (min(max(float(c), -1.0), 1.0) for c in action)
    vx = (1.0 - drag * dt) * vx + dt * (max_accel * ax + noise * float(z[0]))
    vy = (1.0 - drag * dt) * vy + dt * (max_accel * ay + noise * float(z[1]))
    speed = (vx * vx + vy * vy) ** 0.5
    if speed > max_speed:
        vx, vy = vx * max_speed / speed, vy * max_speed / speed
    return [x + dt * vx, y + dt * vy, vx, vy]


def _batch(rng, n):
    states = np.concatenate([rng.uniform(-10, 10, (n, 2)), rng.uniform(-12, 12, (n, 2))], axis=1)
    actions = rng.uniform(-1.5, 1.5, (n, 2))   # some outside [-1, 1]: clipped
    return states, actions


def test_step_matches_a_per_row_loop_without_noise():
    env = make_env("inertia_car", {"noise": 0.0})
    p = env.params
    states, actions = _batch(np.random.default_rng(0), 200)
    out = env.step(states, actions)
    expected = [_reference_step(s, a, p["dt"], p["max_accel"], p["drag"], p["max_speed"])
                for s, a in zip(states, actions)]
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    assert out.shape == (200, 4) and out.dtype == np.float64


def test_step_matches_a_per_row_loop_with_noise_and_per_row_parameters():
    rng = np.random.default_rng(1)
    n = 64
    states, actions = _batch(rng, n)
    params = {"dt": rng.uniform(0.05, 0.2, n), "max_accel": rng.uniform(5, 30, n),
              "drag": rng.uniform(0, 2, n), "max_speed": rng.uniform(2, 12, n),
              "noise": rng.uniform(0, 3, n)}
    env = make_env("inertia_car")
    out = env.step(states, actions, np.random.default_rng(7), params)
    z = truncated_standard_normal((n, 2), 1.0, np.random.default_rng(7))
    expected = [_reference_step(states[r], actions[r], *(params[k][r] for k in NAMES), z=z[r])
                for r in range(n)]
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    # each row is the scalar-parameter environment of its own values
    for r in (0, 17, 63):
        alone = make_env("inertia_car", {k: float(params[k][r]) for k in NAMES})
        row = alone.step(states[r:r + 1], actions[r:r + 1], PreDrawnNoise(z[r:r + 1]))
        np.testing.assert_allclose(out[r], row[0], rtol=1e-12, atol=1e-12)
    # a scalar among per-row arrays means every row
    mixed = env.step(states, actions, np.random.default_rng(7), {**params, "drag": 0.3})
    expected = [_reference_step(states[r], actions[r], params["dt"][r], params["max_accel"][r],
                                0.3, params["max_speed"][r], params["noise"][r], z[r])
                for r in range(n)]
    np.testing.assert_allclose(mixed, expected, rtol=1e-12, atol=1e-12)


def test_speed_is_clipped_keeping_the_heading():
    env = make_env("inertia_car", {"noise": 0.0, "max_speed": 3.0})
    states = np.array([[0.0, 0.0, 30.0, 40.0], [1.0, 2.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    actions = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    out = env.step(states, actions)
    speed = np.hypot(out[:, 2], out[:, 3])
    # row 0: (1 - 0.05) * (30, 40) = (28.5, 38) has speed 47.5 -> 3 along (0.6, 0.8)
    np.testing.assert_allclose(out[0], [0.1 * 1.8, 0.1 * 2.4, 1.8, 2.4], rtol=1e-12)
    # row 1 is slow: drag only, no clipping
    np.testing.assert_allclose(out[1], [1.0 + 0.1 * 0.95, 2.0, 0.95, 0.0], rtol=1e-12)
    # row 2: dt * max_accel * (1, 1) = (2, 2), speed 2.83 < 3
    np.testing.assert_allclose(out[2, 2:], [2.0, 2.0], rtol=1e-12)
    assert np.all(speed <= 3.0 * (1 + 1e-12))
    # over a long full-throttle run the speed stays at the bound
    s = np.zeros((5, 4))
    for _ in range(40):
        s = env.step(s, np.tile([1.0, -0.5], (5, 1)))
        assert np.all(np.hypot(s[:, 2], s[:, 3]) <= 3.0 * (1 + 1e-12))
    np.testing.assert_allclose(np.hypot(s[:, 2], s[:, 3]), 3.0, rtol=1e-12)


def test_actions_are_clipped_to_the_unit_box():
    env = make_env("inertia_car", {"noise": 0.0})
    s = np.zeros((3, 4))
    big = env.step(s, np.array([[5.0, -7.0], [1.0, -1.0], [0.2, 3.0]]))
    unit = env.step(s, np.array([[1.0, -1.0], [1.0, -1.0], [0.2, 1.0]]))
    np.testing.assert_array_equal(big, unit)
    np.testing.assert_allclose(unit[0], [0.2, -0.2, 2.0, -2.0], rtol=1e-12)


def test_seeded_runs_repeat_and_noise_needs_a_generator():
    env = make_env("inertia_car", {"noise": 2.0})
    states, actions = _batch(np.random.default_rng(3), 50)

    def run(seed):
        rng = np.random.default_rng(seed)
        s = env.reset(rng, Normal((1.0, 2.0), 0.3), n=50)
        for _ in range(20):
            s = env.step(s, actions, rng)
        return s

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))
    with pytest.raises(ValueError, match="random generator"):
        env.step(states, actions)
    # without noise nothing is drawn: no generator needed, and step_noise says so
    quiet = make_env("inertia_car", {"noise": 0.0})
    quiet.step(states, actions)
    assert quiet.step_noise(np.random.default_rng(0), 50, 10) is None
    # a whole rollout's noise drawn at once has the shape step reads row by row
    z = env.step_noise(np.random.default_rng(0), 50, 10)
    assert z.shape == (10, 50, 2) and np.all(np.abs(z) <= 1.0)
    np.testing.assert_array_equal(env.step(states, actions, PreDrawnNoise(z[3])),
                                  make_env("inertia_car", {"noise": 2.0}).step(
                                      states, actions, PreDrawnNoise(z[3])))


def test_reset_starts_at_rest_and_reads_quantities():
    env = make_env("inertia_car")
    rng = np.random.default_rng(0)
    s = env.reset(rng, [(Normal((5.0, 0.0), 0.3), 3), (Uniform(Box((0, 0), (1, 1))), 2)])
    assert s.shape == (5, 4) and np.all(s[:, 2:] == 0.0)
    assert np.all(np.abs(s[:3, :2] - [5.0, 0.0]) <= 0.3)
    default = env.reset(rng, n=100)
    assert np.all(np.abs(default[:, :2]) <= 0.3) and np.all(default[:, 2:] == 0.0)
    full = env.reset(rng, Uniform(Box((0, 0, 1, 1), (0, 0, 1, 1))), n=2)   # a whole state
    np.testing.assert_array_equal(full, [[0, 0, 1, 1]] * 2)
    with pytest.raises(EnvError):
        env.reset(rng, Normal((0.0, 0.0, 0.0), 0.3), n=2)
    traj = np.random.default_rng(1).normal(size=(3, 7, 4))
    q = env.quantities(traj)
    np.testing.assert_array_equal(q["position"], traj[..., :2])
    np.testing.assert_array_equal(q["obs"], traj)
    np.testing.assert_array_equal(env.observe(traj), traj)
    np.testing.assert_array_equal(state_from_observation(env)(traj), traj)
    assert not hasattr(env, "position_action") and not hasattr(env, "frame_action")


def test_position_step_bound_holds_for_any_action_and_noise():
    rng = np.random.default_rng(2)
    n = 500
    params = {"dt": rng.uniform(0.05, 0.3, n), "max_speed": rng.uniform(1, 15, n),
              "noise": rng.uniform(0, 50, n), "max_accel": rng.uniform(1, 100, n)}
    env = make_env("inertia_car")
    bound = env.position_step_bound(params)
    assert bound.shape == (2,)
    np.testing.assert_allclose(bound, np.max(params["dt"] * params["max_speed"]))
    states, _ = _batch(rng, n)
    for _ in range(20):
        nxt = env.step(states, rng.uniform(-1, 1, (n, 2)), rng, params)
        moved = np.abs(nxt[:, :2] - states[:, :2])
        own = (params["dt"] * params["max_speed"])[:, None]
        assert np.all(moved <= own * (1 + 1e-12)) and np.all(moved <= bound * (1 + 1e-12))
        states = nxt
    np.testing.assert_allclose(make_env("inertia_car").position_step_bound(), [1.0, 1.0])
    np.testing.assert_allclose(env.position_step_bound({"dt": 0.2, "max_speed": 4.0}), [0.8, 0.8])


def test_reach_bound_decides_only_what_no_rollout_reaches():
    env = make_env("inertia_car", {"noise": 0.0})
    starts = np.zeros((4, 4))
    near = Atom("reach", (("target", (10.0, 0.0)), ("eps", 1.0)))
    far = Atom("reach", (("target", (40.0, 0.0)), ("eps", 1.0)))
    assert not out_of_reach(env, starts, [near], None, 15)
    assert out_of_reach(env, starts, [far], None, 15)
    # full throttle gets within the near goal's disc in 15 steps, never near the far one
    s = starts
    for _ in range(15):
        s = env.step(s, np.tile([1.0, 0.0], (4, 1)))
    assert np.all(s[:, 0] > 9.0) and np.all(s[:, 0] < 39.0)


def test_registered_in_gymnasium():
    env = gym.make("spectrl/InertiaCar-v0", noise=0.0, max_accel=10.0,
                   init=Uniform(Box((1.0, 2.0), (1.0, 2.0))))
    assert env.unwrapped.batched.params["max_accel"] == 10.0
    assert env.spec.max_episode_steps == 60
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, [1.0, 2.0, 0.0, 0.0])
    obs, reward, terminated, truncated, _ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs, [1.1, 2.0, 1.0, 0.0], rtol=1e-12)
    assert env.observation_space.shape == (4,) and env.action_space.shape == (2,)
    assert reward == 0.0 and not terminated and not truncated


# ------------------------------------------------------------------ the physics: braking


GOAL = np.array([4.0, 8.0])


def _run(env, policy, steps=60, n=8, seed=0):
    """Positions and speeds of ``n`` rollouts from car2d's start distribution."""
    rng = np.random.default_rng(seed)
    s = env.reset(rng, Normal((0.0, 0.0), 0.3), n=n)
    traj = [s]
    for _ in range(steps):
        s = env.step(s, policy(s), rng)
        traj.append(s)
    traj = np.stack(traj, axis=1)                     # (n, steps + 1, state_dim)
    dist = np.linalg.norm(traj[..., :2] - GOAL, axis=-1)
    speed = np.linalg.norm(traj[..., 2:], axis=-1) if traj.shape[-1] == 4 else None
    return dist, speed


def _toward_goal(s):
    """The displacement that solves car2d: the vector to the goal, at most 1 long."""
    d = GOAL - s[:, :2]
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1.0)


def test_a_displacement_controller_stops_car2d_but_overshoots_with_inertia():
    car = make_env("car2d", {"noise": 0.0})
    dist, _ = _run(car, lambda s: car.position_action(_toward_goal(s)))
    assert np.all(dist[:, -30:] < 1e-9)               # car2d: parked exactly on the goal
    inertia = make_env("inertia_car", {"noise": 0.0})
    dist, speed = _run(inertia, _toward_goal)          # the same vector as an acceleration
    _overshoots(dist, speed)
    # not slow inside the disc (inertia_park's target) in 40 steps; only drag, after some
    # swings through the goal, slows it down there later
    assert not np.any(((dist < 1.0) & (speed < 1.0))[:, :41])
    # full acceleration towards the goal shoots through it too
    dist, speed = _run(inertia, lambda s: (GOAL - s[:, :2]) / np.linalg.norm(
        GOAL - s[:, :2], axis=1, keepdims=True))
    _overshoots(dist, speed)


def _overshoots(dist, speed):
    """Every rollout enters the goal's disc fast and leaves it again."""
    assert np.all(dist.min(axis=1) < 1.0)
    entered = np.argmax(dist < 1.0, axis=1)
    assert np.all(speed[np.arange(len(dist)), entered] > 5.0)
    for r in range(len(dist)):
        assert dist[r, entered[r]:].max() > 1.5


def test_a_pd_controller_parks_the_car_with_inertia():
    env = make_env("inertia_car")                      # default noise
    dist, speed = _run(env, lambda s: 1.0 * (GOAL - s[:, :2]) - 0.3 * s[:, 2:], n=200)
    assert np.all(dist[:, -20:] < 0.3) and np.all(speed[:, -20:] < 0.5)
    assert np.all(dist[:, :16].min(axis=1) < 1.0)      # and gets there within 15 steps


def _reach_target(pred):
    """The target point of the first ``reach`` atom of ``pred``."""
    if isinstance(pred, Atom):
        return pred.arg("target") if pred.kind == "reach" else None
    return _reach_target(pred.left) or _reach_target(pred.right)


@pytest.mark.parametrize("name", ["inertia_park", "inertia_park_obs"])
def test_park_examples_are_feasible_for_a_braking_controller(name):
    """A PD controller (around the obstacle through a waypoint) satisfies the park target of
    the first and last training instances within a training edge's horizon."""
    ir = compile_file(ROOT / "examples" / f"{name}.spec")
    env = make_env("inertia_car")
    horizon = int(ir.learn["horizon"])
    detour = name.endswith("_obs")   # left of the obstacle [1, 5] x [3, 5], then the goal
    for i in (0, 5):
        inst = instantiate(ir, i)
        (edge,) = inst.edges
        goal = np.array(_reach_target(edge.target))
        rng = np.random.default_rng(i)
        s = env.reset(rng, inst.init, n=200, params=inst.params)
        traj = [s]
        for _ in range(horizon):
            aim = np.tile(goal, (len(s), 1))
            if detour:
                aim[s[:, 1] < 5.5] = (-0.5, 6.0)
            s = env.step(s, 1.0 * (aim - s[:, :2]) - 0.35 * s[:, 2:], rng, inst.params)
            traj.append(s)
        q = env.quantities(np.stack(traj, axis=1))
        reached = holds(edge.target, q).any(axis=1)
        safe = holds(edge.safety, q).all(axis=1)
        assert reached.mean() > 0.95 and safe.mean() > 0.95, (name, i)
