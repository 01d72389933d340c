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
from spectrl_dsl.values import AndP, Atom, TrueP

__all__ = ["EdgeMethod", "edge_problem", "generators", "ars_config"]


def generators(seed: int, name: str) -> tuple[np.random.Generator, torch.Generator]:
    """The numpy and torch generators of the random choices named ``name``."""
    s = derive_seed(seed, name)
    return np.random.default_rng(s), torch.Generator().manual_seed(s)


def ars_config(settings: Mapping[str, object], iterations_key: str) -> ARSConfig:
    return ARSConfig.from_settings(settings, iterations_key=iterations_key)


def edge_problem(ir, env, shape, instances: Mapping[int, Instance], reachable, key: Key,
                 pool, horizon: int, safety_penalty: float,
                 hold_horizon: int | None = None) -> EdgeProblem:
    """Edge ``key`` for the training instances in ``reachable`` (sorted, instance 0 first):
    their targets and safety constraints stacked, their parameters, their start pools. An
    edge whose target asks nothing beyond its final vertex's safety (``always b``) keeps that
    safety (``hold``) and trains on episodes of ``hold_horizon`` steps (the test horizon),
    the whole trace it must keep it on."""
    order = tuple(reachable)
    edges = [instances[i].edge(*key) for i in order]
    kept = [instances[i].vertex(key[1]).final_safety for i in order]
    hold = (StackedPred(kept) if all(k is not None and _only_keeps(e.target, k)
                                     for e, k in zip(edges, kept)) else None)
    return EdgeProblem(
        env=env, shape=shape, instances=order,
        target=StackedPred([e.target for e in edges]),
        safety=StackedPred([e.safety for e in edges]),
        row_params=RowParams.from_instances([instances[i].params for i in order]),
        pool=StartPool.from_list([pool[i] for i in order], env.state_dim),
        horizon=horizon if hold is None or hold_horizon is None else max(horizon, hold_horizon),
        allow_start=key[0] == ir.initial, safety_penalty=safety_penalty, hold=hold)


def _atoms(pred) -> set:
    """The atoms of a conjunction (``true`` dropped); None where ``pred`` has an ``or``."""
    if isinstance(pred, TrueP):
        return set()
    if isinstance(pred, Atom):
        return {pred}
    if isinstance(pred, AndP):
        left, right = _atoms(pred.left), _atoms(pred.right)
        return None if left is None or right is None else left | right
    return None


def _only_keeps(target, final_safety) -> bool:
    """Whether an edge's target asks nothing beyond its final vertex's safety (``always b``
    compiles to the target ``true and b`` into a final vertex that keeps ``b``): the edge's
    whole job is then to keep that safety to the horizon, which a target reached at the first
    state would not teach (the edge's ``hold``)."""
    wanted, kept = _atoms(target), _atoms(final_safety)
    return wanted is not None and bool(kept) and wanted <= kept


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
                            float(self.settings["safety_penalty"]),
                            hold_horizon=int(self.settings["test_horizon"]))

    def train_edge(self, problem: EdgeProblem, key: Key, seed: int,
                   report: Progress) -> EdgeResult:
        """Learn edge ``key``: its policies, deterministic in ``seed`` and the problem."""
        raise NotImplementedError

    def instance_params(self, result: EdgeResult,
                        instances: Sequence[int]) -> dict[int, torch.Tensor]:
        """Each instance's policy parameters on the edge (an instance whose generated
        policy does not exist, e.g. a diverging unroll, is left out)."""
        raise NotImplementedError
