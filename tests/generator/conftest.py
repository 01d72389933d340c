import pytest

from spectrl_dsl.generator import train_to_artifact
from spectrl_dsl.pipeline import compile_source

#: One edge, a moving goal: the smallest artifact the hardening tests (issue 11) load.
ONE_EDGE = """env car2d
pred goal = reach((3, 2), 1)
task one {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.2, 0)
}
train 0..2
test 3..
learn { iterations = 3  kappa_iterations = 3  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 20 }
"""


@pytest.fixture(scope="session")
def trained_artifact(tmp_path_factory):
    path = tmp_path_factory.mktemp("issue11") / "one.genrl"
    train_to_artifact(compile_source(ONE_EDGE, "one.spec"), path, seed=0)
    return path
