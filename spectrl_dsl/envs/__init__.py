"""Batched environments, predicates and trajectory monitors (the backend's world).

    make_env(name, params, gym_id=None) -> BatchedEnv

``name`` is a key of ``catalog.ENVIRONMENTS`` (car2d, inertia_car, arm2link,
cartpole, pendulum, acrobot) or ``catalog.GYM_ENV`` (``"gym"``) with a gymnasium id.
Submodules: ``base`` (protocol, errors), ``distributions`` (seeded samplers),
``predicates`` (robustness of ``values.Pred``), ``monitor`` (SPECTRL and
abstract-graph path monitors), ``gym_adapter``, ``gym_envs`` (gymnasium
registration).  Importing this package imports numpy and gymnasium, never
torch; it registers the built-ins in gymnasium's registry.
"""

from __future__ import annotations

from collections.abc import Mapping

from spectrl_dsl import catalog
from spectrl_dsl.envs.arm2link import Arm2Link
from spectrl_dsl.envs.base import BatchedEnv, EnvError, EnvParameterError, suggest
from spectrl_dsl.envs.car2d import Car2D
from spectrl_dsl.envs.classic import Acrobot, CartPole, Pendulum
from spectrl_dsl.envs.gym_adapter import GymAdapter
from spectrl_dsl.envs.gym_envs import GYM_IDS, register_envs
from spectrl_dsl.envs.inertia_car import InertiaCar

__all__ = [
    "BUILTINS",
    "BatchedEnv",
    "EnvError",
    "EnvParameterError",
    "GYM_IDS",
    "make_env",
    "register_envs",
]

#: catalog name -> batched implementation
BUILTINS: dict[str, type] = {
    "car2d": Car2D,
    "inertia_car": InertiaCar,
    "arm2link": Arm2Link,
    "cartpole": CartPole,
    "pendulum": Pendulum,
    "acrobot": Acrobot,
}


def make_env(name: str, params: Mapping[str, float] | None = None,
             gym_id: str | None = None) -> BatchedEnv:
    """The batched environment ``name`` with default parameters ``params``.

    ``name == "gym"`` wraps the gymnasium environment ``gym_id`` (slow path).
    Unknown parameters raise :class:`EnvParameterError`.
    """
    if name == catalog.GYM_ENV:
        if not gym_id:
            raise EnvError("env gym(...) needs a gymnasium id")
        return GymAdapter(gym_id, params)
    try:
        cls = BUILTINS[name]
    except KeyError:
        close = suggest(name, tuple(BUILTINS) + (catalog.GYM_ENV,))
        hint = f"; did you mean {close!r}?" if close else ""
        raise EnvError(f"unknown environment {name!r}{hint} "
                       f"(known: {', '.join(BUILTINS)}, gym)") from None
    return cls(params)


register_envs()
