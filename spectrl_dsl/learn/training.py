"""What training is made of and reports, shared by Algorithm 1's loop and its methods.

    EdgeResult       what learning one edge produced (everything a checkpoint keeps)
    Training         the outcome of ``learn.genrl.train`` (an artifact's contents)
    ProgressEvent    a progress report (progress bars, ``--log-dir``)
    TrainingError, TrainingInterrupted
    derive_seed(seed, name), edge_id(key)

The loop (``learn/genrl.py``), the methods (``learn/methods/``), the edge workers
(``learn/parallel.py``) and the artifact writer (``generator/``) import these from here;
nothing here imports a learner, nor torch.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

    from spectrl_dsl.learn.kappa import KappaTemplate
    from spectrl_dsl.learn.paths import PathTable
    from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape

__all__ = ["Key", "TrainingError", "MethodNotApplicable", "TrainingInterrupted", "ProgressEvent", "Progress",
           "EdgeResult", "Training", "derive_seed", "edge_id", "ars_reporter"]

Key = tuple[str, str]


class TrainingError(Exception):
    """Training cannot go on (e.g. instance 0 never reaches a vertex); the message says why."""


class MethodNotApplicable(TrainingError):
    """The method cannot train this spec at all (e.g. the planner on an environment without
    known action semantics): said before any training, with the reason."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; ``completed`` holds the edges finished so far, ``partial``
    the ARS runs of each edge in progress (``learn.ars.ARSState`` s, in order)."""

    def __init__(self, completed: Mapping[Key, "EdgeResult"],
                 partial: Mapping[Key, list] | None = None):
        super().__init__(f"training interrupted after {len(completed)} edge(s)")
        self.completed = dict(completed)
        self.partial = dict(partial or {})


@dataclass(frozen=True)
class ProgressEvent:
    """A progress report. ``kind``: ``start`` (``total`` known), ``advance`` (one step),
    ``end``; ``phase``: ``base``, ``kappa`` (genrl-ir: ``refine``), ``measure``, ``edge``,
    ``guards``;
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


def ars_reporter(report: Progress, phase: str, label: str, total: int):
    """Report the start of an ARS run of ``total`` iterations; the callback that reports
    each iteration (``learn.ars.IterationRecord``)."""
    report(ProgressEvent("start", phase, label, total=total))

    def callback(record) -> None:
        info = {"reward": record.reward, "best": record.best_reward, "lr": record.lr,
                "max_candidate": record.max_candidate, "sigma_r": record.sigma_r}
        if getattr(record, "resumed", False):   # replayed from a checkpoint, not run again
            info["resumed"] = True
        report(ProgressEvent("advance", phase, label, total=total, info=info))
    return callback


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
    """The outcome of ``learn.genrl.train``."""

    ir: object
    settings: dict[str, object]
    seed: int
    shape: PolicyShape
    template: KappaTemplate
    edges: dict[Key, EdgeResult]
    guards: dict[str, object]       # vertex -> learn.guards.Guard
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
    #: extra inputs the edge policies read (base3: ``{"instance_index": {"scale": s}}``),
    #: the artifact's ``policy_input`` section
    policy_input: Mapping[str, object] | None = None
