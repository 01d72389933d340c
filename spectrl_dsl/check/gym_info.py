"""What the checker needs to know about a ``gym("Id")`` environment: its spaces and parameters.

``gym_info(gym_id)`` makes the environment once (cached) and reads its observation
and action spaces and the names and values of its numeric attributes (the
parameters ``env gym("Id", name = value)`` and ``update_env name ...`` may set;
``catalog.numeric_attributes``, the rule ``envs.gym_adapter`` follows too: public
attributes of ``env.unwrapped`` that are real numbers, an upper-case attribute also by
its lower-case name), plus the reset parameters and the ``position`` quantity of
``catalog.GYM_EXTRAS`` (PointMaze's goal cell, Reacher's target).  A ``Dict`` observation
of ``Box`` parts counts as their concatenation (the adapter flattens it).

Only an id already in gymnasium's registry is made, and never one with a
``module:`` part: checking a spec imports no module the spec names.  Anything
else gives ``None`` (the id is then checked when training makes it).  This is
the checker's only contact with gymnasium, imported lazily (the one module of
``check`` that imports inside functions): a spec without ``gym(...)`` never imports it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from ..catalog import GYM_EXTRAS, numeric_attributes, register_gym_plugins

__all__ = ["GymInfo", "gym_info", "gym_id_known", "registered_ids"]


@dataclass(frozen=True)
class GymInfo:
    """The spaces and parameters of one gymnasium environment."""

    gym_id: str
    obs_dim: int | None              # None: the observation space is not a Box
    obs_space: str
    action_dim: int | None           # None: neither Box nor Discrete
    action_space: str
    params: tuple[tuple[str, float], ...]  # (attribute name, value), sorted by name
    reset_params: tuple[str, ...] = ()     # set at reset (catalog.GYM_EXTRAS); no default
    position_dim: int | None = None        # a ``position`` quantity of this dimension

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.params) + self.reset_params

    def resolve(self, name: str) -> str | None:
        """The attribute a parameter name sets (``m`` or ``LINK_MASS_1``), None when none."""
        names = self.param_names
        if name in names:
            return name
        if name.upper() in names:
            return name.upper()
        return None

    def value(self, name: str) -> float | None:
        attr = self.resolve(name)
        return dict(self.params).get(attr) if attr is not None else None


def gym_id_known(gym_id: str) -> bool | None:
    """True when the id is in gymnasium's registry, False when not, None when it cannot be
    told without importing a module (an id ``module:Name-v0``) or gymnasium is missing."""
    if ":" in gym_id or gym_id.startswith("spectrl/"):  # spectrl/...: registered at training
        return None
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return None
    if gym_id not in gymnasium.registry:
        register_gym_plugins()
    return gym_id in gymnasium.registry


def registered_ids() -> list[str]:
    """Every id in gymnasium's registry (the candidates of E511's "did you mean")."""
    import gymnasium

    return list(gymnasium.registry)


@functools.lru_cache(maxsize=32)
def gym_info(gym_id: str) -> GymInfo | None:
    """The spaces and parameters of a registered gymnasium id, or None (see the module doc)."""
    if not gym_id_known(gym_id):
        return None
    import gymnasium

    try:
        env = gymnasium.make(gym_id)
    except Exception:  # noqa: BLE001 - any failure: leave the id to training's E511
        return None
    try:
        obs, act = env.observation_space, env.action_space
        obs_dim = (int(_prod(obs.shape)) if isinstance(obs, gymnasium.spaces.Box) else None)
        if isinstance(obs, gymnasium.spaces.Dict) and obs.spaces and all(
                isinstance(part, gymnasium.spaces.Box) for part in obs.spaces.values()):
            obs_dim = sum(int(_prod(part.shape)) for part in obs.spaces.values())
        if isinstance(act, gymnasium.spaces.Box):
            action_dim: int | None = int(_prod(act.shape))
        elif isinstance(act, gymnasium.spaces.Discrete):
            action_dim = 1
        else:
            action_dim = None
        extras = GYM_EXTRAS.get(type(env.unwrapped).__name__)
        return GymInfo(gym_id, obs_dim, str(obs), action_dim, str(act),
                       numeric_attributes(env.unwrapped),
                       extras.reset_params if extras else (),
                       extras.position_dim if extras else None)
    finally:
        env.close()


def _prod(shape) -> int:
    out = 1
    for n in shape:
        out *= int(n)
    return out
