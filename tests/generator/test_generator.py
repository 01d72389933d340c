"""The policy generator: determinism, interrupt/resume, policy(i), evaluation protocol, e2e."""

import numpy as np
import pytest

from spectrl_dsl.generator import (ArtifactError, evaluate_instances, load_generator,
                                   train_to_artifact)
from spectrl_dsl.generator.batched import BLOCK
from spectrl_dsl.generator.generator import Evaluation, checkpoint_path, open_block
from spectrl_dsl.learn.genrl import TrainingInterrupted
from spectrl_dsl.pipeline import compile_source

TWO_EDGES = """env car2d
pred a = reach((3, 0), 1)
pred b = reach((3, 3), 1)
task two {
    init normal((0, 0), 0.3)
    spec achieve a; achieve b
    update_init shift (0.2, 0)
}
train 0..2
test 3..
learn { iterations = 6  kappa_iterations = 4  edge_rollouts = 30  train_rollouts = 2
        directions = 6  top_directions = 3  hidden = (8, 8)  rollouts = 50 }
"""


def _ir():
    return compile_source(TWO_EDGES, "two.spec")


def test_same_seed_gives_a_byte_identical_artifact(tmp_path):
    _, a = train_to_artifact(_ir(), tmp_path / "a.genrl", seed=3)
    _, b = train_to_artifact(_ir(), tmp_path / "b.genrl", seed=3)
    _, c = train_to_artifact(_ir(), tmp_path / "c.genrl", seed=4)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_interrupt_after_the_first_edge_then_resume_gives_the_same_artifact(tmp_path):
    _, whole = train_to_artifact(_ir(), tmp_path / "whole.genrl", seed=1)
    target = tmp_path / "cut.genrl"
    finished = []

    def progress(event):
        if event.kind == "end" and event.phase == "edge":
            finished.append(event.label)
            raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted) as info:
        train_to_artifact(_ir(), target, seed=1, progress=progress)
    assert finished == ["v0->v1"] and list(info.value.completed) == [("v0", "v1")]
    assert checkpoint_path(target).exists() and not target.exists()
    with pytest.raises(ArtifactError, match="checkpoint"):
        load_generator(checkpoint_path(target))
    seen = []
    train_to_artifact(_ir(), target, seed=1, resume=True,
                      progress=lambda e: seen.append((e.phase, e.label)) if e.kind == "start" else None)
    assert ("base", "v0->v1") not in seen and ("base", "v1->v2") in seen  # not trained again
    assert target.read_bytes() == whole.read_bytes()
    assert not checkpoint_path(target).exists()


def test_resume_refuses_a_checkpoint_of_other_settings(tmp_path):
    target = tmp_path / "x.genrl"

    def stop(event):
        if event.kind == "end" and event.phase == "edge":
            raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted):
        train_to_artifact(_ir(), target, seed=1, progress=stop)
    with pytest.raises(ArtifactError, match="other settings or seed"):
        train_to_artifact(_ir(), target, seed=2, resume=True)
    with pytest.raises(ArtifactError, match="no checkpoint"):
        train_to_artifact(_ir(), tmp_path / "none.genrl", resume=True)


def test_loaded_generator_gives_each_instance_its_own_runnable_policy(tmp_path):
    _, path = train_to_artifact(_ir(), tmp_path / "g.genrl", seed=0)
    gen = load_generator(path)
    p0, p2 = gen.policy(0), gen.policy(2)
    assert p0.path == ("v0", "v1", "v2") and p0.edges == (("v0", "v1"), ("v1", "v2"))
    assert not np.allclose(p0.params.numpy(), p2.params.numpy())  # kappa unrolled twice
    actions = p0(np.zeros((5, 2)), edge=1)
    assert actions.shape == (5, 2) and np.all(np.abs(actions) <= 1)
    states = p2.rollout(7, seed=1)
    assert states.shape == (7, gen.settings["test_horizon"] + 1, 2)
    np.testing.assert_array_equal(states, p2.rollout(7, seed=1))
    # The instance's initial distribution is used: instance 2 starts near (0.4, 0).
    assert abs(states[:, 0, 0].mean() - 0.4) < 0.3
    p = p2.success_probability(40, seed=1)
    assert p == pytest.approx(float(p2.successes(p2.rollout(40, seed=1)).mean()))
    result = gen.evaluate(2, rollouts=40, seed=1)
    assert result.success == p and result.train and result.path == p2.path


class _Stub:
    settings = {"max_failures": 2}

    def __init__(self, passing, last=None):
        self.passing, self.last, self.asked = set(passing), last, []

    def evaluate(self, i, rollouts=None, seed=None):
        self.asked.append(i)
        if self.last is not None and i > self.last:
            return Evaluation(i, (), 0.0, 0, False, False, error="out of range")
        return Evaluation(i, ("v0", "v1"), 1.0 if i in self.passing else 0.0, 10,
                          i in self.passing, False)


