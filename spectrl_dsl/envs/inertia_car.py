"""A 2-D car with inertia: the action is an acceleration, not a displacement, batched.

State ``(x, y, vx, vy)``: the position ``p`` and the velocity ``v``; action ``a`` in
[-1, 1]^2 (clipped), the acceleration command.  Per step of length ``dt``

    v'  = (1 - drag * dt) * v + dt * (max_accel * a + noise * z)
    v'' = v' * min(1, max_speed / |v'|)          (the speed is clipped, the heading kept)
    p'  = p + dt * v''

with ``z`` two independent standard normals truncated at +-1 (car2d's noise, here on the
acceleration), drawn for the whole batch at once.  The car keeps moving when the action
is 0: reaching a goal and staying there takes braking, so a policy must read its velocity
(a controller that maps the vector to the goal straight to an action, as car2d's do,
overshoots and oscillates).

Observation = the state ``(x, y, vx, vy)``; ``position`` = ``(x, y)``.  Initial
distributions are written over the position; the velocity starts at 0.  Default initial
distribution: car2d's, a normal of std 0.3 around the origin truncated at +-1 std.
"""

from __future__ import annotations

import numpy as np

from spectrl_dsl.envs.base import BuiltinEnv, Params, PlanarNoise
from spectrl_dsl.envs.distributions import truncated_standard_normal

__all__ = ["InertiaCar"]

_START_STD = 0.3


def _col(value):
    """A parameter shaped to broadcast against ``(B, 2)`` (per-row ``(B,)`` gets an axis)."""
    return value[:, None] if np.ndim(value) else value


class InertiaCar(PlanarNoise, BuiltinEnv):
    """Batched car with inertia; parameters ``dt``, ``max_accel``, ``drag``, ``max_speed``
    and ``noise`` (per row or scalar)."""

    name = "inertia_car"
    #: What an action does to the position: an acceleration of the position (the planner accelerates at the waypoint).
    action_semantics = "acceleration"
    state_dim = 4
    #: The observation components a goal-relative policy reads besides the goal vector
    #: (genrl-ir's ``relative`` layout): the velocity, without which no policy can brake.
    observed_state = (2, 3)

    def _default_init(self, n, rng):
        return _START_STD * truncated_standard_normal((n, 2), 1.0, rng)

    def _from_init(self, samples, p):
        """Positions ``(n, 2)`` (the init space) to states at rest; a full state ``(n, 4)``
        is taken as it is."""
        if samples.shape[1] != 2:
            return super()._from_init(samples, p)
        out = np.zeros((samples.shape[0], 4))
        out[:, :2] = samples
        return out

    def step(self, states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None, params: Params | None = None) -> np.ndarray:
        """One step of the module's formulas for a batch ``(B, 4)``."""
        s = np.asarray(states, dtype=np.float64)
        n = s.shape[0]
        p = self.resolve(params, n)
        a = self._actions(actions, n, 2)
        dt = _col(p["dt"])
        accel = _col(p["max_accel"]) * a
        noise = p["noise"]
        if (noise != 0) if np.ndim(noise) == 0 else np.any(noise != 0):
            accel = accel + _col(noise) * self._noise(rng, n)
        v = (1.0 - _col(p["drag"]) * dt) * s[:, 2:] + dt * accel
        speed = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        limit = np.broadcast_to(p["max_speed"], speed.shape)
        fast = speed > limit
        if fast.any():
            v[fast] *= (limit[fast] / speed[fast])[:, None]
        out = np.empty((n, 4))
        out[:, :2] = s[:, :2] + dt * v
        out[:, 2:] = v
        return out

    def position_step_bound(self, params: Params | None = None) -> np.ndarray:
        """How far the position can move in one step, per axis, for any action and noise:
        ``|dt| * max_speed`` (the velocity a step moves by is clipped to ``max_speed``
        first, whatever the noise and the velocity before); ``envs/reach.py``."""
        sizes = {np.size(v) for v in (params or {}).values() if np.ndim(v)}
        p = self.resolve(params, sizes.pop() if len(sizes) == 1 else 1)
        b = np.max(np.abs(np.asarray(p["dt"], dtype=np.float64) * p["max_speed"]))
        return np.full(2, float(b))

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray:
        return np.asarray(states, dtype=np.float64)

    def quantities(self, states: np.ndarray, params: Params | None = None) -> dict[str, np.ndarray]:
        s = np.asarray(states, dtype=np.float64)
        return {"position": s[..., :2], "obs": s}

    def quantities_from_obs(self, states: np.ndarray, obs: np.ndarray,
                            params: Params | None = None) -> dict[str, np.ndarray]:
        """:meth:`quantities` of ``states`` whose observations ``obs`` are already known
        (the observation is the state)."""
        return {"position": obs[..., :2], "obs": obs}
