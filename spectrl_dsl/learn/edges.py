"""Edge learning: the base policy by ARS, the kappa coefficients by ARS with softmin,
and edge-success estimates, all over batched rollouts (``learn/rollout.py``).

An :class:`EdgeProblem` is one edge ``u -> v`` of the abstract graph for a set
of training instances: the target (``v``'s region) and safety predicates of
every instance stacked, their environment parameters, and the start-state pool
of every instance at ``u``. Instances are addressed by *position* ``k`` in
``instances``; ``instances[k]`` is the index ``i`` the kappa unroll uses.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from spectrl_dsl.envs.base import BatchedEnv
from spectrl_dsl.learn.ars import ARSConfig, ARSResult, IterationRecord, ars
from spectrl_dsl.learn.kappa import KappaTemplate, kappa_objective, softmin
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape
from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool, rollout_edge
from spectrl_dsl.learn.training import TrainingError

__all__ = ["EdgeProblem", "SuccessEstimate", "train_base_policy", "train_kappa", "train_aggregate",
           "estimate_success"]


@dataclass
class EdgeProblem:
    env: BatchedEnv
    shape: PolicyShape
    instances: tuple[int, ...]   # instance indices, one per position
    target: StackedPred          # per position
    safety: StackedPred          # per position
    row_params: RowParams        # per position
    pool: StartPool              # per position
    horizon: int
    allow_start: bool            # an edge out of the initial vertex may succeed at s_0
    safety_penalty: float = 0.0  # extra reward lost per step after a safety violation
    #: per position, what the edge must keep from its target's first hit to the horizon (an
    #: edge whose whole job is its final vertex's safety: ``always b``); None: nothing
    hold: StackedPred | None = None

    def position(self, i: int) -> int:
        return self.instances.index(i)

    def run(self, params: torch.Tensor, positions: np.ndarray, rollouts: int, rng: np.random.Generator,
            mean: np.ndarray, std: np.ndarray, share_starts: int = 1, groups: int = 1):
        """Roll out ``params (C, P)``, row group ``c`` on instance position ``positions[c]``.

        ``share_starts``: groups ``c`` and ``c + G`` (``G = C / share_starts``)
        use the same start states (common random numbers across ARS candidates).
        ``groups = m``: ``params`` holds ``C / m`` policies, each for ``m`` consecutive row
        groups (``rollout_edge``): the results of ``params.repeat_interleave(m, 0)``.
        """
        C = params.shape[0] * groups
        G = C // share_starts
        group_rows = np.repeat(np.asarray(positions[:G], dtype=np.int64), rollouts)
        starts = self.pool.sample(group_rows, rng).reshape(G, rollouts, -1)
        starts = np.tile(starts, (share_starts, 1, 1))
        row_instance = np.repeat(np.asarray(positions, dtype=np.int64), rollouts)
        return rollout_edge(self.env, self.shape, params, starts, row_instance, self.target,
                            self.safety, self.row_params, self.horizon, rng, mean, std,
                            self.allow_start, self.safety_penalty, groups, hold=self.hold)


def _mean_over_rollouts(values: np.ndarray, groups: int, rollouts: int) -> np.ndarray:
    return values.reshape(groups, rollouts).mean(axis=1)


def train_base_policy(problem: EdgeProblem, config: ARSConfig, theta0: torch.Tensor,
                      rollouts: int, rng: np.random.Generator, generator: torch.Generator,
                      callback: Callable[[IterationRecord], None] | None = None
                      ) -> tuple[ARSResult, ObsNormalizer]:
    """ARS on the base task (the problem's first instance position).

    The observation normaliser is updated from every iteration's rollouts
    *after* they are evaluated (frozen while the candidates of one iteration
    run). The returned normaliser is the one ARS's best parameters (the centre
    row of their iteration) were evaluated with, so the pair is consistent.
    """
    live = {"norm": ObsNormalizer(problem.shape.obs_dim, centered=problem.shape.centered_inputs)}
    best = {"reward": float("-inf"), "norm": live["norm"].copy(), "seen": False}

    def evaluate(candidates: torch.Tensor) -> torch.Tensor:
        C = candidates.shape[0]
        norm = live["norm"]
        before = norm.copy()
        mean, std = (t.numpy() for t in before.frozen())
        out = problem.run(candidates, np.zeros(C, dtype=np.int64), rollouts, rng, mean, std,
                          share_starts=C)
        norm.update(torch.from_numpy(out.observations))
        rewards = _mean_over_rollouts(out.reward, C, rollouts)
        centre = float(rewards[-1]) if config.include_center else float(rewards.mean())
        # The same rule as ars() uses to keep its best parameters.
        if centre > best["reward"] or not best["seen"]:
            best.update(reward=centre, norm=before, seen=True)
        return torch.from_numpy(rewards)

    result = ars(evaluate, theta0, config, generator=generator, callback=callback,
                 objective_state=_objective_state(rng, live, best))
    return result, best["norm"]


def train_kappa(problem: EdgeProblem, template: KappaTemplate, base: torch.Tensor,
                norm: ObsNormalizer, instances: Sequence[int], config: ARSConfig, rollouts: int,
                temperature: float, rng: np.random.Generator, generator: torch.Generator,
                kappa0: torch.Tensor | None = None,
                callback: Callable[[IterationRecord], None] | None = None,
                regularization: float = 0.0) -> ARSResult:
    """ARS on the flat kappa coefficients; objective = softmin over ``instances`` of
    the per-instance mean reward of the unrolled policies (normalisation frozen),
    less ``regularization * ||kappa - identity||^2`` (docs/algorithm.md,
    "Kappa regularisation")."""
    instances = list(instances)
    positions = np.array([problem.position(i) for i in instances], dtype=np.int64)
    n = len(instances)
    mean, std = (t.numpy() for t in norm.frozen())

    def evaluate_params(params: torch.Tensor) -> torch.Tensor:  # (C, n, P) -> (C, n)
        C = params.shape[0]
        flat = params.reshape(C * n, -1).to(torch.float32)
        out = problem.run(flat, np.tile(positions, C), rollouts, rng, mean, std, share_starts=C)
        return torch.from_numpy(_mean_over_rollouts(out.reward, C * n, rollouts).reshape(C, n))

    objective = kappa_objective(template, base, instances, evaluate_params, regularization)
    theta0 = template.flatten(template.identity() if kappa0 is None else kappa0)
    return ars(objective, theta0, config, generator=generator,
               aggregate=functools.partial(softmin, temperature=temperature), callback=callback,
               objective_state=_objective_state(rng))


def train_aggregate(problem: EdgeProblem, config: ARSConfig, theta0: torch.Tensor, rollouts: int,
                    temperature: float, rng: np.random.Generator, generator: torch.Generator,
                    callback: Callable[[IterationRecord], None] | None = None,
                    norm0: ObsNormalizer | None = None):
    """One parameter vector for every instance position: ARS on the softmin over the
    positions of their mean rewards (the baselines base2/base3, and genrl-ir's fit on
    every instance). ``norm0``: the normaliser to continue from (e.g. the one ``theta0``
    was trained with). Returns ``(best params, their normaliser, curve, ARSResult)``."""
    positions = np.arange(len(problem.instances), dtype=np.int64)
    m = len(positions)
    live = {"norm": (ObsNormalizer(problem.shape.obs_dim, centered=problem.shape.centered_inputs)
                     if norm0 is None else norm0.copy())}
    best = {"reward": float("-inf"), "norm": live["norm"].copy(), "seen": False}
    aggregate = functools.partial(softmin, temperature=temperature)

    def evaluate(candidates: torch.Tensor) -> torch.Tensor:
        C = candidates.shape[0]
        norm = live["norm"]
        before = norm.copy()
        mean, std = (t.numpy() for t in before.frozen())
        # candidate-major: each candidate on every position's rows (one policy, m groups)
        out = problem.run(candidates.to(torch.float32), np.tile(positions, C), rollouts, rng,
                          mean, std, share_starts=C, groups=m)
        norm.update(torch.from_numpy(out.observations))
        rewards = torch.from_numpy(_mean_over_rollouts(out.reward, C * m, rollouts).reshape(C, m))
        centre = float(aggregate(rewards[-1:])[0])
        if centre > best["reward"] or not best["seen"]:   # the rule ars() keeps its best by
            best.update(reward=centre, norm=before, seen=True)
        return rewards

    result = ars(evaluate, theta0, config, generator=generator, aggregate=aggregate,
                 callback=callback, objective_state=_objective_state(rng, live, best))
    return result.best_params, best["norm"], tuple(r.reward for r in result.history), result


def _objective_state(rng: np.random.Generator, live: dict | None = None, best: dict | None = None):
    """``(get, set)`` of what an objective above changes besides its result (``ars``'s
    ``objective_state``, for a checkpoint within an edge): its numpy generator's state and,
    where it learns one, the live normaliser and the best reward's normaliser."""
    def get() -> dict:
        state = {"rng": rng.bit_generator.state}
        if live is not None:
            state.update(norm=live["norm"].copy(), best_norm=best["norm"],
                         best_reward=best["reward"], seen=best["seen"])
        return state

    def set_(state: dict) -> None:
        if live is not None and not all(
                isinstance(state.get(k), ObsNormalizer) and state[k].dim == live["norm"].dim
                and state[k].centered == live["norm"].centered
                for k in ("norm", "best_norm")):
            raise TrainingError("the checkpoint's normaliser of an ARS run does not fit this "
                                "training; train again without --resume")
        rng.bit_generator.state = state["rng"]
        if live is not None:
            live["norm"] = state["norm"].copy()
            best.update(norm=state["best_norm"], reward=float(state["best_reward"]),
                        seen=bool(state["seen"]))
    return get, set_


