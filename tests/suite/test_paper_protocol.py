"""``spectrl bench --protocol paper``: the paper's training rounds and iteration budgets, the
best-of-budgets statistics, and a tiny end-to-end run (``spectrl_dsl/protocols.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli_helpers import TINY_SPEC
from spectrl_dsl import protocols
from spectrl_dsl.cli.bench_cmd import bench_command
from spectrl_dsl.cli.common import run
from spectrl_dsl.pipeline import compile_file, compile_source
from spectrl_dsl.suite import Job, JobResult, aggregate, default_suite, markdown_table, suite_of

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _bench(args, capsys):
    code = run(bench_command, args, prog_name="spectrl bench")
    out, err = capsys.readouterr()
    return code, out, err


def test_training_rounds_follow_the_codes_jump_of_two():
    assert protocols.paper_train_rounds(6) == (0, 1, 3, 5, 7, 9)
    assert protocols.paper_train_rounds(5) == (0, 1, 3, 5, 7)
    assert protocols.paper_train_rounds(1) == (0,)
    with pytest.raises(ValueError):
        protocols.paper_train_rounds(0)


def test_plans_per_row():
    car = protocols.paper_plan(compile_file(EXAMPLES / "reach_goal.spec"))
    assert car.train == (0, 1, 3, 5, 7, 9) and car.budgets == (200, 400, 600, 800, 1000)
    arm = protocols.paper_plan(compile_file(EXAMPLES / "tower.spec"))
    assert arm.train == (0, 1, 2, 3) and arm.budgets == protocols.PAPER_BUDGETS
    gym = protocols.paper_plan(compile_file(EXAMPLES / "pendulum.spec"))
    assert gym.train == (0, 1, 3, 5, 7) and gym.budgets == (100, 200, 300, 400, 500)


def test_unseen_is_every_other_instance_interpolated_ones_included():
    ir = compile_file(EXAMPLES / "reach_goal.spec")           # train 0..5, test 6..
    train, test = protocols.paper_sets(ir, (0, 1, 3, 5, 7, 9))
    assert train.indices() == (0, 1, 3, 5, 7, 9)
    assert test.ranges == ((2, None),)                       # 2, 4, 6, 8, 10, 11, ...
    assert [i for i in range(12) if i in test and i not in train.indices()] == [2, 4, 6, 8, 10, 11]
    arm = compile_file(EXAMPLES / "tower.spec")               # train 0..3, test 4..7
    assert protocols.paper_sets(arm, (0, 1, 2, 3))[1].ranges == ((4, 7),)
    moved = protocols.with_training(ir, (0, 1, 3, 5, 7, 9))
    assert moved.train.indices() == (0, 1, 3, 5, 7, 9) and str(moved.test) == "2.."


def test_a_round_the_rules_cannot_build_is_a_spec_error():
    from spectrl_dsl.diagnostics import SpecError

    ir = compile_source(TINY_SPEC.replace("update_init shift (0.2, 0)",
                                          "update_init shift (0.2, 0)\n    update_env noise -= 0.03")
                        .replace("env car2d", "env car2d(noise = 0.1)"))
    with pytest.raises(SpecError):
        protocols.with_training(ir, (0, 1, 5))               # noise 0.1 - 5 * 0.03 < 0


def test_job_list_has_the_rounds_and_budgets():
    jobs = protocols.paper_jobs(default_suite(("genrl",), seeds=2, overrides={"rollouts": 50}))
    by_bench: dict[str, list[Job]] = {}
    for j in jobs:
        by_bench.setdefault(j.benchmark, []).append(j)
    reach = by_bench["reach_goal"]
    assert [(j.seed, j.budget) for j in reach] == [(s, b) for s in (0, 1) for b in (200, 400, 600, 800, 1000)]
    for j in reach:
        assert j.protocol == "paper" and j.train == (0, 1, 3, 5, 7, 9)
        assert dict(j.overrides) == {"iterations": j.budget, "kappa_iterations": j.budget, "rollouts": 50}
    assert {j.budget for j in by_bench["acrobot"]} == {100, 200, 300, 400, 500}
    assert {j.train for j in by_bench["tower"]} == {(0, 1, 2, 3)}
    chosen = protocols.paper_jobs(suite_of([EXAMPLES / "choice.spec"], seeds=3), budgets=(200, 1000))
    assert [(j.seed, j.budget) for j in chosen] == [(s, b) for s in range(3) for b in (200, 1000)]
    assert len({j.tag for j in chosen}) == 2 and chosen[0].label == "choice/genrl/seed 0/200 it."


def _result(seed, budget, unseen, train=6, error=None):
    job = Job("examples/reach_goal.spec", "genrl", seed, (("iterations", budget),),
              protocol="paper", train=(0, 1, 3, 5, 7, 9), budget=budget)
    if error:
        return JobResult(job, error=error)
    return JobResult(job, train_total=6, train_success=train, unseen_success=unseen,
                     unseen_tried=unseen + 5, seconds=1.0)


def test_best_of_budgets_takes_the_max_per_seed():
    results = [_result(0, 200, 3), _result(0, 600, 9), _result(0, 1000, 4),
               _result(1, 200, 7), _result(1, 600, 2), _result(1, 1000, 7, train=5),
               _result(2, 200, 1), _result(2, 600, 1), _result(2, 1000, 8, error="TrainingError: x")]
    best = protocols.best_per_seed(results)
    assert [(r.job.seed, r.job.budget, r.unseen_success) for r in best] == [
        (0, 600, 9), (1, 200, 7), (2, 200, 1)]   # ties: more training successes, then smaller budget
    assert protocols.budget_medians(results) == [(200, 3), (600, 2), (1000, 5.5)]
    budget, chosen = protocols.best_budget(results)
    assert budget == 1000 and [r.unseen_success for r in chosen if r.error is None] == [4, 7]
    (s,) = aggregate(results)
    assert s.protocol == "paper" and s.best_budget == 1000 and s.unseen_median == 5.5
    assert s.seeds == (0, 1, 2) and len(s.errors) == 1
    assert s.seed_best == ((0, 600, 9), (1, 200, 7), (2, 200, 1)) and s.seed_best_median == 7
    row = markdown_table([s])
    assert "paper, best 1000 it. (medians 200: 3, 600: 2, 1000: 5.5" in row
    assert "9@600, 7@200, 1@200, median 7" in row


def test_ours_rows_say_ours(capsys):
    job = Job("examples/reach_goal.spec")
    (s,) = aggregate([JobResult(job, train_total=6, train_success=6, unseen_success=5)])
    assert s.protocol == "ours" and "| 5 | ours |" in markdown_table([s])


def test_usage_errors(capsys):
    code, _, err = _bench(["--budgets", "200"], capsys)
    assert code == 2 and "--budgets needs --protocol paper" in err
    code, _, err = _bench(["--protocol", "paper", "--set", "iterations=3"], capsys)
    assert code == 2 and "use --budgets" in err
    code, _, err = _bench(["--protocol", "paper", "--budgets", "0"], capsys)
    assert code == 2


def test_dry_run_lists_the_plan(capsys):
    code, out, _ = _bench(["--protocol", "paper", "--suite", str(EXAMPLES / "reach_goal.spec"),
                           "--seeds", "1", "--budgets", "200,1000", "--dry-run"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("reach_goal/genrl/seed 0/200 it. [paper]: train 0, 1, 3, 5, 7, 9 | unseen 2..")
    assert "iterations=1000, kappa_iterations=1000" in lines[1]
    assert lines[-1] == "2 job(s), protocol paper (dry run: nothing ran)"


def test_tiny_paper_bench_runs_end_to_end(capsys, tmp_path):
    spec = tmp_path / "tiny.spec"
    # train 0..2 -> rounds 0, 1, 3; the spec's instances 0..5 -> unseen 2, 4, 5
    spec.write_text(TINY_SPEC.replace("train 0..1", "train 0..2").replace("test 2..3", "test 3..5"))
    out_dir = tmp_path / "bench"
    code, out, err = _bench(["--protocol", "paper", "--suite", str(spec), "--seeds", "1",
                             "--jobs", "1", "--budgets", "2,3", "-o", str(out_dir)], capsys)
    assert code == 0, err
    assert "| Protocol |" in out and "| paper, best " in out
    assert "[1/2] tiny/genrl/seed 0/2 it.: train" in err
    doc = json.loads((out_dir / "results.json").read_text())
    (summary,) = doc["summaries"]
    assert summary["protocol"] == "paper" and summary["best_budget"] in (2, 3)
    assert [b for b, _ in summary["budget_medians"]] == [2, 3]
    assert [j["job"]["budget"] for j in doc["jobs"]] == [2, 3]
    assert all(j["job"]["overrides"]["kappa_iterations"] == j["job"]["budget"] for j in doc["jobs"])
    kinds = {(o["instance"], o["kind"]) for o in doc["jobs"][0]["instances"]}
    assert {o["instance"] for o in doc["jobs"][0]["instances"] if o["kind"] == "train"} == {0, 1, 3}
    assert {(2, "unseen"), (4, "unseen"), (5, "unseen")} == kinds - {(0, "train"), (1, "train"), (3, "train")}
    assert sorted(p.name for p in (out_dir / "artifacts").iterdir()) == [
        "tiny-genrl-seed0-paper-it2.genrl", "tiny-genrl-seed0-paper-it3.genrl"]
    assert doc["meta"]["protocol"] == "paper"
