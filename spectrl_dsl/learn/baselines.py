"""The paper's baselines (section 6): one policy per edge shared by every instance.

    training = train_baseline(ir, "base2", overrides, seed)       # -> BaselineTraining
    generator.baselines.baseline_to_artifact(ir, "base3", "build/x.base3.genrl")  # its artifact

The baselines are ablations of GenRL: they keep everything GenRL does around
an edge (the abstract graph of the spec, the canonical vertex order, the
start-state pools induced by the best in-edge, the edge reward and success
measurement, ``P(u, i)`` / best paths, and Algorithm 2's guards) but learn
**one parameter vector per edge for all training instances** instead of a base
policy and kappa coefficients:

* ``base1``: each ARS iteration sweeps over the reachable training instances in
  increasing index and makes one ARS update per instance, on that instance's
  reward alone (the policy is "updated sequentially for every training
  instance"). Each update has its own directions; the learning rate of
  iteration ``t`` is the fixed-fraction schedule's (``StepDecay.scheduled``);
  the policy kept is the one after the last sweep (there is no single reward
  to pick a "best" sweep by).
* ``base2``: ARS on the softmin (``temperature``) over the reachable training
  instances of the per-instance mean reward, exactly the aggregate GenRL uses
  for kappa, but over the policy parameters themselves; ARS keeps the best
  parameters by that aggregate.
* ``base3``: ``base2`` whose policy also reads the instance index: the
  observation is extended by ``i / scale`` (``scale = max(1, largest training
  index)``), through :class:`IndexedEnv`, so the MLP has ``obs_dim + 1``
  inputs. The extra column is normalised by the observation normaliser like
  every other one.

No feasibility drop (GenRL's pre-processing of kappa's instances) is made:
every reachable training instance takes part in every edge's update.

The result is a :class:`~spectrl_dsl.learn.genrl.Training` whose edges have
kappa degree 0 with ``kappa = 0`` (``[pi_i] = [pi_0]`` for every ``i``), so
the ordinary artifact and :class:`~spectrl_dsl.generator.generator.PolicyGenerator`
serve it unchanged; the manifest adds ``method`` and, for ``base3``,
``policy_input`` (``{"instance_index": {"scale": s}}``), which the generator
reads to append the index column when it runs the policy.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from spectrl_dsl.envs.base import InputEnv
from spectrl_dsl.learn.ars import ARSConfig, IterationRecord, ars, ars_step
from spectrl_dsl.learn.edges import EdgeProblem
from spectrl_dsl.learn.genrl import EdgeMethod
from spectrl_dsl.learn.kappa import softmin
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape

__all__ = [
    "BASELINES",
    "METHOD_NAMES",
    "INDEX_PARAM",
    "IndexedEnv",
    "BaselineTraining",
    "train_baseline",
]

#: The baselines of the paper's section 6.
BASELINES = ("base1", "base2", "base3")
#: Every method ``spectrl run --method`` and the suite accept.
METHOD_NAMES = ("genrl",) + BASELINES
#: The name under which the (normalised) instance index travels with the
#: environment parameters to :class:`IndexedEnv` (never an environment's own name).
INDEX_PARAM = "__instance_index__"

Key = tuple[str, str]


class IndexedEnv(InputEnv):
    """An environment whose observations carry one more column: the instance index.

    ``observe(states, params)`` returns the wrapped environment's observation
    followed by ``params[INDEX_PARAM]`` (a scalar, or one value per row), the
    normalised index ``i / scale``. Every other method strips ``INDEX_PARAM``
    and delegates, so dynamics, predicates and quantities are the wrapped
    environment's own; attributes not defined here are the wrapped one's.
    """

    def __init__(self, env):
        super().__init__(env, (INDEX_PARAM,), int(env.obs_dim) + 1)

    def __repr__(self) -> str:
        return f"IndexedEnv({self.env!r})"

    @staticmethod
    def _split(params):
        if not params or INDEX_PARAM not in params:
            raise ValueError(f"IndexedEnv needs the instance index as the parameter {INDEX_PARAM!r}")
        rest = {k: v for k, v in params.items() if k != INDEX_PARAM}
        return params[INDEX_PARAM], (rest or None)

    def observe(self, states: np.ndarray, params=None) -> np.ndarray:
        index, rest = self._split(params)
        obs = np.asarray(self.env.observe(states, rest), dtype=np.float64)
        index = np.asarray(index, dtype=np.float64)
        # a scalar, or one value per row: (B,) against obs (B, ..., obs_dim)
        index = index.reshape(index.shape + (1,) * (obs.ndim - index.ndim))
        column = np.broadcast_to(index, obs.shape[:-1] + (1,))
        return np.concatenate([obs, column], axis=-1)


def index_scale(train_ids: Sequence[int]) -> float:
    """The divisor of Base3's index input: the largest training index (at least 1)."""
    return float(max(1, max(train_ids)))


