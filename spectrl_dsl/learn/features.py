"""Guard features of an instance: its index, or its environment inputs.

``learn { guard_features = index }`` (default): the feature vector of instance
``i`` is ``(i,)``, named ``i``. ``guard_features = inputs``: the parameters of
the instance's initial distribution (the mean of a normal, the centre of a
uniform box; named ``init[0]``, ``init[1]``, ...) followed by the environment
parameters that vary across instances (named after the parameter). The paper
uses "Cartesian coordinates of the task's initial distribution points". Both
training and the policy generator compute features with this one function.
"""

from __future__ import annotations

from collections.abc import Sequence

from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.values import Dist, EnvDefault, Normal, Uniform

__all__ = ["FEATURE_MODES", "feature_names", "instance_features", "varying_env_params"]

FEATURE_MODES = ("index", "inputs")


def _init_point(init: Dist) -> tuple[float, ...]:
    if isinstance(init, Normal):
        return tuple(float(x) for x in init.mean)
    if isinstance(init, Uniform):
        return tuple(float(x) for x in init.box.center)
    if isinstance(init, EnvDefault):
        return ()
    raise ValueError(f"no guard features for the initial distribution {init!r}")


def varying_env_params(ir) -> tuple[str, ...]:
    """Names of the environment parameters that change with the instance index."""
    return tuple(sorted(p.name for p in ir.env.params if p.varies))


def feature_names(ir, mode: str) -> tuple[str, ...]:
    if mode == "index":
        return ("i",)
    if mode != "inputs":
        raise ValueError(f"guard_features must be one of {FEATURE_MODES}, got {mode!r}")
    dim = len(_init_point(instantiate(ir, 0).init))
    return tuple(f"init[{k}]" for k in range(dim)) + varying_env_params(ir)


def instance_features(ir, instance, mode: str, names: Sequence[str] | None = None) -> tuple[float, ...]:
    """The feature vector of ``instance`` (an ``ir.instantiate.Instance``)."""
    if mode == "index":
        return (float(instance.index),)
    if mode != "inputs":
        raise ValueError(f"guard_features must be one of {FEATURE_MODES}, got {mode!r}")
    params = instance.params
    return _init_point(instance.init) + tuple(float(params[n]) for n in varying_env_params(ir))
