"""``-o`` names a file: a trailing slash or an existing directory is refused before any work,
with exit 1 (issue 34: ``-o newdir/`` trained 44 s, then wrote a file named ``newdir``; ``-o``
naming a directory exited 2 where docs/cli.md promises 1)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _spectrl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize("command", ["run", "train"])
def test_a_trailing_slash_is_refused_before_training(command, tmp_path):
    done = _spectrl(command, str(ROOT / "examples/reach_goal.spec"), "-o", "newdir/",
                    cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "names a directory, not a file" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "newdir").exists() and "trained" not in done.stderr


def test_an_existing_directory_is_refused_with_exit_1(tmp_path):
    (tmp_path / "out").mkdir()
    done = _spectrl("run", str(ROOT / "examples/reach_goal.spec"), "-o", "out", cwd=tmp_path)
    assert done.returncode == 1 and "out is a directory" in done.stderr, done.stderr
    assert list((tmp_path / "out").iterdir()) == []


def test_export_refuses_a_trailing_slash(tmp_path):
    done = _spectrl("export", str(tmp_path / "missing.genrl"), "--instance", "0", "-o", "x/",
                    cwd=tmp_path)
    assert done.returncode == 1 and "names a directory" in done.stderr, done.stderr
