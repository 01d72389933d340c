"""Every training method runs end to end, in a fresh process, with default settings (issue 31).

On a fresh machine ``spectrl run examples/reach_goal.spec --method genrl --retrain`` aborted
(LLVM "Symbol not found", exit 134) and no test noticed: the suite trained each method only
in-process, where an earlier test had already warmed the kernels, or with settings of its own.
Here each method the package offers (``spectrl_dsl.api.METHODS``, so a method added later is
covered too) trains a small spec through the real entry point in a new interpreter whose
environment is scrubbed: no ``SPECTRL_*`` or ``NUMBA_*`` variable, ``HOME`` and
``XDG_CACHE_HOME`` fresh empty directories (no cache from an earlier run), ``PYTHONHASHSEED=0``.
Then ``spectrl eval`` loads the written artifact, in a fresh process too.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import spectrl_dsl
from cli_helpers import TINY_SPEC  # noqa: I001 - tests/ on sys.path (conftest)
from spectrl_dsl.api import METHODS

pytestmark = pytest.mark.slow

#: The CLI tests' two-step car2d task (tests/cli_helpers.py): seconds per method.
CAR2D_SPEC = TINY_SPEC

#: gymnasium's CartPole-v1 by id (discrete actions, the adapter's slow path), its pole
#: growing per instance; reach: the cart stays left of x = 0.5 (component 0).
CARTPOLE_SPEC = """env gym("CartPole-v1", length = 0.5)
pred centred = below(0, 0.5)
task stay {
    spec achieve centred
    update_env length += 0.1
}
train 0..1
test 2
learn { iterations = 3  kappa_iterations = 2  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 10
        horizon = 10  test_horizon = 20 }
"""

#: The gym methods: the default and the paper's GenRL (both cheap on this spec).
GYM_METHODS = [m for m in ("genrl-ir", "genrl") if m in METHODS]

#: Where this test's ``spectrl_dsl`` comes from: the child imports the same tree.
_PACKAGE_PARENT = str(Path(spectrl_dsl.__file__).resolve().parents[1])


def _fresh_env(tmp_path: Path) -> dict[str, str]:
    """This process's environment without ``SPECTRL_*``/``NUMBA_*``, with an empty home and
    cache directory of its own and ``PYTHONHASHSEED=0``: what a fresh machine has."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SPECTRL_", "NUMBA_"))}
    home, cache = tmp_path / "home", tmp_path / "cache"
    home.mkdir(parents=True)
    cache.mkdir(parents=True)
    env["HOME"], env["XDG_CACHE_HOME"], env["PYTHONHASHSEED"] = str(home), str(cache), "0"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_PARENT, env.get("PYTHONPATH")) if p)
    return env


def _spectrl(*args: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``spectrl ARGS...`` in a new interpreter: the console script's own entry point."""
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=240)


def _describe(what: str, done: subprocess.CompletedProcess) -> str:
    return f"{what}: exit {done.returncode}\n--- stderr (tail) ---\n{done.stderr[-3000:]}"


def _run_and_eval(tmp_path: Path, spec_text: str, stem: str, method: str) -> None:
    spec = tmp_path / f"{stem}.spec"
    spec.write_text(spec_text)
    artifact = tmp_path / "out" / f"{stem}.{method}.genrl"
    env = _fresh_env(tmp_path)

    done = _spectrl("run", str(spec), "--method", method, "--retrain", "-o", str(artifact),
                    "--json", "-q", cwd=tmp_path, env=env)
    what = f"spectrl run {spec.name} --method {method} --retrain"
    assert done.returncode == 0, _describe(what, done)
    assert "Traceback" not in done.stderr, _describe(what, done)
    doc = json.loads(done.stdout)
    assert doc["training"]["trained"] and doc["training"]["method"] == method
    assert artifact.is_file(), f"{what} wrote no artifact at {artifact}"

    # the artifact loads and evaluates in another fresh process
    done = _spectrl("eval", str(artifact), "--rollouts", "5", "--json", "-q",
                    cwd=tmp_path, env=_fresh_env(tmp_path / "eval"))
    what = f"spectrl eval {artifact.name}"
    assert done.returncode == 0, _describe(what, done)
    assert "Traceback" not in done.stderr, _describe(what, done)
    results = json.loads(done.stdout)["results"]
    assert results and all(r["error"] is None for r in results), results


@pytest.mark.parametrize("method", METHODS)
def test_every_method_trains_car2d_in_a_fresh_process(method, tmp_path):
    _run_and_eval(tmp_path, CAR2D_SPEC, "tiny", method)


@pytest.mark.parametrize("method", GYM_METHODS)
def test_gym_cartpole_trains_in_a_fresh_process(method, tmp_path):
    _run_and_eval(tmp_path, CARTPOLE_SPEC, "cartpole", method)
