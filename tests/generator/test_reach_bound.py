"""The reachability bound (``envs/reach.py``): instances no start state can reach are
decided without rollouts, with exactly the result the rollouts give (success 0).

The spec's goal moves 1.5 per instance and a rollout has 10 steps of at most
``max_speed + noise = 1.1`` per axis: from a start within 0.3 of the origin, the goal of
instance 7 (its box begins at x = 12.5) is out of reach, instance 6's (x = 11) is not.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import spectrl  # noqa: I001 - tests/ on sys.path (conftest)
from spectrl_dsl.envs import make_env
from spectrl_dsl.envs.reach import out_of_reach, target_box
from spectrl_dsl.generator import evaluate_instances, load_generator, train_to_artifact
from spectrl_dsl.generator.batched import evaluate_batch
from spectrl_dsl.pipeline import compile_source
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, TrueP

FAR = """env car2d(noise = 0.1)
pred goal = reach((3, 0), 1)
task far {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (1.5, 0)
}
train 0..2
test 3..
learn { iterations = 3  kappa_iterations = 3  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 40  test_horizon = 10 }
"""
INDICES = list(range(16))
OUT_OF_REACH = set(range(7, 16))


@pytest.fixture(scope="module")
def far(tmp_path_factory):
    path = tmp_path_factory.mktemp("reach") / "far.genrl"
    train_to_artifact(compile_source(FAR, "far.spec"), path, seed=0)
    return path


def _without_flag(results):
    return [dataclasses.replace(r, out_of_reach=False) for r in results]


def test_bound_decides_exactly_the_far_instances_with_the_rollouts_result(far):
    gen = load_generator(far)
    bounded = evaluate_batch(gen, INDICES, seed=4)
    rolled = evaluate_batch(gen, INDICES, seed=4, bound=False)
    assert {r.index for r in bounded if r.out_of_reach} == OUT_OF_REACH
    assert not any(r.out_of_reach for r in rolled)
    assert _without_flag(bounded) == rolled   # the same numbers, rollouts or not
    assert all(r.success == 0.0 and not r.passed for r in rolled if r.index in OUT_OF_REACH)
    assert bounded[6].rollouts == 40 and not bounded[6].out_of_reach
    # one by one: the same decision
    assert [gen.evaluate(i, seed=4) for i in INDICES] == bounded
    assert [gen.evaluate(i, seed=4, bound=False) for i in INDICES] == rolled


def test_open_range_protocol_unchanged_by_the_bound(far):
    gen = load_generator(far)
    with_bound = list(evaluate_instances(gen, [(3, None)], seed=1))
    without = list(evaluate_instances(gen, [(3, None)], seed=1, bound=False))
    assert _without_flag(with_bound) == without
    assert any(r.out_of_reach for r in with_bound)


def test_target_boxes():
    reach_pt = Atom("reach", (("target", (3.0, 4.0)), ("eps", 0.5)))
    lo, hi = target_box(reach_pt)
    assert lo.tolist() == [2.5, 3.5] and hi.tolist() == [3.5, 4.5]
    ball = Atom("reach", (("target", Ball((1.0, 1.0), 2.0)), ("eps", None)))
    assert [a.tolist() for a in target_box(ball)] == [[-1.0, -1.0], [3.0, 3.0]]
    inside = Atom("inside", (("region", Box((0.0, 0.0), (1.0, 2.0))),))
    avoid = Atom("avoid", (("region", Box((0.0, 0.0), (1.0, 2.0))),))
    angle = Atom("reach_angle", (("target", 0.0), ("eps", 0.1)))
    assert [a.tolist() for a in target_box(inside)] == [[0.0, 0.0], [1.0, 2.0]]
    assert target_box(avoid) is None and target_box(angle) is None and target_box(TrueP()) is None
    # and: either bounded side bounds it; two boxes: their intersection
    assert [a.tolist() for a in target_box(AndP(reach_pt, avoid))] == [[2.5, 3.5], [3.5, 4.5]]
    lo, hi = target_box(AndP(reach_pt, inside))
    assert np.any(lo > hi)   # disjoint: no position satisfies both
    # or: the box around both, unbounded if either side is
    assert [a.tolist() for a in target_box(OrP(reach_pt, inside))] == [[0.0, 0.0], [3.5, 4.5]]
    assert target_box(OrP(reach_pt, avoid)) is None


def test_car2d_never_moves_further_than_its_step_bound():
    env = make_env("car2d", {"noise": 0.3, "max_speed": 0.7})
    rng = np.random.default_rng(0)
    starts = rng.normal(size=(2000, 2))
    states = starts
    horizon = 25
    for _ in range(horizon):  # extreme and random actions, the noise at its widest
        actions = rng.choice([-1.0, 1.0, 0.3], size=(2000, 2))
        states = env.step(states, actions, rng)
    bound = env.position_step_bound()
    assert bound.tolist() == [1.0, 1.0]
    assert np.all(np.abs(states - starts) <= horizon * bound)
    # a target at full speed's reach is not ruled out; one past the bound is
    near = Atom("reach", (("target", (0.0, 0.0)), ("eps", 0.01)))
    far_away = Atom("reach", (("target", (60.0, 0.0)), ("eps", 1.0)))
    origin = np.zeros((5, 2))
    assert not out_of_reach(env, origin, [near], None, horizon)
    assert out_of_reach(env, origin, [near, far_away], None, horizon)
    assert not out_of_reach(env, origin, [far_away], None, 59)  # 59 * 1.0 + 1 reaches x = 59
    assert out_of_reach(env, origin, [far_away], None, 58)
    # environments without a bound are never decided
    assert not out_of_reach(make_env("pendulum", {}), np.zeros((3, 2)), [far_away], None, 1)


def test_cli_marks_out_of_reach_and_rollout_all_rolls_them_out(far, capsys):
    assert spectrl("eval", str(far), "--instances", "0..15", "--json", "-q") == 0
    a = json.loads(capsys.readouterr().out)
    assert spectrl("eval", str(far), "--instances", "0..15", "--json", "-q", "--rollout-all") == 0
    b = json.loads(capsys.readouterr().out)
    assert a["summary"]["out_of_reach"] == len(OUT_OF_REACH) and b["summary"]["out_of_reach"] == 0
    assert [r["out_of_reach"] for r in a["results"]] == [r["instance"] in OUT_OF_REACH
                                                         for r in a["results"]]
    assert [r["success"] for r in a["results"]] == [r["success"] for r in b["results"]]
    assert spectrl("eval", str(far), "--instances", "5..9", "-q") == 0
    table = capsys.readouterr().out
    assert "3 instance(s) out of reach" in table and "0.000*" in table


def test_eval_worker_processes_end_without_a_word(far):
    # eleven blocks over two forked worker processes; the pool's SIGTERM at its end is
    # silent (before, each worker printed a Terminated traceback)
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, SPECTRL_EVAL_WORKERS="2",
               PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.spectrl", "eval", str(far),
                           "--instances", "0..640", "-q", "--json"],
                          capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    # (instances 0..6 are within reach; the kappa unroll stays finite up to instance 891,
    # so every other one of the 641 is decided out of reach without rollouts)
    assert json.loads(done.stdout)["summary"]["out_of_reach"] == 641 - 7
