"""Any gymnasium environment, by id, behind the batched protocol (the slow path).

``GymAdapter("CartPole-v1", {"length": 1.2})`` steps ``B`` copies through
gymnasium's ``SyncVectorEnv``.  Physical parameters are set per row on each
copy's ``env.unwrapped`` (never on the class), derived quantities are
recomputed (CartPole's ``total_mass`` and ``polemass_length``), and a
parameter the environment does not have raises :class:`EnvParameterError`
(``set_wrapper_attr`` would silently create it).  A parameter name that is not
an attribute but whose upper-case spelling is (Acrobot's ``LINK_MASS_1``) is
accepted in lower case.

Reset parameters (``catalog.GYM_EXTRAS``) choose what the environment draws at
reset, per row: PointMaze's ``goal_row``/``goal_col`` and ``reset_row``/``reset_col``
go to its reset as ``options={"goal_cell": ..., "reset_cell": ...}`` (integers, a
free cell of the maze); Reacher's ``target_x``/``target_y`` are written into the
target's joints (``qpos[2:4]``, within their range) with ``set_state`` after the
reset, and the observation's target entries are recomputed.  Both also have a
``position`` quantity (PointMaze: the ``achieved_goal``; Reacher: the fingertip,
``obs[8:10] + obs[4:6]``), so ``reach``, ``inside`` and ``avoid`` apply.

Observations: a ``Box`` is flattened; a ``Dict`` of ``Box`` parts is flattened
part by part in a fixed key order, ``observation`` first and then the other keys
sorted (PointMaze: ``observation`` (x, y, vx, vy), ``achieved_goal`` (x, y),
``desired_goal`` (x, y)).

States, three kinds:

* classic control (a numeric ``state`` attribute of the unwrapped env): those
  arrays; any batch of states can be stepped (they are written back into the
  copies first);
* MuJoCo (a public ``set_state(qpos, qvel)`` and ``data``, no actuator
  activations; PointMaze's ``point_env``): ``(qpos, qvel, observation)``; one
  environment steps every row in turn: ``set_state``, MuJoCo's warm start zeroed
  (so the next state is a function of the state and the action only), PointMaze's
  ``goal`` set from the row's ``desired_goal``, then ``step``.  Any batch can be
  stepped;
* otherwise the observations, and only the states the adapter last returned can
  be stepped.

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

from spectrl_dsl.catalog import GYM_EXTRAS, numeric_attributes, register_gym_plugins
from spectrl_dsl.envs.base import EnvError, EnvParameterError, Params, suggest
from spectrl_dsl.envs.classic import acrobot_torque
from spectrl_dsl.envs.distributions import Init, init_parts, sample
from spectrl_dsl.envs.gym_envs import register_envs
from spectrl_dsl.values import EnvDefault

__all__ = ["GymAdapter", "gym_id_problem", "dict_obs_keys"]


def gym_id_problem(gym_id) -> str | None:
    """Why ``gym_id`` may not be made, or None.

    Only ids already in gymnasium's registry are made, and never through the
    ``"module:Env-v0"`` form, for which ``gymnasium.make`` imports ``module``:
    a spec or an artifact names an environment, it never makes code run.  An id
    not registered yet is looked up again after the fixed ``catalog.GYM_PLUGINS``
    (gymnasium-robotics) are imported, when installed.
    """
    if not isinstance(gym_id, str) or not gym_id:
        return "the gymnasium id must be a non-empty string"
    if ":" in gym_id:
        return (f"the gymnasium id {gym_id[:80]!r} names a module to import ('module:Env'); "
                f"only ids already registered with gymnasium are made")
    register_envs()
    if gym_id not in gym.registry:
        register_gym_plugins()
    if gym_id not in gym.registry:
        close = suggest(gym_id, list(gym.registry))
        return (f"{gym_id[:80]!r} is not a registered gymnasium environment id"
                + (f"; did you mean {close!r}?" if close else ""))
    return None


def dict_obs_keys(space: gym.spaces.Dict) -> tuple[str, ...]:
    """The order a ``Dict`` observation is flattened in: ``observation`` first, then the
    other keys sorted (PointMaze: observation, achieved_goal, desired_goal)."""
    keys = sorted(space.spaces)
    if "observation" in keys:
        keys.remove("observation")
        keys.insert(0, "observation")
    return tuple(keys)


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

#: Per unwrapped class name: the public attribute holding the MuJoCo environment whose
#: ``(qpos, qvel)`` is the state (default: the unwrapped env itself).
_PHYSICS_ATTR = {"PointMazeEnv": "point_env"}


def _physics(u):
    """The MuJoCo env (public ``set_state`` and ``data``, no actuator activations) whose
    ``(qpos, qvel)`` is ``u``'s state, or None."""
    attr = _PHYSICS_ATTR.get(type(u).__name__)
    p = getattr(u, attr, None) if attr else u
    data, model = getattr(p, "data", None), getattr(p, "model", None)
    if (callable(getattr(p, "set_state", None))
            and all(hasattr(data, f) for f in ("qpos", "qvel", "qacc_warmstart"))
            and getattr(model, "na", None) == 0):
        return p
    return None