# --------------------------------------------------------------------------- results


@dataclass
class BaselineTraining:
    """A baseline's :class:`Training` (kappa degree 0, zero coefficients) and what it adds."""

    method: str
    training: object                           # learn.genrl.Training
    index_scale: float | None = None            # base3 only
    #: base1: per edge, the (iteration, instance) of every update, in order.
    visits: dict[Key, tuple[tuple[int, int], ...]] = field(default_factory=dict)
    curves: dict[Key, tuple[float, ...]] = field(default_factory=dict)

    def __getattr__(self, name):  # guards, edges, train_instances, seconds, ...
        if name == "training":
            raise AttributeError(name)
        return getattr(self.training, name)


# --------------------------------------------------------------------------- one edge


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


def _train_aggregate(problem: EdgeProblem, config: ARSConfig, theta0: torch.Tensor, rollouts: int,
                     temperature: float, rng: np.random.Generator, gen: torch.Generator,
                     callback=None, norm0: ObsNormalizer | None = None):
    """Base2/Base3: ARS on the softmin over instance positions of the mean rewards
    (``norm0``: the normaliser to continue from, e.g. the one ``theta0`` was trained with)."""
    positions = np.arange(len(problem.instances), dtype=np.int64)
    m = len(positions)
    norm = (ObsNormalizer(problem.shape.obs_dim, centered=problem.shape.centered_inputs)
            if norm0 is None else norm0.copy())
    best = {"reward": float("-inf"), "norm": norm.copy(), "seen": False}
    aggregate = functools.partial(softmin, temperature=temperature)

    def evaluate(candidates: torch.Tensor) -> torch.Tensor:
        C = candidates.shape[0]
        before = norm.copy()
        mean, std = (t.numpy() for t in before.frozen())
        # candidate-major: each candidate on every position's rows (one policy, m groups)
        out = problem.run(candidates.to(torch.float32), np.tile(positions, C), rollouts, rng,
                          mean, std, share_starts=C, groups=m)
        norm.update(torch.from_numpy(out.observations))
        rewards = torch.from_numpy(_mean_over(out.reward, C * m, rollouts).reshape(C, m))
        centre = float(aggregate(rewards[-1:])[0])
        if centre > best["reward"] or not best["seen"]:   # the rule ars() keeps its best by
            best.update(reward=centre, norm=before, seen=True)
        return rewards

    result = ars(evaluate, theta0, config, generator=gen, aggregate=aggregate, callback=callback)
    return result.best_params, best["norm"], tuple(r.reward for r in result.history), result


# --------------------------------------------------------------------------- the algorithm


def _problem(ir, env, shape, instances, reachable, key, pool, horizon, scale,
             safety_penalty: float) -> EdgeProblem:
    from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool

    order = tuple(reachable)
    edges = [instances[i].edge(*key) for i in order]
    row_params = RowParams.from_instances([instances[i].params for i in order])
    if scale is not None:  # base3: the index always travels, even for one instance
        values = np.concatenate([row_params.values.reshape(len(order), -1),
                                 np.array([[i / scale] for i in order], dtype=np.float64)], axis=1)
        row_params = RowParams(row_params.names + (INDEX_PARAM,), values)
    return EdgeProblem(env=env, shape=shape, instances=order,
                       target=StackedPred([e.target for e in edges]),
                       safety=StackedPred([e.safety for e in edges]),
                       row_params=row_params,
                       pool=StartPool.from_list([pool[i] for i in order], env.state_dim),
                       horizon=horizon, allow_start=key[0] == ir.initial,
                       safety_penalty=safety_penalty)


