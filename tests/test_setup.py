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
    assert test_command == "PYTHONHASHSEED=0 .venv/bin/python -m pytest -q"   # env and all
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
    # CI installs every optional extra so that the tests needing one run too.
    extras = re.search(r"SPECTRL_EXTRAS=(\S+) bash \.ci/setup", CI_RUN)
    assert extras is not None
    assert set(extras.group(1).split(",")) == {"test", *project["optional-dependencies"]} - {"tensorboard"}


_FAKE_PYTHON = """#!/bin/bash
# A python3 whose venv module is missing until python3-venv is "installed".
if [ "$1 $2" = "-m venv" ]; then
    [ -f "$FAKE_ROOT/venv-installed" ] || { echo "ensurepip is not available" >&2; exit 1; }
    mkdir -p "$3/bin"
    printf '#!/bin/bash\\necho "venv-python $*" >> "$FAKE_ROOT/log"\\n' > "$3/bin/python"
    chmod +x "$3/bin/python"
    exit 0
fi
if [ "$1" = "-c" ]; then echo 3.11; exit 0; fi
exit 1
"""

_FAKE_APT = """#!/bin/bash
echo "apt-get $*" >> "$FAKE_ROOT/log"
case " $* " in *" install "*python3-venv*) touch "$FAKE_ROOT/venv-installed";; esac
"""


def test_setup_installs_python3_venv_when_venv_fails(tmp_path):
    # .ci/setup on a stock Debian: `python3 -m venv` fails until apt-get installs python3-venv.
    import os
    import shutil

    tree = tmp_path / "tree"
    (tree / ".ci").mkdir(parents=True)
    shutil.copy(ROOT / ".ci" / "setup", tree / ".ci" / "setup")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, text in (("python3", _FAKE_PYTHON), ("apt-get", _FAKE_APT), ("dot", "#!/bin/sh\n")):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "FAKE_ROOT": str(tmp_path), "HOME": str(tmp_path)}
    done = subprocess.run(["bash", str(tree / ".ci" / "setup")], env=env, capture_output=True,
                          text=True, timeout=60)
    log = (tmp_path / "log").read_text() if (tmp_path / "log").exists() else ""
    if os.geteuid() != 0:  # no apt-get for a user: a message that says what to install
        assert done.returncode == 1 and "python3-venv" in done.stderr
        return
    assert done.returncode == 0, done.stderr
    assert "apt-get update -qq" in log and "install -y -qq python3-venv" in log
    assert "venv-python -m pip install -q torch==2.13.0" in log
    assert "venv-python -m pip install -q -e .[test]" in log
