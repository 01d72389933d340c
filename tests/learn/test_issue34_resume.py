"""No lost work (issue 34): a checkpoint holds each edge in progress (its ARS runs' states),
so SIGTERM or Ctrl-C loses at most the ARS iteration under way and ``--resume`` ends with
the artifact of an uninterrupted run; ``iterations`` bounds every ARS phase of every method.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from artifact_forgery import forge  # noqa: I001 - tests/ on sys.path (conftest)
from spectrl_dsl.generator import train_to_artifact
from spectrl_dsl.generator.artifact import ArtifactError, read_artifact
from spectrl_dsl.generator.generator import checkpoint_path
from spectrl_dsl.learn import genrl
from spectrl_dsl.learn.ars import ARSConfig
from spectrl_dsl.learn.training import TrainingError, TrainingInterrupted
from spectrl_dsl.pipeline import compile_source
from cli_helpers import TINY_SPEC
from test_parallel import BRANCHES as PARALLEL_BRANCHES

ROOT = Path(__file__).resolve().parents[2]


def _with_budget_slots(spec: str, learn_line: str) -> str:
    """``spec`` with ``learn_line``'s iteration counts made the slots ``_spec`` fills."""
    assert learn_line in spec
    return spec.replace(learn_line, "iterations = ITER  kappa_iterations = KAPPA")


#: two edges in a chain (each trained in the main process): the CLI tests' tiny spec
CHAIN = _with_budget_slots(TINY_SPEC, "iterations = 4  kappa_iterations = 3")

#: v0->v1 and v0->v2 at once (worker processes with two workers), then v1->v3 and v2->v3
BRANCHES = _with_budget_slots(PARALLEL_BRANCHES.replace("test 3..\n", "test 3..4\n"),
                              "iterations = 8  kappa_iterations = 2")


def _spec(text: str, iterations: int, kappa: int | None) -> str:
    text = text.replace("ITER", str(iterations))
    if kappa is None:
        return text.replace("  kappa_iterations = KAPPA", "")
    return text.replace("KAPPA", str(kappa))


def _stop_at(phase: str, count: int):
    """A progress callback that raises Ctrl-C's KeyboardInterrupt at the ``count``-th
    iteration of the first ``phase`` run; ``seen`` records which run and when."""
    seen: dict = {}

    def progress(event):
        if event.kind == "advance" and event.phase == phase and not seen.get("label"):
            seen[event.label] = seen.get(event.label, 0) + 1
            if seen[event.label] == count:
                seen["label"] = event.label
                raise KeyboardInterrupt
    return progress, seen


@pytest.mark.parametrize("method, workers, spec, phase", [
    ("genrl", 1, CHAIN, "kappa"),
    ("genrl-ir", 1, CHAIN, "base"),
    ("genrl", 2, BRANCHES, "kappa"),
    ("genrl-ir", 2, BRANCHES, "base"),
])
def test_an_interrupt_inside_an_edge_keeps_its_ars_state_and_resumes_exactly(
        tmp_path, method, workers, spec, phase):
    ir = compile_source(_spec(spec, 12, 9), "t.spec")
    whole = tmp_path / "whole.genrl"
    train_to_artifact(ir, whole, seed=3, method=method, workers=1)

    path = tmp_path / "t.genrl"
    progress, seen = _stop_at(phase, 5)
    with pytest.raises(TrainingInterrupted) as info:
        train_to_artifact(ir, path, seed=3, method=method, workers=workers, progress=progress)
    label = seen["label"]
    key = tuple(label.split(" ")[0].split("->"))
    assert key not in info.value.completed and key in info.value.partial
    runs = info.value.partial[key]
    assert not runs[-1].done and all(r.done for r in runs[:-1])
    # nothing the run reported done is lost (a worker may be ahead of what was reported)
    assert runs[-1].iteration >= 5
    manifest, _ = read_artifact(checkpoint_path(path))
    saved = {(e["source"], e["dest"]): e["runs"] for e in manifest["in_progress"]}
    assert [r["iteration"] for r in saved[key]] == [r.iteration for r in runs]

    events = []
    train_to_artifact(ir, path, seed=3, method=method, workers=workers, resume=True,
                      progress=events.append)
    assert path.read_bytes() == whole.read_bytes()
    assert not checkpoint_path(path).exists()
    # the interrupted run's iterations are replayed (not run again), the rest are run
    mine = [e for e in events if e.kind == "advance" and (e.phase, e.label) == (phase, label)]
    replayed = [e for e in mine if e.info.get("resumed")]
    ran = [e for e in mine if not e.info.get("resumed")]
    assert len(replayed) == runs[-1].iteration and len(replayed) + len(ran) <= 12


