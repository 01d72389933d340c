"""Any gymnasium environment, by id, behind the batched protocol (the slow path).

``GymAdapter("CartPole-v1", {"length": 1.2})`` steps ``B`` copies through
gymnasium's ``SyncVectorEnv``.  Physical parameters are set per row on each
copy's ``env.unwrapped`` (never on the class), derived quantities are
recomputed (CartPole's ``total_mass`` and ``polemass_length``), and a
parameter the environment does not have raises :class:`EnvParameterError`
(``set_wrapper_attr`` would silently create it).  A parameter name that is not
an attribute but whose upper-case spelling is (Acrobot's ``LINK_MASS_1``) is
accepted in lower case.

States: when the unwrapped env has a numeric ``state`` attribute (classic
control), the states are those arrays and any batch of states can be stepped
(they are written back into the copies first); otherwise the states are the
observations and only the states the adapter last returned can be stepped.
Termination and truncation are ignored (each copy is wrapped so it never
reports them and the vector env never auto-resets), as in the built-in
batched environments.

Actions in [-1, 1]^action_dim: a ``Box`` space is mapped affinely onto its
bounds (unbounded: unchanged); ``Discrete(n)`` takes bin
``ceil((a + 1) / 2 * n) - 1`` (CartPole: right iff a > 0), except Acrobot,
which takes ``round(1.5 a) + 1`` (the thirds of [-1, 1]) like the built-in.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import gymnasium as gym
import numpy as np
from gymnasium.vector import SyncVectorEnv

from spectrl_dsl.catalog import numeric_attributes
from spectrl_dsl.envs.base import EnvError, EnvParameterError, Params, suggest
from spectrl_dsl.envs.classic import acrobot_torque
from spectrl_dsl.envs.distributions import Init, init_parts, sample
from spectrl_dsl.envs.gym_envs import register_envs
from spectrl_dsl.values import EnvDefault

__all__ = ["GymAdapter", "gym_id_problem"]


def gym_id_problem(gym_id) -> str | None:
    """Why ``gym_id`` may not be made, or None.

    Only ids already in gymnasium's registry are made, and never through the
    ``"module:Env-v0"`` form, for which ``gymnasium.make`` imports ``module``:
    a spec or an artifact names an environment, it never makes code run.
    """
    if not isinstance(gym_id, str) or not gym_id:
        return "the gymnasium id must be a non-empty string"
    if ":" in gym_id:
        return (f"the gymnasium id {gym_id[:80]!r} names a module to import ('module:Env'); "
                f"only ids already registered with gymnasium are made")
    register_envs()
    if gym_id not in gym.registry:
        close = suggest(gym_id, list(gym.registry))
        return (f"{gym_id[:80]!r} is not a registered gymnasium environment id"
                + (f"; did you mean {close!r}?" if close else ""))
    return None


class _NoTermination(gym.Wrapper):
    """Never report termination/truncation (the batched protocol has none)."""

    def step(self, action):
        obs, reward, _terminated, _truncated, info = self.env.step(action)
        return obs, reward, False, False, info


def _cartpole_derived(u) -> None:
    u.total_mass = u.masspole + u.masscart
    u.polemass_length = u.masspole * u.length


#: Per unwrapped class name: recompute derived attributes after a parameter change.
_DERIVED = {"CartPoleEnv": _cartpole_derived}


def _obs_cos_sin(s):
    return np.stack([np.cos(s[..., 0]), np.sin(s[..., 0]), s[..., 1]], axis=-1)


def _obs_acrobot(s):
    return np.stack([np.cos(s[..., 0]), np.sin(s[..., 0]), np.cos(s[..., 1]),
                     np.sin(s[..., 1]), s[..., 2], s[..., 3]], axis=-1)


#: Per unwrapped class name: observation from state, for any leading shape.
_OBS_FROM_STATE = {
    "CartPoleEnv": lambda s: s,
    "MountainCarEnv": lambda s: s,
    "Continuous_MountainCarEnv": lambda s: s,
    "PendulumEnv": _obs_cos_sin,
    "AcrobotEnv": _obs_acrobot,
}

#: Per unwrapped class name: the predicate quantities besides ``obs``.
_QUANTITIES = {
    "CartPoleEnv": lambda s: {"pole_angle": s[..., 2]},
    "PendulumEnv": lambda s: {"angle": s[..., 0]},
    "AcrobotEnv": lambda s: {"tip_height": -np.cos(s[..., 0]) - np.cos(s[..., 1] + s[..., 0])},
}


class GymAdapter:
    """A gymnasium environment id as a :class:`~spectrl_dsl.envs.base.BatchedEnv`."""

    def __init__(self, gym_id: str, params: Mapping[str, float] | None = None, **make_kwargs):
        self.gym_id = gym_id
        self.name = f"gym:{gym_id}"
        self._make_kwargs = make_kwargs
        why = gym_id_problem(gym_id)
        if why:
            raise EnvError(f"cannot make gymnasium environment: {why}")
        try:
            # The registry's spec, not the id: nothing is parsed out of the id and imported.
            probe = gym.make(gym.registry[gym_id], **make_kwargs)
        except gym.error.Error as exc:
            raise EnvError(f"cannot make gymnasium environment {gym_id!r}: {exc}") from exc
        u = probe.unwrapped
        self._cls = type(u).__name__
        self._known = tuple(name for name, _ in numeric_attributes(u))
        self._attr = {}
        self.params: dict[str, float] = {}
        for key, value in (params or {}).items():
            self._attr[key] = self._attribute(key)
            self.params[key] = float(value)
        self.param_names = self._known
        space = probe.action_space
        self._action_space = space
        if isinstance(space, gym.spaces.Discrete):
            self.action_dim = 1
        elif isinstance(space, gym.spaces.Box):
            self.action_dim = int(np.prod(space.shape))
        else:
            raise EnvError(f"{gym_id}: unsupported action space {space}")
        obs_space = probe.observation_space
        if not isinstance(obs_space, gym.spaces.Box):
            raise EnvError(f"{gym_id}: unsupported observation space {obs_space}")
        self.obs_dim = int(np.prod(obs_space.shape))
        obs, _ = probe.reset(seed=0)
        state = getattr(u, "state", None)
        try:
            state_arr = np.asarray(state, dtype=np.float64).reshape(-1)
            self._has_state = state is not None and state_arr.size > 0
        except (TypeError, ValueError):
            self._has_state = False
        self.state_dim = state_arr.size if self._has_state else self.obs_dim
        probe.close()
        self._vec: SyncVectorEnv | None = None
        self._last_states: np.ndarray | None = None
        self._last_obs: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"GymAdapter({self.gym_id!r}, {self.params})"

    # -- parameters
    def _attribute(self, name: str) -> str:
        if name in self._known:
            return name
        if name.upper() in self._known:
            return name.upper()
        raise EnvParameterError(self.name, name, self._known)

    def _set_params(self, params: Params | None, n: int) -> None:
        merged = dict(self.params)
        for key, value in (params or {}).items():
            if key not in self._attr:
                self._attr[key] = self._attribute(key)
            merged[key] = value
        if not merged:
            return
        values = {}
        for key, value in merged.items():
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim not in (0,) and arr.shape != (n,):
                raise EnvParameterError(self.name, key, self._known,
                                        f"has shape {arr.shape}; expected a scalar or ({n},)")
            values[self._attr[key]] = np.broadcast_to(arr, (n,))
        derived = _DERIVED.get(self._cls)
        for i, sub in enumerate(self._vec.envs):
            u = sub.unwrapped
            for attr, arr in values.items():
                setattr(u, attr, float(arr[i]))
            if derived:
                derived(u)

    # -- states
    def _ensure(self, n: int) -> SyncVectorEnv:
        if self._vec is None or self._vec.num_envs != n:
            if self._vec is not None:
                self._vec.close()
            gid, kw = self.gym_id, self._make_kwargs
            self._vec = SyncVectorEnv([lambda: _NoTermination(gym.make(gym.registry[gid], **kw))
                                       for _ in range(n)])
            # gymnasium refuses step() before reset(); the states a caller steps are
            # written into the copies afterwards, so this reset only arms them.
            self._vec.reset(seed=list(range(n)))
            self._last_states = None
        return self._vec

    def _read_states(self, obs: np.ndarray) -> np.ndarray:
        if not self._has_state:
            return np.asarray(obs, dtype=np.float64).reshape(obs.shape[0], -1)
        return np.stack([np.asarray(e.unwrapped.state, dtype=np.float64).reshape(-1)
                         for e in self._vec.envs])

    def _write_states(self, states: np.ndarray) -> None:
        if self._last_states is not None and states.shape == self._last_states.shape \
                and np.array_equal(states, self._last_states):
            return
        if not self._has_state:
            raise EnvError(f"{self.name} has no settable state: it can only step the "
                           "states it last returned")
        for e, s in zip(self._vec.envs, states):
            e.unwrapped.state = np.array(s, dtype=np.float64)

    def _remember(self, states, obs):
        self._last_states = states.copy()
        self._last_obs = np.asarray(obs, dtype=np.float64).reshape(states.shape[0], -1)
        return states

    # -- protocol
    def reset(self, rng: np.random.Generator, init: Init = EnvDefault(),
              n: int | None = None, params: Params | None = None) -> np.ndarray:
        parts = init_parts(init, n)
        total = sum(c for _, c in parts)
        vec = self._ensure(total)
        self._set_params(params, total)
        seeds = [int(x) for x in rng.integers(0, 2**31 - 1, size=total)]
        obs, _ = vec.reset(seed=seeds)
        states = self._read_states(obs)
        row = 0
        custom = False
        for dist, count in parts:
            if not isinstance(dist, EnvDefault):
                if not self._has_state:
                    raise EnvError(f"{self.name}: only its default initial distribution is supported")
                x = sample(dist, count, rng)
                if x.shape[1] != self.state_dim:
                    raise EnvError(f"{self.name}: an initial distribution of dimension "
                                   f"{x.shape[1]} does not fit states of dimension {self.state_dim}")
                states[row:row + count] = x
                custom = True
            row += count
        if custom:
            self._last_states = None
            self._write_states(states)
            return self._remember(states, self.observe(states))
        return self._remember(states, obs)

    def _map_actions(self, actions: np.ndarray, n: int):
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(n, self.action_dim), -1.0, 1.0)
        space = self._action_space
        if isinstance(space, gym.spaces.Discrete):
            if self._cls == "AcrobotEnv":
                idx = acrobot_torque(a[:, 0]) + 1
            else:
                idx = np.ceil((a[:, 0] + 1.0) / 2.0 * space.n) - 1
            return (np.clip(idx, 0, space.n - 1) + space.start).astype(np.int64)
        lo, hi = space.low.reshape(-1), space.high.reshape(-1)
        finite = np.isfinite(lo) & np.isfinite(hi)
        mapped = np.where(finite, lo + (a + 1.0) / 2.0 * (hi - lo), a)
        return mapped.reshape((n,) + space.shape).astype(space.dtype)

    def step(self, states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None, params: Params | None = None) -> np.ndarray:
        states = np.asarray(states, dtype=np.float64)
        n = states.shape[0]
        vec = self._ensure(n)
        self._write_states(states)
        if params:
            self._set_params(params, n)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*already returned terminated.*")
            obs, *_ = vec.step(self._map_actions(actions, n))
        return self._remember(self._read_states(obs), obs)

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray:
        s = np.asarray(states, dtype=np.float64)
        fn = _OBS_FROM_STATE.get(self._cls)
        if fn is not None:
            return np.asarray(fn(s), dtype=np.float64)
        if not self._has_state:
            return s
        if self._last_states is not None and np.array_equal(s, self._last_states):
            return self._last_obs
        raise EnvError(f"{self.name}: cannot compute observations of arbitrary states")

    def quantities(self, states: np.ndarray, params: Params | None = None) -> dict[str, np.ndarray]:
        s = np.asarray(states, dtype=np.float64)
        out = {"obs": self.observe(s)}
        extra = _QUANTITIES.get(self._cls)
        if extra is not None:
            out.update(extra(s))
        return out

    def close(self) -> None:
        if self._vec is not None:
            self._vec.close()
            self._vec = None
