"""Instance ``i``'s whole path policy as a controller that steps one observation at a time.

    gen = load_generator("build/choice.genrl")
    ctrl = gen.controller(7)                 # path v0 -> v2 -> v3, chosen by the guards
    env = gen.make_env(7)                    # a gymnasium.Env of instance 7
    obs, info = env.reset(seed=1)
    ctrl.reset(obs)
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))
        if terminated or truncated:
            break

A :class:`PathController` switches edges exactly as the evaluation's path
rollouts do (``learn/rollout.py:rollout_path``, judged by
``envs/monitor.py:monitor_path``): edge 0's policy acts until the first state
(``s_0`` included) where its target region holds, then edge 1's from the next
state on, and so on; after the last edge its policy keeps acting. At most one
switch happens per state. Its :meth:`~PathController.predict` has the
stable-baselines3 signature, with the index of the acting edge as the
"recurrent" state.

Switching reads the simulator *state* (predicates are written over it), while a
gymnasium env hands out *observations*; :func:`state_from_observation`
recovers the one from the other for every built-in environment and the
classic-control gymnasium ones (``envs/gym_adapter.py``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["PathController", "state_from_observation", "ControllerError"]


class ControllerError(ValueError):
    """A controller that cannot run as asked (e.g. an observation of the wrong size)."""


def _angles(obs: np.ndarray, pairs: int) -> list[np.ndarray]:
    return [np.arctan2(obs[..., 2 * k + 1], obs[..., 2 * k]) for k in range(pairs)]


def _pendulum(obs):
    return np.stack([*_angles(obs, 1), obs[..., 2]], axis=-1)


def _acrobot(obs):
    return np.stack([*_angles(obs, 2), obs[..., 4], obs[..., 5]], axis=-1)


def _identity(obs):
    return obs


#: observation -> state, per built-in environment name (``catalog.ENVIRONMENTS``).
_BUILTIN_STATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "car2d": _identity,
    "inertia_car": _identity,                # obs = state = (x, y, vx, vy)
    "cartpole": _identity,
    "arm2link": lambda obs: obs[..., 2:4],   # obs = (x, y, t1, t2)
    "pendulum": _pendulum,                   # obs = (cos t, sin t, t')
    "acrobot": _acrobot,                     # obs = (cos t1, sin t1, cos t2, sin t2, t1', t2')
}

#: observation -> state, per unwrapped gymnasium class (``envs/gym_adapter.py``).
_GYM_STATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "CartPoleEnv": _identity,
    "MountainCarEnv": _identity,
    "Continuous_MountainCarEnv": _identity,
    "PendulumEnv": _pendulum,
    "AcrobotEnv": _acrobot,
}


def _base_env(env):
    while hasattr(env, "__dict__") and "env" in env.__dict__:   # InputEnv wrappers
        env = env.__dict__["env"]
    return env


def state_from_observation(env) -> Callable[[np.ndarray], np.ndarray]:
    """The function from ``env``'s observations ``(..., obs_dim)`` to its states
    ``(..., state_dim)``; ``ControllerError`` for an environment whose state is not
    recoverable from what it observes.

    Angles come back in ``(-pi, pi]``: the predicates and the dynamics read them
    through ``cos``/``sin`` or wrapped differences, so the wrap changes nothing.
    """
    base = _base_env(env)
    name = getattr(base, "name", "")
    if name in _BUILTIN_STATES:
        return _BUILTIN_STATES[name]
    cls = getattr(base, "_cls", None)
    if cls in _GYM_STATES:
        return _GYM_STATES[cls]
    if getattr(base, "_has_state", True) is False:   # a gymnasium env whose states are its obs
        return _identity
    raise ControllerError(f"environment {name or base!r}: its state cannot be recovered from "
                          f"its observations, so a controller cannot track its path")


class PathController:
    """Instance ``index``'s path policy, one observation at a time (see the module doc).

    ``reset(obs)`` starts an episode on edge 0; ``act(obs)`` returns the action
    for the current observation, switching edges first where the path does. The
    observation is the environment's own (what ``generator.make_env(index)``
    returns), a vector ``(obs_dim,)``; a batch ``(B, obs_dim)`` works too, each
    row tracking its own edge (``reset`` with a batch starts all of them).

    Attributes: ``index``, ``path`` (vertex ids), ``edges`` (``(source, dest)``
    keys in path order) and ``edge`` (the current edge's position in ``edges``,
    per row for a batch, ``len(edges)`` once the last target was reached).
    """

    def __init__(self, generator, index: int):
        from spectrl_dsl.learn.rollout import StackedPred

        self.generator = generator
        self.policy = generator.policy(index)           # the path's edge policies
        self.index = self.policy.index
        self.path = self.policy.path
        self.edges = self.policy.edges
        inst = self.policy.instance
        self._params = generator.policy_params(self.index)     # what the predicates read with
        self._targets = [StackedPred([inst.edge(*k).target]) for k in self.edges]
        self._to_state = state_from_observation(generator.env)
        self._obs_dim = int(_base_env(generator.env).obs_dim)
        self._current: np.ndarray | None = None
        self._batched = False

    def __repr__(self) -> str:
        where = "not started" if self._current is None else (
            f"edge {self._edge_text()}")
        return (f"PathController(instance={self.index}, path={'->'.join(self.path)}, "
                f"{where})")

    def _edge_text(self) -> str:
        current = self._current
        if current is None:
            return "-"
        if self._batched:
            return str(current.tolist())
        z = int(current[0])
        return "done (last edge acting)" if z >= len(self.edges) else \
            f"{z} ({self.edges[z][0]}->{self.edges[z][1]})"

    @property
    def edge(self):
        """The current edge's position in ``edges`` (an array for a batch); None before reset."""
        if self._current is None:
            return None
        return self._current.copy() if self._batched else int(self._current[0])

    def _rows(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim not in (1, 2) or x.shape[-1] != self._obs_dim:
            raise ControllerError(f"instance {self.index}: an observation is a vector of "
                                  f"{self._obs_dim} numbers (or a batch of them), got shape "
                                  f"{x.shape}")
        return np.atleast_2d(x)

    def reset(self, obs=None) -> None:
        """Start an episode: edge 0 acts next. ``obs`` (optional): the first observation,
        or a batch of them, which sets how many rows the controller tracks."""
        rows = 1
        self._batched = False
        if obs is not None:
            x = np.asarray(obs, dtype=np.float64)
            self._rows(x)
            self._batched = x.ndim == 2
            rows = x.shape[0] if self._batched else 1
        self._current = np.zeros(rows, dtype=np.int64)

    def _switch(self, states: np.ndarray) -> None:
        """One step of ``rollout_path``'s switching: the current edge is done where its
        target holds in this state."""
        q = self.generator.policy_env().quantities(states[:, None, :], self._params)
        rows = np.zeros(states.shape[0], dtype=np.int64)
        hit = np.zeros(states.shape[0], dtype=bool)
        for z, target in enumerate(self._targets):
            mask = self._current == z
            if mask.any():
                hit |= mask & (target.robustness(q, rows)[:, 0] > 0)
        self._current = self._current + hit

    def act(self, obs) -> np.ndarray:
        """The action (in ``[-1, 1]^action_dim``) for observation ``obs``; ``(B, action_dim)``
        for a batch. Calls :meth:`reset` first if no episode was started."""
        x = self._rows(obs)
        if self._current is None or len(self._current) != x.shape[0]:
            if self._current is not None and self._batched:
                raise ControllerError(f"reset with {len(self._current)} rows, got "
                                      f"{x.shape[0]} observations")
            self.reset(obs)
        states = np.asarray(self._to_state(x), dtype=np.float64)
        self._switch(states)
        acting = np.minimum(self._current, len(self.edges) - 1)
        actions = np.empty((x.shape[0], self.generator.env.action_dim), dtype=np.float64)
        for z in np.unique(acting):
            rows = acting == z
            actions[rows] = self.policy.act(states[rows], edge=int(z))
        return actions if np.asarray(obs).ndim == 2 else actions[0]

    __call__ = act

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """stable-baselines3's ``predict``: ``(action, state)``.

        ``state``: the current edge position(s) this method returned last (None:
        start on edge 0); ``episode_start`` (bools, one per row): rows whose episode
        starts with this observation go back to edge 0. The policy is deterministic
        (``deterministic`` is accepted and ignored). The returned state is the edge
        position(s) after this step's switch, to pass to the next call.
        """
        x = np.asarray(observation, dtype=np.float64)
        rows = self._rows(x)
        n = rows.shape[0]
        if state is None:
            current = np.zeros(n, dtype=np.int64)
        else:
            current = np.array(state, dtype=np.int64).reshape(-1)
            if current.shape[0] != n:
                raise ControllerError(f"state holds {current.shape[0]} edge positions for "
                                      f"{n} observations")
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            current = np.where(np.broadcast_to(starts, current.shape), 0, current)
        self._batched = x.ndim == 2
        self._current = current
        action = self.act(x)
        return action, self._current.copy()
