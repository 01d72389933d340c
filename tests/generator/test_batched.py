"""Batched evaluation (``generator/batched.py``) against the one-by-one path (issue 11).

An instance's rollouts use its own random stream, so batching it with others, in chunks of
any size, over any number of worker processes, changes nothing: the states are equal bit
for bit and so are the evaluations.  Checked on one-edge car2d generators trained with
``genrl`` and with ``genrl-ir`` (policies shared by every instance, actions in the goal
frame) and on a two-edge one trained with ``genrl`` (kappa on: per-instance parameters, a
path with a switch).
"""

from __future__ import annotations

import numpy as np
import pytest

from spectrl_dsl.generator import evaluate_instances, load_generator, train_to_artifact
from spectrl_dsl.generator.batched import evaluate_batch, evaluate_many
from spectrl_dsl.pipeline import compile_source
from artifact_forgery import ONE_EDGE  # noqa: I001 - tests/ on sys.path (conftest)

TWO_EDGES = """env car2d(noise = 0.05)
pred a = reach((1.5, 1), 1)
pred b = reach((2.5, 2.5), 1)
task two {
    init normal((0, 0), 0.3)
    spec achieve a; achieve b
    update_pred b shift (0.3, 0)
}
train 0..2
test 3..
learn { iterations = 8  kappa_iterations = 3  edge_rollouts = 20  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 20 }
"""


@pytest.fixture(scope="module")
def generators(trained_artifact, tmp_path_factory):
    folder = tmp_path_factory.mktemp("batched")
    train_to_artifact(compile_source(TWO_EDGES, "two.spec"), folder / "two.genrl", seed=1,
                      method="genrl")
    train_to_artifact(compile_source(ONE_EDGE, "one.spec"), folder / "ir.genrl", seed=0,
                      method="genrl-ir")
    found = {"one edge, genrl": load_generator(trained_artifact),
             "one edge, genrl-ir": load_generator(folder / "ir.genrl"),
             "two edges, genrl": load_generator(folder / "two.genrl")}
    # genrl-ir on car2d: shared policies, actions in the goal frame (env.native_actions)
    assert found["one edge, genrl-ir"].layout.frame == "goal"
    return found


INDICES = [0, 1, 2, 3, 4, 5, 6, 7, 9, 12, 2, 40]  # a repeat, a gap, a far one


@pytest.mark.parametrize("which", ["one edge, genrl", "one edge, genrl-ir", "two edges, genrl"])
def test_batched_states_and_results_equal_one_by_one(generators, which):
    gen = generators[which]
    states: dict = {}
    batched = evaluate_batch(gen, INDICES, rollouts=30, seed=7, chunk_rows=90,
                             states_out=states)  # 3 instances per chunk
    one_by_one = [gen.evaluate(i, rollouts=30, seed=7) for i in INDICES]
    assert batched == one_by_one
    for i in set(INDICES):
        alone = gen.policy(i).rollout(30, seed=7)
        assert np.array_equal(states[i], alone), f"instance {i}"
    # the chunk size does not matter either
    assert evaluate_batch(gen, INDICES, rollouts=30, seed=7, chunk_rows=10_000) == one_by_one



def test_chunks_are_bounded_in_bytes(generators, monkeypatch):
    """A chunk holds at most ``CHUNK_BYTES`` of states and noise (whole trajectories; an
    instance is never split): here 2 instances of 30 rows x 61 steps, with the same results."""
    from spectrl_dsl.generator import batched

    gen = generators["two edges, genrl"]
    expected = evaluate_batch(gen, INDICES, rollouts=30, seed=7)
    row_bytes = 8 * (61 * 2 + 60 * 2)   # car2d: 2-D states, 2-D noise, test_horizon 60
    monkeypatch.setattr(batched, "CHUNK_BYTES", 2 * 30 * row_bytes + 7)
    sizes = []
    run = batched._run_chunk
    monkeypatch.setattr(batched, "_run_chunk",
                        lambda generator, jobs, *a, **k: (sizes.append(len(jobs)),
                                                          run(generator, jobs, *a, **k)))
    assert evaluate_batch(gen, INDICES, rollouts=30, seed=7) == expected
    assert max(sizes) == 2 and sum(sizes) == len(set(INDICES))

def test_two_edge_policies_differ_per_instance(generators):
    gen = generators["two edges, genrl"]
    assert any(not np.array_equal(gen.edge_params(key, 0), gen.edge_params(key, 5))
               for key in gen.edges)  # kappa on: the batches stack per-instance parameters


def test_workers_change_nothing(generators):
    gen = generators["one edge, genrl-ir"]
    indices = list(range(0, 140))  # three blocks
    serial = list(evaluate_many(gen, indices, rollouts=8, seed=2, workers=1))
    assert list(evaluate_many(gen, indices, rollouts=8, seed=2, workers=2)) == serial
    assert serial == [gen.evaluate(i, rollouts=8, seed=2) for i in indices]


def test_evaluate_instances_is_the_one_by_one_protocol(generators):
    gen = generators["two edges, genrl"]
    got = list(evaluate_instances(gen, [(0, 2), (1, 4), (6, None)], rollouts=10, seed=3))
    expected, seen = [], set()
    for i in [0, 1, 2, 3, 4]:
        if i not in seen:
            seen.add(i)
            expected.append(gen.evaluate(i, rollouts=10, seed=3))
    failures, i = 0, 6
    while failures < gen.settings["max_failures"]:
        r = gen.evaluate(i, rollouts=10, seed=3)
        expected.append(r)
        failures = 0 if r.passed else failures + 1
        i += 1
    assert got == expected


def test_few_costly_instances_are_spread_over_workers(generators, monkeypatch):
    """A range of few instances with many transitions each (acrobot's) is split over the
    worker processes instead of staying in one block; the results do not change."""
    from spectrl_dsl.generator import batched
    from spectrl_dsl.generator import generator as module

    gen = generators["two edges, genrl"]
    requested = [(0, 2), (3, None)]
    serial = list(evaluate_instances(gen, requested, rollouts=10, seed=3, workers=1))
    monkeypatch.setattr(module, "PARALLEL_TRANSITIONS", 1)   # every instance is costly
    calls = []
    many = batched.evaluate_many

    def spy(generator, indices, *args, **kwargs):
        calls.append((list(indices), kwargs.get("workers"), kwargs.get("block")))
        return many(generator, indices, *args, **kwargs)

    monkeypatch.setattr(batched, "evaluate_many", spy)
    assert list(evaluate_instances(gen, requested, rollouts=10, seed=3, workers=2)) == serial
    assert calls[0] == ([0, 1, 2], 2, 2)                 # the closed range, in blocks of 2
    assert calls[1] == (list(range(3, 67)), 2, 32)       # the open range's first block



@pytest.mark.slow
def test_an_open_range_evaluated_by_forked_workers_ends(tmp_path):
    """``spectrl run examples/choice.spec`` (its open test range): training opens a GNU
    OpenMP thread team in this process, the open range's later blocks go to forked workers,
    which hung for good in their first parallel region (stacking 64 instances' parameters
    is past torch's grain), so the command never ended. The workers now run on one thread."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, SPECTRL_EVAL_WORKERS="2",
               PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    try:
        done = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", "run",
                               str(root / "examples/choice.spec"), "-o",
                               str(tmp_path / "choice.genrl"), "-q"],
                              capture_output=True, text=True, env=env, timeout=150)
    except subprocess.TimeoutExpired:
        pytest.fail("spectrl run of an open range never ended")
    assert done.returncode == 0, done
    assert "successful train 6/6" in done.stdout, done.stdout
