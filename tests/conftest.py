import copy

import pytest

from artifact_forgery import ONE_EDGE
from spectrl_dsl.generator import train_to_artifact
from spectrl_dsl.generator.artifact import read_artifact
from spectrl_dsl.pipeline import compile_source


@pytest.fixture(scope="session")
def trained_artifact(tmp_path_factory):
    """A trained one-edge artifact (issue 11 tests load, forge and evaluate it)."""
    path = tmp_path_factory.mktemp("issue11") / "one.genrl"
    train_to_artifact(compile_source(ONE_EDGE, "one.spec"), path, seed=0)
    return path


@pytest.fixture
def loaded(trained_artifact):
    """A fresh ``(manifest, tensors)`` of the trained artifact, to tamper with."""
    manifest, tensors = read_artifact(trained_artifact)
    return copy.deepcopy(manifest), dict(tensors)
