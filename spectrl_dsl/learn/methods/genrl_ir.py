"""``genrl-ir``: a policy generator that reads the IR (Algorithm 1 with another edge learner).

The paper's generator (``genrl``) learns instance 0's edge policy and kappa
coefficients that turn it, by ``i`` unrolled steps, into instance ``i``'s. The
compiler already knows how instance ``i`` differs from instance 0: every
predicate and the initial distribution have closed forms in ``i``
(``ir.instantiate``). This method hands that knowledge to the policies: an
edge policy observes the instance's own geometry (``learn/observation.py``:
the vector to the edge's target region, the boxes its safety constraint
avoids; for environments without a position, the environment parameters that
vary), so one learned policy is a different policy in every instance.

Per edge (one :class:`~spectrl_dsl.learn.training.EdgeResult`, as for GenRL):

* ``ir_fit = base``: ARS on instance 0, as GenRL's base policy (with the
  DiRL-reward retrain when it fails instance 0); ``ir_fit = all``: one ARS
  run on the softmin over every reachable training instance (Base2's
  objective, on the IR-informed observation); ``ir_fit = refine`` (default):
  ``base``, then ARS on the softmin from there, kept unless it is worse;
* ``ir_stop`` (relative layouts): ``all`` (default) ends the base policy's ARS and the
  softmin's once the rate is at ``final_step_size`` and the reward has not improved for
  ``patience`` iterations (``ARSConfig.early_stopping``); ``softmin`` only the softmin's;
  ``off`` runs every iteration (a kappa on top always does);
* ``ir_family``: ``odd`` (default; no biases, tanh, observations scaled but
  not centred, so ``pi(-o) = -pi(o)``: a reach learned below a target
  reverses above it), ``odd_relu`` or the paper's ``mlp``;
* ``ir_kappa``: ``off`` (default: every instance runs the same parameters on
  its own observation), or a kappa template on top (``full``, ``io_biases``,
  ``biases``; the ``odd`` family has no biases, so only ``full`` applies);
* ``ir_samples`` (default 24) and ``ir_sample_span`` (10): the fit over every instance
  (``all``, ``refine``) also runs on that many instances at real indices drawn from
  ``[0, span x the last training index]``, each predicate at its closed form there
  (``ir.instantiate_at``), on ``test_horizon`` steps; recorded per edge as
  ``observation.samples``;
* ``ir_detour`` (default 0.5): on edges whose safety constraint avoids boxes,
  the policy reads the vector to the next waypoint of the shortest path around
  them (grown by this margin) instead of the goal vector and the boxes;
* ``ir_frame`` (default ``auto``): in the goal frame (car2d) the observation is
  turned so the goal or waypoint vector is its first axis and the action is a
  displacement in that frame, so one policy serves every direction;
* on an ``env`` layout (no position: classic control) the policies are the
  paper's ``mlp`` with GenRL's kappa under genrl's own settings
  (``kappa_template``, ``kappa_noise``), reading
  the environment observation (and, with ``ir_env_inputs = on``, the varying
  environment parameters).

Everything else (vertex order, start pools, measurements, guards) is
Algorithm 1's one loop in ``learn/genrl.py``.
(``learn/irgen.py`` re-exports :class:`IRInformed` under its old name.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
import torch

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.envs.base import EnvError
from spectrl_dsl.ir import instantiate_at
from spectrl_dsl.learn.edges import EdgeProblem, estimate_success, train_aggregate
from spectrl_dsl.learn.features import varying_env_params
from spectrl_dsl.learn.kappa import KappaTemplate
from spectrl_dsl.learn.methods import genrl
from spectrl_dsl.learn.methods.protocol import ars_config, edge_problem, generators
from spectrl_dsl.learn.observation import (ObservedEnv, edge_features, goal_clip, narrowings,
                                           plan_layout)
from spectrl_dsl.learn.policy import PolicyShape
from spectrl_dsl.learn.rollout import RowParams
from spectrl_dsl.learn.training import (EdgeResult, ProgressEvent, ars_reporter, derive_seed,
                                        edge_id)

__all__ = ["IRInformed", "edge_row_params", "create"]


def edge_row_params(layout, instances: Sequence, key, clip: float) -> RowParams:
    """Per position: the environment parameters that vary and the layout's edge numbers."""
    base = RowParams.from_instances([inst.params for inst in instances])
    extra = [edge_features(layout, inst.edge(*key), clip) for inst in instances]
    names = tuple(extra[0]) if extra else ()
    if not names:
        return base
    values = np.concatenate([base.values.reshape(len(instances), -1),
                             np.array([[row[n] for n in names] for row in extra], dtype=np.float64)],
                            axis=1)
    return RowParams(base.names + names, values)


