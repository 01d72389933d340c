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
3. for every out-edge ``e``: its policies learned by the method (``learn/methods/``:
   ``genrl``, the paper's, learns the base policy by ARS on instance 0 and the kappa
   coefficients by ARS with the softmin over the other reachable training instances,
   ``learn/methods/genrl.py``); then every reachable instance's own policy is
   rolled out ``edge_rollouts`` times from its pool: its success ``p_i(e)`` and
   the states where it reached ``e``'s target.

Phase 2 (Algorithm 2): ``D_e`` by the backward traversal, a dataset and a
decision-tree guard per branching vertex, on the index ``i`` or the
environment inputs (``learn/features.py``).

The method is a plug-in (``learn/methods/``, one module per method, found through the
registry ``learn.methods.REGISTRY``; the protocol is
:class:`~spectrl_dsl.learn.methods.protocol.EdgeMethod`); this module is the one loop.

Determinism: every random choice comes from generators seeded by
:func:`derive_seed` from the run seed and a name (the edge ``v0->v1``, the
start pool of instance ``i``), so an edge's result depends only on the seed,
the settings and its start states. Resuming with ``completed`` (the
:class:`EdgeResult` of finished edges, e.g. from a checkpoint) skips their
training and replays the measurements, and ``partial`` (the ARS runs of edges in
progress, ``learn.ars.ARSState`` s) continues those edges from their last iteration,
which gives the same result as an uninterrupted run. A ``KeyboardInterrupt`` (Ctrl-C, or
raised by the progress callback) becomes :class:`TrainingInterrupted` carrying the
finished edges and, for a method that keeps checkpoints, the edges in progress.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np

from spectrl_dsl.ir.instantiate import Instance, instantiate
from spectrl_dsl.ir.terms import pred_str
from spectrl_dsl.learn import methods
from spectrl_dsl.learn.ars import Journal
from spectrl_dsl.learn.edges import EdgeProblem, estimate_success
from spectrl_dsl.learn.features import feature_names, instance_features
from spectrl_dsl.learn.guards import import_learner, learn_guards
from spectrl_dsl.learn.methods.genrl import (KAPPA_NOISE_SCALE, KAPPA_RATE_SCALE,  # noqa: F401
                                             KAPPA_REGULARIZATION, GenRL, kappa_config)
from spectrl_dsl.learn.methods.protocol import EdgeMethod, ars_config, generators  # noqa: F401
from spectrl_dsl.learn.parallel import default_workers, train_edges
from spectrl_dsl.learn.paths import (best_path, empty_table, guard_datasets, instance_edges,
                                     vertex_probabilities)
from spectrl_dsl.learn.rollout import torch_threads
from spectrl_dsl.learn.settings import SettingError, effective_settings, parse_override
from spectrl_dsl.learn.task_env import make_task_env
from spectrl_dsl.learn.training import (EdgeResult, Key, Progress, ProgressEvent,  # noqa: F401
                                        Training, TrainingError, TrainingInterrupted,
                                        derive_seed, edge_id)

__all__ = [
    "TrainingError",
    "TrainingInterrupted",
    "SettingError",
    "ProgressEvent",
    "EdgeResult",
    "Training",
    "EdgeMethod",
    "GenRL",
    "derive_seed",
    "edge_id",
    "edge_method",
    "effective_settings",
    "parse_override",
    "train",
    "vertex_levels",
]


def _instances(ir, indices: Sequence[int]) -> dict[int, Instance]:
    return {i: instantiate(ir, i) for i in indices}


def _edge_span(ir, key: Key) -> str:
    edge = ir.edge(*key)
    span = getattr(edge, "span", None)
    where = f"{ir.filename}:{span}" if span is not None and getattr(span, "line", 0) > 0 else ir.filename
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
          method: EdgeMethod | str | None = None, workers: int | None = None,
          partial: Mapping[Key, Sequence] | None = None) -> Training:
    """Algorithm 1 (see the module docstring) with ``method`` learning the edges
    (a name of ``learn.methods.REGISTRY``, default ``genrl``, or an
    :class:`EdgeMethod`; :func:`edge_method`).
    Raises :class:`TrainingError` or :class:`TrainingInterrupted`. Runs with one torch
    thread (``rollout.torch_threads``). ``workers``: processes that learn edges at
    once, each as soon as its start states exist (``learn/parallel.py``; default
    ``$SPECTRL_TRAIN_WORKERS``, else 1); the result is the same for any number.
    ``partial``: per edge in progress, its ARS runs (``learn.ars.ARSState``, in order)."""
    workers = default_workers() if workers is None else max(1, int(workers))
    with torch_threads():
        return _train(ir, overrides, seed, progress, completed, edge_method(method), workers,
                      partial)


def edge_method(method: EdgeMethod | str | None) -> EdgeMethod:
    """An :class:`EdgeMethod` from its name (``learn.methods.REGISTRY``; None: ``genrl``)
    or itself."""
    if isinstance(method, EdgeMethod):
        return method
    return methods.create("genrl" if method is None else method)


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
           workers: int = 1, partial=None) -> Training:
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
    for text in getattr(method.layout, "narrowed", ()):   # said before any edge trains
        report(ProgressEvent("warning", "setup", text))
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
    for key in partial or {}:
        if key not in graph.edges or key in done:
            raise TrainingError(f"the checkpoint's edge {edge_id(key)} in progress does not fit "
                                f"this training; train again without --resume")
    # per edge, its ARS runs' states (learn/ars.py), for a method that keeps checkpoints
    keeps = getattr(methods.REGISTRY.get(method.name), "checkpoints", False)
    journals = ({key: Journal(runs, label=edge_id(key)) for key, runs in (partial or {}).items()}
                if keeps else None)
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
        rng, _ = generators(seed, f"measure:{edge_id(key)}")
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
                    rank=rank.__getitem__, journals=journals)
    except KeyboardInterrupt:
        merged = dict(done)
        merged.update(results)
        merged.update(trained)
        unfinished = {key: list(journal.runs) for key, journal in (journals or {}).items()
                      if key not in merged and journal.runs}
        raise TrainingInterrupted(merged, unfinished) from None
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
                    method=method.name, layout=method.layout, policy_input=method.policy_input)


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
