"""No lost work, no stray output (issue 34): ``--resume`` after a finished training reuses
its artifact; ``--log-dir`` on a reused artifact leaves no empty folder behind."""

import subprocess
import sys

from cli_helpers import TINY_SPEC  # noqa: I001 - tests/ on sys.path (conftest)

SPEC = TINY_SPEC


def _spectrl(*args, cwd):
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=240)


def test_resume_after_a_finished_training_reuses_its_artifact(tmp_path):
    (tmp_path / "t.spec").write_text(SPEC)
    missing = _spectrl("train", "t.spec", "-o", "none.genrl", "--resume", cwd=tmp_path)
    assert missing.returncode == 1 and "no checkpoint" in missing.stderr, missing.stderr
    first = _spectrl("train", "t.spec", "-o", "t.genrl", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    before = (tmp_path / "t.genrl").read_bytes()
    again = _spectrl("run", "t.spec", "-o", "t.genrl", "--resume", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "reusing t.genrl" in again.stderr and (tmp_path / "t.genrl").read_bytes() == before


def test_log_dir_on_a_reused_artifact_writes_nothing(tmp_path):
    (tmp_path / "t.spec").write_text(SPEC)
    assert _spectrl("train", "t.spec", "-o", "t.genrl", cwd=tmp_path).returncode == 0
    reused = _spectrl("run", "t.spec", "-o", "t.genrl", "--log-dir", "logs", cwd=tmp_path)
    assert reused.returncode == 0 and "no curves in logs" in reused.stderr, reused.stderr
    assert not (tmp_path / "logs").exists()
    trained = _spectrl("run", "t.spec", "-o", "t.genrl", "--retrain", "--log-dir", "logs",
                       cwd=tmp_path)
    assert trained.returncode == 0 and (tmp_path / "logs" / "iterations.csv").is_file()
