"""The artifact of a baseline (``base1``, ``base2``, ``base3``; ``learn/methods/baselines.py``).

    baseline_to_artifact(ir, "base3", "build/x.base3.genrl")   # loads with load_generator

``generator.train_to_artifact(ir, path, method="base3")`` writes the same artifact (it
trains every method of ``learn.methods.REGISTRY``); this returns the baseline's own
record of the training (``learn.baselines.BaselineTraining``: base1's per-edge visits, the
curves). Here, not in ``learn/``: the learners know nothing of the artifact (``learn/``
never imports ``generator/``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from spectrl_dsl.generator.generator import save_training, training_manifest
from spectrl_dsl.learn.baselines import BaselineTraining, train_baseline

__all__ = ["baseline_manifest", "save_baseline", "baseline_to_artifact"]


def baseline_manifest(result: BaselineTraining, source: str, filename: str) -> tuple[dict, dict]:
    """The manifest of the baseline's Training: GenRL's sections, with ``method`` and, for
    base3, ``policy_input`` (the Training records both)."""
    return training_manifest(result.training, source, filename)


def save_baseline(result: BaselineTraining, path: os.PathLike | str, source: str,
                  filename: str) -> Path:
    return save_training(result.training, path, source, filename)


def baseline_to_artifact(ir, method: str, path: os.PathLike | str,
                         overrides: Mapping[str, object] | None = None, seed: int | None = None,
                         progress=None) -> tuple[BaselineTraining, Path]:
    """Train baseline ``method`` and write its artifact (no checkpoints: a baseline is retrained)."""
    result = train_baseline(ir, method, overrides, seed, progress)
    return result, save_baseline(result, path, ir.source or "", ir.filename)