class IRInformed(genrl.GenRL):
    """The ``genrl-ir`` edge learner (see the module docstring)."""

    name = "genrl-ir"

    def setup(self, ir, settings: Mapping[str, object], instances, env) -> None:
        self.settings = settings
        keys = [tuple(e) for e in ir.graph.edges]
        varying = varying_env_params(ir)
        self.layout = plan_layout(env, list(instances.values()), keys, varying,
                                  frame=str(settings["ir_frame"]),
                                  detour=float(settings["ir_detour"]))
        if self.layout.kind == "env" and settings["ir_env_inputs"] == "off":
            self.layout = replace(self.layout, env_params=())
        self.layout = replace(self.layout, narrowed=narrowings(self.layout, env,
                                                               list(instances.values()), keys))
        self.raw_env = env
        self.env = ObservedEnv(env, self.layout)
        relative = self.layout.kind == "relative"
        family = str(settings["ir_family"]) if relative else "mlp"
        self.shape = PolicyShape(self.env.obs_dim, env.action_dim, tuple(settings["hidden"]),
                                 family=family)
        self.degree = int(settings["degree"])
        self.fit = str(settings["ir_fit"]) if relative else "base"
        stop = str(settings["ir_stop"]) if relative else "off"
        self.stop_base, self.stop_softmin = stop == "all", stop in ("all", "softmin")
        kappa = str(settings["ir_kappa"]) if relative else str(settings["kappa_template"])
        self.kappa_off = kappa == "off"
        self.structure = "full" if self.kappa_off else kappa
        self.clip_factor = float(settings["goal_clip"])
        self._clips: dict = {}
        self.samples = int(settings["ir_samples"]) if relative and self.fit != "base" else 0
        self.sample_span = float(settings["ir_sample_span"])
        #: per edge: the problem over the training and the sampled instances (None: the
        #: training problem), and what was sampled (recorded in the edge's result)
        self._sampled: dict = {}

    def problem(self, ir, instances, reachable, key, pool, horizon) -> EdgeProblem:
        problem = super().problem(ir, instances, reachable, key, pool, horizon)
        clip = goal_clip(self.layout, self.raw_env, pool[0], instances[0].edge(*key),
                         self.clip_factor)
        self._clips[key] = clip
        rows = edge_row_params(self.layout, [instances[i] for i in problem.instances], key, clip)
        problem = replace(problem, row_params=rows)
        if self.samples:
            self._sampled[key] = self._sampled_problem(ir, instances, problem, key, pool, clip)
        return problem

    def _sampled_problem(self, ir, instances, problem: EdgeProblem, key, pool, clip):
        """The training problem widened by ``ir_samples`` instances at real indices drawn
        uniformly from ``[0, ir_sample_span * last training index]``, every predicate and
        the initial distribution at its closed form there (``ir.instantiate_at``), on
        episodes of ``test_horizon`` steps (a far sample needs more than an edge's
        ``horizon``). Edges out of the initial vertex start from the sample's own initial
        distribution; the others from the start pool of the nearest training instance.
        Indices where a rule has no closed form or a value is out of range are skipped.
        ``(problem, record)``; ``(None, record)`` when no index could be sampled."""
        train = problem.instances
        top = self.sample_span * max(max(instances), 1)
        rng = np.random.default_rng(derive_seed(int(self.settings["seed"]),
                                                f"ir-sample:{edge_id(key)}"))
        xs = np.sort(rng.uniform(0.0, top, size=self.samples))
        sampled, starts, skipped = [], [], 0
        rows = len(pool[train[0]])
        for x in xs:
            try:
                inst = instantiate_at(ir, float(x))
                # the environment's own checks of the parameters there (a gym env's reset
                # cell must be a whole number): a sample it refuses is skipped
                start = self.raw_env.reset(rng, inst.init, n=rows if key[0] == ir.initial
                                           else 1, params=inst.params)
            except (SpecError, EnvError):
                skipped += 1
                continue
            sampled.append(inst)
            if key[0] == ir.initial:
                starts.append(start)
            else:
                nearest = min(train, key=lambda j: (abs(j - x), j))
                starts.append(pool[nearest])
        record = {"count": len(sampled), "span": [0.0, float(top)], "skipped": skipped}
        if not sampled:
            return None, record
        every = {i: instances[i] for i in train}
        every.update({-(k + 1): inst for k, inst in enumerate(sampled)})
        order = train + tuple(-(k + 1) for k in range(len(sampled)))
        pools = {i: pool[i] for i in train}
        pools.update({-(k + 1): p for k, p in enumerate(starts)})
        horizon = max(problem.horizon, int(self.settings["test_horizon"]))
        wide = edge_problem(ir, self.env, self.shape, every, order, key, pools, horizon,
                            float(self.settings["safety_penalty"]))
        rows_params = edge_row_params(self.layout, [every[i] for i in order], key, clip)
        return replace(wide, row_params=rows_params, hold=problem.hold), record

    def train_edge(self, problem: EdgeProblem, key, seed: int, report) -> EdgeResult:
        clip = self._clips[key]
        observation = {"clip": clip if np.isfinite(clip) else None}
        wide, record = self._sampled.get(key, (None, None))
        if record is not None:
            observation["samples"] = record
        if self.fit == "all":
            result = self._train_all(problem, key, seed, report, wide=wide)
        else:
            result = genrl._train_edge(problem, key, self.structure, self.degree, self.settings,
                                       seed, report, kappa_off=self.kappa_off,
                                       stop_base=self.stop_base)
            if self.fit == "refine" and (len(problem.instances) > 1 or wide is not None):
                result = self._train_all(problem, key, seed, report, start=result, wide=wide)
        return replace(result, observation=observation, fit=self.fit)

    def _train_all(self, problem: EdgeProblem, key, seed: int, report,
                   start: EdgeResult | None = None, wide: EdgeProblem | None = None
                   ) -> EdgeResult:
        """One parameter vector by ARS on the softmin over every reachable training
        instance and, with ``wide`` (``ir_samples``), the sampled ones (from a fresh start,
        or from ``start``'s base policy and normaliser); kept only if its worst training
        success, then its mean one, is not below ``start``'s."""
        fit = problem if wide is None else wide
        label = edge_id(key)
        config = ars_config(self.settings, "iterations" if start is None else "kappa_iterations")
        if self.stop_softmin:
            config = replace(config, early_stopping=True)
        rng, gen = generators(seed, f"ir-{'all' if start is None else 'refine'}:{label}")
        theta0 = problem.shape.init_params(gen) if start is None else start.base
        phase = "base" if start is None else "refine"
        callback = ars_reporter(report, phase, label if start is None else f"{label} (all instances)",
                                       config.iterations)
        theta, norm, curve, res = train_aggregate(fit, config, theta0,
                                                   int(self.settings["train_rollouts"]),
                                                   float(self.settings["temperature"]), rng, gen,
                                                   callback, norm0=None if start is None else start.norm)
        report(ProgressEvent("end", phase, label, info={"best": res.best_reward}))
        template = KappaTemplate(self.degree, problem.shape.num_params)
        theta = theta.to(torch.float32)
        if start is None:
            return EdgeResult(key=key, base=theta, kappa=template.identity(),
                                    norm=norm, kappa_instances=tuple(problem.instances), dropped=(),
                                    base_curve=curve, kappa_curve=(), base_best=res.best_reward,
                                    kappa_best=None, template="off")
        refined = replace(start, base=theta, norm=norm, kappa=template.identity(), template="off",
                          kappa_instances=tuple(i for i in problem.instances if i != 0),
                          dropped=(), dropped_success={}, kappa_curve=curve,
                          kappa_best=res.best_reward)
        if self._worst(problem, key, refined, seed) >= self._worst(problem, key, start, seed):
            return refined
        return replace(start, kappa_curve=start.kappa_curve + curve)

    def _worst(self, problem, key, result: EdgeResult, seed: int) -> tuple[float, float]:
        """The worst and the mean training success (compared in that order)."""
        rng, _ = generators(seed, f"ir-check:{edge_id(key)}")
        params = self.instance_params(result, problem.instances)
        estimate = estimate_success(problem, params, result.norm,
                                          int(self.settings["edge_rollouts"]), rng)
        success = [estimate.success.get(i, 0.0) for i in problem.instances]
        return min(success), float(np.mean(success))


def create(name: str = "genrl-ir") -> IRInformed:
    return IRInformed()
