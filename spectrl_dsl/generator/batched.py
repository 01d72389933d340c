"""Batched evaluation: the path policies of many instances rolled out together.

``PolicyGenerator.evaluate(i)`` rolls out one instance at a time: ``R`` rows (the
evaluation's rollouts, 1000 by default) through ``T`` steps (``test_horizon``), so each
step's numpy and torch calls see 1000 rows and their fixed costs dominate.
:func:`evaluate_batch` groups the instances asked for by their path (the guards' choice:
the same sequence of edges), and rolls out up to ``chunk_rows`` rows of one group at once
(and ``CHUNK_BYTES`` of states), ``K`` instances, ``B = K * R`` rows; row ``b`` belongs to
instance ``b // R`` of the chunk, which selects

* its edge policies (per edge and instance: the same vector repeated where kappa is off,
  each multiplied with its own instance's rows, as in the one-by-one path);
* its observation inputs and environment parameters (per-row arrays where they differ);
* its switching targets (``learn.rollout.StackedPred``).

A chunk is one call of ``learn.rollout.rollout_path`` with ``instances = K`` (the one-by-one
path is the same function with ``K = 1``).

Random streams: instance ``i`` keeps its own generator, seeded as in the one-by-one path
(``evaluation.eval_seed(seed, i)``): its start states, then all its dynamics noise in one call
(``env.step_noise``, ``(T, R, ...)``), which the chunk's steps read row by row. The one-by-one
path draws the same way (``InstancePolicy.rollout``), so an instance's states, success and
verdict do not depend on which other instances share its batch;
``tests/generator/test_batched.py`` checks batched against one-by-one, bit for bit.  An
environment without ``step_noise`` (a gymnasium adapter) is evaluated one by one.

Success is judged per instance by the path monitor, as in the one-by-one path
(``generator/evaluation.py:path_successes``). Blocks of instances are spread over forked
worker processes by ``spectrl_dsl/pool.py`` (:func:`evaluate_many`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.envs.reach import out_of_reach
from spectrl_dsl.generator.evaluation import Evaluation, UnrollDiverged, eval_seed, path_successes
from spectrl_dsl.learn.rollout import rollout_path, torch_threads
from spectrl_dsl.pool import Pool, can_fork, usable_cpus

__all__ = ["evaluate_batch", "evaluate_many", "eval_workers", "can_batch", "CHUNK_ROWS",
           "BLOCK"]

#: Rows (instances x rollouts) rolled out together at most: with car2d's 2-D states, 61 steps
#: and a (30, 30) policy about 60 MB of arrays per chunk.
CHUNK_ROWS = 32_000
#: ... and at most this many bytes of states and drawn noise per chunk (a chunk holds its
#: whole trajectories; car2d's 32,000 rows of 61 steps fit): acrobot's 501 steps of 4-D
#: states fit 4,000 rows.  Measured on acrobot, 16 instances x 1000 rollouts: chunks of
#: 4,000 rows 6.5-8.2 s, one of 16,000 rows 11.0 s.  Memory the process has not touched
#: yet is expensive (73 MB/s on the 2-core VM we measure on) and a big chunk is all new.
CHUNK_BYTES = 64 * 2**20


@dataclass
class _Job:
    """One instance, ready to roll out."""

    index: int
    path: tuple[str, ...]
    keys: tuple[tuple[str, str], ...]
    instance: object
    train: bool
    params: torch.Tensor          # (L, P)
    mean: np.ndarray              # (L, obs_dim)
    std: np.ndarray
    dyn_params: dict              # what the dynamics (and observe, without a layout) get
    edge_params: list | None      # per edge, what its policy observes with (genrl-ir)
    starts: np.ndarray            # (R, state_dim)
    noise: np.ndarray | None      # (T, R, ...)
    rng: np.random.Generator


def evaluate_batch(generator, indices: Sequence[int], rollouts: int | None = None,
                   seed: int | None = None, horizon: int | None = None,
                   threshold: float | None = None, chunk_rows: int = CHUNK_ROWS,
                   states_out: dict | None = None, bound: bool = True) -> list:
    """``[generator.evaluate(i, rollouts, seed, horizon, threshold, bound) for i in
    indices]``, computed in batches (see the module docstring); the same results.
    ``bound``: instances no start state can reach are decided without rollouts
    (``envs/reach.py``).  ``states_out`` (tests): filled with each rolled-out
    instance's states ``(R, T + 1, state_dim)``."""
    if not can_batch(generator):  # not a built-in environment: one by one
        extra = {k: v for k, v in (("horizon", horizon), ("threshold", threshold))
                 if v is not None}
        if not bound:   # (only then: a stand-in generator may not know the argument)
            extra["bound"] = False
        return [generator.evaluate(i, rollouts, seed, **extra) for i in indices]
    rollouts = int(rollouts or generator.settings["rollouts"])
    threshold = float(generator.settings["threshold"] if threshold is None else threshold)
    horizon = int(horizon or generator.settings["test_horizon"])
    env = generator.env

    results: dict[int, Evaluation] = {}
    groups: dict[tuple, list[_Job]] = {}
    for i in indices:
        i = int(i)
        if i in results:
            continue
        train = i in generator.train_instances
        try:
            path = generator.path(i)
            keys = tuple(zip(path[:-1], path[1:]))
            inst = generator.instance(i)
            params = torch.stack([generator.edge_params(k, i) for k in keys])
        except SpecError as err:
            message = err.diagnostics[0].message if getattr(err, "diagnostics", None) else str(err)
            results[i] = Evaluation(i, (), 0.0, 0, False, train, error=message)
            continue
        except UnrollDiverged:
            results[i] = Evaluation(i, path, 0.0, rollouts, False, train)
            continue
        rng = np.random.default_rng(eval_seed(seed, i))
        starts = env.reset(rng, inst.init, n=rollouts, params=inst.params)
        if bound and out_of_reach(env, starts, [inst.edge(*k).target for k in keys],
                                  inst.params, horizon):
            results[i] = Evaluation(i, path, 0.0, rollouts, False, train, out_of_reach=True)
            continue
        noise = env.step_noise(rng, rollouts, horizon, inst.params)
        job = _Job(
            index=i, path=path, keys=keys, instance=inst, train=train, params=params,
            mean=torch.stack([generator.edges[k].mean for k in keys]).numpy(),
            std=torch.stack([generator.edges[k].std for k in keys]).numpy(),
            dyn_params=generator.policy_params(i),
            edge_params=([generator.policy_params(i, k) for k in keys]
                         if generator.layout is not None else None),
            starts=starts, noise=noise, rng=rng)
        groups.setdefault(keys, []).append(job)
        per_chunk = _chunk_instances(job, rollouts, horizon, chunk_rows)
        if len(groups[keys]) >= per_chunk:  # bound the jobs held in memory
            _run_chunk(generator, groups.pop(keys), rollouts, horizon, threshold, results,
                       states_out)
    for jobs in groups.values():
        per_chunk = _chunk_instances(jobs[0], rollouts, horizon, chunk_rows)
        for start in range(0, len(jobs), per_chunk):
            _run_chunk(generator, jobs[start:start + per_chunk], rollouts, horizon, threshold,
                       results, states_out)
    return [results[int(i)] for i in indices]


