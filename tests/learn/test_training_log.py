"""--log-dir (issue 12): training curves as CSV, and as TensorBoard events when installed."""

import csv

import pytest

from spectrl_dsl.learn.genrl import ProgressEvent
from spectrl_dsl.learn.training_log import (ITERATION_COLUMNS, SUCCESS_COLUMNS, TrainingLog,
                                            tensorboard_available)
from cli_helpers import TINY_SPEC, spectrl

SPEC = TINY_SPEC


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_issue12_training_log_writes_one_row_per_ars_iteration(tmp_path):
    events = [ProgressEvent("start", "base", "v0->v1", total=2)]
    for k in range(2):
        events.append(ProgressEvent("advance", "base", "v0->v1", total=2,
                                    info={"reward": -1.0 + k, "best": -1.0 + k, "lr": 1.0,
                                          "max_candidate": 0.5, "sigma_r": 0.1}))
    events += [ProgressEvent("advance", "kappa", "v0->v1 (again)", total=3,
                             info={"reward": float("-inf"), "best": 0.0, "lr": 0.5}),
               ProgressEvent("end", "measure", "v0->v1", info={"success": {0: 1.0, 1: 0.25}}),
               ProgressEvent("end", "guards", "guards", info={})]
    with TrainingLog(tmp_path / "log", tensorboard=False) as log:
        for e in events:
            log(e)
        assert "rows=3" in repr(log)
    it = rows(tmp_path / "log" / "iterations.csv")
    assert tuple(it[0]) == ITERATION_COLUMNS
    assert [(r["edge"], r["phase"], r["iteration"], r["reward"]) for r in it] == [
        ("v0->v1", "base", "0", "-1.0"), ("v0->v1", "base", "1", "0.0"),
        ("v0->v1", "kappa", "0", "-inf")]
    assert it[0]["step_size"] == "1.0" and it[0]["max_candidate"] == "0.5"
    assert it[2]["run"] == "v0->v1 (again)" and it[2]["sigma_r"] == ""
    assert float(it[0]["wall_time_s"]) <= float(it[2]["wall_time_s"])
    su = rows(tmp_path / "log" / "success.csv")
    assert tuple(su[0]) == SUCCESS_COLUMNS
    assert [(r["edge"], r["instance"], r["success"]) for r in su] == [
        ("v0->v1", "0", "1.0"), ("v0->v1", "1", "0.25")]


def test_issue12_spectrl_train_log_dir(tmp_path, capsys):
    spec = tmp_path / "tiny.spec"
    spec.write_text(SPEC)
    log = tmp_path / "runs" / "tiny"
    assert spectrl("train", str(spec), "-o", str(tmp_path / "t.genrl"), "--log-dir", str(log)) == 0
    assert f"training curves in {log}" in capsys.readouterr().err
    it = rows(log / "iterations.csv")
    edges = {r["edge"] for r in it}
    assert edges == {"v0->v1", "v1->v2"}
    base = [r for r in it if r["phase"] == "base" and r["run"] == "v0->v1"]
    assert [int(r["iteration"]) for r in base] == list(range(len(base))) and len(base) >= 1
    for again in {r["run"] for r in it if r["phase"] == "base"} - {"v0->v1", "v1->v2"}:
        assert again.endswith(("(again)", "(DiRL reward)"))   # a retrain counts from 0 again
    assert all(r["reward"] and r["best_reward"] and r["step_size"] for r in it)
    assert {r["edge"] for r in rows(log / "success.csv")} == edges
    # run reuses the artifact: nothing is trained, and it says so
    assert spectrl("run", str(spec), "-o", str(tmp_path / "t.genrl"), "--log-dir",
                   str(tmp_path / "again"), "--instances", "0") == 0
    assert "no curves" in capsys.readouterr().err


def test_issue12_log_dir_that_cannot_be_written_fails_before_training(tmp_path, capsys):
    spec = tmp_path / "tiny.spec"
    spec.write_text(SPEC)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert spectrl("train", str(spec), "-o", str(tmp_path / "t.genrl"), "--log-dir",
                   str(blocker / "sub")) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert not (tmp_path / "t.genrl").exists()


@pytest.mark.skipif(not tensorboard_available(), reason="tensorboard not installed")
def test_issue12_training_log_writes_tensorboard_events(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    with TrainingLog(tmp_path) as log:
        for k in range(3):
            log(ProgressEvent("advance", "base", "v0->v1", info={"reward": k / 2, "best": k / 2,
                                                                 "lr": 1.0}))
        log(ProgressEvent("end", "measure", "v0->v1", info={"success": {0: 0.75}}))
    files = list(tmp_path.glob("events.out.tfevents.*"))
    assert files
    acc = EventAccumulator(str(tmp_path))
    acc.Reload()
    assert [e.value for e in acc.Scalars("base/v0->v1/reward")] == [0.0, 0.5, 1.0]
    assert acc.Scalars("success/v0->v1/instance_0")[0].value == 0.75