def _set(u, attr: str, value: float) -> None:
    """``setattr`` of a parameter, an integral value as an int where the attribute is one
    (Reacher's ``frame_skip``)."""
    current = getattr(u, attr, None)
    if isinstance(current, int) and not isinstance(current, bool) and float(value).is_integer():
        value = int(value)
    setattr(u, attr, value)


class _Profile:
    """What one unwrapped class adds (``catalog.GYM_EXTRAS``): reset parameters, validated
    and applied per row, a ``position`` quantity read from the flat observation and the
    observation components a goal-relative policy reads besides the goal vector."""

    observed_state: tuple[int, ...] = ()

    def __init__(self, adapter: "GymAdapter", u, phys):
        self.a = adapter

    def bad(self, name, problem):
        return EnvParameterError(self.a.name, name, self.a.param_names, problem)

    def validate(self, values: dict[str, np.ndarray]) -> None:
        """Raise :class:`EnvParameterError` for a value the environment cannot take."""

    def options(self, values: dict[str, np.ndarray], row: int) -> dict | None:
        return None

    def after_reset(self, u, phys, values: dict[str, np.ndarray], row: int, obs):
        return obs

    def write_extra(self, u, obs) -> None:
        """State besides ``(qpos, qvel)``, from the row's flat observation."""

    def position(self, obs):
        raise NotImplementedError


class _Reacher(_Profile):
    """Reacher-v5 (and v4): observation ``cos q (2), sin q (2), target (x, y), qvel[:2],
    fingertip - target (x, y[, z])``; the target's slide joints are named ``target_x``
    and ``target_y``."""

    observed_state = (0, 1, 2, 3, 6, 7)   # cos q, sin q, the arm's joint velocities

    def __init__(self, adapter, u, phys):
        super().__init__(adapter, u, phys)
        self.joints = {}
        for name in ("target_x", "target_y"):
            joint = phys.model.joint(name)
            lo, hi = (float(x) for x in joint.range)
            self.joints[name] = (int(joint.qposadr[0]), lo, hi)

    def validate(self, values):
        for name, arr in values.items():
            _, lo, hi = self.joints[name]
            bad = arr[(arr < lo) | (arr > hi) | ~np.isfinite(arr)]
            if bad.size:
                raise self.bad(name, f"= {float(bad[0]):g} is outside the target joint's "
                                     f"range [{lo:g}, {hi:g}] (the arm reaches 0.21 from "
                                     f"the origin)")

    def after_reset(self, u, phys, values, row, obs):
        if not values:
            return obs
        qpos, qvel = phys.data.qpos.copy(), phys.data.qvel.copy()
        for name, arr in values.items():
            qpos[self.joints[name][0]] = arr[row]
        phys.set_state(qpos, qvel)
        obs = obs.copy()
        obs[4:6] = [qpos[self.joints["target_x"][0]], qpos[self.joints["target_y"][0]]]
        obs[8:10] = (phys.get_body_com("fingertip") - phys.get_body_com("target"))[:2]
        return obs

    def position(self, obs):
        return obs[..., 8:10] + obs[..., 4:6]


