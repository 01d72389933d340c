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

With ``journals`` (a method that keeps checkpoints), each edge's ARS runs record their
state in its :class:`~spectrl_dsl.learn.ars.Journal` after every iteration (in memory: no
I/O, no message). Before the running workers are terminated on an interrupt, each is
asked for its journal (SIGUSR1: it stops where it is and sends it, or its result if it
just finished; ``COLLECT_WAIT`` seconds at most), so the checkpoint holds every edge in
progress up to its last finished iteration; an edge trained here keeps its journal here.
A journal built from a checkpoint makes the edge's runs continue from it. Such a worker
answers SIGTERM the same way (a batch scheduler's time limit signals every process of the
job); the workers still running when the interrupt's answers are in, or after an error,
are killed.

Only methods whose ``train_edge`` returns everything it learns in the result
(``EdgeMethod.parallel``) are run this way; the others (the baselines keep per-edge
records on the learner object) are trained one edge after the other in this process, in
``rank`` order, as with one worker.
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, MutableMapping, Sequence

from spectrl_dsl.learn.ars import Journal, recording
from spectrl_dsl.learn.training import TrainingError, edge_id
from spectrl_dsl.pool import Pool, WorkerDied, can_fork, default_workers, emit, usable_cpus

__all__ = ["train_edges", "default_workers", "usable_cpus", "COLLECT_WAIT"]

#: Seconds an interrupt waits for the running workers' journals (each answers within an
#: ARS step or so; one that does not is terminated, its edge kept as its last checkpoint had it).
COLLECT_WAIT = 20.0

#: The signal that asks a worker for its journal (``_work``).
_ASK = getattr(signal, "SIGUSR1", None)


def train_edges(method, jobs: Sequence[tuple], seed: int, report: Callable, workers: int,
                finished: MutableMapping, idle: Callable[[], None] | None = None,
                more: Callable[[object], Sequence[tuple]] | None = None,
                rank: Callable[[object], int] | None = None,
                journals: MutableMapping | None = None) -> None:
    """Train ``jobs`` (``(key, problem)`` pairs) with ``method``, storing each result in
    ``finished[key]``, and then the jobs that ``more(key)`` returns after each one (see
    the module docstring); the waiting jobs go first by ``rank(key)`` (default: as given).
    In up to ``workers`` processes when the method allows it, else here, one after the other.

    ``idle``: work this process may do once the first workers have started (it would
    otherwise only wait), e.g. an import it may need later; it runs in this thread, before
    any result is read, and never in the workers, and only where fewer workers run than
    there are CPUs: beside as many workers, it would take their time (choice: scikit-learn's
    import, 1.1-1.4 s of CPU, made the run 0.4-1.1 s longer; its guard needs no tree).

    ``journals``: ``key -> ars.Journal`` (one is made for an edge that has none), where
    each edge's ARS runs record their state, up to date after an interrupt (module
    docstring); None: none kept."""
    more = more or (lambda key: ())
    waiting = list(jobs)
    if int(workers) <= 1 or not getattr(method, "parallel", False) or not can_fork():
        while waiting:
            _train_here(method, _next(waiting, rank), seed, report, finished, more, waiting,
                        journals)
        return
    _run(method, waiting, seed, report, int(workers), finished, idle, more, rank, journals)


def _journal(journals: MutableMapping | None, key) -> Journal | None:
    if journals is None:
        return None
    if key not in journals:
        journals[key] = Journal(label=edge_id(key))
    return journals[key]


def _next(waiting: list, rank) -> tuple:
    """The first waiting job by ``rank`` (removed from ``waiting``)."""
    if rank is not None:
        waiting.sort(key=lambda job: rank(job[0]))
    return waiting.pop(0)


def _train_here(method, job, seed, report, finished, more, waiting, journals) -> None:
    """Train ``job`` in this process; what it lets start goes to ``waiting``."""
    key, problem = job
    with recording(_journal(journals, key)):
        finished[key] = method.train_edge(problem, key, seed, report)
    waiting.extend(more(key))


