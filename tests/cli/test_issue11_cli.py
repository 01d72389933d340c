"""Issue 11 at the command line: hostile artifacts, bad paths, bounds, signals, clean exits.

Each case asserts the exit status and the message. Subprocess tests run the
real entry point (``python -m spectrl_dsl.cli.entry spectrl ...``, what the
``spectrl`` script runs); the others call the CLI in-process through
``cli.common.run``, which maps outcomes to exit codes the same way.
"""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from artifact_forgery import forge
from spectrl_dsl.cli.common import run
from spectrl_dsl.cli.spectrlc import cli as spectrlc_cli
from spectrl_dsl.generator.artifact import read_artifact
from cli_helpers import spectrl

ROOT = Path(__file__).resolve().parents[2]
BOMB = ROOT / "tests" / "data" / "artifacts" / "bzip2_bomb.genrl"

TINY = """env car2d
pred goal = reach((3, 2), 1)
task tiny {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.2, 0)
}
train 0..1
learn { iterations = 2  kappa_iterations = 2  edge_rollouts = 10  train_rollouts = 2
        directions = 2  top_directions = 1  hidden = 4  rollouts = 10 }
"""

#: Long enough (about a minute and a half on a 2-core AMD EPYC) that a signal sent once
#: torch is loaded lands in training, also the retry's (``_interrupt_training``): every
#: iteration runs (``ir_stop = off``; genrl-ir's default stops a run at a plateau).
SLOW = TINY.replace("iterations = 2  kappa_iterations = 2",
                    "iterations = 20000  kappa_iterations = 2  ir_stop = off")


def spectrl_process(*args, cwd=None, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


def _env_with(path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(path), str(ROOT), env.get("PYTHONPATH", "")])
    return env


# --------------------------------------------------------------------------- hostile artifacts


def _gym_forgery(loaded, path, gym_id):
    manifest, tensors = loaded
    manifest["ir"]["env"] = {"name": "gym", "gym_id": gym_id, "params": [], "span": [1, 1, 1, 10]}
    return forge(path, manifest, tensors)


