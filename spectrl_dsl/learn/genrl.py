"""GenRL's Algorithm 1 over the IR: edge policies, kappa coefficients, best paths, guards.

    train(ir, overrides=None, seed=None, progress=None, completed=None) -> Training

Phase 1 visits each vertex of the abstract graph once all the edges into it are
learned and measured (the initial vertex first), and learns its out-edges from then
on: with ``workers > 1`` in worker processes, while other edges still train
(``learn/parallel.py``); with one, one edge after the other by :func:`vertex_levels`,
the vertices level by level in canonical topological order (``learn/paths.py``).
At vertex ``u``:

1. ``P(u, i)`` and ``bestIn(u, i)`` from the measured success of ``u``'s
   in-edges (already trained: they come earlier in the order);
2. the start-state pool of every training instance at ``u``: the initial
   distribution at the initial vertex, else the states where the instance's own
   policy on the best in-edge first reached ``u``'s region (the induced
   distribution ``eta_i^u``); an instance with no such state cannot reach ``u``
   and takes no part in ``u``'s out-edges. If instance 0 cannot reach a vertex
   with out-edges, training stops with :class:`TrainingError` naming the
   in-edge(s) and their spec span: no start states are ever invented;
3. for every out-edge ``e``: the base policy by ARS on instance 0, the kappa
   coefficients by ARS with the softmin over the other reachable training
   instances less ``KAPPA_REGULARIZATION * ||kappa - identity||^2``;
   instances whose generated policy succeeds less often than
   ``feasibility`` are dropped and kappa is trained once more without them
   (the paper's pre-processing), or once more on the same instances when one
   of them is feasible but at most ``threshold``; then every reachable instance's own policy is
   rolled out ``edge_rollouts`` times from its pool: its success ``p_i(e)`` and
   the states where it reached ``e``'s target.

Phase 2 (Algorithm 2): ``D_e`` by the backward traversal, a dataset and a
decision-tree guard per branching vertex, on the index ``i`` or the
environment inputs (``learn/features.py``).

Determinism: every random choice comes from generators seeded by
:func:`derive_seed` from the run seed and a name (the edge ``v0->v1``, the
start pool of instance ``i``), so an edge's result depends only on the seed,
the settings and its start states. Resuming with ``completed`` (the
:class:`EdgeResult` of finished edges, e.g. from a checkpoint) skips their
training and replays the measurements, which gives the same result as an
uninterrupted run. A ``KeyboardInterrupt`` (Ctrl-C, or raised by the
progress callback) becomes :class:`TrainingInterrupted` carrying the finished
edges.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from spectrl_dsl.learn.task_env import make_task_env
from spectrl_dsl.ir.instantiate import Instance, instantiate
from spectrl_dsl.learn.ars import ARSConfig, IterationRecord
from spectrl_dsl.learn.edges import EdgeProblem, estimate_success, train_base_policy, train_kappa
from spectrl_dsl.learn.features import feature_names, instance_features
from spectrl_dsl.learn.guards import Guard, import_learner, learn_guards
from spectrl_dsl.learn.kappa import KappaTemplate, structured_template
from spectrl_dsl.learn.parallel import train_edges
from spectrl_dsl.learn.paths import (PathTable, best_path, empty_table, guard_datasets,
                                     instance_edges, vertex_probabilities)
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape
from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool, torch_threads
from spectrl_dsl.learn.settings import SettingError, effective_settings, parse_override

__all__ = [
    "TrainingError",
    "TrainingInterrupted",
    "SettingError",
    "ProgressEvent",
    "EdgeResult",
    "Training",
    "derive_seed",
    "edge_id",
    "effective_settings",
    "parse_override",
    "train",
]

Key = tuple[str, str]


class TrainingError(Exception):
    """Training cannot go on (e.g. instance 0 never reaches a vertex); the message says why."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; ``completed`` holds the edges finished so far."""

    def __init__(self, completed: Mapping[Key, "EdgeResult"]):
        super().__init__(f"training interrupted after {len(completed)} edge(s)")
        self.completed = dict(completed)