class _PointMaze(_Profile):
    """PointMaze: the goal and the start are drawn in cells (row, col) of the maze map
    (1 = wall), each with uniform noise of ``position_noise_range`` cells per axis."""

    observed_state = (2, 3)               # the ball's velocity

    def __init__(self, adapter, u, phys):
        super().__init__(adapter, u, phys)
        self.map = [list(r) for r in u.maze.maze_map]
        sl = adapter._obs_slices
        self.achieved, self.desired = sl["achieved_goal"], sl["desired_goal"]

    def _free(self) -> str:
        cells = [f"({r}, {c})" for r, line in enumerate(self.map)
                 for c, v in enumerate(line) if v != 1]
        return ", ".join(cells)

    def validate(self, values):
        for name, arr in values.items():
            if not np.all(np.isfinite(arr) & (arr == np.round(arr))):
                value = arr[~(np.isfinite(arr) & (arr == np.round(arr)))][0]
                raise self.bad(name, f"= {float(value):g} is not a cell index (an integer)")
            size = len(self.map) if name.endswith("_row") else len(self.map[0])
            out = arr[(arr < 0) | (arr >= size)]
            if out.size:
                raise self.bad(name, f"= {int(out[0])} is outside the maze "
                                     f"(0..{size - 1}); free cells (row, col): {self._free()}")
        for what in ("goal", "reset"):
            row, col = values.get(f"{what}_row"), values.get(f"{what}_col")
            if (row is None) != (col is None):
                given, missing = (f"{what}_row", f"{what}_col") if col is None \
                    else (f"{what}_col", f"{what}_row")
                raise self.bad(given, f"is given without {missing}: the {what} cell "
                                      f"needs both")
            if row is None:
                continue
            for r, c in zip(row.astype(int), col.astype(int)):
                if self.map[r][c] == 1:
                    raise self.bad(f"{what}_row", f"= {r} with {what}_col = {c} puts the "
                                                  f"{what} in the wall cell ({r}, {c}); free "
                                                  f"cells (row, col): {self._free()}")

    def options(self, values, row):
        out = {}
        for what in ("goal", "reset"):
            if f"{what}_row" in values:
                out[f"{what}_cell"] = np.array([int(values[f"{what}_row"][row]),
                                                int(values[f"{what}_col"][row])])
        return out or None

    def write_extra(self, u, obs):
        u.goal = np.array(obs[self.desired], dtype=np.float64)

    def position(self, obs):
        return obs[..., self.achieved]


