"""DiRL's 2-D car (REFERENCE section 5), batched.

State ``(x, y)``; action ``a`` in [-1, 1]^2; per step

    speed   = max_speed * (0.5 * a0 + 0.5)
    heading = pi * a1
    s'      = s + speed * (cos heading, sin heading) + noise * z,

with ``z`` two independent standard normals truncated at +-1 (DiRL's
``truncnorm.rvs(-1, 1, 0, std)``), drawn for the whole batch at once.
Observation = position = the state.  Default initial distribution: a normal
of std 0.3 around the origin truncated at +-1 std (DiRL's start noise).
"""

from __future__ import annotations

import numpy as np

from spectrl_dsl.envs.base import BuiltinEnv, Params, PlanarNoise, frame_displacement
from spectrl_dsl.envs.distributions import truncated_standard_normal

__all__ = ["Car2D"]

_START_STD = 0.3


class Car2D(PlanarNoise, BuiltinEnv):
    """Batched Car2D; parameters ``noise`` and ``max_speed`` (per row or scalar)."""

    name = "car2d"
    #: What an action does to the position: a displacement of the position (the planner drives at the waypoint).
    action_semantics = "displacement"
    state_dim = 2

    def _default_init(self, n, rng):
        return _START_STD * truncated_standard_normal((n, 2), 1.0, rng)

    def step(self, states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None, params: Params | None = None) -> np.ndarray:
        """One step of the module's formulas for a batch ``(B, 2)``."""
        n = states.shape[0]
        p = self.resolve(params, n)
        a = self._actions(actions, n, 2)
        speed = p["max_speed"] * (0.5 * a[:, 0] + 0.5)
        heading = np.pi * a[:, 1]
        out = np.empty_like(states, dtype=np.float64)
        out[:, 0] = states[:, 0] + speed * np.cos(heading)
        out[:, 1] = states[:, 1] + speed * np.sin(heading)
        noise = p["noise"]
        if (noise != 0) if np.ndim(noise) == 0 else np.any(noise != 0):
            out += (noise[:, None] if np.ndim(noise) else noise) * self._noise(rng, n)
        return out

    def position_step_bound(self, params: Params | None = None) -> np.ndarray:
        """How far the position can move in one step, per axis, for any action and noise:
        ``|max_speed| + |noise|`` (the noise is truncated at one std); ``envs/reach.py``."""
        p = self.resolve(params, 1)
        b = np.max(np.abs(p["max_speed"])) + np.max(np.abs(p["noise"]))
        return np.full(2, float(b))

    @staticmethod
    def position_action(displacement: np.ndarray) -> np.ndarray:
        """The action that moves by ``displacement`` (in units of ``max_speed``; longer
        than 1 moves at full speed): speed ``|d|``, heading ``atan2(d_y, d_x)``."""
        d = np.asarray(displacement, dtype=np.float64)
        dx, dy = d[..., 0], d[..., 1]
        out = np.empty(d.shape[:-1] + (2,), dtype=np.float64)
        speed = np.minimum(np.sqrt(dx * dx + dy * dy), 1.0)   # = the norm, bit for bit
        np.subtract(2.0 * speed, 1.0, out=out[..., 0])
        np.divide(np.arctan2(dy, dx), np.pi, out=out[..., 1])
        return out

    def frame_action(self, actions: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.position_action(frame_displacement(actions, u, v))

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray:
        return np.asarray(states, dtype=np.float64)

    def quantities(self, states: np.ndarray, params: Params | None = None) -> dict[str, np.ndarray]:
        s = np.asarray(states, dtype=np.float64)
        return {"position": s, "obs": s}
