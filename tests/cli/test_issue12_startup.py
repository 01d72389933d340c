"""Issue 12: ``spectrl --help``/``--version`` import no torch; ``python -m spectrl_dsl`` works."""

from __future__ import annotations

import subprocess
import sys

import pytest

from spectrl_dsl import __version__
from spectrl_dsl.cli.entry import imports_backend_here, needs_backend

_PROBE = """
import sys
sys.argv = ["spectrl", *sys.argv[1:]]
from spectrl_dsl.cli import entry
try:
    entry.spectrl()
except SystemExit as done:
    code = done.code
heavy = sorted(m for m in ("torch", "numpy", "matplotlib", "gymnasium", "safetensors")
               if m in sys.modules)
sys.stderr.write(f"\\nHEAVY={heavy} CODE={code}\\n")
"""


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["-h"], ["render", "--help"],
                                  ["eval", "--help"], []])
def test_help_and_version_import_no_torch(args):
    done = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True,
                          timeout=60)
    assert "HEAVY=[]" in done.stderr, done.stderr
    assert "CODE=0" in done.stderr or (not args and "CODE=" in done.stderr)


def test_a_command_imports_torch_up_front():
    # The backend's import runs in the entry point's uninterruptible section, not later.
    assert needs_backend(["eval", "build/x.genrl"])
    assert not needs_backend(["--version"]) and not needs_backend([])
    assert not needs_backend(["run", "x.spec", "--help"])
    # run and train import it themselves, in a shielded section, once their kernels'
    # compile has started beside it (cli/spectrl.py's _train)
    assert imports_backend_here(["eval", "build/x.genrl"])
    assert imports_backend_here(["--traceback", "render", "x.spec"])
    assert not imports_backend_here(["run", "x.spec"])
    assert not imports_backend_here(["--traceback", "train", "x.spec", "--jobs", "2"])
    assert not imports_backend_here(["run", "x.spec", "--help"]) and not imports_backend_here([])


def test_python_m_spectrl_dsl_is_the_spectrl_command():
    done = subprocess.run([sys.executable, "-m", "spectrl_dsl", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"spectrl, version {__version__}"
    done = subprocess.run([sys.executable, "-m", "spectrl_dsl", "--help"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "Usage: spectrl" in done.stdout
    assert "eval" in done.stdout and "render" in done.stdout


def test_artifact_error_is_still_a_user_error(tmp_path):
    bad = tmp_path / "bad.genrl"
    bad.write_bytes(b"not a zip")
    done = subprocess.run([sys.executable, "-m", "spectrl_dsl", "eval", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    assert done.stderr.startswith("error: ") and "Traceback" not in done.stderr
