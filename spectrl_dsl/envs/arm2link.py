"""The paper's two-link planar arm (appendix "Tower-Destacking"), batched.

State: joint angles ``(t1, t2)`` in radians (not wrapped).  An action ``a`` in
[-1, 1]^2 moves each joint by ``max_step * a``.  The end effector is at

    x = l1 cos t1 + l2 cos(t1 + t2),    y = l1 sin t1 + l2 sin(t1 + t2)

(``position``); the observation is ``(x, y, t1, t2)``.

Initial distributions are written in end-effector coordinates ``(x, y)`` and
turned into joint angles by analytic inverse kinematics, always the solution
with ``t2`` in [0, pi] (the elbow bent counter-clockwise); a point outside
the reachable annulus ``|l1 - l2| <= r <= l1 + l2`` is first moved radially
onto it.  Default initial state: joint angles (0, pi/2), i.e. the end
effector at (l1, l2).
"""

from __future__ import annotations

import numpy as np

from spectrl_dsl.envs.base import BuiltinEnv, Params, per_row

__all__ = ["Arm2Link", "forward_kinematics", "inverse_kinematics"]


def forward_kinematics(t1, t2, l1, l2):
    """End-effector ``(x, y)`` for joint angles (arrays broadcast)."""
    return (l1 * np.cos(t1) + l2 * np.cos(t1 + t2),
            l1 * np.sin(t1) + l2 * np.sin(t1 + t2))


def inverse_kinematics(x, y, l1, l2):
    """Joint angles ``(t1, t2)`` with ``t2`` in [0, pi] reaching ``(x, y)``.

    Points outside the reachable annulus are clipped radially onto it (the
    origin, reachable only when ``l1 == l2``, maps to direction 0).
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    r = np.hypot(x, y)
    r_in, r_out = np.abs(l1 - l2), l1 + l2
    rc = np.clip(r, r_in, r_out)
    phi = np.arctan2(y, x)
    cos_t2 = np.clip((rc * rc - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0)
    t2 = np.arccos(cos_t2)
    t1 = phi - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2))
    return t1, t2


class Arm2Link(BuiltinEnv):
    """Batched two-link arm; parameters ``l1``, ``l2``, ``max_step``."""

    name = "arm2link"
    #: What an action does to the position: joint-angle steps (the planner's Jacobian-transpose rule).
    action_semantics = "jacobian"
    state_dim = 2

    def _default_init(self, n, rng):
        x, y = forward_kinematics(0.0, np.pi / 2, self.params["l1"], self.params["l2"])
        return np.tile([x, y], (n, 1))

    def _from_init(self, samples, p):
        if samples.shape[1] != 2:
            return super()._from_init(samples, p)
        t1, t2 = inverse_kinematics(samples[:, 0], samples[:, 1], p["l1"], p["l2"])
        return np.stack([t1, t2], axis=1)

    def step(self, states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None, params: Params | None = None) -> np.ndarray:
        """Each joint moves by ``max_step * a`` (``a`` clipped to [-1, 1])."""
        n = states.shape[0]
        p = self.resolve(params, n)
        a = self._actions(actions, n, 2)
        step = p["max_step"]
        return states + (step[:, None] if np.ndim(step) else step) * a

    def _observation(self, states, params) -> np.ndarray:
        """``(x, y, t1, t2)`` per state: :func:`forward_kinematics` written into one array
        (the same operations in the same order, ``t1 + t2`` once, no stacking copies)."""
        s = np.asarray(states, dtype=np.float64)
        p = self.resolve(params, s.shape[0])
        l1, l2 = per_row(p["l1"], s), per_row(p["l2"], s)
        t1, t2 = s[..., 0], s[..., 1]
        t12 = t1 + t2
        out = np.empty(s.shape[:-1] + (4,))
        x, y = out[..., 0], out[..., 1]
        np.multiply(l1, np.cos(t1), out=x)
        x += l2 * np.cos(t12)
        np.multiply(l1, np.sin(t1), out=y)
        y += l2 * np.sin(t12)
        out[..., 2:] = s
        return out

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray:
        return self._observation(states, params)

    def quantities(self, states: np.ndarray, params: Params | None = None) -> dict[str, np.ndarray]:
        return self.quantities_from_obs(states, self._observation(states, params), params)

    def quantities_from_obs(self, states: np.ndarray, obs: np.ndarray,
                            params: Params | None = None) -> dict[str, np.ndarray]:
        """:meth:`quantities` of ``states`` whose observations ``obs`` (:meth:`observe`) are
        already known (a rollout observed every state): the position is the first two."""
        return {"position": obs[..., :2], "obs": obs}
