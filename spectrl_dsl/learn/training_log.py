"""Training curves on disk: CSV always, TensorBoard event files when it is installed.

    log = TrainingLog("runs/choice")          # a progress callback (learn.genrl.ProgressEvent)
    train(ir, settings, progress=log)         # or: spectrl train choice.spec --log-dir runs/choice
    log.close()

It listens to the progress events the trainer already sends (``learn/genrl.py``
reports every ARS iteration through ``ars(..., callback=)``), so training code
prints nothing and knows nothing of files. Files in the log directory:

``iterations.csv``
    one row per ARS iteration: ``edge`` (``v0->v1``), ``phase`` (``base``: the
    base policy on instance 0; ``kappa``: the kappa coefficients; ``refine``: the
    ``genrl-ir`` method's refinement on every training instance, its edges keeping
    identity coefficients), ``run`` (the run's label, e.g.
    ``v0->v1 (again)`` for the second kappa fit), ``iteration`` (0-based, per run),
    ``reward`` (ARS's reward of the current parameters: the edge reward,
    ``learn/rollout.py``, for ``base``; the softmin over instances for ``kappa`` and
    ``refine``),
    ``best_reward`` (the best so far in this run), ``max_candidate`` (the best
    perturbed candidate's), ``step_size`` (the learning rate of this iteration's
    update), ``sigma_r`` (the standard deviation of the kept rewards), and
    ``wall_time_s`` (seconds since the log was opened).
``success.csv``
    one row per edge and training instance once the edge is trained: ``edge``,
    ``instance``, ``success`` (the fraction of ``edge_rollouts`` rollouts of the
    instance's own edge policy that reached the target safely: the estimate
    Algorithm 1 chooses paths with), ``wall_time_s``. A success estimate per
    ARS iteration would cost extra rollouts every iteration; the reward is its
    per-iteration proxy.
``events.out.tfevents.*``
    with ``tensorboard`` installed (``pip install 'spectrl_dsl[tensorboard]'``):
    the same numbers as scalars, tags ``PHASE/EDGE/reward``, ``.../best_reward``,
    ``.../step_size``, ``.../max_candidate`` (step: the iteration, counted on
    across the runs of one edge and phase) and ``success/EDGE/instance_I``.
"""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

__all__ = ["TrainingLog", "tensorboard_available", "ITERATION_COLUMNS", "SUCCESS_COLUMNS"]

ITERATION_COLUMNS = ("edge", "phase", "run", "iteration", "reward", "best_reward",
                     "max_candidate", "step_size", "sigma_r", "wall_time_s")
SUCCESS_COLUMNS = ("edge", "instance", "success", "wall_time_s")

#: Progress phases that are not ARS runs (nothing to log per iteration).
_NOT_ARS = ("measure", "edge", "guards", "evaluate")


def tensorboard_available() -> bool:
    """Whether ``torch.utils.tensorboard`` can be imported (it needs ``tensorboard``)."""
    try:
        import torch.utils.tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def _edge_of(label: str) -> str:
    return label.split(" ", 1)[0]


def _number(x) -> str:
    if x is None:
        return ""
    x = float(x)
    return repr(x) if x == x and x not in (float("inf"), float("-inf")) else str(x)


class TrainingLog:
    """A progress callback that writes the training curves to ``log_dir`` (module doc).

    ``tensorboard``: None (default) writes event files when TensorBoard is
    installed; True requires it (``ImportError`` otherwise); False never.
    Usable as a context manager; :meth:`close` flushes and closes the files.
    """

    def __init__(self, log_dir: os.PathLike | str, tensorboard: bool | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._start = time.perf_counter()
        self._iterations = open(self.log_dir / "iterations.csv", "w", newline="", encoding="utf-8")
        self._success = open(self.log_dir / "success.csv", "w", newline="", encoding="utf-8")
        self._it_writer = csv.writer(self._iterations)
        self._su_writer = csv.writer(self._success)
        self._it_writer.writerow(ITERATION_COLUMNS)
        self._su_writer.writerow(SUCCESS_COLUMNS)
        self._count: dict[str, int] = {}           # run label -> iterations seen
        self._step: dict[tuple[str, str], int] = {}  # (phase, edge) -> TensorBoard step
        self.writer = None
        if tensorboard or (tensorboard is None and tensorboard_available()):
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(self.log_dir))
        self.rows = 0

    def __repr__(self) -> str:
        return (f"TrainingLog({str(self.log_dir)!r}, rows={self.rows}, "
                f"tensorboard={'on' if self.writer is not None else 'off'})")

    def __enter__(self) -> "TrainingLog":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def __call__(self, event) -> None:
        wall = time.perf_counter() - self._start
        if event.kind == "advance" and event.phase not in _NOT_ARS:
            info = event.info
            iteration = self._count.get(event.label, 0)
            self._count[event.label] = iteration + 1
            edge = _edge_of(event.label)
            self._it_writer.writerow((edge, event.phase, event.label, iteration,
                                      _number(info.get("reward")), _number(info.get("best")),
                                      _number(info.get("max_candidate")),
                                      _number(info.get("lr")), _number(info.get("sigma_r")),
                                      f"{wall:.4f}"))
            self.rows += 1
            if self.writer is not None:
                key = (event.phase, edge)
                step = self._step.get(key, 0)
                self._step[key] = step + 1
                for name, field in (("reward", "reward"), ("best_reward", "best"),
                                    ("step_size", "lr"), ("max_candidate", "max_candidate")):
                    value = info.get(field)
                    if value is not None and abs(float(value)) != float("inf"):
                        self.writer.add_scalar(f"{event.phase}/{edge}/{name}", float(value),
                                               step, walltime=None)
        elif event.kind == "end" and event.phase == "measure":
            for i, p in sorted((event.info.get("success") or {}).items()):
                self._su_writer.writerow((event.label, i, _number(p), f"{wall:.4f}"))
                if self.writer is not None:
                    self.writer.add_scalar(f"success/{event.label}/instance_{i}", float(p), 0)
            self.flush()

    def flush(self) -> None:
        self._iterations.flush()
        self._success.flush()
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        if self._iterations.closed:
            return
        self.flush()
        self._iterations.close()
        self._success.close()
        if self.writer is not None:
            self.writer.close()


def tee(*callbacks):
    """One progress callback that calls each of ``callbacks`` (None ones skipped) in turn."""
    chosen = [c for c in callbacks if c is not None]

    def report(event) -> None:
        for c in chosen:
            c(event)
    return report
