"""The paper's baselines (section 6), trained: one policy per edge shared by every instance.

    training = train_baseline(ir, "base2", overrides, seed)       # -> BaselineTraining
    generator.train_to_artifact(ir, "build/x.base3.genrl", method="base3")   # its artifact

The edge learner is ``learn/methods/baselines.py`` (what each baseline learns; this
module re-exports its names); :func:`train_baseline` runs Algorithm 1's one loop
(``learn/genrl.py:train``) with it and returns, besides the
:class:`~spectrl_dsl.learn.training.Training`, what the learner recorded per edge
(:class:`BaselineTraining`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from spectrl_dsl.learn import genrl
from spectrl_dsl.learn.edges import train_aggregate as _train_aggregate  # noqa: F401 - old name
from spectrl_dsl.learn.methods import REGISTRY
from spectrl_dsl.learn.methods.baselines import (BASELINES, BaselineMethod,  # noqa: F401
                                                 _train_sequential, index_scale)
from spectrl_dsl.learn.observation import INDEX_PARAM, IndexedEnv
from spectrl_dsl.learn.settings import effective_settings
from spectrl_dsl.learn.training import Key

__all__ = [
    "BASELINES",
    "INDEX_PARAM",
    "IndexedEnv",
    "BaselineMethod",
    "BaselineTraining",
    "train_baseline",
    "baseline_settings",
    "index_scale",
]

@dataclass
class BaselineTraining:
    """A baseline's :class:`Training` (kappa degree 0, zero coefficients) and what it adds."""

    method: str
    training: object                           # learn.training.Training
    index_scale: float | None = None            # base3 only
    #: base1: per edge, the (iteration, instance) of every update, in order.
    visits: dict[Key, tuple[tuple[int, int], ...]] = field(default_factory=dict)
    curves: dict[Key, tuple[float, ...]] = field(default_factory=dict)

    def __getattr__(self, name):  # guards, edges, train_instances, seconds, ...
        if name == "training":
            raise AttributeError(name)
        return getattr(self.training, name)


def train_baseline(ir, method: str, overrides: Mapping[str, object] | None = None,
                   seed: int | None = None, progress=None) -> BaselineTraining:
    """Train baseline ``method`` (``base1``, ``base2`` or ``base3``) on the spec's IR.

    Algorithm 1's one loop (``learn/genrl.py:train``) with
    :class:`~spectrl_dsl.learn.methods.baselines.BaselineMethod` as the edge learner.
    Raises ``ValueError`` for an unknown method,
    :class:`~spectrl_dsl.learn.training.TrainingError` when instance 0 cannot reach a
    vertex with out-edges (as GenRL does).
    """
    if method not in BASELINES:
        raise ValueError(f"unknown baseline {method!r}; expected one of {', '.join(BASELINES)}")
    learner = BaselineMethod(method)
    training = genrl.train(ir, overrides, seed, progress, method=learner)
    return BaselineTraining(method, training, learner.scale, learner.visits, learner.curves)


def baseline_settings(ir, overrides: Mapping[str, object] | None = None,
                      seed: int | None = None, method: str = "base1") -> dict[str, object]:
    """The settings a baseline's artifact records (GenRL's, with ``degree = 0``)."""
    settings = effective_settings(ir, overrides, seed)
    settings.update(REGISTRY[method].fixed_settings)
    return settings
