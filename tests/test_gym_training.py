"""A spec naming a gymnasium environment by id trains and evaluates end to end.

Regression: the adapter made a fresh vector env for a batch size it had not reset, and
gymnasium refused to step it (ResetNeeded), so training any `env gym(...)` spec crashed.
"""

import numpy as np

from spectrl_dsl.envs import make_env
from spectrl_dsl.generator.generator import evaluate_instances, load_generator, train_to_artifact
from spectrl_dsl.pipeline import compile_source

SPEC = """env gym("MountainCarContinuous-v0", power = 0.0015)
pred right = above(0, -0.4)
task climb {
    spec achieve right
    update_env power += 0.0002
}
train 0..1
test 2
learn { iterations = 3 kappa_iterations = 3 rollouts = 10 edge_rollouts = 10 horizon = 10 test_horizon = 20 hidden = (4, 4) }
"""


def test_adapter_steps_a_batch_of_another_size_than_it_reset():
    env = make_env("gym", {}, gym_id="CartPole-v1")
    rng = np.random.default_rng(0)
    states = env.reset(rng, n=3)
    more = np.repeat(states[:1], 5, axis=0)
    stepped = env.step(more, np.ones((5, 1)))
    assert stepped.shape == (5, 4)
    assert np.allclose(stepped, stepped[0])  # same state, same action: same next state
    assert not np.allclose(stepped[0], more[0])


def test_gym_spec_trains_and_evaluates(tmp_path):
    ir = compile_source(SPEC, "climb.spec")
    path = tmp_path / "climb.genrl"
    train_to_artifact(ir, path, {}, seed=0)
    generator = load_generator(path)
    results = list(evaluate_instances(generator, ((0, 2),), rollouts=10, seed=0))
    assert [r.index for r in results] == [0, 1, 2]
    assert all(r.error is None and 0.0 <= r.success <= 1.0 for r in results)


def _training_error(source: str, tmp_path):
    """The diagnostic training reports for ``source``, its IR built without the checker (which
    reports these first since issue 13: the training-time path stays for ids it cannot make,
    such as ``module:Name-v0``)."""
    import pytest

    from spectrl_dsl.diagnostics import SpecError
    from spectrl_dsl.ir.build import build_ir
    from spectrl_dsl.syntax.parser import parse

    ir = build_ir(parse(source, "climb.spec"), source=source, filename="climb.spec")
    with pytest.raises(SpecError) as info:
        train_to_artifact(ir, tmp_path / "x.genrl", {}, seed=0)
    (d,) = info.value.diagnostics
    return d


def _check_errors(source: str):
    import pytest

    from spectrl_dsl.diagnostics import SpecError

    with pytest.raises(SpecError) as info:
        compile_source(source, "climb.spec")
    return info.value.diagnostics


def test_misspelled_gym_parameter_is_a_spec_error_at_the_parameter(tmp_path):
    source = (SPEC.replace("power = 0.0015", "powr = 0.0015")
              .replace("update_env power", "update_env powr"))
    d = _training_error(source, tmp_path)
    assert d.code == "E504" and "did you mean 'power'" in d.message
    assert (d.span.line, d.span.column) == (1, 37)
    # issue 13: check reports it first, at the same place and at the update rule's name
    first, second = _check_errors(source)
    assert first.code == second.code == "E504" and "did you mean 'power'" in first.help
    assert [(d.span.line, d.span.column) for d in (first, second)] == [(1, 37), (5, 5)]


def test_unknown_gym_id_is_a_spec_error_at_the_env(tmp_path):
    source = SPEC.replace("MountainCarContinuous-v0", "MountainCarContinuos-v0")
    d = _training_error(source, tmp_path)
    assert d.code == "E511" and "MountainCarContinuos-v0" in d.message
    assert (d.span.line, d.span.column) == (1, 1)
    (d,) = _check_errors(source)  # issue 13: check reports it first, at the id
    assert d.code == "E511" and "MountainCarContinuos-v0" in d.message
    assert d.help == "did you mean 'MountainCarContinuous-v0'?"
