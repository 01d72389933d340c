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


@pytest.fixture
def kernels_now(monkeypatch):
    """Every kernel of ``spectrl_dsl/jit.py`` compiled on its first use (``jit.kernel``) rather
    than once its numpy form has run ``COMPILE_AFTER_S``: for the tests of the compiled path."""
    from spectrl_dsl import jit

    monkeypatch.setattr(jit, "COMPILE_AFTER_S", 0.0)


@pytest.fixture(params=["compiled", "numpy"])
def kernel_form(request, monkeypatch):
    """A test run twice: with the kernels of ``spectrl_dsl/jit.py`` from their first use
    (skipped where there are none), and with their numpy (and torch) forms only."""
    from spectrl_dsl import jit

    if request.param == "compiled":
        if jit.kernels() is None:
            pytest.skip("no compiled kernels here")
        monkeypatch.setattr(jit, "COMPILE_AFTER_S", 0.0)
    else:
        monkeypatch.setitem(jit._state, "kernels", None)
    return request.param
