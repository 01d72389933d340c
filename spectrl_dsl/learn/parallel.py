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
method), one process per edge, at most ``workers`` at a time, the waiting edges started
in ``rank`` order (an edge that would run alone, as on a chain, is trained here); each
sends its progress events and finally its pickled
:class:`~spectrl_dsl.learn.genrl.EdgeResult` through one queue, which this process reads,
forwarding the events to ``report`` (progress bars, ``--log-dir``) as they come. A worker
ignores Ctrl-C (the terminal sends it to the whole process group; this process handles it)
and dies quietly on SIGTERM: on an interrupt here, the running workers are terminated,
``finished`` holds the edges done so far (they go into the checkpoint), and the interrupt
goes on. An error in a worker, or in ``more``, is raised here.

Only methods whose ``train_edge`` returns everything it learns in the result
(``EdgeMethod.parallel``) are run this way; the others (the baselines keep per-edge
records on the learner object) are trained one edge after the other in this process, in
``rank`` order, as with one worker.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import queue as queue_module
from collections.abc import Callable, MutableMapping, Sequence

__all__ = ["train_edges", "default_workers", "usable_cpus"]

#: How often (seconds) a wait for a worker's message also checks that the workers live.
_POLL = 0.5

_STATE: dict = {}   # what forked workers inherit: the method, the jobs, the seed, the queue


def default_workers(otherwise: int = 1) -> int:
    """``$SPECTRL_TRAIN_WORKERS``, else ``otherwise`` (1: the library trains in this
    process; the CLI passes one worker per usable CPU)."""
    value = os.environ.get("SPECTRL_TRAIN_WORKERS", "").strip()
    return max(1, int(value)) if value.isdigit() else otherwise


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity), the default number of workers."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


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
    if (int(workers) <= 1 or not getattr(method, "parallel", False)
            or "fork" not in multiprocessing.get_all_start_methods()
            or multiprocessing.current_process().daemon):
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
    from spectrl_dsl import interrupts

    ctx = multiprocessing.get_context("fork")
    messages = ctx.Queue()
    jobs: list = []   # every job started, by index (a forked worker finds its own here)
    _STATE.update(method=method, jobs=jobs, seed=seed, queue=messages)
    running: dict[int, multiprocessing.Process] = {}
    try:
        while waiting or running:
            if len(waiting) == 1 and not running:   # alone: nothing could start beside it
                _train_here(method, waiting.pop(), seed, report, finished, more, waiting)
                continue
            while waiting and len(running) < workers:
                jobs.append(_next(waiting, rank))
                index = len(jobs) - 1
                process = ctx.Process(target=_work, args=(index,), daemon=True)
                with interrupts.forking():
                    process.start()
                    running[index] = process
            if idle is not None:   # once, and only on a CPU no worker needs
                idle, prepare = None, idle
                if len(running) < usable_cpus():
                    prepare()
            try:
                kind, index, payload = messages.get(timeout=_POLL)
            except queue_module.Empty:
                _check_alive(running, jobs)
                continue
            if kind == "event":
                report(payload)
            elif kind == "done":
                key = jobs[index][0]
                finished[key] = pickle.loads(payload)
                running.pop(index).join()
                waiting.extend(more(key))
            else:  # "error": the worker's exception (or its text, if it does not pickle)
                running.pop(index).join()
                raise payload if isinstance(payload, BaseException) else RuntimeError(payload)
    finally:
        for process in running.values():
            if process.is_alive():
                process.terminate()
        for process in running.values():
            process.join()
        messages.close()
        _STATE.clear()


def _check_alive(running: dict, jobs) -> None:
    for index, process in running.items():
        if process.exitcode is not None and process.exitcode != 0:
            from spectrl_dsl.learn.genrl import TrainingError, edge_id

            raise TrainingError(f"the worker process training edge {edge_id(jobs[index][0])} "
                                f"died (exit code {process.exitcode}; out of memory?)")


def _work(index: int) -> None:
    """A forked worker: train job ``index``, send its events and then its result."""
    from spectrl_dsl import interrupts
    from spectrl_dsl.learn.rollout import torch_threads

    interrupts.worker()
    messages = _STATE["queue"]
    key, problem = _STATE["jobs"][index]

    def report(event) -> None:
        messages.put(("event", index, event))

    try:
        with torch_threads():
            result = _STATE["method"].train_edge(problem, key, _STATE["seed"], report)
        messages.put(("done", index, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)))
    except BaseException as err:  # sent to the parent, which raises it
        try:
            pickle.dumps(err)
            messages.put(("error", index, err))
        except Exception:
            messages.put(("error", index, f"{type(err).__name__}: {err}"))
    messages.close()
    messages.join_thread()
