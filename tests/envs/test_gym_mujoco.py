"""MuJoCo through gymnasium by id (issue 32, item 2): PointMaze_UMaze-v3 and Reacher-v5.

The adapter flattens PointMaze's Dict observation (observation, achieved_goal,
desired_goal), takes the goal and start cells and Reacher's target as reset parameters
the spec writes per instance, keeps MuJoCo states as (qpos, qvel, observation) so any
batch of them can be stepped, and gives both a ``position`` for ``reach``.  Skipped only
where the ``mujoco`` extra (mujoco, gymnasium-robotics) is not installed.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

import gymnasium as gym  # noqa: E402

from spectrl_dsl.diagnostics import SpecError  # noqa: E402
from spectrl_dsl.envs import EnvError, EnvParameterError, make_env  # noqa: E402
from spectrl_dsl.envs.gym_adapter import dict_obs_keys  # noqa: E402
from spectrl_dsl.ir.instantiate import instantiate  # noqa: E402
from spectrl_dsl.pipeline import check_source, compile_source  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MAZE = "PointMaze_UMaze-v3"
REACHER = "Reacher-v5"


@pytest.fixture(scope="module")
def robotics():
    pytest.importorskip("gymnasium_robotics")
    from spectrl_dsl.catalog import register_gym_plugins

    register_gym_plugins()
    assert MAZE in gym.registry


def _seeds(seed: int, n: int) -> list[int]:
    """The per-row reset seeds the adapter draws from ``default_rng(seed)``."""
    return [int(x) for x in np.random.default_rng(seed).integers(0, 2**31 - 1, size=n)]


def _flat(obs: dict) -> np.ndarray:
    return np.concatenate([obs["observation"], obs["achieved_goal"], obs["desired_goal"]])


# --------------------------------------------------------------------------- PointMaze


def test_pointmaze_dict_observation_is_flattened_in_a_fixed_order(robotics):
    assert dict_obs_keys(gym.make(MAZE).observation_space) == \
        ("observation", "achieved_goal", "desired_goal")
    cells = {"goal_row": 3, "goal_col": 2, "reset_row": 1, "reset_col": 1}
    env = make_env("gym", cells, gym_id=MAZE)
    assert (env.obs_dim, env.state_dim, env.action_dim) == (8, 12, 2)
    states = env.reset(np.random.default_rng(0), n=3)
    obs = env.observe(states)
    # row k is gymnasium's own reset with the k-th seed and the spec's cells
    ref = gym.make(MAZE)
    options = {"goal_cell": np.array([3, 2]), "reset_cell": np.array([1, 1])}
    for k, seed in enumerate(_seeds(0, 3)):
        expected, _ = ref.reset(seed=seed, options=options)
        np.testing.assert_array_equal(obs[k], _flat(expected))
    np.testing.assert_array_equal(states[:, :4], obs[:, :4])        # qpos, qvel
    q = env.quantities(states)
    np.testing.assert_array_equal(q["position"], obs[:, 4:6])       # the achieved_goal
    assert env.observed_state == (2, 3)                             # the velocity


def test_pointmaze_goal_and_start_cells_land_where_the_spec_says(robotics):
    ref = gym.make(MAZE).unwrapped
    exact = make_env("gym", {"goal_row": 3, "goal_col": 1, "reset_row": 1, "reset_col": 3,
                             "position_noise_range": 0.0}, gym_id=MAZE)
    obs = exact.observe(exact.reset(np.random.default_rng(1), n=4))
    goal = ref.maze.cell_rowcol_to_xy(np.array([3, 1]))
    start = ref.maze.cell_rowcol_to_xy(np.array([1, 3]))
    np.testing.assert_allclose(goal, [-1.0, -1.0])                  # what the example's reach uses
    np.testing.assert_array_equal(obs[:, 6:8], np.tile(goal, (4, 1)))
    np.testing.assert_array_equal(obs[:, 4:6], np.tile(start, (4, 1)))
    noisy = make_env("gym", {"goal_row": 3, "goal_col": 1}, gym_id=MAZE)  # noise 0.25 cells
    obs = noisy.observe(noisy.reset(np.random.default_rng(1), n=50))
    assert np.all(np.abs(obs[:, 6:8] - goal) <= 0.25) and np.ptp(obs[:, 6]) > 0.1


def test_pointmaze_goal_moves_per_instance(robotics):
    ir = compile_source(f"""env gym("{MAZE}", reset_row = 1, reset_col = 1, goal_row = 1,
                                goal_col = 2, position_noise_range = 0)