@dataclass
class SuccessEstimate:
    success: dict[int, float]              # instance -> fraction of rollouts that reached safely
    reached: dict[int, np.ndarray]         # instance -> the states where they reached (M_i, sd)
    reward: dict[int, float]
    steps: dict[int, float]                # instance -> mean steps to reach (successful rows)


def estimate_success(problem: EdgeProblem, params: dict[int, torch.Tensor], norm: ObsNormalizer,
                     rollouts: int, rng: np.random.Generator) -> SuccessEstimate:
    """Roll out every instance's own edge policy ``params[i] (P,)`` from its pool, in one batch."""
    instances = [i for i in problem.instances if i in params]
    if not instances:
        return SuccessEstimate({}, {}, {}, {})
    positions = np.array([problem.position(i) for i in instances], dtype=np.int64)
    stacked = torch.stack([params[i].to(torch.float32) for i in instances])
    mean, std = (t.numpy() for t in norm.frozen())
    out = problem.run(stacked, positions, rollouts, rng, mean, std)
    n = len(instances)
    success = out.success.reshape(n, rollouts)
    reached = out.reached.reshape(n, rollouts, -1)
    reward = out.reward.reshape(n, rollouts).mean(axis=1)
    hit = out.hit_time.reshape(n, rollouts).astype(np.float64)
    steps = np.where(success, hit, np.nan)
    return SuccessEstimate(
        success={i: float(success[k].mean()) for k, i in enumerate(instances)},
        reached={i: reached[k][success[k]] for k, i in enumerate(instances)},
        reward={i: float(reward[k]) for k, i in enumerate(instances)},
        steps={i: float(np.nanmean(steps[k])) if success[k].any() else float(problem.horizon)
               for k, i in enumerate(instances)})
