"""The policy generator and its artifact file (see ``artifact``, ``generator`` and docs/algorithm.md).

``load_generator(path)`` needs only the artifact: its IR, guards and tensors.
"""

from spectrl_dsl.generator.artifact import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ArtifactError,
    read_artifact,
    write_artifact,
)
from spectrl_dsl.generator.generator import (
    Evaluation,
    InstancePolicy,
    PolicyGenerator,
    evaluate_instances,
    load_generator,
    train_to_artifact,
)

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "ArtifactError", "read_artifact", "write_artifact",
           "Evaluation", "InstancePolicy", "PolicyGenerator", "evaluate_instances",
           "load_generator", "train_to_artifact"]
