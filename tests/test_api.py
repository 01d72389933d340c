"""The Python API of issue 12 on the shipped choice example: train, controller, gymnasium env,
evaluate against ``spectrl eval``, export, training curves, and docs/api.md's example."""

import csv
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import spectrl_dsl
from spectrl_dsl.cli.common import run
from spectrl_dsl.cli.spectrl import cli

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def choice(tmp_path_factory):
    """choice.spec trained with the shipped settings through the public API."""
    root = tmp_path_factory.mktemp("api")
    artifact = root / "build" / "choice.genrl"
    gen = spectrl_dsl.train(ROOT / "examples" / "choice.spec", output=artifact,
                            log_dir=root / "runs")
    return gen, artifact, root / "runs"


def test_issue12_train_returns_a_loaded_generator(choice):
    gen, artifact, _ = choice
    assert isinstance(gen, spectrl_dsl.load_generator(artifact).__class__)
    assert repr(gen).startswith("PolicyGenerator('choice', method='genrl-ir'")
    # every instance on one of the diamond's two paths, the one its guard routes it along
    paths = {("v0", "v1", "v3"), ("v0", "v2", "v3")}
    guard = gen.guards["v0"]
    for i in range(10):
        assert gen.path(i) in paths and tuple(gen.path(i)[:2]) == tuple(guard.predict(gen.features(i)))
    # train() with a matching artifact and reuse=True loads it instead of training
    before = artifact.stat().st_mtime_ns
    again = spectrl_dsl.train(str(ROOT / "examples" / "choice.spec"), output=artifact, reuse=True)
    assert artifact.stat().st_mtime_ns == before and again.path(7) == gen.path(7)


def test_issue12_controller_drives_choice_instance_7_to_success(choice):
    gen, _, _ = choice
    env = gen.make_env(7)
    controller = gen.controller(7)
    assert "instance=7" in repr(controller) and "->".join(gen.path(7)) in repr(controller)
    wins = 0
    for episode in range(30):
        obs, info = env.reset(seed=episode)
        controller.reset(obs)
        while True:
            obs, reward, terminated, truncated, info = env.step(controller.act(obs))
            if terminated or truncated:
                break
        wins += info["is_success"]
        if info["is_success"]:
            assert controller.edge == 2 and info["final_reached_at"] is not None
            assert reward == 1.0
    assert wins >= 29
    # With stop_at_final the episode ends at the goal: the car stands at (4.5, 12) +- 1.
    env = gen.make_env(7, stop_at_final=True)
    obs, _ = env.reset(seed=0)
    controller.reset(obs)
    while True:
        obs, reward, terminated, truncated, info = env.step(controller.act(obs))
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and np.linalg.norm(obs - [4.5, 12]) <= 1.0


def test_issue12_controller_switches_exactly_as_the_evaluation(choice):
    """Replaying the evaluation's own rollouts, the controller picks the same edge at every
    step and computes the same actions."""
    from spectrl_dsl.generator.generator import _eval_seed
    from spectrl_dsl.learn.rollout import rollout_path, torch_threads

    gen, _, _ = choice
    for i in (2, 7):
        policy = gen.policy(i)
        rng = np.random.default_rng(_eval_seed(5, i))
        inst = policy.instance
        starts = gen.env.reset(rng, inst.init, n=16, params=inst.params)
        with torch_threads():
            out = rollout_path(gen.policy_env(), gen.shape, policy.params,
                               [inst.edge(*k).target for k in policy.edges], starts,
                               gen.policy_params(i), 60, rng, policy.mean, policy.std,
                               edge_params=[gen.policy_params(i, k) for k in policy.edges])
        controller = gen.controller(i)
        controller.reset(out.states[:, 0])
        for t in range(60):
            actions = controller.act(out.states[:, t])          # a batch of 16 rows
            acting = np.minimum(controller.edge, len(policy.edges) - 1)
            assert np.array_equal(acting, out.edge_index[:, t]), (i, t)
            want = np.stack([policy.act(out.states[b:b + 1, t], edge=int(z))[0]
                             for b, z in enumerate(acting)])
            assert np.allclose(actions, want, atol=1e-6)
        assert (out.edge_index[:, -1] == len(policy.edges) - 1).any()


def test_issue12_predict_has_the_sb3_signature(choice):
    gen, _, _ = choice
    controller = gen.controller(7)
    env = gen.make_env(7)
    obs, _ = env.reset(seed=3)
    action, state = controller.predict(obs)
    assert action.shape == (2,) and state.tolist() == [0]
    edges = []
    for _ in range(60):
        obs, *_ = env.step(action)
        action, state = controller.predict(obs, state)
        edges.append(int(state[0]))
    assert edges == sorted(edges) and edges[-1] == 2        # edge 0, then 1, then done
    # a batch, one row starting a new episode
    batch = np.stack([obs, [7.0, 0.0]])
    _, state2 = controller.predict(batch, np.array([2, 2]), episode_start=np.array([False, True]))
    assert state2.tolist() == [2, 0]
    with pytest.raises(ValueError, match="2 numbers"):
        controller.act(np.zeros(3))


