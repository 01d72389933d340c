"""Issue 34: ``spectrl bench --methods genrl-ir,sb3``, stable-baselines3 from scratch on each
unseen instance's dense environment, beside the generator's zero-shot success."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from cli_helpers import TINY_SPEC
from spectrl_dsl.cli.bench_cmd import bench_command
from spectrl_dsl.cli.common import run
from spectrl_dsl.pipeline import compile_file, compile_source
from spectrl_dsl.sb3_baseline import (Sb3Job, Sb3Result, Sb3Unavailable, require_sb3,
                                      run_sb3_job, sb3_jobs, sb3_table, unseen_instances)
from spectrl_dsl.suite import InstanceOutcome, Job, JobResult

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
REACH_GOAL = str(EXAMPLES / "reach_goal.spec")


def _bench(args, capsys):
    code = run(bench_command, args, prog_name="spectrl bench")
    out, err = capsys.readouterr()
    return code, out, err


def test_the_unseen_instances_are_those_the_bench_evaluates_first():
    assert unseen_instances(compile_file(REACH_GOAL), 3) == [6, 7, 8]         # test 6..
    assert unseen_instances(compile_source(TINY_SPEC, "tiny.spec"), 5) == [2, 3]   # test 2..3
    jobs = sb3_jobs([REACH_GOAL], instances=2, seeds=2, algos=("ppo",), max_steps=100)
    assert [(j.instance, j.algo, j.seed) for j in jobs] == [(6, "ppo", 0), (6, "ppo", 1),
                                                            (7, "ppo", 0), (7, "ppo", 1)]
    assert jobs[0].label == "reach_goal/sb3-ppo/instance 6/seed 0"


def test_bench_usage_errors_name_the_choices(capsys):
    code, _, err = _bench(["--methods", "genrl-ir,sb4"], capsys)
    assert code == 2 and "unknown method(s) sb4" in err and "sb3" in err
    code, _, err = _bench(["--methods", "sb3", "--sb3-algos", "ddpg"], capsys)
    assert code == 2 and "unknown sb3 algorithm(s) ddpg; available: ppo, sac" in err
    code, _, err = _bench(["--methods", "sb3", "--protocol", "paper"], capsys)
    assert code == 2 and "the sb3 baseline runs with --protocol ours" in err
    code, _, err = _bench(["--methods", "sb3", "--sb3-steps", "0"], capsys)
    assert code == 2


def test_a_missing_stable_baselines3_is_a_clear_error(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)   # import fails
    with pytest.raises(Sb3Unavailable, match=r"pip install 'spectrl_dsl\[sb3\]'"):
        require_sb3()
    code, _, err = _bench(["--suite", REACH_GOAL, "--methods", "genrl-ir,sb3", "--dry-run"], capsys)
    assert code == 1 and "pip install 'spectrl_dsl[sb3]'" in err
    result = run_sb3_job(Sb3Job(REACH_GOAL, 6))
    assert not result.reached and "spectrl_dsl[sb3]" in result.error


def test_dry_run_lists_the_baseline_jobs(capsys):
    pytest.importorskip("stable_baselines3")
    code, out, err = _bench(["--suite", REACH_GOAL, "--methods", "genrl-ir,sb3", "--seeds", "1",
                             "--sb3-instances", "1", "--dry-run"], capsys)
    assert code == 0, err
    assert "reach_goal/sb3-ppo/instance 6/seed 0: ppo from scratch" in out
    assert "reach_goal/sb3-sac/instance 6/seed 0" in out and "3 job(s)" in out


def test_the_table_sets_the_generator_beside_the_baseline():
    gen = JobResult(Job(REACH_GOAL, "genrl-ir", 0), train_total=6, train_success=6,
                    instances=(InstanceOutcome(6, False, 0.998, True),), train_seconds=42.0)
    ppo = Sb3Result(Sb3Job(REACH_GOAL, 6, "ppo"), reached=True, steps=8192, train_seconds=25.0,
                    success=0.97, threshold=0.9)
    sac = Sb3Result(Sb3Job(REACH_GOAL, 6, "sac", max_steps=3000), steps=3000, success=0.1,
                    threshold=0.9)
    table = sb3_table([ppo, sac], [gen])
    assert ("| reach_goal | 6 | genrl-ir (zero-shot) | 0.998 | 1/1 seeds "
            "| - (trained once on the train set) | 42 s training (whole task) |") in table
    assert "| reach_goal | 6 | sb3-ppo | 0.970 | 1/1 seeds | 8192 | 25 s |" in table
    assert "| reach_goal | 6 | sb3-sac | 0.100 | 0/1 seeds | not reached (3000 steps) | - |" in table
    assert "success > 0.9" in table
    assert "after 8192 steps" in ppo.describe() and "not reached in 3000" in sac.describe()


@pytest.mark.slow
def test_ppo_learns_a_reach_goal_instance_from_the_dense_reward():
    """PPO (PPO_SETTINGS) on ``InstanceEnv(ir, 1, 60, reward="robustness")``, what
    ``generator.make_env(1, reward="robustness")`` returns, to success > 0.9 (measured:
    7168 steps, about 15 s on one core)."""
    pytest.importorskip("stable_baselines3")
    result = run_sb3_job(Sb3Job(REACH_GOAL, 1, "ppo", max_steps=20_000))
    assert result.error is None
    assert result.reached and result.success > result.threshold == 0.9
    assert result.steps <= 20_000 and result.train_seconds > 0
