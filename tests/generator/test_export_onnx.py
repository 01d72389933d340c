"""spectrl export --format onnx (issue 34): a float32 ONNX model that onnxruntime loads and
runs, matching the controller on observations of real rollouts, and one sidecar per file."""

import json
import warnings

import numpy as np
import pytest

from spectrl_dsl.generator import load_generator, train_to_artifact
from spectrl_dsl.generator.export import export_instance
from spectrl_dsl.pipeline import compile_source
from cli_helpers import TINY_SPEC, spectrl  # noqa: I001 - tests/ on sys.path (conftest)
from test_export import generator_actions

ort = pytest.importorskip("onnxruntime")

#: A wall between the start and the goal: genrl-ir's waypoints around it (ir_detour), or
#: its corners as inputs in the goal frame (ir_detour = 0).
WALL = """env car2d
region wall = box((1, 1), (2, 3))
pred goal = reach((3, 2), 1)
task wall {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(wall)
    update_pred goal shift (0.2, 0)
}
train 0..1
learn { iterations = 2  kappa_iterations = 2  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 4  rollouts = 10 %s }
"""


@pytest.fixture(scope="module")
def generators(trained_artifact, tmp_path_factory):
    """One generator per shape of the exported module: genrl's plain MLP on the observation;
    genrl-ir in the goal frame (atan2 heading) with two edges; around a wall by waypoints;
    with the wall's corners as inputs."""
    folder = tmp_path_factory.mktemp("onnx")
    trained = {"genrl": trained_artifact}
    for name, source in (("goal frame, two edges", TINY_SPEC), ("waypoints", WALL % ""),
                         ("wall corners", WALL % "ir_detour = 0")):
        trained[name] = folder / f"{len(trained)}.genrl"
        train_to_artifact(compile_source(source, "x.spec"), trained[name], seed=0,
                          method="genrl-ir")
    found = {name: load_generator(path) for name, path in trained.items()}
    assert found["goal frame, two edges"].layout.frame == "goal"
    assert found["waypoints"].layout.detour > 0
    assert found["wall corners"].layout.obstacles == 1
    return found


def rollout_observations(gen, i, episodes=4):
    """Observations of real episodes of instance ``i`` (its gymnasium env driven by its
    controller), as float32, and the controller's action on each (given that float32
    observation) with the index of the edge that acted."""
    env, ctrl = gen.make_env(i), gen.controller(i)
    seen, acted, edges = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        ctrl.reset(obs)
        done = False
        while not done:
            obs = np.asarray(obs, dtype=np.float32)
            action = ctrl.act(obs.astype(np.float64))
            seen.append(obs)
            acted.append(action)
            edges.append(min(ctrl.edge, len(ctrl.edges) - 1))
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return np.stack(seen), np.stack(acted), np.asarray(edges)


def export_quietly(gen, i, path, fmt="onnx"):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = export_instance(gen, i, path, fmt=fmt)
    assert [f"{w.category.__name__}: {w.message}" for w in caught] == []
    return out


@pytest.mark.parametrize("which", ["genrl", "goal frame, two edges", "waypoints",
                                   "wall corners"])
def test_issue34_onnxruntime_runs_the_export_and_matches_the_controller(generators, which,
                                                                         tmp_path):
    gen = generators[which]
    for i in (0, 3):
        model, side = export_quietly(gen, i, tmp_path / f"p{i}.onnx")
        session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        (inp,), (out,) = session.get_inputs(), session.get_outputs()
        assert (inp.name, inp.type, out.name, out.type) == ("obs", "tensor(float)",
                                                           "actions", "tensor(float)")
        obs, acted, edge = rollout_observations(gen, i)
        got = session.run(None, {"obs": obs})[0]
        assert got.dtype == np.float32
        assert got.shape == (len(gen.path(i)) - 1, len(obs), 2)
        # The acting edge's row is what the controller did; every row is that edge's policy.
        diff = np.abs(got[edge, np.arange(len(obs))] - acted).max()
        assert diff <= 1e-5, diff
        assert np.abs(got - generator_actions(gen, i, obs.astype(np.float64))).max() <= 1e-5
        # Not trivially equal: the actions vary over the episode.
        assert np.ptp(acted, axis=0).max() > 0.1
        doc = json.loads(side.read_text())
        assert side.name == f"p{i}.onnx.json"
        assert doc["model"]["file"] == f"p{i}.onnx" and doc["model"]["format"] == "onnx"
        assert doc["model"]["input"]["dtype"] == "float32"
    if len(gen.path(0)) > 2:
        assert len(set(edge.tolist())) > 1   # the rollouts switched edges


def test_issue34_onnx_input_is_float32_only(generators, tmp_path):
    model, _ = export_quietly(generators["goal frame, two edges"], 1, tmp_path / "p.onnx")
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    with pytest.raises(Exception, match="(?i)type"):
        session.run(None, {"obs": np.zeros((2, 2), dtype=np.float64)})


def test_issue34_torchscript_and_onnx_of_one_stem_keep_their_own_sidecars(trained_artifact,
                                                                         tmp_path, capsys):
    pt, onnx_file = tmp_path / "policy.pt", tmp_path / "policy.onnx"
    assert spectrl("export", str(trained_artifact), "--instance", "1", "-o", str(pt)) == 0
    assert f"wrote {pt}.json" in capsys.readouterr().out
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert spectrl("export", str(trained_artifact), "--instance", "1", "-o", str(onnx_file),
                       "--format", "onnx", "--json", "-q") == 0
    assert caught == []
    printed = capsys.readouterr()
    assert json.loads(printed.out)["sidecar"] == f"{onnx_file}.json" and printed.err == ""
    pt_doc = json.loads((tmp_path / "policy.pt.json").read_text())
    onnx_doc = json.loads((tmp_path / "policy.onnx.json").read_text())
    assert not (tmp_path / "policy.json").exists()
    assert (pt_doc["model"]["file"], pt_doc["model"]["format"]) == ("policy.pt", "torchscript")
    assert (onnx_doc["model"]["file"], onnx_doc["model"]["format"]) == ("policy.onnx", "onnx")
    assert pt_doc["model"]["input"]["dtype"] == "float64"
    assert onnx_doc["model"]["input"]["dtype"] == "float32"
    gen = load_generator(trained_artifact)
    obs, acted, _ = rollout_observations(gen, 1, episodes=2)
    session = ort.InferenceSession(str(onnx_file), providers=["CPUExecutionProvider"])
    assert np.abs(session.run(None, {"obs": obs})[0][0] - acted).max() <= 1e-5