def _uncertain_case(gen):
    """An (instance, horizon) whose success is far from 0 and 1, so that sampling error
    can tell two estimators apart: instance 7 at a shorter horizon (the car arrives
    within a step or two of the same time), else an instance at the edge of what the
    generator solves."""
    full = int(gen.settings["test_horizon"])
    cases = ([(i, h) for i in (7, 20, 35) for h in range(1, full + 1)]
             + [(i, full) for i in range(30, 200)])
    best, case = 1.0, None
    for i, horizon in cases:
        p = gen.evaluate(i, rollouts=200, seed=9, horizon=horizon).success
        if abs(p - 0.5) < best:
            best, case = abs(p - 0.5), (i, horizon)
    if best > 0.45:
        pytest.fail("no instance of choice succeeds with a probability far from 0 and 1")
    return case


def test_issue12_evaluate_agrees_with_spectrl_eval_within_sampling_error(choice, capsys):
    gen, artifact, _ = choice
    i, horizon = _uncertain_case(gen)
    # one gymnasium episode at a time (the batched default rolls out what spectrl eval does)
    episodes = spectrl_dsl.evaluate(gen, i, n_episodes=300, seed=0, horizon=horizon,
                                    batched=False)
    batched = gen.evaluate(i, rollouts=1000, seed=0, horizon=horizon)   # spectrl eval's estimator
    p_eval, n_eval = batched.success, batched.rollouts
    p_ep, n_ep = episodes.success, episodes.episodes
    se = math.sqrt(p_eval * (1 - p_eval) / n_eval + p_ep * (1 - p_ep) / n_ep)
    print(f"instance {i}, horizon {horizon}: batched {p_eval:.3f} ({n_eval} rollouts), "
          f"evaluate {p_ep:.3f} ({n_ep} episodes), 3 se = {3 * se:.3f}")
    assert 0.02 < p_eval < 0.98 and se > 0
    assert abs(p_eval - p_ep) <= 3 * se
    assert episodes.mean_return == pytest.approx(p_ep)
    # and at the spec's own horizon, evaluate and spectrl eval both pass instance 7
    capsys.readouterr()
    assert run(cli, ["eval", str(artifact), "--instances", "7", "--json", "-q"],
               prog_name="spectrl") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["results"][0]["success"] > 0.9
    assert spectrl_dsl.evaluate(gen, 7, n_episodes=40).success >= 0.9


def test_issue12_export_reproduces_choice_actions(choice, tmp_path):
    from spectrl_dsl.generator.export import export_instance

    gen, _, _ = choice
    for i in (2, 7, 40):
        model_file, sidecar = export_instance(gen, i, tmp_path / f"c{i}.pt")
        model = torch.jit.load(str(model_file))
        obs = np.random.default_rng(i).uniform([-3, -3], [15, 16], (500, 2))
        got = model(torch.from_numpy(obs)).numpy()
        policy = gen.policy(i)
        for z in range(len(policy.edges)):
            want = policy.act(obs, edge=z)
            assert np.abs(got[z] - want).max() <= 1e-6
        doc = json.loads(sidecar.read_text())
        assert doc["path"] == list(gen.path(i))
        assert doc["policy_input"]["kind"] == "relative"
        assert doc["final_safety"]["atom"] == "avoid"


def test_issue12_log_dir_holds_every_edge_curve(choice):
    gen, _, runs = choice
    with open(runs / "iterations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    edges = {r["edge"] for r in rows}
    assert edges == {"v0->v1", "v0->v2", "v1->v3", "v2->v3"}
    # The CSV's base-policy rewards are the very curve the artifact stores.
    for entry in gen.manifest["edges"]:
        fallback = entry["training"]["safety_fallback"]
        if fallback and fallback["kept"] == "dirl":
            continue
        logged = [float(r["reward"]) for r in rows
                  if r["run"] == entry["id"] and r["phase"] == "base"]
        stored = [float("-inf") if x is None else x for x in entry["training"]["base_curve"]]
        # (the artifact rounds it to 6 decimals)
        assert logged == pytest.approx(stored, rel=1e-5, abs=1e-6) and len(logged) > 10
    times = [float(r["wall_time_s"]) for r in rows]
    assert times == sorted(times)
    with open(runs / "success.csv", newline="") as f:
        success = list(csv.DictReader(f))
    assert {r["edge"] for r in success} == edges


def test_issue12_the_api_md_example_runs(choice, tmp_path, monkeypatch, capsys):
    _, artifact, _ = choice
    text = (ROOT / "docs" / "api.md").read_text()
    marker = text.index("<!-- tested: tests/test_api.py::test_issue12_the_api_md_example_runs -->")
    block = re.search(r"```python\n(.*?)```", text[marker:], re.S).group(1)
    (tmp_path / "examples").mkdir()
    shutil.copy(ROOT / "examples" / "choice.spec", tmp_path / "examples" / "choice.spec")
    (tmp_path / "build").mkdir()
    shutil.copy(artifact, tmp_path / "build" / "choice.genrl")
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "docs/api.md", "exec"), {"__name__": "api_md"})
    out = capsys.readouterr().out
    gen, _, _ = choice
    assert "PolicyGenerator('choice'" in out and str(gen.path(7)) in out
    assert (tmp_path / "build" / "choice-7.pt").is_file()
    assert (tmp_path / "build" / "choice-7.pt.json").is_file()
