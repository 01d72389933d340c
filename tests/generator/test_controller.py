"""PathController and export across environments (issue 12): the controller switches exactly as
the evaluation's path rollouts, from observations alone; the export reproduces every edge."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

import spectrl_dsl
from spectrl_dsl.generator.controller import _base_env, state_from_observation
from spectrl_dsl.generator.export import export_instance

ROOT = Path(__file__).resolve().parents[2]
ARM = """env arm2link(l1 = 10, l2 = 10)
region block = box((6, 6), (8, 9))
pred goal = reach((12, 4), 2)
task arm {
    init normal((10, 10), 0.3)
    spec achieve goal ensuring avoid(block)
    update_pred goal shift (0, 0.5)
}
train 0..2
test 3..
"""
CLIMB = """env gym("MountainCarContinuous-v0", power = 0.0015)
pred right = above(0, -0.4)
task climb {
    spec achieve right
    update_env power += 0.0002
}
train 0..1
test 2..
"""
SMALL = {"iterations": 2, "kappa_iterations": 2, "edge_rollouts": 10, "train_rollouts": 2,
         "directions": 4, "top_directions": 2, "hidden": (4,), "rollouts": 10, "horizon": 15,
         "test_horizon": 25}


def tiny(name, method, **extra):
    """A quickly (and badly) trained generator: what is tested is the plumbing, not success."""
    if name == "one":
        from artifact_forgery import ONE_EDGE

        text = ONE_EDGE
    elif name == "arm":
        text = ARM
    elif name == "climb":
        text = CLIMB
    else:
        text = (ROOT / "examples" / f"{name}.spec").read_text()
    return spectrl_dsl.train(text, method=method, settings={**SMALL, **extra},
                             filename=f"{name}.spec")


CASES = [("pendulum", "genrl-ir", {}), ("acrobot", "genrl", {}), ("arm", "genrl-ir", {}),
         ("one", "base3", {}), ("cartpole_always", "genrl-ir", {}),
         ("pendulum", "genrl-ir", {"ir_env_inputs": "on"}), ("climb", "genrl-ir", {})]


@pytest.fixture(scope="module", params=CASES,
                ids=[f"{a}-{b}{'-env-inputs' if c else ''}" for a, b, c in CASES])
def generator(request):
    name, method, extra = request.param
    gen = tiny(name, method, **extra)
    if extra:
        assert gen.layout.env_params == ("m",)      # the varying mass is an input
    return gen


def test_issue12_controller_replays_the_path_rollouts(generator):
    from spectrl_dsl.learn.rollout import rollout_path, torch_threads

    gen = generator
    base = _base_env(gen.env)
    i = 2
    policy = gen.policy(i)
    inst = policy.instance
    rng = np.random.default_rng(0)
    starts = gen.env.reset(rng, inst.init, n=12, params=inst.params)
    T = 25
    with torch_threads():
        out = rollout_path(gen.policy_env(), gen.shape, policy.params,
                           [inst.edge(*k).target for k in policy.edges], starts,
                           gen.policy_params(i), T, rng, policy.mean, policy.std,
                           edge_params=(None if gen.layout is None else
                                        [gen.policy_params(i, k) for k in policy.edges]))
    controller = gen.controller(i)
    for b in range(len(starts)):
        obs = base.observe(out.states[b, 0][None], inst.params)[0]
        controller.reset(obs)
        for t in range(T):
            obs = base.observe(out.states[b, t][None], inst.params)[0]
            action = controller.act(obs)
            z = min(controller.edge, len(policy.edges) - 1)
            assert z == out.edge_index[b, t], (b, t)
            want = policy.act(out.states[b, t][None], edge=z)[0]
            assert np.allclose(action, want, atol=1e-6)


def test_issue12_export_reproduces_every_edge(generator, tmp_path):
    gen = generator
    base = _base_env(gen.env)
    i = 3
    policy = gen.policy(i)
    model_file, _ = export_instance(gen, i, tmp_path / "m.pt")
    model = torch.jit.load(str(model_file))
    rng = np.random.default_rng(1)
    states = base.reset(rng, policy.instance.init, n=300, params=policy.instance.params)
    states = states + rng.normal(0, 1.0, states.shape)
    obs = base.observe(states, policy.instance.params)
    got = model(torch.from_numpy(obs)).numpy()
    assert got.shape == (len(policy.edges), 300, base.action_dim)
    back = state_from_observation(gen.env)(obs)
    for z in range(len(policy.edges)):
        want = policy.act(states, edge=z)
        assert np.abs(got[z] - want).max() <= 1e-6
        # the controller's own route (state recovered from the observation) gives the same
        assert np.abs(policy.act(back, edge=z) - want).max() <= 1e-6


def test_issue12_evaluate_and_env_run_for_every_environment(generator):
    result = spectrl_dsl.evaluate(generator, 1, n_episodes=3, seed=0)
    assert result.episodes == 3 and 0 <= result.success <= 1
    assert f"instance=1" in repr(result) and result.to_dict()["episodes"] == 3


@pytest.mark.skipif(importlib.util.find_spec("onnx") is None, reason="onnx not installed")
def test_issue12_onnx_export_reproduces_every_edge(generator, tmp_path):
    import onnx
    from onnx.reference import ReferenceEvaluator

    gen = generator
    base = _base_env(gen.env)
    policy = gen.policy(3)
    model_file, _ = export_instance(gen, 3, tmp_path / "m.onnx", fmt="onnx")
    proto = onnx.load(str(model_file))
    onnx.checker.check_model(proto)
    rng = np.random.default_rng(2)
    states = base.reset(rng, policy.instance.init, n=50, params=policy.instance.params)
    obs = base.observe(states + rng.normal(0, 1.0, states.shape), policy.instance.params)
    got = ReferenceEvaluator(proto).run(None, {"obs": obs})[0]
    back = state_from_observation(gen.env)(obs)
    for z in range(len(policy.edges)):
        want = policy.act(back, edge=z)
        assert np.abs(got[z] - want).max() <= 1e-5
