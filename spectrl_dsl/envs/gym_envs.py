"""Each built-in environment as a single ``gymnasium.Env`` (the batched one with B = 1).

Registered (by :func:`register_envs`, run on ``import spectrl_dsl.envs``) as

    spectrl/Car2D-v0  spectrl/InertiaCar-v0  spectrl/Arm2Link-v0
    spectrl/CartPole-v0  spectrl/Pendulum-v0  spectrl/Acrobot-v0

``gymnasium.make("spectrl/CartPole-v0", length=1.2)`` sets parameters;
``init=`` takes a ``values.Dist`` (default ``EnvDefault()``) and
``reward_pred=`` a ``values.Pred`` whose robustness is the reward (default:
reward 0).  Actions are in [-1, 1]^action_dim (float32 Box), observations the
float64 observation vector.  Episodes never terminate; they are truncated by
gymnasium's TimeLimit at the registered ``max_episode_steps``.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np

from spectrl_dsl.envs.predicates import history_needed, robustness
from spectrl_dsl.values import Dist, EnvDefault, Pred

__all__ = ["SpectrlEnv", "GYM_IDS", "register_envs"]

#: gymnasium id -> (catalog name, max_episode_steps)
GYM_IDS: dict[str, tuple[str, int]] = {
    "spectrl/Car2D-v0": ("car2d", 60),
    "spectrl/InertiaCar-v0": ("inertia_car", 60),
    "spectrl/Arm2Link-v0": ("arm2link", 60),
    "spectrl/CartPole-v0": ("cartpole", 500),
    "spectrl/Pendulum-v0": ("pendulum", 200),
    "spectrl/Acrobot-v0": ("acrobot", 500),
}


class SpectrlEnv(gym.Env):
    """A built-in batched environment run one state at a time."""

    metadata = {"render_modes": []}

    def __init__(self, env_name: str, init: Dist = EnvDefault(), reward_pred: Pred | None = None,
                 render_mode: str | None = None, **params: float):
        from spectrl_dsl.envs import make_env  # the registry module stays import-light
        self.batched = make_env(env_name, params)
        self.init = init
        self.reward_pred = reward_pred
        self.render_mode = render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.batched.action_dim,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.batched.obs_dim,),
                                                np.float64)
        self._state: np.ndarray | None = None
        window = 1
        if reward_pred is not None:
            window = history_needed(reward_pred)
        self._history: deque = deque(maxlen=window)

    def _obs(self) -> np.ndarray:
        return self.batched.observe(self._state)[0]

    def _reward(self) -> float:
        if self.reward_pred is None:
            return 0.0
        q = self.batched.quantities(self._state)
        self._history.append(q)
        traj = {k: np.stack([h[k] for h in self._history], axis=1) for k in q}
        return float(robustness(self.reward_pred, traj)[0, -1])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        init = (options or {}).get("init", self.init)
        self._state = self.batched.reset(self.np_random, init, n=1)
        self._history.clear()
        if self.reward_pred is not None:
            self._reward()
        return self._obs(), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset before step")
        a = np.asarray(action, dtype=np.float64).reshape(1, -1)
        self._state = self.batched.step(self._state, a, self.np_random)
        return self._obs(), self._reward(), False, False, {}


def register_envs() -> None:
    """Register the built-ins in gymnasium's registry (idempotent, lazy entry points)."""
    for gym_id, (name, steps) in GYM_IDS.items():
        if gym_id not in gym.registry:
            gym.register(id=gym_id, entry_point="spectrl_dsl.envs.gym_envs:SpectrlEnv",
                         kwargs={"env_name": name}, max_episode_steps=steps)