def test_a_second_interrupt_keeps_the_first_checkpoints_progress(tmp_path):
    """Resumed, then interrupted again before the edge in progress is reached again (here:
    at once): the new checkpoint still holds that edge's saved state."""
    ir = compile_source(_spec(CHAIN, 12, 9), "t.spec")
    path = tmp_path / "t.genrl"
    progress, _ = _stop_at("base", 4)
    with pytest.raises(TrainingInterrupted):
        train_to_artifact(ir, path, seed=3, method="genrl", workers=1, progress=progress)
    first = read_artifact(checkpoint_path(path))[0]["in_progress"]

    def at_once(event):
        raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted):
        train_to_artifact(ir, path, seed=3, method="genrl", workers=1, resume=True,
                          progress=at_once)
    again = read_artifact(checkpoint_path(path))[0]["in_progress"]
    assert [[r["iteration"] for r in e["runs"]] for e in again] == \
        [[r["iteration"] for r in e["runs"]] for e in first] == [[4]]


# --------------------------------------------------------------------------- SIGTERM, CLI

_PROGRESS = re.compile(r"progress \[[^\]]*\]: base policy (\S+) (\d+)/(\d+)")


def _read_lines(stream, lines: list) -> None:
    for line in stream:
        lines.append(line)


@pytest.mark.slow
@pytest.mark.parametrize("spec, jobs, group", [(CHAIN, 1, False), (BRANCHES, 2, False),
                                               (BRANCHES, 2, True)])
