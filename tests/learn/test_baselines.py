"""The paper's baselines: one policy per edge for all instances, evaluated like GenRL."""

import numpy as np
import pytest
import torch

from spectrl_dsl.envs import make_env
from spectrl_dsl.generator.artifact import ArtifactError, read_artifact, write_artifact
from spectrl_dsl.generator.generator import PolicyGenerator, evaluate_instances, load_generator
from spectrl_dsl.generator.baselines import baseline_to_artifact
from spectrl_dsl.learn.baselines import BASELINES, INDEX_PARAM, IndexedEnv, train_baseline
from spectrl_dsl.pipeline import compile_source

SPEC = """env car2d
pred a = reach((2, 0), 1)
pred b = reach((2, 2), 1)
pred c = reach((0, 2), 1)
task tiny {
    init normal((0, 0), 0.3)
    spec (achieve a; achieve b) or achieve c
    update_init shift (0.2, 0)
}
train 0..2
test 3..
learn { max_failures = 2 }
"""

TINY = {"iterations": 3, "edge_rollouts": 20, "train_rollouts": 2, "directions": 4,
        "top_directions": 2, "hidden": (6,), "horizon": 20, "rollouts": 30}


@pytest.fixture(scope="module")
def ir():
    return compile_source(SPEC, "tiny.spec")


@pytest.fixture(scope="module")
def artifacts(ir, tmp_path_factory):
    root = tmp_path_factory.mktemp("baselines")
    return {m: baseline_to_artifact(ir, m, root / f"tiny.{m}.genrl", TINY, seed=3)
            for m in BASELINES}


@pytest.mark.parametrize("method", BASELINES)
def test_each_baseline_trains_and_evaluates_like_genrl(artifacts, ir, method):
    result, path = artifacts[method]
    gen = load_generator(path)
    assert gen.method == method
    assert gen.train_instances == (0, 1, 2)
    assert set(result.edges) == {e.key for e in ir.edges}
    # One parameter vector per edge: kappa of degree 0 whose coefficients are 0.
    assert gen.template.degree == 0
    for model in gen.edges.values():
        assert model.kappa.shape == (1, gen.shape.num_params)
        assert torch.count_nonzero(model.kappa) == 0
        assert torch.equal(gen.edge_params(model.key, 7), model.base)
    manifest, _ = read_artifact(path)
    assert manifest["method"] == method
    assert manifest["hyperparameters"]["degree"] == 0
    ev = gen.evaluate(1, rollouts=20, seed=0)
    assert ev.train and ev.rollouts == 20 and 0.0 <= ev.success <= 1.0
    assert ev.path[0] == ir.initial and ev.path[-1] in ir.finals
    results = list(evaluate_instances(gen, [(0, 2), (3, None)], rollouts=20, seed=0))
    assert [r.index for r in results[:3]] == [0, 1, 2]
    unseen = results[3:]
    assert unseen and all(not r.train for r in unseen)
    # the open range stops after max_failures (2) consecutive failures
    assert [r.passed for r in unseen][-2:] == [False, False]


def test_base3_policy_reads_the_instance_index(artifacts):
    _, path = artifacts["base3"]
    gen = load_generator(path)
    env = make_env("car2d")
    assert gen.index_scale == 2.0                       # the largest training index
    assert gen.shape.obs_dim == env.obs_dim + 1
    obs = np.random.default_rng(0).normal(0, 2, size=(16, env.obs_dim))
    a0, a5 = gen.policy(0)(obs), gen.policy(5)(obs)
    assert a0.shape == (16, env.action_dim)
    assert not np.allclose(a0, a5)
    # the same as feeding i / scale explicitly
    explicit = np.concatenate([obs, np.full((16, 1), 5 / 2.0)], axis=1)
    np.testing.assert_allclose(gen.policy(5)(explicit), a5)
    # path rollouts run through the index-reading env (and stay reproducible)
    s0 = gen.policy(0).rollout(5, seed=1)
    assert s0.shape == (5, gen.settings["test_horizon"] + 1, env.state_dim)
    np.testing.assert_array_equal(s0, gen.policy(0).rollout(5, seed=1))


@pytest.mark.parametrize("method", ["base1", "base2"])
def test_base1_and_base2_give_every_instance_the_same_policy(artifacts, method):
    gen = load_generator(artifacts[method][1])
    assert gen.index_scale is None
    obs = np.random.default_rng(1).normal(0, 2, size=(8, gen.env.obs_dim))
    np.testing.assert_array_equal(gen.policy(0)(obs), gen.policy(6)(obs))