pred goal = reach((0, 1), 0.45)
task t {{
    spec achieve goal
    update_env goal_col += 1
    update_pred goal shift (1, 0)
}}
train 0..1
""", "maze.spec")
    env = make_env(ir.env.name, instantiate(ir, 0).params, ir.env.gym_id)
    for i in (0, 1):
        inst = instantiate(ir, i)
        assert inst.params["goal_col"] == 2 + i
        obs = env.observe(env.reset(np.random.default_rng(i), n=2, params=inst.params))
        target = inst.edges[0].target.arg("target")
        np.testing.assert_allclose(obs[:, 6:8], [target, target])   # desired_goal = reach's point
    # one batch may mix instances, each row its own goal
    obs = env.observe(env.reset(np.random.default_rng(0), n=2,
                                params={"goal_col": np.array([1.0, 3.0])}))
    np.testing.assert_allclose(obs[:, 6:8], [[-1.0, 1.0], [1.0, 1.0]])


def test_pointmaze_steps_any_batch_of_states_deterministically(robotics):
    env = make_env("gym", {"goal_row": 3, "goal_col": 3}, gym_id=MAZE)
    a = env.reset(np.random.default_rng(5), n=4)
    b = env.reset(np.random.default_rng(5), n=4)
    np.testing.assert_array_equal(a, b)
    actions = np.random.default_rng(6).uniform(-1, 1, (4, 2))
    for _ in range(30):  # into the walls too (contacts)
        a = env.step(a, actions)
    # an unrelated batch in between, then the same states again, reversed and repeated
    env.step(env.reset(np.random.default_rng(7), n=3), np.ones((3, 2)))
    once = env.step(a, actions)
    again = env.step(a[::-1].copy(), actions[::-1].copy())[::-1]
    np.testing.assert_array_equal(once, again)
    rep = env.step(np.repeat(a[:1], 5, axis=0), np.repeat(actions[:1], 5, axis=0))
    np.testing.assert_array_equal(rep, np.repeat(once[:1], 5, axis=0))
    # the goal travels with the state: stepping keeps each row's desired_goal
    np.testing.assert_array_equal(env.observe(once)[:, 6:8], env.observe(a)[:, 6:8])
    # the same as gymnasium stepping its own env from that state
    ref = gym.make(MAZE)
    ref.reset(seed=0)
    u = ref.unwrapped
    u.point_env.set_state(a[0, :2], a[0, 2:4])
    u.point_env.data.qacc_warmstart[:] = 0.0
    u.goal = env.observe(a)[0, 6:8].copy()
    expected, *_ = ref.step(actions[0].astype(np.float32))
    np.testing.assert_array_equal(env.observe(once)[0], _flat(expected))


def test_pointmaze_bad_parameters_are_clear_errors(robotics):
    with pytest.raises(EnvParameterError, match="did you mean 'goal_row'") as info:
        make_env("gym", {"gaol_row": 1, "goal_col": 1}, gym_id=MAZE)
    assert "reset_col" in str(info.value)
    with pytest.raises(EnvParameterError, match=r"wall cell \(2, 1\).*free cells"):
        make_env("gym", {"goal_row": 2, "goal_col": 1}, gym_id=MAZE)
    with pytest.raises(EnvParameterError, match="not a cell index"):
        make_env("gym", {"goal_row": 1.5, "goal_col": 1}, gym_id=MAZE)
    with pytest.raises(EnvParameterError, match=r"outside the maze \(0\.\.4\)"):
        make_env("gym", {"reset_row": 1, "reset_col": 7}, gym_id=MAZE)
    with pytest.raises(EnvParameterError, match="without goal_col"):
        make_env("gym", {"goal_row": 1}, gym_id=MAZE)
    env = make_env("gym", {"goal_row": 1, "goal_col": 1}, gym_id=MAZE)
    with pytest.raises(EnvParameterError, match="wall cell"):  # an instance's own value
        env.reset(np.random.default_rng(0), n=2, params={"goal_col": np.array([2.0, 4.0])})
    with pytest.raises(EnvError, match="default initial distribution"):
        from spectrl_dsl.values import Normal
        env.reset(np.random.default_rng(0), Normal((0.0, 0.0), 0.1), n=2)


def test_pointmaze_specs_are_checked_against_the_flat_observation_and_position(robotics):
    ok = f"""env gym("{MAZE}", goal_row = 1, goal_col = 3)