@dataclass(frozen=True)
class ProgressEvent:
    """A progress report. ``kind``: ``start`` (``total`` known), ``advance`` (one step),
    ``end``; ``phase``: ``base``, ``kappa``, ``measure``, ``edge``, ``guards``;
    ``label``: e.g. ``v0->v1``; ``info``: phase-specific numbers."""

    kind: str
    phase: str
    label: str
    total: int | None = None
    info: Mapping[str, object] = field(default_factory=dict)


Progress = Callable[[ProgressEvent], None]


def edge_id(key: Key) -> str:
    return f"{key[0]}->{key[1]}"


def derive_seed(seed: int, name: str) -> int:
    """A 63-bit seed for the random choices named ``name`` (stable across runs and machines)."""
    digest = hashlib.sha256(f"spectrl-genrl:{int(seed)}:{name}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def _generators(seed: int, name: str) -> tuple[np.random.Generator, torch.Generator]:
    s = derive_seed(seed, name)
    return np.random.default_rng(s), torch.Generator().manual_seed(s)


# --------------------------------------------------------------------------- settings
# (the learn settings themselves are checked in learn/settings.py, without torch)


def ars_config(settings: Mapping[str, object], iterations_key: str) -> ARSConfig:
    return ARSConfig.from_settings(settings, iterations_key=iterations_key)


def kappa_config(settings: Mapping[str, object]) -> ARSConfig:
    """Kappa's ARS: the same settings, its rates ``KAPPA_RATE_SCALE`` times the base
    policy's and its exploration noise ``kappa_noise`` times (default ``KAPPA_NOISE_SCALE``;
    kappa entries near 1 are unrolled ``i`` times; docs/algorithm.md, "Step sizes")."""
    config = ARSConfig.from_settings(settings, iterations_key="kappa_iterations")
    scale = KAPPA_RATE_SCALE
    noise = float(settings.get("kappa_noise", KAPPA_NOISE_SCALE))
    return replace(config, exploration_noise=config.exploration_noise * noise,
                   schedule=replace(config.schedule,
                                    step_size=config.schedule.step_size * scale,
                                    final_step_size=config.schedule.final_step_size * scale))


#: Weight of the penalty ``||kappa - identity||^2`` in kappa's objective
#: (docs/algorithm.md, "Kappa regularisation"; ``learn/kappa.py:kappa_penalty``).
KAPPA_REGULARIZATION = 0.1

#: Kappa's learning rate is the base policy's times this (docs/algorithm.md, "Step sizes").
KAPPA_RATE_SCALE = 0.2

#: The default of ``learn { kappa_noise }``: kappa's ARS perturbs by the base policy's
#: ``exploration_noise`` times this. 0.2 (the perturbation is unrolled ``i`` times, like
#: the step) was measured over the suite with the io_biases template and lost on the
#: whole (docs/results.md, "Kappa templates"), so the default stays the original 1.
KAPPA_NOISE_SCALE = 1.0


# --------------------------------------------------------------------------- results


@dataclass
class EdgeResult:
    """What training an edge produced (everything a checkpoint must keep)."""

    key: Key
    base: torch.Tensor               # (P,) float32
    kappa: torch.Tensor              # (m + 1, P) float32
    norm: ObsNormalizer
    kappa_instances: tuple[int, ...]  # instances kappa was finally trained on
    dropped: tuple[int, ...]         # reachable training instances dropped (infeasible)
    base_curve: tuple[float, ...]    # reward of theta per ARS iteration
    kappa_curve: tuple[float, ...]
    base_best: float
    kappa_best: float | None
    dropped_success: Mapping[int, float] = field(default_factory=dict)
    # Set when the base policy trained under ``safety_penalty`` failed instance 0 and
    # was trained again under DiRL's reward: both successes and which one was kept.
    safety_fallback: Mapping[str, object] | None = None
    # The kappa template the coefficients were learned with (``full``, ``io_biases``,
    # ``biases``, or ``off``: identity coefficients), and, when a restricted template
    # left a training instance at or below ``threshold`` and the full one was tried,
    # both templates' worst training success and which was kept.
    template: str = "full"
    template_fallback: Mapping[str, object] | None = None
    # genrl-ir: the edge's observation constants (the goal vector's clip length) and
    # how the policy was fit (``base``: instance 0; ``all``: every reachable instance).
    observation: Mapping[str, object] | None = None
    fit: str = "base"
    kappa_noise: float | None = None   # kappa's ARS noise (x exploration_noise), when trained

    def metrics(self) -> dict:
        return {"kappa_instances": list(self.kappa_instances), "dropped": list(self.dropped),
                "safety_fallback": dict(self.safety_fallback) if self.safety_fallback else None,
                "template": self.template, "fit": self.fit, "kappa_noise": self.kappa_noise,
                "template_fallback": dict(self.template_fallback) if self.template_fallback else None,
                "dropped_success": {str(i): v for i, v in sorted(self.dropped_success.items())},
                "base_best_reward": _finite(self.base_best),
                "kappa_best_reward": _finite(self.kappa_best),
                "base_curve": [_finite(x) for x in self.base_curve],
                "kappa_curve": [_finite(x) for x in self.kappa_curve]}


def _finite(x):
    if x is None:
        return None
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


@dataclass
class Training:
    """The outcome of :func:`train`."""

    ir: object
    settings: dict[str, object]
    seed: int
    shape: PolicyShape
    template: KappaTemplate
    edges: dict[Key, EdgeResult]
    guards: dict[str, Guard]
    table: PathTable
    edge_success: dict[Key, dict[int, float]]
    edge_steps: dict[Key, dict[int, float]]
    unreachable: dict[str, tuple[int, ...]]  # vertex -> training instances that never reach it
    train_instances: tuple[int, ...]
    feature_mode: str
    feature_names: tuple[str, ...]
    paths: dict[int, tuple[str, ...] | None]  # best path of each training instance
    seconds: float
    method: str = "genrl"
    layout: object | None = None   # genrl-ir: the learn.observation.ObservationLayout


# --------------------------------------------------------------------------- algorithm 1


def _instances(ir, indices: Sequence[int]) -> dict[int, Instance]:
    return {i: instantiate(ir, i) for i in indices}


def _edge_span(ir, key: Key) -> str:
    edge = ir.edge(*key)
    span = getattr(edge, "span", None)
    where = f"{ir.filename}:{span}" if span is not None and getattr(span, "line", 0) > 0 else ir.filename
    from spectrl_dsl.ir.terms import pred_str

    return f"{edge_id(key)} (reach {pred_str(edge.target)}; {where})"


def visit_vertex(ir, table, u: str, train_ids: tuple[int, ...], pools: dict, reached: dict,
                 edge_score: dict, unreachable: dict, pool_size: int,
                 horizon: int) -> tuple[int, ...]:
    """Algorithm 1 at vertex ``u``, before its out-edges are learned.

    ``P(u, i)`` and ``bestIn(u, i)`` from the measured in-edges, then the start-state pool
    ``eta_i^u`` of every training instance: the states where its own policy on its best
    in-edge first reached ``u``.  Returns the training instances that reach ``u`` (records
    the others in ``unreachable``).  A vertex with out-edges that instance 0 cannot reach
    is a ``TrainingError`` naming the in-edges: start states are never invented.
    """
    vertex_probabilities(table, u, edge_score)
    if u != ir.initial:
        pools[u] = {}
        for i in train_ids:
            best = table.best_in[u][i]
            if best:
                pools[u][i] = reached[(best[0], u)][i]
    if not table.out_edges(u):
        return ()
    reachable = tuple(i for i in train_ids if i in pools[u] and len(pools[u][i]) > 0)
    missing = tuple(i for i in train_ids if i not in reachable)
    if missing:
        unreachable[u] = missing
    if 0 not in reachable:
        ins = sorted(ir.graph.in_edges(u))
        raise TrainingError(
            f"instance 0 never reaches vertex {u}: the edge(s) "
            + ", ".join(_edge_span(ir, k) for k in ins)
            + f" reached their target in none of {pool_size} rollouts, so the edges out of "
            f"{u} have no start states; check the geometry (is the target reachable within "
            f"horizon = {horizon} steps?) or raise iterations")
    return reachable


def train(ir, overrides: Mapping[str, object] | None = None, seed: int | None = None,
          progress: Progress | None = None,
          completed: Mapping[Key, EdgeResult] | None = None,
          method: "EdgeMethod | str | None" = None, workers: int | None = None) -> Training:
    """Algorithm 1 (see the module docstring) with ``method`` learning the edges
    (:class:`GenRL`, the default, or ``"genrl-ir"``, ...; :func:`edge_method`).
    Raises :class:`TrainingError` or :class:`TrainingInterrupted`. Runs with one torch
    thread (``rollout.torch_threads``). ``workers``: processes that learn edges at
    once, each as soon as its start states exist (``learn/parallel.py``; default
    ``$SPECTRL_TRAIN_WORKERS``, else 1); the result is the same for any number."""
    from spectrl_dsl.learn.parallel import default_workers

    workers = default_workers() if workers is None else max(1, int(workers))
    with torch_threads():
        return _train(ir, overrides, seed, progress, completed, edge_method(method), workers)


class EdgeMethod:
    """The part of Algorithm 1 that differs between methods: how an edge's policies are
    learned and how each instance's policy is generated from what was learned.

    :func:`train` calls, once, :meth:`setup` (after the settings, the training
    instances and the environment are known), then per edge :meth:`problem`,
    :meth:`train_edge` (skipped for an edge resumed from a checkpoint) and
    :meth:`instance_params` (the parameters every reachable training instance's policy
    is measured with). Everything else (vertex order, start pools, ``P(u, i)``, the
    measurements, the guards) is the one loop of :func:`_train`.
    """

    name = "genrl"
    #: Whether :meth:`train_edge` returns all it learns in its result (it keeps nothing on
    #: the learner), so edges may be learned in worker processes (``learn/parallel.py``).
    parallel = True

    def setup(self, ir, settings: Mapping[str, object], instances: Mapping[int, Instance],
              env) -> None:
        self.settings = settings
        self.env = env                      # what the edge policies observe
        self.shape = PolicyShape(env.obs_dim, env.action_dim, tuple(settings["hidden"]))
        self.degree = int(settings["degree"])
        self.structure = str(settings["kappa_template"])
        self.layout = None

    @property
    def template(self) -> KappaTemplate:
        """The template a generator unrolls with (any full coefficient matrix unrolls)."""
        return KappaTemplate(self.degree, self.shape.num_params)

    def problem(self, ir, instances, reachable, key, pool, horizon) -> EdgeProblem:
        return _problem(ir, self.env, self.shape, instances, reachable, key, pool, horizon,
                        float(self.settings["safety_penalty"]))

    def train_edge(self, problem: EdgeProblem, key: Key, seed: int, report: Progress) -> EdgeResult:
        return _train_edge(problem, key, self.structure, self.degree, self.settings, seed, report)

    def instance_params(self, result: EdgeResult, instances: Sequence[int]) -> dict[int, torch.Tensor]:
        return _instance_params(self.template, result, instances)


GenRL = EdgeMethod


def edge_method(method: "EdgeMethod | str | None") -> EdgeMethod:
    """An :class:`EdgeMethod` from its name (``genrl``, ``genrl-ir``) or itself."""
    if method is None or method == "genrl":
        return GenRL()
    if isinstance(method, EdgeMethod):
        return method
    if method == "genrl-ir":
        from spectrl_dsl.learn.irgen import IRInformed

        return IRInformed()
    raise ValueError(f"unknown training method {method!r}")


def vertex_levels(order: Sequence[str], graph) -> list[list[str]]:
    """The vertices of ``order`` (canonical, topological) by level: 0 for a vertex without
    predecessors, else one more than its deepest predecessor's; each level in canonical
    order. A level's vertices depend only on the edges into them, from earlier levels."""
    level: dict[str, int] = {}
    for u in order:
        level[u] = 1 + max((level[p] for p in graph.predecessors(u)), default=-1)
    out: list[list[str]] = [[] for _ in range(1 + max(level.values(), default=-1))]
    for u in order:
        out[level[u]].append(u)
    return out


def _train(ir, overrides, seed, progress, completed, method: EdgeMethod,
           workers: int = 1) -> Training:
    start_time = time.perf_counter()
    settings = effective_settings(ir, overrides, seed)
    seed = int(settings["seed"])
    report = progress or (lambda event: None)
    train_ids = tuple(sorted(ir.train.indices()))
    if 0 not in train_ids:
        raise TrainingError(f"the training instances ({ir.train}) must include instance 0, "
                            f"the base task: its base policies are what kappa unrolls")
    instances = _instances(ir, train_ids)
    inst0 = instances[0]
    env = make_task_env(ir, inst0.params)
    method.setup(ir, settings, instances, env)
    horizon = int(settings["horizon"])
    graph = ir.graph
    table = empty_table(graph, ir.initial, ir.finals, train_ids)

    pools: dict[str, dict[int, np.ndarray]] = {}
    pool_size = int(settings["edge_rollouts"])
    init_rows = max(pool_size, 1000)
    for i in train_ids:
        rng = np.random.default_rng(derive_seed(seed, f"init:{i}"))
        inst = instances[i]
        pools.setdefault(ir.initial, {})[i] = env.reset(rng, inst.init, n=init_rows, params=inst.params)

    done: dict[Key, EdgeResult] = dict(completed or {})
    for key, result in done.items():   # a checkpoint of another architecture
        if key not in graph.edges or result.base.shape != (method.shape.num_params,):
            raise TrainingError(f"the checkpoint's edge {edge_id(key)} does not fit this "
                                f"training ({method.name}: {method.shape.num_params} parameters "
                                f"per policy); train again without --resume")
    results: dict[Key, EdgeResult] = {}
    edge_success: dict[Key, dict[int, float]] = {}
    edge_steps: dict[Key, dict[int, float]] = {}
    edge_score: dict[Key, dict[int, float]] = {}
    reached: dict[Key, dict[int, np.ndarray]] = {}
    unreachable: dict[str, tuple[int, ...]] = {}

    trained: dict[Key, EdgeResult] = {}   # this run's, as they finish
    # Guards (a decision tree per branching vertex) are learned once every edge is; with
    # worker processes and a CPU none of them needs, this process imports their learner
    # while it waits for the workers (else the guards import it if a tree is to be fit).
    prefetch = import_learner if any(len(table.out_edges(u)) > 1 for u in table.order) else None
    # A vertex is visited once every edge into it is learned and measured, and its out-edges
    # are learned from then on (learn/parallel.py), whatever else still trains. The waiting
    # edges start, and the records below are kept, in the order of the vertices' levels.
    levels = vertex_levels(table.order, graph)
    visits = [u for level in levels for u in level]
    rank = {key: r for r, key in enumerate(key for u in visits for key in table.out_edges(u))}
    unmeasured = {u: graph.in_degree(u) for u in graph}
    problems: dict[Key, tuple[EdgeProblem, tuple[int, ...]]] = {}

    def visit(u: str) -> list[tuple[Key, EdgeProblem]]:
        """Visit ``u``; its out-edges to learn (a resumed one is measured at once)."""
        reachable = visit_vertex(ir, table, u, train_ids, pools, reached, edge_score,
                                 unreachable, pool_size, horizon)
        jobs = []
        for key in table.out_edges(u):
            problems[key] = (method.problem(ir, instances, reachable, key, pools[u], horizon),
                             reachable)
            jobs.extend(measure(key) if key in done else [(key, problems[key][0])])
        return jobs

    def measure(key: Key) -> list[tuple[Key, EdgeProblem]]:
        """Measure the learned edge ``key`` (each instance of its vertex on its own policy);
        then visit its target if that was the last edge into it."""
        problem, reachable = problems[key]
        result = done[key] if key in done else trained[key]
        results[key] = result
        report(ProgressEvent("start", "measure", edge_id(key), total=1))
        params = method.instance_params(result, reachable)
        rng, _ = _generators(seed, f"measure:{edge_id(key)}")
        estimate = estimate_success(problem, params, result.norm, pool_size, rng)
        edge_success[key] = {i: estimate.success.get(i, 0.0) for i in train_ids}
        edge_steps[key] = {i: estimate.steps.get(i, float(horizon)) for i in train_ids}
        edge_score[key] = {i: _score(edge_success[key][i], edge_steps[key][i], horizon)
                           for i in train_ids}
        reached[key] = estimate.reached
        report(ProgressEvent("end", "measure", edge_id(key),
                             info={"success": dict(edge_success[key])}))
        report(ProgressEvent("end", "edge", edge_id(key),
                             info={"success": dict(edge_success[key]), "dropped": result.dropped}))
        unmeasured[key[1]] -= 1
        return visit(key[1]) if unmeasured[key[1]] == 0 else []

    try:
        first = [job for u in (levels[0] if levels else ()) for job in visit(u)]
        train_edges(method, first, seed, report, workers, trained, idle=prefetch, more=measure,
                    rank=rank.__getitem__)
    except KeyboardInterrupt:
        merged = dict(done)
        merged.update(results)
        merged.update(trained)
        raise TrainingInterrupted(merged) from None
    # the records in the order of the levels (the order they had when levels were learned
    # one after the other), whatever order the edges finished in
    for records, order in ((edge_success, rank), (edge_steps, rank), (edge_score, rank),
                           (unreachable, visits), (table.prob, visits), (table.best_in, visits)):
        kept = [(k, records.pop(k)) for k in order if k in records]
        records.update(kept)

    canonical = [key for u in table.order for key in table.out_edges(u)]
    results = {key: results[key] for key in canonical if key in results}
    report(ProgressEvent("start", "guards", "guards", total=1))
    mode = str(settings["guard_features"])
    edges_of = instance_edges(table)
    features = None
    names = feature_names(ir, mode)
    if mode != "index":
        features = {i: instance_features(ir, instances[i], mode) for i in train_ids}
    datasets = guard_datasets(table, edges_of, features=features,
                              feature_names=names if mode != "index" else None)
    guards = learn_guards(datasets)
    paths = {i: best_path(table, i, edges_of) for i in train_ids}
    report(ProgressEvent("end", "guards", "guards", info={"guards": {u: str(g) for u, g in guards.items()}}))
    return Training(ir=ir, settings=settings, seed=seed, shape=method.shape, template=method.template,
                    edges=results, guards=guards, table=table, edge_success=edge_success, edge_steps=edge_steps,
                    unreachable=unreachable, train_instances=train_ids, feature_mode=mode,
                    feature_names=names, paths=paths, seconds=time.perf_counter() - start_time,
                    method=method.name, layout=method.layout)


#: Weight of the expected time in an edge's score (docs/algorithm.md, "Ties").
TIME_TIE_BREAK = 1e-4


def _score(success: float, steps: float, horizon: int) -> float:
    """``p_i(e)`` as ``P(u, i)`` uses it: the success estimate, less at most
    ``TIME_TIE_BREAK`` for the expected steps to reach (a fraction of the horizon).

    Estimates from ``edge_rollouts`` rollouts move in steps of ``1/edge_rollouts``
    (0.01 by default), far above the tie-break (below 1e-4 per edge), so time only
    decides between paths of equal estimated success: the quicker one, which also
    leaves more of a test episode for the rest of the path.
    """
    if success <= 0:
        return 0.0
    return max(0.0, success * (1.0 - TIME_TIE_BREAK * min(1.0, steps / max(1, horizon))))


def _problem(ir, env, shape, instances, reachable, key, pool, horizon,
             safety_penalty: float) -> EdgeProblem:
    order = tuple(reachable)  # sorted, instance 0 first
    edges = [instances[i].edge(*key) for i in order]
    return EdgeProblem(
        env=env, shape=shape, instances=order,
        target=StackedPred([e.target for e in edges]),
        safety=StackedPred([e.safety for e in edges]),
        row_params=RowParams.from_instances([instances[i].params for i in order]),
        pool=StartPool.from_list([pool[i] for i in order], env.state_dim),
        horizon=horizon, allow_start=key[0] == ir.initial, safety_penalty=safety_penalty)


def _instance_params(template: KappaTemplate, result: EdgeResult, instances: Sequence[int]) -> dict[int, torch.Tensor]:
    unrolled = template.unroll(result.base, result.kappa, list(instances))
    return {i: unrolled.params[0, k] for k, i in enumerate(instances)
            if not bool(unrolled.diverged[0, k])}


def _ars_reporter(report: Progress, phase: str, label: str, total: int):
    report(ProgressEvent("start", phase, label, total=total))

    def callback(record: IterationRecord) -> None:
        report(ProgressEvent("advance", phase, label, total=total,
                             info={"reward": record.reward, "best": record.best_reward, "lr": record.lr,
                                   "max_candidate": record.max_candidate, "sigma_r": record.sigma_r}))
    return callback


def _train_edge(problem: EdgeProblem, key: Key, structure: str, degree: int, settings,
                seed: int, report: Progress, kappa_off: bool = False,
                stop_base: bool = False) -> EdgeResult:
    """An edge's base policy (ARS on instance 0) and kappa coefficients.

    ``structure``: the kappa template (``learn/kappa.py:structured_template``);
    ``kappa_off`` (or a structure that leaves no coordinate free): every instance runs
    the base policy (identity coefficients). A restricted template that leaves a
    training instance at or below ``threshold`` is followed by the full template, and
    the one with the better worst training success is kept (``template_fallback``).
    """
    label = edge_id(key)
    base_config = ars_config(settings, "iterations")
    if stop_base:   # genrl-ir's ir_stop = all
        base_config = replace(base_config, early_stopping=True)
    rollouts = int(settings["train_rollouts"])
    rng, gen = _generators(seed, f"base:{label}")
    theta0 = problem.shape.init_params(gen)
    base_result, norm = train_base_policy(problem, base_config, theta0, rollouts, rng, gen,
                                          _ars_reporter(report, "base", label, base_config.iterations))
    report(ProgressEvent("end", "base", label, info={"best": base_result.best_reward}))
    base = base_result.best_params.to(torch.float32)
    threshold = float(settings["threshold"])
    safety_fallback = None
    if problem.safety_penalty > 0:
        # The penalty can leave instance 0 at a timid optimum that never reaches the
        # target (docs/algorithm.md, "Safety penalty"): then train the base policy once
        # more under DiRL's reward and keep the one whose policy succeeds more often.
        # (On an edge without a safety constraint both rewards are the same: a second
        # try from another seed.)
        mrng, _ = _generators(seed, f"base-check:{label}")
        first = estimate_success(problem, {0: base}, norm, int(settings["edge_rollouts"]), mrng)
        success = first.success.get(0, 0.0)
        if success <= threshold:
            dirl = replace(problem, safety_penalty=0.0)
            rng, gen = _generators(seed, f"base-dirl:{label}")
            again, again_norm = train_base_policy(
                dirl, base_config, theta0, rollouts, rng, gen,
                _ars_reporter(report, "base", f"{label} (DiRL reward)", base_config.iterations))
            second = estimate_success(problem, {0: again.best_params.to(torch.float32)}, again_norm,
                                      int(settings["edge_rollouts"]), mrng)
            safety_fallback = {"penalty_success": success,
                               "dirl_success": second.success.get(0, 0.0)}
            if second.success.get(0, 0.0) > success:
                base_result, norm = again, again_norm
                base = again.best_params.to(torch.float32)
                safety_fallback["kept"] = "dirl"
            else:
                safety_fallback["kept"] = "penalty"
    others = tuple(i for i in problem.instances if i != 0)
    template = None if kappa_off else structured_template(structure, degree, problem.shape)
    fields = dict(key=key, base=base, norm=norm, base_curve=tuple(r.reward for r in base_result.history),
                  base_best=base_result.best_reward, safety_fallback=safety_fallback)
    if template is None or not others:
        return EdgeResult(kappa=KappaTemplate(degree, problem.shape.num_params).identity(),
                          kappa_instances=others, dropped=(), kappa_curve=(), kappa_best=None,
                          template="off" if template is None else template.structure, **fields)
    fit = _fit_kappa(problem, key, template, base, norm, others, settings, seed, report)
    template_fallback = None
    if template.structure != "full":
        worst = _worst_success(problem, key, template, base, norm, fit, others, settings, seed)
        if worst <= threshold:
            full = KappaTemplate(degree, problem.shape.num_params)
            again = _fit_kappa(problem, key, full, base, norm, others, settings, seed, report,
                               label_suffix=" (full template)")
            worst_full = _worst_success(problem, key, full, base, norm, again, others, settings,
                                        seed)
            template_fallback = {"requested": template.structure, "requested_worst": worst,
                                 "full_worst": worst_full}
            if worst_full > worst:
                fit, template = again, full
            template_fallback["kept"] = template.structure
    kappa, trained_on, dropped, dropped_success, kappa_curve, kappa_best = fit
    return EdgeResult(kappa=kappa, kappa_instances=trained_on, dropped=dropped,
                      kappa_curve=kappa_curve, kappa_best=kappa_best,
                      dropped_success=dropped_success, template=template.structure,
                      template_fallback=template_fallback,
                      kappa_noise=float(settings.get("kappa_noise", KAPPA_NOISE_SCALE)), **fields)


def _worst_success(problem, key, template, base, norm, fit, instances, settings, seed) -> float:
    """The lowest success of the generated policies over ``instances`` (every reachable
    training instance but 0: one the pre-processing dropped counts, it is lost too)."""
    kappa = fit[0]
    srng, _ = _generators(seed, f"template-check:{edge_id(key)}:{template.structure}")
    params = _instance_params(template, _partial(key, base, kappa, norm), instances)
    estimate = estimate_success(problem, params, norm, int(settings["edge_rollouts"]), srng)
    return min(estimate.success.get(i, 0.0) for i in instances)


def _fit_kappa(problem, key, template, base, norm, others, settings, seed, report,
               label_suffix: str = ""):
    """Kappa by ARS with the paper's pre-processing (drop instances that stay infeasible,
    fit again); ``(kappa, trained_on, dropped, dropped_success, curve, best)``."""
    label = edge_id(key)
    k_config = kappa_config(settings)
    rollouts = int(settings["train_rollouts"])
    kappa = template.identity()
    kappa_curve: tuple[float, ...] = ()
    kappa_best = None
    dropped: tuple[int, ...] = ()
    dropped_success: dict[int, float] = {}
    trained_on = tuple(others)
    feasibility = float(settings["feasibility"])
    threshold = float(settings["threshold"])
    temperature = float(settings["temperature"])
    tag = "" if template.structure == "full" or not label_suffix else f":{template.structure}"
    for attempt in range(2):
        krng, kgen = _generators(seed, f"kappa{attempt}{tag}:{label}")
        callback = _ars_reporter(report, "kappa",
                                 (label if attempt == 0 else f"{label} (again)") + label_suffix,
                                 k_config.iterations)
        k_result = train_kappa(problem, template, base, norm, trained_on, k_config, rollouts,
                               temperature, krng, kgen,
                               kappa0=None if attempt == 0 else kappa, callback=callback,
                               regularization=KAPPA_REGULARIZATION)
        report(ProgressEvent("end", "kappa", label, info={"best": k_result.best_reward}))
        kappa = template.reshape(k_result.best_params.to(torch.float32))
        kappa_curve += tuple(r.reward for r in k_result.history)
        kappa_best = k_result.best_reward
        if attempt == 1:
            break
        # Pre-processing: drop instances whose generated policy stays infeasible.
        srng, _ = _generators(seed, f"feasible{tag}:{label}")
        params = _instance_params(template, _partial(key, base, kappa, norm), trained_on)
        estimate = estimate_success(problem, params, norm, int(settings["edge_rollouts"]), srng)
        bad = tuple(i for i in trained_on if estimate.success.get(i, 0.0) < feasibility)
        # An instance that is feasible but not yet passing (the penalty slows the
        # fit) gets the second run too, on the same instances, from the kappa found.
        weak = tuple(i for i in trained_on if estimate.success.get(i, 0.0) <= threshold)
        if not bad and not weak:
            break
        if not bad:
            continue
        dropped = bad
        dropped_success = {i: estimate.success.get(i, 0.0) for i in bad}
        trained_on = tuple(i for i in trained_on if i not in bad)
        if not trained_on:
            break
    return kappa, trained_on, dropped, dropped_success, kappa_curve, kappa_best


def _partial(key, base, kappa, norm) -> EdgeResult:
    return EdgeResult(key=key, base=base, kappa=kappa, norm=norm, kappa_instances=(), dropped=(),
                      base_curve=(), kappa_curve=(), base_best=0.0, kappa_best=None)