def _chunk_instances(job: _Job, rollouts: int, horizon: int, chunk_rows: int) -> int:
    """Instances per chunk: at most ``chunk_rows`` rows and ``CHUNK_BYTES`` of states
    ``(T + 1, rows, state_dim)`` and noise; at least one."""
    noise = 0 if job.noise is None else job.noise[0].size // rollouts
    row_bytes = 8 * ((horizon + 1) * job.starts.shape[-1] + horizon * noise)
    return max(1, min(chunk_rows, CHUNK_BYTES // row_bytes) // rollouts)


def can_batch(generator) -> bool:
    """Whether :func:`evaluate_batch` batches ``generator``'s instances (its environment
    draws its dynamics noise with ``step_noise``); else it evaluates them one by one."""
    return hasattr(getattr(generator, "env", None), "step_noise") and \
        hasattr(generator, "edge_params")


def _merged(dicts: Sequence[dict], n: int) -> dict:
    """Per-instance parameter mappings (same names) -> per-row values: a scalar where every
    instance has the same, else ``(K * n,)`` with each instance's value repeated ``n`` times."""
    out = {}
    for name in dicts[0]:
        values = [d[name] for d in dicts]
        first = values[0]
        if all(v == first for v in values):
            out[name] = first
        else:
            out[name] = np.repeat(np.asarray(values, dtype=np.float64), n)
    return out


def _run_chunk(generator, jobs: list[_Job], n: int, horizon: int, threshold: float,
               results: dict, states_out: dict | None = None) -> None:
    env = generator.policy_env()
    shape = generator.shape
    K, L = len(jobs), len(jobs[0].keys)
    dyn = _merged([j.dyn_params for j in jobs], n) or None
    per_edge = None
    if jobs[0].edge_params is not None:
        per_edge = [_merged([j.edge_params[z] for j in jobs], n) for z in range(L)]
    # (L * K, P): edge z of instance k at z * K + k.  One policy per instance and edge even
    # where every instance has the same (kappa off): each is evaluated on its instance's R
    # rows, matrices of the shapes the one-by-one path multiplies (BLAS picks its kernels
    # by size, so a product over all K * R rows at once can round differently).
    shared = all(torch.equal(j.params, jobs[0].params) and np.array_equal(j.mean, jobs[0].mean)
                 and np.array_equal(j.std, jobs[0].std) for j in jobs)
    if shared:
        params = jobs[0].params.unsqueeze(1).expand(L, K, -1).reshape(L * K, -1)
        mean = np.repeat(jobs[0].mean, K, axis=0)
        std = np.repeat(jobs[0].std, K, axis=0)
    else:
        params = torch.stack([j.params for j in jobs], dim=1).reshape(L * K, -1)
        mean = np.stack([j.mean for j in jobs], axis=1).reshape(L * K, -1)
        std = np.stack([j.std for j in jobs], axis=1).reshape(L * K, -1)
    targets = [[j.instance.edge(*j.keys[z]).target for j in jobs] for z in range(L)]
    noise = None
    drawn = [j.noise for j in jobs if j.noise is not None]
    if drawn:  # (T, B, ...); an instance without noise reads zeros
        noise = np.concatenate([j.noise if j.noise is not None else np.zeros_like(drawn[0])
                                for j in jobs], axis=1)
    starts = np.concatenate([j.starts for j in jobs])
    with torch_threads():
        rolled = rollout_path(env, shape, params.reshape(L, K, -1), targets, starts, dyn, horizon,
                              jobs[0].rng, mean.reshape(L, K, -1), std.reshape(L, K, -1),
                              edge_params=per_edge, noise=noise, instances=K)
    for k, job in enumerate(jobs):
        mine = rolled.rows(k * n, (k + 1) * n)
        if states_out is not None:
            states_out[job.index] = mine
        p = float(path_successes(generator.env, job.instance, job.keys, job.path[-1], mine).mean())
        results[job.index] = Evaluation(job.index, job.path, p, n, p > threshold, job.train)


# --------------------------------------------------------------------------- worker processes

#: Instances per block handed to a worker process.
BLOCK = 64

_WORKER_GENERATOR = None  # the generator, inherited by forked workers


def _worker_block(task):
    """A forked worker's block, on one torch thread from its first operation on: a worker
    that opened an OpenMP parallel region hung for good when this process had opened one
    before the fork (GNU OpenMP's thread team does not survive it; an open range's first
    blocks are evaluated here, at the default thread count)."""
    indices, rollouts, seed, horizon, threshold, chunk_rows, bound = task
    with torch_threads():
        return evaluate_batch(_WORKER_GENERATOR, indices, rollouts, seed, horizon, threshold,
                              chunk_rows, bound=bound)


def eval_workers(workers: int | None) -> int:
    """Evaluation processes: ``workers``, else ``$SPECTRL_EVAL_WORKERS``, else one per
    usable CPU; one inside a daemonic pool worker (it may not fork)."""
    if workers is not None:
        return max(1, int(workers))
    if not can_fork():
        return 1
    return int(os.environ.get("SPECTRL_EVAL_WORKERS") or 0) or usable_cpus()


def evaluate_many(generator, indices: Sequence[int], rollouts: int | None = None,
                  seed: int | None = None, horizon: int | None = None,
                  threshold: float | None = None, chunk_rows: int = CHUNK_ROWS,
                  workers: int | None = None, bound: bool = True,
                  block: int = BLOCK) -> Iterator:
    """:func:`evaluate_batch` of ``indices``, yielded in order, spread over ``workers``
    processes (:func:`eval_workers`) when there are at least two blocks of ``block``
    instances; each worker evaluates whole blocks in increasing index order (so kappa
    unrolls forward).  The results do not depend on the number of workers: every
    instance has its own random stream.  Closing the iterator early stops the workers."""
    indices = [int(i) for i in indices]
    block = max(1, int(block))
    blocks = [indices[k:k + block] for k in range(0, len(indices), block)]
    workers = eval_workers(workers)
    if not can_batch(generator):
        workers = 1
    workers = max(1, min(int(workers), len(blocks)))
    if workers == 1 or not can_fork():
        for block in blocks:
            yield from evaluate_batch(generator, block, rollouts, seed, horizon, threshold,
                                      chunk_rows, bound=bound)
        return
    global _WORKER_GENERATOR
    _WORKER_GENERATOR = generator   # set before the workers are forked: they inherit it
    try:
        tasks = [((b, rollouts, seed, horizon, threshold, chunk_rows, bound),) for b in blocks]
        with Pool(workers) as pool:
            for results in pool.imap(_worker_block, tasks):
                yield from results
    finally:
        _WORKER_GENERATOR = None
