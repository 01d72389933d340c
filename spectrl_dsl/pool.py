"""Local parallelism, one mechanism: worker processes, their start, their messages, their end.

    with Pool(2) as pool:                          # two forked workers, fed task after task
        for result in pool.imap(fn, [(a,), (b,)]): # results in task order
            ...
    with Pool(2, start="spawn") as pool: ...       # fresh interpreters (the bench's jobs)
    with Pool(2, fresh=True) as pool:              # one process forked per task, when it starts
        task = pool.submit(fn, x)
        kind, task, payload = pool.get()           # "event" (pool.emit in the task) or "done"

Its users: ``learn/parallel.py`` (Algorithm 1's edges, each in a process forked once its
start states exist: ``fresh``, so the process inherits them and the learner), the
evaluation (``generator/batched.py``: blocks of instances over forked workers, which
inherit the generator) and ``spectrl bench`` (``suite.py``: jobs over spawned workers;
Ray runs them on a cluster instead). What they share:

* interrupts (``spectrl_dsl/interrupts.py``): workers are started with SIGINT and SIGTERM
  blocked (``interrupts.forking``) and each first calls ``interrupts.worker``: Ctrl-C is
  this process's to handle (the terminal sends it to the whole group), SIGTERM ends a
  worker quietly. However the pool ends (its tasks done, an error, an interrupt), its
  workers are ended and joined: none outlives it;
* results travel as plain pickles through one queue (never torch's shared-memory
  tensors); a task's exception is raised here by :meth:`Pool.get` (its text, as a
  ``RuntimeError``, if it does not pickle);
* a worker that dies (killed, out of memory) is :class:`WorkerDied` here, not a hang;
* :func:`usable_cpus`, :func:`default_workers` (``$SPECTRL_TRAIN_WORKERS``) and
  :func:`can_fork` (not inside a daemonic worker, which may not have children).

Which process computes what never changes a result: every task is a pure function of
its arguments (and of what a forked worker inherited).

``multiprocessing`` (30-80 ms to import) is imported once a pool is asked about or
started: the command line imports this module for :func:`default_workers` and lists its
commands without it.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue as queue_module
import signal
import time
from collections.abc import Callable, Iterable, Iterator

from spectrl_dsl import interrupts

__all__ = ["Pool", "WorkerDied", "emit", "usable_cpus", "default_workers", "can_fork"]

#: How often (seconds) a wait for a worker's message also checks that the workers live.
POLL = 0.5
#: How long (seconds) idle long-lived workers, told to stop, may take before they are ended.
STOP_WAIT = 10.0

_CHILD: dict = {}   # in a worker: the message queue, and the task it runs


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity), the default number of workers."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def default_workers(otherwise: int = 1) -> int:
    """``$SPECTRL_TRAIN_WORKERS``, else ``otherwise`` (1: the library trains in this
    process; the CLI passes one worker per usable CPU)."""
    value = os.environ.get("SPECTRL_TRAIN_WORKERS", "").strip()
    return max(1, int(value)) if value.isdigit() else otherwise


def can_fork() -> bool:
    """Whether this process may fork workers: the platform forks, and this is not a
    daemonic worker itself."""
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods() and \
        not multiprocessing.current_process().daemon


class WorkerDied(RuntimeError):
    """A worker process ended without its task's result (killed, out of memory).
    ``task``: the task it ran (a fresh pool's), else None; ``exitcode``: its status."""

    def __init__(self, task: int | None, exitcode: int | None):
        super().__init__(f"a worker process died (exit code {exitcode}; out of memory?)")
        self.task = task
        self.exitcode = exitcode


def emit(payload) -> None:
    """In a task run by a pool: send ``payload`` to the pool's process (``get`` returns
    ``("event", task, payload)``)."""
    _CHILD["queue"].put(("event", _CHILD["task"], payload))


def _blocked():
    return interrupts.forking() if hasattr(signal, "pthread_sigmask") else contextlib.nullcontext()


def _enter_worker(messages) -> None:
    if hasattr(signal, "pthread_sigmask"):
        interrupts.worker()
    _CHILD["queue"] = messages


def _run_task(task: int, fn: Callable, args: tuple, messages) -> None:
    _CHILD["task"] = task
    try:
        payload = pickle.dumps(fn(*args), protocol=pickle.HIGHEST_PROTOCOL)
    except BaseException as err:  # sent to the pool's process, which raises it
        try:
            pickle.dumps(err)
            messages.put(("error", task, err))
        except Exception:
            messages.put(("error", task, f"{type(err).__name__}: {err}"))
    else:
        messages.put(("done", task, payload))


def _leave_worker(messages) -> None:
    messages.close()
    messages.join_thread()


def _one_task(task: int, fn: Callable, args: tuple, messages) -> None:
    """A fresh worker: run one task (inherited, never pickled) and end."""
    _enter_worker(messages)
    _run_task(task, fn, args, messages)
    _leave_worker(messages)


def _serve(tasks, messages) -> None:
    """A long-lived worker: run the tasks it is given until told to stop (None)."""
    _enter_worker(messages)
    while True:
        item = tasks.get()
        if item is None:
            break
        _run_task(*item, messages)
    _leave_worker(messages)


class Pool:
    """Worker processes for tasks (see the module docstring).

    ``workers``: processes at once; ``start``: ``fork`` (they inherit this process's
    state) or ``spawn``; ``fresh``: one process forked per task when it is submitted (it
    inherits what exists then; the caller keeps at most ``workers`` tasks running),
    else ``workers`` processes started now, each running the submitted tasks in turn
    (their functions and arguments are pickled); ``daemon``: the workers are daemonic
    (they may not have children of their own).
    """

    def __init__(self, workers: int, start: str = "fork", fresh: bool = False,
                 daemon: bool = True):
        import multiprocessing

        if fresh and start != "fork":
            raise ValueError("a fresh process per task is forked")
        self.workers = max(1, int(workers))
        self.fresh = fresh
        self.daemon = daemon
        self._ctx = multiprocessing.get_context(start)
        self._messages = self._ctx.Queue()
        self._tasks = None if fresh else self._ctx.SimpleQueue()
        self._processes: dict = {}   # fresh: by task; else by worker
        self._open: set[int] = set()
        self._next = 0
        self._closed = False
        if not fresh:
            for k in range(self.workers):
                self._start(k, _serve, (self._tasks, self._messages))

    def __enter__(self) -> "Pool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self, key, target, args) -> None:
        """Start a worker and register it under ``key``, with SIGINT and SIGTERM held until
        it is registered: a signal let through between the two would leave a worker the pool
        does not know, which it would never end, and the exit would wait for it."""
        process = self._ctx.Process(target=target, args=args, daemon=self.daemon)
        with _blocked():
            process.start()
            self._processes[key] = process

    @property
    def running(self) -> int:
        """Tasks submitted whose result has not been read yet."""
        return len(self._open)

    def submit(self, fn: Callable, *args) -> int:
        """Run ``fn(*args)`` in a worker; the task's number (``get`` names it)."""
        task = self._next
        self._next += 1
        self._open.add(task)
        if self.fresh:
            self._start(task, _one_task, (task, fn, args, self._messages))
        else:
            self._tasks.put((task, fn, args))
        return task

    def get(self, timeout: float | None = None) -> tuple[str, int, object]:
        """The next message: ``("event", task, payload)`` (:func:`emit`) or ``("done",
        task, result)``. A task's exception is raised here; :class:`WorkerDied` when a
        worker ended without its result (that task is then no longer running);
        ``TimeoutError`` when ``timeout`` seconds pass without a message."""
        deadline = None if timeout is None else time.monotonic() + max(0.0, float(timeout))
        while True:
            wait = POLL if deadline is None else max(0.0, min(POLL, deadline - time.monotonic()))
            try:
                kind, task, payload = self._messages.get(timeout=wait)
            except queue_module.Empty:
                self._check_alive()
                if deadline is not None and time.monotonic() >= deadline:
                    raise TimeoutError(f"no message from the workers in {timeout} s") from None
                continue
            if kind == "event":
                return kind, task, payload
            self._open.discard(task)
            if self.fresh:
                self._processes.pop(task).join()
            if kind == "done":
                return kind, task, pickle.loads(payload)
            raise payload if isinstance(payload, BaseException) else RuntimeError(payload)

    def _check_alive(self) -> None:
        for key, process in self._processes.items():
            code = process.exitcode
            if self.fresh and code not in (None, 0):
                self._processes.pop(key)
                self._open.discard(key)
                raise WorkerDied(key, code)
            if not self.fresh and code is not None:
                raise WorkerDied(None, code)

    def send_signal(self, signum: int) -> None:
        """Send ``signum`` to the worker of every running task (a fresh pool's; each worker
        decides what it means, e.g. ``learn/parallel.py``: send back your state)."""
        for task, process in self._processes.items():
            if self.fresh and task in self._open and process.pid is not None \
                    and process.exitcode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(process.pid, signum)

    def imap(self, fn: Callable, arguments: Iterable[tuple]) -> Iterator:
        """``fn(*args)`` for each of ``arguments``, all submitted now, the results in
        their order (events are dropped)."""
        tasks = [self.submit(fn, *args) for args in arguments]
        results: dict[int, object] = {}
        for task in tasks:
            while task not in results:
                kind, done, payload = self.get()
                if kind == "done":
                    results[done] = payload
            yield results.pop(task)

    def close(self) -> None:
        """End the workers: told to stop once every task is done, else terminated; joined."""
        if self._closed:
            return
        self._closed = True
        processes = list(self._processes.values())
        if self._tasks is not None and not self._open and \
                all(p.exitcode is None for p in processes):
            for _ in processes:
                self._tasks.put(None)
            for process in processes:
                process.join(timeout=STOP_WAIT)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join()
        self._processes.clear()
        self._messages.close()