#: Per unwrapped class name (the names of ``catalog.GYM_EXTRAS``).
_PROFILES = {"ReacherEnv": _Reacher, "PointMazeEnv": _PointMaze}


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
        extras = GYM_EXTRAS.get(self._cls)
        self._reset_names = extras.reset_params if extras else ()
        self._known = tuple(name for name, _ in numeric_attributes(u)) + self._reset_names
        self.param_names = self._known
        self._attr = {}
        self.params: dict[str, float] = {}
        for key, value in (params or {}).items():
            self._attr[key] = self._attribute(key)
            self.params[key] = float(value)
        space = probe.action_space
        self._action_space = space
        if isinstance(space, gym.spaces.Discrete):
            self.action_dim = 1
        elif isinstance(space, gym.spaces.Box):
            self.action_dim = int(np.prod(space.shape))
        else:
            raise EnvError(f"{gym_id}: unsupported action space {space}")
        obs_space = probe.observation_space
        self._obs_keys: tuple[str, ...] | None = None
        self._obs_slices: dict[str, slice] = {}
        if isinstance(obs_space, gym.spaces.Dict) and obs_space.spaces and all(
                isinstance(part, gym.spaces.Box) for part in obs_space.spaces.values()):
            self._obs_keys = dict_obs_keys(obs_space)
            at = 0
            for key in self._obs_keys:
                size = int(np.prod(obs_space.spaces[key].shape))
                self._obs_slices[key] = slice(at, at + size)
                at += size
            self.obs_dim = at
        elif isinstance(obs_space, gym.spaces.Box):
            self.obs_dim = int(np.prod(obs_space.shape))
        else:
            raise EnvError(f"{gym_id}: unsupported observation space {obs_space} (a Box, or a "
                           f"Dict of Boxes)")
        obs, _ = probe.reset(seed=0)
        state = getattr(u, "state", None)
        try:
            state_arr = np.asarray(state, dtype=np.float64).reshape(-1)
            self._has_state = state is not None and state_arr.size > 0
        except (TypeError, ValueError):
            self._has_state = False
        phys = None if self._has_state else _physics(u)
        self._physics = phys is not None
        if self._physics:
            self._nq, self._nv = int(phys.data.qpos.size), int(phys.data.qvel.size)
            self._obs_at = self._nq + self._nv
            self.state_dim = self._obs_at + self.obs_dim
        else:
            self.state_dim = state_arr.size if self._has_state else self.obs_dim
        profile = _PROFILES.get(self._cls)
        self._profile: _Profile | None = (profile(self, u, phys)
                                          if profile is not None and phys is not None
                                          else None)
        if self._reset_names and self._profile is None:
            self._reset_names = ()  # no settable state: the reset parameters cannot apply
            self._known = tuple(name for name, _ in numeric_attributes(u))
            self.param_names = self._known
            for key in self.params:
                self._attribute(key)
        if self._profile is not None:
            self.observed_state = self._profile.observed_state
            self._profile.validate(self._reset_values(None, 1))
        for key, attr in self._attr.items():
            if key not in self._reset_names:
                try:
                    _set(u, attr, self.params[key])
                except (AttributeError, TypeError) as exc:
                    raise EnvParameterError(self.name, key, self._known,
                                            f"cannot be set ({exc})") from None
        probe.close()
        self._vec: SyncVectorEnv | None = None
        self._solo: gym.Env | None = None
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

    def _row_values(self, params: Params | None, n: int) -> dict[str, np.ndarray]:
        """Every parameter (the constructor's, then ``params``) as an array ``(n,)``."""
        merged = dict(self.params)
        for key, value in (params or {}).items():
            if key not in self._attr:
                self._attr[key] = self._attribute(key)
            merged[key] = value
        values = {}
        for key, value in merged.items():
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim not in (0,) and arr.shape != (n,):
                raise EnvParameterError(self.name, key, self._known,
                                        f"has shape {arr.shape}; expected a scalar or ({n},)")
            values[key] = np.broadcast_to(arr, (n,))
        return values

    def _reset_values(self, params: Params | None, n: int) -> dict[str, np.ndarray]:
        return {k: v for k, v in self._row_values(params, n).items() if k in self._reset_names}

    def _attr_values(self, params: Params | None, n: int) -> dict[str, np.ndarray]:
        return {self._attr[k]: v for k, v in self._row_values(params, n).items()
                if k not in self._reset_names}

    def _set_params(self, params: Params | None, n: int) -> None:
        values = self._attr_values(params, n)
        if not values:
            return
        derived = _DERIVED.get(self._cls)
        for i, sub in enumerate(self._vec.envs):
            u = sub.unwrapped
            for attr, arr in values.items():
                _set(u, attr, float(arr[i]))
            if derived:
                derived(u)

    # -- observations
    def _flat(self, obs) -> np.ndarray:
        """One copy's observation as a float64 vector (a Dict in ``dict_obs_keys`` order)."""
        if self._obs_keys is not None:
            return np.concatenate([np.asarray(obs[k], dtype=np.float64).reshape(-1)
                                   for k in self._obs_keys])
        return np.asarray(obs, dtype=np.float64).reshape(-1)

    # -- states
    def _make_one(self) -> gym.Env:
        return _NoTermination(gym.make(gym.registry[self.gym_id], **self._make_kwargs))

    def _ensure(self, n: int) -> SyncVectorEnv:
        if self._vec is None or self._vec.num_envs != n:
            if self._vec is not None:
                self._vec.close()
            self._vec = SyncVectorEnv([self._make_one for _ in range(n)])
            # gymnasium refuses step() before reset(); the states a caller steps are
            # written into the copies afterwards, so this reset only arms them.
            self._vec.reset(seed=list(range(n)))
            self._last_states = None
        return self._vec

    def _ensure_solo(self) -> gym.Env:
        """The one environment a MuJoCo adapter steps every row with."""
        if self._solo is None:
            self._solo = self._make_one()
            self._solo.reset(seed=0)  # gymnasium refuses step() before reset()
        return self._solo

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

    def _physics_state(self, phys, obs) -> np.ndarray:
        return np.concatenate([np.asarray(phys.data.qpos, dtype=np.float64),
                               np.asarray(phys.data.qvel, dtype=np.float64), obs])

    def _check_states(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != self.state_dim:
            raise EnvError(f"{self.name}: states must have shape (B, {self.state_dim}), "
                           f"found {states.shape}")
        return states

    # -- protocol
    def reset(self, rng: np.random.Generator, init: Init = EnvDefault(),
              n: int | None = None, params: Params | None = None) -> np.ndarray:
        parts = init_parts(init, n)
        total = sum(c for _, c in parts)
        if self._physics:
            for dist, _ in parts:
                if not isinstance(dist, EnvDefault):
                    raise EnvError(f"{self.name}: only its default initial distribution is "
                                   "supported")
            return self._reset_physics(rng, total, params)
        vec = self._ensure(total)
        self._set_params(params, total)
        seeds = [int(x) for x in rng.integers(0, 2**31 - 1, size=total)]
        obs, _ = vec.reset(seed=seeds)
        if self._obs_keys is not None:
            obs = np.stack([self._flat({k: obs[k][i] for k in self._obs_keys})
                            for i in range(total)])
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

    def _reset_physics(self, rng, total: int, params: Params | None) -> np.ndarray:
        env = self._ensure_solo()
        u = env.unwrapped
        phys = _physics(u)
        attrs = self._attr_values(params, total)
        resets = self._reset_values(params, total)
        if self._profile is not None:
            self._profile.validate(resets)
        seeds = [int(x) for x in rng.integers(0, 2**31 - 1, size=total)]
        out = np.empty((total, self.state_dim))
        for i, seed in enumerate(seeds):
            for attr, arr in attrs.items():
                _set(u, attr, float(arr[i]))
            options = self._profile.options(resets, i) if self._profile is not None else None
            obs, _ = env.reset(seed=seed, options=options)
            obs = self._flat(obs)
            if self._profile is not None:
                obs = self._profile.after_reset(u, phys, resets, i, obs)
            out[i] = self._physics_state(phys, obs)
        return out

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
        if self._physics:
            return self._step_physics(self._check_states(states), actions, params)
        vec = self._ensure(n)
        self._write_states(states)
        if params:
            self._set_params(params, n)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*already returned terminated.*")
            obs, *_ = vec.step(self._map_actions(actions, n))
        if self._obs_keys is not None:
            obs = np.stack([self._flat({k: obs[k][i] for k in self._obs_keys})
                            for i in range(n)])
        return self._remember(self._read_states(obs), obs)

    def _step_physics(self, states: np.ndarray, actions, params: Params | None) -> np.ndarray:
        env = self._ensure_solo()
        u = env.unwrapped
        phys = _physics(u)
        n = states.shape[0]
        attrs = self._attr_values(params, n)
        mapped = self._map_actions(actions, n)
        nq, at = self._nq, self._obs_at
        out = np.empty_like(states)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*already returned terminated.*")
            for i in range(n):
                for attr, arr in attrs.items():
                    _set(u, attr, float(arr[i]))
                phys.set_state(states[i, :nq], states[i, nq:at])
                phys.data.qacc_warmstart[:] = 0.0
                if self._profile is not None:
                    self._profile.write_extra(u, states[i, at:])
                obs, *_ = env.step(mapped[i])
                out[i] = self._physics_state(phys, self._flat(obs))
        return out

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray:
        s = np.asarray(states, dtype=np.float64)
        if self._physics:
            return s[..., self._obs_at:]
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
        if self._profile is not None:
            out["position"] = self._profile.position(out["obs"])
        return out

    def close(self) -> None:
        if self._vec is not None:
            self._vec.close()
            self._vec = None
        if self._solo is not None:
            self._solo.close()
            self._solo = None
