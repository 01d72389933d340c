"""SIGINT and SIGTERM as one interrupt, and sections that a second one must not cut.

The command-line tools call :func:`install` first thing: from then on Ctrl-C
(SIGINT) and SIGTERM (``kill``, a batch scheduler's time limit, ``docker
stop``) both raise :class:`KeyboardInterrupt` in the main thread (SIGTERM's
is the subclass :class:`Terminated`), so training stops the same way for
both: the finished edges are written to a checkpoint, and the command exits
``128 + signal`` (130 for SIGINT, 143 for SIGTERM; :func:`exit_code`).

Only the first signal raises. While a :func:`deferred` section runs (writing
the checkpoint) and after the first interrupt has been raised, a further
signal is only recorded: it cannot cut the checkpoint in half or turn the
orderly exit into a traceback. The signal that counts for the exit status is
the first one. Library code that is not run by the CLI is unaffected: without
:func:`install`, Python's own SIGINT handling applies and :func:`deferred`
does nothing but count.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["Terminated", "install", "deferred", "shielded", "received", "exit_code", "quiet",
           "forking", "worker", "exit_after_interrupt"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's :class:`KeyboardInterrupt`."""


_state = {"installed": False, "deferred": 0, "first": None, "pending": []}


def _handler(signum, frame) -> None:
    if _state["first"] is not None or _state["deferred"]:
        _state["pending"].append(signum)
        if _state["first"] is None:
            _state["first"] = signum
        return
    _state["first"] = signum
    if signum == signal.SIGTERM:
        raise Terminated("terminated (SIGTERM)")
    raise KeyboardInterrupt


def install() -> None:
    """Handle SIGINT and SIGTERM as above (main thread only; idempotent)."""
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _state["installed"] = True


def reset() -> None:
    """Forget received signals (tests; a long-lived process that goes on after one)."""
    _state.update(deferred=0, first=None, pending=[])


@contextmanager
def deferred():
    """A section no signal interrupts: signals that arrive meanwhile are recorded."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


@contextmanager
def shielded():
    """A section no signal may cut half-way (torch's import, interrupted, was seen to abort
    the interpreter; a C library calling back into Python drops an exception raised in
    the callback, so a Ctrl-C landing there would be lost). A signal that
    arrives meanwhile is held, and raised (:class:`KeyboardInterrupt`, or
    :class:`Terminated`) when the section ends, whether it ended normally or not.

    Under :func:`install` this is a :func:`deferred` section that raises at its end if it
    received the first signal (not inside another deferred section, which has its own
    ending: the signal stays recorded for it, :func:`received`). Without it (library
    code) Python's own SIGINT handler is replaced for the section's duration, in the main
    thread only (elsewhere no handler runs, so nothing is lost)."""
    if _state["installed"]:
        before = _state["first"]
        try:
            with deferred():
                yield
        finally:
            first = _state["first"]
            if before is None and first is not None and not _state["deferred"]:
                if first == signal.SIGTERM:
                    raise Terminated("terminated (SIGTERM)")
                raise KeyboardInterrupt
        return
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    held: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if held:
            raise KeyboardInterrupt


def received() -> int | None:
    """The first signal number handled since :func:`install` (None: none)."""
    return _state["first"]


def exit_code(default: int = 130) -> int:
    """``128 + signal`` of the first signal received (``default`` when none was)."""
    first = _state["first"]
    return default if first is None else 128 + int(first)


def quiet() -> None:
    """Ignore SIGINT and SIGTERM from now on: the process is exiting and has said why."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):  # not the main thread
            pass


def exit_after_interrupt(code: int):
    """End the process with ``code`` once an interrupt has been handled and reported: flush
    the standard streams, run the ``atexit`` functions (worker pools' clean-up, temporary
    directories), then ``os._exit`` without the interpreter's finalization.

    A :class:`KeyboardInterrupt` that ended a string ``exec``/``eval`` (how dataclasses and
    named tuples build their methods, at import or at first use) sets CPython's sticky
    "unhandled KeyboardInterrupt" flag although the CLI caught it, and ``python -m``
    then kills itself with SIGINT at exit (status -2) instead of exiting 130
    (``Py_RunMain`` in ``Modules/main.c``); the console scripts were not affected.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    try:
        atexit._run_exitfuncs()
    finally:
        os._exit(code)


_SIGNALS = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def forking():
    """Around the start of forked worker processes: SIGINT and SIGTERM are blocked (they
    wait, nothing is lost) until the children exist, so none arrives in a child before
    :func:`worker` has set its own handling, or half-way through a fork here."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def worker() -> None:
    """First thing in a worker process forked under :func:`forking`: Ctrl-C is the parent's
    to handle (the terminal sends it to the whole group; the parent then ends its workers),
    and SIGTERM, which the parent sends its workers when it ends them, ends the worker
    without a word; then the signals are let through."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