def test_issue11_eval_of_an_artifact_naming_a_module_imports_nothing(loaded, tmp_path):
    marker = tmp_path / "marker"
    (tmp_path / "spectrl_evil_mod.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    _gym_forgery(loaded, tmp_path / "evil.genrl", "spectrl_evil_mod:Evil-v0")
    done = spectrl_process("eval", "evil.genrl", cwd=tmp_path, env=_env_with(tmp_path))
    assert done.returncode == 1, done.stderr
    assert "names a module to import" in done.stderr and "Traceback" not in done.stderr
    assert not marker.exists()
    _gym_forgery(loaded, tmp_path / "zen.genrl", "this:CartPole-v1")
    done = spectrl_process("eval", "zen.genrl", cwd=tmp_path)
    assert done.returncode == 1 and "names a module to import" in done.stderr
    assert "Beautiful is better than ugly" not in done.stdout + done.stderr  # `this` not imported


def test_issue11_a_bzip2_bomb_is_refused_in_bounded_memory(tmp_path):
    import zipfile

    assert BOMB.stat().st_size < 40_000  # 33 KB that inflate to 1 GiB
    with zipfile.ZipFile(BOMB) as z:
        info = z.getinfo("tensors.safetensors")
        assert info.compress_type == zipfile.ZIP_BZIP2 and info.file_size == 1 << 30
    probe = ("import resource, subprocess, sys\n"
             "done = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
             "sys.stderr.write(done.stderr)\n"
             "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
             "sys.exit(done.returncode)\n")
    done = subprocess.run([sys.executable, "-c", probe, sys.executable, "-m", "spectrl_dsl.cli.entry",
                           "spectrl", "eval", str(BOMB)], capture_output=True, text=True, timeout=120)
    max_rss_mb = int(done.stdout.strip()) / 1024  # ru_maxrss is in KiB on Linux
    assert done.returncode == 1
    assert "member tensors.safetensors is compressed" in done.stderr
    assert max_rss_mb < 500, f"max RSS {max_rss_mb:.0f} MB"


def test_issue11_a_fifo_is_refused_without_hanging(tmp_path):
    fifo = tmp_path / "pipe.genrl"
    os.mkfifo(fifo)
    done = spectrl_process("eval", str(fifo), timeout=60)
    assert done.returncode == 1 and "is not a regular file" in done.stderr


def _zip(path, manifest_bytes):
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        z.writestr("manifest.json", manifest_bytes)
        z.writestr("tensors.safetensors", b"")
    return path


def test_issue11_bad_artifacts_exit_1_with_a_message(loaded, tmp_path, capsys):
    assert spectrl("eval", "/dev/zero") == 1  # was a MemoryError (exit 70)
    assert "error: /dev/zero: is not a regular file" in capsys.readouterr().err
    deep = _zip(tmp_path / "deep.genrl", b"[" * 50_000 + b"]" * 50_000)  # unforged
    assert spectrl("eval", str(deep)) == 1
    assert "nested 50000 deep" in capsys.readouterr().err
    for key, value, message in (("rollouts", 10**9, "'rollouts' must be at most 1000000"),
                                ("test_horizon", 10**8, "'test_horizon' must be at most 100000"),
                                ("rollouts", 0, "'rollouts' must be >= 1")):
        manifest, tensors = json.loads(json.dumps(loaded[0])), dict(loaded[1])
        manifest["hyperparameters"][key] = value
        path = forge(tmp_path / f"{key}{value}.genrl", manifest, tensors)
        assert spectrl("eval", str(path)) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"error: {path}: ") and message in err
    manifest, tensors = json.loads(json.dumps(loaded[0])), dict(loaded[1])
    tensors["edge.v0.v1.norm_count"] = tensors["edge.v0.v1.norm_count"].reshape(())
    assert spectrl("eval", str(forge(tmp_path / "count.genrl", manifest, tensors))) == 1
    assert "normaliser count: tensor 'edge.v0.v1.norm_count' has shape []" in capsys.readouterr().err


def test_issue11_eval_bounds_rollouts_and_instances(trained_artifact, capsys):
    assert spectrl("eval", str(trained_artifact), "--rollouts", "1000000") == 2
    assert "the limit is 20000000" in capsys.readouterr().err
    assert spectrl("eval", str(trained_artifact), "--rollouts", "1000001") == 2
    assert "1000001 is not in the range" in capsys.readouterr().err
    for text in ("1000000000000", "9223372036854775808", "0..1000001", "9" * 5000):
        assert spectrl("eval", str(trained_artifact), "--instances", text) == 2
        err = capsys.readouterr().err
        assert "out of range: instance indices are at most 1000000" in err, text
    assert spectrl("eval", str(trained_artifact), "--seed", str(10**400)) == 2
    assert "is not in the range 0<=x<=9223372036854775807" in capsys.readouterr().err


# --------------------------------------------------------------------------- training inputs


@pytest.fixture
def tiny_spec(tmp_path):
    spec = tmp_path / "spec" / "tiny.spec"
    spec.parent.mkdir()
    spec.write_text(TINY)
    return spec


@pytest.fixture
def no_training(monkeypatch):
    """Output-path errors must come before training: training here is a test failure."""
    from spectrl_dsl.generator import generator

    def trained(*args, **kwargs):
        raise AssertionError("training started before the output path was checked")

    monkeypatch.setattr(generator, "train_to_artifact", trained)


