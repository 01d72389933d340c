"""The policy generator and its artifact file (see ``artifact`` and docs/algorithm.md)."""

from spectrl_dsl.generator.artifact import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ArtifactError,
    read_artifact,
    write_artifact,
)

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "ArtifactError", "read_artifact", "write_artifact"]
