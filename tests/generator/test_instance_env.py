"""InstanceEnv and SpecTracker (issue 12): a gymnasium env of one instance, judged online
exactly as the path monitor judges a whole trajectory."""

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from spectrl_dsl.envs.monitor import PathEdge, monitor_path
from spectrl_dsl.generator.instance_env import InstanceEnv, SpecTracker, instance_paths
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.pipeline import compile_file

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("name, index", [("choice", 7), ("tower", 3), ("cartpole", 2),
                                         ("pendulum", 1), ("acrobot", 0), ("cartpole_always", 1)])
def test_issue12_instance_env_passes_check_env(name, index):
    env = InstanceEnv(compile_file(EXAMPLES / f"{name}.spec"), index, horizon=20)
    check_env(env, skip_render_check=True)
    assert f"instance={index}" in repr(env) and str(env) == repr(env)


def test_issue12_instance_env_uses_the_instance_init_params_and_horizon():
    ir = compile_file(EXAMPLES / "choice.spec")
    env = InstanceEnv(ir, 7, horizon=5)
    obs, info = env.reset(seed=3)
    # Instance 7 starts near (7, 0): normal((0, 0), 0.3) shifted 7 times by (1, 0), truncated at 1 std.
    assert np.all(np.abs(obs - [7.0, 0.0]) <= 0.3 + 1e-9) and info["t"] == 0
    again, _ = env.reset(seed=3)
    assert np.array_equal(obs, again)
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert (steps, truncated, terminated, reward, info["is_success"]) == (5, True, False, 0.0, False)
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(np.zeros(2))
    cart = InstanceEnv(compile_file(EXAMPLES / "cartpole.spec"), 3, horizon=5)
    assert cart.batched.params["length"] == pytest.approx(instantiate(cart.ir, 3).params["length"])


def test_issue12_a_wall_crash_terminates_as_violated():
    env = InstanceEnv(compile_file(EXAMPLES / "choice.spec"), 4, horizon=60)
    obs, _ = env.reset(seed=0)             # start near (4, 0): straight up hits the wall
    for t in range(60):
        obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.5], np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and not info["is_success"] and reward == 0.0
    assert 4.0 <= obs[1] <= 8.0            # stopped where it entered [1.5, 7.5] x [5, 7]


def _trajectories(rng, n, start, waypoints, steps):
    """Noisy piecewise-linear runs through random waypoints (some through the wall)."""
    out = np.empty((n, steps + 1, 2))
    for b in range(n):
        pts = [start + rng.normal(0, 0.3, 2)]
        pts += [np.asarray(w) + rng.normal(0, 1.2, 2) for w in waypoints[rng.integers(len(waypoints))]]
        legs = np.array_split(np.arange(steps + 1), len(pts) - 1)
        for (a, c), idx in zip(zip(pts[:-1], pts[1:]), legs):
            s = np.linspace(0, 1, len(idx))[:, None]
            out[b, idx] = a + s * (c - a) + rng.normal(0, 0.2, (len(idx), 2))
        if rng.random() < 0.5:
            out[b, -10:] = out[b, -10] + rng.normal(0, 0.3, (10, 2))   # linger at the end
    return out


def test_issue12_tracker_agrees_with_the_path_monitor_on_every_trajectory():
    """The online verdict equals ``monitor_path`` over the whole trajectory, for any path."""
    ir = compile_file(EXAMPLES / "choice.spec")
    inst = instantiate(ir, 2)
    paths = instance_paths(inst)
    assert paths == [("v0", "v1", "v3"), ("v0", "v2", "v3")]
    rng = np.random.default_rng(0)
    ways = [[(0, 6), (4.5, 12)], [(9, 6), (4.5, 12)], [(4.5, 6), (4.5, 12)], [(0, 6), (4.5, 9)]]
    states = _trajectories(rng, 120, np.array([2.0, 0.0]), ways, 40)
    from spectrl_dsl.envs import make_env

    env = make_env("car2d", inst.params)
    q = env.quantities(states, inst.params)
    expected = np.zeros(len(states), bool)
    for path in paths:
        edges = [inst.edge(a, b) for a, b in zip(path[:-1], path[1:])]
        res = monitor_path(q, [PathEdge(e.target, e.safety) for e in edges],
                           final_safety=inst.vertex(path[-1]).final_safety)
        expected |= res.success
    tracker = SpecTracker(inst)
    got = []
    for row in states:
        tracker.reset()
        for t in range(len(row)):
            tracker.step(env.quantities(row[None, t:t + 1], inst.params))
        got.append(tracker.satisfied)
    assert 10 < expected.sum() < len(states) - 10     # both verdicts occur
    assert np.array_equal(np.array(got), expected)


@pytest.mark.parametrize("name", ["cartpole", "cartpole_always"])
def test_issue12_tracker_agrees_with_the_path_monitor_on_windowed_predicates(name):
    """hold_angle reads the last 10 states: the tracker's window gives the same verdict."""
    ir = compile_file(EXAMPLES / f"{name}.spec")
    inst = instantiate(ir, 1)
    from spectrl_dsl.envs import make_env

    env = make_env(inst.env_name, inst.params)
    rng = np.random.default_rng(1)
    n, T = 200, 30
    angle = np.cumsum(rng.normal(0, 0.03, (n, T + 1)), axis=1) + rng.normal(0, 0.08, (n, 1))
    states = np.zeros((n, T + 1, 4))
    states[..., 2] = angle
    q = env.quantities(states, inst.params)
    expected = np.zeros(n, bool)
    for path in instance_paths(inst):
        edges = [inst.edge(a, b) for a, b in zip(path[:-1], path[1:])]
        expected |= monitor_path(q, [PathEdge(e.target, e.safety) for e in edges],
                                 final_safety=inst.vertex(path[-1]).final_safety).success
    tracker = SpecTracker(inst)
    got = []
    for row in states:
        tracker.reset()
        for t in range(T + 1):
            window = row[None, max(0, t + 1 - tracker.window):t + 1]
            tracker.step(env.quantities(window, inst.params))
        got.append(tracker.satisfied)
    assert 5 < expected.sum() < n - 5
    assert np.array_equal(np.array(got), expected)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_issue12_instance_env_of_a_gymnasium_id_passes_check_env():
    from spectrl_dsl.pipeline import compile_source

    ir = compile_source('env gym("MountainCarContinuous-v0", power = 0.0015)\n'
                        "pred right = above(0, -0.4)\n"
                        "task climb {\n    spec achieve right\n    update_env power += 0.0002\n}\n"
                        "train 0..1\n", "climb.spec")
    env = InstanceEnv(ir, 2, horizon=10)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    assert env.batched._vec.envs[0].unwrapped.power == pytest.approx(0.0019)
    env.close()
