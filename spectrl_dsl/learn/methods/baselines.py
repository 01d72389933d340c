"""``base1``, ``base2``, ``base3``: the paper's baselines (section 6), one policy per edge.

The baselines are ablations of GenRL: they keep everything GenRL does around
an edge (Algorithm 1's loop: the abstract graph of the spec, the canonical
vertex order, the start-state pools induced by the best in-edge, the edge
reward and success measurement, ``P(u, i)`` / best paths, and Algorithm 2's
guards) but learn **one parameter vector per edge for all training instances**
instead of a base policy and kappa coefficients:

* ``base1``: each ARS iteration sweeps over the reachable training instances in
  increasing index and makes one ARS update per instance, on that instance's
  reward alone (the policy is "updated sequentially for every training
  instance"). Each update has its own directions; the learning rate of
  iteration ``t`` is the fixed-fraction schedule's (``StepDecay.scheduled``);
  the policy kept is the one after the last sweep (there is no single reward
  to pick a "best" sweep by).
* ``base2``: ARS on the softmin (``temperature``) over the reachable training
  instances of the per-instance mean reward, exactly the aggregate GenRL uses
  for kappa, but over the policy parameters themselves (``learn.edges.train_aggregate``);
  ARS keeps the best parameters by that aggregate.
* ``base3``: ``base2`` whose policy also reads the instance index: the
  observation is extended by ``i / scale`` (``scale = max(1, largest training
  index)``), through ``learn.observation.IndexedEnv``, so the MLP has ``obs_dim + 1``
  inputs. The extra column is normalised by the observation normaliser like
  every other one.

No feasibility drop (GenRL's pre-processing of kappa's instances) is made:
every reachable training instance takes part in every edge's update.

The training's edges have kappa degree 0 with ``kappa = 0`` (``[pi_i] = [pi_0]`` for
every ``i``; the registry fixes ``degree = 0``), so the ordinary artifact and
``generator.PolicyGenerator`` serve it unchanged; the manifest adds ``method`` and, for
``base3``, ``policy_input`` (``{"instance_index": {"scale": s}}``), which the generator
reads to append the index column when it runs the policy. ``learn/baselines.py``
(``train_baseline``) trains one and keeps what the learner recorded per edge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch

from spectrl_dsl.learn.ars import ARSConfig, IterationRecord, ars_step
from spectrl_dsl.learn.edges import EdgeProblem, train_aggregate
from spectrl_dsl.learn.methods import REGISTRY
from spectrl_dsl.learn.methods.protocol import EdgeMethod, ars_config
from spectrl_dsl.learn.observation import INDEX_PARAM, IndexedEnv
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape
from spectrl_dsl.learn.rollout import RowParams
from spectrl_dsl.learn.training import EdgeResult, Key, ProgressEvent, derive_seed, edge_id

__all__ = ["BASELINES", "BaselineMethod", "index_scale", "create"]

#: The baselines of the paper's section 6.
BASELINES = ("base1", "base2", "base3")


def index_scale(train_ids: Sequence[int]) -> float:
    """The divisor of Base3's index input: the largest training index (at least 1)."""
    return float(max(1, max(train_ids)))


def _mean_over(values: np.ndarray, groups: int, rollouts: int) -> np.ndarray:
    return values.reshape(groups, rollouts).mean(axis=1)


def _train_sequential(problem: EdgeProblem, config: ARSConfig, theta0: torch.Tensor, rollouts: int,
                      rng: np.random.Generator, gen: torch.Generator, callback=None):
    """Base1: per iteration, one ARS update on every instance position in turn."""
    norm = ObsNormalizer(problem.shape.obs_dim, centered=problem.shape.centered_inputs)
    used = norm.copy()
    theta = theta0.detach().clone()
    n, b, nu = config.directions, config.top_directions, config.exploration_noise
    C = 2 * n + 1
    visits: list[tuple[int, int]] = []
    curve: list[float] = []
    for iteration in range(config.iterations):
        lr = config.schedule.scheduled(iteration, config.iterations)
        centres = []
        for k, i in enumerate(problem.instances):
            deltas = torch.randn(n, theta.shape[0], generator=gen, dtype=theta.dtype)
            candidates = torch.cat([theta + nu * deltas, theta - nu * deltas, theta.unsqueeze(0)])
            used = norm.copy()
            mean, std = (t.numpy() for t in used.frozen())
            out = problem.run(candidates, np.full(C, k, dtype=np.int64), rollouts, rng, mean, std,
                              share_starts=C)
            norm.update(torch.from_numpy(out.observations))
            rewards = torch.from_numpy(_mean_over(out.reward, C, rollouts))
            theta, _ = ars_step(theta, deltas, rewards[:n], rewards[n:2 * n], b, lr)
            visits.append((iteration, i))
            centres.append(float(rewards[-1]))
        reward = float(np.mean(centres))
        curve.append(reward)
        if callback is not None:
            callback(IterationRecord(iteration=iteration, reward=reward, best_reward=max(curve),
                                     lr=lr, max_candidate=reward, sigma_r=0.0, nonfinite=0,
                                     instance_rewards=tuple(centres)))
    # theta was last updated from rollouts normalised by `used`: keep the pair consistent.
    return theta, used, tuple(curve), tuple(visits)