pred goal = reach((1, 1), 0.45) and above(7, 0.5)
task t {{ spec achieve goal }}
"""
    check_source(ok, "ok.spec")
    with pytest.raises(SpecError) as info:
        check_source(ok.replace("above(7", "above(8"), "bad.spec")
    assert [d.code for d in info.value.diagnostics] == ["E304"]
    with pytest.raises(SpecError) as info:
        check_source(ok.replace("goal_col = 3", "goal_cl = 3"), "bad.spec")
    (d,) = info.value.diagnostics
    assert d.code == "E504" and "goal_col" in d.help
    # an instance's wall cell: the checker does not know the map, its probe of the
    # training instances (and spectrl run's) reports it, E513
    with pytest.raises(SpecError) as info:
        check_source(ok.replace("goal_col = 3", "goal_col = 3 - 3 * i")
                     .replace("}\n", "}\ntrain 0..1\n"), "wall.spec")
    (d,) = info.value.diagnostics
    assert d.code == "E513" and "instance 1" in d.message and "wall cell (1, 0)" in d.message


# --------------------------------------------------------------------------- Reacher


def test_reacher_target_lands_in_qpos_and_the_observation():
    env = make_env("gym", {"target_x": 0.1, "target_y": -0.12}, gym_id=REACHER)
    assert (env.obs_dim, env.state_dim, env.action_dim) == (10, 18, 2)
    states = env.reset(np.random.default_rng(0), n=3)
    obs = env.observe(states)
    np.testing.assert_array_equal(states[:, 2:4], np.tile([0.1, -0.12], (3, 1)))  # qpos[2:4]
    np.testing.assert_array_equal(obs[:, 4:6], np.tile([0.1, -0.12], (3, 1)))
    # the rest of the state is gymnasium's reset with that row's seed
    ref = gym.make(REACHER)
    u = ref.unwrapped
    for k, seed in enumerate(_seeds(0, 3)):
        ref.reset(seed=seed)
        np.testing.assert_array_equal(states[k, [0, 1]], u.data.qpos[:2])
        np.testing.assert_array_equal(states[k, 4:8], u.data.qvel)
        u.set_state(states[k, :4], states[k, 4:8])
        fingertip = u.get_body_com("fingertip")[:2]
        np.testing.assert_allclose(env.quantities(states)["position"][k], fingertip, atol=1e-12)
        np.testing.assert_allclose(obs[k, 8:10], fingertip - [0.1, -0.12], atol=1e-12)


def test_reacher_target_moves_per_instance_and_steps_deterministically():
    ir = compile_source(f"""env gym("{REACHER}", target_x = 0.15, target_y = 0)