def _run(method, waiting, seed, report, workers, finished, idle, more, rank, journals) -> None:
    keys: dict[int, object] = {}   # the pool's task -> its edge
    ask = _ASK if journals is not None and hasattr(signal, "pthread_sigmask") else None
    with Pool(workers, fresh=True) as pool:
        try:
            while waiting or pool.running:
                if len(waiting) == 1 and not pool.running:   # alone: nothing could start beside it
                    _train_here(method, waiting.pop(), seed, report, finished, more, waiting,
                                journals)
                    continue
                while waiting and pool.running < workers:
                    key, problem = _next(waiting, rank)
                    # the worker lets the question through once it can answer it (_work)
                    with _blocked(ask):
                        keys[pool.submit(_work, method, key, problem, seed,
                                         _journal(journals, key), ask)] = key
                if idle is not None:   # once, and only on a CPU no worker needs
                    idle, prepare = None, idle
                    if pool.running < usable_cpus():
                        prepare()
                try:
                    kind, task, payload = pool.get()
                except WorkerDied as died:
                    raise TrainingError(f"the worker process training edge "
                                        f"{edge_id(keys[died.task])} died (exit code "
                                        f"{died.exitcode}; out of memory?)") from None
                if kind == "event":
                    report(payload)
                else:
                    finished[keys[task]] = payload
                    waiting.extend(more(keys[task]))
        except BaseException as stop:
            if ask is not None and pool.running:
                if isinstance(stop, KeyboardInterrupt):
                    _collect(pool, keys, finished, journals, ask)
                # the workers that still run would answer SIGTERM with their journal, which
                # no one reads now: they end at once
                pool.send_signal(signal.SIGKILL)
            raise


def _blocked(signum):
    if signum is None:
        return contextlib.nullcontext()
    return _masked(signum)


@contextlib.contextmanager
def _masked(signum):
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signum})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _collect(pool, keys, finished, journals, ask) -> None:
    """On an interrupt: ask every running worker for its edge (``ask``) and keep what each
    sends back, a finished edge's result or its journal, within ``COLLECT_WAIT`` seconds."""
    pool.send_signal(ask)
    deadline = time.monotonic() + COLLECT_WAIT
    while pool.running:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        try:
            kind, task, payload = pool.get(timeout=left)
        except (TimeoutError, KeyboardInterrupt):   # (a second Ctrl-C outside the CLI)
            return
        except Exception:  # noqa: BLE001 - a worker's error or death ends only its own answer
            continue
        key = keys.get(task)   # (None: the interrupt came between its start and its record)
        if kind == "event" or key is None:
            continue
        if isinstance(payload, _Unfinished):
            journals[key] = Journal(payload.runs, label=edge_id(key))
        else:
            finished[key] = payload


class _Unfinished:
    """A worker's answer when asked before its edge was done: its journal's runs."""

    def __init__(self, runs):
        self.runs = list(runs)


class _Asked(BaseException):
    """Raised in a worker by the question (not an ``Exception``: nothing catches it)."""


_ARMED = [False]


def _on_ask(signum, frame) -> None:
    if _ARMED[0]:   # once, and only while the edge trains (then ignored: the answer goes)
        _ARMED[0] = False
        raise _Asked


def _work(method, key, problem, seed: int, journal: Journal | None = None, ask=None):
    """A forked worker's edge, on one torch thread; its events go to this process.
    ``ask`` (with a journal): on that signal, or on SIGTERM (a batch scheduler signals every
    process of the job, this one's too, which then asks), stop and return the journal's runs."""
    from spectrl_dsl.learn.rollout import torch_threads

    result = None
    if ask is not None:
        signal.signal(ask, _on_ask)
        signal.signal(signal.SIGTERM, _on_ask)
        _ARMED[0] = True
    try:
        if ask is not None:   # (a question sent before now is answered here)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {ask})
        with torch_threads(), recording(journal):
            result = method.train_edge(problem, key, seed, emit)
            _ARMED[0] = False
    except _Asked:
        pass
    _ARMED[0] = False
    return result if result is not None else _Unfinished(journal.runs)
