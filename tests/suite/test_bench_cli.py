"""``spectrl bench``: usage errors exit 2, a tiny real run writes the report."""

from __future__ import annotations

import json
from pathlib import Path

from spectrl_dsl.cli.bench_cmd import bench_command
from spectrl_dsl.cli.common import run

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _bench(args, capsys):
    code = run(bench_command, args, prog_name="spectrl bench")
    out, err = capsys.readouterr()
    return code, out, err


def test_usage_errors_exit_2(capsys, tmp_path):
    code, _, err = _bench(["--methods", "genrl,base9"], capsys)
    assert code == 2 and "unknown method(s) base9" in err
    code, _, err = _bench(["--address", "ray://x:1"], capsys)
    assert code == 2 and "--address needs --backend ray" in err
    code, _, err = _bench(["--suite", str(tmp_path / "none.spec")], capsys)
    assert code == 2 and "neither 'default', 'quick' nor a .spec file" in err
    code, _, err = _bench(["--set", "iteratons=3"], capsys)
    assert code == 2 and "did you mean 'iterations'" in err
    code, _, err = _bench(["--jobs", "0"], capsys)
    assert code == 2


def test_tiny_run_writes_the_report(capsys, tmp_path):
    out_dir = tmp_path / "bench"
    code, out, err = _bench(["--suite", str(EXAMPLES / "reach_init.spec"), "--seeds", "1",
                             "--jobs", "1", "--set", "iterations=3", "--set", "kappa_iterations=3",
                             "--set", "rollouts=20", "--set", "edge_rollouts=20",
                             "-o", str(out_dir), "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    (summary,) = doc["summaries"]
    assert summary["benchmark"] == "reach_init" and summary["train_total"] == 6
    assert summary["paper"]["unseen"] == 116
    assert "[1/1] reach_init/genrl/seed 0: train" in err
    assert (out_dir / "results.md").read_text().count("| reach_init | genrl |") == 1
    assert (out_dir / "artifacts" / "reach_init-genrl-seed0.genrl").stat().st_size > 1000
    jobs = json.loads((out_dir / "results.json").read_text())["jobs"]
    assert jobs[0]["job"]["overrides"]["iterations"] == 3


def test_a_failing_job_exits_1(capsys, tmp_path):
    bad = tmp_path / "bad.spec"
    bad.write_text("env car2d\ntask t { spec achieve nowhere }\ntrain 0..1\n")
    code, out, err = _bench(["--suite", str(bad), "--seeds", "1", "--jobs", "1", "-o",
                             str(tmp_path / "o")], capsys)
    assert code == 1
    assert "error: bad/genrl/seed 0: E1" in err
    assert "| bad | genrl | 1 | error |" in out
