import copy

import pytest

from artifact_forgery import ONE_EDGE
from example_extras import examples_needing_an_extra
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



def pytest_collection_modifyitems(config, items):
    """Tests parametrized over the shipped examples skip those this install cannot make
    (only where the optional extra is absent; CI installs it, so they run there)."""
    needing = None
    for item in items:
        callspec = getattr(item, "callspec", None)
        if callspec is None:
            continue
        if needing is None:
            needing = examples_needing_an_extra()
            if not needing:
                return
        for value in callspec.params.values():
            stem = getattr(value, "stem", value if isinstance(value, str) else None)
            if isinstance(stem, str) and stem in needing:
                item.add_marker(pytest.mark.skip(reason=needing[stem]))
                break