def test_sigterm_mid_edge_then_resume_redoes_no_finished_iteration(tmp_path, spec, jobs, group):
    """``spectrl train`` gets SIGTERM once an edge's base policy has run some of its 150
    iterations: exit 143, and the checkpoint holds that run at (at least) the iteration its
    progress last showed; ``spectrl run --resume`` finishes with the uninterrupted artifact.
    With two jobs the first two edges train in worker processes, which the main process
    asks for their state; ``group``: SIGTERM goes to every process (a batch scheduler's time
    limit), the workers' too."""
    text = _spec(spec, 150, 2)
    (tmp_path / "t.spec").write_text(text)
    env = dict(os.environ, SPECTRL_PROGRESS_INTERVAL="0",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl"]
    proc = subprocess.Popen([*command, "train", "t.spec", "-o", "t.genrl", "--method", "genrl",
                             "--jobs", str(jobs)], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=group)
    lines: list[str] = []
    reader = threading.Thread(target=_read_lines, args=(proc.stderr, lines), daemon=True)
    reader.start()
    deadline = time.monotonic() + 90
    at_signal = None
    while time.monotonic() < deadline and proc.poll() is None:
        counts = [(m.group(1), int(m.group(2))) for m in map(_PROGRESS.search, list(lines)) if m]
        if any(n >= 5 for _, n in counts):
            at_signal = dict(counts)
            if group:
                os.killpg(proc.pid, signal.SIGTERM)
            else:
                proc.send_signal(signal.SIGTERM)
            break
        time.sleep(0.02)
    assert at_signal is not None, "".join(lines)
    assert proc.wait(timeout=120) == 143, "".join(lines)
    reader.join(timeout=10)
    err = "".join(lines)
    assert "checkpoint saved to" in err and "Traceback" not in err, err
    reached: dict[str, int] = {}
    for m in map(_PROGRESS.search, lines):
        if m:
            reached[m.group(1)] = max(reached.get(m.group(1), 0), int(m.group(2)))

    manifest, _ = read_artifact(tmp_path / "t.genrl.ckpt")
    assert manifest["edges"] == []   # no edge had finished ...
    saved = {e["id"]: e["runs"] for e in manifest["in_progress"]}
    for edge, count in at_signal.items():   # ... and every one in progress is kept
        runs = saved[edge]
        assert len(runs) == 1 and not runs[0]["done"]
        # every iteration the progress showed done is in the checkpoint: at most the
        # iteration under way at the signal is done again
        assert count <= reached[edge] <= runs[0]["iteration"] < 150, (edge, reached, runs)

    resumed = subprocess.run([*command, "run", "t.spec", "-o", "t.genrl", "--method", "genrl",
                              "--resume", "--jobs", str(jobs), "-q"], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    assert not (tmp_path / "t.genrl.ckpt").exists()
    whole = tmp_path / "whole.genrl"
    train_to_artifact(compile_source(text, "t.spec"), whole, method="genrl", workers=1)
    assert (tmp_path / "t.genrl").read_bytes() == whole.read_bytes()


# --------------------------------------------------------------------------- bad checkpoints


@pytest.fixture
def interrupted(tmp_path):
    """A checkpoint of CHAIN (genrl) interrupted at the 3rd base iteration of v0->v1."""
    ir = compile_source(_spec(CHAIN, 6, 3), "t.spec")
    path = tmp_path / "t.genrl"
    progress, _ = _stop_at("base", 3)
    with pytest.raises(TrainingInterrupted):
        train_to_artifact(ir, path, seed=0, method="genrl", progress=progress)
    return ir, path, checkpoint_path(path)


def _run(entry):
    return entry["in_progress"][0]["runs"][0]


@pytest.mark.parametrize("mutate, message", [
    (lambda m, t: _run(m).update(iteration=4), "must be int64 of shape [4, n]"),
    (lambda m, t: _run(m).update(done="yes"), "'done' must be true or false"),
    (lambda m, t: _run(m).update(key="x"), "is not a run fingerprint"),
    (lambda m, t: _run(m).update(lr=-1.0), "lr must be positive"),
    (lambda m, t: _run(m)["objective"].update(rng={"bit_generator": "PCG64", "state": 3}),
     "is not a generator state"),
    (lambda m, t: _run(m)["objective"].pop("best_norm"), "go together"),
    (lambda m, t: t.update({_run(m)["tensors"]["generator"]:
                            torch.zeros(5056, dtype=torch.uint8)}), "generator state is refused"),
    (lambda m, t: t.update({_run(m)["tensors"]["theta"]: torch.zeros(3)}), "expected [3]"),
    (lambda m, t: m.update(in_progress={}), "must be a JSON array"),
    (lambda m, t: m["in_progress"].append(m["in_progress"][0]), "appears twice"),
])
def test_forged_in_progress_state_is_refused_on_resume(interrupted, mutate, message):
    ir, path, ckpt = interrupted
    manifest, tensors = read_artifact(ckpt)
    tensors = dict(tensors)
    mutate(manifest, tensors)
    forge(ckpt, manifest, tensors)
    with pytest.raises(ArtifactError) as info:
        train_to_artifact(ir, path, seed=0, method="genrl", resume=True)
    assert message in str(info.value) and str(ckpt) in str(info.value)


def test_a_state_of_another_run_is_refused(interrupted):
    ir, path, ckpt = interrupted
    manifest, tensors = read_artifact(ckpt)
    _run(manifest)["key"] = "0" * 32
    forge(ckpt, manifest, dict(tensors))
    with pytest.raises(TrainingError, match="does not fit this training"):
        train_to_artifact(ir, path, seed=0, method="genrl", resume=True)


def test_a_corrupt_checkpoint_is_one_message_and_exit_1(interrupted, tmp_path):
    ir, path, ckpt = interrupted
    (tmp_path / "t.spec").write_text(ir.source)
    ckpt.write_bytes(ckpt.read_bytes()[:-40])   # truncated
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", "train",
                           "t.spec", "-o", "t.genrl", "--method", "genrl", "--resume", "-q"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr and "t.genrl.ckpt" in done.stderr, done.stderr


# --------------------------------------------------------------------------- iterations


def test_iterations_bounds_every_phase_in_the_configuration():
    assert ARSConfig.from_settings({"iterations": 20}, "kappa_iterations").iterations == 20
    assert ARSConfig.from_settings({"iterations": 20, "kappa_iterations": 5},
                                   "kappa_iterations").iterations == 5
    assert ARSConfig.from_settings({"iterations": 20, "kappa_iterations": 50},
                                   "kappa_iterations").iterations == 20


@pytest.mark.parametrize("method", ["genrl", "genrl-ir"])
def test_iterations_20_bounds_every_phase(method):
    """``iterations = 20`` alone (kappa_iterations left at its default, 200): no ARS run of
    any phase runs more than 20 iterations, kappa's (genrl) and the refinement on every
    instance (genrl-ir) included."""
    ir = compile_source(_spec(CHAIN, 20, None), "t.spec")
    events = []
    training = genrl.train(ir, seed=0, method=method, progress=events.append)
    runs: dict = {}
    for e in events:
        if e.kind == "start" and e.phase in ("base", "kappa", "refine"):
            assert e.total <= 20, (e.phase, e.label, e.total)
        if e.kind == "advance" and e.phase in ("base", "kappa", "refine"):
            runs[(e.phase, e.label)] = runs.get((e.phase, e.label), 0) + 1
    assert any(phase in ("kappa", "refine") for phase, _ in runs)   # the second phase ran
    assert max(runs.values()) <= 20 and runs[("base", "v0->v1")] == 20
    for result in training.edges.values():
        assert len(result.base_curve) <= 20