pred at = reach((0.15, 0), 0.02)
task t {{
    spec achieve at
    update_env target_y += 0.03
    update_pred at shift (0, 0.03)
}}
train 0..2
""", "reacher.spec")
    env = make_env(ir.env.name, instantiate(ir, 0).params, ir.env.gym_id)
    pools = []
    for i in range(3):
        inst = instantiate(ir, i)
        s = env.reset(np.random.default_rng(i), n=2, params=inst.params)
        np.testing.assert_allclose(s[:, 2:4], [[0.15, 0.03 * i]] * 2)
        np.testing.assert_allclose(env.observe(s)[:, 4:6], [inst.edges[0].target.arg("target")] * 2)
        pools.append(s)
    mixed = np.concatenate(pools)           # rows of three instances in one batch
    actions = np.random.default_rng(9).uniform(-1, 1, (6, 2))
    x = mixed
    for _ in range(20):
        x = env.step(x, actions)
    np.testing.assert_allclose(x[:, 2:4], mixed[:, 2:4])  # the target does not move
    y = mixed
    for _ in range(20):
        y = env.step(y, actions)
    np.testing.assert_array_equal(x, y)
    # gymnasium's own step from a state gives the adapter's next state
    ref = gym.make(REACHER)
    ref.reset(seed=0)
    ref.unwrapped.set_state(x[0, :4], x[0, 4:8])
    ref.unwrapped.data.qacc_warmstart[:] = 0.0
    expected, *_ = ref.step(actions[0].astype(np.float32))
    np.testing.assert_array_equal(env.observe(env.step(x, actions))[0], expected)


def test_reacher_bad_parameters_are_clear_errors():
    with pytest.raises(EnvParameterError, match="did you mean 'target_x'"):
        make_env("gym", {"targt_x": 0.1}, gym_id=REACHER)
    with pytest.raises(EnvParameterError, match=r"outside the target joint's range "
                                                r"\[-0.27, 0.27\]"):
        make_env("gym", {"target_x": 0.5}, gym_id=REACHER)
    with pytest.raises(EnvParameterError, match="'dt'.*cannot be set"):
        make_env("gym", {"dt": 0.01}, gym_id=REACHER)
    with pytest.raises(EnvError, match=r"shape \(B, 18\)"):
        make_env("gym", {}, gym_id=REACHER).step(np.zeros((2, 10)), np.zeros((2, 2)))
    with pytest.raises(SpecError) as info:
        check_source(f"""env gym("{REACHER}", target_x = 0.1)
pred at = reach((0.1, 0), 0.02)
task t {{
    spec achieve at
    update_env target_y += 0.01
}}
""", "r.spec")
    (d,) = info.value.diagnostics
    assert d.code == "E512" and "target_y = ..." in d.help


# --------------------------------------------------------------------------- the examples


def _tiny(name: str, tmp_path: Path, train: str, test: str) -> Path:
    """examples/NAME.spec with two training instances, one test instance and a learn block
    that trains in seconds."""
    source = (ROOT / "examples" / f"{name}.spec").read_text(encoding="utf-8")
    source = re.sub(r"(?m)^train .*$", f"train {train}", source)
    source = re.sub(r"(?m)^test .*$", f"test {test}", source)
    kept = re.findall(r"(?m)^\s*(ir_\w+ = \S+)\s*$", source)  # the example's genrl-ir choices
    source = re.sub(r"(?ms)^learn \{.*?^\}", "learn { iterations = 2  kappa_iterations = 2  "
                    "directions = 2  top_directions = 1  train_rollouts = 1  hidden = 4  "
                    "rollouts = 4  edge_rollouts = 4  horizon = 10  test_horizon = 10  "
                    + "  ".join(kept) + " }", source)
    path = tmp_path / f"{name}.spec"
    path.write_text(source, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", ["pointmaze_goal", "reacher_target"])
def test_examples_check_and_a_tiny_version_runs_end_to_end(name, tmp_path, capsys):
    if name.startswith("pointmaze"):
        pytest.importorskip("gymnasium_robotics")
    from cli_helpers import spectrl  # tests/ on sys.path (conftest)

    check_source((ROOT / "examples" / f"{name}.spec").read_text(encoding="utf-8"), name)
    path = _tiny(name, tmp_path, "0..1", "2")
    for method in ("genrl-ir", "genrl"):
        code = spectrl("run", str(path), "--method", method, "-q", "--seed", "0",
                       "-o", str(tmp_path / f"{name}.{method}.genrl"))
        out = capsys.readouterr().out
        assert code == 0, out
        assert re.search(r"successful train .*, unseen \d+", out), out
