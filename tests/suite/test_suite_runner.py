"""The suite runner with dummy jobs: backends agree, results come in job order, reports."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import pytest

from spectrl_dsl.suite import (InstanceOutcome, Job, JobResult, SuiteError, aggregate,
                               default_suite, markdown_table, quick_suite, run_job, run_suite,
                               suite_of, write_report)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def dummy_job(job: Job) -> JobResult:
    """A deterministic stand-in for training: counts derived from the job's arguments.
    Later jobs finish first (the sleep shrinks with the seed), so completion order
    differs from job order."""
    digest = hashlib.sha256(f"{job.spec}|{job.method}|{job.seed}".encode()).digest()
    time.sleep(0.02 * max(0, 4 - job.seed))
    train = 6
    train_ok = 4 + digest[0] % 3
    unseen = digest[1] % 9
    outcomes = tuple(InstanceOutcome(i, i < train, 1.0 if i < train_ok or i >= train else 0.0,
                                     i < train_ok or i >= train) for i in range(train + unseen))
    return JobResult(job, train_total=train, train_success=train_ok, unseen_success=unseen,
                     unseen_tried=unseen, instances=outcomes, seconds=0.01 * (job.seed + 1))


def _jobs(n_seeds=5):
    return suite_of([EXAMPLES / "reach_init.spec", EXAMPLES / "choice.spec"], ("genrl",), n_seeds)


def test_suite_of_orders_jobs_by_spec_method_seed():
    jobs = suite_of(["a.spec", "b.spec"], ("genrl",), 2, overrides={"iterations": 3})
    assert [(j.benchmark, j.seed) for j in jobs] == [("a", 0), ("a", 1), ("b", 0), ("b", 1)]
    assert all(j.overrides == (("iterations", 3),) for j in jobs)


def test_default_and_quick_suites_use_the_examples():
    from spectrl_dsl.paper_results import PAPER_RESULTS

    jobs = default_suite(("genrl",), seeds=1)
    paper = sorted(p.stem for p in EXAMPLES.glob("*.spec") if p.stem in PAPER_RESULTS)
    assert sorted(j.benchmark for j in jobs) == paper and len(paper) == 19
    assert "nreach_together" not in paper  # a language example, not a paper benchmark
    quick = quick_suite()
    assert {j.benchmark for j in quick} <= {p.stem for p in EXAMPLES.glob("*.spec")}
    assert all(dict(j.overrides)["iterations"] <= 20 and j.max_unseen for j in quick)


def test_unknown_method_and_empty_suites_are_errors():
    with pytest.raises(SuiteError, match="unknown method"):
        suite_of(["a.spec"], ("genrl", "nope"))
    with pytest.raises(SuiteError, match="no seeds"):
        suite_of(["a.spec"], ("genrl",), [])
    with pytest.raises(SuiteError, match="no .spec files"):
        default_suite(directory=EXAMPLES / "nonexistent")
    with pytest.raises(SuiteError, match="unknown backend"):
        run_suite(_jobs(1), dummy_job, backend="slurm")


def test_local_pool_equals_serial_in_job_order():
    jobs = _jobs()
    serial = run_suite(jobs, dummy_job, workers=1)
    seen = []
    pooled = run_suite(jobs, dummy_job, workers=2, progress=lambda d, t, r: seen.append(r.job))
    assert [r.job for r in pooled] == jobs
    assert pooled == serial
    assert sorted(seen, key=jobs.index) == jobs and len(seen) == len(jobs)
    assert seen != jobs  # completion order differed, results still in job order


def test_aggregate_takes_medians_and_puts_the_paper_beside():
    results = run_suite(_jobs(), dummy_job)
    summaries = aggregate(results)
    assert [(s.benchmark, s.method) for s in summaries] == [("reach_init", "genrl"), ("choice", "genrl")]
    ri = summaries[0]
    unseen = sorted(r.unseen_success for r in results if r.job.benchmark == "reach_init")
    assert ri.unseen_median == unseen[2]
    assert ri.seconds_median == pytest.approx(0.03)
    assert ri.paper.unseen == 116 and ri.paper.train is None
    table = markdown_table(summaries)
    assert "| reach_init | genrl | 5 |" in table and "| 116 |" in table
    assert "Table 2, Fig. 2" in table  # choice's source


def test_genrl_ir_is_measured_against_the_papers_genrl():
    from dataclasses import replace

    results = [replace(r, job=replace(r.job, method="genrl-ir")) for r in run_suite(_jobs(), dummy_job)]
    summaries = aggregate(results)
    assert summaries[0].method == "genrl-ir" and summaries[0].paper.unseen == 116
    assert summaries[0].paper.method == "genrl"


def test_failed_seeds_are_listed_not_counted():
    jobs = _jobs(3)
    results = run_suite(jobs, dummy_job)
    results[1] = JobResult(jobs[1], error="TrainingError: instance 0 never reaches vertex v1")
    (ri, _) = aggregate(results)
    assert ri.ok_seeds == 2 and len(ri.errors) == 1 and "seed 1" in ri.errors[0]
    assert "(1 failed)" in markdown_table([ri])


def test_write_report(tmp_path):
    results = run_suite(_jobs(2), dummy_job)
    summaries = aggregate(results)
    written = write_report(results, summaries, tmp_path / "out", {"command": "spectrl bench"})
    doc = json.loads(written["json"].read_text())
    assert len(doc["jobs"]) == 4 and doc["summaries"][0]["benchmark"] == "reach_init"
    assert doc["summaries"][0]["paper"]["unseen"] == 116
    md = written["markdown"].read_text()
    assert md.startswith("# spectrl bench") and "- command: spectrl bench" in md


def test_run_job_turns_a_bad_spec_into_an_error_result(tmp_path):
    bad = tmp_path / "bad.spec"
    bad.write_text("env car2d\ntask t { spec achieve nowhere }\ntrain 0..1\n")
    result = run_job(Job(str(bad)))
    assert result.error is not None and result.error.startswith("E1")
    assert result.train_success == 0 and result.artifact is None
    missing = run_job(Job(str(tmp_path / "missing.spec")))
    assert missing.error.startswith("E004")
    unknown = run_job(Job(str(bad), method="base9"))
    assert "unknown method" in unknown.error


TABLE1 = Path(__file__).resolve().parents[2] / "benchmarks" / "table1"


@pytest.mark.parametrize("name, train, test", [("reach_init", range(10), range(10, 20)),
                                               ("reach_init_obs", range(10), range(10, 20)),
                                               ("reach_both", range(5), range(5, 15))])
def test_table1_specs_are_the_examples_with_the_papers_ranges(name, train, test):
    """benchmarks/table1 (docs/results.md, "Table 1"): the same task as the example,
    only the training and test ranges differ."""
    from spectrl_dsl.pipeline import compile_file

    ir, example = compile_file(TABLE1 / f"{name}.spec"), compile_file(EXAMPLES / f"{name}.spec")
    assert list(ir.train.indices()) == list(train) and list(ir.test.indices()) == list(test)
    code = lambda p: [line for line in p.read_text().splitlines()  # noqa: E731
                      if line.strip() and not line.startswith("#") and
                      not line.startswith(("train ", "test "))]
    assert code(TABLE1 / f"{name}.spec") == code(EXAMPLES / f"{name}.spec")
    assert ir.initial == example.initial and sorted(ir.graph.edges) == sorted(example.graph.edges)
