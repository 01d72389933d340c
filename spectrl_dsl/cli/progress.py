"""Progress of ``spectrl`` on stderr: rich bars with an ETA on a terminal, plain lines elsewhere.

The library reports :class:`spectrl_dsl.learn.genrl.ProgressEvent` s (``start``,
``advance``, ``end`` of a phase such as ``kappa v0->v1``); :class:`ProgressUI`
shows them:

* on a terminal: one rich bar per phase, with its count, elapsed time, time remaining
  and the last ARS reward;
* when stderr is not a terminal (``nohup``, CI, a pipe): one plain line at most every
  ``SPECTRL_PROGRESS_INTERVAL`` seconds (default 10; 0 prints every event), e.g.
  ``progress [25 s]: kappa v0->v1 120/200, eta 17 s, reward 0.530``, so that a long run is
  never silent and a short one prints nothing;
* nothing with ``-q``.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["ProgressUI", "progress_mode", "DEFAULT_INTERVAL"]

#: Seconds between two plain progress lines when stderr is not a terminal.
DEFAULT_INTERVAL = 10.0


def progress_mode(quiet: bool, stream=None) -> str | None:
    """``"rich"`` on a terminal, ``"plain"`` elsewhere, ``None`` with ``-q``."""
    if quiet:
        return None
    stream = sys.stderr if stream is None else stream
    return "rich" if hasattr(stream, "isatty") and stream.isatty() else "plain"


def _interval() -> float:
    text = os.environ.get("SPECTRL_PROGRESS_INTERVAL", "").strip()
    try:
        return max(0.0, float(text)) if text else DEFAULT_INTERVAL
    except ValueError:
        return DEFAULT_INTERVAL


def _seconds(s: float) -> str:
    s = int(round(s))
    return f"{s} s" if s < 120 else f"{s // 60} min {s % 60:02d} s"


class _Task:
    __slots__ = ("name", "total", "completed", "started", "note")

    def __init__(self, name: str, total: int | None):
        self.name, self.total, self.completed = name, total, 0
        self.started, self.note = time.monotonic(), ""

    def text(self) -> str:
        count = f"{self.completed}/{self.total}" if self.total else f"{self.completed}"
        out = f"{self.name} {count}"
        if self.total and 0 < self.completed < self.total:
            rate = (time.monotonic() - self.started) / self.completed
            out += f", eta {_seconds(rate * (self.total - self.completed))}"
        return out + (f", {self.note}" if self.note else "")


class ProgressUI:
    """Shows the library's progress events (see the module docstring); a context manager.

    ``mode``: ``"rich"``, ``"plain"`` or ``None`` (nothing); ``True``/``False`` mean
    ``"rich"``/``None``. :meth:`add_task` and :meth:`advance` let the CLI report its own
    steps (the instances of an evaluation) the same way.
    """

    _NAMES = {"base": "base policy", "kappa": "kappa", "refine": "refinement",
              "measure": "edge success",
              "guards": "guards", "evaluate": "evaluate"}

    def __init__(self, mode: str | bool | None, stream=None):
        if mode is True:
            mode = "rich"
        self.mode = mode or None
        self.stream = sys.stderr if stream is None else stream
        self.progress = None
        self.tasks: dict[object, object] = {}
        self._plain: dict[object, _Task] = {}
        self._start = time.monotonic()
        self._last_line = self._start
        self._interval = _interval()

    @property
    def enabled(self) -> bool:
        return self.mode is not None

    def __enter__(self):
        if self.mode == "rich":
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                     MofNCompleteColumn(), TimeElapsedColumn(),
                                     TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                                     console=Console(file=self.stream), transient=False)
            self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False

    # -- the CLI's own steps

    def add_task(self, key, name: str, total: int | None) -> None:
        if self.progress is not None:
            self.tasks[key] = self.progress.add_task(name, total=total, note="")
        elif self.mode == "plain":
            self._plain[key] = _Task(name, total)

    def advance(self, key, note: str = "") -> None:
        if self.progress is not None and key in self.tasks:
            self.progress.update(self.tasks[key], advance=1, note=note)
        elif key in self._plain:
            task = self._plain[key]
            task.completed += 1
            task.note = note
            self._maybe_line(task)

    def finish(self, key) -> None:
        if self.progress is not None and key in self.tasks:
            task = self.tasks[key]
            total = self.progress.tasks[task].total
            if total is not None:
                self.progress.update(task, completed=total)
        self._plain.pop(key, None)

    # -- the library's events

    def __call__(self, event) -> None:
        if self.mode is None or event.phase == "edge":
            return
        key = (event.phase, event.label)
        phase = self._NAMES.get(event.phase, event.phase)
        label = "" if event.label in (event.phase, phase) else event.label
        if event.kind == "start":
            self.add_task(key, f"{phase} {label}".strip(), event.total)
        elif event.kind == "advance":
            note = f"reward {event.info['reward']:.3f}" if "reward" in event.info else ""
            self.advance(key, note)
        elif event.kind == "end":
            self.finish(key)

    def _maybe_line(self, task: _Task) -> None:
        now = time.monotonic()
        if now - self._last_line < self._interval:
            return
        self._last_line = now
        try:
            self.stream.write(f"progress [{_seconds(now - self._start)}]: {task.text()}\n")
            self.stream.flush()
        except (OSError, ValueError):  # stderr closed: progress is not worth an error
            self.mode = None