class BaselineMethod(EdgeMethod):
    """The baselines' edge learner: one parameter vector per edge for every instance."""

    parallel = False   # it keeps each edge's visits and curve on the learner

    def __init__(self, method: str):
        if method not in BASELINES:
            raise ValueError(f"unknown baseline {method!r}; expected one of {', '.join(BASELINES)}")
        self.name = method
        self.visits: dict[Key, tuple[tuple[int, int], ...]] = {}
        self.curves: dict[Key, tuple[float, ...]] = {}
        self.scale: float | None = None

    def setup(self, ir, settings, instances, env) -> None:
        # the artifact's template: [pi_i] = [pi_0] + i * 0 (degree 0, the registry's)
        settings.update(REGISTRY[self.name].fixed_settings)
        self.settings = settings
        train_ids = tuple(sorted(instances))
        self.scale = index_scale(train_ids) if self.name == "base3" else None
        self.env = IndexedEnv(env) if self.scale is not None else env
        self.shape = PolicyShape(self.env.obs_dim, self.env.action_dim, tuple(settings["hidden"]))
        self.degree = 0
        self.layout = None

    @property
    def policy_input(self):
        if self.scale is None:
            return None
        return {"instance_index": {"scale": self.scale}}

    def problem(self, ir, instances, reachable, key, pool, horizon) -> EdgeProblem:
        problem = super().problem(ir, instances, reachable, key, pool, horizon)
        if self.scale is None:
            return problem
        # base3: the index always travels, even for one instance
        order, rows = problem.instances, problem.row_params
        values = np.concatenate([rows.values.reshape(len(order), -1),
                                 np.array([[i / self.scale] for i in order], dtype=np.float64)],
                                axis=1)
        return replace(problem, row_params=RowParams(rows.names + (INDEX_PARAM,), values))

    def train_edge(self, problem: EdgeProblem, key, seed: int, report):
        label = edge_id(key)
        settings = self.settings
        config = ars_config(settings, "iterations")
        rollouts = int(settings["train_rollouts"])
        rng = np.random.default_rng(derive_seed(seed, f"{self.name}:{label}"))
        gen = torch.Generator().manual_seed(derive_seed(seed, f"{self.name}:{label}"))
        theta0 = self.shape.init_params(gen)
        report(ProgressEvent("start", "base", label, total=config.iterations))

        def callback(record):
            report(ProgressEvent("advance", "base", label, total=config.iterations,
                                 info={"reward": record.reward, "best": record.best_reward,
                                       "lr": record.lr}))

        if self.name == "base1":
            theta, norm, curve, order = _train_sequential(problem, config, theta0, rollouts,
                                                          rng, gen, callback)
            self.visits[key] = order
            best_reward = curve[-1] if curve else float("-inf")
        else:
            theta, norm, curve, res = train_aggregate(problem, config, theta0, rollouts,
                                                      float(settings["temperature"]), rng, gen,
                                                      callback)
            best_reward = res.best_reward
        report(ProgressEvent("end", "base", label, info={"best": best_reward}))
        self.curves[key] = curve
        return EdgeResult(
            key=key, base=theta.to(torch.float32), kappa=self.template.identity(), norm=norm,
            kappa_instances=tuple(problem.instances), dropped=(), base_curve=curve, kappa_curve=(),
            base_best=best_reward, kappa_best=None, template="off")

    def instance_params(self, result, instances):
        return {i: result.base for i in instances}


def create(name: str) -> BaselineMethod:
    return BaselineMethod(name)
