"""Edges learned in worker processes as soon as their start states exist
(``learn/parallel.py``): the same artifact, bit for bit, for any number of workers;
progress, interrupts, errors and resume.
"""

from __future__ import annotations

import multiprocessing
import time

import networkx as nx
import pytest

from cli_helpers import spectrl  # noqa: I001 - tests/ on sys.path (conftest)
from spectrl_dsl.generator import train_to_artifact
from spectrl_dsl.generator.generator import checkpoint_path
from spectrl_dsl.learn import genrl
from spectrl_dsl.learn.genrl import TrainingError, TrainingInterrupted, vertex_levels
from spectrl_dsl.pipeline import compile_source

#: two levels of two edges: v0->v1 and v0->v2, then v1->v3 and v2->v3
BRANCHES = """env car2d
pred a = reach((1.5, 1), 1)
pred b = reach((1.5, -1), 1)
pred c = reach((2.5, 0), 1.2)
task branches {
    init normal((0, 0), 0.3)
    spec (achieve a or achieve b); achieve c
    update_pred c shift (0.2, 0)
}
train 0..2
test 3..
learn { iterations = 8  kappa_iterations = 2  edge_rollouts = 12  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 20 }
"""


def _ir():
    return compile_source(BRANCHES, "branches.spec")


def test_vertex_levels():
    g = nx.DiGraph([("v0", "v1"), ("v0", "v2"), ("v1", "v3"), ("v2", "v3"), ("v3", "v4"),
                    ("v0", "v4")])
    assert vertex_levels(["v0", "v1", "v2", "v3", "v4"], g) == [["v0"], ["v1", "v2"], ["v3"],
                                                                 ["v4"]]
    # a canonical order that interleaves levels: each level keeps that order
    g = nx.DiGraph([("a", "b"), ("b", "c"), ("a", "d")])
    assert vertex_levels(["a", "b", "c", "d"], g) == [["a"], ["b", "d"], ["c"]]


@pytest.mark.parametrize("method", ["genrl-ir", "genrl"])
def test_workers_give_the_same_artifact_and_events(tmp_path, method):
    events = {1: [], 2: []}
    for workers in (1, 2):
        train_to_artifact(_ir(), tmp_path / f"w{workers}.genrl", seed=3, method=method,
                          workers=workers, progress=events[workers].append)
    assert (tmp_path / "w1.genrl").read_bytes() == (tmp_path / "w2.genrl").read_bytes()
    assert multiprocessing.active_children() == []
    # every event reaches the callback (progress bars, --log-dir), in another order

    def key(e):
        return (e.kind, e.phase, e.label, repr(sorted(e.info.items())))
    assert sorted(map(key, events[2])) == sorted(map(key, events[1]))
    ends = {w: [e.label for e in events[w] if e.kind == "end" and e.phase == "edge"]
            for w in (1, 2)}
    assert ends[1] == ["v0->v1", "v0->v2", "v1->v3", "v2->v3"]   # one worker: level by level
    # with two, an edge ends after the edge into its source, in whatever order they finish
    assert sorted(ends[2]) == ends[1]
    assert ends[2].index("v0->v1") < ends[2].index("v1->v3")
    assert ends[2].index("v0->v2") < ends[2].index("v2->v3")


class _Gated(genrl.GenRL):
    """GenRL whose ``v0->v2`` waits (at most 20 s) for ``v1->v3`` to start: it can only
    see that if ``v1->v3`` starts while ``v0->v2`` still trains."""

    def __init__(self, folder):
        super().__init__()
        self.folder = folder

    def train_edge(self, problem, key, seed, report):
        if key == ("v1", "v3"):
            (self.folder / "v1-v3 started").touch()
        if key == ("v0", "v2"):
            deadline = time.monotonic() + 20
            while not (self.folder / "v1-v3 started").exists() and time.monotonic() < deadline:
                time.sleep(0.02)
            if (self.folder / "v1-v3 started").exists():
                (self.folder / "v0-v2 saw it").touch()
        return super().train_edge(problem, key, seed, report)


def test_an_edge_starts_once_its_source_is_measured_while_others_still_train(tmp_path):
    gated = genrl.train(_ir(), seed=3, method=_Gated(tmp_path), workers=2)
    assert (tmp_path / "v0-v2 saw it").exists()
    # and the result is the one without any waiting
    plain = genrl.train(_ir(), seed=3, method="genrl", workers=1)
    assert gated.edge_success == plain.edge_success
    assert list(gated.edge_success) == list(plain.edge_success) == [
        ("v0", "v1"), ("v0", "v2"), ("v1", "v3"), ("v2", "v3")]
    assert all(bool((gated.edges[k].base == plain.edges[k].base).all()) for k in plain.edges)