@pytest.mark.parametrize("output, message", [
    ("/proc/self/tiny.genrl", "cannot write /proc/self/tiny.genrl"),
    ("/sys/tiny.genrl", "cannot write /sys/tiny.genrl"),
    ("", "the output path is empty; give a file name"),
    ("x" * 245 + ".genrl", "the file name of its checkpoint is longer than this file system allows"),
    ("y" * 300, "the file name is longer than this file system allows"),
])
def test_issue11_unwritable_outputs_are_refused_before_training(tiny_spec, tmp_path, capsys,
                                                                no_training, output, message):
    if output and not output.startswith("/"):
        output = str(tmp_path / output)
    assert spectrl("train", str(tiny_spec), "-o", output, "-q") == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


def test_issue11_an_output_directory_is_refused(tiny_spec, tmp_path, capsys, no_training):
    assert spectrl("train", str(tiny_spec), "-o", str(tmp_path), "-q") == 1  # docs/cli.md: 1
    assert "is a directory" in capsys.readouterr().err
    from spectrl_dsl.cli.common import UserError, check_output_path

    with pytest.raises(UserError, match="is a directory; give a file name"):
        check_output_path(tmp_path)
    check_output_path(tmp_path / ("z" * 250), ".ckpt")  # a legal name, checkpoint included


def test_issue11_settings_are_exact_integers_within_bounds(tiny_spec, tmp_path, capsys, monkeypatch):
    from spectrl_dsl.learn.genrl import effective_settings, parse_override
    from spectrl_dsl.pipeline import compile_file

    ir = compile_file(tiny_spec)
    assert effective_settings(ir, seed=2**53 + 1)["seed"] == 2**53 + 1
    assert parse_override(f"seed={2**53 + 1}") == ("seed", 2**53 + 1)
    for text, message in ((f"seed={10**400}", "'seed' must be at most 9223372036854775807"),
                          ("rollouts=1e9", "'rollouts' must be at most 1000000"),
                          ("test_horizon=1e8", "'test_horizon' must be at most 100000"),
                          ("rollouts=2.5", "'rollouts' must be an integer")):
        assert spectrl("train", str(tiny_spec), "--set", text, "-q") == 2
        assert message in capsys.readouterr().err
    assert spectrl("train", str(tiny_spec), "--set", "edge_rollouts=1000000", "--set",
                   "horizon=100", "-q") == 2
    assert "states; lower one of them" in capsys.readouterr().err
    # Two seeds that a float would round to one give two different artifacts.
    monkeypatch.chdir(tmp_path)
    a, b = tmp_path / "a.genrl", tmp_path / "b.genrl"
    assert spectrl("train", str(tiny_spec), "-o", str(a), "--seed", str(2**53), "-q") == 0
    assert spectrl("train", str(tiny_spec), "-o", str(b), "--seed", str(2**53 + 1), "-q") == 0
    assert read_artifact(a)[0]["seeds"]["seed"] == 2**53
    assert read_artifact(b)[0]["seeds"]["seed"] == 2**53 + 1
    assert a.read_bytes() != b.read_bytes()