def train_baseline(ir, method: str, overrides: Mapping[str, object] | None = None,
                   seed: int | None = None, progress=None) -> BaselineTraining:
    """Train baseline ``method`` (``base1``, ``base2`` or ``base3``) on the spec's IR.

    Algorithm 1's one loop (``learn/genrl.py:train``) with :class:`BaselineMethod` as the
    edge learner. Raises ``ValueError`` for an unknown method,
    :class:`~spectrl_dsl.learn.genrl.TrainingError` when instance 0 cannot reach a vertex
    with out-edges (as GenRL does).
    """
    from spectrl_dsl.learn import genrl

    if method not in BASELINES:
        raise ValueError(f"unknown baseline {method!r}; expected one of {', '.join(BASELINES)}")
    learner = BaselineMethod(method)
    training = genrl.train(ir, overrides, seed, progress, method=learner)
    return BaselineTraining(method, training, learner.scale, learner.visits, learner.curves)


class BaselineMethod(EdgeMethod):
    """The baselines' edge learner: one parameter vector per edge for every instance."""

    parallel = False   # it keeps each edge's visits and curve on the learner

    def __init__(self, method: str):
        self.name = method
        self.visits: dict[Key, tuple[tuple[int, int], ...]] = {}
        self.curves: dict[Key, tuple[float, ...]] = {}
        self.scale: float | None = None

    def setup(self, ir, settings, instances, env) -> None:
        settings["degree"] = 0   # the artifact's template: [pi_i] = [pi_0] + i * 0
        self.settings = settings
        train_ids = tuple(sorted(instances))
        self.scale = index_scale(train_ids) if self.name == "base3" else None
        self.env = IndexedEnv(env) if self.scale is not None else env
        self.shape = PolicyShape(self.env.obs_dim, self.env.action_dim, tuple(settings["hidden"]))
        self.degree = 0
        self.layout = None

    def problem(self, ir, instances, reachable, key, pool, horizon) -> EdgeProblem:
        return _problem(ir, self.env, self.shape, instances, reachable, key, pool, horizon,
                        self.scale, float(self.settings["safety_penalty"]))

    def train_edge(self, problem: EdgeProblem, key, seed: int, report):
        from spectrl_dsl.learn import genrl

        label = genrl.edge_id(key)
        settings = self.settings
        config = genrl.ars_config(settings, "iterations")
        rollouts = int(settings["train_rollouts"])
        rng = np.random.default_rng(genrl.derive_seed(seed, f"{self.name}:{label}"))
        gen = torch.Generator().manual_seed(genrl.derive_seed(seed, f"{self.name}:{label}"))
        theta0 = self.shape.init_params(gen)
        report(genrl.ProgressEvent("start", "base", label, total=config.iterations))

        def callback(record):
            report(genrl.ProgressEvent("advance", "base", label, total=config.iterations,
                                       info={"reward": record.reward, "best": record.best_reward,
                                             "lr": record.lr}))

        if self.name == "base1":
            theta, norm, curve, order = _train_sequential(problem, config, theta0, rollouts,
                                                          rng, gen, callback)
            self.visits[key] = order
            best_reward = curve[-1] if curve else float("-inf")
        else:
            theta, norm, curve, res = _train_aggregate(problem, config, theta0, rollouts,
                                                       float(settings["temperature"]), rng, gen,
                                                       callback)
            best_reward = res.best_reward
        report(genrl.ProgressEvent("end", "base", label, info={"best": best_reward}))
        self.curves[key] = curve
        return genrl.EdgeResult(
            key=key, base=theta.to(torch.float32), kappa=self.template.identity(), norm=norm,
            kappa_instances=tuple(problem.instances), dropped=(), base_curve=curve, kappa_curve=(),
            base_best=best_reward, kappa_best=None, template="off")

    def instance_params(self, result, instances):
        return {i: result.base for i in instances}


def baseline_settings(ir, overrides: Mapping[str, object] | None = None,
                      seed: int | None = None) -> dict[str, object]:
    """The settings a baseline's artifact records (GenRL's, with ``degree = 0``)."""
    from spectrl_dsl.learn.genrl import effective_settings

    settings = effective_settings(ir, overrides, seed)
    settings["degree"] = 0
    return settings