def test_open_ranges_stop_after_max_failures_consecutive_failures():
    stub = _Stub(passing={0, 1, 3, 6})
    results = list(evaluate_instances(stub, [(0, 1), (2, None)]))
    # 2 fails, 3 passes (the count restarts), 4 and 5 fail: stop before 6.
    assert stub.asked == [0, 1, 2, 3, 4, 5]
    assert [r.passed for r in results] == [True, True, False, True, False, False]
    stub = _Stub(passing={0, 1, 2}, last=2)
    assert [r.index for r in evaluate_instances(stub, [(1, None)])] == [1, 2, 3]  # 3 does not exist
    stub = _Stub(passing=set())
    assert [r.index for r in evaluate_instances(stub, [(0, 1), (0, 2)])] == [0, 1, 2]  # once each



def test_open_block_sizes():
    # the failures still needed to end the range, at least OPEN_BLOCK_ROWS rows
    assert open_block(0, 0, 5, 1000) == 5
    assert open_block(0, 3, 5, 1000) == 4        # 2 needed; 4 x 1000 rows at least
    assert open_block(0, 4, 5, 100_000) == 1
    assert open_block(0, 0, 5, 10) == BLOCK      # 400 instances of 10 rows, at most BLOCK
    # after a block of passes: twice that block, up to BLOCK
    assert open_block(5, 0, 5, 1000) == 10
    assert open_block(40, 0, 5, 1000) == BLOCK


def test_open_range_rolls_out_nothing_past_its_end(monkeypatch):
    """Batched open ranges: blocks from ``open_block``; what they roll out is what the range
    reports (the failures that end it are never followed by more instances)."""
    from spectrl_dsl.generator import batched

    passing = set(range(12)) | {13}       # 12 fails, 13 passes, 14.. fail
    blocks = []

    def fake_batch(generator, indices, *args, **kwargs):
        blocks.append(list(indices))
        return [Evaluation(i, ("v0", "v1"), float(i in passing), 1000, i in passing, False)
                for i in indices]

    monkeypatch.setattr(batched, "evaluate_batch", fake_batch)
    monkeypatch.setattr(batched, "can_batch", lambda generator: True)
    stub = _Stub(passing)
    stub.settings = {"max_failures": 5, "rollouts": 1000, "test_horizon": 60}
    # in this process (a costly block would be spread over the workers, whose calls of the
    # fake are theirs: tests/generator/test_batched.py)
    results = list(evaluate_instances(stub, [(0, None)], workers=1))
    assert [r.index for r in results] == list(range(19))    # 14..18: five failures
    assert blocks == [list(range(5)), list(range(5, 15)), list(range(15, 19))]
    assert stub.asked == []

SMALL_CAR = """env car2d
pred goal = reach((3, 5), 1)
task reach_moving {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_init shift (0.5, 0)
}
train 0..3
test 4..
"""


@pytest.mark.slow
def test_end_to_end_small_car2d_spec_succeeds_on_training_and_unseen_instances(tmp_path):
    """Default settings (only fewer test rollouts): all 4 training instances and at
    least one unseen instance succeed."""
    ir = compile_source(SMALL_CAR, "reach_moving.spec")
    _, path = train_to_artifact(ir, tmp_path / "r.genrl", {"rollouts": 300})
    gen = load_generator(path)
    results = list(evaluate_instances(gen, [(0, 3), (4, None)]))
    train = [r for r in results if r.train]
    unseen = [r for r in results if not r.train]
    assert [r.passed for r in train] == [True] * 4, [(r.index, r.success) for r in train]
    assert sum(r.passed for r in unseen) >= 1, [(r.index, r.success) for r in unseen]


def test_a_retrained_base_policy_survives_interrupt_and_resume(tmp_path):
    """The record of a base policy trained again (docs/algorithm.md, "Safety penalty")
    is part of the checkpoint: resuming after that edge gives the same artifact."""
    import json
    import zipfile

    settings = {"iterations": 4}  # with seed 2, v0->v1's first base policy fails instance 0
    _, whole = train_to_artifact(_ir(), tmp_path / "whole.genrl", settings, seed=2)
    edges = json.loads(zipfile.ZipFile(whole).read("manifest.json"))["edges"]
    fallback = {e["id"]: e["training"]["safety_fallback"] for e in edges}["v0->v1"]
    assert fallback and fallback["kept"] == "dirl"
    target = tmp_path / "cut.genrl"

    def stop_after_first_edge(event):
        if event.kind == "end" and event.phase == "edge":
            raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted):
        train_to_artifact(_ir(), target, settings, seed=2, progress=stop_after_first_edge)
    train_to_artifact(_ir(), target, settings, seed=2, resume=True)
    assert target.read_bytes() == whole.read_bytes()
