"""What evaluating an instance of a policy generator yields, and how a rollout is judged.

Shared by the one-by-one path (``generator/generator.py``: ``PolicyGenerator.evaluate``,
``InstancePolicy``), the batched one (``generator/batched.py``) and the gymnasium
environment of an instance (``generator/instance_env.py``), which import it from here.

* :class:`Evaluation`: instance ``index``'s path and success probability;
* :class:`UnrollDiverged`: the generator has no policy for an instance;
* :func:`check_instance_index`, :func:`eval_seed` (instance ``i``'s random stream);
* :func:`path_successes`: which rollouts satisfy a path (the path monitor).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spectrl_dsl.catalog import MAX_INSTANCE_INDEX
from spectrl_dsl.envs.monitor import PathEdge, monitor_path
from spectrl_dsl.generator.artifact import ArtifactError
from spectrl_dsl.learn.training import derive_seed

__all__ = ["Evaluation", "UnrollDiverged", "check_instance_index", "eval_seed",
           "path_successes"]


class UnrollDiverged(ArtifactError):
    """An edge's kappa unroll leaves the finite range at the instance asked for: the
    generator has no policy there (``evaluate`` counts the instance as failed)."""


@dataclass(frozen=True)
class Evaluation:
    """Instance ``index``: its path and the success probability of its own policy."""

    index: int
    path: tuple[str, ...]
    success: float
    rollouts: int
    passed: bool
    train: bool
    error: str | None = None
    #: decided without rollouts: no start state can reach a target of the path within
    #: the horizon (``envs/reach.py``), so the success probability is exactly 0
    out_of_reach: bool = False

    def to_dict(self) -> dict:
        return {"instance": self.index, "kind": "train" if self.train else "unseen",
                "path": list(self.path), "success": self.success, "rollouts": self.rollouts,
                "passed": self.passed, "error": self.error, "out_of_reach": self.out_of_reach}


def check_instance_index(i) -> int:
    """``i`` as an instance index in ``0..catalog.MAX_INSTANCE_INDEX``, or ``ValueError``."""
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i <= MAX_INSTANCE_INDEX:
        raise ValueError(f"an instance index is an integer in 0..{MAX_INSTANCE_INDEX}, got {i!r}")
    return int(i)


def eval_seed(seed: int | None, i: int) -> int:
    """The seed of instance ``i``'s evaluation stream under the run seed ``seed``."""
    return derive_seed(0 if seed is None else seed, f"eval:{i}")


def path_successes(env, instance, keys: Sequence[tuple[str, str]], final_vertex: str,
                   states: np.ndarray) -> np.ndarray:
    """Which rollouts ``states (R, T + 1, state_dim)`` of ``instance`` satisfy the path of
    edges ``keys`` ending at ``final_vertex`` (the path monitor: every edge's target in
    turn, its safety until then, the final vertex's safety to the horizon)."""
    q = env.quantities(states, instance.params)
    path = [PathEdge(instance.edge(*k).target, instance.edge(*k).safety) for k in keys]
    final = instance.vertex(final_vertex).final_safety
    return monitor_path(q, path, final_safety=final).success