def test_base1_updates_on_every_training_instance_in_each_iteration(artifacts):
    result, _ = artifacts["base1"]
    assert result.visits
    for key, visits in result.visits.items():
        reachable = result.edges[key].kappa_instances
        iterations = sorted({it for it, _ in visits})
        assert iterations == list(range(TINY["iterations"]))
        for it in iterations:
            # one update per reachable instance, in increasing index
            assert [i for t, i in visits if t == it] == list(reachable)
    # every training instance reaches the initial vertex, so its out-edges visit all three
    initial_edges = [k for k in result.visits if k[0] == "v0"] or list(result.visits)[:1]
    assert any(result.edges[k].kappa_instances == (0, 1, 2) for k in initial_edges)


def test_baselines_are_deterministic(ir, artifacts, tmp_path):
    _, first = artifacts["base2"]
    _, again = baseline_to_artifact(ir, "base2", tmp_path / "again.genrl", TINY, seed=3)
    assert again.read_bytes() == first.read_bytes()


def test_indexed_env_appends_the_index_and_strips_it_elsewhere():
    env = make_env("car2d")
    wrapped = IndexedEnv(env)
    assert wrapped.obs_dim == env.obs_dim + 1 and wrapped.state_dim == env.state_dim
    states = np.random.default_rng(0).normal(size=(4, env.state_dim))
    obs = wrapped.observe(states, {INDEX_PARAM: np.array([0.0, 0.5, 1.0, 2.0])})
    np.testing.assert_array_equal(obs[:, :-1], env.observe(states))
    np.testing.assert_array_equal(obs[:, -1], [0.0, 0.5, 1.0, 2.0])
    np.testing.assert_array_equal(wrapped.observe(states, {INDEX_PARAM: 0.25})[:, -1], 0.25)
    actions = np.zeros((4, env.action_dim))
    np.testing.assert_array_equal(
        wrapped.step(states, actions, np.random.default_rng(1), {INDEX_PARAM: 1.0}),
        env.step(states, actions, np.random.default_rng(1)))
    with pytest.raises(ValueError, match="instance index"):
        wrapped.observe(states)


def test_unknown_baseline_is_refused(ir):
    with pytest.raises(ValueError, match="unknown baseline"):
        train_baseline(ir, "base4", TINY)


def test_artifact_fields_are_optional_and_checked(artifacts, tmp_path):
    manifest, tensors = read_artifact(artifacts["base2"][1])
    body = {k: v for k, v in manifest.items()
            if k not in ("format", "format_version", "tensors", "members", "manifest_sha256")}
    del body["method"]                 # an artifact without the field is GenRL's
    assert PolicyGenerator(body, tensors).method == "genrl"
    manifest3, tensors3 = read_artifact(artifacts["base3"][1])
    body3 = {k: v for k, v in manifest3.items()
             if k not in ("format", "format_version", "tensors", "members", "manifest_sha256")}
    del body3["policy_input"]          # the policies read one input more than the env gives
    path = write_artifact(tmp_path / "broken.genrl", body3, tensors3)
    with pytest.raises(ArtifactError, match="inputs"):
        load_generator(path)


def test_suite_runs_the_baselines(tmp_path):
    from spectrl_dsl import suite

    spec = tmp_path / "tiny.spec"
    spec.write_text(SPEC)
    assert {"genrl", "base1", "base2", "base3"} <= set(suite.METHODS)
    jobs = suite.suite_of([spec], ["base3"], 1, {**TINY, "rollouts": 20}, max_unseen=2)
    (result,) = suite.run_suite(jobs)
    assert result.error is None
    assert result.train_total == 3 and result.unseen_tried >= 1
    assert result.artifact_sha256


def test_a_diverging_unroll_is_a_failed_instance_not_a_crash(artifacts):
    manifest, tensors = read_artifact(artifacts["base2"][1])
    body = {k: v for k, v in manifest.items()
            if k not in ("format", "format_version", "tensors", "members", "manifest_sha256")}
    tensors = dict(tensors)
    for name in [n for n in tensors if n.endswith(".kappa")]:
        tensors[name] = torch.full_like(tensors[name], 2e5)   # [pi_i] = theta + 2e5 i
    gen = PolicyGenerator(body, tensors)
    ok = gen.evaluate(1, rollouts=10, seed=0)
    assert ok.rollouts == 10 and ok.error is None
    bad = gen.evaluate(9, rollouts=10, seed=0)                # past max_abs = 1e6
    assert (bad.success, bad.passed, bad.error) == (0.0, False, None) and bad.path
    results = list(evaluate_instances(gen, [(8, None)], rollouts=10, seed=0))
    # two consecutive failures (max_failures = 2) end the open range
    assert [(r.index, r.passed, r.error) for r in results] == [(8, False, None), (9, False, None)]