def test_the_guard_learner_is_imported_while_the_first_workers_train(monkeypatch):
    """With workers and a CPU none of them needs, this process imports scikit-learn (guards)
    while it waits for the first edges, once, and never in a worker; with as many workers
    as CPUs, or in-process training, it leaves the import for the guards."""
    import os

    from spectrl_dsl.learn import parallel

    calls = []
    monkeypatch.setattr(genrl, "import_learner", lambda: calls.append(os.getpid()))
    started = []
    original = parallel._run

    def run(method, jobs, *args):
        started.append([key for key, _ in jobs])
        return original(method, jobs, *args)

    monkeypatch.setattr(parallel, "_run", run)
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 3)
    spare = genrl.train(_ir(), seed=3, method="genrl-ir", workers=2)
    assert calls == [os.getpid()] and started == [[("v0", "v1"), ("v0", "v2")]]   # one import
    calls.clear()
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 2)
    busy = genrl.train(_ir(), seed=3, method="genrl-ir", workers=2)
    assert calls == [] and len(started) == 2
    assert busy.guards == spare.guards
    genrl.train(_ir(), seed=3, method="genrl-ir", workers=1)
    assert calls == []


def test_interrupt_stops_the_workers_and_keeps_finished_edges(tmp_path):
    ended = []

    def progress(event):   # Ctrl-C as the first edge ends (the other one still trains)
        if event.kind == "end" and event.phase == "edge":
            ended.append(tuple(event.label.split("->")))
            raise KeyboardInterrupt

    path = tmp_path / "g.genrl"
    with pytest.raises(TrainingInterrupted) as info:
        train_to_artifact(_ir(), path, seed=3, method="genrl-ir", workers=2, progress=progress)
    assert ended[0] in info.value.completed and ended[0][0] == "v0"
    assert len(info.value.completed) < 4
    assert multiprocessing.active_children() == []
    assert checkpoint_path(path).exists()
    # resuming a genrl-ir checkpoint (bias-free "odd" policies) gives the uninterrupted result
    train_to_artifact(_ir(), path, seed=3, method="genrl-ir", workers=2, resume=True)
    train_to_artifact(_ir(), tmp_path / "whole.genrl", seed=3, method="genrl-ir", workers=1)
    assert path.read_bytes() == (tmp_path / "whole.genrl").read_bytes()
    assert not checkpoint_path(path).exists()


class _Failing(genrl.GenRL):
    def train_edge(self, problem, key, seed, report):
        if key == ("v0", "v2"):
            raise TrainingError("edge v0->v2 cannot be learned here")
        return super().train_edge(problem, key, seed, report)


def test_an_error_in_a_worker_is_raised_here():
    with pytest.raises(TrainingError, match="edge v0->v2 cannot be learned here"):
        genrl.train(_ir(), seed=3, method=_Failing(), workers=2)
    assert multiprocessing.active_children() == []


def test_cli_jobs_option(tmp_path, capsys):
    spec = tmp_path / "branches.spec"
    spec.write_text(BRANCHES)
    assert spectrl("train", str(spec), "-o", str(tmp_path / "a.genrl"), "--jobs", "2", "-q") == 0
    assert spectrl("train", str(spec), "-o", str(tmp_path / "b.genrl"), "--jobs", "1", "-q") == 0
    assert (tmp_path / "a.genrl").read_bytes() == (tmp_path / "b.genrl").read_bytes()
    assert spectrl("train", str(spec), "--jobs", "0") == 2
    assert "--jobs" in capsys.readouterr().err


#: the level after v0 holds v1 (every training instance reaches it) and v2 (only instance
#: 0: b moves 20 away per instance, out of a 15-step reach)
UNEVEN = BRANCHES.replace("update_pred c shift (0.2, 0)", "update_pred b shift (0, -20)")


class _Checking(genrl.GenRL):
    """GenRL that checks each edge is measured on its own vertex's instances."""

    def problem(self, ir, instances, reachable, key, pool, horizon):
        self.seen = getattr(self, "seen", {})
        self.seen[key] = tuple(reachable)
        return super().problem(ir, instances, reachable, key, pool, horizon)

    def instance_params(self, result, instances):
        assert tuple(instances) == self.seen[result.key], result.key
        return super().instance_params(result, instances)


@pytest.mark.parametrize("workers", [1, 2])
def test_each_edge_is_measured_on_its_own_vertex_instances(workers):
    method = _Checking()
    genrl.train(compile_source(UNEVEN, "uneven.spec"), seed=3, method=method, workers=workers)
    assert method.seen[("v1", "v3")] != method.seen[("v2", "v3")]  # the level is uneven
