"""gymnasium integration: registered built-ins pass check_env; the adapter runs any id."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from spectrl_dsl.envs import GYM_IDS, EnvError, EnvParameterError, make_env
from spectrl_dsl.values import Atom, Box, Uniform


@pytest.mark.parametrize("gym_id", sorted(GYM_IDS))
def test_registered_builtins_pass_check_env(gym_id):
    env = gym.make(gym_id)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape
    obs2, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert not terminated and reward == 0.0


def test_registered_env_takes_parameters_init_and_reward():
    goal = Atom("reach", (("target", (1.0, 0.0)), ("eps", 0.5)))
    env = gym.make("spectrl/Car2D-v0", noise=0.0, init=Uniform(Box((0.0, 0.0), (0.0, 0.0))),
                   reward_pred=goal)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, [0.0, 0.0])
    obs, reward, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))  # speed 0.5 along +x
    np.testing.assert_allclose(obs, [0.5, 0.0])
    assert reward == pytest.approx(0.0)
    assert gym.make("spectrl/CartPole-v0", length=1.2).unwrapped.batched.params["length"] == 1.2
    with pytest.raises(EnvParameterError):
        gym.make("spectrl/CartPole-v0", lenght=1.2)


@pytest.mark.filterwarnings("ignore:.*already returned terminated")
def test_adapter_cartpole_equals_builtin_with_per_row_parameters():
    rng = np.random.default_rng(0)
    adapter = make_env("gym", {"masspole": 0.2}, gym_id="CartPole-v1")
    builtin = make_env("cartpole", {"masspole": 0.2})
    params = {"length": np.array([0.4, 0.8, 1.2])}
    s = adapter.reset(rng, n=3, params=params)
    b = s.copy()
    for _ in range(40):  # long enough to pass gymnasium's termination angle
        a = rng.uniform(-1, 1, (3, 1))
        s = adapter.step(s, a, params=params)
        b = builtin.step(b, a, params=params)
    np.testing.assert_allclose(s, b, atol=1e-9)
    assert adapter.quantities(s)["pole_angle"].shape == (3,)
    # arbitrary states can be stepped (written back into the copies)
    s2 = adapter.step(np.zeros((3, 4)), np.ones((3, 1)), params=params)
    np.testing.assert_allclose(s2, builtin.step(np.zeros((3, 4)), np.ones((3, 1)), params=params))


def test_adapter_runs_mountain_car_continuous():
    rng = np.random.default_rng(1)
    env = make_env("gym", {"power": 0.002}, gym_id="MountainCarContinuous-v0")
    s = env.reset(rng, n=4)
    assert s.shape == (4, 2) and env.action_dim == 1
    for _ in range(5):
        s = env.step(s, np.ones((4, 1)))
    assert np.all(s[:, 1] > 0)  # full throttle to the right
    assert env.observe(s).shape == (4, 2)


def test_adapter_acrobot_uses_lowercase_catalog_names():
    rng = np.random.default_rng(2)
    adapter = make_env("gym", {"link_mass_1": 0.4}, gym_id="Acrobot-v1")
    builtin = make_env("acrobot", {"link_mass_1": 0.4})
    s = adapter.reset(rng, n=2)
    b = s.copy()
    for _ in range(10):
        a = rng.uniform(-1, 1, (2, 1))
        s, b = adapter.step(s, a), builtin.step(b, a)
    np.testing.assert_allclose(s, b, atol=1e-9)
    assert all(e.unwrapped.LINK_MASS_1 == 0.4 for e in adapter._vec.envs)
    assert type(adapter._vec.envs[0].unwrapped).LINK_MASS_1 == 1.0  # the class is untouched


def test_misspelled_parameter_is_a_clear_error():
    with pytest.raises(EnvParameterError) as info:
        make_env("gym", {"lenght": 1.0}, gym_id="CartPole-v1")
    msg = str(info.value)
    assert "'lenght'" in msg and "did you mean 'length'" in msg and "masspole" in msg
    with pytest.raises(EnvParameterError, match="did you mean 'max_speed'"):
        make_env("car2d", {"max_sped": 1.0})
    with pytest.raises(EnvParameterError, match="must be > 0"):
        make_env("cartpole", {"length": -1.0})
    with pytest.raises(EnvParameterError, match="did you mean 'length'"):
        make_env("cartpole").step(np.zeros((1, 4)), np.zeros((1, 1)), params={"lengthh": 1.0})
    with pytest.raises(EnvError, match="did you mean 'car2d'"):
        make_env("car2"),


def test_import_does_not_pull_torch():
    import subprocess
    import sys
    code = "import sys, spectrl_dsl.envs; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
