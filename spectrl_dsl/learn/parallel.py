"""The edges of Algorithm 1, trained in worker processes as soon as their start states exist.

    train_edges(method, jobs, seed, report, workers, finished, more=more, rank=rank)

Algorithm 1 (``learn/genrl.py``) learns an edge from the start states at its source
vertex, and those come only from the edges into that vertex: once they are all learned
and measured, the vertex is visited and its out-edges can be learned, whatever else is
still training. ``more(key)``, called in this process as each edge's result arrives, does
that (measure the edge, visit the vertex it completes) and returns the edges that can start
now; on choice, ``v1->v3`` starts as soon as ``v0->v1`` is measured, while ``v0->v2`` still
trains. An edge's result depends only on the seed, the settings and its start states
(``genrl``'s determinism), never on what else runs or when, so the artifact is the same for
any number of workers (``tests/learn/test_parallel.py`` compares the bytes).

Workers are forked (they inherit the problems: start pools, stacked predicates, the
method), one process per edge (``spectrl_dsl/pool.py``, a fresh pool), at most ``workers``
at a time, the waiting edges started in ``rank`` order (an edge that would run alone, as
on a chain, is trained here); each sends its progress events and finally its pickled
:class:`~spectrl_dsl.learn.training.EdgeResult` through the pool's queue, which this
process reads, forwarding the events to ``report`` (progress bars, ``--log-dir``) as they
come. A worker ignores Ctrl-C (the terminal sends it to the whole process group; this
process handles it) and dies quietly on SIGTERM: on an interrupt here, the running workers
are terminated, ``finished`` holds the edges done so far (they go into the checkpoint),
and the interrupt goes on. An error in a worker, or in ``more``, is raised here.

Only methods whose ``train_edge`` returns everything it learns in the result
(``EdgeMethod.parallel``) are run this way; the others (the baselines keep per-edge
records on the learner object) are trained one edge after the other in this process, in
``rank`` order, as with one worker.
"""

from __future__ import annotations

from collections.abc import Callable, MutableMapping, Sequence

from spectrl_dsl.learn.training import TrainingError, edge_id
from spectrl_dsl.pool import Pool, WorkerDied, can_fork, default_workers, emit, usable_cpus

__all__ = ["train_edges", "default_workers", "usable_cpus"]


def train_edges(method, jobs: Sequence[tuple], seed: int, report: Callable, workers: int,
                finished: MutableMapping, idle: Callable[[], None] | None = None,
                more: Callable[[object], Sequence[tuple]] | None = None,
                rank: Callable[[object], int] | None = None) -> None:
    """Train ``jobs`` (``(key, problem)`` pairs) with ``method``, storing each result in
    ``finished[key]``, and then the jobs that ``more(key)`` returns after each one (see
    the module docstring); the waiting jobs go first by ``rank(key)`` (default: as given).
    In up to ``workers`` processes when the method allows it, else here, one after the other.

    ``idle``: work this process may do once the first workers have started (it would
    otherwise only wait), e.g. an import it may need later; it runs in this thread, before
    any result is read, and never in the workers, and only where fewer workers run than
    there are CPUs: beside as many workers, it would take their time (choice: scikit-learn's
    import, 1.1-1.4 s of CPU, made the run 0.4-1.1 s longer; its guard needs no tree)."""
    more = more or (lambda key: ())
    waiting = list(jobs)
    if int(workers) <= 1 or not getattr(method, "parallel", False) or not can_fork():
        while waiting:
            _train_here(method, _next(waiting, rank), seed, report, finished, more, waiting)
        return
    _run(method, waiting, seed, report, int(workers), finished, idle, more, rank)


def _next(waiting: list, rank) -> tuple:
    """The first waiting job by ``rank`` (removed from ``waiting``)."""
    if rank is not None:
        waiting.sort(key=lambda job: rank(job[0]))
    return waiting.pop(0)


def _train_here(method, job, seed, report, finished, more, waiting) -> None:
    """Train ``job`` in this process; what it lets start goes to ``waiting``."""
    key, problem = job
    finished[key] = method.train_edge(problem, key, seed, report)
    waiting.extend(more(key))


def _run(method, waiting, seed, report, workers, finished, idle, more, rank) -> None:
    keys: dict[int, object] = {}   # the pool's task -> its edge
    with Pool(workers, fresh=True) as pool:
        while waiting or pool.running:
            if len(waiting) == 1 and not pool.running:   # alone: nothing could start beside it
                _train_here(method, waiting.pop(), seed, report, finished, more, waiting)
                continue
            while waiting and pool.running < workers:
                key, problem = _next(waiting, rank)
                keys[pool.submit(_work, method, key, problem, seed)] = key
            if idle is not None:   # once, and only on a CPU no worker needs
                idle, prepare = None, idle
                if pool.running < usable_cpus():
                    prepare()
            try:
                kind, task, payload = pool.get()
            except WorkerDied as died:
                raise TrainingError(f"the worker process training edge {edge_id(keys[died.task])} "
                                    f"died (exit code {died.exitcode}; out of memory?)") from None
            if kind == "event":
                report(payload)
            else:
                finished[keys[task]] = payload
                waiting.extend(more(keys[task]))


def _work(method, key, problem, seed: int):
    """A forked worker's edge, on one torch thread; its events go to this process."""
    from spectrl_dsl.learn.rollout import torch_threads

    with torch_threads():
        return method.train_edge(problem, key, seed, emit)
