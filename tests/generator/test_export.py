"""spectrl export (issue 12): an instance's edge policies as TorchScript/ONNX + a JSON sidecar."""

import json

import numpy as np
import pytest
import torch

from spectrl_dsl.generator import load_generator
from spectrl_dsl.generator.export import export_instance, pred_json
from cli_helpers import spectrl


def generator_actions(gen, i, obs):
    """What the generator's own code computes, edge by edge (the controller's actions)."""
    from spectrl_dsl.generator.controller import state_from_observation

    policy = gen.policy(i)
    states = state_from_observation(gen.env)(obs)
    return np.stack([policy.act(states, edge=z) for z in range(len(policy.edges))])


def check_torchscript(gen, i, path, n=400, scale=5.0):
    from spectrl_dsl.generator.controller import _base_env

    model = torch.jit.load(str(path))
    obs_dim = _base_env(gen.env).obs_dim
    obs = np.random.default_rng(i).normal(0.0, scale, (n, obs_dim))
    with torch.no_grad():
        got = model(torch.from_numpy(obs)).numpy()
        got32 = model(torch.from_numpy(obs.astype(np.float32))).numpy()
    want = generator_actions(gen, i, obs)
    assert got.shape == want.shape
    assert np.abs(got - want).max() <= 1e-6
    assert np.abs(got32 - want).max() <= 1e-4
    return obs, want


def test_issue12_torchscript_export_reproduces_the_generator(trained_artifact, tmp_path):
    gen = load_generator(trained_artifact)
    for i in (0, 2, 5):
        model, side = export_instance(gen, i, tmp_path / f"one-{i}.pt")
        check_torchscript(gen, i, model)
        doc = json.loads(side.read_text())
        assert doc["format"] == "spectrl-export" and doc["instance"] == i
        assert doc["path"] == list(gen.path(i))
        edge = gen.instance(i).edge(*gen.policy(i).edges[0])
        assert doc["edges"][0]["target"] == pred_json(edge.target)
        # The goal moves 0.2 per instance (update_pred goal shift (0.2, 0)).
        assert doc["edges"][0]["target"]["args"]["target"] == pytest.approx([3 + 0.2 * i, 2])
        assert doc["model"]["input"]["shape"] == ["B", 2]
        assert doc["horizon"] == gen.settings["test_horizon"]


@pytest.mark.skipif(not __import__("importlib").util.find_spec("onnx"), reason="onnx not installed")
def test_issue12_onnx_export_reproduces_the_generator(trained_artifact, tmp_path):
    import onnx
    from onnx.reference import ReferenceEvaluator

    gen = load_generator(trained_artifact)
    model, side = export_instance(gen, 2, tmp_path / "one-2.onnx", fmt="onnx")
    proto = onnx.load(str(model))
    onnx.checker.check_model(proto)
    obs = np.random.default_rng(0).normal(0, 5, (64, 2))
    got = ReferenceEvaluator(proto).run(None, {"obs": obs})[0]
    assert np.abs(got - generator_actions(gen, 2, obs)).max() <= 1e-5
    assert json.loads(side.read_text())["model"]["format"] == "onnx"


def test_issue12_spectrl_export_command(trained_artifact, tmp_path, capsys):
    out = tmp_path / "exp" / "one-1.pt"
    assert spectrl("export", str(trained_artifact), "--instance", "1", "-o", str(out)) == 0
    assert out.is_file() and out.with_name(out.name + ".json").is_file()
    assert "wrote" in capsys.readouterr().out
    check_torchscript(load_generator(trained_artifact), 1, out)


def test_issue12_spectrl_export_bad_input_is_a_message_not_a_traceback(trained_artifact, tmp_path,
                                                                        capsys):
    cases = [
        ((str(tmp_path / "missing.genrl"), "--instance", "1"), 1, "no such file"),
        ((str(trained_artifact), "--instance", "-3"), 2, "--instance"),
        ((str(trained_artifact), "--instance", "x"), 2, "--instance"),
        ((str(trained_artifact),), 2, "Missing option '--instance'"),
        ((str(trained_artifact), "--instance", "1", "--format", "gguf"), 2, "--format"),
        ((str(trained_artifact), "--instance", "1", "-o", str(tmp_path)), 1, "directory"),
    ]
    spec = tmp_path / "a.spec"
    spec.write_text("env car2d\n")
    cases.append(((str(spec), "--instance", "1"), 1, "not a policy-generator artifact"))
    for args, code, text in cases:
        assert spectrl("export", *args) == code, args
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err, (args, err)


def test_issue12_export_of_an_instance_that_does_not_exist_exits_1(tmp_path, capsys):
    from spectrl_dsl.generator import train_to_artifact
    from spectrl_dsl.pipeline import compile_source

    # Instances 0..3 only: max_speed would be -0.2 at instance 4.
    source = """env car2d(max_speed = 1.0)
pred goal = reach((1, 1), 1)
task bounded {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_env max_speed -= 0.3
}
train 0..1
learn { iterations = 2  kappa_iterations = 2  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 4  rollouts = 10 }
"""
    artifact = tmp_path / "bounded.genrl"
    train_to_artifact(compile_source(source, "bounded.spec"), artifact, seed=0)
    assert spectrl("export", str(artifact), "--instance", "3", "-o", str(tmp_path / "b3.pt")) == 0
    capsys.readouterr()
    assert spectrl("export", str(artifact), "--instance", "4", "-o", str(tmp_path / "b4.pt")) == 1
    err = capsys.readouterr().err
    assert "error: instance 4 is out of range" in err and "max_speed" in err
    assert "Traceback" not in err
    assert not (tmp_path / "b4.pt").exists()


@pytest.mark.skipif(not __import__("importlib").util.find_spec("onnx") is None,
                    reason="onnx is installed")
def test_issue12_onnx_without_the_extra_says_how_to_get_it(trained_artifact, tmp_path, capsys):
    assert spectrl("export", str(trained_artifact), "--instance", "1", "--format", "onnx",
                   "-o", str(tmp_path / "x.onnx")) == 1
    assert "pip install 'spectrl_dsl[onnx]'" in capsys.readouterr().err