def test_issue11_artifacts_do_not_depend_on_the_working_directory(tiny_spec, tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b" / "c").mkdir(parents=True)
    old = os.umask(0o022)
    try:
        monkeypatch.chdir(tmp_path / "a")
        assert spectrl("train", "../spec/tiny.spec", "-o", "x.genrl", "-q") == 0
        monkeypatch.chdir(tmp_path / "b" / "c")
        assert spectrl("train", str(tiny_spec), "-o", "x.genrl", "-q") == 0
    finally:
        os.umask(old)
    first, second = tmp_path / "a" / "x.genrl", tmp_path / "b" / "c" / "x.genrl"
    assert first.read_bytes() == second.read_bytes()
    manifest, _ = read_artifact(first)
    assert manifest["spec"]["filename"] == "tiny.spec" and manifest["ir"]["filename"] == "tiny.spec"
    assert first.stat().st_mode & 0o777 == 0o644  # the umask's mode, not mkstemp's 0600


def test_issue11_cr_only_sources_read_as_lines(tmp_path, capsys):
    spec = tmp_path / "cr.spec"
    spec.write_bytes(TINY.replace("\n", "\r").encode())
    assert run(spectrlc_cli, ["check", str(spec)], prog_name="spectrlc") == 0
    assert f"{spec}: ok" in capsys.readouterr().out
    from spectrl_dsl.pipeline import compile_file

    assert compile_file(spec).name == "tiny"


def test_issue11_fmt_on_a_full_disk_exits_1_and_keeps_the_file(tmp_path, capsys, monkeypatch):
    spec = tmp_path / "messy.spec"
    spec.write_text(TINY.replace("env car2d", "env   car2d"))
    before = spec.read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    assert run(spectrlc_cli, ["fmt", str(spec)], prog_name="spectrlc") == 1
    assert f"error: cannot write {spec}: No space left on device" in capsys.readouterr().err
    assert spec.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["messy.spec"]


def test_issue11_overflowing_environment_parameters_exit_1_before_training(tmp_path):
    spec = tmp_path / "pole.spec"
    spec.write_text("env cartpole(length = 1e300)\npred up = hold_angle(0, 0.2, 5)\n"
                    "task balance { spec achieve up }\ntrain 0..1\n")
    done = spectrl_process("train", str(spec), "-o", str(tmp_path / "pole.genrl"), "-q")
    assert done.returncode == 1
    assert "instance 0: the environment's observations overflow after 1 step(s)" in done.stderr
    assert "length = 1e+300" in done.stderr
    assert "RuntimeWarning" not in done.stderr and "Traceback" not in done.stderr


# --------------------------------------------------------------------------- signals


def _start_training(spec, artifact):
    return subprocess.Popen([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", "train",
                             str(spec), "-o", str(artifact), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_training(proc, limit=90.0, settle=6.0):
    """Until torch's library is mapped, then ``settle`` seconds more: the rest of the
    imports, the compile and the environment probe take a few seconds on a busy machine."""
    start = time.monotonic()
    while time.monotonic() - start < limit:
        try:
            if "libtorch" in Path(f"/proc/{proc.pid}/maps").read_text():
                time.sleep(settle)
                return
        except OSError:
            pass
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    pytest.fail("training did not start")


def _interrupt_training(tmp_path, send):
    """Train SLOW, ``send(proc)`` once training runs; ``(returncode, stderr, artifact)``.
    A signal that still lands before training (a very busy machine) is retried later."""
    spec = tmp_path / "slow.spec"
    spec.write_text(SLOW)
    for attempt, settle in enumerate((6.0, 20.0)):
        # each try in a directory of its own: nothing a missed signal left behind counts
        artifact = tmp_path / f"try{attempt}" / "slow.genrl"
        artifact.parent.mkdir()
        proc = _start_training(spec, artifact)
        _wait_for_training(proc, settle=settle)
        send(proc)
        _, err = proc.communicate(timeout=120)
        if "checkpoint saved" in err:
            break
    return proc.returncode, err, artifact


@pytest.mark.slow
def test_issue11_sigterm_checkpoints_and_exits_143(tmp_path):
    code, err, artifact = _interrupt_training(tmp_path, lambda p: p.send_signal(signal.SIGTERM))
    assert code == 143, err
    assert "checkpoint saved to" in err and "continue with --resume" in err
    assert "Traceback" not in err
    manifest, _ = read_artifact(artifact.with_name("slow.genrl.ckpt"))
    assert manifest["kind"] == "checkpoint" and not artifact.exists()


@pytest.mark.slow
def test_issue11_a_second_ctrl_c_does_not_lose_the_checkpoint(tmp_path):
    def twice(proc):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
        proc.send_signal(signal.SIGINT)

    code, err, artifact = _interrupt_training(tmp_path, twice)
    assert code == 130, err
    assert "checkpoint saved to" in err and "Aborted" not in err and "Traceback" not in err
    assert read_artifact(artifact.with_name("slow.genrl.ckpt"))[0]["kind"] == "checkpoint"


def _wait_for_handlers(proc, limit=60.0):
    """Until the process catches SIGTERM (bit 15 of SigCgt): ``interrupts.install`` ran.
    Before that is the interpreter's own start-up (``site``), which no code of ours reaches."""
    start = time.monotonic()
    while time.monotonic() - start < limit:
        for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:") and int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)):
                return
        time.sleep(0.005)
    pytest.fail("the handlers were never installed")


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.3, 0.7, 1.0, 1.4, 2.0, 2.8, 3.6])
def test_issue11_ctrl_c_at_any_moment_prints_no_traceback(tmp_path, delay):
    spec = tmp_path / "slow.spec"
    spec.write_text(SLOW)
    proc = _start_training(spec, tmp_path / "slow.genrl")
    _wait_for_handlers(proc)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    # Before the fix of cli/entry.py, a signal during torch's import gave -2 or -6 (SIGABRT).
    assert proc.returncode == 130, err
    assert "Traceback" not in err and ("Interrupted." in err or "checkpoint saved" in err), err


_STRING_EXEC_BODY = """
import sys
from spectrl_dsl.cli.common import main_shell


def body():
    sys.stderr.write("ready\\n")
    sys.stderr.flush()
    exec("import time\\ntime.sleep(60)")   # a string exec, as dataclasses build methods
    return 0


main_shell(body)
"""


@pytest.mark.parametrize("module", [True, False])
def test_ctrl_c_inside_a_string_exec_still_exits_130(tmp_path, module):
    """A KeyboardInterrupt that ends a string ``exec`` sets CPython's sticky "unhandled
    KeyboardInterrupt" flag although ``main_shell`` catches it; ``python -m`` used to kill
    itself with SIGINT at exit (-2; the cause of the Ctrl-C test's rare -2), a script not.
    Both exit 130 with one line."""
    (tmp_path / "string_exec_probe.py").write_text(_STRING_EXEC_BODY)
    command = ["-m", "string_exec_probe"] if module else [str(tmp_path / "string_exec_probe.py")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    proc = subprocess.Popen([sys.executable, *command], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr.readline() == "ready\n"
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "Interrupted.", err


@pytest.mark.parametrize("first, code", [("KeyboardInterrupt", 130), ("SIGTERM", 143)])
def test_issue11_an_interrupt_during_the_checkpoint_write_waits_for_it(tmp_path, monkeypatch,
                                                                       first, code):
    """In-process: training stops (a KeyboardInterrupt raised by the progress callback,
    which no handler saw, or SIGTERM), then a SIGINT arrives while the checkpoint is
    written: it is deferred (``interrupts.deferred``), the checkpoint is complete."""
    from spectrl_dsl import interrupts
    from spectrl_dsl.generator import generator
    from spectrl_dsl.generator.generator import checkpoint_path, train_to_artifact
    from spectrl_dsl.learn.genrl import TrainingInterrupted
    from spectrl_dsl.pipeline import compile_source

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    real_write = generator.write_artifact
    written = []

    def write_with_a_second_interrupt(path, manifest, tensors):
        os.kill(os.getpid(), signal.SIGINT)  # handled (recorded) before the next bytecode
        written.append(path)
        return real_write(path, manifest, tensors)

    monkeypatch.setattr(generator, "write_artifact", write_with_a_second_interrupt)

    def stop(event):
        if event.kind == "start" and event.phase == "base":
            if first == "SIGTERM":
                os.kill(os.getpid(), signal.SIGTERM)
            raise KeyboardInterrupt

    target = tmp_path / "t.genrl"
    interrupts.install()
    try:
        with pytest.raises(TrainingInterrupted):
            train_to_artifact(compile_source(TINY, "tiny.spec"), target, progress=stop)
        assert interrupts.exit_code() == code  # the first signal counts
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
        interrupts.reset()
    assert written == [checkpoint_path(target)]
    assert read_artifact(checkpoint_path(target))[0]["kind"] == "checkpoint"
