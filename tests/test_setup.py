"""Issue 12, item 1: README's two commands are CI's, and they use the project's own venv."""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
SETUP = (ROOT / ".ci" / "setup").read_text(encoding="utf-8")
CI_RUN = (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def _readme_commands() -> list[str]:
    section = README[README.index("## Two commands"):README.index("## What is where")]
    return [block.strip() for block in re.findall(r"```\n(.*?)```", section, flags=re.S)]


def test_readme_test_command_is_ci_runs():
    blocks = _readme_commands()
    test_command = next(b for b in blocks if "pytest" in b)
    assert test_command == ".venv/bin/python -m pytest -q"
    lines = [line.strip() for line in CI_RUN.splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    assert test_command in lines
    setup_at = next(k for k, line in enumerate(lines) if line.endswith("bash .ci/setup"))
    assert setup_at < lines.index(test_command)


def test_readme_first_command_sets_up_the_venv_and_uses_it():
    first = _readme_commands()[0]
    assert first.startswith("bash .ci/setup && .venv/bin/spectrl run examples/choice.spec")
    assert "pip install ." in README  # for users with an environment of their own


def test_setup_makes_a_venv_and_installs_python3_venv_where_it_must():
    assert '-m venv "$VENV"' in SETUP and "VENV=.venv" in SETUP
    assert "apt_install python3-venv" in SETUP
    assert 'id -u)" = "0"' in SETUP  # apt-get only as root
    assert "apt_install graphviz" in SETUP
    assert '"torch==2.13.0"' in SETUP  # pinned: an open range pulls a CUDA build
    assert 'pip install -q -e ".[$EXTRAS]"' in SETUP and 'EXTRAS="${SPECTRL_EXTRAS:-test}"' in SETUP
    # Nothing is installed into the interpreter that made the venv (PEP 668 refuses it).
    assert not re.search(r"^\s*(python3?|\"\$PYTHON\") -m pip", SETUP, flags=re.M)
    assert ".venv/" in (ROOT / ".gitignore").read_text(encoding="utf-8").splitlines()
    assert subprocess.run(["bash", "-n", str(ROOT / ".ci" / "setup")]).returncode == 0
    assert subprocess.run(["bash", "-n", str(ROOT / ".ci" / "run")]).returncode == 0


def test_ray_is_an_extra_the_default_install_does_not_need():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert not any(d.lower().startswith("ray") for d in project["dependencies"])
    assert any(d.startswith("ray") for d in project["optional-dependencies"]["ray"])
    assert "SPECTRL_EXTRAS=test,ray bash .ci/setup" in CI_RUN  # CI runs the Ray test too
