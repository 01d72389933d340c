"""The protocol of a training method: what Algorithm 1's loop asks of it.

The loop (``learn/genrl.py:train``) calls, once, :meth:`EdgeMethod.setup` (after the
settings, the training instances and the environment are known), then per edge
:meth:`~EdgeMethod.problem`, :meth:`~EdgeMethod.train_edge` (skipped for an edge resumed
from a checkpoint) and :meth:`~EdgeMethod.instance_params` (the generated policy of each
instance, for the measurement); the :class:`~spectrl_dsl.learn.training.Training` it
returns records the method's :attr:`~EdgeMethod.shape`, :attr:`~EdgeMethod.template`,
:attr:`~EdgeMethod.layout` and :attr:`~EdgeMethod.policy_input` (what a generator needs to
rebuild every instance's policy from the artifact).

Also here, for every method: :func:`edge_problem` (an edge's :class:`EdgeProblem` over
the instances that reach its source), :func:`generators` (the seeded numpy and torch
generators of a named random choice) and :func:`ars_config`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from spectrl_dsl.ir.instantiate import Instance
from spectrl_dsl.learn.ars import ARSConfig
from spectrl_dsl.learn.edges import EdgeProblem
from spectrl_dsl.learn.kappa import KappaTemplate
from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool
from spectrl_dsl.learn.training import EdgeResult, Key, Progress, derive_seed

__all__ = ["EdgeMethod", "edge_problem", "generators", "ars_config"]


def generators(seed: int, name: str) -> tuple[np.random.Generator, torch.Generator]:
    """The numpy and torch generators of the random choices named ``name``."""
    s = derive_seed(seed, name)
    return np.random.default_rng(s), torch.Generator().manual_seed(s)


def ars_config(settings: Mapping[str, object], iterations_key: str) -> ARSConfig:
    return ARSConfig.from_settings(settings, iterations_key=iterations_key)


def edge_problem(ir, env, shape, instances: Mapping[int, Instance], reachable, key: Key,
                 pool, horizon: int, safety_penalty: float) -> EdgeProblem:
    """Edge ``key`` for the training instances in ``reachable`` (sorted, instance 0 first):
    their targets and safety constraints stacked, their parameters, their start pools."""
    order = tuple(reachable)
    edges = [instances[i].edge(*key) for i in order]
    return EdgeProblem(
        env=env, shape=shape, instances=order,
        target=StackedPred([e.target for e in edges]),
        safety=StackedPred([e.safety for e in edges]),
        row_params=RowParams.from_instances([instances[i].params for i in order]),
        pool=StartPool.from_list([pool[i] for i in order], env.state_dim),
        horizon=horizon, allow_start=key[0] == ir.initial, safety_penalty=safety_penalty)


class EdgeMethod:
    """The part of Algorithm 1 that differs between methods: how an edge's policies are
    learned and how each instance's policy is generated from what was learned (see the
    module docstring). A method is a subclass; ``learn/methods/genrl.py`` is the paper's.

    After :meth:`setup`: ``settings`` (the effective learn settings), ``env`` (what the
    edge policies observe), ``shape`` (their architecture) and ``degree`` (the kappa
    template's, 0 for one policy per edge).
    """

    #: the method's name (``learn.methods.REGISTRY``), recorded in the artifact
    name = "?"
    #: Whether :meth:`train_edge` returns all it learns in its result (it keeps nothing on
    #: the learner), so edges may be learned in worker processes (``learn/parallel.py``).
    parallel = True
    #: genrl-ir: the ``learn.observation.ObservationLayout`` the policies read
    layout = None

    def setup(self, ir, settings: dict[str, object], instances: Mapping[int, Instance],
              env) -> None:
        raise NotImplementedError

    @property
    def template(self) -> KappaTemplate:
        """The template a generator unrolls with (any full coefficient matrix unrolls)."""
        return KappaTemplate(self.degree, self.shape.num_params)

    @property
    def policy_input(self) -> Mapping[str, object] | None:
        """Inputs the policies read beyond the observation (the artifact's
        ``policy_input``; base3: the instance index)."""
        return None

    def problem(self, ir, instances, reachable, key: Key, pool, horizon: int) -> EdgeProblem:
        """Edge ``key`` for the training instances that reach its source (``reachable``)."""
        return edge_problem(ir, self.env, self.shape, instances, reachable, key, pool, horizon,
                            float(self.settings["safety_penalty"]))

    def train_edge(self, problem: EdgeProblem, key: Key, seed: int,
                   report: Progress) -> EdgeResult:
        """Learn edge ``key``: its policies, deterministic in ``seed`` and the problem."""
        raise NotImplementedError

    def instance_params(self, result: EdgeResult,
                        instances: Sequence[int]) -> dict[int, torch.Tensor]:
        """Each instance's policy parameters on the edge (an instance whose generated
        policy does not exist, e.g. a diverging unroll, is left out)."""
        raise NotImplementedError
