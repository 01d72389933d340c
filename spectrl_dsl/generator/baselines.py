"""The artifact of a baseline (``base1``, ``base2``, ``base3``; ``learn/baselines.py``).

    baseline_to_artifact(ir, "base3", "build/x.base3.genrl")   # loads with load_generator

Here, not in ``learn/``: the learners know nothing of the artifact (``learn/`` never
imports ``generator/``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from spectrl_dsl.generator.artifact import write_artifact
from spectrl_dsl.generator.generator import training_manifest
from spectrl_dsl.learn.baselines import BaselineTraining, train_baseline

__all__ = ["baseline_manifest", "save_baseline", "baseline_to_artifact"]


def baseline_manifest(result: BaselineTraining, source: str, filename: str) -> tuple[dict, dict]:
    """GenRL's manifest of the baseline's Training, plus ``method`` and ``policy_input``."""
    manifest, tensors = training_manifest(result.training, source, filename)
    manifest["method"] = result.method
    if result.index_scale is not None:
        manifest["policy_input"] = {"instance_index": {"scale": result.index_scale}}
    return manifest, tensors


def save_baseline(result: BaselineTraining, path: os.PathLike | str, source: str,
                  filename: str) -> Path:
    manifest, tensors = baseline_manifest(result, source, filename)
    return write_artifact(path, manifest, tensors)


def baseline_to_artifact(ir, method: str, path: os.PathLike | str,
                         overrides: Mapping[str, object] | None = None, seed: int | None = None,
                         progress=None) -> tuple[BaselineTraining, Path]:
    """Train baseline ``method`` and write its artifact (no checkpoints: a baseline is retrained)."""
    result = train_baseline(ir, method, overrides, seed, progress)
    return result, save_baseline(result, path, ir.source or "", ir.filename)
